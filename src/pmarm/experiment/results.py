"""Results as labelled data: an :class:`xarray.Dataset` per controller, saved as netCDF.

Dims ``trial``, ``time``, ``channel`` (``scara1, scara2, pma1 .. pma4N``). Variables:

* per trial and sample: ``q``, ``qd`` (measured), ``x_ref``, ``x_ref_d`` (reconstructed reference
  ``x_g`` and its derivative), ``u`` (command held over the next step), ``blf`` (``V_1``);
* per trial: ``status`` ("ok" or the failure message), ``n_valid`` (samples simulated), and
  the mask ``valid (trial, time)``; samples after a trial ended early are 0, never NaN;
* shared: ``x_c`` (desired trajectory before reconstruction), ``psi``, and the outer loop
  ``x_d``, ``x_e``, ``x_r``, ``F_int``.

Attributes: the controller name, the scenario as TOML text, ``dt``, ``rho``, ``F_id``. Files are
written atomically. :func:`metrics` computes the per-trial figures of the reproduction table;
plotting reads the dataset and never recomputes a simulation.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from .._io import write_atomic
from .scenario import Scenario

__all__ = ["trial_dataset", "metrics", "masked", "save", "load", "channel_names"]


def channel_names(n: int) -> list[str]:
    return ["scara1", "scara2"] + [f"pma{j}" for j in range(1, n - 1)]


def trial_dataset(sc: Scenario, controller: str, reference, records) -> xr.Dataset:
    from .. import __version__

    ch = channel_names(sc.n)
    stack = {name: np.stack([getattr(r, name) for r in records]) for name in
             ("q", "qd", "x_ref", "x_ref_d", "u", "blf")}
    psi = sc.barrier.build()(reference.t)
    dims3 = ("trial", "time", "channel")
    ds = xr.Dataset(
        {
            "q": (dims3, stack["q"], {"long_name": "measured position", "units": "rad | m"}),
            "qd": (dims3, stack["qd"], {"long_name": "measured velocity", "units": "rad/s | m/s"}),
            "x_ref": (dims3, stack["x_ref"], {"long_name": "reconstructed reference x_g (Eq. 50)"}),
            "x_ref_d": (dims3, stack["x_ref_d"], {"long_name": "derivative of x_g"}),
            "u": (dims3, stack["u"], {"long_name": "command", "units": "N m | N"}),
            "blf": (("trial", "time"), stack["blf"], {"long_name": "barrier V1 (Eq. 54)"}),
            "status": ("trial", np.array([r.status for r in records], dtype=object)),
            "n_valid": ("trial", np.array([r.n_valid for r in records], dtype=np.int64)),
            "valid": (("trial", "time"), np.arange(len(reference.t))[None, :]
                      < np.array([r.n_valid for r in records])[:, None]),
            "x_c": (("time", "channel"), reference.xc, {"long_name": "desired trajectory x_c"}),
            "psi": ("time", psi, {"long_name": "bound psi(t)"}),
            "x_d": ("time", reference.x_d, {"long_name": "command x_d (Eq. 92)", "units": "m"}),
            "x_e": ("time", reference.x_e, {"long_name": "impedance correction x_e (Eq. 48)",
                                            "units": "m"}),
            "x_r": ("time", reference.x_r, {"long_name": "desired x_r (Eq. 49)", "units": "m"}),
            "F_int": ("time", reference.F_int, {"long_name": "interaction force", "units": "N"}),
        },
        coords={"trial": np.arange(len(records)), "time": reference.t, "channel": ch,
                "group": ("channel", ["scara"] * 2 + ["pma"] * (sc.n - 2))},
        attrs={"controller": controller, "scenario": sc.toml(),
               "dt": sc.dt, "rho": sc.rho, "F_id": sc.reference.F_id,
               "pmarm_version": __version__},
    )
    if records and records[0].force is not None:
        ds["F_measured"] = (("trial", "time"), np.stack([r.force for r in records]),
                            {"long_name": "measured contact force F_int", "units": "N"})
        ds["x_r_measured"] = (("trial", "time"), np.stack([r.x_r for r in records]),
                              {"long_name": "online x_r = x_d - x_e", "units": "m"})
    ds["time"].attrs["units"] = "s"
    return ds


def metrics(ds: xr.Dataset) -> xr.Dataset:
    """Per-trial figures: max/RMS ``|s1|`` on ``[rho, T]`` for PMAs (m) and SCARA (rad)
    separately (ERRATA S2), ``|s1(T)|``, samples with ``||s1|| >= psi``, max ``|u|``."""
    ds = masked(ds)
    s1 = ds["x_ref"] - ds["q"]
    after = ds["time"] >= ds.attrs["rho"] - 1e-12
    out = {}
    for group, unit in (("pma", "m"), ("scara", "rad")):
        e = s1.where(ds["group"] == group, drop=True)
        ea = np.abs(e.where(after, drop=True))
        out[f"max_s1_{group}"] = ea.max(("time", "channel"), skipna=True).assign_attrs(units=unit)
        out[f"rms_s1_{group}"] = np.sqrt((ea**2).mean(("time", "channel"), skipna=True))
        out[f"final_s1_{group}"] = np.abs(e.isel(time=-1)).max("channel", skipna=False)
        uu = np.abs(ds["u"].where(ds["group"] == group, drop=True))
        out[f"max_u_{group}"] = uu.max(("time", "channel"), skipna=True)
    norm2 = (s1**2).sum("channel", skipna=False)
    viol = (norm2 >= ds["psi"] ** 2).sum("time")
    out["psi_violations"] = viol
    out["status"] = ds["status"]
    return xr.Dataset(out)


def record_metrics(sc: Scenario, reference, rec) -> dict[str, float]:
    """The figures of :func:`metrics` for one :class:`~.simulate.TrialRecord`, without building
    a dataset (sweeps compute them for thousands of trials)."""
    t = reference.t
    nv = rec.n_valid
    s1 = rec.x_ref[:nv] - rec.q[:nv]
    after = t[:nv] >= sc.rho - 1e-12
    out: dict[str, float] = {}
    for group, cols in (("pma", slice(2, None)), ("scara", slice(0, 2))):
        ea = np.abs(s1[after, cols])
        out[f"max_s1_{group}"] = float(ea.max()) if ea.size else np.nan
        out[f"rms_s1_{group}"] = float(np.sqrt(np.mean(ea**2))) if ea.size else np.nan
        out[f"final_s1_{group}"] = (float(np.abs(s1[-1, cols]).max()) if nv == len(t)
                                    else np.nan)
        out[f"max_u_{group}"] = float(np.abs(rec.u[:nv, cols]).max()) if nv else np.nan
    psi = sc.barrier.build()(t[:nv])
    out["psi_violations"] = int(np.count_nonzero((s1**2).sum(axis=1) >= psi**2))
    out["n_valid"] = int(nv)
    return out


def _check_results(ds: object) -> xr.Dataset:
    needed = ("q", "x_ref", "u", "psi", "valid", "status")
    if not isinstance(ds, xr.Dataset) or any(v not in ds for v in needed):
        raise ValueError(f"ds must be a results dataset from run_trials or load (variables "
                         f"{', '.join(needed)}), got {type(ds).__name__}")
    return ds


def masked(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with the measured and commanded samples after each trial's end set to NaN (for
    statistics and plots; the saved arrays hold zeros there)."""
    out = _check_results(ds).copy()
    valid = ds["valid"].astype(bool)
    for name in ("q", "qd", "u", "blf"):
        out[name] = ds[name].where(valid)
    return out


def save(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` as netCDF (atomic). Python objects in the attributes are left out."""
    path = Path(path)
    clean = _check_results(ds).copy()
    clean.attrs = {k: v for k, v in ds.attrs.items() if isinstance(v, str | int | float)}
    clean["status"] = clean["status"].astype(str)
    clean["valid"] = clean["valid"].astype(np.int8)  # netCDF3 has no boolean type
    data = clean.to_netcdf(None, engine="scipy")
    write_atomic(path, bytes(data))
    return path


def load(path: str | os.PathLike) -> xr.Dataset:
    """Read a dataset written by :func:`save` (fully into memory)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"results file {str(p)!r} does not exist")
    with xr.open_dataset(p, engine="scipy") as ds:
        out = ds.load()
    out["valid"] = out["valid"].astype(bool)
    return out
