"""Result files: compressed netCDF-4, trials numbered from 1, masked on loading, units."""

import re

import numpy as np
import pytest
import xarray as xr

from pmarm.experiment import Scenario, load, metrics, run_trials, save

SHORT = Scenario.paper().replace(T=0.6, trials=2)


@pytest.fixture(scope="module")
def pd_run():
    """PD with the printed gains: both trials end at t = 0.4355 s (diverged)."""
    return run_trials(SHORT, "pd")


def test_trials_are_numbered_from_1_in_data_metrics_and_checkpoints(tmp_path, pd_run):
    assert list(pd_run["trial"].values) == [1, 2]
    assert list(metrics(pd_run)["trial"].values) == [1, 2]
    run_trials(SHORT.replace(trials=1), "pd", checkpoint=tmp_path)
    assert [p.name for p in tmp_path.glob("trial_*.npz")] == ["trial_0001.npz"]


def test_a_file_is_compressed_netcdf4_whose_unrun_samples_any_reader_sees_missing(tmp_path,
                                                                                   pd_run):
    path = save(pd_run, tmp_path / "pd.nc")
    assert path.read_bytes()[:4] == b"\x89HDF"  # netCDF-4 (HDF5)
    assert path.stat().st_size < 0.5 * pd_run.nbytes  # zlib: the NaN tails cost nothing
    with xr.open_dataset(path, engine="netcdf4") as raw:  # zlib on every array of samples
        for name, var in raw.data_vars.items():
            if "time" in var.dims:
                assert var.encoding.get("zlib") and var.encoding.get("shuffle"), name
    end = int(pd_run["n_valid"].values[0])
    assert 0 < end < pd_run.sizes["time"]
    with xr.open_dataset(path, engine="netcdf4") as raw:  # a plain reader: NaN where no
        for name in ("q", "qd", "u", "blf"):                # sample ran, never elsewhere
            var = raw[name]
            assert np.isnan(var.values[0, end:]).all(), name
            assert not np.isnan(var.values[0, :end]).any(), name
            assert var.encoding["_FillValue"] != var.encoding["_FillValue"], name  # NaN
        assert not np.isnan(raw["x_ref"].values).any()  # the reference: the whole trial's
        # a per-trial figure with no sample to count is NaN: pd diverges before rho here
        assert np.isnan(raw["rms_s1_pma"].values).all()
        assert np.isfinite(raw["max_u_pma"].values).all()
    import netCDF4  # the C library's reader, without xarray's decoding: the same NaN

    with netCDF4.Dataset(path) as nc:
        assert np.isnan(np.ma.filled(nc["q"][0, end:], np.nan)).all()
    ds = load(path)
    assert np.isnan(ds["q"].values[0, end:]).all() and np.isfinite(ds["q"].values[0, :end]).all()
    assert np.isnan(ds["u"].values[0, end:]).all()
    raw = load(path, mask=False)  # the arrays as the run held them
    assert (raw["q"].values[0, end:] == 0).all()
    np.testing.assert_array_equal(raw["q"].values, pd_run["q"].values)
    # what is loaded masked saves to the same file contents as the unmasked data
    again = save(ds, tmp_path / "again.nc")
    assert again.read_bytes() == save(raw, tmp_path / "raw.nc").read_bytes()
    np.testing.assert_array_equal(load(again, mask=False)["q"].values, raw["q"].values)
    xr.testing.assert_identical(metrics(ds), metrics(raw))


def test_a_trial_whose_series_are_not_kept_reads_missing_in_any_reader(tmp_path):
    sc = SHORT.replace(trials=2)
    ds = run_trials(sc.replace(record=sc.record.replace(trials="last")), "ilbc")
    path = save(ds, tmp_path / "ilbc.nc")
    with xr.open_dataset(path, engine="netcdf4") as raw:
        assert list(raw["recorded"].values) == [0, 1]
        for name in ("q", "qd", "u", "x_ref", "x_ref_d", "blf"):
            assert np.isnan(raw[name].values[0]).all(), name
            assert np.isfinite(raw[name].values[1]).all(), name


#: what a ``units`` attribute may be: UDUNITS products and quotients of these symbols, with
#: integer powers ("N^2 m^2 s", "N/(m s)"); never two units in one string ("rad | m")
_SYMBOLS = ("1", "s", "m", "rad", "N", "Pa", "kg", "Hz", "J")
_FACTOR = rf"(?:{'|'.join(_SYMBOLS)})(?:\^-?[0-9]+)?"
_UNIT = re.compile(rf"{_FACTOR}(?: {_FACTOR})*(?:/(?:{_FACTOR}|\({_FACTOR}(?: {_FACTOR})+\)))?")


def test_every_variable_says_what_it_is_in_units_a_parser_reads(tmp_path, pd_run):
    """One UDUNITS string in ``units`` where a variable has one unit; where it mixes them
    over channels (rad on the SCARA joints, m on the PMAs), ``units_per_channel`` names a
    coordinate over ``channel`` holding each channel's, in the file as in memory."""
    for ds in (pd_run, load(save(pd_run, tmp_path / "pd.nc"))):
        for name, var in ds.variables.items():
            if name in ("channel", "group", "status") or var.dtype.kind in "OUS":
                assert "long_name" in var.attrs or name in ("group", "status"), name
                continue
            assert "long_name" in var.attrs, name
            if "units" in var.attrs:
                assert _UNIT.fullmatch(var.attrs["units"]), (name, var.attrs["units"])
            elif "units_per_channel" in var.attrs:
                coord = ds[var.attrs["units_per_channel"]]
                assert "channel" in var.dims and coord.dims == ("channel",), name
                assert all(_UNIT.fullmatch(str(u)) for u in coord.values), name
            elif var.dtype.kind == "f" or name == "time":
                assert "norm over every channel" in var.attrs["comment"], name
        assert list(ds["channel_units"].values) == ["rad", "rad"] + ["m"] * 8
        assert list(ds["channel_force_units"].values) == ["N m", "N m"] + ["N"] * 8
        assert ds["q"].attrs["units_per_channel"] == "channel_units"
        assert ds["qd"].attrs["units_per_channel"] == "channel_rate_units"
        assert ds["u"].attrs["units_per_channel"] == "channel_force_units"
    assert not _UNIT.fullmatch("rad | m") and not _UNIT.fullmatch("1 (log of a ratio)")


def test_a_file_that_holds_no_results_is_refused_on_one_line(tmp_path):
    toml = tmp_path / "scenario.toml"
    toml.write_text("T = 1.0\n")
    with pytest.raises(ValueError, match="cannot be read as netCDF|not a results file"):
        load(toml)
    other = tmp_path / "other.nc"
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(other, engine="netcdf4")
    with pytest.raises(ValueError, match=r"'.*other.nc' is not a results file of pmarm"):
        load(other)


def test_a_trial_that_ended_early_reads_back_with_the_zeros_it_was_saved_with(tmp_path, pd_run):
    """Masked on loading (NaN after the end), a record read back for extending the run holds
    the zeros the file holds there, as the run had them."""
    from pmarm.experiment.checkpoint import records_from_results

    ds = load(save(pd_run, tmp_path / "pd.nc"))
    end = int(ds["n_valid"].values[0])
    assert np.isnan(ds["q"].values[0, end:]).all()
    rec = records_from_results(ds, 0)
    for name in ("q", "u", "qd"):
        np.testing.assert_array_equal(getattr(rec, name), pd_run[name].values[0], err_msg=name)
