//! The simulated cell's scenario file (SPEC §7).
//!
//! A scenario is a TOML file. The keys of SPEC §7 are required; every further key is optional
//! with a default, so a file with exactly the SPEC keys is valid. Unknown keys are an error.
//! [`Scenario::validate`] checks every value and names the offending key.
//!
//! Units are in the key names (`_kg`, `_s`, `_hz`, `_n`, `_v`, …). Vectors of three are per
//! world axis `x, y, z` (`[robot]`), per tool axis (`[tool]`, `[force_sensor]`) or per
//! accelerometer axis (`[[accelerometer]]`).

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The paper's cell (SPEC §7 values, two accelerometers), embedded from `scenarios/default.toml`.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../scenarios/default.toml");

/// A scenario could not be read or is invalid.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML for a scenario (syntax, unknown key, missing key, wrong type).
    #[error("invalid scenario file: {0}")]
    Parse(String),
    /// A value is out of its domain.
    #[error("invalid scenario value `{key}`: {reason}")]
    Invalid { key: String, reason: String },
}

/// A complete description of the simulated cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Seed of the noise generator (ChaCha8).
    pub seed: u64,
    /// Sample period `h`, s.
    pub sample_period_s: f64,
    /// Integration substeps per sample period.
    pub substeps: u32,
    /// The tool carried by the force sensor.
    pub tool: Tool,
    /// The wrist force(/torque) sensor.
    pub force_sensor: ForceSensor,
    /// Accelerometers on the tool, one table each, at least one.
    pub accelerometer: Vec<Accelerometer>,
    /// The position-controlled robot, per world axis.
    pub robot: Robot,
    /// Contact properties of every screen a motion program places.
    pub screen: Screen,
}

/// The tool.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tool {
    /// Tool mass `m` seen by the force sensor, kg.
    pub mass_kg: f64,
    /// Centre of mass, tool frame, m. When given, the sensor also reports torques.
    #[serde(default)]
    pub com_offset_m: Option<[f64; 3]>,
    /// Contact point (tool tip), tool frame, m.
    #[serde(default)]
    pub tip_offset_m: [f64; 3],
    /// Optional compliance of the tool along tool x between sensor and tool body (the paper's
    /// Optidrive). Off when absent: the tool is rigid with the flange.
    #[serde(default)]
    pub x_compliance: Option<Compliance>,
}

/// A spring–damper along tool x between the force sensor and the tool body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Compliance {
    /// Spring stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Damping, N·s/m.
    pub damping_ns_per_m: f64,
}

/// The wrist force/torque sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceSensor {
    /// Force bias `b`, tool frame, N.
    pub bias_n: [f64; 3],
    /// Force noise, standard deviation per logged sample and axis, N.
    pub noise_std_n: f64,
    /// Force quantum (resolution), N; 0 turns quantisation off.
    #[serde(default = "default_force_quantum")]
    pub quantum_n: f64,
    /// Cut-off of the first-order anti-alias filter on the physical signal, Hz.
    #[serde(default = "default_anti_alias")]
    pub cutoff_hz: f64,
    /// Torque bias, tool frame, N·m (torques are reported only with `tool.com_offset_m`).
    #[serde(default)]
    pub torque_bias_nm: [f64; 3],
    /// Torque noise, standard deviation per logged sample and axis, N·m.
    #[serde(default = "default_torque_noise")]
    pub torque_noise_std_nm: f64,
    /// Torque quantum, N·m; 0 turns quantisation off.
    #[serde(default = "default_torque_quantum")]
    pub torque_quantum_nm: f64,
}

/// One accelerometer: `V = K_g R_TAᵀ f + V_0 + noise`, per axis of its own frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Accelerometer {
    /// Diagonal sensitivity `K_g`, V/(m/s²).
    pub sensitivity_v_per_mps2: [f64; 3],
    /// Zero offset `V_0`, V.
    pub offset_v: [f64; 3],
    /// Noise, standard deviation per logged sample and axis, V.
    pub noise_std_v: f64,
    /// Bandwidth of the first-order response, Hz.
    #[serde(default = "default_accel_bandwidth")]
    pub bandwidth_hz: f64,
    /// ADC resolution in bits over `range_v`; 0 turns quantisation off (saturation stays).
    #[serde(default = "default_adc_bits")]
    pub adc_bits: u32,
    /// Output range `[low, high]`, V; the output saturates at both ends.
    #[serde(default = "default_range")]
    pub range_v: [f64; 2],
    /// Mounting rotation `R_TA` as roll, pitch, yaw (`Rz(yaw)·Ry(pitch)·Rx(roll)`), rad.
    #[serde(default)]
    pub mounting_rpy_rad: [f64; 3],
}

/// The position-controlled robot: per world axis a servo with reference prefilter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// Servo natural frequency `ωn/2π`, Hz.
    pub natural_freq_hz: [f64; 3],
    /// Servo damping ratio `ζ`.
    pub damping_ratio: [f64; 3],
    /// Reference prefilter time constant `τ`, s.
    pub prefilter_tau_s: [f64; 3],
    /// Effective moving mass `M` (robot with tool), kg.
    pub effective_mass_kg: [f64; 3],
    /// Encoder noise on the measured position, standard deviation per sample and axis, m.
    pub position_noise_std_m: f64,
    /// Natural frequency of the orientation servo, Hz.
    #[serde(default = "default_orientation_freq")]
    pub orientation_freq_hz: f64,
    /// Damping ratio of the orientation servo.
    #[serde(default = "default_orientation_damping")]
    pub orientation_damping_ratio: f64,
    /// Initial position of the tool-frame origin, world, m.
    #[serde(default = "default_initial_position")]
    pub initial_position_m: [f64; 3],
    /// Initial orientation `R_WT` as a unit quaternion `[w, x, y, z]` (default: pose B, tool
    /// pointing down).
    #[serde(default = "default_initial_orientation")]
    pub initial_orientation_wxyz: [f64; 4],
}

/// Contact properties of the screens (their placement belongs to the motion program).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Screen {
    /// Normal stiffness `k_e`, N/m.
    pub stiffness_n_per_m: f64,
    /// Normal damping `d_e`, N·s/m.
    pub damping_ns_per_m: f64,
}

fn default_force_quantum() -> f64 {
    1.0 / 40.0
}
fn default_anti_alias() -> f64 {
    200.0
}
fn default_torque_noise() -> f64 {
    0.01
}
fn default_torque_quantum() -> f64 {
    1.0 / 800.0
}
fn default_accel_bandwidth() -> f64 {
    500.0
}
fn default_adc_bits() -> u32 {
    16
}
fn default_range() -> [f64; 2] {
    [0.0, 5.0]
}
fn default_orientation_freq() -> f64 {
    1.5
}
fn default_orientation_damping() -> f64 {
    1.0
}
fn default_initial_position() -> [f64; 3] {
    [0.8, 0.0, 0.6]
}
fn default_initial_orientation() -> [f64; 4] {
    [0.0, 1.0, 0.0, 0.0]
}

/// Largest `ω·h/substeps` accepted for the fastest mode, keeping RK4 accurate.
const MAX_OMEGA_SUBSTEP: f64 = 0.5;

fn invalid(key: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

fn finite(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be finite, got {v}")))
    }
}

fn positive(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if finite(key, v)? > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be > 0, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if finite(key, v)? >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be ≥ 0, got {v}")))
    }
}

fn each(
    key: &str,
    values: &[f64],
    check: fn(&str, f64) -> Result<f64, ScenarioError>,
) -> Result<(), ScenarioError> {
    for (i, &v) in values.iter().enumerate() {
        check(&format!("{key}[{i}]"), v)?;
    }
    Ok(())
}

impl Scenario {
    /// Parse and validate a scenario from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Read, parse and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The embedded default scenario: the paper's cell with two accelerometers.
    pub fn paper_default() -> Self {
        // The embedded file is checked by the test suite; failing here is a build defect.
        Self::from_toml_str(DEFAULT_SCENARIO_TOML).expect("embedded default scenario is valid")
    }

    /// Initial orientation `R_WT` (validated unit quaternion).
    pub fn initial_orientation(&self) -> UnitQuaternion<f64> {
        let [w, x, y, z] = self.robot.initial_orientation_wxyz;
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
    }

    /// Initial position of the tool-frame origin, world, m.
    pub fn initial_position(&self) -> Vector3<f64> {
        Vector3::from(self.robot.initial_position_m)
    }

    /// Check every value; the error names the offending key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        positive("sample_period_s", self.sample_period_s)?;
        if self.substeps == 0 {
            return Err(invalid("substeps", "must be ≥ 1"));
        }
        self.validate_tool()?;
        self.validate_force_sensor()?;
        if self.accelerometer.is_empty() {
            return Err(invalid(
                "accelerometer",
                "at least one [[accelerometer]] table is required",
            ));
        }
        for (j, a) in self.accelerometer.iter().enumerate() {
            a.validate(j)?;
        }
        self.validate_robot()?;
        positive("screen.stiffness_n_per_m", self.screen.stiffness_n_per_m)?;
        non_negative("screen.damping_ns_per_m", self.screen.damping_ns_per_m)?;
        self.validate_compliance()?;
        self.validate_substeps()
    }

    fn validate_tool(&self) -> Result<(), ScenarioError> {
        let tool = &self.tool;
        positive("tool.mass_kg", tool.mass_kg)?;
        if let Some(c) = &tool.com_offset_m {
            each("tool.com_offset_m", c, finite)?;
        }
        each("tool.tip_offset_m", &tool.tip_offset_m, finite)
    }

    fn validate_force_sensor(&self) -> Result<(), ScenarioError> {
        let fs = &self.force_sensor;
        each("force_sensor.bias_n", &fs.bias_n, finite)?;
        non_negative("force_sensor.noise_std_n", fs.noise_std_n)?;
        non_negative("force_sensor.quantum_n", fs.quantum_n)?;
        positive("force_sensor.cutoff_hz", fs.cutoff_hz)?;
        each("force_sensor.torque_bias_nm", &fs.torque_bias_nm, finite)?;
        non_negative("force_sensor.torque_noise_std_nm", fs.torque_noise_std_nm)?;
        non_negative("force_sensor.torque_quantum_nm", fs.torque_quantum_nm)?;
        Ok(())
    }

    fn validate_robot(&self) -> Result<(), ScenarioError> {
        let r = &self.robot;
        each("robot.natural_freq_hz", &r.natural_freq_hz, positive)?;
        each("robot.damping_ratio", &r.damping_ratio, positive)?;
        each("robot.prefilter_tau_s", &r.prefilter_tau_s, positive)?;
        each("robot.effective_mass_kg", &r.effective_mass_kg, positive)?;
        non_negative("robot.position_noise_std_m", r.position_noise_std_m)?;
        positive("robot.orientation_freq_hz", r.orientation_freq_hz)?;
        positive(
            "robot.orientation_damping_ratio",
            r.orientation_damping_ratio,
        )?;
        each("robot.initial_position_m", &r.initial_position_m, finite)?;
        each(
            "robot.initial_orientation_wxyz",
            &r.initial_orientation_wxyz,
            finite,
        )?;
        let qn = r
            .initial_orientation_wxyz
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        if (qn - 1.0).abs() > 1e-6 {
            return Err(invalid(
                "robot.initial_orientation_wxyz",
                format!("must be a unit quaternion, norm is {qn}"),
            ));
        }
        Ok(())
    }

    fn validate_compliance(&self) -> Result<(), ScenarioError> {
        let Some(c) = &self.tool.x_compliance else {
            return Ok(());
        };
        positive("tool.x_compliance.stiffness_n_per_m", c.stiffness_n_per_m)?;
        positive("tool.x_compliance.damping_ns_per_m", c.damping_ns_per_m)?;
        // The flange side keeps a positive mass: M − m > 0 on every axis.
        for (i, &m_eff) in self.robot.effective_mass_kg.iter().enumerate() {
            if m_eff <= self.tool.mass_kg {
                return Err(invalid(
                    &format!("robot.effective_mass_kg[{i}]"),
                    format!(
                        "must exceed tool.mass_kg ({}) when tool.x_compliance is on",
                        self.tool.mass_kg
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The integration must resolve the fastest mode of the cell.
    fn validate_substeps(&self) -> Result<(), ScenarioError> {
        let (r, tool) = (&self.robot, &self.tool);
        let h_sub = self.sample_period_s / f64::from(self.substeps);
        let mut omega_max = 2.0 * std::f64::consts::PI * r.orientation_freq_hz;
        for i in 0..3 {
            let wn = 2.0 * std::f64::consts::PI * r.natural_freq_hz[i];
            let m_min = r.effective_mass_kg[i].min(tool.mass_kg);
            let contact = (self.screen.stiffness_n_per_m / m_min).sqrt();
            omega_max = omega_max
                .max(wn * (1.0 + r.damping_ratio[i]))
                .max(1.0 / r.prefilter_tau_s[i])
                .max(contact);
        }
        if let Some(c) = &tool.x_compliance {
            omega_max = omega_max
                .max((c.stiffness_n_per_m / tool.mass_kg).sqrt())
                .max(c.damping_ns_per_m / tool.mass_kg);
        }
        if omega_max * h_sub > MAX_OMEGA_SUBSTEP {
            return Err(invalid(
                "substeps",
                format!(
                    "{} substeps are too few: the fastest mode ({omega_max:.1} rad/s) needs \
                     sample_period_s/substeps ≤ {:.3e} s",
                    self.substeps,
                    MAX_OMEGA_SUBSTEP / omega_max
                ),
            ));
        }
        Ok(())
    }
}

impl Accelerometer {
    /// Check accelerometer `j`'s values; the error names the key `accelerometer[j].…`.
    fn validate(&self, j: usize) -> Result<(), ScenarioError> {
        let a = self;
        let key = |name: &str| format!("accelerometer[{j}].{name}");
        for (i, &k) in a.sensitivity_v_per_mps2.iter().enumerate() {
            let name = format!("{}[{i}]", key("sensitivity_v_per_mps2"));
            if finite(&name, k)? == 0.0 {
                return Err(invalid(&name, "must be non-zero"));
            }
        }
        non_negative(&key("noise_std_v"), a.noise_std_v)?;
        positive(&key("bandwidth_hz"), a.bandwidth_hz)?;
        if a.adc_bits > 32 {
            return Err(invalid(
                &key("adc_bits"),
                format!("must be ≤ 32, got {}", a.adc_bits),
            ));
        }
        each(&key("range_v"), &a.range_v, finite)?;
        let [lo, hi] = a.range_v;
        if lo >= hi {
            return Err(invalid(
                &key("range_v"),
                format!("low end {lo} must be below high end {hi}"),
            ));
        }
        for (i, &v0) in a.offset_v.iter().enumerate() {
            let name = format!("{}[{i}]", key("offset_v"));
            if !(lo..=hi).contains(&finite(&name, v0)?) {
                return Err(invalid(&name, format!("{v0} V lies outside range_v")));
            }
        }
        each(&key("mounting_rpy_rad"), &a.mounting_rpy_rad, finite)
    }
}
