//! The URDF x–z plane as rapier's 2D world: 3D poses, axes and inertias projected
//! onto it, and the checks that they really stay in it.
//!
//! The map is (X, Y) = (x, z): URDF's "z up" becomes rapier's "Y up", so gravity
//! along −z becomes (0, −g). rapier's counter-clockwise rotations then turn about
//! X × Y = x × z = −y, which is why a hinge with `axis="0 -1 0"` has the same sign
//! as rapier's angle and one with `axis="0 1 0"` the opposite sign.

use rapier2d_f64::prelude::{Pose, Vector};

/// How far a unit vector may stray from the plane (or its normal) and still count as
/// in it (or along it): generous enough for axes and angles written with a handful of
/// decimals in a URDF file, tight enough to reject any real tilt.
pub const PLANE_TOLERANCE: f64 = 1e-6;

/// 3×3 rotation matrix, row major.
pub type Mat3 = [[f64; 3]; 3];

/// The rotation of URDF's `rpy` (fixed-axis roll about x, then pitch about y,
/// then yaw about z): `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn rpy_matrix(rpy: [f64; 3]) -> Mat3 {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// The image of the plane normal ŷ under `r` if it is not ŷ itself (within
/// [`PLANE_TOLERANCE`]), i.e. if the rotation tilts or flips the motion plane.
pub fn plane_violation(r: &Mat3) -> Option<[f64; 3]> {
    let image = [r[0][1], r[1][1], r[2][1]];
    let off = image[0].abs().max((image[1] - 1.0).abs()).max(image[2].abs());
    (off > PLANE_TOLERANCE).then_some(image)
}

/// The planar angle (rapier, counter-clockwise in (x, z)) of a rotation that keeps
/// ŷ fixed: the angle of the image of x̂ in the (x, z) plane. A pitch β about +y
/// gives −β.
pub fn planar_angle(r: &Mat3) -> f64 {
    r[2][0].atan2(r[0][0])
}

/// The 2D pose of a URDF `<origin>` whose rotation keeps the plane; the y offset is
/// dropped (it does not change planar motion).
pub fn planar_pose(xyz: [f64; 3], r: &Mat3) -> Pose {
    Pose::new(project(xyz), planar_angle(r))
}

/// A 3D point or vector in the (x, z) plane.
pub fn project(v: [f64; 3]) -> Vector {
    Vector::new(v[0], v[2])
}

/// Euclidean length of a 3D vector.
pub fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The moment of inertia about the plane normal ŷ of an inertia tensor given in a
/// frame rotated by `r` (the `<inertial><origin rpy>`): `ŷᵀ R I Rᵀ ŷ`. Only this
/// component enters planar dynamics; the others load the (rigid) plane constraint.
pub fn inertia_about_normal(inertia: &Mat3, r: &Mat3) -> f64 {
    let row = r[1];
    let mut out = 0.0;
    for (j, rj) in row.iter().enumerate() {
        for (k, rk) in row.iter().enumerate() {
            out += rj * inertia[j][k] * rk;
        }
    }
    out
}

/// The 2D cross product `a × b` (a scalar: the z component of the 3D one).
pub fn cross(a: Vector, b: Vector) -> f64 {
    a.x * b.y - a.y * b.x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pitch_keeps_plane_and_turns_clockwise_in_xz() {
        let r = rpy_matrix([0.0, 0.3, 0.0]);
        assert!(plane_violation(&r).is_none());
        assert!((planar_angle(&r) + 0.3).abs() < 1e-15);
    }

    #[test]
    fn roll_and_yaw_tilt_the_plane() {
        assert!(plane_violation(&rpy_matrix([0.2, 0.0, 0.0])).is_some());
        assert!(plane_violation(&rpy_matrix([0.0, 0.0, 0.2])).is_some());
        // Roll by π then yaw by π is a pitch by π: the normal comes back.
        let r = rpy_matrix([std::f64::consts::PI, 0.0, std::f64::consts::PI]);
        assert!(plane_violation(&r).is_none());
        assert!((planar_angle(&r).abs() - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn inertia_about_normal_rotates_the_tensor() {
        let i = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]];
        assert_eq!(inertia_about_normal(&i, &rpy_matrix([0.0; 3])), 2.0);
        // A yaw of 90° brings the x axis onto y.
        let yaw = rpy_matrix([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((inertia_about_normal(&i, &yaw) - 1.0).abs() < 1e-12);
    }
}
