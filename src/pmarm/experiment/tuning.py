"""Tuning with equal effort: one procedure, one cost, one budget for every controller.

A comparison of controllers is only as fair as the effort spent on each one's gains. The
printed gains of the paper's baselines were never tuned for this plant, so :func:`tune` applies
one documented procedure to any controller's gains (:data:`GAINS` lists the ones of every
registered controller):

* **Search space.** Each gain ``g_i`` is scaled by ``10^x_i`` from its value in the base
  scenario (the printed gains; a per-channel gain scales all its channels together, keeping the
  printed pattern across SCARA joints and sections).
* **Search.** Compass search in ``x`` (Kolda, Lewis & Torczon, SIAM Review 45 (2003) 385,
  Sec. 3): from ``x = 0`` it polls ``x +- s e_i`` for every gain, moves to the best poll point
  that lowers the cost, and halves ``s`` when none does; ``s`` starts at one decade and the
  search stops when ``budget`` runs are spent or ``s < min_step``. A gain set the scenario
  refuses (e.g. ``L >= 2 k2`` of ``ilbc_practical``) costs nothing of the budget and is never
  taken.
* **Cost** of one run (``trials`` trials, the learning carried), :func:`cost`: on the last
  trial, ``J = RMS_PMA / 1 mm + RMS_SCARA / 1 mrad + w_u (u_PMA / 1 N + u_SCARA / 1 N m)
  + w_v (v_PMA / 1 N/s + v_SCARA / 1 N m/s)`` with ``RMS`` the RMS ``|s1|`` on ``[rho, T]``,
  ``u`` the RMS input per channel of its group (from the effort, the integral of ``u^2 dt``),
  ``v`` its total variation per channel and second (chattering), ``w_u = 0.1`` (1 N of RMS
  force weighs as much as 0.1 mm of RMS error) and ``w_v = 1e-3`` (1000 N/s of chattering as
  much as 1 mm). Without the chattering term the search buys accuracy with an input that
  switches by newtons every step (the paper's law tuned so: ``k3 x10, gamma x1000``, 21 kN/s
  per PMA), which no valve follows. A run in which some trial ended early (``psi``
  reached, diverged, ...) costs ``B (2 - f)``, ``f`` the fraction of its samples that ran and
  ``B`` (:func:`fail_cost`) the largest cost a run that completes can have: worse than any run
  that completes, and better the longer it lasts (so a search that starts from diverging gains
  finds the way out). Samples at ``psi`` are not in the cost; the comparison reports them
  (a barrier law that reaches ``psi`` ends its trial and pays ``B``, a law without a barrier
  pays nothing for leaving it: the cost is not neutral about the constraint).

Every controller gets the same ``budget`` of runs. The result (:class:`Tuning`) holds every
evaluation; ``out`` saves it after each poll (atomically), and a rerun with the same arguments
resumes from what is there. ``pmarm tune`` runs it from the command line, and
``Scenario.paper_tuned()`` is the paper's scenario with the gains this procedure found
(docs/reproduction.md, "Tuned with equal effort").
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from .._io import write_atomic
from .._version import __version__
from ..control import LawView, check_name
from .results import file_stem
from .scenario import Scenario
from .settings import apply_settings, get_setting, split_path
from .sweep import run_batch

__all__ = ["GAINS", "Tuning", "tune", "cost", "fail_cost", "COST_WEIGHT", "tuned_settings",
           "cost_definition", "best_settings"]

#: the gains :func:`tune` scales, per registered controller (dotted paths of the scenario):
#: each law's ``gains`` (:class:`pmarm.control.registry.Law`), for the laws that have some
GAINS = LawView(lambda law: law.gains, keep=lambda law: bool(law.gains))

#: ``(w_u, w_v)`` of :func:`cost`: the weights of 1 N (N m) of RMS input and of 1 N/s (N m/s)
#: of its total variation, against 1 mm (1 mrad) of RMS error
COST_WEIGHT = (0.1, 1e-3)


def cost_definition(weight: tuple[float, float] = COST_WEIGHT) -> str:
    """What :func:`cost` is, in one line (``pmarm tune`` prints it beside its costs)."""
    w_u, w_v = weight
    return (f"cost (lower is better), of a run's last trial: RMS |s1| on [rho, T] / 1 mm on the "
            f"PMAs + / 1 mrad on the SCARA joints, + {w_u:g} x the RMS input per channel / 1 N "
            f"(N m), + {w_v:g} x its total variation per channel and second / 1 N/s (N m/s); a "
            f"run in which some trial ended early costs more than any run that completes "
            f"(pmarm.experiment.tuning, docs/reproduction.md)")


def cost(figures: Mapping[str, np.ndarray], scenario: Scenario, *,
         weight: tuple[float, float] = COST_WEIGHT) -> float:
    """The tuning cost of one run from its per-trial figures (``rms_s1_pma``, ``rms_s1_scara``,
    ``effort_pma``, ``effort_scara``, ``tv_u_pma``, ``tv_u_scara``, ``n_valid`` and ``status``,
    each ``(trials,)``; see the module docstring). ``weight = (w_u, w_v)``."""
    w_u, w_v = weight
    status = np.asarray(figures["status"])
    n_samples = int(round(scenario.T / scenario.dt)) + 1
    if not all(str(s) == "ok" for s in status):
        ran = float(np.sum(figures["n_valid"])) / (n_samples * len(status))
        return fail_cost(scenario, weight) * (2.0 - min(max(ran, 0.0), 1.0))
    J = 0.0
    for group, n in (("pma", scenario.n - scenario.n_base), ("scara", scenario.n_base)):
        if n:
            J += float(figures[f"rms_s1_{group}"][-1]) / 1e-3
            J += w_u * math.sqrt(float(figures[f"effort_{group}"][-1]) / (n * scenario.T))
            J += w_v * float(figures[f"tv_u_{group}"][-1]) / (n * scenario.T)
    return J if math.isfinite(J) else 2.0 * fail_cost(scenario, weight)


def fail_cost(scenario: Scenario, weight: tuple[float, float] = COST_WEIGHT) -> float:
    """``B``, the largest cost a run whose trials all complete can have: every error at
    ``divergence_bound`` (larger ends the trial), every input at ``u_max`` and switching
    between ``+-u_max`` every step. A run in which some trial ended early costs
    ``B (2 - f)``, more than any run that completes."""
    w_u, w_v = weight
    groups = sum(1 for n in (scenario.n - scenario.n_base, scenario.n_base) if n)
    return groups * (scenario.divergence_bound / 1e-3 + w_u * scenario.u_max
                     + w_v * 2.0 * scenario.u_max / scenario.dt)


def _scaled(scenario: Scenario, gains: Sequence[str], x: np.ndarray) -> dict:
    """The settings ``{path: value}`` of gains scaled by ``10^x`` from ``scenario``'s."""
    out = {}
    for path, xi in zip(gains, x, strict=True):
        value = get_setting(scenario, path)
        f = 10.0 ** float(xi)
        out[path] = (tuple(float(f * v) for v in value) if isinstance(value, tuple)
                     else float(f * value))
    return out


@dataclass
class Tuning:
    """What :func:`tune` found: ``settings`` (the best gains, dotted paths), its ``cost``,
    the ``start_cost`` of the base scenario's gains, and ``history``: one row per evaluation
    (``log10_scale`` per gain, ``cost``, ``status`` of the last trial, the figures of the last
    trial; runs the scenario refused have cost inf and status ``refused: ...``)."""

    controller: str
    gains: tuple
    settings: dict
    cost: float
    start_cost: float
    runs: int
    history: xr.Dataset

    def scenario(self, base: Scenario) -> Scenario:
        """``base`` with the tuned gains."""
        return apply_settings(base, self.settings)


def tune(scenario: Scenario, controller: str, *, budget: int = 40, trials: int | None = None,
         gains: Sequence[str] | None = None, step: float = 1.0, min_step: float = 1 / 16,
         weight: tuple[float, float] = COST_WEIGHT, workers: int | None = None,
         out: str | os.PathLike | None = None,
         progress: Callable[[str], None] | None = None) -> Tuning:
    """Tune ``controller``'s gains on ``scenario`` by compass search (module docstring).

    ``budget``: runs of ``trials`` trials each (default: the scenario's ``trials``); ``gains``:
    dotted paths to scale (default :data:`GAINS` of a registered controller; needed for one of
    your own); ``step``, ``min_step``: the first and the smallest poll step, in decades;
    ``workers``: runs side by side (threads; default one per core); ``out``: a folder for the
    history (``<controller>.json``), which a rerun resumes from.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a pmarm.Scenario, got {type(scenario).__name__}")
    check_name(controller)
    if gains is None:
        if controller not in GAINS:
            raise ValueError(f"controller {controller!r} has no default gains to tune; pass "
                             f"gains=[dotted paths] (known: {', '.join(GAINS)})")
        gains = GAINS[controller]
    gains = tuple(gains)
    if not gains or not all(isinstance(g, str) for g in gains):
        raise ValueError(f"gains must be a non-empty list of dotted paths, got {list(gains)!r}")
    for name, v, lo in (("budget", budget, 1), ("trials", trials, 1), ("workers", workers, 1)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < lo):
            raise ValueError(f"{name} must be a whole number >= {lo}, got {v!r}")
    try:
        weight = tuple(float(w) for w in weight)
        if len(weight) != 2:
            raise ValueError
    except (TypeError, ValueError):
        raise ValueError(f"weight must be (w_u, w_v), two numbers >= 0, got {weight!r}") from None
    for name, v in (("step", step), ("min_step", min_step), ("w_u", weight[0]),
                    ("w_v", weight[1])):
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if not step > 0 or not min_step > 0:
        raise ValueError(f"step and min_step must be > 0, got step={step}, min_step={min_step}")
    for g in gains:  # every path names a positive gain of the scenario
        _check_gain(scenario, g)
    trials = scenario.trials if trials is None else trials
    workers = workers or os.cpu_count() or 1
    d = len(gains)
    log = Path(out) / f"{file_stem(controller)}.json" if out is not None else None

    key = json.dumps([scenario.toml(), controller, trials, gains, weight, __version__],
                     sort_keys=True)
    done: dict[tuple, dict] = {}
    if log is not None and log.is_file():
        try:
            saved = json.loads(log.read_text())
            if saved.get("key") == key:
                done = {tuple(e["x"]): e for e in saved["evaluations"]}
        except (OSError, ValueError, KeyError, TypeError):
            done = {}
    order: list[tuple] = []

    def evaluate(points: list[tuple]) -> None:
        todo = []
        for x in points:
            if x in done:
                continue
            settings = _scaled(scenario, gains, np.array(x))
            try:
                apply_settings(scenario, settings)
            except ValueError as exc:
                done[x] = {"x": list(x), "cost": math.inf, "status": f"refused: {exc}",
                           "run": False}
                continue
            todo.append((x, settings))
        if todo:
            with ThreadPoolExecutor(max_workers=min(workers, len(todo))) as pool:
                results = list(pool.map(
                    lambda item: run_batch(scenario, controller, [item[1]], trials), todo))
            for (x, _), part in zip(todo, results, strict=True):
                figs = {k: v[0] for k, v in part.items()}
                entry = {"x": list(x), "cost": cost(figs, scenario, weight=weight),
                         "status": str(figs["status"][-1]), "run": True}
                for k in ("rms_s1_pma", "rms_s1_scara", "max_s1_pma", "max_s1_scara"):
                    entry[k] = float(figs[k][-1])
                for k in ("effort_pma", "effort_scara", "tv_u_pma", "tv_u_scara"):
                    entry[k] = float(figs[k][-1])
                done[x] = entry
        order.extend(x for x in points if x not in order)
        if log is not None:
            log.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(log, json.dumps({"key": key, "evaluations": list(done.values())},
                                         default=float).encode())

    def _accepted(p: tuple) -> bool:
        try:
            apply_settings(scenario, _scaled(scenario, gains, np.array(p)))
        except ValueError:
            return False
        return True

    def runs() -> int:
        return sum(1 for x in order if done[x]["run"])

    x = tuple([0.0] * d)
    evaluate([x])
    start_cost = done[x]["cost"]
    s = float(step)
    while s >= min_step and runs() < budget:
        poll = []
        for i in range(d):
            for sign in (1.0, -1.0):
                p = list(x)
                p[i] = round(p[i] + sign * s, 12)
                poll.append(tuple(p))
        # within the budget, in order: a point costs one run the first time this search
        # visits it (whether it runs now or its run is in the saved history), unless the
        # scenario refuses it
        left = budget - runs()
        chosen = []
        for p in poll:
            if p not in order and (done[p]["run"] if p in done else _accepted(p)):
                if left <= 0:
                    break
                left -= 1
            chosen.append(p)
        evaluate(chosen)
        best = min(chosen, key=lambda p: done[p]["cost"]) if chosen else x
        if done[best]["cost"] < done[x]["cost"]:
            x = best
            if progress is not None:
                progress(f"{controller}: cost {done[x]['cost']:.4g} at "
                         + ", ".join(f"{g} x{10 ** xi:.3g}" for g, xi in zip(gains, x, strict=True))
                         + f" ({runs()}/{budget} runs)")
        else:
            s /= 2
    history = _history(controller, gains, [done[p] for p in order], weight)
    return Tuning(controller, gains, _scaled(scenario, gains, np.array(x)), done[x]["cost"],
                  start_cost, runs(), history)


def _check_gain(scenario: Scenario, path: str) -> None:
    try:
        value = get_setting(scenario, path)
    except ValueError:
        raise ValueError(f"gains: {path!r} names no setting of the scenario") from None
    vals = value if isinstance(value, tuple) else (value,)
    if isinstance(value, bool) or not all(isinstance(v, int | float) for v in vals) or not any(
            v > 0 for v in vals):
        raise ValueError(f"gains: {path!r} must be a positive gain to scale, got {value!r}")


def _history(controller: str, gains: tuple, rows: list[dict], weight) -> xr.Dataset:
    n = len(rows)
    data = {"log10_scale": (("evaluation", "gain"), np.array([r["x"] for r in rows]).reshape(n, -1)),
            "cost": ("evaluation", np.array([r["cost"] for r in rows])),
            "status": ("evaluation", np.array([r["status"] for r in rows], dtype=object))}
    for k in ("rms_s1_pma", "rms_s1_scara", "max_s1_pma", "max_s1_scara", "effort_pma",
              "effort_scara", "tv_u_pma", "tv_u_scara"):
        data[k] = ("evaluation", np.array([r.get(k, math.nan) for r in rows]))
    return xr.Dataset(data, coords={"evaluation": np.arange(n), "gain": list(gains)},
                      attrs={"controller": controller, "cost_weight_u": weight[0],
                             "cost_weight_v": weight[1]})


def best_settings(scenario: Scenario, history: xr.Dataset) -> dict:
    """The gains of the best evaluation of a tuning's ``history`` (as :func:`tune` returns it
    and ``pmarm tune`` saves it) as settings of ``scenario``: ``{dotted path: value}``."""
    best = int(np.argmin(history["cost"].values))
    return _scaled(scenario, [str(g) for g in history["gain"].values],
                   history["log10_scale"].values[best])


def tuned_settings(tunings: Sequence[Tuning]) -> dict:
    """The tuned gains of several controllers as one partial scenario table
    (``{"ilbc": {"k1": ...}, ...}``, for :meth:`Scenario.from_dict` or TOML)."""
    table: dict = {}
    for t in tunings:
        for path, value in t.settings.items():
            *heads, leaf = split_path(path)
            node = table
            for head in heads:
                node = node.setdefault(head, {})
            node[leaf] = list(value) if isinstance(value, tuple) else value
    return table
