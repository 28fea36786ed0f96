"""The reference of every scenario key (docs/scenario.md) and ``pmarm scenario``: the committed
file is the generator's output, every key has a unit and a meaning, and a dumped scenario loads
back to the same scenario. Subprocesses where the exit status and stderr matter."""

import os
from pathlib import Path

import pytest

from pmarm._config import Config
from pmarm.cli import main
from pmarm.experiment import SCENARIOS, Scenario
from pmarm.experiment.keys import leaves, reference_markdown, tables

from .test_cli_safety import _cli

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"


def _one_line_error(proc, match):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pmarm scenario: error: "), proc.stderr
    assert match in lines[0], proc.stderr


# ------------------------------------------------------------------ the reference
def test_the_committed_reference_is_current():
    assert DOCS.read_text() == reference_markdown(), (
        "docs/scenario.md is out of date: write it again with "
        "`pmarm scenario --reference > docs/scenario.md`")


def test_every_key_has_a_unit_and_a_meaning():
    keys = leaves()
    assert len(keys) >= 150  # every field of the scenario and the records nested in it
    missing = [k.path for k in keys if not (k.unit.strip() and k.doc.strip())]
    assert not missing, f"keys without a unit or a doc: {missing}"


def test_every_record_that_checks_across_its_fields_says_so():
    """A record with its own ``_check`` lists its rules (``also_checked``) for the reference."""
    for table in tables():
        if table.cls._check is not Config._check:
            assert table.cls.also_checked, table.cls.__name__


def test_every_table_and_key_is_in_the_reference():
    text = reference_markdown()
    for table in tables()[1:]:
        assert f"## `{table.header}`" in text
    assert "## `[[arm.sections]]`" in text and "## `[arm]`" in text
    for key in leaves():
        assert f"| `{key.name}` |" in text, key.path


@pytest.mark.parametrize("path, allowed", [
    ("T", "> 0"), ("trials", "whole number >= 1"), ("seed", "whole number >= 0"),
    ("actuator.slew", "> 0, inf allowed"), ("reference.axis", "3 numbers, each finite"),
    ("reference.mode", '"joint", "cartesian"'), ("force.on_plant", "true, false"),
    ("q0", "one number per channel, each finite; empty = derived"),
    ("arm.connectors", "list of numbers, each >= 0; empty = derived"),
    ("practical.k_bounds", "2 numbers, each >= 0"),
])
def test_allowed_values_follow_the_field_declarations(path, allowed):
    assert {k.path: k.allowed for k in leaves()}[path] == allowed


def test_the_reference_lists_the_registered_scenarios_and_the_rules_across_keys():
    text = reference_markdown()
    for name in SCENARIOS:
        assert f"- `{name}`: " in text
    for rule in Scenario.also_checked:
        assert f"- {rule}" in text
    for words in ("`dt` divides `T`", "`physics_dt`", "`rho` < `T`", "sup|psi'/psi|",
                  "`sensor.delay`", "Nyquist"):
        assert words in text


# ------------------------------------------------------------------ pmarm scenario
def test_reference_and_list_in_a_subprocess():
    proc = _cli("scenario", "--reference")
    assert proc.returncode == 0 and proc.stderr == "" and proc.stdout == reference_markdown()
    proc = _cli("scenario", "--list")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert [line.split()[0] for line in lines] == list(SCENARIOS)
    assert all(len(line.split()) > 3 for line in lines)  # a name and what it is


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_a_dumped_scenario_loads_back_equal(name, capsys):
    assert main(["scenario", "--dump", name]) == 0
    text = capsys.readouterr().out
    assert Scenario.from_toml_text(text) == Scenario.named(name)


def _error(capsys, argv, match):
    """``pmarm scenario ARGV`` in this process: exit 2, one line naming ``match``."""
    assert main(["scenario", *map(str, argv)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pmarm scenario: error: ") and match in err and "\n" not in err, err


def test_dump_defaults_to_the_paper_and_writes_a_file_only_when_told(tmp_path, capsys):
    assert main(["scenario", "--dump"]) == 0
    assert Scenario.from_toml_text(capsys.readouterr().out) == Scenario.paper()
    out = tmp_path / "sub" / "my.toml"
    assert main(["scenario", "--dump", "paper_1khz", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert Scenario.from_toml(out) == Scenario.named("paper_1khz")
    before = out.read_bytes()
    _error(capsys, ["--dump", "--out", out], "exists; pass --overwrite")
    assert out.read_bytes() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["my.toml"]  # no temporary left


def test_overwrite_replaces_the_file(tmp_path, capsys):
    out = tmp_path / "my.toml"
    out.write_text("T = 1.0\n")
    assert main(["scenario", "--dump", "contact", "--out", str(out), "--overwrite"]) == 0
    assert Scenario.from_toml(out) == Scenario.named("contact")


def test_a_scenario_file_as_name_is_completed(tmp_path, capsys):
    partial = tmp_path / "partial.toml"
    partial.write_text('T = 0.6\n[base]\nkind = "fixed"\n')
    assert main(["scenario", "--dump", str(partial)]) == 0
    full = capsys.readouterr().out
    assert Scenario.from_toml_text(full) == Scenario.from_toml(partial)
    assert "[ilbc]" in full and "q0 = [" in full


@pytest.mark.parametrize("argv, match", [
    (["--dump", "nope"], "'nope' is neither a scenario file nor a registered scenario (paper, "
                         "paper_1khz"),
    (["--list", "--out", "x.toml"], "--out FILE writes the scenario of --dump"),
    (["--dump", "--overwrite"], "--overwrite replaces the file of --out FILE"),
    (["--dump", "--out", ""], "is empty; name an output file"),
    (["--dump", "--out", "/proc/my.toml"], "is in /proc, a system folder"),
])
def test_what_it_cannot_do_is_one_line_with_status_2(argv, match, capsys):
    assert main(["scenario", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pmarm scenario: error: ") and match in err and "\n" not in err


def test_bad_paths_and_usage(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    _error(capsys, ["--dump", "--out", tmp_path], "is a folder, not a file")
    _error(capsys, ["--dump", "--out", a_file / "my.toml"], "which is a file, not a folder")
    _error(capsys, ["--dump", "nope"], "contact_analytic")
    # argparse's own usage error, where a traceback would show: in a subprocess
    _one_line_error(_cli("scenario"), "one of the arguments --dump --list --reference is required")


def test_an_unwritable_folder_is_one_line_and_gets_nothing(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root writes in any folder")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert main(["scenario", "--dump", "--out", str(locked / "my.toml")]) == 2
    finally:
        locked.chmod(0o700)
    assert "cannot be written" in capsys.readouterr().err and not any(locked.iterdir())


def test_a_dumped_file_runs(tmp_path, capsys, monkeypatch):
    """``pmarm run --scenario`` takes the dumped file as it is (a short trial of PD)."""
    monkeypatch.setattr("pmarm.report.figures.write_all", lambda results, out: [])
    path = tmp_path / "dumped.toml"
    assert main(["scenario", "--dump", "paper", "--out", str(path)]) == 0
    text = path.read_text()
    assert "T = 5.0\n" in text
    path.write_text(text.replace("T = 5.0\n", "T = 0.6\n"))
    assert Scenario.from_toml(path) == Scenario.paper().replace(T=0.6)
    # PD diverges on the paper's arm (its one trial ends early: exit status 3), and runs
    assert main(["run", "--scenario", str(path), "--controllers", "pd", "--trials", "1",
                 "--out", str(tmp_path / "out")]) == 3
    assert (tmp_path / "out" / "pd.nc").is_file()
