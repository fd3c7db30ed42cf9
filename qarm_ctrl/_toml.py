"""Reading the package's TOML files (designs, parameters, report definitions, campaigns)
with one error for each user mistake: a file that cannot be read, and text that is not
TOML, each named by the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_text(path: str | Path, what: str) -> str:
    """The text of ``path``; ``ValueError("cannot read <what> '<path>': <reason>")``."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None


def parse(text: str, source: str) -> dict[str, Any]:
    """The TOML ``text``; ``ValueError("<source>: not valid TOML: ...")``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
