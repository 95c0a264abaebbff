"""Times a steady-state Kalman observer step in Python, for the ratio in BENCHMARKS.md.

Same shapes as forcefuse's per-axis observer (7 states, 3 measurements, 1 input): a numpy
steady-state loop (x = x + K (z - C x); x = A x + B r) and filterpy's KalmanFilter
(predict + update, the usual way to write it in Python). Reports microseconds per axis-step.

    OPENBLAS_NUM_THREADS=1 env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python3 tools/reference/time_observer_python.py
"""
import timeit

import numpy as np

rng = np.random.default_rng(1)
n, p = 7, 3
A = np.eye(n) + 0.01 * rng.standard_normal((n, n))
B = rng.standard_normal((n, 1))
C = rng.standard_normal((p, n))
K = 0.01 * rng.standard_normal((n, p))
N = 5000
Z = rng.standard_normal((N, p))
R_in = rng.standard_normal(N)


def numpy_loop():
    x = np.zeros(n)
    out = 0.0
    for k in range(N):
        x = x + K @ (Z[k] - C @ x)
        out += x[5]
        x = A @ x + B[:, 0] * R_in[k]
    return out


best = min(timeit.repeat(numpy_loop, number=1, repeat=5))
print(f"numpy steady-state loop: {best / N * 1e6:.2f} us per axis-step")

try:
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=n, dim_z=p, dim_u=1)
    kf.F, kf.H, kf.B = A, C, B
    kf.Q, kf.R = 1e-3 * np.eye(n), np.eye(p)

    def filterpy_loop():
        for k in range(N):
            kf.predict(u=np.array([[R_in[k]]]))
            kf.update(Z[k].reshape(p, 1))

    best = min(timeit.repeat(filterpy_loop, number=1, repeat=3))
    import filterpy

    print(f"filterpy {filterpy.__version__} KalmanFilter predict+update: {best / N * 1e6:.2f} us per axis-step")
except ImportError:
    print("filterpy not installed (pip install filterpy)")
print(f"numpy {np.__version__}")
