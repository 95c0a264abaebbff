//! Running the `forcefuse` binary from the integration tests, and their scratch directories.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the binary with `args` and waits for it.
pub fn forcefuse(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .args(args)
        .output()
        .expect("run forcefuse")
}

/// Its standard error as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// A fresh, empty directory `forcefuse-TAG-PID` under the system's temporary directory (call
/// it once per test module, from a `OnceLock`).
pub fn fresh_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forcefuse-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A path as the `&str` an argument list takes.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
