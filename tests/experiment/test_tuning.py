"""Tuning with equal effort: the cost, the compass search, its budget, resuming, bad input."""

import json
import math

import numpy as np
import pytest

from pmarm.experiment import Scenario, tuning
from pmarm.experiment.tuning import GAINS, cost, tune

SHORT = Scenario.paper().replace(T=0.6, rho=0.2, trials=1)


def _figs(**kw):
    base = dict(rms_s1_pma=[1e-3], rms_s1_scara=[2e-3], effort_pma=[8 * 0.6 * 4.0],
                effort_scara=[2 * 0.6 * 9.0], tv_u_pma=[8 * 0.6 * 500.0],
                tv_u_scara=[2 * 0.6 * 100.0], n_valid=[1201], status=["ok"])
    base.update(kw)
    return {k: np.asarray(v, dtype=object if k == "status" else float) for k, v in base.items()}


def test_the_cost_weighs_error_effort_and_chattering_as_documented():
    # 1 mm + 2 mrad + 0.1 (2 N + 3 N m) + 1e-3 (500 N/s + 100 N m/s)
    assert cost(_figs(), SHORT) == pytest.approx(1 + 2 + 0.1 * 5 + 1e-3 * 600)
    assert cost(_figs(), SHORT, weight=(0.0, 0.0)) == pytest.approx(3.0)
    assert cost(_figs(rms_s1_pma=[5.0, 1e-3]), SHORT) == cost(_figs(), SHORT)  # the last trial
    fixed = SHORT.replace(base=SHORT.base.replace(kind="fixed"))
    assert cost(_figs(), fixed) == pytest.approx(1 + 0.1 * 2 + 1e-3 * 500 * 8 / 8)


def test_a_run_that_ends_early_costs_more_than_any_that_completes_and_less_the_longer_it_ran():
    short = cost(_figs(n_valid=[100], status=["diverged at t=0.05 s"]), SHORT)
    long = cost(_figs(n_valid=[1000], status=["diverged at t=0.5 s"]), SHORT)
    two = cost(_figs(n_valid=[1201, 1000], status=["ok", "psi reached"], rms_s1_pma=[1, 1]), SHORT)
    assert cost(_figs(rms_s1_pma=[1.0]), SHORT) < long < short  # even a 1 m error completes
    assert two < long  # more of its samples ran


def test_compass_search_finds_gains_for_the_diverging_printed_pd_within_its_budget(tmp_path):
    """The printed PD diverges; from there, in 14 runs, the search finds gains that complete
    the trial with a lower cost, and it spends exactly its budget."""
    calls = []
    real = tuning.run_batch

    def counted(*args, **kw):
        calls.append(args[2])
        return real(*args, **kw)

    tuning.run_batch = counted
    try:
        t = tune(SHORT, "pd", budget=14, out=tmp_path, workers=1)
    finally:
        tuning.run_batch = real
    assert t.runs == 14 == len(calls) == t.history.sizes["evaluation"]
    B = tuning.fail_cost(SHORT)  # completes; the printed did not
    assert math.isfinite(t.cost) and t.cost < B < t.start_cost
    best = int(np.argmin(t.history.cost.values))
    assert t.history.status.values[best] == "ok"
    tuned = t.scenario(SHORT)  # stiffer and more damped than printed, the pattern kept
    assert tuned.pd.P[2] >= 10 * SHORT.pd.P[2] and tuned.pd.D[2] >= 10 * SHORT.pd.D[2]
    assert tuned.pd.P[2] / tuned.pd.P[0] == pytest.approx(SHORT.pd.P[2] / SHORT.pd.P[0])
    assert set(t.settings) == set(GAINS["pd"])
    # the history was saved after every poll: a rerun resumes without running anything
    saved = json.loads((tmp_path / "pd.json").read_text())
    assert len([e for e in saved["evaluations"] if e["run"]]) == 14
    tuning.run_batch = counted
    calls.clear()
    try:
        again = tune(SHORT, "pd", budget=14, out=tmp_path, workers=1)
    finally:
        tuning.run_batch = real
    assert calls == [] and again.settings == t.settings and again.cost == t.cost


def _stand_in(scenario, controller, cases, trials, engine="auto"):
    """A cheap run_batch: a smooth cost of the PD gains, every trial ok."""
    P, D = cases[0]["pd.P"][2], cases[0]["pd.D"][2]
    e = 1e-3 * (1 + (np.log10(P) - 1.3) ** 2 + (np.log10(D) + 0.6) ** 2)
    one = lambda v: np.full((1, trials), v)  # noqa: E731
    out = {k: one(e) for k in ("rms_s1_pma", "rms_s1_scara", "max_s1_pma", "max_s1_scara")}
    out.update({k: one(0.0) for k in ("effort_pma", "effort_scara", "tv_u_pma", "tv_u_scara")})
    out["n_valid"] = one(1201)
    out["status"] = np.full((1, trials), "ok", dtype=object)
    return out


@pytest.mark.parametrize("budget", range(3, 30))
def test_a_rerun_of_a_finished_tuning_spends_no_more_and_finds_the_same(tmp_path, budget,
                                                                        monkeypatch):
    monkeypatch.setattr(tuning, "run_batch", _stand_in)
    first = tune(SHORT, "pd", budget=budget, out=tmp_path, workers=1)
    again = tune(SHORT, "pd", budget=budget, out=tmp_path, workers=1)
    fresh = tune(SHORT, "pd", budget=budget, workers=1)
    assert first.runs <= budget and again.runs == first.runs == fresh.runs
    assert again.settings == first.settings == fresh.settings and again.cost == first.cost


def test_a_failed_run_costs_more_than_the_worst_run_that_completes():
    worst = _figs(rms_s1_pma=[SHORT.divergence_bound], rms_s1_scara=[SHORT.divergence_bound],
                  effort_pma=[8 * 0.6 * SHORT.u_max ** 2], effort_scara=[2 * 0.6 * SHORT.u_max ** 2],
                  tv_u_pma=[8 * 1200 * 2 * SHORT.u_max], tv_u_scara=[2 * 1200 * 2 * SHORT.u_max])
    failed = _figs(n_valid=[1200], status=["diverged at t=0.5995 s"])
    assert cost(worst, SHORT) <= tuning.fail_cost(SHORT) < cost(failed, SHORT)


def test_points_the_scenario_refuses_cost_nothing_of_the_budget():
    """ilbc_practical's L must stay below 2 k2: polls that break it are refused, not run."""
    t = tune(SHORT, "ilbc_practical", budget=3, gains=["practical.L", "practical.k2"],
             workers=1, step=0.5)
    refused = [s for s in t.history.status.values if s.startswith("refused")]
    assert refused and "must be < 2*k2" in refused[0]
    assert t.runs == 3


@pytest.mark.parametrize("kw, match", [
    (dict(controller="mpc"), "unknown controller 'mpc'"),
    (dict(gains=["pd.Q"]), "'pd.Q' names no setting"),
    (dict(gains=["ilbc.variant"]), "'ilbc.variant' must be a positive gain"),
    (dict(gains=[]), "gains must be a non-empty list"),
    (dict(budget=0), "budget must be a whole number >= 1"),
    (dict(step=-1.0), "step must be a finite number >= 0"),
    (dict(weight=(1.0,)), r"weight must be \(w_u, w_v\)"),
    (dict(controller="examples_missing:X"), "cannot be imported"),
])
def test_bad_tuning_input_is_refused_by_name(kw, match):
    args = dict(controller="pd")
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        tune(SHORT, args.pop("controller"), **args)


def test_the_registered_tuned_scenario_differs_from_the_paper_only_in_the_tuned_gains():
    paper, tuned = Scenario.paper().to_dict(), Scenario.paper_tuned().to_dict()
    assert tuned.pop("name") == "paper_tuned" and paper.pop("name") == "paper"
    changed = {f"{table}.{key}" for table, values in tuned.items() if isinstance(values, dict)
               for key, v in values.items() if paper[table][key] != v}
    changed |= {k for k, v in tuned.items() if not isinstance(v, dict) and paper[k] != v}
    allowed = {p for gains in GAINS.values() for p in gains}
    assert changed and changed <= allowed
    assert Scenario.named("paper_tuned") == Scenario.paper_tuned()
