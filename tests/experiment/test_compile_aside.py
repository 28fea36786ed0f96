"""The first reproduction compiles the trial loop in a second process (its own interpreter
lock) while the folders whose trials run in Python go on; a cache that holds the loop starts
none. The compile itself (about 40 s) is not run here: the process is stopped as soon as it is
seen; that the results are bit for bit those of a compile in-process is checked by
benchmarks/bench_startup.py --reproduce beside the previous checkout."""

import json
import os
import subprocess
import sys
from pathlib import Path

from pmarm.experiment import _compiled

CODE = """
import json
from pmarm.experiment import _compiled
first = _compiled.compile_aside()
second = _compiled.compile_aside()
procs = list(_compiled._ASIDE)
running = [p.poll() is None for p in procs]
args = [p.args for p in procs]
_compiled._stop_aside()
_compiled._wait_aside()
print(json.dumps({"first": first, "second": second, "running": running, "args": args,
                  "left": len(_compiled._ASIDE),
                  "stopped": [p.returncode is not None for p in procs]}))
"""


def _run(cache: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_an_empty_cache_starts_one_compile_aside_and_a_full_one_none(tmp_path):
    out = _run(tmp_path)
    assert out["first"].startswith("compiling the trial loop with numba in a second process")
    assert out["second"] is None  # once per process
    assert out["running"] == [True] and out["args"][0][-1] == _compiled.COMPILE_HERE
    assert out["stopped"] == [True] and out["left"] == 0  # stopped at exit, waited for once

    where = subprocess.run([sys.executable, "-c", "from pmarm.experiment import _compiled; "
                            "print(_compiled.trial_loop._cache._cache_file._index_path)"],
                           capture_output=True, text=True,
                           env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, timeout=300)
    index = Path(where.stdout.strip())
    index.parent.mkdir(parents=True, exist_ok=True)
    index.write_bytes(b"")  # an index numba cannot read: counted as the loop cached
    out = _run(tmp_path)
    assert out["first"] is None and out["running"] == []


def test_every_compiled_trial_shares_the_loops_one_signature():
    """What the compile aside (and the test session's compile) rely on: arms of other sizes, a
    fixed base, the pneumatic stage, a late and noisy sensor and each law run the one compiled
    loop that a short paper trial compiles."""
    from pmarm.experiment import Scenario, run_trials

    arms = Path(__file__).resolve().parents[2] / "examples" / "arms"
    paper = Scenario.paper().replace(T=0.2, rho=0.1, trials=1)
    cases = [(paper, "pd"),
             (paper.replace(actuator=paper.actuator.replace(kind="pma")), "ilbc"),
             (paper.replace(sensor=paper.sensor.replace(delay=0.003, position_noise=1e-5,
                                                        velocity="differentiated")), "ilbc_practical"),
             (Scenario.from_toml(arms / "three_sections_fixed.toml").replace(
                 T=0.2, rho=0.1, trials=1), "iilsmc"),
             (paper, "ilc_norm_optimal")]
    for sc, name in cases:
        run_trials(sc, name, engine="compiled")
    assert len(_compiled.trial_loop.signatures) == 1
