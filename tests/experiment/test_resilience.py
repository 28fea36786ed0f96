"""Runs that survive: kill and resume, guards that fire, determinism across processes."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.control.base import Memory
from pmarm.experiment import load, make_plant

# The driver runs the CLI in a child process; it slows every rename of a checkpoint file by
# 0.3 s and announces it, so the test can kill the child in the middle of a checkpoint write.
DRIVER = textwrap.dedent("""
    import os, sys, time
    _replace = os.replace
    def slow_replace(src, dst):
        name = os.path.basename(dst)
        if name.startswith("trial_") or name == "state.npz":
            print("REPLACING " + name, file=sys.stderr, flush=True)
            time.sleep(0.3)
        _replace(src, dst)
    os.replace = slow_replace
    from pmarm.cli import main
    sys.exit(main(sys.argv[1:]))
""")

SCENARIO = "T = 0.6\ntrials = 8\n[disturbance]\nrandom_phase = true\n"


def _start(args, tmp_path):
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    return subprocess.Popen([sys.executable, str(driver), *args], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)


def _wait_for(proc, prefix, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            return False
        if line.startswith(prefix):
            return True
    return False


def test_sigkill_at_random_points_then_resume_is_bit_identical(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO)
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    # the results files are compared, not the figures (drawn after the last trial from the
    # saved file): the uninterrupted reference and the final resume skip them; the killed
    # children keep them, so that where each kill lands in a run is as before
    ref = subprocess.run([sys.executable, "-m", "pmarm.cli", "run", "--scenario", str(scenario),
                          "--out", str(ref_dir), "--controllers", "ilbc", "--no-figures"],
                         capture_output=True)
    assert ref.returncode == 0, ref.stderr
    rng = np.random.default_rng(7)
    plan = ["REPLACING trial", "REPLACING state", "time", "REPLACING trial", "time",
            "REPLACING state", "time"]
    kills = 0
    for i, how in enumerate(plan):
        args = (["run", "--scenario", str(scenario), "--out", str(run_dir), "--controllers",
                 "ilbc"] if i == 0 else ["run", "--resume", str(run_dir)])
        proc = _start(args, tmp_path)
        assert _wait_for(proc, "[")  # the child has started its run
        if how == "time":
            time.sleep(float(rng.uniform(0.2, 2.0)))
        else:
            _wait_for(proc, how)  # the child is now between fsync and rename
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            kills += proc.returncode == -signal.SIGKILL
        proc.wait()
        proc.stderr.close()
        if (run_dir / "ilbc.nc").is_file():
            break
    assert kills >= 5
    done = subprocess.run([sys.executable, "-m", "pmarm.cli", "run", "--resume", str(run_dir),
                           "--no-figures"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    a, b = load(ref_dir / "ilbc.nc"), load(run_dir / "ilbc.nc")
    assert list(b["trial"].values) == list(range(1, 9))  # no trial missing or duplicated
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert (ref_dir / "ilbc.nc").read_bytes() == (run_dir / "ilbc.nc").read_bytes()


def test_same_seed_gives_identical_netcdf_in_two_processes(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text("T = 0.6\ntrials = 2\n[disturbance]\nrandom_phase = true\n")
    files = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        # the results files are what must match; the figures drawn from them are skipped
        proc = subprocess.run([sys.executable, "-m", "pmarm.cli", "run", "--scenario",
                               str(scenario), "--out", str(out), "--controllers", "ilbc",
                               "ilbc_practical", "--no-figures"], capture_output=True)
        assert proc.returncode == 0
        files.append(out)
    for name in ("ilbc.nc", "ilbc_practical.nc"):
        assert (files[0] / name).read_bytes() == (files[1] / name).read_bytes()


# ---------------------------------------------------------------------------- guards


class DriftPlant:
    """Ignores its input and drifts away: the tracking error must hit a bound."""

    n = 10

    def __init__(self, rate=0.5, nan_after=None, fail_after=None):
        self.rate, self.nan_after, self.fail_after = rate, nan_after, fail_after

    def reset(self, q0, qd0):
        self.q, self.qd, self.k = np.array(q0, float), np.zeros(10), 0

    def step(self, u, dt):
        self.k += 1
        self.qd[:] = self.rate
        self.q = self.q + dt * self.qd
        if self.fail_after is not None and self.k >= self.fail_after:
            raise RuntimeError("valve pressure sensor lost")

    def state(self):
        if self.nan_after is not None and self.k >= self.nan_after:
            q = self.q.copy()
            q[5] = np.nan
            return q, self.qd.copy()
        return self.q.copy(), self.qd.copy()


class NaNController:
    name = "nan"
    uses_barrier = False

    def start(self, memory, n_samples, dt):
        return 0

    def step(self, k, t, x1, x2, ref, state):
        u = np.zeros(10)
        if k >= 3:
            u[7] = np.nan
        return u, state

    def finish(self, memory, state):
        return Memory({}, memory.trials + 1)


SHORT = Scenario.paper().replace(T=1.0, trials=1)


@pytest.mark.parametrize("make, controller, prefix", [
    (lambda: DriftPlant(rate=0.5), "ilbc", "psi reached at t="),
    (lambda: DriftPlant(rate=5.0), "pd", "diverged at t="),
    (lambda: DriftPlant(nan_after=10), "ilbc", "non-finite state at t=0.0050 s on PMA 4"),
    (lambda: DriftPlant(fail_after=20), "ilbc", "plant failed at t=0.0095 s: valve pressure"),
    (lambda: make_plant(SHORT), NaNController(), "non-finite command at t=0.0015 s on PMA 6"),
])
def test_each_guard_fires_and_keeps_the_partial_trial(make, controller, prefix):
    ds = run_trials(SHORT, controller, plant=make())
    status = str(ds["status"].values[0])
    assert status.startswith(prefix), status
    n = int(ds["n_valid"][0])
    assert 0 < n < ds.sizes["time"]
    assert bool(ds["valid"][0, n - 1]) and not bool(ds["valid"][0, n])
    for name in ("q", "qd", "u", "x_ref", "blf"):
        assert not np.isnan(ds[name].values).any(), name


def test_input_bound_guard():
    ds = run_trials(SHORT.replace(u_max=1.0), "ilbc")
    assert str(ds["status"].values[0]).startswith("input beyond u_max at t=")


def test_psi_guard_never_evaluates_the_log_outside_its_domain():
    ds = run_trials(SHORT, "ilbc", plant=DriftPlant(rate=0.5))
    n = int(ds["n_valid"][0])
    blf = ds["blf"].values[0, :n]
    assert np.all(np.isfinite(blf[:-1])) and np.isinf(blf[-1])
    assert int(metrics(ds)["psi_violations"][0]) == 1  # exactly the sample that ended it


def test_resume_refuses_a_checkpoint_of_another_run(tmp_path):
    sc = Scenario.paper().replace(T=0.6, trials=2)
    run_trials(sc, "ilbc", trials=1, checkpoint=tmp_path)
    with pytest.raises(ValueError, match="belongs to another run"):
        run_trials(sc.replace(seed=5), "ilbc", checkpoint=tmp_path, resume=True)
    with pytest.raises(ValueError, match="belongs to another run"):
        run_trials(sc, "iilsmc", checkpoint=tmp_path, resume=True)
    (tmp_path / ".trial_0001.npz.abc.tmp").write_bytes(b"half a file")
    ds = run_trials(sc, "ilbc", checkpoint=tmp_path, resume=True)
    assert list(ds["trial"].values) == [1, 2]
    assert not list(tmp_path.glob(".*.tmp"))
