"""Animation of a saved trial: frames and GIF where a GL backend exists, one clear line where not."""

import os
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    from pmarm import Scenario, run_trials, save

    path = tmp_path_factory.mktemp("res") / "ilbc.nc"
    save(run_trials(Scenario.paper().replace(T=0.6, trials=1), "ilbc"), path)
    return path


def _animate(results, out, gl):
    env = dict(os.environ, MUJOCO_GL=gl, PYOPENGL_PLATFORM=gl if gl == "osmesa" else "")
    if not env["PYOPENGL_PLATFORM"]:
        del env["PYOPENGL_PLATFORM"]
    return subprocess.run([sys.executable, "-m", "pmarm.cli", "animate", str(results), "--out",
                           str(out), "--fps", "5"], capture_output=True, text=True, env=env)


def test_no_gl_backend_is_a_one_line_error(results, tmp_path):
    proc = _animate(results, tmp_path / "a", "no-such-backend")
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("pmarm")]
    assert len(lines) == 1 and "offscreen rendering needs an OpenGL backend" in lines[0]
    assert "Traceback" not in proc.stderr


def test_frames_and_gif_where_a_backend_exists(results, tmp_path):
    for gl in ("egl", "osmesa"):
        out = tmp_path / gl
        proc = _animate(results, out, gl)
        if proc.returncode == 0:
            frames = sorted(out.glob("frame_*.png"))
            assert len(frames) == 4 and (out / "trial.gif").stat().st_size > 1000
            from PIL import Image

            assert Image.open(frames[0]).size == (480, 360)
            return
        assert proc.returncode == 2 and "OpenGL backend" in proc.stderr
    pytest.skip("no offscreen GL backend on this machine (egl and osmesa both refused)")


def test_the_camera_rides_on_the_arm_base_frame():
    """The frames show the arm in B_0, as plot-arm draws it: the camera keeps its place and
    axes in the arm base's frame whatever the SCARA angles, looking along -y with z down."""
    import mujoco
    import numpy as np

    from pmarm import Scenario
    from pmarm.plants.mujoco import MujocoPlant
    from pmarm.report.animation import _camera_xml

    sc = Scenario.paper()
    plant = MujocoPlant(sc.arm_model(), sc.analytic, base="scara")
    model = mujoco.MjModel.from_xml_string(_camera_xml(plant.xml))
    data = mujoco.MjData(model)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "side")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "s0_base")
    seen = []
    for angles in ((0.0, 0.0), (0.8, -0.5)):
        data.qpos[:] = model.qpos0
        data.qpos[:2] = angles
        mujoco.mj_forward(model, data)
        R = data.xmat[body].reshape(3, 3)
        pos = R.T @ (data.cam_xpos[cam] - data.xpos[body])
        axes = R.T @ data.cam_xmat[cam].reshape(3, 3)  # camera x, y, z in B_0
        seen.append((pos, axes))
    np.testing.assert_allclose(seen[0][0], seen[1][0], atol=1e-9)
    np.testing.assert_allclose(seen[0][1], seen[1][1], atol=1e-9)
    np.testing.assert_allclose(seen[0][1][:, 0], [1, 0, 0], atol=1e-9)  # image x = x_B0
    np.testing.assert_allclose(seen[0][1][:, 1], [0, 0, -1], atol=1e-9)  # image up = -z_B0
