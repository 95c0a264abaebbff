//! The numbers of `docs/observer.md`: on the default scenario, calibrated by the procedure from
//! its simulated calibration log, the observer against the baselines on the paper's experiments,
//! the paper's continuous design against the discrete one, the design choices taken out one at
//! a time, and the sensitivity to the contact coupling.
//!
//! ```sh
//! cargo run --release --example observer_study
//! ```

use forcefuse::calibration::{Calibration, CalibrationSettings, calibrate};
use forcefuse::experiment::{
    APPROACHES, EstimatorScore, ExperimentOptions, ExperimentRun, axis_of_interest, run_simulated,
    score, score_estimate,
};
use forcefuse::frames::Axis;
use forcefuse::lti::StateSpace;
use forcefuse::metrics::Phase;
use forcefuse::observer::{
    ObserverTuning, design_axis_continuous, estimate_offline, log_row, run_estimator,
};
use forcefuse::program::{Approach, CalibrationOptions};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use nalgebra::{DMatrix, Vector3};

fn calibrated(s: &Scenario) -> Calibration {
    let run = simulate(s, |start, h| {
        forcefuse::program::CalibrationProgram::new(start, h, &CalibrationOptions::default())
    })
    .expect("calibration program runs");
    calibrate(&run.log, &CalibrationSettings::default())
        .expect("calibration succeeds")
        .0
}

fn evaluate(run: &ExperimentRun, approach: Approach, est: &[Vector3<f64>]) -> EstimatorScore {
    score_estimate(&run.log, &run.truth, approach, "", est).expect("score")
}

fn row(label: &str, sc: &EstimatorScore, h: f64) -> String {
    let m = &sc.metrics;
    format!(
        "| {label} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.3} | {:.3} |",
        m.rms_n(Phase::Free).unwrap_or(f64::NAN),
        m.rms_n(Phase::Transition).unwrap_or(f64::NAN),
        m.rms_n(Phase::Contact).unwrap_or(f64::NAN),
        m.hf_noise_axis_n().unwrap_or(f64::NAN),
        m.onset_delay_s
            .map_or("—".to_string(), |d| format!("{:.2}", d / h)),
        sc.bias.cruise_mean_n,
        sc.bias.steady_contact_mean_n,
    )
}

const HEADER: &str = "| design | free RMS, N | transition RMS, N | contact RMS, N | HF noise > 25 Hz, N | onset delay, samples | cruise bias, N | steady-contact bias, N |\n|---|---:|---:|---:|---:|---:|---:|---:|";

/// The discretised continuous design run offline over a log (per world axis, then rotated to
/// the tool frame).
fn continuous_estimates(cal: &Calibration, run: &ExperimentRun) -> Vec<Vector3<f64>> {
    let h = cal.sample_period_s;
    let sensors = cal.sensor_model().expect("sensors");
    let log = &run.log;
    let n = log.len();
    // World-frame measurements per row.
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    let mut world = Vec::with_capacity(n);
    for k in 0..n {
        let input = log_row(log, k, &mut volts);
        world.push(sensors.world_signals(&input).expect("signals"));
    }
    let mut f_world = vec![Vector3::zeros(); n];
    for (world_axis, axis) in cal.axis.iter() {
        let i = world_axis.index();
        let k_servo = axis.observer.servo_stiffness_n_per_m;
        let model = cal.axis_model(world_axis, k_servo);
        let (obs, _) =
            design_axis_continuous(&model, &axis.noise, &cal.tuning).expect("continuous design");
        // Start from the discrete observer's rest state at the first sample: run the first
        // 2 s of rest before the log (inputs held) so the comparison is not about start-up.
        let u = |k: usize| {
            [
                log.position_ref[k][i],
                log.position[k][i],
                world[k].0[i],
                world[k].1[i],
            ]
        };
        let warm = (2.0 / h) as usize;
        let mut input = DMatrix::zeros(4, warm + n);
        for k in 0..warm + n {
            let v = u(k.saturating_sub(warm));
            for j in 0..4 {
                input[(j, k)] = v[j];
            }
        }
        let x0 = rest_state(&obs, &u(0));
        let y = obs.simulate(&input, Some(&x0)).expect("simulate");
        for k in 0..n {
            f_world[k][i] = y[(0, warm + k)];
        }
    }
    (0..n)
        .map(|k| log.orientation[k].inverse_transform_vector(&f_world[k]))
        .collect()
}

/// Fixed point of a stable discrete system for a constant input.
fn rest_state(sys: &StateSpace, u: &[f64; 4]) -> nalgebra::DVector<f64> {
    let n = sys.n_states();
    let bu = sys.b() * nalgebra::DVector::from_column_slice(u);
    (DMatrix::identity(n, n) - sys.a())
        .lu()
        .solve(&bu)
        .expect("stable observer")
}

fn main() {
    let s = Scenario::paper_default();
    let h = s.sample_period_s;
    let cal = calibrated(&s);
    let runs: Vec<(Approach, ExperimentRun)> = APPROACHES
        .iter()
        .map(|&a| {
            (
                a,
                run_simulated(&s, &cal, &ExperimentOptions::paper(a)).expect("experiment"),
            )
        })
        .collect();

    println!(
        "## Results against the baselines (default scenario, seed {})\n",
        s.seed
    );
    for (approach, run) in &runs {
        let estimates =
            estimate_offline(&run.log, cal.observer().expect("observer")).expect("estimates");
        let scores = score(&run.log, &run.truth, *approach, &estimates).expect("score");
        println!(
            "**{}** (tool axis {:?}):\n\n{}",
            approach.name(),
            axis_of_interest(*approach),
            HEADER.replacen("design", "estimator", 1)
        );
        for sc in &scores {
            println!("{}", row(&sc.name, sc, h));
        }
        println!();
    }

    println!("## Continuous versus discrete design (steady gains only)\n");
    let steady_only = ObserverTuning {
        transient_threshold_sigma: 1e12,
        ..cal.tuning
    };
    for (approach, run) in &runs {
        println!("**{}**:\n\n{HEADER}", approach.name());
        let mut discrete = cal.redesigned_observer(&steady_only, 1.0).expect("design");
        let d = run_estimator(&run.log, &mut discrete).expect("run");
        println!(
            "{}",
            row(
                "discrete (DARE), filter form",
                &evaluate(run, *approach, &d),
                h
            )
        );
        let c = continuous_estimates(&cal, run);
        println!(
            "{}",
            row(
                "continuous (CARE) (13)–(14), ZOH-discretised",
                &evaluate(run, *approach, &c),
                h
            )
        );
        println!();
    }

    println!("## Design choices, one at a time (x experiment)\n\n{HEADER}");
    let (approach, run) = &runs[0];
    let variants: Vec<(&str, Calibration, ObserverTuning)> = {
        let mut no_lags = cal.clone();
        let mut no_ripple = cal.clone();
        for axis in Axis::ALL {
            let a = &mut no_lags.axis[axis].sensors;
            a.force_sensor_lag = 0.0;
            a.accelerometer_lag = 0.0;
            a.force_sensor_ripple = 0.0;
            a.accelerometer_ripple = 0.0;
            let b = &mut no_ripple.axis[axis].sensors;
            b.force_sensor_ripple = 0.0;
            b.accelerometer_ripple = 0.0;
        }
        vec![
            ("as calibrated (runs in forcefuse)", cal.clone(), cal.tuning),
            ("without the transient mode", cal.clone(), steady_only),
            ("without the ripple gains", no_ripple, cal.tuning),
            ("without sensor lags and ripple gains", no_lags, cal.tuning),
        ]
    };
    for (label, c, tuning) in &variants {
        let mut obs = c.redesigned_observer(tuning, 1.0).expect("design");
        let est = run_estimator(&run.log, &mut obs).expect("run");
        println!("{}", row(label, &evaluate(run, *approach, &est), h));
    }
    println!("\n## Sensitivity to the contact coupling (x experiment)\n\n{HEADER}");
    for scale in [0.5, 0.75, 1.0, 1.25, 1.5] {
        let mut obs = cal.redesigned_observer(&cal.tuning, scale).expect("design");
        let est = run_estimator(&run.log, &mut obs).expect("run");
        let label = format!("K × {scale:.2} ({:+.0} %)", (scale - 1.0) * 100.0);
        println!("{}", row(&label, &evaluate(run, *approach, &est), h));
    }
}
