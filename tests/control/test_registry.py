"""The registry of control laws (pmarm.control.registry): every list of laws derives from it,
and a law registered as docs/writing-a-law.md shows runs, reads its settings from a TOML table
and is tuned by the gains of its descriptor. The toy law has no compiled kernel: it runs on the
Python path of the trial loop (``engine="auto"`` falls back to it)."""

from __future__ import annotations

import ast
import contextlib
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm._config import Config, param, rule
from pmarm.control import CONTROLLERS, LAWS, Law, check_name, make_controller, register, unregister
from pmarm.control.base import Memory, stored_trajectory
from pmarm.control.pd import PD, PDConfig
from pmarm.control.registry import tables
from pmarm.experiment import apply_settings
from pmarm.experiment.scenario import BELOW_NYQUIST, CHANNEL_DEFAULTS
from pmarm.experiment.settings import get_setting
from pmarm.experiment.tuning import GAINS, tune
from pmarm.report.figures import _LABEL

CONTROL = Path(__file__).resolve().parents[2] / "src" / "pmarm" / "control"


# ------------------------------------------------------------------ the toy law (its module)
@dataclass(frozen=True)
class PLearnConfig(Config):
    """P feedback with a feedforward learned between trials (``"p_learn_toy"``)."""

    kp_pma: float = param(300.0, check="nonneg", unit="N/m", doc="stiffness on every PMA")
    kp_base: float = param(200.0, check="nonneg", unit="N m/rad", doc="stiffness on every base joint")
    kd: float = param(5.0, check="nonneg", unit="N s/m | N m s/rad", doc="damping on every channel")
    gain: float = param(0.3, check="nonneg", unit="1",
                        doc="share of the next sample's feedback learned into the feedforward")

    @rule
    def learns_less_than_the_feedback(self) -> None:
        """`gain` < 1."""
        if not self.gain < 1:
            raise ValueError(f"gain must be < 1 (a share of the feedback), got {self.gain:g}")

    rules = (learns_less_than_the_feedback,)


class PLearn:
    """``u_k(t) = u_ff,k(t) + kp o e + kd e'``, ``e = x_g - x1``; between trials
    ``u_ff,k+1(t) = u_ff,k(t) + gain (kp o e_k + kd e_k')(t + dt)``."""

    name = "p_learn_toy"
    uses_barrier = False

    def __init__(self, n: int, n_base: int, cfg: PLearnConfig):
        self.n, self.cfg = n, cfg
        self.kp = np.r_[np.full(n_base, cfg.kp_base), np.full(n - n_base, cfg.kp_pma)]

    def start(self, memory: Memory, n_samples: int, dt: float):
        return {"u_ff": stored_trajectory(memory, "u_ff", n_samples, self.n),
                "fb": np.zeros((n_samples, self.n)), "steps": 0}

    def step(self, k, t, x1, x2, ref, st):
        fb = self.kp * (ref.xg - x1) + self.cfg.kd * (ref.xgd - x2)
        st["fb"][k] = fb
        st["steps"] = k + 1
        return st["u_ff"][k] + fb, st

    def finish(self, memory: Memory, st) -> Memory:
        lead = np.zeros_like(st["fb"])
        m = st["steps"]
        lead[: m - 1] = st["fb"][1:m]  # the hold's relative degree one: the next sample's error
        return Memory({"u_ff": st["u_ff"] + self.cfg.gain * lead}, memory.trials + 1)


def _build(scenario, settings: PLearnConfig) -> PLearn:
    return PLearn(scenario.n, scenario.n_base, settings)


# ------------------------------------------------------------------ its registration
TOY = Law("p_learn_toy", PLearn, PLearnConfig, "p_learn_toy", build=_build, label="P with learning",
          gains=("controllers.p_learn_toy.kp_pma", "controllers.p_learn_toy.gain"))


@contextlib.contextmanager
def registered(law: Law):
    """``law`` in the registry for the block, and out of it after, whatever happens."""
    register(law)
    try:
        yield law
    finally:
        unregister(law.name)


SHORT = Scenario.paper().replace(T=0.6, rho=0.2, trials=3, dt=1e-3, physics_dt=5e-4)
TABLE = "\n[controllers.p_learn_toy]\nkp_pma = 250.0\ngain = 0.4\n"


def test_a_registered_law_runs_reads_its_table_and_is_tuned_by_its_gains():
    with registered(TOY):
        sc = Scenario.from_toml_text(SHORT.toml() + TABLE)
        assert check_name("p_learn_toy") == "p_learn_toy"
        assert CONTROLLERS["p_learn_toy"] == (PLearn, "p_learn_toy")
        assert GAINS["p_learn_toy"] == TOY.gains and _LABEL["p_learn_toy"] == "P with learning"
        ctrl = make_controller("p_learn_toy", sc)
        assert isinstance(ctrl, PLearn)
        assert ctrl.cfg == PLearnConfig(kp_pma=250.0, gain=0.4)  # the table, then the defaults
        assert ctrl.kp[0] == 200.0 and ctrl.kp[2] == 250.0

        ds = run_trials(sc, "p_learn_toy")  # no kernel(): the Python path of the trial loop
        assert ds.attrs["controller"] == "p_learn_toy"
        rms = metrics(ds)["rms_s1_pma"].values
        assert (np.diff(rms) < 0).all(), rms  # it learns, trial after trial

        with pytest.raises(ValueError, match=r"unknown setting controllers\.p_learn_toy\.kq"):
            make_controller("p_learn_toy", sc.replace(controllers={"p_learn_toy": {"kq": 1.0}}))
        with pytest.raises(ValueError, match="gain must be < 1"):
            make_controller("p_learn_toy", sc.replace(controllers={"p_learn_toy": {"gain": 1.5}}))

        t = tune(sc.replace(trials=1), "p_learn_toy", budget=3, workers=1)
        assert set(t.settings) == set(TOY.gains)
        tuned = make_controller("p_learn_toy", t.scenario(sc))
        assert tuned.cfg.kp_pma == pytest.approx(t.settings["controllers.p_learn_toy.kp_pma"])
        assert tuned.cfg.gain == pytest.approx(t.settings["controllers.p_learn_toy.gain"])
    assert "p_learn_toy" not in LAWS and "p_learn_toy" not in CONTROLLERS and "p_learn_toy" not in GAINS
    with pytest.raises(ValueError, match="unknown controller 'p_learn_toy'"):
        check_name("p_learn_toy")


def test_sweep_paths_reach_a_late_laws_table_through_its_settings_record():
    with registered(TOY):
        sc = Scenario.from_toml_text(SHORT.toml() + TABLE)
        assert get_setting(sc, "controllers.p_learn_toy.kd") == 5.0  # the record's default
        assert get_setting(sc, "controllers.p_learn_toy.gain") == 0.4  # the table's
        out = apply_settings(sc, {"controllers.p_learn_toy.kd": 7.0})
        assert out.controllers["p_learn_toy"] == {"kp_pma": 250.0, "gain": 0.4, "kd": 7.0}
        with pytest.raises(ValueError, match=r"'controllers.p_learn_toy.gain' = 2.0: gain must be < 1"):
            apply_settings(sc, {"controllers.p_learn_toy.gain": 2.0})
        with pytest.raises(ValueError, match="names no setting"):
            get_setting(sc, "controllers.p_learn_toy.kq")
    # a class of one's own by its import path: its table is taken as given
    own = apply_settings(SHORT, {"controllers.my.module:Class.k": 3.0})
    assert own.controllers == {"my.module:Class": {"k": 3.0}}
    assert get_setting(own, "controllers.my.module:Class.k") == 3.0


def test_registration_leaves_nothing_behind_even_when_the_block_fails():
    before = dict(LAWS)
    with pytest.raises(RuntimeError), registered(TOY):
        raise RuntimeError
    assert LAWS == before


@pytest.mark.parametrize("law, match", [
    (Law("pd", PD, PDConfig, "pd"), "'pd' is registered already"),
    (Law("pd2", PD, PLearnConfig, "pd"), r"table \[pd\] of 'pd2' holds PDConfig"),
])
def test_register_refuses_a_name_or_a_table_another_law_holds(law, match):
    with pytest.raises(ValueError, match=match):
        register(law)
    assert "pd2" not in LAWS and LAWS["pd"].settings is PDConfig


@pytest.mark.parametrize("kwargs, match", [
    ({"name": "a:b"}, "without ':'"),
    ({"cls": object}, "does not implement the controller protocol"),
    ({"settings": dict}, "must be a Config dataclass"),
    ({"key": "not a key"}, "must be a Python identifier"),
    ({"gains": ("",)}, "dotted scenario paths"),
    ({"settings": type("Bad", (PLearnConfig,), {"per_channel": (("kq", (1.0,), (1.0,) * 4),)})},
     "'kq' of its per_channel or below_nyquist is not one of its fields"),
])
def test_a_descriptor_is_checked_when_made(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Law(**{"name": "toy", "cls": PLearn, "settings": PLearnConfig, "key": "toy", **kwargs})


def test_every_list_of_laws_derives_from_the_registry():
    assert list(CONTROLLERS) == list(LAWS)
    assert dict(GAINS) == {name: law.gains for name, law in LAWS.items() if law.gains}
    assert dict(_LABEL) == {name: law.label for name, law in LAWS.items()}
    names = [f.name for f in dataclasses.fields(Scenario)]
    start = names.index("actuator") + 1
    assert names[start:start + len(tables())] == list(tables())  # one field per table, in order
    sc = Scenario.paper()
    fields = {f.name: f for f in dataclasses.fields(Scenario)}
    for key, record in tables().items():
        assert fields[key].default_factory() == record()  # its record's defaults
        assert type(getattr(sc, key)) is record
    assert [p for p, _, _ in CHANNEL_DEFAULTS if "." in p and p.split(".")[0] in tables()] == [
        f"{key}.{name}" for key, record in tables().items() for name, _, _ in record.per_channel]
    assert BELOW_NYQUIST == tuple(f"{key}.{name}" for key, record in tables().items()
                                  for name in record.below_nyquist)
    for name, law in LAWS.items():
        assert law.settings_of(sc) is getattr(sc, law.key)
        assert type(make_controller(name, sc)) is law.cls


def test_control_never_imports_experiment():
    """The arrows run from experiment to control: no module of control/ imports experiment/."""
    for path in sorted(CONTROL.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                module = "." * node.level + (node.module or "")
                assert "experiment" not in module, f"{path.name} imports {module}"
            elif isinstance(node, ast.Import):
                assert not any("experiment" in a.name for a in node.names), path.name
