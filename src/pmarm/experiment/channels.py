"""The per-channel settings of a scenario and their defaults, which follow the arm and the base.

A per-channel setting holds one entry per channel: the base joints first, then PMA 1 to 4N
(section 1 first; Eqs. (95)-(96)). Left empty, it takes its default for the scenario's arm and
base (:func:`channel_defaults`). The scenario's own (``q0``, ``qd0``, the joint reference) are
listed here; a controller's are declared by its settings record (``per_channel``, beside its
law in :mod:`pmarm.control`) and gathered from the registered laws' tables
(:func:`pmarm.control.registry.tables`), as are the frequencies kept below the Nyquist
frequency of the control step (``below_nyquist``).
"""

from __future__ import annotations

import math

from ..control.levers import per_lever
from ..control.registry import tables

__all__ = ["CHANNEL_DEFAULTS", "BELOW_NYQUIST", "channel_defaults"]

_W1, _W2 = math.pi / 25, math.pi / 50
#: the scenario's own per-channel settings (field path, value per base joint, values on the
#: four PMAs of every section): the lengths are the fractions of the paper's arm (Eqs.
#: (95)-(96), ERRATA S1) -- ``q0`` 0.19 m, ``x_c`` 0.215 -+ 0.05 m on [0.165, 0.265] m
_OWN = (
    ("q0", (0.0, 0.0), ("range", 0.25)),
    ("qd0", (0.0, 0.0), (0.0,) * 4),
    ("reference.offset", (0.0, 0.0), ("range", 0.5)),
    ("reference.amplitude", (1.0, 1.0), ("span", -0.5)),
    ("reference.omega", (_W2, _W2), (_W1, _W1, _W2, _W2)),
)

#: Per-channel settings whose default follows the arm and the base (field path, value per base
#: joint, values on the four PMAs of every section): the scenario's own, then each registered
#: law's (its settings record's ``per_channel``; Table 2's gains, ERRATA C8 for IILSMC, repeated
#: per section). ``("range", f)`` is ``l_min + f (l_max - l_min)`` of each section, ``("span",
#: f)`` is ``f (l_max - l_min)`` and ``("lever", c)`` is ``c (R_i / d_i)^1.5``
#: and ``("lever", c1, c)`` the same with ``c1`` on the first section
#: (:func:`pmarm.control.levers.per_lever`).
CHANNEL_DEFAULTS = _OWN + tuple((f"{key}.{name}", joints, pma)
                                for key, record in tables().items()
                                for name, joints, pma in record.per_channel)

#: the frequencies (Hz) a scenario keeps below the Nyquist frequency ``1 / (2 dt)`` of its
#: control step (the zero-phase filters and the damping run on the sampled records): each
#: registered law's table's ``below_nyquist``
BELOW_NYQUIST = tuple(f"{key}.{name}" for key, record in tables().items()
                      for name in record.below_nyquist)


def channel_defaults(arm, n_base: int) -> dict[str, tuple]:
    """The default of every per-channel setting for ``arm`` (an
    :class:`~pmarm.experiment.parts.ArmConfig`) on a base with ``n_base`` joints
    (:data:`CHANNEL_DEFAULTS`): ``{field path: tuple of n_base + 4N values}``."""
    out = {}
    for path, joints, pma in CHANNEL_DEFAULTS:
        values = list(joints[:n_base])
        lever = per_lever(arm, *pma[1:]) if pma[0] == "lever" else None
        for i, sec in enumerate(arm.sections):
            if pma[0] == "range":
                values += [sec.build().fraction(pma[1])] * 4
            elif pma[0] == "span":
                values += [round(pma[1] * (sec.l_max - sec.l_min), 12)] * 4
            elif pma[0] == "lever":
                values += [round(lever[i], 6)] * 4
            else:
                values += list(pma)
        out[path] = tuple(values)
    return out


def channel_setting(sc, path: str, changes: dict | None = None) -> tuple:
    """The per-channel setting at ``path`` (``"q0"``, ``"pd.P"``) of the scenario ``sc``, or
    of the table that ``changes`` (field name -> new value) is about to put there."""
    changes = changes or {}
    head, _, leaf = path.rpartition(".")
    if not head:
        return changes.get(leaf, getattr(sc, leaf))
    return getattr(changes.get(head, getattr(sc, head)), leaf)


def with_channel_settings(sc, values: dict, changes: dict) -> dict:
    """``changes`` (field name -> new value) with the per-channel ``values`` ({path: tuple})
    added: a nested path replaces its field in the table ``changes`` already holds, or in
    ``sc``'s."""
    subs: dict[str, dict] = {}
    for path, value in values.items():
        head, _, leaf = path.rpartition(".")
        if head:
            subs.setdefault(head, {})[leaf] = value
        else:
            changes[leaf] = value
    for head, leaves in subs.items():
        try:
            changes[head] = changes.get(head, getattr(sc, head)).replace(**leaves)
        except ValueError as exc:
            raise ValueError(f"{head}.{exc}") from None
    return changes
