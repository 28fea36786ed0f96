"""The compiled trial loop against the readable Python loop (the reference)."""

import numpy as np
import pytest

from pmarm.control import CONTROLLERS, Memory, make_controller
from pmarm.experiment import Scenario, run_trials
from pmarm.experiment.reference import build_reference
from pmarm.experiment.simulate import simulate_trial
from pmarm.experiment.trials import make_plant


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    fin = np.isfinite(b)
    assert np.array_equal(np.isfinite(a), fin)
    scale = max(np.abs(b[fin]).max(), 1e-300)
    return float(np.abs(a[fin] - b[fin]).max() / scale)


@pytest.mark.parametrize("name", sorted(n for n, (cls, _) in CONTROLLERS.items()
                                         if hasattr(cls, "kernel")))  # computed_torque: Python only
def test_compiled_matches_reference_on_the_paper_scenario(name):
    """Two full 5 s trials of the paper scenario (the second one uses what the first learned):
    q, qd, u, x_ref and the barrier's record bit for bit (both loops run the same compiled law,
    guards, stages, plant kernel and log_barrier), the learned memory to <= 1e-9 relative."""
    sc = Scenario.paper()
    a = run_trials(sc, name, trials=2, engine="compiled")
    b = run_trials(sc, name, trials=2, engine="reference")
    assert list(a.status.values) == list(b.status.values)
    assert np.array_equal(a.valid.values, b.valid.values)
    for var in ("q", "qd", "u", "x_ref", "blf"):
        assert np.array_equal(a[var].values, b[var].values, equal_nan=True), var
    for key, arr in b.attrs["memory"].arrays.items():
        assert _rel(a.attrs["memory"].arrays[key], arr) <= 1e-9, key


@pytest.mark.parametrize("sections, base", [(1, "scara"), (3, "scara"), (1, "fixed"),
                                           (3, "fixed")])
def test_compiled_matches_reference_on_other_arms(sections, base):
    sc = Scenario.paper().with_sections(sections).replace(T=1.0, trials=2)
    sc = sc.replace(base=sc.base.replace(kind=base))
    for name in ("ilbc", "ilbc_practical"):
        a = run_trials(sc, name, engine="compiled")
        b = run_trials(sc, name, engine="reference")
        assert list(a.status.values) == list(b.status.values)
        assert _rel(a.u.values, b.u.values) <= 1e-9


def test_compiled_reports_every_guard_like_the_reference():
    base = Scenario.paper().replace(T=1.0)
    cases = [
        (base.replace(u_max=1.0), "ilbc", "input beyond u_max"),
        (base, "pd", "diverged"),
        (base.replace(ilbc=base.ilbc.replace(k1=0.5, k2=0.5, k3=0.0, varsigma=0.0),
                      disturbance=base.disturbance.replace(offset=30.0)), "ilbc", "psi reached"),
    ]
    for sc, name, start in cases:
        a = run_trials(sc, name, trials=1, engine="compiled")
        b = run_trials(sc, name, trials=1, engine="reference")
        assert str(a.status.values[0]).startswith(start), a.status.values[0]
        assert a.status.values[0] == b.status.values[0]
        assert np.array_equal(a.valid.values, b.valid.values)
        assert _rel(a.u.values, b.u.values) <= 1e-9


def test_compiled_reports_a_blow_up_like_the_reference():
    """Absurd gains with the guards opened wide: both loops end the trial the same way."""
    sc = Scenario.paper().replace(T=1.0, u_max=1e300, divergence_bound=1e300)
    sc = sc.replace(pd=sc.pd.replace(P=(1e9,) * sc.n, D=(0.0,) * sc.n))
    a = run_trials(sc, "pd", trials=1, engine="compiled")
    b = run_trials(sc, "pd", trials=1, engine="reference")
    assert a.status.values[0] == b.status.values[0]
    assert str(a.status.values[0]).startswith(("non-finite", "plant failed")), a.status.values[0]


def test_engine_argument_is_checked():
    sc = Scenario.paper().replace(T=0.6)
    with pytest.raises(ValueError, match="engine must be one of"):
        run_trials(sc, "pd", trials=1, engine="fast")

    class Custom:
        name, uses_barrier = "custom", False

        def start(self, memory, n_samples, dt):
            return None

        def step(self, k, t, x1, x2, ref, state):
            return np.zeros(sc.n), state

        def finish(self, memory, state):
            return memory

    with pytest.raises(ValueError, match="has no kernel"):
        run_trials(sc, Custom(), trials=1, engine="compiled")
    ds = run_trials(sc, Custom(), trials=1)  # auto falls back to the Python loop
    assert ds.status.values[0] in ("ok",) or ds.status.values[0].startswith(("diverged", "input"))


def test_compiled_leaves_the_plant_where_the_trial_ended():
    sc = Scenario.paper().replace(T=0.6)
    ref = build_reference(sc)
    for engine in ("compiled", "reference"):
        plant = make_plant(sc)
        rec, _ = simulate_trial(plant, make_controller("ilbc", sc), Memory(), ref, sc, engine=engine)
        q, qd = plant.state()
        if engine == "compiled":
            q_c, t_c = q, plant.time
        else:
            assert np.array_equal(q, q_c) and plant.time == pytest.approx(t_c)


def test_the_contact_loop_runs_compiled_and_matches_the_reference_bit_for_bit():
    """The outer loop on the measured contact force runs in the compiled loop too (the same
    online_sample and contact_force_at as the Python loop): two trials on the analytic floor
    give the same samples, references, force and x_r bit for bit in both loops."""
    from pmarm.experiment import _compiled

    sc = Scenario.contact_analytic().replace(trials=2, T=2.0)
    assert _compiled.supports(make_plant(sc), make_controller("ilbc_practical", sc), sc) is None
    a = run_trials(sc, "ilbc_practical", engine="compiled")
    b = run_trials(sc, "ilbc_practical", engine="reference")
    assert list(a.status.values) == list(b.status.values) == ["ok", "ok"]
    for var in ("q", "qd", "u", "x_ref", "x_ref_d", "blf", "F_measured", "x_r_measured"):
        assert np.array_equal(a[var].values, b[var].values, equal_nan=True), var
    assert np.abs(a["F_measured"].values).max() > 0  # the tip met the floor
