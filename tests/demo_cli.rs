//! `forcefuse demo` and plain `forcefuse` from the command line: progress lines on a
//! non-terminal stderr, the summary on stdout, a second run into a fresh subfolder.

use std::path::PathBuf;
use std::process::Command;

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("forcefuse-demo-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn forcefuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_forcefuse"))
}

#[test]
fn plain_forcefuse_runs_the_demo_into_out_twice_without_overwriting() {
    let cwd = temp_dir("plain");
    let first = forcefuse().current_dir(&cwd).output().unwrap();
    let stderr = String::from_utf8_lossy(&first.stderr);
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(first.status.success(), "stderr: {stderr}");
    assert!(cwd.join("out/report.md").exists());
    assert!(
        stderr.contains("[1/13] simulated the calibration program"),
        "{stderr}"
    );
    assert!(stderr.contains("[13/13]"), "{stderr}");
    assert!(
        stdout.contains("RMS error on the axis of interest"),
        "{stdout}"
    );
    assert!(stdout.contains("out/report.md"), "{stdout}");
    assert!(stdout.lines().count() <= 30, "one screen: {stdout}");

    let second = forcefuse().current_dir(&cwd).output().unwrap();
    assert!(second.status.success());
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(stderr.contains("fresh subfolder"), "{stderr}");
    assert!(cwd.join("out/run-2/report.md").exists());
    assert!(cwd.join("out/report.md").exists());
}

#[test]
fn demo_subcommand_takes_seed_and_out_and_reports_them() {
    let dir = temp_dir("seed");
    let out = dir.join("result");
    let run = forcefuse()
        .args(["demo", "--seed", "7", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["seed"], 7);
    let command = metrics["command"].as_str().unwrap();
    assert!(
        command.starts_with("forcefuse demo --seed 7 --out "),
        "{command}"
    );
}

#[test]
fn a_bad_scenario_fails_with_a_message_and_writes_nothing() {
    let dir = temp_dir("bad");
    let scenario = dir.join("s.toml");
    std::fs::write(&scenario, "seed = 1\nnot_a_key = 3\n").unwrap();
    let out = dir.join("out");
    let run = forcefuse()
        .args(["demo", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("error:") && stderr.contains("s.toml"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing written for a bad scenario");
}
