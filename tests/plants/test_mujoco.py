"""The MuJoCo plant: generated from the Arm, checked against PCC kinematics and the analytic plant."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pmarm import Arm, Scenario, run_trials  # noqa: E402
from pmarm.plants import AnalyticParams, AnalyticPlant  # noqa: E402
from pmarm.plants.mujoco import MujocoPlant, mjcf  # noqa: E402

NO_GRAVITY = AnalyticParams(gravity=0.0)


@pytest.fixture(scope="module")
def plant():
    return MujocoPlant(params=NO_GRAVITY, n_disks=10)


@pytest.mark.parametrize("u", [
    [0, 0, 3, -2, 1, 0.5, 0, 0, 0, 0],
    [0, 0, -4, 2, 0, 1, 2, -2, 1, 1],
    [0, 0, 6, -6, -6, 6, -3, 5, 3, -5],
])
def test_plates_follow_pcc_kinematics_of_the_measured_tendons(plant, u):
    """Gravity off, constant PMA forces: every top plate within 2 mm of the PCC forward
    kinematics of the measured tendon lengths, and each tendon within 1 mm of the PCC length
    of its PMA for the plate pose reached."""
    arm = plant.arm
    plant.reset(np.concatenate([[0.0, 0.0], arm.neutral()]), np.zeros(10))
    for _ in range(40):
        plant.step(np.asarray(u, float), 0.25)
    q, qd = plant.state()
    assert np.abs(qd).max() < 1e-3  # settled
    base = plant.arm_base_frame()
    frames = plant.plate_frames()
    predicted = base @ arm.frames(arm.project(q[2:])[0])
    assert np.linalg.norm(predicted[:, :3, 3] - frames[:, :3, 3], axis=1).max() < 2e-3
    local = np.linalg.inv(base) @ frames
    pcc_lengths = arm.inverse_from_frames(local)
    assert np.abs(pcc_lengths - q[2:]).max() < 1e-3
    assert np.abs(q[2:] - arm.neutral()).max() > 1e-3  # it really bent or stretched


def test_reset_places_the_arm_on_the_requested_lengths(plant):
    arm = plant.arm
    lengths = arm.lengths_from_arc(np.array([[0.2, -0.1, 0.21], [-0.15, 0.05, 0.22]]))
    plant.reset(np.concatenate([[0.3, -0.2], lengths]), np.zeros(10))
    q, qd = plant.state()
    np.testing.assert_allclose(q[:2], [0.3, -0.2])
    assert np.abs(q[2:] - lengths).max() < 1e-4  # first order in the per-disk angle
    assert np.all(qd == 0)


@pytest.mark.parametrize("base", ["scara", "fixed"])
def test_same_state_and_input_agree_with_the_analytic_plant(base):
    """Same sign and order of magnitude of the response over 50 ms (tolerance: factor 3).

    The input has no component along l1 - l2 + l3 - l4: the analytic plant gives that
    direction its own axial compliance (ERRATA K9) while the MuJoCo disks tie the four tendon
    lengths of a section to three degrees of freedom."""
    params = AnalyticParams()
    arm = Arm.paper()
    nb = 2 if base == "scara" else 0
    q0 = np.concatenate([[0.0, 0.0][:nb], arm.neutral()])
    u = np.array([0.5, -0.3, 12.0, 8.0, 8.0, 12.0, 10.0, 10.0, 10.0, 10.0])[2 - nb:]
    out = {}
    for name, p in (("analytic", AnalyticPlant(arm, params, physics_dt=5e-4, base=base)),
                    ("mujoco", MujocoPlant(arm, params, physics_dt=5e-4, base=base))):
        assert p.n == 8 + nb
        p.reset(q0, np.zeros(8 + nb))
        for _ in range(100):
            p.step(u, 5e-4)
        out[name] = p.state()[0] - q0
    a, m = out["analytic"], out["mujoco"]
    big = np.abs(a) > 0.2 * np.abs(a).max()
    assert np.all(np.sign(a[big]) == np.sign(m[big]))
    ratio = np.abs(m[big]) / np.abs(a[big])
    assert np.all((ratio > 1 / 3) & (ratio < 3))


def test_proposed_controller_unchanged_keeps_psi_on_mujoco():
    ds = run_trials(Scenario.paper().replace(plant="mujoco", trials=2), "ilbc")
    assert list(ds["status"].values) == ["ok", "ok"]
    s1 = (ds["x_ref"] - ds["q"]).values
    assert np.all(np.linalg.norm(s1, axis=-1) < ds["psi"].values)


def test_model_is_generated_from_the_geometry():
    xml = mjcf(Arm.paper(), AnalyticParams(), n_disks=5)
    assert xml.count('type="slide"') == 2 * 5 and xml.count("<spatial") == 8
    assert 'gravity="0 -9.81 0"' in xml and 'integrator="implicitfast"' in xml
    with pytest.raises(ValueError, match="n_disks must be a whole number >= 2"):
        mjcf(Arm.paper(), AnalyticParams(), n_disks=1)
    with pytest.raises(ValueError, match="integer multiple of the physics step"):
        MujocoPlant(physics_dt=5e-4).step(np.zeros(10), 7e-4)


def test_contact_force_closes_the_impedance_loop_online(tmp_path):
    """The measured tip force drives x_e through the impedance filter at every step."""
    from pmarm.control import ImpedanceFilter

    sc = Scenario.contact_demo().replace(T=2.0, trials=2)  # short: the mechanism only
    ds = run_trials(sc, "ilbc_practical", checkpoint=tmp_path)
    assert list(ds["status"].values) == ["ok", "ok"]
    F = ds["F_measured"].values[0]
    assert F[0] == 0.0 and F.max() > 1.0  # the tip reached the surface and pressed on it
    r = sc.reference
    x_e = ImpedanceFilter(r.H, r.B, r.K, sc.dt).run(r.F_id - F)[:, 0]
    np.testing.assert_allclose(ds["x_r_measured"].values[0], -x_e, atol=1e-15)
    again = run_trials(sc, "ilbc_practical", checkpoint=tmp_path, resume=True)
    np.testing.assert_array_equal(again["F_measured"].values, ds["F_measured"].values)


def test_contact_demo_holds_the_force_near_f_id():
    """After the transient (t >= 3 s) of the fifth trial, |F - F_id| < 0.2 N everywhere."""
    sc = Scenario.contact_demo().replace(trials=5)
    ds = run_trials(sc, "ilbc_practical")
    assert list(ds["status"].values) == ["ok"] * 5
    late = ds["time"].values >= 3.0
    dev = np.abs(ds["F_measured"].values[:, late] - sc.reference.F_id).max(axis=1)
    assert dev[-1] < 0.2
    assert dev[-1] < dev[0]  # learning over trials improves the force too
    s1 = (ds["x_ref"] - ds["q"]).values
    assert np.all(np.linalg.norm(s1, axis=-1) < ds["psi"].values)
