"""The PyBullet world: a KUKA iiwa (pybullet_data `kuka_iiwa/model.urdf`) carrying a tool behind a
fixed joint whose force/torque sensor is the wrist sensor, and spring-mounted screens.

Frames: world W (z up, g = (0, 0, −9.81) m/s²); tool frame T = the fixed joint's frame at the
flange (`arm.flange_offset_m` along the last link's z), aligned with the last link. The tool body's
centre of mass sits at `tool.com_offset_m` in T. All engine quantities here are ground truth.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pybullet_data

from .kinematics import ArmKinematics, read_chain
from .rotations import matrix_to_quat, quat_to_matrix, wxyz_to_xyzw, xyzw_to_wxyz

GRAVITY_W = np.array([0.0, 0.0, -9.81])
TOOL_JOINT = "tool_mount"


def arm_urdf_path() -> str:
    """The bundled iiwa URDF."""
    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")


def tool_urdf(cfg: dict) -> str:
    """The iiwa URDF text with the tool link added behind a fixed joint at the flange; mesh paths
    made absolute so the file can live anywhere."""
    src = arm_urdf_path()
    tree = ET.parse(src)
    root = tree.getroot()
    mesh_dir = os.path.dirname(src)
    for mesh in root.iter("mesh"):
        mesh.set("filename", os.path.join(mesh_dir, mesh.get("filename")))
    tool = cfg["tool"]
    last_link = read_last_link(root)
    joint = ET.SubElement(root, "joint", name=TOOL_JOINT, type="fixed")
    ET.SubElement(joint, "parent", link=last_link)
    ET.SubElement(joint, "child", link="tool")
    ET.SubElement(joint, "origin", xyz=f"0 0 {cfg['arm']['flange_offset_m']}", rpy="0 0 0")
    link = ET.SubElement(root, "link", name="tool")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_vec(tool["com_offset_m"]), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(tool["mass_kg"])))
    ixx, iyy, izz = tool["inertia_kgm2"]
    ET.SubElement(
        inertial, "inertia", ixx=repr(ixx), iyy=repr(iyy), izz=repr(izz), ixy="0", ixz="0", iyz="0"
    )
    collision = ET.SubElement(link, "collision")
    ET.SubElement(collision, "origin", xyz=_vec(tool["tip_offset_m"]), rpy="0 0 0")
    geometry = ET.SubElement(collision, "geometry")
    ET.SubElement(geometry, "sphere", radius=repr(float(tool["tip_radius_m"])))
    return ET.tostring(root, encoding="unicode")


def read_last_link(root) -> str:
    """The child link of the chain's last revolute joint."""
    parents = {j.find("parent").get("link") for j in root.findall("joint")}
    for j in root.findall("joint"):
        child = j.find("child").get("link")
        if child not in parents:
            return child
    raise ValueError("URDF has no last link")


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _vec(v) -> str:
    return " ".join(repr(float(x)) for x in v)


class ArmWorld:
    """The engine side: arm, tool and screens in a PyBullet DIRECT client.

    Physics runs at `h / physics_substeps`. Joint torques are the caller's (`apply_torques`).
    """

    def __init__(self, cfg: dict, surfaces):
        self.cfg = cfg
        self.dt = cfg["sample_period_s"] / cfg["physics_substeps"]
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        pb.setGravity(*GRAVITY_W, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            jointFeedbackMode=pb.JOINT_FEEDBACK_IN_JOINT_FRAME, physicsClientId=c
        )
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "iiwa_tool.urdf")
            with open(path, "w") as f:
                f.write(tool_urdf(cfg))
            self.arm = pb.loadURDF(
                path,
                basePosition=cfg["arm"]["base_position_m"],
                useFixedBase=True,
                flags=pb.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=c,
            )
        n = pb.getNumJoints(self.arm, physicsClientId=c)
        names = [pb.getJointInfo(self.arm, i, physicsClientId=c)[1].decode() for i in range(n)]
        self.tool_link = names.index(TOOL_JOINT)
        self.joints = [
            i
            for i in range(n)
            if pb.getJointInfo(self.arm, i, physicsClientId=c)[2] == pb.JOINT_REVOLUTE
        ]
        for link in range(-1, n):
            pb.changeDynamics(
                self.arm, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=c
            )
        pb.changeDynamics(
            self.arm, self.tool_link, lateralFriction=cfg["tool"]["friction"], physicsClientId=c
        )
        pb.setJointMotorControlArray(
            self.arm,
            self.joints,
            pb.VELOCITY_CONTROL,
            forces=[0.0] * len(self.joints),
            physicsClientId=c,
        )
        pb.enableJointForceTorqueSensor(self.arm, self.tool_link, True, physicsClientId=c)
        self.kinematics = ArmKinematics(
            read_chain(arm_urdf_path()),
            cfg["arm"]["base_position_m"],
            [0.0, 0.0, cfg["arm"]["flange_offset_m"]],
        )
        self.screens = [self._add_screen(s) for s in surfaces]
        # the spring's preload carries the plate's weight: at rest it stands on the cell's plane
        self.screen_preload = [
            -self.cfg["screen"]["mass_kg"] * float(GRAVITY_W @ _unit(s["normal"])) for s in surfaces
        ]
        # screens may cross each other (the calibration's walls and floor): only the tool touches them
        for i, a in enumerate(self.screens):
            for b in self.screens[i + 1 :]:
                for la in (-1, 0):
                    for lb in (-1, 0):
                        pb.setCollisionFilterPair(a, b, la, lb, 0, physicsClientId=c)

    # --- screens ---------------------------------------------------------------------------

    def _add_screen(self, surface) -> int:
        """A square plate whose face lies `tip_radius_m` behind the surface (so the tip sphere
        touches it when the tip centre reaches the plane), on a prismatic joint along the normal."""
        c = self.client
        scr = self.cfg["screen"]
        normal = np.asarray(surface["normal"], dtype=float)
        normal /= np.linalg.norm(normal)
        thickness = 0.01
        face = np.asarray(surface["point_m"], dtype=float) - normal * self.cfg["tool"]["tip_radius_m"]
        centre = face - normal * (thickness / 2)
        # plate frame: z along the normal
        z = normal
        x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        orn = wxyz_to_xyzw(matrix_to_quat(np.column_stack([x, y, z])))
        half = scr["half_size_m"]
        box = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[half, half, thickness / 2], physicsClientId=c
        )
        body = pb.createMultiBody(
            baseMass=0.0,
            basePosition=centre.tolist(),
            baseOrientation=orn,
            linkMasses=[scr["mass_kg"]],
            linkCollisionShapeIndices=[box],
            linkVisualShapeIndices=[-1],
            linkPositions=[[0.0, 0.0, 0.0]],
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]],
            linkInertialFramePositions=[[0.0, 0.0, 0.0]],
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]],
            linkParentIndices=[0],
            linkJointTypes=[pb.JOINT_PRISMATIC],
            linkJointAxis=[[0.0, 0.0, 1.0]],
            physicsClientId=c,
        )
        pb.changeDynamics(body, 0, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        pb.changeDynamics(body, 0, lateralFriction=1.0, jointDamping=0.0, physicsClientId=c)
        pb.setJointMotorControl2(body, 0, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
        for link in range(-1, pb.getNumJoints(self.arm, physicsClientId=c)):
            if link != self.tool_link:
                for slink in (-1, 0):
                    pb.setCollisionFilterPair(self.arm, body, link, slink, 0, physicsClientId=c)
        pb.setCollisionFilterPair(self.arm, body, self.tool_link, -1, 0, physicsClientId=c)
        return body

    def _screen_springs(self) -> None:
        c = self.client
        k = self.cfg["screen"]["stiffness_n_per_m"]
        d = self.cfg["screen"]["damping_ns_per_m"]
        for body, preload in zip(self.screens, self.screen_preload):
            x, v = pb.getJointState(body, 0, physicsClientId=c)[:2]
            pb.setJointMotorControl2(
                body, 0, pb.TORQUE_CONTROL, force=preload - k * x - d * v, physicsClientId=c
            )

    # --- arm ---------------------------------------------------------------------------------

    def screen_displacements(self) -> list[float]:
        """How far each screen has been pushed along its normal, m."""
        return [pb.getJointState(b, 0, physicsClientId=self.client)[0] for b in self.screens]

    def reset_joints(self, q) -> None:
        for j, qi in zip(self.joints, q):
            pb.resetJointState(self.arm, j, qi, 0.0, physicsClientId=self.client)

    def joint_state(self):
        """Joint angles (rad) and rates (rad/s)."""
        states = pb.getJointStates(self.arm, self.joints, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def gravity_torques(self, q, with_payload: bool) -> np.ndarray:
        """Joint torques (N·m) that hold the arm against gravity at `q`: the arm's links alone, or
        the arm with the tool."""
        c = self.client
        zeros = [0.0] * len(q)
        tau = np.array(pb.calculateInverseDynamics(self.arm, list(q), zeros, zeros, physicsClientId=c))
        if with_payload:
            return tau
        # the Jacobian's point is given relative to the link's centre of mass
        jac_v, _ = pb.calculateJacobian(
            self.arm, self.tool_link, [0.0, 0.0, 0.0], list(q), zeros, zeros, physicsClientId=c
        )
        weight = -self.cfg["tool"]["mass_kg"] * GRAVITY_W
        return tau - np.asarray(jac_v).T @ weight

    def mass_matrix(self, q) -> np.ndarray:
        return np.array(pb.calculateMassMatrix(self.arm, list(q), physicsClientId=self.client))

    def step(self, torques) -> None:
        """One physics step with the given joint torques (N·m) and the screens' springs."""
        c = self.client
        pb.setJointMotorControlArray(
            self.arm, self.joints, pb.TORQUE_CONTROL, forces=list(torques), physicsClientId=c
        )
        self._screen_springs()
        pb.stepSimulation(physicsClientId=c)

    def tool_state(self):
        """Tool body ground truth: R_WT, p_WT (m, tool frame origin), the centre of mass (m),
        its velocity (m/s) and the body's angular velocity (rad/s), world frame."""
        s = pb.getLinkState(
            self.arm, self.tool_link, computeLinkVelocity=1, computeForwardKinematics=1,
            physicsClientId=self.client,
        )
        r = quat_to_matrix(xyzw_to_wxyz(s[5]))
        return r, np.array(s[4]), np.array(s[0]), np.array(s[6]), np.array(s[7])

    def sensor_wrench_raw(self):
        """The fixed joint's reaction force and torque as PyBullet reports them (joint frame)."""
        f = pb.getJointState(self.arm, self.tool_link, physicsClientId=self.client)[2]
        return np.array(f[:3]), np.array(f[3:])

    def contact_force_world(self):
        """Force (N, world) the tool exerts on the screens, from the engine's contact points."""
        total = np.zeros(3)
        for body in self.screens:
            for cp in pb.getContactPoints(
                self.arm, body, self.tool_link, physicsClientId=self.client
            ):
                n_on_b = np.array(cp[7])
                total += -cp[9] * n_on_b
                total += -cp[10] * np.array(cp[11]) - cp[12] * np.array(cp[13])
        return total

    def close(self) -> None:
        pb.disconnect(physicsClientId=self.client)
