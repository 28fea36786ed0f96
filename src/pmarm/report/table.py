"""Tables of a run (read results, never recompute): as text (``summary.txt``), as pandas
DataFrames and as CSV beside them (``summary.csv``, ``<controller>_trials.csv``)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..experiment.results import metrics

__all__ = ["trial_table", "trial_frame", "paper_comparison", "comparison_table", "comparison_frame",
           "learning_table", "learning_frame", "learning_formats", "counted", "cell", "write_csv",
           "row_label", "early_reason"]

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


#: the columns of :func:`trial_frame`: (metric, header, text-table width)
_TRIAL = (
    ("max_s1_pma", "max|s1| PMA", 12), ("max_s1_scara", "max|s1| SCARA", 14),
    ("rms_s1_pma", "RMS PMA", 10), ("rms_s1_scara", "RMS SCARA", 10),
    ("final_s1_pma", "|s1(T)| PMA", 12), ("final_s1_scara", "|s1(T)| SCARA", 14),
    ("psi_violations", ">=psi", 6), ("max_u_pma", "max|u| PMA", 11),
    ("max_u_scara", "max|u| SCARA", 12), ("saturated_steps", "saturated", 9),
    ("late_steps", "late", 6), ("max_lateness", "worst late", 10),  # real-time trials
)
#: units of the :func:`trial_frame` columns (CSV headers carry them)
_TRIAL_UNITS = {"max_s1_pma": "m", "max_s1_scara": "rad", "rms_s1_pma": "m",
                "rms_s1_scara": "rad", "final_s1_pma": "m", "final_s1_scara": "rad",
                "psi_violations": "samples", "max_u_pma": "N", "max_u_scara": "N m",
                "saturated_steps": "samples", "late_steps": "samples", "max_lateness": "s"}


def trial_frame(ds: xr.Dataset):
    """One row per trial (index ``trial``, from 1) of a controller's results: the figures the
    paper reports, PMA (m) and SCARA (rad) apart, the largest input, the steps a pneumatic
    stage could not make (where it ran) and the status; a pandas DataFrame whose headers
    name the unit (``"max|s1| PMA (m)"``). What :func:`trial_table` prints and
    ``<controller>_trials.csv`` holds."""
    import pandas as pd

    m = metrics(ds)
    cols = {}
    for key, head, _ in _TRIAL:
        if key in m:
            v = m[key].values
            cols[f"{head} ({_TRIAL_UNITS[key]})"] = (v.astype(int) if key in _COUNTS
                                                     else v.astype(float))
    cols["status"] = [str(s) for s in m["status"].values]
    return pd.DataFrame(cols, index=pd.Index(np.arange(1, m.sizes["trial"] + 1), name="trial"))


#: columns that count samples (integers)
_COUNTS = ("psi_violations", "saturated_steps", "late_steps")


def trial_table(name: str, ds: xr.Dataset) -> str:
    """One row per trial: the figures the paper reports, PMA (m) and SCARA (rad) apart
    (:func:`trial_frame`, as text)."""
    fr = trial_frame(ds)
    keys = [(k, h, w) for k, h, w in _TRIAL if f"{h} ({_TRIAL_UNITS[k]})" in fr]
    rows = [f"{name}\n{'trial':>5} " + " ".join(f"{h:>{w}}" for _, h, w in keys) + "  status"]

    def f(v, w):
        return f"{v:>{w}.3e}" if np.isfinite(v) else f"{'-':>{w}}"

    for trial, r in fr.iterrows():
        cells = [f"{int(r[c]):>{w}}" if k in _COUNTS else f(float(r[c]), w)
                 for k, h, w in keys for c in [f"{h} ({_TRIAL_UNITS[k]})"]]
        rows.append(f"{trial:>5} " + " ".join(cells) + f"  {r['status']}")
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


def comparison_frame(results: dict[str, xr.Dataset]):
    """Every row's last counted trial side by side (:func:`comparison_table`'s figures,
    unrounded, in the units its headers name), a pandas DataFrame indexed by the row label
    (``"ilbc (model-based)"`` for the computed-torque bound), with the samples at ``psi``
    over all trials and the last trial's status (``ok`` or ``ended early: <why>``). What
    ``summary.csv`` holds; a metric a row does not have is NaN."""
    import pandas as pd

    ms = {name: metrics(ds) for name, ds in results.items()}
    psi = {name: m["psi_violations"].sum() for name, m in ms.items() if "psi_violations" in m}
    ms = {name: m.isel(trial=counted(results[name])) for name, m in ms.items()}
    cols = [c for c in _COMPARE if any(c[0] in m for m in ms.values())]
    data, labels = {c[1]: [] for c in cols}, []
    data["last trial"] = []
    for name, m in ms.items():
        for key, head, scale, fmt in cols:
            if key not in m:
                data[head].append(np.nan)
                continue
            v = float(psi[name] if key == "psi_violations" else m[key].isel(trial=-1))
            data[head].append(v if fmt == "d" else v * scale)
        status = str(m["status"].values[-1])
        data["last trial"].append("ok" if status == "ok" else "ended early: " + early_reason(status))
        model_based = results[name].attrs.get("controller") == "computed_torque"
        labels.append(f"{name} (model-based)" if model_based else name)
    fr = pd.DataFrame(data, index=pd.Index(labels, name="controller"))
    for _, head, _, fmt in cols:
        if fmt == "d" and fr[head].notna().all():
            fr[head] = fr[head].astype(int)
    return fr


def comparison_table(results: dict[str, xr.Dataset]) -> str:
    """Every controller's last trial side by side (markdown): RMS, peak and final error on
    ``[rho, T]`` for the PMAs and the SCARA joints, effort, total variation of ``u``, the last
    trial's convergence rate, samples at ``psi`` over all trials and, where a force loop ran,
    the force error (:func:`comparison_frame`, as text). Errors and effort say where a law
    wins and where it loses: no single figure ranks them. ``results`` maps a row label to a
    dataset (the label may say more than the controller, e.g. ``"ilbc, tuned gains"``)."""
    fr = comparison_frame(results)
    cols = [c for c in _COMPARE if c[1] in fr]
    lines = ["| controller | " + " | ".join(c[1] for c in cols) + " | last trial |",
             "|---" * (len(cols) + 2) + "|"]
    for label, r in fr.iterrows():
        cells = [cell(r[head], fmt) for _, head, _, fmt in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {r['last trial']} |")
    return "\n".join(lines)


def early_reason(status) -> str:
    """A status's reason (up to the first ``:``), ``""`` for ``"ok"``."""
    status = str(status)
    return "" if status == "ok" else status.split(":")[0]


def cell(v, fmt: str) -> str:
    """A table's number as the text and HTML tables show it (``-`` for a missing one)."""
    v = float(v)
    if not np.isfinite(v):
        return "-"
    return str(int(v)) if fmt == "d" else format(v, fmt)


def write_csv(out, results: dict[str, xr.Dataset], stems: dict[str, str] | None = None) -> list:
    """Write ``out/summary.csv`` (:func:`comparison_frame` of ``results``),
    ``out/learning.csv`` (:func:`learning_frame`) and, for each
    ``stems`` entry (row label -> file stem, e.g. ``{"ilbc": "ilbc"}``), its trials,
    ``out/<stem>_trials.csv`` (:func:`trial_frame`); atomically; the paths."""
    from pathlib import Path

    from .._io import write_atomic

    out = Path(out)
    paths = [out / "summary.csv", out / "learning.csv"]
    write_atomic(paths[0], comparison_frame(results).to_csv().encode())
    write_atomic(paths[1], learning_frame(results).to_csv().encode())
    for label, stem in (stems or {}).items():
        paths.append(out / f"{stem}_trials.csv")
        write_atomic(paths[-1], trial_frame(results[label]).to_csv().encode())
    return paths


def row_label(name: str, plan: dict) -> str:
    """The row of controller ``name`` of a folder whose ``run.json`` is ``plan``, in the
    tables: the name, and the folder's label where it has one (``"pd, tuned gains"``)."""
    return f"{name}, {plan['label']}" if plan.get("label") else name


def counted(ds: xr.Dataset) -> np.ndarray:
    """The trials a learning curve counts: every trial, or where a controller marks each
    trial's ``role`` (the ILC family, docs/ilc.md) its nominal ones (``ilc_gradient``: one per
    iteration; its perturbed rollouts are experiments, not results)."""
    if "role" in ds:
        return np.asarray(ds["role"].values == "nominal")
    return np.ones(ds.sizes["trial"], bool)


def learning_frame(results: dict[str, xr.Dataset], factor: float = 10.0):
    """What each row's learning did, a pandas DataFrame indexed by the row label: how many
    trials it counts (:func:`counted`; ``ilc_gradient`` counts iterations), the RMS and peak
    PMA error on ``[rho, T]`` of the first and the last counted trial (mm) and their ratio,
    the first trial (``ilc_gradient``: iteration) whose RMS is ``factor`` times lower than the
    first's, numbered among all the run's trials (an excitation trial counts; NaN: none in the
    run), and the trials that ended early. What :func:`learning_table` prints and
    ``learning.csv`` holds; NaN where a row has no finite first or last error."""
    import pandas as pd

    cols = ("counted", "unit", "RMS PMA first (mm)", "RMS PMA last (mm)", "RMS reduction",
            "peak PMA first (mm)", "peak PMA last (mm)", "peak reduction",
            f"to {factor:g}x RMS", "ended early")
    data = {c: [] for c in cols}
    for ds in results.values():
        m = metrics(ds)
        keep = counted(ds)
        r, p = m["rms_s1_pma"].values[keep], m["max_s1_pma"].values[keep]
        trial = ds["trial"].values  # trial numbers, from 1
        early = [int(k) for k, st in zip(trial, ds["status"].values, strict=True) if st != "ok"]
        nan = float("nan")
        row = [r.size, "nominal (iterations)" if "iteration" in ds else "trials"]
        if r.size and np.isfinite(r[0]) and np.isfinite(r[-1]) and r[-1] > 0:
            # where: the iteration, or the trial counting every trial the run made (an
            # excitation trial is one the arm had to run)
            where = ds["iteration"].values[keep] if "iteration" in ds else trial[keep]
            hit = where[np.nonzero(r <= r[0] / factor)[0]]
            row += [r[0] * 1e3, r[-1] * 1e3, r[0] / r[-1], p[0] * 1e3, p[-1] * 1e3, p[0] / p[-1],
                    int(hit[0]) if hit.size else nan]
        else:
            row += [nan] * 7
        row.append(" ".join(map(str, early)))
        for c, v in zip(cols, row, strict=True):
            data[c].append(v)
    return pd.DataFrame(data, index=pd.Index(list(results), name="controller"))


def learning_formats(factor: float = 10.0) -> dict:
    """How the learning table (:func:`learning_table`, the results page) shows each number
    column of :func:`learning_frame`."""
    return {"counted": "d", "RMS PMA first (mm)": ".3f", "RMS PMA last (mm)": ".4f",
            "RMS reduction": ".1f", "peak PMA first (mm)": ".3f", "peak PMA last (mm)": ".4f",
            "peak reduction": ".1f", f"to {factor:g}x RMS": "d"}


def learning_table(results: dict[str, xr.Dataset], factor: float = 10.0) -> str:
    """What each controller's learning did (markdown; :func:`learning_frame` as text): RMS and
    peak PMA error on ``[rho, T]`` of the first and the last counted trial, their ratio, the
    first trial whose RMS is ``factor`` times lower than the first's (``-``: none in the run),
    and the trials that ended early."""
    fr = learning_frame(results, factor)
    fmt = learning_formats(factor)
    lines = ["| controller | counted | RMS PMA first (mm) | last | reduction | peak PMA first (mm) "
             f"| last | reduction | to {factor:g}x RMS | ended early |", "|---" * 10 + "|"]
    for name, r in fr.iterrows():
        early = [int(k) for k in r["ended early"].split()]
        head = f"| {name} | {r['counted']} {r['unit']} | "
        if not np.isfinite(r["RMS PMA first (mm)"]):
            lines.append(head + f"- | - | - | - | - | - | - | {early} |")
            continue
        shown = [cell(r[c], fmt[c]) + ("x" if "reduction" in c else "")
                 for c in list(fmt)[1:]]  # after "counted", in the frame's order
        lines.append(head + " | ".join(shown) + f" | {early if early else 'none'} |")
    return "\n".join(lines)
