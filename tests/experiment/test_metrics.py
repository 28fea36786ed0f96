"""The comparison figures of metrics(): effort, chattering, convergence rate, force error."""

from __future__ import annotations

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.experiment.results import _figures
from pmarm.report.table import comparison_table


@pytest.fixture(scope="module")
def run():
    sc = Scenario.paper_1khz().replace(T=1.0, rho=0.2, trials=3)
    return sc, run_trials(sc, "ilbc_practical")


def test_effort_and_total_variation_are_the_held_commands(run):
    sc, ds = run
    m = metrics(ds)
    u = ds["u"].values[:, :-1]  # the last sample holds no step
    pma = ds["group"].values == "pma"
    np.testing.assert_allclose(m["effort_pma"], sc.dt * (u[:, :, pma] ** 2).sum(axis=(1, 2)),
                               rtol=1e-12)
    np.testing.assert_allclose(m["effort_scara"], sc.dt * (u[:, :, ~pma] ** 2).sum(axis=(1, 2)),
                               rtol=1e-12)
    tv = np.abs(np.diff(ds["u"].values, axis=1))[:, :-1]  # the last step repeats the command
    np.testing.assert_allclose(m["tv_u_pma"], tv[:, :, pma].sum(axis=(1, 2)), rtol=1e-12)
    assert m["effort_pma"].attrs["units"] == "N^2 s"


def test_the_rate_is_each_trials_rms_over_the_previous(run):
    _, ds = run
    m = metrics(ds)
    r = m["rms_s1_pma"].values
    assert np.isnan(m["rate_pma"].values[0])
    np.testing.assert_allclose(m["rate_pma"].values[1:], r[1:] / r[:-1])
    assert (m["rate_pma"].values[1:] < 1).all()  # it learns


def test_the_force_error_is_on_the_window_and_the_valid_samples():
    T = 6
    valid = np.ones((1, T), bool)
    valid[0, -1] = False
    after = np.arange(T) >= 2
    force = np.array([[9.0, 9.0, 3.5, 2.0, 3.0, 100.0]])
    figs = _figures(np.zeros((1, T, 3)), np.zeros((1, T, 3)), valid, after,
                    np.array(["scara", "pma", "pma"]), np.ones(T), 0.1, force, 3.0)
    assert figs["max_force_error"][0] == 1.0
    np.testing.assert_allclose(figs["rms_force_error"][0], np.sqrt((0.25 + 1 + 0) / 3))
    assert "max_force_error" not in _figures(np.zeros((1, T, 3)), np.zeros((1, T, 3)), valid,
                                             after, np.array(["scara", "pma", "pma"]),
                                             np.ones(T), 0.1)


def test_the_comparison_table_has_a_row_per_controller_and_every_figure(run):
    _, ds = run
    text = comparison_table({"a": ds, "b": ds})
    lines = text.splitlines()
    assert len(lines) == 4 and lines[2].startswith("| a |") and lines[3].startswith("| b |")
    for head in ("RMS PMA (mm)", "effort PMA", "TV u PMA", "rate", ">=psi"):
        assert head in lines[0]
    assert lines[0].count("|") == lines[2].count("|")


def test_effort_and_variation_of_a_trial_that_ended_early_count_its_held_steps():
    sc = Scenario.paper().replace(T=1.5, barrier=Scenario.paper().barrier.replace(
        psi0=0.01, psi_inf=3e-4))
    ds = run_trials(sc, "ilbc", trials=1)
    n = int(ds["n_valid"][0])
    assert n < ds.sizes["time"]
    m = metrics(ds)
    u = ds["u"].values[0, : n - 1]  # held over a whole step: samples 0 .. n-2
    pma = ds["group"].values == "pma"
    np.testing.assert_allclose(float(m["effort_pma"][0]), sc.dt * (u[:, pma] ** 2).sum(),
                               rtol=1e-12)
    np.testing.assert_allclose(float(m["tv_u_pma"][0]),
                               np.abs(np.diff(u[:, pma], axis=0)).sum(), rtol=1e-12)
    text = comparison_table({"ilbc": ds})
    status = str(ds["status"].values[0])
    assert status.startswith("psi reached at t=")
    assert f"ended early: {status.split(':')[0]}" in text


def test_the_rate_is_nan_without_a_warning_where_a_trial_has_no_window(recwarn):
    sc = Scenario.paper().replace(trials=2, T=1.0)
    ds = run_trials(sc, "pd")  # diverges before rho: no sample on [rho, T]
    m = metrics(ds)
    assert np.isnan(m["rate_pma"].values).all()
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
