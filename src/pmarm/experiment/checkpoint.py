"""Checkpoints of the iteration loop: nothing is lost when a run is interrupted.

After every trial ``k`` a folder receives, each file written atomically (temporary file, fsync,
rename):

1. ``trial_<k>.npz``: that trial's record (numpy arrays; the assembled results are netCDF) --
   once a later trial ends, a trial whose time series the scenario's ``record`` does not keep
   is written again with its figures of merit alone;
2. ``state.npz``: the iteration memory (learned parameters and adaptive estimates), the random
   generator's state, the number of trials done, and the scenario and controller it belongs to.

``state.npz`` is written last, so it never points at a trial file that is not complete. A run
killed at any moment resumes from the last complete trial; a trial that was being written is
simply run again (from the same memory and generator state, so it comes out identical).

Once the trials are assembled into a results file (:func:`.results.save`), :meth:`Checkpoint.
compact` deletes the trial files and notes the results file in ``assembled.json``; the memory
and generator state stay, so a finished run can still be extended (``run_trials`` with
``resume=True``; ``pmarm run --keep-checkpoints``, as the CLI otherwise removes the folder of a
finished run): its records are read back from the results file (bit for bit: netCDF keeps
float64; a trial whose time series the file does not keep comes back as its figures alone).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .._io import write_atomic, write_npz
from ..control.base import Memory
from .results import STORED_METRICS, load
from .sample import TrialRecord
from .scenario import Scenario

__all__ = ["Checkpoint"]

_FIELDS = ("q", "qd", "x_ref", "x_ref_d", "u", "blf")


#: the record's fields that only some scenarios fill
_OPTIONAL = ("force", "x_r", "q_meas", "qd_meas", "p", "p_cmd", "saturated", "lateness")


class Checkpoint:
    """Checkpoint folder of one controller's trials."""

    def __init__(self, folder: str | Path, scenario_toml: str, controller: str):
        self.folder = Path(folder)
        self.scenario_toml = scenario_toml
        self.controller = controller

    def _trial_path(self, k: int) -> Path:
        return self.folder / f"trial_{k + 1:04d}.npz"  # named by trial number, from 1

    def save_record(self, k: int, record: TrialRecord) -> None:
        """Write trial ``k``'s record (again: a trial whose time series are no longer kept,
        :func:`.results.keep_record`, shrinks to its figures)."""
        arrays = {name: getattr(record, name) for name in _FIELDS + _OPTIONAL
                  if getattr(record, name) is not None}
        for name, value in (record.info or {}).items():
            arrays[f"info_{name}"] = np.asarray(value)
        for name, value in (record.metrics or {}).items():
            arrays[f"metric_{name}"] = np.asarray(value)
        write_npz(self._trial_path(k), status=np.array(record.status),
                  n_valid=np.array(record.n_valid), kept=np.array(record.kept),
                  every=np.array(record.every), **arrays)

    def save(self, k: int, record: TrialRecord, memory: Memory, rng: np.random.Generator) -> None:
        if k == 0:  # a new run in this folder: the results file of an earlier one is not it
            (self.folder / "assembled.json").unlink(missing_ok=True)
        self.save_record(k, record)
        write_npz(
            self.folder / "state.npz",
            next_trial=np.array(k + 1),
            memory_trials=np.array(memory.trials),
            memory_owner=np.array(memory.owner),
            rng=np.array(json.dumps(rng.bit_generator.state)),
            scenario=np.array(self.scenario_toml),
            controller=np.array(self.controller),
            **{f"mem_{name}": v for name, v in memory.arrays.items()},
        )

    def compact(self, results: str | os.PathLike) -> None:
        """The results file ``results`` holds every trial now: delete the trial files, and note
        the file so that :meth:`load` reads the records from it (to extend the run)."""
        rel = os.path.relpath(Path(results).resolve(), self.folder.resolve())
        write_atomic(self.folder / "assembled.json", json.dumps({"results": rel}).encode())
        for p in self.folder.glob("trial_*.npz"):
            p.unlink()

    def _assembled(self):
        """The results dataset noted by :meth:`compact`, or None."""
        note = self.folder / "assembled.json"
        if not note.is_file():
            return None

        try:
            return load(self.folder / json.loads(note.read_text())["results"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def check(self) -> None:
        """Refuse (ValueError) a folder whose checkpoint belongs to another run: another
        controller, or a scenario whose trials differ (what is kept of them may)."""
        path = self.folder / "state.npz"
        if path.is_file():
            with np.load(path) as z:
                self._check(z)

    def _check(self, z) -> None:

        if (str(z["controller"]) != self.controller
                or not Scenario.same_simulation(str(z["scenario"]), self.scenario_toml)):
            raise ValueError(
                f"checkpoint {str(self.folder)!r} belongs to another run (controller "
                f"{str(z['controller'])!r} or another scenario); resume it with its own "
                f"scenario.toml, or use a fresh output folder"
            )

    def load(self) -> tuple[int, Memory, dict, list[TrialRecord]] | None:
        """``(next_trial, memory, rng_state, records)``, or None when nothing was saved yet."""
        for stale in self.folder.glob(".*.tmp"):  # a write interrupted before its rename
            stale.unlink()
        path = self.folder / "state.npz"
        if not path.is_file():
            return None
        with np.load(path) as z:
            self._check(z)
            next_trial = int(z["next_trial"])
            memory = Memory({k[4:]: z[k].copy() for k in z.files if k.startswith("mem_")},
                            int(z["memory_trials"]),
                            owner=str(z["memory_owner"]) if "memory_owner" in z.files else "")
            rng_state = json.loads(str(z["rng"]))
        records = []
        assembled = None
        for k in range(next_trial):
            p = self._trial_path(k)
            if not p.is_file() and assembled is None:
                assembled = self._assembled()
            if not p.is_file() and assembled is not None and assembled.sizes["trial"] > k:
                records.append(records_from_results(assembled, k))
                continue
            if not p.is_file():
                raise ValueError(f"checkpoint {str(self.folder)!r} lacks {p.name}; it cannot be "
                                 f"resumed")
            with np.load(p) as z:
                info = {k[5:]: _info_value(z[k]) for k in z.files if k.startswith("info_")}
                figs = {k[7:]: z[k].item() for k in z.files if k.startswith("metric_")}
                records.append(TrialRecord(
                    *(z[name] if name in z.files else None for name in _FIELDS),
                    status=str(z["status"]), n_valid=int(z["n_valid"]), info=info or None,
                    metrics=figs or None, kept=bool(z["kept"]) if "kept" in z.files else True,
                    every=int(z["every"]) if "every" in z.files else 1,
                    **{name: z[name] if name in z.files else None for name in _OPTIONAL}))
        return next_trial, memory, rng_state, records


#: variables of a results dataset over ``trial`` that are no learning diagnostics (``info``)
_RECORDED = {"q", "qd", "q_meas", "qd_meas", "x_ref", "x_ref_d", "u", "blf", "status", "n_valid",
             "valid", "p", "p_cmd", "saturated", "n_saturated", "F_measured", "x_r_measured",
             "recorded", "lateness", *STORED_METRICS}


def records_from_results(ds, k: int) -> TrialRecord:
    """The record of trial ``k`` of a results dataset (from :func:`.results.load`), as
    :func:`.results.trial_dataset` assembles it again into the same dataset."""
    info = {}
    for name in ds.data_vars:
        if name not in _RECORDED and ds[name].dims and ds[name].dims[0] == "trial":
            v = ds[name].values[k]
            info[name] = str(v) if ds[name].dtype.kind in "OUS" else np.asarray(v, float).copy()

    kept = bool(ds["recorded"].values[k]) if "recorded" in ds else True
    figs = {name: ds[name].values[k].item() for name in STORED_METRICS if name in ds}

    def opt(name, dtype=None):
        if name not in ds or not kept:
            return None
        a = ds[name].values[k]
        if a.dtype.kind == "f" and np.isnan(a).any():  # a reader that masks the samples after
            a = np.where(np.isnan(a), 0.0, a)           # the trial's end: saved, they are 0
        return a.copy() if dtype is None else a.astype(dtype)

    return TrialRecord(
        *(opt(name) for name in _FIELDS), status=str(ds["status"].values[k]),
        n_valid=int(ds["n_valid"].values[k]), q_meas=opt("q_meas"), qd_meas=opt("qd_meas"),
        force=opt("F_measured"), x_r=opt("x_r_measured"), info=info or None, p=opt("p"),
        p_cmd=opt("p_cmd"), saturated=opt("saturated", np.int64), lateness=opt("lateness"),
        metrics=figs or None,
        kept=kept, every=int(ds.attrs.get("record_every", 1)))


def _info_value(a: np.ndarray):
    """A saved ``info`` entry as it was: text as ``str``, numbers as arrays."""
    return str(a) if a.dtype.kind == "U" else a.copy()
