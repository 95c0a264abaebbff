//! Structure-aware fuzzing (issue 13 items 2 and 4) of the three inputs a user writes or edits:
//! the CSV log, the calibration TOML and the scenario TOML. Each mutation is one of: byte flip,
//! deleted line, duplicated line, two columns (or values) swapped, a column (or value) scaled,
//! a spike, a NaN or inf. For every case: no panic; when the input is accepted, nothing that
//! comes out is NaN or infinite (a log that reads and a calibration that loads give finite
//! estimates, every one of them, observer and baselines; a scenario that validates gives finite
//! readings). In-process (library calls under `catch_unwind`), 2 000 cases each; then a smaller
//! set through the real binary, which also checks that a failing command leaves no output file.
//!
//! Fixed seeds by default; `FORCEFUSE_FRESH_CASES=1` draws fresh cases (the seed is printed).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use crate::support::cli::fresh_dir;
use crate::support::randomised::test_seed;
use forcefuse::calibration::Calibration;
use forcefuse::cell::{Command as CellCommand, RobotCell, Sample};
use forcefuse::log::{Log, read_log_from, write_log_to};
use forcefuse::observer::estimate_offline;
use forcefuse::program::{Axis, FreeContact, FreeContactOptions};
use forcefuse::scenario::{DEFAULT_SCENARIO_TOML, Scenario};
use forcefuse::sim::{Simulator, simulate};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CASES: usize = 2000;

fn example_calibration_text() -> &'static str {
    static T: OnceLock<String> = OnceLock::new();
    T.get_or_init(|| {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/data/calibration.toml"
        ))
        .unwrap()
    })
}

/// A short log with contact: 600 rows of the free-contact program along x, from 1.2 s.
fn short_log() -> &'static (Log, String) {
    static L: OnceLock<(Log, String)> = OnceLock::new();
    L.get_or_init(|| {
        let s = Scenario::paper_default();
        let options = FreeContactOptions::new(Axis::X);
        let run = simulate(&s, |start, h| FreeContact::new(start, h, &options)).unwrap();
        let mut csv = Vec::new();
        write_log_to(&mut csv, &run.log, Some(&run.truth)).unwrap();
        let text = String::from_utf8(csv).unwrap();
        let mut lines: Vec<&str> = text.lines().collect();
        let header = lines.remove(0);
        let body: Vec<&str> = lines.into_iter().skip(300).take(600).collect();
        let text = format!("{header}\n{}\n", body.join("\n"));
        let (log, _) = read_log_from(text.as_bytes()).unwrap();
        (log, text)
    })
}

/// One structure-aware mutation of a CSV text (header kept as the first line).
fn mutate_csv(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let n = lines.len();
    let cols = lines[0].split(',').count();
    let row = rng.random_range(1..n);
    match rng.random_range(0..8) {
        0 => {
            // Byte flips anywhere, header included.
            let mut bytes = text.as_bytes().to_vec();
            for _ in 0..rng.random_range(1..4) {
                let i = rng.random_range(0..bytes.len());
                bytes[i] ^= 1 << rng.random_range(0..7);
            }
            return String::from_utf8_lossy(&bytes).into_owned();
        }
        1 => {
            lines.remove(rng.random_range(0..n));
        }
        2 => {
            let k = rng.random_range(0..n);
            let l = lines[k].clone();
            lines.insert(k, l);
        }
        3 | 4 => {
            // Swap or scale whole columns (data rows only: the header still names them).
            let (a, b) = (rng.random_range(0..cols), rng.random_range(0..cols));
            let factor = [-1.0, 10.0, 0.001, 1000.0, 0.0][rng.random_range(0..5)];
            let swap = rng.random_bool(0.5);
            for l in lines.iter_mut().skip(1) {
                let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
                if f.len() != cols {
                    continue;
                }
                if swap {
                    f.swap(a, b);
                } else if let Ok(v) = f[a].parse::<f64>() {
                    f[a] = format!("{:?}", v * factor);
                }
                *l = f.join(",");
            }
        }
        5..=7 => {
            // One field: a spike, NaN, inf, text, empty.
            let mut f: Vec<String> = lines[row].split(',').map(str::to_string).collect();
            let c = rng.random_range(0..f.len());
            f[c] = [
                "1e9", "-1e9", "1e300", "NaN", "inf", "-inf", "x", "", "1e-300",
            ][rng.random_range(0..9)]
            .to_string();
            lines[row] = f.join(",");
        }
        _ => unreachable!(),
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

/// One structure-aware mutation of a TOML text: a line deleted or duplicated, a byte flipped,
/// a number scaled, replaced (spike, NaN, inf) or swapped with another.
fn mutate_toml(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let n = lines.len();
    // Positions of numbers: (line, start, end).
    let numbers: Vec<(usize, usize, usize)> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with('#'))
        .flat_map(|(i, l)| number_spans(l).into_iter().map(move |(a, b)| (i, a, b)))
        .collect();
    let choice = rng.random_range(0..8);
    match choice {
        0 => {
            let mut bytes = text.as_bytes().to_vec();
            let i = rng.random_range(0..bytes.len());
            bytes[i] ^= 1 << rng.random_range(0..7);
            return String::from_utf8_lossy(&bytes).into_owned();
        }
        1 => {
            lines.remove(rng.random_range(0..n));
        }
        2 => {
            let k = rng.random_range(0..n);
            let l = lines[k].clone();
            lines.insert(k, l);
        }
        _ if numbers.is_empty() => {}
        3 => {
            // Swap two numbers.
            let (a, b) = (
                numbers[rng.random_range(0..numbers.len())],
                numbers[rng.random_range(0..numbers.len())],
            );
            let va = lines[a.0][a.1..a.2].to_string();
            let vb = lines[b.0][b.1..b.2].to_string();
            if a.0 == b.0 {
                // Same line: replace the later first so the earlier span stays valid.
                let (first, second, vf, vs) = if a.1 < b.1 {
                    (a, b, &vb, &va)
                } else {
                    (b, a, &va, &vb)
                };
                lines[second.0].replace_range(second.1..second.2, vs);
                lines[first.0].replace_range(first.1..first.2, vf);
            } else {
                lines[a.0].replace_range(a.1..a.2, &vb);
                lines[b.0].replace_range(b.1..b.2, &va);
            }
        }
        _ => {
            let (i, a, b) = numbers[rng.random_range(0..numbers.len())];
            let old: f64 = lines[i][a..b].parse().unwrap_or(1.0);
            let new = match rng.random_range(0..10) {
                0 => "nan".to_string(),
                1 => "inf".to_string(),
                2 => "-inf".to_string(),
                3 => "1e300".to_string(),
                4 => "0.0".to_string(),
                5 => format!("{:?}", -old),
                6 => format!("{:?}", old * 10.0),
                7 => format!("{:?}", old * 1e-3),
                8 => format!("{:?}", old * (1.0 + 1e-3)),
                _ => format!("{:?}", old * 1e6),
            };
            // Keep integers integers where they were (u32 keys).
            let new = if !lines[i][a..b].contains(['.', 'e', 'E']) && new.ends_with(".0") {
                new.trim_end_matches(".0").to_string()
            } else {
                new
            };
            lines[i].replace_range(a..b, &new);
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

/// Byte spans of the decimal numbers in a TOML line (after `=` and inside arrays).
fn number_spans(line: &str) -> Vec<(usize, usize)> {
    let Some(eq) = line.find('=') else {
        return Vec::new();
    };
    let bytes = line.as_bytes();
    let mut spans = Vec::new();
    let mut i = eq + 1;
    while i < bytes.len() {
        if bytes[i] == b'#' || bytes[i] == b'"' {
            break;
        }
        let start = i;
        if bytes[i] == b'-' || bytes[i].is_ascii_digit() {
            i += 1;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || b".eE+-_".contains(&bytes[i])) {
                i += 1;
            }
            if line[start..i].parse::<f64>().is_ok() {
                spans.push((start, i));
            }
        } else {
            i += 1;
        }
    }
    spans
}

fn seeded(recorded: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(test_seed(recorded))
}

/// Every estimate finite.
fn all_finite(estimates: &[(&'static str, Vec<nalgebra::Vector3<f64>>)]) -> bool {
    estimates
        .iter()
        .all(|(_, s)| s.iter().all(|f| f.iter().all(|v| v.is_finite())))
}

#[test]
fn fuzzed_logs_never_panic_nor_give_non_finite_estimates() {
    let (_, text) = short_log();
    let cal = Calibration::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/data/calibration.toml"
    )))
    .unwrap();
    let mut rng = seeded(1301);
    let (mut accepted, mut refused) = (0, 0);
    for case in 0..CASES {
        let mutated = mutate_csv(text, &mut rng);
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let (log, _) = read_log_from(mutated.as_bytes()).ok()?;
            let estimates = estimate_offline(&log, cal.observer().unwrap()).ok()?;
            Some(all_finite(&estimates))
        }));
        match outcome {
            Err(_) => panic!(
                "case {case} panicked on:\n{}",
                &mutated[..mutated.len().min(2000)]
            ),
            Ok(Some(false)) => panic!("case {case}: accepted, and an estimate is not finite"),
            Ok(Some(true)) => accepted += 1,
            Ok(None) => refused += 1,
        }
    }
    eprintln!("fuzzed logs: {accepted} accepted (finite estimates), {refused} refused");
    assert!(
        accepted > CASES / 10 && refused > CASES / 10,
        "{accepted} / {refused}"
    );
}

/// The two mutations that once hung the calibration loader (an entry of 1e300: nalgebra's SVD
/// in the Riccati diagnosis and its eigenvalue balancing loop for ever once norms overflow) are
/// refused at once, with the key named.
#[test]
fn the_calibrations_that_hung_the_loader_are_refused_at_once() {
    for (entry, key) in [
        // A diagonal entry of transient_q (the Riccati diagnosis's SVD on a NaN matrix).
        (
            "0.0000000000000000000000000624306584469683",
            "transient_gain",
        ),
        // oe_f[1] of axis y (balancing the companion matrix of the OE polynomial).
        ("1.7962231797160937", "axis.y.oe_f"),
    ] {
        let text = example_calibration_text().replacen(entry, "1e300", 1);
        assert_ne!(text, example_calibration_text());
        let path = dir().join("hung.toml");
        std::fs::write(&path, &text).unwrap();
        let started = std::time::Instant::now();
        let err = Calibration::load(&path).expect_err("refused").to_string();
        assert!(
            started.elapsed().as_secs_f64() < 5.0,
            "took {:?}",
            started.elapsed()
        );
        assert!(err.contains(key), "{err}");
    }
}

#[test]
fn every_calibration_that_loads_gives_finite_estimates() {
    // Timed per case; the slowest are printed (`-- --nocapture`), and
    // FORCEFUSE_FUZZ_TRACE=FILE writes each case's calibration to FILE before it runs (the file
    // then holds the case that hangs, if one does).
    //
    // Item 2: for any calibration that loads, estimation can never emit NaN or inf — over
    // mutated calibrations, on the clean log and on mutated logs that read.
    let (log, text) = short_log();
    let mut rng = seeded(1302);
    let (mut loaded, mut refused) = (0, 0);
    let mut slowest: Vec<(std::time::Duration, usize)> = Vec::new();
    for case in 0..CASES {
        let started = std::time::Instant::now();
        let mutated = mutate_toml(example_calibration_text(), &mut rng);
        if let Some(trace) = std::env::var_os("FORCEFUSE_FUZZ_TRACE") {
            std::fs::write(&trace, &mutated).unwrap();
        }
        let log_text = if case % 4 == 3 {
            Some(mutate_csv(text, &mut rng))
        } else {
            None
        };
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let cal: Calibration = toml::from_str(&mutated).ok()?;
            cal.validate().ok()?;
            let observer = cal.observer().ok()?;
            let fuzzed;
            let log = match &log_text {
                Some(t) => {
                    fuzzed = read_log_from(t.as_bytes()).ok()?.0;
                    &fuzzed
                }
                None => log,
            };
            let estimates = estimate_offline(log, observer).ok()?;
            Some(all_finite(&estimates))
        }));
        match outcome {
            Err(_) => panic!("case {case} panicked on the calibration:\n{mutated}"),
            Ok(Some(false)) => {
                panic!(
                    "case {case}: the calibration loads and an estimate is not finite:\n{mutated}"
                )
            }
            Ok(Some(true)) => loaded += 1,
            Ok(None) => refused += 1,
        }
        let took = started.elapsed();
        if took.as_secs_f64() > 0.5 {
            eprintln!("case {case} took {took:?}:\n{mutated}");
        }
        slowest.push((took, case));
        slowest.sort_by(|a, b| b.cmp(a));
        slowest.truncate(5);
    }
    eprintln!("slowest cases: {slowest:?}");
    eprintln!("fuzzed calibrations: {loaded} loaded and estimated finitely, {refused} refused");
    assert!(
        loaded > CASES / 10 && refused > CASES / 10,
        "{loaded} / {refused}"
    );
}

#[test]
fn fuzzed_scenarios_never_panic_nor_give_non_finite_readings() {
    let mut rng = seeded(1303);
    let (mut valid, mut refused) = (0, 0);
    for case in 0..CASES {
        let mutated = mutate_toml(DEFAULT_SCENARIO_TOML, &mut rng);
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let s = Scenario::from_toml_str(&mutated).ok()?;
            let mut sim = Simulator::new(&s, &[]).ok()?;
            let mut out = Sample::zeros(sim.accelerometer_count());
            let command = CellCommand {
                position_ref: s.initial_position() + nalgebra::Vector3::new(0.01, 0.0, 0.0),
                orientation_ref: s.initial_orientation(),
            };
            for _ in 0..50 {
                if sim.step(&command, &mut out).is_err() {
                    return None;
                }
                let finite = out.t.is_finite()
                    && out
                        .position
                        .iter()
                        .chain(out.force.iter())
                        .all(|v| v.is_finite())
                    && out
                        .accelerometers
                        .iter()
                        .all(|a| a.iter().all(|v| v.is_finite()));
                if !finite {
                    return Some(false);
                }
            }
            Some(true)
        }));
        match outcome {
            Err(_) => panic!("case {case} panicked on the scenario:\n{mutated}"),
            Ok(Some(false)) => {
                panic!("case {case}: valid scenario, non-finite reading:\n{mutated}")
            }
            Ok(Some(true)) => valid += 1,
            Ok(None) => refused += 1,
        }
    }
    eprintln!("fuzzed scenarios: {valid} valid (finite readings), {refused} refused");
    assert!(
        valid > CASES / 10 && refused > CASES / 10,
        "{valid} / {refused}"
    );
}

fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| fresh_dir("fuzz"))
}

/// Runs the binary; on success no output holds NaN or inf, on failure no output exists.
fn check_binary(args: &[&str], outputs: &[&Path], case: usize) -> bool {
    for o in outputs {
        let _ = std::fs::remove_file(o);
    }
    let out = Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "case {case}: {stderr}");
    if out.status.success() {
        for o in outputs {
            let text = std::fs::read_to_string(o).unwrap();
            let bad = text.split([',', '\n', ' ', '=']).any(|f| {
                matches!(
                    f.trim().to_ascii_lowercase().as_str(),
                    "nan" | "inf" | "-inf"
                )
            });
            assert!(
                !bad,
                "case {case}: exit 0 and {} holds NaN or inf",
                o.display()
            );
        }
        true
    } else {
        for o in outputs {
            assert!(
                !o.exists(),
                "case {case}: failed ({stderr}) but left {}",
                o.display()
            );
        }
        false
    }
}

#[test]
fn fuzzed_inputs_through_the_binary_leave_no_output_after_an_error() {
    let (_, text) = short_log();
    let cal_path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/data/calibration.toml"
    ));
    let mut rng = seeded(1304);
    let est = dir().join("est.csv");
    let (log_path, cal_mut, scen) = (
        dir().join("log.csv"),
        dir().join("cal.toml"),
        dir().join("s.toml"),
    );
    let mut ok = 0;
    for case in 0..60 {
        std::fs::write(&log_path, mutate_csv(text, &mut rng)).unwrap();
        ok += usize::from(check_binary(
            &[
                "observe",
                "--calibration",
                cal_path.to_str().unwrap(),
                log_path.to_str().unwrap(),
                "-o",
                est.to_str().unwrap(),
            ],
            &[&est],
            case,
        ));
    }
    std::fs::write(&log_path, text).unwrap();
    for case in 0..60 {
        std::fs::write(&cal_mut, mutate_toml(example_calibration_text(), &mut rng)).unwrap();
        ok += usize::from(check_binary(
            &[
                "observe",
                "--calibration",
                cal_mut.to_str().unwrap(),
                log_path.to_str().unwrap(),
                "-o",
                est.to_str().unwrap(),
            ],
            &[&est],
            100 + case,
        ));
    }
    let sim_out = dir().join("sim.csv");
    for case in 0..20 {
        std::fs::write(&scen, mutate_toml(DEFAULT_SCENARIO_TOML, &mut rng)).unwrap();
        ok += usize::from(check_binary(
            &[
                "simulate",
                "--scenario",
                scen.to_str().unwrap(),
                "--program",
                "free-contact",
                "--axis",
                "x",
                "-o",
                sim_out.to_str().unwrap(),
            ],
            &[&sim_out],
            200 + case,
        ));
    }
    eprintln!("binary cases: {ok} of 140 succeeded");
    assert!(ok > 0 && ok < 140);
}
