"""forcefuse's calibration on the arm from its measured signals (issue 11, "Done when"): the
arm's own calibration program, accelerometers mounted off the tool's axes (20–40 mrad, as a
real mount is), `forcefuse.calibrate` on the log. Bars: mass ≤ 0.2 %, sensitivities ≤ 0.5 %,
mounting rotation ≤ 2 mrad, offsets ≤ 0.01 m/s² (volts over the true sensitivity)."""

from __future__ import annotations

import copy
import tomllib

import forcefuse
import numpy as np
import pytest

from forcefuse_arm.config import DEFAULT_CONFIG
from forcefuse_arm.logfile import write_log
from forcefuse_arm.rotations import rpy_to_matrix
from helpers import run_plan
from plan_source import make_plan

#: The accelerometers' mountings (roll, pitch, yaw, rad), the scenario key world's.
MOUNTINGS = ([0.02, -0.015, 0.01], [-0.03, 0.02, 0.04])


@pytest.fixture(scope="module")
def misaligned(tmp_path_factory):
    """(the arm's accelerometer settings, the calibration file as a dict) of one run (seed 1)."""
    accels = copy.deepcopy(DEFAULT_CONFIG["accelerometer"])
    for acc, rpy in zip(accels, MOUNTINGS):
        acc["mounting_rpy_rad"] = rpy
    plan, surfaces, _ = make_plan("calibration")
    _, cols, _ = run_plan(plan, surfaces, seed=1, accelerometer=accels)
    d = tmp_path_factory.mktemp("calibration_misaligned")
    log = d / "cal_log.csv"
    write_log(cols, str(log))
    path = d / "cal.toml"
    forcefuse.calibrate(str(log)).save(str(path))
    with open(path, "rb") as f:
        return accels, tomllib.load(f)


def test_the_mass_is_within_0_2_percent(misaligned):
    _, cal = misaligned
    mass = DEFAULT_CONFIG["tool"]["mass_kg"]
    assert abs(cal["mass_kg"] / mass - 1.0) <= 0.002, cal["mass_kg"]


@pytest.mark.parametrize("j", [0, 1])
def test_each_accelerometer_is_calibrated_with_its_mounting(misaligned, j):
    accels, cal = misaligned
    truth, est = accels[j], cal["accelerometer"][j]
    r_true = rpy_to_matrix(truth["mounting_rpy_rad"])
    r_est = rpy_to_matrix(est["mounting_rpy_rad"])
    cos = np.clip((np.trace(r_true.T @ r_est) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    k = np.asarray(truth["sensitivity_v_per_mps2"])
    sens = np.abs(np.asarray(est["sensitivity_v_per_mps2"]) / k - 1.0)
    offset = np.abs((np.asarray(est["offset_v"]) - np.asarray(truth["offset_v"])) / k)
    print(f"accelerometer {j + 1}: mounting off by {angle * 1e3:.3f} mrad, "
          f"sensitivities {sens.max() * 100:.3f} %, offsets {offset.max():.4f} m/s²")
    assert angle <= 0.002
    assert sens.max() <= 0.005
    assert offset.max() <= 0.01


@pytest.mark.parametrize("j", [0, 1])
def test_each_accelerometer_is_calibrated_with_its_lever_arm(misaligned, j):
    """The lever arm from the tool's centre of mass (`lever_arm_m`, what the force sensor's
    inertial signal leaves to the rotations), from the reorientations of the arm's program:
    the accelerometers sit 30 mm beside the centre of mass (`position_m` − `com_offset_m`).
    Measured 2026-12-24: 5.3 and 3.7 mm off (standard errors 1.0–1.5 mm: the arm's calibrated
    sensor lags, 4.3 and 4.5 ms where both are 0, leave part of its dynamics in the rotations);
    the bar is 8 mm, a quarter of the lever arm."""
    accels, cal = misaligned
    truth = np.asarray(accels[j]["position_m"]) - np.asarray(DEFAULT_CONFIG["tool"]["com_offset_m"])
    est = np.asarray(cal["accelerometer"][j]["lever_arm_m"])
    se = np.asarray(cal["accelerometer"][j]["lever_arm_std_m"])
    off = float(np.linalg.norm(est - truth))
    print(f"accelerometer {j + 1}: lever arm {est * 1e3} mm (truth {truth * 1e3}), "
          f"se {se * 1e3} mm, off by {off * 1e3:.1f} mm")
    assert off <= 0.008


def test_the_compact_program_calibrates_the_arm(tmp_path):
    """`forcefuse plan --program calibration-compact` on the arm's cell: the arm's x model from
    its shorter steps has a small negative real discrete pole, which the calibration mirrors
    (and says so) instead of refusing the observer design; the mass stays within 0.2 %."""
    import subprocess

    from forcefuse_arm.plan import read_plan
    from plan_source import forcefuse_binary

    _, surfaces, cell = make_plan("calibration")
    plan_path = tmp_path / "plan_compact.csv"
    subprocess.run([forcefuse_binary(), "plan", "--program", "calibration-compact", "--cell", cell,
                    "-o", str(plan_path)], check=True, capture_output=True)
    plan = read_plan(str(plan_path))
    assert plan.phase[0] == "pose_b" and plan.phase[-1] == "pose_a"
    _, cols, _ = run_plan(plan, surfaces, seed=1)
    log = tmp_path / "cal_log.csv"
    write_log(cols, str(log))
    path = tmp_path / "cal.toml"
    forcefuse.calibrate(str(log)).save(str(path))
    with open(path, "rb") as f:
        cal = tomllib.load(f)
    mass = DEFAULT_CONFIG["tool"]["mass_kg"]
    assert abs(cal["mass_kg"] / mass - 1.0) <= 0.002, cal["mass_kg"]
    assert cal["robot_time_s"] < 22.0, cal["robot_time_s"]
    assert any("mirrored" in w for w in cal["warnings"]), cal["warnings"]
