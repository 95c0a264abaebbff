"""The arm world's physics against SPEC §2: gravity at rest, Newton in motion and contact."""

import numpy as np
import pytest

from forcefuse_arm.rotations import quat_to_matrix
from forcefuse_arm.world import GRAVITY_W
from helpers import phases_upto, rows_of, run_plan, vec
from plan_source import make_plan


POSE_HOLDS = ("pose_a", "pose_b", "pose_c")


@pytest.fixture(scope="module")
def rest_run():
    plan, surfaces, _ = make_plan("calibration")
    # Up to the program's last pose hold (the compact program ends with pose A).
    last = max(POSE_HOLDS, key=lambda p: max(i for i, q in enumerate(plan.phase) if q == p))
    return run_plan(phases_upto(plan, last), surfaces)


@pytest.mark.parametrize("phase", ["pose_a", "pose_c", "pose_b"])
def test_at_rest_readings_match_gravity_from_the_logged_orientation(rest_run, phase):
    cfg, cols, _ = rest_run
    idx = rows_of(cols, phase)
    quats = vec(cols, "qw", "qx", "qy", "qz")[idx]
    # specific force at rest: f = R_WTᵀ(0 − g), from the logged (measured) orientation
    f = np.array([quat_to_matrix(q).T @ (-GRAVITY_W) for q in quats])
    m = cfg["tool"]["mass_kg"]
    u = vec(cols, "fx", "fy", "fz")[idx] - cfg["force_sensor"]["bias_n"]
    se = cfg["force_sensor"]["noise_std_n"] / np.sqrt(len(idx))
    err = np.mean(u - m * f, axis=0)
    assert np.all(np.abs(err) < 3 * se), f"{phase}: force error {err} N, 3 SE = {3 * se:.4f} N"
    for j, acc in enumerate(cfg["accelerometer"], start=1):
        volts = vec(cols, f"acc{j}_x", f"acc{j}_y", f"acc{j}_z")[idx]
        # identity mounting in the default config: V = K f + V0
        expected = np.asarray(acc["sensitivity_v_per_mps2"]) * f + acc["offset_v"]
        err = np.mean(volts - expected, axis=0)
        se = acc["noise_std_v"] / np.sqrt(len(idx))
        assert np.all(np.abs(err) < 3 * se), f"{phase} acc{j}: error {err} V, 3 SE = {3 * se:.2e} V"
    # the pose is really different in the three holds (gravity along another tool axis)
    assert np.max(np.abs(np.mean(f, axis=0))) > 9.0


@pytest.mark.parametrize("axis", ["x", "y", "z", "oblique"])
def test_newton_residual_is_the_sensor_noise_in_motion_and_contact(axis):
    plan, surfaces, _ = make_plan("free-contact", axis)
    cfg, cols, _ = run_plan(plan, surfaces)
    idx = np.array([i for i, p in enumerate(cols["phase"]) if p != "settle_b"])
    m = cfg["tool"]["mass_kg"]
    u = vec(cols, "fx", "fy", "fz")[idx] - cfg["force_sensor"]["bias_n"]
    f_com = vec(cols, "true_sfx", "true_sfy", "true_sfz")[idx]
    contact = vec(cols, "true_fx", "true_fy", "true_fz")[idx]
    # the run has real motion and real contact
    assert np.max(np.linalg.norm(contact, axis=1)) > 20.0
    assert np.max(np.abs(f_com - np.mean(f_com, axis=0))) > 1.0
    rms = np.sqrt(np.mean((u - m * f_com - contact) ** 2, axis=0))
    sigma = cfg["force_sensor"]["noise_std_n"]
    assert np.all(np.abs(rms / sigma - 1.0) < 0.10), f"residual RMS {rms} N vs noise {sigma} N"


def test_crossing_screens_stay_put_until_the_tool_touches_them():
    from forcefuse_arm.config import load_config
    from forcefuse_arm.world import ArmWorld

    plan, surfaces, _ = make_plan("calibration")
    assert len(surfaces) == 3
    world = ArmWorld(load_config(), surfaces)
    try:
        for _ in range(200):  # the arm held upright, far from the screens
            q, qd = world.joint_state()
            world.step(world.gravity_torques(q, True) - 500.0 * q - 20.0 * qd)
        assert np.max(np.abs(world.screen_displacements())) < 1e-9
    finally:
        world.close()
