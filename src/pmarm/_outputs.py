"""What the CLI checks before it writes: output folders (writable, not another run's), the
memory and disk a run needs, results files; and Ctrl-C during a run.

Every check raises a one-line ValueError naming the flag, the value and what to do instead,
before anything is written (``pmarm.cli.main`` prints it and exits with status 2).
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

__all__ = ["Interrupt", "check_folder", "check_file", "make_folder", "refuse_another_run",
           "clear_run", "check_resources", "check_sweep_memory", "load_results", "trials_done"]


class Interrupt:
    """SIGINT during a run: the first stops every controller after its current trial (the
    finished trials are checkpointed, the run is resumable), the second stops at once."""

    def __init__(self, command: str, resume_cmd: str, *, newline: bool = False,
                 what: str = "stopping after the current trial"):
        import threading

        self.command, self.resume_cmd = command, resume_cmd
        self.newline, self.what = newline, what  # newline: a progress bar may hold the line
        self.event = threading.Event()
        self.previous = None
        self.main = threading.current_thread() is threading.main_thread()
        self.pid = os.getpid()  # a forked child (drawing figures) inherits the handler

    def is_set(self) -> bool:
        return self.event.is_set()

    def __enter__(self):
        import signal

        if self.main:  # signal handlers live in the main thread only
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        import signal

        if self.main:
            signal.signal(signal.SIGINT, self.previous if self.previous is not None
                          else signal.default_int_handler)

    def _handle(self, signum, frame) -> None:
        if os.getpid() != self.pid:
            return  # the Ctrl-C of the terminal reached a child too: the parent handles it
        nl = "\n" if self.newline else ""
        if self.event.is_set():
            sys.stdout.flush()
            print(f"{nl}pmarm {self.command}: interrupted again: stopped now; the trials "
                  f"finished before are kept; continue with: {self.resume_cmd}",
                  file=sys.stderr, flush=True)
            os._exit(130)
        self.event.set()
        print(f"{nl}pmarm {self.command}: interrupted: {self.what} (Ctrl-C again stops at "
              f"once)", file=sys.stderr, flush=True)


def trials_done(folder, scenario, name: str) -> int:
    """Trials of ``name`` finished in ``folder``: its results file's, else its checkpoint's."""
    stem = name.replace(":", ".")
    final = folder / f"{stem}.nc"
    if final.is_file():
        return int(load_results(final, "--resume").sizes["trial"])
    state = folder / "checkpoints" / stem / "state.npz"
    if state.is_file():
        try:
            with np.load(state) as z:
                return int(z["next_trial"])
        except (OSError, ValueError, KeyError):
            return 0
    return 0


#: folders that hold no files of the user's (pseudo file systems)
_SYSTEM = ("/proc", "/sys")


def check_folder(value: str, flag: str):
    """``value`` as an output folder that can be written (it need not exist yet; nothing is
    created here), or a ValueError naming ``flag``."""
    from pathlib import Path

    if not value or not value.strip():
        raise ValueError(f"{flag} {value!r} is empty; name an output folder")
    out = Path(value)
    root = _system_root(out)
    if root:
        raise ValueError(f"{flag} {value!r} is in {root}, a system folder that cannot hold "
                         f"results; choose another folder")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{flag} {value!r} is a file, not a folder")
    _check_writable(out, value, flag)
    return out


def check_file(value: str, flag: str, overwrite: bool = False):
    """``value`` as an output file that can be written (its folder need not exist yet; nothing
    is created here); an existing file only with ``overwrite``. Else a ValueError naming
    ``flag``."""
    from pathlib import Path

    if not value or not value.strip():
        raise ValueError(f"{flag} {value!r} is empty; name an output file")
    out = Path(value)
    root = _system_root(out)
    if root:
        raise ValueError(f"{flag} {value!r} is in {root}, a system folder; choose another file")
    if out.is_dir() or value.endswith(("/", os.sep)):
        raise ValueError(f"{flag} {value!r} is a folder, not a file; name the file to write")
    if out.exists() and not overwrite:
        raise ValueError(f"{flag} {value!r} exists; pass --overwrite to replace it, or choose "
                         f"another file")
    _check_writable(out.parent, value, flag)
    return out


def _system_root(path) -> str | None:
    """The system folder of :data:`_SYSTEM` that ``path`` lies in, if any."""
    from pathlib import Path

    resolved = Path(path).resolve()
    for root in _SYSTEM:
        if resolved == Path(root) or Path(root) in resolved.parents:
            return root
    return None


def _check_writable(folder, value: str, flag: str) -> None:
    """Refuse a ``folder`` (it need not exist) whose nearest existing part is a file or cannot
    be written."""
    there = folder
    while not there.exists():  # the nearest part of the path that exists
        there = there.parent
    if not there.is_dir():
        raise ValueError(f"{flag} {value!r} lies under {str(there)!r}, which is a file, not a "
                         f"folder")
    if not os.access(there, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {value!r} cannot be written: {str(there)!r} is not writable "
                         f"(permission denied or a read-only file system)")


def make_folder(out, flag: str) -> None:
    """Create ``out`` (checked by :func:`check_folder`) and prove a file can be written in it;
    on failure remove what was created and raise a one-line ValueError."""
    import tempfile

    made = []
    there = out
    while not there.exists():
        made.append(there)
        there = there.parent
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".pmarm.", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        for folder in made:
            try:
                folder.rmdir()
            except OSError:
                pass
        raise ValueError(f"{flag} {str(out)!r} cannot be written: {exc.strerror}") from None


def refuse_another_run(out, scenario, plan: dict, command: str) -> None:
    """Refuse an ``--out`` that holds the results of another run (another scenario, other
    controllers or trials): the folder would mix two runs. The same run again is fine (it
    writes the same files)."""
    stems = [c.replace(":", ".") for c in plan["controllers"]]
    markers = [out / "run.json", out / "scenario.toml"] + [out / f"{s}.nc" for s in stems]
    if not any(p.exists() for p in markers):
        return
    why = _differs(out, scenario, plan)
    if why is None:
        unfinished = _unfinished(out, scenario, plan)
        if unfinished is None:
            return  # the same run, finished: running it again writes the same files
        raise ValueError(f"--out {str(out)!r} holds this run unfinished ({unfinished}); nothing "
                         f"was written: continue it with pmarm {command} --resume "
                         f"{str(out)!r}, pass --overwrite to start it again, or choose another "
                         f"--out")
    raise ValueError(f"--out {str(out)!r} holds the results of another run ({why}); nothing was "
                     f"written: pass --overwrite to replace them, continue that run with pmarm "
                     f"{command} --resume {str(out)!r}, or choose another --out")


def _unfinished(out, scenario, plan: dict) -> str | None:
    """Which controller of the run saved in ``out`` (the same run as ``plan``) has not finished
    its trials, in words; None when every one has (or none has started)."""
    by = plan.get("trials_by", {})
    for name in plan["controllers"]:
        want = by.get(name, plan["trials"]) or scenario.trials
        have = trials_done(out, scenario, name)
        if 0 < have < want:
            return f"{name}: {have} of {want} trials"
    return None


def _differs(out, scenario, plan: dict) -> str | None:
    """How the run saved in ``out`` differs from ``scenario`` and ``plan``; None if it is the
    same run."""
    from .experiment import Scenario

    try:
        saved = json.loads((out / "run.json").read_text())
        if not isinstance(saved, dict):
            raise ValueError
    except (OSError, ValueError):
        return "its run.json is missing or unreadable"
    try:
        before = Scenario.from_toml(out / "scenario.toml")
    except ValueError:
        return "its scenario.toml is missing or unreadable"
    if before.toml() != scenario.toml():
        if before.simulation_toml() == scenario.simulation_toml():  # the same trials, kept
            r, now = before.record, scenario.record                  # otherwise
            return (f"the same trials, but it keeps record.trials = {r.trials!r}, record.every "
                    f"= {r.every} (this run: {now.trials!r}, {now.every}); --record {r.trials} "
                    f"--record-every {r.every} matches it")
        if before.name != scenario.name:
            return f"scenario {before.name!r}, not {scenario.name!r}"
        return f"another scenario: {_first_difference(before.to_dict(), scenario.to_dict())}"
    for key in ("controllers", "trials", "extras", "trials_by"):
        if (saved.get(key) or None) != (json.loads(json.dumps(plan.get(key))) or None):
            return f"{key} {json.dumps(saved.get(key))}, not {json.dumps(plan.get(key))}"
    return None


def _first_difference(before: dict, now: dict, path: str = "") -> str:
    """The first setting where two scenario tables differ, in words."""
    for key in sorted(set(before) | set(now), key=str):
        a, b = before.get(key), now.get(key)
        if a == b:
            continue
        name = f"{path}{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            return _first_difference(a, b, name + ".")
        return f"{name} = {json.dumps(a, default=str)}, not {json.dumps(b, default=str)}"
    return "other settings"


def clear_run(out, controllers=()) -> None:
    """Remove the files a run of pmarm wrote in ``out`` (``--overwrite``): the results and
    checkpoints of its controllers (those its run.json names, and ``controllers``), its
    figures, tables and plans, and the same in its sub-folders; nothing else."""
    import shutil

    try:
        saved = json.loads((out / "run.json").read_text())
        named, extras = saved.get("controllers", []), saved.get("extras", [])
    except (OSError, ValueError, AttributeError):
        named, extras = [], []
    stems = {str(c).replace(":", ".") for c in [*controllers, *(
        named if isinstance(named, list) else [])]}
    for stem in stems:
        if "/" in stem or os.sep in stem or stem.startswith("."):
            continue  # not a controller's file name: nothing of a run
        (out / f"{stem}.nc").unlink(missing_ok=True)
        if (out / "checkpoints" / stem).is_dir():
            shutil.rmtree(out / "checkpoints" / stem)
    if (out / "checkpoints").is_dir() and not any((out / "checkpoints").iterdir()):
        (out / "checkpoints").rmdir()
    from .report.figures import FIGURES

    for name in list(FIGURES) + ["learning_curve"]:
        (out / f"{name}.png").unlink(missing_ok=True)
    for name in ("summary.txt", "scenario.toml", "run.json"):
        (out / name).unlink(missing_ok=True)
    for folder in extras if isinstance(extras, list) else []:
        sub = out / str(folder)
        if sub.is_dir() and sub.resolve().parent == out.resolve():
            clear_run(sub)
            if not any(sub.iterdir()):
                sub.rmdir()


def _available_memory() -> int:
    """Bytes of memory available to a new allocation (MemAvailable, else free pages)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not a POSIX system
        return 1 << 62


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover


#: memory of the Python process itself, its libraries and compiled kernels (measured: ~350 MB)
_BASE = 256 * 2**20


def _trial_bytes(sc) -> tuple[int, int]:
    """Bytes of one trial's record and of the reference of scenario ``sc``: samples x channels
    x variables (q, qd, measured q, qd, x_ref, x_ref_d, u; the pressures with PMAs) x 8."""
    samples, n, pmas = sc.n_steps + 1, sc.n, sc.n - sc.n_base
    per_sample = 8 * (7 * n + 4) + (8 * (2 * pmas + 1) if sc.actuator.pneumatic else 0)
    return per_sample * samples, 8 * samples * (6 * n + 10)


def _kept(sc, trials: int) -> float:
    """Trials' worth of time series that a run of ``trials`` trials of ``sc`` holds (its
    ``record`` settings: every trial, the first and the last, or the last; thinned by
    ``record.every``)."""
    whole = {"all": trials, "first_last": min(trials, 2), "last": min(trials, 1)}
    return whole[sc.record.trials] / sc.record.every


def _estimate(sets, jobs: int | None) -> tuple[float, float, str]:
    """Memory (the largest folder's controllers side by side) and disk (every folder) a run
    needs, in bytes, and the largest trial's size in words: from the samples, channels and
    variables of each trial, the trials of each controller and what the scenario keeps of them
    (``record``).

    Per controller a run holds the kept trials' records, their stack in the dataset and the
    netCDF bytes (3 copies), one trial being recorded and the reference (about 6 channels'
    worth of arrays); on disk each kept trial is in its checkpoint and in the results file."""
    memory = disk = 0.0
    what = ""
    for _, sc, plan in sets:
        samples, n = sc.n_steps + 1, sc.n
        trial, reference = _trial_bytes(sc)
        by = plan.get("trials_by", {})
        counts = [by.get(c, plan["trials"]) or sc.trials for c in plan["controllers"]]
        side = min(jobs or len(counts), len(counts))
        each = sorted((trial * (3 * _kept(sc, t) + 1) + reference for t in counts),
                      reverse=True)
        if _BASE + sum(each[:side]) > memory:
            memory = _BASE + sum(each[:side])
            what = (f"T = {sc.T:g} s at dt = {sc.dt:g} s: {samples} samples x {n} channels, "
                    f"{max(counts)} trials, {side} controller{'s' * (side > 1)} side by side")
        disk += sum(2 * trial * _kept(sc, t) + _PER_TRIAL * t for t in counts)
    return memory, disk, what


#: bytes a trial costs on disk whatever is kept of its series: its figures, diagnostics, file
_PER_TRIAL = 4096


def check_resources(sets, jobs: int | None) -> None:
    """Refuse a run that cannot fit in the memory available or on the free disk (estimated
    before it starts; :func:`_estimate`)."""
    import shutil

    memory, disk, what = _estimate(sets, jobs)
    free_mem = _available_memory()
    if memory > free_mem:
        raise ValueError(f"the run needs about {_bytes(memory)} of memory ({what}), more than "
                         f"the {_bytes(free_mem)} available; shorten T, run fewer trials, or "
                         f"fewer controllers side by side (--jobs 1)")
    out = sets[0][0]
    there = out
    while not there.exists():
        there = there.parent
    free_disk = shutil.disk_usage(there).free
    if disk > free_disk:
        raise ValueError(f"the run needs about {_bytes(disk)} of disk in {str(out)!r} (each "
                         f"trial's checkpoint and results), more than the {_bytes(free_disk)} "
                         f"free; shorten T, run fewer trials, or choose another --out")


def check_sweep_memory(sweep, workers: int | None) -> None:
    """Refuse a sweep whose trials side by side cannot fit in the memory available: each worker
    holds a reference and one trial's record (a sweep keeps only per-trial figures)."""
    from .experiment.sweep import apply_settings

    need, what = 0.0, ""
    side = workers or os.cpu_count() or 1
    for case in sweep.cases:
        sc = apply_settings(sweep.scenario, case)
        memory = sum(_trial_bytes(sc))
        if side * memory > need:
            need = side * memory
            what = (f"T = {sc.T:g} s at dt = {sc.dt:g} s: {sc.n_steps + 1} samples x {sc.n} "
                    f"channels, {side} trials side by side")
    free = _available_memory()
    if need > free:
        raise ValueError(f"the sweep needs about {_bytes(need)} of memory ({what}), more than "
                         f"the {_bytes(free)} available; shorten T or use fewer --workers")


def load_results(path, flag: str):
    """A results file of ``pmarm run`` / ``reproduce`` (``<controller>.nc``), or a one-line
    ValueError naming ``flag`` and saying what the file is instead."""
    from pathlib import Path

    from .experiment import load

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{flag} {str(p)!r} is not a file")
    try:
        ds = load(p)
    except Exception:  # noqa: BLE001 - whatever the reader says, the file holds no results
        ds = None
    needed = ("q", "x_ref", "u", "psi", "valid", "status")
    if ds is not None and "case" not in ds.dims and all(v in ds for v in needed):
        return ds
    raise ValueError(f"{flag} {str(p)!r} is not a results file of pmarm run or reproduce "
                     f"({_what_file(p)}); give <controller>.nc from their output folder")


def _what_file(p) -> str:
    """What a file that holds no results is, in a few words."""
    try:
        with open(p, "rb") as f:
            head = f.read(8)
    except OSError as exc:
        return f"it cannot be read: {exc.strerror}"
    if head.startswith((b"CDF", b"\x89HDF")):
        try:
            import xarray as xr

            with xr.open_dataset(p) as ds:
                if "case" in ds.dims:
                    return "it is a sweep; read it with pmarm.experiment.load_sweep"
        except Exception:  # noqa: BLE001 - only to say what the file is
            pass
        return "netCDF without the variables of results"
    if p.suffix.lower() == ".toml":
        return "it is a TOML file"
    return "it is not netCDF"
