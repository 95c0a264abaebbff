"""The arm under impedance control with forcefuse's observer in the loop (issue 10, item 1).

The plan is the desired trajectory (`forcefuse plan --program experiment`: its `pref` is the
desired position p_d of the tool-frame origin, world, m; its `qref` the orientation to hold).
Per control sample k, as forcefuse's own experiment (src/experiment.rs, `Experiment::next`):

1. read the sensors as the open-loop runner logs them (`run.ArmRun`): the period means of the
   wrist force sensor (tool frame, N) and the accelerometers (V), the measured pose (forward
   kinematics of noisy encoders);
2. `obs.update(t, p, q_wxyz, u, volts)`: the contact-force estimate (tool and world frame, N);
3. `ctl.command(p_d, F̂_world)`: the position reference r (world, m) of the paper's
   impedance control (31);
4. `obs.propagate(r)`, and send r with the plan's `qref` to the arm's Cartesian servo (inverse
   kinematics, joint PD), which runs one sample period of physics.

The log is the open-loop runner's (SPEC §8 + `true_` columns), its `pref` the reference r sent
(what `forcefuse observe` propagates with), plus the desired position `pdes_x pdes_y pdes_z`
(world, m) and the online estimate `fx_hat fy_hat fz_hat` (tool frame, N) that
`forcefuse score` scores.
"""

from __future__ import annotations

import math

import numpy as np

from .plan import Plan, PlanError
from .rotations import quat_to_matrix
from .run import IK_TOLERANCE, ArmRun, OutOfReachError, _columns

#: Online estimate columns (tool frame, N) and desired-position columns (world, m) of the log.
ESTIMATE_COLUMNS = ("fx_hat", "fy_hat", "fz_hat")
DESIRED_COLUMNS = ("pdes_x", "pdes_y", "pdes_z")


class ClosedLoopError(ValueError):
    """The closed loop cannot run: no forcefuse package, a guarded plan, a calibration of
    another sample period."""


def _forcefuse():
    try:
        import forcefuse
    except ImportError as e:  # the PyO3 package of python/ (pip install ./python)
        raise ClosedLoopError("the closed loop needs the forcefuse Python package: pip install ./python") from e
    return forcefuse


def load_calibration(cal):
    """A `forcefuse.Calibration` from a path (TOML calibration file) or as given."""
    ff = _forcefuse()
    if isinstance(cal, ff.Calibration):
        return cal
    try:
        return ff.Calibration.load(str(cal))
    except ff.ForcefuseError as e:
        raise ClosedLoopError(str(e)) from e


class ClosedLoopRun(ArmRun):
    """An arm world (`ArmRun`) whose position reference comes from the impedance controller."""

    def run_closed_loop(self, plan: Plan, calibration, impedance: dict | None = None) -> dict:
        """Execute the desired trajectory `plan` under impedance control with the observer of
        `calibration` (a `forcefuse.Calibration` or the path of its TOML file) in the loop;
        `impedance`: keyword arguments of `Calibration.impedance_controller` (stiffness_n_per_m,
        damping_ns_per_m, mass_kg, …; default the library's). Returns the log's columns."""
        cal = load_calibration(calibration)
        self._check(plan, cal)
        obs = cal.observer()
        ctl = cal.impedance_controller(**(impedance or {}))
        truth = self.start(quat_to_matrix(plan.qref[0]), plan.pref[0])
        rows, extra = [], []
        kin = self.world.kinematics
        for k in range(len(plan)):
            t = k * self.h
            q_true, _ = self.world.joint_state()
            # the open-loop runner's draws, in its order: force sensor, accelerometers, encoders
            u, tau_s = self.force_sensor.read(truth["force"], truth["torque"], self.rng)
            volts = [a.read(truth["sf"][j + 1], self.rng) for j, a in enumerate(self.accelerometers)]
            desired, qref, phase = plan.pref[k], plan.qref[k], plan.phase[k]
            p_meas, q_meas = self._measured_pose(q_true, qref)
            out = obs.update(t, p_meas, q_meas, u, np.asarray(volts))
            reference = np.asarray(ctl.command(desired, out.force_world), dtype=float)
            obs.propagate(reference)
            q_new, residual = kin.inverse(quat_to_matrix(qref), reference, self.q_ref, self.q_ref)
            if residual > IK_TOLERANCE:
                raise OutOfReachError(t, phase, reference, residual)
            self.q_ref = q_new
            _, p_true, _, _, _ = self.world.tool_state()
            rows.append((t, reference, p_meas, q_meas, qref, u, tau_s, volts, phase, truth, p_true))
            extra.append((desired, out.force_tool))
            truth = self._period()
        self.fires = []
        return _with_loop_columns(_columns(rows, len(self.accelerometers)), extra)

    def _check(self, plan: Plan, cal) -> None:
        if abs(plan.sample_period - self.h) > 1e-9:
            raise ClosedLoopError(f"plan sample period {plan.sample_period} s ≠ world's {self.h} s")
        if abs(cal.sample_period_s / self.h - 1.0) > 1e-6:
            raise ClosedLoopError(
                f"the calibration was made at {cal.sample_period_s} s, the arm runs at {self.h} s: "
                "calibrate on this arm"
            )
        if cal.accelerometers != len(self.accelerometers):
            raise ClosedLoopError(
                f"the calibration has {cal.accelerometers} accelerometers, the arm {len(self.accelerometers)}"
            )
        if not all(math.isnan(g) for g in plan.guard):
            raise ClosedLoopError("a guarded plan cannot run under impedance control (give the experiment's plan)")


def _with_loop_columns(cols: dict, extra) -> dict:
    """The log's columns with the desired position and the online estimate inserted after
    `phase` (before the ground truth)."""
    out: dict = {}
    for name, values in cols.items():
        out[name] = values
        if name == "phase":
            for i, c in enumerate(DESIRED_COLUMNS):
                out[c] = [e[0][i] for e in extra]
            for i, c in enumerate(ESTIMATE_COLUMNS):
                out[c] = [e[1][i] for e in extra]
    return out


def run_closed_loop(plan: Plan, calibration, cfg: dict | None = None, surfaces=None,
                    seed: int | None = None, impedance: dict | None = None) -> dict:
    """One closed-loop run of `plan` on a fresh arm world (`cfg`, `surfaces`, `seed` as for
    `ArmRun`); see `ClosedLoopRun.run_closed_loop`. Returns the log's columns."""
    run = ClosedLoopRun(cfg, surfaces, seed=seed)
    try:
        return run.run_closed_loop(plan, calibration, impedance)
    finally:
        run.close()
