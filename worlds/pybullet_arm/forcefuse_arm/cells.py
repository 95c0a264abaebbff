"""The arm's cell descriptions for `forcefuse plan` (docs/plans.md), and the plans made from them.

The plan source is forcefuse itself: `forcefuse plan --print-default-cell --program P [--axis A]`
gives the default cell of a program; `arm_cell` adapts it to the arm (its tool's mass, its servo
accelerometer count, and for the free-contact runs along x and oblique a start position
the arm can run from, surfaces moved with it), `make_plan` runs `forcefuse plan --cell` on it.
The same cell file goes to `python -m forcefuse_arm run --cell`, which takes its surfaces.
"""

from __future__ import annotations

import os
import subprocess
import tomllib

import numpy as np

from .config import load_config
from .plan import Plan, read_plan

PROGRAMS = ("calibration", "free-contact", "experiment")
APPROACHES = ("x", "y", "z", "oblique")

#: Start position of the free-contact (and experiment) runs, world, m, where the default cell's
#: [0.8, 0, 0.6] does not suit the arm (base at `arm.base_position_m` = [0.2, 0.3, 0.3], shoulder
#: at z = 0.66): along +x the run covers 0.48 m and from x = 0.8 leaves the iiwa's reach
#: (shoulder–wrist ≤ 0.82 m); the oblique run goes 0.38 m down and 0.22 m out. The x run passes
#: beside the base, 0.55–0.64 m from the shoulder's axis (the elbow limit of 120° keeps the wrist
#: ≥ 0.41 m from the shoulder); the oblique run starts higher and nearer. Started here, every row
#: of both plans is solved by the inverse kinematics ≥ 0.37 rad inside every joint limit (y: 0.61,
#: z: 0.13 from the default start, the calibration 0.20). The surface moves with the start.
ARM_START_M = {
    "x": [0.05, -0.25, 0.6],
    "oblique": [0.6, 0.0, 0.75],
}


class CellError(RuntimeError):
    """`forcefuse plan` failed or a cell does not suit the arm."""


def _program_args(program: str, axis: str | None) -> list[str]:
    if program not in PROGRAMS:
        raise CellError(f"unknown program `{program}` (one of {', '.join(PROGRAMS)})")
    args = ["--program", program]
    if program != "calibration":
        if axis not in APPROACHES:
            raise CellError(f"program {program} needs an approach among {', '.join(APPROACHES)}")
        args += ["--axis", axis]
    return args


def _forcefuse(binary: str, args: list[str]) -> str:
    out = subprocess.run([binary, *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise CellError(f"forcefuse {' '.join(args)}: {out.stderr.strip()}")
    return out.stdout


def arm_cell(binary: str, program: str, axis: str | None = None, cfg: dict | None = None) -> dict:
    """The cell description (a dict of the TOML) of `program` (along `axis`) for the arm of
    `cfg` (default config): forcefuse's default cell of the program, adapted to the arm."""
    cfg = cfg if cfg is not None else load_config()
    cell = tomllib.loads(_forcefuse(binary, ["plan", "--print-default-cell", *_program_args(program, axis)]))
    tip = [float(v) for v in cfg["tool"]["tip_offset_m"]]
    if [float(v) for v in cell["tool"]["tip_offset_m"]] != tip:
        raise CellError(f"the default cell's tool tip {cell['tool']['tip_offset_m']} ≠ the arm's {tip}")
    cell["sample_period_s"] = float(cfg["sample_period_s"])
    cell["accelerometers"] = len(cfg["accelerometer"])
    cell["tool"]["approximate_mass_kg"] = float(cfg["tool"]["mass_kg"])
    if program != "calibration" and axis in ARM_START_M:
        shift = np.asarray(ARM_START_M[axis]) - np.asarray(cell["start_position_m"], dtype=float)
        cell["start_position_m"] = [float(v) for v in ARM_START_M[axis]]
        for s in cell.get("surface", []):
            s["point_m"] = [float(v) for v in np.asarray(s["point_m"], dtype=float) + shift]
    return cell


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(0.0 if v == 0.0 else v)
    return repr(v)


def cell_toml(cell: dict) -> str:
    """A cell dict as TOML (scalars and arrays first, then tables, then arrays of tables)."""
    lines = [f"{k} = {_value(v)}" for k, v in cell.items() if not isinstance(v, (dict, list)) or
             (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for k, v in cell.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_value(vv)}" for kk, vv in v.items()]
    for k, v in cell.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            for table in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_value(vv)}" for kk, vv in table.items()]
    return "\n".join(lines) + "\n"


def write_arm_cell(binary: str, path: str, program: str, axis: str | None = None,
                   cfg: dict | None = None) -> dict:
    """Writes `arm_cell(...)` to `path` (TOML) and returns it."""
    cell = arm_cell(binary, program, axis, cfg)
    with open(path, "w") as f:
        f.write(cell_toml(cell))
    return cell


def make_plan(binary: str, directory: str, program: str, axis: str | None = None,
              cfg: dict | None = None) -> tuple[Plan, str, str]:
    """The arm's plan of `program` (along `axis`) from `forcefuse plan --cell`: (plan, cell path,
    plan path), both files written into `directory`."""
    name = program if program == "calibration" else f"{program}_{axis}"
    cell_path = os.path.join(directory, f"cell_{name}.toml")
    plan_path = os.path.join(directory, f"plan_{name}.csv")
    write_arm_cell(binary, cell_path, program, axis, cfg)
    _forcefuse(binary, ["plan", *_program_args(program, axis), "--cell", cell_path, "-o", plan_path, "--force"])
    return read_plan(plan_path), cell_path, plan_path


def read_cell(path: str, cfg: dict | None = None) -> list[dict]:
    """The surfaces (`point_m`, `normal`, world) of a forcefuse cell file, after checking that the
    cell suits the arm of `cfg` (sample period; tool tip where given)."""
    with open(path, "rb") as f:
        cell = tomllib.load(f)
    if cfg is not None:
        h = cell.get("sample_period_s")
        if h is not None and abs(float(h) - cfg["sample_period_s"]) > 1e-12:
            raise CellError(f"{path}: sample_period_s = {h} s, the arm runs at {cfg['sample_period_s']} s")
        tip = cell.get("tool", {}).get("tip_offset_m")
        if tip is not None and np.any(np.abs(np.asarray(tip, float) - cfg["tool"]["tip_offset_m"]) > 1e-12):
            raise CellError(f"{path}: tool tip {tip} ≠ the arm tool's {cfg['tool']['tip_offset_m']}")
    return [{"point_m": s["point_m"], "normal": s["normal"]} for s in cell.get("surface", [])]
