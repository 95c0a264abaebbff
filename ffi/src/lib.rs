//! The C ABI of the forcefuse contact-force observer, for a robot's real-time controller.
//!
//! A calibration file (from `forcefuse calibrate`) gives an observer
//! (`ff_observer_new_from_file`); per control period the controller calls
//! `ff_observer_update` with this sample's readings (the contact force comes back in
//! `ff_output`) and then `ff_observer_propagate` with the position reference it sends for the
//! coming period. `include/forcefuse.h` is generated from this file by cbindgen
//! (`tests/header.rs` checks that it is current); `docs/integration.md` is the user's guide.
//!
//! Real-time contract of `update`, `propagate`, `reset`, the accessors and
//! `ff_error_message`: no allocation, no lock, no I/O, no system call and a bounded number of
//! operations; a panic never crosses the boundary (it is caught and becomes `FF_ERR_PANIC`).
//! Creating and freeing an observer allocate and read the file: do that outside the loop.
//! An observer is used by one thread at a time (it holds no lock).
//!
//! Errors are integer codes (`FF_OK` = 0, else an `FF_ERR_*`); their messages are written into
//! fixed-size buffers (a caller-owned `ff_error` at creation, the observer's own record for
//! per-sample calls, read with `ff_observer_last_error`), so reporting an error allocates
//! nothing either.
// The C names are the API: `ff_observer`, `ff_input`, … (snake case, as C code spells them).
#![allow(non_camel_case_types)]

use std::ffi::{CStr, c_char};
use std::fmt::{self, Write as _};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

use forcefuse::calibration::{Calibration, CalibrationFileError};
use forcefuse::observer::{ContactForceEstimator, EstimatorError, EstimatorInput, ForceObserver};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// A result code: `FF_OK` (0) or one of the `FF_ERR_*` codes.
pub type ff_code = i32;

/// Success.
pub const FF_OK: ff_code = 0;
/// A required pointer argument is NULL.
pub const FF_ERR_NULL_POINTER: ff_code = 1;
/// `ff_input.accelerometer_count` differs from the calibration's accelerometer count.
pub const FF_ERR_ACCELEROMETER_COUNT: ff_code = 2;
/// An input value is NaN or ±∞ (the message names the signal).
pub const FF_ERR_NON_FINITE: ff_code = 3;
/// The orientation quaternion is not of unit norm within 1e-6 (as the log reader requires).
pub const FF_ERR_BAD_QUATERNION: ff_code = 4;
/// The calibration file cannot be read (missing, unreadable, not UTF-8).
pub const FF_ERR_IO: ff_code = 5;
/// The calibration file is not a valid calibration (the message names the key), or its observer
/// cannot be built.
pub const FF_ERR_CALIBRATION: ff_code = 6;
/// The path is not a valid path on this platform.
pub const FF_ERR_BAD_PATH: ff_code = 7;
/// The library panicked (a bug in forcefuse: please report it with the message). The observer is
/// poisoned: every later call returns `FF_ERR_POISONED` until `ff_observer_reset`.
pub const FF_ERR_PANIC: ff_code = 8;
/// The observer panicked earlier and has not been reset since.
pub const FF_ERR_POISONED: ff_code = 9;

/// Bits of `ff_output::status`, the observer's per-sample flags (docs/observer.md §8; the same
/// values as the `status` column of `forcefuse observe`). Test bits, do not compare the whole
/// field with a value: bits not defined here are reserved and 0 today.
///
/// World axis x ran its contact-transient gains (a force innovation above threshold: an impact
/// or a fast change of the contact force).
pub const FF_STATUS_TRANSIENT_X: u32 = 1 << 0;
/// World axis y ran its contact-transient gains.
pub const FF_STATUS_TRANSIENT_Y: u32 = 1 << 1;
/// World axis z ran its contact-transient gains.
pub const FF_STATUS_TRANSIENT_Z: u32 = 1 << 2;
/// Any world axis ran its contact-transient gains (mask of the three bits above).
pub const FF_STATUS_TRANSIENT_ANY: u32 =
    FF_STATUS_TRANSIENT_X | FF_STATUS_TRANSIENT_Y | FF_STATUS_TRANSIENT_Z;
/// World axis x trusts its robot model less than fully (`ff_output::trust[0] < 1`).
pub const FF_STATUS_REDUCED_TRUST_X: u32 = 1 << 3;
/// World axis y trusts its robot model less than fully.
pub const FF_STATUS_REDUCED_TRUST_Y: u32 = 1 << 4;
/// World axis z trusts its robot model less than fully.
pub const FF_STATUS_REDUCED_TRUST_Z: u32 = 1 << 5;
/// The force reading was rejected by the innovation gate (a physically implausible spike).
pub const FF_STATUS_FORCE_GATED: u32 = 1 << 6;
/// An accelerometer channel was excluded from the fusion (dead, stuck, saturated, spiking or
/// drifting); the other accelerometers carry on.
pub const FF_STATUS_ACCELEROMETER_EXCLUDED: u32 = 1 << 7;
/// This sample came more than 1.5 sample periods after the previous one (dropped samples).
pub const FF_STATUS_SAMPLE_GAP: u32 = 1 << 8;
/// A force-sensor channel is excluded (clipped at its range, dead or stuck): the contact force
/// on the world axes it feeds comes from the robot's motion alone.
pub const FF_STATUS_FORCE_CHANNEL_EXCLUDED: u32 = 1 << 9;
/// Every bit defined above.
pub const FF_STATUS_DEFINED: u32 = (1 << 10) - 1;

/// Size of `ff_error::message` in bytes, terminating NUL included.
pub const FF_ERROR_MESSAGE_LEN: usize = 256;

/// An error record owned by the caller: a code and a NUL-terminated UTF-8 message (truncated to
/// the buffer at a character boundary). Filling it allocates nothing.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct ff_error {
    /// `FF_OK` or an `FF_ERR_*` code.
    pub code: ff_code,
    /// What went wrong and what to do, NUL-terminated; empty when `code` is `FF_OK`.
    pub message: [c_char; FF_ERROR_MESSAGE_LEN],
}

impl ff_error {
    const fn ok() -> Self {
        Self {
            code: FF_OK,
            message: [0; FF_ERROR_MESSAGE_LEN],
        }
    }

    /// Sets the code and formats the message into the buffer (truncated, always terminated).
    fn set(&mut self, code: ff_code, message: fmt::Arguments<'_>) {
        self.code = code;
        let mut w = MessageWriter {
            buf: &mut self.message,
            len: 0,
        };
        // The writer truncates instead of failing; a failing `Display` only shortens the text.
        let _ = w.write_fmt(message);
        let end = w.len;
        self.message[end] = 0;
    }
}

/// Writes UTF-8 text into a fixed `c_char` buffer, keeping one byte for the terminating NUL and
/// cutting at a character boundary.
struct MessageWriter<'a> {
    buf: &'a mut [c_char; FF_ERROR_MESSAGE_LEN],
    len: usize,
}

impl fmt::Write for MessageWriter<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let room = FF_ERROR_MESSAGE_LEN - 1 - self.len;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        for (dst, &b) in self.buf[self.len..self.len + take]
            .iter_mut()
            .zip(s.as_bytes())
        {
            *dst = b as c_char;
        }
        self.len += take;
        Ok(())
    }
}

/// One sample's readings (the same signals as a row of a SPEC §8 log).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct ff_input {
    /// Time, s: a step of more than 1.5 sample periods since the last update is a gap, which
    /// the observer coasts through (status bit 256); also named in error messages.
    pub t: f64,
    /// Measured tool position `p`, world frame, m.
    pub position: [f64; 3],
    /// Measured tool orientation `R_WT` as a unit quaternion `w, x, y, z`.
    pub orientation_wxyz: [f64; 4],
    /// Raw force-sensor reading `u`, tool frame, N (bias not removed).
    pub force: [f64; 3],
    /// Number of accelerometers in `accelerometers`: must equal
    /// `ff_observer_accelerometer_count`.
    pub accelerometer_count: usize,
    /// `accelerometer_count` outputs `x, y, z` in V, in the calibration's order (the log's
    /// `acc1_*`, `acc2_*`, …). Read during the call only.
    pub accelerometers: *const [f64; 3],
}

/// The observer's estimate at one sample.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ff_output {
    /// Contact force `F̂`, tool frame, N.
    pub force_tool: [f64; 3],
    /// Contact force `F̂`, world frame, N.
    pub force_world: [f64; 3],
    /// Trust in the robot model per world axis, `[0, 1]`: 1 is the observer's estimate, 0 the
    /// naive-fused one (`u' − m â`), in between a blend.
    pub trust: [f64; 3],
    /// Bit flags `FF_STATUS_*` (reserved bits are 0).
    pub status: u32,
}

impl ff_output {
    /// What an output holds after a failed update: NaN forces, no flags.
    const FAILED: Self = Self {
        force_tool: [f64::NAN; 3],
        force_world: [f64::NAN; 3],
        trust: [f64::NAN; 3],
        status: 0,
    };
}

/// An observer made from a calibration file (opaque; `ff_observer_free` frees it).
pub struct ff_observer {
    observer: ForceObserver,
    /// This sample's accelerometer outputs, V (allocated once, filled by each update).
    volts: Box<[Vector3<f64>]>,
    /// The last per-sample error.
    last_error: ff_error,
    /// Set by a caught panic; cleared by reset.
    poisoned: bool,
}

/// Largest difference of a quaternion's norm from 1 that is accepted (as the log reader).
const QUATERNION_TOLERANCE: f64 = 1e-6;

fn write_error(err: *mut ff_error, code: ff_code, message: fmt::Arguments<'_>) {
    // SAFETY: the caller passes NULL or a pointer to a writable `ff_error`.
    if let Some(err) = unsafe { err.as_mut() } {
        err.set(code, message);
    }
}

/// Text of a caught panic's payload (a `&str` or a `String`), without allocating.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "(no message)"
    }
}

fn file_error_code(e: &CalibrationFileError) -> ff_code {
    match e {
        CalibrationFileError::Io { .. } => FF_ERR_IO,
        _ => FF_ERR_CALIBRATION,
    }
}

fn new_observer(path: *const c_char) -> Result<ff_observer, (ff_code, String)> {
    if path.is_null() {
        return Err((
            FF_ERR_NULL_POINTER,
            "calibration_path is NULL: pass the path of a calibration file".to_string(),
        ));
    }
    // SAFETY: the caller passes a NUL-terminated string.
    let bytes = unsafe { CStr::from_ptr(path) }.to_bytes();
    let path = path_from_bytes(bytes)?;
    let calibration = Calibration::load(&path).map_err(|e| (file_error_code(&e), e.to_string()))?;
    let observer = calibration.observer().map_err(|e| {
        (
            FF_ERR_CALIBRATION,
            format!("{}: the observer cannot be built: {e}", path.display()),
        )
    })?;
    let n = observer.sensors().fusion.accelerometers().len();
    Ok(ff_observer {
        observer,
        volts: vec![Vector3::zeros(); n].into_boxed_slice(),
        last_error: ff_error::ok(),
        poisoned: false,
    })
}

#[cfg(unix)]
fn path_from_bytes(bytes: &[u8]) -> Result<PathBuf, (ff_code, String)> {
    use std::os::unix::ffi::OsStrExt;
    Ok(PathBuf::from(std::ffi::OsStr::from_bytes(bytes)))
}

#[cfg(not(unix))]
fn path_from_bytes(bytes: &[u8]) -> Result<PathBuf, (ff_code, String)> {
    std::str::from_utf8(bytes).map(PathBuf::from).map_err(|_| {
        (
            FF_ERR_BAD_PATH,
            "calibration_path is not UTF-8: pass the path as UTF-8".to_string(),
        )
    })
}

/// Reads a calibration file (TOML, from `forcefuse calibrate`) and returns its observer, at rest
/// (it starts from its first sample), or NULL on error. `err` may be NULL; otherwise it receives
/// `FF_OK` or the error's code and message (the file, the key, what to do).
///
/// Allocates and reads the file: call it before the real-time loop.
///
/// # Safety
/// `calibration_path` is NULL or a NUL-terminated string; `err` is NULL or points to a writable
/// `ff_error`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_new_from_file(
    calibration_path: *const c_char,
    err: *mut ff_error,
) -> *mut ff_observer {
    match catch_unwind(|| new_observer(calibration_path)) {
        Ok(Ok(observer)) => {
            write_error(err, FF_OK, format_args!(""));
            Box::into_raw(Box::new(observer))
        }
        Ok(Err((code, message))) => {
            write_error(err, code, format_args!("{message}"));
            std::ptr::null_mut()
        }
        Err(payload) => {
            write_error(
                err,
                FF_ERR_PANIC,
                format_args!("forcefuse panicked: {}", panic_text(&*payload)),
            );
            std::ptr::null_mut()
        }
    }
}

/// Frees an observer made by `ff_observer_new_from_file`. NULL is ignored.
///
/// # Safety
/// `observer` is NULL or a pointer returned by `ff_observer_new_from_file` and not yet freed;
/// it is not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_free(observer: *mut ff_observer) {
    if !observer.is_null() {
        // SAFETY: by the contract above the pointer came from `Box::into_raw`. Dropping plain
        // data cannot panic, and a panic would abort here rather than unwind into C.
        drop(unsafe { Box::from_raw(observer) });
    }
}

/// Records an error in `record` and returns its code.
fn fail(record: &mut ff_error, code: ff_code, message: fmt::Arguments<'_>) -> ff_code {
    record.set(code, message);
    code
}

/// Runs `f` on the observer with panics caught: on success the observer's record is cleared, on
/// error `f` has recorded it (`fail`), and a panic poisons the observer and is recorded.
fn guarded(
    observer: *mut ff_observer,
    f: impl FnOnce(&mut ff_observer) -> Result<(), ff_code>,
) -> ff_code {
    // SAFETY: the caller passes NULL or a valid observer used by no other thread.
    let Some(obs) = (unsafe { observer.as_mut() }) else {
        return FF_ERR_NULL_POINTER;
    };
    if obs.poisoned {
        return fail(
            &mut obs.last_error,
            FF_ERR_POISONED,
            format_args!("the observer panicked earlier: call ff_observer_reset before using it"),
        );
    }
    match catch_unwind(AssertUnwindSafe(|| match f(obs) {
        Ok(()) => fail(&mut obs.last_error, FF_OK, format_args!("")),
        Err(code) => code,
    })) {
        Ok(code) => code,
        Err(payload) => {
            // SAFETY: as above; the closure's borrow ended with the unwind.
            let obs = unsafe { &mut *observer };
            obs.poisoned = true;
            fail(
                &mut obs.last_error,
                FF_ERR_PANIC,
                format_args!(
                    "forcefuse panicked: {} (a bug: please report it); the observer is poisoned \
                     until ff_observer_reset",
                    panic_text(&*payload)
                ),
            )
        }
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn update(obs: &mut ff_observer, input: &ff_input, output: &mut ff_output) -> Result<(), ff_code> {
    *output = ff_output::FAILED;
    let t = input.t;
    let rec = &mut obs.last_error;
    let n = obs.volts.len();
    if input.accelerometer_count != n {
        return Err(fail(
            rec,
            FF_ERR_ACCELEROMETER_COUNT,
            format_args!(
                "ff_input.accelerometer_count is {} but the calibration has {n} accelerometers \
                 (t = {t} s)",
                input.accelerometer_count
            ),
        ));
    }
    if n > 0 && input.accelerometers.is_null() {
        return Err(fail(
            rec,
            FF_ERR_NULL_POINTER,
            format_args!("ff_input.accelerometers is NULL (t = {t} s)"),
        ));
    }
    if n > 0 {
        // SAFETY: the caller passes `accelerometer_count` readable `[f64; 3]` (checked non-NULL).
        let readings = unsafe { std::slice::from_raw_parts(input.accelerometers, n) };
        for (v, r) in obs.volts.iter_mut().zip(readings) {
            *v = Vector3::from(*r);
        }
    }
    if !t.is_finite() {
        return Err(fail(
            rec,
            FF_ERR_NON_FINITE,
            format_args!("non-finite time t = {t}"),
        ));
    }
    let [w, x, y, z] = input.orientation_wxyz;
    let q = Quaternion::new(w, x, y, z);
    if finite(&input.orientation_wxyz) && (q.norm() - 1.0).abs() > QUATERNION_TOLERANCE {
        return Err(fail(
            rec,
            FF_ERR_BAD_QUATERNION,
            format_args!(
                "orientation_wxyz has norm {}, not 1 within 1e-6 (t = {t} s)",
                q.norm()
            ),
        ));
    }
    if !finite(&input.position) {
        // (The observer's own check would name it the reference, which it also is here.)
        return Err(fail(
            rec,
            FF_ERR_NON_FINITE,
            format_args!(
                "non-finite position [{}, {}, {}] (t = {t} s)",
                input.position[0], input.position[1], input.position[2]
            ),
        ));
    }
    // The observer's own check reports the other non-finite signals, with their names.
    let orientation = UnitQuaternion::new_unchecked(q);
    let position = Vector3::from(input.position);
    let force = Vector3::from(input.force);
    let sample = EstimatorInput {
        t,
        // `update` does not use the reference (it only checks it is finite): that is
        // `ff_observer_propagate`'s.
        position_ref: &position,
        position: &position,
        orientation: &orientation,
        force: &force,
        accelerometers: &obs.volts,
    };
    let out = obs.observer.update_output(&sample).map_err(|e| {
        let code = match e {
            EstimatorError::NonFinite { .. } => FF_ERR_NON_FINITE,
            EstimatorError::Accelerometers(_) => FF_ERR_ACCELEROMETER_COUNT,
        };
        fail(&mut obs.last_error, code, format_args!("{e}"))
    })?;
    *output = ff_output {
        force_tool: out.force_tool.into(),
        force_world: out.force_world.into(),
        trust: out.trust.into(),
        status: out.status.bits(),
    };
    Ok(())
}

/// Measurement update with one sample's readings: writes the contact force and the status flags
/// into `output` and returns `FF_OK`, or returns an error code (message:
/// `ff_observer_last_error`) with `output` set to NaN forces and the observer unchanged.
/// Must be followed by `ff_observer_propagate` with the reference sent for the coming period.
///
/// Real-time: no allocation, no lock, no I/O; a panic is caught (`FF_ERR_PANIC`).
///
/// # Safety
/// `observer` is NULL or a live observer used by no other thread; `input` is NULL or points to an
/// `ff_input` whose `accelerometers` points to `accelerometer_count` readings; `output` is NULL
/// or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_update(
    observer: *mut ff_observer,
    input: *const ff_input,
    output: *mut ff_output,
) -> ff_code {
    guarded(observer, |obs| {
        // SAFETY: the caller passes NULL or a writable output.
        let Some(output) = (unsafe { output.as_mut() }) else {
            let rec = &mut obs.last_error;
            return Err(fail(
                rec,
                FF_ERR_NULL_POINTER,
                format_args!("output is NULL"),
            ));
        };
        // SAFETY: the caller passes NULL or a readable input.
        let Some(input) = (unsafe { input.as_ref() }) else {
            *output = ff_output::FAILED;
            let rec = &mut obs.last_error;
            return Err(fail(
                rec,
                FF_ERR_NULL_POINTER,
                format_args!("input is NULL"),
            ));
        };
        update(obs, input, output)
    })
}

/// Time update with the position reference (world frame, m; 3 values) applied over the coming
/// period. Returns `FF_OK` or an error code (NULL, non-finite reference) with the observer
/// unchanged.
///
/// Real-time: no allocation, no lock, no I/O; a panic is caught (`FF_ERR_PANIC`).
///
/// # Safety
/// `observer` is NULL or a live observer used by no other thread; `reference` is NULL or points
/// to 3 readable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_propagate(
    observer: *mut ff_observer,
    reference: *const f64,
) -> ff_code {
    guarded(observer, |obs| {
        let rec = &mut obs.last_error;
        if reference.is_null() {
            return Err(fail(
                rec,
                FF_ERR_NULL_POINTER,
                format_args!("reference is NULL"),
            ));
        }
        // SAFETY: the caller passes 3 readable doubles (checked non-NULL).
        let r = unsafe { std::slice::from_raw_parts(reference, 3) };
        if !finite(r) {
            return Err(fail(
                rec,
                FF_ERR_NON_FINITE,
                format_args!(
                    "non-finite position reference [{}, {}, {}]",
                    r[0], r[1], r[2]
                ),
            ));
        }
        obs.observer.propagate(&Vector3::new(r[0], r[1], r[2]));
        Ok(())
    })
}

/// Forgets the observer's state (the next update starts afresh from its sample, as a new
/// observer does) and clears a poisoned state. Real-time safe.
///
/// # Safety
/// `observer` is NULL or a live observer used by no other thread.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_reset(observer: *mut ff_observer) -> ff_code {
    // SAFETY: as documented.
    if let Some(obs) = unsafe { observer.as_mut() } {
        obs.poisoned = false;
    }
    guarded(observer, |obs| {
        obs.observer.reset();
        Ok(())
    })
}

/// Number of accelerometers the calibration expects in `ff_input` (0 if `observer` is NULL).
///
/// # Safety
/// `observer` is NULL or a live observer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_accelerometer_count(observer: *const ff_observer) -> usize {
    // SAFETY: as documented.
    unsafe { observer.as_ref() }.map_or(0, |o| o.volts.len())
}

/// Sample period the calibration was made at, s (NaN if `observer` is NULL): call update and
/// propagate once per such period.
///
/// # Safety
/// `observer` is NULL or a live observer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_sample_period(observer: *const ff_observer) -> f64 {
    // SAFETY: as documented.
    unsafe { observer.as_ref() }.map_or(f64::NAN, |o| o.observer.sample_period())
}

/// The record of the last update, propagate or reset of `observer` (code `FF_OK` after a
/// success), or NULL if `observer` is NULL. Valid until the next call on the observer.
///
/// # Safety
/// `observer` is NULL or a live observer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_observer_last_error(observer: *const ff_observer) -> *const ff_error {
    // SAFETY: as documented.
    unsafe { observer.as_ref() }.map_or(std::ptr::null(), |o| &o.last_error as *const ff_error)
}

/// The NUL-terminated message of an error record (empty after a success); a fixed text if `err`
/// is NULL or its buffer holds no terminating NUL. Never NULL; allocates nothing.
///
/// # Safety
/// `err` is NULL or points to a readable `ff_error`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_error_message(err: *const ff_error) -> *const c_char {
    const NULL_RECORD: &CStr = c"no error record (the ff_error pointer is NULL)";
    const UNTERMINATED: &CStr =
        c"the ff_error message is not NUL-terminated (not filled by forcefuse)";
    // SAFETY: as documented.
    let Some(err) = (unsafe { err.as_ref() }) else {
        return NULL_RECORD.as_ptr();
    };
    if err.message.contains(&0) {
        err.message.as_ptr()
    } else {
        UNTERMINATED.as_ptr()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(err: &ff_error) -> String {
        // SAFETY: `err` is a valid record.
        let p = unsafe { ff_error_message(err) };
        unsafe { CStr::from_ptr(p) }.to_str().unwrap().to_string()
    }

    #[test]
    fn long_messages_are_cut_at_a_character_boundary_and_terminated() {
        let mut err = ff_error::ok();
        let long = "é".repeat(FF_ERROR_MESSAGE_LEN);
        err.set(FF_ERR_IO, format_args!("{long}"));
        let m = message(&err);
        assert_eq!(err.code, FF_ERR_IO);
        // 255 bytes of room hold 127 two-byte characters.
        assert_eq!(m, "é".repeat((FF_ERROR_MESSAGE_LEN - 1) / 2));
        err.set(FF_OK, format_args!(""));
        assert_eq!(message(&err), "");
    }

    #[test]
    fn unterminated_and_null_records_get_a_fixed_text() {
        let err = ff_error {
            code: 3,
            message: [b'x' as c_char; FF_ERROR_MESSAGE_LEN],
        };
        assert!(message(&err).contains("not NUL-terminated"));
        let p = unsafe { ff_error_message(std::ptr::null()) };
        assert!(
            unsafe { CStr::from_ptr(p) }
                .to_str()
                .unwrap()
                .contains("NULL")
        );
    }

    #[test]
    fn a_panic_becomes_an_error_code_and_poisons_the_observer_until_reset() {
        let path = std::ffi::CString::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/data/calibration.toml"
        ))
        .unwrap();
        let mut err = ff_error::ok();
        let obs = unsafe { ff_observer_new_from_file(path.as_ptr(), &mut err) };
        assert!(!obs.is_null(), "{}", message(&err));
        let code = guarded(obs, |_| -> Result<(), ff_code> { panic!("injected") });
        assert_eq!(code, FF_ERR_PANIC);
        let record = unsafe { &*ff_observer_last_error(obs) };
        assert_eq!(record.code, FF_ERR_PANIC);
        assert!(message(record).contains("injected"), "{}", message(record));
        let r = [0.8, 0.0, 0.6];
        assert_eq!(
            unsafe { ff_observer_propagate(obs, r.as_ptr()) },
            FF_ERR_POISONED
        );
        assert_eq!(unsafe { ff_observer_reset(obs) }, FF_OK);
        assert_eq!(unsafe { ff_observer_propagate(obs, r.as_ptr()) }, FF_OK);
        unsafe { ff_observer_free(obs) };
    }
}
