//! The `simulate` and `scenario` subcommands end to end.

use crate::support::cli::forcefuse;

#[test]
fn simulate_writes_a_readable_log_and_refuses_to_overwrite() {
    let dir = std::env::temp_dir().join(format!("forcefuse-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("fc.csv");
    let path = out.to_str().unwrap();
    let _ = std::fs::remove_file(&out);
    let args = [
        "simulate",
        "--program",
        "free-contact",
        "--axis",
        "z",
        "--seed",
        "3",
        "-o",
        path,
    ];
    let first = forcefuse(&args);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        stdout.contains("robot time") && stdout.contains("cruise"),
        "{stdout}"
    );
    let (log, truth) = forcefuse::log::read_log(&out).unwrap();
    assert!(truth.is_some());
    assert!(log.phase_names.contains(&"contact".to_string()));

    let second = forcefuse(&args);
    assert!(!second.status.success());
    assert!(String::from_utf8_lossy(&second.stderr).contains("--force"));
    let mut forced = args.to_vec();
    forced.push("--force");
    assert!(forcefuse(&forced).status.success());
    // Same seed: the same bytes as the first run.
    let (again, _) = forcefuse::log::read_log(&out).unwrap();
    assert_eq!(again, log);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn scenario_prints_the_embedded_default() {
    let out = forcefuse(&["scenario", "--print-default"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let parsed = forcefuse::scenario::Scenario::from_toml_str(&text).unwrap();
    assert_eq!(parsed, forcefuse::scenario::Scenario::paper_default());
}
