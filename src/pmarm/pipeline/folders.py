"""What a run checks before it writes: output folders (writable, not another run's), results
files, and what ``overwrite`` removes.

Every check raises a one-line ValueError naming the flag, the value and what to do instead,
before anything is written (``pmarm.cli.main`` prints it and exits with status 2).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..experiment import Scenario, load
from ..experiment.results import file_stem

__all__ = ["check_folder", "check_file", "make_folder", "refuse_another_run", "clear_run",
           "load_results", "trials_done"]


def trials_done(folder, scenario, name: str) -> int:
    """Trials of ``name`` finished in ``folder``: its results file's, else its checkpoint's."""
    stem = file_stem(name)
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
    stems = [file_stem(c) for c in plan["controllers"]]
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
    try:
        saved = json.loads((out / "run.json").read_text())
        named, extras = saved.get("controllers", []), saved.get("extras", [])
    except (OSError, ValueError, AttributeError):
        named, extras = [], []
    stems = {file_stem(c) for c in [*controllers, *(
        named if isinstance(named, list) else [])]}
    for stem in stems:
        if "/" in stem or os.sep in stem or stem.startswith("."):
            continue  # not a controller's file name: nothing of a run
        (out / f"{stem}.nc").unlink(missing_ok=True)
        (out / f"{stem}_trials.csv").unlink(missing_ok=True)
        (out / f"{stem}_stopped.json").unlink(missing_ok=True)  # a real-time run's stop
        if (out / "checkpoints" / stem).is_dir():
            shutil.rmtree(out / "checkpoints" / stem)
    if (out / "checkpoints").is_dir() and not any((out / "checkpoints").iterdir()):
        (out / "checkpoints").rmdir()
    from ..report.figures import FIGURES

    for name in list(FIGURES) + ["learning_curve", "fig16_pressures"]:  # and the former name
        (out / f"{name}.png").unlink(missing_ok=True)
    for name in ("summary.txt", "summary.csv", "learning.csv", "index.html", "scenario.toml",
                 "run.json"):
        (out / name).unlink(missing_ok=True)
    for folder in extras if isinstance(extras, list) else []:
        sub = out / str(folder)
        if sub.is_dir() and sub.resolve().parent == out.resolve():
            clear_run(sub)
            if not any(sub.iterdir()):
                sub.rmdir()


def load_results(path, flag: str):
    """A results file of ``pmarm run`` / ``reproduce`` (``<controller>.nc``), or a one-line
    ValueError naming ``flag`` and saying what the file is instead."""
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
