"""What produced an output: package versions, the date and the schema version.

Every file the workbench writes (simulation histories, reports, campaign results)
records :func:`provenance` next to the design and the scenario it ran, so a result can be
traced to what made it.  The date follows ``SOURCE_DATE_EPOCH`` when it is set (the
reproducible-builds convention), so a build can be made byte-identical.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
from importlib import metadata

__all__ = ["SCHEMA_VERSION", "provenance", "output_date"]

#: Version of the layout of the JSON outputs; raised when a key changes meaning.
SCHEMA_VERSION = 2

_PACKAGES = ("qarm-ctrl", "control", "numpy", "scipy", "numba", "sympy", "matplotlib")


def output_date() -> _dt.datetime:
    """Now, in UTC, or ``SOURCE_DATE_EPOCH`` (seconds since 1970) when it is set."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is not None:
        try:
            return _dt.datetime.fromtimestamp(int(epoch), tz=_dt.UTC)
        except ValueError:
            pass
    return _dt.datetime.now(tz=_dt.UTC).replace(microsecond=0)


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def provenance() -> dict:
    """``{"schema_version", "created", "python", "packages": {name: version}}``.

    Examples
    --------
    >>> p = provenance()
    >>> p["schema_version"], sorted(p)[:2]
    (2, ['created', 'packages'])
    """
    return {"schema_version": SCHEMA_VERSION,
            "created": output_date().isoformat(),
            "python": platform.python_version(),
            "packages": {name: _version(name) for name in _PACKAGES}}
