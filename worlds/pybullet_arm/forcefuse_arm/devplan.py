"""Development plans, until `forcefuse plan` exists: turn a log of forcefuse's own simulator
(`forcefuse simulate`) into a plan (its pref, its measured orientation as qref, its phases, no
guards), and give the surfaces that forcefuse's programs put in the cell (SPEC §7: walls on +x
and +y, a floor for z, relative to the tool tip in pose B). A test utility, not a planner.
"""

from __future__ import annotations

import numpy as np

from .logfile import read_log
from .plan import Plan, check_plan
from .rotations import quat_to_matrix

POSE_B = np.array([0.0, 1.0, 0.0, 0.0])  # tool pointing down
CAL_SCREEN_DISTANCE_M = 0.025  # CalibrationOptions::screen_distance_m
FREE_CONTACT_SURFACE_M = 0.5 * 0.3 * 0.5 + 0.3 * 1.2  # accelerate 0.5 s to 0.3 m/s, cruise 1.2 s


def plan_from_simulator_log(path: str) -> Plan:
    """The plan a forcefuse simulator log executed: pref, qref = measured orientation, phase."""
    log = read_log(path)
    n = len(log["t"])
    h = float(log["t"][1] - log["t"][0])
    qref = np.column_stack([log[c] for c in ("qw", "qx", "qy", "qz")])
    qref /= np.linalg.norm(qref, axis=1, keepdims=True)
    plan = Plan(
        t=np.arange(n) * h,
        pref=np.column_stack([log[c] for c in ("pref_x", "pref_y", "pref_z")]),
        qref=qref,
        phase=list(log["phase"]),
        guard=np.full(n, np.nan),
    )
    check_plan(plan, path)
    return plan


def approach_direction(axis: str) -> np.ndarray:
    """forcefuse's approach directions: +x, +y, −z, and `oblique` 30° from tool z toward tool x."""
    dirs = {"x": [1.0, 0.0, 0.0], "y": [0.0, 1.0, 0.0], "z": [0.0, 0.0, -1.0]}
    if axis == "oblique":
        th = np.pi / 6
        return quat_to_matrix(POSE_B) @ np.array([np.sin(th), 0.0, np.cos(th)])
    return np.array(dirs[axis])


def simulator_surfaces(program: str, start_m, tip_offset_m=(0.0, 0.0, 0.0), axis: str = "x"):
    """The surfaces forcefuse's `program` (calibration | free-contact) places, given the start
    position (m) and the tool tip (tool frame, m): a list of {"point_m", "normal"}."""
    tip_b = np.asarray(start_m, dtype=float) + quat_to_matrix(POSE_B) @ np.asarray(tip_offset_m)
    if program == "calibration":
        axes = ["x", "y", "z"]
        dist = CAL_SCREEN_DISTANCE_M
    elif program == "free-contact":
        axes = [axis]
        dist = FREE_CONTACT_SURFACE_M
    else:
        raise ValueError(f"unknown program `{program}`")
    out = []
    for a in axes:
        d = approach_direction(a)
        out.append({"point_m": list(tip_b + d * dist), "normal": list(-d)})
    return out
