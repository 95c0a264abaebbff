"""Type stubs of forcefuse (the Rust extension `forcefuse._forcefuse`)."""

from os import PathLike
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

_Path = Union[str, "PathLike[str]"]
_Vec3 = Union[npt.NDArray[np.float64], Sequence[float]]
_Quat = Union[npt.NDArray[np.float64], Sequence[float]]
_Accels = Union[npt.NDArray[np.float64], Sequence[_Vec3]]
_F64 = npt.NDArray[np.float64]

__all__ = [
    "Calibration",
    "ForcefuseError",
    "ImpedanceController",
    "Observer",
    "Output",
    "calibrate",
    "observe",
    "plan",
]

class ForcefuseError(ValueError):
    """An error of forcefuse; the message is the library's."""

@final
class Output:
    """The observer's estimate at one sample."""

    @property
    def force_tool(self) -> _F64:
        """Contact force, tool frame, N (shape (3,))."""
    @property
    def force_world(self) -> _F64:
        """Contact force, world frame, N (shape (3,))."""
    @property
    def status(self) -> str:
        """"transient" when any axis ran its contact-transient gains, else "steady"."""
    @property
    def transient(self) -> Tuple[bool, bool, bool]:
        """Per world axis, whether it ran its transient gains at this sample."""
    @property
    def flags(self) -> int:
        """Status bit flags (the `status` column of `forcefuse observe`): 1, 2, 4 transient
        x, y, z; 8, 16, 32 reduced trust x, y, z; 64 force reading gated; 128 accelerometer
        channel excluded; 256 sample gap; 512 force channel excluded (clipped, dead or
        stuck)."""
    @property
    def trust(self) -> Tuple[float, float, float]:
        """Trust in the robot model per world axis, in [0, 1] (1: the observer's estimate,
        0: the naive-fused one)."""
    @property
    def reduced_trust(self) -> Tuple[bool, bool, bool]:
        """Per world axis, whether the trust is reduced."""
    @property
    def force_gated(self) -> bool:
        """Whether the force reading was gated (not used) at this sample."""
    @property
    def sample_gap(self) -> bool:
        """Whether the time since the previous sample shows a gap."""
    @property
    def accelerometer_excluded(self) -> bool:
        """Whether a faulty accelerometer channel is out of the fusion at this sample."""
    @property
    def force_channel_excluded(self) -> bool:
        """Whether a clipped, dead or stuck force channel is not used at this sample."""

@final
class Observer:
    """The real-time 3D contact-force observer of a calibration."""

    def update(
        self,
        t: float,
        position: _Vec3,
        orientation_wxyz: _Quat,
        force: _Vec3,
        accelerometers: _Accels,
    ) -> Output:
        """Measurement update: time (s), measured position (world, m), orientation R_WT
        [w, x, y, z], raw force (tool, N), accelerometer outputs (V, (n, 3))."""
    def propagate(self, reference: _Vec3) -> None:
        """Time update with the position reference (world, m) sent for the coming period."""
    def reset(self) -> None:
        """Forget all state."""
    def model_states(self) -> _F64:
        """The robot models' states after the last update, one row per world axis (3, 3)."""
    @property
    def sample_period_s(self) -> float: ...
    @property
    def accelerometers(self) -> int: ...

@final
class ImpedanceController:
    """The paper's impedance control (31) on the three world axes."""

    def command(self, observer: Observer, desired: _Vec3, force_world: _Vec3) -> _F64:
        """The position reference to send (world, m) after `observer.update`."""
    @property
    def compliant_displacement(self) -> _F64: ...
    @property
    def lqr_gain(self) -> _F64: ...
    @property
    def position_gain(self) -> _F64: ...
    @property
    def damping_ns_per_m(self) -> _F64:
        """The target damping each world axis runs (raised where the contact loop needs it)."""
    def settings(self) -> Dict[str, float]: ...

@final
class Calibration:
    """A calibration (SPEC §8)."""

    @classmethod
    def load(cls, path: _Path) -> "Calibration":
        """Reads a calibration file (TOML)."""
    def save(self, path: _Path, *, force: bool = False) -> None:
        """Writes the calibration file; refuses to overwrite unless `force`."""
    def to_toml(self) -> str: ...
    def to_dict(self) -> Dict[str, Any]:
        """Every number of the calibration, as in the file."""
    def report(self) -> str:
        """The Markdown calibration report (only after `forcefuse.calibrate`)."""
    @property
    def sample_period_s(self) -> float: ...
    @property
    def mass_kg(self) -> float: ...
    @property
    def mass_std_kg(self) -> float: ...
    @property
    def force_bias_n(self) -> _F64: ...
    @property
    def accelerometers(self) -> int: ...
    @property
    def robot_time_s(self) -> float: ...
    @property
    def warnings(self) -> List[str]: ...
    def observer(self) -> Observer:
        """A new observer at rest."""
    def impedance_controller(
        self,
        *,
        stiffness_n_per_m: Optional[float] = None,
        damping_ns_per_m: Optional[float] = None,
        mass_kg: Optional[float] = None,
        output_weight: Optional[float] = None,
        command_weight: Optional[float] = None,
        max_environment_stiffness_n_per_m: Optional[float] = None,
        min_contact_damping_ratio: Optional[float] = None,
    ) -> ImpedanceController:
        """The impedance controller (31) on this calibration's robot models; the target damping
        is raised where the contact loop needs it to stay damped on environments up to
        `max_environment_stiffness_n_per_m` (default 0: the paper's controller, no check)."""

def calibrate(
    log: _Path,
    *,
    servo_stiffness_n_per_m: Optional[float] = None,
    accelerometers: Optional[int] = None,
    tuning: Optional[Mapping[str, float]] = None,
) -> Calibration:
    """Self-calibration on a recorded calibration log (CSV)."""

def observe(calibration: Calibration, log: _Path) -> Dict[str, _F64]:
    """The observer and every baseline over a log: the columns of `forcefuse observe`."""

def plan(
    program: str, *, cell: Optional[_Path] = None, axis: Optional[str] = None
) -> Dict[str, Any]:
    """A program's plan: the columns of `forcefuse plan` (phase a list of str, guard NaN if none)."""
