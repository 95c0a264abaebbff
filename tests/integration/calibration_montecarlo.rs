//! Item 2 of issue 14: are the reported standard errors honest, parameter by parameter? One
//! scenario (the default cell), many noise seeds: the scatter of each parameter's error over
//! the runs against the mean standard error the calibration reported, and the force-error
//! budget's prediction against the spread of the experiment's mean errors (every experiment
//! with the same noise seed, so their spread is the calibrations').
//!
//! 200 runs (calibration and a z experiment each) take ≈ 10 s on the 2-core machine
//! (`docs/error-analysis.md`). With 200 runs the scatter's own relative sampling error is
//! ≈ 1/√400 = 5 %, so the 20 % band of the issue is four of those spreads wide.
//! `FORCEFUSE_FRESH_CASES=1` draws a fresh block of seeds (printed).

use crate::support::randomised;

use forcefuse::scenario::Scenario;
use forcefuse::study::{SeCheck, StudyConfig, run_study, se_checks};

/// Runs of the check.
const RUNS: usize = 200;
/// The band: reported standard error within 20 % of the observed scatter.
const BAND: f64 = 0.2;
/// The force budget's band (predicted / observed spread of the experiment's mean errors). The
/// budget is first order and at DC: it leaves out the finite-time leak of the stiffness error
/// into the 1 s steady-contact window and whatever makes the cruise spread exceed the ripple
/// gains' standard errors; measured 0.75 (cruise) and 0.82 (steady contact) on the recorded
/// seeds (`docs/error-analysis.md`). Without its ripple part the cruise ratio is 0.2.
const FORCE_BAND: (f64, f64) = (0.65, 1.2);

fn baseline_only(runs: usize, seed: u64) -> StudyConfig {
    StudyConfig {
        runs,
        seed,
        noise_factors: vec![],
        accelerometers: vec![],
        programs: vec![],
        tool_mass_kg: vec![],
        servo_bandwidth_hz: vec![],
        baseline_weight: 1,
        experiment: "z".to_string(),
    }
}

fn print(checks: &[SeCheck]) {
    for c in checks {
        eprintln!(
            "{:<28} n {:3} mean {:+.3e} scatter {:.3e} SE {:.3e} SE/scatter {:.3}",
            c.parameter,
            c.n,
            c.mean_error,
            c.scatter,
            c.mean_std_err,
            c.ratio()
        );
    }
}

#[test]
fn reported_standard_errors_match_the_scatter_over_200_noise_draws() {
    let seed = randomised::test_seed(10_000);
    let base = Scenario::paper_default();
    let study = run_study(&base, &baseline_only(RUNS, seed), &|| {}).expect("the study runs");
    assert_eq!(study.runs.len(), RUNS);
    eprintln!(
        "{RUNS} runs in {:.1} s on {} threads",
        study.wall_s, study.threads
    );
    let checks = se_checks(&study.runs_of(0));
    print(&checks);
    // Every parameter family is checked: mass, bias, sensitivities, offsets, stiffness, force.
    for family in [
        "mass",
        "bias",
        "sensitivity",
        "offset",
        "stiffness",
        "force",
    ] {
        assert!(
            checks.iter().any(|c| c.parameter.starts_with(family)),
            "no check of {family}"
        );
    }
    let (force, parameters): (Vec<&SeCheck>, Vec<&SeCheck>) = checks
        .iter()
        .partition(|c| c.parameter.starts_with("force"));
    let bad: Vec<String> = parameters
        .iter()
        .filter(|c| (c.ratio() - 1.0).abs() > BAND)
        .map(|c| format!("{} ({:.3})", c.parameter, c.ratio()))
        .collect();
    assert!(
        bad.is_empty(),
        "reported SE / observed scatter outside 1 ± {BAND}: {}",
        bad.join(", ")
    );
    assert_eq!(force.len(), 2);
    for c in force {
        assert!(
            (FORCE_BAND.0..=FORCE_BAND.1).contains(&c.ratio()),
            "{}: budget / observed spread {:.3}",
            c.parameter,
            c.ratio()
        );
    }
}
