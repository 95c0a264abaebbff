"""forcefuse: a self-calibrating 3D contact-force observer for robot manipulators.

Python bindings of the Rust library. Units and frames are the library's: positions world, m;
forces N (tool frame unless named ``_world``); orientations ``R_WT`` as quaternions
``[w, x, y, z]``; accelerometer outputs V.
"""

from ._forcefuse import (
    Calibration,
    ForcefuseError,
    ImpedanceController,
    Observer,
    Output,
    calibrate,
    observe,
    plan,
)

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
