"""The paper's pipeline end to end (Sec. 5): barrier, baselines, errata C3/C6, determinism."""

import numpy as np
import pytest

from pmarm import Memory, Scenario, metrics, run_trials


@pytest.fixture(scope="module")
def paper_ilbc():
    """The paper's scenario, corrected law, all trials (about 20 s)."""
    return run_trials(Scenario.paper(), "ilbc")


def test_corrected_law_keeps_every_sample_inside_psi(paper_ilbc):
    ds = paper_ilbc
    assert ds.sizes["trial"] == 10
    assert list(ds["status"].values) == ["ok"] * 10
    assert int(ds["n_valid"].min()) == ds.sizes["time"]
    # checked on the recorded data, not by the controller: ||s1(t)|| < psi(t) everywhere
    s1 = (ds["x_ref"] - ds["q"]).values
    norm = np.linalg.norm(s1, axis=-1)
    assert np.all(norm < ds["psi"].values)
    assert int(metrics(ds)["psi_violations"].sum()) == 0


def test_reconstruction_removes_the_initial_error(paper_ilbc):
    ds = paper_ilbc.isel(trial=0)
    np.testing.assert_array_equal(ds["x_ref"].isel(time=0), ds["q"].isel(time=0))
    rho = ds.attrs["rho"]
    after = ds["time"] >= rho
    np.testing.assert_array_equal(ds["x_ref"].where(after, drop=True),
                                  ds["x_c"].where(after, drop=True))


def test_pd_with_the_printed_gains_diverges():
    sc = Scenario.paper().replace(trials=1)
    ds = run_trials(sc, "pd")
    assert str(ds["status"].values[0]).startswith("diverged at t=")


def test_iilsmc_runs_and_exceeds_psi_late_in_the_trial():
    sc = Scenario.paper().replace(trials=2)
    ds = run_trials(sc, "iilsmc")
    assert list(ds["status"].values) == ["ok", "ok"]
    assert int(metrics(ds)["psi_violations"].isel(trial=-1)) > 0  # it has no barrier


def _initial_input_growth(sc, trials=6):
    ds = run_trials(sc, "ilbc", trials=trials)
    u0 = np.abs(ds["u"].sel(time=slice(0, 0.05))).max(("time", "channel")).values
    return u0


def test_as_printed_variant_reproduces_the_input_growth_errata_c3():
    """Printed Q1 sign, printed Gamma_1, learning without lead: the input at the start of the
    trial grows from trial to trial (ERRATA C3, C6); the corrected law grows much less."""
    sc = Scenario.paper().replace(T=1.0)
    printed = _initial_input_growth(
        sc.replace(reconstruction="as_printed", ilbc=sc.ilbc.replace(variant="as_printed")))
    corrected = _initial_input_growth(sc)
    assert np.all(np.diff(printed) > 0)
    assert printed[-1] - printed[0] > 2 * (corrected[-1] - corrected[0])
    assert printed[0] > 1.5 * corrected[0]  # the printed Gamma_1 kicks harder at t = 0
    # the growth is the learning's (C6): with varsigma = 0 it is about 120x smaller (1.87 N
    # against 0.016 N over 6 trials)
    frozen = _initial_input_growth(sc.replace(reconstruction="as_printed", ilbc=sc.ilbc.replace(
        variant="as_printed", varsigma=0.0)))
    assert printed[-1] - printed[0] > 20 * (frozen[-1] - frozen[0])


def test_two_runs_with_one_seed_are_bit_identical():
    sc = Scenario.paper().replace(T=0.6, trials=2,
                                  disturbance=Scenario.paper().disturbance.replace(
                                      random_phase=True))
    a = run_trials(sc, "ilbc")
    b = run_trials(sc, "ilbc")
    for name in ("q", "qd", "u", "x_ref", "blf"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    c = run_trials(sc.replace(seed=1), "ilbc")
    assert not np.array_equal(a["q"].values, c["q"].values)  # the seed matters


def test_memory_round_trip_replays_a_trial(tmp_path):
    sc = Scenario.paper().replace(T=0.6, trials=2)
    ds = run_trials(sc, "ilbc")
    first = run_trials(sc, "ilbc", trials=1)
    path = tmp_path / "mem.npz"
    first.attrs["memory"].save(path)
    second = run_trials(sc, "ilbc", trials=1, memory=Memory.load(path))
    np.testing.assert_array_equal(second["q"].values[0], ds["q"].values[1])


def test_user_plant_object_is_accepted():
    from pmarm.experiment import make_plant

    sc = Scenario.paper().replace(T=0.6, trials=1)
    plant = make_plant(sc)
    ds = run_trials(sc, "ilbc", plant=plant)
    np.testing.assert_array_equal(ds["q"].values, run_trials(sc, "ilbc")["q"].values)
    with pytest.raises(ValueError, match="plant must implement the Plant protocol"):
        run_trials(sc, "ilbc", plant=object())
    with pytest.raises(ValueError, match="unknown controller 'mpc'"):
        run_trials(sc, "mpc")
    with pytest.raises(ValueError, match="trials must be a whole number >= 1"):
        run_trials(sc, "ilbc", trials=0)


def test_cartesian_mode_follows_the_impedance_corrected_tip_path():
    """x_r = x_d - x_e (Eq. (49)) along the arm axis, then IK gives the PMA references."""
    from pmarm.experiment.reference import build_reference

    sc = Scenario.paper()
    sc = sc.replace(T=1.0, reference=sc.reference.replace(mode="cartesian", axis=(0.3, 0.0, 1.0)))
    ref = build_reference(sc)
    arm = sc.arm_model()
    axis = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
    p0 = arm.forward(ref.xc[0, 2:])[:3, 3]
    knots = np.arange(0, len(ref.t), int(round(1 / (sc.reference.ik_rate * sc.dt))))
    tip = arm.forward(ref.xc[knots, 2:])[:, :3, 3]
    want = p0 + (ref.x_r[knots] - ref.x_r[0])[:, None] * axis
    np.testing.assert_allclose(tip, want, atol=1e-9)
    np.testing.assert_allclose(ref.x_r, ref.x_d - ref.x_e)
    ds = run_trials(sc.replace(trials=1), "ilbc")
    assert ds["status"].values[0] == "ok"


@pytest.mark.parametrize("n_sections", [1, 3])
def test_other_arms_run_the_same_pipeline(n_sections, tmp_path):
    from pmarm.experiment import save
    from pmarm.report.figures import write_all

    sc = Scenario.paper().replace(T=0.6, trials=2).with_sections(n_sections)
    assert sc.n == 2 + 4 * n_sections and sc.arm_model().n_sections == n_sections
    results = {}
    for name in ("ilbc", "ilbc_practical", "iilsmc", "pd"):
        ds = run_trials(sc, name)
        assert ds.sizes["channel"] == sc.n
        if name != "pd":
            assert list(ds["status"].values) == ["ok", "ok"], name
        results[name] = ds
    save(results["ilbc"], tmp_path / "ilbc.nc")
    assert len(write_all(results, tmp_path)) == 8
