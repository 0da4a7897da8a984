//! The simulator core: pure, deterministic physics, roads, traffic and
//! scenarios. No GPU, GUI, filesystem or ML code lives here; everything is
//! plain data in, plain data out, advanced by a fixed time step.

pub mod digest;
pub mod geometry;
pub mod road;
pub mod scenario;
pub mod traffic;
pub mod vehicle;
pub mod world;

pub use geometry::{OrientedBox, Pose2, wrap_angle};
pub use road::{CrossSection, LaneId, Road, RoadError, RoadProjection, Town, TownSpec};
pub use scenario::{Rates, RewardConfig, Scenario};
pub use traffic::{IdmParams, Traffic, TrafficCar};
pub use vehicle::{Controls, VehicleError, VehicleParams, VehicleState, step_vehicle};
pub use world::{ProjectionMode, ScenarioError, Task, World, WorldSnapshot};
