"""Settings paths that would be set and do nothing are refused; a reference built for another
barrier is refused; the string form of a trial's status reads as the enum's message."""

from __future__ import annotations

import numpy as np
import pytest

from pmarm import Scenario
from pmarm.control import Memory, make_controller
from pmarm.experiment import make_plant
from pmarm.experiment.reference import build_reference
from pmarm.experiment.sample import Status
from pmarm.experiment.settings import apply_settings, get_setting
from pmarm.experiment.simulate import simulate_trial, status_message


@pytest.mark.parametrize("name, key", [("ilbc", "ilbc"), ("ilbc_practical", "practical"),
                                       ("ilc_pd", "ilc_pd")])
def test_a_law_with_its_own_table_refuses_a_controllers_path(name, key):
    sc = Scenario.paper()
    path = f"controllers.{name}.k2"
    with pytest.raises(ValueError, match=rf"\[{key}\] table; use {key}\.k2"):
        apply_settings(sc, {path: 99.0})
    with pytest.raises(ValueError, match=rf"use {key}\.k2"):
        get_setting(sc, path)
    assert apply_settings(sc, {"ilbc.k2": 99.0}).ilbc.k2 == 99.0  # the path that acts


def test_a_reference_built_for_another_barrier_is_refused():
    """psi(t) comes with the reference (built once per run); a scenario whose barrier differs
    would otherwise run with the other bound, silently."""
    sc = Scenario.paper().replace(T=0.6, trials=1)
    ref = build_reference(sc)
    assert np.array_equal(ref.psi, sc.barrier.build()(ref.t))
    other = sc.replace(barrier=sc.barrier.replace(psi0=0.2))
    with pytest.raises(ValueError, match="reference was built for the barrier"):
        simulate_trial(make_plant(other, np.random.default_rng(0)), make_controller("pd", other),
                       Memory(), ref, other)


def test_the_string_form_of_a_status_is_the_enums_message():
    sc = Scenario.paper()
    assert (status_message("u_max", 1.5, sc, channel=3, value=2e3)
            == Status.U_MAX.message(1.5, sc, channel=3, value=2e3))
    with pytest.raises(ValueError, match="kind must be one of"):
        status_message("exploded", 1.0, sc)
