//! The simulator's optional keys beyond the observer's model class (SPEC §7), one test each,
//! each showing its physical effect with a number; old scenario files still load; the shipped
//! scenario files (`scenarios/paper_cell.toml`, `scenarios/keys/*.toml`) load and hold what they
//! say.

use crate::support::sim_common as common;

use forcefuse::cell::{Command, Plane, RobotCell, Sample};
use forcefuse::experiment::{ExperimentOptions, run_simulated};
use forcefuse::frames::gravity_world;
use forcefuse::phase::{Phase, Pose};
use forcefuse::program::Approach;
use forcefuse::program::{MotionProgram, ProgramError};
use forcefuse::scenario::{Scenario, ScenarioError};
use forcefuse::sim::{GroundTruth, Simulator, simulate};
use nalgebra::{Matrix4, UnitQuaternion, Vector3};

/// Servo stiffness `K = M ωn²` of axis `i`, N/m.
fn servo_stiffness(s: &Scenario, i: usize) -> f64 {
    let wn = 2.0 * std::f64::consts::PI * s.robot.natural_freq_hz[i];
    s.robot.effective_mass_kg[i] * wn * wn
}

/// Hold the initial pose with the reference at `p0 + offset` for `steps` samples.
fn hold_offset(
    s: &Scenario,
    screens: &[Plane],
    offset: Vector3<f64>,
    steps: usize,
) -> (Vec<Sample>, Vec<GroundTruth>) {
    let mut sim = Simulator::new(s, screens).unwrap();
    let command = Command {
        position_ref: s.initial_position() + offset,
        orientation_ref: s.initial_orientation(),
    };
    common::hold(&mut sim, &command, steps)
}

/// Frequency (Hz) of the oscillation of `y` about `level` between `from` and `to` s, from its
/// level crossings (linearly interpolated): `(n − 1) / (2 (t_last − t_first))`.
fn ring_frequency(t: &[f64], y: &[f64], level: f64, from: f64, to: f64) -> f64 {
    let mut crossings = Vec::new();
    for k in 1..t.len() {
        if t[k - 1] < from || t[k] > to {
            continue;
        }
        let (a, b) = (y[k - 1] - level, y[k] - level);
        if a == 0.0 || a.signum() != b.signum() {
            crossings.push(t[k - 1] + (t[k] - t[k - 1]) * a / (a - b));
        }
    }
    assert!(crossings.len() >= 4, "{} crossings", crossings.len());
    let span = crossings[crossings.len() - 1] - crossings[0];
    (crossings.len() - 1) as f64 / (2.0 * span)
}

/// Standard deviation of `values` about zero mean removed.
fn std_dev(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

#[test]
fn uncompensated_payload_sags_by_mg_over_k() {
    let mut s = common::noise_free();
    s.robot.natural_freq_hz = [8.0, 8.0, 6.0];
    s.robot.payload_compensated = false;
    let step = Vector3::new(0.01, 0.0, 0.0);
    let (samples, truth) = hold_offset(&s, &[], step, 500);
    let sag = s.tool.mass_kg * gravity_world().z / servo_stiffness(&s, 2);
    let dev = truth.last().unwrap().position_world - (s.initial_position() + step);
    eprintln!("sag {:.6} mm, m·g/K {:.6} mm", dev.z * 1e3, sag * 1e3);
    assert!((dev.z / sag - 1.0).abs() < 0.01, "{dev:?} vs {sag}");
    assert!(dev.x.abs() < 0.01 * sag.abs() && dev.y.abs() < 0.01 * sag.abs());
    // The encoders see it: the measured position sags too.
    let measured = samples.last().unwrap().position - (s.initial_position() + step);
    assert!((measured.z / sag - 1.0).abs() < 0.01);
    // Compensated (the default): no sag.
    s.robot.payload_compensated = true;
    let (_, truth) = hold_offset(&s, &[], step, 500);
    let dev = truth.last().unwrap().position_world - (s.initial_position() + step);
    assert!(dev.norm() < 1e-3 * sag.abs(), "{dev:?}");
}

#[test]
fn integral_action_removes_the_static_deflection() {
    let mut s = common::noise_free();
    let p0 = s.initial_position();
    let wall = Plane {
        point: p0 + Vector3::new(0.003, 0.0, 0.0),
        normal: -Vector3::x(),
    };
    let press = Vector3::new(0.010, 0.0, 0.0);
    let deflection = |s: &Scenario| {
        let (samples, truth) = hold_offset(s, &[wall], press, 750);
        let last = truth.last().unwrap();
        let f_world = samples.last().unwrap().orientation * last.contact_force_tool;
        ((p0 + press).x - last.position_world.x, f_world.x)
    };
    let (without, force) = deflection(&s);
    let f_over_k = force / servo_stiffness(&s, 0);
    eprintln!(
        "no integral: deflection {:.4} mm, F/K {:.4} mm (F = {force:.2} N)",
        without * 1e3,
        f_over_k * 1e3
    );
    assert!(force > 20.0, "in contact: {force} N");
    assert!((without / f_over_k - 1.0).abs() < 0.01);
    s.robot.integral_gain_per_s = 5.0;
    let (with, force_i) = deflection(&s);
    eprintln!(
        "k_i = 5 1/s: deflection {:.2e} mm (F = {force_i:.2} N)",
        with * 1e3
    );
    assert!(with.abs() < 0.01 * without, "{with} vs {without}");
    // The reference is reached: the screen carries k_e · 7 mm.
    assert!((force_i / (s.screen.stiffness_n_per_m * 0.007) - 1.0).abs() < 0.01);
}

#[test]
fn cross_coupling_moves_y_by_the_coupling_fraction() {
    let mut s = common::noise_free();
    s.robot.cross_coupling = [[1.0, 0.0, 0.0], [0.05, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let step = Vector3::new(0.01, 0.0, 0.0);
    let (samples, _) = hold_offset(&s, &[], step, 400);
    let moved = samples.last().unwrap().position - s.initial_position();
    eprintln!(
        "x step 10 mm: x {:.5} mm, y {:.5} mm, z {:.2e} mm",
        moved.x * 1e3,
        moved.y * 1e3,
        moved.z * 1e3
    );
    assert!((moved.x / step.x - 1.0).abs() < 0.01);
    assert!((moved.y / (0.05 * step.x) - 1.0).abs() < 0.01);
    assert!(moved.z.abs() < 1e-3 * step.x);
}

#[test]
fn flex_mode_rings_at_the_set_frequency() {
    let mut s = common::noise_free();
    s.robot.flex_freq_hz = 25.0;
    s.robot.flex_damping_ratio = 0.02;
    let (samples, truth) = hold_offset(&s, &[], Vector3::new(0.001, 0.0, 0.0), 150);
    let t: Vec<f64> = samples.iter().map(|x| x.t).collect();
    let ax: Vec<f64> = truth.iter().map(|x| x.accel_world.x).collect();
    let f = ring_frequency(&t, &ax, 0.0, 0.1, 0.6);
    eprintln!("flange acceleration rings at {f:.3} Hz (set 25 Hz)");
    assert!((f / 25.0 - 1.0).abs() < 0.01, "{f} Hz");
    // The encoders sit on the motor side: during the transient they differ from the flange.
    let lag = samples
        .iter()
        .zip(&truth)
        .map(|(m, t)| (m.position.x - t.position_world.x).abs())
        .fold(0.0, f64::max);
    assert!(lag > 1e-7, "{lag}");
    // Rigid (the default): no 25 Hz ring, the acceleration has died out by 0.3 s.
    s.robot.flex_freq_hz = 0.0;
    let (_, truth) = hold_offset(&s, &[], Vector3::new(0.001, 0.0, 0.0), 150);
    let late = truth[75..]
        .iter()
        .map(|x| x.accel_world.x.abs())
        .fold(0.0, f64::max);
    let late_flex = ax[75..].iter().map(|a| a.abs()).fold(0.0, f64::max);
    assert!(late < 0.1 * late_flex, "{late} vs {late_flex}");
}

#[test]
fn orientation_noise_has_the_set_std_and_leaves_other_noise_alone() {
    let mut s = Scenario::paper_default();
    let (quiet, _) = hold_offset(&s, &[], Vector3::zeros(), 2000);
    s.robot.orientation_noise_std_rad = 1e-4;
    let (noisy, _) = hold_offset(&s, &[], Vector3::zeros(), 2000);
    let q0 = s.initial_orientation();
    for i in 0..3 {
        let n: Vec<f64> = noisy
            .iter()
            .map(|x| (x.orientation * q0.inverse()).scaled_axis()[i])
            .collect();
        let sd = std_dev(&n);
        eprintln!("orientation noise axis {i}: {sd:.4e} rad (set 1e-4)");
        assert!((sd / 1e-4 - 1.0).abs() < 0.1, "{sd}");
    }
    // Its own generator stream: the sensor noise is unchanged, bit for bit.
    for (a, b) in quiet.iter().zip(&noisy) {
        assert_eq!(a.force, b.force);
        assert_eq!(a.position, b.position);
        assert_eq!(a.accelerometers, b.accelerometers);
    }
}

/// A smooth 0.3 rad turn about world x in 0.6 s from the initial pose, then a hold: readings per
/// sample. The position holds, so the force and accelerometer signals are gravity turning in the
/// tool frame, smooth between samples (a translation would add a ripple at the sample rate from
/// the held reference, which a fractional delay samples at another phase).
fn smooth_turn(s: &Scenario, steps: usize) -> Vec<Sample> {
    let mut sim = Simulator::new(s, &[]).unwrap();
    let mut out = Sample::zeros(sim.accelerometer_count());
    let h = s.sample_period_s;
    (0..steps)
        .map(|k| {
            let x = (k as f64 * h / 0.6).min(1.0);
            let sigma = x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
            let command = Command {
                position_ref: s.initial_position(),
                orientation_ref: UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3 * sigma)
                    * s.initial_orientation(),
            };
            sim.step(&command, &mut out).unwrap();
            out.clone()
        })
        .collect()
}

/// Natural cubic spline through `y` sampled every `h` s: returns the second derivatives.
fn spline_curvatures(y: &[f64], h: f64) -> Vec<f64> {
    // Tridiagonal system (Thomas algorithm) for the interior second derivatives.
    let n = y.len();
    let mut m = vec![0.0; n];
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    for k in 1..n - 1 {
        let rhs = 6.0 * (y[k + 1] - 2.0 * y[k] + y[k - 1]) / (h * h);
        let denom = 4.0 - c[k - 1];
        c[k] = 1.0 / denom;
        d[k] = (rhs - d[k - 1]) / denom;
    }
    for k in (1..n - 1).rev() {
        m[k] = d[k] - c[k] * m[k + 1];
    }
    m
}

/// The lag (s, on a grid of `step` s up to `max`) maximising the normalised cross-correlation
/// `Σ_k late_k · early(t_k − τ) / ‖early(· − τ)‖` of two signals sampled every `h` s (rest value
/// removed; `early` between its samples by a natural cubic spline, before its start at rest).
fn xcorr_lag(early: &[f64], late: &[f64], h: f64, step: f64, max: f64) -> f64 {
    let (e0, l0) = (early[0], late[0]);
    let e: Vec<f64> = early.iter().map(|v| v - e0).collect();
    let m = spline_curvatures(&e, h);
    let at = |t: f64| -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let k = (t / h).floor() as usize;
        if k + 1 >= e.len() {
            return e[e.len() - 1];
        }
        let (b, a) = (t / h - k as f64, 1.0 - (t / h - k as f64));
        a * e[k]
            + b * e[k + 1]
            + ((a * a * a - a) * m[k] + (b * b * b - b) * m[k + 1]) * h * h / 6.0
    };
    let mut best = (f64::NEG_INFINITY, 0.0);
    for i in 0..=((max / step).round() as usize) {
        let tau = i as f64 * step;
        let shifted: Vec<f64> = (0..late.len()).map(|k| at(k as f64 * h - tau)).collect();
        let norm = shifted.iter().map(|v| v * v).sum::<f64>().sqrt();
        let c: f64 = late
            .iter()
            .zip(&shifted)
            .map(|(y, x)| (y - l0) * x)
            .sum::<f64>()
            / norm;
        if c > best.0 {
            best = (c, tau);
        }
    }
    best.1
}

#[test]
fn force_sensor_latency_shifts_the_force_by_the_set_time() {
    let mut s = common::noise_free();
    let h_sub = s.sample_period_s / f64::from(s.substeps);
    let prompt = smooth_turn(&s, 400);
    s.force_sensor.latency_s = 0.010;
    let late = smooth_turn(&s, 400);
    let fy = |v: &[Sample]| v.iter().map(|x| x.force.y).collect::<Vec<_>>();
    let lag = xcorr_lag(&fy(&prompt), &fy(&late), s.sample_period_s, h_sub, 0.03);
    eprintln!("force lag {:.3} ms (set 10 ms)", lag * 1e3);
    assert!((lag - 0.010).abs() <= h_sub + 1e-12, "{lag}");
    // The accelerometers are not delayed.
    for (a, b) in prompt.iter().zip(&late) {
        assert_eq!(a.accelerometers, b.accelerometers);
    }
}

#[test]
fn accelerometer_latency_shifts_the_accelerometer_by_the_set_time() {
    let mut s = common::noise_free();
    let h_sub = s.sample_period_s / f64::from(s.substeps);
    let prompt = smooth_turn(&s, 400);
    s.accelerometer[0].latency_s = 0.006;
    let late = smooth_turn(&s, 400);
    let ax = |v: &[Sample], j: usize| v.iter().map(|x| x.accelerometers[j].y).collect::<Vec<_>>();
    let lag = xcorr_lag(
        &ax(&prompt, 0),
        &ax(&late, 0),
        s.sample_period_s,
        h_sub,
        0.02,
    );
    eprintln!("accelerometer 1 lag {:.3} ms (set 6 ms)", lag * 1e3);
    assert!((lag - 0.006).abs() <= h_sub + 1e-12, "{lag}");
    let other = xcorr_lag(
        &ax(&prompt, 1),
        &ax(&late, 1),
        s.sample_period_s,
        h_sub,
        0.02,
    );
    assert_eq!(other, 0.0);
    for (a, b) in prompt.iter().zip(&late) {
        assert_eq!(a.force, b.force);
    }
}

#[test]
fn accelerometer_lever_arm_adds_the_centripetal_term() {
    let mut s = common::noise_free();
    let r = 0.2;
    s.accelerometer[0].position_m = [r, 0.0, 0.0];
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let mut out = Sample::zeros(2);
    let (q0, p0, h) = (
        s.initial_orientation(),
        s.initial_position(),
        s.sample_period_s,
    );
    let omega = 2.0;
    let a = &s.accelerometer[0];
    let (k_g, v_0) = (
        Vector3::from(a.sensitivity_v_per_mps2),
        Vector3::from(a.offset_v),
    );
    let mut excess = Vec::new();
    for k in 0..500 {
        let command = Command {
            position_ref: p0,
            orientation_ref: UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                omega * (k + 1) as f64 * h,
            ) * q0,
        };
        sim.step(&command, &mut out).unwrap();
        if k >= 440 {
            let f = (out.accelerometers[0] - v_0).component_div(&k_g);
            excess.push(f - sim.truth().specific_force_tool);
        }
    }
    let mean = excess.iter().sum::<Vector3<f64>>() / excess.len() as f64;
    let expected = -omega * omega * r;
    eprintln!("specific force beyond the origin's: {mean:?} m/s², −ω²r = {expected} m/s² (tool x)");
    assert!((mean.x / expected - 1.0).abs() < 0.01, "{mean:?}");
    assert!(mean.z.abs() < 0.01 * expected.abs());
    // Tangentially, α×r: the reference is a staircase (held over each period), so at the sample
    // instants the servo still decelerates by up to ω_o² · (ω h / 2).
    let w_o = 2.0 * std::f64::consts::PI * s.robot.orientation_freq_hz;
    let tangential = w_o * w_o * omega * h / 2.0 * r;
    assert!(mean.y.abs() < tangential, "{} vs {tangential}", mean.y);
}

#[test]
fn timestamp_jitter_has_the_set_std() {
    let mut s = Scenario::paper_default();
    let (exact, _) = hold_offset(&s, &[], Vector3::zeros(), 2000);
    s.timing.jitter_std_s = 2e-4;
    let (jittered, _) = hold_offset(&s, &[], Vector3::zeros(), 2000);
    let h = s.sample_period_s;
    let dev: Vec<f64> = jittered
        .iter()
        .enumerate()
        .map(|(k, x)| x.t - (k + 1) as f64 * h)
        .collect();
    let sd = std_dev(&dev);
    eprintln!("timestamp jitter {:.4} ms (set 0.2 ms)", sd * 1e3);
    assert!((sd / 2e-4 - 1.0).abs() < 0.1, "{sd}");
    for (k, (a, b)) in exact.iter().zip(&jittered).enumerate() {
        // Exact stamps without jitter; only the stamp jitters, the readings are the same.
        assert_eq!(a.t, (k + 1) as f64 * h);
        assert_eq!(a.force, b.force);
        assert_eq!(a.position, b.position);
    }
}

/// Hold the start pose for a fixed number of rows.
struct HoldProgram {
    rows: usize,
}

impl MotionProgram for HoldProgram {
    fn screens(&self) -> &[Plane] {
        &[]
    }
    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        if self.rows == 0 {
            return Ok(None);
        }
        self.rows -= 1;
        let command = Command {
            position_ref: Vector3::new(0.8, 0.0, 0.6),
            orientation_ref: last.orientation,
        };
        Ok(Some((command, Phase::Hold(Pose::B))))
    }
}

#[test]
fn samples_drop_at_the_set_rate() {
    let mut s = Scenario::paper_default();
    let (n, p) = (5000usize, 0.05);
    s.timing.drop_probability = p;
    let run = simulate(&s, |_, _| Ok(HoldProgram { rows: n })).unwrap();
    assert_eq!(run.summary.rows, n, "the controller ran every row");
    let kept = run.log.len();
    assert_eq!(run.truth.contact_force.len(), kept);
    let dropped = (n - kept) as f64;
    let (mean, sd) = (n as f64 * p, (n as f64 * p * (1.0 - p)).sqrt());
    eprintln!("dropped {dropped} of {n} (expected {mean} ± {sd:.1})");
    assert!((dropped - mean).abs() <= 3.0 * sd, "{dropped}");
    // The log keeps the other rows, stamped at their instants; the run names the dropped ones.
    assert_eq!(run.dropped_rows.len() as f64, dropped);
    let rows: Vec<usize> = (0..n).collect();
    let kept_rows = run.logged(&rows);
    assert_eq!(kept_rows.len(), kept);
    let h = s.sample_period_s;
    for (t, k) in run.log.t.iter().zip(&kept_rows) {
        assert_eq!(*t, *k as f64 * h);
    }
    // Without drops, every row is logged.
    s.timing.drop_probability = 0.0;
    let run = simulate(&s, |_, _| Ok(HoldProgram { rows: 200 })).unwrap();
    assert_eq!(run.log.len(), 200);
}

#[test]
fn closed_loop_experiment_logs_drop_the_same_rows() {
    let s = Scenario::paper_default();
    let (log, _) = crate::support::calibration_common::calibration_log(&s, true);
    let cal = crate::support::calibration_common::calibrate_default(&log).0;
    let options = ExperimentOptions::paper(Approach::Axis(forcefuse::Axis::Z));
    let full = run_simulated(&s, &cal, &options).unwrap();
    let mut dropping = s.clone();
    dropping.timing.drop_probability = 0.01;
    let thinned = run_simulated(&dropping, &cal, &options).unwrap();
    let n = thinned.log.len();
    eprintln!("experiment: {n} of {} rows kept", full.log.len());
    assert!(n < full.log.len(), "{n} of {}", full.log.len());
    // Every column, the online estimate included, has the kept rows; the controller ran as
    // without drops (its own stream), so each kept row equals the full run's row at its time.
    let h = s.sample_period_s;
    for name in ["fx_hat", "fy_hat", "fz_hat"] {
        let thin = thinned.log.extra(name).unwrap();
        let all = full.log.extra(name).unwrap();
        assert_eq!(thin.len(), n, "{name}");
        for (k, t) in thinned.log.t.iter().enumerate() {
            assert_eq!(thin[k], all[(t / h).round() as usize], "{name} row {k}");
        }
    }
    assert_eq!(thinned.truth.contact_force.len(), n);
}

/// SPEC §7's minimal scenario: exactly the required keys.
const MINIMAL: &str = r#"
seed = 1
sample_period_s = 0.004
substeps = 16
[tool]
mass_kg = 13.0
[force_sensor]
bias_n = [5.0, -3.0, 8.0]
noise_std_n = 0.2
[[accelerometer]]
sensitivity_v_per_mps2 = [0.051, 0.049, 0.050]
offset_v = [2.50, 2.47, 2.53]
noise_std_v = 0.003
[robot]
natural_freq_hz = [8.0, 8.0, 8.0]
damping_ratio = [0.7, 0.7, 0.7]
prefilter_tau_s = [0.008, 0.008, 0.008]
effective_mass_kg = [60.0, 60.0, 60.0]
position_noise_std_m = 1e-6
[screen]
stiffness_n_per_m = 5000.0
damping_ns_per_m = 80.0
"#;

fn repo_file(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Every new key at its "off" default.
fn assert_new_keys_off(s: &Scenario) {
    let r = &s.robot;
    assert_eq!(r.integral_gain_per_s, 0.0);
    assert_eq!(
        r.cross_coupling,
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    );
    assert!(r.payload_compensated);
    assert_eq!(r.flex_freq_hz, 0.0);
    assert_eq!(r.flex_damping_ratio, 0.05);
    assert_eq!(r.orientation_noise_std_rad, 0.0);
    assert_eq!(s.force_sensor.latency_s, 0.0);
    for a in &s.accelerometer {
        assert_eq!((a.latency_s, a.position_m), (0.0, [0.0; 3]));
    }
    assert_eq!(
        (s.timing.jitter_std_s, s.timing.drop_probability),
        (0.0, 0.0)
    );
}

#[test]
fn print_default_documents_every_new_key() {
    // `forcefuse scenario --print-default` prints this text.
    let text = forcefuse::scenario::DEFAULT_SCENARIO_TOML;
    for key in [
        "integral_gain_per_s = 0.0",
        "cross_coupling = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
        "payload_compensated = true",
        "flex_freq_hz = 0.0",
        "flex_damping_ratio = 0.05",
        "orientation_noise_std_rad = 0.0",
        "latency_s = 0.0",
        "position_m = [0.0, 0.0, 0.0]",
        "[timing]",
        "jitter_std_s = 0.0",
        "drop_probability = 0.0",
        "[tool.x_compliance]",
        "mounting_rpy_rad",
        "tip_offset_m",
        "com_offset_m",
    ] {
        assert!(text.contains(key), "{key}");
    }
    // Uncommenting every documented default leaves the scenario unchanged.
    let uncommented: String = text
        .lines()
        .map(|line| {
            let body = line.strip_prefix("# ").unwrap_or(line);
            let defaults = [
                "integral_gain_per_s",
                "cross_coupling",
                "payload_compensated",
                "flex_freq_hz",
                "flex_damping_ratio",
                "orientation_noise_std_rad",
                "latency_s",
                "position_m",
                "[timing]",
                "jitter_std_s",
                "drop_probability",
            ];
            if defaults.iter().any(|k| body.starts_with(k)) {
                format!("{body}\n")
            } else {
                format!("{line}\n")
            }
        })
        .collect();
    assert_ne!(uncommented, text);
    let s = Scenario::from_toml_str(&uncommented).unwrap();
    assert_eq!(s, Scenario::paper_default());
}

#[test]
fn old_scenario_files_still_load() {
    let minimal = Scenario::from_toml_str(MINIMAL).unwrap();
    assert_new_keys_off(&minimal);
    let default = Scenario::load(&repo_file("scenarios/default.toml")).unwrap();
    assert_eq!(default, Scenario::paper_default());
    assert_new_keys_off(&default);
    // Both simulate.
    for s in [&minimal, &default] {
        let (samples, _) = hold_offset(s, &[], Vector3::zeros(), 10);
        assert_eq!(samples.len(), 10);
    }
}

/// Sets one scenario key.
type SetKey = fn(&mut Scenario);

#[test]
fn shipped_scenarios_are_the_default_cell_plus_their_key() {
    let base = Scenario::paper_default();
    let paper = Scenario::load(&repo_file("scenarios/paper_cell.toml")).unwrap();
    let c = paper.tool.x_compliance.as_ref().expect("the Optidrive");
    assert_eq!((c.stiffness_n_per_m, c.damping_ns_per_m), (20000.0, 300.0));
    let mut expected = base.clone();
    expected.tool.x_compliance = paper.tool.x_compliance.clone();
    assert_eq!(paper, expected);
    assert_eq!(
        Scenario::paper_cell(),
        paper,
        "the embedded paper cell is the shipped file"
    );

    let cases: [(&str, SetKey); 12] = [
        ("robot_integral_gain_per_s", |s| {
            s.robot.integral_gain_per_s = 5.0
        }),
        ("robot_cross_coupling", |s| {
            s.robot.cross_coupling = [[1.0, 0.03, 0.0], [0.05, 1.0, 0.0], [0.0, -0.02, 1.0]]
        }),
        ("robot_payload_compensated", |s| {
            s.robot.payload_compensated = false
        }),
        ("robot_flex_freq_hz", |s| s.robot.flex_freq_hz = 25.0),
        ("robot_flex_damping_ratio", |s| {
            s.robot.flex_freq_hz = 25.0;
            s.robot.flex_damping_ratio = 0.02;
        }),
        ("robot_orientation_noise_std_rad", |s| {
            s.robot.orientation_noise_std_rad = 5e-6
        }),
        ("force_sensor_latency_s", |s| {
            s.force_sensor.latency_s = 0.004
        }),
        ("accelerometer_latency_s", |s| {
            for a in &mut s.accelerometer {
                a.latency_s = 0.002;
            }
        }),
        ("accelerometer_position_m", |s| {
            s.accelerometer[0].position_m = [0.05, 0.0, 0.15];
            s.accelerometer[1].position_m = [-0.05, 0.0, 0.15];
        }),
        ("accelerometer_mounting_rpy_rad", |s| {
            s.accelerometer[0].mounting_rpy_rad = [0.02, -0.015, 0.01];
            s.accelerometer[1].mounting_rpy_rad = [-0.03, 0.02, 0.04];
        }),
        ("timing_jitter_std_s", |s| s.timing.jitter_std_s = 2e-4),
        ("timing_drop_probability", |s| {
            s.timing.drop_probability = 0.002
        }),
    ];
    let dir = repo_file("scenarios/keys");
    let files = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(files, cases.len(), "one file per key in {}", dir.display());
    for (name, set) in cases {
        let s = Scenario::load(&dir.join(format!("{name}.toml"))).unwrap();
        let mut expected = base.clone();
        set(&mut expected);
        assert_eq!(s, expected, "{name}");
        assert_ne!(s, base, "{name}");
        // It simulates.
        let (samples, _) = hold_offset(&s, &[], Vector3::zeros(), 10);
        assert_eq!(samples.len(), 10);
    }
}

/// Damped frequencies (Hz) and decay rates (1/s) of the flange on the servo (`K`, `D`,
/// mass `M − m`) carrying the tool body `m` on the compliance `k`, `d`.
fn two_mass_modes(s: &Scenario) -> Vec<(f64, f64)> {
    let c = s.tool.x_compliance.as_ref().unwrap();
    let (m, k, d) = (s.tool.mass_kg, c.stiffness_n_per_m, c.damping_ns_per_m);
    let m_f = s.robot.effective_mass_kg[0] - m;
    let wn = 2.0 * std::f64::consts::PI * s.robot.natural_freq_hz[0];
    let (k_r, d_r) = (
        servo_stiffness(s, 0),
        2.0 * s.robot.damping_ratio[0] * wn * s.robot.effective_mass_kg[0],
    );
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
        -(k_r + k) / m_f, k / m_f, -(d_r + d) / m_f, d / m_f,
        k / m, -k / m, d / m, -d / m,
    );
    a.complex_eigenvalues()
        .iter()
        .filter(|l| l.im > 0.0)
        .map(|l| (l.im / (2.0 * std::f64::consts::PI), -l.re))
        .collect()
}

#[test]
fn paper_cell_tool_rings_on_its_x_compliance() {
    let mut s = Scenario::load(&repo_file("scenarios/paper_cell.toml")).unwrap();
    s.force_sensor.noise_std_n = 0.0;
    s.force_sensor.quantum_n = 0.0;
    let c = s.tool.x_compliance.clone().unwrap();
    let (m, k, d) = (s.tool.mass_kg, c.stiffness_n_per_m, c.damping_ns_per_m);
    let f_tool = (k / m).sqrt() / (2.0 * std::f64::consts::PI);
    let zeta = d / (2.0 * (k * m).sqrt());
    let ring = |s: &Scenario| {
        // Tool x is world x in pose B: a step along x swings the tool body on its slide.
        let (samples, _) = hold_offset(s, &[], Vector3::new(0.002, 0.0, 0.0), 500);
        let t: Vec<f64> = samples.iter().map(|x| x.t).collect();
        let fx: Vec<f64> = samples.iter().map(|x| x.force.x).collect();
        ring_frequency(&t, &fx, fx[fx.len() - 1], 0.15, 0.6)
    };
    // On a flange that hardly moves (100× the mass), the tool body rings at sqrt(k/m)/2π
    // (damped: × sqrt(1 − ζ²)).
    let mut pinned = s.clone();
    pinned.robot.effective_mass_kg = [6000.0; 3];
    let f_pinned = ring(&pinned);
    let f_damped = f_tool * (1.0 - zeta * zeta).sqrt();
    eprintln!(
        "pinned flange: fx rings at {f_pinned:.3} Hz; sqrt(k/m)/2π = {f_tool:.3} Hz, damped {f_damped:.3} Hz"
    );
    assert!((f_pinned / f_damped - 1.0).abs() < 0.01, "{f_pinned}");
    // In the paper's cell the flange moves with it: the slower-decaying mode of the two-mass
    // system (flange on the servo, tool body on the compliance).
    let f_cell = ring(&s);
    let modes = two_mass_modes(&s);
    let slow = modes.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    eprintln!("paper cell: fx rings at {f_cell:.3} Hz; two-mass modes {modes:?}");
    assert!((f_cell / slow.0 - 1.0).abs() < 0.01, "{f_cell} vs {slow:?}");
    assert!((f_cell / f_tool - 1.0).abs() < 0.15, "{f_cell} vs {f_tool}");
}

#[test]
fn new_keys_are_validated_and_named() {
    let cases = [
        (
            "[robot]",
            "cross_coupling = [[1.0, 0.6, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "robot.cross_coupling",
        ),
        (
            "[robot]",
            "cross_coupling = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "robot.cross_coupling",
        ),
        (
            "[robot]",
            "integral_gain_per_s = 100.0",
            "robot.integral_gain_per_s",
        ),
        (
            "[robot]",
            "integral_gain_per_s = -1.0",
            "robot.integral_gain_per_s",
        ),
        ("[robot]", "flex_freq_hz = 9.0", "robot.flex_freq_hz"),
        (
            "[robot]",
            "flex_freq_hz = 25.0\nflex_damping_ratio = -0.1",
            "robot.flex_damping_ratio",
        ),
        (
            "[robot]",
            "orientation_noise_std_rad = -1e-6",
            "robot.orientation_noise_std_rad",
        ),
        (
            "[force_sensor]",
            "latency_s = -0.001",
            "force_sensor.latency_s",
        ),
        (
            "[force_sensor]",
            "latency_s = 2.0",
            "force_sensor.latency_s",
        ),
        (
            "[[accelerometer]]",
            "latency_s = nan",
            "accelerometer[0].latency_s",
        ),
        (
            "[[accelerometer]]",
            "position_m = [0.0, inf, 0.0]",
            "accelerometer[0].position_m[1]",
        ),
    ];
    for (section, line, key) in cases {
        let text = MINIMAL.replacen(section, &format!("{section}\n{line}"), 1);
        match Scenario::from_toml_str(&text) {
            Err(ScenarioError::Invalid { key: k, reason }) => {
                assert_eq!(k, key, "{line}: {reason}")
            }
            other => panic!("{line}: expected a validation error, got {other:?}"),
        }
    }
    for (line, key) in [
        ("jitter_std_s = 0.0005", "timing.jitter_std_s"),
        ("drop_probability = 1.0", "timing.drop_probability"),
        ("drop_probability = -0.1", "timing.drop_probability"),
    ] {
        let text = format!("{MINIMAL}\n[timing]\n{line}\n");
        match Scenario::from_toml_str(&text) {
            Err(ScenarioError::Invalid { key: k, .. }) => assert_eq!(k, key, "{line}"),
            other => panic!("{line}: expected a validation error, got {other:?}"),
        }
    }
    // A flange side lighter than the tool is refused with the structural mode on.
    let text = MINIMAL
        .replacen("[robot]", "[robot]\nflex_freq_hz = 25.0", 1)
        .replace(
            "effective_mass_kg = [60.0, 60.0, 60.0]",
            "effective_mass_kg = [60.0, 40.0, 60.0]",
        );
    match Scenario::from_toml_str(&text) {
        Err(ScenarioError::Invalid { key, .. }) => assert_eq!(key, "robot.effective_mass_kg[1]"),
        other => panic!("expected a validation error, got {other:?}"),
    }
}
