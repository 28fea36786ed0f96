"""The project's own commands as the README gives them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("extra", [[], ["-q"]], ids=["as given", "with -q"])
def test_the_readme_s_test_command_shows_how_many_tests_passed(tmp_path, extra):
    """The summary line ("1 passed") stays on screen with the project's pytest options
    (pyproject's addopts: no -q of its own, so the README's command with -q shows it too)."""
    command = re.search(r"python -m pytest([^\n`&|]*)", (ROOT / "README.md").read_text())
    assert command is not None, "the README gives no test command"
    (tmp_path / "test_one.py").write_text("def test_one():\n    pass\n")
    proc = subprocess.run([sys.executable, "-m", "pytest", *command.group(1).split(), *extra,
                           "-c", str(ROOT / "pyproject.toml"), "--rootdir", str(tmp_path),
                           "-p", "no:cacheprovider", str(tmp_path / "test_one.py")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"\b1 passed\b", proc.stdout), proc.stdout
