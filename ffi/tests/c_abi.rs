//! The C ABI from C: `replay.c` and `errors.c`, compiled here with the system C compiler (`cc`, or
//! `$CC`) against the static library and `include/forcefuse.h`, run on logs simulated by the
//! `forcefuse` command line; the replay matches `forcefuse observe` to 1e-12 N.
//!
//! The static library and the `forcefuse` binary are the ones of this build (`cargo test
//! --release` at the workspace root builds both).

use std::path::{Path, PathBuf};
use std::process::Command;

use forcefuse::calibration::Calibration;
use forcefuse::log::read_log;
use forcefuse::observer::log_row;
use forcefuse_c::{FF_STATUS_DEFINED, FF_STATUS_TRANSIENT_ANY, ff_error, ff_input, ff_output};

/// The workspace root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The build's profile directory (`target/release` or `target/debug`): this test runs from
/// its `deps/`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test's path");
    exe.parent()
        .and_then(Path::parent)
        .expect("the test runs from target/<profile>/deps")
        .to_path_buf()
}

fn calibration() -> PathBuf {
    root().join("examples/data/calibration.toml")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c_abi");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Compiles `ffi/tests/<source>` against the static library into an executable of its own for
/// `user` (the calling test): tests run in parallel, and one test's compiler must never rewrite
/// the executable another test is running ("Text file busy").
fn compile_c(source: &str, user: &str) -> PathBuf {
    // Cargo leaves the library built for the tests in deps/ (`cargo build` copies it up).
    let lib = profile_dir().join("deps/libforcefuse_c.a");
    assert!(
        lib.exists(),
        "{} is missing: cargo builds it with the test (crate-type staticlib)",
        lib.display()
    );
    let exe = scratch(&format!("{}_{user}", source.trim_end_matches(".c")));
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let out = Command::new(&cc)
        .args([
            "-std=c11",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
        ])
        .arg("-I")
        .arg(root().join("include"))
        .arg(root().join("ffi/tests").join(source))
        .arg(&lib)
        // What the Rust standard library needs from the C library (rustc --print
        // native-static-libs).
        .args([
            "-lgcc_s",
            "-lutil",
            "-lrt",
            "-lpthread",
            "-lm",
            "-ldl",
            "-lc",
        ])
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}`: {e}"));
    assert!(
        out.status.success(),
        "`{cc}` failed on {source}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    exe
}

/// The `forcefuse` command line of this build.
fn forcefuse(args: &[&std::ffi::OsStr]) {
    let bin = profile_dir().join("forcefuse");
    assert!(
        bin.exists(),
        "{} is missing: run `cargo test --release` at the workspace root (it builds the binary) \
         or `cargo build --release` first",
        bin.display()
    );
    let out = Command::new(&bin).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "forcefuse {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A CSV's header and rows of numbers (the first `width` columns).
fn read_csv(text: &str, width: usize) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("a header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .take(width)
                .map(|v| {
                    v.parse::<f64>()
                        .unwrap_or_else(|_| panic!("not a number: {v}"))
                })
                .collect()
        })
        .collect();
    (header, rows)
}

fn replay_matches_observe(axis: &str) {
    let log = scratch(&format!("exp_{axis}.csv"));
    let estimates = scratch(&format!("est_{axis}.csv"));
    let cal = calibration();
    forcefuse(&[
        "simulate".as_ref(),
        "--program".as_ref(),
        "experiment".as_ref(),
        "--axis".as_ref(),
        axis.as_ref(),
        "--calibration".as_ref(),
        cal.as_os_str(),
        "--force".as_ref(),
        "-o".as_ref(),
        log.as_os_str(),
    ]);
    forcefuse(&[
        "observe".as_ref(),
        "--calibration".as_ref(),
        cal.as_os_str(),
        log.as_os_str(),
        "--force".as_ref(),
        "-o".as_ref(),
        estimates.as_os_str(),
    ]);

    let replay = compile_c("replay.c", axis);
    let out = Command::new(&replay).arg(&cal).arg(&log).output().unwrap();
    assert!(
        out.status.success(),
        "replay failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (c_header, c_rows) = read_csv(&String::from_utf8(out.stdout).unwrap(), 5);
    assert_eq!(c_header, ["t", "fx_hat", "fy_hat", "fz_hat", "status"]);
    let (cli_header, cli_rows) = read_csv(&std::fs::read_to_string(&estimates).unwrap(), 4);
    assert_eq!(cli_header[..4], ["t", "fx_hat", "fy_hat", "fz_hat"]);
    assert_eq!(c_rows.len(), cli_rows.len(), "row counts");
    assert!(
        c_rows.len() > 1000,
        "a whole experiment: {} rows",
        c_rows.len()
    );

    let mut worst = 0.0_f64;
    for (k, (c, cli)) in c_rows.iter().zip(&cli_rows).enumerate() {
        assert_eq!(c[0], cli[0], "t of row {k}");
        for i in 1..4 {
            worst = worst.max((c[i] - cli[i]).abs());
        }
    }
    eprintln!(
        "{axis}: C replay vs forcefuse observe over {} rows: max |difference| = {worst:e} N",
        c_rows.len()
    );
    assert!(worst <= 1e-12, "{axis}: C replay differs by {worst:e} N");
    // The estimate is not trivially zero: the contact phases press tens of newtons.
    let peak = cli_rows
        .iter()
        .map(|r| r[1].abs().max(r[2].abs()).max(r[3].abs()))
        .fold(0.0, f64::max);
    assert!(peak > 10.0, "peak estimate {peak} N");

    // The status flags are the Rust observer's, row by row.
    let calibration = Calibration::load(&cal).unwrap();
    let mut observer = calibration.observer().unwrap();
    let (log, _) = read_log(&log).unwrap();
    let mut volts = vec![nalgebra::Vector3::zeros(); log.accelerometer_count()];
    let mut transient_rows = 0;
    for (k, c) in c_rows.iter().enumerate() {
        let input = log_row(&log, k, &mut volts);
        let rust = observer.step_output(&input).unwrap().status.bits();
        let transient = rust & FF_STATUS_TRANSIENT_ANY != 0;
        let status = c[4] as u32;
        assert_eq!(status & !FF_STATUS_DEFINED, 0, "reserved bits at row {k}");
        assert_eq!(status, rust, "status at row {k}");
        transient_rows += usize::from(transient);
    }
    assert!(
        transient_rows > 0 && transient_rows < c_rows.len() / 2,
        "the impact, and only it, is a transient: {transient_rows} of {} rows",
        c_rows.len()
    );
}

#[test]
fn c_replay_of_an_experiment_along_x_matches_forcefuse_observe() {
    replay_matches_observe("x");
}

#[test]
fn c_replay_of_an_oblique_experiment_matches_forcefuse_observe() {
    replay_matches_observe("oblique");
}

#[test]
fn c_program_gets_error_codes_and_messages_and_the_layouts_agree() {
    let exe = compile_c("errors.c", "errors");
    let out = Command::new(&exe).arg(calibration()).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert!(
        out.status.success(),
        "errors.c failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains(" passed, 0 failed"), "{stdout}");

    use std::mem::{offset_of, size_of};
    let layout = |name: &str| -> Vec<usize> {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("layout {name} ")))
            .unwrap_or_else(|| panic!("no layout line for {name}"));
        line.split(' ')
            .skip(2)
            .map(|v| v.parse().unwrap())
            .collect()
    };
    assert_eq!(
        layout("ff_error"),
        [
            size_of::<ff_error>(),
            offset_of!(ff_error, code),
            offset_of!(ff_error, message)
        ]
    );
    assert_eq!(
        layout("ff_input"),
        [
            size_of::<ff_input>(),
            offset_of!(ff_input, t),
            offset_of!(ff_input, position),
            offset_of!(ff_input, orientation_wxyz),
            offset_of!(ff_input, force),
            offset_of!(ff_input, accelerometer_count),
            offset_of!(ff_input, accelerometers),
        ]
    );
    assert_eq!(
        layout("ff_output"),
        [
            size_of::<ff_output>(),
            offset_of!(ff_output, force_tool),
            offset_of!(ff_output, force_world),
            offset_of!(ff_output, trust),
            offset_of!(ff_output, status),
        ]
    );
}

#[test]
fn header_compiles_as_cpp() {
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".to_string());
    let source = scratch("header_check.cpp");
    std::fs::write(
        &source,
        "#include \"forcefuse.h\"\n\
         static_assert(FF_OK == 0, \"FF_OK is 0\");\n\
         int main() { ff_error e; return ff_observer_new_from_file(nullptr, &e) ? 1 : 0; }\n",
    )
    .unwrap();
    let out = Command::new(&cxx)
        .args(["-std=c++17", "-Wall", "-Wextra", "-Werror", "-fsyntax-only"])
        .arg("-I")
        .arg(root().join("include"))
        .arg(&source)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C++ compiler `{cxx}`: {e}"));
    assert!(
        out.status.success(),
        "include/forcefuse.h does not compile as C++:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
