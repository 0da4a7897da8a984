//! The observation vector: a fixed-length, documented layout, each entry
//! divided by a scale so that typical values are of unit order.
//!
//! Frames: "ego frame" is x forward, y left; lateral quantities are positive to
//! the left of the driving direction; steering is positive to the *right*, as
//! in the action (SPEC.md). The route lane is the lane the task starts in.
//!
//! | index | name | unit | scale | meaning |
//! |---|---|---|---|---|
//! | 0 | `speed` | m/s | 20 | speed over ground |
//! | 1 | `lateral_offset` | m | 1.75 | offset from the route lane's centre, left + |
//! | 2 | `heading_error` | rad | 0.5 | ego yaw minus lane yaw, left + |
//! | 3 | `yaw_rate` | rad/s | 0.5 | counter-clockwise + |
//! | 4 | `wheel_angle` | 1 | 1 | road-wheel angle / max, right + (as the action) |
//! | 5 | `lateral_velocity` | m/s | 2 | body-frame v_y, left + |
//! | 6–15 | `lookahead_{5,10,20,30,40}m_{x,y}` | m | 40, 10 | lane-centre points that far ahead along the lane, in the ego frame |
//! | 16 | `target_distance` | m | 200 | to the red target |
//! | 17 | `target_bearing` | rad | π | target direction in the ego frame, left + |
//! | 18 | `lead_gap` | m | 50 | bumper gap to the car ahead in the route lane, 1.0 when none within 50 m |
//! | 19 | `lead_closing_speed` | m/s | 10 | ego speed minus lead speed along the lane, 0 when none |
//! | 20 | `left_edge_distance` | m | 7 | from the ego centre to the road's left edge |
//! | 21 | `right_edge_distance` | m | 7 | from the ego centre to the road's right edge |
//! | 22 | `previous_steer` | 1 | 1 | the last control step's steering action |
//! | 23 | `previous_longitudinal` | 1 | 1 | the last control step's longitudinal action |

/// Length of the observation vector.
pub const OBS_DIM: usize = 24;

/// Distances of the look-ahead points along the lane, m.
pub const LOOKAHEAD_M: [f64; 5] = [5.0, 10.0, 20.0, 30.0, 40.0];

/// Gaps beyond this are reported as "no car ahead", m.
pub const LEAD_RANGE_M: f64 = 50.0;

/// One entry of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObsField {
    /// Name (used as the per-dimension name in datasets).
    pub name: &'static str,
    /// Unit of the raw value.
    pub unit: &'static str,
    /// The stored value is `raw / scale`.
    pub scale_milli: u32,
}

impl ObsField {
    /// The divisor applied to the raw value.
    #[must_use]
    pub fn scale(&self) -> f64 {
        f64::from(self.scale_milli) / 1000.0
    }
}

const fn field(name: &'static str, unit: &'static str, scale_milli: u32) -> ObsField {
    ObsField { name, unit, scale_milli }
}

/// The layout, entry by entry.
pub const OBS_FIELDS: [ObsField; OBS_DIM] = [
    field("speed", "m/s", 20_000),
    field("lateral_offset", "m", 1_750),
    field("heading_error", "rad", 500),
    field("yaw_rate", "rad/s", 500),
    field("wheel_angle", "1", 1_000),
    field("lateral_velocity", "m/s", 2_000),
    field("lookahead_5m_x", "m", 40_000),
    field("lookahead_5m_y", "m", 10_000),
    field("lookahead_10m_x", "m", 40_000),
    field("lookahead_10m_y", "m", 10_000),
    field("lookahead_20m_x", "m", 40_000),
    field("lookahead_20m_y", "m", 10_000),
    field("lookahead_30m_x", "m", 40_000),
    field("lookahead_30m_y", "m", 10_000),
    field("lookahead_40m_x", "m", 40_000),
    field("lookahead_40m_y", "m", 10_000),
    field("target_distance", "m", 200_000),
    field("target_bearing", "rad", 3_142),
    field("lead_gap", "m", 50_000),
    field("lead_closing_speed", "m/s", 10_000),
    field("left_edge_distance", "m", 7_000),
    field("right_edge_distance", "m", 7_000),
    field("previous_steer", "1", 1_000),
    field("previous_longitudinal", "1", 1_000),
];

/// Index of each named entry.
#[allow(missing_docs)]
pub mod idx {
    pub const SPEED: usize = 0;
    pub const LATERAL_OFFSET: usize = 1;
    pub const HEADING_ERROR: usize = 2;
    pub const YAW_RATE: usize = 3;
    pub const WHEEL_ANGLE: usize = 4;
    pub const LATERAL_VELOCITY: usize = 5;
    pub const LOOKAHEAD: usize = 6;
    pub const TARGET_DISTANCE: usize = 16;
    pub const TARGET_BEARING: usize = 17;
    pub const LEAD_GAP: usize = 18;
    pub const LEAD_CLOSING: usize = 19;
    pub const LEFT_EDGE: usize = 20;
    pub const RIGHT_EDGE: usize = 21;
    pub const PREV_STEER: usize = 22;
    pub const PREV_LONGITUDINAL: usize = 23;
}

/// A 64-bit FNV-1a digest of the layout (names, units, scales, look-ahead
/// distances). Datasets and checkpoints store it and refuse to mix layouts.
#[must_use]
pub fn observation_layout_hash() -> u64 {
    let mut h = Fnv1a::new();
    for f in &OBS_FIELDS {
        h.write(f.name.as_bytes());
        h.write(f.unit.as_bytes());
        h.write(&f.scale_milli.to_le_bytes());
    }
    for d in LOOKAHEAD_M {
        h.write(&d.to_le_bytes());
    }
    h.write(&LEAD_RANGE_M.to_le_bytes());
    h.finish()
}

pub use crate::sim::digest::Fnv1a;

/// Raw (unscaled) values of an observation, before encoding.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RawObservation {
    /// One raw value per [`OBS_FIELDS`] entry.
    pub values: [f64; OBS_DIM],
}

impl RawObservation {
    /// Divides each entry by its scale.
    #[must_use]
    pub fn encode(&self) -> Vec<f32> {
        self.values.iter().zip(OBS_FIELDS.iter()).map(|(v, f)| (v / f.scale()) as f32).collect()
    }
}

/// Decoding view over an encoded observation, for scripted drivers and tools.
#[derive(Debug, Clone, Copy)]
pub struct ObsView<'a>(pub &'a [f32]);

impl ObsView<'_> {
    /// Raw value of entry `i` (0 when the slice is too short).
    #[must_use]
    pub fn raw(&self, i: usize) -> f64 {
        self.0.get(i).map_or(0.0, |v| f64::from(*v) * OBS_FIELDS[i].scale())
    }

    /// Speed, m/s.
    #[must_use]
    pub fn speed_mps(&self) -> f64 {
        self.raw(idx::SPEED)
    }

    /// Lateral offset from the lane centre, m (left +).
    #[must_use]
    pub fn lateral_offset_m(&self) -> f64 {
        self.raw(idx::LATERAL_OFFSET)
    }

    /// Heading error, rad (left +).
    #[must_use]
    pub fn heading_error_rad(&self) -> f64 {
        self.raw(idx::HEADING_ERROR)
    }

    /// Look-ahead point `k` (of [`LOOKAHEAD_M`]) in the ego frame, m.
    #[must_use]
    pub fn lookahead(&self, k: usize) -> (f64, f64) {
        (self.raw(idx::LOOKAHEAD + 2 * k), self.raw(idx::LOOKAHEAD + 2 * k + 1))
    }

    /// Gap to the car ahead, m, if one is within [`LEAD_RANGE_M`].
    #[must_use]
    pub fn lead_gap_m(&self) -> Option<f64> {
        let g = self.raw(idx::LEAD_GAP);
        (g < LEAD_RANGE_M - 1e-3).then_some(g)
    }

    /// Closing speed on the car ahead, m/s.
    #[must_use]
    pub fn lead_closing_mps(&self) -> f64 {
        self.raw(idx::LEAD_CLOSING)
    }

    /// Distance to the target, m.
    #[must_use]
    pub fn target_distance_m(&self) -> f64 {
        self.raw(idx::TARGET_DISTANCE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_layout_hash_is_stable() {
        let mut names: Vec<_> = OBS_FIELDS.iter().map(|f| f.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), OBS_DIM);
        assert_eq!(observation_layout_hash(), observation_layout_hash());
        assert_eq!(OBS_FIELDS[idx::LOOKAHEAD].name, "lookahead_5m_x");
        assert_eq!(OBS_FIELDS[idx::PREV_LONGITUDINAL].name, "previous_longitudinal");
    }

    #[test]
    fn encode_then_view_round_trips() {
        let mut raw = RawObservation::default();
        raw.values[idx::SPEED] = 12.5;
        raw.values[idx::LEAD_GAP] = LEAD_RANGE_M;
        raw.values[idx::LOOKAHEAD + 3] = -1.25;
        let enc = raw.encode();
        let view = ObsView(&enc);
        assert!((view.speed_mps() - 12.5).abs() < 1e-5);
        assert!(view.lead_gap_m().is_none());
        assert!((view.lookahead(1).1 + 1.25).abs() < 1e-5);
    }
}
