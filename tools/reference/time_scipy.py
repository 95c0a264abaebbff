#!/usr/bin/env python3
"""Times SciPy's solve_discrete_are / solve_continuous_are (and ZOH c2d) on the benchmark system
of benches/numerics.rs (tests/reference_vectors/bench_system.json), for the ratio in
BENCHMARKS.md. Run with OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset (they slow NumPy here):
    OPENBLAS_NUM_THREADS=1 env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python3 tools/reference/time_scipy.py
(single-threaded BLAS: on this 2-core shared machine the threaded default is ~8x slower for 4x4).
"""

import json
import timeit
from pathlib import Path

import numpy as np
import scipy
import scipy.linalg as sla
import scipy.signal as sig

root = Path(__file__).resolve().parents[2]
v = json.loads((root / "tests" / "reference_vectors" / "bench_system.json").read_text())
a, ad, c, q, r = (np.array(v[k]) for k in ("a", "ad", "c", "q", "r"))
robot = tuple(np.array(v[k]) for k in ("robot_a", "robot_b", "robot_c", "robot_d"))
h = v["h"]

cases = {
    "dare_4x4 (solve_discrete_are)": lambda: sla.solve_discrete_are(ad.T, c.T, q, r),
    "care_4x4 (solve_continuous_are)": lambda: sla.solve_continuous_are(a.T, c.T, q, r),
    "c2d_zoh_3state (cont2discrete)": lambda: sig.cont2discrete(robot, h, method="zoh"),
}
print(f"numpy {np.__version__}, scipy {scipy.__version__}")
for name, fn in cases.items():
    timer = timeit.Timer(fn)
    n, _ = timer.autorange()
    best = min(timer.repeat(repeat=5, number=n)) / n
    print(f"{name:36s} {best * 1e6:9.1f} µs")
