"""Pneumatic muscle actuators: the force an extending PMA makes at a pressure (docs/actuation.md).

The paper's PMAs elongate under pressure (Sec. 2.1). :class:`ExtensorMcKibben` models one
braided muscle by virtual work, as Chou & Hannaford (1996) do for the contracting McKibben
muscle: a braid of threads of length ``b`` wound ``N`` turns around a bladder of length ``l``
encloses

    V(l) = l (b^2 - l^2) / (4 pi N^2)

(its radius ``r = sqrt(b^2 - l^2) / (2 pi N)``), and a gauge pressure ``p`` does the work
``p dV = F dl``, so the force on the PMA's length coordinate (positive: extending) is

    F(p, l) = p dV/dl = p (b^2 - 3 l^2) / (4 pi N^2)

In Chou & Hannaford's tension convention (positive: contracting) the same force is
``-p dV/dl``. It is positive -- the muscle extends -- while ``l < b / sqrt(3)``, a braid angle
above 54.7 deg (``cos(angle) = l / b``): the extensor PMAs of continuum arms (Al-Ibadi,
Nefti-Meziani & Davis 2018). Options, both off by default because pmarm's plants carry the
PMA's elasticity themselves (``AnalyticParams.pma_stiffness``):

* the bladder's elastic force ``-k_r (l - l_r)`` (``rubber_stiffness``, ``rubber_rest``);
* an end-effect correction in the manner of Tondu & Lopez (2000): the caps at both ends hold
  ``end_length`` of the muscle where the braid cannot change its radius, so the volume is that
  of the active length ``l - end_length``.

Units: Pa, m, N. Every function broadcasts over its array arguments.

References: C.-P. Chou, B. Hannaford, "Measurement and modeling of McKibben pneumatic artificial
muscles", IEEE Trans. Robot. Autom. 12 (1996) 90-102; B. Tondu, P. Lopez, "Modeling and control
of McKibben artificial muscle robot actuators", IEEE Control Syst. Mag. 20 (2000) 15-38;
A. Al-Ibadi, S. Nefti-Meziani, S. Davis (2018): extension pneumatic muscle actuators and the
continuum arms built from them, modelled and measured.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ExtensorMcKibben"]


def _finite(name: str, value: object, *, low: float | None = None, strict: bool = True) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if low is not None and (v <= low if strict else v < low):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return v


class ExtensorMcKibben:
    """An extending braided PMA (see the module docstring).

    ``thread_length`` ``b`` (m) and ``turns`` ``N`` describe the braid; ``p_max`` (Pa) the
    supply's gauge pressure; ``length_range`` (m) the lengths the muscle works over, on which
    the braid must extend: ``b > sqrt(3) (l_max - end_length)``. The defaults suit the paper's
    PMAs (0.165-0.265 m): at 0.6 MPa the muscle pushes with 143 N at 0.165 m and 33 N at
    0.265 m, its radius 10.0 mm and 9.0 mm.
    """

    def __init__(self, *, thread_length: float = 0.50, turns: float = 7.5, p_max: float = 6e5,
                 length_range: tuple[float, float] = (0.165, 0.265),
                 rubber_stiffness: float = 0.0, rubber_rest: float = 0.0,
                 end_length: float = 0.0):
        self.thread_length = _finite("thread_length", thread_length, low=0.0)
        self.turns = _finite("turns", turns, low=0.0)
        self.p_max = _finite("p_max", p_max, low=0.0)
        self.rubber_stiffness = _finite("rubber_stiffness", rubber_stiffness, low=0.0,
                                        strict=False)
        self.rubber_rest = _finite("rubber_rest", rubber_rest, low=0.0, strict=False)
        self.end_length = _finite("end_length", end_length, low=0.0, strict=False)
        try:
            lo, hi = (float(v) for v in length_range)
        except (TypeError, ValueError):
            raise ValueError(f"length_range must be (l_min, l_max) in m, got "
                             f"{length_range!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and self.end_length < lo < hi):
            raise ValueError(f"length_range must be (l_min, l_max) with end_length < l_min < "
                             f"l_max, finite, got {length_range!r} (end_length = "
                             f"{self.end_length:g})")
        self.length_range = (lo, hi)
        need = math.sqrt(3.0) * (hi - self.end_length)
        if not self.thread_length > need:
            raise ValueError(
                f"thread_length must be > sqrt(3) (l_max - end_length) = {need:.4g} m for the "
                f"braid to extend over the whole length range (braid angle above 54.7 deg), got "
                f"{self.thread_length:g}")
        self._c = 1.0 / (4.0 * math.pi * self.turns**2)

    def _active(self, l):  # noqa: E741 (l: the PMA's length, the paper's notation)
        a = np.asarray(l)
        return (a if np.iscomplexobj(a) else a.astype(float)) - self.end_length

    def volume(self, l):  # noqa: E741 (l: the PMA's length, the paper's notation)
        """The braid's volume (m^3) at length ``l`` (m): ``(...) -> (...)``."""
        a = self._active(l)
        return self._c * a * (self.thread_length**2 - a * a)

    def area(self, l):  # noqa: E741 (l: the PMA's length, the paper's notation)
        """``dV/dl`` (m^2) at length ``l``: the pressure's lever on the length coordinate."""
        a = self._active(l)
        return self._c * (self.thread_length**2 - 3.0 * a * a)

    def radius(self, l):  # noqa: E741 (l: the PMA's length, the paper's notation)
        """The bladder's radius (m) at length ``l``."""
        a = self._active(l)
        return np.sqrt(self.thread_length**2 - a * a) / (2.0 * math.pi * self.turns)

    def _elastic(self, l):  # noqa: E741 (l: the PMA's length, the paper's notation)
        return self.rubber_stiffness * (np.asarray(l, float) - self.rubber_rest)

    def force(self, p, l, ld=0.0):  # noqa: E741 (l: the PMA's length, the paper's notation)
        """Axial force (N, positive extending) at gauge pressure ``p`` (Pa) and length ``l``
        (m); ``ld`` (m/s) is accepted for models with a rate term and unused here. Broadcasts.
        """
        del ld
        return np.asarray(p, float) * self.area(l) - self._elastic(l)

    def pressure_for(self, F, l, ld=0.0):  # noqa: E741 (l: the PMA's length, the paper's notation)
        """The pressure that makes the force ``F`` at length ``l``, clipped to ``[0, p_max]``,
        and the mask of the samples where that force can be made (to within ``1e-9 p_max``, so
        the forces at 0 Pa and at ``p_max`` count as feasible): ``(p, feasible)``."""
        del ld
        A = self.area(l)
        need = (np.asarray(F, float) + self._elastic(l)) / np.where(A > 0, A, np.nan)
        tol = 1e-9 * self.p_max
        feasible = np.isfinite(need) & (need >= -tol) & (need <= self.p_max + tol)
        p = np.clip(np.nan_to_num(need, nan=0.0, posinf=self.p_max, neginf=0.0), 0.0, self.p_max)
        return p, feasible

    def force_range(self, l):  # noqa: E741 (l: the PMA's length, the paper's notation)
        """The forces (N) the muscle can make at length ``l``: ``(F at 0 Pa, F at p_max)``."""
        return self.force(0.0, l), self.force(self.p_max, l)
