"""Sensor models on top of the engine's ground truth: the wrist force/torque sensor (bias, noise,
quantisation) and accelerometers as points of the tool body (mounting rotation, sensitivity,
offset, noise, ADC quantisation and saturation). Noise values are standard deviations per logged
sample; every draw comes from the generator passed in.
"""

from __future__ import annotations

import numpy as np

from .rotations import rpy_to_matrix


def quantise(x, quantum: float):
    """Round to a multiple of `quantum` (no rounding when it is 0)."""
    return np.round(np.asarray(x) / quantum) * quantum if quantum > 0 else np.asarray(x)


class ForceSensor:
    """u = (what the joint transmits to the tool) + b + noise, quantised; N and N·m, tool frame."""

    def __init__(self, cfg: dict):
        self.bias = np.asarray(cfg["bias_n"], dtype=float)
        self.noise = float(cfg["noise_std_n"])
        self.quantum = float(cfg["quantum_n"])
        self.torque_bias = np.asarray(cfg["torque_bias_nm"], dtype=float)
        self.torque_noise = float(cfg["torque_noise_std_nm"])
        self.torque_quantum = float(cfg["torque_quantum_nm"])

    def read(self, force, torque, rng):
        u = quantise(force + self.bias + rng.normal(0.0, self.noise, 3), self.quantum)
        tau = quantise(
            torque + self.torque_bias + rng.normal(0.0, self.torque_noise, 3), self.torque_quantum
        )
        return u, tau


class Accelerometer:
    """V = K_g · R_TAᵀ f_T(point) + V_0 + noise, quantised by an ADC over `range_v` and clipped;
    f_T the specific force (m/s², tool frame) of the tool-body point at `position_m`."""

    def __init__(self, cfg: dict):
        self.sensitivity = np.asarray(cfg["sensitivity_v_per_mps2"], dtype=float)
        self.offset = np.asarray(cfg["offset_v"], dtype=float)
        self.noise = float(cfg["noise_std_v"])
        self.position = np.asarray(cfg["position_m"], dtype=float)
        self.mounting = rpy_to_matrix(cfg["mounting_rpy_rad"])  # R_TA
        lo, hi = cfg["range_v"]
        self.range = (float(lo), float(hi))
        self.lsb = (hi - lo) / (2 ** int(cfg["adc_bits"]))

    def read(self, specific_force_tool, rng):
        v = self.sensitivity * (self.mounting.T @ specific_force_tool) + self.offset
        v = v + rng.normal(0.0, self.noise, 3)
        lo, hi = self.range
        return np.clip(lo + quantise(v - lo, self.lsb), lo, hi)
