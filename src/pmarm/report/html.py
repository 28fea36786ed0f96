"""The results page: one self-contained ``index.html`` for a folder of ``pmarm run`` or
``pmarm reproduce`` (and its sub-folders), read from the files the run wrote.

The page holds, per folder: every row's statuses, the comparison table (``summary.csv``) and
each controller's trial table (``<controller>_trials.csv``), the learning curves and the last
trial's tracking error as plots a reader hovers for values, an interactive 3D view of the arm
along the last trial (rotate, zoom, scrub the time with the slider; the backbone, the PMAs and
the plates in the arm base frame B0 of ``pmarm fk`` and ``plot-arm``, z drawn down as the arm
hangs, drawn from the results files alone),
every figure the run drew, the report as printed (``summary.txt``: the paper's claims beside
the measured figures, the extra runs left out) and the scenario as TOML. Plots are plotly
figures (plotly writes its JavaScript into the page once), so the page opens without a
network. Tables carry each
number unrounded in a ``data-value`` attribute, the value ``summary.csv`` holds.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np
import xarray as xr

from .._io import write_atomic
from .arm_view import FRAME
from .table import (
    _COMPARE,
    _COUNTS,
    _TRIAL,
    _TRIAL_UNITS,
    cell,
    comparison_frame,
    learning_formats,
    learning_frame,
    trial_frame,
)

__all__ = ["write_report", "folder_rows"]


#: frames of the 3D view along a trial, and slices drawn per section
_FRAMES, _SLICES = 41, 11
#: the page's style (no script: plotly writes the only JavaScript on the page)
_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: right; }
th { background: #f4f4f4; } td.text, th.text { text-align: left; }
tr.early td { background: #fff3f0; }
pre { background: #f8f8f8; padding: 0.8em; overflow: auto; max-height: 30em; font-size: 0.8em; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figure img { max-width: 560px; border: 1px solid #eee; }
figcaption { font-size: 0.8em; color: #555; }
nav a { margin-right: 1em; }
"""


def folder_rows(folder: Path, loaded=None) -> tuple[dict, dict, dict]:
    """A run folder's results: ``({row label: dataset}, {row label: file stem}, plan)`` in the
    order of its ``run.json`` (or, without one, every results file in the folder, by name).
    ``loaded``: ``{results file: dataset}`` already in memory (read again otherwise)."""
    from ..experiment import load
    from ..experiment.results import file_stem
    from .table import row_label

    try:
        plan = json.loads((folder / "run.json").read_text())
    except (OSError, ValueError):
        plan = {}
    if plan.get("controllers"):
        stems = {name: file_stem(name) for name in plan["controllers"]}
    else:
        stems = {p.stem: p.stem for p in sorted(folder.glob("*.nc"))}
    rows, files = {}, {}
    for name, stem in stems.items():
        path = folder / f"{stem}.nc"
        if path.is_file():
            label = row_label(name, plan)
            known = (loaded or {}).get(path)
            rows[label], files[label] = (known if known is not None else load(path)), stem
    return rows, files, plan


def write_report(out: str | Path, loaded=None) -> Path:
    """Write ``out/index.html``, the results page of the run saved in ``out`` (its extras'
    sub-folders included), atomically; returns its path. ``loaded``: ``{results file:
    dataset}`` of files already in memory (the run that wrote them)."""
    out = Path(out)
    if not out.exists():
        raise ValueError(f"{str(out)!r} does not exist (a folder of pmarm run or reproduce)")
    if not out.is_dir():
        raise ValueError(f"{str(out)!r} is not a folder (a folder of pmarm run or reproduce)")
    rows, stems, plan = folder_rows(out, loaded)
    if not rows:
        raise ValueError(f"{str(out)!r} holds no pmarm results file (*.nc)")
    sets = [(out, "", rows, stems, plan)]
    for sub in plan.get("extras", []):
        r, s, p = folder_rows(out / sub, loaded)
        if r:
            sets.append((out / sub, sub, r, s, p))
    page = _Page()
    body = []
    if len(sets) > 1:  # a reproduction: summary.csv and learning.csv hold the rows of every run
        every = {label: ds for *_, r, _, _ in sets for label, ds in r.items()}
        body.append('<section id="all"><h2>Every run</h2>' + _tables(every, "", "all")
                    + "</section>")
    for i, (folder, sub, r, s, _) in enumerate(sets):
        body.append(_folder_section(page, out, folder, sub, r, s, i, tables=len(sets) == 1 or i > 0))
    from .._version import __version__

    name = html.escape(out.resolve().name)
    nav = "".join(f'<a href="#set{i}">{html.escape(sub or "main run")}</a>'
                  for i, (_, sub, *_) in enumerate(sets))
    if len(sets) > 1:
        nav = '<a href="#all">every run</a>' + nav
    text = (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>pmarm results: {name}</title><style>{_STYLE}</style>"
            f"</head><body><h1>pmarm results: {name}</h1>"
            f'<p class="version">pmarm {html.escape(__version__)}; every number below is read '
            f"from the results files of this folder; each table is the CSV file it names."
            f"</p><nav>{nav}</nav>" + "".join(body) + "</body></html>\n")
    path = out / "index.html"
    write_atomic(path, text.encode())
    return path


def _tables(rows: dict, rel: str, tag: str) -> str:
    """The comparison and the learning table of ``rows``: ``summary.csv`` and ``learning.csv``
    of the folder ``rel`` (relative to the page)."""
    return ("<h3>Last trial of each controller</h3>"
            + _table(comparison_frame(rows), _comparison_formats(), f"summary-{tag}",
                     rel + "summary.csv")
            + "<h3>Learning</h3>"
            + _table(learning_frame(rows), learning_formats(), f"learning-{tag}",
                     rel + "learning.csv"))


class _Page:
    """Plotly figures of one page: the first carries plotly's JavaScript; each has the id it is
    given (``arm0``: the 3D view of the first folder), so the page's bytes depend on the
    results alone."""

    def __init__(self):
        self.n = 0

    def plot(self, fig, div_id: str) -> str:
        import plotly.io as pio

        self.n += 1
        return pio.to_html(fig, full_html=False, include_plotlyjs=self.n == 1,
                           div_id=div_id, config={"displaylogo": False},
                           validate=not isinstance(fig, dict), auto_play=False)


def _folder_section(page, out, folder, sub, rows, stems, i, tables: bool = True) -> str:
    """One folder's section; ``tables``: with its comparison and learning tables (a
    reproduction's main folder has its rows in the table of every run)."""
    title = sub or "main run"
    rel = "" if folder == out else folder.relative_to(out).as_posix() + "/"
    parts = [f'<section id="set{i}"><h2>{html.escape(title)}</h2>']
    parts.append(_statuses(rows))
    if tables:
        parts.append(_tables(rows, rel, str(i)))
    else:
        parts.append('<p>Its tables are in <a href="#all">every run</a>\'s.</p>')
    parts.append("<h3>Learning curves</h3>" + page.plot(_learning_figure(rows), f"learning{i}"))
    parts.append("<h3>Tracking error of the last trial</h3>"
                 + page.plot(_error_figure(rows), f"error{i}"))
    arm = _arm_figure(rows)
    if arm is not None:
        parts.append("<h3>The arm along the last trial</h3>" + page.plot(arm, f"arm{i}"))
    for label, ds in rows.items():
        parts.append(f"<h3>Trials: {html.escape(label)}</h3>"
                     + _table(trial_frame(ds), _trial_formats(), f"trials{i}-{stems[label]}",
                              f"{rel}{stems[label]}_trials.csv"))
    figs = sorted(folder.glob("*.png"))
    if figs:
        parts.append("<h3>Figures</h3>" + "".join(_image(p) for p in figs))
    if (folder / "summary.txt").is_file():  # the tables as printed, the paper's claims beside
        text = (folder / "summary.txt").read_text()
        parts.append("<h3>The report as printed (summary.txt)</h3>"
                     f'<pre class="summary">{html.escape(text, quote=False)}</pre>')
    scenario = next(iter(rows.values())).attrs.get("scenario", "")
    parts.append(f"<h3>Scenario</h3><pre>{html.escape(scenario, quote=False)}</pre></section>")
    return "".join(parts)


def _statuses(rows: dict) -> str:
    """Each row's trials that ended ok, and those that ended early grouped by their status
    (``trials 1-10: diverged at ...``)."""
    items = []
    for label, ds in rows.items():
        st = [str(s) for s in ds["status"].values]
        trial = [int(k) for k in ds["trial"].values]
        early: dict[str, list[int]] = {}
        for k, s in zip(trial, st, strict=True):
            if s != "ok":
                early.setdefault(s, []).append(k)
        n = sum(len(v) for v in early.values())
        text = f"{len(st) - n} of {len(st)} trials ok"
        if early:
            text += "; ended early: " + "; ".join(
                f"trial{'s' * (len(ks) > 1)} {_spans(ks)}: {s}" for s, ks in early.items())
        items.append(f'<li class="{"early" if early else "ok"}"><b>{html.escape(label)}</b>: '
                     f"{html.escape(text)}</li>")
    return "<h3>Statuses</h3><ul>" + "".join(items) + "</ul>"


def _spans(ks: list[int]) -> str:
    """Trial numbers as runs: ``[1, 2, 3, 5]`` -> ``"1-3, 5"``."""
    out, start = [], 0
    for i in range(1, len(ks) + 1):
        if i == len(ks) or ks[i] != ks[i - 1] + 1:
            a, b = ks[start], ks[i - 1]
            out.append(str(a) if a == b else f"{a}-{b}")
            start = i
    return ", ".join(out)


def _comparison_formats() -> dict:
    return {head: fmt for _, head, _, fmt in _COMPARE}


def _trial_formats() -> dict:
    return {f"{h} ({_TRIAL_UNITS[k]})": ("d" if k in _COUNTS else ".3e") for k, h, _ in _TRIAL}


def _table(frame, formats: dict, table_id: str, csv: str) -> str:
    """An HTML table of ``frame``, the table of the file ``csv`` (relative to the page, named
    in ``data-csv``): numbers shown as the text tables show them, each one's unrounded value
    (as the CSV holds it) in ``data-value``."""
    head = (f'<th class="text">{html.escape(str(frame.index.name))}</th>'
            + "".join(f'<th class="{"text" if c not in formats else "num"}">'
                      f"{html.escape(str(c))}</th>" for c in frame.columns))
    body = []
    for idx, r in frame.iterrows():
        cells = [f'<td class="text">{html.escape(str(idx))}</td>']
        for c in frame.columns:
            v = r[c]
            if c in formats:
                cells.append(f'<td data-value="{float(v)!r}">{cell(v, formats[c])}</td>')
            else:
                cells.append(f'<td class="text">{html.escape(str(v))}</td>')
        status = str(r.get("status", r.get("last trial", "ok")))
        cls = ' class="early"' if status not in ("ok", "nan") and status.strip() else ""
        body.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    return (f'<table id="{html.escape(table_id)}" data-csv="{html.escape(csv)}">'
            f"<thead><tr>{head}</tr></thead><tbody>" + "".join(body) + "</tbody></table>")


def _colours(rows: dict) -> dict:
    """Each row's colour: its controller's on every figure (:func:`.figures.colour`)."""
    from matplotlib.colors import to_hex

    from .figures import colour

    return {label: to_hex(colour(str(ds.attrs.get("controller", label))))
            for label, ds in rows.items()}


def _learning_figure(rows: dict):
    """RMS and peak PMA error on ``[rho, T]`` per counted trial (:func:`.table.counted`:
    ``ilc_gradient`` per iteration, as ``learning.csv`` and ``learning_curve.png``), every row,
    log scale (mm)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from ..experiment.results import metrics
    from .table import counted

    col = _colours(rows)
    fig = make_subplots(rows=1, cols=2, subplot_titles=("RMS PMA error on [rho, T] (mm)",
                                                        "peak PMA error on [rho, T] (mm)"))
    for label, ds in rows.items():
        m, keep = metrics(ds), counted(ds)
        x = (ds["iteration"] if "iteration" in ds else ds["trial"]).values[keep]
        st = [str(v) for v in ds["status"].values[keep]]
        for j, key in enumerate(("rms_s1_pma", "max_s1_pma")):
            fig.add_trace(go.Scatter(
                x=x, y=m[key].values[keep] * 1e3, mode="lines+markers", name=_plain(label),
                legendgroup=label, showlegend=j == 0, line={"color": col[label]},
                customdata=st, hovertemplate="%{x}: %{y:.4g} mm<br>%{customdata}<extra>"
                + _plain(label) + "</extra>"), row=1, col=j + 1)
    fig.update_yaxes(type="log")
    fig.update_xaxes(title_text="trial (ilc_gradient: iteration)")
    fig.update_layout(height=380, margin={"t": 40, "b": 40})
    return fig


def _last_kept(ds: xr.Dataset):
    """The last trial whose series the file keeps: ``(index, {"q": (time, channel), "x_ref":
    ..., "end": its last sample})``, NaN after the trial's end (as :func:`pmarm.load` masks
    them); None when no trial kept them or its first sample is past its end."""
    if "q" not in ds or "x_ref" not in ds:
        return None
    kept = (np.nonzero(ds["recorded"].values > 0)[0] if "recorded" in ds
            else [ds.sizes["trial"] - 1])
    if not len(kept):
        return None
    k = int(kept[-1])
    valid = (ds["valid"].isel(trial=k).values.astype(bool) if "valid" in ds
             else np.ones(ds.sizes["time"], bool))
    if not valid.any():
        return None
    return k, {v: np.where(valid[:, None], ds[v].isel(trial=k).values, np.nan)
               for v in ("q", "x_ref")} | {"end": int(np.nonzero(valid)[0][-1])}


def _error_figure(rows: dict, points: int = 1500):
    """The last kept trial's PMA tracking error norm ``|s1|`` over time (mm), every row."""
    import plotly.graph_objects as go

    col = _colours(rows)
    fig = go.Figure()
    for label, ds in rows.items():
        last = _last_kept(ds)
        if last is None:
            continue
        pma = ds["group"].values == "pma"
        s1 = (last[1]["x_ref"] - last[1]["q"])[:, pma]  # s1 = x_g - x (Eq. 54)
        step = max(1, s1.shape[0] // points)
        t = ds["time"].values[::step]
        y = np.linalg.norm(s1[::step], axis=1) * 1e3
        fig.add_trace(go.Scatter(x=t, y=y, mode="lines", name=_plain(label),
                                 line={"color": col[label]},
                                 hovertemplate="t = %{x:.3f} s: %{y:.4g} mm<extra>"
                                 + _plain(label) + "</extra>"))
    fig.update_layout(height=340, xaxis_title="time (s)",
                      yaxis_title="|s1| of the PMA lengths (mm)", margin={"t": 20, "b": 40})
    return fig


def _arm_figure(rows: dict):
    """The arm along each row's last kept trial (3D, frames on a slider): backbone measured
    (solid) and reference (dashed), the PMAs and the plates, in the arm base frame; the
    first row shown, the others a legend click away. None when no row kept a trial's series."""
    from ..experiment.scenario import Scenario

    col = _colours(rows)
    shown = []  # (label, {what: (frames, P, 3)}, ended ok), on one time grid
    times = None
    for label, ds in rows.items():
        last = _last_kept(ds)
        if last is None or "scenario" not in ds.attrs:
            continue
        k, d = last
        t = ds["time"].values
        if times is None:  # the frames' times: the whole trial (one that ended early holds)
            times = t[np.unique(np.linspace(0, t.size - 1, _FRAMES).round().astype(int))]
        # past a trial's end its frames hold its last sample
        idx = np.minimum(np.searchsorted(t, times - 1e-12), d["end"])
        sc = Scenario.from_toml_text(ds.attrs["scenario"], "the results' scenario")
        shown.append((label, _shapes(sc, d, idx), str(ds["status"].values[k]) == "ok"))
    if not shown:
        return None
    # the axes hold the trials that ended ok (one that diverged would shrink them to a dot)
    framed = [sh for _, sh, ok in shown if ok] or [sh for _, sh, _ in shown]
    allp = np.concatenate([v.reshape(-1, 3) for sh in framed for v in sh.values()])
    allp = allp[np.isfinite(allp).all(1)]
    lo, hi = allp.min(0), allp.max(0)
    # true proportions (aspectmode "data"), the bending directions at least a third of the
    # arm's height wide, so that a slender arm is not a line in a cube
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * 1.05 + 1e-3
    half[:2] = max(float(half[:2].max()), float(half[2]) / 3)

    def traces(j):  # plain dicts: plotly's validation of ~4000 traces costs seconds
        out = []
        for k, (label, sh, ok) in enumerate(shown):
            vis = True if k == 0 else "legendonly"
            name = _plain(label if ok else f"{label} (ended early; holds its last state)")
            for what, style in (("backbone", {"width": 6}),
                                ("reference", {"width": 3, "dash": "dash"}),
                                ("pmas", {"width": 2}), ("plates", {"width": 3})):
                p = sh[what][j]
                out.append({
                    "type": "scatter3d", "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
                    "mode": "lines", "name": name, "legendgroup": label,
                    "showlegend": what == "backbone", "visible": vis,
                    "line": {"color": col[label] if what != "reference" else "#444", **style},
                    "hovertemplate": f"{_plain(label)}, {what}<br>x %{{x:.4f}} m, y %{{y:.4f}} m, "
                                     f"z %{{z:.4f}} m<extra>t = {times[j]:.3f} s</extra>"})
        return out

    rng = [[float(m - h), float(m + h)] for m, h in zip(mid, half, strict=True)]
    layout = {
        "height": 620, "margin": {"t": 30, "b": 10},
        "title": {"text": f"{FRAME}, m; solid measured, dashed reference"},
        "scene": {"xaxis": {"range": rng[0], "title": {"text": "x_B0 (m)"}},
                  "yaxis": {"range": rng[1], "title": {"text": "y_B0 (m)"}},
                  "zaxis": {"range": rng[2], "title": {"text": "z_B0 (m)"}},
                  "aspectmode": "manual",
                  "aspectratio": dict(zip("xyz", (half / half.max()).tolist(), strict=True)),
                  "camera": {"up": {"x": 0, "y": 0, "z": -1}, "eye": {"x": 1.2, "y": 1.2, "z": -0.4}},
                  "dragmode": "orbit"},
        "sliders": [{"currentvalue": {"prefix": "t = ", "suffix": " s"}, "pad": {"t": 10},
                     "steps": [{"label": f"{t:.2f}", "method": "animate",
                                "args": [[f"{t:.3f}"], {"mode": "immediate",
                                                        "frame": {"duration": 0, "redraw": True},
                                                        "transition": {"duration": 0}}]}
                               for t in times]}],
        "updatemenus": [{"type": "buttons", "showactive": False, "x": 0, "y": 0,
                         "xanchor": "right",
                         "buttons": [{"label": "play", "method": "animate",
                                      "args": [None, {"frame": {"duration": 80, "redraw": True},
                                                      "fromcurrent": True}]}]}]}
    return {"data": traces(0), "layout": layout,
            "frames": [{"name": f"{t:.3f}", "data": traces(j)} for j, t in enumerate(times)]}


def _shapes(sc, d: dict, idx: np.ndarray) -> dict:
    """Per frame ``idx``: the measured and the reference backbone, the PMAs and the plates
    (the rings of radius d the PMAs end on, each section's base and top), each ``(F, P, 3)``
    with NaN between pieces; rounded to 10 um (what the page draws). ``idx`` lies within the
    samples the trial ran (:func:`_arm_figure` holds the last one past its end)."""
    arm = sc.arm_model()
    nb = int(sc.n_base)
    kap = np.linspace(0.0, 1.0, _SLICES)
    out = {}
    for var, what in (("q", "backbone"), ("x_ref", "reference")):
        lengths = d[var][idx, nb:]
        fr = arm.backbone(lengths, kap)  # (F, N, K, 4, 4)
        out[what] = fr[..., :3, 3].reshape(len(idx), -1, 3)
        if what == "backbone":
            out["pmas"], out["plates"] = _pmas_and_plates(arm, fr, lengths)
    return {k: np.round(v, 5) for k, v in out.items()}


def _pmas_and_plates(arm, fr: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The PMAs (``(F, 4 N (K + 1), 3)``: each on radius d at beta = 0, 90, 180, 270 deg of its
    section's slice frames ``fr (F, N, K, 4, 4)``) and the plates (the rims of
    :func:`.arm_view.plates` at ``lengths (F, 4N)``), NaN between pieces."""
    from .arm_view import plates

    F, N, K = fr.shape[:3]
    r = np.array([float(s.d) for s in arm.sections])[None, :, None, None]  # (1, N, 1, 1)
    o, ex, ey = fr[..., :3, 3], fr[..., :3, 0], fr[..., :3, 1]  # (F, N, K, 3)
    beta = np.arange(4) * np.pi / 2
    pm = (o[:, :, None] + r[..., None] * (np.cos(beta)[None, None, :, None, None] * ex[:, :, None]
                                          + np.sin(beta)[None, None, :, None, None] * ey[:, :, None]))
    pm = np.concatenate([pm, np.full((F, N, 4, 1, 3), np.nan)], axis=3)  # (F, N, 4, K + 1, 3)
    gap = np.full((1, 3), np.nan)
    pl = np.stack([np.concatenate([x for rim, _ in plates(arm, row) for x in (rim, gap)])
                   for row in lengths])
    return pm.reshape(F, -1, 3), pl


def _plain(label: str) -> str:
    """A label as plotly's legend and hover text show it literally (they read ``<...>`` as
    markup and ``%{...}`` as a field)."""
    return html.escape(str(label)).replace("%", "&#37;")


def _image(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    name = html.escape(path.name)
    return (f'<figure><img alt="{name}" data-file="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>")
