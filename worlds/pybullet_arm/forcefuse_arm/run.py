"""Execute a plan on the arm and record a forcefuse log (SPEC §8).

Per control sample k (period h): read the sensors (their values averaged over the period that just
ended: a boxcar anti-alias filter), the pose (forward kinematics of noisy encoder readings), give
the force reading to the plan executor (guard rule), solve inverse kinematics of the reference it
returns, and run `physics_substeps` engine steps of the joint PD servo (plus the arm's gravity
compensation) toward that joint reference, held over the period and smoothed by a first-order
prefilter (`arm.prefilter_tau_s`).
"""

from __future__ import annotations

import numpy as np

from .config import load_config
from .plan import Plan, PlanExecutor
from .rotations import matrix_to_quat, quat_to_matrix
from .sensors import Accelerometer, ForceSensor
from .world import GRAVITY_W, ArmWorld

#: Largest accepted pose error of the inverse kinematics (m and rad, norm of both).
IK_TOLERANCE = 1e-5


class OutOfReachError(RuntimeError):
    """The inverse kinematics found no joint angles for a reference (workspace or joint limits)."""

    def __init__(self, t, phase, pref, residual):
        super().__init__(
            f"t = {t:.3f} s, phase {phase}: reference {list(np.round(pref, 4))} is out of the "
            f"arm's reach (IK residual {residual:.2e}); move `arm.base_position_m`"
        )


#: Lower bound of a joint's inertia in the PD gain design, kg·m² (the wrist joints carry little).
MIN_JOINT_INERTIA = 0.05


class ArmRun:
    """One arm world configured by `cfg` (see `config.py`), with screens on `surfaces` (list of
    {"point_m", "normal"}, world frame)."""

    def __init__(self, cfg: dict | None = None, surfaces=None, seed: int | None = None):
        self.cfg = cfg if cfg is not None else load_config()
        if surfaces is None:
            surfaces = self.cfg["surface"]
        self.world = ArmWorld(self.cfg, surfaces)
        self.rng = np.random.default_rng(self.cfg["seed"] if seed is None else seed)
        self.force_sensor = ForceSensor(self.cfg["force_sensor"])
        self.accelerometers = [Accelerometer(a) for a in self.cfg["accelerometer"]]
        self.mass = float(self.cfg["tool"]["mass_kg"])
        self.com = np.asarray(self.cfg["tool"]["com_offset_m"], dtype=float)
        self.h = float(self.cfg["sample_period_s"])
        self.payload_in_model = bool(self.cfg["arm"]["payload_in_gravity_model"])
        self.encoder_noise = float(self.cfg["arm"]["joint_position_noise_std_rad"])
        # points whose specific force is tracked: the centre of mass, then each accelerometer
        self.points = np.array([self.com] + [a.position for a in self.accelerometers])

    # --- set-up ------------------------------------------------------------------------------

    def start(self, r_wt, p_wt):
        """Put the arm at rest at the tool pose (R_WT, p_WT), design the servo gains there and
        let it settle for `settle_s` holding that pose."""
        kin = self.world.kinematics
        rest = np.asarray(self.cfg["arm"]["rest_joints_rad"], dtype=float)
        q, _ = kin.inverse(r_wt, p_wt, rest, rest, null_gain=0.3, max_iterations=300)
        q, residual = kin.inverse(r_wt, p_wt, q, q, max_iterations=100)
        if residual > IK_TOLERANCE:
            raise OutOfReachError(0.0, "start", p_wt, residual)
        self.world.reset_joints(q)
        m_diag = np.maximum(np.diag(self.world.mass_matrix(q)), MIN_JOINT_INERTIA)
        w = 2 * np.pi * self.cfg["arm"]["servo_freq_hz"]
        self.kp = m_diag * w * w
        self.kd = 2 * self.cfg["arm"]["servo_damping_ratio"] * w * m_diag
        self.q_ref = q
        self.q_filt = q.copy()
        self.tau = float(self.cfg["arm"]["prefilter_tau_s"])
        self._prev_motion = self._point_motion()
        settle = int(round(self.cfg["settle_s"] / self.h))
        for _ in range(max(settle, 1)):
            truth = self._period()
        return truth

    # --- the loop ----------------------------------------------------------------------------

    def _point_motion(self):
        """R_WT and the world velocities (m/s) of the tracked tool-body points."""
        r, _, com_w, v_com, omega = self.world.tool_state()
        pts = (r @ self.points.T).T + (com_w - r @ self.com)
        return r, v_com + np.cross(omega, pts - com_w)

    def _period(self):
        """Run one sample period of physics; returns the period's means of the ground truth:
        joint wrench (N, N·m, tool frame), contact force on the environment (N, tool frame),
        specific force of each tracked point (m/s², tool frame)."""
        n = self.cfg["physics_substeps"]
        dt = self.world.dt
        acc = {"force": 0.0, "torque": 0.0, "contact": 0.0, "sf": 0.0}
        r0, v0 = self._prev_motion
        for s in range(n):
            q, qd = self.world.joint_state()
            # first-order reference prefilter, then PD on the filtered reference (damping on the
            # joint rate, no velocity feed-forward: the arm lags a moving reference like
            # forcefuse's servo, by ≈ 2ζ/ω · speed)
            self.q_filt = self.q_filt + (self.q_ref - self.q_filt) * (dt / self.tau)
            tau = (
                self.kp * (self.q_filt - q)
                - self.kd * qd
                + self.world.gravity_torques(q, self.payload_in_model)
            )
            self.world.step(tau)
            r1, v1 = self._point_motion()
            a = (v1 - v0) / dt
            sf = (r0.T @ (a - GRAVITY_W).T).T
            force, torque = self.world.sensor_wrench_raw()
            acc["force"] = acc["force"] + force
            acc["torque"] = acc["torque"] + torque
            acc["contact"] = acc["contact"] + r0.T @ self.world.contact_force_world()
            acc["sf"] = acc["sf"] + sf
            r0, v0 = r1, v1
        self._prev_motion = (r0, v0)
        return {k: v / n for k, v in acc.items()}

    def _measured_pose(self, q, q_hint):
        """Tool pose from forward kinematics of encoder readings (q plus noise); the quaternion's
        sign follows `q_hint` (wxyz)."""
        noisy = q + self.rng.normal(0.0, self.encoder_noise, len(q))
        r, p = self.world.kinematics.tool_pose(noisy)
        quat = matrix_to_quat(r)
        if np.dot(quat, q_hint) < 0:
            quat = -quat
        return p, quat

    def run(self, plan: Plan) -> dict:
        """Execute `plan` (guard rule included) and return the log as a dict of columns."""
        if abs(plan.sample_period - self.h) > 1e-9:
            raise ValueError(f"plan sample period {plan.sample_period} s ≠ world's {self.h} s")
        truth = self.start(quat_to_matrix(plan.qref[0]), plan.pref[0])
        executor = PlanExecutor(plan)
        rows = []
        kin = self.world.kinematics
        k = 0
        while True:
            q_true, _ = self.world.joint_state()
            u, tau_s = self.force_sensor.read(truth["force"], truth["torque"], self.rng)
            volts = [a.read(truth["sf"][j + 1], self.rng) for j, a in enumerate(self.accelerometers)]
            step = executor.step(u)
            if step is None:
                break
            pref, qref, phase, _ = step
            p_meas, q_meas = self._measured_pose(q_true, qref)
            q_new, residual = kin.inverse(quat_to_matrix(qref), pref, self.q_ref, self.q_ref)
            if residual > IK_TOLERANCE:
                raise OutOfReachError(k * self.h, phase, pref, residual)
            self.q_ref = q_new
            _, p_true, _, _, _ = self.world.tool_state()
            rows.append((k * self.h, pref, p_meas, q_meas, qref, u, tau_s, volts, phase, truth, p_true))
            truth = self._period()
            k += 1
        self.fires = executor.fires
        return _columns(rows, len(self.accelerometers))

    def close(self):
        self.world.close()


def _columns(rows, n_acc: int) -> dict:
    """Rows → named columns in SPEC §8 order."""
    cols: dict = {}

    def put(name, values):
        cols[name] = values

    put("t", [r[0] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"pref_{a}", [r[1][i] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"p_{a}", [r[2][i] for r in rows])
    for i, a in enumerate("wxyz"):
        put(f"q{a}", [r[3][i] for r in rows])
    for i, a in enumerate("wxyz"):
        put(f"qref_{a}", [r[4][i] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"f{a}", [r[5][i] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"t{a}", [r[6][i] for r in rows])
    for j in range(n_acc):
        for i, a in enumerate("xyz"):
            put(f"acc{j + 1}_{a}", [r[7][j][i] for r in rows])
    put("phase", [r[8] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"true_f{a}", [r[9]["contact"][i] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"true_sf{a}", [r[9]["sf"][0][i] for r in rows])
    for i, a in enumerate("xyz"):
        put(f"true_p{a}", [r[10][i] for r in rows])
    return cols
