//! `una drive` (record demonstrations at a wheel, a gamepad or the keyboard)
//! and `una calibrate` (map a wheel and save its profile): the interactive
//! app's windows.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use crate::app::calibrate::CalibrateOptions;
use crate::app::drive::DriveOptions;
use crate::app::inputs::InputSpec;
use crate::config::Assets;
use crate::input::profile::{find_profile, user_profile_dir};
use crate::render::View;

/// Arguments of `una drive`.
#[derive(Debug, Clone, Args)]
pub struct DriveArgs {
    /// The driver's name (a profile on the home screen).
    #[arg(long)]
    driver: Option<String>,
    /// Scenario: a name in assets/scenarios/ or a .toml path.
    #[arg(long, default_value = "t1-straight")]
    scenario: String,
    /// Episodes to record.
    #[arg(long, default_value_t = 10)]
    episodes: u32,
    /// The dataset folder (created or appended to).
    #[arg(long, default_value = "runs/demos-live", value_name = "DIR")]
    dataset: PathBuf,
    /// Input: keyboard, wheel[:PROFILE] or script:FILE[:PROFILE].
    #[arg(long, default_value = "keyboard", value_parser = InputSpec::parse)]
    input: InputSpec,
    /// Root seed: episode k drives seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds per second (1 = real time; more to replay scripts faster).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Countdown before each episode, seconds.
    #[arg(long, default_value_t = 3.0)]
    countdown: f64,
    /// Skip the home screen (needs --driver).
    #[arg(long)]
    autostart: bool,
    /// Camera to start with: driver, chase or bev.
    #[arg(long, default_value = "driver", value_parser = super::render::parse_view)]
    view: View,
    /// Save a screenshot of the window (PNG) once the first episode has run --screenshot-at seconds.
    #[arg(long, value_name = "PNG")]
    screenshot: Option<PathBuf>,
    /// When to take the screenshot, seconds into the first episode.
    #[arg(long, default_value_t = 1.0)]
    screenshot_at: f64,
    /// Close the window when every episode is recorded.
    #[arg(long)]
    exit_when_done: bool,
    /// Window size, logical pixels.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: [f32; 2],
    #[command(flatten)]
    frames: FrameArgs,
}

/// The window's frame rate, shared by `una drive` and `una codrive`.
#[derive(Debug, Clone, Args)]
pub struct FrameArgs {
    /// Frame-rate cap of the window; 0 = none (the display's rate). By
    /// default 40 on a software rasteriser (lavapipe), whose frames share the
    /// CPU with the physics, the recorder and any training; none on a GPU.
    #[arg(long, value_name = "FPS", value_parser = parse_max_fps)]
    max_fps: Option<f64>,
    /// Write frame-time percentiles (JSON) here when the window closes.
    #[arg(long, value_name = "JSON")]
    frame_stats: Option<PathBuf>,
}

impl FrameArgs {
    /// Writes frame-time percentiles (after the first 2 s) as JSON, when
    /// `--frame-stats` asks for them.
    fn write_stats(&self, times: &crate::app::FrameTimes) -> anyhow::Result<()> {
        let Some(path) = &self.frame_stats else { return Ok(()) };
        let s = times.summary(2.0);
        crate::dataset::store::write_atomic(path, serde_json::to_string_pretty(&s)?.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!(
            "frame times: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms, {} over 33 ms ({} frames)",
            s.p50_ms, s.p99_ms, s.max_ms, s.over_33ms, s.frames
        );
        if s.over_33ms > 0 {
            let by: Vec<String> = s.phases.iter().map(|p| format!("{} of {} {}", p.over_33ms, p.frames, p.phase)).collect();
            println!("frames over 33 ms by phase: {}", by.join(", "));
        }
        Ok(())
    }
}

fn parse_max_fps(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|f| (0.0..=1000.0).contains(f))
        .ok_or_else(|| format!("'{s}' is not a frame rate from 0 (no cap) to 1000"))
}

fn parse_size(s: &str) -> Result<[f32; 2], String> {
    let (w, h) = s.split_once('x').ok_or_else(|| format!("size '{s}' must be WIDTHxHEIGHT"))?;
    let p = |v: &str| v.trim().parse::<f32>().ok().filter(|x| (200.0..=8192.0).contains(x));
    match (p(w), p(h)) {
        (Some(w), Some(h)) => Ok([w, h]),
        _ => Err(format!("size '{s}' must be WIDTHxHEIGHT, each 200 … 8192")),
    }
}

/// Runs `una drive`.
pub fn run(assets: &Assets, a: &DriveArgs) -> anyhow::Result<()> {
    if a.autostart && a.driver.as_deref().is_none_or(|d| d.trim().is_empty()) {
        bail!("--autostart needs --driver NAME");
    }
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 100.0) {
        bail!("--speed {} must be in (0, 100]", a.speed);
    }
    if !(a.countdown.is_finite() && (0.0..=60.0).contains(&a.countdown)) {
        bail!("--countdown {} must be in 0 … 60 s", a.countdown);
    }
    // Bad names fail here, before a window opens.
    assets.task(&a.scenario)?;
    crate::dataset::store::check_can_hold(&a.dataset)?;
    let opts = DriveOptions {
        assets: assets.clone(),
        driver: a.driver.clone(),
        scenario: a.scenario.clone(),
        episodes: a.episodes,
        dataset: a.dataset.clone(),
        input: a.input.clone(),
        seed: a.seed,
        speed: a.speed,
        countdown_s: a.countdown,
        autostart: a.autostart,
        screenshot: a.screenshot.clone(),
        screenshot_at_s: a.screenshot_at,
        exit_when_done: a.exit_when_done,
        view: a.view,
        max_fps: a.frames.max_fps,
        stop: std::sync::Arc::default(),
    };
    crate::app::inputs::check(&a.input, assets.root()).map_err(anyhow::Error::msg)?;
    let stop = std::sync::Arc::clone(&opts.stop);
    let r =
        super::interrupt::armed(&stop, || crate::app::run_drive(opts, a.size)).context("catching Ctrl-C")?.map_err(anyhow::Error::msg)?;
    if let Some(s) = &r.summary {
        let list: Vec<String> = s.saved.iter().map(u64::to_string).collect();
        println!(
            "saved {} episode(s) in {}: {}",
            s.saved.len(),
            a.dataset.display(),
            if list.is_empty() { "none".to_owned() } else { list.join(", ") }
        );
        println!(
            "frames drawn while driving: {} (slowest {:.1} ms); control loop lag at most {:.1} ms",
            r.frame_times.frames.len(),
            r.frame_times.worst_ms(),
            s.max_lag_s * 1e3
        );
    }
    if let Some(p) = a.screenshot.as_ref().filter(|_| r.screenshot_saved) {
        println!("screenshot: {}", p.display());
    }
    a.frames.write_stats(&r.frame_times)?;
    if let Some(e) = r.error {
        bail!("{e}");
    }
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        bail!(
            "interrupted: the session ended as Esc ends it; what it recorded is in {} (an episode in progress as 'interrupted')",
            a.dataset.display()
        );
    }
    if a.screenshot.is_some() && !r.screenshot_saved {
        bail!("the screenshot was not taken (the window closed first)");
    }
    Ok(())
}

/// Arguments of `una calibrate`.
#[derive(Debug, Clone, Args)]
pub struct CalibrateArgs {
    /// Profile to start from (buttons, force feedback, rotation), e.g. g29.
    #[arg(long)]
    base: Option<String>,
    /// Name of the new profile.
    #[arg(long, default_value = "my-wheel")]
    name: String,
    /// Folder to save it in [default: the user's config directory, una/wheels].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Runs `una calibrate`.
pub fn run_calibrate(assets: &Assets, a: &CalibrateArgs) -> anyhow::Result<()> {
    let base = a.base.as_deref().map(|b| find_profile(assets.root(), b).map(|(_, p)| p)).transpose()?;
    let out_dir = match &a.out {
        Some(d) => d.clone(),
        None => user_profile_dir().context("no config directory: pass --out DIR")?,
    };
    let saved = crate::app::run_calibrate(CalibrateOptions {
        base,
        name: a.name.clone(),
        out_dir,
        assets_dir: Some(assets.root().to_owned()),
        sys_root: PathBuf::from("/sys"),
    })
    .map_err(anyhow::Error::msg)?;
    match saved {
        Some(p) => println!("saved {}", p.display()),
        None => println!("no profile saved"),
    }
    Ok(())
}

/// Arguments of `una replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    #[command(flatten)]
    dataset: super::args::DatasetPathArgs,
    /// Episode index.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Playback speed, 1 as recorded (0.01 … 100; the window offers 0.25 … 8).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Camera: driver, chase or bev.
    #[arg(long, default_value = "chase", value_parser = super::render::parse_view)]
    view: View,
    /// Save a screenshot (PNG) when playback reaches --at, then close.
    #[arg(long, value_name = "PNG")]
    screenshot: Option<PathBuf>,
    /// Frame for --screenshot.
    #[arg(long, default_value_t = 0, requires = "screenshot")]
    at: usize,
}

/// Runs `una replay`.
pub fn run_replay(assets: &Assets, a: &ReplayArgs) -> anyhow::Result<()> {
    if !(a.speed.is_finite() && (0.01..=100.0).contains(&a.speed)) {
        bail!("--speed {} must be in 0.01 … 100", a.speed);
    }
    let dataset = a.dataset.path()?;
    let store = crate::dataset::Store::open_read(dataset)?;
    let Some(meta) = store.episodes().get(a.episode as usize).cloned() else {
        bail!("{}: no episode {} (the dataset has {})", dataset.display(), a.episode, store.episodes().len());
    };
    let task = assets.task(&meta.scenario).with_context(|| format!("the scenario of episode {} of {}", a.episode, dataset.display()))?;
    let frames = store.read_episode(a.episode)?.frames;
    if a.screenshot.is_some() && a.at >= frames.len() {
        bail!("--at {}: episode {} has {} frames", a.at, a.episode, frames.len());
    }
    let dt = 1.0 / f64::from(store.info().fps);
    let mut state = crate::app::replay::ReplayState::new(meta, frames, dt, a.speed);
    state.view = a.view;
    let opts = crate::app::replay::ReplayOptions { state, task, screenshot: a.screenshot.clone().map(|p| (p, a.at)) };
    let saved = crate::app::run_replay(opts).map_err(anyhow::Error::msg)?;
    match &a.screenshot {
        Some(p) if saved => println!("screenshot: {}", p.display()),
        Some(_) => bail!("the screenshot was not taken (the window closed first)"),
        None => {}
    }
    Ok(())
}

/// Arguments of `una codrive`.
#[derive(Debug, Clone, Args)]
pub struct CodriveArgs {
    /// The trained run the co-driver comes from (any method).
    #[arg(long, value_name = "DIR")]
    run: PathBuf,
    /// The session's run folder (config, metrics, checkpoint, corrections/) [default: RUN-codrive].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The driver's name.
    #[arg(long, default_value = "driver")]
    driver: String,
    /// Input: keyboard, wheel[:PROFILE] or script:FILE[:PROFILE].
    #[arg(long, default_value = "keyboard", value_parser = InputSpec::parse)]
    input: InputSpec,
    /// Training steps (control steps at the wheel) before the session ends.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// The session's seed (its episodes' seeds).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds per second (1 = real time).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Countdown before each episode, seconds.
    #[arg(long, default_value_t = 3.0)]
    countdown: f64,
    /// Steering command beyond which the driver takes over (0 … 1).
    #[arg(long, default_value_t = 0.12)]
    takeover_steer: f64,
    /// Throttle or brake beyond which the driver takes over (0 … 1).
    #[arg(long, default_value_t = 0.1)]
    takeover_pedal: f64,
    /// Camera to start with: driver, chase or bev.
    #[arg(long, default_value = "chase", value_parser = super::render::parse_view)]
    view: View,
    /// Save a screenshot (PNG) once the first episode has run --screenshot-at seconds.
    #[arg(long, value_name = "PNG")]
    screenshot: Option<PathBuf>,
    /// When to take the screenshot, seconds into the first episode.
    #[arg(long, default_value_t = 2.0)]
    screenshot_at: f64,
    /// Close the window when training is done.
    #[arg(long)]
    exit_when_done: bool,
    #[command(flatten)]
    frames: FrameArgs,
}

/// Runs `una codrive`.
pub fn run_codrive(assets: &Assets, a: &CodriveArgs) -> anyhow::Result<()> {
    use crate::session::codrive::{CodriveConfig, CodriveSession, TakeoverRule};
    use crate::train::codrive::{CodriveTraining, check_run, spawn};
    anyhow::ensure!(a.steps > 0, "--steps must be at least 1");
    anyhow::ensure!(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 100.0, "--speed {} must be in (0, 100]", a.speed);
    anyhow::ensure!(a.countdown.is_finite() && (0.0..=60.0).contains(&a.countdown), "--countdown {} must be in 0 … 60 s", a.countdown);
    for (name, v) in [("--takeover-steer", a.takeover_steer), ("--takeover-pedal", a.takeover_pedal)] {
        anyhow::ensure!(v.is_finite() && v > 0.0 && v < 1.0, "{name} {v} must be in (0, 1)");
    }
    let run_cfg = crate::train::trainer::checkpoint::run_config(&a.run)?;
    let task = assets.task(&run_cfg.env).with_context(|| format!("the scenario of {}", a.run.display()))?;
    let method = check_run(&a.run, &task).map_err(anyhow::Error::msg)?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("{}-codrive", a.run.display())));
    anyhow::ensure!(
        !crate::train::trainer::checkpoint::holds_a_checkpoint(&out),
        "{}: a session is already there; choose another --out",
        out.display()
    );
    super::args::check_results_folder(&out, "a co-driving session's", crate::train::trainer::checkpoint::is_run_file)?;
    crate::app::inputs::check(&a.input, assets.root()).map_err(anyhow::Error::msg)?;
    crate::app::check_display("codrive").map_err(anyhow::Error::msg)?;
    let keyboard = std::sync::Arc::new(std::sync::Mutex::new(crate::input::keyboard::KeyboardShared::default()));
    let input = crate::app::inputs::factory(&a.input, assets.root(), &keyboard).map_err(anyhow::Error::msg)?;
    let cfg = CodriveConfig {
        task: std::sync::Arc::clone(&task),
        driver: a.driver.clone(),
        countdown_s: a.countdown,
        speed: a.speed,
        corrections: out.join("corrections"),
        takeover: TakeoverRule { steer: a.takeover_steer, pedal: a.takeover_pedal, ..TakeoverRule::default() },
    };
    let session = CodriveSession::start(cfg, input, &method, a.steps).map_err(anyhow::Error::msg)?;
    let training = CodriveTraining { run: a.run.clone(), out: out.clone(), steps: a.steps, seed: a.seed, driver: a.driver.clone() };
    let worker = spawn(training, session.link()).map_err(anyhow::Error::msg)?;
    let window = crate::app::codrive::CodriveWindow {
        session,
        worker,
        task,
        driver: a.driver.clone(),
        keyboard,
        view: a.view,
        screenshot: a.screenshot.clone().map(|p| (p, a.screenshot_at)),
        exit_when_done: a.exit_when_done,
        max_fps: a.frames.max_fps,
        stop: std::sync::Arc::default(),
    };
    let stop = std::sync::Arc::clone(&window.stop);
    let r = super::interrupt::armed(&stop, || crate::app::run_codrive(window)).context("catching Ctrl-C")?.map_err(anyhow::Error::msg)?;
    if let Some(s) = &r.status {
        println!(
            "{} of {} training steps ({} gradient updates); {} correction episode(s) in {}; interventions in {} of {} episodes",
            s.train_steps,
            s.train_steps_total,
            s.train_updates,
            r.saved.len(),
            out.join("corrections").display(),
            s.episodes.iter().filter(|e| e.intervention_rate > 0.0).count(),
            s.episodes.len()
        );
        println!(
            "the co-driver's next action was at most {:.1} ms late (the car kept its last action for {} physics step(s)); frames drawn {} (slowest {:.1} ms); dashboard curves drawn {} time(s)",
            s.worst_wait_ms,
            s.held_ticks,
            r.frame_times.frames.len(),
            r.frame_times.worst_ms(),
            r.dashboard_redraws
        );
    }
    if let Some(e) = &r.eval {
        println!("headless evaluation after the session: return {:.1} ± {:.1}", e.mean_return, e.std_return);
    }
    a.frames.write_stats(&r.frame_times)?;
    if let Some(p) = a.screenshot.as_ref().filter(|_| r.screenshot_saved) {
        println!("screenshot: {}", p.display());
    }
    if let Some(e) = r.error {
        bail!("{e}");
    }
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        let at = r.status.as_ref().map_or(String::new(), |s| format!(" at training step {} of {}", s.train_steps, s.train_steps_total));
        bail!(
            "interrupted{at}: the session ended as Esc ends it; the co-driver's checkpoint, metrics, human model and corrections are in {}",
            out.display()
        );
    }
    Ok(())
}
