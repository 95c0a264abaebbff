"""The Python package against the CLI: same calibration, same estimates, same plans, our errors."""

import math

import numpy as np
import pytest

import forcefuse
from conftest import read_csv


@pytest.fixture(scope="module")
def cal(data):
    return forcefuse.calibrate(data["cal_log"])


def floats(column):
    return np.array([float(v) for v in column])


def test_calibrate_gives_the_cli_calibration(cal, data):
    assert cal.to_toml() == data["cal_toml"].read_text()
    assert abs(cal.mass_kg / 13.0 - 1.0) < 0.002
    assert cal.force_bias_n.shape == (3,)
    d = cal.to_dict()
    assert d["mass_kg"] == cal.mass_kg
    assert list(cal.force_bias_n) == d["force_bias_n"]
    assert len(d["accelerometer"]) == cal.accelerometers == 2
    assert "axis" in d and set(d["axis"]) == {"x", "y", "z"}
    report = cal.report()
    assert report == data["cal_report"].read_text()
    assert report.startswith("# Calibration report")
    assert f"{cal.mass_kg:.6f}" in report


def test_calibration_settings(data):
    tuned = forcefuse.calibrate(data["cal_log"], tuning={"transient_threshold_sigma": 5.0})
    assert tuned.to_dict()["tuning"]["transient_threshold_sigma"] == 5.0
    with pytest.raises(forcefuse.ForcefuseError, match="tuning: unknown field `bogus`"):
        forcefuse.calibrate(data["cal_log"], tuning={"bogus": 1.0})
    with pytest.raises(
        forcefuse.ForcefuseError,
        match="accelerometer count: the log has 2 accelerometer.*expects 3",
    ):
        forcefuse.calibrate(data["cal_log"], accelerometers=3)


def test_load_save_roundtrip_and_save_refuses_overwrite(cal, data, tmp_path):
    loaded = forcefuse.Calibration.load(data["cal_toml"])
    assert loaded.to_dict() == cal.to_dict()
    path = tmp_path / "c.toml"
    loaded.save(path)
    with pytest.raises(forcefuse.ForcefuseError, match="exists; pass --force to overwrite it"):
        loaded.save(path)
    loaded.save(path, force=True)
    assert forcefuse.Calibration.load(str(path)).to_toml() == cal.to_toml()
    with pytest.raises(forcefuse.ForcefuseError, match="loaded from a file"):
        loaded.report()


def test_observe_equals_the_cli_output(cal, data):
    est = forcefuse.observe(cal, data["log"])
    cli = read_csv(data["est"])
    assert list(est) == list(cli)
    assert list(est)[:4] == ["t", "fx_hat", "fy_hat", "fz_hat"]
    assert "fx_lowpass" in est
    for name, column in cli.items():
        assert isinstance(est[name], np.ndarray) and est[name].dtype == np.float64
        np.testing.assert_allclose(est[name], floats(column), rtol=0, atol=1e-12, err_msg=name)


def test_per_sample_loop_equals_observe_offline(cal, data):
    log = read_csv(data["log"])
    col = lambda *names: np.column_stack([floats(log[n]) for n in names])
    t = floats(log["t"])
    pref = col("pref_x", "pref_y", "pref_z")
    pos = col("p_x", "p_y", "p_z")
    quat = col("qw", "qx", "qy", "qz")
    force = col("fx", "fy", "fz")
    acc = np.stack([col(f"acc{j}_x", f"acc{j}_y", f"acc{j}_z") for j in (1, 2)], axis=1)
    offline = forcefuse.observe(cal, data["log"])
    obs = cal.observer()
    tool = np.empty((len(t), 3))
    statuses = set()
    trusts, flags = [], []
    for k in range(len(t)):
        # NumPy rows on even samples, lists on odd ones: both are accepted.
        args = (pos[k], quat[k], force[k], acc[k])
        if k % 2:
            args = tuple(a.tolist() for a in args)
        out = obs.update(t[k], *args)
        obs.propagate(pref[k])
        tool[k] = out.force_tool
        statuses.add(out.status)
        trusts.extend(out.trust)
        flags.append(out.flags)
        assert out.transient == tuple(bool(out.flags & (1 << i)) for i in range(3))
        world = out.force_world
        assert world.shape == (3,)
    for i, axis in enumerate("xyz"):
        np.testing.assert_allclose(tool[:, i], offline[f"f{axis}_hat"], rtol=0, atol=1e-12)
    # The impact of the free-contact run is a transient.
    assert statuses == {"steady", "transient"}
    # The new per-sample fields agree with the offline columns.
    assert 0.0 <= min(trusts) and max(trusts) <= 1.0
    np.testing.assert_array_equal(np.array(flags, dtype=float), offline["status"])
    # Contact hold: the estimate along x carries the contact (~29 N).
    hold = [k for k, p in enumerate(log["phase"]) if p == "contact_hold"]
    assert np.linalg.norm(tool[hold[len(hold) // 2]]) > 20.0


@pytest.mark.parametrize("program,axis", [("calibration", None), ("free-contact", "x")])
def test_plan_equals_the_cli_plan(cli, data, program, axis):
    out = data["dir"] / f"plan_{program}.csv"
    cli("plan", "--program", program, *(["--axis", axis] if axis else []), "-o", out, "--force")
    expected = read_csv(out)
    got = forcefuse.plan(program, axis=axis)
    assert list(got) == list(expected)
    assert got["phase"] == expected["phase"]
    guard = [float(v) if v else math.nan for v in expected["guard_force_n"]]
    np.testing.assert_array_equal(got["guard_force_n"], np.array(guard))
    for name in list(expected)[:8]:
        np.testing.assert_array_equal(got[name], floats(expected[name]), err_msg=name)
    if program == "calibration":
        assert np.isfinite(got["guard_force_n"]).any()


CELL = """\
sample_period_s = 0.004
start_position_m = [0.8, 0.0, 0.6]
start_orientation_wxyz = [0.0, 1.0, 0.0, 0.0]
max_speed_m_per_s = 0.45
max_acceleration_m_per_s2 = 15.0
max_angular_speed_rad_per_s = {angular}
accelerometers = 2
[tool]
tip_offset_m = [0.0, 0.0, 0.0]
approximate_mass_kg = 13.0
"""


def test_plan_reads_a_cell_file(cli, data):
    cell = data["dir"] / "cell.toml"
    cell.write_text(CELL.format(angular=2.5))
    out = data["dir"] / "plan_cell.csv"
    cli("plan", "--program", "calibration", "--cell", cell, "-o", out, "--force")
    got = forcefuse.plan("calibration", cell=cell)
    expected = read_csv(out)
    assert got["phase"] == expected["phase"]
    assert not any(p.startswith("contact") for p in got["phase"])
    np.testing.assert_array_equal(got["pref_z"], floats(expected["pref_z"]))
    # Limits are checked: a slower cell cannot run the calibration's pose changes.
    slow = data["dir"] / "slow_cell.toml"
    slow.write_text(CELL.format(angular=1.0))
    with pytest.raises(
        forcefuse.ForcefuseError, match="exceeds the cell's `max_angular_speed_rad_per_s` = 1"
    ):
        forcefuse.plan("calibration", cell=slow)
    with pytest.raises(forcefuse.ForcefuseError, match="surface"):
        forcefuse.plan("free-contact", axis="x", cell=cell)


def test_errors_raise_with_our_message(cal, data, tmp_path):
    assert issubclass(forcefuse.ForcefuseError, ValueError)
    missing = tmp_path / "missing.csv"
    with pytest.raises(forcefuse.ForcefuseError, match=f"reading {missing}"):
        forcefuse.calibrate(missing)
    with pytest.raises(forcefuse.ForcefuseError, match="calibrating from .*phase"):
        forcefuse.calibrate(data["log"])
    bad = tmp_path / "bad.toml"
    bad.write_text("mass_kg = 'heavy'\n")
    with pytest.raises(forcefuse.ForcefuseError, match="bad.toml"):
        forcefuse.Calibration.load(bad)
    with pytest.raises(forcefuse.ForcefuseError, match="axis applies"):
        forcefuse.plan("calibration", axis="x")
    with pytest.raises(forcefuse.ForcefuseError, match="needs axis"):
        forcefuse.plan("free-contact")
    with pytest.raises(forcefuse.ForcefuseError, match="approach must be x, y, z or oblique"):
        forcefuse.plan("free-contact", axis="w")
    obs = cal.observer()
    q, acc = [0.0, 1.0, 0.0, 0.0], np.full((2, 3), 2.5)
    with pytest.raises(forcefuse.ForcefuseError, match="the calibration has 2, got 1"):
        obs.update(0.0, [0.8, 0, 0.6], q, [0, 0, -120], [[2.5, 2.5, 2.5]])
    with pytest.raises(forcefuse.ForcefuseError, match=r"expected shape \(2, 3\)"):
        obs.update(0.0, [0.8, 0, 0.6], q, [0, 0, -120], np.zeros((3, 3)))
    with pytest.raises(forcefuse.ForcefuseError, match="position: expected 3 values, got 2"):
        obs.update(0.0, np.array([0.8, 0.0]), q, [0, 0, -120], acc)
    with pytest.raises(forcefuse.ForcefuseError, match="not a unit quaternion"):
        obs.update(0.0, [0.8, 0, 0.6], [1.0, 1.0, 0.0, 0.0], [0, 0, -120], acc)
    with pytest.raises(forcefuse.ForcefuseError, match=r"non-finite force in the sample at t = 0.5 s"):
        obs.update(0.5, [0.8, 0, 0.6], q, [0, math.nan, -120], acc)
    with pytest.raises(forcefuse.ForcefuseError, match="impedance setting stiffness_n_per_m"):
        cal.impedance_controller(stiffness_n_per_m=-1.0)


def test_impedance_controller_per_sample(cal):
    ctl = cal.impedance_controller(stiffness_n_per_m=1000.0)
    assert ctl.settings()["stiffness_n_per_m"] == 1000.0
    assert ctl.lqr_gain.shape == (3, 3) and np.isfinite(ctl.lqr_gain).all()
    obs = cal.observer()
    q = np.array([0.0, 1.0, 0.0, 0.0])
    desired = np.array([0.8, 0.0, 0.6])
    # The readings of the tool at rest in pose B, touching nothing.
    bias = cal.force_bias_n
    d = cal.to_dict()
    f_tool = np.array([0.0, 0.0, -9.81])  # specific force R_WT^T (0, 0, 9.81), m/s², pose B
    force = f_tool * cal.mass_kg + bias
    volts = np.array(
        [np.array(a["offset_v"]) + np.array(a["sensitivity_v_per_mps2"]) * f_tool
         for a in d["accelerometer"]]
    )
    reference = desired
    for k in range(3000):
        out = obs.update(k * cal.sample_period_s, desired, q, force, volts)
        reference = ctl.command(desired, [20.0, 0.0, 0.0])
        obs.propagate(reference)
    # Under a constant 20 N along x the target impedance settles at x_c = −F/K.
    np.testing.assert_allclose(ctl.compliant_displacement, [-0.02, 0.0, 0.0], atol=1e-8)
    # The robot is held still, so the reference yields along −x by about the compliance and
    # stays on the other axes.
    assert reference[0] < desired[0] - 0.015
    np.testing.assert_allclose(reference[1:], desired[1:], atol=1e-4)
    assert out.force_world.shape == (3,)
