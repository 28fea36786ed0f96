"""Settings named by dotted paths (``"ilbc.k2"``, ``"disturbance.amplitude"``, ``"seed"``):
reading one (:func:`get_setting`) and changing some (:func:`apply_settings`), as sweeps
(:mod:`.sweep`) and tuning (:mod:`.tuning`) name them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields

import numpy as np

from .._config import Config, did_you_mean
from ..control import LAWS
from .scenario import Scenario

__all__ = ["apply_settings", "get_setting", "split_path"]


def apply_settings(scenario: Scenario, settings: Mapping[str, object]) -> Scenario:
    """``scenario`` with dotted-path settings changed, e.g. ``{"ilbc.k2": 30.0}``.

    A number given for a per-channel tuple setting (``"pd.P": 50.0``) fills every channel;
    ``"arm.n_sections"`` resizes every per-channel setting with :meth:`Scenario.with_sections`
    (applied first); ``"arm.d"``, ``"arm.l_min"``, ``"arm.l_max"``, ``"arm.l_rest"`` set that
    value on every section and ``"arm.connector"`` every connector (the ``[arm]`` shorthand).
    Unknown paths and bad values raise a ValueError naming the path.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a pmarm.Scenario, got {type(scenario).__name__}")
    out = scenario
    settings = dict(settings)
    if "arm.n_sections" in settings:
        n = settings.pop("arm.n_sections")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"setting 'arm.n_sections' must be a whole number >= 1, got {n!r}")
        out = out.with_sections(int(n))
    if "analytic.pma_rest_length" in settings:  # one rest length for every PMA
        settings.setdefault("arm.l_rest", settings.pop("analytic.pma_rest_length"))
    every = {p: settings.pop(p) for p in _EVERY_SECTION if p in settings}
    if every:
        out = _every_section(out, every)
    for path, value in settings.items():
        if not isinstance(path, str) or not path:
            raise ValueError(f"a setting must be named by a dotted path, got {path!r}")
        out = _set(out, split_path(path), value, path)
    return out


def split_path(path: str) -> list[str]:
    """The parts of a dotted setting path; in ``controllers.<name>.<key>`` the controller's
    name stays whole (``"controllers.my.module:Class.gain"``)."""
    parts = path.split(".")
    if parts[0] == "controllers" and len(parts) > 3:
        return ["controllers", ".".join(parts[1:-1]), parts[-1]]
    return parts


def _refuse_own_table(scenario: Scenario, name: str, leaf: str, path: str) -> None:
    """A law with a table of its own in the scenario (``[ilbc]``, ``[practical]``, ...) reads
    its settings there, never from ``[controllers.<name>]``: such a path would be set and have
    no effect, so it is refused, naming the path that does."""
    law = LAWS.get(name)
    if law is not None and law.key in type(scenario).__dataclass_fields__:
        raise ValueError(f"setting {path!r}: controller {name!r} reads its settings from the "
                         f"scenario's [{law.key}] table; use {law.key}.{leaf!s}")


def get_setting(scenario: Scenario, path: str):
    """The value of the setting at the dotted ``path`` of ``scenario`` (``"ilbc.k2"``). In a
    ``controllers.<name>.<key>`` path naming a registered law (one registered after the
    scenario's record was made, whose table is ``[controllers.<name>]``) the value is its
    settings record's: the table's, or the record's default. A path that names no setting is a
    ValueError."""
    parts = split_path(path)
    try:
        if parts[0] == "controllers" and len(parts) == 3:
            name, leaf = parts[1], parts[2]
            _refuse_own_table(scenario, name, leaf, path)
            if name in LAWS:
                return getattr(LAWS[name].settings_of(scenario), leaf)
            return scenario.controllers[name][leaf]
        value = scenario
        for part in parts:
            value = getattr(value, part)
        return value
    except (AttributeError, KeyError, TypeError):
        raise ValueError(f"{path!r} names no setting of the scenario") from None


#: sweep paths that set one value on every section (or connector) of the arm
_EVERY_SECTION = ("arm.d", "arm.l_min", "arm.l_max", "arm.l_rest", "arm.connector")


def _every_section(sc: Scenario, every: dict) -> Scenario:
    """``sc`` with the ``[arm]`` shorthand settings ``every`` set on every section at once (so
    ``arm.l_min`` and ``arm.l_max`` may move together in any order)."""
    arm = sc.arm
    per = {p.split(".")[1]: v for p, v in every.items() if p != "arm.connector"}
    names = ", ".join(repr(p) for p in every)
    try:
        if "arm.connector" in every:
            arm = arm.replace(connectors=(every["arm.connector"],) * len(arm.connectors))
        if per:
            arm = arm.replace(sections=tuple(s.replace(**per) for s in arm.sections))
        return sc.replace(arm=arm)
    except ValueError as exc:
        raise ValueError(f"setting {names}: {exc}") from None


def _set(cfg: Config, parts: list[str], value, path: str) -> Config:
    names = {f.name: f for f in fields(cfg)}
    head = parts[0]
    if head not in names:
        raise ValueError(f"unknown setting {path!r}: {type(cfg).__name__} has no {head!r}; "
                         f"{did_you_mean(head, names)}known: {', '.join(sorted(names))}")
    current = getattr(cfg, head)
    if isinstance(current, dict) and len(parts) == 3:  # [controllers.<name>] tables
        return cfg.replace(**{head: _set_in_table(cfg, current, parts[1:], value, path)})
    if len(parts) > 1:
        if not isinstance(current, Config):
            raise ValueError(f"unknown setting {path!r}: {head!r} has no sub-settings")
        return cfg.replace(**{head: _set(current, parts[1:], value, path)})
    if isinstance(current, Config):
        raise ValueError(f"setting {path!r} is a group; name one of its fields")
    if isinstance(current, tuple) and isinstance(value, int | float) and not isinstance(value, bool):
        value = (float(value),) * len(current)
    elif isinstance(value, list):
        value = tuple(value)
    try:
        data = cfg.to_dict()
        data[head] = list(value) if isinstance(value, tuple) else value
        return type(cfg).from_dict(data)
    except ValueError as exc:
        raise ValueError(f"setting {path!r} = {value!r}: {exc}") from None


def _set_in_table(sc: Scenario, tables: dict, parts: list[str], value, path: str) -> dict:
    """``tables`` (the scenario's ``controllers``) with ``value`` at ``<name>.<key>``
    (``parts``); a registered law's table is checked against its settings record."""
    name, leaf = parts
    _refuse_own_table(sc, name, leaf, path)
    table = dict(tables.get(name, {}))
    try:
        current = get_setting(sc, path)
    except ValueError:
        current = None
    if isinstance(current, tuple | list) and isinstance(value, int | float) \
            and not isinstance(value, bool):
        value = [float(value)] * len(current)
    table[leaf] = list(value) if isinstance(value, tuple | list) else value
    if name in LAWS:
        try:
            LAWS[name].settings.from_dict(table)
        except ValueError as exc:
            raise ValueError(f"setting {path!r} = {value!r}: {exc}") from None
    return {**tables, name: table}
