"""Analytic Euler-Lagrange plant: a PCC arm on a 2-DOF SCARA base (Sec. 2.2 and 5) or a fixed one.

    M(q) q'' + C(q, q') q' + G(q) + D q' + d(t) = u + J_tip(q)^T f_env(t)      (Eqs. (32)-(33))

in coordinates ``q = [theta_1, theta_2, l_1 .. l_4N]`` (Eqs. (95)-(96); ``[l_1 .. l_4N]`` on a
fixed base, ``base="fixed"``, the arm hanging from the world origin). Kinetic energy: the two
SCARA links (rods), per section a point mass at the mid-slice and a rigid top body (plate and
connector) placed by the PCC kinematics, an axial mass on every PMA and the motor inertia of each
SCARA joint reflected through its gearbox,
``T = 1/2 sum_b (m_b |v_b|^2 + w_b^T I_b w_b) + 1/2 m_a sum_j l_j'^2 + 1/2 J_r sum_i theta_i'^2``.
Potential: gravity along ``-Y`` (Sec. 5) and a linear spring per PMA,
``V = sum_b m_b g y_b + 1/2 k sum_j (l_j - l_0,j)^2`` about each section's ``l_rest``.
``D`` is viscous damping of each PMA and SCARA joint. ``d(t)`` is the lumped disturbance of
Table 2, and ``f_env = -F_int(t) e`` the reaction of the environment that the tip pushes along
``e`` (Eq. (32): ``d_em = J^T F_int``): a prescribed force (``tip_force``), or the reaction of
a compliant floor the tip presses (``surface``), which ``contact_force()`` measures.

The paper gives none of these values (ERRATA S3); :class:`AnalyticParams` holds plausible ones
in one place. ``C`` is the Christoffel-symbol matrix of ``M`` (``M' - 2C`` skew, Property 2);
the simulation uses the equal vector ``C q'`` in Newton-Euler form (cheaper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._config import Config, param, rule
from .._validate import check_positive
from ..kinematics import Arm
from . import _kernel
from .base import base_joints, channel_vector, check_base, substeps

__all__ = ["AnalyticParams", "Disturbance", "TipForce", "AnalyticPlant"]


def not_positive_definite(t: float) -> str:
    """Why a step starting at ``t`` failed (also reported by the compiled trial loop)."""
    return (f"the mass matrix is not positive definite near t = {t:.4f} s (state left of the "
            f"physical range)")


@dataclass(frozen=True)
class AnalyticParams(Config):
    """Physical parameters of the analytic plant (SI units). Not stated in the paper (S3)."""

    scara_link_lengths: tuple = param((0.25, 0.20), check="positive", length=2, unit="m",
                                      doc="SCARA link lengths a1, a2")
    scara_link_masses: tuple = param((1.0, 0.8), check="positive", length=2, unit="kg",
                                     doc="SCARA link masses, uniform rods")
    scara_damping: float = param(0.5, check="nonneg", unit="N m s/rad",
                                 doc="viscous damping of each SCARA joint")
    scara_rotor_inertia: float = param(0.05, check="nonneg", unit="kg m^2",
                                       doc="motor inertia of each SCARA joint, reflected through "
                                           "the gearbox")
    plate_mass: float = param(0.2, check="positive", unit="kg",
                              doc="top plate + connector of each section")
    plate_radius: float = param(0.05, check="positive", unit="m",
                                doc="plate radius (for its inertia)")
    section_mass: float = param(0.2, check="positive", unit="kg",
                                doc="PMAs and fittings of each section, lumped at mid-slice")
    pma_axial_mass: float = param(0.05, check="positive", unit="kg",
                                  doc="axial mass of each PMA")
    pma_stiffness: float = param(500.0, check="nonneg", unit="N/m",
                                 doc="axial stiffness of each PMA about its section's l_rest")
    pma_damping: float = param(5.0, check="nonneg", unit="N s/m",
                               doc="axial viscous damping of each PMA")
    gravity: float = param(9.81, check="nonneg", unit="m/s^2",
                           doc="gravitational acceleration, along -Y (Sec. 5)")
    mass_scale: float = param(1.0, check="positive", unit="1",
                              doc="factor on every mass (robustness studies)")


@dataclass(frozen=True)
class Disturbance(Config):
    """Lumped disturbance on every channel, ``d(t) = c0 + c1 t + a sin(w t + phi)`` (Table 2).

    Table 2: ``d(t) = 0.1 (t + sin(0.1 t)) + 2``. ``random_phase`` draws ``phi`` uniformly per
    trial from the scenario's generator (a disturbance that changes every trial).
    """

    offset: float = param(2.0, unit="N | N m", doc="c0 of d(t) (Table 2: 2)")
    slope: float = param(0.1, unit="N/s | N m/s", doc="c1 of d(t) (Table 2: 0.1)")
    amplitude: float = param(0.1, unit="N | N m", doc="a of d(t) (Table 2: 0.1)")
    frequency: float = param(0.1, check="nonneg", unit="rad/s",
                             doc="angular frequency w of d(t) (Table 2: 0.1)")
    random_phase: bool = param(False, check=None, unit="-",
                               doc="draw phi uniformly in [0, 2 pi) per trial from the "
                                   "scenario's seed (false: phi = 0)")
    scara_scale: float = param(1.0, check="finite", unit="1",
                               doc="factor on c0, c1 and a on the SCARA channels")

    def values(self, n: int, phase: float = 0.0, n_base: int = 2) -> np.ndarray:
        """Rows (offset, slope, amplitude, frequency, phase) per channel: shape (5, n); the
        first ``n_base`` channels are the SCARA joints (``scara_scale``)."""
        row = np.array([self.offset, self.slope, self.amplitude, self.frequency, phase])
        out = np.repeat(row[:, None], n, axis=1)
        out[:3, :n_base] *= self.scara_scale
        return out

    def __call__(self, t: np.ndarray, n: int, phase: float = 0.0,
                 n_base: int = 2) -> np.ndarray:
        """``d(t)``: ``t (...) -> (..., n)``."""
        v = self.values(n, phase, n_base)
        t = np.asarray(t, float)[..., None]
        return v[0] + v[1] * t + v[2] * np.sin(v[3] * t + v[4])


@dataclass(frozen=True)
class TipForce(Config):
    """Interaction force ``F_int(t) = mean + amplitude sin(1.5 pi f t)`` (Sec. 5).

    The paper does not give ``f`` (S3). The tip pushes on the environment along ``direction``
    (world frame; default ``-Y``, down along the hanging arm) and feels ``-F_int direction``.
    """

    mean: float = param(4.0, unit="N", doc="mean of F_int (Sec. 5: 4)")
    amplitude: float = param(5.0, unit="N", doc="amplitude of F_int (Sec. 5: 5)")
    f: float = param(1.0, check="nonneg", unit="1/s",
                     doc="the paper's f in sin(1.5 pi f t): F_int's angular frequency is "
                         "1.5 pi f rad/s (not given in the paper, ERRATA S3)")
    direction: tuple = param((0.0, -1.0, 0.0), length=3, unit="1",
                             doc="direction the tip pushes along, world frame (any length)")
    on_plant: bool = param(True, check=None, unit="-",
                           doc="apply F_int to the plant's tip (false: it only drives the "
                               "impedance loop, Eq. (48))")

    @rule
    def direction_not_zero(self) -> None:
        """`direction` is not the zero vector."""
        if not np.linalg.norm(self.direction) > 0:
            raise ValueError(f"direction must be a non-zero vector, got {self.direction!r}")

    rules = (direction_not_zero,)

    @property
    def omega(self) -> float:
        return 1.5 * math.pi * self.f

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """``F_int(t)`` (N): ``t (...) -> (...)``."""
        return self.mean + self.amplitude * np.sin(self.omega * np.asarray(t, float))

    def unit(self) -> np.ndarray:
        e = np.asarray(self.direction, float)
        return e / np.linalg.norm(e)


def pma_vector(name: str, value, n_pma: int, check: str) -> np.ndarray:
    """A per-PMA setting as an array of ``n_pma``: a number for every PMA, or ``n_pma`` of them
    (4 per section), finite (``check="nonneg"``: and >= 0); else a ValueError naming it."""
    v = np.asarray(value, float)
    if v.ndim == 0:
        v = np.full(n_pma, float(v))
    if v.shape != (n_pma,):
        raise ValueError(f"{name} must be a number or {n_pma} of them (4 per section), got "
                         f"shape {v.shape}")
    if not np.isfinite(v).all() or (check == "nonneg" and (v < 0).any()):
        raise ValueError(f"{name} must be finite{' and >= 0' * (check == 'nonneg')}, got "
                         f"{v.tolist()}")
    return v


def _friction(friction) -> np.ndarray:
    """``[F_c, sigma_0]`` of the kernel (:func:`._kernel.friction_update`); zeros for none."""
    if friction is None:
        return np.zeros(2)
    try:
        fc, sigma = (float(v) for v in friction)
    except (TypeError, ValueError):
        raise ValueError(f"friction must be (F_c, sigma_0) in N and N/m, got {friction!r}") from None
    if not (math.isfinite(fc) and fc >= 0 and math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"friction must be (F_c >= 0, sigma_0 > 0), finite, got {friction!r}")
    return np.array([fc, sigma]) if fc > 0 else np.zeros(2)


def _payload(payload) -> tuple[float, list[float]]:
    """``(mass, [Ix, Iy, Iz])`` of a payload ``(mass, inertia)``; a ValueError otherwise."""
    try:
        mass, inertia = payload
        mass = float(mass)
        inertia = [float(v) for v in inertia]
    except (TypeError, ValueError):
        raise ValueError(f"payload must be (mass, (Ix, Iy, Iz)) in kg and kg m^2, got "
                         f"{payload!r}") from None
    if not (len(inertia) == 3 and math.isfinite(mass) and mass >= 0
            and all(math.isfinite(v) and v >= 0 for v in inertia)):
        raise ValueError(f"payload must be (mass >= 0, (Ix, Iy, Iz) >= 0), finite, got "
                         f"{payload!r}")
    return mass, inertia


def _random_force(random_force) -> tuple[np.ndarray, float]:
    """``(samples (m, 3), dt)`` of the kernel's sampled tip force; ``(0, 3)`` for none."""
    if random_force is None:
        return np.zeros((0, 3)), 1.0
    try:
        samples, step = random_force
        samples = np.asarray(samples, float)
        step = float(step)
    except (TypeError, ValueError):
        raise ValueError(f"random_force must be (samples (m, 3) in N, dt in s), got "
                         f"{type(random_force).__name__}") from None
    if samples.ndim != 2 or samples.shape[1] != 3 or samples.shape[0] < 1:
        raise ValueError(f"random_force's samples must have shape (m >= 1, 3), got "
                         f"{samples.shape}")
    if not (np.isfinite(samples).all() and math.isfinite(step) and step > 0):
        raise ValueError("random_force must be finite samples with a sample step > 0")
    return np.ascontiguousarray(samples), step


class AnalyticPlant:
    """The analytic plant behind the :class:`~pmarm.plants.Plant` protocol.

    ``physics_dt`` is the integration step (classical RK4, input held); ``step(u, dt)`` needs
    ``dt`` to be an integer multiple of it. ``surface = (gap, stiffness, damping)`` (m, N/m,
    N s/m) adds a horizontal Kelvin-Voigt floor ``gap`` metres below the tip of the straight
    mid-range arm (as :class:`~pmarm.plants.mujoco.MujocoPlant`'s surface), pushing the tip up
    with ``max(k delta - c y', 0)`` at penetration ``delta``. Model terms (``mass_matrix``, ``coriolis``,
    ``gravity``, ``energy``) are public for analysis and tests; controllers must not use them.

    A real arm's differences from the nominal one (:class:`~pmarm.plants.variations.
    PlantVariations` makes them from a scenario): ``pma_stiffness`` (N/m, one number or 4N)
    replaces ``params.pma_stiffness`` PMA by PMA; ``rest_offset`` (m, one number or 4N) shifts
    each PMA's rest length; ``hardening`` ``h`` makes each spring ``k (1 + h xi^2) (l -
    l_rest)``, ``xi = (l - l_rest) / (l_max - l_rest)``; ``payload = (mass, (Ix, Iy, Iz))`` (kg,
    kg m^2) sits at the tip plate's centre; ``friction = (F_c, sigma_0)`` (N, N/m) is each PMA's
    Dahl dry friction, its state carried from step to step (:meth:`friction_force`; ``reset``
    starts it stuck); ``random_force = (samples (m, 3), dt)`` is a force on the tip (N, world
    frame) sampled every ``dt`` s from ``t = 0``. All of it runs in the kernel, so the compiled
    trial loop simulates it as :meth:`step` does.
    """

    def __init__(self, arm: Arm | None = None, params: AnalyticParams | None = None, *,
                 disturbance: Disturbance | None = None, tip_force: TipForce | None = None,
                 physics_dt: float = 1e-4, disturbance_phase: float = 0.0, base: str = "scara",
                 surface: tuple[float, float, float] | None = None,
                 pma_stiffness=None, rest_offset=None, hardening: float = 0.0,
                 payload: tuple | None = None, friction: tuple[float, float] | None = None,
                 random_force: tuple | None = None):
        self.arm = Arm.paper() if arm is None else arm
        if not isinstance(self.arm, Arm):
            raise ValueError(f"arm must be a pmarm.Arm, got {type(arm).__name__}")
        self.base = check_base(base)
        nb = self.n_base = base_joints(base)
        self.params = AnalyticParams() if params is None else params
        for name, value, cls in (("params", self.params, AnalyticParams),
                                 ("disturbance", disturbance, Disturbance),
                                 ("tip_force", tip_force, TipForce)):
            if value is not None and not isinstance(value, cls):
                raise ValueError(f"{name} must be a pmarm {cls.__name__} or None, got "
                                 f"{type(value).__name__}")
        self.disturbance = disturbance
        self.tip_force = tip_force
        self.physics_dt = check_positive("physics_dt", physics_dt)
        p = self.params
        arm = self.arm
        N = arm.n_sections
        self.n = nb + arm.n_pma
        self._conn = np.array(list(arm.connectors) + [0.0])
        self._com = 0.5 * self._conn
        # a fixed base: the arm hangs from the world origin (kernel angles held at 0)
        a1, a2 = p.scara_link_lengths if nb else (0.0, 0.0)
        self._a1, self._a2 = float(a1), float(a2)
        ms = p.mass_scale
        m1, m2 = (ms * m for m in p.scara_link_masses)
        mass = [m1, m2]
        inertia = [[0.0, m1 * a1**2 / 12, m1 * a1**2 / 12], [0.0, m2 * a2**2 / 12, m2 * a2**2 / 12]]
        r = p.plate_radius
        for _ in range(N):
            mass += [ms * p.section_mass, ms * p.plate_mass]
            mp = ms * p.plate_mass
            inertia += [[0.0, 0.0, 0.0], [mp * r * r / 4, mp * r * r / 4, mp * r * r / 2]]
        self._P = np.array([ms * p.pma_axial_mass, p.pma_stiffness, p.pma_damping,
                            p.scara_damping, ms * p.scara_rotor_inertia])
        n_pma = arm.n_pma
        self._rest = np.repeat([s.l_rest for s in arm.sections], 4)
        if rest_offset is not None:
            self._rest = self._rest + pma_vector("rest_offset", rest_offset, n_pma, "finite")
        k = (np.full(n_pma, float(p.pma_stiffness)) if pma_stiffness is None
             else pma_vector("pma_stiffness", pma_stiffness, n_pma, "nonneg"))
        h = check_positive("hardening", hardening, allow_zero=True)
        span = np.repeat([s.l_max - s.l_rest for s in arm.sections], 4)
        if h and not (span > 0).all():
            raise ValueError("hardening needs every section's l_max above its l_rest (xi = "
                             "(l - l_rest) / (l_max - l_rest))")
        self._spring = np.stack([k, np.full(n_pma, h), 1.0 / np.where(span > 0, span, 1.0)])
        self._friction = _friction(friction)
        if payload is not None:
            pm, pI = _payload(payload)
            mass[-1] += pm  # the last top body: its COM is the tip plate's centre
            inertia[-1] = [a + b for a, b in zip(inertia[-1], pI, strict=True)]
        self._mass = np.array(mass)
        self._inertia = np.array(inertia)
        Tm = np.zeros((2 + 3 * N, self.n))
        for b in range(nb):
            Tm[b, b] = 1.0
        Tm[2:, nb:] = arm.arc_jacobian_matrix()
        self._Tm = Tm
        self._dist = (disturbance.values(self.n, disturbance_phase, nb) if disturbance is not None
                      else np.zeros((5, self.n)))
        if tip_force is not None and tip_force.on_plant:
            e = tip_force.unit()
            self._force = np.array([tip_force.mean, tip_force.amplitude, tip_force.omega,
                                    e[0], e[1], e[2], 1.0])
        else:
            self._force = np.zeros(7)
        self._surface = self._floor(surface)
        tipf, tipf_dt = _random_force(random_force)
        self._model = _kernel.Model(P=self._P, Tm=self._Tm, n_sec=int(N), nb=int(nb),
                                    rest=self._rest, conn=self._conn, com=self._com, a1=self._a1,
                                    a2=self._a2, mass=self._mass, inertia=self._inertia,
                                    g=float(p.gravity), dist=self._dist, force=self._force,
                                    surface=self._surface, spring=self._spring,
                                    friction=self._friction, tipf=tipf, tipf_dt=tipf_dt)
        self._work = _kernel.make_work(int(N), self.n)  # its z: the PMAs' friction state
        self._terms_work = None  # the model queries' scratch (_query_work), made on first use
        self._scratch = np.empty((7, self.n))
        self._t = 0.0
        self._q = np.concatenate([np.zeros(nb), arm.neutral()])
        self._qd = np.zeros(self.n)

    def _floor(self, surface) -> np.ndarray:
        """``[on, y_s, k, c]`` of the kernel's floor (:func:`._kernel.surface_force`)."""
        if surface is None:
            return np.zeros(4)
        try:
            gap, k, c = (float(v) for v in surface)
        except (TypeError, ValueError):
            raise ValueError(f"surface must be (gap, stiffness, damping) in m, N/m, N s/m, got "
                             f"{surface!r}") from None
        if not (math.isfinite(gap) and k > 0 and math.isfinite(k) and c >= 0
                and math.isfinite(c)):
            raise ValueError(f"surface must be (gap, stiffness > 0, damping >= 0), finite, got "
                             f"{surface!r}")
        reach = sum(s.nominal for s in self.arm.sections) + sum(self.arm.connectors)
        return np.array([1.0, -reach - gap, k, c])

    # -------------------------------------------------------------- protocol
    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        self._q = self._vector("q0", q0).copy()
        self._qd = self._vector("qd0", qd0).copy()
        self._work.z[:] = 0.0  # the friction sticks where the trial starts
        self._t = 0.0

    def step(self, u: np.ndarray, dt: float) -> None:
        u = self._vector("u", u)
        n_sub = substeps(dt, self.physics_dt)
        q, qd, z = self._q.copy(), self._qd.copy(), self._work.z.copy()
        if not _kernel.rk4_into(self._t, q, qd, u, dt, n_sub, self.kernel_model, self._work,
                                self._scratch):
            self._work.z[:] = z  # the state stays as it was
            raise FloatingPointError(not_positive_definite(self._t))
        self._q, self._qd = q, qd
        self._t += float(dt)

    def friction_force(self) -> np.ndarray:
        """The dry-friction force on each PMA now (N, along its length: ``-sigma_0 z``, against
        its sliding, at most ``F_c``; zeros without friction): (4N,)."""
        if not self._friction[0]:
            return np.zeros(self.arm.n_pma)
        return -self._friction[1] * self._work.z

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._q.copy(), self._qd.copy()

    @property
    def time(self) -> float:
        return self._t

    def contact_force(self) -> float:
        """Normal force (N) of the floor on the tip now; 0 without a surface
        (:func:`._kernel.contact_force_at`: the force the simulation applies at this state, bit
        for bit)."""
        return float(_kernel.contact_force_at(self._q, self._qd, self._model, self._work))

    # -------------------------------------------------------------- model terms (analysis)
    @property
    def kernel_model(self) -> _kernel.Model:
        """The plant's constant data for the compiled kernels (:mod:`pmarm.plants._kernel`)."""
        return self._model

    def _query_work(self):
        """The ``Work`` of the kernels the model's queries call (made on first use, apart from
        the simulation's, whose friction state it would otherwise share)."""
        if self._terms_work is None:
            self._terms_work = _kernel.make_work(self._model.n_sec, self.n)
        return self._terms_work

    def _vector(self, name, v) -> np.ndarray:
        return channel_vector(name, v, self.n)

    def _x(self, q):
        return self._Tm @ self._vector("q", q)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)``: (n, n), symmetric positive definite (Property 1)."""
        return self.dynamics(q, np.zeros(self.n))[0]

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``C(q, qd) qd`` (n,), as used by the simulation."""
        return self.dynamics(q, qd)[1]

    def dynamics(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``M(q), C(q, qd) qd, G(q)`` (``G``: gravity and the PMA springs) from one evaluation
        of the model's terms, :func:`._kernel.dynamics_into`: the terms the simulation's
        acceleration solves with (the same kernel), and the ones the computed-torque bound
        cancels. :meth:`mass_matrix`, :meth:`bias` and :meth:`gravity` are its parts."""
        q = np.ascontiguousarray(self._vector("q", q))
        qd = np.ascontiguousarray(self._vector("qd", qd))
        work = self._query_work()
        h, G = np.empty(self.n), np.empty(self.n)
        _kernel.dynamics_into(q, qd, self._model, work, h, G)
        return work.Mq.copy(), h, G

    def mass_matrix_derivatives(self, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """``dM/dq_k`` by central differences: (n, n, n), last axis ``k``."""
        q = self._vector("q", q)
        out = np.zeros((self.n, self.n, self.n))
        for k in range(self.n):
            e = np.zeros(self.n)
            e[k] = h
            out[:, :, k] = (self.mass_matrix(q + e) - self.mass_matrix(q - e)) / (2 * h)
        return out

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Christoffel matrix ``C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k``."""
        qd = self._vector("qd", qd)
        dM = self.mass_matrix_derivatives(q)
        return 0.5 * (np.einsum("ijk,k->ij", dM, qd) + np.einsum("ikj,k->ij", dM, qd)
                      - np.einsum("jki,k->ij", dM, qd))

    def potential(self, q: np.ndarray) -> float:
        """``V(q)``: gravity plus PMA springs (J)."""
        q = self._vector("q", q)
        m = self._model
        Vg = _kernel.potential_x(self._Tm @ q, m.n_sec, m.conn, m.com, m.a1, m.a2, m.mass, m.g)
        k, h, inv = self._spring  # of k (1 + h (d inv)^2) d: k d^2 / 2 + k h inv^2 d^4 / 4
        d = q[self.n_base:] - self._rest
        return float(Vg + np.sum(k * d**2 * (0.5 + 0.25 * h * (d * inv) ** 2)))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``G(q) = dV/dq`` (n,)."""
        return self.dynamics(q, np.zeros(self.n))[2]

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Total mechanical energy ``1/2 qd^T M qd + V`` (J)."""
        qd = self._vector("qd", qd)
        return float(0.5 * qd @ self.mass_matrix(q) @ qd + self.potential(q))

    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``q''`` at time ``t`` for input ``u`` (the terms of :meth:`step`; a dry friction at
        the state it starts a trial with, stuck at zero force)."""
        q = self._vector("q", q)
        m = self.kernel_model
        work = _kernel.make_work(m.n_sec, self.n)  # fresh: the friction at rest, stuck here
        work.qn[:] = q[self.n_base:]
        a = np.zeros(self.n)
        ok = _kernel.accel_into(float(t), q, self._vector("qd", qd), self._vector("u", u), m,
                                work, a)
        if not ok:
            raise FloatingPointError("the mass matrix is not positive definite at this q")
        return a

    def tip_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World tip position (3,) and its Jacobian w.r.t. ``q`` (3, n): the kinematics pass
        of the simulation's kernel (:func:`._kernel.chain_into`) alone."""
        x = self._x(q)
        m, work = self._model, self._query_work()
        _kernel.chain_into(x, np.zeros_like(x), m.n_sec, m.conn, m.com, m.a1, m.a2, work)
        return work.tip.copy(), work.Jtip @ self._Tm
