"""What a results file keeps (scenario ``[record]``): every k-th sample, the time series of all,
the first and last, or the last trial; the figures of merit of every trial at the control
rate, whatever is kept."""

import numpy as np
import pytest
import xarray as xr

from pmarm import Scenario
from pmarm.experiment import load, metrics, run_trials, save
from pmarm.experiment.checkpoint import Checkpoint, records_from_results
from pmarm.experiment.results import STORED_METRICS, check_trial

SHORT = Scenario.paper().replace(T=0.6, trials=3)


def _record(sc, **kw):
    return sc.replace(record=sc.record.replace(**kw))


@pytest.fixture(scope="module")
def runs():
    """ilbc_practical (it learns, so the trials differ) kept whole, and kept thinly."""
    whole = run_trials(SHORT, "ilbc_practical")
    thin = run_trials(_record(SHORT, every=4, trials="last"), "ilbc_practical")
    return whole, thin


def test_the_figures_of_merit_are_those_of_the_full_rate_whatever_is_kept(runs):
    whole, thin = runs
    a, b = metrics(whole), metrics(thin)
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    # and they are what the full-rate series give (the dataset's own, computed in the run)
    from pmarm.experiment.results import _series_metrics

    for name, value in _series_metrics(whole).items():
        np.testing.assert_allclose(a[name].values, value, rtol=1e-13, err_msg=name)


def test_thin_results_hold_every_kth_sample_of_the_kept_trial_only(runs):
    whole, thin = runs
    assert thin.sizes["time"] == (whole.sizes["time"] - 1) // 4 + 1
    np.testing.assert_array_equal(thin["time"].values, whole["time"].values[::4])
    assert list(thin["recorded"].values) == [False, False, True]
    for name in ("q", "u", "x_ref", "qd"):
        np.testing.assert_array_equal(thin[name].values[-1], whole[name].values[-1, ::4])
        assert not thin[name].values[:2].any()  # dropped trials: zeros in the arrays ...
    assert not thin["valid"].values[:2].any()  # ... which are not valid samples
    assert list(thin["n_valid"].values) == list(whole["n_valid"].values)  # what each trial ran
    np.testing.assert_array_equal(thin["psi"].values, whole["psi"].values[::4])
    np.testing.assert_array_equal(thin["x_c"].values, whole["x_c"].values[::4])


def test_first_last_keeps_the_first_and_the_last():
    ds = run_trials(_record(SHORT, trials="first_last"), "pd")
    assert list(ds["recorded"].values) == [True, False, True]
    with pytest.raises(ValueError, match=r"record.trials = 'first_last' keeps trials 1, 3\)"):
        check_trial(ds, 2)


def test_a_saved_thin_file_loads_masked_and_keeps_its_figures(runs, tmp_path):
    _, thin = runs
    back = load(save(thin, tmp_path / "thin.nc"))
    assert np.isnan(back["q"].values[:2]).all() and np.isnan(back["x_ref"].values[:2]).all()
    assert np.isfinite(back["q"].values[2]).all()
    xr.testing.assert_identical(metrics(back), metrics(thin))
    whole = save(runs[0], tmp_path / "whole.nc")
    # a twelfth of the samples, plus what a file costs whatever it holds (~0.1 MB of headers)
    assert (tmp_path / "thin.nc").stat().st_size < 0.3 * whole.stat().st_size


def test_a_trial_whose_series_are_dropped_is_refused_by_name(runs):
    _, thin = runs
    assert check_trial(thin, None) == 2 and check_trial(thin, 3) == 2
    with pytest.raises(ValueError, match=r"trial 1's time series are not kept in these results "
                                         r"\(record.trials = 'last' keeps trial 3\)"):
        check_trial(thin, 1)
    with pytest.raises(ValueError, match=r"trial number of the run, 1..3, got 4"):
        check_trial(thin, 4)
    for wrong in (True, 3.0):
        with pytest.raises(ValueError, match=r"trial number of the run, 1..3, got"):
            check_trial(thin, wrong)


def test_every_must_divide_the_trial():
    with pytest.raises(ValueError, match=r"record.every must divide the trial's 1200 control "
                                         r"steps \(T / dt\).*got 7"):
        _record(SHORT, every=7)
    with pytest.raises(ValueError, match=r"record.trials must be one of 'all', 'first_last', "
                                         r"'last', got 'some'"):
        Scenario.from_dict({"record": {"trials": "some"}})


def test_a_long_run_holds_and_checkpoints_only_what_it_keeps(tmp_path):
    """The trials no longer kept shrink to their figures in memory and in the checkpoint, and
    a resumed run gives the same dataset as one run at once."""
    sc = _record(SHORT, trials="last")
    whole = run_trials(sc, "ilbc_practical")
    run_trials(sc, "ilbc_practical", trials=2, checkpoint=tmp_path)
    sizes = {p.name: p.stat().st_size for p in tmp_path.glob("trial_*.npz")}
    assert sizes["trial_0001.npz"] < 0.05 * sizes["trial_0002.npz"]
    resumed = run_trials(sc, "ilbc_practical", checkpoint=tmp_path, resume=True)
    xr.testing.assert_identical(resumed.drop_attrs(), whole.drop_attrs())
    assert resumed.attrs["record_trials"] == "last"


def test_the_stored_figures_are_those_of_the_arrays(runs):
    """Checked by hand on the full-rate run: peak and RMS PMA |s1| on [rho, T], peak |u|."""
    whole, _ = runs
    m = metrics(whole)
    pma = whole["group"].values == "pma"
    window = whole["time"].values >= SHORT.rho - 1e-12
    for k in range(whole.sizes["trial"]):
        e = np.abs(whole["x_ref"].values[k] - whole["q"].values[k])[window][:, pma]
        assert float(m["max_s1_pma"][k]) == e.max()
        np.testing.assert_allclose(float(m["rms_s1_pma"][k]), np.sqrt(np.mean(e * e)), rtol=1e-13)
        assert float(m["max_u_pma"][k]) == np.abs(whole["u"].values[k][:, pma]).max()


def test_a_file_without_stored_figures_gets_them_from_its_series(runs):
    """A results file written before the figures were stored (no ``recorded``, no figures, no
    ``record_*`` attributes) tabulates as before."""
    from pmarm.experiment.results import STORED_METRICS

    whole, _ = runs
    old = whole.drop_vars([v for v in (*STORED_METRICS, "recorded") if v in whole])
    old.attrs = {k: v for k, v in whole.attrs.items() if not k.startswith("record_")}
    a, b = metrics(old), metrics(whole)
    for name in b.data_vars:
        if name != "status":
            np.testing.assert_allclose(a[name].values, b[name].values, rtol=1e-13, err_msg=name)


def test_a_time_window_gets_its_own_figures_and_thinned_results_refuse_one(runs):
    whole, thin = runs
    part = whole.isel(time=slice(0, 601))  # t <= 0.3 s
    m = metrics(part)
    pma = whole["group"].values == "pma"
    assert float(m["max_u_pma"][0]) == np.abs(part["u"].values[0][:, pma]).max()
    assert float(m["max_u_pma"][0]) < float(metrics(whole)["max_u_pma"][0])
    with pytest.raises(ValueError, match=r"the figures of part of a trial need every sample; "
                                         r"these results keep every 4-th"):
        metrics(thin.isel(time=slice(0, 50)))


def test_checkpoints_and_sweeps_match_across_what_is_kept(tmp_path):
    """What a file keeps does not change the trials: a checkpoint written without ``[record]``
    (as before it existed) resumes, a sweep keeps its key; another scenario is still refused."""
    from pmarm._io import write_npz
    from pmarm.experiment.sweep import Sweep

    run_trials(SHORT, "pd", trials=1, checkpoint=tmp_path)
    with np.load(tmp_path / "state.npz") as z:
        state = {k: z[k] for k in z.files}
    state["scenario"] = np.array(SHORT.simulation_toml())  # no [record] table
    write_npz(tmp_path / "state.npz", **state)
    thin = _record(SHORT, trials="last")
    resumed = run_trials(thin, "pd", checkpoint=tmp_path, resume=True)
    xr.testing.assert_identical(resumed.drop_attrs(), run_trials(thin, "pd").drop_attrs())
    with pytest.raises(ValueError, match="belongs to another run"):
        run_trials(SHORT.replace(rho=0.4), "pd", checkpoint=tmp_path, resume=True)
    assert (Sweep(SHORT, "pd", ({},), 1).key() == Sweep(thin, "pd", ({},), 1).key()
            != Sweep(SHORT.replace(rho=0.4), "pd", ({},), 1).key())


CONTACT = Scenario.contact_analytic().replace(T=0.6, rho=0.2, trials=2,
                                              actuator=Scenario.paper().actuator.replace(kind="pma"))


@pytest.fixture(scope="module")
def contact_runs():
    """A force loop on pneumatic actuators (every optional series) kept whole, and the first
    and last trials kept at every 4th sample."""
    whole = run_trials(CONTACT, "ilbc_practical")
    thin = run_trials(_record(CONTACT, every=4, trials="first_last"), "ilbc_practical")
    return whole, thin


def test_the_figures_of_an_older_file_come_from_its_series_force_and_pressures_too(contact_runs):
    """A results file without the stored figures (an older one) gets the same figures from
    its time series: the force error against F_id, the saturated steps, the peak pressure."""
    whole, _ = contact_runs
    stored = metrics(whole)
    assert {"max_force_error", "rms_force_error", "saturated_steps", "max_p"} <= set(stored)
    assert whole.attrs["F_id"] != 0 and float(stored["max_p"].max()) > 0
    older = whole.drop_vars([k for k in STORED_METRICS if k in whole])
    again = metrics(older)
    assert set(again.data_vars) == set(stored.data_vars)
    assert set(again.coords) == set(stored.coords) == {"trial"}
    for name in stored.data_vars:
        if name != "status":
            np.testing.assert_allclose(again[name].values, stored[name].values, rtol=1e-12,
                                       err_msg=name)


def test_a_thin_finished_run_extends_from_its_results_file_identically(contact_runs, tmp_path):
    """The records read back from a results file (the trial files gone) hold what the file
    keeps -- the force, the online x_r, the pressures and saturated PMAs (integers), every
    4th sample -- and assemble, with a further trial, the file of the whole run at once."""
    sc = _record(CONTACT, every=4, trials="first_last")
    _, thin = contact_runs
    first = run_trials(sc, "ilbc_practical", trials=1, checkpoint=tmp_path)
    path = save(first, tmp_path / "ilbc_practical.nc")
    Checkpoint(tmp_path, sc.toml(), "ilbc_practical").compact(path)
    assert not list(tmp_path.glob("trial_*.npz"))
    rec = records_from_results(load(path), 0)
    assert rec.kept and rec.every == 4 and rec.saturated.dtype == np.int64
    np.testing.assert_array_equal(rec.force, first["F_measured"].values[0])
    np.testing.assert_array_equal(rec.x_r, first["x_r_measured"].values[0])
    resumed = run_trials(sc, "ilbc_practical", checkpoint=tmp_path, resume=True)
    xr.testing.assert_identical(resumed.drop_attrs(), thin.drop_attrs())
    assert resumed["saturated"].dtype == thin["saturated"].dtype


def test_a_record_read_back_keeps_its_series_only_where_the_file_kept_them(runs):
    """A dropped trial reads back without series; a file without the record settings (an
    older one) kept every sample of every trial."""
    _, thin = runs
    dropped, kept = records_from_results(thin, 0), records_from_results(thin, 2)
    assert not dropped.kept and dropped.q is None and dropped.u is None
    assert kept.kept and kept.every == 4
    np.testing.assert_array_equal(kept.q, thin["q"].values[2])
    older = thin.drop_vars("recorded")
    del older.attrs["record_every"]
    rec = records_from_results(older, 0)
    assert rec.kept and rec.every == 1 and rec.q is not None


def test_a_masked_thin_dataset_saves_its_fill_value_where_nothing_is_kept(runs, tmp_path):
    """Saved again as loaded (NaN in the dropped trials), the file holds its fill value, NaN,
    there (as the run's own file does), the masks as int8, and no copy of an exactly
    measured state."""
    _, thin = runs
    path = save(load(save(thin, tmp_path / "a.nc")), tmp_path / "b.nc")
    with xr.open_dataset(path, engine="netcdf4") as raw:
        for name in ("x_ref", "x_ref_d", "q"):
            assert np.isnan(raw[name].values[:2]).all(), name
        assert raw["valid"].dtype == np.int8 and raw["recorded"].dtype == np.int8
        assert "q_meas" not in raw and raw.attrs["q_meas_is"] == "q"


def test_a_thin_run_resumes_from_its_trial_files_identically(tmp_path):
    """The trial files keep how thinly a kept trial was recorded: resumed, the first trial
    (kept at every 4th sample) is assembled as in a run at once."""
    sc = _record(SHORT, every=4, trials="first_last")
    run_trials(sc, "pd", trials=2, checkpoint=tmp_path)
    resumed = run_trials(sc, "pd", checkpoint=tmp_path, resume=True)
    xr.testing.assert_identical(resumed.drop_attrs(), run_trials(sc, "pd").drop_attrs())
