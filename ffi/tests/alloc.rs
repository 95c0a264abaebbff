//! `ff_observer_update` and `ff_observer_propagate` do not allocate, on success or on error
//! (their real-time contract): a counting global allocator watches every call made from C's side
//! of the boundary (the extern functions themselves).

#[path = "../../tests/support/counting_alloc.rs"]
mod counting_alloc;

use std::ffi::CString;

use forcefuse_c::*;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn update_and_propagate_do_not_allocate_even_on_error() {
    let path = CString::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/data/calibration.toml"
    ))
    .unwrap();
    let mut err = std::mem::MaybeUninit::<ff_error>::uninit();
    let obs = unsafe { ff_observer_new_from_file(path.as_ptr(), err.as_mut_ptr()) };
    assert!(!obs.is_null());
    let n = unsafe { ff_observer_accelerometer_count(obs) };
    let h = unsafe { ff_observer_sample_period(obs) };
    assert!(n >= 1 && h > 0.0);
    let mut volts = vec![[2.5, 2.5, 2.0]; n];
    let mut codes = [0usize; 16];

    let (sum, allocations) = counting_alloc::count_allocations(|| {
        let mut sum = 0.0;
        for k in 0..10_000 {
            let t = k as f64 * h;
            let reference = [0.8 + 0.3 * t, 0.0, 0.5];
            volts[0][2] = 2.0 + 0.01 * (k % 5) as f64;
            let mut input = ff_input {
                t,
                position: [reference[0] - 0.001, 0.0, 0.5],
                orientation_wxyz: [0.0, 1.0, 0.0, 0.0],
                force: [5.0 + (k % 7) as f64 * 0.1, -3.0, -120.0],
                accelerometer_count: n,
                accelerometers: volts.as_ptr(),
            };
            // Every tenth sample carries a fault, each kind in turn (their messages are
            // formatted into the observer's record).
            match k % 60 {
                10 => input.force[1] = f64::NAN,
                20 => input.accelerometer_count = n + 1,
                30 => input.orientation_wxyz[0] = 0.3,
                40 => input.accelerometers = std::ptr::null(),
                50 => input.position[2] = f64::INFINITY,
                _ => {}
            }
            let mut out = ff_output {
                force_tool: [0.0; 3],
                force_world: [0.0; 3],
                trust: [0.0; 3],
                status: 0,
            };
            let code = unsafe { ff_observer_update(obs, &input, &mut out) };
            codes[code as usize] += 1;
            if code == FF_OK {
                sum += out.force_tool[0] + out.force_world[2];
                let code = unsafe { ff_observer_propagate(obs, reference.as_ptr()) };
                codes[code as usize] += 1;
            } else {
                // The message is there, and reading it allocates nothing either.
                let message = unsafe { ff_error_message(ff_observer_last_error(obs)) };
                assert!(unsafe { *message } != 0);
            }
            if k % 60 == 55 {
                let bad = [f64::NAN, 0.0, 0.0];
                let code = unsafe { ff_observer_propagate(obs, bad.as_ptr()) };
                codes[code as usize] += 1;
            }
        }
        sum
    });
    unsafe { ff_observer_free(obs) };
    assert!(sum.is_finite());
    assert_eq!(
        allocations, 0,
        "update/propagate allocated {allocations} times"
    );
    // Every path ran: successes and each error kind.
    let faults = 10_000 / 60 + 1;
    assert!(codes[FF_OK as usize] > 2 * 9_000, "{codes:?}");
    for code in [
        FF_ERR_NON_FINITE,
        FF_ERR_ACCELEROMETER_COUNT,
        FF_ERR_BAD_QUATERNION,
        FF_ERR_NULL_POINTER,
    ] {
        assert!(codes[code as usize] >= faults - 1, "{code}: {codes:?}");
    }
}
