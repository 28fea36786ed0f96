"""Chains of constant-curvature sections joined by rigid connectors.

Reference: Sec. 2.1 (Eqs. (14), (18), Remark 3) of the paper, corrected by ERRATA K1-K10.

Layout. Section ``i`` (0-based) has its base plate at the frame ``B_i`` and its top plate at
``F_i = B_i T_i(q_i)`` (Eq. (14), :func:`pmarm.kinematics.pcc.section_transform`). The rigid
connector ``i`` of length ``c_i`` joins section ``i`` to section ``i + 1`` along the top plate's
normal: ``B_{i+1} = F_i Trans_z(c_i)``. This is Eq. (18) composed correctly (ERRATA K6: the
translation of ``T1 Tm T2`` is ``P1 + R1 (Pm + P2)``, and the connector has no rotation). The arm
base ``B_0`` is the world frame; the tip pose is ``F_{N-1}``.

PMA ``j`` (0-based, 0..3) of section ``i`` is ``lengths[..., 4 * i + j]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_float_array, check_finite, check_last_axis, check_positive, describe
from . import pcc
from .checks import UnreachableError, check_poses
from .ik import solve

__all__ = ["Section", "Arm", "UnreachableError"]


#: The paper's arm (Sec. 2.1 and Sec. 5). The paper does not state d or the connector length
#: (ERRATA S3); these values are plausible for Festo-class PMAs of ~20 mm diameter.
PAPER_D = 0.035  # PMA pitch radius (m)
PAPER_CONNECTOR = 0.05  # rigid connector length (m)
PAPER_L_MIN = 0.165  # shortest PMA length (m), issue spec / Eq. (96) range 0.215 +- 0.05
PAPER_L_MAX = 0.265  # longest PMA length (m)
#: where in its range a PMA rests unloaded: the paper arm's 0.19 m (ERRATA S1)
REST_FRACTION = 0.25


@dataclass(frozen=True)
class Section:
    """One section: four PMAs at ``beta_j = (j - 1) * 90 deg`` on radius ``d`` (metres).

    ``l_min`` and ``l_max`` bound every PMA length (metres). ``l_rest`` is the unloaded length
    of its PMAs (m), where the plants put their springs' rest; default
    ``l_min + REST_FRACTION (l_max - l_min)`` (0.19 m on the paper's arm).
    """

    d: float
    l_min: float
    l_max: float
    l_rest: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "d", check_positive("Section.d", self.d))
        object.__setattr__(self, "l_min", check_positive("Section.l_min", self.l_min))
        object.__setattr__(self, "l_max", check_positive("Section.l_max", self.l_max))
        if not self.l_max > self.l_min:
            raise ValueError(
                f"Section.l_max must be greater than l_min, got l_min={self.l_min!r}, "
                f"l_max={self.l_max!r}"
            )
        rest = (self.fraction(REST_FRACTION) if self.l_rest is None
                else check_positive("Section.l_rest", self.l_rest))
        object.__setattr__(self, "l_rest", rest)

    def fraction(self, f: float) -> float:
        """The length ``l_min + f (l_max - l_min)`` (m), rounded to 1e-12 m so that the paper's
        round numbers come out exactly (0.19, 0.215)."""
        return round(self.l_min + f * (self.l_max - self.l_min), 12)

    @property
    def nominal(self) -> float:
        """Mid-range PMA length (m), the neutral straight configuration."""
        return 0.5 * (self.l_min + self.l_max)




@dataclass(frozen=True)
class Arm:
    """A chain of :class:`Section` s; ``connectors[i]`` (m) joins section ``i`` and ``i + 1``."""

    sections: tuple[Section, ...]
    connectors: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        sections = tuple(self.sections) if isinstance(self.sections, Sequence) else None
        if not sections or not all(isinstance(s, Section) for s in sections):
            raise ValueError(
                f"Arm.sections must be a non-empty sequence of Section, got {describe(self.sections)}"
            )
        connectors = tuple(
            check_positive(f"Arm.connectors[{i}]", c, allow_zero=True)
            for i, c in enumerate(self.connectors)
        )
        if len(connectors) != len(sections) - 1:
            raise ValueError(
                f"Arm.connectors must have {len(sections) - 1} entries (one between each pair of "
                f"sections), got {len(connectors)}"
            )
        object.__setattr__(self, "sections", sections)
        object.__setattr__(self, "connectors", connectors)

    # ------------------------------------------------------------------ construction
    @classmethod
    def paper(cls) -> Arm:
        """The paper's two-section arm (values in :data:`PAPER_D` etc., ERRATA S3)."""
        s = Section(d=PAPER_D, l_min=PAPER_L_MIN, l_max=PAPER_L_MAX)
        return cls(sections=(s, s), connectors=(PAPER_CONNECTOR,))

    @property
    def n_sections(self) -> int:
        return len(self.sections)

    @property
    def n_pma(self) -> int:
        """Number of PMA lengths, ``4 N``."""
        return 4 * len(self.sections)

    @property
    def l_min(self) -> np.ndarray:
        """Lower length bound of every PMA, shape (4N,)."""
        return np.repeat([s.l_min for s in self.sections], 4)

    @property
    def l_max(self) -> np.ndarray:
        """Upper length bound of every PMA, shape (4N,)."""
        return np.repeat([s.l_max for s in self.sections], 4)

    def neutral(self) -> np.ndarray:
        """Straight arm with every PMA at mid-range: lengths (4N,)."""
        return np.repeat([s.nominal for s in self.sections], 4)

    # ------------------------------------------------------------------ checks
    def check_lengths(self, lengths: object, *, check_limits: bool = False,
                      name: str = "lengths") -> np.ndarray:
        """Validated float array of shape (..., 4N): finite and positive (a PMA length <= 0 is
        never meaningful, whatever ``check_limits``); with ``check_limits``, inside the bounds."""
        arr = as_float_array(name, lengths)
        check_last_axis(name, arr, self.n_pma, f"{self.n_pma} PMA lengths in metres")
        check_finite(name, arr)
        _check_positive_lengths(name, arr)
        if check_limits:
            lo, hi = self.l_min, self.l_max
            bad = (arr < lo) | (arr > hi)
            if bad.any():
                idx = tuple(int(i) for i in np.argwhere(bad)[0])
                j = idx[-1]
                raise ValueError(
                    f"{name}[..., {j}] (PMA {j % 4 + 1} of section {j // 4 + 1}) must lie in "
                    f"[{lo[j]}, {hi[j]}] m (the section's l_min, l_max), got {float(arr[idx])}"
                )
        return arr

    # ------------------------------------------------------------------ coordinates
    def arc(self, lengths: object) -> np.ndarray:
        """Lengths -> exponential arc coordinates of every section: ``(..., 4N) -> (..., N, 3)``."""
        lengths = self.check_lengths(lengths)
        return np.stack(
            [pcc.arc_from_lengths(lengths[..., 4 * i: 4 * i + 4], s.d)
             for i, s in enumerate(self.sections)],
            axis=-2,
        )

    def lengths_from_arc(self, q: object) -> np.ndarray:
        """Arc coordinates -> lengths: ``(..., N, 3) -> (..., 4N)`` (Eq. (31), ERRATA K1)."""
        q = as_float_array("q", q)
        if q.ndim < 2 or q.shape[-2:] != (self.n_sections, 3):
            raise ValueError(f"q must have shape (..., {self.n_sections}, 3), got {q.shape}")
        return np.concatenate(
            [pcc.lengths_from_arc(q[..., i, :], s.d) for i, s in enumerate(self.sections)],
            axis=-1,
        )

    def project(self, lengths: object) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares projection onto the PCC manifold of every section (ERRATA K9).

        ``(..., 4N) -> (projected (..., 4N), residual (..., N))``, residual in metres.
        """
        lengths = self.check_lengths(lengths)
        parts = [pcc.project_lengths(lengths[..., 4 * i: 4 * i + 4]) for i in range(self.n_sections)]
        return (np.concatenate([p for p, _ in parts], -1), np.stack([r for _, r in parts], -1))

    # ------------------------------------------------------------------ forward kinematics
    def _chain(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Base and top frames of every section from arc coordinates ``(..., N, 3)``."""
        tops = pcc._transform_unchecked(q)
        n = self.n_sections
        bases = np.empty(tops.shape)
        frames = np.empty(tops.shape)
        bases[..., 0, :, :] = np.eye(4)
        frames[..., 0, :, :] = tops[..., 0, :, :]
        for i in range(1, n):
            base = bases[..., i, :, :]
            base[...] = frames[..., i - 1, :, :]
            base[..., :3, 3] += self.connectors[i - 1] * base[..., :3, 2]
            frames[..., i, :, :] = base @ tops[..., i, :, :]
        return bases, frames

    def frames(self, lengths: object, *, check_limits: bool = False) -> np.ndarray:
        """Top-plate frame of every section, before its connector: ``(..., 4N) -> (..., N, 4, 4)``."""
        lengths = self.check_lengths(lengths, check_limits=check_limits)
        return self._chain(self.arc(lengths))[1]

    def forward(self, lengths: object, *, check_limits: bool = False) -> np.ndarray:
        """Tip pose: ``lengths (..., 4N) -> T (..., 4, 4)`` (Eq. (18), ERRATA K6)."""
        return self.frames(lengths, check_limits=check_limits)[..., -1, :, :]

    def backbone(self, lengths: object, kappa: object = np.linspace(0.0, 1.0, 11)) -> np.ndarray:
        """Slice frames ``{O_i^kappa}`` of every section.

        ``lengths (..., 4N), kappa (K,) -> T (..., N, K, 4, 4)``: frame of slice ``kappa[k]`` of
        section ``i`` in the world frame (``kappa = 0`` base plate, ``1`` top plate).
        """
        lengths = self.check_lengths(lengths)
        kappa = check_finite("kappa", as_float_array("kappa", kappa)).reshape(-1)
        if np.any((kappa < 0) | (kappa > 1)):
            raise ValueError(f"kappa must lie in [0, 1], got {describe(kappa)}")
        q = self.arc(lengths)
        bases, _ = self._chain(q)
        local = pcc._transform_unchecked(q[..., :, None, :] * kappa[:, None])
        return bases[..., :, None, :, :] @ local

    # ------------------------------------------------------------------ Jacobians
    def jacobian_arc(self, q: np.ndarray, frame: int = -1) -> np.ndarray:
        """World-frame Jacobian of a top-plate frame w.r.t. all arc coordinates.

        ``q (..., N, 3) -> J (..., 6, 3N)``; rows ``(v, omega)``; columns of sections after
        ``frame`` are zero.
        """
        frame = range(self.n_sections)[frame]
        bases, frames = self._chain(q)
        local = pcc._section_jacobian_unchecked(q)
        p_f = frames[..., frame, :3, 3]
        J = np.zeros(q.shape[:-2] + (6, 3 * self.n_sections))
        for i in range(frame + 1):
            R = bases[..., i, :3, :3]
            omega = R @ local[..., i, 3:, :]
            lin = R @ local[..., i, :3, :]
            arm = (p_f - frames[..., i, :3, 3])[..., None, :]
            lin = lin + np.cross(np.swapaxes(omega, -1, -2), arm).swapaxes(-1, -2)
            J[..., :3, 3 * i: 3 * i + 3] = lin
            J[..., 3:, 3 * i: 3 * i + 3] = omega
        return J

    def arc_jacobian_matrix(self) -> np.ndarray:
        """Constant ``dq/dl``: shape (3N, 4N), block diagonal of :func:`pcc.lengths_jacobian`."""
        n = self.n_sections
        A = np.zeros((3 * n, 4 * n))
        for i, s in enumerate(self.sections):
            A[3 * i: 3 * i + 3, 4 * i: 4 * i + 4] = pcc.lengths_jacobian(s.d)
        return A

    def lengths_matrix(self) -> np.ndarray:
        """Constant ``E`` with ``lengths = E @ q``: shape (4N, 3N) (Eq. (31), ERRATA K1)."""
        n = self.n_sections
        E = np.zeros((4 * n, 3 * n))
        for i, s in enumerate(self.sections):
            E[4 * i: 4 * i + 4, 3 * i] = -s.d * pcc._COS_B
            E[4 * i: 4 * i + 4, 3 * i + 1] = -s.d * pcc._SIN_B
            E[4 * i: 4 * i + 4, 3 * i + 2] = 1.0
        return E

    def jacobian(self, lengths: object, *, frame: int = -1) -> np.ndarray:
        """Tip (or ``frame``) Jacobian w.r.t. the PMA lengths, world frame.

        ``lengths (..., 4N) -> J (..., 6, 4N)``: rows 0-2 linear velocity, rows 3-5 angular
        velocity, so ``[v; omega] = J @ dl/dt``. The off-manifold direction of each section is
        in its null space (ERRATA K9).
        """
        q = self.arc(lengths)
        return self.jacobian_arc(q, frame) @ self.arc_jacobian_matrix()

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_section(self, position: object, section: int = 0) -> np.ndarray:
        """Closed-form IK of one section from its top-plate position in its base frame.

        ``position (..., 3) -> lengths (..., 4)`` (Eqs. (21)-(31) corrected: ERRATA K1, K2, K8).
        """
        section = range(self.n_sections)[section]
        s = self.sections[section]
        lengths = pcc.lengths_from_arc(pcc.arc_from_position(position), s.d)
        first = _first_nonpositive(lengths)
        if first is not None:  # the arc exists, but not with PMAs of positive length
            j, value, where = first
            raise ValueError(f"position{where} of section {section + 1} needs its PMA {j + 1} "
                             f"at {value:.4g} m; a PMA length must be > 0 m")
        return lengths

    def inverse_from_frames(self, frames: object) -> np.ndarray:
        """Closed-form chain IK given every top-plate frame (ERRATA K10).

        ``frames (..., N, 4, 4) -> lengths (..., 4N)``. Each section is solved from its top plate
        expressed in its own base frame; the rotation of each frame must be consistent with the
        PCC model (it is when the frames come from :meth:`frames`).
        """
        F = check_poses("frames", frames)
        if F.ndim < 3 or F.shape[-3] != self.n_sections:
            raise ValueError(f"frames must have shape (..., {self.n_sections}, 4, 4), got {F.shape}")
        out = []
        base = np.broadcast_to(np.eye(4), F.shape[:-3] + (4, 4))
        for i in range(self.n_sections):
            local = np.linalg.inv(base) @ F[..., i, :, :]
            out.append(self.inverse_section(local[..., :3, 3], i))
            if i < self.n_sections - 1:
                base = F[..., i, :, :].copy()
                base[..., :3, 3] += self.connectors[i] * base[..., :3, 2]
        return np.concatenate(out, -1)

    def inverse(self, target: object, *, initial: object = None, tol: float = 1e-12,
                max_iter: int = 200) -> np.ndarray:
        """Inverse kinematics of the whole arm: tip position or pose -> PMA lengths.

        ``target (..., 3)`` (position) or ``(..., 4, 4)`` (pose) ``-> lengths (..., 4N)``.

        The tip does not determine the lengths (ERRATA K10): among the solutions this returns the
        one that *changes the PMA lengths least* (in the squared-length sense) from ``initial``
        (default: the straight mid-range arm), found by a Gauss-Newton SQP iteration with the
        length limits ``[l_min, l_max]`` as constraints. One section and a position target use
        the closed form (Eqs. (21)-(31) corrected). Raises :class:`UnreachableError` (a
        ValueError) naming the distance to the closest reachable tip found.
        """
        return solve(self, target, initial=initial, tol=tol, max_iter=max_iter)


def _first_nonpositive(arr: np.ndarray) -> tuple[int, float, str] | None:
    """The first PMA length <= 0 in ``arr (..., 4k)``: ``(index on the last axis, value, " (entry
    (i, ...))" for a batch)``, or None when every length is positive."""
    bad = ~(arr > 0)
    if not bad.any():
        return None
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    return idx[-1], float(arr[idx]), "" if arr.ndim == 1 else f" (entry {idx[:-1]})"


def _check_positive_lengths(name: str, arr: np.ndarray) -> None:
    """Raise unless every PMA length in ``arr (..., 4N)`` is > 0, naming the first offender."""
    first = _first_nonpositive(arr)
    if first is not None:
        j, value, where = first
        raise ValueError(f"{name}[..., {j}] (PMA {j % 4 + 1} of section {j // 4 + 1}) must be "
                         f"> 0 m (a PMA length), got {value}{where}")
