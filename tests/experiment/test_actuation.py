"""The pneumatic actuator stage (pmarm.actuators, docs/actuation.md): the chamber, the driver,
both trial loops, the controller's limits, and the acceptance runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pmarm import Scenario, metrics, run_trials
from pmarm.actuators import ExtensorMcKibben, PressureController, Stage, chamber
from pmarm.cli import main
from pmarm.control import make_controller
from pmarm.control.base import Memory, RefSample
from pmarm.experiment.reference import build_reference
from pmarm.experiment.scenario import ActuatorConfig, ArmConfig
from pmarm.experiment.simulate import simulate_trial
from pmarm.experiment.trials import make_plant


def pneumatic(**actuator) -> Scenario:
    return Scenario.paper_1khz().replace(T=1.0, rho=0.2, trials=2,
                                         actuator=ActuatorConfig(kind="pma", **actuator))


@pytest.mark.parametrize("tau, slew, p0, cmd", [
    (0.02, math.inf, 0.0, 3e5), (0.02, 2e6, 1e5, 5e5), (0.02, 2e6, 5e5, 4.99e5),
    (0.0, 5e7, 0.0, 1e5), (0.005, 1e8, 6e5, 0.0)])
def test_the_chamber_is_the_exact_rate_limited_lag(tau, slew, p0, cmd):
    dt = 1e-3

    def rhs(t, y):
        if tau == 0:  # at the slew rate until there
            return [math.copysign(slew, cmd - y[0]) if abs(cmd - y[0]) > 1e-3 else 0.0, y[0]]
        return [float(np.clip((cmd - y[0]) / tau, -slew, slew)), y[0]]

    sol = solve_ivp(rhs, (0, dt), [p0, 0.0], rtol=1e-11, atol=1e-6, max_step=dt / 2000)
    p1, mean = chamber(p0, cmd, dt, tau, slew)
    assert p1 == pytest.approx(sol.y[0, -1], rel=1e-7, abs=1e-2)
    assert mean == pytest.approx(sol.y[1, -1] / dt, rel=1e-7, abs=1e-2)
    assert min(p0, cmd) <= p1 <= max(p0, cmd)


def test_the_ideal_actuator_passes_the_command_through():
    st = Stage(None, 10, 2, 5, 1e-3)
    u = np.linspace(-3, 3, 10)
    np.testing.assert_array_equal(st.apply(0, u, u, u), u)
    assert st.records() == {}


def test_without_lag_the_plant_gets_the_force_wherever_the_pma_can_make_it():
    m = ExtensorMcKibben()
    st = Stage(m, 6, 2, 3, 1e-3, tau=0.0)
    q = np.array([0.0, 0.0, 0.17, 0.2, 0.22, 0.26])
    lo, hi = m.force_range(q[2:])
    u = np.array([1.5, -2.0, 20.0, -4.0, 0.5 * hi[2], hi[3] + 10.0])
    out = st.apply(0, u, q, q)
    np.testing.assert_array_equal(out[:2], u[:2])  # the base joints' motors
    np.testing.assert_allclose(out[2:], [20.0, lo[1], 0.5 * hi[2], hi[3]], rtol=1e-12)
    rec = st.records()
    assert rec["saturated"][0] == 2
    np.testing.assert_allclose(rec["p"][0], rec["p_cmd"][0])  # no lag: the command is the pressure


def test_the_driver_inverts_the_lag_it_knows():
    """With tau_model = tau the chamber reaches the pressure the force needs in one step."""
    m = ExtensorMcKibben()
    dt = 1e-3
    st = Stage(m, 4, 0, 50, dt, tau=0.02, tau_model=0.02)
    q = np.full(4, 0.2)
    forces = 30 + 5 * np.sin(np.arange(50)[:, None] * 0.2 + np.arange(4))
    for k in range(50):
        st.apply(k, forces[k], q, q)
    p_need, ok = m.pressure_for(forces, q)
    assert ok.all()
    np.testing.assert_allclose(st.p[1:], p_need[:-1], rtol=1e-9)
    lag = Stage(m, 4, 0, 50, dt, tau=0.02)  # no compensation: a first-order lag behind
    for k in range(50):
        lag.apply(k, forces[k], q, q)
    assert np.abs(lag.p[1:] - p_need[:-1]).max() > 20 * np.abs(st.p[1:] - p_need[:-1]).max()


class _Recording:
    """A plant that records what acts on it."""

    def __init__(self, plant):
        self.plant, self.n, self.applied = plant, plant.n, []

    def reset(self, q0, qd0):
        self.plant.reset(q0, qd0)

    def state(self):
        return self.plant.state()

    def step(self, u, dt):
        self.applied.append(np.array(u))
        self.plant.step(u, dt)


def test_the_plant_gets_the_force_at_the_chambers_mean_pressure_and_true_length():
    sc = pneumatic(slew=5e6, tau=0.03, tau_model=0.02).replace(
        sensor=Scenario().sensor.replace(delay=0.002))
    plant = _Recording(make_plant(sc))
    rec, _ = simulate_trial(plant, make_controller("ilbc_practical", sc), Memory(),
                            build_reference(sc), sc, engine="reference")
    applied = np.array(plant.applied)
    m = sc.actuator.model(sc.arm)
    k = np.arange(len(applied))
    mean = np.array([[chamber(rec.p[i, j], rec.p_cmd[i, j], sc.dt, 0.03, 5e6)[1]
                      for j in range(8)] for i in k])
    np.testing.assert_allclose(applied[:, 2:], m.force(mean, rec.q[k, 2:]), rtol=1e-12)
    np.testing.assert_array_equal(applied[:, :2], rec.u[k, :2])
    p1 = np.array([[chamber(rec.p[i, j], rec.p_cmd[i, j], sc.dt, 0.03, 5e6)[0]
                    for j in range(8)] for i in k])
    np.testing.assert_allclose(rec.p[1:len(k) + 1], p1, rtol=1e-12)
    # the driver converts at the measured (2 ms late) length, inverting a 20 ms lag
    p_des = m.pressure_for(rec.u[k, 2:], rec.q_meas[k, 2:])[0]
    a = 1 - np.exp(-sc.dt / 0.02)
    want = np.clip(rec.p[k] + (p_des - rec.p[k]) / a, 0, m.p_max)
    np.testing.assert_allclose(rec.p_cmd[k[1:]], want[1:], rtol=1e-9, atol=1e-6)


def test_the_driver_takes_a_length_outside_the_model_range_at_its_nearest_end():
    """Past l = b / sqrt(3) the braid's dV/dl changes sign: the driver inverts at the range's
    end instead (no division by zero, no pressure for a pull)."""
    m = ExtensorMcKibben()
    b_neutral = m.thread_length / np.sqrt(3)
    q = np.array([0.10, 0.20, b_neutral, 0.32])
    st = Stage(m, 4, 0, 2, 1e-3, tau=0.0)
    F = np.array([30.0, 30.0, 20.0, -5.0])
    st.apply(0, F, q, np.full(4, 0.2))
    want, ok = m.pressure_for(F, np.clip(q, *m.length_range))
    np.testing.assert_allclose(st.p_cmd[0], want, rtol=1e-12)
    assert st.saturated[0] == np.count_nonzero(~ok) == 1


def test_a_driver_that_assumes_a_much_longer_lag_is_refused():
    base = Scenario.paper_1khz()
    with pytest.raises(ValueError, match=r"actuator.tau_model = 0.02 s is too long .* 1.95 > 1.5"):
        base.replace(actuator=ActuatorConfig(kind="pma", tau=0.01, tau_model=0.02))
    with pytest.raises(ValueError, match="actuator.tau_model"):  # an instant chamber, inverted
        base.replace(actuator=ActuatorConfig(kind="pma", tau=0.0, tau_model=0.02))
    base.replace(actuator=ActuatorConfig(kind="pma", tau=0.015, tau_model=0.02))
    base.replace(actuator=ActuatorConfig(kind="pma", tau=0.01, tau_model=0.02,
                                         compensation="none"))


@pytest.mark.parametrize("kwargs, match", [
    (dict(slew=0.0), "slew must be a number > 0"), (dict(tau=-0.01), "tau must be >= 0"),
    (dict(tau=float("nan")), "tau must be a finite number"),
    (dict(tau_model=-1.0), "tau_model must be >= 0")])
def test_the_stage_checks_its_own_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Stage(ExtensorMcKibben(), 10, 2, 5, 1e-3, **kwargs)


def test_the_rubber_is_slack_at_the_shortest_length_unless_told():
    m = ExtensorMcKibben(rubber_stiffness=500.0)
    assert m.rubber_rest == 0.165 and m.force(0.0, 0.165) == 0.0
    sc = pneumatic(rubber_stiffness=500.0)
    assert sc.actuator.model(sc.arm).rubber_rest == 0.165


def test_the_memory_keeps_the_limits_of_the_samples_the_controller_ran():
    sc = pneumatic().replace(trials=1)
    mem = run_trials(sc, "ilbc_practical").attrs["memory"].arrays
    hi, lo = mem["u_hi"], mem["u_lo"]
    assert np.isfinite(hi[:, 2:]).all()
    np.testing.assert_array_equal(hi[-1], hi[-2])  # no command at the end: the one before
    assert np.isinf(hi[:, :2]).all() and np.isinf(lo[:, :2]).all()   # the motors are not limited
    assert 30 < hi[:-1, 2:].min() and hi[:-1, 2:].max() < 130
    np.testing.assert_array_equal(lo[:-1, 2:], 0.0)


def test_resume_refuses_flags_that_would_change_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["reproduce", "--controllers", "pd", "--trials", "1", "--no-extras", "--out",
                 str(out)]) == 3  # PD diverges on the paper's arm: no trial ok, exit status 3
    capsys.readouterr()
    for flag in (["--actuator", "pma"], ["--plant", "analytic"]):
        assert main(["reproduce", "--resume", str(out), *flag]) == 2
        err = capsys.readouterr().err.strip()
        assert f"do not pass {flag[0]} with it" in err and len(err.splitlines()) == 1


def test_both_engines_give_the_same_pneumatic_trial():
    sc = pneumatic(slew=5e6)
    ref = build_reference(sc)
    recs = []
    for engine in ("reference", "compiled"):
        rec, _ = simulate_trial(make_plant(sc), make_controller("ilbc_practical", sc), Memory(),
                                ref, sc, engine=engine)
        recs.append(rec)
    a, b = recs
    for name in ("q", "u", "p", "p_cmd", "saturated"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_results_hold_pressures_within_the_supply_and_resume_bit_identically(tmp_path):
    sc = pneumatic(slew=5e6, p_max=2e5).replace(trials=3)
    full = run_trials(sc, "ilbc_practical")
    run_trials(sc, "ilbc_practical", trials=1, checkpoint=tmp_path)
    resumed = run_trials(sc, "ilbc_practical", checkpoint=tmp_path, resume=True)
    for name in ("p", "p_cmd", "saturated", "u", "q"):
        np.testing.assert_array_equal(full[name].values, resumed[name].values, err_msg=name)
    assert full["p"].dims == ("trial", "time", "pma") and full.sizes["pma"] == 8
    p = full["p"].values
    assert p.min() >= 0 and p.max() <= 2e5 and full["p_cmd"].values.max() <= 2e5
    # a trial starts with the chambers at the pressure of its first command
    m = sc.actuator.model(sc.arm)
    np.testing.assert_allclose(p[1, 0], m.pressure_for(full["u"].values[1, 0, 2:],
                                                       full["q_meas"].values[1, 0, 2:])[0])
    assert p[1, 0].min() > 1e4
    # the last sample holds the chambers after the last step (no command follows it)
    assert np.abs(p[:, -1] - p[:, -2]).max() < 0.02 * 2e5 and p[:, -1].min() > 0
    m = metrics(full)
    np.testing.assert_array_equal(m["saturated_steps"].values, full["n_saturated"].values)
    assert "saturated_steps" not in metrics(run_trials(sc.replace(actuator=ActuatorConfig()),
                                                       "ilbc_practical", trials=1))


def test_an_extensor_rests_at_its_shortest_unless_told():
    sc = pneumatic()
    assert all(s.l_rest == s.l_min for s in sc.arm_model().sections)
    told = sc.replace(arm=ArmConfig.uniform(2, l_rest=0.2))
    assert all(s.l_rest == 0.2 for s in told.arm_model().sections)
    assert Scenario.paper_1khz().arm_model().sections[0].l_rest == pytest.approx(0.19)


def test_a_reference_the_extensors_cannot_hold_ends_saying_so():
    """Resting at 0.2 m the PMAs would have to pull to reach the reference's 0.1856 m at the end
    of the trial: the memory stays within the PMAs' forces, and the status names the cause."""
    sc = Scenario.paper_1khz().replace(arm=ArmConfig.uniform(2, l_rest=0.2),
                                       actuator=ActuatorConfig(kind="pma"))
    ds = run_trials(sc, "ilbc_practical", trials=2)
    status = str(ds["status"].values[-1])
    assert status.startswith("psi reached") and "could not make the commanded force" in status
    u_ff = ds.attrs["memory"].arrays["u_ff"][:, 2:]
    assert u_ff.min() >= -1e-9  # an extensor pushes; the memory never asks it to pull
    ideal = run_trials(sc.replace(actuator=ActuatorConfig()), "ilbc_practical", trials=2)
    assert ideal.attrs["memory"].arrays["u_ff"][:, 2:].min() < -1.0


def _saturated_step(actuator):
    """ilbc_practical's integrators after 20 samples of an error its PMAs cannot follow."""
    sc = Scenario.paper_1khz()
    ctrl = make_controller("ilbc_practical", sc)
    if actuator:
        ctrl = type(ctrl)(sc.n, sc.practical, n_base=2, actuator=ExtensorMcKibben(p_max=2e3))
    st = ctrl.start(Memory(), 100, 1e-3)
    x1 = np.array([0, 0] + [0.2] * 8)
    ref = RefSample(x1 + np.r_[0, 0, [0.01] * 8], np.zeros(10), np.zeros(10), 0.1, 0.0)
    for k in range(20):
        u, st = ctrl.step(k, k * 1e-3, x1, np.zeros(10), ref, st)
    return u, st


def test_the_integrators_do_not_wind_a_command_the_pma_cannot_make():
    u_free, free = _saturated_step(False)
    u_lim, lim = _saturated_step(True)
    hi = ExtensorMcKibben(p_max=2e3).force(2e3, 0.2)
    assert u_lim[2:].min() > hi  # still commanding beyond p_max ...
    assert np.all(free.dhat[2:] > 0) and np.all(free.w[2:] > 0)
    np.testing.assert_array_equal(lim.dhat[2:], 0.0)  # ... but not winding up
    np.testing.assert_array_equal(lim.w[2:], 0.0)
    np.testing.assert_array_equal(lim.dhat[:2], free.dhat[:2])  # the motors are not limited


def test_the_hardware_step_sends_the_pressures_the_simulation_sends():
    """Replaying a simulated trial's measurements through PressureController.step gives the
    valve commands the trial loop sent."""
    sc = pneumatic()
    ref = build_reference(sc)
    rec, _ = simulate_trial(make_plant(sc), make_controller("ilbc_practical", sc), Memory(), ref,
                            sc, engine="reference")
    hw = PressureController(make_controller("ilbc_practical", sc), sc.actuator.model(sc.arm),
                            sc.n_base, sc.dt, tau_model=sc.actuator.driver_lag())
    st = hw.start(Memory(), len(ref.t), sc.dt)
    psi = sc.barrier.build()(ref.t)
    zero = np.zeros(sc.n)
    for k in range(len(ref.t) - 1):
        cmd, st = hw.step(k, ref.t[k], rec.q_meas[k], rec.qd_meas[k],
                          RefSample(rec.x_ref[k], rec.x_ref_d[k], zero, psi[k], 0.0), st,
                          p=rec.p[k])
        np.testing.assert_array_equal(cmd.pressure, rec.p_cmd[k])
        np.testing.assert_array_equal(cmd.torque, rec.u[k, :2])
    with pytest.raises(ValueError, match="p must be the chambers' measured pressures"):
        hw.step(0, 0.0, rec.q_meas[0], rec.qd_meas[0],
                RefSample(rec.x_ref[0], rec.x_ref_d[0], zero, psi[0], 0.0), st)


@pytest.mark.parametrize("text, match", [
    ("[actuator]\nkind = 'pma'\np_max = 0", "actuator.p_max must be a finite number > 0, got 0"),
    ("[actuator]\nkind = 'pma'\np_max = -1e5", "actuator.p_max must be a finite number > 0"),
    ("[actuator]\nkind = 'pma'\ntau = -0.01", "actuator.tau must be a finite number >= 0"),
    ("[actuator]\nkind = 'pma'\ntau = nan", "actuator.tau must be a finite number >= 0, got nan"),
    ("[actuator]\nkind = 'pma'\nturns = inf", "actuator.turns must be a finite number"),
    ("[actuator]\nkind = 'pma'\nthread_length = 0.4", "actuator.thread_length must be > sqrt"),
    ("[actuator]\nkind = 'hydraulic'", "actuator.kind must be one of 'ideal', 'pma'"),
])
def test_bad_actuator_settings_are_one_line_errors_with_status_2(tmp_path, capsys, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["run", "--scenario", str(path), "--trials", "1", "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert match.split(" got")[0] in err


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_learning_through_pneumatic_actuators(plant):
    """The acceptance case: the paper's scenario at 1 kHz, extensor PMAs through a 20 ms
    chamber, default settings, 21 trials (docs/actuation.md).

    On MuJoCo the same acceptance over 11 trials: measured, the RMS and the peak are 42x lower
    at trial 11 (154x and 140x at trial 21, shrinking every trial), so 11 trials keep a margin
    of 4x on the 10x; the pressures' bounds hold in every sample of every trial either way."""
    sc = Scenario.paper_1khz().replace(plant=plant, actuator=ActuatorConfig(kind="pma"))
    assert sc.actuator.tau == 0.02
    trials = 21 if plant == "analytic" else 11
    ds = run_trials(sc, "ilbc_practical", trials=trials)
    m = metrics(ds)
    assert ds.sizes["trial"] == trials and all(s == "ok" for s in ds["status"].values)
    assert int(m["psi_violations"].sum()) == 0
    assert float(m["rms_s1_pma"][0] / m["rms_s1_pma"][-1]) >= 10
    assert float(m["max_s1_pma"][0] / m["max_s1_pma"][-1]) >= 10
    p = ds["p"].where(ds["valid"]).values
    assert np.nanmin(p) >= 0 and np.nanmax(p) <= sc.actuator.p_max
    assert ds["p_cmd"].values.min() >= 0 and ds["p_cmd"].values.max() <= sc.actuator.p_max
