//! Small linear-algebra vocabulary over nalgebra, in f64.

pub type Vec3 = nalgebra::Vector3<f64>;
pub type Mat3 = nalgebra::Matrix3<f64>;
pub type Mat6 = nalgebra::Matrix6<f64>;
pub type Mat3x6 = nalgebra::Matrix3x6<f64>;
pub type Mat6x3 = nalgebra::Matrix6x3<f64>;

/// Standard gravity, m/s^2.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The cross-product matrix `[v]x`, so that `skew(v) * w == v.cross(w)`.
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation matrix from roll, pitch, yaw (radians) about fixed x, y, z, as
/// in ROS (`R = Rz(yaw) * Ry(pitch) * Rx(roll)`).
pub fn rotation_from_rpy(rpy: [f64; 3]) -> Mat3 {
    *nalgebra::Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_matches_the_cross_product() {
        let a = Vec3::new(0.3, -1.2, 2.0);
        let b = Vec3::new(-0.7, 0.4, 1.1);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
    }

    #[test]
    fn yaw_of_a_quarter_turn_maps_x_to_y() {
        let r = rotation_from_rpy([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((r * Vec3::x() - Vec3::y()).norm() < 1e-12);
    }
}
