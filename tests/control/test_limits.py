"""``ilbc_practical`` under a force limit it is told (``actuator.force_limit`` of the ideal
actuator, docs/learning.md): the learned feedforward stays inside the limit instead of winding
up trial after trial, and the integrators stop where the command is past it."""

import numpy as np
import pytest

from pmarm.control import make_controller
from pmarm.control.practical import PracticalILBC
from pmarm.experiment import Scenario, learning_summary, run_trials

#: the peak |u| on the PMAs of the converged law on Scenario.paper_1khz() without a limit
PEAK = 14.9


def _limited(fraction: float) -> Scenario:
    sc = Scenario.paper_1khz()
    return sc.replace(actuator=sc.actuator.replace(
        force_limit=(np.inf, np.inf) + (fraction * PEAK,) * 8))


def test_the_controller_is_told_the_limit():
    ctrl = make_controller("ilbc_practical", _limited(0.8))
    assert isinstance(ctrl, PracticalILBC)
    np.testing.assert_array_equal(ctrl.limit, [np.inf, np.inf] + [0.8 * PEAK] * 8)
    assert make_controller("ilbc_practical", Scenario.paper_1khz()).limit is None
    sc = Scenario.paper_1khz()
    for bad in ((1.0, 2.0), (-1.0,) * 10, (float("nan"),) * 10):
        with pytest.raises(ValueError, match="limit must be 10 numbers > 0"):
            PracticalILBC(sc.n, sc.practical, limit=bad)


@pytest.mark.parametrize("fraction", [0.8, 0.6])
def test_no_windup_under_a_told_force_limit(fraction):
    """Measured (21 trials): at 80 % max |u| 13.6 -> 16.6 N and the error 7.05 -> 5.57 mm, no
    trial aborted; at 60 % 19.1 -> 19.8 N and 11.70 -> 11.44 mm, trial 14 ending at psi (the
    arm cannot follow the reference inside psi with 60 % of the force it needs). Not told, the
    same limit lets the feedforward grow to 86.3 N by trial 21 at 80 % without the safeguard's
    growth rule (the next test), and at 60 % every trial ends at psi."""
    sc = _limited(fraction)
    ds = run_trials(sc, "ilbc_practical", trials=21)
    s = learning_summary(ds, (0, 10, 20))
    u = s["u"]
    assert u[20] <= 1.5 * u[0], u  # no windup
    assert s["e"][20] <= 1.1 * s["e"][0], s["e"]  # the error no worse than trial 1's
    assert (ds["n_saturated"].values > 0).all()  # the limit binds in every trial
    if fraction == 0.8:
        assert s["aborted"] == [] and s["psi_samples"] == 0
    else:
        assert len(s["aborted"]) <= 1


def test_a_plant_that_clips_silently_stops_the_feedforward_growing():
    """The same 80 % limit, the controller not told (a plant that saturates on its own): the
    safeguard rejects a trial that needed more than ``growth`` (1.1) times the best trial's peak
    input for no smaller error, so the feedforward stops growing. Measured: max |u| 14.3 -> 19.7
    N over 21 trials (86.3 N without the rule, ``growth = inf``), the error 7.05 -> 5.58 mm."""
    sc = _limited(0.8)
    for growth, grows in ((1.1, False), (np.inf, True)):
        cfg = sc.practical.replace(growth=growth)
        ds = run_trials(sc.replace(practical=cfg), PracticalILBC(sc.n, cfg, n_base=2), trials=21)
        s = learning_summary(ds, (0, 10, 20))
        assert bool(s["u"][20] > 3 * s["u"][0]) is grows, (growth, s["u"])
        if not grows:
            assert s["e"][20] <= 1.1 * s["e"][0] and s["aborted"] == []
            assert any("for no smaller error" in str(v) for v in ds["learning"].values)


# (ilc_norm_optimal at 60 %: 8 trials, its slowest case; a memory that winds up grows by then)
@pytest.mark.parametrize("name, fraction, trials", [
    ("ilc_pd", 0.8, 21), ("ilc_norm_optimal", 0.8, 21), ("ilc_gradient", 0.8, 21),
    ("ilc_pd", 0.6, 21), ("ilc_norm_optimal", 0.6, 8)])
def test_the_ilc_family_stays_inside_a_told_limit(name, fraction, trials):
    """The family applies its feedforward inside the limit, keeps its memory there and commands
    no more than the limit (a command past it acts as the limit would). Measured (21 trials):
    at 80 % max |u| of ilc_pd and ilc_norm_optimal 1.05x trial 1's, the error 4.44 -> 0.87 and
    0.83 mm; at 60 % 1.00x, 4.86 -> 3.74 mm (ilc_pd). Without the clip on the command: 24.2 N
    (2x) by trial 21; without the clip on the memory: 94.5 and 267.1 N, still growing."""
    sc = _limited(fraction)
    ds = run_trials(sc, name, trials=trials)
    last = trials - 1
    s = learning_summary(ds, (0, 5, last))
    u = s["u"]
    limit = np.asarray(sc.actuator.force_limit)[2:].max()
    assert u[last] <= 1.5 * u[0] and u.max() <= limit + 1e-9, u  # no windup, inside the limit
    assert s["aborted"] == [] and s["e"][last] <= 1.1 * s["e"][0]
    memory = ds.attrs["memory"].arrays["u_ff"]  # nor does what it learned wind up
    assert np.abs(memory).max() <= limit + 1e-12
    assert int(ds["n_saturated"].sum()) == 0  # it never asks for more than the limit


def _starved():
    """The realistic arm with its supply at 60 % of the highest chamber pressure its converged
    run reaches (355 kPa): the reference needs up to 45 N where the PMAs make 31 N
    (pmarm.experiment.feasibility), so no controller follows it inside psi."""
    sc = Scenario.named("realistic")
    return sc.replace(actuator=sc.actuator.replace(p_max=213e3))


@pytest.mark.parametrize("name, trials", [("ilbc_practical", 21), ("ilc_pd", 21),
                                          ("ilc_norm_optimal", 8)])
def test_no_windup_when_the_supply_is_short(name, trials):
    """Measured (21 trials): ilbc_practical max |u| 1.01x trial 1's, the RMS error 7.27 -> 6.86
    mm, every trial ending at psi from trial 1 on (the arm cannot follow, learning or not);
    ilc_pd 1.13x, 15.6 -> 5.2 mm, ilc_norm_optimal 1.15x, 15.6 -> 5.2 mm, no trial diverged."""
    from pmarm import metrics

    ds = run_trials(_starved(), name, trials=trials)
    m = metrics(ds)
    u, rms = m["max_u_pma"].values, m["rms_s1_pma"].values
    assert u[-1] <= 1.5 * u[0], u
    assert rms[-1] <= 1.1 * rms[0], rms
    A = ds.attrs["memory"].arrays  # the feedforward within what the PMAs make at p_max, on
    assert np.all(A["u_ff"] <= A["u_hi"] + 1e-12)  # every sample some trial's controller ran at
    assert np.isfinite(A["u_hi"][:1000, 2:]).all()
    if name == "ilbc_practical":
        assert str(ds["status"].values[0]).startswith("psi reached")  # before any learning
    else:
        assert list(ds["status"].values) == ["ok"] * trials
