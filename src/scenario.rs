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

/// The paper's cell as its Fig. 2 builds it: the default cell with the compliant tool mount
/// (the Optidrive, `[tool.x_compliance]`) between the wrist sensor and the tool body, embedded
/// from `scenarios/paper_cell.toml`. The demo runs it beside the rigid default cell.
pub const PAPER_CELL_SCENARIO_TOML: &str = include_str!("../scenarios/paper_cell.toml");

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
    /// Timestamps and dropped samples of the log (default: exact stamps, nothing dropped).
    #[serde(default)]
    pub timing: Timing,
    /// Faults injected into the sensor signals (`[[fault]]` tables, none by default). See
    /// [`Fault`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fault: Vec<Fault>,
}

/// What a [`Fault`] does to its channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Accelerometer channel: the output is a constant, `value_v` (default: the channel's
    /// `offset_v`), whatever the motion.
    Dead,
    /// Accelerometer channel: the output holds the reading of the first sample of the window.
    Stuck,
    /// Force channel (`value_n`, N) or accelerometer channel (`value_v`, V, clipped to
    /// `range_v`): every sample of the window reads that value.
    Spike,
    /// Force channel: the reading is clipped to `±level_n` N. Accelerometer channel: clipped to
    /// `offset_v ± level_v` V.
    Saturated,
    /// Accelerometer channel: `rate_v_per_s · (t − start_s)` V is added to the reading.
    Drift,
    /// Channel `timing`: the samples of the window are missing from the log (at most two in a
    /// row, what the log format tolerates) and the cell delivers the last reading before the
    /// window again in their place, its time stamp unchanged (a late, stale sample).
    Gap,
}

impl FaultKind {
    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Dead => "dead",
            FaultKind::Stuck => "stuck",
            FaultKind::Spike => "spike",
            FaultKind::Saturated => "saturated",
            FaultKind::Drift => "drift",
            FaultKind::Gap => "gap",
        }
    }
}

/// One fault in the sensor signals over a window of time (a `[[fault]]` table).
///
/// The window holds the samples whose sampling instant `k·h` lies in
/// `[start_s, start_s + duration_s)`; `duration_s = inf` lasts to the end of the run. Faults act
/// on the logged reading only (after noise and quantisation): the physics and the ground truth
/// are untouched, and no random draw is added or skipped, so outside the window the readings are
/// those of the same scenario without the fault, bit for bit (in an open-loop program).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// `force_x`, `force_y`, `force_z`; `accelerometer{j}_x|y|z` (`j` from 1); or `timing`.
    pub channel: String,
    /// What happens: `dead`, `stuck`, `spike`, `saturated`, `drift` (accelerometer channels);
    /// `saturated`, `spike` (force channels); `gap` (`timing`).
    pub kind: FaultKind,
    /// Start of the window, s from the start of the run.
    pub start_s: f64,
    /// Length of the window, s (`inf`: to the end).
    pub duration_s: f64,
    /// Spike on a force channel: the reading during the window, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_n: Option<f64>,
    /// Spike or dead accelerometer channel: the output during the window, V.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_v: Option<f64>,
    /// Saturated force channel: the clipping level, N (the reading stays within `±level_n`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level_n: Option<f64>,
    /// Saturated accelerometer channel: the clipping half-span about the channel's `offset_v`,
    /// V.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level_v: Option<f64>,
    /// Drifting accelerometer channel: the drift rate, V/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_v_per_s: Option<f64>,
}

/// The signal a [`Fault`] acts on, parsed from its `channel`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultChannel {
    /// Force-sensor axis 0, 1, 2 (tool x, y, z).
    Force(usize),
    /// Accelerometer `j` (from 0), axis 0, 1, 2 of its own frame.
    Accelerometer(usize, usize),
    /// The sample stream itself.
    Timing,
}

impl FaultChannel {
    /// Parse a channel name (`force_x`, `accelerometer2_z`, `timing`); None when it names none.
    pub fn parse(name: &str) -> Option<Self> {
        let axis = |a: &str| ["x", "y", "z"].iter().position(|n| *n == a);
        if name == "timing" {
            return Some(Self::Timing);
        }
        if let Some(a) = name.strip_prefix("force_") {
            return axis(a).map(Self::Force);
        }
        let rest = name.strip_prefix("accelerometer")?;
        let (j, a) = rest.split_once('_')?;
        if j.is_empty() || !j.bytes().all(|b| b.is_ascii_digit()) || j.starts_with('0') {
            return None;
        }
        let j: usize = j.parse().ok()?;
        Some(Self::Accelerometer(j - 1, axis(a)?))
    }
}

impl Fault {
    /// The channel, once validated.
    pub fn parsed_channel(&self) -> Option<FaultChannel> {
        FaultChannel::parse(&self.channel)
    }

    /// The samples of the window at sample period `h` (s): indices `k` (sample `k` taken at
    /// `k·h`, the initial reading `k = 0`) with `first ≤ k < end`; `end = u64::MAX` for an
    /// endless window. Instants within 1e-9 h of an end count as on it.
    pub fn sample_window(&self, h: f64) -> (u64, u64) {
        let index = |t: f64| {
            let k = (t / h - 1e-9).ceil().max(0.0);
            if k >= u64::MAX as f64 {
                u64::MAX
            } else {
                k as u64
            }
        };
        let first = index(self.start_s);
        let end = if self.duration_s.is_infinite() {
            u64::MAX
        } else {
            index(self.start_s + self.duration_s)
        };
        (first, end)
    }

    /// Check fault `i` of a scenario with `accelerometers` accelerometers sampled at `h`; the
    /// error names the key `fault[i].…`.
    fn validate(&self, i: usize, accelerometers: usize, h: f64) -> Result<(), ScenarioError> {
        let key = |name: &str| format!("fault[{i}].{name}");
        let channel = self.parsed_channel().ok_or_else(|| {
            invalid(
                &key("channel"),
                format!(
                    "`{}` is not a channel: use force_x, force_y, force_z, accelerometer{{j}}_x|y|z (j from 1) or timing",
                    self.channel
                ),
            )
        })?;
        if let FaultChannel::Accelerometer(j, _) = channel
            && j >= accelerometers
        {
            return Err(invalid(
                &key("channel"),
                format!(
                    "`{}` names accelerometer {}, the scenario has {accelerometers}",
                    self.channel,
                    j + 1
                ),
            ));
        }
        use FaultKind::*;
        let allowed: &[FaultKind] = match channel {
            FaultChannel::Force(_) => &[Saturated, Spike],
            FaultChannel::Accelerometer(..) => &[Dead, Stuck, Spike, Saturated, Drift],
            FaultChannel::Timing => &[Gap],
        };
        if !allowed.contains(&self.kind) {
            let names: Vec<&str> = allowed.iter().map(|k| k.name()).collect();
            return Err(invalid(
                &key("kind"),
                format!(
                    "`{}` does not apply to channel `{}`: use {}",
                    self.kind.name(),
                    self.channel,
                    names.join(", ")
                ),
            ));
        }
        non_negative(&key("start_s"), self.start_s)?;
        if self.duration_s.is_nan() || self.duration_s <= 0.0 {
            return Err(invalid(
                &key("duration_s"),
                format!("must be > 0 (inf: to the end), got {}", self.duration_s),
            ));
        }
        let (first, end) = self.sample_window(h);
        if first >= end {
            return Err(invalid(
                &key("duration_s"),
                format!(
                    "the window [{}, {}) s holds no sampling instant k·h (h = {h} s): lengthen it",
                    self.start_s,
                    self.start_s + self.duration_s
                ),
            ));
        }
        // Which parameter the kind takes on this channel, and whether it is required.
        let force = matches!(channel, FaultChannel::Force(_));
        let wanted: Option<(&str, bool)> = match self.kind {
            Spike if force => Some(("value_n", true)),
            Spike => Some(("value_v", true)),
            Dead => Some(("value_v", false)),
            Saturated if force => Some(("level_n", true)),
            Saturated => Some(("level_v", true)),
            Drift => Some(("rate_v_per_s", true)),
            Stuck | Gap => None,
        };
        let given = [
            ("value_n", self.value_n),
            ("value_v", self.value_v),
            ("level_n", self.level_n),
            ("level_v", self.level_v),
            ("rate_v_per_s", self.rate_v_per_s),
        ];
        for (name, value) in given {
            let is_wanted = wanted.is_some_and(|(w, _)| w == name);
            match value {
                Some(_) if !is_wanted => {
                    return Err(invalid(
                        &key(name),
                        format!(
                            "does not apply to a `{}` fault on `{}`{}",
                            self.kind.name(),
                            self.channel,
                            match wanted {
                                Some((w, _)) => format!(" (it takes `{w}`)"),
                                None => " (it takes no parameter)".to_string(),
                            }
                        ),
                    ));
                }
                Some(v) => {
                    finite(&key(name), v)?;
                    if name.starts_with("level") && v <= 0.0 {
                        return Err(invalid(&key(name), format!("must be > 0, got {v}")));
                    }
                }
                None => {}
            }
        }
        if let Some((name, true)) = wanted
            && given.iter().any(|&(n, v)| n == name && v.is_none())
        {
            return Err(invalid(
                &key(name),
                format!(
                    "a `{}` fault on `{}` needs `{name}`",
                    self.kind.name(),
                    self.channel
                ),
            ));
        }
        if self.kind == Gap {
            if first == 0 {
                return Err(invalid(
                    &key("start_s"),
                    "a gap cannot hold the first sample (t = 0): nothing before it to deliver",
                ));
            }
            if end - first > MAX_GAP_SAMPLES {
                return Err(invalid(
                    &key("duration_s"),
                    format!(
                        "the gap holds {} samples; the log format tolerates at most \
                         {MAX_GAP_SAMPLES} missing in a row (docs/log-format.md): shorten it",
                        end.saturating_sub(first)
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Imperfections of the sample stream a real cell's log shows.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Timestamp jitter, s: each logged `t` is the true sampling instant `k·h` plus Gaussian noise
    /// of this standard deviation. Only the stamp jitters; the sensors are still sampled at
    /// `k·h`. Must stay below `sample_period_s / 10` so that stamps keep their order.
    #[serde(default)]
    pub jitter_std_s: f64,
    /// Probability that a sample is missing from the log, each sample independently. The
    /// controller still receives it and the cell still steps; only the log row is absent (the
    /// log then has isolated time gaps: readers report them, the calibration puts the samples
    /// back by interpolation, the observer coasts through them).
    #[serde(default)]
    pub drop_probability: f64,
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
    /// Output latency, s: a pure delay of the filtered signal, rounded to the nearest
    /// integration substep (`sample_period_s / substeps`), before noise and quantisation.
    #[serde(default)]
    pub latency_s: f64,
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
    /// Output latency, s: a pure delay of the filtered signal, rounded to the nearest
    /// integration substep, before noise and quantisation.
    #[serde(default)]
    pub latency_s: f64,
    /// Where the accelerometer sits on the tool body, tool frame, m: it measures the specific
    /// force of that point, `ω×(ω×r) + α×r` of the tool's rotation included.
    #[serde(default)]
    pub position_m: [f64; 3],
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
    /// Integral gain `k_i` of the servo, 1/s: the servo force is `K (e + k_i ∫e dt) − D ṗ` on the
    /// position error `e`, so a constant load leaves no static deflection. 0: no integral action.
    /// Must stay below `2 ζ ωn` on every axis (stability of the third-order loop).
    #[serde(default)]
    pub integral_gain_per_s: f64,
    /// Cross coupling `C` of the Cartesian response (rows: world axis moved, columns: world axis
    /// commanded): the servo tracks `p₀ + C (r_f − p₀)`, `p₀` the initial position, so a step on
    /// one axis moves the others by `C`'s off-diagonal fraction at steady state. Identity:
    /// decoupled. Must lie within 0.5 (Frobenius) of the identity, which keeps it invertible.
    #[serde(default = "default_cross_coupling")]
    pub cross_coupling: [[f64; 3]; 3],
    /// Whether the servo's gravity model includes the tool. `false`: the tool's weight `m g_W`
    /// loads the servo, which sags by `m g/K` along gravity (the orientation servo stays ideal).
    #[serde(default = "default_true")]
    pub payload_compensated: bool,
    /// Structural mode between the motor side and the flange, Hz (0: rigid). The effective mass
    /// splits into a motor side `3M/4` (servo, encoders) and a flange side `M/4` (wrist, sensor,
    /// tool; it must exceed `tool.mass_kg`), joined by a spring–damper whose stiffness puts the
    /// damped frequency of the two-mass system's upper mode at this frequency. The logged
    /// position is then the motor side's. Must be at least `1.5 · natural_freq_hz` on every
    /// axis.
    #[serde(default)]
    pub flex_freq_hz: f64,
    /// Damping ratio of the structural spring–damper: `d = 2 ζ ω μ`, `μ = 3M/16` the reduced
    /// mass of the two sides (the servo's damping adds to the mode's).
    #[serde(default = "default_flex_damping")]
    pub flex_damping_ratio: f64,
    /// Noise on the measured orientation, rad: a small rotation `exp([n]×)` (world frame) applied
    /// to each sample, `n` Gaussian with this standard deviation per axis.
    #[serde(default)]
    pub orientation_noise_std_rad: f64,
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
fn default_cross_coupling() -> [[f64; 3]; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
}
fn default_true() -> bool {
    true
}
fn default_flex_damping() -> f64 {
    0.05
}

/// Largest latency accepted, s (the delay lines are allocated once).
const MAX_LATENCY_S: f64 = 1.0;
/// Largest Frobenius distance of `robot.cross_coupling` from the identity.
const MAX_COUPLING: f64 = 0.5;

/// Smallest and largest sample period accepted, s: the log holds one row per sample.
const MIN_SAMPLE_PERIOD_S: f64 = 1e-4;
const MAX_SAMPLE_PERIOD_S: f64 = 1.0;
/// Most integration substeps per sample, and per simulated second (the work of a run).
const MAX_SUBSTEPS: u32 = 10_000;
const MAX_SUBSTEPS_PER_S: f64 = 1e6;

/// Most samples a `gap` fault (or several joined) may remove in a row: what the log tolerates.
const MAX_GAP_SAMPLES: u64 = 2;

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

fn latency(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if non_negative(key, v)? <= MAX_LATENCY_S {
        Ok(v)
    } else {
        Err(invalid(
            key,
            format!("must be ≤ {MAX_LATENCY_S} s, got {v}"),
        ))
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

    /// The embedded paper cell with the compliant tool mount ([`PAPER_CELL_SCENARIO_TOML`]).
    pub fn paper_cell() -> Self {
        // Checked by the test suite like the default; failing here is a build defect.
        Self::from_toml_str(PAPER_CELL_SCENARIO_TOML).expect("embedded paper cell is valid")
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

    /// The `[[fault]]` entries, and gaps that join into too long a run of missing samples.
    fn validate_faults(&self) -> Result<(), ScenarioError> {
        let h = self.sample_period_s;
        for (i, fault) in self.fault.iter().enumerate() {
            fault.validate(i, self.accelerometer.len(), h)?;
        }
        let mut gaps: Vec<(usize, (u64, u64))> = self
            .fault
            .iter()
            .enumerate()
            .filter(|(_, f)| f.kind == FaultKind::Gap)
            .map(|(i, f)| (i, f.sample_window(h)))
            .collect();
        gaps.sort_by_key(|(_, w)| *w);
        let mut run: Option<(u64, u64)> = None;
        for &(i, (first, end)) in &gaps {
            run = match run {
                Some((a, b)) if first <= b => Some((a, b.max(end))),
                _ => Some((first, end)),
            };
            if let Some((a, b)) = run
                && b - a > MAX_GAP_SAMPLES
            {
                return Err(invalid(
                    &format!("fault[{i}]"),
                    format!(
                        "this gap joins another into {} missing samples in a row; the log \
                             format tolerates at most {MAX_GAP_SAMPLES}",
                        b - a
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Check every value; the error names the offending key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        positive("sample_period_s", self.sample_period_s)?;
        if !(MIN_SAMPLE_PERIOD_S..=MAX_SAMPLE_PERIOD_S).contains(&self.sample_period_s) {
            return Err(invalid(
                "sample_period_s",
                format!(
                    "{} s is outside [{MIN_SAMPLE_PERIOD_S}, {MAX_SAMPLE_PERIOD_S}] s (a log row \
                     per sample: at 1e-4 s a 60 s program already writes 600 000 rows)",
                    self.sample_period_s
                ),
            ));
        }
        if self.substeps == 0 {
            return Err(invalid("substeps", "must be ≥ 1"));
        }
        let rate = f64::from(self.substeps) / self.sample_period_s;
        if self.substeps > MAX_SUBSTEPS || rate > MAX_SUBSTEPS_PER_S {
            return Err(invalid(
                "substeps",
                format!(
                    "{} substeps per {} s sample ({rate:.3e} integration steps per simulated \
                     second) exceed the limits of {MAX_SUBSTEPS} per sample and \
                     {MAX_SUBSTEPS_PER_S:e} per simulated second (about a CPU second per \
                     simulated second)",
                    self.substeps, self.sample_period_s
                ),
            ));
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
        self.validate_robot_extensions()?;
        self.validate_timing()?;
        self.validate_substeps()?;
        self.validate_faults()
    }

    /// The optional servo keys: integral gain, cross coupling, structural mode, orientation
    /// noise.
    fn validate_robot_extensions(&self) -> Result<(), ScenarioError> {
        let r = &self.robot;
        let two_pi = 2.0 * std::f64::consts::PI;
        let k_i = non_negative("robot.integral_gain_per_s", r.integral_gain_per_s)?;
        for i in 0..3 {
            let bound = 2.0 * r.damping_ratio[i] * two_pi * r.natural_freq_hz[i];
            if k_i >= bound {
                return Err(invalid(
                    "robot.integral_gain_per_s",
                    format!(
                        "{k_i} 1/s makes axis {i}'s servo unstable: must be below \
                         2·damping_ratio·2π·natural_freq_hz = {bound:.3} 1/s"
                    ),
                ));
            }
        }
        let mut distance = 0.0;
        for (i, row) in r.cross_coupling.iter().enumerate() {
            for (j, &c) in row.iter().enumerate() {
                finite(&format!("robot.cross_coupling[{i}][{j}]"), c)?;
                let d = c - if i == j { 1.0 } else { 0.0 };
                distance += d * d;
            }
        }
        let distance = distance.sqrt();
        if distance > MAX_COUPLING {
            return Err(invalid(
                "robot.cross_coupling",
                format!(
                    "must be near the identity (an invertible, mildly coupled response): its \
                     Frobenius distance from the identity is {distance:.3}, at most \
                     {MAX_COUPLING} is accepted"
                ),
            ));
        }
        let f_s = non_negative("robot.flex_freq_hz", r.flex_freq_hz)?;
        if f_s > 0.0 {
            for (i, &f_n) in r.natural_freq_hz.iter().enumerate() {
                if f_s < 1.5 * f_n {
                    return Err(invalid(
                        "robot.flex_freq_hz",
                        format!(
                            "{f_s} Hz must be at least 1.5·natural_freq_hz[{i}] = {:.3} Hz (a \
                             structural mode above the servo's)",
                            1.5 * f_n
                        ),
                    ));
                }
                if r.effective_mass_kg[i] / 4.0 <= self.tool.mass_kg {
                    return Err(invalid(
                        &format!("robot.effective_mass_kg[{i}]"),
                        format!(
                            "a quarter of it (the flange side of robot.flex_freq_hz's mode) \
                             must exceed tool.mass_kg ({})",
                            self.tool.mass_kg
                        ),
                    ));
                }
            }
        }
        non_negative("robot.flex_damping_ratio", r.flex_damping_ratio)?;
        non_negative(
            "robot.orientation_noise_std_rad",
            r.orientation_noise_std_rad,
        )?;
        Ok(())
    }

    /// The optional `[timing]` keys.
    fn validate_timing(&self) -> Result<(), ScenarioError> {
        let t = &self.timing;
        let jitter = non_negative("timing.jitter_std_s", t.jitter_std_s)?;
        if jitter >= self.sample_period_s / 10.0 {
            return Err(invalid(
                "timing.jitter_std_s",
                format!(
                    "{jitter} s must stay below sample_period_s/10 = {} s (stamps keep their \
                     order)",
                    self.sample_period_s / 10.0
                ),
            ));
        }
        let p = non_negative("timing.drop_probability", t.drop_probability)?;
        if p >= 1.0 {
            return Err(invalid(
                "timing.drop_probability",
                format!("must be below 1, got {p}"),
            ));
        }
        Ok(())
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
        latency("force_sensor.latency_s", fs.latency_s)?;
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
        if r.flex_freq_hz > 0.0 {
            let w_s = 2.0 * std::f64::consts::PI * r.flex_freq_hz;
            omega_max = omega_max.max(w_s * (1.0 + 2.0 * r.flex_damping_ratio));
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
    /// The mounting `R_TA` (accelerometer frame → tool frame) of `mounting_rpy_rad`.
    pub fn mounting(&self) -> UnitQuaternion<f64> {
        let [roll, pitch, yaw] = self.mounting_rpy_rad;
        UnitQuaternion::from_euler_angles(roll, pitch, yaw)
    }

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
        each(&key("mounting_rpy_rad"), &a.mounting_rpy_rad, finite)?;
        latency(&key("latency_s"), a.latency_s)?;
        each(&key("position_m"), &a.position_m, finite)
    }
}
