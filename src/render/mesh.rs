//! Triangle meshes built on the CPU: the town (ground, road surface, lane
//! markings, kerbs, pavements, buildings), the task's start and target
//! markers, a unit car, and the driven trail. Pure functions of the town and
//! the task, so they are tested without a GPU.
//!
//! World frame: the simulator's `x` (east) and `y` (north) in metres, `z` up.

use bytemuck::{Pod, Zeroable};

use crate::sim::road::Segment;
use crate::sim::{Pose2, Road, Task, Town};

/// One vertex: position (m), normal, and colour; `color[3]` is how much the
/// instance's colour replaces the vertex colour (car bodies take the car's
/// paint, glass and tyres keep theirs).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position, metres.
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Linear RGB and the tint weight.
    pub color: [f32; 4],
}

/// An indexed triangle list.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Three indices per triangle, counter-clockwise seen from the front.
    pub indices: Vec<u32>,
}

/// Linear-RGB colours of the scene, in one place.
pub mod palette {
    /// Asphalt.
    pub const ROAD: [f32; 3] = [0.09, 0.09, 0.10];
    /// White lane markings.
    pub const MARKING: [f32; 3] = [0.85, 0.85, 0.82];
    /// The yellow centre line.
    pub const CENTRE_LINE: [f32; 3] = [0.80, 0.55, 0.05];
    /// Kerb stone.
    pub const KERB: [f32; 3] = [0.55, 0.55, 0.52];
    /// Pavement slabs.
    pub const PAVEMENT: [f32; 3] = [0.32, 0.30, 0.28];
    /// Grass.
    pub const GROUND: [f32; 3] = [0.10, 0.22, 0.06];
    /// The start marker (green) and target marker (red).
    pub const START: [f32; 3] = [0.05, 0.75, 0.08];
    /// The target marker.
    pub const TARGET: [f32; 3] = [0.85, 0.03, 0.03];
    /// The ego car's paint.
    pub const EGO: [f32; 3] = [0.95, 0.45, 0.02];
    /// Traffic paints, cycled.
    pub const TRAFFIC: [[f32; 3]; 4] = [[0.60, 0.62, 0.65], [0.05, 0.12, 0.40], [0.75, 0.75, 0.72], [0.04, 0.04, 0.05]];
    /// The driven trail.
    pub const TRAIL: [f32; 3] = [0.05, 0.35, 0.95];
    /// Window glass.
    pub const GLASS: [f32; 3] = [0.02, 0.03, 0.05];
    /// Tyres and the dashboard.
    pub const RUBBER: [f32; 3] = [0.015, 0.015, 0.015];
    /// Building walls, cycled.
    pub const WALLS: [[f32; 3]; 4] = [[0.45, 0.38, 0.30], [0.35, 0.35, 0.38], [0.50, 0.45, 0.38], [0.28, 0.22, 0.18]];
}

/// Heights of the layers, so that coplanar surfaces never fight in the depth buffer.
mod layer {
    pub const GROUND_Z: f32 = -0.05;
    pub const ROAD_Z: f32 = 0.0;
    pub const MARKING_Z: f32 = 0.012;
    pub const MARKER_Z: f32 = 0.025;
    pub const TRAIL_Z: f32 = 0.04;
}

/// Lane-marking pattern: dash and gap lengths, and the line width, metres.
const DASH_M: f64 = 3.0;
const GAP_M: f64 = 6.0;
const LINE_WIDTH_M: f64 = 0.15;
/// Arcs are cut into pieces of at most this many radians.
const ARC_STEP_RAD: f64 = 0.035;

impl Mesh {
    /// Number of triangles.
    #[must_use]
    pub fn triangles(&self) -> usize {
        self.indices.len() / 3
    }

    /// Appends another mesh.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.indices.extend(other.indices.iter().map(|i| i + base));
    }

    /// A flat quad `a b c d` (counter-clockwise seen from the side its normal points to).
    pub fn quad(&mut self, corners: [[f32; 3]; 4], color: [f32; 3], tint: f32) {
        let [a, b, c, _] = corners;
        let n = normalize(cross(sub(b, a), sub(c, a)));
        let base = self.vertices.len() as u32;
        for p in corners {
            self.vertices.push(Vertex { position: p, normal: n, color: [color[0], color[1], color[2], tint] });
        }
        self.indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }

    /// An axis-aligned box from `min` to `max` (no bottom face).
    pub fn cuboid(&mut self, min: [f32; 3], max: [f32; 3], color: [f32; 3], tint: f32) {
        let [x0, y0, z0] = min;
        let [x1, y1, z1] = max;
        self.quad([[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], color, tint);
        self.quad([[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]], color, tint);
        self.quad([[x1, y1, z0], [x0, y1, z0], [x0, y1, z1], [x1, y1, z1]], color, tint);
        self.quad([[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]], color, tint);
        self.quad([[x0, y1, z0], [x0, y0, z0], [x0, y0, z1], [x0, y1, z1]], color, tint);
    }

    /// A box with its footprint given as four ground corners (counter-clockwise
    /// from above), from `z0` to `z1` (no bottom face).
    pub fn prism(&mut self, corners: [[f32; 2]; 4], z0: f32, z1: f32, color: [f32; 3]) {
        let top: Vec<[f32; 3]> = corners.iter().map(|c| [c[0], c[1], z1]).collect();
        self.quad([top[0], top[1], top[2], top[3]], color, 0.0);
        for i in 0..4 {
            let a = corners[i];
            let b = corners[(i + 1) % 4];
            self.quad([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]], color, 0.0);
        }
    }

    /// A flat disc of `radius` around `(x, y)` at height `z`.
    pub fn disc(&mut self, x: f32, y: f32, z: f32, radius: f32, color: [f32; 3]) {
        const SIDES: u32 = 32;
        let base = self.vertices.len() as u32;
        let up = [0.0, 0.0, 1.0];
        let c = [color[0], color[1], color[2], 0.0];
        self.vertices.push(Vertex { position: [x, y, z], normal: up, color: c });
        for i in 0..SIDES {
            let a = std::f32::consts::TAU * i as f32 / SIDES as f32;
            self.vertices.push(Vertex { position: [x + radius * a.cos(), y + radius * a.sin(), z], normal: up, color: c });
        }
        for i in 0..SIDES {
            self.indices.extend_from_slice(&[base, base + 1 + i, base + 1 + (i + 1) % SIDES]);
        }
    }

    /// A flat ribbon of `width` along a polyline at height `z`.
    pub fn ribbon(&mut self, points: &[[f64; 2]], width: f64, z: f32, color: [f32; 3]) {
        for pair in points.windows(2) {
            let [a, b] = [pair[0], pair[1]];
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            if len < 1e-6 {
                continue;
            }
            let (nx, ny) = (-dy / len * 0.5 * width, dx / len * 0.5 * width);
            let p = |x: f64, y: f64| [x as f32, y as f32, z];
            self.quad([p(a[0] - nx, a[1] - ny), p(b[0] - nx, b[1] - ny), p(b[0] + nx, b[1] + ny), p(a[0] + nx, a[1] + ny)], color, 0.0);
        }
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
    [v[0] / n, v[1] / n, v[2] / n]
}

/// Reference-line stations of a segment: arcs cut into short pieces, lines
/// into one.
fn stations(seg: &Segment) -> Vec<f64> {
    let pieces =
        if seg.curvature_per_m == 0.0 { 1 } else { ((seg.length_m * seg.curvature_per_m.abs()) / ARC_STEP_RAD).ceil().max(1.0) as usize };
    (0..=pieces).map(|i| seg.length_m * i as f64 / pieces as f64).collect()
}

/// The strip between lateral offsets `d0 < d1` along a whole road, at height `z`.
fn road_strip(mesh: &mut Mesh, road: &Road, d0: f64, d1: f64, z: f32, color: [f32; 3]) {
    for seg in &road.segments {
        strip_between(mesh, seg, &stations(seg), d0, d1, z, color);
    }
}

fn strip_between(mesh: &mut Mesh, seg: &Segment, ts: &[f64], d0: f64, d1: f64, z: f32, color: [f32; 3]) {
    for pair in ts.windows(2) {
        let p = |t: f64, d: f64| {
            let q = seg.offset_pose_at(t, d);
            [q.x_m as f32, q.y_m as f32, z]
        };
        mesh.quad([p(pair[0], d0), p(pair[1], d0), p(pair[1], d1), p(pair[0], d1)], color, 0.0);
    }
}

/// A vertical wall along a whole road at offset `d`, from `z0` to `z1`,
/// facing left (`+d`) when `facing_left`.
fn road_wall(mesh: &mut Mesh, road: &Road, d: f64, z0: f32, z1: f32, facing_left: bool, color: [f32; 3]) {
    for seg in &road.segments {
        for pair in stations(seg).windows(2) {
            let (ta, tb) = if facing_left { (pair[1], pair[0]) } else { (pair[0], pair[1]) };
            let a = seg.offset_pose_at(ta, d);
            let b = seg.offset_pose_at(tb, d);
            let (ax, ay, bx, by) = (a.x_m as f32, a.y_m as f32, b.x_m as f32, b.y_m as f32);
            mesh.quad([[ax, ay, z0], [bx, by, z0], [bx, by, z1], [ax, ay, z1]], color, 0.0);
        }
    }
}

/// Dashed line centred at offset `d` along a whole road.
fn dashed_line(mesh: &mut Mesh, road: &Road, d: f64, color: [f32; 3]) {
    let period = DASH_M + GAP_M;
    for seg in &road.segments {
        // Dashes keep their phase along the reference line across segments.
        let stretch = seg.stretch(d).max(1e-3);
        let mut s = (seg.s0_m / period).ceil() * period - seg.s0_m;
        while s < seg.length_m {
            let t1 = (s + DASH_M / stretch).min(seg.length_m);
            let mut ts: Vec<f64> = stations(seg).into_iter().filter(|t| *t > s && *t < t1).collect();
            ts.insert(0, s);
            ts.push(t1);
            strip_between(mesh, seg, &ts, d - 0.5 * LINE_WIDTH_M, d + 0.5 * LINE_WIDTH_M, layer::MARKING_Z, color);
            s += period;
        }
    }
}

/// A tiny deterministic generator for the buildings' sizes (the same town
/// always looks the same).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Buildings along the inner (left) side of a ring road's straight pieces.
fn buildings(mesh: &mut Mesh, road: &Road, inner_edge_m: f64, seed: u64) {
    let mut rng = Lcg(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03);
    for (k, seg) in road.segments.iter().enumerate() {
        if seg.curvature_per_m != 0.0 {
            continue;
        }
        let mut t = rng.range(2.0, 8.0);
        while t + 12.0 < seg.length_m {
            let len = rng.range(12.0, 30.0).min(seg.length_m - t);
            let setback = rng.range(2.0, 6.0);
            let depth = rng.range(12.0, 24.0);
            let height = rng.range(6.0, 22.0) as f32;
            let d0 = inner_edge_m + setback;
            let d1 = d0 + depth;
            let c = |t: f64, d: f64| {
                let p = seg.offset_pose_at(t, d);
                [p.x_m as f32, p.y_m as f32]
            };
            let color = palette::WALLS[(k + (t as usize)) % palette::WALLS.len()];
            // Counter-clockwise from above: along the road, then inward.
            mesh.prism([c(t, d0), c(t + len, d0), c(t + len, d1), c(t, d1)], layer::ROAD_Z, height, color);
            t += len + rng.range(4.0, 10.0);
        }
    }
}

/// The town's static geometry: ground, every road with its markings, kerbs,
/// pavements and the buildings inside each ring.
#[must_use]
pub fn town_mesh(town: &Town) -> Mesh {
    let mut mesh = Mesh::default();
    let cs = town.cross_section;
    let half = cs.half_width_m();
    let kerb_out = half + cs.kerb_width_m;
    let pave_out = kerb_out + cs.pavement_width_m;
    let kerb_z = cs.kerb_height_m as f32;

    for (i, road) in town.roads.iter().enumerate() {
        road_strip(&mut mesh, road, -half, half, layer::ROAD_Z, palette::ROAD);
        // Edge lines, the centre line (solid) and the lane dividers (dashed).
        for side in [-1.0, 1.0] {
            let d = side * (half - 0.3);
            road_strip(&mut mesh, road, d - 0.5 * LINE_WIDTH_M, d + 0.5 * LINE_WIDTH_M, layer::MARKING_Z, palette::MARKING);
            for lane in 1..cs.lanes_per_direction {
                dashed_line(&mut mesh, road, side * f64::from(lane) * cs.lane_width_m, palette::MARKING);
            }
        }
        for d in [-0.12, 0.12] {
            road_strip(&mut mesh, road, d - 0.5 * LINE_WIDTH_M, d + 0.5 * LINE_WIDTH_M, layer::MARKING_Z, palette::CENTRE_LINE);
        }
        // Kerbs (top and the face toward the road) and pavements, both sides.
        road_strip(&mut mesh, road, half, kerb_out, kerb_z, palette::KERB);
        road_strip(&mut mesh, road, -kerb_out, -half, kerb_z, palette::KERB);
        road_wall(&mut mesh, road, half, layer::ROAD_Z, kerb_z, false, palette::KERB);
        road_wall(&mut mesh, road, -half, layer::ROAD_Z, kerb_z, true, palette::KERB);
        road_strip(&mut mesh, road, kerb_out, pave_out, kerb_z, palette::PAVEMENT);
        road_strip(&mut mesh, road, -pave_out, -kerb_out, kerb_z, palette::PAVEMENT);
        road_wall(&mut mesh, road, pave_out, layer::GROUND_Z, kerb_z, true, palette::PAVEMENT);
        road_wall(&mut mesh, road, -pave_out, layer::GROUND_Z, kerb_z, false, palette::PAVEMENT);
        if road.closed {
            buildings(&mut mesh, road, pave_out, i as u64 + 1);
        }
    }
    // Ground: a quad well beyond every road, last, so that the depth test
    // rejects it early wherever a road or a building covers it.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for road in &town.roads {
        for seg in &road.segments {
            for t in stations(seg) {
                let p = seg.pose_at(t);
                lo = [lo[0].min(p.x_m), lo[1].min(p.y_m)];
                hi = [hi[0].max(p.x_m), hi[1].max(p.y_m)];
            }
        }
    }
    let margin = 1500.0;
    let (x0, y0, x1, y1) = ((lo[0] - margin) as f32, (lo[1] - margin) as f32, (hi[0] + margin) as f32, (hi[1] + margin) as f32);
    let g = layer::GROUND_Z;
    mesh.quad([[x0, y0, g], [x1, y0, g], [x1, y1, g], [x0, y1, g]], palette::GROUND, 0.0);

    mesh
}

/// A run of consecutive triangles of a mesh and the box around them, for
/// culling: `indices[first_index .. first_index + index_count]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chunk {
    /// First index of the run.
    pub first_index: u32,
    /// Indices in the run (three per triangle).
    pub index_count: u32,
    /// The box's lowest corner, metres.
    pub min: [f32; 3],
    /// Its highest corner.
    pub max: [f32; 3],
}

/// Cuts `mesh`'s triangles, in their order, into runs whose boxes span at
/// most `extent_m` across the ground (a triangle larger than that is a run
/// of its own). Drawing the runs that a camera can see, in order, draws the
/// same picture as the whole mesh: the order, which decides between
/// coplanar surfaces, is kept.
#[must_use]
pub fn chunks(mesh: &Mesh, extent_m: f32) -> Vec<Chunk> {
    let mut out: Vec<Chunk> = Vec::new();
    for (t, tri) in mesh.indices.chunks_exact(3).enumerate() {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for &i in tri {
            let p = mesh.vertices[i as usize].position;
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let first_index = 3 * t as u32;
        if let Some(c) = out.last_mut() {
            let (min, max) = (std::array::from_fn(|a| c.min[a].min(lo[a])), std::array::from_fn(|a| c.max[a].max(hi[a])));
            if max[0] - min[0] <= extent_m && max[1] - min[1] <= extent_m {
                *c = Chunk { index_count: c.index_count + 3, min, max, ..*c };
                continue;
            }
        }
        out.push(Chunk { first_index, index_count: 3, min: lo, max: hi });
    }
    out
}

/// Radius of the start marker's disc, metres.
pub const START_MARKER_RADIUS_M: f64 = 1.6;

/// The green start and red target markers: a disc on the road (the target's
/// is its success radius) and a flag post at the lane's right edge.
#[must_use]
pub fn marker_mesh(task: &Task) -> Mesh {
    let mut mesh = Mesh::default();
    let lane_half = 0.5 * task.town.cross_section.lane_width_m;
    for (pose, radius, color) in [
        (task.start_pose, START_MARKER_RADIUS_M, palette::START),
        (task.target_pose, task.scenario.target.radius_m.min(lane_half * 1.6), palette::TARGET),
    ] {
        mesh.disc(pose.x_m as f32, pose.y_m as f32, layer::MARKER_Z, radius as f32, color);
        let (s, c) = pose.yaw_rad.sin_cos();
        let right = lane_half + 0.4;
        let (px, py) = (pose.x_m + right * s, pose.y_m - right * c);
        let (px, py) = (px as f32, py as f32);
        mesh.cuboid([px - 0.06, py - 0.06, 0.0], [px + 0.06, py + 0.06, 2.8], palette::MARKING, 0.0);
        // The flag: a panel along the driving direction, seen from both sides.
        let (fx, fy) = ((0.9 * c) as f32, (0.9 * s) as f32);
        let (lo, hi) = (2.0, 2.75);
        let panel = [[px, py, lo], [px + fx, py + fy, lo], [px + fx, py + fy, hi], [px, py, hi]];
        mesh.quad(panel, color, 0.0);
        mesh.quad([panel[1], panel[0], panel[3], panel[2]], color, 0.0);
    }
    mesh
}

/// A low-poly car one unit long, wide and high, centred on its footprint
/// (x forward, y left, z up from the ground): the renderer scales it to the
/// car's length, width and height. The body takes the instance's paint.
#[must_use]
pub fn car_mesh() -> Mesh {
    let mut mesh = Mesh::default();
    let white = [1.0, 1.0, 1.0];
    // Lower body, from 0.2 to 0.62 of the height.
    mesh.cuboid([-0.5, -0.5, 0.2], [0.5, 0.5, 0.62], white, 1.0);
    // Cabin: glass band, then the roof.
    mesh.cuboid([-0.32, -0.45, 0.62], [0.18, 0.45, 0.9], palette::GLASS, 0.0);
    mesh.cuboid([-0.3, -0.43, 0.9], [0.14, 0.43, 1.0], white, 1.0);
    // Wheels as dark blocks at the corners.
    for x in [-0.32, 0.32] {
        for y in [-0.5, 0.38] {
            mesh.cuboid([x - 0.09, y, 0.0], [x + 0.09, y + 0.12, 0.3], palette::RUBBER, 0.0);
        }
    }
    mesh
}

/// A trail of driven positions as a thin ribbon on the road.
#[must_use]
pub fn trail_mesh(points: &[[f64; 2]], color: [f32; 3]) -> Mesh {
    let mut mesh = Mesh::default();
    mesh.ribbon(points, 0.35, layer::TRAIL_Z, color);
    mesh
}

/// The dashboard edge seen from the driver's seat, in the camera's vehicle
/// frame (x forward, y left, z up, metres from the eye): a dark shelf across
/// the bottom of the view.
#[must_use]
pub fn dashboard_mesh() -> Mesh {
    let mut mesh = Mesh::default();
    mesh.cuboid([0.45, -1.5, -0.9], [0.6, 1.5, -0.3], palette::RUBBER, 0.0);
    mesh
}

/// Points along the task's route lane from its start to its target, every ~2 m.
#[must_use]
pub fn route_points(task: &Task) -> Vec<Pose2> {
    let road = &task.town.roads[task.route.road];
    let (a, b) = (task.start_lane_s_m, task.target_lane_s_m);
    let n = ((b - a).abs() / 2.0).ceil().max(1.0) as usize;
    let mut hint = 0;
    (0..=n)
        .filter_map(|i| {
            let s = a + (b - a) * i as f64 / n as f64;
            road.lane_pose(task.route.lane, s, hint).map(|(p, h)| {
                hint = h;
                p
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Assets;

    #[test]
    fn town_mesh_is_well_formed_and_modest() {
        let assets = Assets::locate(None).unwrap();
        let task = assets.task("t2-curve").unwrap();
        let mesh = town_mesh(&task.town);
        assert!(mesh.indices.iter().all(|&i| (i as usize) < mesh.vertices.len()));
        assert!(mesh.vertices.iter().all(|v| v.position.iter().chain(&v.normal).all(|x| x.is_finite())));
        let unit = mesh.vertices.iter().all(|v| (v.normal.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-3);
        assert!(unit, "every normal is a unit vector");
        // Detailed enough to have kerbs, dashes and buildings, small enough for lavapipe.
        assert!(mesh.triangles() > 5_000 && mesh.triangles() < 200_000, "{} triangles", mesh.triangles());
    }

    #[test]
    fn road_surface_faces_up_and_buildings_stand_inside_the_rings() {
        let assets = Assets::locate(None).unwrap();
        let task = assets.task("t1-straight").unwrap();
        let mesh = town_mesh(&task.town);
        // Every road-coloured vertex faces the sky.
        for v in mesh.vertices.iter().filter(|v| v.color[..3] == palette::ROAD) {
            assert!(v.normal[2] > 0.99);
        }
        // Buildings (the only tall things) never stand on a road.
        for v in mesh.vertices.iter().filter(|v| v.position[2] > 1.0) {
            let p = nalgebra::Point2::new(f64::from(v.position[0]), f64::from(v.position[1]));
            let on_road = task.town.project_brute_force(p).is_some_and(|pr| pr.d_m.abs() < task.town.cross_section.half_width_m());
            assert!(!on_road, "a building corner at {p:?} lies on a road");
        }
    }

    #[test]
    fn markers_sit_at_the_task_poses() {
        let assets = Assets::locate(None).unwrap();
        let task = assets.task("t2-curve").unwrap();
        let mesh = marker_mesh(&task);
        let near = |pose: Pose2, color: [f32; 3]| {
            mesh.vertices.iter().any(|v| {
                v.color[..3] == color && f64::from(v.position[0] - pose.x_m as f32).hypot(f64::from(v.position[1] - pose.y_m as f32)) < 1e-3
            })
        };
        assert!(near(task.start_pose, palette::START));
        assert!(near(task.target_pose, palette::TARGET));
        assert!(route_points(&task).len() > 50);
    }

    #[test]
    fn chunks_cover_every_triangle_in_order_in_boxes_that_hold_them() {
        let assets = Assets::locate(None).unwrap();
        for name in ["t1-straight", "t2-curve"] {
            let task = assets.task(name).unwrap();
            let mesh = town_mesh(&task.town);
            let extent = 40.0;
            let runs = chunks(&mesh, extent);
            // Back to back from the first index to the last: every triangle once, in order.
            let mut next = 0;
            for c in &runs {
                assert_eq!(c.first_index, next, "{name}: runs are consecutive");
                assert!(c.index_count > 0 && c.index_count % 3 == 0);
                next = c.first_index + c.index_count;
                // Each vertex of the run inside its box, and the box no wider
                // than the extent unless it holds a single larger triangle.
                for &i in &mesh.indices[c.first_index as usize..next as usize] {
                    let p = mesh.vertices[i as usize].position;
                    assert!((0..3).all(|a| c.min[a] <= p[a] && p[a] <= c.max[a]), "{name}: {p:?} outside its run's box");
                }
                let wide = c.max[0] - c.min[0] > extent || c.max[1] - c.min[1] > extent;
                assert!(!wide || c.index_count == 3, "{name}: a run of {} indices spans {:?}–{:?}", c.index_count, c.min, c.max);
            }
            assert_eq!(next as usize, mesh.indices.len(), "{name}: the runs end at the last index");
            // Fine enough to cull (tens of runs at least), coarse enough to draw.
            assert!(runs.len() > 20 && runs.len() < mesh.triangles() / 4, "{name}: {} runs of {} triangles", runs.len(), mesh.triangles());
        }
    }
}
