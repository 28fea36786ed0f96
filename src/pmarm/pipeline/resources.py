"""The memory and disk a run or a sweep needs, estimated before it starts; a one-line
ValueError when they cannot fit."""

from __future__ import annotations

import os
import shutil

from ..experiment.sweep import apply_settings

__all__ = ["check_resources", "check_sweep_memory"]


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
    worth of arrays); on disk each kept trial is in its checkpoint and in the results file.
    Without ``jobs`` the folders of a reproduction run side by side: their memory adds up."""
    memory = disk = together = 0.0
    what = ""
    for _, sc, plan in sets:
        samples, n = sc.n_steps + 1, sc.n
        trial, reference = _trial_bytes(sc)
        by = plan.get("trials_by", {})
        counts = [by.get(c, plan["trials"]) or sc.trials for c in plan["controllers"]]
        side = min(jobs or len(counts), len(counts))
        each = sorted((trial * (3 * _kept(sc, t) + 1) + reference for t in counts),
                      reverse=True)
        together += sum(each[:side])
        if _BASE + sum(each[:side]) > memory:
            memory = _BASE + sum(each[:side])
            what = (f"T = {sc.T:g} s at dt = {sc.dt:g} s: {samples} samples x {n} channels, "
                    f"{max(counts)} trials, {side} controller{'s' * (side > 1)} side by side")
        disk += sum(2 * trial * _kept(sc, t) + _PER_TRIAL * t for t in counts)
    if jobs is None and len(sets) > 1:  # the folders run side by side (pipeline.api._run_sets)
        memory = _BASE + together
        what += f"; {len(sets)} folders side by side"
    return memory, disk, what


#: bytes a trial costs on disk whatever is kept of its series: its figures, diagnostics, file
_PER_TRIAL = 4096


def check_resources(sets, jobs: int | None) -> None:
    """Refuse a run that cannot fit in the memory available or on the free disk (estimated
    before it starts; :func:`_estimate`)."""
    memory, disk, what = _estimate(sets, jobs)
    free_mem = _available_memory()
    if memory > free_mem:
        lean = [(_, sc.replace(record=sc.record.replace(trials="last")), plan)
                for _, sc, plan in sets]
        fits = (any(sc.record.trials != "last" for _, sc, _ in sets)
                and _estimate(lean, jobs)[0] <= free_mem)
        hint = ("--record last (keep only the last trial's series; the tables count every "
                "trial) fits it, or " if fits else "")
        raise ValueError(f"the run needs about {_bytes(memory)} of memory ({what}), more than "
                         f"the {_bytes(free_mem)} available; {hint}shorten T, run fewer "
                         f"trials, or fewer controllers side by side (--jobs 1)")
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
