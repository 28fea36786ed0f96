"""The run pipeline from Python: pmarm.reproduce / pmarm.run write what the commands write,
return it, print nothing; a stopped run resumes bit-identically, a kept one extends; bad
arguments are one-line ValueErrors naming the flag, before anything is written.

Trials of 0.6 s (1200 control steps at the paper's dt): long enough for the learning to change
the second trial, short enough for the module to run in seconds."""

import signal
import threading

import pytest

import pmarm
from pmarm import pipeline
from pmarm.cli import main

_SHORT = "T = 0.6\ntrials = 1\n"


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(_SHORT)
    return path


@pytest.fixture(scope="module")
def whole(tmp_path_factory, short):
    """ilbc, three trials at once: what a stopped and resumed or an extended run must equal."""
    out = tmp_path_factory.mktemp("whole")
    result = pmarm.run(out, short, controllers=["ilbc"], trials=3, figures=False)
    assert result.statuses == {"ilbc": ("ok", "ok", "ok")}
    return out / "ilbc.nc"


def test_the_package_exports_the_pipeline():
    assert pmarm.reproduce is pipeline.reproduce and pmarm.run is pipeline.run
    assert {"reproduce", "run", "RunResult"} <= set(pmarm.__all__)


def test_reproduce_returns_its_files_and_the_table_the_command_prints(tmp_path, short, capsys,
                                                                       monkeypatch):
    out = tmp_path / "py"
    result = pmarm.reproduce(out, scenario=short, controllers=["ilbc", "pd"], trials=2,
                             extras=False)
    assert capsys.readouterr() == ("", "")  # no progress asked, none printed
    assert not result.interrupted and result.out == out
    assert set(result.paths) == {"ilbc", "pd"} == set(result.datasets)
    for label, path in result.paths.items():
        assert path == out / f"{label}.nc" and path.is_file()
        assert result.datasets[label].sizes["trial"] == 2
    assert result.statuses["ilbc"] == ("ok", "ok")
    assert result.statuses["pd"][0].startswith("diverged at t=")
    names = {p.name for p in result.figures}
    assert {"fig11_reconstruction.png", "fig17_comparison.png", "learning_curve.png"} <= names
    assert all(p.parent == out and p.is_file() for p in result.figures)
    assert result.summary == out / "summary.txt"
    assert result.summary.read_text() == result.report + "\n"
    assert "paper's claim" in result.report and "| ilbc |" in result.report
    table = result.table()
    assert list(table.index) == ["ilbc", "pd"]
    assert table.loc["ilbc", "rms_s1_pma"] == float(
        result.metrics()["ilbc"]["rms_s1_pma"].isel(trial=-1))
    # the command, with the same flags, prints that report and writes the same results
    monkeypatch.setattr("pmarm.report.figures.write_all", lambda results, out: [])
    cli = tmp_path / "cli"
    assert main(["reproduce", "--scenario", str(short), "--controllers", "ilbc", "pd",
                 "--trials", "2", "--no-extras", "--out", str(cli)]) == 0
    assert capsys.readouterr().out == result.report + "\n"
    for name in ("ilbc.nc", "pd.nc", "run.json", "scenario.toml"):
        assert (cli / name).read_bytes() == (out / name).read_bytes(), name


def test_progress_goes_to_the_callback(tmp_path):
    lines = []
    pmarm.run(tmp_path, pmarm.Scenario.paper().replace(T=0.6, trials=1), controllers=["pd"],
              figures=False, progress=lines.append)
    assert lines[0].startswith("scenario 'paper': T = 0.6 s")
    assert any(ln.startswith("pd: trial 1/1: diverged") for ln in lines)
    assert lines[-1] == f"wrote 1 netCDF files to {tmp_path}/"


def test_each_trial_s_progress_line_gives_the_time_elapsed_and_an_estimate_of_what_is_left(
        tmp_path, monkeypatch):
    """The first trial (which may compile) takes 30 s of a fake clock, the others 2 s each:
    once a second trial has run the estimate is at their rate; the last says no more."""
    from pmarm.experiment import trials

    ticks = iter([0.0, 30.0, 32.0, 34.0, 36.0])
    monkeypatch.setattr(trials, "_clock", lambda: next(ticks))
    lines = []
    pmarm.run(tmp_path, pmarm.Scenario.paper().replace(T=0.6, trials=4),
              controllers=["ilbc"], figures=False, progress=lines.append)
    assert [ln for ln in lines if ": trial " in ln] == [
        "ilbc: trial 1/4: ok (30.0 s elapsed, about 1.5 min left)",  # 3 x 30 s: the first's rate
        "ilbc: trial 2/4: ok (32.0 s elapsed, about 4.0 s left)",
        "ilbc: trial 3/4: ok (34.0 s elapsed, about 2.0 s left)",
        "ilbc: trial 4/4: ok (36.0 s elapsed)"]
    assert [trials._duration(t) for t in (59.0, 599.0, 1500.0, 5400.0)] == [
        "59.0 s", "10.0 min", "25 min", "1.5 h"]


def test_a_stopped_run_resumes_bit_identically(tmp_path, short, whole):
    lines = []
    result = pmarm.run(tmp_path, short, controllers=["ilbc"], trials=3, figures=False,
                       progress=lines.append, stop=lambda: any("trial 1/3" in ln for ln in lines))
    assert result.interrupted and result.statuses == {"ilbc": ("ok",)}
    assert f"continue with: pmarm run --resume {tmp_path}" in result.report
    again = pmarm.run(tmp_path, resume=True, figures=False)
    assert not again.interrupted and again.statuses == {"ilbc": ("ok", "ok", "ok")}
    assert (tmp_path / "ilbc.nc").read_bytes() == whole.read_bytes()


def test_ctrl_c_stops_after_the_current_trial_and_keeps_it(tmp_path, short, whole):
    """A KeyboardInterrupt in the calling thread (as Ctrl-C raises it) while trials run: the
    running trial finishes, what finished is saved, the interrupt is raised again."""
    sent = []

    def progress(line):
        if "trial 1/3" in line and not sent:
            sent.append(line)
            # Ctrl-C, to the main thread, which a terminal's SIGINT reaches (sent to the
            # process from this worker thread, the kernel may hand it to the worker, and the
            # main thread then sees it only once every trial has ended)
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)

    # Python's own Ctrl-C (a KeyboardInterrupt), whatever handler an earlier test or library
    # of this process left installed
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            pmarm.run(tmp_path, short, controllers=["ilbc"], trials=3, figures=False,
                      progress=progress)
    finally:
        signal.signal(signal.SIGINT, previous)
    kept = pmarm.load(tmp_path / "ilbc.nc").sizes["trial"]
    assert 1 <= kept < 3
    pmarm.run(resume=tmp_path, figures=False)  # the folder given as resume
    assert (tmp_path / "ilbc.nc").read_bytes() == whole.read_bytes()


def test_a_kept_run_extends_bit_identically(tmp_path, short, whole):
    first = pmarm.run(tmp_path, short, controllers=["ilbc"], keep_checkpoints=True,
                      figures=False)
    assert first.statuses == {"ilbc": ("ok",)}
    more = pmarm.run(tmp_path, resume=True, trials=3, figures=False)
    assert more.datasets["ilbc"].sizes["trial"] == 3
    assert (tmp_path / "ilbc.nc").read_bytes() == whole.read_bytes()
    with pytest.raises(ValueError, match="already holds 3 trials of ilbc; --trials with "
                                         "--resume can only extend"):
        pmarm.run(tmp_path, resume=True, trials=2)


@pytest.mark.parametrize("kwargs, match", [
    ({"jobs": 0}, "--jobs must be >= 1, got 0"),
    ({"trials": 2.5}, "--trials must be a whole number >= 1, got 2.5"),
    ({"trials": 0}, "--trials must be >= 1, got 0"),
    ({"controllers": "ilbc"}, "--controllers must be a list of controller names, got 'ilbc'"),
    ({"controllers": []}, "--controllers names no controller"),
    ({"controllers": ["mpc"]}, "--controllers: unknown controller 'mpc'"),
    ({"controllers": ["pd", "pd"]}, "--controllers names 'pd' twice"),
    ({"plant": "x"}, "--plant must be one of 'analytic', 'mujoco', got 'x'"),
    ({"actuator": "hydraulic"}, "--actuator must be one of 'ideal', 'pma', got 'hydraulic'"),
    ({"engine": "fast"}, "--engine must be one of 'auto', 'compiled', 'reference'"),
    ({"record": "some"}, "--record must be one of 'all', 'first_last', 'last'"),
    ({"record_every": 7}, "--record-every: record.every must divide the trial's 1200 control"),
    ({"scenario": 3}, "--scenario must be a scenario file, a registered name or a pmarm."),
    ({"scenario": "no_such_file.toml"}, "cannot be read"),
    ({"resume": 5}, "--resume must be True, False or the folder of the run, got 5"),
    ({"resume": True, "controllers": ["pd"]}, "do not pass --controllers with it"),
    ({"resume": True, "extras": False}, "do not pass --no-extras with it"),
    ({"resume": True}, "is not a folder of pmarm run or reproduce"),
    ({"progress": 3}, "progress must be a callable or None, got 3"),
    ({"stop": True}, "stop must be a callable or None, got True"),
])
def test_bad_arguments_are_value_errors_naming_the_flag(tmp_path, short, kwargs, match):
    kwargs = {"scenario": short, **kwargs}
    if kwargs.get("resume"):
        del kwargs["scenario"]
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=match.replace(".", r"\.").replace("(", r"\(")) as info:
        pmarm.reproduce(out, **kwargs)
    assert "\n" not in str(info.value)
    assert not out.exists()


def test_run_needs_a_scenario_and_takes_a_registered_name_as_its_file(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"run needs --scenario FILE \(or --resume DIR\)"):
        pmarm.run(tmp_path / "out")
    with pytest.raises(ValueError, match="scenario file 'no_such' cannot be read"):
        pmarm.run(tmp_path / "out", "no_such")
    assert not (tmp_path / "out").exists()
    got = pmarm.run(tmp_path / "out", "paper", controllers=["pd"], trials=1, figures=False)
    assert set(got.datasets) == {"pd"}  # no extra runs: a registered name is run as its file
    assert "name = \"paper\"" in (tmp_path / "out" / "scenario.toml").read_text()
    monkeypatch.chdir(tmp_path)  # a file of that name comes first
    (tmp_path / "paper").write_text("T = 0.6\nrho = 0.2\ntrials = 1\n")
    mine = pmarm.run(tmp_path / "mine", "paper", controllers=["pd"], figures=False)
    assert mine.datasets["pd"].sizes["time"] == 1201


def _short_reproduction(monkeypatch):
    """The reproduction's scenarios (paper, tuned, contact) cut to 0.6 s trials."""
    from pmarm.experiment import Scenario

    for name in ("paper", "paper_tuned", "contact_analytic", "contact_demo"):
        full = getattr(Scenario, name)
        monkeypatch.setattr(Scenario, name, classmethod(
            lambda cls, full=full: full().replace(T=0.6, rho=0.2)))


def test_the_folders_of_a_reproduction_run_side_by_side_and_give_what_one_at_a_time_gives(
        tmp_path, monkeypatch):
    """Without --jobs the folders run side by side, each progress line naming its folder; a
    stop reaches every folder, and the resumed run's files equal those of the folders run one
    after another (--jobs 1) bit for bit."""
    _short_reproduction(monkeypatch)
    lines = []
    # stopped once the paper's folder and the tuned one have each ended a trial (which of the
    # two side by side ends its first is the machine's to decide)
    side = pmarm.reproduce(tmp_path / "side", controllers=["pd"], trials=2, figures=False,
                           progress=lines.append,
                           stop=lambda: all(any(ln.startswith(f"{f}pd: trial 1/2") for ln in lines)
                                            for f in ("tuned: ", "")))
    assert side.interrupted
    folders = [f for f in ("bound", "tuned", "contact", "contact_mujoco")
               if (tmp_path / "side" / f / "run.json").is_file()]
    assert folders[:3] == ["bound", "tuned", "contact"]
    for f in folders:  # every line of a folder's run names it
        assert f"{f}: scenario '" in "\n".join(lines)
    assert not any(ln.startswith(("computed_torque:", "ilbc_practical:")) for ln in lines)
    assert any(ln.startswith("pd: trial 1/2") for ln in lines)  # the paper's own folder
    pools = []  # the resumed run draws: every folder's figures in one pool, said first
    monkeypatch.setattr("pmarm.report.figures.write_many", lambda runs, jobs=None: (
        pools.append([out for _, out in runs]), [[] for _ in runs])[1])
    said = []
    resumed = pmarm.reproduce(tmp_path / "side", resume=True, progress=said.append)
    assert not resumed.interrupted
    every = {tmp_path / "side"} | {p.parent for p in (tmp_path / "side").glob("*/run.json")}
    assert len(pools) == 1 and set(pools[0]) == every and len(pools[0]) == len(every), pools
    line = f"drawing the figures of {len(every)} folders side by side"
    assert said.index(line) < min(i for i, ln in enumerate(said) if "figures to" in ln)
    one = pmarm.reproduce(tmp_path / "one", controllers=["pd"], trials=2, figures=False, jobs=1)
    assert resumed.statuses == one.statuses and resumed.report == one.report.replace(
        str(tmp_path / "one"), str(tmp_path / "side"))
    for f in ["."] + folders:
        names = sorted(p.name for p in (tmp_path / "one" / f).glob("*.nc"))
        assert names
        for name in names:
            a = (tmp_path / "side" / f / name).read_bytes()
            assert a == (tmp_path / "one" / f / name).read_bytes(), f"{f}/{name}"


def test_a_reproduction_without_mujoco_says_it_skips_the_contact_run_on_it_and_why(
        tmp_path, monkeypatch, capsys):
    """On the progress lines, in the report (and summary.txt) and in the result; stopped at
    once: the plan is what is tested, not the trials."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "mujoco" else real(name, *a))
    line = ("contact_mujoco/ skipped: MuJoCo is not installed; python -m pip install -e "
            "'.[mujoco]' adds it")
    lines = []
    r = pmarm.reproduce(tmp_path / "out", figures=False, progress=lines.append, stop=lambda: True)
    assert line in lines and r.skipped == (line,) and line in r.report
    assert line in r.summary.read_text()
    assert not (tmp_path / "out" / "contact_mujoco").exists()
    assert (tmp_path / "out" / "contact" / "run.json").is_file()
    assert main(["reproduce", "--out", str(tmp_path / "cli"), "--no-figures", "--trials", "1",
                 "--controllers", "pd", "--no-extras"]) == 3  # no extras: nothing skipped
    assert "skipped" not in capsys.readouterr().err


def test_a_folder_that_fails_stops_the_others_after_their_trial_and_its_error_is_raised(
        tmp_path, monkeypatch):
    """Folders side by side: one raising stops the others at their next check of stop(), and
    the error reaches the caller (not after every other folder has run to its end)."""
    import time

    from pmarm.pipeline import runner

    seen = {}

    def fake_run_set(sc, p, folder, *, resuming, engine, jobs, figures, progress, stop):
        if folder == tmp_path / "out":  # the paper's folder: runs until asked to stop
            t0 = time.perf_counter()
            while not stop() and time.perf_counter() - t0 < 60:  # (a guard, not a measure)
                time.sleep(0.01)
            seen["asked to stop"] = stop()
            return {}, []
        if folder.name == "bound":
            time.sleep(0.2)
            raise RuntimeError("disk full")
        while not stop():
            time.sleep(0.01)
        return {}, []

    monkeypatch.setattr(runner, "run_set", fake_run_set)
    with pytest.raises(RuntimeError, match="disk full"):
        pmarm.reproduce(tmp_path / "out", controllers=["pd"], trials=1)
    assert seen["asked to stop"] is True  # stopped by the failure, not by its own end
