"""Command line, safe in use: strict JSON, --version, pipes, paths, resources, other runs'
folders, non-result files, interrupts, resume and extension. Short scenarios, subprocesses
where the exit status and stderr matter."""

import json
import os
import subprocess
import sys

import pytest

from pmarm.cli import main


def _cli(*argv, **kw):
    """``python -m pmarm.cli ARGV`` in a subprocess (this interpreter, this PYTHONPATH)."""
    return subprocess.run([sys.executable, "-m", "pmarm.cli", *map(str, argv)],
                          capture_output=True, text=True, **kw)


def _one_line_error(proc, match):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and match in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


# ------------------------------------------------------------------ JSON, version, pipes, FK
def test_fk_json_is_strict_json_with_null_for_a_straight_section(capsys):
    assert main(["fk", "--json"]) == 0
    text = capsys.readouterr().out
    assert "Infinity" not in text and "NaN" not in text
    out = json.loads(text, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert out["sections"][0]["radius"] is None and out["sections"][0]["curvature"] == 0.0
    assert main(["ik", "--position", "0", "0", "0.48", "--json"]) == 0
    json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(c))


def test_version():
    from pmarm import __version__

    proc = _cli("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"pmarm {__version__}"


def test_a_closed_pipe_is_no_traceback():
    """``pmarm fk | head``: the reader is gone before pmarm writes; no BrokenPipeError."""
    r, w = os.pipe()
    os.close(r)
    proc = subprocess.run([sys.executable, "-m", "pmarm.cli", "fk"], stdout=w,
                          stderr=subprocess.PIPE, text=True)
    os.close(w)
    assert proc.returncode == 1 and proc.stderr == ""


def test_fk_refuses_a_non_positive_length_even_without_limits():
    proc = _cli("fk", "--no-limits", *["-0.1"] * 8)
    _one_line_error(proc, "lengths[..., 0] (PMA 1 of section 1) must be > 0 m (a PMA length), "
                          "got -0.1")
