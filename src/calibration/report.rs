//! The human-readable calibration report (Markdown).

use super::budget::{BudgetState, force_budget};
use super::estimate::{MODEL_DISTURBANCE_FACTOR, Provenance, StiffnessSource};
use super::file::Calibration;
use super::information::ProgramInformation;
use super::segments::SegmentSource;
use crate::frames::Axis;
use crate::phase::Pose;

/// The paper's robot time for the calibration on the ABB robot (§III.B), s.
pub const PAPER_ROBOT_TIME_S: f64 = 40.0;

fn pm(v: f64, s: f64) -> String {
    format!("{v:.6} ± {s:.2e}")
}

/// Markdown report of `cal`: every parameter with its uncertainty, the per-axis model fit,
/// the windows used and the warnings.
pub fn render_report(cal: &Calibration, prov: &Provenance) -> String {
    let mut md = Markdown::default();
    header(&mut md, cal, prov);
    warnings(&mut md, cal);
    tool_and_force_sensor(&mut md, cal, prov);
    accelerometers(&mut md, cal, prov);
    robot_model_and_observer(&mut md, cal, prov);
    force_error_budget(&mut md, cal, prov);
    information(&mut md, cal, prov);
    md.text
}

/// Markdown text built line by line.
#[derive(Default)]
struct Markdown {
    text: String,
}

impl Markdown {
    /// Appends `line` and a line break.
    fn line(&mut self, line: impl AsRef<str>) {
        self.text.push_str(line.as_ref());
        self.text.push('\n');
    }
}

fn header(md: &mut Markdown, cal: &Calibration, prov: &Provenance) {
    md.line("# Calibration report");
    md.line("");
    md.line(format!(
        "Robot time of the calibration program: **{:.1} s** (the paper reports about {PAPER_ROBOT_TIME_S:.0} s on the ABB robot). Sample period {:.4} s.",
        cal.robot_time_s, cal.sample_period_s
    ));
    let timing = &prov.timing;
    let drops: Vec<String> = timing.drops.iter().map(|d| d.row.to_string()).collect();
    md.line(format!(
        "Timing: sample period {:.6} s, timestamp jitter {:.2e} s (standard deviation about the grid), {} dropped sample(s){}.",
        timing.sample_period_s.unwrap_or(cal.sample_period_s),
        timing.jitter_std_s,
        timing.dropped_samples,
        if drops.is_empty() {
            String::new()
        } else {
            format!(
                " before data rows {}: put back by linear interpolation for the procedure (the rows below count them)",
                drops.join(", ")
            )
        }
    ));
    md.line(format!(
        "Windows: {}.",
        match prov.segmentation.source {
            SegmentSource::PhaseColumn => "from the log's `phase` column",
            SegmentSource::Detected => "detected from the signals (the log has no `phase` column)",
        }
    ));
    md.line("");
}

fn warnings(md: &mut Markdown, cal: &Calibration) {
    md.line("## Warnings");
    md.line("");
    if cal.warnings.is_empty() {
        md.line("None.");
    } else {
        for warning in &cal.warnings {
            md.line(format!("- {warning}"));
        }
    }
    md.line("");
}

/// Mass, bias, force noise and the static holds used.
fn tool_and_force_sensor(md: &mut Markdown, cal: &Calibration, prov: &Provenance) {
    md.line("## Tool and force sensor");
    md.line("");
    md.line("| parameter | value ± standard error |");
    md.line("|---|---|");
    md.line(format!(
        "| mass `m`, kg | {} |",
        pm(cal.mass_kg, cal.mass_std_kg)
    ));
    if let Some(m2) = prov.two_pose_mass_kg {
        md.line(format!(
            "| mass by the paper's two-pose formula (24), kg | {m2:.6} |"
        ));
    }
    for (i, axis) in Axis::ALL.iter().enumerate() {
        md.line(format!(
            "| force bias `b_{}`, N | {} |",
            axis,
            pm(cal.force_bias_n[i], cal.force_bias_std_n[i])
        ));
    }
    md.line(format!(
        "| force noise at rest (x, y, z), N | {:.4}, {:.4}, {:.4} |",
        cal.force_noise_std_n[0], cal.force_noise_std_n[1], cal.force_noise_std_n[2]
    ));
    md.line(format!(
        "| reduced χ² of the static fit | {:.2} |",
        prov.statics_chi2
    ));
    md.line("");
    md.line("Static holds used:");
    md.line("");
    for (win, pose) in prov.segmentation.statics.iter().zip(&prov.static_poses) {
        md.line(format!(
            "- `{}` rows {}–{} ({} samples), pose {}",
            win.phase,
            win.start + 1,
            win.end,
            win.len(),
            pose
        ));
    }
    md.line("");
}

/// Per accelerometer axis: sensitivity, offset, noise, fusion variance and weight; per
/// accelerometer its mounting.
fn accelerometers(md: &mut Markdown, cal: &Calibration, prov: &Provenance) {
    md.line("## Accelerometers");
    md.line("");
    md.line("| accelerometer | axis | sensitivity, V/(m/s²) | offset, V | noise at rest, m/s² | fusion variance `P`, (m/s²)² | fusion weight |");
    md.line("|---|---|---|---|---|---|---|");
    // A calibration whose accelerometers cannot be fused shows no weights ("–") and says why.
    let weights = cal.sensor_model().map(|m| m.fusion.weights().to_vec());
    for (j, a) in cal.accelerometer.iter().enumerate() {
        for i in 0..3 {
            let weight = weights
                .as_ref()
                .map_or("–".to_string(), |wt| format!("{:.3}", wt[j][i]));
            md.line(format!(
                "| {} | {} | {} | {} | {:.4} | {:.3e} | {} |",
                j + 1,
                Axis::ALL[i],
                pm(a.sensitivity_v_per_mps2[i], a.sensitivity_std_v_per_mps2[i]),
                pm(a.offset_v[i], a.offset_std_v[i]),
                prov.accelerometer_noise_mps2[j][i],
                a.fusion_variance[i],
                weight
            ));
        }
    }
    if let Err(e) = &weights {
        md.line(format!("\nNo fusion weights: {e}."));
    }
    md.line(
        "\nMountings `R_TA` (accelerometer frame → tool frame; roll, pitch, yaw of \
         `R_z(yaw) R_y(pitch) R_x(roll)`), with the standard errors of the small rotation \
         about the tool axes x, y, z:\n",
    );
    for (j, a) in cal.accelerometer.iter().enumerate() {
        let [r, p, y] = a.mounting_rpy_rad.map(|v| v * 1e3);
        let [sx, sy, sz] = a.mounting_std_rad.map(|v| v * 1e3);
        md.line(format!(
            "- accelerometer {}: roll {r:.2}, pitch {p:.2}, yaw {y:.2} mrad (± {sx:.2}, {sy:.2}, \
             {sz:.2} mrad)",
            j + 1
        ));
    }
    md.line(
        "\nLever arms (where each accelerometer sits relative to the tool's centre of mass, \
         tool frame; from the rotational specific force of the reorientations), with their \
         standard errors:\n",
    );
    for (j, a) in cal.accelerometer.iter().enumerate() {
        match (a.lever_arm_m, a.lever_arm_std_m) {
            (Some(r), Some(s)) => {
                let [x, y, z] = r.map(|v| v * 1e3);
                let [sx, sy, sz] = s.map(|v| v * 1e3);
                md.line(format!(
                    "- accelerometer {}: {x:.1}, {y:.1}, {z:.1} mm (± {sx:.1}, {sy:.1}, {sz:.1} mm)",
                    j + 1
                ));
            }
            _ => md.line(format!(
                "- accelerometer {}: not determined by this log's reorientations (taken as zero)",
                j + 1
            )),
        }
    }
    md.line(format!(
        "\nFused specific force noise at rest (tool x, y, z): {:.4}, {:.4}, {:.4} m/s².",
        prov.fused_noise_mps2[0], prov.fused_noise_mps2[1], prov.fused_noise_mps2[2]
    ));
    match &cal.kinematic_reference {
        Some(k) => {
            let [x, y, z] = k.accelerometer_ripple_per_s;
            md.line(format!(
                "\nAgainst the measured position (the lone-drift test's kinematic reference): \
                 the accelerometers lag it by {:.2} ms and sample {x:.3}, {y:.3}, {z:.3} /s of \
                 the velocity beyond its acceleration while cruising (world x, y, z).",
                k.accelerometer_lag_s * 1e3
            ));
        }
        None => md.line(
            "\nThe lone-drift test's kinematic reference is not calibrated against the \
             measured position (the accelerometers' lag fit against it ran to its bound or \
             left more than 10 % of their signal, where the position does not show the tool's \
             motion; or the log has no sweeps): it uses the robot model's lag and ripple.",
        ),
    }
    match &cal.sensor_lags {
        Some(l) => md.line(format!(
            "\nThe sensors' own lags against the measured position: force sensor {:.2} ms, \
             accelerometers {:.2} ms. The observer restores them while a contact changes (the \
             force sensor reads a contact force's ramp that much late).",
            l.force_sensor_s * 1e3,
            l.accelerometer_s * 1e3
        )),
        None => md.line(
            "\nThe sensors' own lags are not calibrated against the measured position (a fit \
             ran to its bound or left more than 10 % of its signal, where the position does not \
             show the tool's motion): the observer does not restore them through a contact.",
        ),
    }
    match &cal.chain_alignment {
        Some(c) => {
            let d = c.accelerometers_after_force_sensor_s;
            md.line(format!(
                "\nThe accelerometers read the tool's motion {:.2} ms {} the force sensor (fitted \
                 on the steps, {:.1} % of the signal left): out of contact the observer reads the \
                 {} chain that much late, so that naive-fused is exact in free motion.",
                d.abs() * 1e3,
                if d >= 0.0 { "after" } else { "before" },
                c.residual_fraction * 100.0,
                if d >= 0.0 {
                    "force sensor's"
                } else {
                    "accelerometers'"
                },
            ));
        }
        None => md.line(
            "\nThe chains' relative delay is not calibrated (its fit ran to its bound or left \
             more than 10 % of the signal): the observer does not align them.",
        ),
    }
    md.line("");
}

/// Per world axis: model fit, lags, stiffness, OE polynomials, ripple gains and noise levels.
fn robot_model_and_observer(md: &mut Markdown, cal: &Calibration, prov: &Provenance) {
    md.line("## Robot model and observer, per world axis");
    md.line("");
    md.line("| axis | OE fit (estimation / validation), % | DC gain G(1) | force-sensor lag, ms | accelerometer lag, ms | servo stiffness, N/m | source |");
    md.line("|---|---|---|---|---|---|---|");
    for (i, ax) in cal.axis.as_array().into_iter().enumerate() {
        let (g, gs) = prov.dc_gain[i];
        let stiffness = match (ax.servo_stiffness_n_per_m, ax.servo_stiffness_std_n_per_m) {
            (Some(k), Some(ks)) => format!("{k:.1} ± {ks:.1}"),
            _ => format!("{:.1}", ax.observer.servo_stiffness_n_per_m),
        };
        let source = match prov.stiffness_source[i] {
            StiffnessSource::Contact => "contact phase",
            StiffnessSource::Given => "given by the user",
            StiffnessSource::NoStaticCompliance => {
                "none: no static deflection in the contact phase (integral action)"
            }
        };
        md.line(format!(
            "| {} | {:.4} / {:.4} | {} | {:.4} | {:.4} | {} | {} |",
            Axis::ALL[i],
            ax.oe_fit_estimation_percent,
            ax.oe_fit_percent,
            pm(g, gs),
            ax.sensors.force_sensor_lag * 1e3,
            ax.sensors.accelerometer_lag * 1e3,
            stiffness,
            source
        ));
    }
    md.line("");
    tool_mounts(md, cal);
    oe_polynomials(md, cal);
    md.line("");
    ripple(md, prov);
    md.line("");
    noise_levels(md, cal);
}

/// The compliant tool mounts calibration found (`[axis.*.tool_mount]`), if any: on those axes
/// the observer models the tool body on its mount, not the sensors' lags.
fn tool_mounts(md: &mut Markdown, cal: &Calibration) {
    let mounts: Vec<_> = cal
        .axis
        .as_array()
        .into_iter()
        .enumerate()
        .filter_map(|(i, ax)| ax.tool_mount.map(|t| (i, t)))
        .collect();
    if mounts.is_empty() {
        md.line(
            "Tool mount: rigid on every axis (no compliant mount in the identification steps).",
        );
        md.line("");
        return;
    }
    md.line("Compliant tool mount (the tool body rings on it behind the measured flange; the observer models it on these axes instead of the sensors' lags):");
    md.line("");
    md.line("| axis | natural frequency, Hz | damping ratio | stiffness `m ω²`, N/m | damping `2ζωm`, N·s/m | residual / rigid tool's |");
    md.line("|---|---|---|---|---|---|");
    for (i, t) in mounts {
        let mount = t.mount();
        md.line(format!(
            "| {} | {:.3} | {:.3} | {:.0} | {:.1} | {:.3} |",
            Axis::ALL[i],
            t.natural_freq_hz,
            t.damping_ratio,
            mount.stiffness_n_per_m(cal.mass_kg),
            mount.damping_ns_per_m(cal.mass_kg),
            t.residual_ratio
        ));
    }
    md.line("");
}

fn oe_polynomials(md: &mut Markdown, cal: &Calibration) {
    md.line("| axis | `b1, b2, b3` (± σ) | `f1, f2, f3` (± σ) |");
    md.line("|---|---|---|");
    let list = |v: &[f64; 3], e: &[f64; 3]| {
        (0..3)
            .map(|k| format!("{:.6e} ± {:.1e}", v[k], e[k]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (i, ax) in cal.axis.as_array().into_iter().enumerate() {
        md.line(format!(
            "| {} | {} | {} |",
            Axis::ALL[i],
            list(&ax.robot.oe_b, &ax.oe_b_std),
            list(&ax.robot.oe_f, &ax.oe_f_std)
        ));
    }
}

/// The sensor chains' ripple gains with their standard errors (0 without a sweep phase).
fn ripple(md: &mut Markdown, prov: &Provenance) {
    md.line("| axis | force-sensor ripple, 1/s | accelerometer ripple, 1/s |");
    md.line("|---|---|---|");
    for (i, r) in prov.ripple.iter().enumerate() {
        let (force, accel) = match r {
            Some(r) => (
                pm(r.force_sensor.value, r.force_sensor.std_err),
                pm(r.accelerometer.value, r.accelerometer.std_err),
            ),
            None => ("0 (no sweep)".to_string(), "0 (no sweep)".to_string()),
        };
        md.line(format!("| {} | {force} | {accel} |", Axis::ALL[i]));
    }
}

fn noise_levels(md: &mut Markdown, cal: &Calibration) {
    md.line("| axis | position noise, m | fused acceleration noise, m/s² | force noise, N | model disturbance, m | Riccati residual |");
    md.line("|---|---|---|---|---|---|");
    for (i, ax) in cal.axis.as_array().into_iter().enumerate() {
        let n = &ax.noise;
        md.line(format!(
            "| {} | {:.3e} | {:.4} | {:.4} | {:.3e} | {:.1e} |",
            Axis::ALL[i],
            n.position_std_m,
            n.acceleration_std_mps2,
            n.force_std_n,
            n.model_disturbance_std_m,
            ax.observer.riccati_residual
        ));
    }
    md.line(format!(
        "\nModel disturbance = {MODEL_DISTURBANCE_FACTOR}× the RMS of the OE residual on the validation step (an engineering margin for model error beyond the clean step)."
    ));
}

/// The force-error budget: how much of the observer's static error (tool held still, moving at
/// constant velocity, or in steady contact) each calibrated parameter causes, per pose and
/// tool axis, from the standard errors above ([`super::budget`]).
fn force_error_budget(md: &mut Markdown, cal: &Calibration, prov: &Provenance) {
    md.line("");
    md.line("## Predicted force error from the calibration");
    md.line("");
    md.line("First-order propagation of the standard errors (with the mass–bias covariance) through the observer's DC gains: the standard deviation of the contact-force estimate's error that the calibration causes with the tool still, at constant velocity or in steady contact. Parts are the share of the variance; the mass–bias covariance and the accelerometer correlations (the cross terms of each accelerometer's joint solve of sensitivities, mounting and offsets) are negative where the fits anti-correlate them.");
    md.line("");
    md.line("| pose | tool axis | predicted SD at rest, N | mass, % | bias, % | mass–bias, % | offsets, % | sensitivities, % | mountings, % | accelerometer correlations, % |");
    md.line("|---|---|---|---|---|---|---|---|---|---|");
    for pose in [Pose::B, Pose::A, Pose::C] {
        let budget = match force_budget(cal, prov, &BudgetState::at_rest(pose.orientation())) {
            Ok(b) => b,
            Err(e) => {
                md.line("");
                md.line(format!("No force-error budget: {e}."));
                return;
            }
        };
        for (t, b) in budget.axes.iter().enumerate() {
            let total = b.total_var_n2();
            let share = |v: f64| format!("{:.1}", 100.0 * v / total);
            md.line(format!(
                "| {pose:?} | {} | {:.4} | {} | {} | {} | {} | {} | {} | {} |",
                Axis::ALL[t],
                b.total_std_n(),
                share(b.mass_n2),
                share(b.bias_n2),
                share(b.mass_bias_n2),
                share(b.offsets_n2),
                share(b.sensitivities_n2),
                share(b.mountings_n2),
                share(b.accelerometer_correlations_n2)
            ));
        }
    }
    md.line("");
    md.line("");
    md.line("At a constant velocity the ripple gains' errors add (pose B, per world axis of motion at 0.3 m/s, the paper's cruise speed):");
    md.line("");
    md.line("| motion along | tool axis | predicted SD, N | ripple, % |");
    md.line("|---|---|---|---|");
    for (i, axis) in Axis::ALL.iter().enumerate() {
        let state = BudgetState {
            velocity_w: axis.unit() * 0.3,
            ..BudgetState::at_rest(Pose::B.orientation())
        };
        if let Ok(b) = force_budget(cal, prov, &state) {
            for (t, a) in b.axes.iter().enumerate() {
                if a.ripple_n2 > 0.0 && i == t {
                    md.line(format!(
                        "| {axis} | {} | {:.4} | {:.1} |",
                        Axis::ALL[t],
                        a.total_std_n(),
                        100.0 * a.ripple_n2 / a.total_var_n2()
                    ));
                }
            }
        }
    }
    md.line("");
    md.line(
        "In steady contact the servo stiffness's error adds (pose B, 30 N along each world axis):",
    );
    md.line("");
    md.line("| contact along | tool axis | predicted SD, N | stiffness, % |");
    md.line("|---|---|---|---|");
    for (i, axis) in Axis::ALL.iter().enumerate() {
        let state = BudgetState {
            contact_force_w: axis.unit() * 30.0,
            ..BudgetState::at_rest(Pose::B.orientation())
        };
        if let Ok(b) = force_budget(cal, prov, &state) {
            let a = &b.axes[i];
            md.line(format!(
                "| {axis} | {} | {:.4} | {:.1} |",
                Axis::ALL[i],
                a.total_std_n(),
                100.0 * a.stiffness_n2 / a.total_var_n2()
            ));
        }
    }
    md.line("");
    md.line(format!(
        "In accelerated motion the mass's error adds {:.2e} N per m/s² of the tool's acceleration (its standard error), the sensitivities' about `m σ_K/K` per m/s².",
        cal.mass_std_kg
    ));
}

fn information(md: &mut Markdown, cal: &Calibration, prov: &Provenance) {
    let info = ProgramInformation::of(cal, prov);
    let show = |v: Option<f64>| v.map_or("not determined".to_string(), |v| format!("{v:.4e}"));
    md.line("");
    md.line("## Information per second of robot time (D-optimality)");
    md.line("");
    md.line(format!(
        "Per block of calibrated parameters with covariance `Σ` (`p` parameters): the geometric-mean standard error `det(Σ)^(1/2p)` (correlations included) and the information per parameter and second of robot time `det(Σ)^(−1/p) / T`, `T` = {:.1} s. Compare two programs on one cell by the ratio of the last column (the units cancel): a program that repeats its motion gains information in proportion to its time, so a higher figure is better excitation, not a longer run.",
        info.robot_time_s
    ));
    md.line("");
    md.line("| block | parameters | geometric-mean SE | information per parameter and second |");
    md.line("|---|---:|---:|---:|");
    for b in &info.blocks {
        md.line(format!(
            "| {} | {} | {} | {} |",
            b.name,
            b.parameters,
            show(b.mean_std()),
            show(b.per_second(info.robot_time_s))
        ));
    }
    md.line(format!(
        "| **all (blocks independent)** | {} | | **{}** |",
        info.blocks.iter().map(|b| b.parameters).sum::<usize>(),
        show(info.per_second())
    ));
}
