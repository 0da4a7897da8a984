//! The interactive app (feature `app`): winit windows through eframe, the
//! 3D view drawn by [`crate::render`] into a texture egui shows, egui panels
//! on top, wheels through [`crate::input`]. Screens: `una drive` (home,
//! driving with the HUD), `una calibrate`, `una replay`, `una codrive`
//! (online-correction sessions with live training curves).
//!
//! The app never steps the simulator itself: the live loop
//! ([`crate::session::live`]) runs on its own thread at the physics rate and
//! the window draws the latest published state at the display rate.

pub mod calibrate;
pub mod codrive;
pub mod drive;
pub mod home;
pub mod hud;
pub mod inputs;
pub mod layer;
pub mod pacing;
pub mod replay;
pub mod scene;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use eframe::egui_wgpu;
use serde::Serialize;

use crate::config::ConfigError;
use crate::render::gpu::{ADAPTER_ENV, pick_adapter};
use crate::session::SessionError;

/// Why a window did not open, or its session did not start.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// No display to open a window on.
    #[error(
        "una {command}: no display to open a window on (DISPLAY is not set): run it in a desktop session or under `xvfb-run`{headless}"
    )]
    NoDisplay {
        /// The window's subcommand.
        command: String,
        /// Its headless counterpart, as `, or …`, where it has one.
        headless: &'static str,
    },
    /// The window failed (no graphics adapter, say). (Its error is in the
    /// message, so it is not also the `source`: a chain printed in full
    /// would say it twice.)
    #[error("the window failed: {0}")]
    Window(eframe::Error),
    /// The window was made without the wgpu renderer.
    #[error("the window has no wgpu renderer")]
    NoRenderer,
    /// A screenshot could not be written (as the window noted it).
    #[error("{0}")]
    Screenshot(String),
    /// The scenario does not load.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The input source does not.
    #[error(transparent)]
    Input(#[from] inputs::InputError),
    /// The session could not start.
    #[error(transparent)]
    Session(#[from] SessionError),
}

/// The driving keys held: arrows or WASD, `T` for takeover.
#[must_use]
pub fn driving_keys(i: &egui::InputState) -> crate::input::keyboard::Keys {
    let down = |a: egui::Key, b: egui::Key| i.key_down(a) || i.key_down(b);
    crate::input::keyboard::Keys {
        left: down(egui::Key::ArrowLeft, egui::Key::A),
        right: down(egui::Key::ArrowRight, egui::Key::D),
        up: down(egui::Key::ArrowUp, egui::Key::W),
        down: down(egui::Key::ArrowDown, egui::Key::S),
        takeover: i.key_down(egui::Key::T),
    }
}

/// Refuses to open a window where there is no display to open it on (winit
/// would fail with a less helpful message).
///
/// `command` is the window's subcommand; the message names its headless
/// counterpart where it has one.
///
/// # Errors
/// When neither `DISPLAY` nor `WAYLAND_DISPLAY` is set.
pub fn check_display(command: &str) -> Result<(), AppError> {
    let set = |v: &str| std::env::var_os(v).is_some_and(|x| !x.is_empty());
    if set("DISPLAY") || set("WAYLAND_DISPLAY") {
        return Ok(());
    }
    let headless = match command {
        "drive" => ", or headless with `una record --headless`",
        "codrive" => ", or headless with `una train --corrections scripted:<persona>`",
        "replay" => ", or a frame as a PNG with `una render --dataset`",
        _ => "",
    };
    Err(AppError::NoDisplay { command: command.to_owned(), headless })
}

/// Window options: the wgpu renderer on Vulkan or GL, the adapter picked as
/// `una render` picks it (`UNA_ADAPTER` to choose), and among those that can
/// present to the window.
#[must_use]
pub fn native_options(title: &str, size: [f32; 2]) -> eframe::NativeOptions {
    let mut setup = egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    setup.instance_descriptor.backends = wgpu::Backends::VULKAN | wgpu::Backends::GL;
    let wanted = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.trim().is_empty());
    setup.native_adapter_selector = Some(Arc::new(move |adapters: &[wgpu::Adapter], surface: Option<&wgpu::Surface<'_>>| {
        let usable: Vec<wgpu::Adapter> = adapters.iter().filter(|a| surface.is_none_or(|s| a.is_surface_supported(s))).cloned().collect();
        pick_adapter(usable, wanted.as_deref()).map_err(|e| e.to_string())
    }));
    eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_title(title).with_inner_size(size),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: egui_wgpu::WgpuConfiguration {
            wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(setup),
            // The 3D view is real GPU work: let the CPU prepare the next frame
            // while the last one renders. `UNA_VSYNC=0` presents without
            // waiting for the display.
            surface: egui_wgpu::SurfaceConfig {
                present_mode: if std::env::var("UNA_VSYNC").is_ok_and(|v| v.trim() == "0") {
                    wgpu::PresentMode::AutoNoVsync
                } else {
                    wgpu::PresentMode::AutoVsync
                },
                ..egui_wgpu::SurfaceConfig::HIGH_THROUGHPUT
            },
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Wakes a window when `stop` is set from outside it (Ctrl-C, SIGTERM:
/// [`drive::DriveOptions::stop`]), so that a screen that draws only on input
/// (the home screen) sees it too. Ends when dropped.
struct StopWaker {
    ended: Arc<AtomicBool>,
}

impl StopWaker {
    fn start(ctx: egui::Context, stop: Arc<AtomicBool>) -> Self {
        let ended = Arc::new(AtomicBool::new(false));
        let e2 = Arc::clone(&ended);
        let watch = move || {
            while !e2.load(Ordering::SeqCst) {
                if stop.load(Ordering::SeqCst) {
                    ctx.request_repaint();
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        };
        if let Err(e) = std::thread::Builder::new().name("stop-waker".into()).spawn(watch) {
            tracing::warn!("no stop watch ({e}): Ctrl-C reaches an idle screen at its next input");
        }
        Self { ended }
    }
}

impl Drop for StopWaker {
    fn drop(&mut self) {
        self.ended.store(true, Ordering::SeqCst);
    }
}

/// Runs the window `make` creates until it closes, with a [`StopWaker`]
/// on `stop` meanwhile.
fn run_window(title: &str, size: [f32; 2], stop: &Arc<AtomicBool>, make: eframe::AppCreator<'_>) -> Result<(), AppError> {
    let mut waker = None;
    let slot = &mut waker;
    eframe::run_native(
        title,
        native_options(title, size),
        Box::new(move |cc| {
            *slot = Some(StopWaker::start(cc.egui_ctx.clone(), Arc::clone(stop)));
            make(cc)
        }),
    )
    .map_err(AppError::Window)
}

/// Runs `una drive` until its window closes.
///
/// # Errors
/// No display, no graphics adapter, or a session that could not start.
pub fn run_drive(opts: drive::DriveOptions, size: [f32; 2]) -> Result<drive::DriveResult, AppError> {
    check_display("drive")?;
    let result = Arc::new(Mutex::new(drive::DriveResult::default()));
    let r2 = Arc::clone(&result);
    let stop = Arc::clone(&opts.stop);
    run_window(
        "una drive",
        size,
        &stop,
        Box::new(move |cc| {
            let rs = cc.wgpu_render_state.as_ref().ok_or(AppError::NoRenderer)?;
            let app = drive::DriveApp::new(opts, rs, r2)?;
            Ok(Box::new(app))
        }),
    )?;
    let r = match result.lock() {
        Ok(g) => g.clone(),
        Err(p) => p.into_inner().clone(),
    };
    Ok(r)
}

/// Runs `una calibrate` until its window closes.
///
/// # Errors
/// No display or no graphics adapter.
pub fn run_calibrate(opts: calibrate::CalibrateOptions) -> Result<Option<std::path::PathBuf>, AppError> {
    check_display("calibrate")?;
    let saved = Arc::new(Mutex::new(None));
    let s2 = Arc::clone(&saved);
    eframe::run_native(
        "una calibrate",
        native_options("una calibrate", [1000.0, 720.0]),
        Box::new(move |_cc| Ok(Box::new(calibrate::CalibrateApp::new(opts, s2)))),
    )
    .map_err(AppError::Window)?;
    let r = match saved.lock() {
        Ok(g) => g.clone(),
        Err(p) => p.into_inner().clone(),
    };
    Ok(r)
}

/// Runs `una replay` until its window closes; returns whether the
/// screenshot (if asked for) was written.
///
/// # Errors
/// No display, no graphics adapter, or a failed screenshot.
pub fn run_replay(opts: replay::ReplayOptions) -> Result<bool, AppError> {
    check_display("replay")?;
    let saved = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let error = Arc::new(Mutex::new(None));
    let (s2, e2) = (Arc::clone(&saved), Arc::clone(&error));
    eframe::run_native(
        "una replay",
        native_options("una replay", [1280.0, 720.0]),
        Box::new(move |_cc| Ok(Box::new(replay::ReplayApp::new(opts, s2, e2)))),
    )
    .map_err(AppError::Window)?;
    if let Some(e) = error.lock().ok().and_then(|g| g.clone()) {
        return Err(AppError::Screenshot(e));
    }
    Ok(saved.load(std::sync::atomic::Ordering::SeqCst))
}

/// Runs `una codrive`'s window until it closes.
///
/// # Errors
/// No display or no graphics adapter.
pub fn run_codrive(w: codrive::CodriveWindow) -> Result<codrive::CodriveResult, AppError> {
    check_display("codrive")?;
    let result = Arc::new(Mutex::new(codrive::CodriveResult::default()));
    let r2 = Arc::clone(&result);
    let stop = Arc::clone(&w.stop);
    run_window("una codrive", [1280.0, 720.0], &stop, Box::new(move |_cc| Ok(Box::new(codrive::CodriveApp::new(w, r2)))))?;
    let r = match result.lock() {
        Ok(g) => g.clone(),
        Err(p) => p.into_inner().clone(),
    };
    Ok(r)
}

/// Frame times of a window, for `--frame-stats`, with the moments the
/// session changed phase, so that a slow frame can be told apart as one at
/// an episode's end (the trainer's evaluation, the dashboard's redraw, the
/// recorder's write) or one in the middle of driving.
#[derive(Debug, Clone, Default)]
pub struct FrameTimes {
    start: Option<std::time::Instant>,
    last: Option<std::time::Instant>,
    /// `(seconds since the first frame, frame time in ms)`; a frame's time
    /// runs from its start to the next frame's.
    pub frames: Vec<(f64, f64)>,
    /// `(seconds since the first frame, what changed)`, in order.
    pub marks: Vec<(f64, String)>,
}

impl FrameTimes {
    /// Notes that a frame starts now.
    pub fn tick(&mut self) {
        self.tick_at(std::time::Instant::now());
    }

    /// Notes that a frame started at `now`.
    pub fn tick_at(&mut self, now: std::time::Instant) {
        let start = *self.start.get_or_insert(now);
        if let Some(l) = self.last {
            self.frames.push((now.duration_since(start).as_secs_f64(), now.duration_since(l).as_secs_f64() * 1e3));
        }
        self.last = Some(now);
    }

    /// Notes, at the frame that started last, that the session is now in
    /// `what` — when it differs from the last mark (call it every frame).
    pub fn mark(&mut self, what: &str) {
        let (Some(start), Some(at)) = (self.start, self.last) else { return };
        if self.marks.last().is_none_or(|m| m.1 != what) {
            self.marks.push((at.duration_since(start).as_secs_f64(), what.to_owned()));
        }
    }

    /// The slowest frame, ms.
    #[must_use]
    pub fn worst_ms(&self) -> f64 {
        self.frames.iter().map(|f| f.1).fold(0.0, f64::max)
    }

    /// Percentiles of the frames after the first `skip_s` seconds (shader
    /// compilation and first uploads), and every frame among them over
    /// 33 ms with the mark in force when it started.
    #[must_use]
    pub fn summary(&self, skip_s: f64) -> FrameSummary {
        let counted: Vec<(f64, f64)> = self.frames.iter().copied().filter(|f| f.0 >= skip_s).collect();
        let mut v: Vec<f64> = counted.iter().map(|f| f.1).collect();
        v.sort_by(f64::total_cmp);
        let p = |q: f64| if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * q).round() as usize] };
        // Each frame (its end time and length) with the mark in force when
        // it started, counted by kind of phase; the slow ones listed.
        let mut phases: Vec<PhaseFrames> = Vec::new();
        let mut slow_frames = Vec::new();
        for &(end_s, ms) in &counted {
            let start_s = end_s - ms / 1e3;
            let mark = self.marks.iter().rev().find(|m| m.0 <= start_s + 1e-9);
            let phase = phase_kind(mark.map(|m| m.1.as_str()));
            let i = phases.iter().position(|p| p.phase == phase).unwrap_or_else(|| {
                phases.push(PhaseFrames { phase: phase.to_owned(), frames: 0, over_33ms: 0 });
                phases.len() - 1
            });
            phases[i].frames += 1;
            if ms > 33.0 {
                phases[i].over_33ms += 1;
                slow_frames.push(SlowFrame { start_s, ms, during: mark.map(|m| m.1.clone()), since_mark_s: mark.map(|m| start_s - m.0) });
            }
        }
        FrameSummary {
            frames: v.len(),
            skipped_s: skip_s,
            mean_ms: v.iter().sum::<f64>() / v.len().max(1) as f64,
            p50_ms: p(0.5),
            p95_ms: p(0.95),
            p99_ms: p(0.99),
            max_ms: v.last().copied().unwrap_or(f64::NAN),
            over_33ms: slow_frames.len(),
            phases,
            slow_frames,
            marks: self.marks.iter().map(|m| Mark { at_s: m.0, what: m.1.clone() }).collect(),
        }
    }
}

/// The mark of a session's phase for [`FrameTimes::mark`]:
/// `"episode 3: driving"`.
#[must_use]
pub fn phase_mark(s: &crate::session::live::LiveStatus) -> String {
    use crate::session::live::Phase;
    let what = match s.phase {
        Phase::Ready => "ready",
        Phase::Countdown(_) => "countdown",
        Phase::Driving => "driving",
        Phase::Paused(_) => "paused",
        Phase::Outcome(..) => "outcome",
        Phase::Finished => "finished",
    };
    format!("episode {}: {what}", s.episode)
}

/// What a mark says without its episode: `"driving"` for
/// `"episode 3: driving"`; `"start"` before the first mark.
fn phase_kind(mark: Option<&str>) -> &str {
    mark.map_or("start", |m| m.rsplit(": ").next().unwrap_or(m))
}

/// The frames that started in one kind of phase (every episode's together).
#[derive(Debug, Clone, Serialize)]
pub struct PhaseFrames {
    /// `"driving"`, `"countdown"`, `"outcome"`, `"training done"`, ….
    pub phase: String,
    /// Frames counted.
    pub frames: usize,
    /// Of them over 33 ms.
    pub over_33ms: usize,
}

/// A frame over 33 ms.
#[derive(Debug, Clone, Serialize)]
pub struct SlowFrame {
    /// When it started, seconds since the first frame.
    pub start_s: f64,
    /// How long it took, ms.
    pub ms: f64,
    /// The session's phase when it started (the last mark).
    pub during: Option<String>,
    /// Seconds from that mark to the frame's start.
    pub since_mark_s: Option<f64>,
}

/// A change of the session's phase.
#[derive(Debug, Clone, Serialize)]
pub struct Mark {
    /// Seconds since the first frame.
    pub at_s: f64,
    /// What it changed to.
    pub what: String,
}

/// Frame-time percentiles.
#[derive(Debug, Clone, Serialize)]
pub struct FrameSummary {
    /// Frames counted.
    pub frames: usize,
    /// Seconds skipped at the start.
    pub skipped_s: f64,
    /// Mean, ms.
    pub mean_ms: f64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 95th percentile, ms.
    pub p95_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Slowest, ms.
    pub max_ms: f64,
    /// Frames over 33 ms.
    pub over_33ms: usize,
    /// Frames and frames over 33 ms by kind of phase, in the order first seen.
    pub phases: Vec<PhaseFrames>,
    /// The frames over 33 ms, each with the phase it fell in.
    pub slow_frames: Vec<SlowFrame>,
    /// The session's phases, as they changed.
    pub marks: Vec<Mark>,
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::FrameTimes;

    #[test]
    fn a_slow_frame_is_reported_with_the_phase_it_started_in() {
        let t0 = Instant::now();
        let ms = |m: u64| t0 + Duration::from_millis(m);
        let mut f = FrameTimes::default();
        f.mark("before any frame");
        assert!(f.marks.is_empty(), "a mark needs a frame to hang on");
        // 3 s of 25 ms frames driving, then the episode ends and the next
        // frame takes 80 ms; then 25 ms frames again.
        let mut t = 0;
        while t <= 3000 {
            f.tick_at(ms(t));
            f.mark("episode 1: driving");
            t += 25;
        }
        f.tick_at(ms(t));
        f.mark("episode 1: outcome");
        t += 80;
        for _ in 0..10 {
            f.tick_at(ms(t));
            f.mark("episode 1: outcome");
            t += 25;
        }
        assert_eq!(f.marks.len(), 2, "a mark is kept only when it changes: {:?}", f.marks);
        let s = f.summary(2.0);
        assert_eq!(s.over_33ms, 1);
        assert_eq!(s.slow_frames.len(), 1);
        let slow = &s.slow_frames[0];
        assert!((slow.ms - 80.0).abs() < 1e-6, "{slow:?}");
        assert!((slow.start_s - 3.025).abs() < 1e-6, "{slow:?}");
        assert_eq!(slow.during.as_deref(), Some("episode 1: outcome"));
        assert!(slow.since_mark_s.is_some_and(|d| d.abs() < 1e-6), "{slow:?}");
        assert!((s.max_ms - 80.0).abs() < 1e-6);
        // Frames that end after the first 2 s: 42 driving (ending at 2.000 …
        // 3.025 s), then the slow one and nine more at the outcome.
        let phases: Vec<(&str, usize, usize)> = s.phases.iter().map(|p| (p.phase.as_str(), p.frames, p.over_33ms)).collect();
        assert_eq!(phases, [("driving", 42, 0), ("outcome", 10, 1)]);
        assert_eq!(s.frames, 52);
    }
}
