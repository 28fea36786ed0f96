"""Results as labelled data: an :class:`xarray.Dataset` per controller, saved as netCDF.

Dims ``trial``, ``time``, ``channel`` (``scara1, scara2`` on the SCARA base, then ``pma1 ..
pma4N``; coordinate ``group``: "scara" or "pma"). Variables:

* per trial and sample: ``q``, ``qd`` (measured), ``x_ref``, ``x_ref_d`` (reconstructed reference
  ``x_g`` and its derivative), ``u`` (command held over the next step), ``blf`` (``V_1``);
* per trial: ``status`` ("ok" or the failure message), ``n_valid`` (control samples
  simulated), ``recorded`` (its time series are kept), the figures of merit of :func:`metrics`
  (computed at the full control rate as the trial ended) and the mask ``valid (trial,
  time)``; samples after a trial ended early, and the series of a trial not kept, are 0 in
  the arrays of a run, and NaN (the variable's ``_FillValue``) in its file, so that any
  netCDF reader sees them missing;
* shared: ``x_c`` (desired trajectory before reconstruction), ``psi``, and the outer loop
  ``x_d``, ``x_e``, ``x_r``, ``F_int``;
* units: every variable in one unit has it in ``units`` (UDUNITS); one over ``channel`` in
  rad on the SCARA joints and m on the PMAs (``q``, ``u``, ...) has no ``units`` but
  ``units_per_channel``, the name of a coordinate over ``channel`` that gives each channel's
  (``channel_units``, ``channel_rate_units``, ``channel_force_units``;
  :data:`CHANNEL_UNITS`).

The time series are kept as the scenario's ``record`` settings say (:func:`keep_record`:
every ``record.every``-th sample, of every trial or of the first and last, or the last).
Attributes: the controller name, the scenario as TOML text, ``dt``, ``rho``, ``F_id``,
``record_every``, ``record_trials``. Files are written atomically. :func:`metrics` gives the
per-trial figures of the reproduction table; plotting reads the dataset and never recomputes a
simulation.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import xarray as xr

from .._io import write_with
from .._version import __version__
from .scenario import Scenario

__all__ = ["trial_dataset", "metrics", "masked", "unmasked", "save", "load", "file_stem", "channel_names",
           "CHANNEL_UNITS"]


def channel_names(n: int, n_base: int = 2) -> list[str]:
    """``scara1, scara2`` (on the SCARA base, ``n_base = 2``), then ``pma1 .. pma4N``."""
    return [f"scara{j}" for j in range(1, n_base + 1)] + [f"pma{j}" for j in range(1, n - n_base + 1)]


#: the per-channel units of the variables over ``channel`` that mix them (SCARA joints in rad,
#: PMAs in m): coordinate over ``channel`` -> (its unit on a base joint, on a PMA). Such a
#: variable has no ``units`` (no single UDUNITS string fits) and names its coordinate in
#: ``units_per_channel`` instead.
CHANNEL_UNITS = {"channel_units": ("rad", "m"), "channel_rate_units": ("rad/s", "m/s"),
                 "channel_force_units": ("N m", "N")}


def per_channel(coordinate: str, long_name: str) -> dict:
    """The attributes of a variable over ``channel`` in the per-channel units of
    ``coordinate`` (:data:`CHANNEL_UNITS`)."""
    return {"long_name": long_name, "units_per_channel": coordinate}


def channel_units(n: int, n_base: int = 2) -> dict[str, tuple]:
    """The coordinates of :data:`CHANNEL_UNITS` for ``n`` channels, ``n_base`` base joints."""
    return {name: ("channel", np.array([joint] * n_base + [pma] * (n - n_base), dtype=object),
                   {"long_name": f"units of each channel's {what}"})
            for (name, (joint, pma)), what in zip(CHANNEL_UNITS.items(),
                                                  ("position", "velocity", "force"), strict=True)}


#: the attributes of a norm over every channel at once (the barrier's bound): rad and m added
_MIXED_NORM = "a norm over every channel at once, SCARA joints in rad and PMAs in m (ERRATA S2)"


def channel_groups(n: int, n_base: int = 2) -> np.ndarray:
    """``"scara"`` or ``"pma"`` per channel."""
    return np.array(["scara"] * n_base + ["pma"] * (n - n_base))


def trial_numbers(n: int) -> np.ndarray:
    """The ``trial`` coordinate of ``n`` trials: 1..n, as every table, figure, file and CLI
    option of pmarm counts them (positions, ``isel(trial=0)``, still start at 0)."""
    return np.arange(1, n + 1)


#: a trial record's time series (what ``record.every`` thins and ``record.trials`` drops)
SERIES = ("q", "qd", "x_ref", "x_ref_d", "u", "blf", "q_meas", "qd_meas", "force", "x_r", "p",
          "p_cmd", "saturated", "lateness")


def keep_record(sc: Scenario, reference, rec, keep: bool):
    """``rec`` (a :class:`~.simulate.TrialRecord`) as a results file keeps it under
    ``sc.record``: its figures of merit (:func:`record_metrics`) computed first, from the
    full-rate arrays, then its time series at every ``record.every``-th sample -- or none, when
    ``keep`` is false. A record already kept so is returned as it is (or without its series)."""
    import dataclasses

    every = sc.record.every
    changes = {}
    if rec.metrics is None:
        if rec.every != 1 or not rec.kept:
            raise ValueError("a record without its figures of merit must hold its full-rate "
                             "time series")
        changes["metrics"] = record_metrics(sc, reference, rec)
    if not keep and rec.kept:
        changes.update({name: None for name in SERIES}, kept=False)
    elif keep and rec.kept and rec.every != every:
        if rec.every != 1:
            raise ValueError(f"a record kept at every {rec.every}-th sample cannot be kept at "
                             f"every {every}-th")
        changes.update({name: getattr(rec, name)[::every] for name in SERIES
                        if getattr(rec, name) is not None}, every=every)
    if keep and not rec.kept:
        raise ValueError("a record whose time series were dropped cannot be kept again")
    return dataclasses.replace(rec, **changes) if changes else rec


def trial_dataset(sc: Scenario, controller: str, reference, records) -> xr.Dataset:
    """The results dataset of ``records`` (one per trial), kept as ``sc.record`` says
    (:func:`keep_record`): the time series on ``t = 0, every dt, ..., T``, zeros (and not
    ``valid``) for a trial whose series are not kept (``recorded`` says which are); the figures
    of merit of every trial, computed at the control rate, as per-trial variables."""

    every = sc.record.every
    records = [keep_record(sc, reference, r, sc.record.keeps(i, len(records)))
               for i, r in enumerate(records)]
    t = reference.t[::every]
    ch = channel_names(sc.n, sc.n_base)
    zeros = np.zeros((len(t), sc.n))
    stack = {name: np.stack([zeros if getattr(r, name) is None else getattr(r, name)
                             for r in records]) for name in ("q", "qd", "x_ref", "x_ref_d", "u")}
    stack["blf"] = np.stack([zeros[:, 0] if r.blf is None else r.blf for r in records])
    kept = np.array([r.kept for r in records], bool)
    n_valid = np.array([r.n_valid for r in records], dtype=np.int64)
    psi = reference.psi[::every]
    dims3 = ("trial", "time", "channel")
    ds = xr.Dataset(
        {
            "q": (dims3, stack["q"], per_channel("channel_units", "position (the plant's state)")),
            "qd": (dims3, stack["qd"], per_channel("channel_rate_units",
                                                   "velocity (the plant's state)")),
            "q_meas": (dims3, _measured(records, "q_meas", stack["q"]),
                       _MEASURED_ATTRS["q_meas"]),
            "qd_meas": (dims3, _measured(records, "qd_meas", stack["qd"]),
                        _MEASURED_ATTRS["qd_meas"]),
            "x_ref": (dims3, stack["x_ref"], per_channel("channel_units",
                                                         "reconstructed reference x_g (Eq. 50)")),
            "x_ref_d": (dims3, stack["x_ref_d"], per_channel("channel_rate_units",
                                                             "derivative of x_g")),
            "u": (dims3, stack["u"], per_channel("channel_force_units", "command")),
            "blf": (("trial", "time"), stack["blf"],
                    {"long_name": "barrier V1 (Eq. 54), the log of a ratio; inf outside its "
                                  "domain", "units": "1"}),
            "status": ("trial", np.array([r.status for r in records], dtype=object),
                       {"long_name": "how the trial ended: ok, or why it ended early"}),
            "n_valid": ("trial", n_valid,
                        {"long_name": "control samples the trial ran", "units": "1"}),
            "recorded": ("trial", kept, {"long_name": "the trial's time series are kept "
                                                      "(scenario record.trials)"}),
            "valid": (("trial", "time"), (np.arange(len(t))[None, :] * every < n_valid[:, None])
                      & kept[:, None],
                      {"long_name": "the sample ran and is kept (after a trial's end, or in a "
                                    "trial whose series are not kept: not)"}),
            "x_c": (("time", "channel"), reference.xc[::every],
                    per_channel("channel_units", "desired trajectory x_c")),
            "psi": ("time", psi, {"long_name": "bound psi(t) on ||s1||",
                                  "comment": _MIXED_NORM}),
            "x_d": ("time", reference.x_d[::every], {"long_name": "command x_d (Eq. 92)",
                                                      "units": "m"}),
            "x_e": ("time", reference.x_e[::every],
                    {"long_name": "impedance correction x_e (Eq. 48)", "units": "m"}),
            "x_r": ("time", reference.x_r[::every], {"long_name": "desired x_r (Eq. 49)",
                                                      "units": "m"}),
            "F_int": ("time", reference.F_int[::every], {"long_name": "interaction force",
                                                          "units": "N"}),
        },
        coords={"trial": trial_numbers(len(records)), "time": t, "channel": ch,
                "group": ("channel", channel_groups(sc.n, sc.n_base)),
                **channel_units(sc.n, sc.n_base)},
        attrs={"controller": controller, "scenario": sc.toml(),
               "dt": sc.dt, "rho": sc.rho, "F_id": sc.reference.F_id,
               "record_every": every, "record_trials": sc.record.trials,
               "record_samples": len(t),
               "pmarm_version": __version__},
    )
    # one update for all of them: each assignment aligns the whole dataset again
    ds = ds.assign({name: ("trial", np.array([r.metrics[name] for r in records]),
                           METRIC_ATTRS.get(name, {}))
                    for name in STORED_METRICS if name in records[0].metrics})
    ds = ds.assign(_info_variables(records, sc.arm.n_sections))
    if "section" in ds.dims:
        ds = ds.assign_coords(section=np.arange(1, ds.sizes["section"] + 1))
    if records and "saturated_steps" in records[0].metrics:
        _add_saturation(ds, sc, records)
    if records and "max_p" in records[0].metrics:
        _add_pressures(ds, sc, records)
    if records and "late_steps" in records[0].metrics:
        ds["lateness"] = (("trial", "time"),
                          np.stack([np.zeros(ds.sizes["time"]) if r.lateness is None
                                    else r.lateness for r in records]),
                          {"long_name": "how late the real-time step started after its time",
                           "units": "s", "late_beyond": sc.hardware.late * sc.dt,
                           "comment": "a step later than late_beyond (hardware.late of a "
                                      "step) counts in late_steps"})
    if records and "rms_force_error" in records[0].metrics:
        none = np.zeros(len(t))
        ds["F_measured"] = (("trial", "time"),
                            np.stack([none if r.force is None else r.force for r in records]),
                            {"long_name": "measured contact force F_int", "units": "N"})
        ds["x_r_measured"] = (("trial", "time"),
                              np.stack([none if r.x_r is None else r.x_r for r in records]),
                              {"long_name": "online x_r = x_d - x_e", "units": "m"})
    ds["time"].attrs.update(units="s", long_name="time in the trial")
    ds["trial"].attrs.update(long_name="trial number, from 1")
    ds["channel"].attrs.update(long_name="SCARA joints (rad), then PMAs (m)")
    return ds


def _add_pressures(ds: xr.Dataset, sc: Scenario, records) -> None:
    """The pneumatic actuator stage's records (``actuator.kind = "pma"``, docs/actuation.md)."""
    pmas = channel_names(sc.n, sc.n_base)[sc.n_base:]
    dims = ("trial", "time", "pma")
    none = np.zeros((ds.sizes["time"], len(pmas)))
    ds["p"] = (dims, np.stack([none if r.p is None else r.p for r in records]),
               {"long_name": "chamber gauge pressure at the sample", "units": "Pa"})
    ds["p_cmd"] = (dims, np.stack([none if r.p_cmd is None else r.p_cmd for r in records]),
                   {"long_name": "valve command held over the next step", "units": "Pa"})
    ds.coords["pma"] = pmas
    ds.attrs["p_max"] = sc.actuator.p_max


def _add_saturation(ds: xr.Dataset, sc: Scenario, records) -> None:
    """What the actuators could not make: per sample the PMAs whose force the pneumatic stage
    could not make, or the channels a limited ideal actuator clipped
    (``actuator.force_limit``); per trial the steps with any."""
    what = ("PMAs whose commanded force they could not make" if sc.actuator.pneumatic
            else "channels whose command the actuator clipped (actuator.force_limit)")
    sat = np.stack([np.zeros(ds.sizes["time"], np.int64) if r.saturated is None
                    else r.saturated for r in records])
    ds["saturated"] = (("trial", "time"), sat, {"long_name": what})
    ds["n_saturated"] = ("trial", np.array([r.metrics["saturated_steps"] for r in records],
                                           dtype=np.int64),
                         {"long_name": "steps on which some actuator could not make its "
                                       "commanded force (all of the trial's steps)"})


def _measured(records, name: str, true: np.ndarray) -> np.ndarray:
    """The measured state of every trial; a record without one measured the true state."""
    return np.stack([t if getattr(r, name) is None else getattr(r, name)
                     for r, t in zip(records, true, strict=True)])


#: descriptions of the per-trial learning diagnostics a controller reports (``Memory.info``)
INFO_ATTRS = {
    "learning": {"long_name": "what the update after the trial did"},
    "learning_step": {"long_name": "learning step of the update after the trial"},
    "k_axial": {"long_name": "elongation stiffness per section used in the update after the "
                             "trial", "units": "N/m"},
    "k_axial_source": {"long_name": "where k_axial came from (pairs of trials, the first trial, "
                                    "given, kept, fixed)"},
    "peak_s1": {"long_name": "peak measured ||s1|| of the trial (the safeguard's score)",
                "comment": _MIXED_NORM},
}


def _info_variables(records, n_sections: int) -> dict[str, tuple]:
    """The per-trial ``info`` of the records as dataset variables: a number per trial over
    ``trial``, a vector per trial over ``(trial, section)`` when it has one entry per section
    (else over ``(trial, <name>_index)``), text as strings; anything else is left out."""
    infos = [r.info or {} for r in records]
    out = {}
    for name in sorted({k for info in infos for k in info}):
        attrs = INFO_ATTRS.get(name, {})
        values = [info.get(name) for info in infos]
        if any(isinstance(v, str) for v in values if v is not None):
            out[name] = ("trial", np.array(["" if v is None else str(v) for v in values],
                                           dtype=object), attrs)
            continue
        arrays = [np.asarray(v, float) for v in values if v is not None]
        shape = arrays[0].shape
        if len(shape) > 1 or any(a.shape != shape for a in arrays):
            continue  # not a per-trial number or vector: left out of the dataset
        stack = np.stack([np.full(shape, np.nan) if v is None else np.asarray(v, float)
                          for v in values])
        dims = ("trial",) if not shape else (
            "trial", "section" if shape[0] == n_sections else f"{name}_index")
        out[name] = (dims, stack, attrs)
    return out


def _figures(s1, u, valid, after, group, psi, dt, force=None, F_id=0.0
             ) -> dict[str, np.ndarray]:
    """The per-trial figures from ``s1, u (trial, time, channel)``, the ``valid (trial, time)``
    mask, the window ``after (time,)`` = ``t >= rho``, channel ``group`` names, ``psi``, the
    control step ``dt`` and, where a force loop runs, the measured ``force (trial, time)`` and
    its target ``F_id``."""
    window = valid & after[None, :]
    held = valid[:, :-1] & valid[:, 1:]  # commands held over a whole step

    def reduce(x, mask, how):
        n = mask.sum(axis=(1, 2))
        if how == "max":
            r = np.where(mask, x, -np.inf).max(axis=(1, 2), initial=-np.inf)
        else:
            r = np.sqrt(np.where(mask, x * x, 0.0).sum(axis=(1, 2)) / np.maximum(n, 1))
        return np.where(n > 0, r, np.nan)

    out = {}
    for name in ("pma", "scara"):
        cols = group == name
        e = np.abs(s1[:, :, cols])
        m = np.broadcast_to(window[:, :, None], e.shape)
        out[f"max_s1_{name}"] = reduce(e, m, "max")
        out[f"rms_s1_{name}"] = reduce(e, m, "rms")
        last = e[:, -1].max(axis=-1) if cols.any() else np.full(len(e), np.nan)
        out[f"final_s1_{name}"] = np.where(valid[:, -1], last, np.nan)
        mu = np.broadcast_to(valid[:, :, None], e.shape)
        out[f"max_u_{name}"] = reduce(np.abs(u[:, :, cols]), mu, "max")
        uc = u[:, :, cols]
        out[f"effort_{name}"] = dt * np.where(held[:, :, None], uc[:, :-1] ** 2, 0.0).sum(
            axis=(1, 2)) if cols.any() else np.full(len(u), np.nan)
        out[f"tv_u_{name}"] = np.where(held[:, :, None], np.abs(np.diff(uc, axis=1)), 0.0).sum(
            axis=(1, 2)) if cols.any() else np.full(len(u), np.nan)
    norm2 = (s1 * s1).sum(axis=-1)
    out["psi_violations"] = ((norm2 >= psi**2) & valid).sum(axis=1)
    if force is not None:
        ef = np.abs(force - F_id)[:, :, None]
        mf = window[:, :, None]
        out["max_force_error"] = reduce(ef, mf, "max")
        out["rms_force_error"] = reduce(ef, mf, "rms")
    return out


#: what each figure of :func:`metrics` is (units: m on PMAs, rad on SCARA joints; N, N m)
METRIC_ATTRS = {
    "max_s1_pma": {"long_name": "peak |s1| over the PMAs on [rho, T]", "units": "m"},
    "rms_s1_pma": {"long_name": "RMS |s1| over the PMAs on [rho, T]", "units": "m"},
    "final_s1_pma": {"long_name": "max |s1(T)| over the PMAs", "units": "m"},
    "max_s1_scara": {"long_name": "peak |s1| over the SCARA joints on [rho, T]", "units": "rad"},
    "rms_s1_scara": {"long_name": "RMS |s1| over the SCARA joints on [rho, T]", "units": "rad"},
    "final_s1_scara": {"long_name": "max |s1(T)| over the SCARA joints", "units": "rad"},
    "max_u_pma": {"long_name": "peak |u| over the PMAs", "units": "N"},
    "max_u_scara": {"long_name": "peak |u| over the SCARA joints", "units": "N m"},
    "effort_pma": {"long_name": "effort: integral of u^2 dt summed over the PMAs",
                   "units": "N^2 s"},
    "effort_scara": {"long_name": "effort: integral of u^2 dt summed over the SCARA joints",
                     "units": "N^2 m^2 s"},
    "tv_u_pma": {"long_name": "total variation of u (chattering), summed over the PMAs",
                 "units": "N"},
    "tv_u_scara": {"long_name": "total variation of u, summed over the SCARA joints",
                   "units": "N m"},
    "psi_violations": {"long_name": "samples with ||s1|| >= psi"},
    "rate_pma": {"long_name": "convergence rate: RMS PMA |s1| over the previous trial's"},
    "max_force_error": {"long_name": "peak |F_int - F_id| on [rho, T]", "units": "N"},
    "rms_force_error": {"long_name": "RMS |F_int - F_id| on [rho, T]", "units": "N"},
}


#: the figures of merit a results dataset stores per trial (computed at the control rate)
STORED_METRICS = tuple(k for k in METRIC_ATTRS if k != "rate_pma") + (
    "saturated_steps", "max_p", "late_steps", "max_lateness")
METRIC_ATTRS["saturated_steps"] = {"long_name": "steps with a force some PMA could not make"}
METRIC_ATTRS["max_p"] = {"long_name": "peak chamber pressure", "units": "Pa"}
METRIC_ATTRS["late_steps"] = {"long_name": "real-time steps that started more than "
                                           "hardware.late of a step after their time"}
METRIC_ATTRS["max_lateness"] = {"long_name": "latest start of a real-time step after its time",
                                "units": "s"}


def metrics(ds: xr.Dataset) -> xr.Dataset:
    """Per-trial figures: max/RMS ``|s1|`` on ``[rho, T]`` for PMAs (m) and SCARA (rad)
    separately (ERRATA S2), ``|s1(T)|``, samples with ``||s1|| >= psi``, max ``|u|``, the
    effort (integral of ``u^2 dt``) and the total variation of ``u`` (chattering) per group, the
    convergence rate (RMS PMA error over the previous trial's); with a force loop the peak and
    RMS ``|F_int - F_id|`` on ``[rho, T]``; with pneumatic actuators the steps with a force some
    PMA could not make and the peak pressure (:data:`METRIC_ATTRS`).
    Only the samples each trial ran count; a figure with no sample is NaN. A dataset of
    :func:`trial_dataset` (``run_trials``, ``load``) holds them, computed at the full control
    rate while the trials ran -- exact whatever its ``record`` settings kept of the time
    series; a dataset without them (an older file), or cut to a time window
    (``ds.isel(time=...)``, every sample kept), gets them from its time series."""
    ds = _check_results(ds)
    whole = ds.sizes["time"] == ds.attrs.get("record_samples", ds.sizes["time"])
    if "rms_s1_pma" in ds and whole:
        figs = {k: ds[k].values for k in STORED_METRICS if k in ds}
    elif int(ds.attrs.get("record_every", 1)) == 1:  # a window of the trials: its own figures
        figs = _series_metrics(ds)
    else:
        raise ValueError(f"the figures of part of a trial need every sample; these results "
                         f"keep every {ds.attrs['record_every']}-th (record.every), so only the "
                         f"whole trials' figures are known")
    rms = figs["rms_s1_pma"]
    with np.errstate(divide="ignore", invalid="ignore"):  # NaN where a trial has no window
        figs["rate_pma"] = (np.concatenate([[np.nan], rms[1:] / rms[:-1]]) if len(rms)
                            else rms)
    out = {k: ("trial", v, METRIC_ATTRS.get(k, {})) for k, v in figs.items()}
    out["status"] = ds["status"]
    return xr.Dataset(out, coords={"trial": ds["trial"].values})


def _series_metrics(ds: xr.Dataset) -> dict[str, np.ndarray]:
    """The figures of :func:`metrics` from a dataset's time series (every sample kept)."""
    force = ds["F_measured"].values if "F_measured" in ds else None
    valid = ds["valid"].values.astype(bool)
    figs = _figures(ds["x_ref"].values - ds["q"].values, ds["u"].values, valid,
                    ds["time"].values >= ds.attrs["rho"] - 1e-12, np.asarray(ds["group"].values),
                    ds["psi"].values, float(ds.attrs["dt"]), force, float(ds.attrs.get("F_id", 0)))
    if "n_saturated" in ds:  # pneumatic actuators, or a limited ideal one
        figs["saturated_steps"] = ds["n_saturated"].values
    if "p" in ds:
        figs["max_p"] = np.where(valid[:, :, None], ds["p"].values, 0.0).max(axis=(1, 2))
    return figs


def record_metrics(sc: Scenario, reference, rec) -> dict[str, float]:
    """The figures of :func:`metrics` for one :class:`~.simulate.TrialRecord` on the full
    control-rate grid, without building a dataset (every trial's, as it ends; sweeps compute
    them for thousands of trials)."""
    t = reference.t
    group = channel_groups(sc.n, sc.n_base)
    valid = (np.arange(len(t)) < rec.n_valid)[None, :]
    figs = _figures((rec.x_ref - rec.q)[None], rec.u[None], valid, t >= sc.rho - 1e-12, group,
                    reference.psi, sc.dt,
                    None if rec.force is None else rec.force[None], sc.reference.F_id)
    out = {k: v[0].item() for k, v in figs.items()}
    if rec.saturated is not None:  # pneumatic actuators, or a limited ideal one
        out["saturated_steps"] = int(np.count_nonzero(rec.saturated))
    if rec.p is not None:
        out["max_p"] = float(np.where(valid[0][:, None], rec.p, 0.0).max())
    if rec.lateness is not None:  # a real-time trial (pmarm.experiment.realtime)
        late = rec.lateness[: max(rec.n_valid, 1)]
        out["late_steps"] = int(np.count_nonzero(late > sc.hardware.late * sc.dt))
        out["max_lateness"] = float(late.max())
    out["n_valid"] = int(rec.n_valid)
    return out


def sample_step(ds: xr.Dataset) -> float:
    """Seconds between two kept samples of ``ds``: ``dt`` times ``record.every``."""
    return float(ds.attrs["dt"]) * int(ds.attrs.get("record_every", 1))


def check_trial(ds: xr.Dataset, trial) -> int:
    """Trial number ``trial`` of ``ds`` (1..N; ``None``: the last) whose time series the file
    keeps, as a position (from 0); otherwise a ValueError that says which trials it keeps."""
    n = ds.sizes["trial"]
    if trial is None:
        trial = n
    if isinstance(trial, bool) or not isinstance(trial, int | np.integer) or not 1 <= trial <= n:
        raise ValueError(f"trial must be a trial number of the run, 1..{n}, got {trial!r}")
    if "recorded" in ds and not bool(ds["recorded"].values[int(trial) - 1]):
        kept = [int(k) for k, r in zip(ds["trial"].values, ds["recorded"].values, strict=True)
                if r]
        raise ValueError(f"trial {trial}'s time series are not kept in these results (record."
                         f"trials = {ds.attrs.get('record_trials', '?')!r} keeps trial"
                         f"{'s' * (len(kept) != 1)} {', '.join(map(str, kept))}); run again "
                         f"with --record all, or [record] trials = \"all\" in the scenario")
    return int(trial) - 1


def _check_results(ds: object) -> xr.Dataset:
    needed = ("q", "x_ref", "u", "psi", "valid", "status")
    if not isinstance(ds, xr.Dataset) or any(v not in ds for v in needed):
        raise ValueError(f"ds must be a results dataset from run_trials or load (variables "
                         f"{', '.join(needed)}), got {type(ds).__name__}")
    return ds


#: what a trial measured or commanded: NaN after its end in :func:`masked` data
_MASKED = ("q", "qd", "q_meas", "qd_meas", "u", "blf", "p", "p_cmd", "F_measured",
           "x_r_measured", "lateness")


def file_stem(name: str) -> str:
    """The stem of controller ``name``'s files (``<stem>.nc``, ``<stem>_trials.csv``,
    ``checkpoints/<stem>/``): the name, a class of your own (``package.module:Class``) with
    ``.`` for ``:``, which some file systems refuse."""
    return str(name).replace(":", ".")


def masked(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with the measured and commanded samples after each trial's end set to NaN (for
    statistics and plots; a run holds zeros there, a file its fill value, NaN). :func:`load`
    returns this."""
    _check_results(ds)
    return ds.assign(_masked_changes(ds))  # one update (a new dataset; ds is left as it is)


def _masked_changes(ds: xr.Dataset, fill: float = np.nan) -> dict:
    """The variables of :func:`masked` (with ``fill`` where a sample did not run or is not
    kept), to assign in one update."""
    valid = ds["valid"].astype(bool)
    changes = {name: ds[name].where(valid, fill) for name in _MASKED if name in ds}
    if "recorded" in ds:  # a trial whose series are not kept has no reference either
        kept = ds["recorded"].astype(bool)
        changes.update({name: ds[name].where(kept, fill) for name in ("x_ref", "x_ref_d")})
    return changes


def unmasked(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with 0 where :func:`masked` has NaN: the arrays as the run held them (a file's
    samples there are its fill value, NaN)."""
    _check_results(ds)
    return ds.assign(_masked_changes(ds, 0.0))


#: the HDF5 library under netCDF-4 is not thread-safe: controllers that run side by side (and
#: save as they finish) take turns at the files
HDF5_LOCK = threading.RLock()


def write_netcdf(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` as netCDF-4 (HDF5) with lossless zlib compression, atomically: ``status``
    as text, booleans as int8, Python objects in the attributes left out. netCDF-4 reads in
    Python (xarray, netCDF4, h5py) and MATLAB (``ncread``)."""
    path = Path(path)
    changes = {}  # applied in one update: each assignment aligns the whole dataset again
    if "valid" in ds:  # samples after a trial's end, and unkept series: the fill value, NaN
        changes.update(_masked_changes(ds))
    for name, var in ds.data_vars.items():
        var = changes.get(name, var)
        if var.dtype == object:
            changes[name] = var.astype(str)
        elif var.dtype == bool:
            changes[name] = var.astype(np.int8)
    clean = ds.assign(changes)
    clean.attrs = {k: v for k, v in ds.attrs.items() if isinstance(v, str | int | float)}
    same = [name for name, true in _SAME_AS.items()  # an exact sensor: the measurement is
            if name in clean and np.array_equal(clean[name].values, clean[true].values,
                                                equal_nan=True)]
    clean = clean.drop_vars(same)  # the state
    clean.attrs.update({f"{name}_is": _SAME_AS[name] for name in same})
    encoding = {name: _compression(var) for name, var in clean.data_vars.items()
                if var.dtype.kind in "fiu" and var.ndim}
    with HDF5_LOCK:
        write_with(path, lambda tmp: clean.to_netcdf(tmp, engine="netcdf4", encoding=encoding))
    return path


def _compression(var: xr.DataArray) -> dict:
    """How :func:`write_netcdf` stores a numeric variable: zlib level 1 with the byte shuffle,
    one HDF5 chunk per trial. Level 1 writes a reproduction's files in about a third of level
    4's time, 2-5 % larger; per-trial chunks let a reader take one trial without inflating the
    others (docs/performance.md). A float variable's ``_FillValue`` is NaN: the samples a
    trial did not run, and the series a file does not keep, read as missing in any netCDF
    reader."""
    enc = {"zlib": True, "complevel": 1, "shuffle": True}
    if var.dtype.kind == "f":
        enc["_FillValue"] = np.nan
    if "trial" in var.dims and var.ndim > 1 and 0 not in var.shape:
        enc["chunksizes"] = tuple(1 if dim == "trial" else n for dim, n in var.sizes.items())
    return enc


def read_netcdf(path: str | os.PathLike, what: str) -> xr.Dataset:
    """Read a file of :func:`write_netcdf` (or an older netCDF-3 one) fully into memory
    (``what`` names it in errors)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what} file {str(p)!r} does not exist")
    with open(p, "rb") as f:
        magic = f.read(4)
    engine = "scipy" if magic[:3] == b"CDF" else "netcdf4"
    if engine == "netcdf4" and magic != b"\x89HDF":
        raise ValueError(f"{what} file {str(p)!r} cannot be read as netCDF (it is neither "
                         f"netCDF-4 nor netCDF-3)")
    try:
        with HDF5_LOCK, xr.open_dataset(p, engine=engine) as ds:
            out = ds.load()
    except (OSError, ValueError, TypeError) as exc:
        raise ValueError(f"{what} file {str(p)!r} cannot be read as netCDF: "
                         f"{' '.join(str(exc).split())}") from None
    for name, var in out.data_vars.items():
        if var.dtype.kind in "US":
            out[name] = var.astype(object)
    for name, true in _SAME_AS.items():
        if out.attrs.get(f"{name}_is") == true and true in out:
            out[name] = out[true].copy()
            out[name].attrs.update(_MEASURED_ATTRS[name])
            del out.attrs[f"{name}_is"]
    return out


#: variables a file leaves out when they equal another (exact sensing), restored on reading
_SAME_AS = {"q_meas": "q", "qd_meas": "qd"}
_MEASURED_ATTRS = {
    "q_meas": per_channel("channel_units", "position the controller measured (sensor stage)"),
    "qd_meas": per_channel("channel_rate_units",
                           "velocity the controller measured (sensor stage)"),
}


def save(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write a results dataset as netCDF (atomic)."""
    return write_netcdf(_check_results(ds), path)


def load(path: str | os.PathLike, *, mask: bool = True) -> xr.Dataset:
    """Read a dataset written by :func:`save` (fully into memory). By default the samples
    after each trial's end (a trial that diverged or reached ``psi``) are NaN in what was
    measured and commanded, and so is every series -- ``x_ref`` and ``x_ref_d`` too -- of a
    trial whose series the file does not keep (``recorded``; :func:`masked`), so they cannot
    pass for data; ``mask=False`` gives the arrays as the run held them (zeros there).
    Variables over ``channel`` in mixed units name their per-channel units' coordinate in
    ``units_per_channel`` (:data:`CHANNEL_UNITS`)."""
    out = read_netcdf(path, "results")
    try:
        _check_results(out)
    except ValueError:
        raise ValueError(f"{str(path)!r} is not a results file of pmarm run/reproduce (no "
                         f"q, x_ref, u, psi, valid, status variables)") from None
    out["valid"] = out["valid"].astype(bool)
    if "recorded" in out:
        out["recorded"] = out["recorded"].astype(bool)
    return masked(out) if mask else unmasked(out)
