"""The paper's figures (Figs. 11-17) from saved results; plotting never recomputes a trial.

Every function takes datasets as written by :func:`pmarm.experiment.results.save` and returns a
:class:`matplotlib.figure.Figure`; :func:`write_all` saves them as PNG.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .._io import write_atomic
from ..control.registry import LawView
from ..experiment.results import masked, metrics
from .table import early_reason

__all__ = ["write_all", "write_many", "FIGURES", "actuator_force", "colour", "early_end",
           "has_learning_curve"]

#: each registered controller's name on the figures (its descriptor's ``label``)
_LABEL = LawView(lambda law: law.label)


def _subplots(*args, figsize=None, **kw):
    """``(Figure, axes)`` like ``pyplot.subplots``, without pyplot: the figures of this module
    never touch the user's backend or pyplot's list of open figures (matplotlib's advice for
    library code); ``Figure.savefig`` renders them with Agg."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


#: where :func:`_legend` may put a legend, in matplotlib's order for ``loc="best"`` (its first
#: free candidate wins a tie), with the box's anchor as fractions of the axes
_CORNERS = {"upper right": (1.0, 1.0), "upper left": (0.0, 1.0), "lower left": (0.0, 0.0),
            "lower right": (1.0, 0.0), "center left": (0.0, 0.5), "center right": (1.0, 0.5),
            "lower center": (0.5, 0.0), "upper center": (0.5, 1.0)}


def _legend(ax, *args, **kw):
    """``ax.legend(*args, **kw)`` in the corner its lines and patches cross least, chosen on
    a thinned copy of them (at most 400 vertices of each, and points along the segments
    between them; matplotlib's ``loc="best"`` tests every vertex of every line against every
    candidate box, about a quarter of a figure's drawing time with 5 s trials at 2 kHz), with
    the legend's box estimated from its entries. A ``loc`` given is used as it is."""
    if "loc" in kw:
        return ax.legend(*args, **kw)
    labels = args[1] if len(args) > 1 else ax.get_legend_handles_labels()[1]
    if not labels:
        return ax.legend(*args, **kw)
    from matplotlib.font_manager import FontProperties

    size = FontProperties(size=kw.get("fontsize")).get_size_in_points()
    ncol = kw.get("ncol", 1)
    rows = -(-len(labels) // ncol)
    longest = max(len(str(label)) for label in labels)
    fig_w, fig_h = ax.figure.get_size_inches()
    box = ax.get_position()
    w_pt, h_pt = box.width * fig_w * 72.0, box.height * fig_h * 72.0
    width = min(1.0, ncol * (0.55 * longest + 4.0) * size / w_pt)
    height = min(1.0, (1.25 * rows + 0.8) * size / h_pt)
    ax.get_xlim(), ax.get_ylim()  # the limits autoscaling gives, before the transforms are read
    to_axes = ax.transAxes.inverted()
    points = []
    for artist in [*ax.get_lines(), *ax.patches]:
        if isinstance(artist, Line2D):  # its own transform: an axhline's x is in axes units
            xy = np.asarray(artist.get_xydata(), dtype=float)
        else:  # a bar, a histogram's steps: the outline of the patch
            xy = np.asarray(artist.get_path().vertices, dtype=float)
        if xy.ndim != 2 or not len(xy):
            continue
        xy = xy[:: max(1, len(xy) // 400)]
        xy = xy[np.isfinite(xy).all(axis=1)]
        if not len(xy):
            continue
        xy = (artist.get_transform() + to_axes).transform(xy)
        if len(xy) > 1:  # along each segment, so that a long straight one still counts
            steps = np.linspace(0.0, 1.0, max(2, 400 // len(xy)), endpoint=False)
            xy = np.vstack([(xy[:-1, None, :] + steps[None, :, None]
                             * np.diff(xy, axis=0)[:, None, :]).reshape(-1, 2), xy[-1:]])
        points.append(xy)
    if not points:
        return ax.legend(*args, **kw)
    pts = np.concatenate(points)
    pad = 0.02
    best, fewest = "upper right", None
    for loc, (fx, fy) in _CORNERS.items():
        x0 = min(max(fx * (1.0 - width), pad), 1.0 - width - pad) if width < 1 - 2 * pad else 0.0
        y0 = min(max(fy * (1.0 - height), pad), 1.0 - height - pad) if height < 1 - 2 * pad else 0.0
        inside = int(np.count_nonzero((pts[:, 0] >= x0) & (pts[:, 0] <= x0 + width)
                                      & (pts[:, 1] >= y0) & (pts[:, 1] <= y0 + height)))
        if fewest is None or inside < fewest:
            best, fewest = loc, inside
    return ax.legend(*args, loc=best, **kw)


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


#: the colours of the registered controllers, in the registry's order (``C0`` for ``ilbc``,
#: ``C1`` ``iilsmc``, ``C2`` ``pd``, ...), and of controllers of your own (by their name's
#: CRC-32): one colour per controller in every figure and every folder
_PALETTE = tuple(f"C{i}" for i in range(10))
_OWN = ("#17becf", "#bcbd22", "#8c6d31", "#7b4173", "#393b79", "#637939", "#843c39", "#5254a3")


def colour(name: str) -> str:
    """The colour of controller ``name`` on every figure: the registry's order for the laws
    registered (:data:`pmarm.control.registry.LAWS`), a fixed colour of the name for others."""
    import zlib

    from ..control.registry import LAWS

    names = list(LAWS)
    if name in names and names.index(name) < len(_PALETTE):
        return _PALETTE[names.index(name)]
    return _OWN[zlib.crc32(str(name).encode()) % len(_OWN)]


def early_end(ds: xr.Dataset) -> tuple[float, str] | None:
    """``None`` for a trial (of :func:`_last`) that ran to ``T``; else the time of its last
    sample and why it ended (its status up to the first ``:``, with the channel it names)."""
    status = str(ds["status"].values)
    if status == "ok":
        return None
    valid = np.asarray(ds["valid"].values, bool)
    t = ds["time"].values
    t_end = float(t[valid][-1]) if valid.any() else float(t[0])
    why = early_reason(status)
    on = re.search(r" on (SCARA joint \d+|PMA \d+)", status)
    return t_end, why + (f" on {on.group(1)}" if on and on.group(1) not in why else "")


def _mark_end(ax, ds: xr.Dataset, colour: str = "k", y=None, line: bool = True) -> None:
    """Where a trial that ended early ended, on an axis that draws it: a dotted vertical line
    with the reason (``line``), and, with ``y`` (the series drawn), an ``X`` on the last sample
    drawn, with the reason beside it when there is no line."""
    end = early_end(ds)
    if end is None:
        return
    t_end, why = end
    if line:
        ax.axvline(t_end, color=colour, ls=":", lw=1.0, gid="ended")
        ax.annotate(f"ended: {why}", xy=(t_end, 0.02), xycoords=("data", "axes fraction"),
                    xytext=(-2, 0), textcoords="offset points", rotation=90, ha="right",
                    va="bottom", fontsize=6.5, color=colour, gid="ended")
    if y is not None:
        y = np.asarray(y, float)
        finite = np.flatnonzero(np.isfinite(y))
        if finite.size:
            k = finite[-1]
            x_end = ds["time"].values[k]
            ax.plot([x_end], [y[k]], "X", color=colour, ms=8, mec="k", mew=0.6, gid="ended",
                    label=f"_ended: {why}")
            if not line:  # the reason's first words: the legend says the rest
                ax.annotate(why.split(" at t=")[0], xy=(x_end, y[k]),
                            xytext=(6, -4), textcoords="offset points", ha="left", va="top",
                            fontsize=6.5, color=colour, gid="ended")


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


#: the PMA of each section a figure that shows one channel per section draws (1-4 in the
#: section: 1 is the section's PMA at beta = 0, PMA 1 of the paper's Figs. 12 and 17)
SHOWN_PMA = 1


def _by_section(ds: xr.Dataset, base: bool = True, pma: int = SHOWN_PMA
                ) -> list[tuple[list[str], str]]:
    """One channel group per panel: the SCARA joints (when the arm has them and ``base``), then
    PMA ``pma`` of every section, base to tip; with their panel titles."""
    names = [str(c) for c in ds["channel"].values]
    joints = [c for c in names if c.startswith("scara")]
    n_pma = sum(c.startswith("pma") for c in names)
    groups = [(joints, "SCARA joints")] if base and joints else []
    for i in range(n_pma // 4):
        j = 4 * i + pma
        groups.append(([f"pma{j}"], f"section {i + 1}: PMA {j}"
                       + (" (tip)" if i == n_pma // 4 - 1 and i else "")))
    return [(chans, f"({chr(97 + k)}) {title}") for k, (chans, title) in enumerate(groups)]


def _unit(ch: str) -> str:
    return "rad" if ch.startswith("scara") else "m"


def _grid(k: int, width: float = 4.0, height: float = 3.5):
    """``k`` axes, at most four a row."""
    cols = min(k, 4)
    rows = -(-k // cols)
    fig, axes = _subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    for ax in axes.ravel()[k:]:
        ax.set_visible(False)
    return fig, list(axes.ravel()[:k])


#: line colours of the channels of one panel: (first series, second series) per channel
_PAIRS = (("tab:blue", "tab:red"), ("tab:cyan", "tab:orange"), ("tab:purple", "tab:olive"),
          ("tab:green", "tab:brown"))


def _two_series(results, title: str, first: tuple[str, str, str], second: tuple[str, str, str]
                ) -> Figure:
    """Figs. 11 and 12: per panel of :func:`_by_section`, two series of each channel,
    ``(variable, label, line style)`` each, a legend in every panel."""
    ds = _last(results)
    panels = _by_section(ds)
    fig, axes = _grid(len(panels))
    t = ds["time"]
    for ax, (chans, ptitle) in zip(axes, panels, strict=True):
        for ch, cols in zip(chans, _PAIRS, strict=False):
            pre = f"{ch}: " if len(chans) > 1 else ""
            for (var, label, ls), c in zip((first, second), cols, strict=True):
                ax.plot(t, ds[var].sel(channel=ch), label=pre + label, color=c, ls=ls)
        if first[0] == "x_c":
            ax.axvline(ds.attrs["rho"], color="k", lw=0.8, ls=":", label=r"$\rho$")
        kind = "angle" if chans[0].startswith("scara") else "length"
        ax.set(xlabel="t (s)", ylabel=f"{kind} ({_unit(chans[0])})", title=ptitle)
        _mark_end(ax, ds, y=ds["q"].sel(channel=chans[0]).values if first[0] != "x_c" else None)
        _legend(ax, fontsize=7)
    fig.suptitle(f"{title} ({_which(ds)}){_ended(ds)}")
    fig.tight_layout()
    return fig


def fig11_reconstruction(results: dict[str, xr.Dataset]) -> Figure:
    """The desired trajectory before (``x_c``) and after (``x_g``) the reconstruction: the SCARA
    joints, then one PMA of every section (:data:`SHOWN_PMA`)."""
    return _two_series(next(iter(results.values())), "Fig. 11 - trajectory reconstruction",
                       ("x_c", "desired $x_c$ (before)", "-"),
                       ("x_ref", "reconstructed $x_g$", "--"))


def fig12_tracking(results: dict[str, xr.Dataset]) -> Figure:
    """The reference ``x_g`` and the measured motion: the SCARA joints, then one PMA of every
    section (:data:`SHOWN_PMA`), base to tip."""
    return _two_series(_proposed(results), "Fig. 12 - tracking",
                       ("x_ref", "reference $x_g$", "-"), ("q", "measured", "--"))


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
        unit = _unit(chans[0])
        ax.set(xlabel="t (s)", ylabel=f"$s_1 = x_g - x_1$ ({unit})",
               title=title + (" (m)" if unit == "m" else ""))
        _mark_end(ax, ds)
        _legend(ax, fontsize=7)
    fig.suptitle(f"Fig. 13 - tracking errors $s_1$ with the bound $\\psi(t)$ ({_which(ds)})"
                 + _ended(ds))
    fig.tight_layout()
    return fig


def fig14_force(results: dict[str, xr.Dataset]) -> Figure:
    ds = next(iter(results.values()))
    fig, ax = _subplots(figsize=(6, 3.5))
    if "F_measured" in ds:  # contact scenario: the force measured at the tip, last trial
        last = _last(ds)
        ax.plot(ds["time"], last["F_measured"], label="$F_{int}$ measured (last trial)")
        _mark_end(ax, last, y=last["F_measured"].values)
    else:
        ax.plot(ds["time"], ds["F_int"], label="$F_{int}$")
    ax.axhline(ds.attrs["F_id"], color="tab:red", ls="--", label="$F_{id}$")
    ax.set(xlabel="t (s)", ylabel="force (N)",
           title="Fig. 14 - ideal static balance force $F_{id}$ (ISBF) and $F_{int}$")
    _legend(ax)
    fig.tight_layout()
    return fig


def _force_on_plant(ds: xr.Dataset) -> bool:
    """The prescribed ``[force]`` sinusoid pushes on the plant's tip in this run."""
    import tomllib

    try:
        return bool(tomllib.loads(ds.attrs["scenario"]).get("force", {}).get("on_plant", True))
    except (KeyError, tomllib.TOMLDecodeError):
        return True


def fig15_impedance(results: dict[str, xr.Dataset]) -> Figure:
    """The tip command ``x_d`` and the desired trajectory ``x_r = x_d - x_e`` the run used: in a
    contact run (``x_r_measured``), the one the controller followed, from the force measured
    at the tip in the last trial; else the one of the prescribed ``[force]`` ``F_int(t)``."""
    ds = next(iter(results.values()))
    contact = "x_r_measured" in ds
    fig, ax = _subplots(figsize=(6.5, 4.0) if contact else (6, 3.5))
    ax.plot(ds["time"], ds["x_d"], label="command $x_d$")
    title = "Fig. 15 - impedance outer loop"
    if contact:
        last = _last(ds)
        ax.plot(ds["time"], last["x_r_measured"], ls="--", gid="x_r_followed",
                label="desired $x_r = x_d - x_e$, followed\n($F_{int}$ measured at the tip, "
                      f"trial {int(last['trial'])})")
        _mark_end(ax, last, y=last["x_r_measured"].values)
        title += ("\n$x_e$ from the measured contact force; the prescribed [force] $F_{int}(t)$\n"
                  + ("also pushes on the tip" if _force_on_plant(ds)
                     else "is not applied (force.on_plant = false) and not drawn"))
    else:
        ax.plot(ds["time"], ds["x_r"], label="desired $x_r = x_d - x_e$", ls="--")
    ax.set(xlabel="t (s)", ylabel="tip position (m)")
    ax.set_title(title, **({"fontsize": 10} if contact else {}))
    _legend(ax)
    fig.tight_layout()
    return fig


#: the window (s) of the running mean and range :func:`fig16_inputs` draws of each input
INPUT_WINDOW = 0.02
_STYLES = ("-", "--", "-.", ":")


def _windowed(y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centred running mean, minimum and maximum over ``n`` samples of the finite prefix of
    ``y`` (a trial's samples; NaN after its end stays NaN)."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

    out = [np.full(y.shape, np.nan) for _ in range(3)]
    finite = np.isfinite(y)
    end = int(np.argmin(finite)) if not finite.all() else len(y)
    if end:
        v = y[:end]
        for o, f in zip(out, (uniform_filter1d, minimum_filter1d, maximum_filter1d),
                        strict=True):
            o[:end] = f(v, n, mode="nearest")
    return out[0], out[1], out[2]


def _window(t: np.ndarray) -> int:
    """The samples of :data:`INPUT_WINDOW` on the time axis ``t``."""
    step = float(t[1] - t[0]) if len(t) > 1 else 1.0
    return max(int(round(INPUT_WINDOW / step)), 1)


def _mean_and_band(ax, t, y, n: int, *, style: str, label: str, band: str | None,
                   alpha: float, **line):
    """``y``'s running mean over ``n`` samples (a line) and its range over them (a band in the
    line's colour, outlined by a point every quarter window); returns the line."""
    stride = max(n // 4, 1)
    mean, lo, hi = _windowed(y, n)
    drawn, = ax.plot(t, mean, lw=1.2, ls=style, label=label, zorder=3, **line)
    ax.fill_between(t[::stride], lo[::stride], hi[::stride], color=drawn.get_color(),
                    alpha=alpha, lw=0, zorder=2, label=band)
    return drawn


def _pneumatic_stage(ds: xr.Dataset) -> bool:
    """The run turned the commands into chamber pressures (``[actuator] kind = "pma"``)."""
    return "p" in ds and "p_cmd" in ds


def fig16_inputs(results: dict[str, xr.Dataset]) -> Figure:
    """One panel per section: each PMA's input ``u`` as its running mean over
    :data:`INPUT_WINDOW` (a line, one style per PMA) and its range over the same window (the
    band: the chattering). With the pneumatic stage ``u`` is the force commanded; the PMAs
    deliver the force of their chamber pressure (``pma_pressures``)."""
    ds = _last(_proposed(results))
    panels = _panels(ds, base=False)
    fig, axes = _grid(len(panels), width=5.0)
    t = ds["time"].values
    n = _window(t)
    ms = f"{INPUT_WINDOW * 1e3:g} ms"
    pneumatic = _pneumatic_stage(ds)
    what = "commanded force u" if pneumatic else "u"
    for ax, (chans, title) in zip(axes, panels, strict=True):
        for i, ch in enumerate(chans):
            _mean_and_band(ax, t, ds["u"].sel(channel=ch).values, n, style=_STYLES[i % 4],
                           label=f"{ch}", alpha=0.22,
                           band=f"range over {ms} (chattering)" if i == 0 else None)
        ax.set(xlabel="t (s)", ylabel=f"{what} (N)", title=title)
        _mark_end(ax, ds)
        handles, labels = ax.get_legend_handles_labels()
        order = sorted(range(len(labels)), key=lambda j: labels[j].startswith("range"))
        _legend(ax, [handles[j] for j in order], [labels[j] for j in order], fontsize=7)
    note = (f"lines: mean over {ms}; bands: range over {ms}"
            + ("\nu is the force commanded; the PMAs deliver the force of their chamber "
               "pressure (pma_pressures.png)" if pneumatic else ""))
    fig.suptitle(f"Fig. 16 - input of each PMA ({_which(ds)}){_ended(ds)}\n{note}")
    fig.tight_layout()
    return fig


def _pneumatic(results: dict[str, xr.Dataset]) -> xr.Dataset | None:
    """The results with chamber pressures to show: ``ilbc_practical``'s where it ran, else the
    proposed controller's, else any; None when no run had pneumatic actuators."""
    order = ["ilbc_practical", "ilbc", *results]
    return next((results[n] for n in order if n in results and "p" in results[n]), None)


def pma_pressures(results: dict[str, xr.Dataset]) -> Figure:
    """With pneumatic actuators (not a figure of the paper), last trial, one column per
    section: every PMA's chamber pressure ``p`` (top row, the supply's ``p_max`` dashed) and,
    below it, its valve command ``p_cmd`` (held over each step) as the running mean over
    :data:`INPUT_WINDOW` (line) and its range over the window (band), kPa."""
    full = _pneumatic(results)
    ds = _last(full)
    panels = _panels(ds, base=False)
    cols = len(panels)
    fig, grid = _subplots(2, cols, figsize=(5.0 * cols, 6.4), squeeze=False, sharex=True)
    t = ds["time"].values
    n = _window(t)
    ms = f"{INPUT_WINDOW * 1e3:g} ms"
    p_max = full.attrs["p_max"] / 1e3
    for k, (chans, title) in enumerate(panels):
        ax, cmd_ax = grid[0, k], grid[1, k]
        for i, ch in enumerate(chans):  # one style each: symmetric PMAs overlap
            line, = ax.plot(t, ds["p"].sel(pma=ch).values / 1e3, label=ch, lw=1,
                            ls=_STYLES[i % 4])
            if "p_cmd" in ds:
                _mean_and_band(cmd_ax, t, ds["p_cmd"].sel(pma=ch).values / 1e3, n,
                               style=_STYLES[i % 4], label=ch, alpha=0.18,
                               band=f"range over {ms}" if i == 0 else None,
                               color=line.get_color(), gid="p_cmd")
        for a in (ax, cmd_ax):
            a.axhline(p_max, color="k", ls="--", lw=0.8, label="$p_{max}$")
            a.set_ylim(0, 1.05 * p_max)
            _mark_end(a, ds)
            _legend(a, fontsize=6.5, ncol=2)
        ax.set(ylabel="chamber pressure $p$ (kPa)", title=title)
        cmd_ax.set(xlabel="t (s)", ylabel="valve command $p_{cmd}$ (kPa)",
                   title=f"{title[:4]}valve command, mean over {ms}")
    fig.suptitle("Chamber pressure $p$ and valve command $p_{cmd}$ of each PMA "
                 f"({_which(ds)}){_ended(ds)}")
    fig.tight_layout()
    return fig


def _real_time(results: dict[str, xr.Dataset]) -> dict[str, xr.Dataset]:
    """The runs of ``results`` that ran in real time on a device (with each step's lateness)."""
    return {name: ds for name, ds in results.items() if "lateness" in ds}


def real_time(results: dict[str, xr.Dataset]) -> Figure:
    """A run on a device (not a figure of the paper, docs/hardware.md): how late each control
    step started after its time, ms -- over the last trial (left) and as a histogram over every
    kept trial (right, log scale) -- with the limit beyond which a step counts as late
    (``hardware.late`` of a step) dashed."""
    runs = _real_time(results)
    fig, (ax, hist) = _subplots(1, 2, figsize=(11.0, 3.8))
    limit = None
    for name, ds in runs.items():
        last = _last(ds)
        valid = last["valid"].values
        t = last["time"].values[valid]
        ax.plot(t, 1e3 * last["lateness"].values[valid], lw=0.6, color=colour(name), label=name)
        every = ds["lateness"].values[ds["valid"].values]
        hist.hist(1e3 * every, bins=60, histtype="step", color=colour(name), log=True,
                  label=f"{name}: {int(ds['late_steps'].values.sum())} late of {every.size}")
        limit = 1e3 * float(ds["lateness"].attrs.get("late_beyond", 0.5 * ds.attrs["dt"]))
    for a in (ax, hist):
        if limit is not None:
            a.axvline(limit, color="k", ls="--", lw=0.8) if a is hist else a.axhline(
                limit, color="k", ls="--", lw=0.8, label="late beyond this")
        _legend(a, fontsize=7)
    ax.set(xlabel="t (s)", ylabel="lateness (ms)", title="each step's start after its time, "
                                                          "last trial")
    hist.set(xlabel="lateness (ms)", ylabel="steps", title="every kept trial")
    fig.suptitle("Real time: how late each control step started")
    fig.tight_layout()
    return fig


def fig17_comparison(results: dict[str, xr.Dataset]) -> Figure:
    """Every controller's tracking error on one PMA of every section (:data:`SHOWN_PMA`), one
    colour per controller (:func:`colour`); a trial that ended early ends in an ``X`` and says
    why."""
    first = _last(next(iter(results.values())))
    panels = _by_section(first, base=False)
    fig, axes = _grid(len(panels), width=5.0)
    for ax, (chans, title) in zip(axes, panels, strict=True):
        ch = chans[0]
        for name, ds in results.items():
            d = _last(ds)
            e = (d["x_ref"] - d["q"]).sel(channel=ch)
            end = early_end(d)
            label = _LABEL.get(name, name) + ("" if end is None else f" (ended: {end[1]})")
            c = colour(name)
            ax.plot(d["time"], e, label=label, lw=1, color=c)
            _mark_end(ax, d, colour=c, y=np.clip(e.values, -0.06, 0.06), line=False)
        ax.plot(first["time"], first["psi"], "k--", lw=0.8, label=r"$\pm\psi$")
        ax.plot(first["time"], -first["psi"], "k--", lw=0.8)
        ax.set_ylim(-0.06, 0.06)
        ax.set(xlabel="t (s)", ylabel=f"{ch} error $s_1$ (m)", title=f"{title}, last trial")
        _legend(ax, fontsize=7)
    fig.suptitle("Fig. 17 - controllers compared")
    fig.tight_layout()
    return fig


def _curve_points(ds: xr.Dataset) -> int:
    """How many points the learning curve draws of a controller (its nominal trials)."""
    return int(np.sum(ds["role"].values == "nominal")) if "role" in ds else ds.sizes["trial"]


def has_learning_curve(results: dict[str, xr.Dataset]) -> bool:
    """Some controller ran two trials (nominal ones) or more: a curve to draw. With one trial
    each there is none; :func:`write_many` then writes no ``learning_curve.png`` (the trial's
    figures of merit are in the folder's ``summary.txt``)."""
    return any(_curve_points(ds) >= 2 for ds in results.values())


def learning_curve(results: dict[str, xr.Dataset]) -> Figure:
    """Peak error per trial (PMA, SCARA where the arm has a base), one colour per controller;
    trials a safeguard rejected are ringed, trials that ended early crossed. Where a
    controller identifies the elongation stiffness, a panel shows the estimate per section and
    another the learning step. The legend sits below the panels."""
    learners = {n: ds for n, ds in results.items() if "k_axial" in ds}
    scara = any(str(c).startswith("scara") for ds in results.values()
                for c in ds["channel"].values)
    errors = [("max_s1_pma", "PMA", "m")] + ([("max_s1_scara", "SCARA", "rad")] if scara else [])
    k_panels = len(errors) + (2 if learners else 0)
    fig, axes = _subplots(1, k_panels, figsize=(4.4 * k_panels, 4.0), squeeze=False)
    axes = list(axes[0])
    handles: dict[str, object] = {}
    for name, ds in results.items():
        m = metrics(ds)
        k = m["trial"].values
        # the ILC family marks each trial's role: the curve is the nominal trials', and a law
        # with several rollouts per iteration counts iterations (docs/ilc.md)
        keep = (ds["role"].values == "nominal") if "role" in ds else np.ones(len(k), bool)
        x = ds["iteration"].values[keep] if "iteration" in ds else k[keep]
        bad = np.array([s != "learned" for s in ds["learning"].values]
                       if "learning" in ds and "role" not in ds else [False] * len(k), dtype=bool)
        early = np.array([str(s) != "ok" for s in ds["status"].values], dtype=bool)
        label = _LABEL.get(name, name) + (" (per iteration)" if "iteration" in ds else "")
        c = colour(name)
        for ax, (var, _, _) in zip(axes, errors, strict=False):
            y = m[var].values
            shown = label
            if not np.isfinite(y[keep]).any():  # said, not drawn as nothing
                why = sorted({early_reason(s) for s in ds["status"].values if str(s) != "ok"})
                shown += (": no trial reached rho (nothing to draw"
                          + (f"; ended early: {', '.join(why)})" if why else ")"))
            line, = ax.semilogy(x, y[keep], "o-", label=shown, color=c)
            if ax is axes[0]:
                handles[shown] = line
            marks = ((bad, "o", "rejected by the safeguard", {"ms": 11, "mfc": "none", "color": "red"}),
                     (early & np.isfinite(y), "X", "ended early (status in summary.txt)",
                      {"ms": 9, "color": "k", "gid": "ended"}))
            for which, fmt, what, style in marks:
                if which.any():  # the legend names each kind of mark once
                    mark, = ax.semilogy(k[which], y[which], fmt, label=what, **style)
                    handles.setdefault(what, mark)
    for ax, (_, title, unit) in zip(axes, errors, strict=False):
        ax.set(xlabel="trial", ylabel=rf"max $|s_1|$ on $[\rho, T]$ ({unit})", title=title)
    if learners:
        ax, step_ax = axes[len(errors)], axes[len(errors) + 1]
        styles = ("o-", "s--", "^-.", "v:", "D-", "P--")
        for name, ds in learners.items():
            k = ds["trial"].values
            c = colour(name)
            for i, sec in enumerate(ds["section"].values):
                ax.plot(k, ds["k_axial"].values[:, i], styles[i % len(styles)], ms=3, color=c,
                        label=f"{_LABEL.get(name, name)}: section {sec}")
            step_ax.step(k, ds["learning_step"].values, where="post", color=c, lw=1.2,
                         label=_LABEL.get(name, name))
            step_ax.plot(k, ds["learning_step"].values, "o", ms=3, color=c)
        ax.set(xlabel="trial", ylabel="N/m per PMA", title="elongation stiffness identified")
        _legend(ax, fontsize=7)
        step_ax.set(xlabel="trial", ylabel="learning step", ylim=(0, 1.05),
                    title="learning step of the update")
    for ax in axes:
        ax.xaxis.get_major_locator().set_params(integer=True)
    ncol = min(len(handles), 3)
    legend = fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=ncol,
                        fontsize=8, frameon=False)
    rows = -(-len(handles) // ncol)
    fig.suptitle("Learning curve")
    fig.tight_layout(rect=(0, 0.045 + 0.055 * rows, 1, 1))
    legend.set_gid("curves")
    return fig


FIGURES = {
    "fig11_reconstruction": fig11_reconstruction,
    "fig12_tracking": fig12_tracking,
    "fig13_errors": fig13_errors,
    "fig14_force": fig14_force,
    "fig15_impedance": fig15_impedance,
    "fig16_inputs": fig16_inputs,
    "pma_pressures": pma_pressures,
    "fig17_comparison": fig17_comparison,
    "learning_curve": learning_curve,
    "real_time": real_time,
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
    _legend(ax, fontsize=8)
    fig.tight_layout()
    return fig


def _drawn(name: str, results: dict[str, xr.Dataset]) -> bool:
    """Figure ``name`` has something to show for ``results``."""
    if name == "pma_pressures":
        return _pneumatic(results) is not None
    if name == "learning_curve":
        return has_learning_curve(results)
    if name == "real_time":
        return bool(_real_time(results))
    return True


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
    """Save every figure as ``out/<name>.png`` (atomic; ``pma_pressures`` only for runs with
    pneumatic actuators, ``learning_curve`` only where a controller ran two trials or more,
    :func:`has_learning_curve`, ``real_time`` only for a run on a device); returns the paths.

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
        names = [n for n in FIGURES if _drawn(n, results)]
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
_SECONDS = {"fig11_reconstruction": 0.6, "fig12_tracking": 0.6, "fig13_errors": 0.49,
            "fig14_force": 0.14, "fig15_impedance": 0.18, "fig16_inputs": 0.6,
            "pma_pressures": 1.2, "fig17_comparison": 0.8, "learning_curve": 0.8}


_FORKED: list | None = None


def _write_forked(task: tuple[int, Path, str]) -> Path:
    i, out, name = task
    return _write(_FORKED[i], out, [name])[0]
