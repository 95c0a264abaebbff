"""Configuration of the PyBullet arm world: a small TOML file (or dict) whose keys mirror
forcefuse's scenario (`scenarios/default.toml`) where the two share a meaning. Every key has a
default; unknown keys are an error. Units are in the key names; vectors are per axis x, y, z;
`_m` vectors of the tool are in the tool frame T.
"""

from __future__ import annotations

import copy
import tomllib

DEFAULT_CONFIG: dict = {
    "seed": 1,
    "sample_period_s": 0.004,  # h: must equal the plan's row spacing
    "physics_substeps": 8,  # physics steps per sample period (2 kHz at h = 4 ms; at 1 kHz the
    # joint PD with the tool pressing on a floor near the workspace edge went unstable)
    "settle_s": 1.0,  # servo holds the plan's first row this long before the log starts
    "arm": {
        # The iiwa base (its axes aligned with the world's) on a 0.3 m pedestal, placed so that
        # the default cell's start pose [0.8, 0, 0.6] (tool down) and the calibration program's
        # poses A, C, B, steps, sweeps and contacts stay ≥ 0.2 rad inside the joint limits; the
        # free-contact runs along y and z fit too; along x (0.48 m toward +x) and oblique they do
        # not from that start: their cells start elsewhere (`cells.ARM_START_M`, README).
        "base_position_m": [0.2, 0.3, 0.3],
        # Start configuration guess for the first inverse kinematics (null-space pull toward it).
        "rest_joints_rad": [-1.018, 1.236, 1.231, -1.212, 2.01, -1.39, 0.096],
        "servo_freq_hz": 8.0,  # joint PD: K_i = M_ii ω², D_i = 2 ζ ω M_ii (M at the start pose)
        "servo_damping_ratio": 0.9,
        "prefilter_tau_s": 0.008,  # joint reference prefilter (as forcefuse's robot.prefilter_tau_s)
        "payload_in_gravity_model": False,  # gravity compensation of the arm alone, or arm + tool
        "joint_position_noise_std_rad": 1e-6,  # encoder noise (pose from forward kinematics)
        "flange_offset_m": 0.045,  # tool frame origin along the last link's z, m
    },
    "tool": {
        "mass_kg": 4.0,
        "com_offset_m": [0.0, 0.0, 0.06],
        "inertia_kgm2": [0.012, 0.012, 0.006],  # principal moments about the centre of mass
        "tip_offset_m": [0.0, 0.0, 0.0],  # contact point (the centre of the tip sphere)
        "tip_radius_m": 0.005,
        "friction": 0.3,  # Coulomb coefficient, tip on screen
    },
    "force_sensor": {
        "bias_n": [5.0, -3.0, 8.0],
        "noise_std_n": 0.2,
        "quantum_n": 0.025,
        "torque_bias_nm": [0.0, 0.0, 0.0],
        "torque_noise_std_nm": 0.01,
        "torque_quantum_nm": 0.00125,
    },
    "accelerometer": [
        {
            "sensitivity_v_per_mps2": [0.051, 0.049, 0.050],
            "offset_v": [2.50, 2.47, 2.53],
            "noise_std_v": 0.003,
            "adc_bits": 16,
            "range_v": [0.0, 5.0],
            "mounting_rpy_rad": [0.0, 0.0, 0.0],
            "position_m": [0.03, 0.0, 0.06],
        },
        {
            "sensitivity_v_per_mps2": [0.102, 0.097, 0.100],
            "offset_v": [2.52, 2.46, 2.49],
            "noise_std_v": 0.012,
            "adc_bits": 16,
            "range_v": [0.0, 5.0],
            "mounting_rpy_rad": [0.0, 0.0, 0.0],
            "position_m": [0.0, 0.03, 0.06],
        },
    ],
    "screen": {
        # A plate on a prismatic joint along its normal, held by a spring–damper.
        "stiffness_n_per_m": 5000.0,
        "damping_ns_per_m": 80.0,
        "mass_kg": 0.5,
        "half_size_m": 0.25,  # half the side of the square plate
    },
    # Where the surfaces are (world frame), as forcefuse's cell file gives them: the plane through
    # `point_m` with unit `normal` facing the tool. Usually given by the plan's source (--cell).
    "surface": [],
}

_ACCEL_KEYS = set(DEFAULT_CONFIG["accelerometer"][0])
_SURFACE_KEYS = {"point_m", "normal"}


class ConfigError(ValueError):
    """A configuration key is unknown or its value is invalid."""


def load_config(path: str | None = None, overrides: dict | None = None) -> dict:
    """The defaults, updated by the TOML file at `path` and then by `overrides` (nested dicts)."""
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    if path is not None:
        with open(path, "rb") as f:
            _merge(cfg, tomllib.load(f), "")
    if overrides:
        _merge(cfg, overrides, "")
    _validate(cfg)
    return cfg


def _merge(cfg: dict, new: dict, where: str) -> None:
    for key, value in new.items():
        name = f"{where}{key}"
        if key not in cfg:
            raise ConfigError(f"unknown key `{name}`")
        if key == "accelerometer":
            if not isinstance(value, list) or not value:
                raise ConfigError("`accelerometer` must be a non-empty array of tables")
            cfg[key] = []
            for i, acc in enumerate(value):
                unknown = set(acc) - _ACCEL_KEYS
                if unknown:
                    raise ConfigError(f"unknown key `accelerometer[{i}].{sorted(unknown)[0]}`")
                entry = copy.deepcopy(DEFAULT_CONFIG["accelerometer"][0])
                entry.update(acc)
                cfg[key].append(entry)
        elif key == "surface":
            for i, s in enumerate(value):
                if set(s) != _SURFACE_KEYS:
                    raise ConfigError(f"`surface[{i}]` needs exactly the keys point_m, normal")
            cfg[key] = copy.deepcopy(list(value))
        elif isinstance(cfg[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"`{name}` must be a table")
            _merge(cfg[key], value, f"{name}.")
        else:
            cfg[key] = value


def _validate(cfg: dict) -> None:
    def positive(name, v):
        if not (isinstance(v, (int, float)) and v > 0):
            raise ConfigError(f"`{name}` must be > 0, got {v!r}")

    positive("sample_period_s", cfg["sample_period_s"])
    if not (isinstance(cfg["physics_substeps"], int) and cfg["physics_substeps"] >= 1):
        raise ConfigError("`physics_substeps` must be an integer ≥ 1")
    positive("tool.mass_kg", cfg["tool"]["mass_kg"])
    positive("arm.prefilter_tau_s", cfg["arm"]["prefilter_tau_s"])
    positive("tool.tip_radius_m", cfg["tool"]["tip_radius_m"])
    positive("screen.stiffness_n_per_m", cfg["screen"]["stiffness_n_per_m"])
    positive("screen.mass_kg", cfg["screen"]["mass_kg"])
    for name in ("noise_std_n", "quantum_n", "torque_noise_std_nm", "torque_quantum_nm"):
        if cfg["force_sensor"][name] < 0:
            raise ConfigError(f"`force_sensor.{name}` must be ≥ 0")
    for i, acc in enumerate(cfg["accelerometer"]):
        if any(s == 0 for s in acc["sensitivity_v_per_mps2"]):
            raise ConfigError(f"`accelerometer[{i}].sensitivity_v_per_mps2` must be non-zero")
        lo, hi = acc["range_v"]
        if not hi > lo:
            raise ConfigError(f"`accelerometer[{i}].range_v` must be increasing")
