"""Sweeps: cases, settings by dotted path, in-process and Dask runs, resuming, the CLI."""

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.cli import main
from pmarm.experiment import Sweep, apply_settings, load_sweep, make_cases, run_sweep

SHORT = Scenario.paper().replace(T=0.6)


def test_make_cases_grid_sample_and_seeds():
    cases = make_cases(grid={"ilbc.k2": [10.0, 20.0], "ilbc.k1": [5.0, 10.0, 20.0]},
                       sample={"cases": 4, "seed": 3, "disturbance.amplitude": [0.0, 1.0]},
                       seeds=[0, 1])
    assert len(cases) == 2 * 3 * 4 * 2
    assert {c["ilbc.k2"] for c in cases} == {10.0, 20.0}
    amps = [c["disturbance.amplitude"] for c in cases]
    assert all(0.0 <= a <= 1.0 for a in amps) and len(set(amps)) == 4
    assert make_cases(sample={"cases": 4, "seed": 3, "disturbance.amplitude": [0.0, 1.0]}) == \
        make_cases(sample={"cases": 4, "seed": 3, "disturbance.amplitude": [0.0, 1.0]})
    assert make_cases() == [{}]


@pytest.mark.parametrize("kwargs, match", [
    ({"grid": {"ilbc.k2": []}}, "non-empty list"),
    ({"sample": {"cases": 0}}, "sample.cases"),
    ({"sample": {"cases": 2, "ilbc.k2": [2.0, 1.0]}}, "low <= high"),
    ({"seeds": [-1]}, "seeds.values"),
])
def test_make_cases_refuses_bad_specs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_cases(**kwargs)


def test_apply_settings_by_dotted_path():
    sc = apply_settings(SHORT, {"ilbc.k2": 30.0, "pd.P": 50.0, "seed": 4, "T": 1.0})
    assert sc.ilbc.k2 == 30.0 and sc.pd.P == (50.0,) * sc.n and sc.seed == 4 and sc.T == 1.0
    three = apply_settings(SHORT, {"arm.n_sections": 3, "pd.P": 5.0})
    assert three.n == 14 and three.pd.P == (5.0,) * 14
    with pytest.raises(ValueError, match="arm.n_sections"):
        apply_settings(SHORT, {"arm.n_sections": 0})
    for bad, match in (({"ilbc.nope": 1.0}, "unknown setting 'ilbc.nope'"),
                       ({"T.x": 1.0}, "has no sub-settings"),
                       ({"ilbc": 1.0}, "is a group"),
                       ({"ilbc.k2": -1.0}, "ilbc.k2")):
        with pytest.raises(ValueError, match=match):
            apply_settings(SHORT, bad)


def test_sweep_refuses_bad_input():
    with pytest.raises(ValueError, match="unknown controller"):
        Sweep(SHORT, "nope", ({},))
    with pytest.raises(ValueError, match="at least one case"):
        Sweep(SHORT, "ilbc", ())
    with pytest.raises(ValueError, match="same settings"):
        Sweep(SHORT, "ilbc", ({"ilbc.k2": 1.0}, {"ilbc.k1": 1.0}))
    with pytest.raises(ValueError, match="unknown setting"):
        Sweep(SHORT, "ilbc", ({"ilbc.kk": 1.0},))
    with pytest.raises(ValueError, match="case 1: setting 'ilbc.k2'"):
        Sweep(SHORT, "ilbc", ({"ilbc.k2": 1.0}, {"ilbc.k2": -1.0}, {"ilbc.k2": 2.0}))
    with pytest.raises(ValueError, match="unknown key 'bogus'"):
        Sweep.from_toml_text('bogus = 1\n')
    with pytest.raises(ValueError, match="not valid TOML"):
        Sweep.from_toml_text('x = [\n')
    with pytest.raises(ValueError, match="n_workers"):
        run_sweep(Sweep(SHORT, "pd", ({},)), n_workers=0)


@pytest.fixture(scope="module")
def small_sweep():
    cases = make_cases(grid={"ilbc.k2": [10.0, 20.0]}, seeds=[0, 1])
    return Sweep(SHORT, "ilbc", tuple(cases), trials=2)


@pytest.fixture(scope="module")
def inprocess(small_sweep):
    return run_sweep(small_sweep, scheduler="inprocess")


def test_inprocess_sweep_matches_run_trials(small_sweep, inprocess):
    ds = inprocess
    assert dict(ds.sizes) == {"case": 4, "trial": 2}
    assert list(ds["ilbc.k2"].values) == [10.0, 10.0, 20.0, 20.0]
    assert list(ds["seed"].values) == [0, 1, 0, 1]
    for i in (0, 3):
        sc = apply_settings(small_sweep.scenario, small_sweep.cases[i])
        m = metrics(run_trials(sc, "ilbc", trials=2))
        for name in ("max_s1_pma", "max_s1_scara", "final_s1_pma", "max_u_pma", "rms_s1_scara"):
            # same samples; numpy may group the sums of the RMS differently (round-off)
            np.testing.assert_allclose(ds[name].values[i], m[name].values, rtol=1e-12)
        np.testing.assert_array_equal(ds["psi_violations"].values[i], m["psi_violations"].values)
        assert list(ds["status"].values[i]) == list(m["status"].values)


def test_dask_sweep_on_a_local_cluster_matches_inprocess(small_sweep, inprocess):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        seen = []
        ds = run_sweep(small_sweep, scheduler=cluster.scheduler_address, batch_size=1,
                       progress=seen.append)
    assert sum(seen) == 4 * 2  # every trial reported once
    for name in inprocess.data_vars:
        np.testing.assert_array_equal(ds[name].values, inprocess[name].values)


def test_sweep_resumes_from_its_parts(tmp_path, small_sweep, inprocess):
    out = tmp_path / "sw"
    run_sweep(small_sweep, scheduler="inprocess", batch_size=1, out=out)
    parts = sorted((out / "parts").rglob("batch_*.npz"))
    assert len(parts) == 4
    parts[1].unlink()
    parts[2].write_bytes(b"damaged")
    ran = []
    ds = run_sweep(small_sweep, scheduler="inprocess", batch_size=1, out=out,
                   progress=ran.append)
    assert ran[0] == 2 * 2  # the two intact parts were loaded, not run
    back = load_sweep(out / "sweep.nc")
    for name in ("max_s1_pma", "psi_violations", "n_valid"):
        np.testing.assert_array_equal(back[name].values, inprocess[name].values)
        np.testing.assert_array_equal(ds[name].values, inprocess[name].values)


def test_cli_sweep(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "paper"\ncontroller = "pd"\n[base]\nT = 0.6\n'
                    '[grid]\n"pd.P" = [10.0, 20.0]\n')
    assert main(["sweep", str(spec), "--inprocess", "--quiet", "--out", str(tmp_path / "o")]) == 0
    assert "2 trials in" in capsys.readouterr().out
    ds = load_sweep(tmp_path / "o" / "sweep.nc")
    assert list(ds["pd.P"].values) == [10.0, 20.0]
    spec.write_text('controller = "pd"\n[grid]\n"pd.nope" = [1.0]\n')
    assert main(["sweep", str(spec), "--inprocess"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pd.nope" in err[0]


def test_embedded_thread_cluster_matches_inprocess(small_sweep, inprocess):
    pytest.importorskip("dask.distributed")
    ds = run_sweep(small_sweep, n_workers=2)  # the default: a LocalCluster of worker threads
    for name in inprocess.data_vars:
        np.testing.assert_array_equal(ds[name].values, inprocess[name].values)
