"""The guard rule of the plan contract (GUARD.md), on the executor alone and on the arm."""

import math

import numpy as np
import pytest

from forcefuse_arm.plan import NoContactError, Plan, PlanError, PlanExecutor, check_plan
from helpers import run_plan

H = 0.004
P0 = np.array([0.8, 0.0, 0.6])
POSE_B = np.array([0.0, 1.0, 0.0, 0.0])


def smooth(x):
    return x**3 * (10 - 15 * x + 6 * x * x)


def guarded_plan(direction, travel=0.05, speed=0.015, guard=3.0):
    """phase contact_g: 0.2 s hold, 0.2 s smooth velocity ramp to `speed`, guarded move at `speed`
    over `travel`, 0.5 s hold, 1 s smooth move back to P0, 0.2 s hold."""
    d = np.asarray(direction, dtype=float)
    pts, guards = [P0] * 50, [math.nan] * 50
    s = 0.0
    for k in range(50):
        s += speed * H * smooth((k + 1) / 50)
        pts.append(P0 + d * s)
    guards += [math.nan] * 50
    start = pts[-1]
    n = int(round(travel / speed / H))
    pts += [start + d * speed * H * (k + 1) for k in range(n)]
    guards += [guard] * n
    end = pts[-1]
    pts += [end] * 125 + [end + (P0 - end) * smooth((k + 1) / 250) for k in range(250)] + [P0] * 50
    guards += [math.nan] * (125 + 250 + 50)
    rows = len(pts)
    return Plan(
        t=np.arange(rows) * H,
        pref=np.array(pts),
        qref=np.tile(POSE_B, (rows, 1)),
        phase=["contact_g"] * rows,
        guard=np.array(guards),
    )


def test_executor_fires_holds_and_blends_out_the_offset():
    plan = guarded_plan([0.0, 1.0, 0.0])
    ex = PlanExecutor(plan)
    refs, rows = [], []
    for k in range(10_000):
        u = np.array([0.0, 0.0, -39.0]) + (np.array([0.0, 5.0, 0.0]) if k >= 200 else 0.0)
        out = ex.step(u)
        if out is None:
            break
        refs.append(out[0])
        rows.append(out[3])
    refs = np.array(refs)
    assert ex.fires == [(200, "contact_g")]
    # row for row the plan until the fire, then the held reference
    assert np.array_equal(refs[:200], plan.pref[:200])
    assert rows[199] == 199
    np.testing.assert_allclose(refs[200], refs[199], atol=1e-12)
    first_after = 100 + int(round(0.05 / 0.015 / H))
    assert rows[200] == first_after
    np.testing.assert_allclose(refs[200 : 200 + 125], np.tile(refs[199], (125, 1)), atol=1e-12)
    # continuous, and back to the plan at the end of the phase
    assert np.max(np.linalg.norm(np.diff(refs, axis=0), axis=1)) < 0.0012
    np.testing.assert_allclose(refs[-1], P0, atol=1e-12)


def test_executor_reports_no_contact_with_phase_and_travel():
    ex = PlanExecutor(guarded_plan([0.0, 1.0, 0.0]))
    with pytest.raises(NoContactError, match=r"phase contact_g: no contact.*0\.04"):
        for _ in range(10_000):
            if ex.step(np.zeros(3)) is None:
                break


def test_plan_reader_rejects_a_guarded_phase_without_a_move_back():
    plan = guarded_plan([0.0, 1.0, 0.0])
    cut = 100 + int(round(0.05 / 0.015 / H)) + 125
    short = Plan(plan.t[:cut], plan.pref[:cut], plan.qref[:cut], plan.phase[:cut], plan.guard[:cut])
    with pytest.raises(PlanError, match="unguarded motion"):
        check_plan(short)


def test_guarded_approach_against_a_screen_fires_holds_and_is_continuous():
    plan = guarded_plan([0.0, 1.0, 0.0])
    wall = {"point_m": list(P0 + [0.0, 0.02, 0.0]), "normal": [0.0, -1.0, 0.0]}
    cfg, cols, fires = run_plan(plan, [wall], screen={"stiffness_n_per_m": 20000.0})
    assert len(fires) == 1
    k = fires[0][0]
    pref = np.column_stack([cols["pref_x"], cols["pref_y"], cols["pref_z"]])
    # the reference equals the plan until the fire, then holds for the plan's hold
    np.testing.assert_array_equal(pref[:k], plan.pref[:k])
    np.testing.assert_allclose(pref[k : k + 125], np.tile(pref[k - 1], (125, 1)), atol=1e-12)
    # it stopped near the wall (not at the end of the 50 mm move) with the guard's force
    assert 0.015 < pref[k, 1] - P0[1] < 0.03
    true_f = np.column_stack([cols["true_fx"], cols["true_fy"], cols["true_fz"]])
    assert np.linalg.norm(true_f[k]) > 1.0
    assert np.max(np.linalg.norm(true_f, axis=1)) < 30.0
    # continuous reference, back at the start at the end, contact released
    assert np.max(np.linalg.norm(np.diff(pref, axis=0), axis=1)) < 0.0012
    np.testing.assert_allclose(pref[-1], P0, atol=1e-12)
    assert np.linalg.norm(true_f[-1]) == 0.0
