//! Frames and conventions (SPEC §2).
//!
//! - `W`: world = robot base frame, z up.
//! - `T`: tool frame = force-sensor frame. `R_WT` (a unit quaternion, Hamilton convention) maps
//!   tool-frame vectors to world.
//! - Specific force `f = R_WTᵀ (a_W − g_W)` (m/s², tool frame) is what an accelerometer measures.

use nalgebra::{UnitQuaternion, Vector3};

/// A Cartesian axis: x, y or z of whichever frame the context names (world axes for motion,
/// tool axes for forces).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

impl Axis {
    /// The three axes in order.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// Component index (x = 0, y = 1, z = 2).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// Unit vector along the axis.
    pub fn unit(self) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        v[self.index()] = 1.0;
        v
    }

    /// Lower-case name, `"x"`, `"y"` or `"z"`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }
}

impl std::fmt::Display for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Axis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "x" | "X" => Ok(Axis::X),
            "y" | "Y" => Ok(Axis::Y),
            "z" | "Z" => Ok(Axis::Z),
            _ => Err(format!("axis must be x, y or z, got `{s}`")),
        }
    }
}

/// Standard gravity magnitude, m/s².
pub const STANDARD_GRAVITY: f64 = 9.81;

/// Gravity in the world frame, `g_W = (0, 0, −9.81)` m/s².
pub fn gravity_world() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -STANDARD_GRAVITY)
}

/// Specific force in the tool frame (m/s²) for world acceleration `accel_world` (m/s²) and tool
/// orientation `r_wt`: `f = R_WTᵀ (a_W − g_W)`.
pub fn specific_force_tool(r_wt: &UnitQuaternion<f64>, accel_world: &Vector3<f64>) -> Vector3<f64> {
    r_wt.inverse_transform_vector(&(accel_world - gravity_world()))
}

/// Elementary rotation about the world/tool x axis by `angle` (rad).
pub fn rot_x(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle)
}

/// Elementary rotation about the y axis by `angle` (rad).
pub fn rot_y(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
}

/// Elementary rotation about the z axis by `angle` (rad).
pub fn rot_z(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

/// Pose A of the calibration program (paper (16)): `Rot(Y,α)·Rot(Z,β)·Rot(X,θ)` with
/// α = π/2, β = π, θ = π/2. The tool x axis is vertical.
pub fn pose_a() -> UnitQuaternion<f64> {
    use std::f64::consts::{FRAC_PI_2, PI};
    rot_y(FRAC_PI_2) * rot_z(PI) * rot_x(FRAC_PI_2)
}

/// Pose B of the calibration program (paper (20)): `Rot(Z,β)·Rot(X,θ)` with β = 0, θ = π: the
/// tool z axis vertical, pointing down.
pub fn pose_b() -> UnitQuaternion<f64> {
    rot_x(std::f64::consts::PI)
}

/// Pose C (beyond the paper): `Rot(X, π/2)`, the tool y axis vertical (up). Poses A and B leave
/// tool y horizontal in both; pose C gives it a gravity change, so its accelerometer sensitivity
/// and the force bias along it are determined by statics too.
pub fn pose_c() -> UnitQuaternion<f64> {
    rot_x(std::f64::consts::FRAC_PI_2)
}

/// Pose A of the compact calibration program: `Rot(X, π/2)·Rot(Z, π/2)`, the tool x axis
/// vertical (up), 90° from pose C and 120° from pose B (the paper's pose A is 180° from pose C).
pub fn pose_a_beside_c() -> UnitQuaternion<f64> {
    pose_c() * rot_z(std::f64::consts::FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_a_has_tool_x_vertical() {
        let x_in_world = pose_a() * Vector3::x();
        assert!((x_in_world.z.abs() - 1.0).abs() < 1e-12, "{x_in_world}");
    }

    #[test]
    fn pose_c_has_tool_y_vertical() {
        let y_in_world = pose_c() * Vector3::y();
        assert!((y_in_world.z - 1.0).abs() < 1e-12, "{y_in_world}");
    }

    #[test]
    fn pose_b_has_tool_z_pointing_down() {
        let z_in_world = pose_b() * Vector3::z();
        assert!((z_in_world.z + 1.0).abs() < 1e-12, "{z_in_world}");
    }

    #[test]
    fn specific_force_at_rest_points_up_in_world() {
        let f = specific_force_tool(&UnitQuaternion::identity(), &Vector3::zeros());
        assert!((f - Vector3::new(0.0, 0.0, STANDARD_GRAVITY)).norm() < 1e-12);
    }
}
