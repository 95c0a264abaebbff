#!/usr/bin/env python3
"""Reference test vectors for forcefuse's `lti` and `riccati` modules.

Writes JSON files into tests/reference_vectors/ (paths relative to the repository root):

- care.json, dare.json   : stabilising Riccati solutions (SciPy solve_continuous_are / _discrete_are)
- lqr.json               : continuous and discrete LQR gains (python-control lqr / dlqr)
- kalman.json            : continuous and discrete Kalman gains (python-control lqe / dlqe, plus the
                           discrete filter gain P Cᵀ (C P Cᵀ + R)⁻¹ computed here from dlqe's P)
- c2d.json               : zero-order-hold discretisations (SciPy cont2discrete), poles, DC gains,
                           and for SISO cases ss2tf of the discrete model
- robot_axis_zoh.json    : the paper's robot axis ωn²/((s²+2ζωn s+ωn²)(τs+1)) at h = 4 ms as
                           B(q)/F(q) with nk = 1, plus a step response (dlsim)
- bench_system.json      : the fixed 4-state system used by benches/numerics.rs and time_scipy.py

Matrices are stored as lists of rows. Every file records the generator's tool versions and seed.
Usage: python3 tools/reference/make_vectors.py [--seed N] [--out DIR]
"""

import argparse
import json
import platform
from pathlib import Path

import control
import numpy as np
import scipy
import scipy.linalg as sla
import scipy.signal as sig

N_RANDOM = 24  # random systems per family (sizes 1–6 states, 1–3 inputs/outputs)


def rows(m):
    return np.atleast_2d(np.asarray(m, dtype=float)).tolist()


def meta(seed, description):
    return {
        "description": description,
        "generator": "tools/reference/make_vectors.py",
        "seed": seed,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
    }


def random_orthogonal(rng, n):
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def spd(rng, n, cond=1.0, rank=None):
    """Symmetric PSD matrix with eigenvalues log-spaced over `cond` (rank-deficient if asked)."""
    u = random_orthogonal(rng, n)
    eig = np.logspace(0, -np.log10(cond), n) if n > 1 else np.ones(1)
    if rank is not None:
        eig[rank:] = 0.0
    return u @ np.diag(eig) @ u.T


def continuous_system(rng, n, m, p, kind):
    """(A, B, C) continuous-time, with the requested kind of ill-conditioning."""
    if kind == "spread":
        # Widely spread real eigenvalues (−1e-3 … −1e3), some conjugate pairs.
        mags = np.logspace(-3, 3, n)
        t = np.diag(-mags)
        for k in range(0, n - 1, 3):
            t[k, k + 1] = mags[k + 1] * 0.5
            t[k + 1, k] = -mags[k + 1] * 0.5
        s = random_orthogonal(rng, n) @ np.diag(np.logspace(0, 1, n))
        a = s @ t @ np.linalg.inv(s)
    elif kind == "unstable":
        a = rng.standard_normal((n, n)) + 0.5 * np.eye(n)
    else:
        a = rng.standard_normal((n, n)) - 0.3 * np.eye(n)
    b = rng.standard_normal((n, m))
    c = rng.standard_normal((p, n))
    if kind == "near_unobservable" and n > 1:
        # C almost orthogonal to one (stable) eigenvector of A: a nearly unobservable mode.
        a = a - (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(n)
        w, v = np.linalg.eig(a)
        k = int(np.argmin(np.abs(w.imag)))
        vk = np.real(v[:, k])
        vk /= np.linalg.norm(vk)
        c = c - np.outer(c @ vk, vk) + 1e-7 * rng.standard_normal((p, n))
    return a, b, c


def weights(rng, n, m, kind):
    if kind == "cond_qr":
        return spd(rng, n, cond=1e8), spd(rng, m, cond=1e6)
    if kind == "near_unobservable":
        return spd(rng, n, rank=max(1, n - 1)) + 1e-9 * np.eye(n), spd(rng, m, cond=10.0)
    return spd(rng, n, cond=100.0) + 0.1 * np.eye(n), spd(rng, m, cond=10.0) + 0.1 * np.eye(m)


KINDS = ["random", "unstable", "spread", "near_unobservable", "cond_qr"]


def rel_residual_care(a, b, q, r, x):
    res = a.T @ x + x @ a - x @ b @ np.linalg.solve(r, b.T) @ x + q
    return float(np.linalg.norm(res) / np.linalg.norm(q))


def rel_residual_dare(a, b, q, r, x):
    atxb = a.T @ x @ b
    res = a.T @ x @ a - x - atxb @ np.linalg.solve(r + b.T @ x @ b, atxb.T) + q
    return float(np.linalg.norm(res) / np.linalg.norm(q))


def make_systems(rng):
    systems = []
    for i in range(N_RANDOM):
        kind = KINDS[i % len(KINDS)]
        n = 1 + (i % 6)
        m = 1 + (i // 6) % 3
        p = 1 + (i // 2) % 3
        if kind == "near_unobservable" and n == 1:
            n = 3
        a, b, c = continuous_system(rng, n, m, p, kind)
        q, r = weights(rng, n, m, kind)
        qe, re_ = weights(rng, n, p, kind)
        # Sample period: at most 1/(5·fastest mode) rad so the ZOH model stays well conditioned.
        fastest = max(np.max(np.abs(np.linalg.eigvals(a))), 1e-3)
        h = float(min(0.1, 2.0 / fastest))
        ad, bd, _, _, _ = sig.cont2discrete((a, b, c, np.zeros((p, m))), h, method="zoh")
        systems.append(dict(name=f"{kind}_{i:02d}_n{n}m{m}p{p}", kind=kind, n=n, m=m, p=p,
                            a=a, b=b, c=c, q=q, r=r, qe=qe, re=re_, h=h, ad=ad, bd=bd))
    return systems


def riccati_vectors(systems, seed):
    care, dare = [], []
    for s in systems:
        x = sla.solve_continuous_are(s["a"], s["b"], s["q"], s["r"])
        care.append(dict(name=s["name"], kind=s["kind"], a=rows(s["a"]), b=rows(s["b"]),
                         q=rows(s["q"]), r=rows(s["r"]), x=rows(x),
                         scipy_relative_residual=rel_residual_care(s["a"], s["b"], s["q"], s["r"], x)))
        xd = sla.solve_discrete_are(s["ad"], s["bd"], s["q"], s["r"])
        dare.append(dict(name=s["name"], kind=s["kind"], a=rows(s["ad"]), b=rows(s["bd"]),
                         q=rows(s["q"]), r=rows(s["r"]), x=rows(xd),
                         scipy_relative_residual=rel_residual_dare(s["ad"], s["bd"], s["q"], s["r"], xd)))
    return (
        {"meta": meta(seed, "CARE AᵀX + XA − XBR⁻¹BᵀX + Q = 0, scipy.linalg.solve_continuous_are"),
         "cases": care},
        {"meta": meta(seed, "DARE AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0, "
                            "scipy.linalg.solve_discrete_are; A, B = ZOH of the CARE systems"),
         "cases": dare},
    )


def lqr_vectors(systems, seed):
    cases = []
    for s in systems:
        k, x, e = control.lqr(s["a"], s["b"], s["q"], s["r"])
        kd, xd, ed = control.dlqr(s["ad"], s["bd"], s["q"], s["r"])
        cases.append(dict(name=s["name"], kind=s["kind"], h=s["h"],
                          a=rows(s["a"]), b=rows(s["b"]), ad=rows(s["ad"]), bd=rows(s["bd"]),
                          q=rows(s["q"]), r=rows(s["r"]),
                          k=rows(k), x=rows(x), kd=rows(kd), xd=rows(xd)))
    return {"meta": meta(seed, "LQR: control.lqr (u = −Kx, K = R⁻¹BᵀX) and control.dlqr "
                               "(K = (R + BᵀXB)⁻¹BᵀXA) on the same systems"), "cases": cases}


def kalman_vectors(systems, seed):
    cases = []
    for s in systems:
        n, p = s["n"], s["p"]
        eye = np.eye(n)
        l, pc, _ = control.lqe(s["a"], eye, s["c"], s["qe"], s["re"])
        lp, pd, _ = control.dlqe(s["ad"], eye, s["c"], s["qe"], s["re"])
        kf = pd @ s["c"].T @ np.linalg.inv(s["c"] @ pd @ s["c"].T + s["re"])
        cases.append(dict(name=s["name"], kind=s["kind"], h=s["h"],
                          a=rows(s["a"]), ad=rows(s["ad"]), c=rows(s["c"]),
                          q=rows(s["qe"]), r=rows(s["re"]),
                          gain=rows(l), covariance=rows(pc),
                          predictor_gain=rows(lp), filter_gain=rows(kf),
                          prior_covariance=rows(pd)))
    return {"meta": meta(seed, "Kalman gains: control.lqe (K = P Cᵀ R⁻¹, G = I), control.dlqe "
                               "(predictor gain A P Cᵀ (C P Cᵀ + R)⁻¹, P a-priori), filter gain "
                               "P Cᵀ (C P Cᵀ + R)⁻¹ from dlqe's P"), "cases": cases}


def c2d_vectors(systems, seed):
    cases = []
    for s in systems:
        d = np.zeros((s["p"], s["m"]))
        ad, bd, cd, dd, _ = sig.cont2discrete((s["a"], s["b"], s["c"], d), s["h"], method="zoh")
        case = dict(name=s["name"], kind=s["kind"], h=s["h"],
                    a=rows(s["a"]), b=rows(s["b"]), c=rows(s["c"]), d=rows(d),
                    ad=rows(ad), bd=rows(bd),
                    poles_re=np.linalg.eigvals(s["a"]).real.tolist(),
                    poles_im=np.linalg.eigvals(s["a"]).imag.tolist(),
                    dpoles_re=np.linalg.eigvals(ad).real.tolist(),
                    dpoles_im=np.linalg.eigvals(ad).imag.tolist(),
                    dc_gain=rows(d - s["c"] @ np.linalg.solve(s["a"], s["b"])),
                    ddc_gain=rows(dd + cd @ np.linalg.solve(np.eye(s["n"]) - ad, bd)))
        if s["m"] == 1 and s["p"] == 1:
            num, den = sig.ss2tf(ad, bd, cd, dd)
            case["tf_b"] = np.asarray(num).ravel().tolist()
            case["tf_f"] = np.asarray(den).ravel().tolist()
        cases.append(case)
    return {"meta": meta(seed, "ZOH c2d: scipy.signal.cont2discrete(method='zoh'); poles by "
                               "numpy.linalg.eigvals; DC gains; SISO: scipy.signal.ss2tf of the "
                               "discrete model (descending powers of z = ascending powers of q⁻¹)"),
            "cases": cases}


def robot_axis_vector(seed):
    wn, zeta, tau, h = 2 * np.pi * 8.0, 0.7, 0.008, 0.004
    num_c = [wn ** 2]
    den_c = np.polymul([1.0, 2 * zeta * wn, wn ** 2], [tau, 1.0])
    a, b, c, d = sig.tf2ss(num_c, den_c)
    ad, bd, cd, dd, _ = sig.cont2discrete((a, b, c, d), h, method="zoh")
    num, den = sig.ss2tf(ad, bd, cd, dd)
    num = np.asarray(num).ravel()
    den = np.asarray(den).ravel()
    steps = 200
    _, y, _ = sig.dlsim((ad, bd, cd, dd, h), np.ones(steps))
    return {
        "meta": meta(seed, "Robot axis wn²/((s²+2ζwn s+wn²)(τs+1)), wn = 2π·8 rad/s, ζ = 0.7, "
                           "τ = 8 ms, ZOH at h = 4 ms (cont2discrete), ss2tf → B(q)/F(q), nk = 1"),
        "natural_freq_rad_s": wn, "damping_ratio": zeta, "prefilter_tau_s": tau,
        "sample_period_s": h,
        "continuous": {"num": list(map(float, num_c)), "den": den_c.tolist(),
                       "a": rows(a), "b": rows(b), "c": rows(c), "d": rows(d)},
        "discrete": {"a": rows(ad), "b": rows(bd), "c": rows(cd), "d": rows(dd)},
        "b": num.tolist(), "f": den.tolist(), "nk": 1,
        "poles_re": np.roots(den).real.tolist(), "poles_im": np.roots(den).imag.tolist(),
        "step_response": np.asarray(y).ravel().tolist(),
    }


def bench_system(seed):
    """Observer-sized system: the robot axis (3 states, ZOH) plus a random-walk force state,
    two measurements (position, acceleration-like output)."""
    robot = robot_axis_vector(seed)
    ac = np.array(robot["continuous"]["a"])
    n = 4
    a = np.zeros((n, n))
    a[:3, :3] = ac
    a[:3, 3] = [-1e-2, 0.0, 0.0]  # contact-force coupling into the first state
    b = np.zeros((n, 2))
    b[:3, 0] = np.array(robot["continuous"]["b"]).ravel()
    c = np.zeros((2, n))
    c[0, :3] = np.array(robot["continuous"]["c"]).ravel()
    c[1, :] = [0.0, 0.0, 1.0, 0.1]
    q = np.diag([1e-4, 1e-3, 1e-2, 10.0])
    r = np.diag([1e-6, 1e-2])
    h = 0.004
    ad, bd, _, _, _ = sig.cont2discrete((a, b, c, np.zeros((2, 2))), h, method="zoh")
    return {"meta": meta(seed, "Benchmark system (4 states, 2 measurements): CARE/DARE of the "
                               "Kalman dual (Aᵀ, Cᵀ, Q, R); c2d of the robot axis"),
            "a": rows(a), "c": rows(c), "ad": rows(ad), "q": rows(q), "r": rows(r), "h": h,
            "robot_a": robot["continuous"]["a"], "robot_b": robot["continuous"]["b"],
            "robot_c": robot["continuous"]["c"], "robot_d": robot["continuous"]["d"],
            "robot_ad": robot["discrete"]["a"], "robot_bd": robot["discrete"]["b"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=20240601)
    root = Path(__file__).resolve().parents[2]
    ap.add_argument("--out", type=Path, default=root / "tests" / "reference_vectors")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    systems = make_systems(rng)
    care, dare = riccati_vectors(systems, args.seed)
    out = {
        "care.json": care,
        "dare.json": dare,
        "lqr.json": lqr_vectors(systems, args.seed),
        "kalman.json": kalman_vectors(systems, args.seed),
        "c2d.json": c2d_vectors(systems, args.seed),
        "robot_axis_zoh.json": robot_axis_vector(args.seed),
        "bench_system.json": bench_system(args.seed),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    for name, data in out.items():
        (args.out / name).write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.out / name}")
    for fam in ("care", "dare"):
        worst = max(c["scipy_relative_residual"] for c in out[f"{fam}.json"]["cases"])
        print(f"{fam}: {len(out[f'{fam}.json']['cases'])} cases, worst SciPy residual/‖Q‖ {worst:.2e}")


if __name__ == "__main__":
    main()
