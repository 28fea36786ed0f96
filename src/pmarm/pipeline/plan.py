"""What a run of :func:`pmarm.run` or :func:`pmarm.reproduce` will do, decided and checked before
anything is written: its folders, each folder's scenario and plan (``run.json``: controllers,
trials, label, sub-folders), for a new run or for one resumed (and extended) from its folder.

A plan is the JSON dict saved as ``run.json``: ``controllers``, ``trials`` (None: the
scenario's), ``label`` (what the tables add to each row's controller), ``extras`` (the
sub-folders of a reproduction), ``trials_by`` (a controller's fixed trials: it does not learn)
and ``keep_checkpoints``.
"""

from __future__ import annotations

import importlib.util
import json
import os
from dataclasses import dataclass
from pathlib import Path

from .._defaults import CONTROLLERS, OUT, REPRODUCE_RECORD
from .._io import write_atomic
from ..control import check_name
from ..experiment import SCENARIOS, Scenario
from ..experiment.checkpoint import Checkpoint
from ..experiment.results import file_stem
from ..experiment.tuning import GAINS
from ..report.table import row_label
from . import folders

__all__ = ["Request", "CONTROLLERS", "OUT", "REPRODUCE_RECORD", "CONTACT_TRIALS", "REALISTIC_TRIALS",
           "REALISTIC_CONTROLLERS", "new_sets",
           "resumed_sets", "save_plan", "saved_plan", "row_label", "skipped_extras"]

#: trials of each contact run in ``pmarm reproduce`` (its force loop, not its learning)
CONTACT_TRIALS = 3
#: trials of the ``realistic`` set of ``pmarm reproduce`` (the 21-trial figures are in
#: docs/learning.md, "The real arm, all at once") and the controllers it runs
REALISTIC_TRIALS = 6
REALISTIC_CONTROLLERS = ("ilbc_practical", "ilc_pd", "ilc_norm_optimal")


@dataclass(frozen=True)
class Request:
    """One run as asked, field by field the flags of ``pmarm run`` / ``pmarm reproduce``
    (``command``); None or False: the flag not given. ``scenario`` is a file, a registered
    name (``reproduce`` only) or a :class:`~pmarm.Scenario`; ``resume`` the folder to resume."""
    command: str
    scenario: object = None
    out: str | None = None
    overwrite: bool = False
    controllers: tuple[str, ...] | None = None
    trials: int | None = None
    plant: str | None = None
    actuator: str | None = None
    resume: str | None = None
    engine: str = "auto"
    jobs: int | None = None
    record: str | None = None
    record_every: int | None = None
    keep_checkpoints: bool = False
    no_extras: bool = False


def _scenario_of(req: Request):
    """The scenario of a new run and whether it is a registered one (whose figures need only
    the last trial's series, and whose reproduction adds the extra runs)."""
    given = req.scenario
    if isinstance(given, Scenario):
        return given, False  # a scenario of the caller's, as a file is: it keeps its [record]
    if given is None and req.command == "run":
        raise ValueError("run needs --scenario FILE (or --resume DIR)")
    registered = not given or (req.command == "reproduce" and given in SCENARIOS)
    if not given:
        return Scenario.paper(), registered
    if registered:
        return Scenario.named(given), registered
    if isinstance(given, str) and given in SCENARIOS and not os.path.exists(given):
        return Scenario.named(given), False  # `pmarm run` of a registered one: as its file
    return Scenario.from_toml(given), registered


def new_sets(req: Request, compare_with_paper: bool) -> tuple:
    """The output folder and ``[(folder, scenario, plan)]`` of a new run, checked: the
    controllers, the folder (a folder that can be written, holding no other run)."""
    scenario, registered = _scenario_of(req)
    if req.plant is not None:
        scenario = scenario.replace(plant=req.plant)
    if req.actuator is not None:
        scenario = scenario.replace(actuator=scenario.actuator.replace(kind=req.actuator))
    controllers = list(req.controllers or CONTROLLERS)
    trials = req.trials
    for name in controllers:
        try:
            check_name(name)
        except ValueError as exc:
            raise ValueError(f"--controllers: {exc}") from None
    twice = sorted({c for c in controllers if controllers.count(c) > 1})
    if twice:
        raise ValueError(f"--controllers names {twice[0]!r} twice; give each controller once")
    extras = _reproduction_extras(controllers, trials) if _with_extras(req, compare_with_paper) \
        else []
    plan = {"controllers": controllers, "trials": trials,  # rows say whose gains when the
            "label": "printed gains" if extras else "",       # table mixes given and tuned
            "extras": [e[0] for e in extras]}
    keep = bool(req.keep_checkpoints)
    record = req.record
    if record is None and req.command == "reproduce":  # a registered scenario's figures: the
        record = REPRODUCE_RECORD if registered else None  # last trial; a file keeps its own
    scenario = _with_record(scenario, record, req.record_every)
    extras = [(f, _with_record(sc, record, req.record_every), dict(sub, keep_checkpoints=keep))
              for f, sc, sub in extras]
    plan["keep_checkpoints"] = keep
    out = folders.check_folder(req.out if req.out is not None else OUT, "--out")
    if not req.overwrite:
        folders.refuse_another_run(out, scenario, plan, req.command)
    return out, [(out, scenario, plan)] + [(out / f, sc, sub) for f, sc, sub in extras]


def _with_record(scenario, trials: str | None, every: int | None):
    """``scenario`` keeping what ``--record`` (``trials``) and ``--record-every`` ask."""
    changes = {}
    if trials is not None:
        changes["trials"] = trials
    if every is not None:
        changes["every"] = every
    if not changes:
        return scenario
    try:
        return scenario.replace(record=scenario.record.replace(**changes))
    except ValueError as exc:
        msg = str(exc) if str(exc).startswith("record.") else f"record.{exc}"
        flag = "--record-every" if "every" in msg else "--record"
        raise ValueError(f"{flag}: {msg}") from None


#: the flags a resumed run takes from its folder, in the order the refusal names them
_FROM_THE_FOLDER = ("scenario", "plant", "actuator", "out", "controllers", "overwrite",
                    "no_extras", "record", "record_every")


def resumed_sets(req: Request) -> tuple:
    """The folder and ``[(folder, scenario, plan)]`` of ``--resume DIR`` (with ``--trials N``:
    every plan extended to N trials)."""
    given = [f"--{f.replace('_', '-')}" for f in _FROM_THE_FOLDER
             if getattr(req, f) not in (None, False)]
    if given:
        raise ValueError(f"--resume continues the run saved in its folder (its scenario.toml "
                         f"and run.json); do not pass {given[0]} with it (--trials N extends "
                         f"it to N trials)")
    if not req.resume or not Path(req.resume).is_dir():
        raise ValueError(f"--resume {req.resume!r} is not a folder of pmarm run or reproduce")
    out = Path(req.resume)
    scenario, plan = saved_plan(out)
    sets = [(out, scenario, plan)] + [(out / f, *saved_plan(out / f))
                                      for f in plan.get("extras", [])]

    removed = []  # per controller: finished, its checkpoints removed
    for folder, sc, p in sets:
        for name in p["controllers"]:
            stem = file_stem(name)
            Checkpoint(folder / "checkpoints" / stem, sc.toml(), name).check()  # before writing
            have = folders.trials_done(folder, sc, name)  # also: its results file is one
            finished = (folder / f"{stem}.nc").is_file() and not (
                folder / "checkpoints" / stem / "state.npz").is_file()
            removed.append(finished)
            if req.trials is not None and name not in p.get("trials_by", {}):
                # (a controller with trials_by runs its fixed trials: it does not learn)
                if have > req.trials:
                    raise ValueError(f"--trials {req.trials}: {str(folder)!r} already holds "
                                     f"{have} trials of {name}; --trials with --resume can only "
                                     f"extend a run")
                if have < req.trials and finished:
                    raise ValueError(f"--trials {req.trials}: the run of {name} in "
                                     f"{str(folder)!r} finished and its checkpoints (the "
                                     f"learned memory) were removed, so it cannot be extended; "
                                     f"run it with --keep-checkpoints to extend it later")
        if req.trials is not None:
            p["trials"] = req.trials
        if req.keep_checkpoints:
            p["keep_checkpoints"] = True
    if req.keep_checkpoints and all(removed) and req.trials is None:
        raise ValueError(f"--keep-checkpoints: the run in {str(out)!r} finished and its "
                         f"checkpoints were removed then; there is nothing to keep (a new run "
                         f"with --keep-checkpoints keeps them)")
    return out, sets


def _with_extras(req: Request, compare_with_paper: bool) -> bool:
    """Whether a new run adds the reproduction's extra runs: ``pmarm reproduce`` of the
    paper's scenario, its plant and actuator, without ``--no-extras``."""
    return (compare_with_paper and req.scenario in (None, "paper") and req.plant is None
            and req.actuator is None and not req.no_extras)


def _installed(module: str) -> bool:
    """Whether ``module`` can be imported (without importing it)."""
    return importlib.util.find_spec(module) is not None


#: the extra runs that need a package of their own: folder -> (module, what adds it)
_NEEDS = {"contact_mujoco": ("mujoco", "MuJoCo is not installed; python -m pip install -e "
                                        "'.[mujoco]' adds it")}


def skipped_extras(req: Request, compare_with_paper: bool) -> list[str]:
    """One line per extra run that a new reproduction leaves out because what it needs is
    not installed (``contact_mujoco/`` without MuJoCo), saying why."""
    if req.resume is not None or not _with_extras(req, compare_with_paper):
        return []
    return [f"{folder}/ skipped: {why}" for folder, (module, why) in _NEEDS.items()
            if not _installed(module)]


def _reproduction_extras(controllers, trials) -> list:
    """The runs ``pmarm reproduce`` adds to the paper's: the model-based bound with its default
    gains, the same controllers and the bound with the gains of the equal-effort tuning
    (``paper_tuned``), the ``realistic`` arm (every effect of a real arm at once) for
    ``ilbc_practical`` and the ILC family, and the impedance loop closed on a compliant surface
    (analytic plant; MuJoCo when installed)."""
    tuned = [c for c in controllers if c in GAINS and c != "computed_torque"]
    once = {"computed_torque": 1}
    out = [("bound", Scenario.paper(), {"controllers": ["computed_torque"], "trials": trials,
                                        "trials_by": once, "label": "default gains"}),
           ("tuned", Scenario.paper_tuned(),
            {"controllers": tuned + ["computed_torque"], "trials": trials,
             "trials_by": once, "label": "tuned gains"})]
    out.append(("realistic", Scenario.named("realistic"),
                {"controllers": list(REALISTIC_CONTROLLERS), "trials": trials or REALISTIC_TRIALS,
                 "label": "realistic arm"}))
    contact = {"controllers": ["ilbc_practical"], "trials": trials or CONTACT_TRIALS}
    out.append(("contact", Scenario.contact_analytic(), dict(contact, label="contact, analytic")))
    if _installed(_NEEDS["contact_mujoco"][0]):
        out.append(("contact_mujoco", Scenario.contact_demo(),
                    dict(contact, label="contact, MuJoCo")))
    return out


def save_plan(out, scenario, plan: dict) -> None:
    """Write a folder's ``scenario.toml`` and ``run.json`` (what ``--resume`` reads)."""
    out.mkdir(parents=True, exist_ok=True)
    scenario.to_toml(out / "scenario.toml")
    write_atomic(out / "run.json", json.dumps(plan).encode())


def saved_plan(out):
    """The scenario and plan saved in the folder ``out``."""
    try:
        plan = json.loads((out / "run.json").read_text())
    except (OSError, ValueError):
        raise ValueError(f"--resume: {str(out)!r} holds no resumable run (run.json missing "
                         f"or unreadable)") from None
    return Scenario.from_toml(out / "scenario.toml"), plan
