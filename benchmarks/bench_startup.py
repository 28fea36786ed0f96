"""What a user waits for first, measured on this checkout beside another one on the same machine.

Run: ``python benchmarks/bench_startup.py [--against PATH] [--reproduce] [--repeat N]``
(prints figures; nothing is asserted). ``--against`` names another checkout of pmarm (e.g. a
``git worktree`` of the previous commit): every figure is measured for both, alternating, each in
fresh processes with that checkout's ``src`` first on ``PYTHONPATH``.

* ``import pmarm``, ``pmarm --version`` and ``pmarm --help``: wall time of a fresh interpreter
  (median of N);
* first run: a copy of the checkout's ``src`` with an empty numba cache runs one trial of
  ``ilbc`` on the paper scenario (compilation included), then the same process count again with
  the cache it wrote (warm): the difference is the one-time compilation;
* trial time: one compiled trial of each of ``ilbc``, ``iilsmc``, ``pd``, ``ilbc_practical`` on
  the paper scenario (10,000 steps of 0.5 ms), warm, best of N;
* figures: a fresh process draws the eight figures of a 3-trial ``ilbc, iilsmc, pd,
  ilbc_practical`` run of the paper scenario (the same saved results for both checkouts; the
  drawing alone, imports excluded), median of N;
* ``--reproduce``: ``pmarm reproduce --out DIR`` (every set it runs by default) on a copy of the
  checkout's ``src`` with an empty numba cache (first run, compilation included), then again with
  the cache it wrote (warm).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

TRIAL = """
import time
from pmarm import Scenario, run_trials
sc = Scenario.paper().replace(trials=1)
for name in {names!r}:
    t0 = time.perf_counter()
    run_trials(sc, name, engine="compiled")
    print(name, time.perf_counter() - t0)
"""


def _run(src: Path, args: list[str], cwd: Path | None = None) -> tuple[float, str]:
    env = dict(os.environ, PYTHONPATH=str(src))
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, *args], env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed in {src}:\n{out.stderr[-2000:]}")
    return wall, out.stdout


def _fresh_copy(src: Path, into: Path) -> Path:
    dest = into / "src"
    shutil.copytree(src, dest, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    return dest


def startup(src: Path, repeat: int) -> dict[str, float]:
    imp = [_run(src, ["-c", "import pmarm"])[0] for _ in range(repeat)]
    ver = [_run(src, ["-m", "pmarm.cli", "--version"])[0] for _ in range(repeat)]
    hlp = [_run(src, ["-m", "pmarm.cli", "--help"])[0] for _ in range(repeat)]
    return {"import pmarm (s)": statistics.median(imp), "pmarm --version (s)": statistics.median(ver),
            "pmarm --help (s)": statistics.median(hlp)}


def first_run(src: Path) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        copy = _fresh_copy(src, Path(tmp))
        code = TRIAL.format(names=("ilbc",))
        cold, _ = _run(copy, ["-c", code], cwd=Path(tmp))
        warm, _ = _run(copy, ["-c", code], cwd=Path(tmp))
    return {"first run, 1 trial (s)": cold, "same, warm (s)": warm, "compilation (s)": cold - warm}


def trial_times(src: Path, repeat: int) -> dict[str, float]:
    names = ("ilbc", "iilsmc", "pd", "ilbc_practical")
    _run(src, ["-c", TRIAL.format(names=names)])  # compile (or load the cache) once
    best: dict[str, float] = {}
    for _ in range(repeat):
        _, out = _run(src, ["-c", TRIAL.format(names=names)])
        for line in out.splitlines():
            name, value = line.split()
            best[name] = min(best.get(name, float("inf")), float(value))
    return {f"trial {k} (s)": v for k, v in best.items()}


SMALL_RUN = """
from pmarm import Scenario, run_trials, save
sc = Scenario.paper().replace(trials=3)
for name in ("ilbc", "iilsmc", "pd", "ilbc_practical"):
    save(run_trials(sc, name), {out!r} + "/" + name + ".nc")
"""

DRAW = """
import tempfile, time
from pathlib import Path
from pmarm import load
from pmarm.report.figures import write_all
results = {{p.stem: load(p) for p in sorted(Path({src!r}).glob("*.nc"))}}
with tempfile.TemporaryDirectory() as out:
    t0 = time.perf_counter()
    n = len(write_all(results, out))
    print(n, time.perf_counter() - t0)
"""


def figure_times(src: Path, repeat: int, results: Path) -> dict[str, float]:
    walls = []
    for _ in range(repeat):
        _, out = _run(src, ["-c", DRAW.format(src=str(results))])
        n, wall = out.split()
        walls.append(float(wall))
    return {f"{n} figures, 3-trial run (s)": statistics.median(walls)}


def reproduce(src: Path) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        copy = _fresh_copy(src, Path(tmp))
        args = ["-m", "pmarm.cli", "reproduce", "--out"]
        cold, _ = _run(copy, [*args, str(Path(tmp) / "cold")], cwd=Path(tmp))
        warm, _ = _run(copy, [*args, str(Path(tmp) / "warm")], cwd=Path(tmp))
    return {"first reproduce, empty cache (s)": cold, "warm reproduce (s)": warm}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=Path, help="another checkout of pmarm to measure beside this one")
    ap.add_argument("--reproduce", action="store_true",
                    help="also time pmarm reproduce, first run (empty cache) and warm")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    trees = {"this": HERE / "src"}
    if args.against is not None:
        trees["against"] = args.against.resolve() / "src"
    rows: dict[str, dict[str, float]] = {name: {} for name in trees}
    results = Path(tempfile.mkdtemp())  # one small run whose figures every checkout draws
    steps = [lambda s: startup(s, args.repeat), first_run, lambda s: trial_times(s, args.repeat),
             lambda s: figure_times(s, args.repeat, results)]
    if args.reproduce:
        steps.append(reproduce)
    try:
        _run(trees["this"], ["-c", SMALL_RUN.format(out=str(results))])
        for step in steps:  # alternate the checkouts step by step: both see the same load
            for name, src in trees.items():
                rows[name].update(step(src))
    finally:
        shutil.rmtree(results, ignore_errors=True)
    keys = list(rows["this"])
    print(f"{'figure':32s}" + "".join(f"{name:>12s}" for name in trees)
          + ("       ratio" if len(trees) == 2 else ""))
    for key in keys:
        vals = [rows[name][key] for name in trees]
        line = f"{key:32s}" + "".join(f"{v:12.3f}" for v in vals)
        if len(vals) == 2:
            line += f"{vals[0] / vals[1]:12.3f}"
        print(line)


if __name__ == "__main__":
    main()
