//! The simulated robot cell (SPEC §7), one implementation of [`crate::cell::RobotCell`].
//!
//! Per world axis `i`, a position servo with reference prefilter:
//! `τ ṙ_f = r − r_f`, `M p̈ = K (r_f − p) − D ṗ − F_W`, `K = M ωn²`, `D = 2 ζ ωn M`,
//! integrated by RK4 on the whole state at `h / substeps`, the contact force evaluated inside each
//! stage. The servo compensates the tool's weight; `F_W` is the contact force (tool on
//! environment, world frame). The reference `r` is held over the sample period (zero-order hold).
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
//! - position: flange position plus encoder noise; orientation: exact.
//!
//! The first-order filters are advanced exactly for an input linear over each substep.
//! The orientation follows its reference through a second-order servo on the rotation error
//! `e = log(R_ref R⁻¹)` (world frame): `ω̇ = ω_o² e − 2 ζ_o ω_o ω`.
//!
//! Screens are planes from the motion program ([`Plane`]); each pushes the contact point out with
//! `max(0, k_e δ + d_e δ̇)` along its normal while the penetration `δ > 0`.
//!
//! Every random draw comes from one `ChaCha8Rng` seeded from the scenario: same scenario and seed
//! ⇒ the same samples, bit for bit.

use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::cell::Plane;
use crate::cell::{CellError, Command, RobotCell, Sample};
use crate::frames::{gravity_world, rot_x, rot_y, rot_z};
use crate::log::Truth;
use crate::scenario::{Scenario, ScenarioError};

/// Rotation error (rad) and angular velocity (rad/s) below which the orientation has settled.
const SETTLED: f64 = 1e-10;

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
/// its rate (tool x, m and m/s).
type State = SVector<f64, 11>;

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
    /// `1/M` per axis, 1/kg.
    inv_mass: Vector3<f64>,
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
    measured: Sample,
    rng: ChaCha8Rng,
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
            inv_mass: mass_eff.map(|m| 1.0 / m),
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
            phys: Physics::default(),
            force_phys: Vector3::zeros(),
            torque_phys: Vector3::zeros(),
            accel_phys: vec![Vector3::zeros(); n_a],
            accel_prev: vec![Vector3::zeros(); n_a],
            force_filt: Vector3::zeros(),
            torque_filt: Vector3::zeros(),
            accel_filt: vec![Vector3::zeros(); n_a],
            measured: Sample::zeros(n_a),
            rng: ChaCha8Rng::seed_from_u64(scenario.seed),
        };
        let p0 = scenario.initial_position();
        sim.x.fixed_rows_mut::<3>(0).copy_from(&p0);
        sim.x.fixed_rows_mut::<3>(6).copy_from(&p0);
        if let Some((k_c, _)) = sim.compliance {
            // Static sag of the tool body under its weight along tool x.
            let e = sim.rot.column(0).into_owned();
            sim.x[9] = sim.tool_mass * gravity_world().dot(&e) / k_c;
        }
        let (_, phys) = sim.derivative(&sim.x, &p0);
        sim.phys = phys;
        sim.update_physical_signals();
        sim.force_filt = sim.force_phys;
        sim.torque_filt = sim.torque_phys;
        sim.accel_filt.copy_from_slice(&sim.accel_phys);
        sim.measure();
        Ok(sim)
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
        let servo = self.stiffness.component_mul(&(rf - p)) - self.damping.component_mul(&v);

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
        let mut dx = State::zeros();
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
            *phys = match &model.mounting_t {
                Some(m) => m * f_tool,
                None => f_tool,
            };
        }
    }

    /// Draw noise and quantise: the reading at the current instant.
    fn measure(&mut self) {
        let rng = &mut self.rng;
        let mut normal = || -> f64 { StandardNormal.sample(rng) };
        let out = &mut self.measured;
        out.t = self.steps as f64 * self.h;
        for i in 0..3 {
            out.position[i] = self.x[i] + self.position_noise * normal();
        }
        out.orientation = self.q;
        for i in 0..3 {
            let v = self.force_filt[i] + self.force_noise * normal();
            out.force[i] = quantise(v, self.force_quantum);
        }
        out.torque = match self.com {
            None => None,
            Some(_) => {
                let mut tq = Vector3::zeros();
                for i in 0..3 {
                    let v = self.torque_filt[i] + self.torque_noise * normal();
                    tq[i] = quantise(v, self.torque_quantum);
                }
                Some(tq)
            }
        };
        for ((reading, filt), model) in out
            .accelerometers
            .iter_mut()
            .zip(&self.accel_filt)
            .zip(&self.accels)
        {
            for i in 0..3 {
                let v = model.gain[i] * filt[i] + model.offset[i] + model.noise_std * normal();
                let [lo, hi] = model.range;
                let code = quantise(v - lo, model.quantum);
                reading[i] = (lo + code).clamp(lo, hi);
            }
        }
    }

    /// Advance the orientation servo by one substep (semi-implicit Euler). Once the rotation
    /// error and the angular velocity are both below 1e-10 (rad, rad/s) the orientation snaps to
    /// the target and stays there while the target holds.
    #[inline]
    fn step_orientation(&mut self, target: &UnitQuaternion<f64>) {
        if self.q == *target && self.omega == Vector3::zeros() {
            return;
        }
        let error = (target * self.q.inverse()).scaled_axis();
        if error.norm() < SETTLED && self.omega.norm() < SETTLED {
            self.q = *target;
            self.rot = self.q.to_rotation_matrix().into_inner();
            self.omega = Vector3::zeros();
            return;
        }
        let w = self.orient_omega;
        let alpha = error * (w * w) - self.omega * (2.0 * self.orient_zeta * w);
        self.omega += alpha * self.h_sub;
        self.q = UnitQuaternion::from_scaled_axis(self.omega * self.h_sub) * self.q;
        self.rot = self.q.to_rotation_matrix().into_inner();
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
/// truth. `make_program(start, h)` builds the program from the cell's first reading; the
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
    let summary = crate::program::run(&mut sim, &mut program, |cell, sample, command, phase| {
        builder.push(sample, command, phase.name())?;
        cell.truth().push_to(&mut truth);
        Ok::<(), SimulateError>(())
    })?;
    Ok((
        SimulatedRun {
            log: builder.finish(),
            truth,
            summary,
        },
        program,
    ))
}
