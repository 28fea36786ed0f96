"""The reference of every scenario key (docs/scenario.md), written from the fields themselves.

Every key of a scenario TOML file is a field of :class:`~pmarm.experiment.scenario.Scenario` or
of a record nested in it (a TOML table ``[arm]``; an array of tables ``[[arm.sections]]``),
declared once with :func:`pmarm._config.param`: its default, unit, allowed values (the
``check`` rule, ``choices``, ``length``, ``auto``) and meaning. :func:`tables` walks them,
:func:`reference_markdown` writes the Markdown of docs/scenario.md (``pmarm scenario
--reference``), and a test keeps the committed file equal to it. The rules across keys are each
record's ``also_checked``: the docstrings of the functions in its ``rules`` that enforce them
(:func:`pmarm._config.rule`; the scenario's own are in :mod:`.rules`).
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import re
from typing import Any

from .._config import RULES, Config, _default
from .scenario import _UNIFORM, CHANNEL_DEFAULTS, SCENARIOS, ArmConfig, Scenario, SectionConfig

__all__ = ["Key", "Table", "tables", "leaves", "summary", "reference_markdown", "controllers_text"]

#: the per-channel settings (one entry per channel; empty: derived from the arm)
_CHANNELS = frozenset(path for path, _, _ in CHANNEL_DEFAULTS)


@dataclasses.dataclass(frozen=True)
class Key:
    """One key of a table: its dotted ``path``, TOML ``default``, ``unit``, ``allowed`` values
    and ``doc`` (all text)."""

    path: str
    default: str
    unit: str
    allowed: str
    doc: str

    @property
    def name(self) -> str:
        return self.path.rpartition(".")[2]


@dataclasses.dataclass(frozen=True)
class Table:
    """One TOML table: ``header`` (``""`` at the top level, ``[arm]``, ``[[arm.sections]]``),
    the record ``cls`` it builds, its ``keys`` and the ``doc`` of the field that holds it."""

    header: str
    cls: type
    keys: tuple[Key, ...]
    doc: str = ""


def tables(cls: type = Scenario, path: str = "", header: str = "", doc: str = "") -> list[Table]:
    """Every TOML table of the record ``cls``, itself first, then its nested records depth
    first in field order."""
    keys, nested = [], []
    for f in dataclasses.fields(cls):
        sub = f"{path}.{f.name}" if path else f.name
        default = _default(f)
        if isinstance(default, Config):
            nested += tables(type(default), sub, f"[{sub}]", f.metadata.get("doc", ""))
        elif f.metadata.get("item") is not None:
            nested += tables(f.metadata["item"], sub, f"[[{sub}]]", f.metadata.get("doc", ""))
        else:
            keys.append(Key(sub, _toml(default), f.metadata.get("unit", ""), _allowed(f, sub),
                            f.metadata.get("doc", "")))
    return [Table(header, cls, tuple(keys), doc), *nested]


def leaves(cls: type = Scenario) -> list[Key]:
    """Every key that holds a value (not a table) of the record ``cls``, recursively."""
    return [key for table in tables(cls) for key in table.keys]


def _toml(v: Any) -> str:
    """A default as TOML writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{}" if not v else "{...}"
    return repr(v)


def _allowed(f: dataclasses.Field, path: str) -> str:
    """The values a field takes, in words: its ``check`` rule (:data:`pmarm._config.RULES`),
    ``choices``, ``length`` and ``auto``."""
    meta, default = f.metadata, _default(f)
    if isinstance(default, bool):
        return "true, false"
    if isinstance(default, str):
        choices = meta.get("choices")
        return ", ".join(json.dumps(c) for c in choices) if choices else "text"
    if isinstance(default, dict):
        return "tables of settings"
    rule = RULES[meta["check"]] if meta.get("check") else ""
    if isinstance(default, tuple):
        length = meta.get("length")
        size = (f"{length} numbers" if length else
                "one number per channel" if path in _CHANNELS else "list of numbers")
        text = f"{size}, each {rule}" if rule else size
        # "derived" where the default follows the arm (per channel, the connectors); elsewhere
        # the description says what empty means (a per-PMA factor or offset, a limit: none)
        doc = meta.get("doc") or ""
        derived = meta.get("auto") and (path in _CHANNELS or path == "arm.connectors"
                                        or "empty =" not in doc)
        return f"{text}; empty = derived" if derived else text
    if isinstance(default, int) and not rule.startswith("whole number"):
        return f"whole number, {rule}" if rule else "whole number"
    return rule


def _markdown(rst: str) -> str:
    """A docstring's reStructuredText as Markdown: ``x`` -> `x`, :class:`~a.B` -> `B`."""
    def role(m: re.Match) -> str:
        target = m.group(2)
        return f"`{target.rpartition('.')[2] if m.group(1) else target}`"

    return re.sub(r":\w+:`(~?)([^`]+)`", role, rst).replace("``", "`")


def _paragraphs(obj: Any) -> list[str]:
    return [p for p in inspect.cleandoc(obj.__doc__ or "").split("\n\n") if p.strip()]


def summary(name: str, markdown: bool = True) -> str:
    """One line on the registered scenario ``name``: the first paragraph of its docstring."""
    first = " ".join(_paragraphs(SCENARIOS[name])[0].split())
    return _markdown(first) if markdown else _markdown(first).replace("`", "")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _rows(keys) -> list[str]:
    out = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for k in keys:
        out.append(f"| `{k.name}` | `{_cell(k.default)}` | {_cell(k.unit)} | {_cell(k.allowed)} "
                   f"| {_cell(k.doc)} |")
    return out


def _shorthand() -> list[str]:
    """The ``[arm]`` shorthand for identical sections (:meth:`ArmConfig.uniform`): its keys
    with the defaults of ``uniform`` and the units, rules and meanings of the fields they fill."""
    section = {k.name: k for k in tables(SectionConfig)[0].keys}
    connectors = next(k for k in tables(ArmConfig)[0].keys if k.name == "connectors")
    given = inspect.signature(ArmConfig.uniform).parameters
    keys = [Key("n_sections", _toml(given["n_sections"].default), "1", RULES["count"],
                "number of identical sections")]
    keys += [dataclasses.replace(section[name], default=_toml(given[name].default))
             for name in _UNIFORM if name in section]
    keys.append(Key("connector", _toml(given["connector"].default), connectors.unit, RULES["nonneg"],
                    "length of every connector"))
    return ["Instead of `[[arm.sections]]` tables, `[arm]` may describe identical sections "
            "with these keys (`connectors`, a list, may replace `connector`):", "", *_rows(keys)]


_INTRO = """\
# Scenario files: every key

<!-- Written by `pmarm scenario --reference` from the scenario's own field declarations
(src/pmarm/experiment/scenario.py, src/pmarm/plants/analytic.py); do not edit it by hand:
`pmarm scenario --reference > docs/scenario.md` writes it again. -->

A scenario file is a TOML file that describes one experiment: the arm and what it stands on,
the plant, the references, the disturbance, what the controller measures, what turns its
commands into forces, and the settings of every controller (`pmarm.Scenario`). Any key left
out takes the value of the paper's scenario (Sec. 5, Table 2, [errata](errata.md)); an unknown
key is refused, so a typo is an error, not a setting silently ignored. Start from a registered
scenario, which gives every key with its value:

```bash
pmarm scenario --dump paper > my.toml        # or: pmarm scenario --dump paper --out my.toml
pmarm run --scenario my.toml                 # run it
pmarm scenario --list                        # the registered scenarios (below)
```

Every value is checked when the file is loaded; a bad one is refused on one line that names
the key, the value and what is allowed.

**Per-channel settings** are lists with one entry per channel: the base joints first (2 with
`base.kind = "scara"`, none with `"fixed"`), then PMA 1 to 4N, section 1 first (Eqs.
(95)-(96)). An empty list means "derived from the arm": the default for this arm and base, as
the meaning column says. A dumped file gives these lists in full for its arm; to change the
number of sections or the base, set them to `[]` (or delete them) so that they follow the new
arm.

**Units** are SI. `m | rad` (and `N | N m`, `N s/m | N m s/rad`, ...): the first on the PMA
channels, the second on the base joints; a bound on a norm over all channels (`barrier.psi0`)
mixes them (ERRATA S2). `1` is a dimensionless number, `-` text or true/false. A number may be
written `5` or `5.0`; a whole number is needed where "allowed" says so.
"""


def reference_markdown() -> str:
    """The Markdown text of docs/scenario.md: what a scenario file is, the registered
    scenarios, the rules across keys, then one table of keys per TOML table."""
    out = [_INTRO, "## Registered scenarios", ""]
    out += [f"- `{name}`: {summary(name)}" for name in SCENARIOS]
    out += ["", "## Checked across keys", "",
            "Besides each key's own rule (and the rules listed under a table):", ""]
    out += [f"- {rule}" for rule in Scenario.also_checked]
    for table in tables():
        out += ["", f"## {f'`{table.header}`' if table.header else 'Top level (no table header)'}",
                ""]
        intro = [_markdown(p) for p in _paragraphs(table.cls)]
        if table.doc:
            intro.insert(0, table.doc[0].upper() + table.doc[1:] + ".")
        out += [*"\n\n".join(intro).split("\n"), "", *_rows(table.keys)]
        if table.cls.also_checked and table.cls is not Scenario:
            out += ["", "Also checked:", "", *(f"- {rule}" for rule in table.cls.also_checked)]
        if table.cls is ArmConfig:
            out += ["", *_shorthand()]
    return "\n".join(out) + "\n"


def controllers_text() -> str:
    """``pmarm controllers --list``: every registered law (:data:`pmarm.control.registry.LAWS`)
    with what it is (the first paragraph of its settings record's docstring), the scenario
    table that holds its settings, its tunable gains, and each setting's default, unit,
    allowed values and meaning."""
    from ..control import registry

    fields = {f.name for f in dataclasses.fields(Scenario)}
    out = []
    for name, law in registry.LAWS.items():
        table = f"[{law.key}]" if law.key in fields else f"[controllers.{json.dumps(name)}]"
        what = " ".join(_markdown(_paragraphs(law.settings)[0]).replace("`", "").split()) \
            if _paragraphs(law.settings) else ""
        out += [f"{name}: {what}",
                f"  label on figures: {law.label or name}; settings: {table}"
                + (f"; tuned gains: {', '.join(law.gains)}" if law.gains else "")]
        for key in tables(law.settings)[0].keys:
            unit = f" {key.unit}" if key.unit and key.unit not in ("1", "-") else ""
            out.append(f"  {key.name} = {key.default}{unit}  ({key.allowed}) {key.doc}".rstrip())
        out.append("")
    return "\n".join(out)
