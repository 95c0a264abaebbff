"""Log and plan CSV writers (SPEC §8 and the plan format), and a reader for tests."""

from __future__ import annotations

import csv
import math

import numpy as np

from .plan import PLAN_COLUMNS, Plan


def write_log(columns: dict, path: str) -> None:
    """Write a log given as {name: list of values} (one row per sample) to CSV."""
    names = list(columns)
    n = len(columns["t"])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for i in range(n):
            w.writerow([_fmt(columns[c][i]) for c in names])


def read_log(path: str) -> dict:
    """A CSV log as {name: numpy array} (the `phase` column as a list of str)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    out = {}
    for i, name in enumerate(header):
        values = [r[i] for r in rows]
        out[name] = values if name == "phase" else np.array([float(v) for v in values])
    return out


def write_plan(plan: Plan, path: str) -> None:
    """Write a plan CSV (columns of forcefuse plan v1)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(PLAN_COLUMNS)
        for i in range(len(plan)):
            g = plan.guard[i]
            w.writerow(
                [_fmt(plan.t[i])]
                + [_fmt(v) for v in plan.pref[i]]
                + [_fmt(v) for v in plan.qref[i]]
                + [plan.phase[i], "" if math.isnan(g) else _fmt(g)]
            )


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    return repr(float(v))
