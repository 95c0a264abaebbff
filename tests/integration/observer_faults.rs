//! Faults in the accelerometer signals, online (issue 13 item 3): a dead, stuck, spiking,
//! saturated or drifting channel is flagged (`Status::ACCELEROMETER_EXCLUDED`), its accelerometer
//! leaves the fusion on the axes the channel feeds, the others carry on, and the channel comes
//! back once its fault is over. Faults are the simulator's `[[fault]]` entries on the default
//! cell's free-contact run along x; the estimate is scored against the truth, which the
//! observer never sees.

use forcefuse::Axis;
use forcefuse::calibration::Calibration;
use forcefuse::log::{Log, Truth};
use forcefuse::observer::{ChannelFault, EstimatorOutput, Status, log_row};
use forcefuse::program::{FreeContact, FreeContactOptions};
use forcefuse::scenario::{Fault, FaultKind, Scenario};
use forcefuse::sim::simulate;
use nalgebra::Vector3;

use crate::support::calibration_common as common;
use crate::support::sim_common::fault;

/// The shipped calibration of the default cell.
fn default_calibration() -> Calibration {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data/calibration.toml");
    Calibration::load(&path).expect("example calibration")
}

/// `scenario` with its first accelerometer only, and the calibration of its calibration program.
fn with_one_accelerometer(mut scenario: Scenario) -> (Scenario, Calibration) {
    scenario.accelerometer.truncate(1);
    let (cal_log, _) = common::calibration_log(&scenario, true);
    let cal = common::calibrate_default(&cal_log).0;
    (scenario, cal)
}

/// The free-contact run along x on `scenario` with `faults`.
fn run(scenario: &Scenario, faults: Vec<Fault>) -> (Log, Truth) {
    run_along(scenario, Axis::X, faults)
}

/// The observer's output per row, with the fault of channel (`index`, `axis`) per row.
fn observe(
    cal: &Calibration,
    log: &Log,
    channel: Option<(usize, usize)>,
) -> (Vec<EstimatorOutput>, Vec<Option<ChannelFault>>) {
    let mut observer = cal.observer().expect("observer");
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    let mut outputs = Vec::with_capacity(log.len());
    let mut faults = Vec::with_capacity(log.len());
    for k in 0..log.len() {
        let input = log_row(log, k, &mut volts);
        outputs.push(observer.step_output(&input).expect("estimates"));
        faults.push(channel.and_then(|(j, a)| observer.accelerometer_channels().fault(j, a)));
    }
    (outputs, faults)
}

fn excluded(o: &EstimatorOutput) -> bool {
    o.status.contains(Status::ACCELEROMETER_EXCLUDED)
}

/// RMS of the estimate's error over `rows`, N.
fn rms(outputs: &[EstimatorOutput], truth: &Truth, rows: impl Iterator<Item = usize>) -> f64 {
    let (mut sse, mut n) = (0.0, 0usize);
    for k in rows {
        sse += (outputs[k].force_tool - truth.contact_force[k]).norm_squared();
        n += 1;
    }
    (sse / n as f64).sqrt()
}

/// Rows of the contact (the log's `contact*` phases).
fn contact_rows(log: &Log) -> Vec<usize> {
    log.segments()
        .into_iter()
        .filter(|s| s.name.starts_with("contact"))
        .flat_map(|s| s.start..s.end)
        .collect()
}

/// The first row from which the reading of accelerometer `j` axis `a` differs from the healthy
/// run's on `sustained` rows in a row: where the fault takes effect (a saturation level inside
/// the noise band clips single samples long before the motion drives the channel onto its
/// rail).
fn first_affected(healthy: &Log, faulty: &Log, j: usize, a: usize, sustained: usize) -> usize {
    let differs = |k: usize| healthy.accelerometers[j][k][a] != faulty.accelerometers[j][k][a];
    (0..healthy.len() - sustained)
        .find(|&k| (k..k + sustained).all(differs))
        .expect("the fault changes the reading")
}

#[test]
fn a_healthy_run_excludes_nothing() {
    let cal = default_calibration();
    let (log, _) = run(&Scenario::paper_default(), vec![]);
    let (outputs, _) = observe(&cal, &log, None);
    let flagged = outputs.iter().filter(|o| excluded(o)).count();
    assert_eq!(flagged, 0, "{flagged} rows of a healthy run flagged");
}

#[test]
fn each_accelerometer_fault_is_flagged_within_20_ms_and_the_estimate_holds() {
    let cal = default_calibration();
    let scenario = Scenario::paper_default();
    let h = scenario.sample_period_s;
    let (healthy_log, truth) = run(&scenario, vec![]);
    let (healthy, _) = observe(&cal, &healthy_log, None);
    // In free motion (cruise towards the surface from 1.0 s); 0.5 s long.
    let (start, duration) = (1.2, 0.5);
    let mut cases = Vec::new();
    for (j, a) in [(0, 0), (1, 0), (0, 2), (1, 1)] {
        let channel = format!("accelerometer{}_{}", j + 1, ['x', 'y', 'z'][a]);
        let mut spike = fault(&channel, FaultKind::Spike, start, h);
        spike.value_v = Some(4.9);
        // Saturation clips only what exceeds its level: from the acceleration phase on (at rest
        // and in the cruise an axis without gravity stays within ±0.2 m/s²).
        let mut saturated = fault(&channel, FaultKind::Saturated, 0.5, 1.2);
        saturated.level_v = Some(0.01);
        cases.push((j, a, fault(&channel, FaultKind::Dead, start, duration)));
        cases.push((j, a, fault(&channel, FaultKind::Stuck, start, duration)));
        cases.push((j, a, spike));
        // On y the run along x only carries noise, which a rail inside the noise band clips
        // now and then: no fault that changes the estimate.
        if a != 1 {
            cases.push((j, a, saturated));
        }
    }
    for (j, a, f) in cases {
        let name = format!("{} {:?}", f.channel, f.kind);
        let end = f.start_s + f.duration_s;
        let sustained = if f.kind == FaultKind::Spike { 1 } else { 3 };
        let window_start = f.start_s;
        let (log, _) = run(&scenario, vec![f]);
        let (outputs, faults) = observe(&cal, &log, Some((j, a)));
        let onset = first_affected(&healthy_log, &log, j, a, sustained);
        assert!(
            (0..log.len())
                .filter(|&k| log.t[k] < window_start - 1e-9)
                .all(|k| !excluded(&outputs[k])),
            "{name}: flagged before the fault"
        );
        let flagged = (onset..log.len())
            .find(|&k| excluded(&outputs[k]))
            .unwrap_or_else(|| panic!("{name}: never flagged"));
        let delay = log.t[flagged] - log.t[onset];
        assert!(
            delay <= 0.020 + 1e-9,
            "{name}: flagged {delay:.3} s after it took effect"
        );
        assert!(
            faults[flagged].is_some(),
            "{name}: the faulty channel itself is the one excluded"
        );
        // It comes back once the fault is over.
        let back = (flagged..log.len()).find(|&k| log.t[k] > end + 0.5);
        if let Some(k) = back {
            assert!(!excluded(&outputs[k]), "{name}: still excluded 0.5 s after");
        }
        // The estimate over the fault and the half second after it is as good as healthy.
        let rows = || (onset..log.len()).filter(|&k| log.t[k] < end + 0.5);
        let (faulty, clean) = (rms(&outputs, &truth, rows()), rms(&healthy, &truth, rows()));
        eprintln!(
            "{name}: flagged {:.0} ms after onset, RMS {faulty:.4} N (healthy {clean:.4} N)",
            delay * 1e3
        );
        assert!(
            faulty <= 1.5 * clean,
            "{name}: RMS {faulty:.4} N against {clean:.4} N healthy"
        );
    }
}

#[test]
fn a_drift_is_flagged_before_it_reaches_three_standard_deviations_of_the_disagreement() {
    let cal = default_calibration();
    let scenario = Scenario::paper_default();
    let (healthy_log, truth) = run(&scenario, vec![]);
    let (healthy, _) = observe(&cal, &healthy_log, None);
    let fusion = cal.sensor_model().unwrap().fusion;
    let fused = fusion.fused_variance();
    // The two accelerometers' variances per tool axis (weights are P_fused / P_j).
    let variance = |j: usize, a: usize| fused[a] / fusion.weights()[j][a];
    for (j, a) in [(0, 0), (1, 0), (0, 2), (1, 2)] {
        let channel = format!("accelerometer{}_{}", j + 1, ['x', 'y', 'z'][a]);
        let rate = 0.05;
        let mut f = fault(&channel, FaultKind::Drift, 1.0, 1.0);
        f.rate_v_per_s = Some(rate);
        let (log, _) = run(&scenario, vec![f]);
        let (outputs, faults) = observe(&cal, &log, Some((j, a)));
        let onset = first_affected(&healthy_log, &log, j, a, 1);
        let flagged = (onset..log.len())
            .find(|&k| faults[k].is_some())
            .unwrap_or_else(|| panic!("{channel} drift: never flagged"));
        assert!(outputs[..onset].iter().all(|o| !excluded(o)));
        // The drift's error at the flag, m/s², against the standard deviation of the two
        // accelerometers' difference.
        let k_gain = cal.accelerometer[j].sensitivity_v_per_mps2[a];
        let error = rate * (log.t[flagged] - 1.0) / k_gain;
        let sigma = (variance(0, a) + variance(1, a)).sqrt();
        let rows = || (onset..log.len()).filter(|&k| log.t[k] < 2.5);
        let (faulty, clean) = (rms(&outputs, &truth, rows()), rms(&healthy, &truth, rows()));
        eprintln!(
            "{channel} drift {rate} V/s: flagged after {:.3} s at {error:.3} m/s² = {:.2} σ; \
             RMS {faulty:.4} N (healthy {clean:.4} N)",
            log.t[flagged] - 1.0,
            error / sigma
        );
        assert!(
            error <= 3.0 * sigma,
            "{channel}: flagged at {error:.3} m/s², σ = {sigma:.3}"
        );
        assert!(faulty <= 1.5 * clean, "{channel}: RMS {faulty} vs {clean}");
    }
}

#[test]
fn with_one_of_two_accelerometers_dead_the_contact_error_stays_within_1_5_times_healthy() {
    let cal = default_calibration();
    let scenario = Scenario::paper_default();
    let (healthy_log, truth) = run(&scenario, vec![]);
    let (healthy, _) = observe(&cal, &healthy_log, None);
    let contact = contact_rows(&healthy_log);
    let clean = rms(&healthy, &truth, contact.iter().copied());
    for j in [1, 2] {
        for kind in [FaultKind::Dead, FaultKind::Stuck] {
            let faults = ['x', 'y', 'z']
                .iter()
                .map(|a| fault(&format!("accelerometer{j}_{a}"), kind, 0.3, f64::INFINITY))
                .collect();
            let (log, _) = run(&scenario, faults);
            let (outputs, _) = observe(&cal, &log, None);
            let faulty = rms(&outputs, &truth, contact.iter().copied());
            eprintln!(
                "accelerometer {j} {kind:?} from 0.3 s: contact RMS {faulty:.4} N (healthy \
                 {clean:.4} N)"
            );
            assert!(
                contact.iter().all(|&k| excluded(&outputs[k])),
                "accelerometer {j} {kind:?}: excluded through the contact"
            );
            assert!(
                faulty <= 1.5 * clean,
                "accelerometer {j} {kind:?}: contact RMS {faulty:.4} N, healthy {clean:.4} N"
            );
        }
    }
}

#[test]
fn a_lone_accelerometer_that_dies_is_replaced_by_the_robot_model() {
    let (scenario, cal) = with_one_accelerometer(Scenario::paper_default());
    let (healthy_log, truth) = run(&scenario, vec![]);
    let (healthy, _) = observe(&cal, &healthy_log, None);
    assert!(
        healthy.iter().all(|o| !excluded(o)),
        "healthy: no exclusion"
    );
    let contact = contact_rows(&healthy_log);
    let clean = rms(&healthy, &truth, contact.iter().copied());
    // Naive-fused on the healthy run: what a user has without the observer.
    let naive_fused = {
        let sensors = cal.sensor_model().unwrap();
        let mut volts = vec![Vector3::zeros(); 1];
        let (mut sse, mut n) = (0.0, 0usize);
        for &k in &contact {
            let input = log_row(&healthy_log, k, &mut volts);
            let f = sensors.force_unbiased(&input)
                - sensors.specific_force(&input).unwrap() * sensors.mass;
            sse += (f - truth.contact_force[k]).norm_squared();
            n += 1;
        }
        (sse / n as f64).sqrt()
    };
    let faults = ['x', 'y', 'z']
        .iter()
        .map(|a| {
            fault(
                &format!("accelerometer1_{a}"),
                FaultKind::Dead,
                2.0,
                f64::INFINITY,
            )
        })
        .collect();
    let (log, _) = run(&scenario, faults);
    let (outputs, _) = observe(&cal, &log, Some((0, 2)));
    let onset = first_affected(&healthy_log, &log, 0, 2, 1);
    let flagged = (onset..log.len())
        .find(|&k| excluded(&outputs[k]))
        .expect("flagged");
    let faulty = rms(&outputs, &truth, contact.iter().copied());
    eprintln!(
        "lone accelerometer dead from 2.0 s: flagged {:.0} ms after onset; contact RMS \
         {faulty:.4} N (healthy {clean:.4} N, naive-fused healthy {naive_fused:.4} N)",
        (log.t[flagged] - log.t[onset]) * 1e3
    );
    assert!(log.t[flagged] - log.t[onset] <= 0.020 + 1e-9);
    assert!(
        faulty <= 2.0 * clean && faulty < naive_fused,
        "contact RMS {faulty:.4} N: healthy {clean:.4} N, naive-fused {naive_fused:.4} N"
    );
}

/// The free-contact run along `axis` on `scenario` with `faults`.
fn run_along(scenario: &Scenario, axis: Axis, faults: Vec<Fault>) -> (Log, Truth) {
    let mut s = scenario.clone();
    s.fault = faults;
    s.validate().expect("valid faults");
    let options = FreeContactOptions::new(axis);
    let run = simulate(&s, |start, h| FreeContact::new(start, h, &options)).expect("simulate");
    (run.log, run.truth)
}

/// A 0.05 V/s drift of accelerometer 1's axis `a` from 1.0 s on the run along x: when it is
/// flagged (s after its start), and the observer's outputs.
fn drift_flagged_after(
    scenario: &Scenario,
    cal: &Calibration,
    a: usize,
) -> (Option<f64>, Vec<EstimatorOutput>) {
    let channel = format!("accelerometer1_{}", ['x', 'y', 'z'][a]);
    let mut f = fault(&channel, FaultKind::Drift, 1.0, f64::INFINITY);
    f.rate_v_per_s = Some(0.05);
    let (log, _) = run(scenario, vec![f]);
    let (outputs, faults) = observe(cal, &log, Some((0, a)));
    let flagged = faults.iter().position(Option::is_some);
    (flagged.map(|k| log.t[k] - 1.0), outputs)
}

#[test]
fn a_lone_accelerometer_that_drifts_is_found_against_the_robot_model() {
    let (scenario, cal) = with_one_accelerometer(Scenario::paper_default());
    // No false alarm: healthy runs along each axis, two noise draws.
    for seed in [1, 2] {
        for axis in Axis::ALL {
            let mut s = scenario.clone();
            s.seed = seed;
            let (log, _) = run_along(&s, axis, vec![]);
            let (outputs, _) = observe(&cal, &log, None);
            let flagged = outputs.iter().filter(|o| excluded(o)).count();
            assert_eq!(
                flagged, 0,
                "seed {seed}, along {axis}: {flagged} rows flagged"
            );
        }
    }
    let (healthy_log, truth) = run(&scenario, vec![]);
    let (healthy, _) = observe(&cal, &healthy_log, None);
    let contact = contact_rows(&healthy_log);
    let clean = rms(&healthy, &truth, contact.iter().copied());
    let acc = &cal.accelerometer[0];
    // The accelerometer's own noise per axis, m/s² (the calibrated fusion of one).
    let sigma = cal
        .sensor_model()
        .unwrap()
        .fusion
        .fused_variance()
        .map(f64::sqrt);
    // From 1.0 s: at rest, then the approach (motion from 1.0 s), the impact and the press.
    for (a, rate) in [(0, 0.05), (0, 0.01), (2, 0.05), (1, 0.01)] {
        let channel = format!("accelerometer1_{}", ['x', 'y', 'z'][a]);
        let mut f = fault(&channel, FaultKind::Drift, 1.0, f64::INFINITY);
        f.rate_v_per_s = Some(rate);
        let (log, _) = run(&scenario, vec![f]);
        let (outputs, faults) = observe(&cal, &log, Some((0, a)));
        let onset = first_affected(&healthy_log, &log, 0, a, 1);
        assert!(outputs[..onset].iter().all(|o| !excluded(o)));
        let flagged = (onset..log.len())
            .find(|&k| faults[k].is_some())
            .unwrap_or_else(|| panic!("{channel} drift {rate} V/s: never flagged"));
        let error = rate * (log.t[flagged] - 1.0) / acc.sensitivity_v_per_mps2[a];
        let faulty = rms(&outputs, &truth, contact.iter().copied());
        eprintln!(
            "lone {channel} drift {rate} V/s: flagged after {:.3} s at {error:.3} m/s² = {:.2} σ; \
             contact RMS {faulty:.4} N (healthy {clean:.4} N)",
            log.t[flagged] - 1.0,
            error / sigma[a]
        );
        assert!(
            error <= 3.0 * sigma[a],
            "{channel}: flagged at {error:.3} m/s², σ = {:.3}",
            sigma[a]
        );
        // Out for good: a drift does not come back.
        assert!(
            contact.iter().all(|&k| faults[k].is_some()),
            "{channel}: excluded through the contact"
        );
        assert!(
            faulty <= 2.0 * clean,
            "{channel}: contact RMS {faulty:.4} N, healthy {clean:.4} N"
        );
    }
}

/// The lone-drift test's bar comes from the calibration log (`model_disagreement_max`). Where
/// the servo is coupled (`robot_cross_coupling`: 5 % of each step on the other axes) the model's
/// test does not run: the per-axis model's prediction errs with the other axes' motion, more
/// than the calibration's steps show (with the calibrated bar a 300 mm/s approach along y still
/// flagged 1 138 healthy rows; with the white-noise bar, 1 485 along x). There the kinematic
/// reference judges instead (the window mean of the accelerometer against the measured
/// position's mean acceleration, `docs/observer.md` §10), and the position's recent acceleration
/// stands in for the excluded accelerometer: the estimate holds (measured: found after 0.14 s,
/// contact RMS 0.48 N; 41.9 N with the drift unfound). Where the servo is decoupled but the model
/// misses a mode (`robot_flex_freq_hz`) the model's test runs at the calibrated bar. With servo
/// integral action (`robot_integral_gain_per_s`, measured coupled: 2 % cross-axis motion) the
/// kinematic reference judges with its lag and cruise ripple calibrated against the position
/// (the model-referenced lags sit at their bound, and before that reference the test did not
/// run: drift unfound, contact RMS 41.6 N; now found after 0.68 s, 0.52 N against 0.29 N
/// healthy). All: no false alarm on healthy runs along each axis, and a 0.05 V/s drift is
/// found within 1 s.
#[test]
fn the_lone_drift_bar_is_calibrated_and_a_coupled_servo_is_judged_by_its_positions() {
    for key in [
        "robot_cross_coupling",
        "robot_flex_freq_hz",
        "robot_integral_gain_per_s",
    ] {
        let (scenario, cal) = with_one_accelerometer(crate::support::sim_common::key_world(key));
        let scale = cal.accelerometer[0]
            .model_disagreement_max
            .expect("the calibration measures the scale");
        eprintln!("{key}: model_disagreement_max {scale:.2?}");
        for axis in Axis::ALL {
            let (log, _) = run_along(&scenario, axis, vec![]);
            let (outputs, _) = observe(&cal, &log, None);
            let flagged = outputs.iter().filter(|o| excluded(o)).count();
            assert_eq!(flagged, 0, "{key}, along {axis}: {flagged} rows flagged");
        }
        let (healthy_log, truth) = run(&scenario, vec![]);
        let (healthy, _) = observe(&cal, &healthy_log, None);
        let contact = contact_rows(&healthy_log);
        let clean = rms(&healthy, &truth, contact.iter().copied());
        let (flagged, outputs) = drift_flagged_after(&scenario, &cal, 0);
        let faulty = rms(&outputs, &truth, contact.iter().copied());
        eprintln!(
            "{key}: 0.05 V/s drift flagged after {flagged:?} s; contact RMS {faulty:.3} N \
             (healthy {clean:.3} N)"
        );
        assert!(
            flagged.is_some_and(|t| t < 1.0),
            "{key}: the drift is not found within 1 s"
        );
        assert!(
            faulty <= 2.0 * clean,
            "{key}: contact RMS {faulty:.3} N, healthy {clean:.3} N"
        );
    }
}

/// The lone-drift test's kinematic reference is calibrated against the measured position,
/// not the robot model (`kinematic_reference` of the calibration file): on the default cell,
/// where the model is exact, it agrees with what the design gives (the accelerometers' lag
/// and their cruise ripple); with servo integral action, whose model-referenced lags sit at
/// their search bound, it is there all the same (and the drift above is found with it);
/// where the measured position is not the tool's (the compliant tool mount, a structural mode
/// between motor and flange) it is absent.
#[test]
fn the_kinematic_reference_is_calibrated_against_the_position_where_that_shows_the_tool() {
    let cal = default_calibration();
    let k = cal
        .kinematic_reference
        .expect("the default cell's kinematic reference");
    let observer = cal.observer().unwrap();
    for (i, axis) in observer.axes().iter().enumerate() {
        let design = axis.design().accelerometer_cruise_ripple();
        let measured = k.accelerometer_ripple_per_s[i];
        eprintln!(
            "axis {i}: cruise ripple {measured:.4} /s against the position, design {design:.4} /s"
        );
        assert!(
            (measured - design).abs() <= 0.1 * design.abs(),
            "axis {i}: {measured} against {design}"
        );
    }
    let model_lag = cal.axis[Axis::X].sensors.accelerometer_lag;
    eprintln!(
        "accelerometer lag {:.3} ms against the position, {:.3} ms against the model",
        k.accelerometer_lag_s * 1e3,
        model_lag * 1e3
    );
    assert!((k.accelerometer_lag_s - model_lag).abs() <= 0.2e-3);

    let calibrated = |s: Scenario| {
        let (log, _) = common::calibration_log(&s, true);
        common::calibrate_default(&log).0
    };
    let integral = calibrated(crate::support::sim_common::key_world(
        "robot_integral_gain_per_s",
    ));
    assert!(integral.axis[Axis::X].sensors.accelerometer_lag >= 0.99 * 0.005);
    let k = integral
        .kinematic_reference
        .expect("integral action: the position shows the tool");
    assert!(k.accelerometer_lag_s < 1e-3, "{}", k.accelerometer_lag_s);
    for (name, s) in [
        ("paper cell", Scenario::paper_cell()),
        (
            "structural mode",
            crate::support::sim_common::key_world("robot_flex_freq_hz"),
        ),
    ] {
        assert!(
            calibrated(s).kinematic_reference.is_none(),
            "{name}: the position is not the tool's"
        );
    }
}

#[test]
fn a_clipped_force_channel_is_excluded_and_the_motion_carries_the_estimate() {
    let cal = default_calibration();
    let scenario = Scenario::paper_default();
    let (healthy_log, _) = run(&scenario, vec![]);
    let contact = contact_rows(&healthy_log);
    // The tool axis that carries the weight in free motion, clipped at 80 % of it over a second
    // of free motion; and x, the contact's axis, clipped at 80 % of the pressing force.
    let free: Vec<usize> = (0..healthy_log.len())
        .filter(|&k| healthy_log.t[k] < 1.0)
        .collect();
    let mean: Vec<f64> = (0..3)
        .map(|i| free.iter().map(|&k| healthy_log.force[k][i]).sum::<f64>() / free.len() as f64)
        .collect();
    let weight_axis = (0..3)
        .max_by(|&a, &b| mean[a].abs().total_cmp(&mean[b].abs()))
        .unwrap();
    let press = contact
        .iter()
        .map(|&k| healthy_log.force[k][0].abs())
        .fold(0.0, f64::max);
    // In free motion the clip hides a constant share of the weight, which the motion shows
    // well once the estimate has settled; in contact it hides the impact's peak and then a
    // little of a steady press the servo's deflection shows less well (no bar beyond beating
    // the clipped reading).
    let cases = [
        (weight_axis, 0.8 * mean[weight_axis].abs(), 1.0, 1.0, true),
        (0, 0.8 * press, 2.0, 4.0, false),
    ];
    for (i, level, start, duration, settled_bar) in cases {
        let axis = ['x', 'y', 'z'][i];
        let mut f = fault(
            &format!("force_{axis}"),
            FaultKind::Saturated,
            start,
            duration,
        );
        f.level_n = Some(level);
        let (log, truth) = run(&scenario, vec![f]);
        let (outputs, _) = observe(&cal, &log, None);
        let clipped = |k: usize| log.force[k][i] != healthy_log.force[k][i];
        let onset = (0..log.len() - 3)
            .find(|&k| (k..k + 3).all(clipped))
            .expect("clipped");
        let flagged = (onset..log.len())
            .find(|&k| outputs[k].status.contains(Status::FORCE_CHANNEL_EXCLUDED))
            .unwrap_or_else(|| panic!("force_{axis} clipped at {level:.1} N: never flagged"));
        let delay = log.t[flagged] - log.t[onset];
        // From the flag on, over the rows it is clipped on: the estimate's error against what
        // the clipped reading alone is off by. (The samples before the flag are the fault's
        // price: a clipped reading is known only once it repeats.) Over all of them the
        // estimate beats the clipped reading; in free motion, from 0.3 s after the flag on,
        // it is within a tenth of it.
        let rms_over = |from: f64| {
            let rows: Vec<usize> = (flagged..log.len())
                .filter(|&k| clipped(k) && log.t[k] >= from)
                .collect();
            let lost = (rows
                .iter()
                .map(|&k| (log.force[k][i] - healthy_log.force[k][i]).powi(2))
                .sum::<f64>()
                / rows.len() as f64)
                .sqrt();
            (
                rms(&outputs, &truth, rows.iter().copied()),
                lost,
                rows.len(),
            )
        };
        let (all, lost_all, n_all) = rms_over(log.t[flagged]);
        let (settled, lost_settled, n_settled) = rms_over(log.t[flagged] + 0.3);
        eprintln!(
            "force_{axis} clipped at {level:.1} N: flagged {:.0} ms after onset; RMS over the \
             {n_all} clipped rows after it {all:.3} N (the clip takes {lost_all:.2} N), from \
             0.3 s after it over {n_settled} rows {settled:.3} N (the clip takes \
             {lost_settled:.2} N)",
            delay * 1e3
        );
        assert!(
            delay <= 0.020 + 1e-9,
            "force_{axis}: flagged after {delay} s"
        );
        assert!(
            all <= 0.8 * lost_all,
            "force_{axis}: RMS {all:.3} N against {lost_all:.2} N clipped off"
        );
        assert!(
            !settled_bar || settled <= 0.1 * lost_settled,
            "force_{axis}: settled RMS {settled:.3} N against {lost_settled:.2} N clipped off"
        );
        let end = start + duration;
        if let Some(k) = (0..log.len()).find(|&k| log.t[k] > end + 0.5) {
            assert!(
                !outputs[k].status.contains(Status::FORCE_CHANNEL_EXCLUDED),
                "force_{axis}: still excluded 0.5 s after the clip"
            );
        }
    }
}

/// An accelerometer off the centre of mass (`scenarios/keys/accelerometer_position_m.toml`:
/// 0.05 m along x, 0.15 m along z) reads the rotational specific force of every reorientation.
/// The calibration measures its lever arm (`lever_arm_m`) and the lone-drift test adds that
/// rotational specific force (from the measured orientations) to the model's prediction, so its
/// calibrated scale stays near the centred cell's (measured: 1.01, 0.80, 0.71 σ; 4.4, 4.3, 10.9
/// without the lever arm, where the drift along z went unfound) and a drift along either axis is
/// found: 0.05 V/s along z after 0.16 s, along x after 0.21 s (docs/observer.md §10). No false
/// alarm on healthy runs along each axis.
#[test]
fn a_lone_accelerometer_off_the_centre_of_mass_is_judged_with_its_lever_arm() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios/keys/accelerometer_position_m.toml");
    let (scenario, cal) = with_one_accelerometer(Scenario::load(&path).expect("key world"));
    let acc = &cal.accelerometer[0];
    let lever = acc
        .lever_arm_m
        .expect("the calibration measures the lever arm");
    let scale = acc
        .model_disagreement_max
        .expect("the calibration measures the scale");
    eprintln!("off-centre: lever arm {lever:.4?} m, model_disagreement_max {scale:.2?}");
    assert!(
        scale.iter().all(|&s| s < 2.0),
        "the model's prediction does not explain the rotations: {scale:?}"
    );
    for axis in Axis::ALL {
        let (log, _) = run_along(&scenario, axis, vec![]);
        let (outputs, _) = observe(&cal, &log, None);
        let flagged = outputs.iter().filter(|o| excluded(o)).count();
        assert_eq!(flagged, 0, "along {axis}: {flagged} rows flagged");
    }
    for a in [0, 2] {
        let (flagged, _) = drift_flagged_after(&scenario, &cal, a);
        eprintln!("off-centre axis {a}: 0.05 V/s drift flagged after {flagged:?} s");
        assert!(
            flagged.is_some_and(|t| t < 0.5),
            "axis {a}: the drift is not found within 0.5 s"
        );
    }
}
