//! Roads: reference lines made of straight and arc segments, lanes offset
//! from them, and the point-to-road projection (Frenet `s`, `d`).
//!
//! A road's *reference line* is the centre line between its two directions,
//! parametrised by arc length `s`. Lateral offsets `d` are positive to the left
//! of the reference direction. Traffic keeps right: lanes `-1, -2, …` lie right of
//! the reference and are driven toward increasing `s`; lanes `1, 2, …` lie left
//! and are driven toward decreasing `s`. Lane `±1` is next to the centre line.
//!
//! Every lane has its own arc-length parametrisation (`lane_s`, measured in the
//! lane's driving direction), exact on arcs because an offset arc is a
//! concentric arc. Projection takes a segment hint, so following a moving
//! object costs amortised O(1): only the hinted segment and its neighbours are
//! tried, with a full search as the fallback when the object jumped.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::geometry::{Pose2, wrap_angle};

/// One piece of a reference line, as written in a town file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum SegmentSpec {
    /// A straight piece.
    Line {
        /// Length, metres.
        length_m: f64,
    },
    /// A circular arc; positive angles turn left.
    Arc {
        /// Radius of the reference line, metres.
        radius_m: f64,
        /// Turned angle, degrees (positive = left).
        angle_deg: f64,
    },
}

/// A road as written in a town file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSpec {
    /// Name used by scenarios.
    pub name: String,
    /// Start of the reference line, metres.
    pub start_m: [f64; 2],
    /// Heading at the start, degrees counter-clockwise from east.
    pub heading_deg: f64,
    /// The pieces, in order.
    pub segments: Vec<SegmentSpec>,
    /// Whether the end joins the start (a block's ring road).
    #[serde(default)]
    pub closed: bool,
}

/// Cross-section shared by every road of a town.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrossSection {
    /// Width of one lane, metres.
    pub lane_width_m: f64,
    /// Lanes in each direction.
    pub lanes_per_direction: u8,
    /// Width of the kerb beyond the road edge, metres.
    pub kerb_width_m: f64,
    /// Height of the kerb, metres (for rendering).
    pub kerb_height_m: f64,
    /// Width of the pavement beyond the kerb, metres.
    pub pavement_width_m: f64,
}

impl Default for CrossSection {
    fn default() -> Self {
        Self { lane_width_m: 3.5, lanes_per_direction: 2, kerb_width_m: 0.2, kerb_height_m: 0.15, pavement_width_m: 3.0 }
    }
}

impl CrossSection {
    /// Distance from the reference line to either road edge, metres.
    #[must_use]
    pub fn half_width_m(&self) -> f64 {
        self.lane_width_m * f64::from(self.lanes_per_direction)
    }

    /// Lateral offset of a lane's centre from the reference line.
    #[must_use]
    pub fn lane_offset_m(&self, lane: i8) -> f64 {
        let k = f64::from(lane.unsigned_abs()) - 0.5;
        f64::from(lane.signum()) * k * self.lane_width_m
    }
}

/// A whole town as written in its TOML file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TownSpec {
    /// Town name.
    pub name: String,
    /// Cross-section of every road.
    #[serde(default)]
    pub cross_section: CrossSection,
    /// The roads; each is junction-free.
    pub roads: Vec<RoadSpec>,
}

/// Why a town file does not describe a usable town.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RoadError {
    /// A segment has a non-positive or non-finite size.
    #[error("road '{road}', segment {index}: {what}")]
    BadSegment {
        /// Road name.
        road: String,
        /// Segment index.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// A road marked closed does not end where it starts.
    #[error("road '{road}' is marked closed but its end is {gap_m:.3} m from its start")]
    NotClosed {
        /// Road name.
        road: String,
        /// Gap between end and start, metres.
        gap_m: f64,
    },
    /// Two roads share a name.
    #[error("two roads are named '{0}'")]
    DuplicateName(String),
    /// A road has no segments.
    #[error("road '{0}' has no segments")]
    Empty(String),
    /// The cross-section is unusable.
    #[error("cross-section: {0}")]
    BadCrossSection(String),
    /// A road's start point or heading is not a finite number.
    #[error("road '{0}': start_m and heading_deg must be finite numbers")]
    BadPlacement(String),
}

/// Wraps an arc length onto a ring of the given length, `[0, length)`.
/// Cheap for the common case of a value at most one lap out of range.
#[must_use]
pub fn wrap_length(s_m: f64, length_m: f64) -> f64 {
    if s_m < 0.0 {
        let w = s_m + length_m;
        if w >= 0.0 { w } else { s_m.rem_euclid(length_m) }
    } else if s_m >= length_m {
        let w = s_m - length_m;
        if w < length_m { w } else { s_m.rem_euclid(length_m) }
    } else {
        s_m
    }
}

/// A hinted projection farther than this from the reference line is not
/// trusted (the point may be nearer another part of the road) and the full
/// search decides.
const NEAR_ACCEPT_M: f64 = 25.0;

/// A reference-line piece with its start pose and arc-length offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start point x, metres.
    pub x0_m: f64,
    /// Start point y, metres.
    pub y0_m: f64,
    /// Heading at the start, radians.
    pub heading0_rad: f64,
    /// Length along the reference line, metres.
    pub length_m: f64,
    /// Signed curvature, 1/m (0 for a line, positive turning left).
    pub curvature_per_m: f64,
    /// Reference arc length at the start of this segment, metres.
    pub s0_m: f64,
    // Cached for projection.
    cos0: f64,
    sin0: f64,
    centre_x_m: f64,
    centre_y_m: f64,
    /// Angle of the start point seen from the arc's centre.
    phi_start_rad: f64,
}

impl Segment {
    fn new(x0_m: f64, y0_m: f64, heading0_rad: f64, length_m: f64, curvature_per_m: f64, s0_m: f64) -> Self {
        let (sin0, cos0) = heading0_rad.sin_cos();
        let (centre_x_m, centre_y_m) =
            if curvature_per_m == 0.0 { (0.0, 0.0) } else { (x0_m - sin0 / curvature_per_m, y0_m + cos0 / curvature_per_m) };
        let phi_start_rad = (y0_m - centre_y_m).atan2(x0_m - centre_x_m);
        Self { x0_m, y0_m, heading0_rad, length_m, curvature_per_m, s0_m, cos0, sin0, centre_x_m, centre_y_m, phi_start_rad }
    }

    /// Pose on the reference line at local arc length `t` (0..=length).
    #[must_use]
    pub fn pose_at(&self, t_m: f64) -> Pose2 {
        let k = self.curvature_per_m;
        if k == 0.0 {
            Pose2 { x_m: self.x0_m + t_m * self.cos0, y_m: self.y0_m + t_m * self.sin0, yaw_rad: self.heading0_rad }
        } else {
            let h = self.heading0_rad + k * t_m;
            let (sh, ch) = h.sin_cos();
            Pose2 { x_m: self.centre_x_m + sh / k, y_m: self.centre_y_m - ch / k, yaw_rad: h }
        }
    }

    /// Pose at local arc length `t`, shifted `d` to the left of the reference.
    #[must_use]
    pub fn offset_pose_at(&self, t_m: f64, d_m: f64) -> Pose2 {
        let p = self.pose_at(t_m);
        let (s, c) = p.yaw_rad.sin_cos();
        Pose2 { x_m: p.x_m - d_m * s, y_m: p.y_m + d_m * c, yaw_rad: p.yaw_rad }
    }

    /// Lane length factor: a lane at offset `d` is `(1 − κ·d)` times as long.
    #[must_use]
    pub fn stretch(&self, d_m: f64) -> f64 {
        1.0 - self.curvature_per_m * d_m
    }

    /// Projects a point: (local t clamped to the segment, signed lateral d,
    /// squared distance to the clamped foot point, whether t was clamped).
    #[must_use]
    pub fn project(&self, px: f64, py: f64) -> (f64, f64, f64, bool) {
        let k = self.curvature_per_m;
        if k == 0.0 {
            let dx = px - self.x0_m;
            let dy = py - self.y0_m;
            let t = dx * self.cos0 + dy * self.sin0;
            let d = -dx * self.sin0 + dy * self.cos0;
            if t < 0.0 {
                (0.0, d, dx * dx + dy * dy, true)
            } else if t > self.length_m {
                let ex = px - (self.x0_m + self.length_m * self.cos0);
                let ey = py - (self.y0_m + self.length_m * self.sin0);
                (self.length_m, d, ex * ex + ey * ey, true)
            } else {
                (t, d, d * d, false)
            }
        } else {
            let vx = px - self.centre_x_m;
            let vy = py - self.centre_y_m;
            let r = 1.0 / k.abs();
            let dist_c = (vx * vx + vy * vy).sqrt();
            // Angle of the point around the centre, relative to the start,
            // in the segment's turning direction.
            let phi_start = self.phi_start_rad;
            let phi = vy.atan2(vx);
            let span = self.length_m * k.abs();
            let rel = wrap_angle(k.signum() * (phi - phi_start) - 0.5 * span) + 0.5 * span;
            // Left-turning arc: centre on the left, so closer to the centre is more left.
            let d = if k > 0.0 { r - dist_c } else { dist_c - r };
            if rel < 0.0 || rel > span {
                let t = if rel < 0.0 { 0.0 } else { self.length_m };
                let foot = self.pose_at(t);
                let ex = px - foot.x_m;
                let ey = py - foot.y_m;
                (t, d, ex * ex + ey * ey, true)
            } else {
                (rel * r, d, d * d, false)
            }
        }
    }
}

/// Where a point lies relative to a road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadProjection {
    /// Index of the road in the town.
    pub road: usize,
    /// Index of the segment of that road.
    pub segment: usize,
    /// Local arc length within the segment, metres.
    pub t_m: f64,
    /// Reference arc length, metres.
    pub s_m: f64,
    /// Signed lateral offset from the reference line (left positive), metres.
    pub d_m: f64,
    /// Squared distance to the foot point, m².
    pub dist2_m2: f64,
}

/// A lane's arc-length table over its road's segments.
#[derive(Debug, Clone, PartialEq)]
struct LaneTable {
    offset_m: f64,
    /// Lane arc length (in the reference direction) at each segment start, plus the total.
    s0_m: Vec<f64>,
}

/// One road: its reference line and lanes.
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// Name used by scenarios.
    pub name: String,
    /// Reference-line segments.
    pub segments: Vec<Segment>,
    /// Total reference length, metres.
    pub length_m: f64,
    /// Whether the road is a ring.
    pub closed: bool,
    lanes: Vec<(i8, LaneTable)>,
}

/// Identifies a lane in a town.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct LaneId {
    /// Index of the road in the town.
    pub road: usize,
    /// Lane number: negative right of the reference (driven toward +s).
    pub lane: i8,
}

impl Road {
    fn build(spec: &RoadSpec, cross: &CrossSection) -> Result<Self, RoadError> {
        if spec.segments.is_empty() {
            return Err(RoadError::Empty(spec.name.clone()));
        }
        let mut segments = Vec::with_capacity(spec.segments.len());
        let mut x = spec.start_m[0];
        let mut y = spec.start_m[1];
        let mut h = spec.heading_deg.to_radians();
        let mut s = 0.0;
        for (index, seg) in spec.segments.iter().enumerate() {
            let bad = |what: &str| RoadError::BadSegment { road: spec.name.clone(), index, what: what.to_owned() };
            let (length, curvature) = match *seg {
                SegmentSpec::Line { length_m } => {
                    if !(length_m.is_finite() && length_m > 0.0 && length_m <= 1e5) {
                        return Err(bad("length_m must be a positive number up to 1e5"));
                    }
                    (length_m, 0.0)
                }
                SegmentSpec::Arc { radius_m, angle_deg } => {
                    if !(radius_m.is_finite() && radius_m > cross.half_width_m() && radius_m <= 1e5) {
                        return Err(bad("radius_m must exceed the road's half width and be at most 1e5"));
                    }
                    if !(angle_deg.is_finite() && angle_deg != 0.0 && angle_deg.abs() < 360.0) {
                        return Err(bad("angle_deg must be non-zero and under 360"));
                    }
                    (radius_m * angle_deg.abs().to_radians(), angle_deg.signum() / radius_m)
                }
            };
            let segment = Segment::new(x, y, h, length, curvature, s);
            let end = segment.pose_at(length);
            x = end.x_m;
            y = end.y_m;
            h = end.yaw_rad;
            s += length;
            segments.push(segment);
        }
        if spec.closed {
            let gap = (x - spec.start_m[0]).hypot(y - spec.start_m[1]);
            if gap > 1e-3 || wrap_angle(h - spec.heading_deg.to_radians()).abs() > 1e-6 {
                return Err(RoadError::NotClosed { road: spec.name.clone(), gap_m: gap });
            }
        }
        let n = i8::try_from(cross.lanes_per_direction).map_err(|_| RoadError::BadCrossSection("too many lanes".into()))?;
        let mut lanes = Vec::new();
        for lane in (-n..=n).filter(|l| *l != 0) {
            let offset_m = cross.lane_offset_m(lane);
            let mut s0_m = Vec::with_capacity(segments.len() + 1);
            let mut acc = 0.0;
            for seg in &segments {
                s0_m.push(acc);
                acc += seg.length_m * seg.stretch(offset_m);
            }
            s0_m.push(acc);
            lanes.push((lane, LaneTable { offset_m, s0_m }));
        }
        Ok(Self { name: spec.name.clone(), segments, length_m: s, closed: spec.closed, lanes })
    }

    fn lane_table(&self, lane: i8) -> Option<&LaneTable> {
        self.lanes.iter().find(|(l, _)| *l == lane).map(|(_, t)| t)
    }

    /// Lane numbers of this road.
    pub fn lane_numbers(&self) -> impl Iterator<Item = i8> + '_ {
        self.lanes.iter().map(|(l, _)| *l)
    }

    /// Length of a lane along its centre, metres (None if the lane does not exist).
    #[must_use]
    pub fn lane_length_m(&self, lane: i8) -> Option<f64> {
        self.lane_table(lane).and_then(|t| t.s0_m.last().copied())
    }

    /// Full search over this road's segments.
    #[must_use]
    pub fn project_brute_force(&self, road_index: usize, px: f64, py: f64) -> RoadProjection {
        let mut best = RoadProjection { road: road_index, segment: 0, t_m: 0.0, s_m: 0.0, d_m: 0.0, dist2_m2: f64::INFINITY };
        for (i, seg) in self.segments.iter().enumerate() {
            let (t, d, dist2, _) = seg.project(px, py);
            if dist2 < best.dist2_m2 {
                best = RoadProjection { road: road_index, segment: i, t_m: t, s_m: seg.s0_m + t, d_m: d, dist2_m2: dist2 };
            }
        }
        best
    }

    /// Projection starting from a segment hint: tries the hinted segment and
    /// its neighbours and falls back to the full search when the foot point
    /// is not inside one of them.
    #[must_use]
    pub fn project_near(&self, road_index: usize, hint_segment: usize, px: f64, py: f64) -> RoadProjection {
        let n = self.segments.len();
        let hint = hint_segment.min(n - 1);
        let mut best: Option<RoadProjection> = None;
        let candidates = [Some(hint), self.next_segment(hint), self.prev_segment(hint)];
        for i in candidates.into_iter().flatten() {
            let seg = &self.segments[i];
            let (t, d, dist2, clamped) = seg.project(px, py);
            if !clamped && dist2 < NEAR_ACCEPT_M * NEAR_ACCEPT_M && best.is_none_or(|b| dist2 < b.dist2_m2) {
                best = Some(RoadProjection { road: road_index, segment: i, t_m: t, s_m: seg.s0_m + t, d_m: d, dist2_m2: dist2 });
            }
        }
        match best {
            Some(b) => b,
            None => self.project_brute_force(road_index, px, py),
        }
    }

    fn next_segment(&self, i: usize) -> Option<usize> {
        if i + 1 < self.segments.len() {
            Some(i + 1)
        } else if self.closed {
            Some(0)
        } else {
            None
        }
    }

    fn prev_segment(&self, i: usize) -> Option<usize> {
        if i > 0 {
            Some(i - 1)
        } else if self.closed {
            Some(self.segments.len() - 1)
        } else {
            None
        }
    }

    /// The segment and local arc length at reference arc length `s` (wrapped on a ring, clamped
    /// on an open road), with the segment found from a hint.
    #[must_use]
    pub fn segment_at_s(&self, s_m: f64, hint: usize) -> (usize, f64) {
        let s = self.wrap_s(s_m, self.length_m);
        let mut i = hint.min(self.segments.len() - 1);
        // Walk from the hint; consecutive queries move by at most a few segments.
        for _ in 0..=self.segments.len() {
            let seg = &self.segments[i];
            if s < seg.s0_m {
                i = if i == 0 { self.segments.len() - 1 } else { i - 1 };
            } else if s > seg.s0_m + seg.length_m && i + 1 < self.segments.len() {
                i += 1;
            } else {
                break;
            }
        }
        let seg = &self.segments[i];
        (i, (s - seg.s0_m).clamp(0.0, seg.length_m))
    }

    fn wrap_s(&self, s_m: f64, length_m: f64) -> f64 {
        if self.closed { wrap_length(s_m, length_m) } else { s_m.clamp(0.0, length_m) }
    }

    /// Converts a position on the reference line to the lane's own arc length,
    /// measured in the lane's driving direction.
    #[must_use]
    pub fn lane_s(&self, lane: i8, segment: usize, t_m: f64) -> Option<f64> {
        let table = self.lane_table(lane)?;
        let seg = self.segments.get(segment)?;
        let geom = table.s0_m[segment] + t_m.clamp(0.0, seg.length_m) * seg.stretch(table.offset_m);
        let total = table.s0_m[self.segments.len()];
        Some(if lane < 0 { geom } else { total - geom })
    }

    /// Pose on a lane's centre at its arc length `lane_s` (driving direction),
    /// with its segment found from a hint. Returns `(pose, segment)`; the
    /// pose's yaw points in the lane's driving direction.
    #[must_use]
    pub fn lane_pose(&self, lane: i8, lane_s_m: f64, hint: usize) -> Option<(Pose2, usize)> {
        let table = self.lane_table(lane)?;
        let total = table.s0_m[self.segments.len()];
        let s_drive = self.wrap_s(lane_s_m, total);
        let geom = if lane < 0 { s_drive } else { total - s_drive };
        let n = self.segments.len();
        let mut i = hint.min(n - 1);
        for _ in 0..=n {
            if geom < table.s0_m[i] {
                i = if i == 0 { n - 1 } else { i - 1 };
            } else if geom > table.s0_m[i + 1] && i + 1 < n {
                i += 1;
            } else {
                break;
            }
        }
        let seg = &self.segments[i];
        let t = ((geom - table.s0_m[i]) / seg.stretch(table.offset_m)).clamp(0.0, seg.length_m);
        let mut pose = seg.offset_pose_at(t, table.offset_m);
        if lane > 0 {
            pose.yaw_rad = wrap_angle(pose.yaw_rad + std::f64::consts::PI);
        }
        Some((pose, i))
    }

    /// Signed curvature of a lane at a segment, in the lane's driving direction
    /// (positive = the lane turns left).
    #[must_use]
    pub fn lane_curvature_per_m(&self, lane: i8, segment: usize) -> f64 {
        let Some(table) = self.lane_table(lane) else { return 0.0 };
        let Some(seg) = self.segments.get(segment) else { return 0.0 };
        let k = seg.curvature_per_m / seg.stretch(table.offset_m);
        // A lane driven against the reference turns the other way.
        if lane < 0 { k } else { -k }
    }
}

/// All roads of a town.
#[derive(Debug, Clone, PartialEq)]
pub struct Town {
    /// Town name.
    pub name: String,
    /// Cross-section of every road.
    pub cross_section: CrossSection,
    /// The roads.
    pub roads: Vec<Road>,
}

impl Town {
    /// Builds a town from its file's contents.
    ///
    /// # Errors
    /// When a segment is degenerate, a closed road does not close, or names clash.
    pub fn build(spec: &TownSpec) -> Result<Self, RoadError> {
        let cs = spec.cross_section;
        if !(cs.lane_width_m.is_finite() && cs.lane_width_m > 0.0) || cs.lanes_per_direction == 0 {
            return Err(RoadError::BadCrossSection("lane_width_m must be positive and lanes_per_direction at least 1".into()));
        }
        for (name, v) in [("kerb_width_m", cs.kerb_width_m), ("kerb_height_m", cs.kerb_height_m), ("pavement_width_m", cs.pavement_width_m)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RoadError::BadCrossSection(format!("{name} = {v} must be a number at least 0")));
            }
        }
        // Bounds far past any street's.
        for (name, v, max) in [
            ("lane_width_m", cs.lane_width_m, 10.0),
            ("kerb_width_m", cs.kerb_width_m, 5.0),
            ("kerb_height_m", cs.kerb_height_m, 2.0),
            ("pavement_width_m", cs.pavement_width_m, 50.0),
            ("lanes_per_direction", f64::from(cs.lanes_per_direction), 8.0),
        ] {
            if v > max {
                return Err(RoadError::BadCrossSection(format!("{name} = {v:e} is more than {max}")));
            }
        }
        let mut roads = Vec::with_capacity(spec.roads.len());
        for r in &spec.roads {
            if roads.iter().any(|x: &Road| x.name == r.name) {
                return Err(RoadError::DuplicateName(r.name.clone()));
            }
            if !(r.start_m.iter().all(|v| v.is_finite() && v.abs() <= 1e6) && r.heading_deg.abs() <= 360.0) {
                return Err(RoadError::BadPlacement(r.name.clone()));
            }
            roads.push(Road::build(r, &cs)?);
        }
        Ok(Self { name: spec.name.clone(), cross_section: cs, roads })
    }

    /// Index of a road by name.
    #[must_use]
    pub fn road_index(&self, name: &str) -> Option<usize> {
        self.roads.iter().position(|r| r.name == name)
    }

    /// Projection onto the nearest road of the town (full search).
    #[must_use]
    pub fn project_brute_force(&self, point: Point2<f64>) -> Option<RoadProjection> {
        self.roads
            .iter()
            .enumerate()
            .map(|(i, r)| r.project_brute_force(i, point.x, point.y))
            .min_by(|a, b| a.dist2_m2.total_cmp(&b.dist2_m2))
    }
}
