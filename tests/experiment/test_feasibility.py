"""The check of a reference against what the actuators make (pmarm.experiment.feasibility)."""

from __future__ import annotations

import numpy as np
import pytest

from pmarm import Scenario, run_trials
from pmarm.experiment.feasibility import notice, reference_feasibility
from pmarm.experiment.parts import ReferenceConfig
from pmarm.plants.variations import PlantVariations


@pytest.fixture(scope="module")
def bent():
    """The realistic arm on the default reference (mid-range, bent by half the range)."""
    return Scenario.named("realistic").replace(reference=ReferenceConfig())


def test_an_extensor_asked_to_pull_is_infeasible_and_says_which(bent):
    f = reference_feasibility(bent)
    s = f.shortfall
    assert not f.feasible
    assert s.min() < -8.0 and s.max() == 0.0  # pulls only: up to 11.4 N measured
    worst = int(np.abs(s).max(axis=0).argmax())
    assert f.names[worst] == "pma2"  # the first section's PMAs 1-2, late in the trial
    assert f.t[np.abs(s[:, worst]).argmax()] > 4.0
    assert np.all(f.low[:, 2:] == 0.0) and np.all(f.high[:, 2:] > 90.0)  # 0 Pa .. p_max
    assert np.all(np.isinf(f.low[:, :2]))  # nothing limits the base joints
    line = notice(bent)
    assert "pma2 needs down to -11.4" in line and "cannot pull" in line and "\n" not in line


def test_the_payload_is_what_makes_it_infeasible(bent):
    """The same reference without the 0.3 kg payload needs 7x less pull: the model's gravity
    carries the payload (a bug that left it out would pass this arm)."""
    alone = reference_feasibility(bent.replace(variations=PlantVariations()))
    assert -2.0 < alone.shortfall.min() < -1.0  # 1.6 N measured, in the last 2 % of the trial
    assert reference_feasibility(bent).shortfall.min() < 6 * alone.shortfall.min()


def test_the_registered_realistic_scenario_keeps_push_in_hand():
    f = reference_feasibility(Scenario.named("realistic"))
    assert f.feasible and notice(Scenario.named("realistic")) is None
    assert (f.need - f.low)[:, 2:].min() > 10.0  # >= 13.4 N of push on every PMA, measured


def test_a_force_limit_is_checked_both_ways():
    p = Scenario.paper_1khz()
    lim = (20.0, 20.0) + (10.0,) * 8
    f = reference_feasibility(p.replace(actuator=p.actuator.replace(force_limit=lim)))
    assert f.shortfall.max() > 1.0 and np.all(f.high == np.array(lim))
    assert "up to" in f.summary() and "Raise actuator.force_limit" in notice(
        p.replace(actuator=p.actuator.replace(force_limit=lim)))
    assert reference_feasibility(p) is None  # an ideal actuator without a limit: nothing to check


def test_the_trial_loop_warns_before_the_first_trial(bent):
    lines = []
    run_trials(bent, "pd", trials=1, progress=lines.append)
    assert lines[0].startswith("pd: warning: the reference needs force the actuators cannot")
    assert sum("warning" in x for x in lines) == 1


@pytest.mark.parametrize("every", [0, -1.0, float("nan"), "0.01", True, 100.0])
def test_a_bad_step_is_refused(every):
    with pytest.raises(ValueError, match="every must be a positive number of seconds up to"):
        reference_feasibility(Scenario.named("realistic"), every=every)


def test_the_scenario_s_tip_force_and_disturbance_are_in_the_need():
    """The realistic scenario keeps the paper's prescribed tip force on the plant (4 N + 5 N
    sin) and Table 2's disturbance: both enter what the reference needs (up to 15 N measured on
    a channel)."""
    sc = Scenario.named("realistic")
    with_all = reference_feasibility(sc).need
    bare = sc.replace(force=sc.force.replace(on_plant=False),
                      disturbance=sc.disturbance.replace(offset=0.0, slope=0.0, amplitude=0.0))
    assert np.abs(with_all - reference_feasibility(bare).need).max() > 5.0


def test_the_channels_a_trial_could_not_make_are_named_by_share():
    from pmarm.experiment.feasibility import actuator_range, short_channels

    sc = Scenario.named("realistic")
    q = np.tile(np.asarray(sc.q0, float), (10, 1))
    lo, hi = actuator_range(sc, q)
    u = np.zeros_like(q)
    u[:, 4] = -1.0  # pma3 pulls on every step
    u[:3, 5] = hi[:3, 5] + 1.0  # pma4 past p_max on 3 of 10
    assert short_channels(sc, u, q) == "pma3 100 %, pma4 30 %"
    assert short_channels(sc, np.clip(u, lo, hi), q) == ""
    for bad, match in ((np.zeros((10, 3)), r"u must be \(samples, 14\)"),
                       (np.zeros((9, 14)), "u and q must have the same samples")):
        with pytest.raises(ValueError, match=match):
            short_channels(sc, bad, q)
    with pytest.raises(ValueError, match=r"q must be \(samples, 14\)"):
        actuator_range(sc, np.zeros((2, 2, 14)))
    with pytest.raises(ValueError, match="scenario must be a pmarm.Scenario"):
        actuator_range("realistic", q)


def test_upper_range_refuses_what_it_cannot_build():
    arm = Scenario.named("realistic").arm
    with pytest.raises(ValueError, match="arm must be an ArmConfig"):
        ReferenceConfig.upper_range("realistic")
    for n_base in (-1, 1, 2.5, True):
        with pytest.raises(ValueError, match="n_base must be 2"):
            ReferenceConfig.upper_range(arm, n_base)
    with pytest.raises(ValueError, match="upper_range sets offset"):
        ReferenceConfig.upper_range(arm, 2, offset=(0.2,))
    assert ReferenceConfig.upper_range(arm, 2, F_id=2.0).F_id == 2.0
