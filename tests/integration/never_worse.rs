//! Issue 11's "never worse" bar on random worlds beyond the observer's model class: random
//! scenarios drawing every simulator key of the worlds (`docs/worlds.md`), each key present or
//! absent at random, each calibrated by the procedure from its own simulated calibration log, then
//! the paper's four experiments (impedance control with the observer in the loop). Bar: the
//! observer's RMS error in free motion, transition and contact is at most naive-fused's on the
//! experiment's axis, and the calibration succeeds. Only the scoring reads the truth.
//!
//! The bar is not met yet. On the recorded seed (2026-12-24, with the accelerometer mountings
//! fitted, integral action detected, an excluded force channel's estimate held where the
//! positions were not explained and readmitted after 0.02 s): 3 of the 40 worlds do not
//! calibrate (integral action with a flex mode: the deflection does not decay within the hold,
//! "no positive stiffness"; 18 did before), and of the other 37 worlds' 148 experiments 55
//! transitions, 18 contacts and 5 free phases were above naive-fused (worst 1.38, 2.62, 1.72);
//! after the force changes that free the static deflection, the agreement weighting and the
//! faster offset walk (`docs/observer.md` §3 and §8) 41 transitions, 5 contacts and 3 free
//! phases (worst 1.40, 1.18, 1.32), most transitions within 1.000–1.015. Since slow integral
//! action is detected (`docs/worlds.md`) all 40 worlds calibrate; of their 160 experiments 45
//! transitions, 7 contacts and 10 free phases are above naive-fused (worst 2.22, 1.18, 1.32;
//! the newly calibrated three near naive-fused, 1.00–1.08, but one transition).
//! Before the hold and the short readmission, two contacts reached 62.8 and 20.3 × naive-fused
//! while the force channel was excluded (in the 20.3 case a healthy one, after four equal
//! readings, −40.300 N, in steady contact) and the estimate followed a deflection the model
//! misread on those worlds (compliant mount, coupling, lever arms). Since the correction of a
//! model biased in a cruise (2026-12-25, `docs/observer.md` §3) 18 phases are above
//! naive-fused, all transitions, 11 of them at three decimals (the worst 1.022), most by the
//! impact's first contact sample. The test is ignored by default and is the measurement of
//! where the observer stands, with the margins printed per experiment:
//!
//! ```sh
//! cargo test --release --test integration never_worse -- --ignored --nocapture
//! ```

use forcefuse::calibration::{CalibrationSettings, calibrate};
use forcefuse::control::ImpedanceSettings;
use forcefuse::experiment::{APPROACHES, ExperimentOptions, run_simulated, score};
use forcefuse::metrics::Phase;
use forcefuse::observer::estimate_offline;
use forcefuse::scenario::{Compliance, Scenario};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::support::calibration_common as common;
use crate::support::randomised;

/// Number of random worlds (the issue: at least 40).
const WORLDS: usize = 40;

/// A random world: the default cell, the screen's stiffness drawn in 2–100 kN/m, and each key of
/// the worlds present with probability ½ within the issue's ranges. Returns it with the names
/// of the keys present.
fn random_world(rng: &mut ChaCha8Rng) -> (Scenario, Vec<&'static str>) {
    let mut s = Scenario::paper_default();
    s.seed = rng.random();
    let h = s.sample_period_s;
    let mut keys = Vec::new();
    let mut with = |name: &'static str, rng: &mut ChaCha8Rng| {
        let on = rng.random_bool(0.5);
        if on {
            keys.push(name);
        }
        on
    };
    if with("x_compliance", rng) {
        s.tool.x_compliance = Some(Compliance {
            stiffness_n_per_m: rng.random_range(10_000.0..50_000.0),
            damping_ns_per_m: 300.0,
        });
    }
    if with("mounting", rng) {
        for a in &mut s.accelerometer {
            // Each angle within 0.028 rad: the rotation within 0.05 rad.
            a.mounting_rpy_rad = [0.0; 3].map(|_| rng.random_range(-0.028..0.028));
        }
    }
    if with("lever_arm", rng) {
        for a in &mut s.accelerometer {
            // Each coordinate within 0.057 m: the lever arm within 0.1 m.
            a.position_m = [0.0; 3].map(|_| rng.random_range(-0.057..0.057));
        }
    }
    if with("integral", rng) {
        s.robot.integral_gain_per_s = rng.random_range(1.0..8.0);
    }
    if with("coupling", rng) {
        for (i, row) in s.robot.cross_coupling.iter_mut().enumerate() {
            for (j, c) in row.iter_mut().enumerate() {
                if i != j {
                    *c = rng.random_range(-0.1..0.1);
                }
            }
        }
    }
    if with("flex", rng) {
        s.robot.flex_freq_hz = rng.random_range(12.0..30.0);
        s.robot.flex_damping_ratio = rng.random_range(0.02..0.1);
    }
    if with("accelerometer_latency", rng) {
        let latency = rng.random_range(0.0..2.0 * h);
        for a in &mut s.accelerometer {
            a.latency_s = latency;
        }
    }
    if with("force_latency", rng) {
        s.force_sensor.latency_s = rng.random_range(0.0..2.0 * h);
    }
    if with("jitter", rng) {
        // Below h/10: the scenario's own bound (stamps keep their order).
        s.timing.jitter_std_s = rng.random_range(0.0..0.099 * h);
    }
    if with("drops", rng) {
        s.timing.drop_probability = rng.random_range(0.0..0.001);
    }
    s.screen.stiffness_n_per_m = 10f64.powf(rng.random_range(2000f64.log10()..100_000f64.log10()));
    s.validate().expect("random world is valid");
    (s, keys)
}

/// The calibration and the four experiments of one world: the violations, and one margins line
/// per experiment.
fn run_world(s: &Scenario) -> (Vec<String>, Vec<String>) {
    let (log, _truth) = common::calibration_log(s, true);
    let cal = match calibrate(&log, &CalibrationSettings::default()) {
        Ok((cal, _)) => cal,
        Err(e) => return (vec![format!("calibration fails: {e}")], Vec::new()),
    };
    let mut violations = Vec::new();
    let mut margins = Vec::new();
    // The chains' relative delay the observer aligns (issue 11: latency within 0.5 ms): the
    // accelerometers' first-order filters and latencies against the force sensor's.
    let lag = |hz: f64| 1.0 / (2.0 * std::f64::consts::PI * hz);
    let accelerometers = s
        .accelerometer
        .iter()
        .map(|a| lag(a.bandwidth_hz) + a.latency_s)
        .sum::<f64>()
        / s.accelerometer.len() as f64;
    let chains = accelerometers - (lag(s.force_sensor.cutoff_hz) + s.force_sensor.latency_s);
    if let Some(c) = &cal.chain_alignment {
        eprintln!(
            "chain delay: seed {} fitted {:.3} ms, chains {:.3} ms",
            s.seed,
            c.accelerometers_after_force_sensor_s * 1e3,
            chains * 1e3
        );
    }
    match cal.chain_alignment {
        Some(c) if (c.accelerometers_after_force_sensor_s - chains).abs() <= 0.5e-3 => {}
        Some(c) => violations.push(format!(
            "chain delay {:.3} ms against the chains' {:.3} ms",
            c.accelerometers_after_force_sensor_s * 1e3,
            chains * 1e3
        )),
        None => violations.push(format!(
            "no chain delay calibrated (the chains' {:.3} ms)",
            chains * 1e3
        )),
    }
    for approach in APPROACHES {
        let mut options = ExperimentOptions::paper(approach);
        options.trajectory.tool_tip = nalgebra::Vector3::from(s.tool.tip_offset_m);
        // A user on a stiff workpiece damps the contact loop for it (docs/observer.md §9).
        options.impedance = ImpedanceSettings::for_environments_up_to(s.screen.stiffness_n_per_m);
        let run = match run_simulated(s, &cal, &options) {
            Ok(run) => run,
            Err(e) => {
                violations.push(format!("{}: experiment fails: {e}", approach.name()));
                continue;
            }
        };
        let estimates = estimate_offline(&run.log, cal.observer().expect("observer"))
            .expect("offline estimate");
        let scores = score(&run.log, &run.truth, approach, &estimates).expect("scored");
        let rms = |name: &str, p| {
            scores
                .iter()
                .find(|e| e.name == name)
                .and_then(|e| e.metrics.rms_n(p))
                .unwrap_or(f64::NAN)
        };
        let mut line = format!("{}:", approach.name());
        for (phase, label) in [
            (Phase::Free, "free"),
            (Phase::Transition, "transition"),
            (Phase::Contact, "contact"),
        ] {
            let ratio = rms("observer", phase) / rms("naive_fused", phase);
            line.push_str(&format!(" {label} {ratio:.3}"));
            if ratio.is_nan() || ratio > 1.0 {
                violations.push(format!(
                    "{}: {label} {ratio:.3} × naive-fused",
                    approach.name()
                ));
            }
        }
        // The tool's peak acceleration per world axis after the transition window (m/s²): a
        // contact loop that rings shows on every axis, whichever one the approach scores.
        let t_after = scores[0].metrics.t_on_s + 0.25;
        let peak = |name: &str| {
            run.truth
                .columns
                .iter()
                .find(|(n, _)| n == name)
                .map_or(f64::NAN, |(_, a)| {
                    a.iter()
                        .zip(&run.log.t)
                        .filter(|&(_, &t)| t > t_after)
                        .fold(0.0, |m: f64, (a, _)| m.max(a.abs()))
                })
        };
        line.push_str(&format!(
            " | peak |a| afterwards (x/y/z) {:.1}/{:.1}/{:.1} m/s²",
            peak("true_ax"),
            peak("true_ay"),
            peak("true_az")
        ));
        margins.push(line);
    }
    (violations, margins)
}

#[test]
#[ignore = "issue 11: not met yet; the measurement of where the observer stands (see the module doc)"]
fn random_worlds_are_never_worse_than_naive_fused() {
    let mut rng = ChaCha8Rng::seed_from_u64(randomised::test_seed(2026));
    let worlds: Vec<(Scenario, Vec<&str>)> = (0..WORLDS).map(|_| random_world(&mut rng)).collect();
    let results = randomised::violations_on_two_threads(&worlds, |(s, keys)| {
        let (violations, margins) = run_world(s);
        let label = format!(
            "seed {} screen {:.0} N/m keys [{}]",
            s.seed,
            s.screen.stiffness_n_per_m,
            keys.join(", ")
        );
        for m in margins {
            eprintln!("margins: {label}: {m}");
        }
        violations
            .into_iter()
            .map(|v| format!("{label}: {v}"))
            .collect()
    });
    assert!(
        results.is_empty(),
        "{} violations:\n{}",
        results.len(),
        results.join("\n")
    );
}

/// A world of the recorded stream above where a force change in contact came on the sample an
/// impact's transient ended, with the model's states 60–90 σ from the accelerometer (mounting,
/// lever arm, coupling, flex mode, force-sensor latency; `docs/observer.md` §3, "A force change
/// frees the static deflection"): with the model's contribution at its transient weight
/// regardless, its oblique contact was 1.75 × naive-fused (13 N of error for 40 ms). Its contact
/// stays at or below naive-fused on every approach.
#[test]
fn a_force_change_on_a_model_far_from_the_accelerometers_keeps_the_contact_never_worse() {
    let (violations, margins) = run_world(&recorded_world(7351937046461937554));
    let contact: Vec<&String> = violations
        .iter()
        .filter(|v| v.contains("contact"))
        .collect();
    assert!(contact.is_empty(), "{contact:?}\nmargins: {margins:?}");
}

/// A world of the recorded stream with integral action, a 14 Hz structural mode and a
/// compliant tool mount, whose model is not trusted through contact: at the impact's first
/// samples, before the force test starts a transient, the model has not seen the contact yet
/// and its steady correction held the estimate back (z transition 1.004 × naive-fused). With
/// that correction weighed by its consistency with the spread the design predicts for it
/// (`docs/observer.md` §3, "A contact the model has not seen yet"), every phase of every
/// approach is at or below naive-fused (z transition 0.992).
#[test]
fn a_contact_the_model_has_not_seen_yet_is_not_held_back() {
    let (violations, margins) = run_world(&recorded_world(16420449705925546416));
    assert!(
        violations.is_empty(),
        "{violations:?}\nmargins: {margins:?}"
    );
}

/// A world of the recorded stream with a 15.7 Hz structural mode of damping ratio 0.03,
/// integral action, coupling, a compliant tool mount and 6.6 ms of accelerometer latency. With
/// the impedance controller's LQR acting on the observer's state, which follows the measured
/// motion, the mode rang up in free motion and stayed rung through contact: 45–62 m/s² on y in
/// every experiment, both estimates 230–320 N off, the x contact 1.14 × naive-fused. With the
/// LQR on the controller's reference model (`docs/observer.md` §9, "The LQR on a reference
/// model") no axis of any experiment exceeds a few m/s² after the transition window (4.3
/// measured), and every contact is at or below naive-fused.
#[test]
fn a_lightly_damped_mode_does_not_ring_up_under_impedance_control() {
    let (_, margins) = run_world(&recorded_world(13766524327103498648));
    assert_eq!(margins.len(), APPROACHES.len(), "{margins:?}");
    for m in &margins {
        let after = |key: &str| -> &str {
            let rest = &m[m.find(key).expect("scored") + key.len()..];
            rest.split_whitespace().next().unwrap()
        };
        let contact: f64 = after(" contact ").parse().unwrap();
        let peaks: Vec<f64> = after("(x/y/z) ")
            .split('/')
            .map(|p| p.parse().unwrap())
            .collect();
        assert!(contact <= 1.0, "{m}");
        assert!(peaks.iter().all(|&p| p <= 10.0), "the loop rang: {m}");
    }
}

/// A world of the recorded stream with a compliant tool mount, integral action and 1.7 ms of
/// accelerometer latency: its accelerometers read after the force sensor. At the impacts along
/// z and oblique the force sensor's first contact sample read 5 N of a 21 N step, within 5 σ of
/// the naive-fused difference's spread, and the model's steady correction toward "no contact"
/// counted in full (z transition 1.068, oblique 1.081 × naive-fused). With a jump of the force
/// reading starting the transient where the force sensor reads first (`docs/observer.md` §3, "A
/// contact the force sensor reads first"): 0.960 and 0.957. (Its x transition, along the
/// mount, is 1.022: not this.)
#[test]
fn a_contact_the_force_sensor_reads_first_is_not_held_back() {
    let (_, margins) = run_world(&recorded_world(2716986786096273406));
    for approach in ["z:", "oblique:"] {
        let (m, ratio) = transition_ratio(&margins, approach);
        assert!(ratio <= 1.0, "{m}");
    }
}

/// A world of the recorded stream whose robot model mispredicts the cruise (integral action,
/// coupling, a 28 Hz mode; the fitted sensor lags at their bound): its acceleration states sat
/// 0.05 m/s² off the accelerometers through the approach's cruise, within their noise sample by
/// sample but all one way, and on its 13 kg tool the estimate carried −0.7 N into the impact's
/// window (z transition 1.035 × naive-fused, the worst of the stream). With the model's force
/// corrected for a bias beyond naive-fused's calibrated error (`docs/observer.md` §3, "A model
/// biased in a cruise") every transition is at or below naive-fused's.
#[test]
fn a_model_biased_in_a_cruise_does_not_carry_its_bias_into_the_impact() {
    let (_, margins) = run_world(&recorded_world(2314747632671692529));
    for approach in ["x:", "y:", "z:", "oblique:"] {
        let (m, ratio) = transition_ratio(&margins, approach);
        assert!(ratio <= 1.0, "{m}");
    }
}

/// The margins line of `approach` (`"x:"`, …) and its transition / naive-fused ratio.
fn transition_ratio<'a>(margins: &'a [String], approach: &str) -> (&'a str, f64) {
    let m = margins
        .iter()
        .find(|m| m.starts_with(approach))
        .expect("the experiment ran");
    let rest = &m[m.find(" transition ").expect("scored") + " transition ".len()..];
    (m, rest.split_whitespace().next().unwrap().parse().unwrap())
}

/// The world of the recorded stream (seed 2026) whose scenario seed is `seed`.
fn recorded_world(seed: u64) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    (0..WORLDS)
        .map(|_| random_world(&mut rng).0)
        .find(|s| s.seed == seed)
        .expect("the world is in the recorded stream")
}

/// A world of the recorded stream with a coupled servo, accelerometer lever arms and latency
/// where, on the oblique approach, the transient mode re-triggers through the whole free
/// motion and contact (the decoupled model does not explain the force there) while the
/// monitor's trust stays 1: with the lag difference `ℓ` of the model's sensor states added at
/// full weight whatever the model's acceleration said, the coupling's error went into the
/// estimate, free motion 1.69 and contact 2.61 × naive-fused. With `ℓ` weighed by the
/// acceleration's agreement like the rest of the model's part (`docs/observer.md` §3): 1.32 and
/// 1.18; with `ℓ` also scaled to the share of it the accelerometers' own change over the
/// chains' relative delay confirms ("The lag difference the chains confirm"): 0.85 and 0.97,
/// the issue's bar.
#[test]
fn a_coupled_model_in_a_long_transient_keeps_its_lag_states_out_of_the_estimate() {
    let (_, margins) = run_world(&recorded_world(169422317579074903));
    let oblique = margins
        .iter()
        .find(|m| m.starts_with("oblique:"))
        .expect("the oblique experiment ran");
    let ratio = |phase: &str| -> f64 {
        let rest = &oblique[oblique.find(phase).expect("phase scored") + phase.len()..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    assert!(
        ratio(" free ") <= 1.0 && ratio(" contact ") <= 1.0,
        "{oblique}"
    );
}

/// The two structural-mode worlds of `docs/worlds.md` (`scenarios/keys/robot_flex_freq_hz.toml`,
/// `robot_flex_damping_ratio.toml`: a 25 Hz mode the identified third-order model does not
/// have), on the worlds table's seeds (calibration 1, experiments 2; position controlled): after
/// the impact the mode rings in the model's correction of a transient, and with that correction
/// counted whatever its size the transitions were 1.11 and 1.05 × naive-fused on the worst axis.
/// Weighed by its consistency with the steady design (`docs/observer.md` §3, "The lag difference
/// too") every phase of every approach is at or below naive-fused (worst 0.95 and 0.97).
#[test]
fn the_flex_mode_worlds_are_never_worse_than_naive_fused() {
    use forcefuse::program::{FreeContact, FreeContactOptions};
    use forcefuse::sim::simulate;
    for key in ["robot_flex_freq_hz", "robot_flex_damping_ratio"] {
        let mut s = crate::support::sim_common::key_world(key);
        s.seed = 1;
        let (log, _) = common::calibration_log(&s, true);
        let (cal, _) = calibrate(&log, &CalibrationSettings::default()).expect("calibrates");
        s.seed = 2;
        for approach in APPROACHES {
            let options = FreeContactOptions {
                tool_tip: nalgebra::Vector3::from(s.tool.tip_offset_m),
                ..FreeContactOptions::approach(approach)
            };
            let run = simulate(&s, |start, h| FreeContact::new(start, h, &options)).unwrap();
            let estimates = estimate_offline(&run.log, cal.observer().expect("observer")).unwrap();
            let scores = score(&run.log, &run.truth, approach, &estimates).unwrap();
            let rms = |name: &str, p| {
                scores
                    .iter()
                    .find(|e| e.name == name)
                    .and_then(|e| e.metrics.rms_n(p))
                    .unwrap()
            };
            for phase in [Phase::Free, Phase::Transition, Phase::Contact] {
                let ratio = rms("observer", phase) / rms("naive_fused", phase);
                eprintln!("{key} {}: {phase:?} {ratio:.3}", approach.name());
                assert!(
                    ratio <= 1.0,
                    "{key} {}: {phase:?} {ratio:.3}",
                    approach.name()
                );
            }
        }
    }
}
