"""Shared test helpers: sub-plans, running a plan, column access."""

from __future__ import annotations

import numpy as np

from forcefuse_arm.config import load_config
from forcefuse_arm.plan import Plan
from forcefuse_arm.run import ArmRun


def phases_upto(plan: Plan, last_phase: str) -> Plan:
    """The plan's rows up to and including the last row of `last_phase`."""
    idx = max(i for i, p in enumerate(plan.phase) if p == last_phase) + 1
    return Plan(plan.t[:idx], plan.pref[:idx], plan.qref[:idx], plan.phase[:idx], plan.guard[:idx])


def run_plan(plan, surfaces, seed=1, **overrides):
    cfg = load_config(overrides=overrides or None)
    run = ArmRun(cfg, surfaces, seed=seed)
    try:
        cols = run.run(plan)
    finally:
        run.close()
    return cfg, _arrays(cols), run.fires


def _arrays(cols):
    return {k: (v if k == "phase" else np.asarray(v, dtype=float)) for k, v in cols.items()}


def vec(cols, *names):
    return np.column_stack([cols[n] for n in names])


def rows_of(cols, phase):
    return np.array([i for i, p in enumerate(cols["phase"]) if p == phase])


def phase_range(plan: Plan, first: str, last: str):
    """The rows from the first row of `first` to the last row of `last`, t restarted at 0; and
    the slice of the original rows."""
    a = plan.phase.index(first)
    b = max(i for i, p in enumerate(plan.phase) if p == last) + 1
    sub = Plan(plan.t[: b - a].copy(), plan.pref[a:b], plan.qref[a:b], plan.phase[a:b], plan.guard[a:b])
    return sub, slice(a, b)
