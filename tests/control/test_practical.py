"""ILBC with learning between trials at 1 kHz (docs/learning.md)."""

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.control.base import Memory
from pmarm.control.practical import S1, S2, PracticalILBC, elongation
from pmarm.experiment.scenario import ArmConfig, BaseConfig


@pytest.fixture(scope="module")
def nominal():
    return run_trials(Scenario.paper_1khz(), "ilbc_practical", trials=21)


def test_preset_is_the_paper_at_1khz():
    sc = Scenario.paper_1khz()
    assert sc.dt == 1e-3 and sc.dt / sc.physics_dt == 2 and sc.trials >= 30
    assert sc.ilbc == Scenario.paper().ilbc and sc.reference == Scenario.paper().reference


def test_no_sample_reaches_psi_in_any_trial(nominal):
    s1 = (nominal["x_ref"] - nominal["q"]).values
    assert np.all(np.linalg.norm(s1, axis=-1) < nominal["psi"].values)
    assert list(nominal["status"].values) == ["ok"] * 21


def test_error_at_trial_20_is_forty_times_lower(nominal):
    m = metrics(nominal)["max_s1_pma"].values
    assert m[0] / m[20] >= 40.0


def max_input(m):
    return np.maximum(m["max_u_pma"].values, m["max_u_scara"].values)


def test_input_settles_without_windup(nominal):
    """max|u| climbs to what the arm needs and stays there: no trial exceeds the last one's by
    more than 2%, and the last five agree within 1% (measured: trial 2 applies 88% of the
    converged 15.5 N, trials 17-21 15.48-15.52 N)."""
    u = max_input(metrics(nominal))
    assert np.all(np.isfinite(u))
    assert np.all(u[1:] <= 1.02 * u[-1])
    assert np.ptp(u[-5:]) <= 0.01 * u[-1]


def test_the_elongation_term_carries_the_learning_past_the_feedback(nominal):
    """The measured reason for the elongation term: it moves the force the PMAs' stretch needs
    into the memory, where learning from s2 and the folded feedback alone stalls (trial 6:
    0.53 mm against 2.70 mm without it)."""
    sc = Scenario.paper_1khz()
    ds = run_trials(sc.replace(practical=sc.practical.replace(stiffness="fixed", k_axial=0.0)),
                    "ilbc_practical", trials=6)
    with_term = metrics(nominal)["max_s1_pma"].values[5]
    without = metrics(ds)["max_s1_pma"].values[5]
    assert with_term < 0.4 * without


def test_learning_gain_must_stay_below_twice_k2():
    sc = Scenario.paper_1khz()
    with pytest.raises(ValueError, match=r"L\[2\] must be < 2\*k2 = 10, got 10"):
        sc.replace(practical=sc.practical.replace(L=(2.0, 2.0) + (10.0,) * 8))
    with pytest.raises(ValueError, match=r"beta must be < 2, got 2: .* 1 - beta per trial"):
        sc.replace(practical=sc.practical.replace(beta=2.0))
    with pytest.raises(ValueError, match="f_learn must be below the Nyquist frequency"):
        sc.replace(practical=sc.practical.replace(f_learn=600.0))


def test_settings_are_checked_on_their_own_terms_never_against_the_plant():
    """A controller setting is validated against other controller settings only: a fixed
    stiffness far from ``analytic.pma_stiffness`` loads, on either plant."""
    sc = Scenario.paper_1khz()
    stiff = sc.practical.replace(stiffness="fixed", k_axial=5000.0)
    assert sc.replace(analytic=sc.analytic.replace(pma_stiffness=10.0),
                      practical=stiff).practical.k_axial == 5000.0
    assert sc.replace(plant="mujoco", practical=stiff).plant == "mujoco"
    for change, message in (
            ({"k_axial": -1.0}, "k_axial must be a finite number >= 0, got -1.0"),
            ({"k_bounds": (500.0, 100.0)}, r"k_bounds must be \[low, high\] with low < high"),
            ({"k_bounds": (-1.0, 100.0)}, r"k_bounds\[0\] must be a finite number >= 0"),
            ({"worse": 1.0}, "worse must be > 1"),
            ({"shrink": 1.0}, r"shrink must be in \(0, 1\)"),
            ({"shrink": 0.0}, "shrink must be a finite number > 0"),
            ({"excitation": 0.0}, "excitation must be a finite number > 0"),
            ({"k_axial": 1e9}, r"k_axial \(the first guess of the identified stiffness\) must lie "
                               r"in k_bounds = \[0.0, 100000.0\] N/m, got 1e\+09"),
            ({"regrow": -1}, "regrow must be a whole number >= 0"),
            ({"stiffness": "guess"}, "stiffness must be one of 'identify', 'fixed'")):
        with pytest.raises(ValueError, match=message):
            sc.replace(practical=sc.practical.replace(**change))


def test_elongation_is_the_mean_of_each_sections_pmas():
    s1 = np.array([[0.3, -0.2, 1.0, 2.0, 3.0, 6.0, 1.0, -1.0, 1.0, -1.0]])
    np.testing.assert_allclose(elongation(s1), [[0, 0, 3, 3, 3, 3, 0, 0, 0, 0]])
    assert elongation(np.ones((5, 7, 14))).shape == (5, 7, 14)


def test_update_learns_elongation_not_bending():
    """With only s1 recorded, the update is ``k_axial E s1`` (low-passed): a section's uniform
    stretch error is learned at k_axial, a bending error (zero mean per section) not at all."""
    sc = Scenario.paper_1khz()
    ctl = PracticalILBC(sc.n, sc.practical.replace(stiffness="fixed", k_axial=500.0))
    for pattern, expect in (([1.0] * 4 + [0.0] * 4, [500.0] * 4 + [0.0] * 4),
                            ([1.0, -1.0, 1.0, -1.0, 2.0, 0.0, -2.0, 0.0], [0.0] * 8)):
        st = ctl.start(Memory({}, 0), 1001, 1e-3)
        st.rec[S1] = np.r_[0.0, 0.0, pattern] * 1e-3
        st.steps = 1000
        u_ff = ctl.finish(Memory({}, 0), st).arrays["u_ff"]
        np.testing.assert_allclose(u_ff[100:-100], np.tile(np.r_[0.0, 0.0, expect], (801, 1)) * 1e-3,
                                   atol=1e-9)


def test_channels_must_be_scara_plus_four_per_section():
    with pytest.raises(ValueError, match="n must be 2 base joints \\+ 4 PMAs per section"):
        PracticalILBC(7, Scenario.paper_1khz().practical)


def test_an_aborted_trial_teaches_nothing():
    sc = Scenario.paper_1khz().replace(T=1.0, u_max=2.0)  # the guard fires early
    ds = run_trials(sc, "ilbc_practical", trials=2)
    assert all(str(s).startswith("input beyond u_max") for s in ds["status"].values)
    np.testing.assert_array_equal(ds["q"].values[0], ds["q"].values[1])
    assert not np.any(ds.attrs["memory"].arrays["u_ff"])
    assert list(ds["learning"].values) == ["kept the memory: the trial ended early"] * 2


def _trial_state(ctl, memory, error, steps=1000, n_samples=1001):
    """A finished trial's controller state with a recorded s1 pattern scaled by ``error``."""
    st = ctl.start(memory, n_samples, 1e-3)
    t = np.arange(n_samples)[:, None] * 1e-3
    st.rec[S1] = error * np.sin(2 * t + np.arange(ctl.n)) * np.r_[0.1, 0.1, [1.0] * (ctl.n - 2)]
    st.rec[S2] = 3 * st.rec[S1]
    st.steps = steps
    return st


def test_safeguard_reverts_to_the_best_memory_with_a_smaller_step():
    """The rule, sample by sample: a trial 1.5x worse than the best, or one that ended early,
    is rejected; the next feedforward is the best trial's plus the step-scaled update that
    trial taught, the step halving each time; a better trial becomes the new best."""
    sc = Scenario.paper_1khz()
    ctl = PracticalILBC(sc.n, sc.practical)
    m0 = ctl.finish(Memory(), _trial_state(ctl, Memory(), 1e-2))
    assert m0.info["learning"] == "learned" and float(m0.info["learning_step"]) == 1.0
    taught = m0.arrays["u_ff"]  # trial 1 ran u_ff = 0, so this is its whole update
    assert np.abs(taught).max() > 0.1
    m1 = ctl.finish(m0, _trial_state(ctl, m0, 1.6e-2))  # 1.6x the best trial's peak
    assert m1.info["learning"].startswith("reverted to trial 1: peak ||s1|| 1.60x")
    assert float(m1.info["learning_step"]) == 0.5
    np.testing.assert_allclose(m1.arrays["u_ff"], 0.5 * taught, rtol=0, atol=1e-12)
    m2 = ctl.finish(m1, _trial_state(ctl, m1, 1e-2, steps=300))  # ended early
    assert m2.info["learning"] == "reverted to trial 1: the trial ended early"
    np.testing.assert_allclose(m2.arrays["u_ff"], 0.25 * taught, rtol=0, atol=1e-12)
    m3 = ctl.finish(m2, _trial_state(ctl, m2, 1.4e-2))  # worse, but within 1.5x: learned
    assert m3.info["learning"] == "learned" and float(m3.info["learning_step"]) == 0.25
    assert int(m3.arrays["best_trial"]) == 0  # its position (the messages number it from 1)
    m4 = ctl.finish(m3, _trial_state(ctl, m3, 0.5e-2))  # better: the new best
    assert int(m4.arrays["best_trial"]) == 4 and float(m4.info["learning_step"]) == 0.25
    off = PracticalILBC(sc.n, sc.practical.replace(safeguard=False))
    m1_off = off.finish(m0, _trial_state(off, m0, 1.6e-2))
    assert m1_off.info["learning"] == "learned" and float(m1_off.info["learning_step"]) == 1.0


@pytest.fixture(scope="module")
def wrong_fixed_stiffness():
    """A given stiffness 20x the plant's (1000 N/m on 50 N/m PMAs): the elongation update
    overshoots, and each trial's error grows until trial 16 reaches psi (measured: 3.0 mm at
    trial 1)."""
    sc = Scenario.paper_1khz()
    return sc.replace(analytic=sc.analytic.replace(pma_stiffness=50.0),
                      practical=sc.practical.replace(stiffness="fixed", k_axial=1000.0))


def test_without_the_safeguard_a_failing_trial_repeats(wrong_fixed_stiffness):
    """The failure the safeguard exists for: once a trial reaches psi the memory stays as it
    was, so every later trial fails the same way."""
    sc = wrong_fixed_stiffness
    ds = run_trials(sc.replace(practical=sc.practical.replace(safeguard=False)),
                    "ilbc_practical", trials=21)
    status = list(ds["status"].values)
    first = next(k for k, s in enumerate(status) if s != "ok")  # measured: position 15, trial 16
    assert first >= 3
    assert all(s.startswith("psi reached") for s in status[first:])
    assert len(set(status[first:])) == 1 and len(status) - first >= 3


def test_with_the_safeguard_the_same_plant_converges(wrong_fixed_stiffness):
    """The worse trial is rejected, the next one differs (the best memory at half the step),
    and learning goes on: >= 10x by trial 21, no trial aborted, no sample at psi."""
    ds = run_trials(wrong_fixed_stiffness, "ilbc_practical", trials=21)
    assert list(ds["status"].values) == ["ok"] * 21
    learning = list(ds["learning"].values)
    assert learning[0] == "learned" and learning[1].startswith("reverted to trial 1")
    assert float(ds["learning_step"][0]) == 1.0 and float(ds["learning_step"][1]) == 0.5
    assert not np.array_equal(ds["u"].values[2], ds["u"].values[1])
    m = metrics(ds)
    assert int(m["psi_violations"].sum()) == 0
    assert m["max_s1_pma"].values[0] / m["max_s1_pma"].values[20] >= 10.0


def test_a_first_guess_ten_times_too_high_is_caught_and_corrected():
    """Identification seeded with 5000 N/m on the nominal 500 N/m plant: trial 2 overshoots
    and is rejected; the pair (1, 2) already gives the true stiffness, which the reverted
    update uses, and the run converges."""
    sc = Scenario.paper_1khz()
    ds = run_trials(sc.replace(practical=sc.practical.replace(k_axial=5000.0)),
                    "ilbc_practical", trials=21)
    assert list(ds["status"].values) == ["ok"] * 21
    assert list(ds["k_axial_source"].values[:2]) == ["given", "pairs"]
    np.testing.assert_allclose(ds["k_axial"].values[0], 5000.0)
    np.testing.assert_allclose(ds["k_axial"].values[1:], 500.0, rtol=0.02)
    assert ds["learning"].values[1].startswith("reverted to trial 1")
    assert not np.array_equal(ds["u"].values[2], ds["u"].values[1])
    m = metrics(ds)
    assert int(m["psi_violations"].sum()) == 0
    assert m["max_s1_pma"].values[0] / m["max_s1_pma"].values[20] >= 10.0


def test_learning_record_is_saved_and_a_resumed_run_is_identical(tmp_path):
    """The per-trial learning variables survive netCDF and a checkpoint resume bit for bit."""
    from pmarm import load, save

    sc = Scenario.paper_1khz().replace(T=1.0)
    full = run_trials(sc, "ilbc_practical", trials=4)
    run_trials(sc, "ilbc_practical", trials=2, checkpoint=tmp_path / "ck")
    resumed = run_trials(sc, "ilbc_practical", trials=4, checkpoint=tmp_path / "ck", resume=True)
    for name in ("q", "u", "k_axial", "learning_step", "peak_s1"):
        np.testing.assert_array_equal(resumed[name].values, full[name].values, err_msg=name)
    assert list(resumed["learning"].values) == list(full["learning"].values)
    assert full["k_axial"].attrs["units"] == "N/m"
    assert list(full["section"].values) == [1, 2]
    save(full, tmp_path / "p.nc")
    back = load(tmp_path / "p.nc")
    np.testing.assert_array_equal(back["k_axial"].values, full["k_axial"].values)
    assert list(back["learning"].values) == list(full["learning"].values)
    assert [s.split(" (")[0] for s in back["k_axial_source"].values] == ["trial"] + ["pairs"] * 3
    assert list(back["k_axial_source"].values) == list(full["k_axial_source"].values)


class _FailsOnItsLastStep:
    """The analytic plant behind the protocol, failing on the last step of every trial."""

    def __init__(self, sc):
        from pmarm.experiment import make_plant

        self.plant, self.last, self.n = make_plant(sc), sc.n_steps, sc.n

    def reset(self, q0, qd0):
        self.plant.reset(q0, qd0)
        self.k = 0

    def step(self, u, dt):
        self.k += 1
        if self.k == self.last:
            raise RuntimeError("valve fault")
        self.plant.step(u, dt)

    def state(self):
        return self.plant.state()


def test_a_trial_that_fails_on_its_last_step_is_not_complete():
    """Completeness is the trial's status, not the number of steps the controller took: the
    stiffness fit does not take the trial, and with no complete trial to go back to the update
    is made from the part that ran."""
    sc = Scenario.paper_1khz().replace(T=1.0)
    ds = run_trials(sc, "ilbc_practical", plant=_FailsOnItsLastStep(sc), trials=2)
    assert all(s.startswith("plant failed at t=0.9990 s: valve fault") for s in ds["status"].values)
    assert list(ds["learning"].values) == [
        "learned from t < 1.0000 s: the trial ended early"] * 2
    assert list(ds["k_axial_source"].values) == ["kept"] * 2
    assert list(ds["learning_step"].values) == [1.0, 1.0]
    assert np.any(ds.attrs["memory"].arrays["u_ff"])
    off = sc.replace(practical=sc.practical.replace(safeguard=False))
    ds = run_trials(off, "ilbc_practical", plant=_FailsOnItsLastStep(off), trials=2)
    assert list(ds["learning"].values) == ["kept the memory: the trial ended early"] * 2
    assert not np.any(ds.attrs["memory"].arrays["u_ff"])


def test_a_first_trial_that_fails_is_learned_from_up_to_its_end():
    """A thin four-section arm (d = 20 mm) under the pushing tip, with one damping gain of
    1000 N s/m on every PMA (its geometric default is 6449 to 623), reaches psi in trial 1
    (measured: t = 3.529 s); with nothing to go back to, learning from the part that ran lets
    trial 3 complete (keeping the memory instead repeats trial 1's failure in every trial)."""
    sc = Scenario.paper_1khz().replace(arm=ArmConfig.uniform(4, d=0.02, l_min=0.15, l_max=0.25),
                                       base=BaseConfig(kind="fixed"))
    sc = sc.replace(practical=sc.practical.replace(damping=(1000.0,) * 16))
    ds = run_trials(sc, "ilbc_practical", trials=5)
    status, learning = list(ds["status"].values), list(ds["learning"].values)
    assert status[0].startswith("psi reached at t=3.5290 s")
    assert learning[0] == "learned from t < 3.5290 s: the trial ended early"
    assert status[4] == "ok"
    assert len(set(status)) > 1


def test_a_fixed_stiffness_is_the_configured_one_whatever_the_memory():
    sc = Scenario.paper_1khz().replace(T=1.0)
    learned = run_trials(sc, "ilbc_practical", trials=2).attrs["memory"]
    assert learned.arrays["k_axial"][0] > 100.0  # identified
    fixed = sc.replace(practical=sc.practical.replace(stiffness="fixed", k_axial=123.0))
    ds = run_trials(fixed, "ilbc_practical", trials=1, memory=learned)
    np.testing.assert_array_equal(ds["k_axial"].values, [[123.0, 123.0]])
    assert list(ds["k_axial_source"].values) == ["fixed"]


def test_review_rejects_shrinks_and_regrows_by_its_rule():
    from pmarm.control.safeguard import review

    rule = {"worse": 1.5, "shrink": 0.5, "regrow": 0}
    ok = review(complete=True, peak=1.4, best_peak=1.0, step=1.0, accepted_run=0, **rule)
    assert ok == ("", 1.0, 1)
    bad = review(complete=True, peak=1.6, best_peak=1.0, step=1.0, accepted_run=4, **rule)
    assert bad.why == "peak ||s1|| 1.60x the best trial's" and bad.step == 0.5
    assert bad.accepted_run == 0
    early = review(complete=False, peak=0.1, best_peak=1.0, step=0.5, accepted_run=0, **rule)
    assert early.why == "the trial ended early" and early.step == 0.25
    first = review(complete=False, peak=0.1, best_peak=None, step=1.0, accepted_run=0, **rule)
    assert first.why == "the trial ended early" and first.step == 1.0  # nothing to go back to
    grow = {"worse": 1.5, "shrink": 0.5, "regrow": 3}
    steps = []
    run, step = 0, 0.25
    for _ in range(7):
        r = review(complete=True, peak=1.0, best_peak=1.0, step=step, accepted_run=run, **grow)
        step, run = r.step, r.accepted_run
        steps.append(step)
    assert steps == [0.25, 0.25, 0.5, 0.5, 0.5, 1.0, 1.0]
    off = review(complete=True, peak=9.0, best_peak=1.0, step=1.0, accepted_run=0,
                 enabled=False, **rule)
    assert off == ("", 1.0, 1)
    # more input for no smaller error: rejected; with a smaller error, or within growth: not
    more = review(complete=True, peak=1.0, best_peak=1.0, step=1.0, accepted_run=2,
                  input_ratio=1.2, growth=1.1, **rule)
    assert more.why.startswith("max |u| 1.20x the best trial's for no smaller error")
    assert more.step == 0.5
    for peak, ratio in ((0.99, 1.2), (1.2, 1.05)):
        assert review(complete=True, peak=peak, best_peak=1.0, step=1.0, accepted_run=0,
                      input_ratio=ratio, growth=1.1, **rule).why == "", (peak, ratio)


def test_before_any_complete_trial_a_shorter_trial_goes_back_to_the_longest():
    """With a third of the PMAs' damping and the measurement 3 ms late and noisy, trial 1 ends
    at psi (t = 4.848 s) and trial 2, learned from it, sooner (2.649 s): trial 3 starts again
    from trial 1's update at half the step (learning from each shorter trial ran away to
    0.1 m by trial 6). The bending damping is the earlier, stiffer 19.7 (R_i / d_i)^1.5 N s/m,
    under which this plant fails so (the default 13.8 holds it: no trial ends early)."""
    from pmarm.control.levers import levers
    from pmarm.experiment import robustness_family
    from pmarm.experiment.scenario import SensorConfig

    sc = robustness_family(mujoco=False)["PMA damping x0.3"]
    stiff = (0.0, 0.0) + tuple(19.7 * v for v in levers(sc.arm) for _ in range(4))
    sc = sc.replace(sensor=SensorConfig(delay=0.003, position_noise=1e-4,
                                        velocity="differentiated"),
                    practical=sc.practical.replace(damping=stiff))
    ds = run_trials(sc, "ilbc_practical", trials=3)
    learning = list(ds["learning"].values)
    assert learning[0].startswith("learned from t < 4.8480 s")
    assert learning[1].startswith("reverted to trial 1 (it ran longer")
    np.testing.assert_allclose(ds["learning_step"].values, [1.0, 0.5, 0.25])
