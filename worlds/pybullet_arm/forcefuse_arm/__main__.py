"""Command line: `python -m forcefuse_arm run PLAN.csv -o LOG.csv [--config ARM.toml]
[--cell CELL.toml] [--payload-in-gravity-model] [--seed N] [--force]`, and the development helper
`python -m forcefuse_arm plan-from-sim-log SIM_LOG.csv -o PLAN.csv --program P [--axis A]
--cell-out CELL.toml` (a plan and its surfaces from a `forcefuse simulate` log)."""

from __future__ import annotations

import argparse
import os
import sys
import tomllib

from .config import ConfigError, load_config
from .devplan import plan_from_simulator_log, simulator_surfaces
from .logfile import write_log, write_plan
from .plan import NoContactError, PlanError, read_plan
from .run import ArmRun, OutOfReachError


def read_cell_surfaces(path: str):
    """The `[[surface]]` tables (point_m, normal) of a forcefuse cell file."""
    with open(path, "rb") as f:
        cell = tomllib.load(f)
    return [{"point_m": s["point_m"], "normal": s["normal"]} for s in cell.get("surface", [])]


def _run(args) -> int:
    if os.path.exists(args.output) and not args.force:
        raise SystemExit(f"error: {args.output} exists (use --force)")
    overrides = {"arm": {"payload_in_gravity_model": True}} if args.payload_in_gravity_model else None
    cfg = load_config(args.config, overrides)
    surfaces = read_cell_surfaces(args.cell) if args.cell else None
    plan = read_plan(args.plan)
    run = ArmRun(cfg, surfaces, seed=args.seed)
    try:
        cols = run.run(plan)
    finally:
        run.close()
    write_log(cols, args.output)
    print(f"wrote {args.output} ({len(cols['t'])} rows, {len(run.fires)} guard fires)")
    return 0


def _plan_from_sim(args) -> int:
    plan = plan_from_simulator_log(args.log)
    write_plan(plan, args.output)
    surfaces = simulator_surfaces(args.program, plan.pref[0], args.tip, args.axis)
    with open(args.cell_out, "w") as f:
        f.write(f"sample_period_s = {plan.sample_period!r}\n")
        for s in surfaces:
            f.write("\n[[surface]]\n")
            f.write(f"point_m = [{', '.join(repr(float(v)) for v in s['point_m'])}]\n")
            f.write(f"normal = [{', '.join(repr(float(v)) for v in s['normal'])}]\n")
    print(f"wrote {args.output} ({len(plan)} rows) and {args.cell_out} ({len(surfaces)} surfaces)")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m forcefuse_arm", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="execute a plan on the PyBullet arm and write a SPEC §8 log")
    r.add_argument("plan", help="plan CSV (forcefuse plan v1)")
    r.add_argument("-o", "--output", required=True, help="log CSV to write")
    r.add_argument("--config", help="arm world TOML (defaults: forcefuse_arm/config.py)")
    r.add_argument("--cell", help="forcefuse cell TOML: its [[surface]] tables become screens")
    r.add_argument("--payload-in-gravity-model", action="store_true",
                   help="the servo's gravity compensation includes the tool (default: arm only)")
    r.add_argument("--seed", type=int, help="noise seed (overrides the config's `seed`)")
    r.add_argument("--force", action="store_true", help="overwrite the output")
    r.set_defaults(func=_run)
    d = sub.add_parser("plan-from-sim-log", help="development: a plan from a forcefuse simulator log")
    d.add_argument("log")
    d.add_argument("-o", "--output", required=True)
    d.add_argument("--program", required=True, choices=["calibration", "free-contact"])
    d.add_argument("--axis", default="x", choices=["x", "y", "z", "oblique"])
    d.add_argument("--tip", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"))
    d.add_argument("--cell-out", required=True, help="where to write the surfaces (cell TOML)")
    d.set_defaults(func=_plan_from_sim)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, PlanError, NoContactError, OutOfReachError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
