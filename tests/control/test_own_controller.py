"""A controller of one's own (``package.module:Class``): from Python, a scenario file, the CLI
and a sweep, with its settings from the scenario, and the reference extras it sees."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.control import make_controller
from pmarm.experiment import Sweep, run_sweep

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SHORT = Scenario.from_toml(EXAMPLES / "pilc.toml").replace(T=1.0, rho=0.2, trials=3)

RECORDER = '''
import numpy as np
from pmarm.control.base import Memory

class Recorder:
    """PD that keeps every reference sample it is given."""
    uses_barrier = False

    def __init__(self, scenario, kp=100.0):
        self.kp = kp
        self.seen = []

    def start(self, memory, n_samples, dt):
        return None

    def step(self, k, t, x1, x2, ref, st):
        self.seen.append(ref)
        return self.kp * (ref.xg - x1) + 2.0 * (ref.xgd - x2), st

    def finish(self, memory, st):
        return Memory({}, memory.trials + 1)
'''


@pytest.fixture
def own(tmp_path, monkeypatch):
    (tmp_path / "mine.py").write_text(RECORDER)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(EXAMPLES))
    return tmp_path


def test_the_example_p_type_ilc_learns_with_its_scenario_settings(own):
    ds = run_trials(SHORT, "pilc:PTypeILC")
    m = metrics(ds)
    assert ds.attrs["controller"] == "pilc:PTypeILC"
    assert (np.diff(m["rms_s1_pma"].values) < 0).all()  # it learns, trial after trial
    ctrl = make_controller("pilc:PTypeILC", SHORT)
    assert ctrl.gain == 0.2 and ctrl.kp[0] == 200.0  # from [controllers."pilc:PTypeILC"]
    loose = SHORT.replace(controllers={"pilc:PTypeILC": {"gain": 0.0}})
    flat = metrics(run_trials(loose, "pilc:PTypeILC"))["rms_s1_pma"].values
    np.testing.assert_allclose(flat, flat[0], rtol=1e-9)  # gain 0: nothing learned


def test_an_own_controller_sees_the_reference_extras(own):
    sc = SHORT.replace(trials=1)
    ctrl = make_controller("mine:Recorder", sc)
    ds = run_trials(sc, ctrl)
    ref = ctrl.seen[10]
    np.testing.assert_array_equal(ref.xg, ds["x_ref"].values[0, 10])
    np.testing.assert_array_equal(ref.xc, ds["x_c"].values[10])
    assert ref.xr == pytest.approx(float(ds["x_r"].values[10])) and ref.force is None
    assert ctrl.name == "mine:Recorder"


@pytest.mark.parametrize("name, settings, match", [
    ("mine:Nothing", {}, "module 'mine' has no class 'Nothing'"),
    ("nosuchmodule:X", {}, "module 'nosuchmodule' cannot be imported"),
    ("mine:Recorder", {"kq": 1.0}, "controllers.'mine:Recorder': .*unexpected keyword argument 'kq'"),
    ("mine", {}, "unknown controller 'mine'; known: .* or 'package.module:Class'"),
])
def test_a_bad_own_controller_is_a_one_line_error(own, name, settings, match):
    sc = SHORT.replace(controllers={name: settings} if settings else {})
    with pytest.raises(ValueError, match=match) as info:
        run_trials(sc, name, trials=1)
    assert "\n" not in str(info.value)


def test_the_cli_runs_an_own_controller_from_a_scenario_file(own, tmp_path):
    scenario = tmp_path / "s.toml"
    SHORT.replace(trials=2).to_toml(scenario)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(EXAMPLES), str(own)]))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "pmarm.cli", "run", "--scenario", str(scenario),
                        "--controllers", "pilc:PTypeILC", "pd", "--out", str(out)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert (out / "pilc.PTypeILC.nc").is_file()
    assert "| pilc:PTypeILC |" in r.stdout and "| pd |" in r.stdout
    r = subprocess.run([sys.executable, "-m", "pmarm.cli", "run", "--scenario", str(scenario),
                        "--controllers", "pilc:Nope", "--out", str(out)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "module 'pilc' has no class 'Nope'" in r.stderr


def test_a_sweep_runs_an_own_controller(own, tmp_path):
    sw = Sweep(SHORT.replace(T=0.6), "pilc:PTypeILC",
               ({"controllers": {"pilc:PTypeILC": {"gain": 0.0}}},
                {"controllers": {"pilc:PTypeILC": {"gain": 0.2}}}), trials=2)
    ds = run_sweep(sw, scheduler="inprocess")
    rms = ds["rms_s1_pma"].values
    assert rms.shape == (2, 2) and rms[0, 0] == pytest.approx(rms[0, 1])
    assert rms[1, 1] < rms[1, 0]
    from pmarm.experiment.sweep import load_sweep, save_sweep

    save_sweep(ds, tmp_path / "sweep.nc")  # the tables as text coordinates
    back = load_sweep(tmp_path / "sweep.nc")
    assert '"gain": 0.0' in str(back["controllers"].values[0])
