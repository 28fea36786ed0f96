"""The sensor stage (pmarm.sensors, docs/sensors.md): what the controller measures, and the
barrier and the learning of ilbc_practical under measurement delay and noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.cli import main
from pmarm.control import make_controller
from pmarm.control.barrier import blf
from pmarm.experiment.scenario import SensorConfig

ACCEPTANCE = SensorConfig(delay=0.003, position_noise=1e-4, velocity="differentiated")


def short(**sensor) -> Scenario:
    return Scenario.paper_1khz().replace(T=1.0, rho=0.2, trials=2,
                                         sensor=SensorConfig(**sensor))


def test_the_default_sensor_measures_the_true_state():
    ds = run_trials(short(), "ilbc_practical")
    assert np.array_equal(ds["q_meas"].values, ds["q"].values)
    assert np.array_equal(ds["qd_meas"].values, ds["qd"].values)


def test_a_delay_of_d_steps_shows_sample_k_minus_d():
    ds = run_trials(short(delay=0.004), "ilbc_practical", trials=1)
    q, qm, qd, qdm = (ds[v].values[0] for v in ("q", "q_meas", "qd", "qd_meas"))
    np.testing.assert_array_equal(qm[4:], q[:-4])
    np.testing.assert_array_equal(qdm[4:], qd[:-4])
    np.testing.assert_array_equal(qm[:4], np.broadcast_to(q[0], (4, q.shape[1])))


def test_noise_has_the_asked_spread_and_replays_from_the_seed():
    sc = short(position_noise=2e-4, velocity_noise=3e-3)
    a = run_trials(sc, "ilbc_practical")
    b = run_trials(sc, "ilbc_practical")
    assert all(np.array_equal(a[v].values, b[v].values) for v in ("q", "q_meas", "u"))
    e_q = (a["q_meas"] - a["q"]).values
    e_v = (a["qd_meas"] - a["qd"]).values
    assert abs(e_q.std() / 2e-4 - 1) < 0.03 and abs(e_v.std() / 3e-3 - 1) < 0.03
    assert not np.array_equal(e_q[0], e_q[1])  # fresh noise every trial
    c = run_trials(sc.replace(seed=1), "ilbc_practical")
    assert not np.array_equal(c["q_meas"].values, a["q_meas"].values)


def test_differentiated_velocity_is_the_documented_filter():
    f = 50.0
    ds = run_trials(short(velocity="differentiated", velocity_cutoff=f), "ilbc_practical",
                    trials=1)
    dt = 1e-3
    q, v = ds["q"].values[0], ds["qd_meas"].values[0]
    a = 1 - np.exp(-2 * np.pi * f * dt)
    want = np.zeros_like(q)
    for k in range(1, len(q)):
        want[k] = want[k - 1] + a * ((q[k] - q[k - 1]) / dt - want[k - 1])
    np.testing.assert_allclose(v, want, rtol=1e-10, atol=1e-12)
    assert not np.allclose(v, ds["qd"].values[0], atol=1e-4)  # lags the true velocity


def test_positions_are_rounded_to_the_quantum():
    ds = run_trials(short(quantum=1e-4), "ilbc_practical", trials=1)
    steps = ds["q_meas"].values / 1e-4
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert np.abs(ds["q_meas"] - ds["q"]).max() <= 0.5e-4 + 1e-12


def test_both_engines_measure_and_control_alike():
    sc = short(delay=0.002, position_noise=1e-4, velocity="differentiated", quantum=1e-5)
    a = run_trials(sc, "ilbc_practical", engine="compiled")
    b = run_trials(sc, "ilbc_practical", engine="reference")
    for v in ("q", "q_meas", "qd_meas", "u"):
        np.testing.assert_array_equal(a[v].values, b[v].values)


def test_the_barrier_is_checked_on_the_true_error():
    ds = run_trials(short(delay=0.003, position_noise=1e-4), "ilbc_practical", trials=1)
    true = blf((ds["x_ref"] - ds["q"]).values[0], ds["psi"].values)
    # the compiled loop's arithmetic may round the last bit otherwise (fused multiply-adds)
    np.testing.assert_allclose(ds["blf"].values[0], true, rtol=1e-14, atol=0)


def test_a_resumed_noisy_run_is_bit_identical(tmp_path):
    sc = short(position_noise=1e-4, velocity="differentiated").replace(trials=3)
    whole = run_trials(sc, "ilbc_practical")
    run_trials(sc, "ilbc_practical", trials=1, checkpoint=tmp_path)
    resumed = run_trials(sc, "ilbc_practical", checkpoint=tmp_path, resume=True)
    for v in ("q", "q_meas", "u"):
        np.testing.assert_array_equal(resumed[v].values, whole[v].values)


@pytest.mark.parametrize("text, match", [
    ("[sensor]\ndelay = -0.001", "sensor.delay must be a finite number >= 0, got -0.001"),
    ("dt = 1e-3\nphysics_dt = 5e-4\n[sensor]\ndelay = 0.0015",
     "sensor.delay must be a whole number of control steps: delay / dt = 0.0015 / 0.001 = 1.5"),
    ("[sensor]\nposition_noise = -1e-4", "sensor.position_noise must be a finite number >= 0"),
    ("[sensor]\nvelocity_noise = nan", "sensor.velocity_noise must be a finite number >= 0"),
    ("[sensor]\nvelocity = \"estimated\"", "sensor.velocity must be one of 'exact', "
                                           "'differentiated'"),
    ("[sensor]\nvelocity_cutoff = 0", "sensor.velocity_cutoff must be a finite number > 0"),
    ("[sensor]\nquantum = inf", "sensor.quantum must be a finite number >= 0"),
    ("[sensor]\nlag = 1", "unknown"),
])
def test_bad_sensor_settings_are_one_line_errors_with_status_2(tmp_path, capsys, text, match):
    with pytest.raises(ValueError, match="sensor"):
        Scenario.from_toml_text(text)
    path = tmp_path / "s.toml"
    path.write_text(text + "\n")
    assert main(["run", "--scenario", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err and "Traceback" not in err


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_learning_holds_with_3_ms_delay_and_noise(plant):
    """Acceptance: 3 ms late, 0.1 mm noise on lengths, velocity differentiated (100 Hz);
    default settings, 21 trials: no aborted trial, no true-error sample at psi, >= 10x
    (measured: analytic 6.87 -> 0.258 mm, 26.7x; MuJoCo 8.42 -> 0.263 mm, 32.1x).

    On MuJoCo over 11 trials: measured, 10.1x at trial 6 and 19.3x at trial 11, so 11 trials
    keep a margin of about 2x on the 10x (trials 12-21 stay between 20x and 34x)."""
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    trials = 21 if plant == "analytic" else 11
    sc = Scenario.paper_1khz().replace(plant=plant, sensor=ACCEPTANCE)
    m = metrics(run_trials(sc, "ilbc_practical", trials=trials))
    assert list(m["status"].values) == ["ok"] * trials
    assert int(m["psi_violations"].sum()) == 0
    e = m["max_s1_pma"].values
    assert e[0] / e[-1] >= 10.0


def test_the_barrier_as_printed_breaks_under_the_same_delay():
    """The mechanism (docs/sensors.md): uncapped, the barrier's stiffness 1/psi^2 reaches
    10^4 N/m and the delayed loop oscillates into psi in the first trial."""
    sc = Scenario.paper_1khz().replace(sensor=ACCEPTANCE)
    sc = sc.replace(practical=sc.practical.replace(barrier_stiffness=float("inf")))
    ds = run_trials(sc, "ilbc_practical", trials=1)
    assert str(ds["status"].values[0]).startswith("psi reached")


def test_without_the_arc_integral_mujoco_loses_the_first_trial():
    """The arc integral supplies the low-frequency force a capped barrier does not: without it
    the MuJoCo arm's first trial under the acceptance sensor drifts into psi."""
    pytest.importorskip("mujoco")
    sc = Scenario.paper_1khz().replace(plant="mujoco", sensor=ACCEPTANCE)
    sc = sc.replace(practical=sc.practical.replace(ki_elongation=0.0, ki_bending=0.0))
    ds = run_trials(sc, "ilbc_practical", trials=1)
    assert str(ds["status"].values[0]).startswith("psi reached")


def test_the_cli_runs_the_example_and_saves_both_states(tmp_path, capsys):
    import xarray as xr

    out = tmp_path / "out"
    example = Path(__file__).resolve().parents[2] / "examples" / "sensor_late_noisy.toml"
    assert main(["run", "--scenario", str(example), "--controllers",
                 "ilbc_practical", "--trials", "2", "--out", str(out)]) == 0
    ds = xr.load_dataset(out / "ilbc_practical.nc")
    assert ds.sizes["trial"] == 2 and list(ds["status"].values) == ["ok", "ok"]
    lag = (ds["q_meas"] - ds["q"]).values[:, 10:]
    assert 0.5e-4 < lag[:, :, 2:].std() < 2e-3  # noise and 3 ms of motion, PMA lengths


def test_a_barrier_law_without_a_floor_stops_where_its_measurement_reaches_psi():
    """With 1.5 mm of noise the measured error reaches psi first (measured: t = 3.620 s, the
    true error one sample later); a law that is undefined there stops with its own status."""
    sc = Scenario.paper_1khz().replace(sensor=SensorConfig(position_noise=1.5e-3))
    ctrl = make_controller("ilbc_practical", sc)
    ctrl.bounded_barrier = False  # as if D had no floor
    ds = run_trials(sc, ctrl, trials=1, engine="reference")
    status = str(ds["status"].values[0])
    assert status.startswith("psi reached by the measured error at t=")
    n = int(ds["n_valid"].values[0])
    true = np.linalg.norm((ds["x_ref"] - ds["q"]).values[0, :n], axis=1)
    assert np.all(true < ds["psi"].values[:n])  # the true error was still inside
    measured = np.linalg.norm((ds["x_ref"] - ds["q_meas"]).values[0, n - 1])
    assert measured >= ds["psi"].values[n - 1]
