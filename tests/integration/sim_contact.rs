//! Compliant screens: steady contact force equals `k_e · penetration`, and the servo deflects by
//! `F / K`.

use crate::support::sim_common as common;

use forcefuse::cell::Command;
use forcefuse::cell::Plane;
use forcefuse::sim::Simulator;
use nalgebra::Vector3;

/// Press a wall across `axis` with the reference `depth` past it; `slide_compliance` is the
/// tool's own compliance along that axis (1/k_c, m/N, or 0 when rigid there).
fn steady_contact(
    scenario: &forcefuse::scenario::Scenario,
    axis: usize,
    depth: f64,
    slide_compliance: f64,
) {
    let p0 = scenario.initial_position();
    let q = scenario.initial_orientation();
    let tip = q * Vector3::from(scenario.tool.tip_offset_m);
    let mut normal = Vector3::zeros();
    normal[axis] = -1.0;
    // The surface 5 mm from the tool tip along +axis; the reference `depth` beyond it.
    let surface = p0 + tip - normal * 0.005;
    let wall = Plane {
        point: surface,
        normal,
    };
    let mut sim = Simulator::new(scenario, &[wall]).unwrap();
    let command = Command {
        position_ref: surface - tip - normal * depth,
        orientation_ref: scenario.initial_orientation(),
    };
    let (_, truth) = common::hold(&mut sim, &command, 1500);
    let last = truth.last().unwrap();
    let force_world = q * last.contact_force_tool;
    let k_e = scenario.screen.stiffness_n_per_m;
    if slide_compliance == 0.0 {
        let penetration = (surface - last.position_world - tip).dot(&normal);
        assert!(penetration > 0.0);
        assert!(
            (force_world[axis] - k_e * penetration).abs() < 1e-6 * k_e * penetration,
            "axis {axis}: force {} vs k_e·δ {}",
            force_world[axis],
            k_e * penetration
        );
    }
    // Springs in series: screen, servo (the servo deflects by F/K) and the tool's slide.
    let m = scenario.robot.effective_mass_kg[axis];
    let wn = 2.0 * std::f64::consts::PI * scenario.robot.natural_freq_hz[axis];
    let k = m * wn * wn;
    let expected = depth / (1.0 / k_e + 1.0 / k + slide_compliance);
    assert!(
        (force_world[axis] - expected).abs() < 1e-3 * expected,
        "axis {axis}: {} vs {expected}",
        force_world[axis]
    );
    // Only the normal component is non-zero.
    for i in (0..3).filter(|&i| i != axis) {
        assert_eq!(force_world[i], 0.0);
    }
}

#[test]
fn steady_contact_force_is_stiffness_times_penetration() {
    let s = common::noise_free();
    for axis in 0..3 {
        steady_contact(&s, axis, 0.006, 0.0);
    }
}

#[test]
fn steady_contact_with_compliant_tool_and_tip_offset() {
    let mut s = common::noise_free();
    s.tool.tip_offset_m = [0.0, 0.0, 0.05];
    for axis in 0..3 {
        steady_contact(&s, axis, 0.006, 0.0);
    }
    let k_c = 20000.0;
    s.tool.x_compliance = Some(forcefuse::scenario::Compliance {
        stiffness_n_per_m: k_c,
        damping_ns_per_m: 300.0,
    });
    // Pose B: tool x is world x; the slide is in series on x only.
    for axis in 0..3 {
        steady_contact(&s, axis, 0.006, if axis == 0 { 1.0 / k_c } else { 0.0 });
    }
}

#[test]
fn no_force_without_penetration_or_when_pulling_away() {
    let s = common::noise_free();
    let p0 = s.initial_position();
    let wall = Plane {
        point: p0 + Vector3::new(0.002, 0.0, 0.0),
        normal: -Vector3::x(),
    };
    let mut sim = Simulator::new(&s, &[wall]).unwrap();
    // Press in, then retreat fast: while the tool leaves faster than k_e·δ/d_e the screen does
    // not pull it.
    let press = Command {
        position_ref: p0 + Vector3::new(0.006, 0.0, 0.0),
        orientation_ref: s.initial_orientation(),
    };
    common::hold(&mut sim, &press, 500);
    let retreat = Command {
        position_ref: p0 - Vector3::new(0.02, 0.0, 0.0),
        ..press
    };
    let (_, truth) = common::hold(&mut sim, &retreat, 500);
    for t in &truth {
        // Force on the environment is always a push (+x here), never a pull.
        let fw = s.initial_orientation() * t.contact_force_tool;
        assert!(fw.x >= 0.0, "pull {fw}");
    }
    assert_eq!(truth.last().unwrap().contact_force_tool, Vector3::zeros());
}

#[test]
fn compliant_tool_at_rest_reads_its_weight() {
    let mut s = forcefuse::scenario::Scenario::paper_default();
    s.tool.x_compliance = Some(forcefuse::scenario::Compliance {
        stiffness_n_per_m: 20000.0,
        damping_ns_per_m: 300.0,
    });
    // Tool x vertical: the slide carries the whole weight.
    let q = forcefuse::frames::pose_a();
    s.robot.initial_orientation_wxyz = [q.w, q.i, q.j, q.k];
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let command = Command {
        position_ref: s.initial_position(),
        orientation_ref: q,
    };
    let (samples, _) = common::hold(&mut sim, &command, 3000);
    let forces: Vec<_> = samples.iter().map(|x| x.force).collect();
    let (mean, se) = common::mean_and_se(&forces);
    let expected = q.inverse_transform_vector(&(-forcefuse::frames::gravity_world()))
        * s.tool.mass_kg
        + Vector3::from(s.force_sensor.bias_n);
    for i in 0..3 {
        assert!(
            ((mean[i] - expected[i]) / se[i]).abs() < 4.5,
            "axis {i}: {mean} vs {expected}"
        );
    }
}
