"""The README's Python example runs as printed, and its Quick start holds two commands."""

import re
import shutil
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.slow
def test_readme_python_examples_run(tmp_path, monkeypatch):
    # As a user would, from a clone: relative paths (designs/, reports/out/) resolve in a
    # copy of the clone's folders, so the run writes nothing into the repository.
    shutil.copytree(README.parent / "designs", tmp_path / "designs")
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "reports" / "out" / "fast-observer" / "fast-observer.pdf").exists()


def test_quick_start_has_exactly_two_commands():
    text = README.read_text()
    section = text[text.index("## Quick start"):]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip()]
    assert len(commands) == 2
    assert "qarm-ctrl" in commands[0] and "pytest" in commands[1]
