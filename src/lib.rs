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
//! | [`sim`] | `geometry` (poses, oriented boxes), `road` (segments, lanes, Frenet projection), `vehicle` (bicycle model), `traffic` (IDM), `scenario` (config types), `world` (the stepped world, `Task`) | nalgebra, rand, serde — no GPU, GUI, filesystem or ML |
//! | [`env`](mod@env) | the `Env` trait, `observation`, `reward`, `driving` (`DrivingEnv`), `pendulum` (Gymnasium's Pendulum-v1) | `sim` |
//! | [`drivers`] | the `Policy` trait, scripted personas, the corrector, Pendulum's synthetic humans, episode rollouts | `env`, `sim` |
//! | [`dataset`] | LeRobot-format datasets: `schema`, `parquet_io`, `journal` (crash journal), `store` (open, recover, commit, read), `leftovers`, `repair`, `validate`, `recorder` (writer thread) | parquet/arrow, the filesystem — not `env` or `sim` |
//! | [`input`] | driver input: wheel `profile`s, the pure raw → controls `mapping`, `keyboard`, replayed `script`s, `calibrate` (pure), `ffb` (force feedback, pure), `wheel_driver` (sysfs); the gilrs backend (feature `app`) | `sim` (controls), `config` |
//! | [`session`] | driving loops joining a driver, the environment and the recorder: headless recording, `live` (behind `una drive`), `codrive` (the real-time co-driving loop), `corrections` (the online-correction hook) | `sim`, `env`, `drivers`, `dataset`, `input` |
//! | [`train`] | every method (UNA-SAC, baselines), trust, replay, trainer, checkpoints, the human model, the co-driving session's training thread | burn (only here); `sim`, `env`, `drivers`, `dataset`, `session`, `config` |
//! | [`eval`] | the paper's evaluation protocol; `experiment` (files, the run grid's specs and folders), `runs` (reading finished run folders), `stats`, `figures` (plotters), `report` (claims, verdicts, tables) | `train`, `env`, `drivers`, `dataset`, `config`; plotters |
//! | [`study`] | studies of many `una` processes: the experiment `grid` (scheduler, `timeline`, `slurm` array), its `report` files, the `pipeline`'s settings | `eval`, `train`, `dataset`, `config`, `render` |
//! | `render` | the wgpu renderer: meshes, cameras, offscreen PNGs (feature `render`) | `sim` (reads snapshots, never mutates), `config`; wgpu (only here) |
//! | `app` | the interactive windows: `una drive`, `una codrive`, `una calibrate`, replay (feature `app`) | egui/eframe/winit (only here); `render`, `input`, `session`, `train`, `dataset`, `sim`, `config` |
//! | [`bench`](mod@bench) | the measurements behind `una bench`: `sim`, `record`, `update`, `methods`, `input`, `render` (feature `render`) | `sim`, `env`, `drivers`, `dataset`, `input`, `session`, `train`, `config`, `render` |
//! | [`config`] | loading TOML configs from `assets/` with file:line:column errors | `sim`, `drivers`, the filesystem |
//! | [`cli`] | the `una` subcommands | everything above; `anyhow` lives only here |
//!
//! `tests/layers.rs` checks every path in `src/` against this table.
//!
//! Nothing below `cli` prints; library errors are `thiserror` enums that
//! name the file or value at fault.

#[cfg(feature = "app")]
pub mod app;
pub mod bench;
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
pub mod study;
pub mod train;
