"""One folder of a run: its controllers side by side (threads), each controller's trials
checkpointed as they finish, its results files, figures and summary."""

from __future__ import annotations

import json
import shutil
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from .._io import write_atomic
from ..experiment import run_trials, save
from ..experiment.checkpoint import Checkpoint
from ..experiment.realtime import DeviceStopped
from ..experiment.results import file_stem
from ..report.table import row_label
from . import folders

__all__ = ["run_set", "complete", "draw"]


def _quiet(msg: str) -> None:
    """Progress nobody asked for."""


def run_set(scenario, plan: dict, out, *, resuming: bool, engine: str = "auto",
            jobs: int | None = None, figures: bool = True,
            progress: Callable[[str], None] | None = None,
            stop: Callable[[], bool] | None = None, device=None,
            between: Callable[[int], None] | None = None) -> tuple[dict, list]:
    """Run (or resume) one folder's controllers side by side; write its netCDF files, figures
    and summary; return ``({controller: dataset}, [figure paths])``. Once ``stop()`` is true no
    controller starts another trial: the finished ones are saved (and checkpointed, so a
    resumed run continues). A KeyboardInterrupt while they run stops them the same way (each
    saves what it finished) and is raised again once they have.

    ``device``: the trials run in real time on it (:mod:`pmarm.experiment.realtime`), one
    controller after another in this thread, ``between(k)`` before each trial after the first;
    a controller whose arm had to be stopped writes ``<controller>_stopped.json`` (why, when,
    and when ``safe()`` was called) and the controllers after it do not start."""
    controllers, trials = plan["controllers"], plan["trials"]
    by = plan.get("trials_by", {})
    progress = progress or _quiet
    halted = threading.Event()  # set by a KeyboardInterrupt in this thread

    def halt() -> bool:
        return halted.is_set() or (stop is not None and bool(stop()))

    progress(f"scenario {scenario.name!r}: T = {scenario.T} s, dt = {scenario.dt} s, "
             f"{trials or scenario.trials} trials, controllers {', '.join(controllers)}"
             + "".join(f" ({k}: {v} trial{'s' * (v != 1)}, it does not learn)"
                       for k, v in by.items()))
    for key in scenario.controllers:
        if key not in controllers:  # a typo would otherwise run the class with its defaults
            progress(f"note: the scenario's [controllers.{json.dumps(key)}] names no "
                     f"controller of this run")

    def one(name: str):
        stem = file_stem(name)
        final = out / f"{stem}.nc"
        want = by.get(name, trials) or scenario.trials
        if resuming and final.is_file():
            ds = folders.load_results(final, "--resume")
            if ds.sizes["trial"] >= want:
                progress(f"{name}: complete in {final}")
                return ds
        if halt():
            return None  # interrupted before it started
        ckpt = out / "checkpoints" / stem
        try:
            ds = run_trials(scenario, name, trials=want, progress=progress, checkpoint=ckpt,
                            resume=resuming, engine=engine, stop=halt, device=device,
                            between=between)
        except DeviceStopped as why:  # before any trial of this call finished
            _stopped(out, stem, why.summary())
            progress(f"{name}: trial {why.trial + 1}/{want} stopped at t={why.t:.4f} s: "
                     f"{why.reason}; the arm was made safe")
            halted.set()
            return None
        if "device_stop" in ds.attrs:
            _stopped(out, stem, json.loads(ds.attrs["device_stop"]))
            halted.set()
        elif ds.sizes["trial"] == want:  # a stop of an earlier call is over
            (out / f"{stem}_stopped.json").unlink(missing_ok=True)
        save(ds, final)
        if ds.sizes["trial"] == want and plan.get("keep_checkpoints"):
            Checkpoint(ckpt, scenario.toml(), name).compact(final)  # the file holds the trials
        elif ds.sizes["trial"] == want:  # finished: the results file is the record
            shutil.rmtree(ckpt, ignore_errors=True)
        return ds

    if device is not None:  # real time: one controller after another, in this thread
        results = {}
        try:
            for name in controllers:
                results[name] = one(name)
        except KeyboardInterrupt:
            halted.set()
            raise
    else:
        results = _side_by_side(one, controllers, jobs, halted)
    from ..report.figures import write_all
    from ..report.table import comparison_table, trial_table, write_csv

    results = {name: ds for name, ds in results.items() if ds is not None}
    try:
        (out / "checkpoints").rmdir()  # once every controller's is removed
    except OSError:
        pass
    if not results:
        return results, []
    figs = []
    if not complete(results, plan):
        # interrupted: what is finished is saved; drawing waits for the whole run
        progress(f"wrote {len(results)} netCDF files to {out}/ (the figures follow when the "
                 f"run completes)")
    elif figures:
        figs = write_all(results, out)
        progress(f"wrote {len(results)} netCDF files and {len(figs)} figures to {out}/")
    else:
        progress(f"wrote {len(results)} netCDF files to {out}/")
    text = [trial_table(name, ds) for name, ds in results.items()]
    text.append("last trial of each controller (samples at psi: all trials)\n"
                + comparison_table(results))
    write_atomic(out / "summary.txt", ("\n\n".join(text) + "\n").encode())
    # the CSV rows are named as in the page and the reproduction's tables ("pd, tuned gains")
    labelled = {row_label(name, plan): ds for name, ds in results.items()}
    write_csv(out, labelled, {row_label(name, plan): file_stem(name) for name in results})
    return results, list(figs)


def _side_by_side(one, controllers, jobs, halted) -> dict:
    """``{name: one(name)}`` for every controller, side by side: the compiled trial loop
    releases the GIL, so threads share the cores (one per controller by default: a short run
    never waits behind a long one)."""
    with ThreadPoolExecutor(max_workers=max(1, jobs or len(controllers))) as pool:
        try:
            futures = {name: pool.submit(one, name) for name in controllers}
            from ..report import figures  # noqa: F401 (matplotlib loads while the trials run)

            return {name: futures[name].result() for name in controllers}
        except KeyboardInterrupt:
            halted.set()  # leaving the pool waits for the trials running now, which are saved
            raise


def _stopped(out, stem: str, summary: dict) -> None:
    """``<stem>_stopped.json``: why the real-time loop stopped the arm, and when."""
    write_atomic(out / f"{stem}_stopped.json", (json.dumps(summary, indent=1) + "\n").encode())


def complete(results: dict, plan: dict) -> bool:
    """Whether a folder's run finished: every controller of ``plan`` ran all its trials
    (none stopped by an interrupt)."""
    return len(results) == len(plan["controllers"]) and not any(
        ds.attrs.get("stopped") for ds in results.values())


def draw(runs: list, progress: list | None = None) -> list[list]:
    """Draw the figures of finished folders, ``runs`` ``[(results, out), ...]`` (``results``:
    {controller: dataset}), all in one pool of processes; each folder's paths, in order.
    ``progress``: per folder, where to say what it wrote (or None)."""
    from ..report.figures import write_many

    drawn = write_many(runs)
    for i, ((_, out), figs) in enumerate(zip(runs, drawn, strict=True)):
        say = progress[i] if progress is not None else None
        (say or _quiet)(f"wrote {len(figs)} figures to {out}/")
    return [list(figs) for figs in drawn]
