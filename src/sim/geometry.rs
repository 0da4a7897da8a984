//! Planar geometry shared by the simulator: poses, angle wrapping and
//! oriented-box overlap (the separating-axis test) for collisions.
//!
//! World frame: x east, y north, yaw counter-clockwise from +x (radians).
//! Vehicle frame: x forward, y left.

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

/// Wraps an angle to `(-π, π]`.
#[must_use]
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = angle_rad % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a <= -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

/// A position and heading in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// East, metres.
    pub x_m: f64,
    /// North, metres.
    pub y_m: f64,
    /// Heading, radians counter-clockwise from east.
    pub yaw_rad: f64,
}

impl Pose2 {
    /// The position as a point.
    #[must_use]
    pub fn point(&self) -> Point2<f64> {
        Point2::new(self.x_m, self.y_m)
    }

    /// Unit vector along the heading.
    #[must_use]
    pub fn forward(&self) -> Vector2<f64> {
        Vector2::new(self.yaw_rad.cos(), self.yaw_rad.sin())
    }

    /// Expresses a world point in this pose's frame (x forward, y left).
    #[must_use]
    pub fn to_local(&self, point_in_world: Point2<f64>) -> Vector2<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        let dx = point_in_world.x - self.x_m;
        let dy = point_in_world.y - self.y_m;
        Vector2::new(c * dx + s * dy, -s * dx + c * dy)
    }
}

/// An oriented rectangle: a vehicle's footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre and heading of the box.
    pub pose: Pose2,
    /// Half the length (along the heading), metres.
    pub half_length_m: f64,
    /// Half the width, metres.
    pub half_width_m: f64,
}

impl OrientedBox {
    /// The four corners, counter-clockwise from front-left.
    #[must_use]
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let f = self.pose.forward() * self.half_length_m;
        let l = Vector2::new(-self.pose.yaw_rad.sin(), self.pose.yaw_rad.cos()) * self.half_width_m;
        let c = self.pose.point();
        [c + f + l, c - f + l, c - f - l, c + f - l]
    }

    /// Radius of the circle that encloses the box (for a cheap broad phase).
    #[must_use]
    pub fn bounding_radius_m(&self) -> f64 {
        (self.half_length_m * self.half_length_m + self.half_width_m * self.half_width_m).sqrt()
    }

    /// Separating-axis test: true when the two boxes overlap (touching counts).
    #[must_use]
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        let d = other.pose.point() - self.pose.point();
        let r = self.bounding_radius_m() + other.bounding_radius_m();
        if d.norm_squared() > r * r {
            return false;
        }
        let axes = [
            self.pose.forward(),
            Vector2::new(-self.pose.yaw_rad.sin(), self.pose.yaw_rad.cos()),
            other.pose.forward(),
            Vector2::new(-other.pose.yaw_rad.sin(), other.pose.yaw_rad.cos()),
        ];
        axes.iter().all(|axis| {
            let dist = d.dot(axis).abs();
            dist <= self.projected_half_extent(axis) + other.projected_half_extent(axis)
        })
    }

    fn projected_half_extent(&self, axis: &Vector2<f64>) -> f64 {
        let f = self.pose.forward();
        let l = Vector2::new(-f.y, f.x);
        self.half_length_m * f.dot(axis).abs() + self.half_width_m * l.dot(axis).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(x: f64, y: f64, yaw: f64) -> OrientedBox {
        OrientedBox { pose: Pose2 { x_m: x, y_m: y, yaw_rad: yaw }, half_length_m: 2.3, half_width_m: 0.9 }
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for k in -20..20 {
            let a = f64::from(k) * 0.77;
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!(((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9 || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9);
        }
    }

    #[test]
    fn boxes_side_by_side_do_not_overlap_until_they_touch() {
        let a = boxed(0.0, 0.0, 0.0);
        assert!(!a.overlaps(&boxed(0.0, 1.9, 0.0)));
        assert!(a.overlaps(&boxed(0.0, 1.7, 0.0)));
        assert!(a.overlaps(&boxed(4.5, 0.0, 0.0)));
        assert!(!a.overlaps(&boxed(4.7, 0.0, 0.0)));
    }

    #[test]
    fn rotated_box_corner_case_uses_all_axes() {
        // A box rotated 45° whose bounding circle overlaps but whose body does not.
        let a = boxed(0.0, 0.0, 0.0);
        let b = boxed(3.9, 2.6, std::f64::consts::FRAC_PI_4);
        assert!(!a.overlaps(&b));
        let c = boxed(3.0, 1.5, std::f64::consts::FRAC_PI_4);
        assert!(a.overlaps(&c));
    }

    #[test]
    fn to_local_is_forward_left() {
        let p = Pose2 { x_m: 1.0, y_m: 1.0, yaw_rad: std::f64::consts::FRAC_PI_2 };
        let v = p.to_local(Point2::new(1.0, 3.0));
        assert!((v.x - 2.0).abs() < 1e-12 && v.y.abs() < 1e-12);
        let v = p.to_local(Point2::new(0.0, 1.0));
        assert!(v.x.abs() < 1e-12 && (v.y - 1.0).abs() < 1e-12);
    }
}
