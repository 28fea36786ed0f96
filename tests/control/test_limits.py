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


@pytest.mark.parametrize("fraction", [0.8, 0.6])
def test_no_windup_under_a_told_force_limit(fraction):
    """Measured (21 trials): at 80 % max |u| 13.6 -> 16.6 N and the error 7.05 -> 5.57 mm, no
    trial aborted; at 60 % 19.1 -> 19.8 N and 11.70 -> 11.44 mm, trial 14 ending at psi (the
    arm cannot follow the reference inside psi with 60 % of the force it needs). Not told, the
    same limit let the feedforward grow to 86.3 N by trial 21 at 80 %, and every trial ended at
    psi at 60 %."""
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
