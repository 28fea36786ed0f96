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
