//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::expect_used)]

use std::path::PathBuf;
use std::sync::Arc;

use una::config::Assets;
use una::drivers::ScriptedDriver;
use una::sim::Task;

pub fn assets() -> Assets {
    Assets::locate(Some(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets"))).expect("assets folder")
}

pub fn task(name: &str) -> Arc<Task> {
    assets().task(name).expect("shipped scenario loads")
}

pub fn driver(task: &Task, persona: &str) -> ScriptedDriver {
    let p = assets().persona(persona).expect("shipped persona loads");
    ScriptedDriver::new(p, task.scenario.rates.control_dt_s(), task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad())
}
