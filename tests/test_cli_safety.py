"""Command line, safe in use: strict JSON, --version, pipes, paths, resources, other runs'
folders, non-result files, interrupts, resume and extension. Short scenarios, subprocesses
where the exit status and stderr matter."""

import json
import os
import subprocess
import sys

import pytest

from pmarm.cli import main


def _cli(*argv, **kw):
    """``python -m pmarm.cli ARGV`` in a subprocess (this interpreter, this PYTHONPATH)."""
    return subprocess.run([sys.executable, "-m", "pmarm.cli", *map(str, argv)],
                          capture_output=True, text=True, **kw)


def _one_line_error(proc, match):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and match in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


# ------------------------------------------------------------------ JSON, version, pipes, FK
def test_fk_json_is_strict_json_with_null_for_a_straight_section(capsys):
    assert main(["fk", "--json"]) == 0
    text = capsys.readouterr().out
    assert "Infinity" not in text and "NaN" not in text
    out = json.loads(text, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert out["sections"][0]["radius"] is None and out["sections"][0]["curvature"] == 0.0
    assert main(["ik", "--position", "0", "0", "0.48", "--json"]) == 0
    json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(c))


def test_version(capsys):
    from pmarm import __version__

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"pmarm {__version__}"


def test_a_closed_pipe_is_no_traceback():
    """``pmarm fk | head``: the reader is gone before pmarm writes; no BrokenPipeError."""
    r, w = os.pipe()
    os.close(r)
    proc = subprocess.run([sys.executable, "-m", "pmarm.cli", "fk"], stdout=w,
                          stderr=subprocess.PIPE, text=True)
    os.close(w)
    assert proc.returncode == 1 and proc.stderr == ""


def test_fk_refuses_a_non_positive_length_even_without_limits(capsys):
    _main_error(capsys, ["fk", "--no-limits", *["-0.1"] * 8],
                "lengths[..., 0] (PMA 1 of section 1) must be > 0 m (a PMA length), got -0.1")


# ------------------------------------------------------------------ output folders, resources
@pytest.fixture
def no_figures(monkeypatch):
    """The figures are drawn from saved results and tested elsewhere; these tests skip them."""
    monkeypatch.setattr("pmarm.report.figures.write_all", lambda results, out: [])
    monkeypatch.setattr("pmarm.report.figures.write_many", lambda runs, jobs=None: [[] for _ in runs])
    monkeypatch.setattr("pmarm.report.html.write_report", lambda out, loaded=None: out / "index.html")


def _scenario(tmp_path, text="T = 0.6\ntrials = 1\n", name="short.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _snapshot(folder):
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _main_error(capsys, argv, match):
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error:" in err and match in err, err
    return err


def test_out_of_another_run_is_refused_untouched_unless_overwrite(tmp_path, capsys, no_figures):
    mine, other = _scenario(tmp_path), _scenario(tmp_path, "T = 0.6\ntrials = 1\n[ilbc]\n"
                                                           "k1 = 3.0\n", "other.toml")
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(mine), "--controllers", "ilbc", "pd",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    before = _snapshot(out)
    _main_error(capsys, ["run", "--scenario", other, "--controllers", "ilbc", "pd", "--out", out],
                "holds the results of another run (another scenario: ilbc.k1 = 10.0, not 3.0)")
    _main_error(capsys, ["run", "--scenario", mine, "--controllers", "ilbc", "--out", out],
                'controllers ["ilbc", "pd"], not ["ilbc"]')
    _main_error(capsys, ["reproduce", "--controllers", "ilbc", "pd", "--out", out],
                "--overwrite to replace them")
    assert _snapshot(out) == before  # nothing touched
    # the same run again writes the same files
    assert main(["run", "--scenario", str(mine), "--controllers", "ilbc", "pd",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert {p: c for p, (_, c) in _snapshot(out).items() if p.suffix == ".nc"} == {
        p: c for p, (_, c) in before.items() if p.suffix == ".nc"}
    # --overwrite replaces that run: none of its files is left to mix with the new one
    (out / "notes.txt").write_text("mine")
    (out / "mine.nc").write_text("mine")
    assert main(["run", "--scenario", str(other), "--controllers", "ilbc", "--out", str(out),
                 "--overwrite"]) == 0
    assert not (out / "pd.nc").exists() and not (out / "checkpoints" / "pd").exists()
    assert not (out / "pd_trials.csv").exists()  # its table beside the file too
    assert "k1 = 3.0" in (out / "scenario.toml").read_text()
    assert (out / "notes.txt").read_text() == "mine" == (out / "mine.nc").read_text()
    capsys.readouterr()


def test_help_shows_every_default(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for default in ("(default: results)", "(default: ilbc iilsmc pd ilbc_practical)",
                    "(default: auto)", "(default: the scenario's)", "(default: a new run)"):
        assert default in text, default


@pytest.mark.parametrize("case", ["file", "under a file", "proc", "proc itself", "empty",
                                  "unwritable"])
def test_out_path_problems_are_one_line_and_create_nothing(tmp_path, capsys, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    sc = _scenario(tmp_path)
    (tmp_path / "afile").write_text("x")
    locked = tmp_path / "locked"
    locked.mkdir()
    out, match = {
        "file": ("afile", "--out 'afile' is a file, not a folder"),
        "under a file": ("afile/sub/dir", "lies under 'afile', which is a file"),
        "proc": ("/proc/pmarm_results", "is in /proc, a system folder"),
        "proc itself": ("/proc", "is in /proc"),
        "empty": ("", "--out '' is empty; name an output folder"),
        "unwritable": (str(locked / "out"), "cannot be written"),
    }[case]
    if case == "unwritable":
        if os.geteuid() == 0:
            pytest.skip("root writes in any folder")
        locked.chmod(0o500)
    before = sorted(p.name for p in tmp_path.iterdir())
    try:
        _main_error(capsys, ["run", "--scenario", sc, "--controllers", "ilbc", "--out", out], match)
    finally:
        locked.chmod(0o700)
    assert sorted(p.name for p in tmp_path.iterdir()) == before and not any(locked.iterdir())


def test_out_problems_in_the_other_commands(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    spec = tmp_path / "sweep.toml"
    spec.write_text('trials = 1\n[base]\nT = 0.6\n[grid]\n"ilbc.k2" = [10.0]\n')
    for argv in (["sweep", spec, "--inprocess", "--out", tmp_path / "afile"],
                 ["tune", "--controllers", "pd", "--out", tmp_path / "afile"]):
        _main_error(capsys, argv, "is a file, not a folder")


def test_a_run_that_cannot_fit_is_refused_before_it_starts(tmp_path, capsys):
    out = tmp_path / "out"
    err = _main_error(capsys, ["run", "--scenario", _scenario(tmp_path, "T = 100000\n"),
                               "--out", out], "the run needs about")
    assert "of memory (T = 100000 s at dt = 0.0005 s: 200000001 samples x 10 channels" in err
    assert "--record last" not in err  # it would not fit either
    _main_error(capsys, ["run", "--scenario", _scenario(tmp_path, "trials = 1000000000\n"),
                         "--out", out], "1000000000 trials")
    # many trials that fit when only the last one's series is kept: the refusal says so
    err = _main_error(capsys, ["run", "--scenario", _scenario(tmp_path, "trials = 100000\n"),
                               "--out", out], "the run needs about")
    assert "--record last (keep only the last trial's series" in err
    assert not out.exists()


def test_disk_estimate_refuses_a_run_larger_than_the_free_disk(tmp_path, capsys, monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(1, 1, 10**6))
    _main_error(capsys, ["run", "--scenario", _scenario(tmp_path), "--out", tmp_path / "out"],
                "of disk in")
    assert not (tmp_path / "out").exists()


def test_the_same_controller_twice_is_refused(tmp_path, capsys):
    _main_error(capsys, ["run", "--scenario", _scenario(tmp_path), "--controllers", "ilbc", "ilbc",
                         "--out", tmp_path / "out"],
                "--controllers names 'ilbc' twice; give each controller once")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ files that are no results
def test_animate_and_resume_refuse_files_that_hold_no_results(tmp_path, capsys):
    import numpy as np
    import xarray as xr

    from pmarm.experiment.sweep import save_sweep

    toml = _scenario(tmp_path)
    garbage = tmp_path / "garbage.nc"
    garbage.write_bytes(b"\x00\x01 not a netCDF file")
    sweep = tmp_path / "sweep.nc"
    save_sweep(xr.Dataset({"status": (("case", "trial"), np.array([["ok"]], dtype=object)),
                           "max_s1_pma": (("case", "trial"), [[0.1]])}), sweep)
    for path, what in ((toml, "it is a TOML file"), (garbage, "it is not netCDF"),
                       (sweep, "it is a sweep"), (tmp_path / "missing.nc", "is not a file")):
        _main_error(capsys, ["animate", path, "--out", tmp_path / "anim"], what)
    assert not (tmp_path / "anim").exists()
    # a folder whose results file was replaced by something else
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"controllers": ["ilbc"], "trials": 1}))
    (out / "scenario.toml").write_text(toml.read_text())
    (out / "ilbc.nc").write_text("not results")
    _main_error(capsys, ["run", "--resume", out], "is not a results file")


# ------------------------------------------------------------------ resume, extend, interrupt
def _same_results(a, b, names):
    for name in names:
        assert (a / f"{name}.nc").read_bytes() == (b / f"{name}.nc").read_bytes(), name


def test_resume_with_trials_extends_a_finished_run_bit_identically(tmp_path, capsys, no_figures):
    """The learning carries on: 1 trial, then extended to 3, equals 3 trials run at once
    (ilbc_practical: its per-trial diagnostics come back from the results file)."""
    sc = _scenario(tmp_path)
    short, whole = tmp_path / "short", tmp_path / "whole"
    names = ["ilbc_practical", "pd"]
    assert main(["run", "--scenario", str(sc), "--controllers", *names, "--out", str(short),
                 "--keep-checkpoints"]) == 0
    assert not list((short / "checkpoints").rglob("trial_*.npz"))  # the results hold them
    assert (short / "checkpoints" / "ilbc_practical" / "state.npz").is_file()  # the memory
    assert main(["run", "--resume", str(short), "--trials", "3"]) == 0
    assert main(["run", "--scenario", str(sc), "--controllers", *names, "--trials", "3",
                 "--out", str(whole)]) == 0
    _same_results(short, whole, names)
    assert json.loads((short / "run.json").read_text())["trials"] == 3
    capsys.readouterr()
    assert main(["run", "--resume", str(short)]) == 0  # complete: nothing runs again
    assert capsys.readouterr().err.count("complete in") == 2
    _main_error(capsys, ["run", "--resume", short, "--trials", "2"],
                "already holds 3 trials of ilbc_practical; --trials with --resume can only extend")


def test_a_finished_run_removes_its_checkpoints_and_then_refuses_to_be_extended(
        tmp_path, capsys, no_figures):
    sc = _scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(sc), "--controllers", "ilbc", "--out", str(out)]) == 0
    assert not (out / "checkpoints").exists()
    capsys.readouterr()
    before = _snapshot(out)
    _main_error(capsys, ["run", "--resume", out, "--trials", "2"],
                "finished and its checkpoints (the learned memory) were removed, so it cannot "
                "be extended; run it with --keep-checkpoints")
    assert _snapshot(out) == before


@pytest.mark.parametrize("flag", [["--out", "elsewhere"], ["--controllers", "pd"],
                                  ["--scenario", "x.toml"], ["--plant", "mujoco"],
                                  ["--actuator", "pma"], ["--overwrite"], ["--record", "all"],
                                  ["--record-every", "2"]])
def test_resume_refuses_flags_that_conflict_with_the_saved_run(tmp_path, capsys, flag):
    _main_error(capsys, ["run", "--resume", tmp_path, *flag],
                f"do not pass {flag[0]} with it (--trials N extends it to N trials)")


def test_resume_extends_the_sub_folders_of_a_reproduction(tmp_path, capsys, no_figures):
    """``pmarm reproduce`` lists its sub-folders in run.json "extras"; resuming (and extending)
    goes through each, and a controller with fixed trials (``trials_by``) keeps them."""
    sc = _scenario(tmp_path)
    out = tmp_path / "out"
    # PD diverges in its every trial on the paper's arm: no trial ok, exit status 3
    assert main(["run", "--scenario", str(sc), "--controllers", "pd", "--out", str(out),
                 "--keep-checkpoints"]) == 3
    assert main(["run", "--scenario", str(sc), "--controllers", "ilbc", "computed_torque",
                 "--out", str(out / "tuned"), "--keep-checkpoints"]) == 0
    plan = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps(dict(plan, extras=["tuned"], label="printed gains")))
    sub = json.loads((out / "tuned" / "run.json").read_text())
    (out / "tuned" / "run.json").write_text(json.dumps(dict(
        sub, label="tuned gains", trials_by={"computed_torque": 1})))
    assert main(["run", "--resume", str(out), "--trials", "2"]) == 0
    text = capsys.readouterr().out
    assert "ilbc, tuned gains" in text and "pd, printed gains" in text
    from pmarm.experiment import load

    assert load(out / "pd.nc").sizes["trial"] == 2
    assert load(out / "tuned" / "ilbc.nc").sizes["trial"] == 2
    assert load(out / "tuned" / "computed_torque.nc").sizes["trial"] == 1  # it does not learn
    assert json.loads((out / "tuned" / "run.json").read_text())["trials"] == 2


def _interrupt(tmp_path, out, signals=1, trials=6):
    """Start ``pmarm run`` of ``trials`` trials, send SIGINT ``signals`` times once trial 1 is
    done; return (exit status, stderr)."""
    import signal
    import time

    sc = _scenario(tmp_path, f"T = 0.6\ntrials = {trials}\n", "interrupted.toml")
    proc = subprocess.Popen([sys.executable, "-m", "pmarm.cli", "run", "--scenario", str(sc),
                             "--controllers", "ilbc", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err, sent = [], False
    for line in proc.stderr:
        err.append(line)
        if not sent and "trial 1/" in line:
            assert ": ok (" in line, line
            sent = True
            for _ in range(signals):
                proc.send_signal(signal.SIGINT)
                time.sleep(0.05)
    rc = proc.wait(timeout=60)
    proc.stdout.close()
    assert sent, "".join(err)
    return rc, "".join(err)


def test_ctrl_c_stops_after_the_current_trial_and_the_printed_resume_completes_it(
        tmp_path, capsys, no_figures):
    import shlex

    from pmarm.experiment import load

    out = tmp_path / "out"
    # 30 trials of 0.6 s (about 25 ms each): with 6 a loaded machine read the first trial's line
    # after the child had run all of them, and the SIGINT came too late to stop anything
    # counted in trials, not on the clock (a loaded machine took 7.6 s from the signal to the
    # exit once): the run stopped before its end, with the trials it finished kept
    rc, err = _interrupt(tmp_path, out, trials=30)
    assert rc == 130, err
    assert "Traceback" not in err and "stopping after the current trial" in err
    line = [ln for ln in err.splitlines() if "continue with:" in ln][-1]
    cmd = shlex.split(line.split("continue with: ")[1])
    assert cmd[:3] == ["pmarm", "run", "--resume"] and cmd[3] == str(out)
    kept = load(out / "ilbc.nc").sizes["trial"]
    assert 1 <= kept < 30 and len(list((out / "checkpoints" / "ilbc").glob("trial_*.npz"))) == kept
    _main_error(capsys, ["run", "--scenario", tmp_path / "interrupted.toml", "--controllers", "ilbc",
                         "--out", out], f"holds this run unfinished (ilbc: {kept} of 30 trials)")
    proc = _cli(*cmd[1:])
    assert proc.returncode == 0, proc.stderr
    assert f"resuming after trial {kept}/30" in proc.stderr
    assert main(["run", "--scenario", str(tmp_path / "interrupted.toml"), "--controllers", "ilbc",
                 "--out", str(tmp_path / "whole")]) == 0
    capsys.readouterr()
    _same_results(out, tmp_path / "whole", ["ilbc"])


def test_a_second_ctrl_c_stops_at_once(tmp_path):
    out = tmp_path / "out"
    rc, err = _interrupt(tmp_path, out, signals=2, trials=40)
    assert rc == 130 and "interrupted again: stopped now" in err, err
    assert "ilbc: trial 40/40" not in err  # it did not run on to the end
    assert "continue with: pmarm run --resume" in err and "Traceback" not in err
    assert (out / "checkpoints" / "ilbc" / "state.npz").is_file()


# ------------------------------------------------------------------ sweeps
_SWEEP = ('trials = 2\n[base]\nT = 0.6\n[grid]\n"ilbc.k2" = [10.0, 12.0, 14.0, 16.0, 18.0, 20.0, '
          '22.0, 24.0, 26.0, 28.0, 30.0, 32.0]\n')


def test_a_stopped_sweep_keeps_its_batches_and_the_rerun_counts_only_its_own_trials(tmp_path):
    import io

    from pmarm.experiment.sweep import Sweep, SweepInterrupted, _Bar, run_sweep

    sweep = Sweep.from_toml_text(_SWEEP.replace("12.0, 14.0, 16.0, 18.0, 20.0, 22.0, 24.0, 26.0, "
                                                "28.0, 30.0, 32.0", "12.0, 14.0"))
    seen = []
    with pytest.raises(SweepInterrupted, match="after 2 of 6 trials") as info:
        run_sweep(sweep, scheduler="inprocess", batch_size=1, out=tmp_path,
                  progress=seen.append, stop=lambda: len(seen) >= 1)
    assert (info.value.done, info.value.run) == (2, 2)
    ds = run_sweep(sweep, scheduler="inprocess", batch_size=1, out=tmp_path)
    assert ds.attrs["this_run"] == {"trials": 4, "resumed": 2} and ds.sizes["case"] == 3
    bar = _Bar(10, stream=io.StringIO())
    bar.skip(8)  # resumed from parts: done, not in the rate
    assert "8/10 trials (8 resumed), 0.0 trials/s" in bar.stream.getvalue()


def test_ctrl_c_during_a_dask_sweep_is_quiet_and_the_printed_command_resumes_it(tmp_path):
    import shlex
    import signal

    spec = tmp_path / "sweep.toml"
    spec.write_text(_SWEEP)
    out = tmp_path / "sweep"
    proc = subprocess.Popen([sys.executable, "-m", "pmarm.cli", "sweep", str(spec), "--batch",
                             "1", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    err, sent = b"", False
    while chunk := proc.stderr.read(1):
        err += chunk
        if not sent and b" 2/24 trials" in err:
            proc.send_signal(signal.SIGINT)
            sent = True
    assert proc.wait(timeout=60) == 130
    proc.stdout.close()
    text = err.decode()
    for noise in ("WARNING", "CancelledError", "Traceback", "Error"):
        assert noise not in text, text
    lines = text.splitlines()
    assert any(line.startswith("pmarm sweep: interrupted: stopping after the batches running")
               for line in lines), text
    last = lines[-1]
    assert last.startswith("pmarm sweep: interrupted after ") and "continue with: " in last
    cmd = shlex.split(last.split("continue with: ")[1])
    assert cmd[:2] == ["pmarm", "sweep"]
    again = _cli(*cmd[1:], "--quiet")
    assert again.returncode == 0, again.stderr
    ran, resumed = (int(again.stdout.split(" trials in ")[0]),
                    int(again.stdout.split(", ")[1].split(" resumed")[0]))
    assert ran + resumed == 24 and resumed >= 2


def test_a_dask_sweep_without_dask_names_the_in_process_flag_and_the_install(tmp_path, capsys,
                                                                              monkeypatch):
    spec = tmp_path / "sweep.toml"
    spec.write_text(_SWEEP)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import dask.distributed fails
    err = _main_error(capsys, ["sweep", spec, "--out", tmp_path / "out"], "--inprocess")
    assert err == ("pmarm sweep: error: a sweep on Dask needs dask.distributed, which is not "
                   "installed: run it here without Dask with --inprocess (scheduler='inprocess' "
                   "from Python), or install the sweep extra in pmarm's folder: python -m pip "
                   "install -e '.[sweep]'")
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_a_sweep_that_cannot_fit_is_refused_in_one_line(tmp_path, capsys):
    spec = tmp_path / "big.toml"
    spec.write_text('trials = 1\n[base]\nT = 100000.0\n[grid]\n"ilbc.k2" = [10.0]\n')
    _main_error(capsys, ["sweep", spec, "--out", tmp_path / "out"], "the sweep needs about")
    assert not (tmp_path / "out").exists()


def test_a_folder_that_cannot_be_written_is_one_line_and_left_as_it_was(tmp_path, capsys,
                                                                        monkeypatch):
    import tempfile

    def refuse(*a, **kw):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    _main_error(capsys, ["run", "--scenario", _scenario(tmp_path), "--out",
                         tmp_path / "new" / "out"], "cannot be written: Permission denied")
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("record", [[], ["--record", "last", "--record-every", "4"]])
def test_extension_keeps_pressures_and_measurements_bit_identical(tmp_path, capsys, no_figures,
                                                                   record):
    """Also when the files keep only the last trial's series, every 4th sample: the extended
    run's file equals that of a run of that many trials at once."""
    sc = _scenario(tmp_path, 'T = 0.6\ntrials = 1\n[actuator]\nkind = "pma"\n[sensor]\n'
                             'delay = 0.001\nposition_noise = 1e-4\nvelocity = "differentiated"\n')
    short, whole = tmp_path / "short", tmp_path / "whole"
    assert main(["run", "--scenario", str(sc), "--controllers", "ilbc_practical",
                 "--out", str(short), "--keep-checkpoints", *record]) == 0
    assert main(["run", "--resume", str(short), "--trials", "3"]) == 0
    assert main(["run", "--scenario", str(sc), "--controllers", "ilbc_practical", "--trials", "3",
                 "--out", str(whole), *record]) == 0
    capsys.readouterr()
    _same_results(short, whole, ["ilbc_practical"])


def test_run_trials_stops_between_trials_and_resumes_bit_identically(tmp_path):
    import xarray as xr

    from pmarm import Scenario, run_trials

    sc = Scenario.paper().replace(T=0.6, trials=3)
    done = []
    part = run_trials(sc, "ilbc", checkpoint=tmp_path, progress=done.append,
                      stop=lambda: len(done) >= 1)
    assert part.sizes["trial"] == 1 and part.attrs["stopped"] == 1
    rest = run_trials(sc, "ilbc", checkpoint=tmp_path, resume=True)
    whole = run_trials(sc, "ilbc")
    assert "stopped" not in rest.attrs
    xr.testing.assert_identical(rest.drop_attrs(), whole.drop_attrs())
    with pytest.raises(ValueError, match="stop must be a callable"):
        run_trials(sc, "ilbc", stop=True)


# ------------------------------------------------------------------ what the files keep
def test_record_last_keeps_the_figures_and_tables_in_a_fraction_of_the_disk(tmp_path, capsys):
    """``--record last``: the same figures (byte for byte) and tables as every sample of every
    trial, a smaller file, no checkpoints left; plot-arm of a dropped trial: one line, exit 2."""
    sc = _scenario(tmp_path, "T = 0.6\ntrials = 3\n")
    full, last = tmp_path / "full", tmp_path / "last"
    for out, record in ((full, "all"), (last, "last")):
        assert main(["run", "--scenario", str(sc), "--controllers", "ilbc_practical", "--out",
                     str(out), "--record", record]) == 0
    capsys.readouterr()
    assert not (last / "checkpoints").exists() and not (full / "checkpoints").exists()
    figures = sorted(p.name for p in full.glob("*.png"))
    assert figures and figures == sorted(p.name for p in last.glob("*.png"))
    for name in figures:
        assert (full / name).read_bytes() == (last / name).read_bytes(), name
    assert (full / "summary.txt").read_text() == (last / "summary.txt").read_text()
    nc = "ilbc_practical.nc"
    assert (last / nc).stat().st_size < 0.6 * (full / nc).stat().st_size
    _main_error(capsys, ["plot-arm", last / nc, "--trial", "1", "--out", tmp_path / "a.png"],
                "trial 1's time series are not kept in these results (record.trials = 'last' "
                "keeps trial 3); run again with --record all")
    assert not (tmp_path / "a.png").exists()


@pytest.mark.parametrize("flag, match", [
    (["--record-every", "7"], "--record-every: record.every must divide the trial's 1200 control "
                              "steps"),
    (["--record-every", "0"], "--record-every: record.every must be a whole number >= 1, got 0"),
])
def test_a_record_step_that_does_not_fit_is_refused_before_anything_is_written(
        tmp_path, capsys, flag, match):
    out = tmp_path / "out"
    _main_error(capsys, ["run", "--scenario", _scenario(tmp_path), "--out", out, *flag], match)
    assert not out.exists()


def test_reproduce_keeps_what_a_scenario_file_asks_and_says_why_a_folder_differs(
        tmp_path, capsys, no_figures):
    """reproduce keeps the last trial's series of a registered scenario, but a scenario file's
    own [record]; a folder that differs only in what it keeps says so, and how to match it."""
    from pmarm.experiment import load

    sc = _scenario(tmp_path, 'T = 0.6\ntrials = 2\n[record]\ntrials = "all"\nevery = 2\n')
    out = tmp_path / "out"
    assert main(["reproduce", "--scenario", str(sc), "--controllers", "pd", "--out",
                 str(out)]) == 3  # PD diverges in every trial: exit status 3, results kept
    ds = load(out / "pd.nc")
    assert list(ds["recorded"].values) == [True, True] and ds.attrs["record_every"] == 2
    capsys.readouterr()
    before = _snapshot(out)
    _main_error(capsys, ["reproduce", "--scenario", sc, "--controllers", "pd", "--out", out,
                         "--record", "last"],
                "the same trials, but it keeps record.trials = 'all', record.every = 2 (this "
                "run: 'last', 2); --record all --record-every 2 matches it")
    _main_error(capsys, ["reproduce", "--resume", out, "--record", "last"],
                "do not pass --record with it")
    _main_error(capsys, ["reproduce", "--resume", out, "--keep-checkpoints"],
                "--keep-checkpoints: the run in")
    assert _snapshot(out) == before
