//! `una`: a lab for human–AI shared control of a car.
//!
//! A deterministic driving simulator with the paper's two driving tasks,
//! scripted human drivers that stand in for people in headless runs,
//! crash-safe datasets of driving episodes, UNA-SAC and the paper's baselines
//! trained against a learned human with online corrections, the paper's
//! evaluation protocol, and the `una` command line. See the README for the commands and `SPEC.md`-derived
//! docs in each module for the method.
//!
//! # Layers and dependency rules
//!
//! | module | what | may depend on |
//! |---|---|---|
//! | [`sim`] | vehicle dynamics, roads, traffic, scenarios, world | nalgebra, rand, serde — no GPU, GUI, filesystem or ML |
//! | [`env`] | the `Env` trait, observation, reward, termination | `sim` |
//! | [`drivers`] | scripted human personas, the `Policy` trait, rollouts | `env`, `sim` |
//! | [`dataset`] | LeRobot-format datasets: schema, Parquet, journal, recorder, validation | parquet/arrow, the filesystem |
//! | [`input`] | driver input: wheel profiles, the pure raw → controls mapping, keyboard, replayed scripts, force feedback (pure), calibration; the gilrs backend (feature `app`) | `sim` (controls), `config` |
//! | [`session`] | driving loops joining drivers, the environment and the recorder; the online-correction hook | `env`, `drivers`, `dataset` |
//! | [`train`] | every method (UNA-SAC, baselines), replay, trainer, checkpoints, the human model | burn (only here), `env`, `drivers`, `dataset`, `session` |
//! | [`eval`] | the paper's evaluation protocol; experiments, figures (plotters) and the report | `train`, `env`, `drivers` |
//! | `render` | the wgpu renderer: meshes, cameras, offscreen PNGs (feature `render`) | `sim` (reads snapshots, never mutates), wgpu (only here) |
//! | `app` | the interactive windows: `una drive`, `una calibrate` (feature `app`) | egui/eframe/winit (only here), `render`, `input`, `session` |
//! | [`config`] | loading TOML configs from `assets/` | `sim`, `drivers`, the filesystem |
//! | [`cli`] | the `una` subcommands | everything above; `anyhow` lives only here |
//!
//! Nothing below `cli` prints; library errors are `thiserror` enums that
//! name the file or value at fault.

#[cfg(feature = "app")]
pub mod app;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod drivers;
pub mod env;
pub mod eval;
pub mod input;
#[cfg(feature = "render")]
pub mod render;
pub mod session;
pub mod sim;
pub mod train;
