"""Command line: ``pmarm fk``, ``pmarm ik``, ``pmarm scenario`` (and the experiment commands).

Every user error (a ValueError from the library) is printed as one line on stderr and exits
with status 2; ``--json`` writes machine-readable output on stdout.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence

import numpy as np

from . import _outputs as outputs
from .kinematics import Arm, pcc

__all__ = ["main"]


def _fmt(values: np.ndarray, digits: int = 6) -> str:
    return " ".join(f"{v: .{digits}f}" for v in np.ravel(values))


def _arm(args: argparse.Namespace) -> tuple[Arm, str]:
    """The arm of ``--scenario`` (a file or a registered name), or the paper's; and its name."""
    if args.scenario is None:
        return Arm.paper(), "paper arm"
    return _named_or_file(args.scenario, "--scenario").arm_model(), f"arm of {args.scenario}"


def _named_or_file(value: str, flag: str):
    """The registered scenario ``value``, or the scenario file ``value``; else a one-line
    ValueError naming ``flag`` and the registered names."""
    from pathlib import Path

    from .experiment import SCENARIOS, Scenario

    if value in SCENARIOS:
        return Scenario.named(value)
    if Path(value).is_file():
        return Scenario.from_toml(value)
    raise ValueError(f"{flag} {value!r} is neither a scenario file nor a registered scenario "
                     f"({', '.join(SCENARIOS)})")


def _strict(obj):
    """``obj`` with every float that is not finite (a straight section's radius) as None, so
    that ``--json`` writes strict JSON (``null``, never ``Infinity`` or ``NaN``)."""
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_strict(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def _print_json(obj) -> None:
    print(json.dumps(_strict(obj), allow_nan=False))


def _describe_arm(arm: Arm, what: str) -> str:
    N = arm.n_sections
    geo = ", ".join(f"d = {s.d:.3f} m, [{s.l_min:.3f}, {s.l_max:.3f}] m" for s in arm.sections)
    if len({(s.d, s.l_min, s.l_max) for s in arm.sections}) == 1:
        geo = f"d = {arm.sections[0].d:.3f} m, [{arm.sections[0].l_min:.3f}, " \
              f"{arm.sections[0].l_max:.3f}] m each"
    conn = (", connectors " + " ".join(f"{c:.3f}" for c in arm.connectors) + " m"
            if arm.connectors else "")
    return f"{what} ({N} section{'s' if N > 1 else ''}: {geo}{conn})"


def _cmd_fk(args: argparse.Namespace) -> int:
    arm, what = _arm(args)
    lengths = arm.neutral() if args.lengths is None else np.array(args.lengths, dtype=float)
    lengths = arm.check_lengths(lengths, check_limits=not args.no_limits, name="lengths")
    T = arm.forward(lengths)
    frames = arm.frames(lengths)
    arcs = [pcc.arc_parameters(q) for q in arm.arc(lengths)]
    _, residual = arm.project(lengths)
    if args.json:
        out = {
            "lengths": lengths.tolist(),
            "tip_pose": T.tolist(),
            "frames": frames.tolist(),
            "sections": [{k: float(v) for k, v in a.items()} for a in arcs],
            "manifold_residual": residual.tolist(),
        }
        _print_json(out)
        return 0
    print(f"pmarm fk -- {_describe_arm(arm, what)}")
    print(f"lengths (m):   {_fmt(lengths, 4)}")
    for i, a in enumerate(arcs):
        print(
            f"section {i + 1}: theta = {a['theta']:.6f} rad, phi = {a['phi']:.6f} rad, "
            f"L = {a['L']:.6f} m, off-manifold residual = {residual[i]:.2e} m"
        )
    print(f"tip position (m): {_fmt(T[:3, 3])}")
    print("tip pose:")
    for row in T:
        print("   " + _fmt(row))
    return 0


def _cmd_ik(args: argparse.Namespace) -> int:
    arm, _ = _arm(args)
    if args.pose is not None:
        target = np.array(args.pose, dtype=float).reshape(4, 4)
    elif args.position is not None:
        target = np.array(args.position, dtype=float)
    else:
        raise ValueError("ik needs a target: --position X Y Z or --pose (16 numbers, row-major)")
    initial = (None if args.initial is None
               else arm.check_lengths(np.array(args.initial, dtype=float), name="--initial"))
    lengths = arm.inverse(target, initial=initial)
    T = arm.forward(lengths)
    err = (np.linalg.norm(T[:3, 3] - target[:3, 3]) if target.ndim == 2
           else np.linalg.norm(T[:3, 3] - target))
    if args.json:
        _print_json({"lengths": lengths.tolist(), "tip_pose": T.tolist(),
                     "position_error": float(err)})
        return 0
    print(f"lengths (m): {_fmt(lengths)}")
    print(f"tip position (m): {_fmt(T[:3, 3])}   error {err:.2e} m")
    return 0


def _experiment(args: argparse.Namespace, compare_with_paper: bool) -> int:
    import shlex
    import time

    from ._io import write_atomic

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.trials is not None and args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    if args.resume is not None:
        out, sets = _resumed_sets(args)
    else:
        out, sets = _new_sets(args, compare_with_paper)
    outputs.check_resources(sets, args.jobs)
    if args.resume is None:
        outputs.make_folder(out, "--out")
        if args.overwrite:
            outputs.clear_run(out, sets[0][2]["controllers"])
        for folder, sc, plan in sets:
            _save_plan(folder, sc, plan)
    elif args.trials is not None or args.keep_checkpoints:  # the plans say so from now on
        for folder, _, plan in sets:
            write_atomic(folder / "run.json", json.dumps(plan).encode())
    start = time.perf_counter()

    def progress(msg: str) -> None:  # one write per line: controllers report side by side
        sys.stderr.write(f"[{time.perf_counter() - start:7.1f} s] {msg}\n")
        sys.stderr.flush()

    resume_cmd = f"pmarm {args.command} --resume {shlex.quote(str(out))}"
    from .report.table import comparison_table, learning_table, paper_comparison, trial_table

    text, rows, results = [], {}, {}
    short = False  # a controller or a folder was left unfinished by an interrupt
    with outputs.Interrupt(args.command, resume_cmd) as interrupt:
        for i, (folder, sc, plan) in enumerate(sets):
            if interrupt.is_set():
                short = True
                break
            if i:
                progress(f"{folder.relative_to(out)}: {plan['label']}")
            done = _run_set(args, sc, plan, folder, progress, interrupt.is_set)
            short = short or len(done) < len(plan["controllers"]) or any(
                ds.attrs.get("stopped") for ds in done.values())
            if i == 0:
                results = done
                text = [trial_table(name, ds) for name, ds in done.items()]
            rows.update({_row_label(name, plan): ds for name, ds in done.items()})
    if rows:
        text.append("last trial of each controller (samples at psi: all trials)\n"
                    + comparison_table(rows))
        text.append("learning (the ILC family counts its nominal trials, ilc_gradient its "
                    "iterations; docs/ilc.md)\n" + learning_table(rows))
    if compare_with_paper and results and not short:
        text.append(paper_comparison(results))
    report = "\n\n".join(text)
    if short:
        report += ("\n\n" if report else "") + (
            f"interrupted: the finished trials are kept in {out}/; continue with: {resume_cmd}")
    write_atomic(out / "summary.txt", (report + "\n").encode())
    print(report)
    if short:
        print(f"pmarm {args.command}: interrupted; continue with: {resume_cmd}", file=sys.stderr,
              flush=True)
        return 130
    progress("done")
    return 0


def _new_sets(args: argparse.Namespace, compare_with_paper: bool) -> tuple:
    """The output folder and ``[(folder, scenario, plan)]`` of a new run, checked: the
    controllers, the folder (a folder that can be written, holding no other run)."""

    from .control import check_name
    from .experiment import SCENARIOS, Scenario

    if args.scenario is None and args.command == "run":
        raise ValueError("run needs --scenario FILE (or --resume DIR)")
    registered = not args.scenario or (args.command == "reproduce" and args.scenario in SCENARIOS)
    if not args.scenario:
        scenario = Scenario.paper()
    elif registered:
        scenario = Scenario.named(args.scenario)
    else:
        scenario = Scenario.from_toml(args.scenario)
    if args.plant is not None:
        scenario = scenario.replace(plant=args.plant)
    if args.actuator is not None:
        scenario = scenario.replace(actuator=scenario.actuator.replace(kind=args.actuator))
    controllers = args.controllers or list(CONTROLLERS)
    trials = args.trials
    for name in controllers:
        try:
            check_name(name)
        except ValueError as exc:
            raise ValueError(f"--controllers: {exc}") from None
    twice = sorted({c for c in controllers if controllers.count(c) > 1})
    if twice:
        raise ValueError(f"--controllers names {twice[0]!r} twice; give each controller once")
    extras = (_reproduction_extras(controllers, trials)
              if compare_with_paper and args.scenario in (None, "paper")
              and args.plant is None and args.actuator is None
              and not getattr(args, "no_extras", False)
              else [])
    plan = {"controllers": controllers, "trials": trials,  # rows say whose gains when the
            "label": "printed gains" if extras else "",       # table mixes given and tuned
            "extras": [e[0] for e in extras]}
    keep = bool(args.keep_checkpoints)
    record = args.record
    if record is None and args.command == "reproduce":  # a registered scenario's figures: the
        record = REPRODUCE_RECORD if registered else None  # last trial; a file keeps its own
    scenario = _with_record(scenario, record, args.record_every)
    extras = [(f, _with_record(sc, record, args.record_every), dict(sub, keep_checkpoints=keep))
              for f, sc, sub in extras]
    plan["keep_checkpoints"] = keep
    out = outputs.check_folder(args.out if args.out is not None else OUT, "--out")
    if not args.overwrite:
        outputs.refuse_another_run(out, scenario, plan, args.command)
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


def _resumed_sets(args: argparse.Namespace) -> tuple:
    """The folder and ``[(folder, scenario, plan)]`` of ``--resume DIR`` (with ``--trials N``:
    every plan extended to N trials)."""
    from pathlib import Path

    given = [f"--{f.replace('_', '-')}" for f in ("scenario", "plant", "actuator", "out",
                                                   "controllers", "overwrite", "no_extras",
                                                   "record", "record_every")
             if getattr(args, f, None) not in (None, False)]
    if given:
        raise ValueError(f"--resume continues the run saved in its folder (its scenario.toml "
                         f"and run.json); do not pass {given[0]} with it (--trials N extends "
                         f"it to N trials)")
    if not args.resume or not Path(args.resume).is_dir():
        raise ValueError(f"--resume {args.resume!r} is not a folder of pmarm run or reproduce")
    out = Path(args.resume)
    scenario, plan = _saved_plan(out)
    sets = [(out, scenario, plan)] + [(out / f, *_saved_plan(out / f))
                                      for f in plan.get("extras", [])]
    from .experiment.checkpoint import Checkpoint

    removed = []  # per controller: finished, its checkpoints removed
    for folder, sc, p in sets:
        for name in p["controllers"]:
            stem = name.replace(":", ".")
            Checkpoint(folder / "checkpoints" / stem, sc.toml(), name).check()  # before writing
            have = outputs.trials_done(folder, sc, name)  # also: its results file is one
            finished = (folder / f"{stem}.nc").is_file() and not (
                folder / "checkpoints" / stem / "state.npz").is_file()
            removed.append(finished)
            if args.trials is not None and name not in p.get("trials_by", {}):
                # (a controller with trials_by runs its fixed trials: it does not learn)
                if have > args.trials:
                    raise ValueError(f"--trials {args.trials}: {str(folder)!r} already holds "
                                     f"{have} trials of {name}; --trials with --resume can only "
                                     f"extend a run")
                if have < args.trials and finished:
                    raise ValueError(f"--trials {args.trials}: the run of {name} in "
                                     f"{str(folder)!r} finished and its checkpoints (the "
                                     f"learned memory) were removed, so it cannot be extended; "
                                     f"run it with --keep-checkpoints to extend it later")
        if args.trials is not None:
            p["trials"] = args.trials
        if args.keep_checkpoints:
            p["keep_checkpoints"] = True
    if args.keep_checkpoints and all(removed) and args.trials is None:
        raise ValueError(f"--keep-checkpoints: the run in {str(out)!r} finished and its "
                         f"checkpoints were removed then; there is nothing to keep (a new run "
                         f"with --keep-checkpoints keeps them)")
    return out, sets


#: the controllers of ``pmarm run`` and ``pmarm reproduce`` without ``--controllers``
CONTROLLERS = ("ilbc", "iilsmc", "pd", "ilbc_practical")
#: the output folder without ``--out``
OUT = "results"
#: what ``pmarm reproduce`` keeps of each trial's time series without ``--record``: the last
#: trial's, which the figures draw (the tables count every trial's figures of merit)
REPRODUCE_RECORD = "last"
def _reproduction_extras(controllers, trials) -> list:
    """The runs ``pmarm reproduce`` adds to the paper's: the model-based bound with its default
    gains, the same controllers and the bound with the gains of the equal-effort tuning
    (``paper_tuned``), and the impedance loop closed on a compliant surface (analytic plant;
    MuJoCo when installed)."""
    import importlib.util

    from .experiment import Scenario
    from .experiment.tuning import GAINS

    tuned = [c for c in controllers if c in GAINS and c != "computed_torque"]
    once = {"computed_torque": 1}
    out = [("bound", Scenario.paper(), {"controllers": ["computed_torque"], "trials": trials,
                                        "trials_by": once, "label": "default gains"}),
           ("tuned", Scenario.paper_tuned(),
            {"controllers": tuned + ["computed_torque"], "trials": trials,
             "trials_by": once, "label": "tuned gains"})]
    contact = {"controllers": ["ilbc_practical"], "trials": trials or CONTACT_TRIALS}
    out.append(("contact", Scenario.contact_analytic(), dict(contact, label="contact, analytic")))
    if importlib.util.find_spec("mujoco") is not None:
        out.append(("contact_mujoco", Scenario.contact_demo(),
                    dict(contact, label="contact, MuJoCo")))
    return out


#: trials of each contact run in ``pmarm reproduce`` (its force loop, not its learning)
CONTACT_TRIALS = 3


def _row_label(name: str, plan: dict) -> str:
    return f"{name}, {plan['label']}" if plan.get("label") else name


def _save_plan(out, scenario, plan: dict) -> None:
    from ._io import write_atomic

    out.mkdir(parents=True, exist_ok=True)
    scenario.to_toml(out / "scenario.toml")
    write_atomic(out / "run.json", json.dumps(plan).encode())


def _saved_plan(out):
    from .experiment import Scenario

    try:
        plan = json.loads((out / "run.json").read_text())
    except (OSError, ValueError):
        raise ValueError(f"--resume: {str(out)!r} holds no resumable run (run.json missing "
                         f"or unreadable)") from None
    return Scenario.from_toml(out / "scenario.toml"), plan


def _run_set(args, scenario, plan: dict, out, progress, stop=None) -> dict:
    """Run (or resume) one folder's controllers side by side; write its netCDF files, figures
    and summary; return ``{controller: dataset}``. Once ``stop()`` is true no controller starts
    another trial: the finished ones are saved (and checkpointed, so ``--resume`` continues)."""
    import shutil
    from concurrent.futures import ThreadPoolExecutor

    from ._io import write_atomic
    from .experiment import run_trials, save
    from .experiment.checkpoint import Checkpoint

    controllers, trials = plan["controllers"], plan["trials"]
    by = plan.get("trials_by", {})
    stop = stop or (lambda: False)
    progress(f"scenario {scenario.name!r}: T = {scenario.T} s, dt = {scenario.dt} s, "
             f"{trials or scenario.trials} trials, controllers {', '.join(controllers)}"
             + "".join(f" ({k}: {v} trial{'s' * (v != 1)}, it does not learn)"
                       for k, v in by.items()))
    for key in scenario.controllers:
        if key not in controllers:  # a typo would otherwise run the class with its defaults
            progress(f"note: the scenario's [controllers.{json.dumps(key)}] names no "
                     f"controller of this run")
    resuming = args.resume is not None

    def one(name: str):
        stem = name.replace(":", ".")  # a class of your own, package.module:Class
        final = out / f"{stem}.nc"
        want = by.get(name, trials) or scenario.trials
        if resuming and final.is_file():
            ds = outputs.load_results(final, "--resume")
            if ds.sizes["trial"] >= want:
                progress(f"{name}: complete in {final}")
                return ds
        if stop():
            return None  # interrupted before it started
        ckpt = out / "checkpoints" / stem
        ds = run_trials(scenario, name, trials=want, progress=progress, checkpoint=ckpt,
                        resume=resuming, engine=args.engine, stop=stop)
        save(ds, final)
        if ds.sizes["trial"] == want and plan.get("keep_checkpoints"):
            Checkpoint(ckpt, scenario.toml(), name).compact(final)  # the file holds the trials
        elif ds.sizes["trial"] == want:  # finished: the results file is the record
            shutil.rmtree(ckpt, ignore_errors=True)
        return ds

    # controllers run side by side: the compiled trial loop releases the GIL, so threads share
    # the cores (one per controller by default: a short run never waits behind a long one)
    jobs = args.jobs or len(controllers)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {name: pool.submit(one, name) for name in controllers}
        from .report.figures import write_all  # matplotlib loads while the trials run
        from .report.table import comparison_table, trial_table

        results = {name: futures[name].result() for name in controllers}
    results = {name: ds for name, ds in results.items() if ds is not None}
    try:
        (out / "checkpoints").rmdir()  # once every controller's is removed
    except OSError:
        pass
    if not results:
        return results
    if len(results) < len(controllers) or any(ds.attrs.get("stopped") for ds in
                                               results.values()):
        # interrupted: what is finished is saved; drawing waits for the whole run
        progress(f"wrote {len(results)} netCDF files to {out}/ (the figures follow when the "
                 f"run completes)")
    else:
        figs = write_all(results, out)
        progress(f"wrote {len(results)} netCDF files and {len(figs)} figures to {out}/")
    text = [trial_table(name, ds) for name, ds in results.items()]
    text.append("last trial of each controller (samples at psi: all trials)\n"
                + comparison_table(results))
    write_atomic(out / "summary.txt", ("\n\n".join(text) + "\n").encode())
    return results


def _cmd_reproduce(args: argparse.Namespace) -> int:
    return _experiment(args, compare_with_paper=True)


def _cmd_run(args: argparse.Namespace) -> int:
    return _experiment(args, compare_with_paper=False)


def _cmd_tune(args: argparse.Namespace) -> int:
    import time

    from ._io import write_atomic
    from .control import check_name
    from .experiment import SCENARIOS, Scenario
    from .experiment.results import write_netcdf
    from .experiment.tuning import GAINS, tune, tuned_settings

    for flag, v in (("--budget", args.budget), ("--trials", args.trials),
                    ("--workers", args.workers)):
        if v is not None and v < 1:
            raise ValueError(f"{flag} must be >= 1, got {v}")
    if args.scenario in SCENARIOS:
        scenario = Scenario.named(args.scenario)
    else:
        scenario = Scenario.from_toml(args.scenario)
    for name in args.controllers:
        try:
            check_name(name)
        except ValueError as exc:
            raise ValueError(f"--controllers: {exc}") from None
        if args.gains is None and name not in GAINS:
            raise ValueError(f"--controllers: {name!r} has no default gains to tune; name them "
                             f"with --gains (dotted paths, e.g. controllers.{name}.gain)")
    out = outputs.check_folder(args.out, "--out")
    path = out / "tuned.toml"
    mine = f"{scenario.name}_tuned"
    table = {}
    if path.is_file():  # the folder's tuned gains so far: of this scenario only
        from .experiment.scenario import tomllib

        try:
            table = tomllib.loads(path.read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"--out: {str(path)!r} cannot be read as TOML ({exc}); move it "
                             f"away or choose another --out") from None
        if table.get("name") != mine:
            raise ValueError(f"--out: {str(path)!r} holds the tuned gains of scenario "
                             f"{str(table.get('name'))[:-6]!r}, not {scenario.name!r}; choose "
                             f"another --out")
    outputs.make_folder(out, "--out")
    start = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {msg}", file=sys.stderr, flush=True)

    progress(f"tuning {', '.join(args.controllers)} on scenario {scenario.name!r}: "
             f"{args.budget} runs of {args.trials or scenario.trials} trials each")
    results = []
    for name in dict.fromkeys(args.controllers):
        t = tune(scenario, name, budget=args.budget, trials=args.trials, workers=args.workers,
                 gains=args.gains, out=out, progress=progress)
        results.append(t)
        write_netcdf(t.history, out / f"{name.replace(':', '.')}_history.nc")
        progress(f"{name}: cost {t.start_cost:.4g} -> {t.cost:.4g} in {t.runs} runs")
    # tuned.toml: the tuned gains as a partial scenario (merged with what the folder holds)
    import tomli_w

    table["name"] = mine
    for head, values in tuned_settings(results).items():
        table.setdefault(head, {}).update(values)
    write_atomic(path, tomli_w.dumps(table).encode())
    lines = ["| controller | cost, given gains | cost, tuned | runs | gain scales |",
             "|---|---|---|---|---|"]
    for t in results:
        scales = ", ".join(f"{g} x{10 ** x:.3g}" for g, x in
                           zip(t.gains, t.history.log10_scale.values[
                               int(np.argmin(t.history.cost.values))], strict=True))
        lines.append(f"| {t.controller} | {t.start_cost:.4g} | {t.cost:.4g} | {t.runs} | "
                     f"{scales} |")
    print("\n".join(lines))
    progress(f"wrote {path} (the tuned gains: pmarm run --scenario with them merged in)")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    import shlex
    import time

    from .experiment.sweep import Sweep, SweepInterrupted, run_sweep

    sweep = Sweep.from_toml(args.spec)
    out = outputs.check_folder(args.out, "--out")
    if args.controller is not None:
        sweep = Sweep(sweep.scenario, args.controller, sweep.cases, sweep.trials)
    scheduler = "inprocess" if args.inprocess else args.scheduler
    outputs.check_sweep_memory(sweep, 1 if scheduler == "inprocess" else args.workers)
    n = len(sweep.cases)
    where = ("in this process" if scheduler == "inprocess" else
             f"on {scheduler}" if scheduler else "on an embedded Dask LocalCluster")
    print(f"pmarm sweep: {n} cases x {sweep.trials} trials of {sweep.controller!r} {where}",
          file=sys.stderr, flush=True)
    outputs.make_folder(out, "--out")
    again = ["pmarm", "sweep", args.spec, "--out", str(out)]
    for flag in ("controller", "scheduler", "workers", "batch"):
        if getattr(args, flag) is not None:
            again += [f"--{flag}", str(getattr(args, flag))]
    again += [f"--{flag}" for flag in ("processes", "inprocess", "quiet") if getattr(args, flag)]
    again = " ".join(shlex.quote(a) for a in again)
    t0 = time.perf_counter()
    try:
        with outputs.Interrupt("sweep", again, newline=not args.quiet,
                        what="stopping after the batches running now") as interrupt:
            ds = run_sweep(sweep, scheduler=scheduler, n_workers=args.workers,
                           batch_size=args.batch, processes=args.processes, out=out,
                           progress=not args.quiet, stop=interrupt.is_set)
    except SweepInterrupted as exc:
        print(f"pmarm sweep: interrupted after {exc.done} of {exc.total} trials; the finished "
              f"ones are kept in {out}/parts/; continue with: {again}", file=sys.stderr,
              flush=True)
        return 130
    wall = time.perf_counter() - t0
    total = n * sweep.trials
    ran, resumed = ds.attrs["this_run"]["trials"], ds.attrs["this_run"]["resumed"]
    ok = int((ds["status"].values == "ok").sum())
    rate = f"{ran} trials in {wall:.1f} s ({ran / wall:.1f} trials/s)"
    if resumed:
        rate += f", {resumed} resumed from {out}/parts/"
    print(f"{rate}; {ok} of {total} ok, {total - ok} ended early; wrote {out / 'sweep.nc'}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from .report.animation import animate

    ds = outputs.load_results(args.results, "RESULTS.nc")
    out = outputs.check_folder(args.out, "--out")
    outputs.make_folder(out, "--out")
    paths = animate(ds, out, trial=args.trial, fps=args.fps)
    print(f"wrote {len(paths) - 1} frames and {paths[-1]}")
    return 0


def _cmd_plot_arm(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ._io import write_atomic
    from .experiment import load
    from .report.arm_view import animate_arm, plot_arm

    out = Path(args.out)
    if out.suffix.lower() not in (".png", ".gif"):
        raise ValueError(f"--out must end in .png (a picture) or .gif (an animation), got "
                         f"{str(out)!r}")
    ds = load(args.results)
    if out.suffix.lower() == ".gif":
        animate_arm(ds, out, trial=args.trial, fps=args.fps)
    else:
        import io

        buf = io.BytesIO()
        plot_arm(ds, trial=args.trial, times=args.times).savefig(buf, format="png", dpi=110)
        write_atomic(out, buf.getvalue())
    print(f"wrote {out}")
    return 0


def _cmd_scenario(args: argparse.Namespace) -> int:
    from .experiment import keys

    if args.out is None and args.overwrite:
        raise ValueError("--overwrite replaces the file of --out FILE; give --out with it")
    if args.out is not None and args.dump is None:
        raise ValueError("--out FILE writes the scenario of --dump; give --dump [NAME] with it")
    if args.list:
        width = max(map(len, keys.SCENARIOS))
        for name in keys.SCENARIOS:
            print(f"{name:<{width}}  {keys.summary(name, markdown=False)}")
    elif args.reference:
        sys.stdout.write(keys.reference_markdown())
    else:
        _dump(args.dump, args.out, args.overwrite)
    return 0


def _dump(name: str, out: str | None, overwrite: bool) -> None:
    """Write the registered scenario ``name`` (or the scenario file ``name``, completed with
    every key) as TOML: to stdout, or atomically to the file ``out``."""
    from ._io import write_atomic

    path = outputs.check_file(out, "--out", overwrite) if out is not None else None
    text = _named_or_file(name, "--dump").toml()
    if path is None:
        sys.stdout.write(text)
        return
    try:
        write_atomic(path, text.encode())
    except OSError as exc:
        raise ValueError(f"--out {out!r} cannot be written: {exc.strerror}") from None
    print(f"wrote {path}")


class _Formatter(argparse.HelpFormatter):
    """Help that shows every default: ``(default: ...)`` is added where the text does not give
    it already."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" in text or action.default in (None, False, argparse.SUPPRESS)
                or action.option_strings == [] and action.nargs not in ("?", "*")):
            return text
        value = (" ".join(map(str, action.default)) if isinstance(action.default, list | tuple)
                 else str(action.default))
        return f"{text} (default: {value.replace('%', '%%')})"


class _Parser(argparse.ArgumentParser):
    """Usage errors as every other error of the CLI: one line, exit status 2 (``--help`` shows
    the usage); help that shows every default."""

    def __init__(self, *a, **kw):
        kw.setdefault("formatter_class", _Formatter)
        super().__init__(*a, **kw)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    from .experiment.scenario import SCENARIOS

    p = _Parser(
        prog="pmarm",
        description="Multisection continuum arms driven by pneumatic muscle actuators.",
    )
    from ._version import __version__

    p.add_argument("--version", action="version", version=f"pmarm {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    json_help = ("machine-readable output on stdout: strict JSON, a value that is not finite "
                 "(the radius of a straight section) is null")
    arm_help = ("scenario TOML (or a registered name) whose arm to use (default: the paper's "
                "two-section arm)")
    fk = sub.add_parser("fk", help="forward kinematics: 4N PMA lengths -> tip pose")
    fk.add_argument("lengths", nargs="*", type=float, default=None,
                    help="4N PMA lengths in metres, section 1 first (default: the straight "
                         "mid-range arm)")
    fk.add_argument("--scenario", metavar="FILE", default=None, help=arm_help)
    fk.add_argument("--no-limits", action="store_true",
                    help="do not check the lengths against [l_min, l_max]")
    fk.add_argument("--json", action="store_true", help=json_help)
    fk.set_defaults(func=_cmd_fk)

    ik = sub.add_parser("ik", help="inverse kinematics: tip position or pose -> 4N PMA lengths")
    ik.add_argument("--scenario", metavar="FILE", default=None, help=arm_help)
    g = ik.add_mutually_exclusive_group()
    g.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"))
    g.add_argument("--pose", nargs=16, type=float, metavar="T", help="4x4 pose, row-major")
    ik.add_argument("--initial", nargs="+", type=float, metavar="L",
                    help="4N reference lengths: the solution changes them least (default: the "
                         "straight mid-range arm)")
    ik.add_argument("--json", action="store_true", help=json_help)
    ik.set_defaults(func=_cmd_ik)

    for name, func, helptext in (
        ("reproduce", _cmd_reproduce, "run the paper's simulation (Sec. 5): results, figures, table"),
        ("run", _cmd_run, "run a scenario file: results, figures, table"),
    ):
        sp = sub.add_parser(name, help=helptext)
        sp.add_argument("--scenario", metavar="FILE",
                        help="scenario TOML" + (f" or a registered name ({', '.join(SCENARIOS)}); "
                                                "default: paper"
                                                if name == "reproduce" else
                                                " (required unless --resume)"))
        sp.add_argument("--out", default=None, metavar="DIR",
                        help=f"output folder (default: {OUT}); one that holds another run (of "
                             f"another scenario, other controllers or trials) is refused "
                             f"unless --overwrite; the same run again is fine once it has "
                             f"finished (an unfinished one: --resume)")
        sp.add_argument("--overwrite", action="store_true",
                        help="replace the run saved in --out (its results, checkpoints, "
                             "figures, tables; nothing else in the folder)")
        sp.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                        help="controllers to run: registered names or package.module:Class of "
                             f"your own (default: {' '.join(CONTROLLERS)})")
        sp.add_argument("--trials", type=int, default=None,
                        help="trials (default: the scenario's); with --resume, extend the run "
                             "to this many trials")
        sp.add_argument("--plant", choices=["analytic", "mujoco"], default=None,
                        help="plant to run on (default: the scenario's)")
        sp.add_argument("--actuator", choices=["ideal", "pma"], default=None,
                        help="ideal forces, or extensor PMAs fed through lagged chambers "
                             "(docs/actuation.md; default: the scenario's)")
        sp.add_argument("--resume", metavar="DIR", default=None,
                        help="continue an interrupted run (or extend a finished one with "
                             "--trials) from its output folder, with its saved scenario and "
                             "controllers (default: a new run)")
        sp.add_argument("--engine", choices=["auto", "compiled", "reference"], default="auto",
                        help="trial loop: compiled where it applies (auto), or the Python "
                             "reference loop (default: auto)")
        sp.add_argument("--jobs", type=int, default=None,
                        help="controllers run side by side (default: all of them)")
        sp.add_argument("--record", choices=["all", "first_last", "last"], default=None,
                        help="trials whose time series the results files keep; every trial "
                             "keeps its status and figures of merit, computed at the control "
                             "rate (default: "
                             + (f"{REPRODUCE_RECORD} for a registered scenario, what the figures "
                                f"draw; a scenario file's own [record] trials"
                                if name == "reproduce" else "the scenario's [record] trials")
                             + ")")
        sp.add_argument("--record-every", type=int, default=None, metavar="K",
                        help="keep every K-th control sample of the time series (default: the "
                             "scenario's [record] every, 1 = all)")
        sp.add_argument("--keep-checkpoints", action="store_true",
                        help="keep each controller's checkpoint (its learned memory) after the "
                             "run finishes, so that --resume DIR --trials N can extend it "
                             "(default: removed; an interrupted run always keeps them)")
        if name == "reproduce":
            sp.add_argument("--no-extras", action="store_true",
                            help="only the paper's run: without the model-based bound, the "
                                 "tuned gains and the contact runs (bound/, tuned/, contact/, "
                                 "contact_mujoco/)")
        sp.set_defaults(func=func)

    tu = sub.add_parser("tune", help="tune controllers' gains with equal effort (compass search, "
                                     "one cost, one budget; pmarm.experiment.tuning)")
    tu.add_argument("--scenario", metavar="FILE", default="paper",
                    help="scenario TOML or a registered name (default: paper)")
    tu.add_argument("--controllers", nargs="+", metavar="NAME",
                    default=["ilbc", "iilsmc", "pd", "ilbc_practical"],
                    help="controllers to tune (default: ilbc iilsmc pd ilbc_practical)")
    tu.add_argument("--budget", type=int, default=40, help="runs per controller (default: 40)")
    tu.add_argument("--gains", nargs="+", default=None, metavar="PATH",
                    help="dotted paths of the gains to tune, e.g. ilbc.k1 (default: each "
                         "registered controller's, pmarm.experiment.tuning.GAINS)")
    tu.add_argument("--trials", type=int, default=None,
                    help="trials per run (default: the scenario's)")
    tu.add_argument("--workers", type=int, default=None,
                    help="runs side by side (default: one per core)")
    tu.add_argument("--out", default="tuning", metavar="DIR",
                    help="output folder: tuned.toml, each controller's history; a rerun "
                         "resumes from it (default: tuning)")
    tu.set_defaults(func=_cmd_tune)

    sw = sub.add_parser("sweep", help="run many cases (gains, disturbances, seeds) of a scenario "
                                      "on Dask; one labelled dataset")
    sw.add_argument("spec", metavar="SWEEP.toml", help="sweep file (see pmarm.experiment.sweep)")
    sw.add_argument("--out", default="sweep", metavar="DIR",
                    help="output folder: sweep.nc, and parts/ for resuming (default: sweep)")
    sw.add_argument("--controller", default=None,
                    help="override the file's controller (default: the file's)")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask scheduler, e.g. tcp://host:8786 (default: an embedded "
                         "LocalCluster)")
    sw.add_argument("--workers", type=int, default=None,
                    help="LocalCluster workers (default: one per core)")
    sw.add_argument("--processes", action="store_true",
                    help="LocalCluster worker processes instead of threads")
    sw.add_argument("--batch", type=int, default=None, help="cases per task (default: auto)")
    sw.add_argument("--inprocess", action="store_true", help="run here, without Dask")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    sc = sub.add_parser("scenario", help="a registered scenario as a TOML file, the list of "
                                         "them, or the reference of every key (docs/scenario.md)")
    what = sc.add_mutually_exclusive_group(required=True)
    what.add_argument("--dump", nargs="?", const="paper", default=None, metavar="NAME",
                      help="write the registered scenario NAME as TOML, every key with its "
                           "value, to stdout (default NAME: paper); a scenario file as NAME is "
                           "completed the same way")
    what.add_argument("--list", action="store_true",
                      help="list the registered scenarios, one line each")
    what.add_argument("--reference", action="store_true",
                      help="print the reference of every key (Markdown: key, default, unit, "
                           "allowed, meaning), as docs/scenario.md holds it")
    sc.add_argument("--out", default=None, metavar="FILE",
                    help="with --dump: write FILE (atomically) instead of stdout; an existing "
                         "FILE is refused unless --overwrite")
    sc.add_argument("--overwrite", action="store_true", help="with --out: replace FILE")
    sc.set_defaults(func=_cmd_scenario)

    pa = sub.add_parser("plot-arm", help="draw a saved trial's backbone in 3D (PNG) or animate "
                                         "it (GIF), measured beside the reference; no MuJoCo")
    pa.add_argument("results", metavar="RESULTS.nc", help="a results file of run/reproduce")
    pa.add_argument("--trial", type=int, default=None,
                    help="trial number, from 1 as in the tables (default: the last)")
    pa.add_argument("--times", nargs="+", type=float, default=None, metavar="T",
                    help="times to draw, s (default: five over the trial; PNG only)")
    pa.add_argument("--fps", type=float, default=15.0, help="GIF frames per simulated second")
    pa.add_argument("--out", default="arm.png", metavar="FILE",
                    help="FILE.png (a picture) or FILE.gif (an animation) (default: arm.png)")
    pa.set_defaults(func=_cmd_plot_arm)

    an = sub.add_parser("animate", help="render a saved trial to PNG frames and a GIF (MuJoCo)")
    an.add_argument("results", metavar="RESULTS.nc", help="a results file of run/reproduce")
    an.add_argument("--trial", type=int, default=None,
                    help="trial number to render, from 1 as in the tables (default: the last)")
    an.add_argument("--fps", type=float, default=15.0, help="frames per simulated second")
    an.add_argument("--out", default="animation", metavar="DIR", help="output folder")
    an.set_defaults(func=_cmd_animate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    try:
        status = _main(argv)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except BrokenPipeError:
        # the reader went away (``pmarm fk | head``): stop quietly, as the Python docs advise
        # (https://docs.python.org/3/library/signal.html#note-on-sigpipe)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if getattr(args, "lengths", None) == []:
        args.lengths = None
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"pmarm {args.command}: error: {exc}".replace("\n", " "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pmarm {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
