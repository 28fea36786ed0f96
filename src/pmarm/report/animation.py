"""Animation of a saved trial (like the paper's Fig. 18), rendered offscreen with MuJoCo.

The frames replay the recorded SCARA angles and PMA lengths on the MuJoCo model of the
scenario's arm (each section placed on the PCC arc of its lengths); nothing is simulated again.
The camera rides on the arm's base plate: the frames show the arm in the arm base frame ``B_0``
of the kinematics and ``pmarm fk``, as ``pmarm plot-arm`` draws it (:mod:`.arm_view`): ``x``
to the right, ``z`` (the straight arm, the world's ``-Y``) down, seen from ``+y``; the SCARA's
links swing about ``z`` above it.
Offscreen rendering needs an OpenGL backend chosen with ``MUJOCO_GL`` before MuJoCo is imported:
``egl`` (a GPU driver) or ``osmesa`` (CPU; Debian package ``libosmesa6``). Without one,
:func:`animate` raises a ValueError that says so.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import xarray as xr

from .._defaults import BASE_FRAME
from .._io import write_atomic
from ..experiment.results import check_trial, masked, sample_step
from ..experiment.scenario import Scenario

__all__ = ["animate"]

_NO_GL = ("offscreen rendering needs an OpenGL backend: set MUJOCO_GL=egl (with a GPU driver) "
          "or MUJOCO_GL=osmesa (CPU, Debian package libosmesa6) before running; MuJoCo said: ")


#: the frame the pictures show, said on every frame
FRAME = f"{BASE_FRAME} (pmarm fk): x right, z down"


def _camera_xml(model_xml: str, reach: float = 0.5, scara: bool = True) -> str:
    """The model with a side camera fixed to the arm base ``s0_base`` (the frame ``B_0``: it
    looks along ``-y``, image x = ``x``, image up = ``-z``, the arm's straight axis down),
    framing an arm of ``reach`` metres (and the SCARA's links, toward ``-x``, if any)."""
    dist = max(1.4, 1.45 * reach + 0.25)
    x0 = -0.15 if scara else 0.0
    cam = (f'<camera name="side" pos="{x0:.4g} {dist:.4g} {0.5 * reach:.4g}" '
           'xyaxes="1 0 0 0 0 -1" fovy="45"/>')
    light = '<light pos="0.3 0.5 1.5" dir="0 -0.3 -1" diffuse=".8 .8 .8"/>'
    sky = ('<asset><texture type="skybox" builtin="gradient" rgb1=".85 .88 .92" rgb2=".35 .4 .45" '
           'width="64" height="64"/></asset>')
    head, sep, rest = model_xml.partition('<body name="s0_base"')
    if not sep:
        raise ValueError("the MuJoCo model has no arm base body s0_base")
    tag_end = rest.index(">") + 1
    model_xml = head + sep + rest[:tag_end] + cam + rest[tag_end:]
    return model_xml.replace("<worldbody>", sky + "<worldbody>" + light, 1)


def animate(ds: xr.Dataset, out: str | Path, *, trial: int | None = None, fps: float = 15.0,
            size: tuple[int, int] = (480, 360)) -> list[Path]:
    """Render trial number ``trial`` (1..N as in the tables; ``None``: the last) of a results
    dataset to ``out/frame_XXXX.png`` and ``out/trial.gif``.

    Returns the paths written. ``fps`` frames per simulated second.
    """

    if not isinstance(ds, xr.Dataset) or "q" not in ds or "scenario" not in ds.attrs:
        raise ValueError("ds must be a results dataset written by pmarm (with its scenario)")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    trial = check_trial(ds, trial) + 1
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from PIL import Image, ImageDraw
    except ImportError as exc:
        raise ValueError(f"animation needs the render extra: pip install 'pmarm[render]' "
                         f"({exc})") from None
    try:
        import mujoco
    except ImportError as exc:
        raise ValueError(f"animation needs the render extra: pip install 'pmarm[render]' "
                         f"({exc})") from None
    except Exception as exc:  # MuJoCo refuses the MUJOCO_GL setting at import
        raise ValueError(_NO_GL + " ".join(str(exc).split())) from None
    from ..plants.mujoco import MujocoPlant

    sc = Scenario.from_toml_text(ds.attrs["scenario"], "the results' scenario")
    c = sc.contact
    plant = MujocoPlant(sc.arm_model(), sc.analytic, n_disks=sc.mujoco_disks,
                        physics_dt=sc.physics_dt, base=sc.base.kind,
                        surface=(c.gap, c.stiffness, c.damping) if c.enabled else None)
    arm = sc.arm_model()
    reach = sum(s.nominal for s in arm.sections) + sum(arm.connectors)
    model = mujoco.MjModel.from_xml_string(_camera_xml(plant.xml, reach, sc.n_base > 0))
    plant.model, plant.data = model, mujoco.MjData(model)
    width, height = size
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # the backend could not make a context
        raise ValueError(_NO_GL + " ".join(str(exc).split())) from None
    d = masked(ds).isel(trial=trial - 1)
    n_valid = int(d["valid"].sum())  # kept samples the trial ran (record.every may thin them)
    step = max(int(round(1.0 / (fps * sample_step(ds)))), 1)
    out = Path(out)
    paths, frames = [], []
    q_all = d["q"].values
    times = d["time"].values
    for k in range(0, n_valid, step):
        q = q_all[k]
        plant.reset(q, np.zeros_like(q))
        renderer.update_scene(plant.data, camera="side")
        img = renderer.render()
        buf = io.BytesIO()
        frame = Image.fromarray(img)
        ImageDraw.Draw(frame).text(  # what, when and in which frame, on every frame
            (8, 8), f"{ds.attrs.get('controller', '')}, trial {trial}, t = {times[k]:.2f} s\n"
                    f"{FRAME}", fill=(255, 255, 255))
        frame.save(buf, format="png")
        path = out / f"frame_{len(frames):04d}.png"
        write_atomic(path, buf.getvalue())
        paths.append(path)
        frames.append(frame)
    renderer.close()
    buf = io.BytesIO()
    frames[0].save(buf, format="gif", save_all=True, append_images=frames[1:],
                   duration=int(1000 / fps), loop=0)
    gif = out / "trial.gif"
    write_atomic(gif, buf.getvalue())
    return paths + [gif]
