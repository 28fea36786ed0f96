"""The iteration loop: trials of one controller on one plant, as a labelled dataset.

``run_trials(scenario, controller="ilbc", plant=None, trials=None)`` returns an
:class:`xarray.Dataset` with dims ``("trial", "time", "channel")`` (see :mod:`.results`).
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable

import numpy as np
import xarray as xr

from ..control import make_controller
from ..control.base import Controller, Memory
from ..plants.base import Plant
from ..sensors import noise_generator
from . import _compiled, feasibility, realtime
from .checkpoint import Checkpoint
from .plant import make_plant
from .reference import build_reference
from .results import keep_record, trial_dataset
from .scenario import Scenario
from .simulate import check_engine, simulate_trial

__all__ = ["run_trials", "make_plant"]

_NOTICE = threading.Lock()  # controllers run side by side: one first-compile notice
_clock = time.perf_counter  # the progress lines' clock


def _infeasible(rec, scenario: Scenario) -> str:
    """What of a finished trial the actuators could not make, for its progress line: how many
    steps and on which channels ("" for none; the count only where the status names it)."""
    if rec.saturated is None:
        return ""
    ran = max(rec.n_valid - 1, 1)  # the steps of the trial
    steps = int(np.count_nonzero(rec.saturated[:ran]))
    if not steps:
        return ""
    q = rec.q_meas if rec.q_meas is not None else rec.q
    which = feasibility.short_channels(scenario, rec.u[:ran], q[:ran])
    if "could not make" in rec.status:
        return f" (over the trial: {which})" if which else ""
    return (f" (the actuators could not make the commanded force on {steps} of its {ran} "
            f"steps, {100 * steps / ran:.0f} %{': ' + which if which else ''})")


def _late(rec, scenario: Scenario) -> str:
    """A real-time trial's timing, for its progress line: the steps that started late and the
    latest start ("" for a simulated trial)."""
    if rec.lateness is None:
        return ""
    late = rec.metrics["late_steps"]
    steps = max(rec.n_valid, 1)
    return (f"; real time: {late} of {steps} steps late by more than "
            f"{scenario.hardware.late:g} step ({100 * late / steps:.2f} %), the latest "
            f"{1e3 * rec.metrics['max_lateness']:.2f} ms")


def _duration(seconds: float) -> str:
    """A duration as a progress line gives it: ``12.3 s``, ``4.5 min``, ``25 min``, ``2.5 h``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    if seconds < 3600:
        return f"{seconds / 60:.{1 if seconds < 600 else 0}f} min"
    return f"{seconds / 3600:.1f} h"


def _timing(elapsed: float, first: float, done: int, left: int) -> str:
    """`` (12.3 s elapsed, about 4 min left)`` after ``done`` trials of this call, the first of
    which took ``first`` seconds (it may have compiled the trial loop: once a second trial has
    run, the rate is that of the trials after it), with ``left`` trials still to run."""
    if not left:
        return f" ({_duration(elapsed)} elapsed)"
    rate = (elapsed - first) / (done - 1) if done > 1 else elapsed / done
    return f" ({_duration(elapsed)} elapsed, about {_duration(rate * left)} left)"


def _drop_series(scenario: Scenario, reference, records: list, ckpt: Checkpoint | None) -> None:
    """Drop the time series of the trials that ``scenario.record`` no longer keeps now that
    another trial has ended (the last trial is no longer the last), in memory and in the
    checkpoint: a long run holds only what its results file will."""
    for i, rec in enumerate(records):
        if rec.kept and not scenario.record.keeps(i, len(records)):
            records[i] = keep_record(scenario, reference, rec, False)
            if ckpt is not None:
                ckpt.save_record(i, records[i])


def run_trials(scenario: Scenario, controller: str | Controller = "ilbc",
               plant: str | Plant | None = None, trials: int | None = None, *,
               memory: Memory | None = None,
               progress: Callable[[str], None] | None = None,
               checkpoint: str | os.PathLike | None = None, resume: bool = False,
               engine: str = "auto", stop: Callable[[], bool] | None = None,
               device=None, between: Callable[[int], None] | None = None) -> xr.Dataset:
    """Run ``trials`` trials (default: ``scenario.trials``) and return them as one dataset.

    ``controller``: a registered name (``"ilbc"``, ``"iilsmc"``, ``"pd"``, ``"ilbc_practical"``)
    or an object of the controller protocol. ``plant``: ``None`` or ``"analytic"`` for the
    scenario's plant, or any object of the plant protocol (then the scenario's disturbance
    phase option does not apply).
    The scenario's sensor stage (``scenario.sensor``, :mod:`pmarm.sensors`) stands between the
    plant -- whichever it is -- and the controller; its noise comes from its own stream of the
    scenario's seed (:func:`pmarm.sensors.noise_generator`).
    ``memory``: start from a saved iteration memory instead of zero. ``checkpoint``: a folder
    that receives, after every trial, that trial's record, the memory and the generator state
    (:mod:`.checkpoint`); with ``resume=True`` the run continues from what the folder holds and
    the result is bit-identical to an uninterrupted run.
    ``engine``: ``"auto"`` (default) runs each trial in the compiled loop where it applies
    (analytic plant, registered controller), ``"reference"`` in the Python
    loop, ``"compiled"`` insists on the compiled loop (see :func:`.simulate.simulate_trial`).
    The final iteration memory is in ``ds.attrs["memory"]`` (a :class:`Memory`; it is not
    written to netCDF -- save it with ``Memory.save``).
    Before the first trial, ``progress`` gets one warning line when the reference needs force
    the actuators cannot make (:func:`.feasibility.notice`: a pull of an extensor PMA, a
    command beyond a ``force_limit``).
    ``stop``: a callable (e.g. ``threading.Event().is_set``) asked between trials; once it
    returns True no further trial starts and the dataset holds the trials done (at least one),
    with ``ds.attrs["stopped"] = 1``; with a checkpoint, ``resume=True`` continues from there.
    Resuming with a larger ``trials`` extends a finished run: the memory of its last trial
    carries on, bit-identical to a run of that many trials.
    ``scenario.record`` says what the dataset keeps of each trial's time series (every sample
    of every trial by default); the figures of merit of every trial are computed at the control
    rate as it ends, whatever is kept.

    ``device``: run each trial in real time on an arm (an object of the
    :class:`.realtime.Device` protocol, e.g. :func:`pmarm.hardware.connect`) instead of a
    plant: :func:`.realtime.device_trial`, whose records hold each step's ``lateness``;
    ``stop()`` is then asked every control step, and the arm is stopped at once. A trial the
    loop had to stop (:class:`.realtime.DeviceStopped`: a stale or non-finite measurement,
    overruns, Ctrl-C) is not kept: the dataset holds the trials before it, with
    ``ds.attrs["stopped"] = 1`` and ``ds.attrs["device_stop"]`` (its reason, as JSON), and a
    resumed run runs it again; the exception is raised again when no trial had finished.
    ``between(k)`` is called before each trial ``k`` on the device (a pause, a prompt before the
    arm moves again; the caller knows which is the first of its run).
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a pmarm.Scenario, got {type(scenario).__name__}")
    check_engine(engine)
    if trials is None:
        trials = scenario.trials
    if isinstance(trials, bool) or not isinstance(trials, int | np.integer) or trials < 1:
        raise ValueError(f"trials must be a whole number >= 1, got {trials!r}")
    if isinstance(controller, str):
        name = controller
        ctrl = make_controller(controller, scenario)
    else:
        for attr in ("start", "step", "finish"):
            if not callable(getattr(controller, attr, None)):
                raise ValueError(f"controller must be a registered name or implement the "
                                 f"controller protocol; {type(controller).__name__} has no "
                                 f"{attr}()")
        ctrl = controller
        name = getattr(controller, "name", type(controller).__name__)
    rng = np.random.default_rng(scenario.seed)
    if isinstance(plant, str) and plant in ("analytic", "mujoco"):
        if plant != scenario.plant:
            scenario = scenario.replace(plant=plant)
        plant = None
    if plant is None:
        fixed_plant = None
    elif isinstance(plant, str):
        raise ValueError(f"unknown plant {plant!r}; known: analytic, mujoco (or pass a plant "
                         f"object)")
    else:
        for attr in ("reset", "step", "state"):
            if not callable(getattr(plant, attr, None)):
                raise ValueError(f"plant must implement the Plant protocol; it has no {attr}()")
        if getattr(plant, "n", None) != scenario.n:
            raise ValueError(f"plant.n must be {scenario.n} (the scenario's channels), got "
                             f"{getattr(plant, 'n', None)!r}")
        fixed_plant = plant
    reference = build_reference(scenario)
    if memory is not None and not isinstance(memory, Memory):
        raise ValueError(f"memory must be a pmarm Memory or None, got {type(memory).__name__}")
    mem = Memory() if memory is None else memory
    records: list = []
    start = 0
    ckpt = None
    if checkpoint is not None:
        ckpt = Checkpoint(checkpoint, scenario.toml(), name)
        saved = ckpt.load() if resume else None
        if saved is not None:
            start, mem, rng_state, records = saved
            if start > trials:
                raise ValueError(f"checkpoint {str(checkpoint)!r} already holds {start} trials, "
                                 f"more than the {trials} asked for")
            rng.bit_generator.state = rng_state
            if progress is not None and start:
                progress(f"{name}: resuming after trial {start}/{trials} from {checkpoint}")
    elif resume:
        raise ValueError("resume=True needs a checkpoint folder")
    if stop is not None and not callable(stop):
        raise ValueError(f"stop must be a callable returning True to stop, got "
                         f"{type(stop).__name__}")
    if progress is not None and start == 0:
        warn = feasibility.notice(scenario, plant=fixed_plant, reference=reference)
        if warn is not None:
            progress(f"{name}: {warn}")
    stopped, stopped_by = False, None
    if device is not None:
        realtime.check_device(device)
    t0, first = _clock(), 0.0
    for k in range(start, int(trials)):
        if device is not None and between is not None:
            between(k)  # the pause and the prompt: stop() is asked after them
        if records and stop is not None and stop():
            stopped = True
            break
        if device is not None:
            try:
                rec, mem = realtime.device_trial(device, ctrl, mem, reference, scenario, trial=k,
                                                 stop=stop)
            except realtime.DeviceStopped as why:
                if not records:
                    raise
                stopped_by = why
                break
        else:
            p = fixed_plant if fixed_plant is not None else make_plant(scenario, rng, k)
            if progress is not None and k == start and engine != "reference":
                with _NOTICE:
                    notice = _compiled.compile_notice(p, ctrl, scenario)
                if notice is not None:
                    progress(notice)
            rec, mem = simulate_trial(p, ctrl, mem, reference, scenario, engine=engine,
                                      rng=noise_generator(scenario.seed, k))
        records.append(keep_record(scenario, reference, rec, True))
        if ckpt is not None:
            ckpt.save(k, records[-1], mem, rng)
        _drop_series(scenario, reference, records, ckpt)
        if progress is not None:
            elapsed = _clock() - t0
            first = elapsed if k == start else first
            progress(f"{name}: trial {k + 1}/{trials}: {rec.status}{_infeasible(rec, scenario)}"
                     + _late(records[-1], scenario)
                     + _timing(elapsed, first, k + 1 - start, int(trials) - k - 1))
    ds = trial_dataset(scenario, name, reference, records)
    ds.attrs["memory"] = mem
    if stopped_by is not None:
        ds.attrs["stopped"] = 1
        ds.attrs["device_stop"] = json.dumps(stopped_by.summary())
        if progress is not None:
            progress(f"{name}: trial {stopped_by.trial + 1}/{trials} stopped at t="
                     f"{stopped_by.t:.4f} s: {stopped_by.reason}; the arm was made safe; the "
                     f"{len(records)} trials before it are kept")
    elif stopped:
        ds.attrs["stopped"] = 1
        if progress is not None:
            progress(f"{name}: stopped after trial {len(records)}/{trials}")
    return ds
