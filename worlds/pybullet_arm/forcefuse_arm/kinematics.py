"""Kinematics of the arm's serial chain, read from its URDF: forward kinematics of joint angles
(what the robot's controller computes from its encoders) and damped least-squares inverse
kinematics of a Cartesian tool pose (what it sends its joint servos).

Independent of PyBullet's own solver, so the pose a "robot controller" reports comes from its
encoder readings, never from the engine's state. Frames: world W (m), tool frame T (the force
sensor's frame at the flange, see `world.py`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from .rotations import rotation_error, rpy_to_matrix


@dataclass(frozen=True)
class Joint:
    """A revolute joint: fixed transform from its parent link frame, axis in its own frame."""

    name: str
    origin_rotation: np.ndarray
    origin_translation: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float


def read_chain(urdf_path: str) -> list[Joint]:
    """The revolute joints of a URDF in parent-to-child order (a single serial chain)."""
    root = ET.parse(urdf_path).getroot()
    joints = {}
    for j in root.findall("joint"):
        if j.get("type") != "revolute":
            continue
        origin = j.find("origin")
        xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
        axis = [float(v) for v in j.find("axis").get("xyz").split()]
        limit = j.find("limit")
        joints[j.find("parent").get("link")] = (
            j.find("child").get("link"),
            Joint(
                name=j.get("name"),
                origin_rotation=rpy_to_matrix(rpy),
                origin_translation=np.array(xyz),
                axis=np.array(axis) / np.linalg.norm(axis),
                lower=float(limit.get("lower")),
                upper=float(limit.get("upper")),
            ),
        )
    children = {c for c, _ in joints.values()}
    roots = [p for p in joints if p not in children]
    if len(roots) != 1:
        raise ValueError(f"{urdf_path}: expected one serial chain of revolute joints")
    chain, link = [], roots[0]
    while link in joints:
        link, joint = joints[link]
        chain.append(joint)
    return chain


class ArmKinematics:
    """Forward kinematics, Jacobian and inverse kinematics of the tool frame T.

    `base_position` (m) places the arm's base in the world (base axes aligned with the world);
    `mount_translation` (m) is the tool frame's origin in the last link's frame.
    """

    def __init__(self, chain: list[Joint], base_position, mount_translation):
        self.chain = chain
        self.base_position = np.asarray(base_position, dtype=float)
        self.mount_translation = np.asarray(mount_translation, dtype=float)
        self.lower = np.array([j.lower for j in chain])
        self.upper = np.array([j.upper for j in chain])

    @property
    def dof(self) -> int:
        return len(self.chain)

    def frames(self, q):
        """World rotation and origin of each joint frame, and the tool pose (R_WT, p_WT)."""
        r = np.eye(3)
        p = self.base_position.copy()
        axes, origins = [], []
        for joint, qi in zip(self.chain, q):
            p = p + r @ joint.origin_translation
            r = r @ joint.origin_rotation
            axes.append(r @ joint.axis)
            origins.append(p)
            r = r @ _rotation_about(joint.axis, qi)
        p_tool = p + r @ self.mount_translation
        return axes, origins, r, p_tool

    def tool_pose(self, q):
        """Tool pose of joint angles `q` (rad): (R_WT, p_WT in m)."""
        _, _, r, p = self.frames(q)
        return r, p

    def jacobian(self, q):
        """Geometric Jacobian of the tool frame origin, rows (v, ω), world frame; and the pose."""
        axes, origins, r, p = self.frames(q)
        jac = np.empty((6, self.dof))
        for i, (a, o) in enumerate(zip(axes, origins)):
            jac[:3, i] = np.cross(a, p - o)
            jac[3:, i] = a
        return jac, r, p

    def inverse(
        self,
        r_target,
        p_target,
        q_start,
        q_rest,
        *,
        damping=1e-3,
        null_gain=0.0,
        tolerance=1e-10,
        max_iterations=50,
    ):
        """Joint angles that put the tool frame at (`r_target`, `p_target`): damped least squares
        from `q_start` (the previous solution: the minimal joint motion resolves the redundancy), pulled
        toward `q_rest` in the null space by `null_gain` per iteration (use > 0 only to find a
        start configuration; while tracking it would make the arm self-move during holds).
        Returns (q, residual norm)."""
        q = np.array(q_start, dtype=float)
        q_rest = np.asarray(q_rest, dtype=float)
        err_norm = np.inf
        for _ in range(max_iterations):
            jac, r, p = self.jacobian(q)
            err = np.concatenate([p_target - p, rotation_error(r_target, r)])
            err_norm = float(np.linalg.norm(err))
            pull = null_gain * (q_rest - q)
            if err_norm < tolerance and np.linalg.norm(pull) < tolerance:
                break
            j_pinv = jac.T @ np.linalg.inv(jac @ jac.T + damping**2 * np.eye(6))
            dq = j_pinv @ err + (np.eye(self.dof) - j_pinv @ jac) @ pull
            q = np.clip(q + dq, self.lower, self.upper)
        return q, err_norm


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` about a unit `axis` (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    t = 1 - c
    return np.array(
        [
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
        ]
    )
