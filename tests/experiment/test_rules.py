"""The checks across fields: what docs/scenario.md says of them ("Checked across keys", "Also
checked") is their docstrings, and every one of them refuses a value that breaks it."""

from __future__ import annotations

import pytest

from pmarm import Scenario
from pmarm.control.practical import PracticalConfig
from pmarm.experiment.keys import reference_markdown, tables
from pmarm.experiment.rules import RULES
from pmarm.experiment.scenario import (
    BELOW_NYQUIST,
    CHANNEL_DEFAULTS,
    ActuatorConfig,
    ArmConfig,
    BarrierConfig,
    HardwareConfig,
    RecordConfig,
    ReferenceConfig,
    SectionConfig,
    SensorConfig,
)
from pmarm.plants.analytic import TipForce
from pmarm.plants.variations import PlantVariations

P = Scenario.paper()
PR = PracticalConfig()

#: (record, rule) -> ways to break it: (what builds the record, what the error says); a new
#: rule (of a new law's settings record too) gets its case here
BREAKS = {
    ("HardwareConfig", "limits_make_sense"): [
        (lambda: HardwareConfig(stale_after=0.5), r"hardware.stale_after must be >= 1 control"),
        (lambda: HardwareConfig(wait=1.0), r"hardware.wait must be < 1 control step"),
        (lambda: HardwareConfig(priority=100), r"hardware.priority must be 0..99")],
    ("HardwareConfig", "modbus_map_fits"): [
        (lambda: HardwareConfig(modbus_unit=248), r"hardware.modbus_unit must be a Modbus unit"),
        (lambda: HardwareConfig(modbus_measurements=65536),
         r"hardware.modbus_measurements must be a register address 0..65535")],
    ("SectionConfig", "range_in_order"): [
        (lambda: SectionConfig(l_min=0.2, l_max=0.1), "l_max must be greater than l_min")],
    ("SectionConfig", "rest_in_range"): [
        (lambda: SectionConfig(l_rest=0.5), r"l_rest must lie in \[l_min, l_max\]")],
    ("SectionConfig", "lengths_in_metres"): [
        (lambda: SectionConfig(d=35.0, l_min=165.0, l_max=265.0),
         r"d = 35 m: lengths are in metres .* 35 mm is 0.035 m"),
        (lambda: SectionConfig(l_min=0.165, l_max=265.0), r"l_max = 265 m: lengths are in metres")],
    ("ArmConfig", "one_connector_between_sections"): [
        (lambda: ArmConfig(connectors=(0.05, 0.05)), "connectors must have 1 entries")],
    ("ArmConfig", "_shorthand_not_mixed"): [
        (lambda: ArmConfig.from_dict({"n_sections": 2, "sections": [{}]}),
         "n_sections belongs to the shorthand for identical sections"),
        (lambda: ArmConfig.from_dict({"connector": 0.05, "connectors": [0.05]}),
         "give connector .* or connectors .*, not both")],
    ("ReferenceConfig", "axis_not_zero"): [
        (lambda: ReferenceConfig(axis=(0.0, 0.0, 0.0)), "axis must be a non-zero vector")],
    ("TipForce", "direction_not_zero"): [
        (lambda: TipForce(direction=(0.0, 0.0, 0.0)), "direction must be a non-zero vector")],
    ("BarrierConfig", "shrinks"): [
        (lambda: BarrierConfig(psi0=0.005, psi_inf=0.01), "psi0 must be >= psi_inf")],
    ("PracticalConfig", "beta_below_2"): [(lambda: PR.replace(beta=2.0), "beta must be < 2")],
    ("PracticalConfig", "learning_below_twice_k2"): [
        (lambda: PR.replace(k2=5.0, L=(7.5, 10.0)), r"L\[1\] must be < 2\*k2 = 10")],
    ("PracticalConfig", "bounds_in_order"): [
        (lambda: PR.replace(k_bounds=(5.0, 1.0)), "k_bounds must be .* low < high")],
    ("PracticalConfig", "worse_above_1"): [(lambda: PR.replace(worse=1.0), "worse must be > 1")],
    ("PracticalConfig", "growth_at_least_1"): [
        (lambda: PR.replace(growth=0.9), "growth must be >= 1")],
    ("PracticalConfig", "shrink_below_1"): [
        (lambda: PR.replace(shrink=1.0), r"shrink must be in \(0, 1\)")],
    ("PracticalConfig", "first_guess_in_bounds"): [
        (lambda: PR.replace(k_axial=2e5), "k_axial .* must lie in k_bounds")],
    ("Scenario", "channels_fit_the_arm"): [
        (lambda: P.replace(q0=(0.19,) * 3), r"q0 must have 10 entries \(2 SCARA joints \+ 4 PMAs"),
        (lambda: P.replace(practical=P.practical.replace(L=(1.0,) * 4)),
         "practical.L must have 10 entries")],
    ("Scenario", "variations_fit_the_arm"): [
        (lambda: P.replace(variations=PlantVariations(stiffness_scale=(1.0,) * 3)),
         r"variations.stiffness_scale has 3 entries; each takes 8"),
        (lambda: P.replace(variations=PlantVariations(rest_offset=(0.0,) * 9)),
         r"variations.rest_offset has 9 entries"),
        (lambda: P.replace(plant="mujoco", variations=PlantVariations(hardening=1.0)),
         r"variations.hardening = 1.0 needs plant = \"analytic\""),
        (lambda: P.replace(variations=PlantVariations(tip_force_std=(1.0, 0.0, 0.0),
                                                      tip_force_bandwidth=1500.0)),
         r"tip_force_bandwidth = 1500 Hz must be below the plant's Nyquist frequency"),
        (lambda: P.replace(variations=PlantVariations(rest_offset=(0.2,) * 8)),
         r"PMA 1's rest length 0.19 m \+ variations.rest_offset\[0\] \(0.2\)")],
    ("PlantVariations", "a_payload_is_a_body"): [
        (lambda: PlantVariations(payload_inertia=(1e-4, 1e-4, 1e-4)), "needs a payload_mass > 0"),
        (lambda: PlantVariations(payload_mass=1.0, payload_inertia=(1e-4, 1e-4, 1e-3)),
         "is no body's")],
    ("PlantVariations", "spread_below_one"): [
        (lambda: PlantVariations(stiffness_spread=1.0), "stiffness_spread must be < 1"),
        (lambda: PlantVariations(stiffness_drift=-1.5), "stiffness_drift must be > -1")],
    ("Scenario", "dt_divides_the_trial"): [
        (lambda: P.replace(T=1.00025), "dt must divide T")],
    ("Scenario", "physics_steps_divide_dt"): [
        (lambda: P.replace(physics_dt=3e-4), "dt must be an integer multiple of physics_dt")],
    ("Scenario", "reconstruction_inside_the_trial"): [
        (lambda: P.replace(rho=6.0), "rho must be smaller than T"),
        (lambda: P.replace(rho=5e-4), "rho must span at least two control steps")],
    ("Scenario", "lengths_in_range"): [
        (lambda: P.replace(q0=(0.0, 0.0) + (0.3,) * 8), r"q0\[2\] \(PMA 1, section 1\) must lie"),
        (lambda: P.replace(reference=P.reference.replace(offset=(0.0, 0.0) + (0.25,) * 8)),
         r"reference.offset\[2\] \+- reference.amplitude\[2\] .* outside the section's range")],
    ("Scenario", "barrier_holds"): [
        (lambda: P.replace(ilbc=P.ilbc.replace(Q1=1.0)), r"ilbc.Q1 must be >= sup\|psi'/psi\|"),
        (lambda: P.replace(practical=P.practical.replace(Q1=1.0)), "practical.Q1 must be >=")],
    ("Scenario", "actuator_stage_fits"): [
        (lambda: P.replace(actuator=ActuatorConfig(kind="pma", end_length=0.2)),
         r"^actuator\.length_range .* end_length < l_min"),
        (lambda: P.replace(actuator=ActuatorConfig(kind="pma", thread_length=0.3)),
         r"actuator\.thread_length must be > sqrt\(3\) \(l_max - end_length\)"),
        (lambda: P.replace(actuator=ActuatorConfig(kind="pma", tau_model=0.2)),
         r"actuator\.tau_model = 0.2 s is too long .*a\(tau\) / a\(tau_model\) = 9.89 > 1.5")],
    ("Scenario", "sensor_delay_fits"): [
        (lambda: P.replace(sensor=SensorConfig(delay=3e-4)),
         "sensor.delay must be a whole number of control steps"),
        (lambda: P.replace(sensor=SensorConfig(delay=5.0)), "sensor.delay = 5 s must be shorter")],
    ("Scenario", "kept_samples_end_at_T"): [
        (lambda: P.replace(record=RecordConfig(every=3)), "record.every must divide")],
    ("Scenario", "below_nyquist"): [
        (lambda: P.replace(practical=P.practical.replace(f_learn=1000.0)),
         "practical.f_learn must be below the Nyquist frequency"),
        (lambda: P.replace(ilc_gradient=P.ilc_gradient.replace(cutoff=2000.0)),
         "ilc_gradient.cutoff must be below")],
}


def _rules():
    """(record, rule) of every rule of every table of the scenario, in order."""
    out = []
    for table in tables():
        for fn in (*table.cls.rules, *table.cls.table_rules):
            out.append((table.cls.__name__, fn.__name__))
    return list(dict.fromkeys(out))


def test_every_rule_has_a_case_that_breaks_it():
    assert set(_rules()) == set(BREAKS)


@pytest.mark.parametrize("where", list(BREAKS), ids=lambda w: ".".join(w))
def test_each_rule_refuses_a_value_that_breaks_it(where):
    for make, match in BREAKS[where]:
        with pytest.raises(ValueError, match=match):
            make()


def test_what_the_reference_says_is_the_rules_docstrings():
    text = reference_markdown()
    for table in tables():
        rules = (*table.cls.rules, *table.cls.table_rules)
        assert table.cls.also_checked == tuple(fn.prose for fn in rules)
        for fn in rules:
            assert fn.__doc__ and f"- {fn.prose}" in text
    assert Scenario.rules == RULES
    # the lists of keys in two of them follow the registered laws' settings records
    channels = ", ".join(f"`{path}`" for path, _, _ in CHANNEL_DEFAULTS)
    assert f"every per-channel setting ({channels}) has one entry" in Scenario.also_checked[0]
    assert "`practical.bending_stiffness`" in channels and "`pd.P`" in channels
    nyquist = ", ".join(f"`{path}`" for path in BELOW_NYQUIST)
    assert Scenario.also_checked[-1].startswith(f"{nyquist} are below the Nyquist")
    assert "`ilc_gradient.cutoff`" in nyquist


def test_the_paper_scenario_keeps_every_rule():
    for fn in RULES:
        fn(P)  # none raises
