"""A picture of the arm without a physics engine: its backbone (``Arm.backbone``) in 3D.

:func:`plot_arm` draws a saved trial's backbone at chosen times, the measured shape (solid)
beside the reference's (dashed), with the measured shape's plates -- each section's base and
top plate, the PMA ends on radius ``d`` on each, the rigid connectors between sections -- the
arm's base and, where the arm has one, the SCARA's links; :func:`animate_arm` writes the same
as a GIF (matplotlib's Pillow writer; Pillow comes with matplotlib). Both read results as saved
(``pmarm.load``), never rerun a trial.

**The frame.** Both draw in the arm base frame ``B_0`` of the kinematics
(:mod:`pmarm.kinematics.arm`), the frame of ``pmarm fk`` and of ``reference.axis``: ``z`` along
the straight arm, away from its base plate. On both plants the arm hangs, its base's ``z``
along the world's ``-Y`` (docs/arms.md), so the pictures draw ``z`` downwards (the view is
turned, not mirrored), the way ``pmarm animate`` (MuJoCo, whose camera rides on ``B_0``) shows
it. The SCARA joints turn about that ``z``: in ``B_0`` the SCARA links lie in the plane
``z = 0``, above the base plate, at the angles of each drawn time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from .._defaults import BASE_FRAME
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


def plates(arm, lengths: np.ndarray, n: int = 24) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every plate of the arm at ``lengths`` (4N), in ``B_0``: ``(rim (n + 1, 3), ends (4, 3))``
    per plate, section 1's base plate first, then each section's top plate before its
    connector and the next section's base plate after it, the tip plate last. ``rim`` is the
    circle of radius ``d`` the PMAs stand on, ``ends`` the four PMA ends on it (PMA ``j`` at
    ``beta_j = j 90 deg``)."""
    tops = arm.frames(lengths)  # (N, 4, 4)
    out = []
    base = np.eye(4)
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    b = np.arange(4) * np.pi / 2
    for i, sec in enumerate(arm.sections):
        for T in (base, tops[i]):
            circle = np.stack([sec.d * np.cos(a), sec.d * np.sin(a), np.zeros_like(a)], -1)
            ends = np.stack([sec.d * np.cos(b), sec.d * np.sin(b), np.zeros(4)], -1)
            out.append((circle @ T[:3, :3].T + T[:3, 3], ends @ T[:3, :3].T + T[:3, 3]))
        if i < arm.n_sections - 1:
            shift = np.eye(4)
            shift[2, 3] = arm.connectors[i]
            base = tops[i] @ shift
    return out


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def scara_links(links: tuple[float, float], angles) -> np.ndarray:
    """The SCARA's joint axes and the arm's base, ``(3, 3)``: joint 1 (the world's origin),
    joint 2 and the arm base plate's centre, in ``B_0`` at joint angles ``angles`` (rad). The
    geometry is the MuJoCo model's (:func:`pmarm.plants.mujoco.mjcf`): hinges about the world's
    ``Y``, link ``a1`` then ``a2`` along ``X``, the arm base turned by 90 deg about ``X`` (its
    ``z`` along ``-Y``)."""
    a1, a2 = links
    t1, t2 = (float(v) for v in angles)
    j2 = _rot_y(t1) @ np.array([a1, 0.0, 0.0])
    b0 = j2 + _rot_y(t1 + t2) @ np.array([a2, 0.0, 0.0])
    rot = _rot_y(t1 + t2) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    world = np.stack([np.zeros(3), j2, b0])
    return (world - b0) @ rot  # rot^T (p - b0) for each row


#: the name of the frame on the pictures
FRAME = f"{BASE_FRAME} (pmarm fk; z drawn down: the arm hangs)"


def _view(ax, allp: np.ndarray) -> None:
    """Equal axes around ``allp``, named by the frame, ``z`` down, ``x`` to the right: the
    view of ``pmarm animate``'s camera (from ``+y``), raised by 20 deg."""
    mid = 0.5 * (allp.max(0) + allp.min(0))
    half = 0.5 * float(np.max(allp.max(0) - allp.min(0))) or 0.05
    ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half),
           zlim=(mid[2] - half, mid[2] + half), xlabel="$x_{B_0}$ (m)", ylabel="$y_{B_0}$ (m)",
           zlabel="$z_{B_0}$ (m)")
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=-20, azim=60, roll=180)


def _draw_shape(ax, sc, arm, row: np.ndarray, colour: str) -> list[np.ndarray]:
    """The plates, the PMA ends, the base and (SCARA) the links of the measured state ``row``
    (one sample of ``q``); returns the points drawn."""
    drawn = []
    for rim, ends in plates(arm, row[sc.n_base:]):
        ax.plot(rim[:, 0], rim[:, 1], rim[:, 2], color=colour, lw=0.9, gid="plate")
        ax.plot(ends[:, 0], ends[:, 1], ends[:, 2], "o", color=colour, ms=2.5, gid="pma_end")
        drawn += [rim, ends]
    if sc.n_base:
        links = scara_links(sc.analytic.scara_link_lengths, row[:sc.n_base])
        ax.plot(links[:, 0], links[:, 1], links[:, 2], "-", color=colour, lw=3, alpha=0.6,
                solid_capstyle="round", gid="scara")
        ax.plot(links[:2, 0], links[:2, 1], links[:2, 2], "ks", ms=4, gid="scara")
        drawn.append(links)
    return drawn


def _draw_base(ax, sc, arm) -> np.ndarray:
    """The arm's base: a square mount around the first section's base plate, in ``z = 0``."""
    h = 1.6 * arm.sections[0].d
    sq = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0], [-h, -h, 0]])
    ax.plot(sq[:, 0], sq[:, 1], sq[:, 2], "k-", lw=1.5, gid="base",
            label="SCARA (links, joints) and the arm base" if sc.n_base else "fixed base")
    return sq


def _draw_sample(ax, sc, arm, q: np.ndarray, x_ref: np.ndarray, colour: str, k: np.ndarray,
                 label: str | None) -> list[np.ndarray]:
    """One sample: the backbone of ``q (n,)`` (solid, with its plates, PMA ends and links)
    and of the reference ``x_ref (n,)`` (dashed); returns the points drawn."""
    nb = sc.n_base
    pts = []
    for row, ls, lab in ((q, "-", label), (x_ref, "--", None)):
        p = _curves(arm, np.asarray(row)[nb:], k)
        pts.append(p)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], ls=ls, color=colour, gid="backbone", label=lab)
    return pts + _draw_shape(ax, sc, arm, np.asarray(q), colour)


def state_image(sc, q: np.ndarray, x_ref: np.ndarray, *, title: str = "",
                size: tuple[int, int] = (480, 480), kappa: int = 21) -> np.ndarray:
    """The arm of scenario ``sc`` at ``q (n,)`` with the reference ``x_ref (n,)``, drawn as
    :func:`plot_arm` draws a sample: an RGB image ``(height, width, 3)`` uint8 of ``size``
    (width, height) pixels (the Gymnasium environments' ``render()``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    arm = sc.arm_model()
    dpi = 100
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    pts = [_draw_base(ax, sc, arm)]
    pts += _draw_sample(ax, sc, arm, q, x_ref, "C0", np.linspace(0.0, 1.0, max(int(kappa), 2)),
                        None)
    _view(ax, np.concatenate(pts))
    if title:
        fig.suptitle(title, fontsize=8)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def plot_arm(ds: xr.Dataset, *, trial: int | None = None, times=None, kappa: int = 21) -> Figure:
    """The backbone of trial ``trial`` (1..N; default the last) at ``times`` (s; default five
    over the samples that ran): measured (``q``, solid, with its plates, PMA ends and, on a
    SCARA, the links) and reference (``x_ref``, dashed), one colour per time, and the arm's
    base, in the arm base frame ``B_0`` (m; the module's docstring)."""
    sc, d, trial = _trial(ds, trial)
    idx, tt = _samples(d, times)
    arm = sc.arm_model()
    k = np.linspace(0.0, 1.0, max(int(kappa), 2))
    fig = Figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    colours = [f"C{i % 10}" for i in range(len(idx))]
    pts = [_draw_base(ax, sc, arm)]
    for i, c, t in zip(idx, colours, tt, strict=True):
        pts += _draw_sample(ax, sc, arm, d["q"].values[i], d["x_ref"].values[i], c, k,
                            f"t = {t:.2f} s")
    _view(ax, np.concatenate(pts))
    ax.plot([], [], "k-", label="measured (plates, PMA ends)")
    ax.plot([], [], "k--", label="reference $x_g$")
    ax.legend(fontsize=7, loc="upper left")
    name = ds.attrs.get("controller", "")
    fig.suptitle(f"the arm: {name}, trial {trial}\nin the {FRAME}", fontsize=10)
    return fig


def animate_arm(ds: xr.Dataset, out: str | Path, *, trial: int | None = None,
                fps: float = 15.0, kappa: int = 21) -> Path:
    """A GIF of the arm through trial ``trial`` (1..N; default the last), ``fps`` frames per
    simulated second, measured solid (with its plates and, on a SCARA, the links) and
    reference dashed, in the arm base frame ``B_0`` as :func:`plot_arm`, the time on every
    frame; written atomically to ``out``; returns the path."""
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
    allp = [shapes["q"].reshape(-1, 3), shapes["x_ref"].reshape(-1, 3)]
    if nb:
        allp += [scara_links(sc.analytic.scara_link_lengths, d["q"].values[i, :nb])
                 for i in frames]
    allp = np.concatenate(allp)
    fig = Figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    title = fig.suptitle("", fontsize=9)
    t = d["time"].values
    name = ds.attrs.get("controller", "")

    def draw(j):
        ax.cla()
        _draw_base(ax, sc, arm)
        ax.plot(*shapes["q"][j].T, "C0-", label="measured")
        ax.plot(*shapes["x_ref"][j].T, "C3--", label="reference $x_g$")
        _draw_shape(ax, sc, arm, d["q"].values[frames[j]], "C0")
        _view(ax, allp)
        ax.legend(fontsize=7, loc="upper left")
        title.set_text(f"{name}, trial {trial}, t = {t[frames[j]]:.2f} s\nin the {FRAME}")
        return (title,)

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out = Path(out)
    write_with(out, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))
    return out
