//! Log CSV: exact writer → reader round trip; the reader rejects malformed logs with messages
//! naming what is wrong; the writer does not overwrite unless forced.

use forcefuse::log::{Log, LogError, Truth, read_log, read_log_from, write_log, write_log_to};
use nalgebra::{UnitQuaternion, Vector3};

/// A small log with awkward values: tiny, huge, negative, many digits.
fn sample_log(rows: usize) -> (Log, Truth) {
    let mut log = Log {
        torque: Some(Vec::new()),
        accelerometers: vec![Vec::new(), Vec::new()],
        phase: Some(Vec::new()),
        phase_names: vec!["pose_a".into(), "step_x".into()],
        extra: vec![("fx_hat".into(), Vec::new())],
        ..Log::default()
    };
    let mut truth = Truth {
        contact_force: Vec::new(),
        columns: vec![("true_sfx".into(), Vec::new())],
    };
    for k in 0..rows {
        let x = k as f64;
        log.t.push(x * 0.004);
        log.position_ref
            .push(Vector3::new(0.8 + 1e-7 * x, -1.0 / 3.0, 1e-300));
        log.position
            .push(Vector3::new(0.1 * x, 2.0f64.sqrt(), -7.25e12));
        log.orientation
            .push(UnitQuaternion::from_euler_angles(0.1 * x, -0.2, 0.3 * x));
        log.force.push(Vector3::new(5.0, -3.0 + x / 7.0, -119.375));
        log.torque
            .as_mut()
            .unwrap()
            .push(Vector3::new(0.01, 0.0, -x));
        log.accelerometers[0].push(Vector3::new(2.5, 2.47 + x * 1e-5, 1.5));
        log.accelerometers[1].push(Vector3::new(2.0, std::f64::consts::PI, 0.0));
        log.phase.as_mut().unwrap().push(u16::from(k >= rows / 2));
        log.extra[0].1.push(x.sin());
        truth.contact_force.push(Vector3::new(x.cos(), 0.0, -x));
        truth.columns[0].1.push(9.81 * x);
    }
    (log, truth)
}

fn to_csv(log: &Log, truth: Option<&Truth>) -> String {
    let mut out = Vec::new();
    write_log_to(&mut out, log, truth).unwrap();
    String::from_utf8(out).unwrap()
}

fn read(text: &str) -> Result<(Log, Option<Truth>), LogError> {
    read_log_from(text.as_bytes())
}

fn err(text: &str) -> String {
    read(text).expect_err("must be rejected").to_string()
}

/// Replace one header name.
fn rename(text: &str, from: &str, to: &str) -> String {
    let (header, rest) = text.split_once('\n').unwrap();
    let header: Vec<&str> = header
        .split(',')
        .map(|c| if c == from { to } else { c })
        .collect();
    format!("{}\n{rest}", header.join(","))
}

/// Replace the value of `column` in data row `row` (1-based).
fn set_cell(text: &str, row: usize, column: &str, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let col = lines[0].split(',').position(|c| c == column).unwrap();
    let mut cells: Vec<&str> = lines[row].split(',').collect();
    cells[col] = value;
    lines[row] = cells.join(",");
    lines.join("\n") + "\n"
}

#[test]
fn round_trip_is_exact() {
    let (log, truth) = sample_log(20);
    let text = to_csv(&log, Some(&truth));
    let (back, back_truth) = read(&text).unwrap();
    assert_eq!(back, log);
    assert_eq!(back_truth.as_ref(), Some(&truth));
    // And writing again gives the same bytes.
    assert_eq!(to_csv(&back, back_truth.as_ref()), text);
}

#[test]
fn round_trip_without_optional_columns() {
    let (mut log, _) = sample_log(5);
    log.torque = None;
    log.phase = None;
    log.phase_names.clear();
    log.extra.clear();
    let text = to_csv(&log, None);
    assert!(!text.contains("true_") && !text.contains("phase") && !text.contains(",tx"));
    let (back, truth) = read(&text).unwrap();
    assert_eq!(back, log);
    assert!(truth.is_none());
}

#[test]
fn header_errors_name_the_column() {
    let (log, truth) = sample_log(6);
    let text = to_csv(&log, Some(&truth));
    let e = err(&rename(&text, "qz", "q_z"));
    assert!(
        e.contains("missing column `qz`") && e.contains("`q_z`"),
        "{e}"
    );
    let e = err(&rename(&text, "fy", "fx"));
    assert!(e.contains("duplicate column `fx`"), "{e}");
    let e = err(&rename(&text, "acc2_y", "acc2_w"));
    assert!(e.contains("missing column `acc2_y`"), "{e}");
    // Accelerometers are numbered contiguously from 1.
    let e = err(&rename(
        &rename(&rename(&text, "acc1_x", "acc3_x"), "acc1_y", "acc3_y"),
        "acc1_z",
        "acc3_z",
    ));
    assert!(e.contains("missing column `acc1_x`"), "{e}");
    let e = err(&rename(&text, "acc1_x", "acc01_x"));
    assert!(e.contains("acc01_x"), "{e}");
    let e = err(&rename(&text, "tz", "torque_z"));
    assert!(e.contains("missing column `tz`"), "{e}");
    let e = err(&rename(&text, "true_fy", "true_fq"));
    assert!(e.contains("missing column `true_fy`"), "{e}");
    // Dropping a column entirely.
    let dropped: String = text
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(1);
            c.join(",") + "\n"
        })
        .collect();
    let e = err(&dropped);
    assert!(e.contains("missing column `pref_x`"), "{e}");
}

#[test]
fn value_errors_name_row_and_column() {
    let (log, truth) = sample_log(6);
    let text = to_csv(&log, Some(&truth));
    for bad in ["NaN", "inf", "-inf"] {
        let e = err(&set_cell(&text, 3, "fy", bad));
        assert!(e.contains("data row 3") && e.contains("`fy`"), "{e}");
    }
    let e = err(&set_cell(&text, 2, "acc2_z", "abc"));
    assert!(
        e.contains("data row 2") && e.contains("`acc2_z`") && e.contains("abc"),
        "{e}"
    );
    let e = err(&set_cell(&text, 4, "fx_hat", "nan"));
    assert!(e.contains("data row 4") && e.contains("`fx_hat`"), "{e}");
}

#[test]
fn time_must_increase_without_gaps() {
    let (log, truth) = sample_log(8);
    let text = to_csv(&log, Some(&truth));
    let e = err(&set_cell(&text, 4, "t", "0.008"));
    assert!(
        e.contains("data row 4") && e.contains("does not increase"),
        "{e}"
    );
    let e = err(&set_cell(&text, 4, "t", "0.003"));
    assert!(
        e.contains("data row 4") && e.contains("does not increase"),
        "{e}"
    );
    // Rows 5.. shifted by 0.011 s: a 3.75 h step before row 5, regular after.
    let mut gapped = text.clone();
    for row in 5..=8 {
        let t = format!("{:?}", (row as f64 + 1.0) * 0.004 + 0.003);
        gapped = set_cell(&gapped, row, "t", &t);
    }
    let e = err(&gapped);
    assert!(e.contains("data row 5") && e.contains("gap"), "{e}");
    // A gap of 1.4 h is accepted.
    let mut ok = text.clone();
    for row in 5..=8 {
        let t = format!("{:?}", (row as f64 - 1.0) * 0.004 + 0.0016);
        ok = set_cell(&ok, row, "t", &t);
    }
    read(&ok).unwrap();
}

#[test]
fn quaternion_must_be_unit() {
    let (log, truth) = sample_log(6);
    let text = to_csv(&log, Some(&truth));
    let qw: f64 = text
        .lines()
        .nth(2)
        .unwrap()
        .split(',')
        .nth(7)
        .unwrap()
        .parse()
        .unwrap();
    let e = err(&set_cell(&text, 2, "qw", &format!("{:?}", qw + 1e-4)));
    assert!(e.contains("data row 2") && e.contains("quaternion"), "{e}");
    // Within 1e-6 is accepted.
    read(&set_cell(&text, 2, "qw", &format!("{:?}", qw + 1e-7))).unwrap();
}

#[test]
fn empty_and_ragged_logs_are_rejected() {
    let (log, truth) = sample_log(3);
    let text = to_csv(&log, Some(&truth));
    let header = text.lines().next().unwrap();
    assert!(err(&format!("{header}\n")).contains("no data rows"));
    let short: String = text.lines().take(2).collect::<Vec<_>>().join("\n") + ",1.0\n";
    assert!(err(&short).contains("csv"));
}

#[test]
fn writer_refuses_bad_logs_and_existing_files() {
    let (mut log, truth) = sample_log(4);
    let dir = std::env::temp_dir().join(format!("forcefuse-log-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("log.csv");
    let _ = std::fs::remove_file(&path);
    write_log(&path, &log, Some(&truth), false).unwrap();
    let e = write_log(&path, &log, Some(&truth), false).unwrap_err();
    assert!(matches!(e, LogError::Exists { .. }), "{e}");
    log.t[2] = 0.0;
    // Invalid log: nothing written, the existing file untouched even with force.
    assert!(write_log(&path, &log, Some(&truth), true).is_err());
    let (back, _) = read_log(&path).unwrap();
    assert_eq!(back.t[2], 0.008);
    log.t[2] = 0.008;
    log.force[1].x = f64::NAN;
    let e = write_log(&path, &log, None, true).unwrap_err().to_string();
    assert!(e.contains("data row 2") && e.contains("`fx`"), "{e}");
    log.force[1].x = 1.0;
    write_log(&path, &log, None, true).unwrap();
    let (back, t) = read_log(&path).unwrap();
    assert_eq!(back, log);
    assert!(t.is_none());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn simulated_log_round_trips() {
    use forcefuse::program::{Axis, FreeContact, FreeContactOptions};
    let mut s = forcefuse::scenario::Scenario::paper_default();
    s.tool.com_offset_m = Some([0.0, 0.01, 0.1]);
    let options = FreeContactOptions::new(Axis::X);
    let run =
        forcefuse::sim::simulate(&s, |start, h| FreeContact::new(start, h, &options)).unwrap();
    let text = to_csv(&run.log, Some(&run.truth));
    let (back, truth) = read(&text).unwrap();
    assert_eq!(back, run.log);
    assert_eq!(truth.as_ref(), Some(&run.truth));
    assert_eq!(back.segments().len(), run.log.segments().len());
}
