//! The world: the town, the ego car and the traffic, advanced by a fixed
//! physics step. [`Task`] binds a [`Scenario`] to a town and spawns worlds
//! from a seed.

use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::geometry::{OrientedBox, Pose2};
use super::road::{LaneId, RoadProjection, Town};
use super::scenario::Scenario;
use super::traffic::{EgoOnRoad, Traffic, TrafficCar};
use super::vehicle::{Controls, VehicleError, VehicleParams, VehicleState, step_vehicle};

/// Why a scenario does not fit its town or vehicle.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ScenarioError {
    /// A road name is not in the town.
    #[error("road '{road}' is not in town '{town}'")]
    UnknownRoad {
        /// Road name.
        road: String,
        /// Town name.
        town: String,
    },
    /// A lane number is not on the road.
    #[error("lane {lane} does not exist on road '{road}'")]
    UnknownLane {
        /// Road name.
        road: String,
        /// Lane number.
        lane: i8,
    },
    /// A position is outside its road.
    #[error("{what} s_m = {s_m} is outside road '{road}' (length {length_m:.1} m)")]
    OutOfRoad {
        /// Which position.
        what: String,
        /// Its arc length.
        s_m: f64,
        /// Road name.
        road: String,
        /// Road length.
        length_m: f64,
    },
    /// A number is out of its range.
    #[error("{0}")]
    Invalid(String),
    /// The vehicle's parameters are not physically meaningful.
    #[error(transparent)]
    Vehicle(#[from] VehicleError),
}

/// Lane-position distance beyond which a traffic car is not checked for a
/// collision with the ego, m (far more than two car lengths).
pub const COLLISION_BROAD_PHASE_M: f64 = 15.0;

/// A scenario bound to its town and vehicle: everything needed to spawn
/// episodes.
#[derive(Debug, Clone)]
pub struct Task {
    /// The scenario as loaded.
    pub scenario: Scenario,
    /// The town.
    pub town: Arc<Town>,
    /// The ego vehicle's parameters.
    pub vehicle: VehicleParams,
    /// The lane the ego is meant to follow from start to target.
    pub route: LaneId,
    /// The route lane's arc length at the start (before jitter), m.
    pub start_lane_s_m: f64,
    /// The route lane's arc length at the target, m.
    pub target_lane_s_m: f64,
    /// Green start marker.
    pub start_pose: Pose2,
    /// Red target marker.
    pub target_pose: Pose2,
    traffic_lanes: Vec<(LaneId, f64)>,
}

fn check_s(town: &Town, road: usize, s_m: f64, what: &str) -> Result<(), ScenarioError> {
    let r = &town.roads[road];
    if !(s_m.is_finite() && (0.0..=r.length_m).contains(&s_m)) {
        return Err(ScenarioError::OutOfRoad { what: what.into(), s_m, road: r.name.clone(), length_m: r.length_m });
    }
    Ok(())
}

/// A number as a message shows it: huge and tiny ones in exponent form
/// (`1e308`, not 309 digits).
#[must_use]
pub fn show_number(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e9).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") }
}

/// The fastest speed a scenario may give a car, m/s (360 km/h).
const MAX_SPEED_MPS: f64 = 100.0;

/// The scenario's numbers that no road check covers: speeds, jitters, the
/// IDM's parameters and the reward's weights must be finite, and those that
/// are magnitudes not negative (or positive where they divide; a desired
/// speed of 0 is a parked car).
fn check_numbers(sc: &Scenario) -> Result<(), ScenarioError> {
    let at_least_0 = |v: f64, what: &str| {
        if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(ScenarioError::Invalid(format!("{what} = {v} must be a number at least 0"))) }
    };
    let positive = |v: f64, what: &str| {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err(ScenarioError::Invalid(format!("{what} = {v} must be positive"))) }
    };
    // Physical bounds, far past any road's, so that no number from a file
    // can overflow the simulation or make it loop for ever.
    let at_most = |v: f64, max: f64, what: &str| {
        at_least_0(v, what)?;
        if v <= max { Ok(()) } else { Err(ScenarioError::Invalid(format!("{what} = {} is more than {max}", show_number(v)))) }
    };
    let st = &sc.start;
    at_most(st.speed_mps, MAX_SPEED_MPS, "start.speed_mps")?;
    at_most(st.jitter_s_m, 1000.0, "start.jitter_s_m")?;
    at_most(st.jitter_d_m, 10.0, "start.jitter_d_m")?;
    at_most(st.jitter_heading_deg, 180.0, "start.jitter_heading_deg")?;
    at_most(sc.time_limit_s, 3600.0, "time_limit_s")?;
    if sc.rates.physics_hz > 10_000 {
        return Err(ScenarioError::Invalid(format!("rates.physics_hz = {} is more than 10000", sc.rates.physics_hz)));
    }
    if !sc.termination.off_road_margin_m.is_finite() {
        return Err(ScenarioError::Invalid("termination.off_road_margin_m must be a number".into()));
    }
    let idm = &sc.idm;
    at_most(idm.desired_speed_mps, MAX_SPEED_MPS, "idm.desired_speed_mps")?;
    at_most(idm.time_headway_s, 60.0, "idm.time_headway_s")?;
    positive(idm.max_accel_mps2, "idm.max_accel_mps2")?;
    at_most(idm.max_accel_mps2, 100.0, "idm.max_accel_mps2")?;
    positive(idm.comfortable_decel_mps2, "idm.comfortable_decel_mps2")?;
    at_most(idm.comfortable_decel_mps2, 100.0, "idm.comfortable_decel_mps2")?;
    at_most(idm.min_gap_m, 1000.0, "idm.min_gap_m")?;
    positive(idm.max_decel_mps2, "idm.max_decel_mps2")?;
    at_most(idm.max_decel_mps2, 100.0, "idm.max_decel_mps2")?;
    for (i, t) in sc.traffic.iter().enumerate() {
        at_most(t.speed_mps, MAX_SPEED_MPS, &format!("traffic[{i}].speed_mps"))?;
        at_most(t.jitter_s_m, 1000.0, &format!("traffic[{i}].jitter_s_m"))?;
        if let Some(v) = t.desired_speed_mps {
            at_most(v, MAX_SPEED_MPS, &format!("traffic[{i}].desired_speed_mps"))?;
        }
    }
    at_most(sc.target.radius_m, 1000.0, "target.radius_m")?;
    let margin = sc.termination.off_road_margin_m;
    if margin.abs() > 100.0 {
        return Err(ScenarioError::Invalid(format!("termination.off_road_margin_m = {} is beyond ±100", show_number(margin))));
    }
    // Every reward number, by name: JSON writes a NaN or infinite one as null.
    if let Ok(serde_json::Value::Object(fields)) = serde_json::to_value(sc.reward) {
        if let Some((name, _)) = fields.iter().find(|(_, v)| !v.is_number()) {
            return Err(ScenarioError::Invalid(format!("reward.{name} must be a finite number")));
        }
        // Weights far past any reward's scale would sum to infinity.
        if let Some((name, v)) = fields.iter().find(|(_, v)| v.as_f64().is_some_and(|x| x.abs() > 1e6)) {
            return Err(ScenarioError::Invalid(format!("reward.{name} = {v} is beyond ±1e6")));
        }
    }
    let r = &sc.reward;
    for (name, v) in [
        ("speed_tolerance_mps", r.speed_tolerance_mps),
        ("smoothness_scale", r.smoothness_scale),
        ("start_accel_mps2", r.start_accel_mps2),
        ("abrupt_threshold", r.abrupt_threshold),
        ("yaw_rate_threshold_radps", r.yaw_rate_threshold_radps),
        ("departure_scale_m", r.departure_scale_m),
    ] {
        // They divide: 0 or less would give NaN or a reward of the wrong sign.
        positive(v, &format!("reward.{name}"))?;
    }
    Ok(())
}

fn lane_s_at(town: &Town, lane: LaneId, s_m: f64) -> f64 {
    let road = &town.roads[lane.road];
    let (seg, t) = road.segment_at_s(s_m, 0);
    road.lane_s(lane.lane, seg, t).unwrap_or(0.0)
}

impl Task {
    /// Binds a scenario to its town and vehicle.
    ///
    /// # Errors
    /// When a road, lane or position of the scenario does not exist in the town,
    /// or a number is out of range.
    pub fn new(scenario: Scenario, town: Arc<Town>, vehicle: VehicleParams) -> Result<Self, ScenarioError> {
        vehicle.validate()?;
        let road_of =
            |name: &str| town.road_index(name).ok_or_else(|| ScenarioError::UnknownRoad { road: name.into(), town: town.name.clone() });
        let lane_ok = |road: usize, lane: i8| {
            if town.roads[road].lane_length_m(lane).is_some() {
                Ok(())
            } else {
                Err(ScenarioError::UnknownLane { road: town.roads[road].name.clone(), lane })
            }
        };
        if !(scenario.time_limit_s.is_finite() && scenario.time_limit_s > 0.0) {
            return Err(ScenarioError::Invalid("time_limit_s must be positive".into()));
        }
        let rates = scenario.rates;
        if rates.physics_hz == 0 || rates.control_hz == 0 || !rates.physics_hz.is_multiple_of(rates.control_hz) {
            return Err(ScenarioError::Invalid("rates: physics_hz must be a positive multiple of control_hz".into()));
        }
        if !(scenario.target.radius_m.is_finite() && scenario.target.radius_m > 0.0) {
            return Err(ScenarioError::Invalid("target.radius_m must be positive".into()));
        }
        check_numbers(&scenario)?;
        let road = road_of(&scenario.start.road)?;
        lane_ok(road, scenario.start.lane)?;
        check_s(&town, road, scenario.start.s_m, "start")?;
        check_s(&town, road, scenario.target.s_m, "target")?;
        let route = LaneId { road, lane: scenario.start.lane };
        let start_lane_s_m = lane_s_at(&town, route, scenario.start.s_m);
        let target_lane_s_m = lane_s_at(&town, route, scenario.target.s_m);
        let pose_on = |lane_s: f64| town.roads[road].lane_pose(route.lane, lane_s, 0).map(|(p, _)| p).unwrap_or_default();
        let start_pose = pose_on(start_lane_s_m);
        let target_pose = pose_on(target_lane_s_m);
        let mut traffic_lanes = Vec::with_capacity(scenario.traffic.len());
        for (i, t) in scenario.traffic.iter().enumerate() {
            let r = match &t.road {
                Some(name) => road_of(name)?,
                None => road,
            };
            lane_ok(r, t.lane)?;
            check_s(&town, r, t.s_m, &format!("traffic[{i}]"))?;
            if !(t.length_m > 0.0 && t.width_m > 0.0) {
                return Err(ScenarioError::Invalid(format!("traffic[{i}]: length_m and width_m must be positive")));
            }
            let lane = LaneId { road: r, lane: t.lane };
            traffic_lanes.push((lane, lane_s_at(&town, lane, t.s_m)));
        }
        Ok(Self { scenario, town, vehicle, route, start_lane_s_m, target_lane_s_m, start_pose, target_pose, traffic_lanes })
    }

    /// A fingerprint of everything that defines the task: the scenario, the
    /// town's roads and the vehicle. Datasets store it so that episodes of a
    /// changed scenario are not mixed with older ones under the same name.
    #[must_use]
    pub fn fingerprint(&self) -> u64 {
        let mut h = super::digest::Fnv1a::new();
        h.write(format!("{:?}", self.scenario).as_bytes());
        h.write(format!("{:?}", self.vehicle).as_bytes());
        h.write(format!("{:?}{:?}", self.town.cross_section, self.town.roads).as_bytes());
        h.finish()
    }

    /// Spawns a world with the start and traffic jitter drawn from `rng`.
    pub fn spawn(&self, rng: &mut ChaCha8Rng) -> World {
        let sc = &self.scenario;
        let mut jitter = |half: f64| if half > 0.0 { rng.random_range(-half..=half) } else { 0.0 };
        let ds = jitter(sc.start.jitter_s_m);
        let dd = jitter(sc.start.jitter_d_m);
        let dh = jitter(sc.start.jitter_heading_deg).to_radians();
        let road = &self.town.roads[self.route.road];
        let (lane_pose, _) = road.lane_pose(self.route.lane, self.start_lane_s_m + ds, 0).unwrap_or((self.start_pose, 0));
        let (sin_y, cos_y) = lane_pose.yaw_rad.sin_cos();
        let pose = Pose2 { x_m: lane_pose.x_m - dd * sin_y, y_m: lane_pose.y_m + dd * cos_y, yaw_rad: lane_pose.yaw_rad + dh };
        let ego = VehicleState { pose, vx_mps: sc.start.speed_mps.max(0.0), ..VehicleState::default() };
        let mut cars = Vec::with_capacity(sc.traffic.len());
        for (spec, (lane, lane_s)) in sc.traffic.iter().zip(&self.traffic_lanes) {
            let mut idm = sc.idm;
            if let Some(v) = spec.desired_speed_mps {
                idm.desired_speed_mps = v;
            }
            cars.push(TrafficCar {
                lane: *lane,
                lane_s_m: lane_s + jitter(spec.jitter_s_m),
                speed_mps: spec.speed_mps.max(0.0),
                idm,
                length_m: spec.length_m,
                width_m: spec.width_m,
                leader: None,
                segment_hint: 0,
                lane_length_m: 0.0,
            });
        }
        let mut traffic = Traffic { cars };
        traffic.assign_leaders(&self.town);
        World::new(Arc::clone(&self.town), self.vehicle.clone(), ego, self.route.road, traffic, sc.rates.physics_dt_s())
    }
}

/// A read-only picture of the world for renderers and recorders.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldSnapshot {
    /// Simulated time, s.
    pub time_s: f64,
    /// The ego car.
    pub ego: VehicleState,
    /// Ego footprint half-extents (length, width), m.
    pub ego_half_extents_m: (f64, f64),
    /// Every traffic car's footprint.
    pub traffic: Vec<OrientedBox>,
}

/// The simulated world.
#[derive(Debug, Clone)]
pub struct World {
    /// The town.
    pub town: Arc<Town>,
    /// Ego vehicle parameters.
    pub vehicle: VehicleParams,
    /// Ego state.
    pub ego: VehicleState,
    /// Traffic.
    pub traffic: Traffic,
    /// Simulated time, s.
    pub time_s: f64,
    /// Distance the ego has driven, m.
    pub odometer_m: f64,
    /// The controls applied in the last physics step.
    pub last_controls: Controls,
    /// How the ego is projected onto its road each physics step.
    pub projection: ProjectionMode,
    physics_dt_s: f64,
    ego_projection: RoadProjection,
}

/// How the ego's road projection is found each physics step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProjectionMode {
    /// From the last step's segment: amortised O(1).
    #[default]
    Hinted,
    /// A full search over every segment (the benchmark's baseline).
    BruteForce,
}

impl World {
    /// A world with the ego on road `ego_road`.
    #[must_use]
    pub fn new(town: Arc<Town>, vehicle: VehicleParams, ego: VehicleState, ego_road: usize, traffic: Traffic, physics_dt_s: f64) -> Self {
        let ego_projection = town.roads[ego_road].project_brute_force(ego_road, ego.pose.x_m, ego.pose.y_m);
        Self {
            town,
            vehicle,
            ego,
            traffic,
            time_s: 0.0,
            odometer_m: 0.0,
            last_controls: Controls::default(),
            projection: ProjectionMode::Hinted,
            physics_dt_s,
            ego_projection,
        }
    }

    /// The fixed physics step, s.
    #[must_use]
    pub fn physics_dt_s(&self) -> f64 {
        self.physics_dt_s
    }

    /// Advances one physics step with `controls`.
    pub fn step(&mut self, controls: &Controls) {
        let dt = self.physics_dt_s;
        let before = self.ego.pose;
        step_vehicle(&self.vehicle, &mut self.ego, controls, dt);
        self.last_controls = controls.sanitized();
        let (dx, dy) = (self.ego.pose.x_m - before.x_m, self.ego.pose.y_m - before.y_m);
        self.odometer_m += (dx * dx + dy * dy).sqrt();
        let p = self.ego_projection;
        let road = &self.town.roads[p.road];
        let (x, y) = (self.ego.pose.x_m, self.ego.pose.y_m);
        self.ego_projection = match self.projection {
            ProjectionMode::Hinted => road.project_near(p.road, p.segment, x, y),
            ProjectionMode::BruteForce => road.project_brute_force(p.road, x, y),
        };
        let ego_on_road = self.ego_on_road();
        self.traffic.step(&self.town, Some(&ego_on_road), dt);
        self.time_s += dt;
    }

    /// The ego's projection onto its road.
    #[must_use]
    pub fn ego_projection(&self) -> &RoadProjection {
        &self.ego_projection
    }

    fn ego_on_road(&self) -> EgoOnRoad {
        let p = &self.ego_projection;
        let seg = &self.town.roads[p.road].segments[p.segment];
        let road_yaw = seg.heading0_rad + seg.curvature_per_m * p.t_m;
        let heading = self.ego.pose.yaw_rad - road_yaw;
        EgoOnRoad {
            road: p.road,
            segment: p.segment,
            t_m: p.t_m,
            d_m: p.d_m,
            speed_along_ref_mps: self.ego.vx_mps * heading.cos() - self.ego.vy_mps * heading.sin(),
            half_length_m: 0.5 * self.vehicle.length_m,
            half_width_m: 0.5 * self.vehicle.width_m,
        }
    }

    /// The ego's footprint.
    #[must_use]
    pub fn ego_footprint(&self) -> OrientedBox {
        OrientedBox { pose: self.ego.pose, half_length_m: 0.5 * self.vehicle.length_m, half_width_m: 0.5 * self.vehicle.width_m }
    }

    /// Whether the ego overlaps any traffic car.
    ///
    /// Broad phase: a car on the ego's road whose lane position is more than
    /// [`COLLISION_BROAD_PHASE_M`] from the ego's along that lane cannot touch
    /// it, and its pose is not computed.
    pub fn ego_collides(&mut self) -> bool {
        let ego = self.ego_footprint();
        let reach = ego.bounding_radius_m() + 4.0;
        let ego_pt = ego.pose.point();
        let p = self.ego_projection;
        for i in 0..self.traffic.cars.len() {
            let car = &self.traffic.cars[i];
            if car.lane.road == p.road {
                let road = &self.town.roads[p.road];
                if let Some(ego_s) = road.lane_s(car.lane.lane, p.segment, p.t_m) {
                    let mut ds = (car.lane_s_m - ego_s).abs();
                    if road.closed {
                        ds = ds.min(car.lane_length_m - ds);
                    }
                    if ds > COLLISION_BROAD_PHASE_M {
                        continue;
                    }
                }
            }
            let car = self.traffic.footprint(&self.town, i);
            if (car.pose.point() - ego_pt).norm() < reach && ego.overlaps(&car) {
                return true;
            }
        }
        false
    }

    /// Footprints of all traffic cars.
    pub fn traffic_footprints(&mut self) -> Vec<OrientedBox> {
        (0..self.traffic.cars.len()).map(|i| self.traffic.footprint(&self.town, i)).collect()
    }

    /// A read-only picture of the current state.
    pub fn snapshot(&mut self) -> WorldSnapshot {
        WorldSnapshot {
            time_s: self.time_s,
            ego: self.ego,
            ego_half_extents_m: (0.5 * self.vehicle.length_m, 0.5 * self.vehicle.width_m),
            traffic: self.traffic_footprints(),
        }
    }
}
