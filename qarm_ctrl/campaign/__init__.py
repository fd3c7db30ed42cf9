"""Robustness campaigns: Monte-Carlo samples and worst-case searches over a design.

A campaign (a TOML file, ``docs/campaigns.md``) varies dotted keys of a design, a
scenario and the simulation's options; each sample gets the linear prediction and the
nonlinear outcome; rows stream to a Parquet dataset, on any
:class:`concurrent.futures.Executor` (a process pool, Dask).  Names are imported on first
use (PEP 562), so ``qarm_ctrl.campaign.cli`` loads without numpy for ``--help``.

>>> from qarm_ctrl.campaign import load_campaign, run_campaign  # doctest: +SKIP
>>> result = run_campaign(load_campaign("campaigns/ci.toml"), out="out/ci")  # doctest: +SKIP
>>> result.to_pandas()  # doctest: +SKIP
"""

import importlib

_WHERE = {
    "Campaign": "definition", "Requirement": "definition", "Uncertain": "definition",
    "load_campaign": "definition", "KeySpace": "keys", "SampleContext": "keys",
    "register_key_space": "keys", "CampaignResult": "result", "wilson_interval": "result",
    "evaluate_sample": "run", "run_campaign": "run", "Distribution": "sampling",
    "worst_case_search": "worst", "WorstCase": "worst",
    "campaign_document": "report", "build_campaign_report": "report",
}
__all__ = sorted(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"qarm_ctrl.campaign.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
