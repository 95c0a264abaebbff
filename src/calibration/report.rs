//! The human-readable calibration report (Markdown).

use std::fmt::Write as _;

use super::estimate::{MODEL_DISTURBANCE_FACTOR, Provenance, StiffnessSource};
use super::file::Calibration;
use super::segments::SegmentSource;

/// The paper's robot time for the calibration on the ABB robot (§III.B), s.
pub const PAPER_ROBOT_TIME_S: f64 = 40.0;

const AXES: [&str; 3] = ["x", "y", "z"];

fn pm(v: f64, s: f64) -> String {
    format!("{v:.6} ± {s:.2e}")
}

/// Markdown report of `cal`: every parameter with its uncertainty, the per-axis model fit,
/// the windows used and the warnings.
pub fn render_report(cal: &Calibration, prov: &Provenance) -> String {
    let mut s = String::new();
    // Writing into a String cannot fail.
    let mut w = |line: String| {
        let _ = writeln!(s, "{line}");
    };
    w("# Calibration report".into());
    w(String::new());
    w(format!(
        "Robot time of the calibration program: **{:.1} s** (the paper reports about {PAPER_ROBOT_TIME_S:.0} s on the ABB robot). Sample period {:.4} s.",
        cal.robot_time_s, cal.sample_period_s
    ));
    w(format!(
        "Windows: {}.",
        match prov.segmentation.source {
            SegmentSource::PhaseColumn => "from the log's `phase` column",
            SegmentSource::Detected => "detected from the signals (the log has no `phase` column)",
        }
    ));
    w(String::new());
    w("## Warnings".into());
    w(String::new());
    if cal.warnings.is_empty() {
        w("None.".into());
    } else {
        for warning in &cal.warnings {
            w(format!("- {warning}"));
        }
    }
    w(String::new());
    w("## Tool and force sensor".into());
    w(String::new());
    w("| parameter | value ± standard error |".into());
    w("|---|---|".into());
    w(format!(
        "| mass `m`, kg | {} |",
        pm(cal.mass_kg, cal.mass_std_kg)
    ));
    if let Some(m2) = prov.two_pose_mass_kg {
        w(format!(
            "| mass by the paper's two-pose formula (24), kg | {m2:.6} |"
        ));
    }
    for i in 0..3 {
        w(format!(
            "| force bias `b_{}`, N | {} |",
            AXES[i],
            pm(cal.force_bias_n[i], cal.force_bias_std_n[i])
        ));
    }
    w(format!(
        "| force noise at rest (x, y, z), N | {:.4}, {:.4}, {:.4} |",
        cal.force_noise_std_n[0], cal.force_noise_std_n[1], cal.force_noise_std_n[2]
    ));
    w(format!(
        "| reduced χ² of the static fit | {:.2} |",
        prov.statics_chi2
    ));
    w(String::new());
    w("Static holds used:".into());
    w(String::new());
    for (win, pose) in prov.segmentation.statics.iter().zip(&prov.static_poses) {
        w(format!(
            "- `{}` rows {}–{} ({} samples), pose {}",
            win.phase,
            win.start + 1,
            win.end,
            win.len(),
            pose
        ));
    }
    w(String::new());
    w("## Accelerometers".into());
    w(String::new());
    w("| accelerometer | axis | sensitivity, V/(m/s²) | offset, V | noise at rest, m/s² | fusion variance `P`, (m/s²)² | fusion weight |".into());
    w("|---|---|---|---|---|---|---|".into());
    let weights = cal.sensor_model().map(|m| m.fusion.weights().to_vec()).ok();
    for (j, a) in cal.accelerometer.iter().enumerate() {
        for i in 0..3 {
            let weight = weights
                .as_ref()
                .map_or("–".to_string(), |wt| format!("{:.3}", wt[j][i]));
            w(format!(
                "| {} | {} | {} | {} | {:.4} | {:.3e} | {} |",
                j + 1,
                AXES[i],
                pm(a.sensitivity_v_per_mps2[i], a.sensitivity_std_v_per_mps2[i]),
                pm(a.offset_v[i], a.offset_std_v[i]),
                prov.accelerometer_noise_mps2[j][i],
                a.fusion_variance[i],
                weight
            ));
        }
    }
    w(format!(
        "\nFused specific force noise at rest (tool x, y, z): {:.4}, {:.4}, {:.4} m/s².",
        prov.fused_noise_mps2[0], prov.fused_noise_mps2[1], prov.fused_noise_mps2[2]
    ));
    w(String::new());
    w("## Robot model and observer, per world axis".into());
    w(String::new());
    w("| axis | OE fit (estimation / validation), % | DC gain G(1) | force-sensor lag, ms | accelerometer lag, ms | servo stiffness, N/m | source |".into());
    w("|---|---|---|---|---|---|---|".into());
    for (i, ax) in cal.axis.as_array().into_iter().enumerate() {
        let (g, gs) = prov.dc_gain[i];
        let stiffness = match (ax.servo_stiffness_n_per_m, ax.servo_stiffness_std_n_per_m) {
            (Some(k), Some(ks)) => format!("{k:.1} ± {ks:.1}"),
            _ => format!("{:.1}", ax.observer.servo_stiffness_n_per_m),
        };
        let source = match prov.stiffness_source[i] {
            StiffnessSource::Contact => "contact phase",
            StiffnessSource::Given => "given by the user",
        };
        w(format!(
            "| {} | {:.4} / {:.4} | {} | {:.4} | {:.4} | {} | {} |",
            AXES[i],
            ax.oe_fit_estimation_percent,
            ax.oe_fit_percent,
            pm(g, gs),
            ax.force_sensor_lag_s * 1e3,
            ax.accelerometer_lag_s * 1e3,
            stiffness,
            source
        ));
    }
    w(String::new());
    w("| axis | `b1, b2, b3` (± σ) | `f1, f2, f3` (± σ) |".into());
    w("|---|---|---|".into());
    for (i, ax) in cal.axis.as_array().into_iter().enumerate() {
        let list = |v: &[f64; 3], e: &[f64; 3]| {
            (0..3)
                .map(|k| format!("{:.6e} ± {:.1e}", v[k], e[k]))
                .collect::<Vec<_>>()
                .join(", ")
        };
        w(format!(
            "| {} | {} | {} |",
            AXES[i],
            list(&ax.oe_b, &ax.oe_b_std),
            list(&ax.oe_f, &ax.oe_f_std)
        ));
    }
    w(String::new());
    w("| axis | position noise, m | fused acceleration noise, m/s² | force noise, N | model disturbance, m | Riccati residual |".into());
    w("|---|---|---|---|---|---|".into());
    for (i, ax) in cal.axis.as_array().into_iter().enumerate() {
        let n = &ax.noise;
        w(format!(
            "| {} | {:.3e} | {:.4} | {:.4} | {:.3e} | {:.1e} |",
            AXES[i],
            n.position_std_m,
            n.acceleration_std_mps2,
            n.force_std_n,
            n.model_disturbance_std_m,
            ax.observer.riccati_residual
        ));
    }
    w(format!(
        "\nModel disturbance = {MODEL_DISTURBANCE_FACTOR}× the RMS of the OE residual on the validation step (an engineering margin for model error beyond the clean step)."
    ));
    s
}
