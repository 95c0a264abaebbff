//! The simulator's `[[fault]]` scenario entries: each kind shows in the log where and when it
//! was set, with a number, and nowhere else; the ground truth is untouched; every key is
//! validated with an error naming it.

use forcefuse::cell::{Command, RobotCell, Sample};
use forcefuse::log::Log;
use forcefuse::program::{Axis, FreeContact, FreeContactOptions};
use forcefuse::scenario::{DEFAULT_SCENARIO_TOML, Fault, FaultKind, Scenario, ScenarioError};
use forcefuse::sim::{SimulatedRun, Simulator, simulate};

use crate::support::sim_common::fault;

/// The free-contact program along x (open loop: the commands do not depend on the readings).
fn run(faults: Vec<Fault>) -> SimulatedRun {
    let mut s = Scenario::paper_default();
    s.fault = faults;
    s.validate().expect("valid faults");
    let options = FreeContactOptions::new(Axis::X);
    simulate(&s, |start, h| FreeContact::new(start, h, &options)).expect("simulate")
}

/// Per row: whether the row's sampling instant lies in `[from, to)`.
fn in_window(log: &Log, from: f64, to: f64) -> Vec<bool> {
    log.t
        .iter()
        .map(|&t| t >= from - 1e-9 && t < to - 1e-9)
        .collect()
}

/// A reading of channel `get` over the log.
fn column(log: &Log, get: impl Fn(&Log, usize) -> f64) -> Vec<f64> {
    (0..log.len()).map(|k| get(log, k)).collect()
}

/// Asserts the faulty run equals the clean one outside the window (bit for bit, every column),
/// that the truth is unchanged, and returns (clean, faulty) of the channel inside the window.
fn compare(
    clean: &SimulatedRun,
    faulty: &SimulatedRun,
    from: f64,
    to: f64,
    get: impl Fn(&Log, usize) -> f64 + Copy,
) -> Vec<(f64, f64, f64)> {
    assert_eq!(clean.log.len(), faulty.log.len());
    assert_eq!(
        clean.truth, faulty.truth,
        "the fault must not touch the truth"
    );
    let window = in_window(&clean.log, from, to);
    let (a, b) = (column(&clean.log, get), column(&faulty.log, get));
    let mut inside = Vec::new();
    for k in 0..clean.log.len() {
        if window[k] {
            inside.push((clean.log.t[k], a[k], b[k]));
        } else {
            assert_eq!(a[k].to_bits(), b[k].to_bits(), "row {k} outside the window");
        }
    }
    // Every other column is untouched everywhere.
    assert_eq!(clean.log.position, faulty.log.position);
    assert_eq!(clean.log.t, faulty.log.t);
    assert!(!inside.is_empty(), "the window holds samples");
    inside
}

#[test]
fn force_spike_sets_the_reading_at_its_sample_only() {
    let clean = run(vec![]);
    let mut f = fault("force_z", FaultKind::Spike, 1.0, 0.004);
    f.value_n = Some(1e6);
    let faulty = run(vec![f]);
    let inside = compare(&clean, &faulty, 1.0, 1.004, |l, k| l.force[k].z);
    assert_eq!(inside.len(), 1, "one sample");
    assert!((inside[0].0 - 1.0).abs() < 1e-9);
    assert_eq!(inside[0].2, 1e6);
    // The other force axes are untouched.
    assert_eq!(
        column(&clean.log, |l, k| l.force[k].x),
        column(&faulty.log, |l, k| l.force[k].x)
    );
}

#[test]
fn force_saturation_clips_at_the_level() {
    let clean = run(vec![]);
    let mut f = fault("force_z", FaultKind::Saturated, 0.5, 1.0);
    f.level_n = Some(100.0);
    let faulty = run(vec![f]);
    let inside = compare(&clean, &faulty, 0.5, 1.5, |l, k| l.force[k].z);
    assert_eq!(inside.len(), 250);
    let mut clipped = 0;
    for &(t, c, v) in &inside {
        assert_eq!(v, c.clamp(-100.0, 100.0), "t = {t}");
        clipped += usize::from(c.abs() > 100.0);
    }
    // Pose B: fz ≈ 13 kg · 9.81 + 8 N bias ≈ 135 N, so every sample of the window is clipped.
    assert_eq!(clipped, inside.len());
    assert!(inside.iter().all(|&(_, _, v)| v == 100.0 || v == -100.0));
}

#[test]
fn dead_accelerometer_reads_its_offset() {
    let clean = run(vec![]);
    let faulty = run(vec![fault("accelerometer1_x", FaultKind::Dead, 0.2, 2.0)]);
    let inside = compare(&clean, &faulty, 0.2, 2.2, |l, k| l.accelerometers[0][k].x);
    assert_eq!(inside.len(), 500);
    let offset = Scenario::paper_default().accelerometer[0].offset_v[0];
    assert!(inside.iter().all(|&(_, _, v)| v == offset));
    // The clean channel moved over that window (the approach accelerates along x).
    let spread = inside.iter().map(|p| p.1).fold(f64::MIN, f64::max)
        - inside.iter().map(|p| p.1).fold(f64::MAX, f64::min);
    assert!(spread > 0.01, "clean spread {spread} V");
}

#[test]
fn dead_accelerometer_at_a_given_value_and_endless() {
    let clean = run(vec![]);
    let mut f = fault("accelerometer2_z", FaultKind::Dead, 1.0, f64::INFINITY);
    f.value_v = Some(0.0);
    let faulty = run(vec![f]);
    let end = clean.log.t[clean.log.len() - 1] + 1.0;
    let inside = compare(&clean, &faulty, 1.0, end, |l, k| l.accelerometers[1][k].z);
    assert!(inside.iter().all(|&(_, _, v)| v == 0.0));
    assert_eq!(
        inside.len(),
        clean.log.t.iter().filter(|&&t| t >= 1.0 - 1e-9).count()
    );
}

#[test]
fn stuck_accelerometer_holds_the_first_reading() {
    let clean = run(vec![]);
    let faulty = run(vec![fault("accelerometer2_y", FaultKind::Stuck, 0.4, 1.0)]);
    let inside = compare(&clean, &faulty, 0.4, 1.4, |l, k| l.accelerometers[1][k].y);
    let held = inside[0].1;
    assert!(inside.iter().all(|&(_, _, v)| v == held));
    assert!(
        inside.iter().any(|&(_, c, _)| c != held),
        "noise moves the clean channel"
    );
}

#[test]
fn accelerometer_drift_adds_the_ramp() {
    let clean = run(vec![]);
    let mut f = fault("accelerometer1_z", FaultKind::Drift, 1.0, 2.0);
    f.rate_v_per_s = Some(0.05);
    let faulty = run(vec![f]);
    let inside = compare(&clean, &faulty, 1.0, 3.0, |l, k| l.accelerometers[0][k].z);
    for &(t, c, v) in &inside {
        let expected = (c + 0.05 * (t - 1.0)).clamp(0.0, 5.0);
        assert!((v - expected).abs() < 1e-12, "t = {t}: {v} vs {expected}");
    }
    let (_, c, v) = inside[inside.len() - 1];
    assert!((v - c - 0.0998).abs() < 1e-3, "0.1 V after 2 s: {}", v - c);
}

#[test]
fn accelerometer_saturation_and_spike() {
    let clean = run(vec![]);
    let mut sat = fault("accelerometer1_x", FaultKind::Saturated, 0.5, 2.0);
    sat.level_v = Some(0.02);
    let mut spike = fault("accelerometer2_x", FaultKind::Spike, 2.0, 0.012);
    spike.value_v = Some(7.0); // beyond range_v: the ADC's rail
    let faulty = run(vec![sat, spike]);
    let offset = 2.50;
    let inside = compare(&clean, &faulty, 0.5, 2.5, |l, k| l.accelerometers[0][k].x);
    let mut clipped = 0;
    for &(_, c, v) in &inside {
        assert_eq!(v, c.clamp(offset - 0.02, offset + 0.02));
        clipped += usize::from(c != v);
    }
    assert!(clipped > 0, "the approach's acceleration exceeds 0.4 m/s²");
    let inside = compare(&clean, &faulty, 2.0, 2.012, |l, k| l.accelerometers[1][k].x);
    assert_eq!(inside.len(), 3);
    assert!(
        inside.iter().all(|&(_, _, v)| v == 5.0),
        "clipped to range_v"
    );
}

#[test]
fn timing_gap_leaves_rows_out_and_delivers_a_stale_sample() {
    let clean = run(vec![]);
    let faulty = run(vec![fault("timing", FaultKind::Gap, 1.0, 0.008)]);
    assert_eq!(faulty.log.len(), clean.log.len() - 2);
    assert_eq!(faulty.dropped_rows, vec![250, 251]);
    let timing = faulty.log.timing().expect("a two-sample gap is tolerated");
    assert_eq!(timing.dropped_samples, 2);
    assert_eq!(timing.drops[0].row, 251, "data row after the gap (from 1)");
    let kept: Vec<f64> = faulty.log.t.clone();
    assert!(
        !kept
            .iter()
            .any(|&t| (t - 1.0).abs() < 1e-9 || (t - 1.004).abs() < 1e-9)
    );
    // Every kept row is the clean run's row.
    let clean_kept = SimulatedRun {
        dropped_rows: vec![250, 251],
        ..clean.clone()
    };
    assert_eq!(clean_kept.logged(&clean.log.force), faulty.log.force);
    assert_eq!(
        clean_kept.logged(&clean.truth.contact_force),
        faulty.truth.contact_force
    );

    // Online: during the gap the cell delivers the reading before it, time stamp unchanged.
    let mut s = Scenario::paper_default();
    s.fault = vec![fault("timing", FaultKind::Gap, 0.04, 0.008)];
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let command = Command {
        position_ref: s.initial_position(),
        orientation_ref: s.initial_orientation(),
    };
    let mut out = Sample::zeros(2);
    let mut seen = Vec::new();
    for _ in 0..15 {
        sim.step(&command, &mut out).unwrap();
        seen.push((out.t, out.force.z, sim.sample_dropped()));
    }
    // Steps deliver samples 1..=15; samples 10 and 11 (t = 0.04, 0.044) are the gap.
    assert!(!seen[8].2);
    assert!((seen[8].0 - 0.036).abs() < 1e-12);
    for k in [9, 10] {
        assert!(seen[k].2, "sample {} flagged", k + 1);
        assert_eq!(seen[k].0, seen[8].0, "stale time stamp");
        assert_eq!(seen[k].1, seen[8].1, "stale reading");
    }
    assert!(!seen[11].2);
    assert!((seen[11].0 - 0.048).abs() < 1e-12);
}

/// Parse the default scenario with `fault` appended as a `[[fault]]` table.
fn with_fault(table: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(&format!("{DEFAULT_SCENARIO_TOML}\n[[fault]]\n{table}\n"))
}

#[test]
fn fault_keys_are_validated_by_name() {
    let cases = [
        (
            r#"channel = "force_w"
kind = "spike"
start_s = 1.0
duration_s = 0.1
value_n = 5.0"#,
            "fault[0].channel",
        ),
        (
            r#"channel = "accelerometer3_x"
kind = "dead"
start_s = 1.0
duration_s = 0.1"#,
            "fault[0].channel",
        ),
        (
            r#"channel = "force_x"
kind = "dead"
start_s = 1.0
duration_s = 0.1"#,
            "fault[0].kind",
        ),
        (
            r#"channel = "timing"
kind = "spike"
start_s = 1.0
duration_s = 0.1"#,
            "fault[0].kind",
        ),
        (
            r#"channel = "force_x"
kind = "spike"
start_s = -1.0
duration_s = 0.1
value_n = 5.0"#,
            "fault[0].start_s",
        ),
        (
            r#"channel = "force_x"
kind = "spike"
start_s = 1.0
duration_s = 0.0
value_n = 5.0"#,
            "fault[0].duration_s",
        ),
        (
            r#"channel = "force_x"
kind = "spike"
start_s = 1.001
duration_s = 0.001
value_n = 5.0"#,
            "fault[0].duration_s",
        ),
        (
            r#"channel = "force_x"
kind = "spike"
start_s = 1.0
duration_s = 0.1"#,
            "fault[0].value_n",
        ),
        (
            r#"channel = "force_x"
kind = "spike"
start_s = 1.0
duration_s = 0.1
value_v = 5.0"#,
            "fault[0].value_v",
        ),
        (
            r#"channel = "force_y"
kind = "saturated"
start_s = 1.0
duration_s = 0.1
level_n = -3.0"#,
            "fault[0].level_n",
        ),
        (
            r#"channel = "accelerometer1_y"
kind = "drift"
start_s = 1.0
duration_s = 0.1
rate_v_per_s = nan"#,
            "fault[0].rate_v_per_s",
        ),
        (
            r#"channel = "accelerometer1_y"
kind = "stuck"
start_s = 1.0
duration_s = 0.1
level_v = 1.0"#,
            "fault[0].level_v",
        ),
        (
            r#"channel = "timing"
kind = "gap"
start_s = 1.0
duration_s = 0.02"#,
            "fault[0].duration_s",
        ),
        (
            r#"channel = "timing"
kind = "gap"
start_s = 0.0
duration_s = 0.004"#,
            "fault[0].start_s",
        ),
        (
            r#"channel = "timing"
kind = "gap"
start_s = 1.0
duration_s = 0.008
[[fault]]
channel = "timing"
kind = "gap"
start_s = 1.008
duration_s = 0.004"#,
            "fault[",
        ),
    ];
    for (table, key) in cases {
        match with_fault(table) {
            Err(ScenarioError::Invalid { key: got, reason }) => {
                assert!(got.starts_with(key), "{table}\n→ `{got}`: {reason}");
                assert!(!reason.is_empty());
            }
            other => panic!("{table}\n→ {other:?}, expected an error naming {key}"),
        }
    }
    // An unknown key and an unknown kind are parse errors naming them.
    for (table, word) in [
        (
            "channel = \"force_x\"\nkind = \"spike\"\nstart_s = 1.0\nduration_s = 0.1\nvalue = 3.0",
            "value",
        ),
        (
            "channel = \"force_x\"\nkind = \"wobble\"\nstart_s = 1.0\nduration_s = 0.1",
            "wobble",
        ),
    ] {
        match with_fault(table) {
            Err(ScenarioError::Parse(m)) => assert!(m.contains(word), "{m}"),
            other => panic!("{other:?}"),
        }
    }
    // A valid entry of each kind loads.
    for table in [
        "channel = \"force_x\"\nkind = \"spike\"\nstart_s = 1.0\nduration_s = 0.004\nvalue_n = 1e9",
        "channel = \"force_y\"\nkind = \"saturated\"\nstart_s = 1.0\nduration_s = inf\nlevel_n = 100.0",
        "channel = \"accelerometer2_z\"\nkind = \"dead\"\nstart_s = 0.0\nduration_s = inf",
        "channel = \"accelerometer1_x\"\nkind = \"stuck\"\nstart_s = 2.0\nduration_s = 1.0",
        "channel = \"accelerometer1_x\"\nkind = \"drift\"\nstart_s = 2.0\nduration_s = 1.0\nrate_v_per_s = -0.1",
        "channel = \"timing\"\nkind = \"gap\"\nstart_s = 2.0\nduration_s = 0.008",
    ] {
        let s = with_fault(table).unwrap_or_else(|e| panic!("{table}: {e}"));
        assert_eq!(s.fault.len(), 1);
    }
}

#[test]
fn print_default_documents_every_fault_key_commented_out() {
    let block: Vec<&str> = DEFAULT_SCENARIO_TOML
        .lines()
        .skip_while(|l| !l.starts_with("# [[fault]]"))
        .collect();
    assert!(
        !block.is_empty(),
        "the default scenario shows a commented [[fault]] table"
    );
    assert!(block.iter().all(|l| l.starts_with('#')), "commented out");
    let text = block.join("\n");
    for key in [
        "channel",
        "kind",
        "start_s",
        "duration_s",
        "value_v",
        "value_n",
        "level_n",
        "level_v",
        "rate_v_per_s",
    ] {
        assert!(text.contains(&format!("# {key} = ")), "{key}");
    }
    for kind in ["dead", "stuck", "spike", "saturated", "drift", "gap"] {
        assert!(text.contains(kind), "{kind}");
    }
    assert!(Scenario::paper_default().fault.is_empty());
}
