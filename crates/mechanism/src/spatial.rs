//! Small rigid-body helpers on glam's f64 types.
//!
//! Rotation convention everywhere in wsmap (files and pose-configured CSV rows):
//! `R = Rz(yaw) · Ry(pitch) · Rx(roll)` — URDF's fixed-axis roll-pitch-yaw about x, y, z of the
//! parent frame.

use glam::{DAffine3, DMat3, DVec3};

/// Rotation from roll, pitch, yaw (fixed axes x, then y, then z).
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> DMat3 {
    DMat3::from_rotation_z(yaw) * DMat3::from_rotation_y(pitch) * DMat3::from_rotation_x(roll)
}

/// Rigid transform from a translation and roll-pitch-yaw angles.
pub fn pose(xyz: [f64; 3], rpy_angles: [f64; 3]) -> DAffine3 {
    DAffine3::from_mat3_translation(
        rpy(rpy_angles[0], rpy_angles[1], rpy_angles[2]),
        DVec3::from_array(xyz),
    )
}

/// Rotation of angle `theta` about the unit axis `axis`.
pub fn axis_angle(axis: DVec3, theta: f64) -> DMat3 {
    DMat3::from_axis_angle(axis, theta)
}

/// Cross-product matrix: `skew(a) * b == a × b`.
pub fn skew(a: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, a.z, -a.y),
        DVec3::new(-a.z, 0.0, a.x),
        DVec3::new(a.y, -a.x, 0.0),
    )
}

/// Rotation vector (axis · angle) of the rotation `r`, for finite-difference checks.
pub fn rotation_log(r: DMat3) -> DVec3 {
    let q = glam::DQuat::from_mat3(&r);
    let (axis, angle) = q.to_axis_angle();
    let angle = if angle > std::f64::consts::PI {
        angle - 2.0 * std::f64::consts::PI
    } else {
        angle
    };
    axis * angle
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_is_cross() {
        let a = DVec3::new(0.3, -1.2, 2.0);
        let b = DVec3::new(-0.7, 0.4, 1.1);
        assert!((skew(a) * b - a.cross(b)).length() < 1e-15);
    }

    #[test]
    fn rpy_matches_fixed_axis_composition() {
        let r = rpy(0.1, 0.2, 0.3);
        // Fixed-axis XYZ equals intrinsic ZYX: applying roll first about the fixed x axis.
        let x = r * DVec3::X;
        let expect = DMat3::from_rotation_z(0.3) * (DMat3::from_rotation_y(0.2) * DVec3::X);
        assert!((x - expect).length() < 1e-15);
    }

    #[test]
    fn log_inverts_axis_angle() {
        let axis = DVec3::new(1.0, 2.0, -0.5).normalize();
        let r = axis_angle(axis, 0.7);
        assert!((rotation_log(r) - axis * 0.7).length() < 1e-12);
    }
}
