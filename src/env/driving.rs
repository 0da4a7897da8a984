//! The driving environment: one scenario ([`Task`]), one ego car, a seeded
//! episode per `reset`, one control step (several physics steps) per `step`.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::observation::{LEAD_RANGE_M, LOOKAHEAD_M, OBS_DIM, RawObservation, idx};
use super::reward::{RewardInputs, RewardTerms, compute};
use super::{Env, Outcome, Step};
use crate::sim::{Controls, Task, World, wrap_angle};

/// Everything about a driving step besides the observation and reward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DrivingInfo {
    /// How the episode ended, on its last step.
    pub outcome: Option<Outcome>,
    /// The reward, term by term.
    pub terms: RewardTerms,
    /// The action actually applied, averaged over the physics sub-steps
    /// (`[steer, longitudinal]`).
    pub applied_action: [f32; 2],
    /// Control steps taken in this episode.
    pub step: u32,
    /// Simulated time, s.
    pub time_s: f64,
    /// Ego x, m.
    pub x_m: f64,
    /// Ego y, m.
    pub y_m: f64,
    /// Ego yaw, rad.
    pub yaw_rad: f64,
    /// Ego speed, m/s.
    pub speed_mps: f64,
    /// Offset from the route lane's centre (left +), m.
    pub lateral_offset_m: f64,
    /// Heading error to the lane, rad.
    pub heading_error_rad: f64,
    /// Distance driven so far, m.
    pub distance_m: f64,
    /// Distance to the target, m.
    pub target_distance_m: f64,
}

/// The paper's driving task as an [`Env`].
#[derive(Debug, Clone)]
pub struct DrivingEnv {
    task: Arc<Task>,
    world: World,
    step_count: u32,
    max_steps: u32,
    previous_action: [f32; 2],
    lookahead_hint: usize,
    done: bool,
}

/// Lane-relative state of the ego, computed once per control step.
#[derive(Debug, Clone, Copy)]
struct LaneState {
    lane_s_m: f64,
    lateral_offset_m: f64,
    heading_error_rad: f64,
    /// Lateral position in the driving direction's frame, from the reference (left +).
    q_m: f64,
    /// Heading relative to the reference line, rad.
    heading_to_ref_rad: f64,
}

impl DrivingEnv {
    /// An environment for the task; call [`Env::reset`] before stepping.
    #[must_use]
    pub fn new(task: Arc<Task>) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let world = task.spawn(&mut rng);
        let rates = task.scenario.rates;
        let max_steps = (task.scenario.time_limit_s / rates.control_dt_s()).ceil() as u32;
        Self { task, world, step_count: 0, max_steps, previous_action: [0.0; 2], lookahead_hint: 0, done: true }
    }

    /// The task this environment runs.
    #[must_use]
    pub fn task(&self) -> &Arc<Task> {
        &self.task
    }

    /// The world, read-only.
    #[must_use]
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Mutable world access for renderers that need traffic poses.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Control steps before the time limit.
    #[must_use]
    pub fn max_steps(&self) -> u32 {
        self.max_steps
    }

    /// One control step with input that may change at every physics
    /// sub-step (a live driver): `input(k, world)` gives the controls of
    /// sub-step `k`. The recorded action is the mean of what was applied.
    pub fn step_live(&mut self, mut input: impl FnMut(u32, &World) -> Controls) -> Step<DrivingInfo> {
        let substeps = self.task.scenario.rates.substeps();
        let (mut steer_sum, mut long_sum) = (0.0, 0.0);
        let speed_before = self.world.ego.vx_mps;
        for k in 0..substeps {
            let c = input(k, &self.world).sanitized();
            steer_sum += c.steer;
            long_sum += c.longitudinal();
            self.world.step(&c);
        }
        let n = f64::from(substeps);
        let applied = [(steer_sum / n) as f32, (long_sum / n) as f32];
        let accel = (self.world.ego.vx_mps - speed_before) / self.task.scenario.rates.control_dt_s();
        self.finish_step(applied, accel)
    }

    fn lane_state(&self) -> LaneState {
        let road = &self.task.town.roads[self.task.route.road];
        let p = self.world.ego_projection();
        let lane = self.task.route.lane;
        let seg = &road.segments[p.segment];
        let ref_yaw = seg.heading0_rad + seg.curvature_per_m * p.t_m;
        let lane_d = self.task.town.cross_section.lane_offset_m(lane);
        let forward = lane < 0;
        let sign = if forward { 1.0 } else { -1.0 };
        let lane_yaw = if forward { ref_yaw } else { ref_yaw + std::f64::consts::PI };
        LaneState {
            lane_s_m: road.lane_s(lane, p.segment, p.t_m).unwrap_or(0.0),
            lateral_offset_m: sign * (p.d_m - lane_d),
            heading_error_rad: wrap_angle(self.world.ego.pose.yaw_rad - lane_yaw),
            q_m: sign * p.d_m,
            heading_to_ref_rad: wrap_angle(self.world.ego.pose.yaw_rad - ref_yaw),
        }
    }

    fn observe(&mut self, ls: &LaneState) -> Vec<f32> {
        let task = Arc::clone(&self.task);
        let road = &task.town.roads[task.route.road];
        let ego = self.world.ego;
        let mut raw = RawObservation::default();
        let v = &mut raw.values;
        v[idx::SPEED] = ego.speed_mps();
        v[idx::LATERAL_OFFSET] = ls.lateral_offset_m;
        v[idx::HEADING_ERROR] = ls.heading_error_rad;
        v[idx::YAW_RATE] = ego.yaw_rate_radps;
        v[idx::WHEEL_ANGLE] = -ego.wheel_angle_rad / task.vehicle.max_wheel_angle_rad();
        v[idx::LATERAL_VELOCITY] = ego.vy_mps;
        let mut hint = self.lookahead_hint;
        for (k, ahead) in LOOKAHEAD_M.iter().enumerate() {
            if let Some((pose, seg)) = road.lane_pose(task.route.lane, ls.lane_s_m + ahead, hint) {
                if k == 0 {
                    self.lookahead_hint = seg;
                }
                hint = seg;
                let local = ego.pose.to_local(pose.point());
                v[idx::LOOKAHEAD + 2 * k] = local.x;
                v[idx::LOOKAHEAD + 2 * k + 1] = local.y;
            }
        }
        let to_target = ego.pose.to_local(task.target_pose.point());
        v[idx::TARGET_DISTANCE] = to_target.norm();
        v[idx::TARGET_BEARING] = to_target.y.atan2(to_target.x);
        let (gap, closing) = self.lead(ls.lane_s_m);
        v[idx::LEAD_GAP] = gap;
        v[idx::LEAD_CLOSING] = closing;
        let half = task.town.cross_section.half_width_m();
        v[idx::LEFT_EDGE] = half - ls.q_m;
        v[idx::RIGHT_EDGE] = half + ls.q_m;
        v[idx::PREV_STEER] = f64::from(self.previous_action[0]);
        v[idx::PREV_LONGITUDINAL] = f64::from(self.previous_action[1]);
        raw.encode()
    }

    /// Gap and closing speed to the nearest car ahead in the route lane.
    fn lead(&self, ego_lane_s_m: f64) -> (f64, f64) {
        let route = self.task.route;
        let road = &self.task.town.roads[route.road];
        let total = road.lane_length_m(route.lane).unwrap_or(road.length_m);
        let ego_speed = self.world.ego.speed_mps();
        let mut best = (LEAD_RANGE_M, 0.0);
        for car in self.world.traffic.cars.iter().filter(|c| c.lane == route) {
            let mut ahead = car.lane_s_m - ego_lane_s_m;
            if road.closed {
                ahead = crate::sim::road::wrap_length(ahead, total);
            }
            let gap = ahead - 0.5 * (car.length_m + self.task.vehicle.length_m);
            if ahead > 0.0 && gap < best.0 {
                best = (gap.max(0.0), ego_speed - car.speed_mps);
            }
        }
        best
    }

    fn finish_step(&mut self, applied: [f32; 2], accel_mps2: f64) -> Step<DrivingInfo> {
        self.step_count += 1;
        let ls = self.lane_state();
        let task = Arc::clone(&self.task);
        let sc = &task.scenario;
        let ego = self.world.ego;
        let half_road = task.town.cross_section.half_width_m();
        let (hl, hw) = (0.5 * task.vehicle.length_m, 0.5 * task.vehicle.width_m);
        let body_extent = hl * ls.heading_to_ref_rad.sin().abs() + hw * ls.heading_to_ref_rad.cos().abs();
        let off_road = ls.q_m.abs() + body_extent > half_road + sc.termination.off_road_margin_m;
        let collided = self.world.ego_collides();
        let target_distance = (ego.pose.point() - task.target_pose.point()).norm();
        let success = !collided && !off_road && target_distance <= sc.target.radius_m;
        let timeout = self.step_count >= self.max_steps;
        // Foresight: direction of travel against the direction to a point ahead on the lane.
        let road = &task.town.roads[task.route.road];
        let foresight_m = sc.reward.foresight_base_m + sc.reward.foresight_time_s * ego.speed_mps();
        let foresight_angle = road.lane_pose(task.route.lane, ls.lane_s_m + foresight_m, self.lookahead_hint).map_or(0.0, |(p, _)| {
            let local = ego.pose.to_local(p.point());
            let travel = if ego.vx_mps > 0.5 { ego.vy_mps.atan2(ego.vx_mps) } else { 0.0 };
            wrap_angle(local.y.atan2(local.x) - travel)
        });
        let inputs = RewardInputs {
            lateral_offset_m: ls.lateral_offset_m,
            speed_mps: ego.speed_mps(),
            accel_mps2,
            heading_error_rad: ls.heading_error_rad,
            foresight_angle_rad: foresight_angle,
            steer: f64::from(applied[0]),
            previous_steer: f64::from(self.previous_action[0]),
            yaw_rate_radps: ego.yaw_rate_radps,
            collided,
            off_road,
            success,
        };
        let terms = compute(&sc.reward, 0.5 * task.town.cross_section.lane_width_m, &inputs);
        let outcome = if collided {
            Some(Outcome::Collision)
        } else if off_road {
            Some(Outcome::OffRoad)
        } else if success {
            Some(Outcome::Success)
        } else if timeout {
            Some(Outcome::Timeout)
        } else {
            None
        };
        self.previous_action = applied;
        let obs = self.observe(&ls);
        let terminated = matches!(outcome, Some(Outcome::Collision | Outcome::OffRoad | Outcome::Success));
        let truncated = outcome == Some(Outcome::Timeout);
        self.done = terminated || truncated;
        let info = DrivingInfo {
            outcome,
            terms,
            applied_action: applied,
            step: self.step_count,
            time_s: self.world.time_s,
            x_m: ego.pose.x_m,
            y_m: ego.pose.y_m,
            yaw_rad: ego.pose.yaw_rad,
            speed_mps: ego.speed_mps(),
            lateral_offset_m: ls.lateral_offset_m,
            heading_error_rad: ls.heading_error_rad,
            distance_m: self.world.odometer_m,
            target_distance_m: target_distance,
        };
        Step { obs, reward: terms.total(), terminated, truncated, info }
    }

    /// Whether the current episode has ended.
    #[must_use]
    pub fn is_done(&self) -> bool {
        self.done
    }
}

impl Env for DrivingEnv {
    type Info = DrivingInfo;

    fn observation_dim(&self) -> usize {
        OBS_DIM
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.world = self.task.spawn(&mut rng);
        self.step_count = 0;
        self.previous_action = [0.0; 2];
        self.lookahead_hint = self.world.ego_projection().segment;
        self.done = false;
        let ls = self.lane_state();
        self.observe(&ls)
    }

    fn step(&mut self, action: &[f32]) -> Step<DrivingInfo> {
        let get = |i: usize| action.get(i).map_or(0.0, |v| f64::from(*v));
        let controls = Controls::from_action(get(0), get(1));
        self.step_live(|_, _| controls)
    }
}
