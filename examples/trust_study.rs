//! The observer's innovation monitor on recorded worlds: for each `CAL LOG APPROACH` triple, the
//! SPEC §9 RMS of the observer (with its trust), of the observer with trust fixed at 1 and of
//! naive-fused, per phase, and the mean trust per phase on the axis of interest.
//!
//! ```sh
//! python3 tools/worlds_baseline.py --out /tmp/worlds     # keeps every log and calibration
//! cargo run --release --example trust_study -- /tmp/worlds/arm/cal.toml \
//!     /tmp/worlds/arm/log_free-contact_x.csv x
//! ```
//!
//! Monitor settings from the environment (defaults: `MonitorSettings::default()`):
//! `FF_WINDOW_S`, `FF_RATIO`; `FF_OFFSET_RATE` (m²/s) redesigns the observer with that
//! position-offset random walk.

use forcefuse::calibration::Calibration;
use forcefuse::experiment::score;
use forcefuse::log::read_log;
use forcefuse::metrics::Phase;
use forcefuse::observer::{
    BaselineKind, ContactForceEstimator, ForceObserver, MonitorSettings, run_estimator,
    run_observer,
};
use forcefuse::program::Approach;

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.is_empty() || !args.len().is_multiple_of(3) {
        return Err("usage: trust_study CAL LOG APPROACH [CAL LOG APPROACH …]".into());
    }
    let defaults = MonitorSettings::default();
    let monitor = MonitorSettings {
        window_s: env("FF_WINDOW_S", defaults.window_s),
        consistency_ratio: env("FF_RATIO", defaults.consistency_ratio),
        ..defaults
    };
    let never = MonitorSettings {
        consistency_ratio: f64::INFINITY,
        ..defaults
    };
    println!(
        "| log | approach | phase | observer | trust ≡ 1 | naive-fused | ratio | mean trust |"
    );
    println!("|---|---|---|--:|--:|--:|--:|--:|");
    for triple in args.chunks(3) {
        let cal = Calibration::load(std::path::Path::new(&triple[0]))?;
        let (log, truth) = read_log(std::path::Path::new(&triple[1]))?;
        let truth = truth.ok_or("the log has no truth")?;
        let approach: Approach = triple[2].parse()?;
        let offset_rate = env("FF_OFFSET_RATE", f64::NAN);
        let build = |m: MonitorSettings| -> Result<ForceObserver, Box<dyn std::error::Error>> {
            let o = if offset_rate.is_nan() {
                cal.observer()?
            } else {
                let tuning = forcefuse::observer::ObserverTuning {
                    position_offset_rate_m2_per_s: offset_rate,
                    ..cal.tuning
                };
                cal.redesigned_observer(&tuning, 1.0)?
            };
            let designs = o.axes().each_ref().map(|a| a.design().clone());
            Ok(ForceObserver::with_monitor(o.sensors().clone(), designs, m))
        };
        let mut observer = build(monitor)?;
        let outputs = run_observer(&log, &mut observer)?;
        let mut plain = build(never)?;
        let plain_est = run_estimator(&log, &mut plain as &mut dyn ContactForceEstimator)?;
        let mut fused = forcefuse::observer::Baseline::new(
            BaselineKind::NaiveFused,
            observer.sensors().clone(),
            observer.sample_period(),
        )?;
        let fused_est = run_estimator(&log, &mut fused)?;
        let est = vec![
            ("observer", outputs.iter().map(|o| o.force_tool).collect()),
            ("plain", plain_est),
            ("naive_fused", fused_est),
        ];
        let scores = score(&log, &truth, approach, &est)?;
        let t_on = scores[0].metrics.t_on_s;
        let axis = scores[0].metrics.axis;
        for (phase, range) in [
            (Phase::Free, f64::NEG_INFINITY..t_on - 0.25),
            (Phase::Transition, t_on - 0.25..t_on + 0.25),
            (Phase::Contact, t_on + 0.25..f64::INFINITY),
        ] {
            let rms = |i: usize| scores[i].metrics.rms_n(phase).unwrap_or(f64::NAN);
            let trusts: Vec<f64> = (0..log.len())
                .filter(|&k| range.contains(&log.t[k]))
                .map(|k| outputs[k].trust.min())
                .collect();
            let mean = trusts.iter().sum::<f64>() / trusts.len().max(1) as f64;
            println!(
                "| {} | {} | {:?} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} |",
                triple[1],
                triple[2],
                phase,
                rms(0),
                rms(1),
                rms(2),
                rms(0) / rms(2),
                mean
            );
        }
        let _ = axis;
    }
    Ok(())
}
