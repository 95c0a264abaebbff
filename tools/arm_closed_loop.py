#!/usr/bin/env python3
"""The paper's experiments on the PyBullet arm under impedance control, forcefuse's observer in
the loop (issue 11: "never worse" on the arm, in the experiments' own logs).

    python3 tools/arm_closed_loop.py [--out DIR] [--forcefuse BIN] [--payload-in-gravity-model]
                                     [--calibration-program calibration|calibration-compact]

For the arm with arm-only gravity compensation (or, with `--payload-in-gravity-model`, the tool
in the servo's gravity model): the arm's calibration program (`forcefuse plan` on the arm's
cell, seed 1; the long program, or `--calibration-program calibration-compact`),
`forcefuse.calibrate` on its log, then the experiment's desired trajectory along
x, y, z and oblique (`forcefuse plan --program experiment` on the arm's cell) run closed loop
(`forcefuse_arm.run_closed_loop`, seed 2: forcefuse's observer and impedance controller in the
loop), `forcefuse observe` and `forcefuse score` on each log. Prints a Markdown table on stdout:
per experiment and phase, the RMS error on the experiment's axis of interest (SPEC §9, N) of the
observer and of naive-fused and their ratio, and the HF noise (> 25 Hz, contact) of both.
Needs target/release/forcefuse and `pip install ./python ./worlds/pybullet_arm`; the arm
package of this checkout is used (PYTHONPATH), not an installed copy. About 40 s.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(REPO, "worlds", "pybullet_arm"))

import forcefuse  # noqa: E402
from forcefuse_arm.cells import APPROACHES, make_plan, read_cell  # noqa: E402
from forcefuse_arm.closed_loop import run_closed_loop  # noqa: E402
from forcefuse_arm.config import load_config  # noqa: E402
from forcefuse_arm.logfile import write_log  # noqa: E402
from forcefuse_arm.plan import read_plan  # noqa: E402
from forcefuse_arm.run import ArmRun  # noqa: E402

CALIBRATION_SEED = 1
EXPERIMENT_SEED = 2
PHASES = ("free", "transition", "contact")


def score(binary: str, log: str, calibration: str, axis: str, out: str) -> dict[str, list[float]]:
    """`forcefuse observe` then `forcefuse score`: estimator → [free, transition, contact, HF]."""
    subprocess.run([binary, "observe", log, "--calibration", calibration, "-o", out, "--force"],
                   check=True, capture_output=True)
    r = subprocess.run([binary, "score", log, out, "--approach", axis],
                       check=True, capture_output=True, text=True)
    rows = {}
    for line in r.stdout.splitlines():
        f = line.split()
        if f and f[0] in ("observer", "naive_fused"):
            rows[f[0]] = [float(x) for x in f[1:5]]
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="directory for the logs (default: a temporary one)")
    ap.add_argument("--forcefuse", default=os.path.join(REPO, "target", "release", "forcefuse"))
    ap.add_argument("--payload-in-gravity-model", action="store_true")
    ap.add_argument("--calibration-program", choices=("calibration", "calibration-compact"),
                    default="calibration")
    args = ap.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="arm_closed_loop_")
    os.makedirs(out, exist_ok=True)
    overrides = {"arm": {"payload_in_gravity_model": True}} if args.payload_in_gravity_model else None
    cfg = load_config(overrides=overrides)

    plan, cell, _ = make_plan(args.forcefuse, out, "calibration", None, cfg)
    if args.calibration_program != "calibration":
        # The same cell, the other program.
        plan_path = os.path.join(out, f"plan_{args.calibration_program}.csv")
        subprocess.run([args.forcefuse, "plan", "--program", args.calibration_program, "--cell", cell,
                        "-o", plan_path, "--force"], check=True, capture_output=True)
        plan = read_plan(plan_path)
    run = ArmRun(cfg, read_cell(cell, cfg), seed=CALIBRATION_SEED)
    try:
        cols = run.run(plan)
    finally:
        run.close()
    cal_log = os.path.join(out, "calibration.csv")
    write_log(cols, cal_log)
    calibration = forcefuse.calibrate(cal_log)
    cal_path = os.path.join(out, "calibration.toml")
    calibration.save(cal_path, force=True)
    print(f"calibration: mass error {100 * (calibration.mass_kg / cfg['tool']['mass_kg'] - 1):+.3f} %",
          file=sys.stderr)

    gravity = "tool in the gravity model" if args.payload_in_gravity_model else "arm-only gravity compensation"
    print(f"PyBullet arm, {gravity}, closed loop (`{args.calibration_program}` program, "
          f"{calibration.robot_time_s:.1f} s of robot time, calibration seed {CALIBRATION_SEED}, "
          f"experiments seed {EXPERIMENT_SEED}):\n")
    print("| experiment | phase | observer (N) | naive-fused (N) | observer / naive-fused |")
    print("|---|---|--:|--:|--:|")
    for axis in APPROACHES:
        plan, cell, _ = make_plan(args.forcefuse, out, "experiment", axis, cfg)
        cols = run_closed_loop(plan, cal_path, cfg, read_cell(cell, cfg), seed=EXPERIMENT_SEED)
        log = os.path.join(out, f"experiment_{axis}.csv")
        write_log(cols, log)
        rows = score(args.forcefuse, log, cal_path, axis, os.path.join(out, f"estimates_{axis}.csv"))
        obs, nf = rows["observer"], rows["naive_fused"]
        for i, phase in enumerate(PHASES):
            print(f"| {axis if i == 0 else ''} | {phase} | {obs[i]:.3f} | {nf[i]:.3f} | {obs[i] / nf[i]:.2f} |")
        print(f"|  | HF > 25 Hz | {obs[3]:.3f} | {nf[3]:.3f} | "
              f"{20 * math.log10(nf[3] / obs[3]):.1f} dB below |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
