"""Command line: kinematics, the experiment commands, one-line errors with status 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pmarm.cli import main


def test_fk_human_and_json(capsys):
    assert main(["fk"]) == 0
    assert "tip position (m):" in capsys.readouterr().out
    assert main(["fk", "--json", "0.2", "0.21", "0.23", "0.22", "0.215", "0.215", "0.215",
                 "0.215"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["tip_pose"]) == 4 and len(out["sections"]) == 2


def test_fk_and_ik_name_the_arm_and_the_one_frame_they_both_use(capsys):
    assert main(["fk"]) == 0
    fk = capsys.readouterr().out.splitlines()
    assert main(["ik", "--position", "0.05", "0.02", "0.45"]) == 0
    ik = capsys.readouterr().out.splitlines()
    arm = "paper arm (2 sections: d = 0.035 m, [0.165, 0.265] m each, connectors 0.050 m)"
    assert fk[0] == f"pmarm fk -- {arm}" and ik[0] == f"pmarm ik -- {arm}"
    assert fk[1] == ik[1] == ("frame: the arm base frame B0: origin at the centre of section 1's "
                              "base plate, z along the unbent arm, x towards PMA 1 (the plants "
                              "hang the arm from the SCARA's flange or the fixed base, z along "
                              "-Y)")
    for argv in (["fk", "--json"], ["ik", "--position", "0.05", "0.02", "0.45", "--json"]):
        assert main(argv) == 0
        assert json.loads(capsys.readouterr().out)["frame"] == fk[1].removeprefix("frame: ")


def test_ik_json(capsys):
    assert main(["ik", "--position", "0.05", "0.02", "0.45", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["position_error"] < 1e-10 and len(out["lengths"]) == 8


@pytest.mark.parametrize(
    "argv, match",
    [
        (["fk", "1", "2", "3"], "lengths must have shape"),
        (["fk", "0.3", "0.2", "0.2", "0.2", "0.2", "0.2", "0.2", "0.2"], "must lie in"),
        (["ik", "--position", "0", "0", "2"], "unreachable"),
        (["ik"], "ik needs a target"),
        (["run", "--scenario", "/nonexistent.toml"], "cannot be read"),
        (["reproduce", "--controllers", "mpc"], "unknown controller 'mpc'"),
    ],
)
def test_errors_are_one_line_with_status_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [["fk"], ["ik", "--position", "0", "0", "0.4"],
                                  ["run"], ["scenario", "--dump"]])
def test_an_arm_in_millimetres_is_refused_in_one_line_by_every_command_that_takes_it(
        tmp_path, capsys, argv):
    from pmarm.experiment import Scenario

    path = tmp_path / "mm.toml"  # pmarm scenario --dump paper, its lengths written in mm
    path.write_text(Scenario.paper().toml().replace("d = 0.035, l_min = 0.165, l_max = 0.265",
                                                    "d = 35, l_min = 165, l_max = 265"))
    assert "d = 35," in path.read_text()
    argv = [*argv, path] if argv[0] == "scenario" else [*argv, "--scenario", path]
    argv += ["--out", tmp_path / "never"] if argv[0] == "run" else []
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err == (f"pmarm {argv[0]}: error: arm.sections[0] (section 1): d = 35 m: lengths "
                   f"are in metres (d of a PMA section is at most 1 m; 35 mm is 0.035 m)\n")
    assert not (tmp_path / "never").exists()


def test_bad_scenario_in_a_subprocess_has_no_traceback(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[ilbc]\nk1 = -3.0\n")
    proc = subprocess.run([sys.executable, "-m", "pmarm.cli", "run", "--scenario", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "pmarm run: error: ilbc.k1 must be a finite number > 0, got -3.0 1/(m^2 s)"]


def test_run_writes_results_figures_and_table(tmp_path, capsys):
    path = tmp_path / "short.toml"
    path.write_text("T = 0.6\ntrials = 2\n")
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(path), "--out", str(out)]) == 0
    said = capsys.readouterr()
    text = said.out
    assert "max|s1| PMA" in text and "iilsmc" in text
    for name in ("ilbc.nc", "iilsmc.nc", "pd.nc", "scenario.toml", "summary.txt",
                 "fig11_reconstruction.png", "fig13_errors.png", "fig17_comparison.png",
                 "index.html", "summary.csv", "learning.csv", "ilbc_trials.csv", "pd_trials.csv"):
        assert (out / name).is_file(), name
    assert f"wrote the results page {out / 'index.html'}" in said.out + said.err
    # pmarm report writes the page again, from the files alone
    (out / "index.html").unlink()
    assert main(["report", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out / 'index.html'}"
    assert "fig17_comparison.png" in (out / "index.html").read_text()


def test_no_figures_writes_the_results_and_tables_without_a_figure(tmp_path, capsys):
    path = tmp_path / "short.toml"
    path.write_text("T = 0.6\ntrials = 1\n")
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(path), "--controllers", "ilbc", "--no-figures",
                 "--out", str(out)]) == 0
    assert "max|s1| PMA" in capsys.readouterr().out
    assert (out / "ilbc.nc").is_file() and (out / "summary.txt").is_file()
    assert sorted(p.name for p in out.rglob("*.png")) == [] and not (out / "index.html").exists()


def test_a_run_in_which_no_trial_ended_ok_exits_with_status_3(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", "--scenario", "paper", "--trials", "1", "--no-figures"]
    assert main([*argv, "--controllers", "pd", "--out", str(out)]) == 3  # PD diverges
    err = capsys.readouterr().err
    assert "no trial of any controller ended ok (exit status 3)" in err
    assert (out / "pd.nc").is_file()  # its results are kept all the same
    short = tmp_path / "short.toml"
    short.write_text("T = 0.6\ntrials = 1\n")
    assert main(["run", "--scenario", str(short), "--controllers", "pd", "ilbc", "--no-figures",
                 "--out", str(tmp_path / "mixed")]) == 0  # one ok trial is enough


def test_reproduce_on_the_mujoco_plant(tmp_path, capsys):
    pytest.importorskip("mujoco")
    path = tmp_path / "short.toml"
    path.write_text("T = 0.6\ntrials = 1\n")
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(path), "--plant", "mujoco", "--controllers", "ilbc",
                 "--out", str(out)]) == 0
    assert 'plant = "mujoco"' in (out / "scenario.toml").read_text()
    assert "ilbc" in capsys.readouterr().out


def _interrupted_import(monkeypatch, what: str, swallowed: bool) -> None:
    """The next ``from ... import <what>`` meets Ctrl-C: a KeyboardInterrupt, or (``swallowed``)
    the ImportError an extension module raises when Ctrl-C interrupts its initialisation."""
    import builtins
    import signal

    real = builtins.__import__

    def interrupted(name, globals=None, locals=None, fromlist=(), level=0):
        if fromlist and what in fromlist:
            monkeypatch.setattr(builtins, "__import__", real)
            if not swallowed:
                raise KeyboardInterrupt
            try:
                signal.raise_signal(signal.SIGINT)  # the Ctrl-C, as the terminal sends it
            except KeyboardInterrupt:
                raise ImportError("initialization failed") from None
        return real(name, globals, locals, fromlist, level)

    monkeypatch.setattr(builtins, "__import__", interrupted)


@pytest.mark.parametrize("swallowed", [False, True], ids=["KeyboardInterrupt", "ImportError"])
@pytest.mark.parametrize("argv, what", [(["fk"], "Arm"), (["ik", "--position", "0", "0", "0.4"], "Arm"),
                                        (["run", "--scenario", "paper"], "pipeline"),
                                        (["scenario", "--list"], "keys")])
def test_ctrl_c_while_a_command_imports_exits_with_one_line_and_status_130(
        capsys, monkeypatch, argv, what, swallowed):
    import signal

    # Ctrl-C as a terminal delivers it: a job started in the background by a shell without job
    # control (a CI runner's) inherits SIGINT ignored, and a Ctrl-C never reaches it
    outside = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupted_import(monkeypatch, what, swallowed)
        assert main(argv) == 130
        assert capsys.readouterr().err == f"pmarm {argv[0]}: interrupted\n"
        # the handler is the caller's again
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, outside)


def test_a_sigint_the_shell_ignores_stays_ignored(capsys):
    import signal

    outside = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a background job's
    try:
        assert main(["scenario", "--list"]) == 0
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, outside)


@pytest.mark.parametrize("command", ["run", "reproduce"])
def test_run_and_reproduce_help_says_what_one_and_two_ctrl_c_do(capsys, command):
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert ("Ctrl-C (SIGINT): the first lets every controller finish its current trial, saves "
            "the finished trials (results files, tables, checkpoints) and prints the --resume "
            "command that continues the run (exit status 130); a second stops at once: no "
            "results file is written for the controllers still running, their finished trials "
            "stay in the checkpoints and --resume DIR continues from them.") in text
    assert "timeout --foreground -s INT" in text


@pytest.mark.parametrize("argv", [["run", "--actuator", "hydraulic"], ["reproduce", "--plant", "x"],
                                  ["run", "--engine", "fast"], ["fk", "--bogus"], []])
def test_usage_errors_are_one_line_with_status_2(capsys, argv):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error:" in err and "--help" in err


def test_reproduce_adds_the_tuned_gains_the_bound_and_the_closed_force_loop(tmp_path, capsys,
                                                                         monkeypatch):
    """One table: the printed and the tuned gains, the model-based bound, and the contact run's
    force error (the impedance loop closed on the analytic floor; on MuJoCo when installed)."""
    from pmarm.experiment import Scenario

    for name in ("paper", "paper_tuned", "contact_analytic", "contact_demo"):  # 1.5 s trials
        full = getattr(Scenario, name)
        monkeypatch.setattr(Scenario, name, classmethod(
            lambda cls, full=full: full().replace(T=1.5, rho=0.2)))
    out = tmp_path / "out"
    # the table is written from the runs' results, not from the figures (drawn from the saved
    # files and tested in tests/report/ and test_run_writes_results_figures_and_table): the
    # reproduction and its resume skip them
    assert main(["reproduce", "--controllers", "pd", "--trials", "1", "--out", str(out),
                 "--no-figures"]) == 0
    text = capsys.readouterr().out
    table = text[text.index("| controller |"):].split("\n\n")[0].splitlines()
    rows = {line.split(" | ")[0].lstrip("| "): line for line in table[2:]}
    assert {"pd, printed gains", "pd, tuned gains", "computed_torque, tuned gains (model-based)",
            "computed_torque, default gains (model-based)",
            "ilbc_practical, contact, analytic"} <= set(rows)
    assert "RMS |F-F_id| (N)" in table[0]
    force = table[0].split(" | ").index("RMS |F-F_id| (N)")
    # measured (its size after the transient is asserted in tests/experiment/test_contact.py)
    assert 0.0 < float(rows["ilbc_practical, contact, analytic"].split(" | ")[force]) < 2.0
    assert rows["pd, printed gains"].split(" | ")[force] == "-"
    assert rows["pd, printed gains"].endswith("ended early: diverged at t=0.4355 s |")
    assert rows["pd, tuned gains"].endswith("| ok |")
    for folder in ("bound", "tuned", "contact"):
        assert (out / folder / "summary.txt").is_file() and (out / folder / "run.json").is_file()
    assert (out / "tuned" / "computed_torque.nc").is_file()
    assert "contact_analytic" in (out / "contact" / "scenario.toml").read_text()
    # the CSV tables: every row of the reproduction in summary.csv, each folder's beside it,
    # rows named as in the printed table; the results page (from the files) shows each as is
    import pandas as pd

    from pmarm.report.html import write_report
    from tests.report.test_html import assert_tables_are_their_csv

    assert set(pd.read_csv(out / "summary.csv", index_col=0).index) == set(rows)
    assert "pd, tuned gains" in pd.read_csv(out / "tuned" / "summary.csv", index_col=0).index
    n, page = assert_tables_are_their_csv(write_report(out))
    assert {"summary.csv", "learning.csv", "tuned/summary.csv", "tuned/pd_trials.csv",
            "contact/learning.csv"} <= {t["csv"] for t in page.tables.values()}
    # resuming the whole reproduction runs nothing again
    assert main(["reproduce", "--resume", str(out), "--no-figures"]) == 0
    assert capsys.readouterr().err.count("complete in") == len(rows)


def test_tune_defines_its_cost_and_writes_the_whole_scenario_with_the_tuned_gains(tmp_path,
                                                                                  capsys):
    """tuned.toml is the tuned scenario, every key (not the gains over the paper's values):
    `pmarm run --scenario tuned.toml` runs what was tuned; a later tune of another controller
    into the folder keeps the gains tuned there before."""
    from pmarm.experiment import Scenario

    path = tmp_path / "short.toml"
    path.write_text("T = 0.6\nrho = 0.2\ntrials = 1\n")
    short = Scenario.from_toml(path)
    out = tmp_path / "tuning"
    assert main(["tune", "--scenario", str(path), "--controllers", "pd", "--budget", "6",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "| pd |" in printed.out
    defined = [ln for ln in printed.out.splitlines() if ln.startswith("cost (lower is better)")]
    assert defined == [
        "cost (lower is better), of a run's last trial: RMS |s1| on [rho, T] / 1 mm on the PMAs "
        "+ / 1 mrad on the SCARA joints, + 0.1 x the RMS input per channel / 1 N (N m), + 0.001 "
        "x its total variation per channel and second / 1 N/s (N m/s); a run in which some "
        "trial ended early costs more than any run that completes (pmarm.experiment.tuning, "
        "docs/reproduction.md)"]
    assert defined[0] in printed.err  # and beside the costs the progress lines give
    tuned = Scenario.from_toml(out / "tuned.toml")
    assert tuned.T == 0.6 and tuned.rho == 0.2 and tuned.trials == 1  # the tuned scenario's
    assert tuned.pd != short.pd and tuned.ilbc == short.ilbc and tuned.name == "paper_tuned"
    assert tuned.replace(pd=short.pd, name="paper") == short  # it differs in the gains only
    assert (out / "tuned.toml").read_text() == tuned.toml()  # every key
    assert (out / "pd_history.nc").is_file()
    assert main(["tune", "--scenario", str(path), "--controllers", "iilsmc", "--budget", "2",
                 "--out", str(out)]) == 0
    both = Scenario.from_toml(out / "tuned.toml")
    assert both.pd == tuned.pd and both.T == 0.6  # pd: tuned before, from its history
    capsys.readouterr()
    # a history of another scenario: its scales are of that scenario's gains, so left out
    other = tmp_path / "other.toml"
    other.write_text("T = 0.6\nrho = 0.2\ntrials = 1\n[pd]\nD = [1.0, 1.0" + ", 2.0" * 8 + "]\n")
    assert main(["tune", "--scenario", str(other), "--controllers", "iilsmc", "--budget", "2",
                 "--out", str(tmp_path / "tuning2")]) == 0
    (tmp_path / "tuning2" / "pd_history.nc").write_bytes((out / "pd_history.nc").read_bytes())
    assert main(["tune", "--scenario", str(other), "--controllers", "iilsmc", "--budget", "2",
                 "--out", str(tmp_path / "tuning2")]) == 0
    assert "pd_history.nc was tuned on another scenario" in capsys.readouterr().err
    assert Scenario.from_toml(tmp_path / "tuning2" / "tuned.toml").pd == Scenario.from_toml(other).pd
    assert main(["run", "--scenario", str(out / "tuned.toml"), "--controllers", "pd",
                 "--no-figures", "--out", str(tmp_path / "run")]) in (0, 3)  # it runs as it is
    assert Scenario.from_toml(tmp_path / "run" / "scenario.toml") == both
    assert main(["tune", "--controllers", "mpc", "--out", str(out)]) == 2
    assert "--controllers: unknown controller 'mpc'" in capsys.readouterr().err


def test_the_first_run_says_it_is_compiling(tmp_path):
    """A fresh numba cache: the notice, once; a cache that holds the trial loop: none."""
    import os

    code = ("from pmarm.experiment import Scenario, _compiled\n"
            "from pmarm.experiment.trials import make_plant\n"
            "from pmarm.control import make_controller\n"
            "sc = Scenario.paper()\n"
            "args = (make_plant(sc), make_controller('ilbc', sc), sc)\n"
            "print(_compiled.compile_notice(*args)); print(_compiled.compile_notice(*args))\n")
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, timeout=300)
    assert fresh.returncode == 0, fresh.stderr
    first, second = fresh.stdout.strip().splitlines()
    assert first.startswith("compiling the trial loop with numba (first run only") and second == "None"
    # where numba's cache locator puts the trial loop's index under NUMBA_CACHE_DIR (a mirror
    # of the package's path there): an index there means the loop is cached (one numba cannot
    # read counts as written)
    where = subprocess.run([sys.executable, "-c", "from pmarm.experiment import _compiled; "
                            "print(_compiled.trial_loop._cache._cache_file._index_path)"],
                           capture_output=True, text=True,
                           env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, timeout=300)
    index = Path(where.stdout.strip())
    assert tmp_path in index.parents, index
    index.parent.mkdir(parents=True, exist_ok=True)
    index.write_bytes(b"")
    cached = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, timeout=300)
    assert cached.stdout.strip().splitlines() == ["None", "None"]


def test_tune_and_plot_arm_refuse_what_they_cannot_do_on_one_line(tmp_path, capsys):
    out = tmp_path / "tuning"
    out.mkdir()
    (out / "tuned.toml").write_text('name = "paper_1khz_tuned"\n')
    for argv, match in (
            (["tune", "--out", str(out)], "holds the tuned gains of scenario 'paper_1khz'"),
            (["tune", "--budget", "0", "--out", str(out)], "--budget must be >= 1, got 0"),
            (["tune", "--controllers", "no_such_pmarm_module:X", "--out", str(out)],
             "cannot be imported"),
            (["plot-arm", "x.nc", "--out", str(tmp_path / "a.jpg")], "--out must end in .png"),
            (["reproduce", "--resume", str(out), "--no-extras"], "do not pass --no-extras")):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert match in err and len(err.splitlines()) == 1, err
    assert (out / "tuned.toml").read_text() == 'name = "paper_1khz_tuned"\n'


def test_controllers_lists_every_registered_law_with_its_settings(capsys):
    from pmarm.control.registry import LAWS

    assert main(["controllers"]) == 0
    assert capsys.readouterr().out.split() == list(LAWS)
    assert main(["controllers", "--list"]) == 0
    text = capsys.readouterr().out
    for name in LAWS:
        assert f"\n{name}: " in "\n" + text, name
    # a setting with its default, unit, allowed values and meaning; the scenario table named
    assert "  k1 = 10.0 1/(m^2 s)  (> 0) gain of the barrier term" in text
    assert "settings: [practical]" in text and "settings: [ilc_gradient]" in text


def test_report_refuses_a_folder_without_results_on_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds no pmarm results file" in err


def test_every_command_of_the_readme_task_table_is_one_pmarm_takes():
    """The README's "to ... | run" table: each pmarm command in it parses (its subcommand and
    flags exist) and each file it names is in the repository."""
    import shlex

    from pmarm.cli import _parser

    root = Path(__file__).resolve().parents[1]
    text = (root / "README.md").read_text()
    table = text[text.index("| to ... | run |"):].split("\n\n")[0]
    commands = [c for row in table.splitlines()[2:] for c in row.split("`")[1::2]
                if "pmarm " in c and not c.startswith("pip")]
    assert len(commands) >= 9
    for command in commands:
        words = shlex.split(command.split(">")[0])
        words = words[words.index("pmarm") + 1:]
        _parser().parse_args(words)  # exits (SystemExit) on an unknown subcommand or flag
        for w in words:
            if w.startswith("examples/"):
                assert (root / w).is_file(), w
