//! The simulated robot cell (SPEC §7), one implementation of [`crate::cell::RobotCell`].
//!
//! Per world axis `i`, a position servo with reference prefilter:
//! `τ ṙ_f = r − r_f`, `M p̈ = K (r_f − p) − D ṗ − F_W`, `K = M ωn²`, `D = 2 ζ ωn M`,
//! integrated by RK4 on the whole state at `h / substeps`, the contact force evaluated inside each
//! stage. The servo compensates the tool's weight; `F_W` is the contact force (tool on
//! environment, world frame). The reference `r` is held over the sample period (zero-order hold).
//!
//! Optional servo imperfections (scenario `[robot]`, all off by default):
//! - `integral_gain_per_s = k_i`: the servo force is `K (e + k_i z) − D ṗ`, `ż = e`, on the
//!   position error `e`; a constant load then leaves no static deflection;
//! - `cross_coupling = C`: the servo tracks `p₀ + C (r_f − p₀)` instead of `r_f` (`p₀` the
//!   initial position), a coupled Cartesian response (a step on axis j moves axis i by `C_ij`
//!   times the step at steady state);
//! - `payload_compensated = false`: the tool's weight `m g_W` loads the servo, a static sag
//!   `m g/K` along gravity (no rotational sag: the orientation servo stays ideal);
//! - `flex_freq_hz`: a structural mode. The effective mass `M` splits into the motor side
//!   `M_m = 3M/4` (reflected motor and gear inertia, proximal links; the servo acts on it and the
//!   encoders measure it: the logged position) and the flange side `M_f = M/4` (wrist, sensor,
//!   tool), joined by a spring–damper `k_s`, `d_s`. `d_s = 2 ζ_s ω μ`, `μ = M_m M_f / M` the
//!   reduced mass, `ω = 2π flex_freq_hz`; `k_s` is found (bisection) so that the upper mode of
//!   the two masses (motor on the servo's `K`, `D`, flange on `k_s`, `d_s`) has its damped
//!   frequency at `ω`: a free response of the tool rings at `flex_freq_hz`. The servo's damping
//!   `D` also damps that mode, so its modal damping exceeds `ζ_s` (on the default cell at 25 Hz:
//!   0.12 for `ζ_s = 0.05`, 0.09 for `ζ_s = 0.02`).
//!
//! The simulator starts at rest in static equilibrium: the prefilter and the reference at the
//! initial position, the servo (and the structural spring) deflected by any load it carries.
//!
//! The tool is rigid with the sensor flange, or, with `tool.x_compliance`, its body slides along
//! tool x on a spring–damper (the paper's Optidrive, between sensor and tool). The rotational
//! coupling terms of that slide (from the changing direction of tool x) are neglected.
//!
//! Sensors, from the physical signals at each substep:
//! - force `u_T = m R_WTᵀ(a − g_W) + F_T + b` (`a` the tool body's acceleration), through a
//!   first-order anti-alias filter, then noise, then quantisation;
//! - torque (with `tool.com_offset_m = c`) `τ_T = m c × f + r_tip × F_T + b_τ`, rotational inertia
//!   neglected, same chain;
//! - accelerometer `j`: `V_j = K_gj R_TAjᵀ f + V_0j` with `f = R_WTᵀ(a − g_W)`, a first-order
//!   response of bandwidth `bandwidth_hz`, noise, ADC quantisation and saturation to `range_v`;
//! - accelerometer `j` at `position_m = r` on the tool body: `f` is that point's specific force,
//!   `f + R_WTᵀ(α×r_W + ω×(ω×r_W))`, `r_W = R_WT r`, `ω`, `α` the tool's angular velocity and
//!   acceleration (world);
//! - `latency_s` (force sensor, each accelerometer): a pure delay of the filtered signal on the
//!   substep stream, rounded to the nearest substep, before noise and quantisation;
//! - position: flange position (motor side with a structural mode) plus encoder noise;
//!   orientation: exact, or with `orientation_noise_std_rad` a small rotation `exp([n]×)`
//!   (world frame, `n` Gaussian per axis) applied to each sample;
//! - `[timing] jitter_std_s`: the reported `t` is `k h` plus Gaussian noise (only the stamp
//!   jitters; the sensors are sampled at `k h`); `drop_probability`: each sample independently
//!   flagged as dropped ([`Simulator::sample_dropped`]): [`simulate`] leaves it out of the log
//!   while the controller still receives it. Such a log has time gaps, which
//!   [`crate::log::Log::validate`] (and so the CSV writer) refuses today.
//!
//! - `[[fault]]` entries ([`crate::scenario::Fault`]): over a window of samples, a force or
//!   accelerometer channel's reading is replaced (dead, stuck, spike), clipped (saturated) or
//!   offset by a ramp (drift), accelerometers within `range_v`; a `timing` gap leaves samples out
//!   of the log and delivers the last reading before it again (a stale sample). Applied to the
//!   reading after noise and quantisation, without random draws of their own: physics, ground
//!   truth and every other reading are unchanged.
//!
//! The first-order filters are advanced exactly for an input linear over each substep.
//! The orientation follows its reference through a second-order servo on the rotation error
//! `e = log(R_ref R⁻¹)` (world frame): `ω̇ = ω_o² e − 2 ζ_o ω_o ω`.
//!
//! Screens are planes from the motion program ([`Plane`]); each pushes the contact point out with
//! `max(0, k_e δ + d_e δ̇)` along its normal while the penetration `δ > 0`.
//!
//! Every random draw comes from a `ChaCha8Rng` seeded from the scenario: same scenario and seed
//! ⇒ the same samples, bit for bit. The sensor noise uses stream 0; orientation noise, timestamp
//! jitter and drops each draw from a stream of their own, so turning one on leaves the others'
//! draws unchanged.

use nalgebra::{Matrix3, Matrix4, SVector, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, StandardUniform};

use crate::cell::Plane;
use crate::cell::{CellError, Command, RobotCell, Sample};
use crate::frames::{gravity_world, rot_x, rot_y, rot_z};
use crate::log::Truth;
use crate::scenario::{Fault, FaultChannel, FaultKind, Scenario, ScenarioError};

/// Rotation error (rad) and angular velocity (rad/s) below which the orientation has settled.
const SETTLED: f64 = 1e-10;

/// Generator streams of the optional noise sources (stream 0 is the sensor noise).
const ORIENTATION_STREAM: u64 = 1;
const JITTER_STREAM: u64 = 2;
const DROP_STREAM: u64 = 3;

/// The identity, as `robot.cross_coupling` spells it.
const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// First state index of the servo's error integral (3).
const INTEGRAL: usize = 11;
/// First state index of the motor-side position (3) and velocity (3) of the structural mode.
const MOTOR: usize = 14;

/// Errors building a simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A screen plane is degenerate.
    #[error("screen {index}: {reason}")]
    InvalidScreen { index: usize, reason: String },
}

/// Ground truth of the simulated cell at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GroundTruth {
    /// Contact force `F` (tool on environment), tool frame, N.
    pub contact_force_tool: Vector3<f64>,
    /// Specific force of the tool body `R_WTᵀ(a − g_W)`, tool frame, m/s².
    pub specific_force_tool: Vector3<f64>,
    /// Acceleration of the tool body, world frame, m/s².
    pub accel_world: Vector3<f64>,
    /// Position of the tool-frame (sensor) origin, world frame, m.
    pub position_world: Vector3<f64>,
}

impl GroundTruth {
    /// Names of the `true_` columns beyond the contact force, in the order [`Self::push_to`]
    /// appends them.
    pub const COLUMNS: [&'static str; 9] = [
        "true_sfx", "true_sfy", "true_sfz", "true_ax", "true_ay", "true_az", "true_px", "true_py",
        "true_pz",
    ];

    /// An empty [`Truth`] with the columns this type fills.
    pub fn empty_truth() -> Truth {
        Truth {
            contact_force: Vec::new(),
            columns: Self::COLUMNS
                .iter()
                .map(|n| (n.to_string(), Vec::new()))
                .collect(),
        }
    }

    /// Append this instant to `truth` (made by [`Self::empty_truth`]).
    pub fn push_to(&self, truth: &mut Truth) {
        truth.contact_force.push(self.contact_force_tool);
        let values = [
            self.specific_force_tool,
            self.accel_world,
            self.position_world,
        ];
        for (c, (_, col)) in truth.columns.iter_mut().enumerate().take(9) {
            col.push(values[c / 3][c % 3]);
        }
    }
}

/// State vector: position (3), velocity (3), prefiltered reference (3), compliance slide δ and
/// its rate (tool x, m and m/s), the servo's error integral (3, m·s), the motor-side position
/// (3, m) and velocity (3, m/s) of the structural mode. Unused parts stay zero.
type State = SVector<f64, 20>;

/// The structural mode between motor side and flange, per world axis.
#[derive(Clone, Copy, Debug)]
struct Flex {
    /// Spring `k_s`, N/m.
    stiffness: Vector3<f64>,
    /// Damper `d_s`, N·s/m.
    damping: Vector3<f64>,
    /// `1/M_m` of the motor side, 1/kg.
    inv_motor_mass: Vector3<f64>,
}

impl Flex {
    /// Share of the effective mass on the motor side (the rest is the flange side).
    const MOTOR_SHARE: f64 = 0.75;

    /// The mode of `robot` (None when rigid), for the servo stiffness `stiffness` and damping
    /// `damping` (N/m, N·s/m): per axis, the spring that puts the damped frequency of the
    /// two-mass system's upper mode at `flex_freq_hz`, found by bisection on `log k_s`.
    fn new(
        robot: &crate::scenario::Robot,
        stiffness: &Vector3<f64>,
        damping: &Vector3<f64>,
    ) -> Result<Option<Self>, SimError> {
        if robot.flex_freq_hz <= 0.0 {
            return Ok(None);
        }
        let w = 2.0 * std::f64::consts::PI * robot.flex_freq_hz;
        let mass = Vector3::from(robot.effective_mass_kg);
        let motor = mass * Self::MOTOR_SHARE;
        let flange = mass - motor;
        let reduced = motor.component_mul(&flange).component_div(&mass);
        let d_s = reduced * (2.0 * robot.flex_damping_ratio * w);
        let mut k_s = Vector3::zeros();
        for i in 0..3 {
            let mode = |k: f64| {
                upper_mode_frequency(
                    [motor[i], flange[i]],
                    [stiffness[i], damping[i]],
                    [k, d_s[i]],
                )
            };
            let (mut lo, mut hi) = ((stiffness[i] * 1e-3).ln(), (stiffness[i] * 1e4).ln());
            if !(mode(lo.exp()) < w && mode(hi.exp()) > w) {
                return Err(unreachable_mode(robot.flex_freq_hz, i));
            }
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mode(mid.exp()) < w {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            k_s[i] = (0.5 * (lo + hi)).exp();
            if (mode(k_s[i]) - w).abs() > 1e-6 * w {
                return Err(unreachable_mode(robot.flex_freq_hz, i));
            }
        }
        Ok(Some(Self {
            stiffness: k_s,
            damping: d_s,
            inv_motor_mass: motor.map(|m| 1.0 / m),
        }))
    }

    /// `1/M_f` of the flange side of effective mass `mass`, 1/kg.
    fn inv_flange_mass(mass: f64) -> f64 {
        1.0 / (mass * (1.0 - Self::MOTOR_SHARE))
    }
}

fn unreachable_mode(f: f64, axis: usize) -> SimError {
    SimError::Scenario(ScenarioError::Invalid {
        key: "robot.flex_freq_hz".to_string(),
        reason: format!("no structural spring puts axis {axis}'s upper mode at {f} Hz"),
    })
}

/// Damped frequency (rad/s, the largest imaginary part of the eigenvalues) of a motor mass on a
/// servo spring–damper carrying a flange mass on a spring–damper: `masses = [M_m, M_f]`,
/// `servo = [K, D]`, `flex = [k_s, d_s]`.
fn upper_mode_frequency(masses: [f64; 2], servo: [f64; 2], flex: [f64; 2]) -> f64 {
    let ([m_m, m_f], [k, d], [k_s, d_s]) = (masses, servo, flex);
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
        -(k + k_s) / m_m, k_s / m_m, -(d + d_s) / m_m, d_s / m_m,
        k_s / m_f, -k_s / m_f, d_s / m_f, -d_s / m_f,
    );
    a.complex_eigenvalues()
        .iter()
        .map(|l| l.im.abs())
        .fold(0.0, f64::max)
}

/// A pure delay of `n` substeps on a vector signal (a ring buffer, allocated once).
#[derive(Clone, Debug)]
struct DelayLine {
    buf: Vec<Vector3<f64>>,
    head: usize,
}

impl DelayLine {
    /// A delay of `latency` s rounded to substeps of `h_sub` s, filled with `initial`; None for a
    /// delay that rounds to zero.
    fn new(latency: f64, h_sub: f64, initial: Vector3<f64>) -> Option<Self> {
        let n = (latency / h_sub).round() as usize;
        (n > 0).then(|| Self {
            buf: vec![initial; n],
            head: 0,
        })
    }

    /// Push the current value, return the value `n` substeps ago.
    #[inline]
    fn push(&mut self, x: Vector3<f64>) -> Vector3<f64> {
        let out = std::mem::replace(&mut self.buf[self.head], x);
        self.head = (self.head + 1) % self.buf.len();
        out
    }
}

/// A signal with an optional delay line: `seen` is what the sensor outputs.
#[derive(Clone, Debug)]
struct Delayed {
    line: Option<DelayLine>,
    seen: Vector3<f64>,
}

impl Delayed {
    fn new(latency: f64, h_sub: f64, initial: Vector3<f64>) -> Self {
        Self {
            line: DelayLine::new(latency, h_sub, initial),
            seen: initial,
        }
    }

    /// Feed the current value of one substep.
    #[inline]
    fn feed(&mut self, x: Vector3<f64>) {
        if let Some(line) = &mut self.line {
            self.seen = line.push(x);
        }
    }

    /// The output for the current value `x` (itself when there is no delay).
    #[inline]
    fn output(&self, x: Vector3<f64>) -> Vector3<f64> {
        if self.line.is_some() { self.seen } else { x }
    }
}

/// The optional noise sources with their own generator streams.
#[derive(Clone, Debug)]
struct ExtraNoise {
    orientation_std: f64,
    orientation_rng: ChaCha8Rng,
    jitter_std: f64,
    jitter_rng: ChaCha8Rng,
    drop_probability: f64,
    drop_rng: ChaCha8Rng,
}

impl ExtraNoise {
    fn new(scenario: &Scenario) -> Self {
        let stream = |n: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(scenario.seed);
            rng.set_stream(n);
            rng
        };
        Self {
            orientation_std: scenario.robot.orientation_noise_std_rad,
            orientation_rng: stream(ORIENTATION_STREAM),
            jitter_std: scenario.timing.jitter_std_s,
            jitter_rng: stream(JITTER_STREAM),
            drop_probability: scenario.timing.drop_probability,
            drop_rng: stream(DROP_STREAM),
        }
    }
}

/// Physical quantities at one state (no filtering, no noise).
#[derive(Clone, Copy, Debug, Default)]
struct Physics {
    /// Tool-body acceleration, world, m/s².
    accel_tool: Vector3<f64>,
    /// Contact force, tool on environment, world, N.
    contact_world: Vector3<f64>,
}

/// One accelerometer's model.
#[derive(Clone, Debug)]
struct AccelModel {
    gain: Vector3<f64>,
    offset: Vector3<f64>,
    /// `R_TAᵀ`, or `None` for the identity mounting.
    mounting_t: Option<Matrix3<f64>>,
    /// Position on the tool body, tool frame, m (`None` at the origin).
    lever: Option<Vector3<f64>>,
    filter: FirstOrder,
    noise_std: f64,
    /// ADC quantum, V (0: off).
    quantum: f64,
    range: [f64; 2],
}

/// First-order filter `ẏ = ω (x − y)`, advanced exactly over one substep `dt` for an input
/// linear from `x0` to `x1`: `y ← a y + (1 − a) x1 + c (x1 − x0)`, `a = e^{−ω dt}`,
/// `c = a − (1 − a)/(ω dt)`.
#[derive(Clone, Copy, Debug)]
struct FirstOrder {
    a: f64,
    c: f64,
}

impl FirstOrder {
    fn new(omega: f64, dt: f64) -> Self {
        let a = (-omega * dt).exp();
        Self {
            a,
            c: a - (1.0 - a) / (omega * dt),
        }
    }

    #[inline]
    fn advance(&self, y: &mut Vector3<f64>, x0: &Vector3<f64>, x1: &Vector3<f64>) {
        *y = *y * self.a + x1 * (1.0 - self.a) + (x1 - x0) * self.c;
    }
}

#[inline]
fn quantise(v: f64, quantum: f64) -> f64 {
    if quantum > 0.0 {
        (v / quantum).round() * quantum
    } else {
        v
    }
}

/// The simulated cell. See the module documentation for the model.
#[derive(Clone, Debug)]
pub struct Simulator {
    h: f64,
    substeps: u32,
    h_sub: f64,
    stiffness: Vector3<f64>,
    damping: Vector3<f64>,
    /// `1/M` per axis of the flange side (`4/M` with a structural mode), 1/kg.
    inv_mass: Vector3<f64>,
    /// Servo integral gain `k_i`, 1/s (0: none).
    integral_gain: f64,
    /// Cross coupling `C` of the tracked reference (`None`: identity).
    coupling: Option<Matrix3<f64>>,
    /// `p₀`, the point `C` couples about, world, m.
    anchor: Vector3<f64>,
    /// The tool's weight `m g_W` on the servo when the servo does not compensate it, N.
    payload: Option<Vector3<f64>>,
    flex: Option<Flex>,
    /// `1/τ` per axis, 1/s.
    inv_tau: Vector3<f64>,
    tool_mass: f64,
    tip: Vector3<f64>,
    com: Option<Vector3<f64>>,
    compliance: Option<(f64, f64)>,
    force_bias: Vector3<f64>,
    force_noise: f64,
    force_quantum: f64,
    force_filter: FirstOrder,
    torque_bias: Vector3<f64>,
    torque_noise: f64,
    torque_quantum: f64,
    position_noise: f64,
    orient_omega: f64,
    orient_zeta: f64,
    screens: Vec<Plane>,
    screen_k: f64,
    screen_d: f64,
    accels: Vec<AccelModel>,

    steps: u64,
    x: State,
    q: UnitQuaternion<f64>,
    /// `R_WT` as a matrix (kept equal to `q`).
    rot: Matrix3<f64>,
    omega: Vector3<f64>,
    /// Angular acceleration of the tool, world, rad/s² (0 while settled).
    alpha: Vector3<f64>,
    phys: Physics,
    /// Physical sensor signals at the current substep: force, torque (tool frame) and the specific
    /// force in each accelerometer frame.
    force_phys: Vector3<f64>,
    torque_phys: Vector3<f64>,
    accel_phys: Vec<Vector3<f64>>,
    /// `accel_phys` at the previous substep.
    accel_prev: Vec<Vector3<f64>>,
    force_filt: Vector3<f64>,
    torque_filt: Vector3<f64>,
    accel_filt: Vec<Vector3<f64>>,
    /// Latency of the force, torque and accelerometer outputs.
    force_delay: Delayed,
    torque_delay: Delayed,
    accel_delay: Vec<Delayed>,
    measured: Sample,
    /// Whether the current sample is dropped from the log.
    dropped: bool,
    rng: ChaCha8Rng,
    extra: ExtraNoise,
    /// The scenario's `[[fault]]` entries.
    faults: Vec<ActiveFault>,
    /// The last reading delivered outside a `gap` fault (what a gap delivers again).
    delivered: Sample,
}

/// A scenario fault prepared for the simulator.
#[derive(Clone, Debug)]
struct ActiveFault {
    channel: FaultChannel,
    kind: FaultKind,
    /// Sample indices `first ≤ k < end` of the window.
    first: u64,
    end: u64,
    /// Start of the window, s.
    start_s: f64,
    /// The kind's parameter (spike or dead value, saturation level, drift rate; 0 when none).
    parameter: f64,
    /// A stuck channel's held reading.
    held: f64,
}

impl ActiveFault {
    fn new(fault: &Fault, h: f64, accels: &[AccelModel]) -> Self {
        // The scenario is validated: the channel parses and the parameters are present.
        let channel = fault.parsed_channel().unwrap_or(FaultChannel::Timing);
        let (first, end) = fault.sample_window(h);
        let parameter = match (fault.kind, channel) {
            (FaultKind::Dead, FaultChannel::Accelerometer(j, i)) => {
                fault.value_v.unwrap_or(accels[j].offset[i])
            }
            _ => [
                fault.value_n,
                fault.value_v,
                fault.level_n,
                fault.level_v,
                fault.rate_v_per_s,
            ]
            .into_iter()
            .flatten()
            .next()
            .unwrap_or(0.0),
        };
        Self {
            channel,
            kind: fault.kind,
            first,
            end,
            start_s: fault.start_s,
            parameter,
            held: 0.0,
        }
    }

    /// The faulty value of a reading `v` at sample `k`, taken at `t` (s). `centre` is the
    /// channel's zero (0 N, the accelerometer's offset).
    #[inline]
    fn apply(&mut self, k: u64, t: f64, v: f64, centre: f64) -> f64 {
        let p = self.parameter;
        match self.kind {
            FaultKind::Dead | FaultKind::Spike => p,
            FaultKind::Stuck => {
                if k == self.first {
                    self.held = v;
                }
                self.held
            }
            FaultKind::Saturated => v.clamp(centre - p, centre + p),
            FaultKind::Drift => v + p * (t - self.start_s),
            FaultKind::Gap => v,
        }
    }
}

/// Copy a reading into another of the same accelerometer count (no allocation).
fn copy_sample(from: &Sample, to: &mut Sample) {
    to.t = from.t;
    to.position = from.position;
    to.orientation = from.orientation;
    to.force = from.force;
    to.torque = from.torque;
    to.accelerometers.copy_from_slice(&from.accelerometers);
}

/// The screens with their normals made unit; a non-finite or zero normal is an error naming
/// the screen.
fn unit_normal_screens(screens: &[Plane]) -> Result<Vec<Plane>, SimError> {
    let mut planes = Vec::with_capacity(screens.len());
    for (index, s) in screens.iter().enumerate() {
        let bad = |reason: &str| SimError::InvalidScreen {
            index,
            reason: reason.to_string(),
        };
        if !(s.point.iter().all(|v| v.is_finite()) && s.normal.iter().all(|v| v.is_finite())) {
            return Err(bad("non-finite point or normal"));
        }
        let n = s.normal.norm();
        if n < 1e-9 {
            return Err(bad("zero normal"));
        }
        planes.push(Plane {
            point: s.point,
            normal: s.normal / n,
        });
    }
    Ok(planes)
}

impl AccelModel {
    /// The model of scenario accelerometer `a`, integrated at substep `h_sub`, s.
    fn new(a: &crate::scenario::Accelerometer, h_sub: f64) -> Self {
        let two_pi = 2.0 * std::f64::consts::PI;
        let [roll, pitch, yaw] = a.mounting_rpy_rad;
        let span = a.range_v[1] - a.range_v[0];
        AccelModel {
            gain: Vector3::from(a.sensitivity_v_per_mps2),
            offset: Vector3::from(a.offset_v),
            mounting_t: (a.mounting_rpy_rad != [0.0; 3]).then(|| {
                (rot_z(yaw) * rot_y(pitch) * rot_x(roll))
                    .to_rotation_matrix()
                    .into_inner()
                    .transpose()
            }),
            lever: (a.position_m != [0.0; 3]).then(|| Vector3::from(a.position_m)),
            filter: FirstOrder::new(two_pi * a.bandwidth_hz, h_sub),
            noise_std: a.noise_std_v,
            quantum: if a.adc_bits == 0 {
                0.0
            } else {
                span / ((2f64).powi(a.adc_bits as i32) - 1.0)
            },
            range: a.range_v,
        }
    }
}

impl Simulator {
    /// A simulator of `scenario` at rest at its initial pose, with the given screens, seeded with
    /// `scenario.seed`.
    pub fn new(scenario: &Scenario, screens: &[Plane]) -> Result<Self, SimError> {
        scenario.validate()?;
        let planes = unit_normal_screens(screens)?;

        let r = &scenario.robot;
        let two_pi = 2.0 * std::f64::consts::PI;
        let wn = Vector3::from(r.natural_freq_hz) * two_pi;
        let mass_eff = Vector3::from(r.effective_mass_kg);
        let zeta = Vector3::from(r.damping_ratio);
        let stiffness = mass_eff.component_mul(&wn.component_mul(&wn));
        let damping = (zeta.component_mul(&wn) * 2.0).component_mul(&mass_eff);
        let fs = &scenario.force_sensor;
        let h_sub = scenario.sample_period_s / f64::from(scenario.substeps);
        let accels: Vec<AccelModel> = scenario
            .accelerometer
            .iter()
            .map(|a| AccelModel::new(a, h_sub))
            .collect();
        let n_a = accels.len();
        let q0 = scenario.initial_orientation();
        let mut sim = Self {
            h: scenario.sample_period_s,
            substeps: scenario.substeps,
            h_sub,
            stiffness,
            damping,
            inv_mass: mass_eff.map(|m| {
                if r.flex_freq_hz > 0.0 {
                    Flex::inv_flange_mass(m)
                } else {
                    1.0 / m
                }
            }),
            integral_gain: r.integral_gain_per_s,
            coupling: (r.cross_coupling != IDENTITY)
                .then(|| Matrix3::from_fn(|i, j| r.cross_coupling[i][j])),
            anchor: scenario.initial_position(),
            payload: (!r.payload_compensated).then(|| gravity_world() * scenario.tool.mass_kg),
            flex: Flex::new(r, &stiffness, &damping)?,
            inv_tau: Vector3::from(r.prefilter_tau_s).map(|t| 1.0 / t),
            tool_mass: scenario.tool.mass_kg,
            tip: Vector3::from(scenario.tool.tip_offset_m),
            com: scenario.tool.com_offset_m.map(Vector3::from),
            compliance: scenario
                .tool
                .x_compliance
                .as_ref()
                .map(|c| (c.stiffness_n_per_m, c.damping_ns_per_m)),
            force_bias: Vector3::from(fs.bias_n),
            force_noise: fs.noise_std_n,
            force_quantum: fs.quantum_n,
            force_filter: FirstOrder::new(two_pi * fs.cutoff_hz, h_sub),
            torque_bias: Vector3::from(fs.torque_bias_nm),
            torque_noise: fs.torque_noise_std_nm,
            torque_quantum: fs.torque_quantum_nm,
            position_noise: r.position_noise_std_m,
            orient_omega: two_pi * r.orientation_freq_hz,
            orient_zeta: r.orientation_damping_ratio,
            screens: planes,
            screen_k: scenario.screen.stiffness_n_per_m,
            screen_d: scenario.screen.damping_ns_per_m,
            accels,
            steps: 0,
            x: State::zeros(),
            q: q0,
            rot: q0.to_rotation_matrix().into_inner(),
            omega: Vector3::zeros(),
            alpha: Vector3::zeros(),
            phys: Physics::default(),
            force_phys: Vector3::zeros(),
            torque_phys: Vector3::zeros(),
            accel_phys: vec![Vector3::zeros(); n_a],
            accel_prev: vec![Vector3::zeros(); n_a],
            force_filt: Vector3::zeros(),
            torque_filt: Vector3::zeros(),
            accel_filt: vec![Vector3::zeros(); n_a],
            force_delay: Delayed::new(0.0, h_sub, Vector3::zeros()),
            torque_delay: Delayed::new(0.0, h_sub, Vector3::zeros()),
            accel_delay: Vec::new(),
            measured: Sample::zeros(n_a),
            dropped: false,
            rng: ChaCha8Rng::seed_from_u64(scenario.seed),
            extra: ExtraNoise::new(scenario),
            faults: Vec::new(),
            delivered: Sample::zeros(n_a),
        };
        sim.faults = scenario
            .fault
            .iter()
            .map(|f| ActiveFault::new(f, scenario.sample_period_s, &sim.accels))
            .collect();
        let p0 = scenario.initial_position();
        sim.x.fixed_rows_mut::<3>(0).copy_from(&p0);
        sim.x.fixed_rows_mut::<3>(6).copy_from(&p0);
        if let Some((k_c, _)) = sim.compliance {
            // Static sag of the tool body under its weight along tool x.
            let e = sim.rot.column(0).into_owned();
            sim.x[9] = sim.tool_mass * gravity_world().dot(&e) / k_c;
        }
        sim.settle_under_load(&p0);
        let (_, phys) = sim.derivative(&sim.x, &p0);
        sim.phys = phys;
        sim.update_physical_signals();
        sim.force_filt = sim.force_phys;
        sim.torque_filt = sim.torque_phys;
        sim.accel_filt.copy_from_slice(&sim.accel_phys);
        sim.force_delay = Delayed::new(fs.latency_s, h_sub, sim.force_filt);
        sim.torque_delay = Delayed::new(fs.latency_s, h_sub, sim.torque_filt);
        sim.accel_delay = scenario
            .accelerometer
            .iter()
            .zip(&sim.accel_filt)
            .map(|(a, filt)| Delayed::new(a.latency_s, h_sub, *filt))
            .collect();
        sim.measure();
        Ok(sim)
    }

    /// Put the servo (and the structural mode) in static equilibrium about the reference `p0`
    /// under the load it carries: the uncompensated tool weight, if any.
    fn settle_under_load(&mut self, p0: &Vector3<f64>) {
        let load = self.payload.unwrap_or_else(Vector3::zeros);
        // The servo supplies −load: K (e + k_i z) = −load.
        let deflection = load.component_div(&self.stiffness);
        let mut servo_side = *p0;
        if self.integral_gain > 0.0 {
            let z = -deflection / self.integral_gain;
            self.x.fixed_rows_mut::<3>(INTEGRAL).copy_from(&z);
        } else {
            servo_side += deflection;
        }
        let flange = match &self.flex {
            Some(flex) => {
                self.x.fixed_rows_mut::<3>(MOTOR).copy_from(&servo_side);
                servo_side + load.component_div(&flex.stiffness)
            }
            None => servo_side,
        };
        self.x.fixed_rows_mut::<3>(0).copy_from(&flange);
    }

    /// Whether the sample of the current instant is missing from the log
    /// (`timing.drop_probability`); the reading itself is still delivered.
    pub fn sample_dropped(&self) -> bool {
        self.dropped
    }

    /// Current simulated time, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.h
    }

    /// The screens the simulator was given (unit normals).
    pub fn screens(&self) -> &[Plane] {
        &self.screens
    }

    /// Ground truth at the current instant (the instant of the last reading).
    pub fn truth(&self) -> GroundTruth {
        let f_world = self.phys.accel_tool - gravity_world();
        GroundTruth {
            contact_force_tool: self.q.inverse_transform_vector(&self.phys.contact_world),
            specific_force_tool: self.q.inverse_transform_vector(&f_world),
            accel_world: self.phys.accel_tool,
            position_world: self.x.fixed_rows::<3>(0).into_owned(),
        }
    }

    /// Contact force (tool on environment, world, N) at a contact point `c` moving at `vc`.
    #[inline]
    fn contact_force(&self, c: &Vector3<f64>, vc: &Vector3<f64>) -> Vector3<f64> {
        let mut force = Vector3::zeros();
        for plane in &self.screens {
            let depth = (plane.point - c).dot(&plane.normal);
            if depth > 0.0 {
                let push = self.screen_k * depth - self.screen_d * vc.dot(&plane.normal);
                if push > 0.0 {
                    force -= plane.normal * push;
                }
            }
        }
        force
    }

    /// State derivative and physical quantities at state `x` with reference `r`, at the current
    /// orientation and angular velocity.
    #[inline]
    fn derivative(&self, x: &State, r: &Vector3<f64>) -> (State, Physics) {
        let p = x.fixed_rows::<3>(0).into_owned();
        let v = x.fixed_rows::<3>(3).into_owned();
        let rf = x.fixed_rows::<3>(6).into_owned();
        let (slide, slide_rate) = (x[9], x[10]);
        let e = self.rot.column(0).into_owned();
        let tip_w = self.rot * self.tip;
        let c = p + e * slide + tip_w;
        let vc = v + e * slide_rate + self.omega.cross(&tip_w);
        let contact = self.contact_force(&c, &vc);
        let mut dx = State::zeros();
        let servo = self.drive(x, &rf, &mut dx);

        let (accel_flange, slide_accel) = match self.compliance {
            None => ((servo - contact).component_mul(&self.inv_mass), 0.0),
            Some((k_c, d_c)) => {
                // (diag(M) − m e eᵀ) p̈ = S − (I − e eᵀ) F − e (s + m e·g), by Sherman–Morrison.
                let m = self.tool_mass;
                let g = gravity_world();
                let spring = -(k_c * slide + d_c * slide_rate);
                let rhs = servo - (contact - e * e.dot(&contact)) - e * (spring + m * e.dot(&g));
                let minv_e = e.component_mul(&self.inv_mass);
                let minv_rhs = rhs.component_mul(&self.inv_mass);
                let a = minv_rhs + minv_e * (m * e.dot(&minv_rhs) / (1.0 - m * e.dot(&minv_e)));
                let slide_accel = (spring - e.dot(&contact)) / m + e.dot(&g) - e.dot(&a);
                (a, slide_accel)
            }
        };
        dx.fixed_rows_mut::<3>(0).copy_from(&v);
        dx.fixed_rows_mut::<3>(3).copy_from(&accel_flange);
        dx.fixed_rows_mut::<3>(6)
            .copy_from(&(r - rf).component_mul(&self.inv_tau));
        dx[9] = slide_rate;
        dx[10] = slide_accel;
        (
            dx,
            Physics {
                accel_tool: accel_flange + e * slide_accel,
                contact_world: contact,
            },
        )
    }

    /// The force driving the flange (world, N) at state `x` with prefiltered reference `rf`: the
    /// servo's, or with a structural mode the spring–damper's; with an uncompensated payload
    /// plus the tool's weight. Writes the derivatives of the integral and motor-side states.
    #[inline]
    fn drive(&self, x: &State, rf: &Vector3<f64>, dx: &mut State) -> Vector3<f64> {
        let p = x.fixed_rows::<3>(0).into_owned();
        let v = x.fixed_rows::<3>(3).into_owned();
        let (p_servo, v_servo) = match self.flex {
            None => (p, v),
            Some(_) => (
                x.fixed_rows::<3>(MOTOR).into_owned(),
                x.fixed_rows::<3>(MOTOR + 3).into_owned(),
            ),
        };
        let target = match &self.coupling {
            None => *rf,
            Some(c) => self.anchor + c * (rf - self.anchor),
        };
        let error = target - p_servo;
        let mut servo = self.stiffness.component_mul(&error) - self.damping.component_mul(&v_servo);
        if self.integral_gain > 0.0 {
            let z = x.fixed_rows::<3>(INTEGRAL).into_owned();
            servo += self.stiffness.component_mul(&z) * self.integral_gain;
            dx.fixed_rows_mut::<3>(INTEGRAL).copy_from(&error);
        }
        let mut drive = match &self.flex {
            None => servo,
            Some(flex) => {
                let spring = flex.stiffness.component_mul(&(p_servo - p))
                    + flex.damping.component_mul(&(v_servo - v));
                let motor_accel = (servo - spring).component_mul(&flex.inv_motor_mass);
                dx.fixed_rows_mut::<3>(MOTOR).copy_from(&v_servo);
                dx.fixed_rows_mut::<3>(MOTOR + 3).copy_from(&motor_accel);
                spring
            }
        };
        if let Some(weight) = &self.payload {
            drive += weight;
        }
        drive
    }

    /// Recompute the physical sensor signals from `self.phys` and the current state.
    #[inline]
    fn update_physical_signals(&mut self) {
        let rt = self.rot.transpose();
        let f_tool = rt * (self.phys.accel_tool - gravity_world());
        let contact_tool = rt * self.phys.contact_world;
        self.force_phys = f_tool * self.tool_mass + contact_tool + self.force_bias;
        if let Some(com) = self.com {
            let slide = Vector3::new(self.x[9], 0.0, 0.0);
            self.torque_phys = (com + slide).cross(&f_tool) * self.tool_mass
                + (self.tip + slide).cross(&contact_tool)
                + self.torque_bias;
        }
        for (phys, model) in self.accel_phys.iter_mut().zip(&self.accels) {
            let f_point = match &model.lever {
                None => f_tool,
                Some(r) => {
                    let r_w = self.rot * r;
                    let rotational =
                        self.alpha.cross(&r_w) + self.omega.cross(&self.omega.cross(&r_w));
                    f_tool + rt * rotational
                }
            };
            *phys = match &model.mounting_t {
                Some(m) => m * f_point,
                None => f_point,
            };
        }
    }

    /// Draw noise and quantise: the reading at the current instant.
    fn measure(&mut self) {
        let rng = &mut self.rng;
        let mut normal = || -> f64 { StandardNormal.sample(rng) };
        let out = &mut self.measured;
        out.t = self.steps as f64 * self.h;
        let encoder = if self.flex.is_some() { MOTOR } else { 0 };
        for i in 0..3 {
            out.position[i] = self.x[encoder + i] + self.position_noise * normal();
        }
        out.orientation = self.q;
        let force = self.force_delay.output(self.force_filt);
        for i in 0..3 {
            let v = force[i] + self.force_noise * normal();
            out.force[i] = quantise(v, self.force_quantum);
        }
        let torque = self.torque_delay.output(self.torque_filt);
        out.torque = match self.com {
            None => None,
            Some(_) => {
                let mut tq = Vector3::zeros();
                for i in 0..3 {
                    let v = torque[i] + self.torque_noise * normal();
                    tq[i] = quantise(v, self.torque_quantum);
                }
                Some(tq)
            }
        };
        for (((reading, filt), model), delay) in out
            .accelerometers
            .iter_mut()
            .zip(&self.accel_filt)
            .zip(&self.accels)
            .zip(&self.accel_delay)
        {
            let filt = delay.output(*filt);
            for i in 0..3 {
                let v = model.gain[i] * filt[i] + model.offset[i] + model.noise_std * normal();
                let [lo, hi] = model.range;
                let code = quantise(v - lo, model.quantum);
                reading[i] = (lo + code).clamp(lo, hi);
            }
        }
        self.measure_extras();
        if !self.faults.is_empty() {
            self.apply_faults();
        }
    }

    /// The scenario's faults on the reading of the current sample (`self.steps`): force and
    /// accelerometer channels changed in place (accelerometers kept within `range_v`); in a
    /// `gap` the sample is dropped from the log and the last reading before it delivered again.
    fn apply_faults(&mut self) {
        let k = self.steps;
        let t = k as f64 * self.h;
        let out = &mut self.measured;
        let mut gap = false;
        for fault in &mut self.faults {
            if k < fault.first || k >= fault.end {
                continue;
            }
            match fault.channel {
                FaultChannel::Force(i) => {
                    out.force[i] = fault.apply(k, t, out.force[i], 0.0);
                }
                FaultChannel::Accelerometer(j, i) => {
                    let model = &self.accels[j];
                    let [lo, hi] = model.range;
                    let v = fault.apply(k, t, out.accelerometers[j][i], model.offset[i]);
                    out.accelerometers[j][i] = v.clamp(lo, hi);
                }
                FaultChannel::Timing => gap = true,
            }
        }
        if gap {
            self.dropped = true;
            copy_sample(&self.delivered, &mut self.measured);
        } else {
            copy_sample(&self.measured, &mut self.delivered);
        }
    }

    /// The optional imperfections of a reading, each from its own generator stream: orientation
    /// noise, timestamp jitter, the drop flag.
    fn measure_extras(&mut self) {
        let extra = &mut self.extra;
        let out = &mut self.measured;
        self.dropped = false;
        if extra.orientation_std > 0.0 {
            let rng = &mut extra.orientation_rng;
            let n = Vector3::from_fn(|_, _| StandardNormal.sample(&mut *rng));
            out.orientation = UnitQuaternion::from_scaled_axis(n * extra.orientation_std) * self.q;
        }
        if extra.jitter_std > 0.0 {
            let z: f64 = StandardNormal.sample(&mut extra.jitter_rng);
            out.t += extra.jitter_std * z;
        }
        if extra.drop_probability > 0.0 {
            let u: f64 = StandardUniform.sample(&mut extra.drop_rng);
            self.dropped = u < extra.drop_probability;
        }
    }

    /// Advance the orientation servo by one substep (semi-implicit Euler). Once the rotation
    /// error and the angular velocity are both below 1e-10 (rad, rad/s) the orientation snaps to
    /// the target and stays there while the target holds.
    #[inline]
    fn step_orientation(&mut self, target: &UnitQuaternion<f64>) {
        if self.q == *target && self.omega == Vector3::zeros() {
            self.alpha = Vector3::zeros();
            return;
        }
        let error = (target * self.q.inverse()).scaled_axis();
        if error.norm() < SETTLED && self.omega.norm() < SETTLED {
            self.q = *target;
            self.rot = self.q.to_rotation_matrix().into_inner();
            self.omega = Vector3::zeros();
            self.alpha = Vector3::zeros();
            return;
        }
        let w = self.orient_omega;
        let alpha = error * (w * w) - self.omega * (2.0 * self.orient_zeta * w);
        self.alpha = alpha;
        self.omega += alpha * self.h_sub;
        self.q = UnitQuaternion::from_scaled_axis(self.omega * self.h_sub) * self.q;
        self.rot = self.q.to_rotation_matrix().into_inner();
    }

    /// Feed the current filtered outputs of one substep into the latency delay lines.
    #[inline]
    fn feed_delays(&mut self) {
        self.force_delay.feed(self.force_filt);
        self.torque_delay.feed(self.torque_filt);
        for (delay, filt) in self.accel_delay.iter_mut().zip(&self.accel_filt) {
            delay.feed(*filt);
        }
    }

    fn copy_measurement(&self, out: &mut Sample) {
        out.t = self.measured.t;
        out.position = self.measured.position;
        out.orientation = self.measured.orientation;
        out.force = self.measured.force;
        out.torque = self.measured.torque;
        if out.accelerometers.len() != self.accels.len() {
            out.accelerometers
                .resize(self.accels.len(), Vector3::zeros());
        }
        out.accelerometers
            .copy_from_slice(&self.measured.accelerometers);
    }
}

impl RobotCell for Simulator {
    fn sample_period(&self) -> f64 {
        self.h
    }

    fn accelerometer_count(&self) -> usize {
        self.accels.len()
    }

    fn read(&mut self, out: &mut Sample) -> Result<(), CellError> {
        self.copy_measurement(out);
        Ok(())
    }

    fn step(&mut self, command: &Command, out: &mut Sample) -> Result<(), CellError> {
        let t = self.time();
        let r = command.position_ref;
        let q_ref = command.orientation_ref;
        if !(r.iter().all(|v| v.is_finite()) && q_ref.coords.iter().all(|v| v.is_finite())) {
            return Err(CellError::InvalidCommand {
                t,
                reason: "non-finite position or orientation reference".to_string(),
            });
        }
        let hs = self.h_sub;
        // The first stage of each substep is the state derivative at the end of the previous
        // one (same state, orientation and angular velocity); only the prefilter term depends
        // on the reference, which changes at sample boundaries.
        let mut k1 = self.derivative(&self.x, &r).0;
        for _ in 0..self.substeps {
            let (k2, _) = self.derivative(&(self.x + k1 * (hs / 2.0)), &r);
            let (k3, _) = self.derivative(&(self.x + k2 * (hs / 2.0)), &r);
            let (k4, _) = self.derivative(&(self.x + k3 * hs), &r);
            self.x += (k1 + (k2 + k3) * 2.0 + k4) * (hs / 6.0);
            self.step_orientation(&q_ref);
            let (k_end, phys) = self.derivative(&self.x, &r);
            k1 = k_end;
            self.phys = phys;
            let (f0, t0) = (self.force_phys, self.torque_phys);
            self.accel_prev.copy_from_slice(&self.accel_phys);
            self.update_physical_signals();
            self.force_filter
                .advance(&mut self.force_filt, &f0, &self.force_phys);
            if self.com.is_some() {
                self.force_filter
                    .advance(&mut self.torque_filt, &t0, &self.torque_phys);
            }
            for (((filt, x0), x1), model) in self
                .accel_filt
                .iter_mut()
                .zip(&self.accel_prev)
                .zip(&self.accel_phys)
                .zip(&self.accels)
            {
                model.filter.advance(filt, x0, x1);
            }
            self.feed_delays();
        }
        if self.omega != Vector3::zeros() {
            self.q.renormalize_fast();
            self.rot = self.q.to_rotation_matrix().into_inner();
        }
        self.steps += 1;
        if !self.x.iter().all(|v| v.is_finite()) {
            return Err(CellError::Failure {
                t: self.time(),
                reason: "simulation state became non-finite".to_string(),
            });
        }
        self.measure();
        self.copy_measurement(out);
        Ok(())
    }
}

/// A program run on the simulator: the log, its ground truth and what the runner did.
#[derive(Clone, Debug)]
pub struct SimulatedRun {
    /// Measured signals, one row per command.
    pub log: crate::log::Log,
    /// Ground truth per row (see [`GroundTruth::COLUMNS`]).
    pub truth: Truth,
    /// Rows and robot time.
    pub summary: crate::program::RunSummary,
    /// Controller rows (from 0) left out of the log by `timing.drop_probability`, increasing.
    pub dropped_rows: Vec<usize>,
}

impl SimulatedRun {
    /// Keep the entries of a per-controller-row series (one entry per row of the summary, as a
    /// program records them) that the log kept.
    pub fn logged<T: Clone>(&self, per_row: &[T]) -> Vec<T> {
        let mut dropped = self.dropped_rows.iter().peekable();
        per_row
            .iter()
            .enumerate()
            .filter(|(k, _)| dropped.next_if_eq(&k).is_none())
            .map(|(_, v)| v.clone())
            .collect()
    }
}

/// Errors of [`simulate`].
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Cell(#[from] CellError),
    #[error(transparent)]
    Program(#[from] crate::program::ProgramError),
    #[error(transparent)]
    Log(#[from] crate::log::LogError),
}

/// Run a motion program on a fresh simulator of `scenario` and record every row with its ground
/// truth (rows the scenario's `timing.drop_probability` drops are left out of both; the summary
/// counts the controller's rows). `make_program(start, h)` builds the program from the cell's first reading; the
/// simulator is then given the program's screens.
pub fn simulate<P, F>(scenario: &Scenario, make_program: F) -> Result<SimulatedRun, SimulateError>
where
    P: crate::program::MotionProgram,
    F: FnOnce(&Sample, f64) -> Result<P, crate::program::ProgramError>,
{
    simulate_program(scenario, make_program).map(|(run, _)| run)
}

/// [`simulate`], also handing back the program after the run (for programs that record what
/// they computed, such as an online estimate).
pub fn simulate_program<P, F>(
    scenario: &Scenario,
    make_program: F,
) -> Result<(SimulatedRun, P), SimulateError>
where
    P: crate::program::MotionProgram,
    F: FnOnce(&Sample, f64) -> Result<P, crate::program::ProgramError>,
{
    let mut probe = Simulator::new(scenario, &[])?;
    let mut start = Sample::zeros(probe.accelerometer_count());
    probe.read(&mut start)?;
    // Programs plan from the cell's commanded start pose, not from a noisy reading of it: the
    // run then executes exactly the plan `forcefuse plan` exports for this scenario's cell.
    start.position = scenario.initial_position();
    start.orientation = scenario.initial_orientation();
    let mut program = make_program(&start, probe.sample_period())?;
    let mut sim = Simulator::new(scenario, program.screens())?;
    let mut builder = crate::log::LogBuilder::new(
        sim.accelerometer_count(),
        scenario.tool.com_offset_m.is_some(),
    );
    let mut truth = GroundTruth::empty_truth();
    let mut dropped_rows = Vec::new();
    let summary = crate::program::run(&mut sim, &mut program, |cell, sample, command, phase| {
        if cell.sample_dropped() {
            dropped_rows.push(builder.len() + dropped_rows.len());
            return Ok(());
        }
        builder.push(sample, command, phase.name())?;
        cell.truth().push_to(&mut truth);
        Ok::<(), SimulateError>(())
    })?;
    Ok((
        SimulatedRun {
            log: builder.finish(),
            truth,
            summary,
            dropped_rows,
        },
        program,
    ))
}
