#!/usr/bin/env python3
"""Times SciPy's least-squares OE(3,3,1) fit on the benchmark record that benches/ident.rs uses
(tests/reference_vectors/oe_bench.json): ARX start, then scipy.optimize.least_squares with
simulate-based residuals and the analytic Jacobian (same fit as make_oe_vectors.py, one start).

Usage: python3 tools/reference/time_oe_scipy.py
"""
import os

# Single-threaded BLAS, like the Rust fit (and no thread contention on a shared machine).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import json  # noqa: E402
import pathlib  # noqa: E402
import sys
import timeit  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import make_oe_vectors as ref  # noqa: E402

RECORD = ref.OUT_DIR / "oe_bench.json"


def main():
    data = json.loads(RECORD.read_text())
    u, y = np.array(data["u"]), np.array(data["y"])

    def fit_default():
        # least_squares defaults (method="trf", tolerances 1e-8): what a user would call.
        start = ref.arx_start(u, y)
        return ref.least_squares(ref.residuals, start, jac=ref.jacobian, args=(u, y))

    def fit_tight():
        # Converged fit as in the reference vectors (MINPACK LM, tolerances 1e-15).
        return ref.fit_oe(u, y, [ref.arx_start(u, y)])

    for name, fn in [("default trf", fit_default), ("tight lm", fit_tight)]:
        runs = 100
        times = timeit.repeat(fn, number=1, repeat=runs)
        sol = fn()
        x = sol.x if hasattr(sol, "x") else sol[0]
        loss = float(np.mean(ref.residuals(x, u, y) ** 2))
        print(f"scipy {scipy.__version__} numpy {np.__version__} {name}: min {min(times) * 1e3:.3f} ms, "
              f"median {sorted(times)[runs // 2] * 1e3:.3f} ms over {runs} runs; loss {loss:.6e}")


if __name__ == "__main__":
    main()
