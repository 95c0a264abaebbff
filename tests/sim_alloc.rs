//! `Simulator::step` does not allocate once the sample is sized.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use forcefuse::cell::{Command, RobotCell, Sample};
use forcefuse::program::Plane;
use forcefuse::scenario::Scenario;
use forcefuse::sim::Simulator;
use nalgebra::Vector3;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Count only this thread's allocations (the test harness allocates on its own threads).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_does_not_allocate() {
    let mut s = Scenario::paper_default();
    s.tool.com_offset_m = Some([0.0, 0.0, 0.1]);
    let p0 = s.initial_position();
    let wall = Plane {
        point: p0 + Vector3::new(0.003, 0.0, 0.0),
        normal: -Vector3::x(),
    };
    let mut sim = Simulator::new(&s, &[wall]).unwrap();
    let mut out = Sample::zeros(sim.accelerometer_count());
    let mut command = Command {
        position_ref: p0,
        orientation_ref: forcefuse::frames::pose_a(),
    };
    sim.step(&command, &mut out).unwrap();
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    for k in 0..2000 {
        command.position_ref.x = p0.x + 0.01 * (k as f64 * 0.01).sin();
        // Reorient too, so the orientation servo runs.
        command.orientation_ref = if k < 1000 {
            forcefuse::frames::pose_a()
        } else {
            forcefuse::frames::pose_b()
        };
        sim.step(&command, &mut out).unwrap();
    }
    COUNTING.with(|c| c.set(false));
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "allocations during 2000 steps");
    // The loop did real work: contact happened, torques were read.
    assert!(out.torque.is_some());
    assert!(out.t > 7.9);
}
