"""Where the tests' plans come from: `forcefuse plan` (target/release/forcefuse, built with cargo
if missing) on the arm's cell of the program (`forcefuse_arm.cells`), the same cell file the arm
takes its surfaces from. `simulator_log` runs forcefuse's own simulator on the same program for
the sign comparison: with the default scenario it executes the very plan the arm does (the arm's
cell of the calibration and of the runs along y and z differs from the default cell only in
what the planner does not use: the tool's approximate mass).
"""

from __future__ import annotations

import functools
import os
import subprocess
import tempfile

from forcefuse_arm.cells import make_plan as cell_plan
from forcefuse_arm.cells import read_cell

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
FORCEFUSE = os.path.join(REPO, "target", "release", "forcefuse")
CACHE = tempfile.mkdtemp(prefix="forcefuse_arm_plans_")


def forcefuse_binary() -> str:
    """The forcefuse CLI, built with cargo if it is missing."""
    if not os.path.exists(FORCEFUSE):
        subprocess.run(["cargo", "build", "--release"], cwd=REPO, check=True)
    return FORCEFUSE


@functools.lru_cache(maxsize=None)
def make_plan(program: str, axis: str = "x"):
    """(plan, surfaces, cell path) of the arm's `program` (calibration | free-contact) along `axis`."""
    plan, cell, _ = cell_plan(forcefuse_binary(), CACHE, program, None if program == "calibration" else axis)
    return plan, read_cell(cell), cell


@functools.lru_cache(maxsize=None)
def simulator_log(program: str, axis: str = "x") -> str:
    """Path of a log of forcefuse's simulator (default scenario, seed 1) running `program`."""
    log = os.path.join(CACHE, f"sim_{program}_{axis}.csv")
    cmd = [forcefuse_binary(), "simulate", "--program", program, "-o", log, "--force", "--seed", "1"]
    if program != "calibration":
        cmd += ["--axis", axis]
    subprocess.run(cmd, check=True, capture_output=True)
    return log
