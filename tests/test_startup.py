"""What ``import pmarm``, ``pmarm --version`` and ``pmarm --help`` import: the standard library and
pmarm's light modules, never numpy, numba, scipy, xarray, pandas or matplotlib (each name of
``pmarm.__all__`` is imported from its module on first use). How long they take is measured in
benchmarks/bench_startup.py, not here."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import pmarm

SRC = Path(pmarm.__file__).resolve().parents[1]
HEAVY = ("numpy", "numba", "scipy", "xarray", "pandas", "matplotlib")


def _imported(args: list[str]) -> set[str]:
    """The modules a fresh interpreter running ``args`` imports (``-X importtime`` lists each)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", *args], capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(SRC)}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = {line.rpartition("|")[2].strip() for line in proc.stderr.splitlines()
             if line.startswith("import time:")}
    assert "pmarm" in names, proc.stderr[-2000:]  # the listing was read
    return names


def _heavy(names: set[str]) -> list[str]:
    return sorted(n for n in names if n.split(".")[0] in HEAVY)


def test_import_pmarm_imports_only_the_version():
    names = _imported(["-c", "import pmarm"])
    assert _heavy(names) == []
    assert sorted(n for n in names if n.startswith("pmarm")) == ["pmarm", "pmarm._version"]


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["run", "--help"],
                                  ["reproduce", "--help"], ["fk", "--help"]])
def test_the_cli_answers_version_and_help_without_the_heavy_modules(argv):
    assert _heavy(_imported(["-m", "pmarm.cli", *argv])) == []
    # as the console script does it: pmarm.cli imported, main() called
    code = f"import sys; from pmarm.cli import main; sys.exit(main({argv!r}))"
    assert _heavy(_imported(["-c", code])) == []


def test_the_heavy_check_sees_a_command_that_needs_numpy():
    """The checks above can fail: ``pmarm fk`` computes, and imports numpy and numba."""
    heavy = _heavy(_imported(["-m", "pmarm.cli", "fk", "--json"]))
    assert "numpy" in heavy and "numba" in heavy


#: where each name of ``pmarm.__all__`` comes from (as ``import pmarm`` imported it eagerly)
SOURCES = {
    "Arm": "pmarm.kinematics", "Section": "pmarm.kinematics",
    "UnreachableError": "pmarm.kinematics", "pcc": "pmarm.kinematics",
    "Scenario": "pmarm.experiment", "run_trials": "pmarm.experiment",
    "metrics": "pmarm.experiment", "save": "pmarm.experiment", "load": "pmarm.experiment",
    "Sweep": "pmarm.experiment", "run_sweep": "pmarm.experiment", "Memory": "pmarm.control",
    "Plant": "pmarm.plants", "AnalyticPlant": "pmarm.plants",
    "PlantVariations": "pmarm.plants", "reproduce": "pmarm.pipeline",
    "run": "pmarm.pipeline", "RunResult": "pmarm.pipeline", "__version__": "pmarm._version",
}

RESOLVE = """
import importlib, json, sys
import pmarm
listed = dir(pmarm)
sources = json.loads(sys.argv[1])
same = {name: getattr(pmarm, name) is getattr(importlib.import_module(sources[name]), name)
        for name in pmarm.__all__}
star = {}
exec("from pmarm import *", star)
print(json.dumps({"all": pmarm.__all__, "dir": listed, "same": same,
                  "star": sorted(k for k in star if k != "__builtins__"),
                  "submodule": type(pmarm.experiment).__name__}))
"""


def test_every_name_of_all_resolves_to_its_module_and_dir_lists_it():
    proc = subprocess.run([sys.executable, "-c", RESOLVE, json.dumps(SOURCES)],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(SRC)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert sorted(out["all"]) == sorted(SOURCES)
    assert set(out["all"]) <= set(out["dir"])  # before any of them is imported
    assert out["same"] == dict.fromkeys(out["all"], True)
    assert out["star"] == sorted(out["all"])
    assert out["submodule"] == "module"  # pmarm.experiment without importing it, as before


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="module 'pmarm' has no attribute 'arm'"):
        pmarm.arm  # noqa: B018
    assert not hasattr(pmarm, "__wrapped__")
    assert pmarm.__version__ == pmarm._version.__version__
