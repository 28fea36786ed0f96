"""Command line: ``pmarm fk``, ``pmarm ik`` (and the experiment commands).

Every user error (a ValueError from the library) is printed as one line on stderr and exits
with status 2; ``--json`` writes machine-readable output on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from .kinematics import Arm, pcc

__all__ = ["main"]


def _fmt(values: np.ndarray, digits: int = 6) -> str:
    return " ".join(f"{v: .{digits}f}" for v in np.ravel(values))


def _arm(args: argparse.Namespace) -> tuple[Arm, str]:
    """The arm of ``--scenario`` (a file or a registered name), or the paper's; and its name."""
    if args.scenario is None:
        return Arm.paper(), "paper arm"
    from pathlib import Path

    from .experiment import SCENARIOS, Scenario

    if args.scenario in SCENARIOS:
        sc = Scenario.named(args.scenario)
    elif Path(args.scenario).is_file():
        sc = Scenario.from_toml(args.scenario)
    else:
        raise ValueError(f"--scenario {args.scenario!r} is neither a scenario file nor a "
                         f"registered scenario ({', '.join(SCENARIOS)})")
    return sc.arm_model(), f"arm of {args.scenario}"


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
        print(json.dumps(out))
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
        print(json.dumps({"lengths": lengths.tolist(), "tip_pose": T.tolist(),
                          "position_error": float(err)}))
        return 0
    print(f"lengths (m): {_fmt(lengths)}")
    print(f"tip position (m): {_fmt(T[:3, 3])}   error {err:.2e} m")
    return 0


def _experiment(args: argparse.Namespace, compare_with_paper: bool) -> int:
    import time
    from concurrent.futures import ThreadPoolExecutor
    from pathlib import Path

    from ._io import write_atomic
    from .control import check_name
    from .experiment import SCENARIOS, Scenario, load, run_trials, save

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.resume is not None:
        for flag in ("scenario", "plant", "actuator"):
            if getattr(args, flag) is not None:
                raise ValueError(f"--resume continues the run saved in its folder (its "
                                 f"scenario.toml); do not pass --{flag} with it")
        out = Path(args.resume)
        try:
            plan = json.loads((out / "run.json").read_text())
        except (OSError, ValueError):
            raise ValueError(f"--resume: {str(out)!r} holds no resumable run (run.json missing "
                             f"or unreadable)") from None
        scenario = Scenario.from_toml(out / "scenario.toml")
        controllers, trials = plan["controllers"], plan["trials"]
    else:
        if args.scenario is None and args.command == "run":
            raise ValueError("run needs --scenario FILE (or --resume DIR)")
        if not args.scenario:
            scenario = Scenario.paper()
        elif args.command == "reproduce" and args.scenario in SCENARIOS:
            scenario = Scenario.named(args.scenario)
        else:
            scenario = Scenario.from_toml(args.scenario)
        if args.plant is not None:
            scenario = scenario.replace(plant=args.plant)
        if args.actuator is not None:
            scenario = scenario.replace(actuator=scenario.actuator.replace(kind=args.actuator))
        controllers, trials = args.controllers, args.trials
        for name in controllers:
            try:
                check_name(name)
            except ValueError as exc:
                raise ValueError(f"--controllers: {exc}") from None
        twice = sorted({c for c in controllers if controllers.count(c) > 1})
        if twice:
            raise ValueError(f"--controllers names {twice[0]!r} twice; give each controller "
                             f"once")
        if trials is not None and trials < 1:
            raise ValueError(f"--trials must be >= 1, got {trials}")
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        scenario.to_toml(out / "scenario.toml")
        write_atomic(out / "run.json",
                     json.dumps({"controllers": controllers, "trials": trials}).encode())
    start = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {msg}", file=sys.stderr, flush=True)

    progress(f"scenario {scenario.name!r}: T = {scenario.T} s, dt = {scenario.dt} s, "
             f"{trials or scenario.trials} trials, controllers {', '.join(controllers)}")
    for key in scenario.controllers:
        if key not in controllers:  # a typo would otherwise run the class with its defaults
            progress(f"note: the scenario's [controllers.{json.dumps(key)}] names no "
                     f"controller of this run")
    def one(name: str):
        stem = name.replace(":", ".")  # a class of your own, package.module:Class
        final = out / f"{stem}.nc"
        if args.resume is not None and final.is_file():
            progress(f"{name}: complete in {final}")
            return load(final)
        ckpt = out / "checkpoints" / stem
        ds = run_trials(scenario, name, trials=trials, progress=progress, checkpoint=ckpt,
                        resume=args.resume is not None, engine=args.engine)
        save(ds, final)
        for p in ckpt.glob("trial_*.npz"):  # the assembled file holds them now
            p.unlink()
        return ds

    # controllers run side by side: the compiled trial loop releases the GIL, so threads share
    # the cores (one per controller by default: a short run never waits behind a long one)
    jobs = args.jobs or len(controllers)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {name: pool.submit(one, name) for name in controllers}
        from .report.figures import write_all  # matplotlib loads while the trials run
        from .report.table import comparison_table, learning_table, paper_comparison, trial_table

        results = {name: futures[name].result() for name in controllers}
    figs = write_all(results, out)
    progress(f"wrote {len(results)} netCDF files and {len(figs)} figures to {out}/")
    text = [trial_table(name, ds) for name, ds in results.items()]
    text.append("last trial of each controller (samples at psi: all trials)\n"
                + comparison_table(results))
    text.append("learning (the ILC family counts its nominal trials, ilc_gradient its "
                "iterations; docs/ilc.md)\n" + learning_table(results))
    if compare_with_paper:
        text.append(paper_comparison(results))
    report = "\n\n".join(text)
    write_atomic(out / "summary.txt", (report + "\n").encode())
    print(report)
    progress("done")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    return _experiment(args, compare_with_paper=True)


def _cmd_run(args: argparse.Namespace) -> int:
    return _experiment(args, compare_with_paper=False)


def _cmd_sweep(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from .experiment.sweep import Sweep, run_sweep

    sweep = Sweep.from_toml(args.spec)
    if args.controller is not None:
        sweep = Sweep(sweep.scenario, args.controller, sweep.cases, sweep.trials)
    scheduler = "inprocess" if args.inprocess else args.scheduler
    n = len(sweep.cases)
    where = ("in this process" if scheduler == "inprocess" else
             f"on {scheduler}" if scheduler else "on an embedded Dask LocalCluster")
    print(f"pmarm sweep: {n} cases x {sweep.trials} trials of {sweep.controller!r} {where}",
          file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    ds = run_sweep(sweep, scheduler=scheduler, n_workers=args.workers, batch_size=args.batch,
                   processes=args.processes, out=args.out, progress=not args.quiet)
    wall = time.perf_counter() - t0
    total = n * sweep.trials
    ok = int((ds["status"].values == "ok").sum())
    print(f"{total} trials in {wall:.1f} s ({total / wall:.1f} trials/s); {ok} ok, "
          f"{total - ok} ended early; wrote {Path(args.out) / 'sweep.nc'}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from .experiment import load
    from .report.animation import animate

    ds = load(args.results)
    paths = animate(ds, args.out, trial=args.trial, fps=args.fps)
    print(f"wrote {len(paths) - 1} frames and {paths[-1]}")
    return 0


class _Parser(argparse.ArgumentParser):
    """Usage errors as every other error of the CLI: one line, exit status 2 (``--help`` shows
    the usage)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="pmarm",
        description="Multisection continuum arms driven by pneumatic muscle actuators.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    arm_help = ("scenario TOML (or a registered name) whose arm to use (default: the paper's "
                "two-section arm)")
    fk = sub.add_parser("fk", help="forward kinematics: 4N PMA lengths -> tip pose")
    fk.add_argument("lengths", nargs="*", type=float, default=None,
                    help="4N PMA lengths in metres, section 1 first (default: the straight "
                         "mid-range arm)")
    fk.add_argument("--scenario", metavar="FILE", default=None, help=arm_help)
    fk.add_argument("--no-limits", action="store_true",
                    help="do not check the lengths against [l_min, l_max]")
    fk.add_argument("--json", action="store_true", help="machine-readable output")
    fk.set_defaults(func=_cmd_fk)

    ik = sub.add_parser("ik", help="inverse kinematics: tip position or pose -> 4N PMA lengths")
    ik.add_argument("--scenario", metavar="FILE", default=None, help=arm_help)
    g = ik.add_mutually_exclusive_group()
    g.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"))
    g.add_argument("--pose", nargs=16, type=float, metavar="T", help="4x4 pose, row-major")
    ik.add_argument("--initial", nargs="+", type=float, metavar="L",
                    help="4N reference lengths: the solution changes them least")
    ik.add_argument("--json", action="store_true", help="machine-readable output")
    ik.set_defaults(func=_cmd_ik)

    for name, func, helptext in (
        ("reproduce", _cmd_reproduce, "run the paper's simulation (Sec. 5): results, figures, table"),
        ("run", _cmd_run, "run a scenario file: results, figures, table"),
    ):
        sp = sub.add_parser(name, help=helptext)
        sp.add_argument("--scenario", metavar="FILE",
                        help="scenario TOML" + (" or a registered name (paper, paper_1khz, "
                                                "contact); "
                                                "default: paper" if name == "reproduce" else ""))
        sp.add_argument("--out", default="results", metavar="DIR", help="output folder")
        sp.add_argument("--controllers", nargs="+",
                        default=["ilbc", "iilsmc", "pd", "ilbc_practical"], metavar="NAME",
                        help="controllers to run: registered names or package.module:Class of "
                             "your own (default: ilbc iilsmc pd ilbc_practical)")
        sp.add_argument("--trials", type=int, default=None, help="trials (default: scenario's)")
        sp.add_argument("--plant", choices=["analytic", "mujoco"], default=None,
                        help="plant to run on (default: the scenario's)")
        sp.add_argument("--actuator", choices=["ideal", "pma"], default=None,
                        help="ideal forces, or extensor PMAs fed through lagged chambers "
                             "(docs/actuation.md; default: the scenario's)")
        sp.add_argument("--resume", metavar="DIR", default=None,
                        help="continue an interrupted run from its output folder")
        sp.add_argument("--engine", choices=["auto", "compiled", "reference"], default="auto",
                        help="trial loop: compiled where it applies (auto), or the Python "
                             "reference loop")
        sp.add_argument("--jobs", type=int, default=None,
                        help="controllers run side by side (default: all of them)")
        sp.set_defaults(func=func)

    sw = sub.add_parser("sweep", help="run many cases (gains, disturbances, seeds) of a scenario "
                                      "on Dask; one labelled dataset")
    sw.add_argument("spec", metavar="SWEEP.toml", help="sweep file (see pmarm.experiment.sweep)")
    sw.add_argument("--out", default="sweep", metavar="DIR",
                    help="output folder: sweep.nc, and parts/ for resuming (default: sweep)")
    sw.add_argument("--controller", default=None, help="override the file's controller")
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

    an = sub.add_parser("animate", help="render a saved trial to PNG frames and a GIF (MuJoCo)")
    an.add_argument("results", metavar="RESULTS.nc", help="a results file of run/reproduce")
    an.add_argument("--trial", type=int, default=-1, help="trial to render (default: last)")
    an.add_argument("--fps", type=float, default=15.0, help="frames per simulated second")
    an.add_argument("--out", default="animation", metavar="DIR", help="output folder")
    an.set_defaults(func=_cmd_animate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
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
