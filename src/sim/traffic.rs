//! Traffic: other cars that follow their lane's centre with the Intelligent
//! Driver Model (Treiber, Hennecke & Helbing 2000).
//!
//! A traffic car lives on one lane and is described by its lane arc length and
//! speed. Cars in a lane never overtake each other, so each car's leader is
//! fixed when the traffic is spawned; the ego car is an extra obstacle for
//! every car whose lane it overlaps.

use serde::{Deserialize, Serialize};

use super::geometry::{OrientedBox, Pose2};
use super::road::{LaneId, Town, wrap_length};

/// Intelligent Driver Model parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdmParams {
    /// Desired speed, m/s.
    pub desired_speed_mps: f64,
    /// Desired time headway, s.
    pub time_headway_s: f64,
    /// Maximum acceleration, m/s².
    pub max_accel_mps2: f64,
    /// Comfortable deceleration, m/s².
    pub comfortable_decel_mps2: f64,
    /// Jam distance, m.
    pub min_gap_m: f64,
    /// Hardest braking, m/s².
    pub max_decel_mps2: f64,
}

impl Default for IdmParams {
    fn default() -> Self {
        Self {
            desired_speed_mps: 11.0,
            time_headway_s: 1.5,
            max_accel_mps2: 1.5,
            comfortable_decel_mps2: 2.0,
            min_gap_m: 2.0,
            max_decel_mps2: 9.0,
        }
    }
}

impl IdmParams {
    /// IDM acceleration for a car at speed `v` behind a leader `gap` metres
    /// ahead (bumper to bumper) that is `closing` m/s slower than it.
    #[must_use]
    pub fn accel_mps2(&self, v: f64, gap_m: Option<f64>, closing_mps: f64) -> f64 {
        let free = 1.0 - (v / self.desired_speed_mps.max(0.1)).powi(4);
        let interaction = match gap_m {
            Some(gap) => {
                let s_star = self.min_gap_m
                    + (v * self.time_headway_s + v * closing_mps / (2.0 * (self.max_accel_mps2 * self.comfortable_decel_mps2).sqrt()))
                        .max(0.0);
                let g = gap.max(0.1);
                (s_star / g) * (s_star / g)
            }
            None => 0.0,
        };
        (self.max_accel_mps2 * (free - interaction)).max(-self.max_decel_mps2)
    }
}

/// One traffic car.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrafficCar {
    /// The lane it follows.
    pub lane: LaneId,
    /// Arc length along its lane, in its driving direction, m.
    pub lane_s_m: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Its driver model.
    pub idm: IdmParams,
    /// Body length, m.
    pub length_m: f64,
    /// Body width, m.
    pub width_m: f64,
    /// Index of the car ahead in the same lane, if any.
    pub leader: Option<usize>,
    /// Segment hint for pose look-ups.
    pub segment_hint: usize,
    /// Length of its lane, m (cached at spawn).
    pub lane_length_m: f64,
}

/// Where the ego car is, as seen by the traffic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoOnRoad {
    /// Road index.
    pub road: usize,
    /// Segment of that road.
    pub segment: usize,
    /// Local arc length in the segment, m.
    pub t_m: f64,
    /// Lateral offset from the reference line, m.
    pub d_m: f64,
    /// Velocity along the reference direction, m/s.
    pub speed_along_ref_mps: f64,
    /// Half the ego's length, m.
    pub half_length_m: f64,
    /// Half the ego's width, m.
    pub half_width_m: f64,
}

/// The traffic of a world.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Traffic {
    /// The cars.
    pub cars: Vec<TrafficCar>,
}

impl Traffic {
    /// Fixes each car's leader: the next car ahead in the same lane.
    pub fn assign_leaders(&mut self, town: &Town) {
        let n = self.cars.len();
        for i in 0..n {
            let me = self.cars[i];
            let Some(total) = town.roads.get(me.lane.road).and_then(|r| r.lane_length_m(me.lane.lane)) else {
                continue;
            };
            self.cars[i].lane_length_m = total;
            let closed = town.roads[me.lane.road].closed;
            let mut best: Option<(usize, f64)> = None;
            for (j, other) in self.cars.iter().enumerate() {
                if j == i || other.lane != me.lane {
                    continue;
                }
                let mut ahead = other.lane_s_m - me.lane_s_m;
                if closed {
                    ahead = wrap_length(ahead, total);
                }
                if ahead > 0.0 && best.is_none_or(|(_, b)| ahead < b) {
                    best = Some((j, ahead));
                }
            }
            self.cars[i].leader = best.map(|(j, _)| j);
        }
    }

    /// Advances every car by `dt_s`. The ego blocks the cars whose lane it overlaps.
    pub fn step(&mut self, town: &Town, ego: Option<&EgoOnRoad>, dt_s: f64) {
        let lane_width = town.cross_section.lane_width_m;
        for i in 0..self.cars.len() {
            let me = self.cars[i];
            let road = &town.roads[me.lane.road];
            let total = me.lane_length_m;
            let gap_to = |s_ahead: f64, len_ahead: f64| {
                let mut ahead = s_ahead - me.lane_s_m;
                if road.closed {
                    ahead = wrap_length(ahead, total);
                }
                ahead - 0.5 * (len_ahead + me.length_m)
            };
            let mut best: Option<(f64, f64)> = me.leader.map(|j| {
                let l = &self.cars[j];
                (gap_to(l.lane_s_m, l.length_m), l.speed_mps)
            });
            if let Some(e) = ego.filter(|e| e.road == me.lane.road) {
                let lane_d = town.cross_section.lane_offset_m(me.lane.lane);
                if (e.d_m - lane_d).abs() < 0.5 * lane_width + e.half_width_m
                    && let Some(ego_s) = road.lane_s(me.lane.lane, e.segment, e.t_m)
                {
                    let gap = gap_to(ego_s, 2.0 * e.half_length_m);
                    let ego_speed = if me.lane.lane < 0 { e.speed_along_ref_mps } else { -e.speed_along_ref_mps };
                    // Only an ego ahead and within sight matters.
                    if gap > -0.5 * me.length_m && gap < 150.0 && best.is_none_or(|(g, _)| gap < g) {
                        best = Some((gap, ego_speed));
                    }
                }
            }
            let accel = match best {
                Some((gap, leader_speed)) if gap < 200.0 => me.idm.accel_mps2(me.speed_mps, Some(gap), me.speed_mps - leader_speed),
                _ => me.idm.accel_mps2(me.speed_mps, None, 0.0),
            };
            let car = &mut self.cars[i];
            let v_new = (car.speed_mps + accel * dt_s).max(0.0);
            car.lane_s_m += 0.5 * (car.speed_mps + v_new) * dt_s;
            car.speed_mps = v_new;
            if road.closed {
                car.lane_s_m = wrap_length(car.lane_s_m, total);
            } else if car.lane_s_m >= total {
                // An open road ends: the car waits there.
                car.lane_s_m = total;
                car.speed_mps = 0.0;
            }
        }
    }

    /// Pose of car `i` on its lane (updates its segment hint).
    pub fn pose(&mut self, town: &Town, i: usize) -> Pose2 {
        let car = &mut self.cars[i];
        match town.roads[car.lane.road].lane_pose(car.lane.lane, car.lane_s_m, car.segment_hint) {
            Some((pose, seg)) => {
                car.segment_hint = seg;
                pose
            }
            None => Pose2::default(),
        }
    }

    /// Footprint of car `i`.
    pub fn footprint(&mut self, town: &Town, i: usize) -> OrientedBox {
        let pose = self.pose(town, i);
        let car = &self.cars[i];
        OrientedBox { pose, half_length_m: 0.5 * car.length_m, half_width_m: 0.5 * car.width_m }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn idm_free_road_accelerates_and_settles_at_desired_speed() {
        let idm = IdmParams::default();
        assert!(idm.accel_mps2(0.0, None, 0.0) > 1.4);
        assert!(idm.accel_mps2(idm.desired_speed_mps, None, 0.0).abs() < 1e-9);
    }

    #[test]
    fn idm_brakes_for_a_close_slow_leader() {
        let idm = IdmParams::default();
        assert!(idm.accel_mps2(10.0, Some(5.0), 5.0) < -2.0);
        assert!(idm.accel_mps2(10.0, Some(0.0), 10.0) >= -idm.max_decel_mps2);
    }
}
