//! The observer's per-sample step must not allocate (SPEC §4, DEVELOPERS: real-time core).
//! A counting global allocator proves it for the 3D observer and every baseline.

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use forcefuse::accel::{Accelerometer, AccelerometerFusion};
use forcefuse::observer::{
    AxisModel, AxisNoise, Baseline, BaselineKind, ContactForceEstimator, EstimatorInput,
    ForceObserver, ObserverTuning, RobotModel, SensorChannels, SensorModel, design_axis,
};
use nalgebra::{UnitQuaternion, Vector3};

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn step_does_not_allocate() {
    let h = 0.004;
    // A plausible identified servo model (OE(3,3,1) of an 8 Hz servo with an 8 ms prefilter).
    let model = AxisModel {
        sample_period: h,
        robot: RobotModel {
            oe_b: [0.00428, 0.01298, 0.00236],
            oe_f: [-2.1458, 1.5424, -0.3773],
        },
        servo_stiffness: 1.5e5,
        tool_mass: 13.0,
        sensors: SensorChannels {
            force_sensor_lag: 8e-4,
            accelerometer_lag: 3e-4,
            force_sensor_ripple: -0.05,
            accelerometer_ripple: 0.02,
        },
        // Decoupled: the force acts on the mechanics and a transient in contact is a
        // force change (the paths that allocate nothing either).
        cross_axis_motion: 0.0,
        validation_residual_m: 1e-6,
        tool_mount: None,
    };
    let noise = AxisNoise {
        position_std_m: 1e-6,
        acceleration_std_mps2: 0.05,
        force_std_n: 0.2,
        model_disturbance_std_m: 1e-5,
    };
    let d = design_axis(&model, &noise, &ObserverTuning::default()).unwrap();
    let acc = vec![
        Accelerometer::new(1, Vector3::repeat(0.05), Vector3::repeat(2.5)).unwrap(),
        Accelerometer::new(2, Vector3::repeat(0.1), Vector3::repeat(2.5)).unwrap(),
    ];
    let fusion =
        AccelerometerFusion::new(acc, &[Vector3::repeat(0.0036), Vector3::repeat(0.0064)]).unwrap();
    let sensors = SensorModel {
        mass: 13.0,
        force_bias: Vector3::new(5.0, -3.0, 8.0),
        fusion,
    };
    let mut observer = ForceObserver::new(sensors.clone(), [d.clone(), d.clone(), d]);
    // The model-bias correction's window runs on every sample (`docs/observer.md` §3).
    observer.set_bias_reference(0.005, [0.02; 3]);
    let mut baselines: Vec<Baseline> = BaselineKind::ALL
        .iter()
        .map(|&k| Baseline::new(k, sensors.clone(), h).unwrap())
        .collect();

    let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let volts = [Vector3::new(2.5, 2.5, 2.0), Vector3::new(2.5, 2.5, 1.5)];
    let (sum, allocations) = counting_alloc::count_allocations(|| {
        let mut sum = 0.0;
        for k in 0..10_000 {
            let t = k as f64 * h;
            let pref = Vector3::new(0.8 + 0.3 * t, 0.0, 0.5);
            let pos = pref - Vector3::new(0.001, 0.0, 0.0);
            // An impact at 8 s and a change of the contact force at 10 s: both kinds of
            // transient run.
            let contact = if k >= 2000 { 30.0 } else { 0.0 } + if k >= 2500 { 20.0 } else { 0.0 };
            let force = Vector3::new(5.0 + contact + (k % 7) as f64 * 0.1, -3.0, 8.0 - 127.5);
            let input = EstimatorInput {
                t,
                position_ref: &pref,
                position: &pos,
                orientation: &q,
                force: &force,
                accelerometers: &volts,
            };
            // Every fifth row as a resampler's interpolated one (coasted outside transients).
            sum += if k % 5 == 4 {
                observer.estimate_interpolated(&input)
            } else {
                observer.estimate(&input)
            }
            .unwrap()
            .x;
            for b in &mut baselines {
                sum += b.estimate(&input).unwrap().x;
            }
        }
        sum
    });
    assert!(sum.is_finite());
    assert_eq!(allocations, 0, "step allocated {allocations} times");
}

/// The impedance loop of the paper's experiment, one sample: the observer's update, the
/// controller's command, the observer's propagation with it. None of it allocates.
#[test]
fn the_impedance_loop_does_not_allocate() {
    use forcefuse::observer::AxisObserver;
    use forcefuse::{Calibration, ImpedanceController, ImpedanceSettings};
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/data/calibration.toml"
    ));
    let cal = Calibration::load(path).unwrap();
    let mut observer = cal.observer().unwrap();
    let designs = observer.axes().each_ref().map(AxisObserver::design);
    let mut controller =
        ImpedanceController::new(designs, &ImpedanceSettings::for_environments_up_to(5e4)).unwrap();
    let h = cal.sample_period_s;
    let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let volts = vec![Vector3::new(2.5, 2.5, 2.0); cal.accelerometer.len()];
    // The robot: each axis its identified model (at rest on the start), pushed back by the
    // contact force through its static stiffness.
    let robots = designs
        .each_ref()
        .map(|d| (d.robot_model(), d.servo_stiffness));
    let (sum, allocations) = counting_alloc::count_allocations(|| {
        let mut sum = 0.0;
        let mut reference = Vector3::new(0.8, 0.0, 0.6);
        let mut states = [0usize, 1, 2].map(|i| {
            let ((phi, gamma, _), _) = &robots[i];
            let rest = (nalgebra::Matrix3::identity() - phi)
                .try_inverse()
                .expect("stable robot model")
                * gamma;
            rest * reference[i]
        });
        for k in 0..10_000 {
            let t = k as f64 * h;
            let desired = Vector3::new(0.8 + 0.3 * t.min(2.0), 0.0, 0.6);
            let contact = if k >= 2000 { 30.0 } else { 0.0 };
            let force = Vector3::new(contact + (k % 7) as f64 * 0.1, 0.0, -127.5);
            let position = Vector3::from_fn(|i, _| (robots[i].0.2 * states[i])[0]);
            let input = EstimatorInput {
                t,
                position_ref: &reference,
                position: &position,
                orientation: &q,
                force: &force,
                accelerometers: &volts,
            };
            let (_, contact_world) = observer.update(&input).unwrap();
            reference = controller.command(&desired, &contact_world);
            observer.propagate(&reference);
            for (i, state) in states.iter_mut().enumerate() {
                let ((phi, gamma, _), stiffness) = &robots[i];
                let pushed = if i == 0 { contact / stiffness } else { 0.0 };
                *state = phi * *state + gamma * (reference[i] - pushed);
            }
            sum += reference.x;
        }
        sum
    });
    assert!(sum.is_finite());
    assert_eq!(allocations, 0, "the loop allocated {allocations} times");
}
