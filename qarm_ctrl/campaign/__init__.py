"""Robustness campaigns: Monte-Carlo samples and worst-case searches over a design.

A campaign (a TOML file, ``docs/campaigns.md``) varies dotted keys of a design, a
scenario and the simulation's options; each sample gets the linear prediction and the
nonlinear outcome; rows stream to a Parquet dataset, on any
:class:`concurrent.futures.Executor` (a process pool, Dask).

>>> from qarm_ctrl.campaign import load_campaign, run_campaign  # doctest: +SKIP
>>> result = run_campaign(load_campaign("campaigns/ci.toml"), out="out/ci")  # doctest: +SKIP
>>> result.to_pandas()  # doctest: +SKIP
"""

from qarm_ctrl.campaign.definition import Campaign, Requirement, Uncertain, load_campaign
from qarm_ctrl.campaign.keys import KeySpace, SampleContext, register_key_space
from qarm_ctrl.campaign.result import CampaignResult, wilson_interval
from qarm_ctrl.campaign.run import evaluate_sample, run_campaign
from qarm_ctrl.campaign.sampling import Distribution

__all__ = ["Campaign", "CampaignResult", "Distribution", "KeySpace", "Requirement",
           "SampleContext", "Uncertain", "evaluate_sample", "load_campaign",
           "register_key_space", "run_campaign", "wilson_interval", "worst_case_search"]


def __getattr__(name):
    if name == "worst_case_search":
        from qarm_ctrl.campaign.worst import worst_case_search

        return worst_case_search
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
