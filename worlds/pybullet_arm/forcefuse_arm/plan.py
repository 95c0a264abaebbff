"""Plans (forcefuse plan v1: `t, pref_x…z, qref_w…z, phase, guard_force_n`) and their execution
under the guard rule of the shared contract (GUARD.md), implemented as written there:

- one row per control sample; the reference sent is the row's pref plus the offset Δ (0 at first);
- a guarded block is a maximal run of consecutive rows of one phase with the same non-empty
  `guard_force_n`; its signal is g = ‖u − u_base‖, u the force reading (tool frame, N) at the
  current sample, u_base the mean reading over the rows of the phase before its first guarded
  block (the reading at the block's first row if there are none);
- the guard fires at the first sample of a block with g ≥ guard_force_n: the reference last sent,
  p_g, is held, the rest of the block is skipped, Δ = p_g − pref(first row after the block), and
  that row is consumed at the same sample (so the reference sent is p_g);
- Δ is blended out over the phase's unguarded motion: pref + Δ·(1 − σ), σ the path length of pref
  over unguarded rows since the fire over that of all unguarded rows from the fire to the end of
  the phase; guarded rows and holds do not advance σ; a later fire sets a new Δ and restarts σ; at
  the end of the phase the reference is the plan's again;
- a block that runs out without firing is an error ("no contact").
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np

PLAN_COLUMNS = [
    "t", "pref_x", "pref_y", "pref_z", "qref_w", "qref_x", "qref_y", "qref_z", "phase",
    "guard_force_n",
]


class PlanError(ValueError):
    """A plan file is malformed or violates the plan contract."""


class NoContactError(RuntimeError):
    """A guarded block ran out without its guard firing: the expected contact did not happen."""

    def __init__(self, phase: str, travel_m: float, threshold_n: float, change_n: float):
        super().__init__(
            f"phase {phase}: no contact: the guarded move travelled {travel_m:.4f} m and the "
            f"force changed by only {change_n:.2f} N (guard {threshold_n} N)"
        )
        self.phase = phase
        self.travel_m = travel_m


@dataclass
class Plan:
    """A plan's rows as arrays: t (s), pref (n×3, m, world), qref (n×4, wxyz), phase (n names),
    guard (n, N; NaN where the row has none)."""

    t: np.ndarray
    pref: np.ndarray
    qref: np.ndarray
    phase: list
    guard: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def sample_period(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else math.nan


def read_plan(path: str) -> Plan:
    """Read and check a plan CSV."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise PlanError(f"{path}: empty file") from None
        missing = [c for c in PLAN_COLUMNS if c not in header]
        if missing:
            raise PlanError(f"{path}: plan header lacks column `{missing[0]}`")
        idx = {c: header.index(c) for c in PLAN_COLUMNS}
        t, pref, qref, phase, guard = [], [], [], [], []
        for row_no, row in enumerate(reader, start=2):
            if not row:
                continue
            try:
                t.append(float(row[idx["t"]]))
                pref.append([float(row[idx[c]]) for c in ("pref_x", "pref_y", "pref_z")])
                qref.append([float(row[idx[c]]) for c in ("qref_w", "qref_x", "qref_y", "qref_z")])
                g = row[idx["guard_force_n"]].strip()
                guard.append(float(g) if g else math.nan)
            except (ValueError, IndexError) as e:
                raise PlanError(f"{path}: line {row_no}: {e}") from e
            phase.append(row[idx["phase"]])
    plan = Plan(np.array(t), np.array(pref), np.array(qref), phase, np.array(guard))
    check_plan(plan, path)
    return plan


def check_plan(plan: Plan, where: str = "plan") -> None:
    """The plan contract: uniform t from 0, finite values, unit quaternions, positive guards, and
    every guarded phase ends with unguarded motion to blend Δ out."""
    n = len(plan)
    if n < 2:
        raise PlanError(f"{where}: a plan needs at least two rows")
    h = plan.sample_period
    if not (h > 0) or abs(plan.t[0]) > 1e-9:
        raise PlanError(f"{where}: t must start at 0 and increase")
    if np.max(np.abs(np.diff(plan.t) - h)) > 1e-6:
        raise PlanError(f"{where}: rows must be one sample period ({h} s) apart")
    if not (np.all(np.isfinite(plan.pref)) and np.all(np.isfinite(plan.qref))):
        raise PlanError(f"{where}: non-finite reference")
    if np.max(np.abs(np.linalg.norm(plan.qref, axis=1) - 1.0)) > 1e-6:
        raise PlanError(f"{where}: qref must be unit quaternions")
    guarded = ~np.isnan(plan.guard)
    if np.any(plan.guard[guarded] <= 0):
        raise PlanError(f"{where}: guard_force_n must be > 0")
    for start, end in phase_spans(plan.phase):
        g = np.nonzero(guarded[start:end])[0]
        if len(g) == 0:
            continue
        last = start + g[-1]
        if unguarded_path_length(plan, last + 1, end) <= 0.0:
            raise PlanError(
                f"{where}: phase {plan.phase[start]} ends without unguarded motion after its "
                "last guarded block (the offset of a fired guard could not be blended out)"
            )


def phase_spans(phases) -> list[tuple[int, int]]:
    """[start, end) row ranges of consecutive rows with the same phase."""
    spans, start = [], 0
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start]:
            spans.append((start, i))
            start = i
    return spans


def path_increments(plan: Plan) -> np.ndarray:
    """Per row j, ‖pref_j − pref_{j−1}‖ when rows j−1 and j are of one phase and both unguarded,
    else 0 (guarded rows and skips do not count as unguarded motion)."""
    steps = np.zeros(len(plan))
    free = np.isnan(plan.guard)
    same = np.array([plan.phase[j] == plan.phase[j - 1] for j in range(1, len(plan))])
    ok = free[1:] & free[:-1] & same
    steps[1:] = np.where(ok, np.linalg.norm(np.diff(plan.pref, axis=0), axis=1), 0.0)
    return steps


def unguarded_path_length(plan: Plan, start: int, end: int) -> float:
    """Path length of pref over the unguarded rows of [start, end) (increments of rows
    start+1 … end−1, see `path_increments`)."""
    return float(np.sum(path_increments(plan)[start + 1 : end]))


class PlanExecutor:
    """Executes a plan sample by sample under the guard rule. `step(u)` takes the force reading
    (tool frame, N) at the current sample and returns (pref sent, qref, phase, row index), or None
    when the plan is done. `fires` lists (sample, phase) of every guard that fired."""

    def __init__(self, plan: Plan):
        self.plan = plan
        self.row = 0
        self.sample = 0
        self.delta = np.zeros(3)
        self.sent = None  # the reference last sent
        self.fires: list[tuple[int, str]] = []
        self._cum = np.cumsum(path_increments(plan))
        self._phase_end = np.empty(len(plan), dtype=int)
        for start, end in phase_spans(plan.phase):
            self._phase_end[start:end] = end
        self._readings = []  # readings of the phase's rows before its first guarded block
        self._u_base = None
        self._block_start = 0
        self._blend = None  # (row after the fired block, unguarded path length to the phase end)

    def step(self, u):
        p = self.plan
        i = self.row
        if i >= len(p):
            return None
        u = np.asarray(u, dtype=float)
        if i == 0 or p.phase[i] != p.phase[i - 1]:
            self._readings, self._u_base, self._blend = [], None, None
            self.delta = np.zeros(3)
        while not math.isnan(p.guard[i]):
            after = self._watch_guard(i, u)
            if after is None:
                break
            i = after
        if math.isnan(p.guard[i]) and self._u_base is None:
            self._readings.append(u)
        ref = p.pref[i] + self.delta * (1.0 - self._sigma(i))
        if self._phase_end[i] == i + 1:
            self.delta = np.zeros(3)
            self._blend = None
        self.row = i + 1
        self.sent = ref
        self.sample += 1
        return ref, p.qref[i], p.phase[i], i

    def _watch_guard(self, i: int, u):
        """Row `i` is guarded. On a fire: Δ set, returns the row after the block; else None (and
        "no contact" at the block's last row)."""
        p = self.plan
        if i == 0 or p.guard[i - 1] != p.guard[i] or p.phase[i - 1] != p.phase[i]:
            self._block_start = i
            if self._u_base is None:
                self._u_base = np.mean(self._readings, axis=0) if self._readings else u.copy()
        g = float(np.linalg.norm(u - self._u_base))
        end = i
        while end < self._phase_end[i] and p.guard[end] == p.guard[i]:
            end += 1
        if g >= p.guard[i] and self.sent is not None:
            if end >= self._phase_end[i]:
                raise PlanError(f"phase {p.phase[i]}: a guarded block ends the phase")
            self.fires.append((self.sample, p.phase[i]))
            self.delta = self.sent - p.pref[end]
            self._blend = (end, float(self._cum[self._phase_end[i] - 1] - self._cum[end]))
            return end
        if i == end - 1:
            seg = np.diff(p.pref[self._block_start : end], axis=0)
            travel = float(np.sum(np.linalg.norm(seg, axis=1)))
            raise NoContactError(p.phase[i], travel, float(p.guard[i]), g)
        return None

    def _sigma(self, i: int) -> float:
        """Blend fraction σ at row `i` since the last fire (0 without one)."""
        if self._blend is None:
            return 0.0
        start, length = self._blend
        if length <= 0.0:
            return 0.0
        return min(1.0, float(self._cum[i] - self._cum[start]) / length)
