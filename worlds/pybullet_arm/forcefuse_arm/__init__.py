"""forcefuse_arm: a second, independent world for forcefuse — a KUKA iiwa in PyBullet with a tool
behind a force/torque-sensing fixed joint, accelerometers as tool-body points, a joint PD servo
fed by inverse kinematics, pose from forward kinematics of noisy encoders, and spring-mounted
screens. It executes forcefuse plans (guard rule included) and writes SPEC §8 logs, open loop
(position controlled) or closed loop under impedance control with forcefuse's observer in the loop
(`closed_loop.py`, needs the forcefuse Python package)."""

from .closed_loop import ClosedLoopRun, run_closed_loop
from .config import DEFAULT_CONFIG, load_config
from .plan import Plan, PlanExecutor, read_plan
from .run import ArmRun

__all__ = ["ArmRun", "ClosedLoopRun", "DEFAULT_CONFIG", "Plan", "PlanExecutor", "load_config", "read_plan", "run_closed_loop"]
