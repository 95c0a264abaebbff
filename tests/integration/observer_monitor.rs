//! The observer that knows when its model is wrong (issue 11 item 2, issue 13 item 3): it starts
//! on the reference, monitors its innovations, lowers its trust where its model disagrees with
//! the sensors, and reports it per sample. Worlds are calibrated by the procedure; only the
//! scoring reads the truth.

use forcefuse::Axis;
use forcefuse::calibration::Calibration;
use forcefuse::experiment::score;
use forcefuse::log::{Log, Truth};
use forcefuse::metrics::Phase;
use forcefuse::observer::design::paper_cell;
use forcefuse::observer::{
    AxisObserver, BaselineKind, EstimatorInput, EstimatorOutput, ForceObserver, Status,
    estimate_offline, run_observer,
};
use forcefuse::program::{Approach, FreeContact, FreeContactOptions};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use nalgebra::Vector3;

use crate::support::calibration_common as common;

fn calibrated(scenario: &Scenario) -> Calibration {
    let (log, _truth) = common::calibration_log(scenario, true);
    common::calibrate_default(&log).0
}

/// The open-loop free-contact experiment (as `forcefuse simulate --program free-contact`).
fn free_contact(scenario: &Scenario, approach: Approach) -> (Log, Truth) {
    let mut s = scenario.clone();
    s.seed = 2;
    let options = FreeContactOptions::approach(approach);
    let run = simulate(&s, |start, h| FreeContact::new(start, h, &options)).expect("runs");
    (run.log, run.truth)
}

/// The example calibration of the default cell (`examples/data/calibration.toml`).
fn example_calibration() -> Calibration {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data/calibration.toml");
    Calibration::load(&path).expect("the example calibration loads")
}

fn scenario_file(name: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    Scenario::load(&path).expect("scenario loads")
}

/// RMS of the observer and of naive-fused per phase (free, transition, contact), and the
/// observer's outputs.
fn phase_rms(
    cal: &Calibration,
    log: &Log,
    truth: &Truth,
    approach: Approach,
) -> ([(f64, f64); 3], Vec<EstimatorOutput>) {
    let estimates = estimate_offline(log, cal.observer().unwrap()).expect("offline");
    let outputs = run_observer(log, &mut cal.observer().unwrap()).expect("offline");
    let scores = score(log, truth, approach, &estimates).expect("scored");
    let get = |name: &str| scores.iter().find(|s| s.name == name).unwrap();
    let (obs, fused) = (get("observer"), get(BaselineKind::NaiveFused.name()));
    let rms = |p| {
        (
            obs.metrics.rms_n(p).unwrap(),
            fused.metrics.rms_n(p).unwrap(),
        )
    };
    (
        [
            rms(Phase::Free),
            rms(Phase::Transition),
            rms(Phase::Contact),
        ],
        outputs,
    )
}

#[test]
fn starting_on_the_reference_removes_the_start_transient_under_a_sag() {
    // The robot holds the reference 0.5 m but sags 2 mm under its payload: the observer must not
    // see a reference step (it once started at rest on the measured position, and the first
    // propagation with the reference moved its model by the sag: tens of newtons).
    let design = paper_cell::example_design();
    let sag = 2e-3;
    let mut obs = AxisObserver::new(design);
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let f = obs.step(0.5, 0.5 - sag, 0.0, 0.0);
        worst = worst.max(f.abs());
        assert!(!obs.in_transient(), "a sag is no impact");
    }
    assert!(worst < 1e-6, "estimate reached {worst} N");
    // The offset took the sag, the model sits on the reference.
    let s = obs.state();
    assert!((s[6] + sag).abs() < 1e-9, "offset {}", s[6]);
    assert!((obs.trust() - 1.0).abs() < 1e-12);
}

#[test]
fn a_single_huge_force_sample_is_gated_and_forgotten_within_two_samples() {
    let design = paper_cell::example_design();
    let mut healthy = AxisObserver::new(design.clone());
    let mut faulty = AxisObserver::new(design);
    let mut errors = Vec::new();
    for k in 0..600 {
        let force = if k >= 200 { 30.0 } else { 0.0 };
        let r = 0.5;
        let p = 0.5 - force / 1.5e5;
        let h = healthy.step(r, p, 0.0, force);
        let spike = if k == 400 { 1e9 } else { force };
        let f = faulty.step(r, p, 0.0, spike);
        if k == 400 {
            assert!(faulty.force_gated(), "the 1e9 sample is gated");
        }
        if (401..=402).contains(&k) || k > 402 {
            errors.push((k, (f - h).abs()));
        }
    }
    // Within two samples of the spike and ever after, within 0.5 N of the healthy estimate.
    for (k, e) in errors {
        assert!(e <= 0.5, "sample {k}: {e} N from the healthy estimate");
    }
}

#[test]
fn a_force_step_runs_the_transient_and_the_gain_returns_to_the_steady_one() {
    // A 30 N contact force appears at rest (the servo deflected by F/K): the transient starts at
    // that sample, the estimate follows the step within a few samples, and after the hold the
    // covariance settles back so that the stored steady gains run again (the quiet path).
    let design = paper_cell::example_design();
    let k = design.servo_stiffness;
    let hold = design.transient_hold_samples as usize;
    let mut obs = AxisObserver::new(design);
    let w = obs.transient_model_weight();
    assert!((0.0..=1.0).contains(&w), "weight {w}");
    let (r, step_at) = (0.5, 200);
    let mut settled_at = None;
    for n in 0..20_000 {
        let force = if n >= step_at { 30.0 } else { 0.0 };
        let f = obs.step(r, r - force / k, 0.0, force);
        if n < step_at {
            assert!(
                !obs.in_transient() && obs.covariance_settled(),
                "quiet at rest"
            );
        } else if n == step_at {
            assert!(obs.in_transient(), "the step starts a transient");
            assert!(!obs.covariance_settled());
        } else if n >= step_at + 3 && n < step_at + hold {
            assert!(
                (f - 30.0).abs() < 3.0,
                "sample {n}: {f} N during the transient"
            );
        } else if n > step_at + hold && settled_at.is_none() && obs.covariance_settled() {
            settled_at = Some(n - step_at);
        }
        if let Some(after) = settled_at
            && n > step_at + after + 10
        {
            assert!(!obs.in_transient(), "no re-trigger once settled");
            assert!((f - 30.0).abs() < 0.05, "sample {n}: {f} N once settled");
            break;
        }
    }
    let after = settled_at.expect("the covariance settles back on the steady one");
    assert!(after > hold, "settled {after} samples after the step");
}

/// The paper's cell: the tool body on the compliant mount along tool x (world x in pose B),
/// 20 kN/m and 300 N·s/m under a 13 kg tool, rings at `√(k/m)/2π` = 6.24 Hz with `ζ` =
/// `c/(2√(k m))` = 0.294. Calibration finds that mount along x and nowhere else, from the
/// identification steps alone (`src/calibration/tool_mount.rs`), with the sensors' own lags on
/// the rigid axes (200 Hz force-sensor filter 0.80 ms, 500 Hz accelerometers 0.32 ms; before,
/// the mount's error drove both lags to their 5 ms bound). Modelled, the mount gives the
/// observer its large gain back along x: free motion and contact within the 0.6 of
/// naive-fused (measured 0.19 and 0.36; before, with the mount unmodelled, 0.60 and 0.49).
#[test]
fn the_calibration_finds_the_paper_cells_compliant_mount_and_the_observer_models_it() {
    let scenario = scenario_file("scenarios/paper_cell.toml");
    let compliance = scenario
        .tool
        .x_compliance
        .as_ref()
        .expect("the paper cell's mount");
    let m = scenario.tool.mass_kg;
    let (k, c) = (compliance.stiffness_n_per_m, compliance.damping_ns_per_m);
    let freq = (k / m).sqrt() / (2.0 * std::f64::consts::PI);
    let zeta = c / (2.0 * (k * m).sqrt());
    let cal = calibrated(&scenario);
    let mount = cal.axis.x.tool_mount.expect("a mount along x");
    // The sensors' lags against the measured position come from the rigid axes (on x the
    // position is the flange's, not the tool body's), and the mount's axis restores none.
    let lags = cal.sensor_lags.expect("sensor lags from the rigid axes");
    assert!(
        (lags.force_sensor_s - 0.796e-3).abs() <= 0.05e-3,
        "{lags:?}"
    );
    let observer = cal.observer().expect("observer");
    let restored = observer
        .axes()
        .each_ref()
        .map(|a| a.restored_force_sensor_lag());
    assert!(
        restored[0] == 0.0 && restored[1] > 0.0 && restored[2] > 0.0,
        "{restored:?}"
    );
    eprintln!(
        "paper cell mount: {:.3} Hz (truth {freq:.3}), ζ {:.3} (truth {zeta:.3}), residual ratio \
         {:.3}",
        mount.natural_freq_hz, mount.damping_ratio, mount.residual_ratio
    );
    assert!(
        (mount.natural_freq_hz - freq).abs() <= 0.05 * freq,
        "frequency {} Hz against {freq} Hz",
        mount.natural_freq_hz
    );
    assert!(
        (mount.damping_ratio - zeta).abs() <= 0.15 * zeta,
        "damping {} against {zeta}",
        mount.damping_ratio
    );
    let stiffness = mount.mount().stiffness_n_per_m(cal.mass_kg);
    assert!(
        (stiffness - k).abs() <= 0.1 * k,
        "stiffness {stiffness} N/m against {k} N/m"
    );
    assert!(cal.axis.y.tool_mount.is_none() && cal.axis.z.tool_mount.is_none());
    let lags = &cal.axis.y.sensors;
    let (force_lag, accel_lag) = (
        1.0 / (2.0 * std::f64::consts::PI * scenario.force_sensor.cutoff_hz),
        1.0 / (2.0 * std::f64::consts::PI * scenario.accelerometer[0].bandwidth_hz),
    );
    assert!(
        (lags.force_sensor_lag - force_lag).abs() <= 2e-4
            && (lags.accelerometer_lag - accel_lag).abs() <= 2e-4,
        "lags {:.2e} s and {:.2e} s against {force_lag:.2e} s and {accel_lag:.2e} s",
        lags.force_sensor_lag,
        lags.accelerometer_lag
    );
    let (log, truth) = free_contact(&scenario, Approach::Axis(Axis::X));
    let (rms, _) = phase_rms(&cal, &log, &truth, Approach::Axis(Axis::X));
    for ((obs, fused), (phase, bar)) in
        rms.iter()
            .zip([("free", 0.6), ("transition", 1.0), ("contact", 0.6)])
    {
        eprintln!("paper cell x {phase}: observer {obs:.3} naive-fused {fused:.3}");
        assert!(
            *obs <= bar * fused,
            "{phase}: observer {obs:.3} N > {bar} × naive-fused {fused:.3} N"
        );
    }
}

/// The default cell has no mount on any axis.
#[test]
fn the_default_cell_has_no_tool_mount() {
    let cal = calibrated(&Scenario::paper_default());
    assert!(cal.axis.as_array().iter().all(|a| a.tool_mount.is_none()));
}

/// Where the model is not exact: the paper's cell along x. Its flange model misses the step
/// back by 40 σ of the position noise even with the mount modelled (the mount's reaction on the
/// flange is not in the third-order model), and through the impact the model disagrees with the
/// sensors: the trust falls there and is flagged, and the observer stays no worse than
/// naive-fused in every phase.
#[test]
fn trust_falls_where_the_model_is_wrong_and_the_observer_is_then_no_worse_than_naive_fused() {
    let scenario = scenario_file("scenarios/paper_cell.toml");
    let cal = calibrated(&scenario);
    let (log, truth) = free_contact(&scenario, Approach::Axis(Axis::X));
    let (rms, outputs) = phase_rms(&cal, &log, &truth, Approach::Axis(Axis::X));
    let min_trust = outputs.iter().map(|o| o.trust.x).fold(1.0, f64::min);
    assert!(min_trust < 0.5, "trust along x only fell to {min_trust}");
    assert!(
        outputs
            .iter()
            .any(|o| o.status.contains(Status::REDUCED_TRUST_X)),
        "reduced trust is flagged"
    );
    for ((obs, fused), phase) in rms.iter().zip(["free", "transition", "contact"]) {
        eprintln!("paper cell x {phase}: observer {obs:.3} naive-fused {fused:.3}");
        assert!(
            obs <= fused,
            "{phase}: observer {obs:.3} N > naive-fused {fused:.3} N"
        );
    }
}

#[test]
fn trust_stays_near_one_on_the_default_scenario() {
    let scenario = Scenario::paper_default();
    let cal = calibrated(&scenario);
    for approach in [Approach::Axis(Axis::X), Approach::Axis(Axis::Z)] {
        let (log, truth) = free_contact(&scenario, approach);
        let (rms, outputs) = phase_rms(&cal, &log, &truth, approach);
        let mean: f64 = outputs.iter().map(|o| o.trust.min()).sum::<f64>() / outputs.len() as f64;
        let reduced = outputs
            .iter()
            .filter(|o| (0..3).any(|i| o.status.contains(Status::reduced_trust(i))))
            .count();
        eprintln!(
            "default {}: mean trust {mean:.4}, {reduced} of {} samples reduced, rms {rms:.3?}",
            approach.name(),
            outputs.len()
        );
        assert!(mean >= 0.99, "mean trust {mean}");
        assert!(
            reduced * 100 <= outputs.len(),
            "{reduced} of {} samples with reduced trust",
            outputs.len()
        );
        // The large gain is kept (the bars of observer_experiments.rs hold with the monitor).
        assert!(rms[0].0 <= 0.2 * rms[0].1, "free {:?}", rms[0]);
        assert!(rms[2].0 <= 0.5 * rms[2].1, "contact {:?}", rms[2]);
    }
}

#[test]
fn status_flags_are_set_as_documented() {
    assert_eq!(Status::TRANSIENT_X.bits(), 1);
    assert_eq!(Status::TRANSIENT_Y.bits(), 2);
    assert_eq!(Status::TRANSIENT_Z.bits(), 4);
    assert_eq!(Status::REDUCED_TRUST_X.bits(), 8);
    assert_eq!(Status::REDUCED_TRUST_Z.bits(), 32);
    assert_eq!(Status::FORCE_GATED.bits(), 64);
    assert_eq!(Status::ACCELEROMETER_EXCLUDED.bits(), 128);
    assert_eq!(Status::SAMPLE_GAP.bits(), 256);
    assert_eq!(Status::transient(1), Status::TRANSIENT_Y);
    assert_eq!(Status::reduced_trust(1), Status::REDUCED_TRUST_Y);

    // A free-contact run on the default cell: the impact is a transient on its axis, and a
    // sample removed from the log is a gap, flagged at the sample after it only.
    let scenario = Scenario::paper_default();
    let cal = example_calibration();
    let (log, _truth) = free_contact(&scenario, Approach::Axis(Axis::X));
    let outputs = run_observer(&log, &mut cal.observer().unwrap()).unwrap();
    assert!(
        outputs
            .iter()
            .any(|o| o.status.contains(Status::TRANSIENT_X))
    );
    assert!(
        outputs
            .iter()
            .all(|o| !o.status.contains(Status::SAMPLE_GAP))
    );
    for o in &outputs {
        for i in 0..3 {
            let flagged = o.status.contains(Status::reduced_trust(i));
            assert_eq!(flagged, o.trust[i] < 0.99, "flag and trust agree");
        }
    }

    let mut observer = cal.observer().unwrap();
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    let mut gaps = Vec::new();
    for k in (0..400).filter(|&k| k != 200) {
        let input: EstimatorInput = forcefuse::observer::log_row(&log, k, &mut volts);
        let out = observer.step_output(&input).unwrap();
        if out.status.contains(Status::SAMPLE_GAP) {
            gaps.push(k);
        }
        assert_eq!(out.force_tool, observer.output().force_tool);
    }
    assert_eq!(gaps, vec![201]);
}

#[test]
fn update_returns_what_the_output_reports() {
    let cal = example_calibration();
    let (log, _truth) = free_contact(&Scenario::paper_default(), Approach::Axis(Axis::Z));
    let mut a: ForceObserver = cal.observer().unwrap();
    let mut b = cal.observer().unwrap();
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    for k in 0..log.len() {
        let input = forcefuse::observer::log_row(&log, k, &mut volts);
        let (tool, world) = a.step(&input).unwrap();
        let out = b.step_output(&input).unwrap();
        assert_eq!((tool, world), (out.force_tool, out.force_world));
        assert_eq!(out, *a.output());
    }
}

/// A dropped sample (isolated, SPEC §8) is coasted through: the observer runs a time update
/// without measurements for it, so its model stays in step with the robot, and the estimate on
/// the samples after the drop stays close to the one made with the sample present.
#[test]
fn dropped_samples_are_coasted_through() {
    let scenario = Scenario::paper_default();
    let cal = example_calibration();
    let (log, _truth) = free_contact(&scenario, Approach::Axis(Axis::X));
    let full = run_observer(&log, &mut cal.observer().unwrap()).unwrap();
    // Speed of the reference per row, m/s: drops where the robot moves fastest, accelerates,
    // and one double drop.
    let h = scenario.sample_period_s;
    let speed = |k: usize| (log.position_ref[k + 1] - log.position_ref[k]).norm() / h;
    let fastest = (100..log.len() - 100)
        .max_by(|&a, &b| speed(a).total_cmp(&speed(b)))
        .unwrap();
    assert!(speed(fastest) > 0.2, "the robot moves: {}", speed(fastest));
    let dropped = [fastest, fastest + 150, fastest + 151, 60];
    let mut observer = cal.observer().unwrap();
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    let mut worst: f64 = 0.0;
    for k in (0..log.len()).filter(|k| !dropped.contains(k)) {
        let input: EstimatorInput = forcefuse::observer::log_row(&log, k, &mut volts);
        let out = observer.step_output(&input).unwrap();
        worst = worst.max((out.force_tool - full[k].force_tool).amax());
        assert!(out.force_tool.iter().all(|v| v.is_finite()));
    }
    // Measured: 0.06 N; without the time updates (the model a sample behind the reference after
    // each drop, 1.2 mm at 0.3 m/s) 1.9 N.
    assert!(
        worst < 0.5,
        "largest difference to the full log's estimate: {worst} N"
    );
    // The update never reads the sample's reference (the C ABI passes the measured position
    // there): the coasting continues the propagated ones, and the estimates are the same.
    let mut first = cal.observer().unwrap();
    let mut second = cal.observer().unwrap();
    for k in (0..log.len()).filter(|k| !dropped.contains(k)) {
        let input: EstimatorInput = forcefuse::observer::log_row(&log, k, &mut volts);
        let a = first.step_output(&input).unwrap();
        let stand_in = EstimatorInput {
            position_ref: input.position,
            ..input
        };
        let b = second.update_output(&stand_in).unwrap();
        second.propagate(input.position_ref);
        assert_eq!(a.force_tool, b.force_tool, "row {k}");
    }
}

/// While a force channel is excluded the motion carries the estimate only as far as the position
/// channel was explained before. The default cell's free-contact log, force x clipped at 80 % for
/// 1 s in contact: with its positions as recorded (the model explains them) the motion carries the
/// estimate (0.57 N RMS over the excluded rows); with 30 µm of extra position noise (thirty times
/// the calibrated, the model misreads every deflection) it stays near the force it was excluded
/// at: 1.21 N RMS, 1.3 N at worst, where following the motion gave 3.35 N and 19.6 N.
#[test]
fn an_excluded_force_channel_follows_the_motion_only_as_far_as_the_positions_are_explained() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let scenario = Scenario::paper_default();
    let cal = example_calibration();
    let (log, truth) = free_contact(&scenario, Approach::Axis(Axis::X));
    let contact: Vec<usize> = (0..log.len())
        .filter(|&k| truth.contact_force[k].norm() > 5.0)
        .collect();
    let start = contact[contact.len() / 3];
    let clip = |log: &mut Log| {
        let level = log.force[start].x.abs() * 0.8;
        for k in start..start + 250 {
            log.force[k].x = log.force[k].x.clamp(-level, level);
        }
    };
    let mut explained = log.clone();
    clip(&mut explained);
    let mut misread = log.clone();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, 30e-6).unwrap();
    for p in &mut misread.position {
        *p += Vector3::from_fn(|_, _| noise.sample(&mut rng));
    }
    clip(&mut misread);
    // Over the excluded rows: the RMS and the largest error of the estimate along x, N, and the
    // position channel's consistency ratio (observed over predicted innovation variance).
    let excluded_error = |log: &Log| {
        let mut observer = cal.observer().unwrap();
        let outputs = run_observer(log, &mut observer).unwrap();
        let rows: Vec<usize> = (0..log.len())
            .filter(|&k| outputs[k].status.contains(Status::FORCE_CHANNEL_EXCLUDED))
            .collect();
        assert!(rows.len() > 100, "the clip is found: {} rows", rows.len());
        let err = |k: usize| (outputs[k].force_tool.x - truth.contact_force[k].x).abs();
        let rms = (rows.iter().map(|&k| err(k).powi(2)).sum::<f64>() / rows.len() as f64).sqrt();
        let worst = rows.iter().map(|&k| err(k)).fold(0.0, f64::max);
        (rms, worst, observer.axes()[0].consistency().1)
    };
    let (rms_explained, _, ratio_explained) = excluded_error(&explained);
    let (rms_misread, worst_misread, ratio_misread) = excluded_error(&misread);
    eprintln!(
        "excluded rows: positions explained (ratio {ratio_explained:.2}) RMS {rms_explained:.3} N; \
         misread (ratio {ratio_misread:.1}) RMS {rms_misread:.3} N, worst {worst_misread:.2} N"
    );
    let threshold = forcefuse::observer::MonitorSettings::default().consistency_ratio;
    assert!(ratio_explained < threshold && ratio_misread > threshold);
    assert!(
        rms_explained < 1.0,
        "the motion carries it: {rms_explained} N"
    );
    assert!(
        rms_misread < 2.0,
        "held near the excluded force: {rms_misread} N"
    );
    assert!(
        worst_misread < 3.0,
        "held near the excluded force: {worst_misread} N"
    );
}

/// A force change in contact that the force innovation alone misses: on the flex-mode world
/// (`scenarios/keys/robot_flex_damping_ratio.toml`, a 25 Hz structural mode the model lacks)
/// the impedance loop's force decays by ≈ 75 N/s after the impact's transient, the steady
/// random walk falls behind it by up to 4 N while the force innovation stays within 2–4 σ, but
/// the position innovation runs at 3–7 σ. The force-step test on all three channels restarts the
/// transient there (`docs/observer.md` §3). Measured: contact 0.33 × naive-fused along z (0.68
/// with the force innovation's test alone), and no worse than naive-fused.
#[test]
fn a_force_change_in_contact_is_tested_on_every_channel() {
    let scenario = scenario_file("scenarios/keys/robot_flex_damping_ratio.toml");
    let cal = calibrated(&scenario);
    let approach = Approach::Axis(Axis::Z);
    let (log, truth) = free_contact(&scenario, approach);
    let (rms, _) = phase_rms(&cal, &log, &truth, approach);
    let (obs, fused) = rms[2];
    eprintln!("flex world z contact: observer {obs:.3} naive-fused {fused:.3}");
    assert!(
        obs <= 0.5 * fused,
        "contact: observer {obs:.3} N > half of naive-fused {fused:.3} N"
    );
}
