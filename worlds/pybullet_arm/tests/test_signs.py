"""Every channel responds with the same sign as forcefuse's own simulator on the same plan: in
windows where the motion does one thing (speeding up, pressing, stepping up), the change of each
channel from rest has the same sign in both worlds wherever both respond (the tools differ, 4 kg
here, 13 kg there, so magnitudes differ)."""

import numpy as np
import pytest

from forcefuse_arm.logfile import read_log
from helpers import phase_range, run_plan
from plan_source import make_plan, simulator_log

CHANNELS = ["fx", "fy", "fz", "p_x", "p_y", "p_z"] + [f"acc{j}_{a}" for j in (1, 2) for a in "xyz"]
# a response counts where its change from rest is at least this large
SCALE = {"f": 1.0, "p": 1e-3, "a": 0.01}
CASES = {
    # program, axis, first phase, last phase, rest rows, windows (phase, first row, rows),
    # channels that must be among the compared
    "free-contact y": (
        "free-contact", "y", "settle_b", "retreat", 125,
        [("accelerate", 0, 60), ("cruise", 0, 100), ("contact", 50, 130), ("slide", 0, 250)],
        {"fy", "p_y", "acc1_y", "acc2_y"},
    ),
    "calibration step_z": (
        "calibration", "x", "step_z", "step_z", 125,
        [("step_z", 125, 20), ("step_z", 150, 100)],
        {"fz", "p_z", "acc1_z", "acc2_z"},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_channel_signs_match_the_simulator(case):
    program, axis, first, last, n_rest, windows, needed = CASES[case]
    plan, surfaces, _ = make_plan(program, axis)
    sub, rows = phase_range(plan, first, last)
    cfg, arm, _ = run_plan(sub, surfaces)
    sim = {k: np.asarray(v[rows]) for k, v in read_log(simulator_log(program, axis)).items() if k != "phase"}
    # the simulator ran the same plan: its reference is the plan's, row for row (no guard fired
    # before these phases)
    for i, c in enumerate("xyz"):
        np.testing.assert_array_equal(sim[f"pref_{c}"], sub.pref[:, i])
    compared = set()
    for phase, start, length in windows:
        i0 = sub.phase.index(phase) + start
        w = slice(i0, i0 + length)
        for ch in CHANNELS:
            d_arm = np.mean(arm[ch][w]) - np.mean(arm[ch][:n_rest])
            d_sim = np.mean(sim[ch][w]) - np.mean(sim[ch][:n_rest])
            if min(abs(d_arm), abs(d_sim)) < SCALE[ch[0]]:
                continue
            assert np.sign(d_arm) == np.sign(d_sim), (
                f"{case}, {phase}[{start}:{start + length}]: {ch} changes by {d_arm:.4g} on the "
                f"arm, {d_sim:.4g} in the simulator"
            )
            compared.add(ch)
    assert needed <= compared, f"{case}: compared only {sorted(compared)}"
    # at rest, gravity through the readings: u − b and V − V0 have the simulator's signs
    offsets = {"fx": cfg["force_sensor"]["bias_n"][0], "fy": cfg["force_sensor"]["bias_n"][1],
               "fz": cfg["force_sensor"]["bias_n"][2]}
    for j, acc in enumerate(cfg["accelerometer"], start=1):
        for i, a in enumerate("xyz"):
            offsets[f"acc{j}_{a}"] = acc["offset_v"][i]
    big = 0
    for ch, off in offsets.items():
        s = np.mean(sim[ch][:n_rest]) - off
        r = np.mean(arm[ch][:n_rest]) - off
        if abs(s) > (5.0 if ch[0] == "f" else 0.2):
            assert np.sign(s) == np.sign(r), f"{case}: at rest {ch}: simulator {s:.3f}, arm {r:.3f}"
            big += 1
    assert big == 3, "gravity loads tool z: fz, acc1_z, acc2_z"
