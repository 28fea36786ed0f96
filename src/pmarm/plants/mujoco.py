"""MuJoCo plant: the physics-engine stand-in for the paper's ANSYS/ADAMS co-simulation.

The MJCF model is generated from the :class:`~pmarm.Arm` geometry and :class:`AnalyticParams`
(no hand-edited XML): the 2-DOF SCARA base (hinges about world ``Y``, gravity along ``-Y``) or a
fixed one (the arm hangs from the world origin), and
per section ``n_disks`` rigid disks, each joined to its parent by two bending hinges and an
axial slide whose stiffness and damping scale with ``n_disks`` (a chain of ``N`` equal springs
has the stiffness of one spring ``N`` times softer). The first and last disks sit half a segment
from the plates, so the discrete chain follows the constant-curvature arc (the arc error
against disks and cost: docs/arms.md).
Every PMA is a spatial tendon through sites at radius ``d`` on every disk, with its own
elasticity (``pma_stiffness`` about its section's ``l_rest``) and damping, driven by a two-way force
actuator (MuJoCo's built-in muscle only pulls). Integrator ``implicitfast``.

``MujocoPlant`` implements the plant protocol: ``state()`` returns the SCARA angles (if any) and the 4N
tendon lengths with their velocities; ``step(u, dt)`` applies SCARA torques and PMA forces for
``dt`` using an integer number of physics steps.
"""

from __future__ import annotations

import numpy as np

from .._validate import check_positive
from ..kinematics import Arm
from . import _kernel
from .analytic import AnalyticParams, Disturbance, TipForce
from .base import base_joints, channel_vector, check_base, substeps

__all__ = ["mjcf", "MujocoPlant", "AXIAL_STIFFNESS", "DEFAULT_DISKS"]

#: default stiffness of a whole section against stretching (N/m), besides its PMA tendons
AXIAL_STIFFNESS = 2000.0
#: default disks per section (the cost / arc-error table of docs/arms.md)
DEFAULT_DISKS = 6


def _fmt(*v: float) -> str:
    return " ".join(f"{x:.9g}" for x in v)


def mjcf(arm: Arm, params: AnalyticParams, *, n_disks: int = DEFAULT_DISKS, timestep: float = 5e-4,
         bend_stiffness: float = 2.0, axial_stiffness: float = AXIAL_STIFFNESS,
         joint_damping: float = 0.05, surface: tuple[float, float, float] | None = None,
         base: str = "scara", axial_rest: str = "nominal", pma_stiffness=None,
         rest_offset=None, payload: tuple | None = None, friction: float = 0.0) -> str:
    """MJCF text of ``arm`` on the SCARA base (``base="scara"``) or hanging from the world
    origin (``"fixed"``).

    ``bend_stiffness`` (N m/rad) and ``axial_stiffness`` (N/m) are the stiffness of a whole
    section against bending and stretching, distributed over its ``n_disks`` joints; the PMA
    tendons add their own elasticity on top. ``surface = (gap, stiffness, damping)`` adds a
    horizontal compliant surface below the straight mid-range arm, ``gap`` metres beneath a
    sphere (``tip``, radius 1 cm) on the last top plate: a light pad on a vertical spring of
    that stiffness (N/m) and damping (N s/m), with a near-rigid contact; only the tip touches
    it. ``axial_rest``: where a section's stretching spring is slack, ``"nominal"`` (mid-range,
    where the chain is built) or ``"l_rest"`` (its PMAs' unloaded length: an arm of extensor
    PMAs, whose vented sections rest at their shortest, docs/actuation.md).
    ``pma_stiffness (4N,)`` and ``rest_offset (4N,)`` give each PMA tendon its own stiffness and
    a shifted rest length; ``payload = (mass, (Ix, Iy, Iz))`` is a body welded to the last top
    plate at its centre; ``friction`` (N) is every PMA tendon's dry friction (MuJoCo's
    ``frictionloss``, a Coulomb level; :class:`~pmarm.plants.variations.PlantVariations`).
    """
    if axial_rest not in ("nominal", "l_rest"):
        raise ValueError(f"axial_rest must be 'nominal' or 'l_rest', got {axial_rest!r}")
    if not isinstance(arm, Arm):
        raise ValueError(f"arm must be a pmarm.Arm, got {type(arm).__name__}")
    if isinstance(n_disks, bool) or not isinstance(n_disks, int) or n_disks < 2:
        raise ValueError(f"n_disks must be a whole number >= 2, got {n_disks!r}")
    scara = base_joints(base) == 2
    p = params
    ms = p.mass_scale
    a1, a2 = p.scara_link_lengths if scara else (0.0, 0.0)
    m1, m2 = (ms * m for m in p.scara_link_masses)
    N = n_disks
    kb, ka = bend_stiffness * N, axial_stiffness * N
    damp_b, damp_a = joint_damping * N, 10 * joint_damping * N

    def sites(prefix: str, d: float) -> str:
        out = ""
        for j in range(4):
            pos = _fmt(d * np.cos(j * np.pi / 2), d * np.sin(j * np.pi / 2), 0)
            out += f'<site name="{prefix}_p{j}" pos="{pos}" size="0.003"/>'
        return out

    def joint(name: str, kind: str, axis: str, k: float, c: float, ref: float = 0.0) -> str:
        spring = f' springref="{_fmt(ref)}"' if ref else ""
        return (f'<joint name="{name}" type="{kind}" axis="{axis}" stiffness="{_fmt(k)}" '
                f'damping="{_fmt(c)}"{spring}/>')

    def section(i: int, s) -> str:
        L0 = s.nominal
        h = L0 / N
        slack = (s.l_rest - L0) / N if axial_rest == "l_rest" else 0.0
        disk_mass = ms * p.section_mass / N
        # built from the top plate down, so each disk wraps the next one
        conn = arm.connectors[i] if i < arm.n_sections - 1 else 0.0
        top_mass = ms * p.plate_mass
        r = p.plate_radius
        nxt = ""
        if i < arm.n_sections - 1:
            nxt = (f'<body name="s{i + 1}_base" pos="0 0 {_fmt(conn)}">'
                   f'{sites(f"s{i + 1}_base", arm.sections[i + 1].d)}'
                   f'{section(i + 1, arm.sections[i + 1])}</body>')
        tip = ""
        if surface is not None and i == arm.n_sections - 1:
            tip = ('<geom name="tip" type="sphere" size="0.01" mass="0" contype="1" '
                   'conaffinity="1" rgba=".2 .2 .2 1"/>')
        if payload is not None and i == arm.n_sections - 1 and payload[0] > 0:
            tip += (f'<body name="payload"><inertial pos="0 0 0" mass="{_fmt(payload[0])}" '
                    f'diaginertia="{_fmt(*(max(v, 1e-12) for v in payload[1]))}"/></body>')
        inner = (f'<body name="s{i}_top" pos="0 0 {_fmt(h / 2)}">{sites(f"s{i}_top", s.d)}'
                 f'<geom type="cylinder" size="{_fmt(r, 0.003)}" pos="0 0 {_fmt(conn / 2)}" '
                 f'mass="{_fmt(top_mass)}" rgba=".6 .6 .7 1"/>{tip}{nxt}</body>')
        for k in range(N, 0, -1):
            off = h / 2 if k == 1 else h
            inner = (f'<body name="s{i}_d{k}" pos="0 0 {_fmt(off)}">'
                     + joint(f"s{i}_d{k}_bx", "hinge", "1 0 0", kb, damp_b)
                     + joint(f"s{i}_d{k}_by", "hinge", "0 1 0", kb, damp_b)
                     + joint(f"s{i}_d{k}_sz", "slide", "0 0 1", ka, damp_a, slack)
                     + f'<geom type="cylinder" size="{_fmt(s.d + 0.008, 0.002)}" '
                     f'mass="{_fmt(disk_mass)}" rgba=".9 .5 .2 1"/>{sites(f"s{i}_d{k}", s.d)}'
                     f'{inner}</body>')
        return inner

    arm_xml = (f'<body name="s0_base" pos="{_fmt(a2, 0, 0)}" euler="90 0 0">'
               f'{sites("s0_base", arm.sections[0].d)}{section(0, arm.sections[0])}</body>')
    tendons = ""
    actuators = ('<motor name="scara1" joint="scara1" gear="1"/>'
                 '<motor name="scara2" joint="scara2" gear="1"/>') if scara else ""
    for i in range(arm.n_sections):
        for j in range(4):
            path = ([f"s{i}_base_p{j}"] + [f"s{i}_d{k}_p{j}" for k in range(1, N + 1)]
                    + [f"s{i}_top_p{j}"])
            c = 4 * i + j
            rest = arm.sections[i].l_rest + (0.0 if rest_offset is None else rest_offset[c])
            k = p.pma_stiffness if pma_stiffness is None else pma_stiffness[c]
            rub = f' frictionloss="{_fmt(friction)}"' if friction else ""
            tendons += (f'<spatial name="pma{c + 1}" stiffness="{_fmt(k)}" '
                        f'springlength="{_fmt(rest)}" damping="{_fmt(p.pma_damping)}"{rub}>'
                        + "".join(f'<site site="{sname}"/>' for sname in path) + '</spatial>')
            actuators += (f'<general name="pma{4 * i + j + 1}" tendon="pma{4 * i + j + 1}" '
                          f'gainprm="1" biasprm="0 0 0"/>')
    rotor = ms * p.scara_rotor_inertia
    floor = ""
    if surface is not None:
        # a light pad on a spring: the contact itself is near-rigid, the pad's spring sets the
        # environment stiffness (and damping) the tip feels
        gap, k_c, c_c = surface
        reach = sum(s.nominal for s in arm.sections) + sum(arm.connectors)
        top = -reach - 0.01 - gap
        floor = (f'<body name="pad" pos="{_fmt(a1 + a2, top - 0.005, 0)}">'
                 f'<joint name="pad" type="slide" axis="0 1 0" stiffness="{_fmt(k_c)}" '
                 f'damping="{_fmt(c_c)}"/>'
                 f'<geom name="surface" type="box" size="0.3 0.005 0.3" mass="0.05" '
                 f'contype="1" conaffinity="1" condim="1" solref="0.002 1" rgba=".4 .6 .4 1"/>'
                 '</body>')
    if scara:
        body = (f'<body name="link1">'
                f'<joint name="scara1" type="hinge" axis="0 1 0" damping="{_fmt(p.scara_damping)}" '
                f'armature="{_fmt(rotor)}"/>'
                f'<geom type="capsule" fromto="0 0 0 {_fmt(a1)} 0 0" size="0.02" mass="{_fmt(m1)}"/>'
                f'<body name="link2" pos="{_fmt(a1)} 0 0">'
                f'<joint name="scara2" type="hinge" axis="0 1 0" damping="{_fmt(p.scara_damping)}" '
                f'armature="{_fmt(rotor)}"/>'
                f'<geom type="capsule" fromto="0 0 0 {_fmt(a2)} 0 0" size="0.02" mass="{_fmt(m2)}"/>'
                f'{arm_xml}</body></body>')
    else:
        body = arm_xml
    return f'''<mujoco model="pmarm">
<compiler angle="degree"/>
<default><geom contype="0" conaffinity="0"/></default>
<option timestep="{_fmt(timestep)}" gravity="0 {_fmt(-p.gravity)} 0" integrator="implicitfast"/>
<worldbody>
<light pos="0 1 1" dir="0 -1 -1"/>
{body}
{floor}
</worldbody>
<tendon>{tendons}</tendon>
<actuator>{actuators}</actuator>
</mujoco>'''


class MujocoPlant:
    """The MuJoCo model behind the :class:`~pmarm.plants.Plant` protocol.

    ``n_disks`` disks per section; ``physics_dt`` is MuJoCo's timestep (``step(u, dt)`` needs
    ``dt`` to be an integer multiple of it). ``reset(q0, qd0)`` places every section on the PCC
    arc of its PMA lengths (to first order in the per-disk angle) at rest.
    """

    def __init__(self, arm: Arm | None = None, params: AnalyticParams | None = None, *,
                 disturbance: Disturbance | None = None, tip_force: TipForce | None = None,
                 disturbance_phase: float = 0.0, n_disks: int = DEFAULT_DISKS,
                 physics_dt: float = 5e-4,
                 surface: tuple[float, float, float] | None = None, base: str = "scara",
                 pma_stiffness=None, rest_offset=None, payload: tuple | None = None,
                 friction: tuple[float, float] | None = None, random_force: tuple | None = None,
                 hardening: float = 0.0, **stiffness):
        try:
            import mujoco
        except ImportError:  # pragma: no cover - depends on the environment
            raise ValueError("the MuJoCo plant needs the mujoco package: "
                             "pip install 'pmarm[mujoco]'") from None
        self._mj = mujoco
        self.arm = Arm.paper() if arm is None else arm
        self.params = AnalyticParams() if params is None else params
        self.physics_dt = check_positive("physics_dt", physics_dt)
        self.n_disks = n_disks
        self.base = check_base(base)
        self.n_base = base_joints(base)
        from .analytic import _friction, _payload, _random_force, pma_vector

        if hardening:
            raise ValueError(f"hardening = {hardening!r} is not available on the MuJoCo plant "
                             f"(its tendon springs are linear)")
        n_pma = self.arm.n_pma
        self.xml = mjcf(self.arm, self.params, n_disks=n_disks, timestep=physics_dt,
                        surface=surface, base=base,
                        pma_stiffness=None if pma_stiffness is None else pma_vector(
                            "pma_stiffness", pma_stiffness, n_pma, "nonneg"),
                        rest_offset=None if rest_offset is None else pma_vector(
                            "rest_offset", rest_offset, n_pma, "finite"),
                        payload=None if payload is None else _payload(payload),
                        friction=float(_friction(friction)[0]), **stiffness)
        self._random = _random_force(random_force) if random_force is not None else None
        self._f3 = np.zeros(3)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.n = self.n_base + self.arm.n_pma
        self._dist = (disturbance.values(self.n, disturbance_phase, self.n_base)
                      if disturbance is not None else None)
        self._force = tip_force if tip_force is not None and tip_force.on_plant else None
        self._tip = self.model.body(f"s{self.arm.n_sections - 1}_top").id
        self._tip_geom = self.model.geom("tip").id if surface is not None else -1
        self._f6 = np.zeros(6)
        self._t = 0.0

    def _vector(self, name, v) -> np.ndarray:
        return channel_vector(name, v, self.n)

    def reset(self, q0, qd0) -> None:
        q0 = self._vector("q0", q0)
        qd0 = self._vector("qd0", qd0)
        m, d = self.model, self.data
        nb = self.n_base
        self._mj.mj_resetData(m, d)
        d.qpos[0:nb] = q0[:nb]
        d.qvel[0:nb] = qd0[:nb]
        q = self.arm.arc(q0[nb:])
        N = self.n_disks
        for i, s in enumerate(self.arm.sections):
            tx, ty, L = q[i]
            for k in range(1, N + 1):
                base = nb + 3 * (i * N + (k - 1))
                d.qpos[base] = -ty / N  # rotation vector (-theta_y, theta_x, 0) split evenly
                d.qpos[base + 1] = tx / N
                d.qpos[base + 2] = (L - s.nominal) / N
        self._mj.mj_forward(m, d)
        if np.any(qd0[nb:]):
            J = np.asarray(d.ten_J).reshape(self.arm.n_pma, m.nv)[:, nb:]
            d.qvel[nb:] = np.linalg.pinv(J) @ qd0[nb:]
            self._mj.mj_forward(m, d)
        self._t = 0.0

    def step(self, u, dt: float) -> None:
        u = self._vector("u", u)
        n_sub = substeps(dt, self.physics_dt)
        h = self.physics_dt
        for k in range(n_sub):
            t = self._t + k * h
            ctrl = u
            if self._dist is not None:  # the lumped disturbance d(t) on every channel (Eq. 33)
                v = self._dist
                ctrl = u - (v[0] + v[1] * t + v[2] * np.sin(v[3] * t + v[4]))
            self.data.ctrl[:] = ctrl
            if self._force is not None or self._random is not None:
                push = self.data.xfrc_applied[self._tip, :3]
                push[:] = 0.0
                if self._force is not None:  # the environment pushes back on the tip (Eq. 32)
                    push -= self._force(t) * self._force.unit()
                if self._random is not None:  # the random tip force, the analytic plant's law
                    _kernel.tip_force_at(t, *self._random, self._f3)
                    push += self._f3
            self._mj.mj_step(self.model, self.data)
        self._t += float(dt)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        nb = self.n_base
        q = np.concatenate([d.qpos[:nb], d.ten_length])
        qd = np.concatenate([d.qvel[:nb], d.ten_velocity])
        return q, qd

    @property
    def time(self) -> float:
        return self._t

    def contact_force(self) -> float:
        """Normal force (N) between the tip and the surface now; 0 without a surface."""
        if self._tip_geom < 0:
            return 0.0
        m, d = self.model, self.data
        total = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            if self._tip_geom in (c.geom1, c.geom2):
                self._mj.mj_contactForce(m, d, i, self._f6)
                total += self._f6[0]
        return float(total)

    def plate_frames(self) -> np.ndarray:
        """World frames of every section's top plate: (N, 4, 4)."""
        out = np.zeros((self.arm.n_sections, 4, 4))
        for i in range(self.arm.n_sections):
            b = self.data.body(f"s{i}_top")
            out[i, :3, :3] = b.xmat.reshape(3, 3)
            out[i, :3, 3] = b.xpos
            out[i, 3, 3] = 1.0
        return out

    def arm_base_frame(self) -> np.ndarray:
        """World frame of the arm base (the SCARA flange): (4, 4)."""
        b = self.data.body("s0_base")
        T = np.eye(4)
        T[:3, :3] = b.xmat.reshape(3, 3)
        T[:3, 3] = b.xpos
        return T
