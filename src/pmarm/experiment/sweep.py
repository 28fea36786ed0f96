"""Sweeps: many cases (gains, disturbances, seeds) of one scenario, as one labelled dataset.

A *case* is the base scenario with some settings changed, named by dotted paths
(``{"ilbc.k2": 30.0, "disturbance.amplitude": 0.5, "seed": 3}``). Each case runs ``trials``
trials of one controller (the learning carries from trial to trial within a case) on the
compiled loop (:mod:`._compiled`) where it applies. Cases are grouped into batches; a batch is
one task for `Dask <https://docs.dask.org>`_: an embedded ``LocalCluster`` (worker threads, one
per core, or worker processes) by default, or the user's cluster at
``scheduler="tcp://host:port"``.
``scheduler="inprocess"`` runs the batches in this process, without Dask.

The result has dims ``(case, trial)``: the per-trial figures of :func:`.results.metrics`, the
status, and one coordinate on ``case`` per swept setting. With ``out`` every finished batch
is written at once (atomically) under ``out/parts/``; a rerun with the same sweep skips what is
there, so an interrupted sweep resumes.

Sweep files (TOML)::

    scenario = "paper"          # a preset name or a scenario TOML file
    controller = "ilbc"
    trials = 1
    [base]                       # changes for every case
    T = 1.0
    [grid]                       # every combination of these values
    "ilbc.k2" = [10.0, 20.0, 40.0]
    [sample]                     # and/or: `cases` random draws, uniform in [low, high]
    cases = 100
    seed = 0
    "disturbance.amplitude" = [0.0, 1.0]
    [seeds]                      # repeat every case with these scenario seeds
    values = [0, 1, 2]
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from .._io import write_npz
from .._version import __version__
from ..control import check_name, make_controller
from ..control.base import Memory
from ..sensors import noise_generator
from .reference import build_reference
from .results import METRIC_ATTRS, read_netcdf, record_metrics, trial_numbers, write_netcdf
from .scenario import SCENARIOS, Scenario, tomllib
from .settings import apply_settings, get_setting
from .simulate import simulate_trial
from .trials import make_plant

__all__ = ["Sweep", "SweepInterrupted", "apply_settings", "get_setting", "make_cases", "run_sweep",
           "save_sweep", "load_sweep"]

_METRICS = ("max_s1_pma", "rms_s1_pma", "final_s1_pma", "max_u_pma", "max_s1_scara",
            "rms_s1_scara", "final_s1_scara", "max_u_scara", "effort_pma", "effort_scara",
            "tv_u_pma", "tv_u_scara")


@dataclass(frozen=True)
class Sweep:
    """A base scenario, a controller, and the list of cases (dicts of dotted settings)."""

    scenario: Scenario
    controller: str
    cases: tuple
    trials: int = 1

    def __post_init__(self):
        if not isinstance(self.scenario, Scenario):
            raise ValueError(f"scenario must be a pmarm.Scenario, got "
                             f"{type(self.scenario).__name__}")
        check_name(self.controller)
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise ValueError(f"trials must be a whole number >= 1, got {self.trials!r}")
        if len(self.cases) == 0:
            raise ValueError("a sweep needs at least one case")
        keys = set(self.cases[0])
        for i, case in enumerate(self.cases):
            if not isinstance(case, Mapping) or set(case) != keys:
                raise ValueError(f"case {i} must set the same settings as case 0 "
                                 f"({', '.join(sorted(keys))}), got {case!r}")
        for i, case in enumerate(self.cases):  # every case is valid before any runs
            try:
                apply_settings(self.scenario, case)
            except ValueError as exc:
                raise ValueError(f"case {i}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Sweep:
        """Read a sweep file (format in the module docstring)."""
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ValueError(f"sweep file {str(path)!r} cannot be read: {exc.strerror}") from None
        return cls.from_toml_text(text, base_dir=Path(path).parent, name=str(path))

    @classmethod
    def from_toml_text(cls, text: str, *, base_dir: Path = Path("."), name: str = "<text>") -> Sweep:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"sweep file {name!r} is not valid TOML: {exc}") from None
        allowed = {"scenario", "controller", "trials", "base", "grid", "sample", "seeds"}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(f"sweep file {name!r}: unknown key {unknown[0]!r} (allowed: "
                             f"{', '.join(sorted(allowed))})")
        sc_name = data.get("scenario", "paper")
        if not isinstance(sc_name, str):
            raise ValueError(f"sweep file {name!r}: scenario must be a preset name or a file, "
                             f"got {sc_name!r}")
        if sc_name in SCENARIOS:
            scenario = SCENARIOS[sc_name]()
        else:
            scenario = Scenario.from_toml(base_dir / sc_name)
        scenario = apply_settings(scenario, _table(data, "base", name))
        cases = make_cases(grid=_table(data, "grid", name), sample=_table(data, "sample", name),
                           seeds=_table(data, "seeds", name).get("values"))
        return cls(scenario, data.get("controller", "ilbc"), tuple(cases), data.get("trials", 1))

    def key(self) -> str:
        """A hash of everything that decides the results (for resuming)."""
        blob = json.dumps([self.scenario.simulation_toml(), self.controller, self.trials,
                           [sorted(c.items()) for c in self.cases]], default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _table(data, key, name) -> dict:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise ValueError(f"sweep file {name!r}: [{key}] must be a table, got {t!r}")
    return dict(t)


def make_cases(grid: Mapping | None = None, sample: Mapping | None = None,
               seeds: Sequence[int] | None = None) -> list[dict]:
    """Cases from a full-factorial ``grid`` (path -> list of values), ``sample`` (``cases``
    random draws, ``seed``, and path -> ``[low, high]`` uniform ranges) and a list of scenario
    ``seeds`` that repeats every case."""
    grid = dict(grid or {})
    sample = dict(sample or {})
    for path, values in grid.items():
        if not isinstance(values, list | tuple) or len(values) == 0:
            raise ValueError(f"grid {path!r} must be a non-empty list of values, got {values!r}")
    cases = [dict(zip(grid, combo, strict=True))
             for combo in itertools.product(*grid.values())] or [{}]
    if sample:
        n = sample.pop("cases", None)
        seed = sample.pop("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"sample.cases must be a whole number >= 1, got {n!r}")
        rng = np.random.default_rng(seed)
        draws = []
        for path, rng_ in sample.items():
            if (not isinstance(rng_, list | tuple) or len(rng_) != 2
                    or not all(isinstance(x, int | float) for x in rng_) or not rng_[0] <= rng_[1]):
                raise ValueError(f"sample {path!r} must be [low, high] with low <= high, got {rng_!r}")
        for _ in range(n):
            draws.append({p: float(rng.uniform(lo, hi)) for p, (lo, hi) in sample.items()})
        cases = [{**c, **d} for c in cases for d in draws]
    if seeds is not None:
        if not isinstance(seeds, list | tuple) or not all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
            raise ValueError(f"seeds.values must be a list of whole numbers >= 0, got {seeds!r}")
        cases = [{**c, "seed": s} for c in cases for s in seeds]
    return cases


# ---------------------------------------------------------------------------------- one batch
def run_batch(scenario: Scenario, controller: str, cases: Sequence[Mapping], trials: int,
              engine: str = "auto") -> dict[str, np.ndarray]:
    """Run ``cases`` in this process; arrays of shape ``(len(cases), trials)`` per figure."""
    out = {m: np.full((len(cases), trials), np.nan) for m in _METRICS}
    out["psi_violations"] = np.zeros((len(cases), trials), np.int64)
    out["n_valid"] = np.zeros((len(cases), trials), np.int64)
    status = np.empty((len(cases), trials), dtype=object)
    references: dict = {}
    for i, case in enumerate(cases):
        sc = apply_settings(scenario, case)
        key = (sc.reference, sc.arm, sc.T, sc.dt, sc.force, sc.barrier)  # the reference and psi
        if key not in references:
            references[key] = build_reference(sc)
        ref = references[key]
        ctrl = make_controller(controller, sc)
        rng = np.random.default_rng(sc.seed)
        mem = Memory()
        for k in range(trials):
            rec, mem = simulate_trial(make_plant(sc, rng, k), ctrl, mem, ref, sc, engine=engine,
                                      rng=noise_generator(sc.seed, k))
            for name, value in record_metrics(sc, ref, rec).items():
                if name in out:
                    out[name][i, k] = value
            status[i, k] = rec.status
    out["status"] = status
    return out


# ---------------------------------------------------------------------------------- the sweep
def _parts_dir(out: Path, sweep: Sweep) -> Path:
    return out / "parts" / sweep.key()


def _save_part(path: Path, part: dict) -> None:
    write_npz(path, **{k: (v.astype(str) if k == "status" else v) for k, v in part.items()})


def _load_part(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            part = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None  # a damaged part is simply run again
    part["status"] = part["status"].astype(object)
    return part


class SweepInterrupted(Exception):
    """:func:`run_sweep` stopped (its ``stop`` returned True): ``done`` trials of ``total`` are
    finished, the batches among them saved under ``out/parts/`` when ``out`` was given (a rerun
    of the same sweep resumes from them); ``run`` of them ran in this call."""

    def __init__(self, done: int, total: int, run: int):
        super().__init__(f"sweep interrupted after {done} of {total} trials")
        self.done, self.total, self.run = done, total, run


class _Bar:
    """A one-line text progress bar on stderr: completed trials, rate, time left. Trials
    resumed from saved parts (:meth:`skip`) count as done, not in the rate."""

    def __init__(self, total: int, stream=None, width: int = 30):
        self.total, self.done, self.width, self.skipped = total, 0, width, 0
        self.stream = sys.stderr if stream is None else stream
        self.t0 = time.perf_counter()
        self.open = False  # a line is on the terminal, not ended yet

    def skip(self, n: int) -> None:
        self.skipped += n
        self.update(n)

    def update(self, n: int) -> None:
        self.done += n
        el = time.perf_counter() - self.t0
        ran = self.done - self.skipped
        rate = ran / el if el > 0 and ran > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        fill = int(self.width * self.done / max(self.total, 1))
        resumed = f" ({self.skipped} resumed)" if self.skipped else ""
        self.stream.write(f"\rsweep [{'#' * fill}{'.' * (self.width - fill)}] {self.done}/"
                          f"{self.total} trials{resumed}, {rate:.1f} trials/s, "
                          f"{'?' if math.isinf(left) else f'{left:.0f}'} s left ")
        self.open = self.done < self.total
        if not self.open:
            self.stream.write("\n")
        self.stream.flush()

    def end_line(self) -> None:
        """End the bar's line (before a message of its own)."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False


def run_sweep(sweep: Sweep, *, scheduler: str | None = None, n_workers: int | None = None,
              processes: bool = False, batch_size: int | None = None,
              out: str | os.PathLike | None = None,
              progress: bool | Callable[[int], None] = False, engine: str = "auto",
              stop: Callable[[], bool] | None = None) -> xr.Dataset:
    """Run every case of ``sweep``; returns the ``(case, trial)`` dataset (and writes it to
    ``out/sweep.nc`` when ``out`` is given).

    ``scheduler``: ``None`` starts an embedded ``dask.distributed.LocalCluster`` with
    ``n_workers`` (default: one per core) worker threads in this process -- the compiled trial
    loop releases the GIL, so they use every core without the start-up of worker processes --
    or, with ``processes=True``, as many single-threaded worker processes; an address
    (``"tcp://host:8786"``) uses that cluster; ``"inprocess"`` runs here without Dask.
    ``batch_size``: cases per task (default: about four tasks per worker).
    ``progress``: True for a text bar on stderr, or a callable given the trials just finished
    (first, when resuming, the trials found in ``out/parts/``).
    ``stop``: a callable asked between batches (e.g. ``threading.Event().is_set``); once it
    returns True no further batch starts, the batches running finish (and are kept), and
    :class:`SweepInterrupted` is raised (the finished batches are saved: a rerun resumes).
    Each worker thread is given one batch at a time, so nothing is queued to cancel.
    ``ds.attrs["this_run"]`` says how many trials ran in this call and how many were resumed
    (not written to the file).
    """
    if not isinstance(sweep, Sweep):
        raise ValueError(f"sweep must be a pmarm Sweep, got {type(sweep).__name__}")
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                                  or n_workers < 1):
        raise ValueError(f"n_workers must be a whole number >= 1, got {n_workers!r}")
    if scheduler is not None and not isinstance(scheduler, str):
        raise ValueError(f"scheduler must be None, 'inprocess' or an address, got {scheduler!r}")
    n_cases = len(sweep.cases)
    workers = n_workers or os.cpu_count() or 1
    if batch_size is None:
        batch_size = max(1, math.ceil(n_cases / (4 * workers)))
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"batch_size must be a whole number >= 1, got {batch_size!r}")
    batches = [(i, sweep.cases[i: i + batch_size]) for i in range(0, n_cases, batch_size)]
    parts: dict[int, dict] = {}
    pdir = None
    if out is not None:
        pdir = _parts_dir(Path(out), sweep)
        pdir.mkdir(parents=True, exist_ok=True)
        for start, cases in batches:
            part = _load_part(pdir / f"batch_{start:07d}.npz")
            if part is not None and len(part["status"]) == len(cases):  # (another batch size)
                parts[start] = part
    if stop is not None and not callable(stop):
        raise ValueError(f"stop must be a callable returning True to stop, got "
                         f"{type(stop).__name__}")
    stop = stop or (lambda: False)
    todo = [(s, c) for s, c in batches if s not in parts]
    bar = _Bar(n_cases * sweep.trials) if progress is True else None
    report = (bar.update if bar is not None else progress) if progress else None
    resumed = sum(len(p["status"]) for p in parts.values()) * sweep.trials
    if parts and bar is not None:
        bar.skip(resumed)
    elif parts and report is not None:
        report(resumed)

    def done(start, part):
        parts[start] = part
        if pdir is not None:
            _save_part(pdir / f"batch_{start:07d}.npz", part)
        if report is not None:
            report(len(part["status"]) * sweep.trials)

    if todo and scheduler == "inprocess":
        for start, cases in todo:
            if stop():
                break
            done(start, run_batch(sweep.scenario, sweep.controller, cases, sweep.trials, engine))
    elif todo:
        _run_dask(sweep, todo, scheduler, workers, processes, engine, done, stop)
    finished = sum(len(p["status"]) for p in parts.values()) * sweep.trials
    if len(parts) < len(batches):
        if bar is not None:
            bar.end_line()
        raise SweepInterrupted(finished, n_cases * sweep.trials, finished - resumed)
    result = _assemble(sweep, [parts[s] for s, _ in batches])
    if out is not None:
        save_sweep(result, Path(out) / "sweep.nc")
    result.attrs["this_run"] = {"trials": finished - resumed, "resumed": resumed}
    return result


def _warm_up(sweep: Sweep, engine: str) -> None:
    """Compile (or load from cache) the kernels once, before the workers all do it at once."""
    sc = apply_settings(sweep.scenario, sweep.cases[0])
    short = sc.replace(T=sc.dt * (math.ceil(sc.rho / sc.dt) + 2), trials=1)
    run_batch(short, sweep.controller, [{}], 1, engine)


def check_dask() -> None:
    """Refuse a sweep on Dask where dask.distributed is not installed: a ValueError naming
    the way without Dask (``pmarm sweep --inprocess``, ``scheduler="inprocess"``) and the
    install that adds it (the README's)."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise ValueError("a sweep on Dask needs dask.distributed, which is not installed: run "
                         "it here without Dask with --inprocess (scheduler='inprocess' from "
                         "Python), or install the sweep extra in pmarm's folder: python -m pip "
                         "install -e '.[sweep]'") from None


def _run_dask(sweep, todo, scheduler, workers, processes, engine, done, stop) -> None:
    check_dask()
    from dask.distributed import Client, LocalCluster, wait

    _warm_up(sweep, engine)
    if stop():
        return
    cluster = None
    if scheduler is None:
        if processes:
            with _workers_ignore_sigint():  # Ctrl-C is for this process: it stops the sweep
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
        else:
            cluster = LocalCluster(n_workers=1, threads_per_worker=workers, processes=False,
                                   dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise ValueError(f"scheduler {scheduler!r} cannot be reached: {exc}") from None
    try:
        sc = client.scatter(sweep.scenario, broadcast=True)
        _feed(client, sc, sweep, list(todo), engine, done, stop, wait)
    finally:
        with _quiet_dask():
            client.close()
            if cluster is not None:
                cluster.close()


def _feed(client, sc, sweep, queue: list, engine, done, stop, wait) -> None:
    """Keep every worker thread busy with one batch, no more: a stopped sweep then only waits
    for the batches running (and keeps them) and has nothing queued to cancel."""
    running: dict = {}

    def refill():
        window = max(1, sum(client.nthreads().values()))
        while queue and len(running) < window and not stop():
            start, cases = queue.pop(0)
            running[client.submit(run_batch, sc, sweep.controller, list(cases), sweep.trials,
                                  engine, pure=False)] = start

    refill()
    while running:
        try:  # a short wait, so that stop() is asked while the batches run
            finished, _ = wait(list(running), timeout=0.2, return_when="FIRST_COMPLETED")
            for fut in finished:
                done(running.pop(fut), fut.result())
        except TimeoutError:
            continue
        except Exception:
            if stop():  # the workers went with the interrupt: what is saved stays
                return
            raise
        refill()


class _workers_ignore_sigint:
    """SIGINT ignored while worker processes start (they inherit it), so that Ctrl-C in a
    terminal, which reaches the whole process group, stops the sweep here and not its workers
    mid-batch (with their tracebacks)."""

    def __enter__(self):
        import signal
        import threading

        self.installed = threading.current_thread() is threading.main_thread()
        if self.installed:
            self.previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        return self

    def __exit__(self, *exc) -> None:
        import signal

        if self.installed:  # None: a handler set outside Python; Python's own Ctrl-C then
            signal.signal(signal.SIGINT, self.previous if self.previous is not None
                          else signal.default_int_handler)


class _quiet_dask:
    """Dask's log of cancelled tasks silenced while a stopped sweep shuts its cluster down."""

    def __enter__(self):
        import logging

        self.loggers = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
        self.levels = [lg.level for lg in self.loggers]
        for lg in self.loggers:
            lg.setLevel(logging.CRITICAL)
        return self

    def __exit__(self, *exc) -> None:
        for lg, level in zip(self.loggers, self.levels, strict=True):
            lg.setLevel(level)


def _assemble(sweep: Sweep, parts: list[dict]) -> xr.Dataset:

    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    dims = ("case", "trial")
    data = {k: (dims, v) for k, v in cat.items() if k != "status"}
    data["status"] = (dims, cat["status"].astype(str).astype(object))
    coords = {"case": np.arange(len(sweep.cases)), "trial": trial_numbers(sweep.trials)}
    for path in sweep.cases[0]:
        values = [c[path] for c in sweep.cases]
        coords[path] = ("case", np.asarray(values)
                        if not isinstance(values[0], tuple | list | dict)  # tables: as text
                        else np.asarray([json.dumps(v, sort_keys=True) if isinstance(v, dict)
                                         else str(v) for v in values]))
    ds = xr.Dataset(data, coords=coords,
                    attrs={"controller": sweep.controller, "scenario": sweep.scenario.toml(),
                           "trials": sweep.trials, "settings": json.dumps(list(sweep.cases[0])),
                           "pmarm_version": __version__})
    for name in ds.data_vars:
        ds[name].attrs.update(METRIC_ATTRS.get(name, {}))
    return ds


def save_sweep(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write a sweep dataset as netCDF (atomic)."""
    if not isinstance(ds, xr.Dataset) or "status" not in ds or "case" not in ds.dims:
        raise ValueError(f"ds must be a sweep dataset from run_sweep, got {type(ds).__name__}")
    return write_netcdf(ds, path)


def load_sweep(path: str | os.PathLike) -> xr.Dataset:
    """Read a sweep dataset written by :func:`run_sweep` (fully into memory)."""
    return read_netcdf(path, "sweep")
