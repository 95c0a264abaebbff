"""Command line: `python -m forcefuse_arm run PLAN.csv -o LOG.csv [--config ARM.toml]
[--cell CELL.toml] [--payload-in-gravity-model] [--seed N] [--force]` (open loop, position
controlled), `python -m forcefuse_arm run-impedance PLAN.csv --calibration CAL.toml -o LOG.csv
[the same options] [--stiffness N/m] [--damping N·s/m] [--mass kg]` (closed loop: impedance
control with forcefuse's observer in the loop, `closed_loop.py`), and `python -m forcefuse_arm
cell --program P [--axis A] -o CELL.toml [--forcefuse BIN]` (the arm's cell description for
`forcefuse plan --cell`, from forcefuse's default cell of the program; see `cells.py`)."""

from __future__ import annotations

import argparse
import os
import sys

from .config import ConfigError, load_config
from .cells import APPROACHES, PROGRAMS, CellError, read_cell, write_arm_cell
from .logfile import write_log
from .plan import NoContactError, PlanError, read_plan
from .closed_loop import ClosedLoopError, ClosedLoopRun
from .run import ArmRun, OutOfReachError


def _world(args):
    """(config, surfaces, plan) of a `run` or `run-impedance` command."""
    if os.path.exists(args.output) and not args.force:
        raise SystemExit(f"error: {args.output} exists (use --force)")
    overrides = {"arm": {"payload_in_gravity_model": True}} if args.payload_in_gravity_model else None
    cfg = load_config(args.config, overrides)
    surfaces = read_cell(args.cell, cfg) if args.cell else None
    return cfg, surfaces, read_plan(args.plan)


def _run(args) -> int:
    cfg, surfaces, plan = _world(args)
    run = ArmRun(cfg, surfaces, seed=args.seed)
    try:
        cols = run.run(plan)
    finally:
        run.close()
    write_log(cols, args.output)
    print(f"wrote {args.output} ({len(cols['t'])} rows, {len(run.fires)} guard fires)")
    return 0


def _run_impedance(args) -> int:
    cfg, surfaces, plan = _world(args)
    impedance = {k: v for k, v in (("stiffness_n_per_m", args.stiffness), ("damping_ns_per_m", args.damping),
                                   ("mass_kg", args.mass)) if v is not None}
    run = ClosedLoopRun(cfg, surfaces, seed=args.seed)
    try:
        cols = run.run_closed_loop(plan, args.calibration, impedance)
    finally:
        run.close()
    write_log(cols, args.output)
    print(f"wrote {args.output} ({len(cols['t'])} rows, impedance control, online estimate fx_hat fy_hat fz_hat)")
    return 0


def _world_options(p) -> None:
    p.add_argument("plan", help="plan CSV (forcefuse plan v1)")
    p.add_argument("-o", "--output", required=True, help="log CSV to write")
    p.add_argument("--config", help="arm world TOML (defaults: forcefuse_arm/config.py)")
    p.add_argument("--cell", help="forcefuse cell TOML: its [[surface]] tables become screens")
    p.add_argument("--payload-in-gravity-model", action="store_true",
                   help="the servo's gravity compensation includes the tool (default: arm only)")
    p.add_argument("--seed", type=int, help="noise seed (overrides the config's `seed`)")
    p.add_argument("--force", action="store_true", help="overwrite the output")


def _cell(args) -> int:
    if os.path.exists(args.output) and not args.force:
        raise SystemExit(f"error: {args.output} exists (use --force)")
    cell = write_arm_cell(args.forcefuse, args.output, args.program, args.axis, load_config(args.config))
    print(f"wrote {args.output} (start {cell['start_position_m']}, {len(cell.get('surface', []))} surfaces)")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m forcefuse_arm", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="execute a plan on the PyBullet arm and write a SPEC §8 log")
    _world_options(r)
    r.set_defaults(func=_run)
    i = sub.add_parser("run-impedance", help="run a desired trajectory (`forcefuse plan --program "
                       "experiment`) under impedance control with forcefuse's observer in the loop")
    _world_options(i)
    i.add_argument("--calibration", required=True, help="forcefuse calibration TOML of this arm")
    i.add_argument("--stiffness", type=float, help="target stiffness K_d, N/m (default: forcefuse's, 1000)")
    i.add_argument("--damping", type=float, help="target damping D_d, N·s/m (default: forcefuse's, 600)")
    i.add_argument("--mass", type=float, help="target mass M_d, kg (default: forcefuse's, 10)")
    i.set_defaults(func=_run_impedance)
    c = sub.add_parser("cell", help="the arm's cell description for `forcefuse plan --cell`")
    c.add_argument("--program", required=True, choices=list(PROGRAMS))
    c.add_argument("--axis", choices=list(APPROACHES), help="approach (free-contact, experiment)")
    c.add_argument("-o", "--output", required=True, help="cell TOML to write")
    c.add_argument("--config", help="arm world TOML (its tool mass and accelerometers)")
    c.add_argument("--forcefuse", default="forcefuse", help="the forcefuse CLI (default: on PATH)")
    c.add_argument("--force", action="store_true", help="overwrite the output")
    c.set_defaults(func=_cell)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (CellError, ClosedLoopError, ConfigError, PlanError, NoContactError, OutOfReachError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
