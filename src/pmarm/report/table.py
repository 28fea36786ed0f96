"""Text tables of the reproduction (read results, never recompute)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..experiment.results import metrics

__all__ = ["trial_table", "paper_comparison", "comparison_table", "learning_table", "counted"]

#: the columns of :func:`comparison_table`: (metric, header, scale, format)
_COMPARE = (
    ("rms_s1_pma", "RMS PMA (mm)", 1e3, ".3f"), ("max_s1_pma", "peak PMA (mm)", 1e3, ".3f"),
    ("final_s1_pma", "final PMA (mm)", 1e3, ".3f"),
    ("rms_s1_scara", "RMS SCARA (mrad)", 1e3, ".3f"),
    ("max_s1_scara", "peak SCARA (mrad)", 1e3, ".3f"),
    ("effort_pma", "effort PMA (N^2 s)", 1.0, ".4g"), ("tv_u_pma", "TV u PMA (N)", 1.0, ".4g"),
    ("effort_scara", "effort SCARA (N^2 m^2 s)", 1.0, ".4g"),
    ("tv_u_scara", "TV u SCARA (N m)", 1.0, ".4g"), ("rate_pma", "rate", 1.0, ".3f"),
    ("psi_violations", ">=psi (all trials)", 1.0, "d"),
    ("rms_force_error", "RMS |F-F_id| (N)", 1.0, ".3g"),
)


def trial_table(name: str, ds: xr.Dataset) -> str:
    """One row per trial: the figures the paper reports, PMA (m) and SCARA (rad) apart."""
    m = metrics(ds)
    sat = "saturated_steps" in m  # pneumatic actuators: steps with a force a PMA cannot make
    head = (f"{name}\n"
            f"{'trial':>5} {'max|s1| PMA':>12} {'max|s1| SCARA':>14} {'RMS PMA':>10} "
            f"{'RMS SCARA':>10} {'|s1(T)| PMA':>12} {'|s1(T)| SCARA':>14} {'>=psi':>6} "
            f"{'max|u| PMA':>11} {'max|u| SCARA':>12}" + (f" {'saturated':>9}" if sat else "")
            + "  status")
    rows = [head]
    for k in range(m.sizes["trial"]):
        r = m.isel(trial=k)

        def f(v, w=10):
            v = float(v)
            return f"{v:>{w}.3e}" if np.isfinite(v) else f"{'-':>{w}}"

        rows.append(
            f"{k + 1:>5} {f(r.max_s1_pma, 12)} {f(r.max_s1_scara, 14)} {f(r.rms_s1_pma)} "
            f"{f(r.rms_s1_scara)} {f(r.final_s1_pma, 12)} {f(r.final_s1_scara, 14)} "
            f"{int(r.psi_violations):>6} {f(r.max_u_pma, 11)} {f(r.max_u_scara, 12)}"
            + (f" {int(r.saturated_steps):>9}" if sat else "") + f"  {str(r.status.values)}"
        )
    return "\n".join(rows)


def paper_comparison(results: dict[str, xr.Dataset]) -> str:
    """The paper's claims (Sec. 5, Conclusions) next to what this run measured."""
    lines = ["paper's claim                                  | this run"]

    def last(name):
        return metrics(results[name]).isel(trial=-1)

    if "ilbc" in results:
        m = last("ilbc")
        lines.append(f"PMA error converges to 0.004 m                 | |s1(T)| PMA = "
                     f"{float(m.final_s1_pma):.2e} m, max on [rho,T] = {float(m.max_s1_pma):.2e} m "
                     f"(last trial)")
        v = int(metrics(results["ilbc"])["psi_violations"].sum())
        st = sorted(set(str(s) for s in results["ilbc"]["status"].values))
        lines.append(f"psi never exceeded (proposed)                  | {v} samples with "
                     f"||s1|| >= psi over all trials; status: {'; '.join(st)}")
    if "pd" in results:
        st = str(results["pd"]["status"].values[-1])
        lines.append(f"impedance PD diverges                          | {st}")
    if "ilbc" in results and "iilsmc" in results:
        a = float(last("ilbc").max_s1_pma)
        b = float(last("iilsmc").max_s1_pma)
        gain = 100 * (b - a) / b if np.isfinite(a) and np.isfinite(b) and b > 0 else float("nan")
        lines.append(f"57.14% more accurate than IILSMC               | {gain:.2f}% (max PMA |s1| "
                     f"on [rho,T], last trial: {a:.2e} vs {b:.2e} m)")
        a = float(last("ilbc").final_s1_pma)
        b = float(last("iilsmc").final_s1_pma)
        gain = 100 * (b - a) / b if np.isfinite(a) and np.isfinite(b) and b > 0 else float("nan")
        lines.append(f"                                               | {gain:.2f}% (|s1(T)| PMA, "
                     f"last trial: {a:.2e} vs {b:.2e} m)")
    if "ilbc_practical" in results:
        m = metrics(results["ilbc_practical"])
        first, final = float(m.max_s1_pma[0]), float(m.max_s1_pma[-1])
        lines.append(f"(pmarm: learning between trials)               | max PMA |s1| on [rho,T] "
                     f"{first:.2e} -> {final:.2e} m in {m.sizes['trial']} trials "
                     f"({first / final:.1f}x), {int(m.psi_violations.sum())} samples at psi")
    return "\n".join(lines)


def comparison_table(results: dict[str, xr.Dataset]) -> str:
    """Every controller's last trial side by side (markdown): RMS, peak and final error on
    ``[rho, T]`` for the PMAs and the SCARA joints, effort, total variation of ``u``, the last
    trial's convergence rate, samples at ``psi`` over all trials and, where a force loop ran,
    the force error. Errors and effort say where a law wins and where it loses: no single
    figure ranks them. ``results`` maps a row label to a dataset (the label may say more than
    the controller, e.g. ``"ilbc, tuned gains"``)."""
    ms = {name: metrics(ds) for name, ds in results.items()}
    psi = {name: m["psi_violations"].sum() for name, m in ms.items() if "psi_violations" in m}
    ms = {name: m.isel(trial=counted(results[name])) for name, m in ms.items()}
    cols = [c for c in _COMPARE if any(c[0] in m for m in ms.values())]
    lines = ["| controller | " + " | ".join(c[1] for c in cols) + " | last trial |",
             "|---" * (len(cols) + 2) + "|"]
    for name, m in ms.items():
        cells = []
        for key, _, scale, fmt in cols:
            if key not in m:
                cells.append("-")
                continue
            v = psi[name] if key == "psi_violations" else m[key].isel(trial=-1)
            v = float(v)
            if not np.isfinite(v):
                cells.append("-")
            elif fmt == "d":
                cells.append(str(int(v)))
            else:
                cells.append(format(v * scale, fmt))
        status = str(m["status"].values[-1])
        ended = "ok" if status == "ok" else "ended early: " + status.split(":")[0]
        model_based = results[name].attrs.get("controller") == "computed_torque"
        label = f"{name} (model-based)" if model_based else name
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {ended} |")
    return "\n".join(lines)


def counted(ds: xr.Dataset) -> np.ndarray:
    """The trials a learning curve counts: every trial, or where a controller marks each
    trial's ``role`` (the ILC family, docs/ilc.md) its nominal ones (``ilc_gradient``: one per
    iteration; its perturbed rollouts are experiments, not results)."""
    if "role" in ds:
        return np.asarray(ds["role"].values == "nominal")
    return np.ones(ds.sizes["trial"], bool)


def learning_table(results: dict[str, xr.Dataset], factor: float = 10.0) -> str:
    """What each controller's learning did (markdown): RMS and peak PMA error on ``[rho, T]`` of
    the first and the last counted trial (:func:`counted`; ``ilc_gradient`` counts iterations),
    their ratio, the first trial (``ilc_gradient``: iteration) whose RMS is ``factor`` times
    lower than the first's, numbered among all the run's trials (an excitation trial counts;
    ``-``: none in the run), and the trials that ended early."""
    lines = ["| controller | counted | RMS PMA first (mm) | last | reduction | peak PMA first (mm) "
             f"| last | reduction | to {factor:g}x RMS | ended early |", "|---" * 10 + "|"]
    for name, ds in results.items():
        m = metrics(ds)
        keep = counted(ds)
        r, p = m["rms_s1_pma"].values[keep], m["max_s1_pma"].values[keep]
        what = "nominal (iterations)" if "iteration" in ds else "trials"
        trial = ds["trial"].values  # trial numbers, from 1
        early = [int(k) for k, st in zip(trial, ds["status"].values, strict=True) if st != "ok"]
        if not (r.size and np.isfinite(r[0]) and np.isfinite(r[-1]) and r[-1] > 0):
            lines.append(f"| {name} | {r.size} {what} | - | - | - | - | - | - | - | {early} |")
            continue
        # where: the iteration, or the trial counting every trial the run made (an excitation
        # trial is one the arm had to run)
        where = ds["iteration"].values[keep] if "iteration" in ds else trial[keep]
        hit = where[np.nonzero(r <= r[0] / factor)[0]]
        lines.append(f"| {name} | {r.size} {what} | {r[0] * 1e3:.3f} | {r[-1] * 1e3:.4f} | "
                     f"{r[0] / r[-1]:.1f}x | {p[0] * 1e3:.3f} | {p[-1] * 1e3:.4f} | "
                     f"{p[0] / p[-1]:.1f}x | {int(hit[0]) if hit.size else '-'} | "
                     f"{early if early else 'none'} |")
    return "\n".join(lines)
