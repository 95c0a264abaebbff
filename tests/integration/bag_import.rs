//! `forcefuse import`: the ROS 2 bag fixtures of `tests/fixtures/bags` (written by the
//! third-party `rosbags` writer, `tools/make_bags.py`) against the simulated calibration log they
//! were made from; malformed bags, missing topics and wrong types.
//!
//! The resampling error bound checked here (derived in `docs/ros2.md`): each fixture topic
//! samples the source's piecewise-linear interpolant at its own stamps, and the import
//! interpolates linearly between the two messages around a log sample `t_k`, an interval of
//! `Δ ≤ Δ_max = 1/rate + 6σ_jitter`. The error at `t_k` is the chord's distance from the broken
//! line: at most `Δ_max/(4h)·|x_{k+1} − 2x_k + x_{k−1}|`, plus `(Δ_max − h)⁺/h` times the second
//! differences at `k ± 1` when the interval is longer than a sample period.

use std::path::{Path, PathBuf};

use forcefuse::bag::{BagMap, Imported, import_bag};
use forcefuse::calibration::{Calibration, CalibrationSettings, calibrate};
use forcefuse::log::{Log, read_log_from};
use nalgebra::{UnitQuaternion, Vector3};

/// A signal to compare: column prefix, imported, source, map key, fixture key.
type SignalCheck<'a> = (
    &'a str,
    &'a [Vector3<f64>],
    &'a [Vector3<f64>],
    &'a str,
    &'a str,
);

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bags")
}

/// `fixture.toml`, as the script wrote it.
struct Fixture {
    epoch_ns: i64,
    imu_offset_v: f64,
    imu_v_per_mps2: f64,
    /// Per bag, per key (`wrench`, `pose`, `reference`, `acc1`, `acc2`): the longest interval
    /// between consecutive stamps, s.
    max_interval_s: std::collections::HashMap<(String, String), f64>,
    /// One count of each signal as the topics carry it (`force_n`, `volt`, …).
    resolution: toml::Table,
}

impl Fixture {
    /// One count of `name`; `exact` (the commanded pose, not rounded) is 0.
    fn lsb(&self, name: &str) -> f64 {
        if name == "exact" {
            return 0.0;
        }
        self.resolution[name].as_float().unwrap()
    }
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(fixtures().join("fixture.toml")).unwrap();
    let v: toml::Table = text.parse().unwrap();
    let mut max_interval_s = std::collections::HashMap::new();
    for bag in ["calibration_mcap", "calibration_sqlite3"] {
        for (key, t) in v[bag].as_table().unwrap() {
            let rate = t["rate_hz"].as_float().unwrap();
            let jitter = t["jitter_std_s"].as_float().unwrap();
            max_interval_s.insert((bag.to_string(), key.clone()), 1.0 / rate + 6.0 * jitter);
        }
    }
    Fixture {
        epoch_ns: v["epoch_ns"].as_integer().unwrap(),
        imu_offset_v: v["imu_offset_v"].as_float().unwrap(),
        imu_v_per_mps2: v["imu_v_per_mps2"].as_float().unwrap(),
        max_interval_s,
        resolution: v["resolution"].as_table().unwrap().clone(),
    }
}

/// The source log (measured columns), decompressed.
fn source() -> Log {
    let file = std::fs::File::open(fixtures().join("calibration_source.csv.zst")).unwrap();
    let text = zstd::decode_all(file).unwrap();
    read_log_from(text.as_slice()).unwrap().0
}

fn map() -> BagMap {
    BagMap::load(&fixtures().join("map.toml")).unwrap()
}

fn import(path: &Path) -> Imported {
    import_bag(path, &map()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Checks one signal: `imported[k]` against `source[k0 + k]` within the bound (plus half a
/// count `lsb` of the topic's rounding); returns the largest error and the largest ratio
/// error / bound.
fn check_signal(
    what: &str,
    imported: &[f64],
    source: &[f64],
    k0: usize,
    (max_interval_s, lsb): (f64, f64),
    h: f64,
) -> (f64, f64) {
    let (mut worst, mut worst_ratio) = (0.0f64, 0.0f64);
    let d2 = |k: usize| -> f64 {
        if k == 0 || k + 1 >= source.len() {
            // At the ends, the source's first or last slope change is unknown: bound by
            // the largest step around it.
            return 2.0
                * source[k.saturating_sub(1)..(k + 2).min(source.len())]
                    .windows(2)
                    .map(|w| (w[1] - w[0]).abs())
                    .fold(0.0, f64::max);
        }
        (source[k + 1] - 2.0 * source[k] + source[k - 1]).abs()
    };
    let centre = max_interval_s / (4.0 * h);
    let side = (max_interval_s - h).max(0.0) / h;
    for (i, &v) in imported.iter().enumerate() {
        let k = k0 + i;
        let x = source[k];
        let mut bound = centre * d2(k) + 0.5 * lsb + 1e-12 * (1.0 + x.abs());
        if side > 0.0 {
            bound += side * (d2(k.saturating_sub(1)) + d2((k + 1).min(source.len() - 1)));
        }
        let e = (v - x).abs();
        assert!(
            e <= bound,
            "{what}, source row {}: imported {v}, source {x}, error {e:e} above the bound {bound:e}",
            k + 1
        );
        worst = worst.max(e);
        if bound > lsb {
            worst_ratio = worst_ratio.max(e / bound);
        }
    }
    (worst, worst_ratio)
}

/// Rotation vector of `a⁻¹ b`, accurate for tiny rotations (an `acos` of the scalar part
/// would lose everything below ~1e-8 rad).
fn rotvec(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> Vector3<f64> {
    let d = (a.inverse() * b).into_inner();
    let (w, v) = if d.w < 0.0 {
        (-d.w, -d.imag())
    } else {
        (d.w, d.imag())
    };
    let n = v.norm();
    if n == 0.0 {
        return Vector3::zeros();
    }
    v * (2.0 * n.atan2(w) / n)
}

/// Checks orientations: the angle between imported and source within the rotation analogue
/// of the bound (the rotation vectors per sample in place of the values), plus the
/// second-order term of non-commuting rotations `|ω_k|·|ω_{k+1}|`, plus the rounding of the
/// components to `lsb` (at most `2·lsb` of angle).
fn check_orientation(
    what: &str,
    imported: &[UnitQuaternion<f64>],
    source: &[UnitQuaternion<f64>],
    k0: usize,
    (max_interval_s, lsb): (f64, f64),
    h: f64,
) -> f64 {
    let n = source.len();
    let w = |k: usize| -> Vector3<f64> {
        if k == 0 || k >= n {
            Vector3::zeros()
        } else {
            rotvec(&source[k - 1], &source[k])
        }
    };
    let d2 = |k: usize| {
        (w(k + 1) - w(k)).norm()
            + if k == 0 || k + 1 >= n {
                w(k).norm() + w(k + 1).norm()
            } else {
                0.0
            }
    };
    let centre = max_interval_s / (4.0 * h);
    let side = (max_interval_s - h).max(0.0) / h;
    let mut worst = 0.0f64;
    for (i, q) in imported.iter().enumerate() {
        let k = k0 + i;
        let mut bound = centre * d2(k) + w(k).norm() * w(k + 1).norm() + 2.0 * lsb + 1e-12;
        if side > 0.0 {
            bound += side * (d2(k.saturating_sub(1)) + d2(k + 1));
        }
        let e = rotvec(&source[k], q).norm();
        assert!(
            e <= bound,
            "{what}, source row {}: {e:e} rad from the source, above the bound {bound:e}",
            k + 1
        );
        worst = worst.max(e);
    }
    worst
}

fn column(v: &[Vector3<f64>], i: usize) -> Vec<f64> {
    v.iter().map(|x| x[i]).collect()
}

/// Compares an imported bag with the source, signal by signal, within the bound; prints the
/// largest errors.
fn check_against_source(bag: &str, imported: &Imported, source: &Log, fx: &Fixture) {
    let log = &imported.log;
    let h = 0.004;
    let offset_ns = imported.start_epoch_ns - fx.epoch_ns;
    assert_eq!(
        offset_ns % 4_000_000,
        0,
        "the grid falls on the source's samples"
    );
    let k0 = usize::try_from(offset_ns / 4_000_000).unwrap();
    assert!(
        k0 < 5,
        "the log starts within a few samples of the source: {k0}"
    );
    assert!(
        log.len() + k0 + 5 > source.len() && log.len() + k0 <= source.len(),
        "{} imported samples from row {k0} of {}",
        log.len(),
        source.len()
    );
    for (i, &t) in log.t.iter().enumerate() {
        assert!((t - i as f64 * h).abs() < 1e-12, "t at row {}", i + 1);
    }
    let interval = |key: &str| fx.max_interval_s[&(bag.to_string(), key.to_string())];
    let mut report = Vec::new();
    for axis in 0..3 {
        let name = ["x", "y", "z"][axis];
        let checks: [SignalCheck<'_>; 4] = [
            ("f", &log.force, &source.force, "wrench", "force_n"),
            ("p_", &log.position, &source.position, "pose", "position_m"),
            (
                "pref_",
                &log.position_ref,
                &source.position_ref,
                "reference",
                "exact",
            ),
            (
                "acc1_",
                &log.accelerometers[0],
                &source.accelerometers[0],
                "acc1",
                "volt",
            ),
        ];
        for (label, imp, src, key, unit) in checks {
            let (e, r) = check_signal(
                &format!("{bag} {label}{name}"),
                &column(imp, axis),
                &column(src, axis),
                k0,
                (interval(key), fx.lsb(unit)),
                h,
            );
            report.push(format!(
                "{label}{name} {e:.2e} ({:.0} % of the bound)",
                r * 100.0
            ));
        }
        // The IMU's m/s² back to the source's volts.
        let volts: Vec<f64> = log.accelerometers[1]
            .iter()
            .map(|a| a[axis] * fx.imu_v_per_mps2 + fx.imu_offset_v)
            .collect();
        let (e, r) = check_signal(
            &format!("{bag} acc2_{name} (Imu)"),
            &volts,
            &column(&source.accelerometers[1], axis),
            k0,
            (interval("acc2"), fx.lsb("imu_mps2") * fx.imu_v_per_mps2),
            h,
        );
        report.push(format!("acc2_{name} {e:.2e} V ({:.0} %)", r * 100.0));
    }
    let e = check_orientation(
        &format!("{bag} q"),
        &log.orientation,
        &source.orientation,
        k0,
        (interval("pose"), fx.lsb("quaternion")),
        h,
    );
    report.push(format!("q {e:.2e} rad"));
    let e = check_orientation(
        &format!("{bag} qref"),
        log.orientation_ref.as_ref().unwrap(),
        source.orientation_ref.as_ref().unwrap(),
        k0,
        (interval("reference"), 0.0),
        h,
    );
    report.push(format!("qref {e:.2e} rad"));
    // The phase: the same at every sample.
    let phase = |l: &Log, k: usize| l.phase_names[l.phase.as_ref().unwrap()[k] as usize].clone();
    for i in 0..log.len() {
        assert_eq!(
            phase(log, i),
            phase(source, k0 + i),
            "{bag} phase at row {}",
            i + 1
        );
    }
    eprintln!("{bag}: largest errors {}", report.join(", "));
}

#[test]
fn imported_signals_equal_the_source_within_the_resampling_bound() {
    let fx = fixture();
    let source = source();
    for (bag, path) in [
        ("calibration_mcap", fixtures().join("calibration_mcap")),
        (
            "calibration_sqlite3",
            fixtures().join("calibration_sqlite3"),
        ),
    ] {
        let imported = import(&path);
        eprint!("{}", imported.report);
        check_against_source(bag, &imported, &source, &fx);
    }
}

#[test]
fn the_storage_file_alone_and_the_metadata_file_import_as_the_directory() {
    let dir = fixtures().join("calibration_mcap");
    let from_dir = import(&dir);
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    assert_eq!(import(&file).log, from_dir.log);
    assert_eq!(import(&dir.join("metadata.yaml")).log, from_dir.log);
    // The sqlite3 fixture is file-compressed (.db3.zstd): decompressed, the plain .db3 reads
    // to the same log, alone or in a directory without metadata.yaml.
    let dir = fixtures().join("calibration_sqlite3");
    let from_dir = import(&dir);
    let compressed = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".db3.zstd"))
        .unwrap();
    let tmp = scratch("plain_db3");
    let plain = tmp.join("bag.db3");
    std::fs::write(
        &plain,
        zstd::decode_all(std::fs::File::open(&compressed).unwrap()).unwrap(),
    )
    .unwrap();
    assert_eq!(import(&plain).log, from_dir.log);
    assert_eq!(import(&tmp).log, from_dir.log);
    assert_eq!(import(&compressed).log, from_dir.log);
}

/// A fresh scratch directory under the target directory.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bag_import_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// How far a number fitted over holds may move under the resampling, in the source's standard
/// errors: the resampling error is a second difference, which a hold's mean or a fit over the
/// contact holds telescopes away (measured ≤ 0.07).
const AVERAGED_BAR_SE: f64 = 0.25;

/// How far an accelerometer's number may move, in the source's standard errors. Where its topic
/// runs at or below the log's rate the interpolation replaces each sample by a weighted mean of
/// two, so the resampled noise differs from the source's by up to `0.67σ` a sample
/// (`docs/ros2.md`): a number fitted on those samples (steps, sweeps) then differs by a normal
/// error of up to 0.67 of its standard error, and 3 of those is 2.0.
const ACCELEROMETER_BAR_SE: f64 = 2.0;

/// `(name, on the bag, on the source, the source's standard error, the bar in standard errors)`
/// of every calibrated number.
fn calibration_numbers(bag: &Calibration, src: &Calibration) -> Vec<(String, f64, f64, f64, f64)> {
    let mut out = vec![(
        "mass_kg".to_string(),
        bag.mass_kg,
        src.mass_kg,
        src.mass_std_kg,
        AVERAGED_BAR_SE,
    )];
    for i in 0..3 {
        out.push((
            format!("force_bias_n[{i}]"),
            bag.force_bias_n[i],
            src.force_bias_n[i],
            src.force_bias_std_n[i],
            AVERAGED_BAR_SE,
        ));
    }
    for (j, (a, b)) in bag.accelerometer.iter().zip(&src.accelerometer).enumerate() {
        for i in 0..3 {
            out.push((
                format!("accelerometer[{}].sensitivity[{i}]", j + 1),
                a.sensitivity_v_per_mps2[i],
                b.sensitivity_v_per_mps2[i],
                b.sensitivity_std_v_per_mps2[i],
                ACCELEROMETER_BAR_SE,
            ));
            out.push((
                format!("accelerometer[{}].offset[{i}]", j + 1),
                a.offset_v[i],
                b.offset_v[i],
                b.offset_std_v[i],
                ACCELEROMETER_BAR_SE,
            ));
            out.push((
                format!("accelerometer[{}].mounting_rpy_rad[{i}]", j + 1),
                a.mounting_rpy_rad[i],
                b.mounting_rpy_rad[i],
                b.mounting_std_rad[i],
                ACCELEROMETER_BAR_SE,
            ));
        }
    }
    for ((axis, a), (_, b)) in bag.axis.iter().zip(src.axis.iter()) {
        if let (Some(ka), Some(kb), Some(sk)) = (
            a.servo_stiffness_n_per_m,
            b.servo_stiffness_n_per_m,
            b.servo_stiffness_std_n_per_m,
        ) {
            out.push((format!("stiffness_{axis}"), ka, kb, sk, AVERAGED_BAR_SE));
        }
    }
    out
}

#[test]
fn calibrating_an_imported_bag_gives_the_source_calibration_within_its_standard_errors() {
    let fx = fixture();
    let source = source();
    let settings = CalibrationSettings::default();
    let (from_source, _) = calibrate(&source, &settings).unwrap();
    for bag in ["calibration_mcap", "calibration_sqlite3"] {
        let mut imported = import(&fixtures().join(bag));
        // The IMU (acc2) is in m/s²: its calibration is in V per m/s² of that unit; the
        // source's is of volts. Convert the bag's result back to volts to compare.
        let (mut cal, _) = calibrate(&imported.log, &settings).unwrap();
        let a = &mut cal.accelerometer[1];
        for i in 0..3 {
            a.sensitivity_v_per_mps2[i] *= fx.imu_v_per_mps2;
            a.offset_v[i] = a.offset_v[i] * fx.imu_v_per_mps2 + fx.imu_offset_v;
        }
        let numbers = calibration_numbers(&cal, &from_source);
        assert!(numbers.len() >= 1 + 3 + 18 + 3, "{numbers:?}");
        let mut worst = (String::new(), 0.0f64);
        for (name, b, s, se, bar) in &numbers {
            let ratio = (b - s).abs() / se;
            eprintln!(
                "{bag} {name}: bag {b}, source {s}, difference {:.3} standard errors",
                ratio
            );
            assert!(
                ratio <= *bar,
                "{bag}: {name} is {b} from the bag, {s} from the source: {ratio:.2} of the \
                 source's standard error {se} (bar {bar})"
            );
            if ratio > worst.1 {
                worst = (name.clone(), ratio);
            }
        }
        eprintln!(
            "{bag}: largest difference {:.3} standard errors ({})",
            worst.1, worst.0
        );
        imported.log = Log::default();
    }
}

// ---- errors ---------------------------------------------------------------------------

fn import_err(path: &Path, map: &BagMap) -> String {
    match import_bag(path, map) {
        Ok(_) => panic!("{} imported", path.display()),
        Err(e) => e.to_string(),
    }
}

fn mcap_file() -> PathBuf {
    let dir = fixtures().join("calibration_mcap");
    std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap()
}

#[test]
fn a_missing_topic_is_named_with_the_topics_the_bag_has() {
    let mut m = map();
    m.accelerometer[1].topic = "/accel2".to_string();
    let e = import_err(&fixtures().join("calibration_mcap"), &m);
    assert!(
        e.contains("/accel2") && e.contains("accelerometer[2]"),
        "{e}"
    );
    assert!(e.contains("/imu (sensor_msgs/msg/Imu)"), "{e}");
}

#[test]
fn a_topic_of_the_wrong_type_is_named() {
    let mut m = map();
    m.wrench.topic = "/tool_pose".to_string();
    m.pose.topic = "/ft_sensor/wrench".to_string();
    let e = import_err(&fixtures().join("calibration_sqlite3"), &m);
    assert!(
        e.contains("topic /tool_pose (wrench in the map) has type geometry_msgs/msg/PoseStamped")
            && e.contains("WrenchStamped"),
        "{e}"
    );
    let mut m = map();
    m.phase.as_mut().unwrap().topic = "/accel1".to_string();
    m.accelerometer[0].topic = "/forcefuse/phase".to_string();
    let e = import_err(&mcap_file(), &m);
    assert!(
        e.contains("/forcefuse/phase") && e.contains("std_msgs/msg/String"),
        "{e}"
    );
}

#[test]
fn malformed_bags_are_clear_errors() {
    let dir = scratch("malformed");
    let m = map();
    // Not a bag at all.
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"this is not a bag").unwrap();
    let e = import_err(&junk, &m);
    assert!(
        e.contains("junk.mcap") && e.contains("neither an MCAP file"),
        "{e}"
    );
    // An MCAP file cut in the middle: the records after the cut do not parse.
    let bytes = std::fs::read(mcap_file()).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = import_err(&cut, &m);
    assert!(e.contains("cut.mcap") && e.contains("MCAP"), "{e}");
    // A sqlite3 database that is not a rosbag2.
    let db = dir.join("other.db3");
    {
        let c = rusqlite::Connection::open(&db).unwrap();
        c.execute_batch("CREATE TABLE t(x INTEGER); INSERT INTO t VALUES (1);")
            .unwrap();
    }
    let e = import_err(&db, &m);
    assert!(
        e.contains("other.db3") && e.contains("not a readable rosbag2 sqlite3"),
        "{e}"
    );
    // A metadata.yaml naming a file that is not there.
    let bagdir = dir.join("bag");
    std::fs::create_dir_all(&bagdir).unwrap();
    std::fs::write(
        bagdir.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths:\n  - \
         gone_0.mcap\n",
    )
    .unwrap();
    let e = import_err(&bagdir, &m);
    assert!(e.contains("gone_0.mcap"), "{e}");
    // A path that does not exist.
    let e = import_err(&dir.join("nothing"), &m);
    assert!(e.contains("nothing") && e.contains("no such file"), "{e}");
}

/// A copy of the plain sqlite3 fixture, changed by `sql`.
fn edited_db3(name: &str, sql: &str) -> PathBuf {
    let dir = fixtures().join("calibration_sqlite3");
    let compressed = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".db3.zstd"))
        .unwrap();
    let out = scratch(name).join("bag.db3");
    std::fs::write(
        &out,
        zstd::decode_all(std::fs::File::open(&compressed).unwrap()).unwrap(),
    )
    .unwrap();
    let c = rusqlite::Connection::open(&out).unwrap();
    c.execute_batch(sql).unwrap();
    out
}

#[test]
fn a_corrupt_message_is_named_by_topic_and_number() {
    // The 100th wrench message cut to 10 bytes.
    let db = edited_db3(
        "corrupt",
        "UPDATE messages SET data = substr(data, 1, 10) WHERE id = (SELECT m.id FROM messages m \
         JOIN topics t ON t.id = m.topic_id WHERE t.name = '/ft_sensor/wrench' ORDER BY \
         m.timestamp LIMIT 1 OFFSET 99);",
    );
    let e = import_err(&db, &map());
    assert!(e.contains("topic /ft_sensor/wrench, message 100"), "{e}");
    // An accelerometer array of 2 values: it decodes as a Float64MultiArray, but it is not 3
    // volts. Little endian: one dimension ("xyz", 3, 3), data_offset 0, then 2 doubles after
    // 4 bytes of padding (the doubles align to 8 from the end of the encapsulation header).
    let mut data: Vec<u8> = vec![0, 1, 0, 0];
    for v in [1u32, 4] {
        data.extend_from_slice(&v.to_le_bytes());
    }
    data.extend_from_slice(b"xyz\0");
    for v in [3u32, 3, 0, 2, 0] {
        data.extend_from_slice(&v.to_le_bytes());
    }
    for v in [1.0f64, 2.0] {
        data.extend_from_slice(&v.to_le_bytes());
    }
    let db = edited_db3("two_values", "");
    rusqlite::Connection::open(&db)
        .unwrap()
        .execute(
            "UPDATE messages SET data = ?1 WHERE id = (SELECT m.id FROM messages m JOIN topics t \
             ON t.id = m.topic_id WHERE t.name = '/accel1' ORDER BY m.timestamp LIMIT 1 OFFSET \
             4)",
            [data],
        )
        .unwrap();
    let e = import_err(&db, &map());
    assert!(
        e.contains("topic /accel1, message 5") && e.contains("2 values"),
        "{e}"
    );
}

#[test]
fn a_gap_past_the_limit_is_an_error_naming_the_topic_and_a_smaller_one_is_reported() {
    // 20 ms without a pose (5 sample periods) in the middle of the log.
    let db = edited_db3(
        "gap",
        "DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = \
         '/tool_pose') AND timestamp BETWEEN 1765000010000000000 AND 1765000010020000000;",
    );
    let e = import_err(&db, &map());
    assert!(
        e.contains("topic /tool_pose (pose)") && e.contains("more than 3.5 sample periods"),
        "{e}"
    );
    // 8 ms (two periods) is interpolated across and reported.
    let db = edited_db3(
        "small_gap",
        "DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = \
         '/tool_pose') AND timestamp BETWEEN 1765000010000000000 AND 1765000010007000000;",
    );
    let imported = import(&db);
    let pose = imported
        .report
        .topics
        .iter()
        .find(|t| t.key == "pose")
        .unwrap();
    assert!(pose.gaps >= 1, "{pose:?}");
    assert!(
        imported
            .report
            .warnings()
            .iter()
            .any(|w| w.contains("/tool_pose") && w.contains("gap")),
        "{:?}",
        imported.report.warnings()
    );
}

#[test]
fn a_topic_slower_than_the_limit_is_an_error_and_rate_mismatches_are_reported() {
    // Keep one reference message in four: 62.5 Hz, a 16 ms period, above a 4 ms log's limit
    // of 3.5 periods.
    let db = edited_db3(
        "slow",
        "DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = \
         '/tool_pose_reference') AND id IN (SELECT id FROM (SELECT id, ROW_NUMBER() OVER \
         (ORDER BY timestamp) AS n FROM messages WHERE topic_id = (SELECT id FROM topics WHERE \
         name = '/tool_pose_reference')) WHERE n % 4 != 0);",
    );
    let e = import_err(&db, &map());
    assert!(e.contains("/tool_pose_reference (reference)"), "{e}");
    // The fixture's own rates: the 1 kHz accelerometer is reported as decimated.
    let imported = import(&fixtures().join("calibration_sqlite3"));
    let w = imported.report.warnings();
    assert!(
        w.iter()
            .any(|w| w.contains("/accel1") && w.contains("decimated")),
        "{w:?}"
    );
}

#[test]
fn topics_that_do_not_overlap_are_an_error() {
    // The wrench only in the first second, the pose only after it.
    let db = edited_db3(
        "disjoint",
        "DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = \
         '/ft_sensor/wrench') AND timestamp > 1765000001000000000; DELETE FROM messages WHERE \
         topic_id = (SELECT id FROM topics WHERE name = '/tool_pose') AND timestamp < \
         1765000001500000000;",
    );
    let e = import_err(&db, &map());
    assert!(
        e.contains("no common span") && e.contains("/ft_sensor/wrench"),
        "{e}"
    );
}

#[test]
fn a_topic_without_messages_is_named() {
    let db = edited_db3(
        "empty",
        "DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = '/imu');",
    );
    let e = import_err(&db, &map());
    assert!(e.contains("/imu") && e.contains("no message"), "{e}");
}

#[test]
fn the_import_command_writes_a_log_and_reports_the_topics() {
    let dir = scratch("cli");
    let out = dir.join("imported.csv");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .arg("import")
        .arg(fixtures().join("calibration_mcap"))
        .arg("--map")
        .arg(fixtures().join("map.toml"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("/ft_sensor/wrench") && stderr.contains("samples at 0.004 s"),
        "{stderr}"
    );
    let (log, truth) = forcefuse::log::read_log(&out).unwrap();
    assert!(truth.is_none());
    assert_eq!(log, import(&fixtures().join("calibration_mcap")).log);
    // A wrong type through the command: the message names the topic; nothing is written.
    let bad_map = dir.join("map.toml");
    let text = std::fs::read_to_string(fixtures().join("map.toml"))
        .unwrap()
        .replace("\"/imu\"", "\"/forcefuse/phase\"")
        .replace("[phase]\ntopic = \"/forcefuse/phase\"\n", "");
    std::fs::write(&bad_map, text).unwrap();
    let out2 = dir.join("bad.csv");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .arg("import")
        .arg(fixtures().join("calibration_mcap"))
        .arg("--map")
        .arg(&bad_map)
        .arg("-o")
        .arg(&out2)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains(
            "topic /forcefuse/phase (accelerometer[2] in the map) has type std_msgs/msg/String"
        ),
        "{stderr}"
    );
    assert!(!out2.exists());
}
