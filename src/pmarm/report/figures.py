"""The paper's figures (Figs. 11-17) from saved results; plotting never recomputes a trial.

Every function takes datasets as written by :func:`pmarm.experiment.results.save` and returns a
:class:`matplotlib.figure.Figure`; :func:`write_all` saves them as PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from .._io import write_atomic
from ..control.registry import LawView
from ..experiment.results import masked, metrics

__all__ = ["write_all", "write_many", "FIGURES", "actuator_force"]

#: each registered controller's name on the figures (its descriptor's ``label``)
_LABEL = LawView(lambda law: law.label)


def _subplots(*args, figsize=None, **kw):
    """``(Figure, axes)`` like ``pyplot.subplots``, without pyplot: the figures of this module
    never touch the user's backend or pyplot's list of open figures (matplotlib's advice for
    library code); ``Figure.savefig`` renders them with Agg."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


def _which(ds: xr.Dataset) -> str:
    """``"<controller>, trial <k>"`` of a trial from :func:`_last`."""
    name = ds.attrs.get("controller", "")
    return f"{_LABEL.get(name, name)}, trial {int(ds['trial'])}"


def _ended(ds: xr.Dataset) -> str:
    """``""``, or how the trial ended when it ended early (said on the figure)."""
    status = str(ds["status"].values)
    return "" if status == "ok" else f"\nthe trial ended early: {status.split(':')[0]}"


def _last(ds: xr.Dataset) -> xr.Dataset:

    return masked(ds.isel(trial=[-1])).isel(trial=0)  # mask one trial, not all of them


def _proposed(results: dict[str, xr.Dataset]) -> xr.Dataset:
    """The proposed controller's results, or the first ones when it did not run."""
    return results.get("ilbc", next(iter(results.values())))


def fig11_reconstruction(results: dict[str, xr.Dataset]) -> Figure:
    ds = _last(next(iter(results.values())))
    fig, ax = _subplots(figsize=(6, 3.5))
    t = ds["time"]
    ax.plot(t, ds["x_c"].sel(channel="pma1"), label="desired $x_c$ (before)", color="tab:blue")
    ax.plot(t, ds["x_ref"].sel(channel="pma1"), label="reconstructed $x_g$", color="tab:red",
            ls="--")
    ax.axvline(ds.attrs["rho"], color="k", lw=0.8, ls=":", label=r"$\rho$")
    ax.set(xlabel="t (s)", ylabel="PMA 1 length (m)", title="Fig. 11 - trajectory reconstruction")
    ax.legend()
    fig.tight_layout()
    return fig


def _panels(ds: xr.Dataset, base: bool) -> list[tuple[list[str], str]]:
    """Channel groups to plot side by side: the SCARA joints (when the arm has them and
    ``base``), then each section's four PMAs; with their panel titles."""
    names = [str(c) for c in ds["channel"].values]
    joints = [c for c in names if c.startswith("scara")]
    n_pma = sum(c.startswith("pma") for c in names)
    groups = [(joints, "SCARA (rad)")] if base and joints else []
    for i in range(n_pma // 4):
        groups.append(([f"pma{j}" for j in range(4 * i + 1, 4 * i + 5)],
                       f"PMA {4 * i + 1}-{4 * i + 4}"))
    return [(chans, f"({chr(97 + k)}) {title}") for k, (chans, title) in enumerate(groups)]


def _grid(k: int, width: float = 4.0, height: float = 3.5):
    """``k`` axes, at most four a row."""
    cols = min(k, 4)
    rows = -(-k // cols)
    fig, axes = _subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    for ax in axes.ravel()[k:]:
        ax.set_visible(False)
    return fig, list(axes.ravel()[:k])


def fig12_tracking(results: dict[str, xr.Dataset]) -> Figure:
    ds = _last(_proposed(results))
    fig, axes = _subplots(1, 3, figsize=(12, 3.5))
    t = ds["time"]
    first = "scara1" if "scara1" in ds["channel"] else "pma2"
    for ax, ch in zip(axes, (first, "pma1", "pma3"), strict=True):
        unit = "rad" if ch.startswith("scara") else "m"
        ax.plot(t, ds["x_ref"].sel(channel=ch), label="reference $x_g$", color="tab:red")
        ax.plot(t, ds["q"].sel(channel=ch), label="measured", color="tab:blue", ls="--")
        ax.set(xlabel="t (s)", ylabel=f"{ch} ({unit})", title=ch)
    axes[0].legend()
    fig.suptitle(f"Fig. 12 - tracking ({_which(ds)}){_ended(ds)}")
    fig.tight_layout()
    return fig


def fig13_errors(results: dict[str, xr.Dataset]) -> Figure:
    """One panel for the SCARA joints (if any) and one per section."""
    ds = _last(_proposed(results))
    panels = _panels(ds, base=True)
    fig, axes = _grid(len(panels))
    t = ds["time"]
    s1 = ds["x_ref"] - ds["q"]
    for ax, (chans, title) in zip(axes, panels, strict=True):
        for ch in chans:
            ax.plot(t, s1.sel(channel=ch), label=ch, lw=1)
        ax.plot(t, ds["psi"], "k--", lw=0.8, label=r"$\pm\psi$")
        ax.plot(t, -ds["psi"], "k--", lw=0.8)
        lim = float(np.nanmax(np.abs(s1.sel(channel=chans))))
        if np.isfinite(lim) and lim > 0:
            ax.set_ylim(-1.5 * lim, 1.5 * lim)
        ax.set(xlabel="t (s)", title=title + (" (m)" if chans[0].startswith("pma") else ""))
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 13 - tracking errors $s_1$ with the bound $\\psi(t)$ ({_which(ds)})"
                 + _ended(ds))
    fig.tight_layout()
    return fig


def fig14_force(results: dict[str, xr.Dataset]) -> Figure:
    ds = next(iter(results.values()))
    fig, ax = _subplots(figsize=(6, 3.5))
    if "F_measured" in ds:  # contact scenario: the force measured at the tip, last trial
        ax.plot(ds["time"], _last(ds)["F_measured"], label="$F_{int}$ measured (last trial)")
    else:
        ax.plot(ds["time"], ds["F_int"], label="$F_{int}$")
    ax.axhline(ds.attrs["F_id"], color="tab:red", ls="--", label="$F_{id}$")
    ax.set(xlabel="t (s)", ylabel="force (N)",
           title="Fig. 14 - ideal static balance force $F_{id}$ (ISBF) and $F_{int}$")
    ax.legend()
    fig.tight_layout()
    return fig


def fig15_impedance(results: dict[str, xr.Dataset]) -> Figure:
    ds = next(iter(results.values()))
    fig, ax = _subplots(figsize=(6, 3.5))
    ax.plot(ds["time"], ds["x_d"], label="command $x_d$")
    ax.plot(ds["time"], ds["x_r"], label="desired $x_r = x_d - x_e$", ls="--")
    ax.set(xlabel="t (s)", ylabel="tip position (m)", title="Fig. 15 - impedance outer loop")
    ax.legend()
    fig.tight_layout()
    return fig


def fig16_inputs(results: dict[str, xr.Dataset]) -> Figure:
    """One panel per section."""
    ds = _last(_proposed(results))
    panels = _panels(ds, base=False)
    fig, axes = _grid(len(panels), width=5.0)
    for ax, (chans, title) in zip(axes, panels, strict=True):
        for ch in chans:
            ax.plot(ds["time"], ds["u"].sel(channel=ch), label=ch, lw=1)
        ax.set(xlabel="t (s)", ylabel="u (N)", title=title)
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 16 - input of each PMA ({_which(ds)}){_ended(ds)}")
    fig.tight_layout()
    return fig


def _pneumatic(results: dict[str, xr.Dataset]) -> xr.Dataset | None:
    """The results with chamber pressures to show: ``ilbc_practical``'s where it ran, else the
    proposed controller's, else any; None when no run had pneumatic actuators."""
    order = ["ilbc_practical", "ilbc", *results]
    return next((results[n] for n in order if n in results and "p" in results[n]), None)


def fig16_pressures(results: dict[str, xr.Dataset]) -> Figure:
    """Fig. 16 with pneumatic actuators: every PMA's chamber pressure (kPa), last trial, one
    panel per section, the supply's ``p_max`` dashed."""
    full = _pneumatic(results)
    ds = _last(full)
    panels = _panels(ds, base=False)
    fig, axes = _grid(len(panels), width=5.0)
    for ax, (chans, title) in zip(axes, panels, strict=True):
        for i, ch in enumerate(chans):  # dashed every other: symmetric PMAs overlap
            ax.plot(ds["time"], ds["p"].sel(pma=ch) / 1e3, label=ch, lw=1,
                    ls="--" if i % 2 else "-")
        ax.axhline(full.attrs["p_max"] / 1e3, color="k", ls="--", lw=0.8, label="$p_{max}$")
        ax.set(xlabel="t (s)", ylabel="chamber pressure (kPa)", title=title)
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 16 - pressure of each PMA ({_which(ds)}){_ended(ds)}")
    fig.tight_layout()
    return fig


def fig17_comparison(results: dict[str, xr.Dataset]) -> Figure:
    fig, axes = _subplots(1, 2, figsize=(10, 3.5))
    for ax, ch in zip(axes, ("pma1", "pma3"), strict=True):
        for name, ds in results.items():
            d = _last(ds)
            e = (d["x_ref"] - d["q"]).sel(channel=ch)
            ax.plot(d["time"], e, label=_LABEL.get(name, name), lw=1)
        d = _last(next(iter(results.values())))
        ax.plot(d["time"], d["psi"], "k--", lw=0.8, label=r"$\pm\psi$")
        ax.plot(d["time"], -d["psi"], "k--", lw=0.8)
        ax.set_ylim(-0.06, 0.06)
        ax.set(xlabel="t (s)", ylabel=f"{ch} error (m)", title=f"{ch}, last trial")
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 17 - controllers compared")
    fig.tight_layout()
    return fig


def learning_curve(results: dict[str, xr.Dataset]) -> Figure:
    """Peak error per trial (PMA, SCARA); trials a safeguard rejected are ringed. Where a
    controller identifies the elongation stiffness, a third panel shows the estimate per
    section and the learning step."""

    learners = {n: ds for n, ds in results.items() if "k_axial" in ds}
    fig, axes = _subplots(1, 3 if learners else 2, figsize=(15 if learners else 10, 3.5))
    ringed = False
    for name, ds in results.items():
        m = metrics(ds)
        k = m["trial"].values
        # the ILC family marks each trial's role: the curve is the nominal trials', and a law
        # with several rollouts per iteration counts iterations (docs/ilc.md)
        keep = (ds["role"].values == "nominal") if "role" in ds else np.ones(len(k), bool)
        x = ds["iteration"].values[keep] if "iteration" in ds else k[keep]
        bad = np.array([s != "learned" for s in ds["learning"].values]
                       if "learning" in ds and "role" not in ds else [False] * len(k), dtype=bool)
        label = _LABEL.get(name, name) + (" (per iteration)" if "iteration" in ds else "")
        for ax, var in zip(axes[:2], ("max_s1_pma", "max_s1_scara"), strict=True):
            shown = label
            if not np.isfinite(m[var].values[keep]).any():  # said, not drawn as nothing
                shown += ": no trial reached rho (nothing to draw)"
            ax.semilogy(x, m[var].values[keep], "o-", label=shown)
            if bad.any():
                ax.semilogy(k[bad], m[var].values[bad], "o", ms=11, mfc="none", color="red",
                            label=None if ringed else "rejected by the safeguard")
                ringed = True
    axes[0].set(xlabel="trial", ylabel=r"max $|s_1|$ on $[\rho, T]$ (m)", title="PMA")
    axes[1].set(xlabel="trial", ylabel=r"max $|s_1|$ on $[\rho, T]$ (rad)", title="SCARA")
    axes[0].legend(fontsize=7)
    if learners:
        ax = axes[2]
        step_ax = ax.twinx()
        for name, ds in learners.items():
            k = ds["trial"].values
            for i, sec in enumerate(ds["section"].values):
                ax.plot(k, ds["k_axial"].values[:, i], "o-", ms=3,
                        label=f"{_LABEL.get(name, name)}: section {sec}")
            step_ax.step(k, ds["learning_step"].values, "k--", where="post", lw=1)
        step_ax.set(ylabel="learning step (dashed)", ylim=(0, 1.05))
        ax.set(xlabel="trial", ylabel="N/m per PMA", title="elongation stiffness identified")
        ax.legend(fontsize=7)
    for ax in axes:
        ax.xaxis.get_major_locator().set_params(integer=True)
    fig.suptitle("Learning curve")
    fig.tight_layout()
    return fig


FIGURES = {
    "fig11_reconstruction": fig11_reconstruction,
    "fig12_tracking": fig12_tracking,
    "fig13_errors": fig13_errors,
    "fig14_force": fig14_force,
    "fig15_impedance": fig15_impedance,
    "fig16_inputs": fig16_inputs,
    "fig16_pressures": fig16_pressures,
    "fig17_comparison": fig17_comparison,
    "learning_curve": learning_curve,
}


def actuator_force(model, pressures=None, lengths=None) -> Figure:
    """A PMA model's axial force against length at several pressures (docs/actuation.md):
    ``model`` has ``force(p, l)``, ``p_max`` and ``length_range`` (e.g.
    :class:`pmarm.actuators.ExtensorMcKibben`); ``pressures`` in Pa (default: 5 from 0 to
    ``p_max``)."""
    if pressures is None:
        pressures = np.linspace(0.0, model.p_max, 5)
    if lengths is None:
        lengths = np.linspace(*model.length_range, 101)
    fig, ax = _subplots(figsize=(6, 3.8))
    for p in pressures:
        ax.plot(lengths, model.force(p, lengths), label=f"{p / 1e3:.0f} kPa")
    ax.set_xlabel("PMA length (m)")
    ax.set_ylabel("axial force (N, extending)")
    ax.set_title(type(model).__name__)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _write(results: dict[str, xr.Dataset], out: Path, names: list[str]) -> list[Path]:
    import io

    paths = []
    for name in names:
        fig = FIGURES[name](results)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        path = out / f"{name}.png"
        write_atomic(path, buf.getvalue())
        paths.append(path)
    return paths


def write_all(results: dict[str, xr.Dataset], out: str | Path, jobs: int | None = None
              ) -> list[Path]:
    """Save every figure as ``out/<name>.png`` (atomic; ``fig16_pressures`` only for runs with
    pneumatic actuators); returns the paths.

    ``jobs`` processes draw them side by side (default: one per core, where the platform can
    fork: the children see ``results`` without copying or re-importing anything).
    """
    return write_many([(results, out)], jobs)[0]


def write_many(runs: list[tuple[dict[str, xr.Dataset], str | Path]], jobs: int | None = None
               ) -> list[list[Path]]:
    """:func:`write_all` of several folders at once, ``runs`` ``[(results, out), ...]``: one
    pool of ``jobs`` forked processes draws every figure of every folder, the longest first,
    each to the first free process, so the processes finish together and no folder waits for
    another's pool to start; returns each folder's paths, in the order of ``runs``."""
    import multiprocessing as mp
    import os
    from concurrent.futures import ProcessPoolExecutor

    tasks = []  # (run, folder, figure)
    for i, (results, out) in enumerate(runs):
        names = [n for n in FIGURES if n != "fig16_pressures" or _pneumatic(results) is not None]
        tasks += [(i, Path(out), name) for name in names]
    jobs = min(len(tasks), jobs or os.cpu_count() or 1)
    if jobs <= 1 or "fork" not in mp.get_all_start_methods():
        done = [_write(runs[i][0], out, [name])[0] for i, out, name in tasks]
    else:
        global _FORKED
        order = sorted(range(len(tasks)), reverse=True,
                       key=lambda t: _SECONDS.get(tasks[t][2], max(_SECONDS.values())))
        _FORKED = [results for results, _ in runs]  # inherited by the children, never pickled
        try:
            with ProcessPoolExecutor(jobs, mp_context=mp.get_context("fork")) as pool:
                drawn = dict(zip(order, pool.map(_write_forked, [tasks[t] for t in order]),
                                 strict=True))
        finally:
            _FORKED = None
        done = [drawn[t] for t in range(len(tasks))]
    paths: list[list[Path]] = [[] for _ in runs]
    for (i, _, _), path in zip(tasks, done, strict=True):
        paths[i].append(path)
    return paths


#: about how long each figure takes to draw and save (s, one core, the paper's reproduction):
#: the order in which :func:`write_many` hands them out (over every folder); a figure not
#: listed counts as the longest
_SECONDS = {"fig11_reconstruction": 0.26, "fig12_tracking": 0.45, "fig13_errors": 0.49,
            "fig14_force": 0.14, "fig15_impedance": 0.18, "fig16_inputs": 0.36,
            "fig16_pressures": 0.4, "fig17_comparison": 0.7, "learning_curve": 0.66}


_FORKED: list | None = None


def _write_forked(task: tuple[int, Path, str]) -> Path:
    i, out, name = task
    return _write(_FORKED[i], out, [name])[0]
