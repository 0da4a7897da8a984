//! The three cameras: the driver's seat, a chase camera, and the task's
//! orthographic bird's-eye view. Matrices follow wgpu's clip space (depth
//! 0..1) with reversed Z (1 at the near plane, compare `Greater`), which keeps
//! lane markings a centimetre above the asphalt free of depth fighting even
//! hundreds of metres away.

use nalgebra::{Isometry3, Matrix4, Point3, Vector3, Vector4};

use crate::sim::{Pose2, Task};

/// Which camera draws the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum View {
    /// From the driver's seat, the dashboard edge at the bottom.
    Driver,
    /// Behind and above the car.
    Chase,
    /// Orthographic from above, the task's start and target both in view.
    Bev,
}

impl View {
    /// Every view, in the order the CLI lists them.
    pub const ALL: [View; 3] = [View::Driver, View::Chase, View::Bev];

    /// The CLI name.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            View::Driver => "driver",
            View::Chase => "chase",
            View::Bev => "bev",
        }
    }

    /// Parses a CLI name.
    #[must_use]
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.as_str() == name)
    }
}

/// The driver's eye in the car's frame (x forward, y left, z up), metres.
pub const DRIVER_EYE_M: [f64; 3] = [0.1, 0.37, 1.25];
const DRIVER_PITCH_DEG: f64 = -3.0;
const DRIVER_FOV_DEG: f64 = 55.0;
const CHASE_BACK_M: f64 = 8.0;
const CHASE_UP_M: f64 = 3.2;
const CHASE_FOV_DEG: f64 = 60.0;
const NEAR_M: f32 = 0.2;
/// Margin around the route in the bird's-eye view, metres.
const BEV_MARGIN_M: f64 = 15.0;
const BEV_HEIGHT_M: f32 = 400.0;

/// A camera ready for the shader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Clip from world.
    pub clip_from_world: Matrix4<f32>,
    /// Eye position in the world, metres.
    pub eye: Point3<f32>,
    /// Whether the projection is orthographic.
    pub orthographic: bool,
}

fn perspective_reversed(fovy_rad: f32, aspect: f32, near: f32) -> Matrix4<f32> {
    let f = 1.0 / (0.5 * fovy_rad).tan();
    #[rustfmt::skip]
    let m = Matrix4::new(
        f / aspect, 0.0, 0.0, 0.0,
        0.0, f, 0.0, 0.0,
        0.0, 0.0, 0.0, near,
        0.0, 0.0, -1.0, 0.0,
    );
    m
}

fn orthographic_reversed(half_w: f32, half_h: f32, near: f32, far: f32) -> Matrix4<f32> {
    #[rustfmt::skip]
    let m = Matrix4::new(
        1.0 / half_w, 0.0, 0.0, 0.0,
        0.0, 1.0 / half_h, 0.0, 0.0,
        0.0, 0.0, 1.0 / (far - near), far / (far - near),
        0.0, 0.0, 0.0, 1.0,
    );
    m
}

fn world_point(pose: Pose2, local: [f64; 3]) -> Point3<f32> {
    let (s, c) = pose.yaw_rad.sin_cos();
    Point3::new((pose.x_m + c * local[0] - s * local[1]) as f32, (pose.y_m + s * local[0] + c * local[1]) as f32, local[2] as f32)
}

impl Camera {
    /// The camera of `view` for the ego at `ego`, in a `width`×`height` frame.
    #[must_use]
    pub fn new(view: View, task: &Task, ego: Pose2, width: u32, height: u32) -> Self {
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        let up = Vector3::z();
        match view {
            View::Driver => {
                let eye = world_point(ego, DRIVER_EYE_M);
                let pitch = DRIVER_PITCH_DEG.to_radians();
                let dir =
                    Vector3::new((ego.yaw_rad.cos() * pitch.cos()) as f32, (ego.yaw_rad.sin() * pitch.cos()) as f32, pitch.sin() as f32);
                let view_m = Isometry3::look_at_rh(&eye, &(eye + dir), &up).to_homogeneous();
                let proj = perspective_reversed((DRIVER_FOV_DEG as f32).to_radians(), aspect, NEAR_M);
                Self { clip_from_world: proj * view_m, eye, orthographic: false }
            }
            View::Chase => {
                let eye = world_point(ego, [-CHASE_BACK_M, 0.0, CHASE_UP_M]);
                let look = world_point(ego, [5.0, 0.0, 1.0]);
                let view_m = Isometry3::look_at_rh(&eye, &look, &up).to_homogeneous();
                let proj = perspective_reversed((CHASE_FOV_DEG as f32).to_radians(), aspect, NEAR_M);
                Self { clip_from_world: proj * view_m, eye, orthographic: false }
            }
            View::Bev => {
                let (lo, hi) = bev_bounds(task);
                let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
                let mut half_w = 0.5 * (hi[0] - lo[0]) as f32;
                let mut half_h = 0.5 * (hi[1] - lo[1]) as f32;
                if half_w / half_h < aspect {
                    half_w = half_h * aspect;
                } else {
                    half_h = half_w / aspect;
                }
                let eye = Point3::new(centre[0] as f32, centre[1] as f32, BEV_HEIGHT_M);
                let target = Point3::new(centre[0] as f32, centre[1] as f32, 0.0);
                let view_m = Isometry3::look_at_rh(&eye, &target, &Vector3::y()).to_homogeneous();
                let proj = orthographic_reversed(half_w, half_h, 1.0, 2.0 * BEV_HEIGHT_M);
                Self { clip_from_world: proj * view_m, eye, orthographic: true }
            }
        }
    }

    /// The pixel (x right, y down, from the top-left corner) where a world
    /// point lands in a `width`×`height` frame, if it is in front of the camera.
    #[must_use]
    pub fn project(&self, point: [f64; 3], width: u32, height: u32) -> Option<(f64, f64)> {
        let clip = self.clip_from_world * Vector4::new(point[0] as f32, point[1] as f32, point[2] as f32, 1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let (nx, ny) = (f64::from(clip.x / clip.w), f64::from(clip.y / clip.w));
        Some(((nx + 1.0) * 0.5 * f64::from(width), (1.0 - ny) * 0.5 * f64::from(height)))
    }
}

impl Camera {
    /// Whether any point of the box `min`–`max` can land in the frame: false
    /// only when all eight corners lie beyond one and the same side of the
    /// view volume (left, right, bottom, top, or in front of the near plane
    /// or beyond the far one), so a box it rejects holds nothing visible.
    #[must_use]
    pub fn may_see(&self, min: [f32; 3], max: [f32; 3]) -> bool {
        let mut outside = [true; 6];
        for i in 0..8 {
            let corner = Vector4::new(
                if i & 1 == 0 { min[0] } else { max[0] },
                if i & 2 == 0 { min[1] } else { max[1] },
                if i & 4 == 0 { min[2] } else { max[2] },
                1.0,
            );
            let c = self.clip_from_world * corner;
            // wgpu's clip volume: −w ≤ x ≤ w, −w ≤ y ≤ w, 0 ≤ z ≤ w.
            let beyond = [c.x < -c.w, c.x > c.w, c.y < -c.w, c.y > c.w, c.z < 0.0, c.z > c.w];
            for (o, b) in outside.iter_mut().zip(beyond) {
                *o &= b;
            }
        }
        !outside.iter().any(|o| *o)
    }
}

/// The ground rectangle the bird's-eye view must show: the route from start
/// to target with a margin.
#[must_use]
pub fn bev_bounds(task: &Task) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let points = super::mesh::route_points(task);
    for p in points.iter().chain([&task.start_pose, &task.target_pose]) {
        lo = [lo[0].min(p.x_m), lo[1].min(p.y_m)];
        hi = [hi[0].max(p.x_m), hi[1].max(p.y_m)];
    }
    ([lo[0] - BEV_MARGIN_M, lo[1] - BEV_MARGIN_M], [hi[0] + BEV_MARGIN_M, hi[1] + BEV_MARGIN_M])
}

/// The driver's eye pose in the world: where the dashboard mesh is attached.
#[must_use]
pub fn driver_eye(ego: Pose2) -> [f32; 3] {
    let p = world_point(ego, DRIVER_EYE_M);
    [p.x, p.y, p.z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Assets;

    #[test]
    fn bev_shows_start_and_target_inside_the_frame() {
        let assets = Assets::locate(None).unwrap();
        for name in ["t1-straight", "t2-curve"] {
            let task = assets.task(name).unwrap();
            let cam = Camera::new(View::Bev, &task, task.start_pose, 1280, 720);
            for p in [task.start_pose, task.target_pose] {
                let (x, y) = cam.project([p.x_m, p.y_m, 0.0], 1280, 720).unwrap();
                assert!((20.0..1260.0).contains(&x) && (20.0..700.0).contains(&y), "{name}: {x} {y}");
            }
        }
    }

    #[test]
    fn driver_camera_looks_down_the_road() {
        let assets = Assets::locate(None).unwrap();
        let task = assets.task("t1-straight").unwrap();
        let ego = task.start_pose;
        let cam = Camera::new(View::Driver, &task, ego, 1280, 720);
        // A point 15 m ahead on the ground lands in the middle column, just
        // below the centre (the eye is 1.25 m up, pitched 3° down); one 100 m
        // ahead lies above the centre, near the horizon.
        let ahead = |d: f64| [ego.x_m + d * ego.yaw_rad.cos(), ego.y_m + d * ego.yaw_rad.sin(), 0.0];
        let (x, y) = cam.project(ahead(15.0), 1280, 720).unwrap();
        assert!((x - 640.0).abs() < 60.0 && y > 360.0 && y < 450.0, "{x} {y}");
        let (_, far_y) = cam.project(ahead(100.0), 1280, 720).unwrap();
        assert!(far_y < 360.0 && far_y > 320.0, "{far_y}");
        // Behind the car is not projected.
        let behind = [ego.x_m - 30.0 * ego.yaw_rad.cos(), ego.y_m - 30.0 * ego.yaw_rad.sin(), 0.0];
        assert!(cam.project(behind, 1280, 720).is_none());
        // Reversed Z: nearer points have larger depth.
        let depth = |d: f64| {
            let c = cam.clip_from_world * Vector4::new((ego.x_m + d) as f32, ego.y_m as f32, 0.0, 1.0);
            c.z / c.w
        };
        assert!(depth(5.0) > depth(50.0) && depth(50.0) > 0.0 && depth(5.0) < 1.0);
    }

    #[test]
    fn may_see_keeps_boxes_in_view_and_rejects_those_behind_or_aside() {
        let assets = Assets::locate(None).unwrap();
        let task = assets.task("t1-straight").unwrap();
        let ego = task.start_pose;
        let (c, s) = (ego.yaw_rad.cos() as f32, ego.yaw_rad.sin() as f32);
        let (x, y) = (ego.x_m as f32, ego.y_m as f32);
        // A 2 m box `d` m ahead and `l` m to the left of the car.
        let at = |d: f32, l: f32| {
            let (px, py) = (x + c * d - s * l, y + s * d + c * l);
            ([px - 1.0, py - 1.0, 0.0], [px + 1.0, py + 1.0, 2.0])
        };
        for view in [View::Driver, View::Chase] {
            let cam = Camera::new(view, &task, ego, 1280, 720);
            let sees = |(lo, hi): ([f32; 3], [f32; 3])| cam.may_see(lo, hi);
            assert!(sees(at(20.0, 0.0)) && sees(at(300.0, 5.0)), "{view:?}: ahead");
            assert!(!sees(at(-40.0, 0.0)), "{view:?}: behind");
            assert!(!sees(at(10.0, 60.0)) && !sees(at(10.0, -60.0)), "{view:?}: far to the side");
            // A box around the eye itself is seen (it straddles every plane).
            let e = cam.eye;
            assert!(cam.may_see([e.x - 1.0, e.y - 1.0, e.z - 1.0], [e.x + 1.0, e.y + 1.0, e.z + 1.0]));
        }
        // The bird's-eye view sees the start and not a box 2 km away.
        let bev = Camera::new(View::Bev, &task, ego, 1280, 720);
        let (lo, hi) = at(0.0, 0.0);
        assert!(bev.may_see(lo, hi));
        let (lo, hi) = at(2000.0, 0.0);
        assert!(!bev.may_see(lo, hi));
    }
}
