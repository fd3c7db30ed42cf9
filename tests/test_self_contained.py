"""The repository stands alone: no tracked file points outside it for the paper or its notes.

A user's clone has neither the reference paper's text nor the reading notes that were
kept beside it while the project was written. Docs, the report, docstrings and
comments therefore cite the paper by section heading, equation and table, and the
project's decisions as "docs/assumptions.md §n" (the full citation of the paper is at
the top of ``docs/assumptions.md``). This test walks every file ``git ls-files``
lists and names each ``file:line`` that still refers to the outside copies.

The embedded copy of the assumptions (``qarm_ctrl/report/assumptions.py``) is compared
with ``docs/assumptions.md`` by ``tests/test_report.py::test_assumptions_match_the_doc``.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
THIS = Path(__file__).resolve().relative_to(REPO).as_posix()

#: What a self-contained file must not mention (case-sensitive): the reference folder
#: outside the repository, its two files, and the old citations of the reading notes
#: ("N n", "N §n", "N section n" with N the notes' name).  The words are assembled so that
#: this file itself does not spell the outside paths.
_FOLDER = "/".join(("sha" + "red", "reference"))
_NOTES = "NO" + "TES"
FORBIDDEN = re.compile(
    re.escape(_FOLDER)
    + r"|reference/paper\.txt"
    + rf"|{_NOTES}\.md"
    + rf"|{_NOTES} ?§?\d"
    + rf"|{_NOTES} sections? \d"
    + rf"|{_NOTES} §n"
)


def _tracked_files() -> list[str]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, check=True,
                         capture_output=True).stdout
    return [p for p in out.decode("utf-8").split("\0") if p]


def _offending_lines(files: list[str]) -> list[str]:
    hits = []
    for rel in files:
        if rel == THIS:
            continue
        path = REPO / rel
        if not path.is_file():          # deleted in the work tree, not yet committed
            continue
        text = path.read_bytes().decode("utf-8", errors="replace")
        for n, line in enumerate(text.splitlines(), start=1):
            if FORBIDDEN.search(line):
                hits.append(f"{rel}:{n}: {line.strip()[:120]}")
    return hits


def test_the_pattern_catches_every_spelling_and_spares_the_new_citations():
    n = _NOTES
    for bad in (f"see {_FOLDER}/paper.txt", "reference/paper.txt", f"({n}.md)",
                f"{n} 13", f"{n} §13", f"{n}§13", f"{n} section 5",
                f"{n} sections 5 and 9", f'"{n} §n" means'):
        assert FORBIDDEN.search(bad), bad
    for good in ("docs/assumptions.md §13", "paper, Table 3", "module notes",
                 "release notes 2", "Position Controller Design"):
        assert not FORBIDDEN.search(good), good


def test_no_tracked_file_refers_to_the_paper_or_notes_outside_the_repository():
    hits = _offending_lines(_tracked_files())
    assert not hits, ("these lines refer to files outside the repository; cite the "
                      "paper by section/equation/table and the decisions as "
                      "'docs/assumptions.md §n':\n" + "\n".join(hits))
