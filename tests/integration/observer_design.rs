//! Observer design properties (SPEC §4): Riccati solution, stability, the Newton constraint,
//! static gains, and the allocation-free step.

use forcefuse::lti::StateSpace;
use forcefuse::observer::design::{FORCE_MEASUREMENT, FORCE_STATE, observer_poles, static_gains};
use forcefuse::observer::{AxisModel, AxisNoise, AxisObserver, ObserverTuning, design_axis};
use forcefuse::riccati;
use nalgebra::DMatrix;

use forcefuse::observer::design::paper_cell::{example_model, example_noise};

fn model(h: f64, mass: f64) -> AxisModel {
    example_model(h, mass)
}

fn noise() -> AxisNoise {
    example_noise()
}

/// The example model measured coupled (its axis moved by 5 % of another's step): its model does
/// not hold in contact.
fn coupled_model(h: f64) -> AxisModel {
    AxisModel {
        cross_axis_motion: 0.05,
        ..model(h, 13.0)
    }
}

fn to_d<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |i, j| m[(i, j)])
}

#[test]
fn gains_solve_the_riccati_equation_of_the_stored_matrices() {
    for h in [0.001, 0.002, 0.004] {
        let d = design_axis(&model(h, 13.0), &noise(), &ObserverTuning::default()).unwrap();
        for set in [&d.steady, &d.transient] {
            assert!(
                set.riccati_residual < 1e-10,
                "residual {}",
                set.riccati_residual
            );
            let k = riccati::kalman_discrete(&to_d(&d.a), &to_d(&d.c), &to_d(&set.q), &to_d(&d.r))
                .unwrap();
            let diff = (&k.filter_gain - to_d(&set.gain)).norm() / k.filter_gain.norm();
            assert!(diff < 1e-9, "gain differs by {diff}");
            // Independent residual of the filter DARE for the prior covariance.
            let p = &k.prior_covariance;
            let (a, c, q, r) = (to_d(&d.a), to_d(&d.c), to_d(&set.q), to_d(&d.r));
            let s = &c * p * c.transpose() + &r;
            let res = &a * p * a.transpose()
                - p
                - &a * p * c.transpose() * s.try_inverse().unwrap() * &c * p * a.transpose()
                + &q;
            assert!(res.norm() / p.norm().max(q.norm()) < 1e-10);
        }
    }
}

#[test]
fn observer_is_stable_and_newton_constraint_keeps_its_poles() {
    let d = design_axis(&model(0.004, 13.0), &noise(), &ObserverTuning::default()).unwrap();
    for set in [&d.steady, &d.transient] {
        let poles = observer_poles(&d.a, &d.c, &set.gain);
        assert!(poles.iter().all(|p| p.norm() < 1.0), "{poles:?}");
        // The observer as an LTI system (inputs z, output F̂): the constraint changes only its
        // feedthrough, so its poles are those of A (I − K C) with or without it.
        let mut unconstrained = set.clone();
        unconstrained.newton_correction = 0.0;
        let sys = |g: &forcefuse::observer::GainSet| {
            let ikc = nalgebra::SMatrix::<f64, 7, 7>::identity() - g.gain * d.c;
            let mut dd = DMatrix::zeros(1, 3);
            for j in 0..3 {
                dd[(0, j)] = g.gain[(FORCE_STATE, j)];
            }
            dd[(0, FORCE_MEASUREMENT)] += g.newton_correction;
            StateSpace::discrete(
                to_d(&(d.a * ikc)),
                to_d(&(d.a * g.gain)),
                to_d(&ikc.row(FORCE_STATE).into_owned()),
                dd,
                d.sample_period,
            )
            .unwrap()
        };
        let mut p1: Vec<_> = sys(set).poles().unwrap();
        let mut p0: Vec<_> = sys(&unconstrained).poles().unwrap();
        let key = |c: &nalgebra::Complex<f64>| (c.re, c.im);
        p1.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
        p0.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
        for (a, b) in p0.iter().zip(&p1) {
            assert!((a - b).norm() < 1e-12);
        }
    }
}

#[test]
fn static_gain_from_force_reading_is_one_and_position_is_ignored_at_rest() {
    for (h, m) in [(0.004, 13.0), (0.001, 2.0), (0.002, 30.0)] {
        let d = design_axis(&model(h, m), &noise(), &ObserverTuning::default()).unwrap();
        for set in [&d.steady, &d.transient] {
            let [g_r, g_p, _g_a, g_u] = static_gains(&d.a, &d.b, &d.c, set).unwrap();
            assert!((g_u - 1.0).abs() < 1e-9, "u → F̂ static gain {g_u}");
            // Newton at rest: F̂ = u' whatever the reference and position. Structurally zero;
            // rounding in d2c/c2d leaves ~1e-6 N per metre (1 µN at 1 m).
            assert!(g_r.abs() < 1e-4 && g_p.abs() < 1e-4, "r {g_r} p {g_p} N/m");
        }
    }
}

#[test]
fn at_rest_with_consistent_sensors_the_estimate_is_the_force_reading() {
    // A wrong model (stiffness 2× off, DC gain off) must not bias the estimate at rest.
    let mut m = model(0.004, 13.0);
    m.servo_stiffness *= 2.0;
    m.robot.oe_b = m.robot.oe_b.map(|b| b * 1.01);
    let d = design_axis(&m, &noise(), &ObserverTuning::default()).unwrap();
    let mut obs = AxisObserver::new(d);
    let mut f = 0.0;
    for k in 0..5000 {
        let force = if k < 1000 { 0.0 } else { 30.0 };
        f = obs.step(0.5, 0.5 - force / 1.5e5, 0.0, force);
    }
    assert!((f - 30.0).abs() < 1e-6, "F̂ = {f}");
}

#[test]
fn bad_parameters_are_errors() {
    let mut m = model(0.004, 13.0);
    m.servo_stiffness = -1.0;
    assert!(design_axis(&m, &noise(), &ObserverTuning::default()).is_err());
    let mut n = noise();
    n.force_std_n = f64::NAN;
    assert!(design_axis(&model(0.004, 13.0), &n, &ObserverTuning::default()).is_err());
    let mut m = model(0.004, 13.0);
    m.robot.oe_f = [0.5, 0.0, 0.0]; // pole at z = −0.5: no continuous equivalent
    assert!(design_axis(&m, &noise(), &ObserverTuning::default()).is_err());
}

#[test]
fn paper_continuous_design_is_stable_and_honours_newton_at_rest() {
    let d = forcefuse::observer::design_axis_continuous(
        &model(0.004, 13.0),
        &noise(),
        &ObserverTuning::default(),
    )
    .unwrap();
    let (obs, _gain) = d;
    assert!(obs.is_stable().unwrap());
    let g = obs.dc_gain().unwrap();
    // Inputs [r, p, â, u'].
    assert!((g[(0, 3)] - 1.0).abs() < 1e-9, "u' → F̂ {}", g[(0, 3)]);
    assert!(
        g[(0, 0)].abs() < 1e-4 && g[(0, 1)].abs() < 1e-4,
        "r, p → F̂ {g}"
    );
}

/// Position response (m) of the design's model to a contact force of 1 N held from t = 0, the
/// robot at rest on a zero reference: `p_k = C s_k`, `s⁺ = A s`, the force state at 1 N.
fn position_under_unit_force(d: &forcefuse::observer::design::AxisObserverDesign) -> Vec<f64> {
    let mut s = nalgebra::SVector::<f64, { forcefuse::observer::design::STATES }>::zeros();
    s[FORCE_STATE] = 1.0;
    (0..100)
        .map(|_| {
            let p = (d.c.row(0) * s)[0];
            s = d.a * s;
            p
        })
        .collect()
}

#[test]
fn on_a_decoupled_servo_the_contact_force_acts_on_the_mechanics_not_through_the_prefilter() {
    // The SPEC §7 servo `M p̈ = K (r_f − p) − D ṗ − F` behind the prefilter `τ ṙ_f = r − r_f`:
    // the force reaches the position as `−(1/K) ωn² / (s² + 2ζωn s + ωn²)`, with no prefilter lag.
    let h = 0.004;
    let (wn, zeta): (f64, f64) = (2.0 * std::f64::consts::PI * 8.0, 0.7);
    let model = model(h, 13.0);
    let k = model.servo_stiffness;
    let d = design_axis(&model, &noise(), &ObserverTuning::default()).unwrap();
    assert!(d.model_holds_in_contact);
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let exact = |t: f64| {
        -(1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())) / k
    };
    let p = position_under_unit_force(&d);
    for (i, p) in p.iter().enumerate() {
        let want = exact(i as f64 * h);
        assert!(
            (p - want).abs() <= 1e-6 / k,
            "sample {i}: {p:.6e} m against {want:.6e} m"
        );
    }

    // A cross-coupled servo keeps the force as an equivalent reference offset `−F/K` through
    // the whole identified response: the same static deflection, the prefilter's lag on the way.
    let coupled = AxisModel {
        cross_axis_motion: 0.05,
        ..model
    };
    let d = design_axis(&coupled, &noise(), &ObserverTuning::default()).unwrap();
    assert!(!d.model_holds_in_contact);
    // So does a model that misses its validation step by far more than the position noise (an
    // unmodelled mode, a compliant mount): it is not exact.
    let inexact = AxisModel {
        validation_residual_m: 20.0 * noise().position_std_m,
        ..model
    };
    let d_inexact = design_axis(&inexact, &noise(), &ObserverTuning::default()).unwrap();
    assert!(!d_inexact.model_holds_in_contact);
    // And so does a decoupled, exact model whose servo has integral action (no static
    // deflection, `K = ∞`): the force's column is the static deflection spread over the
    // servo's dynamics, and the integrator's yield to the force is not in the model. (With the
    // column at `K = ∞` the model said the force does not move the robot; on the integral-action
    // world measured decoupled its impact transitions came out 3.4 N against 0.72 N.)
    let integral = AxisModel {
        servo_stiffness: f64::INFINITY,
        ..model.clone()
    };
    let d_integral = design_axis(&integral, &noise(), &ObserverTuning::default()).unwrap();
    assert!(!d_integral.model_holds_in_contact);
    assert_eq!(d_inexact.a, d.a);
    let q = position_under_unit_force(&d);
    assert!(
        (q[99] - exact(99.0 * h)).abs() <= 1e-3 / k,
        "static {:.4e}",
        q[99]
    );
    assert!(
        q[3].abs() < 0.8 * exact(3.0 * h).abs(),
        "12 ms: {:.4e} against the mechanics' {:.4e}",
        q[3],
        exact(3.0 * h)
    );
}

/// Runs the observer of `d` on noise-free measurements of its own model, at rest on a zero
/// reference, under a contact force of 0 N, then 30 N from sample 100 (an impact), then 50 N from
/// sample 200 (a change in contact): per sample whether it ran a transient and whether that was
/// a force change, and the estimate.
fn run_on_force_steps(
    d: &forcefuse::observer::design::AxisObserverDesign,
) -> Vec<(bool, bool, f64)> {
    let mut observer = AxisObserver::new(d.clone());
    let mut truth = nalgebra::SVector::<f64, { forcefuse::observer::design::STATES }>::zeros();
    (0..300)
        .map(|k| {
            truth[FORCE_STATE] = match k {
                0..100 => 0.0,
                100..200 => 30.0,
                _ => 50.0,
            };
            let z = d.c * truth;
            let f = observer.update(z[0], z[1], z[2]);
            let out = (observer.in_transient(), observer.in_force_change(), f);
            observer.propagate(0.0);
            truth = d.a * truth;
            out
        })
        .collect()
}

#[test]
fn a_change_of_the_contact_force_keeps_the_model_where_the_servo_is_decoupled() {
    let h = 0.004;
    let decoupled = model(h, 13.0);
    let d = design_axis(&decoupled, &noise(), &ObserverTuning::default()).unwrap();
    let run = run_on_force_steps(&d);
    assert!(
        run[..100].iter().all(|&(t, _, _)| !t),
        "no transient at rest"
    );
    assert!(
        run[100].0 && !run[100].1,
        "the impact is a transient of the model"
    );
    assert!(
        run[200].0 && run[200].1,
        "the change in contact is a force change"
    );
    assert!((run[299].2 - 50.0).abs() < 0.01, "estimate {}", run[299].2);

    let coupled = AxisModel {
        cross_axis_motion: 0.05,
        ..decoupled
    };
    let d = design_axis(&coupled, &noise(), &ObserverTuning::default()).unwrap();
    let run = run_on_force_steps(&d);
    assert!(run[100].0 && !run[100].1);
    assert!(
        run[200].0 && run[200].1,
        "on a coupled servo too the change in contact is a force change (with its static \
         deflection free)"
    );
    assert!((run[299].2 - 50.0).abs() < 0.01, "estimate {}", run[299].2);
}

/// A servo whose stiffness in contact is not the calibrated one (a real arm's varies over the
/// workspace): its model does not hold in contact, and a held contact force deflects it by
/// `F/K_true`, not `F/K`. The observer runs on noise-free measurements of the true servo (a
/// quarter of the calibrated stiffness) pressed with 60 N from sample 100. Once the impact has
/// passed the position offset has taken the unexplained deflection: the steady filter runs quiet
/// through the held contact instead of retriggering a transient whenever one ends
/// (`docs/observer.md` §3, "A force change frees the static deflection"). Before: 462 of its 500
/// held-contact samples ran a transient.
#[test]
fn a_held_contact_on_a_servo_softer_than_calibrated_settles_to_the_steady_filter() {
    let calibrated = coupled_model(0.004);
    let true_servo = AxisModel {
        servo_stiffness: 0.25 * calibrated.servo_stiffness,
        ..calibrated.clone()
    };
    let tuning = ObserverTuning::default();
    let d = design_axis(&calibrated, &noise(), &tuning).unwrap();
    let truth_design = design_axis(&true_servo, &noise(), &tuning).unwrap();
    assert!(!d.model_holds_in_contact);
    let mut observer = AxisObserver::new(d.clone());
    let mut truth = nalgebra::SVector::<f64, { forcefuse::observer::design::STATES }>::zeros();
    let run: Vec<(bool, f64)> = (0..1000)
        .map(|k| {
            truth[FORCE_STATE] = if k < 100 { 0.0 } else { 60.0 };
            let z = truth_design.c * truth;
            let f = observer.update(z[0], z[1], z[2]);
            let out = (observer.in_transient(), f);
            observer.propagate(0.0);
            truth = truth_design.a * truth;
            out
        })
        .collect();
    assert!(run[100].0, "the impact is a transient");
    let late = &run[500..];
    let transient = late.iter().filter(|(t, _)| *t).count();
    assert!(
        transient == 0,
        "{transient} of {} samples of the held contact ran a transient",
        late.len()
    );
    let worst = late
        .iter()
        .map(|(_, f)| (f - 60.0).abs())
        .fold(0.0f64, f64::max);
    assert!(
        worst < 0.05,
        "estimate off by {worst:.3} N in the held contact"
    );
}

/// The sensors' cruise ripple under a held reference, against a brute-force integration of the
/// SPEC §7 servo (`ωn²/((s² + 2ζωn s + ωn²)(τs + 1))`, 8 Hz, ζ 0.7, 8 ms) and each sensor's lag
/// with RK4 at 1/400 of the hold, driven by a staircase at 0.3 m/s, sampled at the steps once
/// settled. The closed form reads the continuous model back from the OE at 4 ms.
#[test]
fn the_cruise_ripple_of_a_held_reference_matches_a_direct_integration() {
    use forcefuse::observer::design::{for_reference_hold, held_reference_ripple};
    let m = model(0.004, 13.0);
    let (wn, zeta, tau) = (2.0 * std::f64::consts::PI * 8.0, 0.7, 0.008);
    let (a2, a1, a0) = (
        2.0 * zeta * wn + 1.0 / tau,
        wn * wn + 2.0 * zeta * wn / tau,
        wn * wn / tau,
    );
    let lags = [m.sensors.force_sensor_lag, m.sensors.accelerometer_lag];
    let v = 0.3;
    for hold in [0.001, 0.002, 0.004, 0.008] {
        // State: controllable canonical x (position a0·x0, acceleration a0·x2) and two lags.
        let deriv = |x: &[f64; 5], r: f64| {
            let acc = a0 * x[2];
            [
                x[1],
                x[2],
                r - a0 * x[0] - a1 * x[1] - a2 * x[2],
                (acc - x[3]) / lags[0],
                (acc - x[4]) / lags[1],
            ]
        };
        let sub = 400;
        let dt = hold / sub as f64;
        let steps = (1.5 / hold).round() as usize;
        let mut x = [0.0; 5];
        for k in 0..steps {
            let r = v * hold * k as f64;
            for _ in 0..sub {
                let add = |x: &[f64; 5], d: &[f64; 5], s: f64| {
                    std::array::from_fn::<f64, 5, _>(|i| x[i] + s * d[i])
                };
                let k1 = deriv(&x, r);
                let k2 = deriv(&add(&x, &k1, dt / 2.0), r);
                let k3 = deriv(&add(&x, &k2, dt / 2.0), r);
                let k4 = deriv(&add(&x, &k3, dt), r);
                x = std::array::from_fn(|i| {
                    x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                });
            }
        }
        let direct = [x[3] / v, x[4] / v];
        let closed = held_reference_ripple(&m, hold).unwrap();
        for (chain, (d, c)) in ["force sensor", "accelerometers"]
            .iter()
            .zip(direct.iter().zip(closed))
        {
            assert!(
                (d - c).abs() <= 1e-4 * d.abs().max(1e-3),
                "hold {hold} s, {chain}: direct {d} 1/s, closed form {c} 1/s"
            );
        }
        // The shift for a source held `hold` moves each ripple gain by ρ(hold) − ρ(h).
        let own = held_reference_ripple(&m, m.sample_period).unwrap();
        let shifted = for_reference_hold(&m, hold).unwrap();
        assert!((shifted.sensors.force_sensor_ripple - (closed[0] - own[0])).abs() < 1e-12);
        assert!((shifted.sensors.accelerometer_ripple - (closed[1] - own[1])).abs() < 1e-12);
        eprintln!("hold {hold} s: ripple {closed:.5?} 1/s (direct {direct:.5?})");
    }
}

/// The static error of a real arm changes along its path (its payload sag and stiffness vary
/// with the pose: 1.5 mm/s at 0.3 m/s on the PyBullet arm). Where the model does not hold in
/// contact the steady filter's position offset walks fast enough to follow such a drift: a
/// coupled servo at rest, free of contact, whose measured position drifts by 3 mm/s for 2 s
/// (noise-free), runs no transient (its estimate at most 1.6 N off, 0.16 N at the end: the
/// walk's lag on the ramp). With the exact model class's offset walk the drift throws the
/// filter into its transient mode for most of the 2 s (432 of 500 samples, 1.8 N off).
#[test]
fn a_static_error_that_drifts_along_the_path_is_followed_where_the_model_does_not_hold() {
    let h = 0.004;
    let coupled = coupled_model(h);
    let run = |tuning: &ObserverTuning| -> (usize, f64) {
        let d = design_axis(&coupled, &noise(), tuning).unwrap();
        assert!(!d.model_holds_in_contact);
        let mut observer = AxisObserver::new(d.clone());
        let (mut transients, mut worst) = (0, 0.0f64);
        for k in 0..600 {
            let drift = if k < 100 {
                0.0
            } else {
                3e-3 * h * (k - 100) as f64
            };
            let f = observer.update(drift, 0.0, 0.0);
            observer.propagate(0.0);
            if k >= 100 {
                transients += observer.in_transient() as usize;
                worst = worst.max(f.abs());
            }
        }
        (transients, worst)
    };
    let tuning = ObserverTuning::default();
    let (transients, worst) = run(&tuning);
    let exact_class = ObserverTuning {
        position_offset_rate_inexact_m2_per_s: tuning.position_offset_rate_m2_per_s,
        ..tuning
    };
    let (transients_exact, worst_exact) = run(&exact_class);
    assert!(transients == 0, "{transients} samples of transient");
    assert!(
        transients_exact > 100 && worst < worst_exact,
        "the exact class's walk: {transients_exact} transient samples, {worst_exact:.3} N \
         against {worst:.3} N"
    );
}

/// The paper cell's axis with its compliant tool mount (6.24 Hz, ζ 0.29, the 13 kg tool):
/// the naive-fused combination of the two measurement rows is the contact force itself
/// (`u' − m â = F`, the mount's force and the tool body's inertia cancel), at rest under a held
/// force and reference the tool body does not accelerate and the force sensor reads the force,
/// the trigger's row sees a force step with unit weight, the static gain from the force reading
/// is 1 (Newton), and a mount the sampling cannot resolve is refused.
#[test]
fn a_tool_mount_axis_reads_the_force_through_the_mount_and_holds_newton() {
    use forcefuse::observer::ToolMount;
    use forcefuse::observer::design::{MODEL_STATES, STATES, augmented_model};
    let h = 0.004;
    let mount = ToolMount {
        natural_freq_hz: 6.24,
        damping_ratio: 0.29,
    };
    let m = 13.0;
    let model = AxisModel {
        tool_mount: Some(mount),
        validation_residual_m: 40.0 * noise().position_std_m,
        ..model(h, m)
    };
    let d = design_axis(&model, &noise(), &ObserverTuning::default()).unwrap();
    assert!(d.tool_mount && !d.model_holds_in_contact);
    let naive_row = d.c.row(FORCE_MEASUREMENT) - d.c.row(1) * m;
    for j in 0..STATES {
        let want = if j == FORCE_STATE { 1.0 } else { 0.0 };
        assert!(
            (naive_row[j] - want).abs() < 1e-12,
            "entry {j}: {}",
            naive_row[j]
        );
    }
    let w = d.force_innovation_row();
    assert!(((w * d.c.column(FORCE_STATE))[0] - 1.0).abs() < 1e-12);
    // Rest under r = 0.01 m and F = 25 N: the fixed point of the model states.
    let (a, b, c, _) = augmented_model(&model, false).unwrap();
    let (r, force) = (0.01, 25.0);
    let phi = DMatrix::from_fn(MODEL_STATES, MODEL_STATES, |i, j| a[(i, j)]);
    let rhs = DMatrix::from_fn(MODEL_STATES, 1, |i, _| {
        a[(i, FORCE_STATE)] * force + b[i] * r
    });
    let x = (DMatrix::identity(MODEL_STATES, MODEL_STATES) - phi)
        .lu()
        .solve(&rhs)
        .unwrap();
    let mut s = nalgebra::SVector::<f64, STATES>::zeros();
    for i in 0..MODEL_STATES {
        s[i] = x[(i, 0)];
    }
    s[FORCE_STATE] = force;
    let z = c * s;
    assert!(
        z[1].abs() < 1e-9,
        "the tool body accelerates at rest: {} m/s²",
        z[1]
    );
    assert!(
        (z[2] - force).abs() < 1e-9,
        "the sensor reads {} N at rest",
        z[2]
    );
    let gains = static_gains(&d.a, &d.b, &d.c, &d.steady).unwrap();
    assert!(
        (gains[1 + FORCE_MEASUREMENT] - 1.0).abs() < 1e-9,
        "{gains:?}"
    );
    let unresolved = AxisModel {
        tool_mount: Some(ToolMount {
            natural_freq_hz: 0.3 / h,
            ..mount
        }),
        ..model.clone()
    };
    assert!(design_axis(&unresolved, &noise(), &ObserverTuning::default()).is_err());
}
