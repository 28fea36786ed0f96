"""A picture of the arm without a physics engine: its backbone (``Arm.backbone``) in 3D.

:func:`plot_arm` draws a saved trial's backbone at chosen times, the measured shape (solid)
beside the reference's (dashed); :func:`animate_arm` writes the same as a GIF (matplotlib's
Pillow writer; Pillow comes with matplotlib). Both read results as saved (``pmarm.load``), never
rerun a trial, and draw in the arm's base frame (the SCARA joints, if any, are not drawn).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from .._io import write_with
from ..experiment.results import check_trial, masked, sample_step
from ..experiment.scenario import Scenario

__all__ = ["plot_arm", "animate_arm"]


def _trial(ds: xr.Dataset, trial):

    if not isinstance(ds, xr.Dataset) or "q" not in ds or "scenario" not in ds.attrs:
        raise ValueError("ds must be a results dataset written by pmarm (pmarm.load)")
    k = check_trial(ds, trial)
    sc = Scenario.from_toml_text(ds.attrs["scenario"], "the results' scenario")
    return sc, masked(ds).isel(trial=k), k + 1


def _samples(d: xr.Dataset, times) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices of ``times`` (default: 5 spread over the samples that ran)."""
    t = d["time"].values
    end = int(d["valid"].sum())  # kept samples the trial ran (record.every may thin them)
    if end < 1:
        raise ValueError("the trial has no sample to draw")
    if times is None:
        idx = np.unique(np.linspace(0, end - 1, 5).round().astype(int))
        return idx, t[idx]
    times = np.atleast_1d(np.asarray(times, dtype=float))
    last = t[end - 1]
    bad = times[~((times >= t[0]) & (times <= last + 1e-12))]
    if times.size == 0 or bad.size:
        raise ValueError(f"times must lie in the samples the trial ran, [{t[0]:g}, {last:g}] s, "
                         f"got {times.tolist()}")
    idx = np.minimum(np.searchsorted(t, times - 1e-12), end - 1)
    return idx, t[idx]


def _curves(arm, lengths: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """Backbone points ``(N K, 3)``: every section's slices, base to tip (connectors are the
    straight gaps between one section's top and the next one's base)."""
    frames = arm.backbone(lengths, kappa)  # (N, K, 4, 4)
    return frames[..., :3, 3].reshape(-1, 3)


def plot_arm(ds: xr.Dataset, *, trial: int | None = None, times=None, kappa: int = 21) -> Figure:
    """The backbone of trial ``trial`` (1..N; default the last) at ``times`` (s; default five
    over the samples that ran): measured (``q``, solid) and reference (``x_ref``, dashed), one
    colour per time, in the arm's base frame (m)."""
    sc, d, trial = _trial(ds, trial)
    idx, tt = _samples(d, times)
    arm = sc.arm_model()
    nb = sc.n_base
    k = np.linspace(0.0, 1.0, max(int(kappa), 2))
    fig = Figure(figsize=(6.5, 6))
    ax = fig.add_subplot(projection="3d")
    colours = [f"C{i % 10}" for i in range(len(idx))]
    pts = []
    for i, c, t in zip(idx, colours, tt, strict=True):
        for var, ls, what in (("q", "-", "measured"), ("x_ref", "--", "reference")):
            p = _curves(arm, d[var].values[i, nb:], k)
            pts.append(p)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], ls=ls, color=c,
                    label=f"t = {t:.2f} s" if what == "measured" else None)
    allp = np.concatenate(pts)
    mid = 0.5 * (allp.max(0) + allp.min(0))
    half = 0.5 * float(np.max(allp.max(0) - allp.min(0))) or 0.05
    ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half),
           zlim=(mid[2] - half, mid[2] + half), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.plot([], [], "k-", label="measured")
    ax.plot([], [], "k--", label="reference $x_g$")
    ax.legend(fontsize=7, loc="upper left")
    name = ds.attrs.get("controller", "")
    fig.suptitle(f"the arm's backbone: {name}, trial {trial}")
    return fig


def animate_arm(ds: xr.Dataset, out: str | Path, *, trial: int | None = None,
                fps: float = 15.0, kappa: int = 21) -> Path:
    """A GIF of the backbone through trial ``trial`` (1..N; default the last), ``fps`` frames
    per simulated second, measured solid and reference dashed, the time on every frame;
    written atomically to ``out``; returns the path."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    if not (isinstance(fps, int | float) and np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a number > 0, got {fps!r}")
    sc, d, trial = _trial(ds, trial)
    arm = sc.arm_model()
    nb = sc.n_base
    k = np.linspace(0.0, 1.0, max(int(kappa), 2))
    end = int(d["valid"].sum())  # kept samples the trial ran (record.every may thin them)
    step = max(int(round(1.0 / (fps * sample_step(ds)))), 1)
    frames = list(range(0, end, step))
    shapes = {var: np.stack([_curves(arm, d[var].values[i, nb:], k) for i in frames])
              for var in ("q", "x_ref")}
    allp = np.concatenate([shapes["q"].reshape(-1, 3), shapes["x_ref"].reshape(-1, 3)])
    mid = 0.5 * (allp.max(0) + allp.min(0))
    half = 0.5 * float(np.max(allp.max(0) - allp.min(0))) or 0.05
    fig = Figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half),
           zlim=(mid[2] - half, mid[2] + half), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    meas, = ax.plot([], [], [], "C0-", label="measured")
    ref, = ax.plot([], [], [], "C3--", label="reference $x_g$")
    ax.legend(fontsize=7, loc="upper left")
    title = fig.suptitle("")
    t = d["time"].values
    name = ds.attrs.get("controller", "")

    def draw(j):
        for line, var in ((meas, "q"), (ref, "x_ref")):
            p = shapes[var][j]
            line.set_data(p[:, 0], p[:, 1])
            line.set_3d_properties(p[:, 2])
        title.set_text(f"{name}, trial {trial}, t = {t[frames[j]]:.2f} s")
        return meas, ref, title

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out = Path(out)
    write_with(out, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))
    return out
