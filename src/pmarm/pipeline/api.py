"""The run pipeline as two functions: :func:`reproduce` (the paper's simulation, Sec. 5, with the
extra runs that put it in context) and :func:`run` (a scenario of one's own). Each writes the
results files, figures and tables of ``pmarm reproduce`` / ``pmarm run`` and returns them as a
:class:`RunResult`; the command line is these functions and a print.

Every argument is a flag of the command line, and every refusal the same one-line ValueError
that it prints (named by the flag: ``jobs`` is ``--jobs``), raised before anything is written.
"""

from __future__ import annotations

import json
import numbers
import os
import shlex
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from .._io import write_atomic
from ..experiment import Scenario, _compiled
from ..experiment.results import file_stem, metrics
from . import folders, plan, resources, runner

__all__ = ["RunResult", "reproduce", "run", "resume_command"]


@dataclass(frozen=True)
class RunResult:
    """What a run wrote and measured, each controller's row named as in the tables
    (``"pd, tuned gains"``; a plain run: the controller's name).

    ``report``: the tables, as printed and as ``summary.txt`` holds them. ``datasets``,
    ``paths``: each row's results and its netCDF file. ``statuses``: each row's trials'
    statuses (``"ok"``, ``"diverged at t=..."``). ``figures``: the figures drawn (every
    folder's). ``interrupted``: the run stopped early (``stop``); the finished trials are kept
    and ``resume=True`` continues it. ``page``: the results page, ``index.html``
    (:func:`pmarm.report.html.write_report`; None when no figures were drawn or the run was
    interrupted). ``skipped``: one line per extra run of a reproduction left out, and why
    (``contact_mujoco/`` without MuJoCo); the report ends with them."""
    out: Path
    report: str
    datasets: Mapping[str, object]
    paths: Mapping[str, Path]
    statuses: Mapping[str, tuple[str, ...]]
    figures: tuple[Path, ...]
    summary: Path
    interrupted: bool
    page: Path | None = None
    skipped: tuple[str, ...] = ()

    def metrics(self) -> dict:
        """Each row's figures of merit per trial (:func:`pmarm.metrics`): ``{row: xarray
        Dataset over trial}``."""

        return {label: metrics(ds) for label, ds in self.datasets.items()}

    def table(self):
        """The last trial's figures of merit of every row, a pandas DataFrame (rows: the
        table's labels; columns: the metrics, SI units)."""
        import pandas as pd

        rows = {label: m.isel(trial=-1) for label, m in self.metrics().items()}
        return pd.DataFrame({label: {k: m[k].item() for k in m.data_vars if m[k].ndim == 0}
                             for label, m in rows.items()}).T


def resume_command(command: str, out) -> str:
    """The shell command that continues the run of ``pmarm command`` saved in ``out``."""
    return f"pmarm {command} --resume {shlex.quote(str(out))}"


def _quiet(msg: str) -> None:
    """Progress nobody asked for."""


def _whole(value, flag: str) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
        raise ValueError(f"{flag} must be a whole number >= 1, got {value!r}")


def _one_of(value, flag: str, allowed: Sequence[str]) -> None:
    if value is not None and value not in allowed:
        raise ValueError(f"{flag} must be one of {', '.join(map(repr, allowed))}, got {value!r}")


def _request(command: str, out, scenario, *, controllers, trials, plant, actuator, engine, jobs,
             record, record_every, resume, overwrite, keep_checkpoints, no_extras,
             progress, stop) -> plan.Request:
    """The arguments as the flags of the command line, checked where the parser checks them."""
    _whole(jobs, "--jobs")
    _whole(trials, "--trials")
    jobs, trials = (None if v is None else int(v) for v in (jobs, trials))  # numpy's: as JSON
    _one_of(plant, "--plant", ("analytic", "mujoco"))
    _one_of(actuator, "--actuator", ("ideal", "pma"))
    _one_of(engine, "--engine", ("auto", "compiled", "reference"))
    _one_of(record, "--record", ("all", "first_last", "last"))
    if controllers is not None:
        given = controllers
        try:
            controllers = () if isinstance(given, str) else tuple(given)
        except TypeError:
            controllers = ()
        if isinstance(given, str) or not all(isinstance(c, str) for c in controllers) or (
                given and not controllers):
            raise ValueError(f"--controllers must be a list of controller names, got "
                             f"{given!r}")
        if not controllers:
            raise ValueError(f"--controllers names no controller; give one or more (default: "
                             f"{' '.join(plan.CONTROLLERS)})")
    if scenario is not None and not isinstance(scenario, str | os.PathLike | Scenario):
        raise ValueError(f"--scenario must be a scenario file, a registered name or a "
                         f"pmarm.Scenario, got {scenario!r}")
    for flag, f in (("progress", progress), ("stop", stop)):
        if f is not None and not callable(f):
            raise ValueError(f"{flag} must be a callable or None, got {f!r}")
    if out is not None and not isinstance(out, str | os.PathLike):
        raise ValueError(f"--out must be a folder (a str or a path), got {out!r}")
    out = None if out is None else os.fspath(out)
    if resume is True:  # the folder of out (or the default output folder) is the run's
        resume, out = (out if out is not None else plan.OUT), None
    elif resume is False or resume is None:
        resume = None
    elif isinstance(resume, str | os.PathLike):
        resume = os.fspath(resume)
    else:
        raise ValueError(f"--resume must be True, False or the folder of the run, got "
                         f"{resume!r}")
    return plan.Request(command, scenario=scenario, out=out, overwrite=overwrite,
                        controllers=controllers, trials=trials, plant=plant, actuator=actuator,
                        resume=resume, engine=engine, jobs=jobs, record=record,
                        record_every=record_every, keep_checkpoints=keep_checkpoints,
                        no_extras=no_extras)


def reproduce(out: str | os.PathLike | None = None, *, scenario=None,
              controllers: Sequence[str] | None = None, trials: int | None = None,
              plant: str | None = None, actuator: str | None = None, extras: bool = True,
              engine: str = "auto", jobs: int | None = None, record: str | None = None,
              record_every: int | None = None, resume: bool | str | os.PathLike = False,
              overwrite: bool = False, keep_checkpoints: bool = False, figures: bool = True,
              progress: Callable[[str], None] | None = None,
              stop: Callable[[], bool] | None = None) -> RunResult:
    """Run the paper's simulation (Sec. 5) into the folder ``out`` (default ``results``), as
    ``pmarm reproduce`` does: each controller's results (``<controller>.nc``), the paper's
    figures, the tables (``summary.txt``), and the sub-folders of the extra runs (the
    model-based bound ``bound/``, the equal-effort tuned gains ``tuned/``, the ``realistic``
    arm ``realistic/``, the impedance loop on a compliant surface ``contact/``,
    ``contact_mujoco/`` when MuJoCo is installed).

    ``scenario``: a registered name (default ``paper``), a scenario file or a
    :class:`~pmarm.Scenario` (these two keep their own ``[record]``; the extra runs come with
    the paper's scenario only). ``controllers``: registered names or ``package.module:Class``
    (default: ``ilbc iilsmc pd ilbc_practical``). ``trials``: per controller (default: the
    scenario's); with ``resume``, extend the run to that many. ``plant`` (``analytic``,
    ``mujoco``), ``actuator`` (``ideal``, ``pma``): override the scenario's; either, or
    ``extras=False``, leaves the extra runs out. ``engine``: the trial loop (``auto``,
    ``compiled``, ``reference``). ``jobs``: controllers side by side (default: all).
    ``record`` (``all``, ``first_last``, ``last``; default ``last`` for a registered scenario)
    and ``record_every``: what the files keep of each trial's time series.

    ``resume=True`` continues (or, with ``trials``, extends) the run saved in ``out``, with its
    saved scenario and controllers (pass none of them); a folder may be given as ``resume``
    instead. ``overwrite`` replaces the run saved in ``out`` (its files only); without it a
    folder of another run is refused. ``keep_checkpoints`` keeps the learned memory after the
    run finishes, so that it can be extended later. ``figures=False`` draws none.

    ``progress(line)`` receives each line of progress (nothing is printed). ``stop()`` is asked
    between trials; once it is true the run stops, keeping what finished
    (``RunResult.interrupted``). A KeyboardInterrupt stops it as well, after the trials running
    then (saved, resumable), and is raised again.
    """
    req = _request("reproduce", out, scenario, controllers=controllers, trials=trials,
                   plant=plant, actuator=actuator, engine=engine, jobs=jobs, record=record,
                   record_every=record_every, resume=resume, overwrite=overwrite,
                   keep_checkpoints=keep_checkpoints, no_extras=not extras, progress=progress,
                   stop=stop)
    return _experiment(req, True, figures=figures, progress=progress, stop=stop)


def run(out: str | os.PathLike | None = None, scenario=None, *,
        controllers: Sequence[str] | None = None, trials: int | None = None,
        plant: str | None = None, actuator: str | None = None, engine: str = "auto",
        jobs: int | None = None, record: str | None = None, record_every: int | None = None,
        resume: bool | str | os.PathLike = False, overwrite: bool = False,
        keep_checkpoints: bool = False, figures: bool = True,
        progress: Callable[[str], None] | None = None,
        stop: Callable[[], bool] | None = None, device=None, pause: float = 0.0,
        prompt: Callable[[int, int], object] | None = None) -> RunResult:
    """Run ``scenario`` (a scenario file or a :class:`~pmarm.Scenario`; required unless
    ``resume``) into the folder ``out`` (default ``results``), as ``pmarm run`` does: each
    controller's results, the figures and the tables. The other arguments are those of
    :func:`reproduce` (which has the extra runs, and takes registered names).

    ``device``: run the trials in real time on an arm instead of a plant, as ``pmarm hw run``
    does (docs/hardware.md): a URL (``udp://127.0.0.1:5600``, ``modbus://...``;
    :func:`pmarm.hardware.connect`) or an object of the device protocol. The controllers run
    one after another; between two trials the arm is vented for ``pause`` seconds, then
    ``prompt(trial, trials)`` (if given) is called before it moves again. ``stop()`` is asked
    every control step; the arm is made safe at once. A KeyboardInterrupt does the same, and
    the run then returns as interrupted instead of raising it. The results, checkpoints,
    figures and page are those of a simulated run, with each step's lateness."""
    if device is not None:
        for flag, value, default in (("--plant", plant, None), ("--jobs", jobs, None),
                                     ("--engine", engine, "auto")):
            if value != default:
                raise ValueError(f"{flag} is for a simulated run; a run on --device has its "
                                 f"arm, one controller at a time, got {flag} {value!r}")
        if not isinstance(pause, numbers.Real) or isinstance(pause, bool) or not pause >= 0:
            raise ValueError(f"--pause must be a number of seconds >= 0, got {pause!r}")
        if prompt is not None and not callable(prompt):
            raise ValueError(f"prompt must be a callable or None, got {prompt!r}")
    req = _request("run", out, scenario, controllers=controllers, trials=trials, plant=plant,
                   actuator=actuator, engine=engine, jobs=jobs, record=record,
                   record_every=record_every, resume=resume, overwrite=overwrite,
                   keep_checkpoints=keep_checkpoints, no_extras=False, progress=progress,
                   stop=stop)
    return _experiment(req, False, figures=figures, progress=progress, stop=stop,
                       device=device, pause=float(pause), prompt=prompt)


def _between(pause: float, prompt, trials_of, progress, stop) -> Callable[[int], None]:
    """What a real-time run does before each trial but its first (whichever controller runs
    it): the arm vented for ``pause`` s (stopping early once ``stop()``), then
    ``prompt(k + 1, trials)``."""
    import time

    first = [True]

    def between(k: int) -> None:
        if first[0]:
            first[0] = False
            return
        end = time.monotonic() + pause
        while time.monotonic() < end and not (stop is not None and stop()):
            time.sleep(min(0.05, max(end - time.monotonic(), 0.0)))
        if prompt is not None and not (stop is not None and stop()):
            prompt(k + 1, trials_of())

    return between


def _run_sets(sets, out, req: plan.Request, figures: bool, progress, stop, device=None,
              between=None) -> list:
    """Run the folders of a run: ``[(folder, plan, (results, figure paths))]`` in their order
    (``results`` None for a folder not started because the run was stopped).

    Without ``--jobs`` the folders run side by side (threads; the compiled trial loop releases
    the GIL, so a folder whose trials run in Python -- the model-based bound, the contact run
    on MuJoCo -- shares the cores with the compiled ones instead of waiting for them); each folder's
    progress lines then start with its name. Their figures are drawn once every folder has
    finished, all in one pool of processes (the drawing forks, which is safe only when no other
    thread runs). With
    ``--jobs N`` the folders run one after another, N controllers side by side.
    """
    resuming = req.resume is not None
    if req.jobs is not None or len(sets) == 1 or device is not None:
        done = []
        for i, (folder, sc, p) in enumerate(sets):
            if stop is not None and stop():
                done.append((folder, p, (None, [])))
                continue
            if i:
                progress(f"{folder.relative_to(out)}: {p['label']}")
            done.append((folder, p, runner.run_set(sc, p, folder, resuming=resuming,
                                                   engine=req.engine, jobs=req.jobs,
                                                   figures=figures, progress=progress,
                                                   stop=stop, device=device,
                                                   between=between)))
        return done
    if req.engine != "reference":  # the Python-bound folders run while it compiles
        notice = _compiled.compile_aside()
        if notice is not None:
            progress(notice)
    halted = threading.Event()  # a KeyboardInterrupt in this thread

    def halt() -> bool:
        return halted.is_set() or (stop is not None and bool(stop()))

    def said(i: int, folder) -> Callable[[str], None]:  # folder i's lines, after the first
        rel = folder.relative_to(out).as_posix()           # folder's named by it
        return progress if not i else lambda msg: progress(f"{rel}: {msg}")

    def one(i: int, folder, sc, p):
        if halt():
            return None, []
        if i:
            said(i, folder)(p["label"])
        return runner.run_set(sc, p, folder, resuming=resuming, engine=req.engine, jobs=None,
                              figures=False, progress=said(i, folder), stop=halt)

    with ThreadPoolExecutor(max_workers=len(sets)) as pool:
        try:
            futures = [pool.submit(one, i, *s) for i, s in enumerate(sets)]
            done, _ = wait(futures, return_when=FIRST_EXCEPTION)
            for f in done:  # a folder that failed: raised at once, which stops the others
                f.result()
            finished = [f.result() for f in futures]
        except BaseException:  # Ctrl-C, or a folder's error: the others stop after their trial
            halted.set()  # leaving the pool waits for the trials running now, which are saved
            raise
    ready = [i for i, ((_, _, p), (done, _)) in enumerate(zip(sets, finished, strict=True))
             if figures and done and runner.complete(done, p)]
    if ready:  # each folder says what it wrote once the pool has drawn them all
        progress(f"drawing the figures of {len(ready)} folder{'s' * (len(ready) != 1)} side by side")
    drawn = dict(zip(ready, runner.draw([(finished[i][0], sets[i][0]) for i in ready],
                                        [said(i, sets[i][0]) for i in ready]), strict=True))
    return [(folder, p, (done, drawn.get(i, [])))
            for i, ((folder, _, p), (done, _)) in enumerate(zip(sets, finished, strict=True))]


def _experiment(req: plan.Request, compare_with_paper: bool, *, figures: bool,
                progress: Callable[[str], None] | None,
                stop: Callable[[], bool] | None, device=None, pause: float = 0.0,
                prompt=None) -> RunResult:

    if req.jobs is not None and req.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {req.jobs}")
    if req.trials is not None and req.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {req.trials}")
    if req.resume is not None:
        out, sets = plan.resumed_sets(req)
    else:
        out, sets = plan.new_sets(req, compare_with_paper)
    resources.check_resources(sets, req.jobs)
    opened, url = None, "URL"
    if req.resume is not None and any(bool(p.get("device")) != (device is not None)
                                      for _, _, p in sets):
        on = device is not None
        raise ValueError(f"--resume: the run in {out}/ ran {'in simulation' if on else 'on a device'}"
                         f"; continue it {'without' if on else 'with'} --device "
                         f"({'pmarm run' if on else 'pmarm hw run --device URL'} --resume "
                         f"{shlex.quote(str(out))})")
    if device is not None:
        from ..experiment.realtime import check_device, restore, scheduling
        from ..hardware import connect

        if isinstance(device, str):
            url = device
            opened = device = connect(device, sets[0][1])
        check_device(device)
        old, how = scheduling(sets[0][1].hardware.priority)  # asked again in every trial
        restore(old)
        (progress or _quiet)(f"real time: each trial's steps run under {how}")
        for _, _, p in sets:
            p["device"] = True
    try:
        return _experiment_on(req, out, sets, compare_with_paper, figures=figures,
                              progress=progress, stop=stop, device=device, pause=pause,
                              prompt=prompt, url=url)
    finally:
        if opened is not None:
            opened.close()


def _experiment_on(req, out, sets, compare_with_paper, *, figures, progress, stop, device,
                   pause, prompt, url) -> RunResult:
    """:func:`_experiment` once its sets are planned and its device (if any) is open."""
    if req.resume is None:
        folders.make_folder(out, "--out")
        if req.overwrite:
            folders.clear_run(out, sets[0][2]["controllers"])
        for folder, sc, p in sets:
            plan.save_plan(folder, sc, p)
    elif req.trials is not None or req.keep_checkpoints:  # the plans say so from now on
        for folder, _, p in sets:
            write_atomic(folder / "run.json", json.dumps(p).encode())
    progress = progress or _quiet
    skipped = plan.skipped_extras(req, compare_with_paper)
    for line in skipped:
        progress(line)
    resume_cmd = resume_command(req.command, out)
    from ..report.table import comparison_table, learning_table, paper_comparison, trial_table, write_csv

    text, rows, results, paths, figs = [], {}, {}, {}, []
    short = False  # a controller or a folder was left unfinished by an interrupt
    between = None
    if device is not None:
        resume_cmd = (f"pmarm hw run --device {shlex.quote(url)} --resume "
                      f"{shlex.quote(str(out))}")
        between = _between(pause, prompt, lambda: sets[0][2]["trials"] or sets[0][1].trials,
                           progress, stop)
    ran = _run_sets(sets, out, req, figures, progress, stop, device, between)
    for i, (folder, p, (done, drawn)) in enumerate(ran):
        figs += drawn
        short = short or done is None or len(done) < len(p["controllers"]) or any(
            ds.attrs.get("stopped") for ds in done.values())
        if done is None:  # not started: the run was stopped before
            continue
        if i == 0:
            results = done
            text = [trial_table(name, ds) for name, ds in done.items()]
        rows.update({plan.row_label(name, p): ds for name, ds in done.items()})
        paths.update({plan.row_label(name, p): folder / f"{file_stem(name)}.nc"
                      for name in done})
    if rows:
        text.append("last trial of each controller (samples at psi: all trials)\n"
                    + comparison_table(rows))
        text.append("learning (the ILC family counts its nominal trials, ilc_gradient its "
                    "iterations; docs/ilc.md)\n" + learning_table(rows))
    if compare_with_paper and results and not short:
        text.append(paper_comparison(results))
    report = "\n\n".join(text + (["\n".join(skipped)] if skipped else []))
    if short:
        report += ("\n\n" if report else "") + (
            f"interrupted: the finished trials are kept in {out}/; continue with: {resume_cmd}")
    write_atomic(out / "summary.txt", (report + "\n").encode())
    if rows:
        write_csv(out, rows)  # every row of the run (each folder's trials are beside its files)
    page = None
    if figures and rows and not short:
        from ..report.html import write_report

        try:  # the results are saved: a page that cannot be drawn is said, not fatal
            page = write_report(out, {paths[label]: ds for label, ds in rows.items()})
            progress(f"wrote the results page {page}")
        except Exception as exc:  # any failure of an optional output
            progress(f"the results page was not written ({type(exc).__name__}: {exc}); "
                     f"pmarm report {out} tries again")
    statuses = {label: tuple(str(s) for s in ds["status"].values) for label, ds in rows.items()}
    return RunResult(out=out, report=report, datasets=rows, paths=paths, statuses=statuses,
                     figures=tuple(figs), summary=out / "summary.txt", interrupted=short,
                     page=page, skipped=tuple(skipped))
