"""The arm under impedance control with forcefuse's observer in the loop (issue 10, item 1): the
arm's own calibration (its calibration program, `forcefuse.calibrate`), then the experiment's
desired trajectory along y (`forcefuse plan --program experiment --axis y` on the arm's cell)
run closed loop by `forcefuse_arm.closed_loop`.

The steady contact force is checked against the impedance law. At rest the law (31) is
K_d (p_d − y) = F (e = y − p_d, F the force on the screen); the screen is a spring k_s from the
plane, F = k_s (y − y_s), so F = d / (1/K_d + 1/k_s) with d = p_d − y_s the desired depth (40 mm:
33.3 N). The controller's static gain is 1 from the compliant target to the free robot's
position, but the arm's servo also yields to the contact force (its static stiffness k_servo,
which the calibration measures per axis: 8.6 kN/m along y), and (31) compensates that only in
part. With none of it compensated, the servo's compliance is in series: F = d / (1/K_d + 1/k_s +
1/k_servo) (30.4 N). The measured force must lie between the two, each with 3 % margin (the
screen's spring is exact, the servo stiffness is the calibration's estimate, its std 0.2 %).
"""

from __future__ import annotations

import json
import subprocess
import time

import forcefuse
import numpy as np
import pytest

from forcefuse_arm.closed_loop import ESTIMATE_COLUMNS, run_closed_loop
from forcefuse_arm.config import load_config
from forcefuse_arm.logfile import read_log, write_log
from forcefuse_arm.rotations import quat_to_matrix
from helpers import run_plan, vec
from plan_source import forcefuse_binary, make_plan

AXIS = "y"
#: After the impact, the contact must hold from this long on (s).
SETTLE_S = 0.3
#: Steady window: the last 0.25 s of the `contact` phase (the press held, before the slide).
STEADY_S = 0.25
#: Margin on the two bounds of the steady force (see the module doc).
MARGIN = 0.03


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    """The arm's calibration (seed 1), made once: (Calibration, path of its TOML file)."""
    d = tmp_path_factory.mktemp("closed_loop")
    plan, surfaces, _ = make_plan("calibration")
    _, cols, _ = run_plan(plan, surfaces, seed=1)
    log = d / "cal_log.csv"
    write_log(cols, str(log))
    cal = forcefuse.calibrate(str(log))
    path = d / "cal.toml"
    cal.save(str(path))
    return cal, path


@pytest.fixture(scope="module")
def experiment(calibration, tmp_path_factory):
    """The closed-loop run along y (seed 2): (log columns, log path, surface, plan)."""
    _, cal_path = calibration
    plan, surfaces, _ = make_plan("experiment", AXIS)
    t0 = time.perf_counter()
    cols = run_closed_loop(plan, cal_path, load_config(), surfaces, seed=2)
    print(f"closed-loop run: {len(plan)} samples in {time.perf_counter() - t0:.1f} s")
    path = tmp_path_factory.mktemp("closed_loop_run") / f"exp_{AXIS}.csv"
    write_log(cols, str(path))
    return read_log(str(path)), path, surfaces[0], plan


def normal_force(log, surface) -> np.ndarray:
    """The true force the tool exerts on the screen along its inward normal (N, ≥ 0 in contact):
    `true_f` (tool frame) into the world by the measured orientation (encoder noise 1e-6 rad)."""
    f_tool = vec(log, "true_fx", "true_fy", "true_fz")
    quats = vec(log, "qw", "qx", "qy", "qz")
    f_world = np.array([quat_to_matrix(q) @ f for q, f in zip(quats, f_tool)])
    return f_world @ -np.asarray(surface["normal"], dtype=float)


def test_the_run_completes_and_the_contact_is_made_and_kept(experiment):
    log, _, surface, plan = experiment
    assert len(log["t"]) == len(plan)
    assert log["phase"] == list(plan.phase)
    # the log's reference is the controller's, not the plan's: it yields once in contact
    np.testing.assert_array_equal(vec(log, "pdes_x", "pdes_y", "pdes_z"), plan.pref)
    contact = np.array([p == "contact" for p in log["phase"]])
    assert np.max(np.abs(vec(log, "pref_x", "pref_y", "pref_z")[contact] - plan.pref[contact])) > 0.02
    f = normal_force(log, surface)
    hit = np.flatnonzero(f > 0.0)
    assert hit.size, "no contact"
    impact = hit[0]
    after = impact + int(round(SETTLE_S / plan.sample_period))
    assert after < len(f) - 100
    print(f"impact at t = {log['t'][impact]:.3f} s; normal force from {SETTLE_S} s after it to the "
          f"end: min {f[after:].min():.2f} N, max {f[after:].max():.2f} N")
    assert f[after:].min() > 1.0, f"the tool bounced: {f[after:].min():.3f} N at t = {log['t'][after + np.argmin(f[after:])]:.3f} s"


def test_the_steady_contact_force_follows_the_impedance_law(experiment, calibration):
    log, _, surface, plan = experiment
    cal, _ = calibration
    cfg = load_config()
    n = -np.asarray(surface["normal"], dtype=float)
    rows = np.flatnonzero([p == "contact" for p in log["phase"]])
    steady = rows[-int(round(STEADY_S / plan.sample_period)):]
    depth = float(np.mean((vec(log, "pdes_x", "pdes_y", "pdes_z")[steady] - surface["point_m"]) @ n))
    # the target stiffness the run used (forcefuse's default), N/m
    k_d = cal.impedance_controller().settings()["stiffness_n_per_m"]
    k_s = cfg["screen"]["stiffness_n_per_m"]
    k_servo = cal.to_dict()["axis"][AXIS]["servo_stiffness_n_per_m"]
    law = depth / (1 / k_d + 1 / k_s)
    with_servo = depth / (1 / k_d + 1 / k_s + 1 / k_servo)
    f = normal_force(log, surface)[steady]
    y = vec(log, "true_px", "true_py", "true_pz")[steady] @ n
    p_d = vec(log, "pdes_x", "pdes_y", "pdes_z")[steady] @ n
    print(f"steady contact: {f.mean():.2f} ± {f.std():.3f} N; impedance law {law:.2f} N, with the "
          f"servo's compliance ({k_servo:.0f} N/m) in series {with_servo:.2f} N; "
          f"K_d (p_d − y) = {k_d * np.mean(p_d - y):.2f} N")
    assert abs(depth - 0.04) < 1e-9
    assert f.std() < 0.5, "the contact force has not settled"
    assert with_servo * (1 - MARGIN) <= f.mean() <= law * (1 + MARGIN)


def test_the_online_estimate_is_the_offline_observer_of_the_log(experiment, calibration):
    log, path, _, _ = experiment
    cal, cal_path = calibration
    offline = forcefuse.observe(forcefuse.Calibration.load(str(cal_path)), str(path))
    for c in ESTIMATE_COLUMNS:
        np.testing.assert_allclose(log[c], offline[c], rtol=0, atol=1e-9)
    # and the scores of the observer against the naive-fused baseline (reported, not asserted)
    ff = forcefuse_binary()
    est, score = path.with_name("est.csv"), path.with_name("score.json")
    subprocess.run([ff, "observe", "--calibration", str(cal_path), str(path), "-o", str(est), "--force"],
                   check=True, capture_output=True)
    out = subprocess.run([ff, "score", str(path), str(est), "--approach", AXIS, "--json", str(score), "--force"],
                         check=True, capture_output=True, text=True)
    print(out.stdout)
    report = json.loads(score.read_text())
    rms = {s["name"]: s["metrics"] for s in report["estimators"]}
    for phase in ("free", "transition", "contact"):
        o, nf = (rms[e][phase]["rms_n"][rms[e]["axis"]] for e in ("observer", "naive_fused"))
        print(f"{phase}: RMS observer {o:.3f} N, naive-fused {nf:.3f} N")


def test_run_impedance_command_writes_the_log_and_refuses_a_guarded_plan(calibration, tmp_path, capsys):
    from forcefuse_arm.__main__ import main
    from forcefuse_arm.logfile import write_plan
    from helpers import phases_upto

    _, cal_path = calibration
    plan, _, cell = make_plan("experiment", AXIS)
    short = phases_upto(plan, "accelerate")
    plan_path, log_path = tmp_path / "plan.csv", tmp_path / "log.csv"
    write_plan(short, str(plan_path))
    args = ["run-impedance", str(plan_path), "--cell", cell, "--calibration", str(cal_path), "-o", str(log_path),
            "--seed", "2"]
    assert main(args) == 0
    log = read_log(str(log_path))
    assert len(log["t"]) == len(short)
    names = list(log)
    for c in ["pref_x", "fz", "acc2_z", "pdes_x", "pdes_z", *ESTIMATE_COLUMNS, "true_fy", "true_pz"]:
        assert c in names
    assert names.index("fz_hat") < names.index("true_fx")
    # the same run through the Python API gives the same log
    api = run_closed_loop(short, cal_path, load_config(), make_plan("experiment", AXIS)[1], seed=2)
    np.testing.assert_array_equal(log["fy_hat"], api["fy_hat"])
    # a guarded plan (the calibration's) is refused with a clear error
    cal_plan, _, _ = make_plan("calibration")
    write_plan(cal_plan, str(plan_path))
    assert main(args[:-2] + ["--force"]) == 1
    assert "guarded plan" in capsys.readouterr().err


@pytest.mark.parametrize("approach", ["x", "y", "z", "oblique"])
def test_every_experiment_is_never_worse_than_naive_fused(approach, calibration, tmp_path):
    """Issue 11's bars in the paper's own experiments (impedance control, the observer in the
    loop), on the axis of interest: every phase at or below naive-fused, free motion and contact
    at most 0.6 × it, the HF noise in contact ≥ 6 dB below it. Measured (2026-12-25): worst free
    0.41, transition 0.96 (oblique), contact 0.51, HF 7.3 dB. With the controller's LQR on the
    observer's state the first command stepped by the payload's sag: z free motion 0.99,
    transition 1.01."""
    _, cal_path = calibration
    plan, surfaces, _ = make_plan("experiment", approach)
    cols = run_closed_loop(plan, cal_path, load_config(), surfaces, seed=2)
    path = tmp_path / f"exp_{approach}.csv"
    write_log(cols, str(path))
    ff = forcefuse_binary()
    est, score = tmp_path / "est.csv", tmp_path / "score.json"
    subprocess.run([ff, "observe", "--calibration", str(cal_path), str(path), "-o", str(est)],
                   check=True, capture_output=True)
    subprocess.run([ff, "score", str(path), str(est), "--approach", approach, "--json", str(score)],
                   check=True, capture_output=True)
    report = json.loads(score.read_text())
    rms = {s["name"]: s["metrics"] for s in report["estimators"]}
    obs, nf = rms["observer"], rms["naive_fused"]
    axis = obs["axis"]
    ratios = {p: obs[p]["rms_n"][axis] / nf[p]["rms_n"][axis] for p in ("free", "transition", "contact")}
    print(approach, {p: round(r, 3) for p, r in ratios.items()})
    assert all(r <= 1.0 for r in ratios.values()), ratios
    assert ratios["free"] <= 0.6 and ratios["contact"] <= 0.6, ratios
    hf = {e: rms[e]["hf_noise_n"][axis] for e in ("observer", "naive_fused")}
    assert 20 * np.log10(hf["naive_fused"] / hf["observer"]) >= 6.0, hf
