#!/usr/bin/env python3
"""Reference vectors for forcefuse's output-error identification (src/ident.rs).

Writes, into tests/reference_vectors/:
  oe_scipy.json  random stable 3rd-order systems, PRBS input, 5 % output noise, and SciPy's
                 converged OE(3,3,1) least-squares fit of each (parameters and loss);
  oe_servo.json  exact zero-order-hold model of the SPEC's servo
                 wn^2 / ((s^2 + 2 zeta wn s + wn^2)(tau s + 1)), h = 4 ms, as B/F with nk = 1;
  oe_bench.json  a 2500-sample servo step record with 1 um output noise (benchmark data).

Conventions (Matlab `oe`): y_k = B(q)/F(q) u_k + e_k, B = [0]*nk + [b1..b_nb], F = [1, f1..f_nf],
zero initial conditions. Usage: python3 tools/reference/make_oe_vectors.py
"""
import json
import pathlib
import platform
import sys

import numpy as np
import scipy
from scipy import signal
from scipy.optimize import least_squares

SEED = 20240611
N_SYSTEMS = 20
N_SAMPLES = 600
NOISE_FRACTION = 0.05
NB, NF, NK = 3, 3, 1
OUT_DIR = pathlib.Path(__file__).resolve().parents[2] / "tests" / "reference_vectors"


def simulate(theta, u, nb=NB, nk=NK):
    """Noise-free OE output for theta = [b1..b_nb, f1..f_nf]."""
    b = np.concatenate([np.zeros(nk), theta[:nb]])
    f = np.concatenate([[1.0], theta[nb:]])
    return signal.lfilter(b, f, u)


def is_stable(f_tail):
    return bool(np.all(np.abs(np.roots(np.concatenate([[1.0], f_tail]))) < 1.0))


def residuals(theta, u, y):
    return y - simulate(theta, u)


def jacobian(theta, u, y, nb=NB, nk=NK):
    """d(residual)/d(theta): -(u/F) shifted for b, +(yhat/F) shifted for f."""
    f = np.concatenate([[1.0], theta[nb:]])
    w = simulate(theta, u)
    uf = signal.lfilter([1.0], f, u)
    wf = signal.lfilter([1.0], f, w)
    n = len(u)
    jac = np.zeros((n, len(theta)))
    for i in range(nb):
        lag = nk + i
        jac[lag:, i] = -uf[: n - lag]
    for j in range(len(theta) - nb):
        lag = j + 1
        jac[lag:, nb + j] = wf[: n - lag]
    return jac


def arx_start(u, y, nb=NB, nf=NF, nk=NK):
    """ARX least squares with zero initial conditions; returns [b..., a...]."""
    n = len(u)
    cols = []
    for i in range(nb):
        lag = nk + i
        cols.append(np.concatenate([np.zeros(lag), u[: n - lag]]))
    for j in range(nf):
        lag = j + 1
        cols.append(-np.concatenate([np.zeros(lag), y[: n - lag]]))
    phi = np.column_stack(cols)
    theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
    return theta


def stabilize(theta, nb=NB):
    roots = np.roots(np.concatenate([[1.0], theta[nb:]]))
    roots = np.where(np.abs(roots) > 1.0, 1.0 / np.conj(roots), roots)
    roots = np.where(np.abs(roots) >= 0.999, roots * 0.999 / np.abs(roots), roots)
    return np.concatenate([theta[:nb], np.real(np.poly(roots))[1:]])


def fit_oe(u, y, starts):
    """Converged SciPy OE fit: MINPACK Levenberg-Marquardt, analytic Jacobian, tight tolerances,
    best of the given starts. Returns (theta, loss, nfev)."""
    best = None
    for start in starts:
        if not is_stable(start[NB:]):
            start = stabilize(start)
        sol = least_squares(residuals, start, jac=jacobian, args=(u, y), method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=20000)
        if not is_stable(sol.x[NB:]):
            continue
        loss = float(np.mean(residuals(sol.x, u, y) ** 2))
        if best is None or loss < best[1]:
            best = (sol.x, loss, int(sol.nfev))
    return best


def random_system(rng):
    """Random stable 3rd-order B/F (nk = 1) without near pole-zero cancellations."""
    while True:
        if rng.random() < 0.5:
            r, ang = rng.uniform(0.5, 0.95), rng.uniform(0.1, 1.5)
            poles = [r * np.exp(1j * ang), r * np.exp(-1j * ang), rng.uniform(-0.5, 0.9)]
        else:
            poles = list(rng.uniform(-0.5, 0.95, size=3))
        f = np.real(np.poly(poles))
        b = rng.normal(size=NB)
        zeros = np.roots(b)
        if np.min(np.abs(zeros[:, None] - np.array(poles)[None, :])) > 0.15:
            return b, f


def prbs(rng, n):
    """+/-1 maximum-length sequence (10-bit register, random initial state)."""
    state = rng.integers(0, 2, size=10)
    if not state.any():
        state[0] = 1
    seq, _ = signal.max_len_seq(10, state=state, length=n)
    return 2.0 * seq - 1.0


def make_scipy_vectors(rng):
    systems = []
    for index in range(N_SYSTEMS):
        b, f = random_system(rng)
        u = prbs(rng, N_SAMPLES)
        y0 = signal.lfilter(np.concatenate([[0.0], b]), f, u)
        y = y0 + NOISE_FRACTION * np.std(y0) * rng.normal(size=N_SAMPLES)
        # Round to 12 significant digits before fitting: the stored data are the fitted data.
        y = np.array([float(f"{v:.12g}") for v in y])
        theta_true = np.concatenate([b, f[1:]])
        perturbed = theta_true + 0.05 * np.abs(theta_true) * rng.normal(size=theta_true.size)
        theta, loss, nfev = fit_oe(u, y, [arx_start(u, y), perturbed, theta_true])
        systems.append({
            "index": index,
            "b_true": [0.0] + b.tolist(),
            "f_true": f.tolist(),
            "loss_true": float(np.mean(residuals(theta_true, u, y) ** 2)),
            "b_scipy": [0.0] + theta[:NB].tolist(),
            "f_scipy": [1.0] + theta[NB:].tolist(),
            "loss_scipy": loss,
            "nfev_scipy": nfev,
            "u": u.tolist(),
            "y": y.tolist(),
        })
    return systems


def servo_zoh(h=0.004, fn_hz=8.0, zeta=0.7, tau=0.008):
    wn = 2.0 * np.pi * fn_hz
    num = [wn * wn]
    den = np.polymul([1.0, 2.0 * zeta * wn, wn * wn], [tau, 1.0])
    a, bm, c, d = signal.tf2ss(num, den)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, bm, c, d), h, method="zoh")
    bz, fz = signal.ss2tf(ad, bd, cd, dd)
    bz, fz = bz[0] / fz[0], fz / fz[0]
    lead = float(bz[0])
    bz[0] = 0.0  # strictly proper: nk = 1
    return {"h_s": h, "natural_freq_hz": fn_hz, "damping_ratio": zeta, "prefilter_tau_s": tau,
            "nk": 1, "b": bz.tolist(), "f": fz.tolist(), "discarded_b0": lead,
            "method": "scipy.signal tf2ss + cont2discrete(zoh) + ss2tf"}


def bench_record(rng, servo, n=2500, amplitude=0.05, noise_std=1e-6):
    """Step up at 0.2 s, back down at 5.2 s; 1 um white output noise."""
    u = np.zeros(n)
    u[50:1300] = amplitude
    y = signal.lfilter(servo["b"], servo["f"], u) + noise_std * rng.normal(size=n)
    y = np.array([float(f"{v:.12g}") for v in y])
    return {"noise_std_m": noise_std, "amplitude_m": amplitude, "u": u.tolist(), "y": y.tolist()}


def main():
    rng = np.random.default_rng(SEED)
    meta = {"seed": SEED, "numpy": np.__version__, "scipy": scipy.__version__,
            "python": platform.python_version(), "generator": "tools/reference/make_oe_vectors.py"}
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    systems = make_scipy_vectors(rng)
    (OUT_DIR / "oe_scipy.json").write_text(json.dumps(
        {**meta, "orders": {"nb": NB, "nf": NF, "nk": NK}, "samples": N_SAMPLES,
         "noise_fraction": NOISE_FRACTION, "loss": "mean squared output error",
         "systems": systems}, separators=(",", ":")) + "\n")
    servo = servo_zoh()
    (OUT_DIR / "oe_servo.json").write_text(json.dumps({**meta, **servo}, indent=1) + "\n")
    (OUT_DIR / "oe_bench.json").write_text(json.dumps(
        {**meta, "servo_b": servo["b"], "servo_f": servo["f"], **bench_record(rng, servo)},
        separators=(",", ":")) + "\n")
    worst = max(s["loss_scipy"] / s["loss_true"] for s in systems)
    print(f"wrote {len(systems)} systems; worst loss_scipy/loss_true = {worst:.6f}", file=sys.stderr)


if __name__ == "__main__":
    main()
