//! `include/forcefuse.h` is what cbindgen makes of `ffi/src/lib.rs` today (CI checks it).
//! To update it: `FORCEFUSE_UPDATE_HEADER=1 cargo test --release -p forcefuse-ffi --test header`.

use std::path::Path;

#[test]
fn committed_header_is_current() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml"))
        .expect("ffi/cbindgen.toml is readable");
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(crate_dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen parses ffi/src/lib.rs");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let generated = String::from_utf8(generated).expect("the header is UTF-8");

    let header = crate_dir.join("../include/forcefuse.h");
    if std::env::var_os("FORCEFUSE_UPDATE_HEADER").is_some_and(|v| v != "0") {
        std::fs::write(&header, &generated).expect("include/forcefuse.h is writable");
        eprintln!("wrote {}", header.display());
        return;
    }
    let committed = std::fs::read_to_string(&header).unwrap_or_default();
    if committed != generated {
        let first = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(committed.lines().count().min(generated.lines().count()));
        panic!(
            "include/forcefuse.h is not current (first difference at line {}: committed {:?}, \
             generated {:?}). Update it with\n    \
             FORCEFUSE_UPDATE_HEADER=1 cargo test --release -p forcefuse-ffi --test header\n\
             and commit it.",
            first + 1,
            committed.lines().nth(first).unwrap_or("<end of file>"),
            generated.lines().nth(first).unwrap_or("<end of file>"),
        );
    }
    // The API the issue names is in it.
    for name in [
        "ff_observer_new_from_file(const char *calibration_path, ff_error *err)",
        "ff_observer_update(ff_observer *observer, const ff_input *input, ff_output *output)",
        "ff_observer_propagate(ff_observer *observer, const double *reference)",
        "void ff_observer_free(ff_observer *observer)",
        "const char *ff_error_message(const ff_error *err)",
        "char message[FF_ERROR_MESSAGE_LEN];",
        "const double (*accelerometers)[3];",
    ] {
        assert!(generated.contains(name), "the header lacks `{name}`");
    }
}
