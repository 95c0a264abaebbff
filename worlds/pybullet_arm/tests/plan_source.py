"""Where the tests' plans come from: ONE function, `make_plan`, to swap when `forcefuse plan`
exists (then: run `forcefuse plan --program … --cell CELL.toml -o PLAN.csv`, read it with
`read_plan`, and take the surfaces from the cell's `[[surface]]` tables).

Today it runs forcefuse's own simulator (`target/release/forcefuse simulate`, built if missing)
and turns its log into a plan (`forcefuse_arm.devplan`). The simulator's log is returned as well,
for the sign comparison.
"""

from __future__ import annotations

import functools
import os
import subprocess

from forcefuse_arm.devplan import plan_from_simulator_log, simulator_surfaces

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
FORCEFUSE = os.path.join(REPO, "target", "release", "forcefuse")
CACHE = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"forcefuse_arm_plans_{os.getuid()}")


def forcefuse_binary() -> str:
    """The forcefuse CLI, built with cargo if it is missing."""
    if not os.path.exists(FORCEFUSE):
        subprocess.run(["cargo", "build", "--release"], cwd=REPO, check=True)
    return FORCEFUSE


@functools.lru_cache(maxsize=None)
def make_plan(program: str, axis: str = "x"):
    """(plan, surfaces, simulator log path) of forcefuse's `program` (calibration | free-contact)."""
    os.makedirs(CACHE, exist_ok=True)
    log = os.path.join(CACHE, f"sim_{program}_{axis}.csv")
    cmd = [forcefuse_binary(), "simulate", "--program", program, "-o", log, "--force", "--seed", "1"]
    if program == "free-contact":
        cmd += ["--axis", axis]
    subprocess.run(cmd, check=True, capture_output=True)
    plan = plan_from_simulator_log(log)
    return plan, simulator_surfaces(program, plan.pref[0], axis=axis), log
