"""Command line: ``pmarm fk``, ``pmarm ik``, ``pmarm scenario`` and the experiment commands
(``reproduce`` and ``run`` are :func:`pmarm.reproduce` and :func:`pmarm.run`, printed).

Every user error (a ValueError from the library) is printed as one line on stderr and exits
with status 2; a run in which no trial of any controller ended ``ok`` exits with status 3, an
interrupted one with 130; ``--json`` writes machine-readable output on stdout.

The parser needs only the standard library and :mod:`pmarm._defaults`: numpy, numba, scipy and
xarray are imported by the command that runs, so ``--help`` and ``--version`` answer at once.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import signal
import sys
import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ._defaults import BASE_FRAME, BASE_FRAME_DEFINITION, CONTROLLERS, OUT, REGISTERED, REPRODUCE_RECORD

if TYPE_CHECKING:
    import numpy as np

    from .kinematics import Arm

__all__ = ["main"]


def _fmt(values: np.ndarray, digits: int = 6) -> str:
    import numpy as np

    return " ".join(f"{v: .{digits}f}" for v in np.ravel(values))


def _arm(args: argparse.Namespace) -> tuple[Arm, str]:
    """The arm of ``--scenario`` (a file or a registered name), or the paper's; and its name."""
    from .kinematics import Arm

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
    import numpy as np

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


#: the frame of every position and pose ``pmarm fk`` and ``pmarm ik`` read and print
#: (:mod:`pmarm.kinematics.arm`: ``B_0``; :mod:`pmarm.kinematics.pcc`: PMA 1 at ``beta = 0``)
FRAME = (f"the {BASE_FRAME}: {BASE_FRAME_DEFINITION} (the plants hang the arm from the "
         f"SCARA's flange or the fixed base, z along -Y)")


def _cmd_fk(args: argparse.Namespace) -> int:
    import numpy as np

    from .kinematics import pcc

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
            "frame": FRAME,
        }
        _print_json(out)
        return 0
    print(f"pmarm fk -- {_describe_arm(arm, what)}")
    print(f"frame: {FRAME}")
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
    import numpy as np

    arm, what = _arm(args)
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
                     "position_error": float(err), "frame": FRAME})
        return 0
    print(f"pmarm ik -- {_describe_arm(arm, what)}")
    print(f"frame: {FRAME}")
    print(f"lengths (m): {_fmt(lengths)}")
    print(f"tip position (m): {_fmt(T[:3, 3])}   error {err:.2e} m")
    return 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    """``pmarm reproduce`` and ``pmarm run``: :func:`pmarm.reproduce` or :func:`pmarm.run` with
    the flags, the tables on stdout, the progress on stderr; Ctrl-C stops after the current
    trial (twice: at once) and prints how to continue."""
    import time
    from pathlib import Path

    from . import pipeline
    from .pipeline.interrupt import Interrupt

    folder = args.resume if args.resume is not None else args.out if args.out is not None else OUT
    hw = args.command == "hw"
    resume_cmd = pipeline.resume_command(args.command, Path(folder))
    if hw:
        args.command = "hw run"
        resume_cmd = (f"pmarm hw run --device {shlex.quote(args.device)} --resume "
                      f"{shlex.quote(str(folder))}")
    start = None  # the clock starts with the run, at its first line

    def progress(msg: str) -> None:  # one write per line: controllers report side by side
        nonlocal start
        now = time.perf_counter()
        start = now if start is None else start
        sys.stderr.write(f"[{now - start:7.1f} s] {msg}\n")
        sys.stderr.flush()

    flags = {f: getattr(args, f, None) for f in ("controllers", "trials", "plant", "actuator",
                                                 "jobs", "record", "record_every", "overwrite",
                                                 "keep_checkpoints")}
    flags["engine"] = getattr(args, "engine", "auto")
    what = "making the arm safe now" if hw else "stopping after the current trial"
    with Interrupt(args.command, resume_cmd, what=what, at_once=not hw) as interrupt:
        if hw:
            flags.update(device=args.device, pause=args.pause,
                         prompt=None if args.no_prompt or not sys.stdin.isatty()
                         else _asker(interrupt.is_set))
        flags.update(resume=args.resume if args.resume is not None else False,
                     figures=not args.no_figures, progress=progress, stop=interrupt.is_set)
        if args.command == "reproduce":
            result = pipeline.reproduce(args.out, scenario=args.scenario,
                                        extras=not args.no_extras, **flags)
        else:
            result = pipeline.run(args.out, args.scenario, **flags)
    print(result.report)
    if result.interrupted:
        print(f"pmarm {args.command}: interrupted; continue with: {resume_cmd}", file=sys.stderr,
              flush=True)
        return 130
    progress("done")
    if result.statuses and all(s != "ok" for v in result.statuses.values() for s in v):
        print(f"pmarm {args.command}: no trial of any controller ended ok (exit status 3); "
              f"their statuses are in the tables above", file=sys.stderr, flush=True)
        return 3
    return 0


def _asker(stopped):
    """The prompt before each real-time trial after the first: it returns on Enter, or as
    soon as ``stopped()`` (Ctrl-C), and then the trial does not start."""
    import select

    def ask(trial: int, trials: int) -> None:
        sys.stderr.write(f"trial {trial}/{trials}: press Enter when the arm may move (Ctrl-C "
                         f"stops) ")
        sys.stderr.flush()
        while not stopped():
            if select.select([sys.stdin], [], [], 0.1)[0]:
                sys.stdin.readline()
                return

    return ask


def _cmd_serve_arm(args: argparse.Namespace) -> int:
    """``pmarm serve-arm``: a scenario's arm in real time behind a transport, until Ctrl-C."""
    from .experiment import SCENARIOS, Scenario
    from .hardware import serve_arm

    if args.port < 0 or args.port > 65535:
        raise ValueError(f"--port must be 0..65535 (0: a free one), got {args.port}")
    for flag, value in (("--fault-at", args.fault_at), ("--fault-trial", args.fault_trial)):
        if value is not None and args.fault is None:
            raise ValueError(f"{flag} {value} needs --fault (nan or silent)")
    if args.fault_at is None:
        args.fault_at = 0.0
    if not (math.isfinite(args.fault_at) and args.fault_at >= 0):
        raise ValueError(f"--fault-at must be a trial time >= 0 s, got {args.fault_at!r}")
    if args.fault_trial is not None and args.fault_trial < 1:
        raise ValueError(f"--fault-trial must be a trial number >= 1, got {args.fault_trial}")
    scenario = (Scenario.named(args.scenario) if args.scenario in SCENARIOS
                and not os.path.exists(args.scenario) else Scenario.from_toml(args.scenario))
    host = f"[{args.host}]" if ":" in args.host else args.host

    def ready(url: str, how: str) -> None:
        print(f"pmarm serve-arm: the arm of scenario {scenario.name!r} ({scenario.n} channels, "
              f"dt = {scenario.dt:g} s) is at {url}", flush=True)
        print(f"its ticks run under {how}", flush=True)
        print(f"run trials on it with: pmarm hw run --device {url} --scenario "
              f"{shlex.quote(args.scenario)}", flush=True)

    try:
        serve_arm(scenario, f"{args.transport}://{host}:{args.port}",
                  allow_remote=args.allow_remote, fault=args.fault, fault_at=args.fault_at,
                  fault_trial=None if args.fault_trial is None else args.fault_trial - 1,
                  ready=ready)
    except KeyboardInterrupt:
        print("pmarm serve-arm: stopped", file=sys.stderr, flush=True)
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from ._io import write_atomic
    from .control import check_name
    from .experiment import SCENARIOS, Scenario
    from .experiment.results import file_stem, write_netcdf
    from .experiment.settings import apply_settings
    from .experiment.tuning import GAINS, cost_definition, tune
    from .pipeline import folders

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
    out = folders.check_folder(args.out, "--out")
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
    folders.make_folder(out, "--out")
    start = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {msg}", file=sys.stderr, flush=True)

    progress(f"tuning {', '.join(args.controllers)} on scenario {scenario.name!r}: "
             f"{args.budget} runs of {args.trials or scenario.trials} trials each; "
             f"{cost_definition()}")
    results = []
    for name in dict.fromkeys(args.controllers):
        t = tune(scenario, name, budget=args.budget, trials=args.trials, workers=args.workers,
                 gains=args.gains, out=out, progress=progress)
        results.append(t)
        # the history names its scenario: its scales are of that scenario's gains
        write_netcdf(t.history.assign_attrs(scenario=scenario.toml()),
                     out / f"{file_stem(name)}_history.nc")
        progress(f"{name}: cost {t.start_cost:.4g} -> {t.cost:.4g} in {t.runs} runs")
    # tuned.toml: the whole scenario with the tuned gains, those of this run and those the
    # folder's histories hold of the controllers tuned there before
    settings = _tuned_before(out, scenario, {t.controller for t in results})
    for t in results:
        settings.update(t.settings)
    tuned = apply_settings(scenario, settings).replace(name=mine)
    write_atomic(path, tuned.toml().encode())
    lines = [cost_definition(), "",
             "| controller | cost, given gains | cost, tuned | runs | gain scales |",
             "|---|---|---|---|---|"]
    for t in results:
        scales = ", ".join(f"{g} x{10 ** x:.3g}" for g, x in
                           zip(t.gains, t.history.log10_scale.values[
                               int(np.argmin(t.history.cost.values))], strict=True))
        lines.append(f"| {t.controller} | {t.start_cost:.4g} | {t.cost:.4g} | {t.runs} | "
                     f"{scales} |")
    print("\n".join(lines))
    progress(f"wrote {path}: scenario {scenario.name!r} with the tuned gains, every key "
             f"(pmarm run --scenario {path})")
    return 0


def _tuned_before(out, scenario, now: set) -> dict:
    """The tuned gains, as settings of ``scenario``, of every controller whose history
    (``<controller>_history.nc``) ``out`` holds, tuned on the same scenario, except those of
    ``now`` (tuned again). A history of another scenario (its gain scales are of that one's
    gains) is left out, and said."""
    from .experiment.results import read_netcdf
    from .experiment.tuning import best_settings

    settings, text = {}, scenario.toml()
    for p in sorted(out.glob("*_history.nc")):
        history = read_netcdf(p, "tuning history")
        if history.attrs.get("controller") in now:
            continue
        if history.attrs.get("scenario") != text:
            print(f"pmarm tune: {p.name} was tuned on another scenario; its gains are not in "
                  f"tuned.toml", file=sys.stderr)
            continue
        settings.update(best_settings(scenario, history))
    return settings


def _cmd_sweep(args: argparse.Namespace) -> int:
    import shlex
    import time

    from .experiment.sweep import Sweep, SweepInterrupted, check_dask, run_sweep
    from .pipeline import folders
    from .pipeline.interrupt import Interrupt
    from .pipeline.resources import check_sweep_memory

    sweep = Sweep.from_toml(args.spec)
    out = folders.check_folder(args.out, "--out")
    if args.controller is not None:
        sweep = Sweep(sweep.scenario, args.controller, sweep.cases, sweep.trials)
    scheduler = "inprocess" if args.inprocess else args.scheduler
    if scheduler != "inprocess":
        check_dask()  # before anything is written
    check_sweep_memory(sweep, 1 if scheduler == "inprocess" else args.workers)
    n = len(sweep.cases)
    where = ("in this process" if scheduler == "inprocess" else
             f"on {scheduler}" if scheduler else "on an embedded Dask LocalCluster")
    print(f"pmarm sweep: {n} cases x {sweep.trials} trials of {sweep.controller!r} {where}",
          file=sys.stderr, flush=True)
    folders.make_folder(out, "--out")
    again = ["pmarm", "sweep", args.spec, "--out", str(out)]
    for flag in ("controller", "scheduler", "workers", "batch"):
        if getattr(args, flag) is not None:
            again += [f"--{flag}", str(getattr(args, flag))]
    again += [f"--{flag}" for flag in ("processes", "inprocess", "quiet") if getattr(args, flag)]
    again = " ".join(shlex.quote(a) for a in again)
    t0 = time.perf_counter()
    try:
        with Interrupt("sweep", again, newline=not args.quiet,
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
    from .pipeline import folders
    from .report.animation import animate

    ds = folders.load_results(args.results, "RESULTS.nc")
    out = folders.check_folder(args.out, "--out")
    folders.make_folder(out, "--out")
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


def _cmd_report(args: argparse.Namespace) -> int:
    from .report.html import write_report

    print(f"wrote {write_report(args.folder)}")
    return 0


def _cmd_controllers(args: argparse.Namespace) -> int:
    from .experiment import keys

    if args.list:
        sys.stdout.write(keys.controllers_text())
    else:
        from .control.registry import LAWS

        print("\n".join(LAWS))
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
    from .pipeline import folders

    path = folders.check_file(out, "--out", overwrite) if out is not None else None
    text = _named_or_file(name, "--dump").toml()
    if path is None:
        sys.stdout.write(text)
        return
    try:
        write_atomic(path, text.encode())
    except OSError as exc:
        raise ValueError(f"--out {out!r} cannot be written: {exc.strerror}") from None
    print(f"wrote {path}")


#: what Ctrl-C does to ``pmarm run`` and ``pmarm reproduce`` (:mod:`pmarm.pipeline.interrupt`)
CTRL_C = ("Ctrl-C (SIGINT): the first lets every controller finish its current trial, saves the "
          "finished trials (results files, tables, checkpoints) and prints the --resume command "
          "that continues the run (exit status 130); a second stops at once: no results file "
          "is written for the controllers still running, their finished trials stay in the "
          "checkpoints and --resume DIR continues from them. `timeout -s INT` signals the "
          "command and then its process group, which may count as two: `timeout --foreground "
          "-s INT` signals it once.")

#: what Ctrl-C does to ``pmarm hw run`` (:mod:`pmarm.experiment.realtime`)
HW_CTRL_C = ("Ctrl-C (SIGINT): the arm is made safe (the device's safe(): muscles vented) "
             "within a control step, the trial it was running is not kept, the finished trials "
             "are saved (results files, tables, checkpoints) and the --resume command that "
             "continues the run is printed (exit status 130).")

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
    p = _Parser(
        prog="pmarm",
        description="Multisection continuum arms driven by pneumatic muscle actuators.",
        epilog="exit status: 0 done; 2 a bad argument or input (one line on stderr); 3 run or "
               "reproduce finished but no trial of any controller ended ok (every status is "
               "in the tables); 130 interrupted (the finished trials are kept; the line "
               "printed says how to continue)",
    )
    from ._version import __version__

    p.add_argument("--version", action="version", version=f"pmarm {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    json_help = ("machine-readable output on stdout: strict JSON, a value that is not finite "
                 "(the radius of a straight section) is null")
    arm_help = ("scenario TOML (or a registered name) whose arm to use (default: the paper's "
                "two-section arm)")
    frame = f"Positions and poses are in {FRAME}."
    fk = sub.add_parser("fk", help="forward kinematics: 4N PMA lengths -> tip pose",
                        description=f"Forward kinematics: 4N PMA lengths -> tip pose. {frame}")
    fk.add_argument("lengths", nargs="*", type=float, default=None,
                    help="4N PMA lengths in metres, section 1 first (default: the straight "
                         "mid-range arm)")
    fk.add_argument("--scenario", metavar="FILE", default=None, help=arm_help)
    fk.add_argument("--no-limits", action="store_true",
                    help="do not check the lengths against [l_min, l_max]")
    fk.add_argument("--json", action="store_true", help=json_help)
    fk.set_defaults(func=_cmd_fk)

    ik = sub.add_parser("ik", help="inverse kinematics: tip position or pose -> 4N PMA lengths",
                        description=f"Inverse kinematics: tip position or pose -> 4N PMA "
                                    f"lengths. {frame}")
    ik.add_argument("--scenario", metavar="FILE", default=None, help=arm_help)
    g = ik.add_mutually_exclusive_group()
    g.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"))
    g.add_argument("--pose", nargs=16, type=float, metavar="T", help="4x4 pose, row-major")
    ik.add_argument("--initial", nargs="+", type=float, metavar="L",
                    help="4N reference lengths: the solution changes them least (default: the "
                         "straight mid-range arm)")
    ik.add_argument("--json", action="store_true", help=json_help)
    ik.set_defaults(func=_cmd_ik)

    hw = sub.add_parser("hw", help="the arm itself: run trials in real time on a device "
                                   "(docs/hardware.md)")
    hw_sub = hw.add_subparsers(dest="hw_command", metavar="COMMAND", required=True)
    for name, func, helptext, into in (
        ("reproduce", _cmd_experiment, "run the paper's simulation (Sec. 5): results, figures, "
                                       "table", sub),
        ("run", _cmd_experiment, "run a scenario file: results, figures, table", sub),
        ("hw run", _cmd_experiment, "run a scenario's trials in real time on a device (an arm, "
                                    "or pmarm serve-arm): results, figures, table as pmarm run",
         hw_sub),
    ):
        sp = into.add_parser(name.split()[-1], help=helptext,
                             epilog=HW_CTRL_C if name == "hw run" else CTRL_C)
        if name == "hw run":
            sp.add_argument("--device", required=True, metavar="URL",
                            help="the device: udp://HOST:PORT (default transport, holds 1 kHz) "
                                 "or modbus://HOST:PORT (the register map in the scenario's "
                                 "[hardware] table); pmarm serve-arm prints its URL")
            sp.add_argument("--pause", type=float, default=2.0, metavar="S",
                            help="seconds the arm rests vented between two trials, after the "
                                 "learning update (default: 2)")
            sp.add_argument("--no-prompt", action="store_true",
                            help="go on to the next trial without asking (default: on a "
                                 "terminal, press Enter before each trial after the first)")
        sp.add_argument("--scenario", metavar="FILE",
                        help="scenario TOML" + (f" or a registered name ({', '.join(REGISTERED)}); "
                                                "default: paper"
                                                if name == "reproduce" else
                                                f" or a registered name ({', '.join(REGISTERED)}; "
                                                "a file of that name comes first); required "
                                                "unless --resume"))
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
        if name != "hw run":
            sp.add_argument("--plant", choices=["analytic", "mujoco"], default=None,
                            help="plant to run on (default: the scenario's)")
        sp.add_argument("--actuator", choices=["ideal", "pma"], default=None,
                        help="ideal forces, or extensor PMAs fed through lagged chambers "
                             "(docs/actuation.md; default: the scenario's)")
        sp.add_argument("--resume", metavar="DIR", default=None,
                        help="continue an interrupted run (or extend a finished one with "
                             "--trials) from its output folder, with its saved scenario and "
                             "controllers (default: a new run)")
        if name != "hw run":
            sp.add_argument("--engine", choices=["auto", "compiled", "reference"],
                            default="auto",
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
        sp.add_argument("--no-figures", action="store_true",
                        help="write the results and the tables without drawing the figures "
                             "(--resume DIR on the finished run draws them from its files)")
        if name == "reproduce":
            sp.add_argument("--no-extras", action="store_true",
                            help="only the paper's run: without the model-based bound, the "
                                 "tuned gains, the realistic arm and the contact runs (bound/, "
                                 "tuned/, realistic/, contact/, contact_mujoco/)")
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

    sa = sub.add_parser("serve-arm", help="a scenario's arm in real time behind a device "
                                          "transport, to run pmarm hw run against "
                                          "(docs/hardware.md)")
    sa.add_argument("--scenario", required=True, metavar="FILE",
                    help=f"scenario TOML or a registered name ({', '.join(REGISTERED)})")
    sa.add_argument("--port", type=int, default=5600, help="port (0: a free one)")
    sa.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (loopback only unless --allow-remote)")
    sa.add_argument("--transport", choices=["udp", "modbus"], default="udp",
                    help="udp (holds 1 kHz) or modbus (Modbus TCP, the scenario's [hardware] "
                         "register map)")
    sa.add_argument("--allow-remote", action="store_true",
                    help="listen on an address other than loopback: the arm then answers "
                         "whoever reaches it")
    sa.add_argument("--fault", choices=["nan", "silent"], default=None,
                    help="for tests and demos: from --fault-at on, every trial's measurements "
                         "are NaN (nan) or stop coming (silent)")
    sa.add_argument("--fault-at", type=float, default=None, metavar="T",
                    help="trial time (s) of --fault (default: 0)")
    sa.add_argument("--fault-trial", type=int, default=None, metavar="K",
                    help="--fault in trial K (from 1) only (default: in every trial)")
    sa.set_defaults(func=_cmd_serve_arm)

    rp = sub.add_parser("report", help="write DIR/index.html: the results page of a run or "
                                       "reproduce folder (tables, figures, learning curves, "
                                       "a 3D view of the arm, the scenario; no network needed)")
    rp.add_argument("folder", metavar="DIR", help="a folder written by pmarm run or reproduce")
    rp.set_defaults(func=_cmd_report)

    co = sub.add_parser("controllers", help="the registered controllers: their names, or with "
                                            "--list what each is and its settings")
    co.add_argument("--list", action="store_true",
                    help="every controller: what it is, its scenario table, each setting's "
                         "default, unit, allowed values and meaning")
    co.set_defaults(func=_cmd_controllers)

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


class _Interrupted:
    """Ctrl-C while a command starts (it imports numpy, numba, scipy, xarray), before a run's
    own handler (:class:`pmarm.pipeline.interrupt.Interrupt`) takes over: a KeyboardInterrupt,
    as Python raises it, that is remembered, because an extension module interrupted while it
    initialises raises another error instead (scipy's HiGHS: ``ImportError: initialization
    failed``). A SIGINT the shell ignores (a background job) stays ignored."""

    def __init__(self) -> None:
        self.seen = False
        self.previous = None

    def __enter__(self) -> _Interrupted:
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN):
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)

    def _handle(self, signum, frame) -> None:
        self.seen = True
        raise KeyboardInterrupt


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if getattr(args, "lengths", None) == []:
        args.lengths = None
    with _Interrupted() as interrupted:
        try:
            return int(args.func(args) or 0)
        except KeyboardInterrupt:
            pass
        except Exception as exc:
            if not interrupted.seen:  # an error of its own, not one an interrupt caused
                if isinstance(exc, ValueError):
                    print(f"pmarm {args.command}: error: {exc}".replace("\n", " "),
                          file=sys.stderr)
                    return 2
                raise
    print(f"pmarm {args.command}: interrupted", file=sys.stderr)
    return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
