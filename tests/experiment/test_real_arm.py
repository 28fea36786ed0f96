"""The real arm, all at once (docs/learning.md, "The real arm, all at once"): the default
``ilbc_practical`` and the ILC family on the ``realistic`` scenario -- three tapered sections on
the SCARA, extensor PMAs through 20 ms chambers, a 3 ms late, noisy, differentiated
measurement, a 0.3 kg payload, dry friction, PMAs that differ -- and on every arm of
``examples/arms/`` with the same actuator, variations and sensor (2 ms late on four sections),
on the realistic scenario's kind of reference (the upper part of each section's range, which
extensors can push along under the payload: pmarm.experiment.feasibility).

The criteria, over 21 trials: no trial aborted after trial 2, no sample at ``psi``, the RMS PMA
error on ``[rho, T]`` of trial 20 at most a tenth of trial 1's, and max ``|u|`` of trial 20 at
most 1.5x trial 1's. Each run of the default learner is a full 21-trial run: the reduction by
trial 20 is the property.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.experiment.robustness import on_real_arm

ARMS = Path(__file__).resolve().parents[2] / "examples" / "arms"


def real_arm(name: str) -> Scenario:
    """``name`` ("realistic" or an arm of examples/arms) with the realistic scenario's actuator,
    variations and sensor (2 ms late on four sections, 3 ms on fewer), on its kind of
    reference."""
    if name == "realistic":
        return Scenario.named("realistic")
    return on_real_arm(Scenario.from_toml(ARMS / f"{name}.toml")).replace(trials=21)


def test_the_realistic_scenario_is_its_own_arm_on_the_real_arm():
    real = Scenario.named("realistic")
    assert on_real_arm(Scenario.from_toml(ARMS / "three_sections_scara.toml")).replace(
        name="realistic") == real
    np.testing.assert_allclose(real.reference.offset[2::4], [0.26, 0.232, 0.193])
    np.testing.assert_allclose(real.reference.amplitude[2::4], [-0.03, -0.025, -0.02])
    four = on_real_arm(Scenario.from_toml(ARMS / "four_sections_fixed.toml"))
    assert four.sensor.delay == 0.002 and four.n_base == 0 and len(four.reference.offset) == 16
    with pytest.raises(ValueError, match="sc must be a pmarm.Scenario"):
        on_real_arm("realistic")
    own = Scenario.paper_1khz()  # the reference's other settings are kept
    own = own.replace(reference=own.reference.replace(F_id=2.0, H=0.3))
    kept = on_real_arm(own).reference
    assert (kept.F_id, kept.H) == (2.0, 0.3) and kept.omega == own.reference.omega


_RUNS: dict = {}


def run(name: str, controller: str, trials: int = 21):
    key = (name, controller, trials)
    if key not in _RUNS:
        _RUNS[key] = run_trials(real_arm(name), controller, trials=trials)
    return _RUNS[key]


def figures(ds) -> dict:
    m = metrics(ds)
    rms, u = m["rms_s1_pma"].values, np.fmax(m["max_u_pma"].values, m["max_u_scara"].values)
    status = [str(s) for s in ds["status"].values]
    last = min(19, rms.size - 1)  # trial 20, or the last of a shorter run
    return {"aborted": [k + 1 for k, s in enumerate(status) if s != "ok"],
            "at_psi": int(m["psi_violations"].sum()), "reduction": rms[0] / rms[last],
            "u_ratio": u[last] / u[0], "rms": rms}


# (three_sections_scara on the real arm is the realistic scenario itself: the test above)
@pytest.mark.parametrize("name", ["realistic", "one_section_fixed", "one_section_scara",
                                  "three_sections_fixed", "four_sections_fixed",
                                  "four_sections_scara"])
def test_the_default_learner_holds_on_the_real_arm(name):
    """Measured (RMS trial 1 -> 20): realistic 2.7 -> 0.08 mm (34x), the arms 22-41x, max |u|
    0.98-1.09x trial 1's, no trial aborted, no sample at psi."""
    f = figures(run(name, "ilbc_practical"))
    assert not [k for k in f["aborted"] if k > 2], f
    assert f["at_psi"] == 0, f
    assert f["reduction"] >= 10.0, f
    assert f["u_ratio"] <= 1.5, f


def test_the_default_learner_holds_on_the_real_arm_on_mujoco():
    """The realistic scenario on the MuJoCo arm (its disk chains, tendons with per-PMA stiffness
    and rest length, friction loss, a welded payload). Measured: RMS 6.06 -> 0.30 mm (20x), no
    trial aborted, no sample at psi, max |u| 1.00x trial 1's."""
    pytest.importorskip("mujoco")
    ds = run_trials(Scenario.named("realistic").replace(plant="mujoco"), "ilbc_practical",
                    trials=21)
    f = figures(ds)
    assert not [k for k in f["aborted"] if k > 2], f
    assert f["at_psi"] == 0, f
    assert f["reduction"] >= 10.0, f
    assert f["u_ratio"] <= 1.5, f


@pytest.mark.parametrize("controller", ["ilc_pd", "ilc_norm_optimal"])
def test_the_ilc_family_completes_the_real_arm_and_learns(controller):
    """No trial diverges (the family has no barrier: samples at psi are counted, not stopped
    at) and each learns >= 5x. Eight trials show it (measured RMS reduction by trial 8:
    ilc_pd 23x, ilc_norm_optimal 24x; by trial 20, 124x and 58x, docs/learning.md)."""
    ds = run("realistic", controller, trials=8)
    f = figures(ds)
    assert f["aborted"] == [], f
    assert f["reduction"] >= 5.0, f
    # what it learned and what it commanded stay inside what the PMAs make (the envelope: off,
    # ilc_norm_optimal learned 5.2x with its command growing 3.6x)
    A = ds.attrs["memory"].arrays
    assert np.all(A["u_ff"] >= A["u_lo"]) and np.all(A["u_ff"] <= A["u_hi"])
    assert np.isfinite(A["u_hi"][:, 2:]).all() and (A["u_lo"][:, 2:] == 0).all()
    # the envelope is the PMAs' force at p_max at the reference lengths, sample by sample
    sc = real_arm("realistic")
    model = sc.actuator.model(sc.arm)
    xg = np.clip(ds["x_ref"].values[-1][:-1, 2:], *model.length_range)
    np.testing.assert_allclose(A["u_hi"][:-1, 2:], model.force_range(xg)[1], rtol=1e-12)
