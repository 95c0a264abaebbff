"""The command line and the file formats: a plan file in, a SPEC §8 log out."""

import numpy as np
import pytest

from forcefuse_arm.__main__ import main
from forcefuse_arm.logfile import read_log, write_plan
from forcefuse_arm.plan import PlanError, read_plan
from helpers import phases_upto
from plan_source import make_plan


def test_run_writes_a_spec_log_from_a_plan_file(tmp_path):
    plan, surfaces, _ = make_plan("free-contact", "y")
    short = phases_upto(plan, "settle_b")
    plan_path, log_path, cell = tmp_path / "plan.csv", tmp_path / "log.csv", tmp_path / "cell.toml"
    write_plan(short, str(plan_path))
    assert np.array_equal(read_plan(str(plan_path)).pref, short.pref)
    s = surfaces[0]
    cell.write_text(f"[[surface]]\npoint_m = {list(map(float, s['point_m']))}\nnormal = {list(map(float, s['normal']))}\n")
    assert main(["run", str(plan_path), "-o", str(log_path), "--cell", str(cell), "--seed", "2"]) == 0
    log = read_log(str(log_path))
    head = "t pref_x pref_y pref_z p_x p_y p_z qw qx qy qz qref_w qref_x qref_y qref_z fx fy fz".split()
    assert list(log)[: len(head)] == head
    for name in ["tx", "acc1_x", "acc2_z", "phase", "true_fx", "true_fy", "true_fz"]:
        assert name in log
    assert len(log["t"]) == len(short)
    # refuses to overwrite without --force
    with pytest.raises(SystemExit):
        main(["run", str(plan_path), "-o", str(log_path)])


def test_plan_reader_names_a_missing_column(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,pref_x,pref_y,pref_z,qref_w,qref_x,qref_y,qref_z,phase\n0,0,0,0,1,0,0,0,a\n")
    with pytest.raises(PlanError, match="guard_force_n"):
        read_plan(str(path))


@pytest.mark.parametrize("axis", ["x", "oblique"])
def test_cell_moves_the_start_and_the_surface_of_the_runs_the_default_start_cannot_reach(tmp_path, axis):
    import tomllib

    from forcefuse_arm.cells import ARM_START_M
    from plan_source import forcefuse_binary

    path = tmp_path / "cell.toml"
    args = ["cell", "--program", "free-contact", "--axis", axis, "-o", str(path), "--forcefuse", forcefuse_binary()]
    assert main(args) == 0
    cell = tomllib.loads(path.read_text())
    assert cell["start_position_m"] == ARM_START_M[axis]
    assert cell["tool"]["approximate_mass_kg"] == 4.0
    (surface,) = cell["surface"]
    # the surface stays 0.435 m in front of the start, across the approach
    gap = np.dot(np.subtract(cell["start_position_m"], surface["point_m"]), surface["normal"])
    assert abs(gap - 0.435) < 1e-9
    # the plan of that cell starts there
    plan, _, _ = make_plan("free-contact", axis)
    np.testing.assert_allclose(plan.pref[0], ARM_START_M[axis], atol=1e-12)
