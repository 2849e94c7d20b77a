"""The report's "As the robot would see it" comparison (coopreach.studies.robots)."""

from __future__ import annotations

import numpy as np

from coopreach import scenarios
from coopreach.sim import available
from coopreach.studies import robots as robot_study


def test_the_robot_variant_switches_on_everything_a_real_arm_adds():
    sc = robot_study.robot_variant(scenarios.get("talos-arms"), 250.0)
    assert (sc.rate_hz, sc.saturate, sc.joint_damping, sc.joint_friction) == (
        250.0, "clip", "urdf", "urdf")
    assert sc.encoder_resolution_rad == 2 * np.pi / 2**16 and sc.velocity_filter_hz == 50.0
    kinds = {t.kind for t in sc.closed_loop().terms}
    assert {"joint_viscous_friction", "joint_coulomb_friction"} <= kinds  # Talos' URDF has both


def test_compare_rows_and_the_section_for_the_panda_pair():
    rows = robot_study.compare(["panda-pair"], t_final=1.0, rates=(1000.0,))
    ideal, robot = rows
    assert (ideal["variant"], robot["variant"]) == ("ideal", "robot @ 1000 Hz")
    assert ideal["clipped_fraction"] == 0.0 and ideal["storage_largest_rise_J"] == 0.0
    assert robot["backend"] == ("compiled" if available() else "python")
    # 1 s into the reach the two runs are within a few mm: the 1 kHz loop is nearly the
    # continuous one (measured 0.9 mm apart at 9 cm from the target); 5 mm says "the same
    # motion", not "identical"
    assert abs(robot["final_error_left_m"] - ideal["final_error_left_m"]) < 5e-3
    text = "\n".join(robot_study.section_lines(rows + [
        {"scenario": "x", "variant": "robot @ 10 Hz", "diverged": 0.5}]))
    assert "| panda-pair | robot @ 1000 Hz |" in text
    assert "| x | robot @ 10 Hz | diverged at 0.5 s |" in text


def test_the_rows_fit_report_json():
    """report.json holds {section: {row: figures}}: the comparison's rows must fit it."""
    import json

    from coopreach.studies.report import _jsonable
    rows = [{"scenario": "panda-pair", "variant": "ideal", "final_error_left_m": 1e-6,
             "settle_1mm_left_s": float("inf")},
            {"scenario": "panda-pair", "variant": "robot @ 10 Hz", "diverged": 0.5}]
    text = json.dumps(_jsonable({"as_the_robot_sees_it": robot_study.summary(rows)}))
    assert '"panda-pair [robot @ 10 Hz]": {"scenario": "panda-pair"' in text
