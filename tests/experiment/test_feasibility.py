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
    assert s.min() < -8.0 and s.max() == 0.0  # pulls only: up to 11.5 N measured
    worst = int(np.abs(s).max(axis=0).argmax())
    assert f.names[worst] == "pma2"  # the first section's PMAs 1-2, late in the trial
    assert f.t[np.abs(s[:, worst]).argmax()] > 4.0
    assert np.all(f.low[:, 2:] == 0.0) and np.all(f.high[:, 2:] > 90.0)  # 0 Pa .. p_max
    assert np.all(np.isinf(f.low[:, :2]))  # nothing limits the base joints
    line = notice(bent)
    assert "pma2 needs down to -11.5" in line and "cannot pull" in line and "\n" not in line


def test_the_payload_is_what_makes_it_infeasible(bent):
    """The same reference without the 0.3 kg payload needs 7x less pull: the model's gravity
    carries the payload (a bug that left it out would pass this arm)."""
    alone = reference_feasibility(bent.replace(variations=PlantVariations()))
    assert -2.0 < alone.shortfall.min() < -1.0  # 1.7 N measured, in the last 8 % of the trial
    assert reference_feasibility(bent).shortfall.min() < 6 * alone.shortfall.min()


def test_the_registered_realistic_scenario_keeps_push_in_hand():
    f = reference_feasibility(Scenario.named("realistic"))
    assert f.feasible and notice(Scenario.named("realistic")) is None
    assert (f.need - f.low)[:, 2:].min() > 10.0  # >= 12.4 N of push on every PMA, measured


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


@pytest.mark.parametrize("every", [0, -1.0, float("nan"), "0.01"])
def test_a_bad_step_is_refused(every):
    with pytest.raises(ValueError, match="every must be a positive number of seconds"):
        reference_feasibility(Scenario.named("realistic"), every=every)
