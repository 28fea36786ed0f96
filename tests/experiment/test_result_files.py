"""Result files: compressed netCDF-4, trials numbered from 1, masked on loading, units."""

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


def test_a_file_is_compressed_netcdf4_without_nan_and_loads_masked(tmp_path, pd_run):
    path = save(pd_run, tmp_path / "pd.nc")
    assert path.read_bytes()[:4] == b"\x89HDF"  # netCDF-4 (HDF5)
    assert path.stat().st_size < 0.5 * pd_run.nbytes  # zlib: the zero tails cost nothing
    with xr.open_dataset(path, engine="netcdf4") as raw:  # zlib on every array of samples
        for name, var in raw.data_vars.items():
            if "time" in var.dims:
                assert var.encoding.get("zlib") and var.encoding.get("shuffle"), name
    with xr.open_dataset(path, engine="netcdf4") as raw:  # the file's samples: no NaN
        for name, var in raw.data_vars.items():
            if var.dtype.kind == "f" and "time" in var.dims:
                assert not np.isnan(var.values).any(), name
        # a per-trial figure with no sample to count is NaN: pd diverges before rho here
        assert np.isnan(raw["rms_s1_pma"].values).all()
        assert np.isfinite(raw["max_u_pma"].values).all()
    ds = load(path)
    end = int(ds["n_valid"].values[0])
    assert 0 < end < ds.sizes["time"]
    assert np.isnan(ds["q"].values[0, end:]).all() and np.isfinite(ds["q"].values[0, :end]).all()
    assert np.isnan(ds["u"].values[0, end:]).all()
    raw = load(path, mask=False)
    assert (raw["q"].values[0, end:] == 0).all()
    np.testing.assert_array_equal(raw["q"].values[0, :end], ds["q"].values[0, :end])
    # what is loaded masked saves to the same file contents as the unmasked data
    again = save(ds, tmp_path / "again.nc")
    np.testing.assert_array_equal(load(again, mask=False)["q"].values, raw["q"].values)
    xr.testing.assert_identical(metrics(ds), metrics(raw))


def test_every_variable_says_what_it_is_and_in_which_units(pd_run):
    for name, var in pd_run.variables.items():
        if name in ("channel", "group", "status"):
            assert "long_name" in var.attrs or name in ("group", "status"), name
            continue
        assert "long_name" in var.attrs, name
        if var.dtype.kind == "f" or name in ("time",):
            assert "units" in var.attrs, name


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
