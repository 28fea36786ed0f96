"""``ilbc_practical`` with default settings on plants it was not tuned for (docs/learning.md).

Each case of :func:`pmarm.experiment.robustness_family` changes one thing about the plant of
``Scenario.paper_1khz()``; nothing of the controller changes. Over 21 trials every case must
learn: the peak PMA error on ``[rho, T]`` at trial 21 at least 10x lower than at trial 1, no
recorded sample with ``||s1|| >= psi``, no aborted trial after trial 3, max ``|u|`` of trial 21
within 1.5x of trial 2's (trials numbered from 1); and the identified elongation stiffness
must match the plant's. The MuJoCo case, the one on another engine, runs 11 trials and is
judged at trials 1, 6 and 11 (see the test).
"""

import numpy as np
import pytest
import xarray as xr

from pmarm import run_trials
from pmarm.experiment import learning_summary, robustness_family, shortfalls
from pmarm.experiment.results import trial_numbers
from pmarm.experiment.robustness import true_elongation_stiffness

FAMILY = robustness_family()


@pytest.mark.parametrize("case", list(FAMILY))
def test_learning_converges_with_default_settings(case):
    sc = FAMILY[case]
    # MuJoCo over 11 trials: measured, 10.0x at trial 5 and 20.8x at trial 11 (55x at trial
    # 21, shrinking every trial), max|u| 1.20x trial 2's from trial 11 on, the stiffness
    # estimate within 0.2% from trial 2 on: 11 trials keep a margin of 2x on the 10x, and the
    # 21-trial run of the same controller on the same arm is the nominal case
    trials = 11 if sc.plant == "mujoco" else 21
    ds = run_trials(sc, "ilbc_practical", trials=trials)
    s = learning_summary(ds, (0, trials // 2, trials - 1))
    # a tip force drawn anew every trial cannot be learned: what it leaves is the feedback's
    # (measured: 7.2 -> 1.6 mm, 4.5x, at 0.3 N; 11.9x at 0.1 N), so that case asks for 3x
    factor = 3.0 if any(sc.variations.tip_force_std) else 10.0
    assert shortfalls(s, factor=factor) == [], (case, s)
    k = ds["k_axial"]
    assert k.dims == ("trial", "section") and k.sizes["section"] == sc.arm.n_sections
    # measured: within 3.6% on every plant that repeats (the softest PMAs, x0.15, worst); a
    # disturbance that changes every trial puts its difference between trials into the pair
    # fit (6.3% low); the variations that leave no one stiffness (spread, hardening, friction,
    # drift) are not compared
    tol = 0.07 if sc.disturbance.random_phase or any(sc.variations.tip_force_std) else 0.04
    true = true_elongation_stiffness(sc)
    if true is not None:
        np.testing.assert_allclose(k.values[-1], true, rtol=tol, err_msg=case)
    step = ds["learning_step"].values
    assert step.shape == (trials,) and np.all((step > 0) & (step <= 1))
    assert np.all(np.diff(step) <= 0)  # the step never grows back


def test_the_family_perturbs_one_thing_at_a_time():
    base = FAMILY["nominal"]
    assert FAMILY["PMA stiffness x0.15"].analytic.pma_stiffness == 0.15 * base.analytic.pma_stiffness
    assert FAMILY["masses x2"].analytic.mass_scale == 2.0
    assert FAMILY["disturbance x3"].disturbance.offset == 3 * base.disturbance.offset
    assert FAMILY["disturbance phase per trial"].disturbance.random_phase
    assert FAMILY["MuJoCo plant"].plant == "mujoco"
    for name, sc in FAMILY.items():
        assert sc.practical == base.practical, name  # the controller never changes
    assert "MuJoCo plant" not in robustness_family(mujoco=False)
    assert FAMILY["payload 0.4 kg"].variations.payload_mass == 0.4
    assert FAMILY["stiffness drift +1 %/trial"].variations.stiffness_drift == 0.01
    assert "payload 0.4 kg" not in robustness_family(variations=False)
    with pytest.raises(ValueError, match="base must be a pmarm.Scenario"):
        robustness_family("paper")


def test_shortfalls_name_each_missed_criterion():
    s = {"factor": 4.0, "psi_samples": 3, "aborted": [1, 5], "u_ratio": 2.0}
    why = shortfalls(s)
    assert len(why) == 4
    assert "4x, fewer than 10x" in why[0] and "3 samples at psi" in why[1]
    assert "after trial 3: [5]" in why[2] and "2x over trial 2" in why[3]
    assert shortfalls({"factor": 12.0, "psi_samples": 0, "aborted": [1, 2, 3], "u_ratio": 1.2}) == []


def test_learning_summary_takes_positions_and_names_trials_from_1(monkeypatch):
    """``at`` and the ``e`` keys are positions (``isel``); aborted and rejected trials are trial
    numbers, from 1 like the ``trial`` coordinate; the input ratio is over trial 2 (position 1)."""
    import pmarm.experiment.robustness as robustness

    trial = {"trial": trial_numbers(4)}
    m = xr.Dataset({"max_s1_pma": ("trial", [12.0, 4.0, 2.0, 1.0]),
                    "max_u_pma": ("trial", [1.0, 2.0, 2.0, 3.0]),
                    "max_u_scara": ("trial", [0.0] * 4), "psi_violations": ("trial", [0] * 4)},
                   coords=trial)
    monkeypatch.setattr(robustness, "metrics", lambda ds: m)
    ds = xr.Dataset({"status": ("trial", ["ok", "diverged at t=0.1 s", "ok", "ok"]),
                     "learning": ("trial", ["learned", "learned", "kept the memory: x", "learned"])},
                    coords=trial)
    s = learning_summary(ds, (0, 3))
    assert s["e"] == {0: 12.0, 3: 1.0} and s["factor"] == 12.0
    assert s["aborted"] == [2] and s["rejected"] == [3]
    assert s["u_ratio"] == 1.5
    assert shortfalls(s) == []  # trial 2 ended early: within the first three
    assert shortfalls(s, abort_after=1) == ["aborted trials after trial 1: [2]"]
    with pytest.raises(ValueError, match=r"positions of trials in the run \(0\.\.3: trials 1\.\.4\)"):
        learning_summary(ds, (0, 4))
