//! `una drive`: the home screen, then the driving screen — the 3D view
//! full-window (driver's, chase or bird's-eye, `V` or the view button to
//! switch) with a small bird's-eye inset, and the HUD — over a live session
//! that records into the dataset.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use eframe::egui_wgpu;

use super::AppError;
use super::home::{DriverRoster, HomeAction, HomeState, home_ui};
use super::hud::{HudData, PANEL_OPAQUE_COLOUR, hud_ui};
use super::inputs::{InputSpec, factory};
use super::layer::OpaqueFill;
use super::pacing::FramePacer;
use super::scene::{SceneView, paint_views, request_screenshot};
use crate::config::Assets;
use crate::input::Command;
use crate::input::keyboard::KeyboardShared;
use crate::render::gpu::is_software_adapter;
use crate::render::mesh::palette;
use crate::render::{FrameState, View};
use crate::session::live::{LiveConfig, LiveSession, LiveStatus, LiveSummary};
use crate::sim::{Pose2, Task, wrap_angle};

/// What `una drive` was asked to do.
#[derive(Debug, Clone)]
pub struct DriveOptions {
    /// The assets folder.
    pub assets: Assets,
    /// The driver (required with `autostart`).
    pub driver: Option<String>,
    /// The scenario.
    pub scenario: String,
    /// Episodes to record.
    pub episodes: u32,
    /// The dataset folder.
    pub dataset: PathBuf,
    /// The input source.
    pub input: InputSpec,
    /// Root seed (episode k uses seed + k).
    pub seed: u64,
    /// Simulated seconds per wall-clock second (1 = real time).
    pub speed: f64,
    /// Countdown before each episode, s.
    pub countdown_s: f64,
    /// Skip the home screen and start at once.
    pub autostart: bool,
    /// Save a screenshot of the window here…
    pub screenshot: Option<PathBuf>,
    /// …once the first episode has been driven this long, s.
    pub screenshot_at_s: f64,
    /// Close the window when every episode is recorded.
    pub exit_when_done: bool,
    /// The camera to start with.
    pub view: View,
    /// The frame-rate cap while driving (`--max-fps`; see
    /// [`FramePacer::for_adapter`]).
    pub max_fps: Option<f64>,
    /// Set from outside the window (Ctrl-C, SIGTERM): the app ends as Esc
    /// ends it, the episode in progress saved as `interrupted`.
    pub stop: Arc<AtomicBool>,
}

/// How the app ended.
#[derive(Debug, Clone, Default)]
pub struct DriveResult {
    /// The session's summary, if one ran.
    pub summary: Option<LiveSummary>,
    /// The screenshot was written.
    pub screenshot_saved: bool,
    /// What went wrong, if anything.
    pub error: Option<String>,
    /// Frame times while driving (from one `ui` call to the next).
    pub frame_times: super::FrameTimes,
}

struct Driving {
    session: LiveSession,
    task: Arc<Task>,
    driver: String,
    view: View,
    view_presses: u32,
    scene: SceneView,
    inset: SceneView,
    /// The HUD panels' opaque background (software adapters).
    panels: Option<OpaqueFill>,
    pacer: FramePacer,
}

enum Screen {
    Home(Box<HomeState>),
    Driving(Box<Driving>),
    Done(String),
}

/// The `una drive` application.
pub struct DriveApp {
    opts: DriveOptions,
    screen: Screen,
    keyboard: Arc<Mutex<KeyboardShared>>,
    result: Arc<Mutex<DriveResult>>,
    screenshot_asked: bool,
    screenshot_saved: Arc<AtomicBool>,
    screenshot_errors: Option<Arc<Mutex<Option<String>>>>,
}

fn lerp_pose(a: Pose2, b: Pose2, t: f64) -> Pose2 {
    Pose2 { x_m: a.x_m + (b.x_m - a.x_m) * t, y_m: a.y_m + (b.y_m - a.y_m) * t, yaw_rad: a.yaw_rad + wrap_angle(b.yaw_rad - a.yaw_rad) * t }
}

/// The frame to draw now: the ego between the last two physics steps, by
/// how far the wall clock is into the current one.
#[must_use]
pub fn interpolated_frame(s: &LiveStatus, now: Instant) -> FrameState {
    let alpha =
        if s.step_wall_s > 0.0 { (now.saturating_duration_since(s.published).as_secs_f64() / s.step_wall_s).clamp(0.0, 1.0) } else { 1.0 };
    let ego = lerp_pose(s.ego[0], s.ego[1], alpha);
    let mut trail = s.trail.clone();
    if !trail.is_empty() {
        trail.push([ego.x_m, ego.y_m]);
    }
    FrameState { ego, ego_half_extents_m: s.ego_half_extents_m, traffic: s.traffic.clone(), trails: vec![(trail, palette::TRAIL)] }
}

impl DriveApp {
    /// The app; with `autostart` the session starts at once.
    ///
    /// # Errors
    /// When the session cannot start (bad scenario, dataset, input).
    pub fn new(opts: DriveOptions, rs: &egui_wgpu::RenderState, result: Arc<Mutex<DriveResult>>) -> Result<Self, AppError> {
        let scenarios = opts.assets.names("scenarios");
        let mut inputs = vec![InputSpec::Keyboard, InputSpec::Wheel(None)];
        if !inputs.contains(&opts.input) {
            inputs.insert(0, opts.input.clone());
        }
        let input = inputs.iter().position(|i| *i == opts.input).unwrap_or(0);
        let roster = DriverRoster::load(&opts.dataset);
        let home = HomeState {
            driver: opts.driver.clone().or_else(|| roster.drivers.first().cloned()).unwrap_or_default(),
            new_driver: String::new(),
            scenarios,
            scenario: opts.scenario.clone(),
            episodes: opts.episodes,
            dataset: opts.dataset.display().to_string(),
            inputs,
            input,
            error: roster.unreadable.as_ref().map(|why| format!("the saved driver list was not read: {why}")),
            roster,
        };
        let mut app = Self {
            opts,
            screen: Screen::Home(Box::new(home)),
            keyboard: Arc::new(Mutex::new(KeyboardShared::default())),
            result,
            screenshot_asked: false,
            screenshot_saved: Arc::new(AtomicBool::new(false)),
            screenshot_errors: None,
        };
        if app.opts.autostart {
            let Screen::Home(h) = &app.screen else { unreachable!("starts at home") };
            let h = (**h).clone();
            app.start(rs, &h)?;
        }
        Ok(app)
    }

    fn start(&mut self, rs: &egui_wgpu::RenderState, h: &HomeState) -> Result<(), AppError> {
        let task = self.opts.assets.task(&h.scenario)?;
        let spec = h.inputs.get(h.input).cloned().unwrap_or(InputSpec::Keyboard);
        let input = factory(&spec, self.opts.assets.root(), &self.keyboard)?;
        let cfg = LiveConfig {
            task: Arc::clone(&task),
            driver: h.driver.clone(),
            episodes: h.episodes,
            seed: self.opts.seed,
            countdown_s: self.opts.countdown_s,
            outcome_s: 2.0f64.min(self.opts.countdown_s.max(0.5)),
            speed: self.opts.speed,
            dataset: PathBuf::from(h.dataset.trim()),
            autostart: true,
        };
        let session = LiveSession::start(cfg, input)?;
        let scene = SceneView::new(rs, &task);
        let inset = SceneView::new(rs, &task);
        let panels = OpaqueFill::on_software(rs, PANEL_OPAQUE_COLOUR);
        let mut pacer = FramePacer::for_adapter(self.opts.max_fps, is_software_adapter(&rs.adapter));
        pacer.frame_started(Instant::now());
        self.screen = Screen::Driving(Box::new(Driving {
            session,
            task,
            driver: h.driver.clone(),
            view: self.opts.view,
            view_presses: 0,
            scene,
            inset,
            panels,
            pacer,
        }));
        Ok(())
    }

    fn finish(&mut self, d: Driving) {
        let r = d.session.stop();
        let mut res = match self.result.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        match r {
            Ok(s) => {
                let text = format!("{} episode(s) saved in this session", s.saved.len());
                res.summary = Some(s);
                self.screen = Screen::Done(text);
            }
            Err(e) => {
                res.error = Some(e.to_string());
                self.screen = Screen::Done(format!("error: {e}"));
            }
        }
        res.screenshot_saved = self.screenshot_saved.load(Ordering::SeqCst);
        if let Some(e) = self.screenshot_errors.as_ref().and_then(|e| e.lock().ok().and_then(|g| g.clone())) {
            res.error = Some(e);
        }
    }

    fn keys(&self, ctx: &egui::Context, session: &LiveSession) -> bool {
        let (keys, cmds, quit) = ctx.input(|i| {
            let keys = super::driving_keys(i);
            let map = [
                (egui::Key::Enter, Command::Start),
                (egui::Key::Space, Command::Pause),
                (egui::Key::E, Command::End),
                (egui::Key::Backspace, Command::Discard),
                (egui::Key::R, Command::Rerecord),
                (egui::Key::V, Command::View),
            ];
            let cmds: Vec<Command> = map.iter().filter(|(k, _)| i.key_pressed(*k)).map(|(_, c)| *c).collect();
            (keys, cmds, i.key_pressed(egui::Key::Escape))
        });
        if let Ok(mut k) = self.keyboard.lock() {
            k.keys = keys;
        }
        for c in cmds {
            session.send(c);
        }
        quit
    }

    fn driving_ui(&mut self, ui: &mut egui::Ui, frame: &eframe::Frame) {
        let ctx = ui.ctx().clone();
        let Screen::Driving(d) = &mut self.screen else { return };
        let Some(rs) = frame.wgpu_render_state() else { return };
        let status = d.session.status();
        if let Ok(mut r) = self.result.lock() {
            r.frame_times.mark(&super::phase_mark(&status));
        }
        // The view button (wheel) arrives as presses counted by the loop.
        let presses = status.view_presses.saturating_sub(d.view_presses);
        for _ in 0..presses {
            d.view = next_view(d.view);
        }
        d.view_presses = status.view_presses;
        let fs = interpolated_frame(&status, Instant::now());
        let rect = paint_views(ui, rs, &mut d.scene, &mut d.inset, d.view, &fs);
        let hud = HudData {
            driver: d.driver.clone(),
            scenario: d.task.scenario.name.clone(),
            view: d.view.as_str().to_owned(),
            max_wheel_angle_deg: d.task.vehicle.max_wheel_angle_rad().to_degrees(),
            status,
            authority: None,
        };
        hud_ui(ui, rect, &hud, d.panels.as_ref());
        // The screenshot: once the first episode has been driven a while,
        // or at the end if it ended sooner.
        let driven = hud.status.episode_time_s >= self.opts.screenshot_at_s || hud.status.saved > 0;
        if let Some(path) = self.opts.screenshot.clone().filter(|_| !self.screenshot_asked && driven) {
            self.screenshot_asked = true;
            let errors = Arc::new(Mutex::new(None));
            self.screenshot_errors = Some(Arc::clone(&errors));
            request_screenshot(&ctx, path, Arc::clone(&self.screenshot_saved), errors);
        }
        d.pacer.request_next(&ctx);
    }
}

/// The camera after `v` (driver → chase → bird's-eye → driver).
#[must_use]
pub fn next_view(v: View) -> View {
    match v {
        View::Driver => View::Chase,
        View::Chase => View::Bev,
        View::Bev => View::Driver,
    }
}

impl eframe::App for DriveApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if let Screen::Driving(d) = &mut self.screen {
            d.pacer.frame_started(Instant::now());
            if let Ok(mut r) = self.result.lock() {
                r.frame_times.tick();
            }
        }
        let stopping = self.opts.stop.load(Ordering::SeqCst);
        if stopping && !matches!(self.screen, Screen::Driving(_)) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        match &mut self.screen {
            Screen::Home(h) => {
                let mut act = None;
                egui::CentralPanel::default().show(ui, |ui| act = home_ui(ui, h));
                match act {
                    Some(HomeAction::Start) => {
                        let h = (**h).clone();
                        if let Some(rs) = frame.wgpu_render_state()
                            && let Err(e) = self.start(rs, &h)
                            && let Screen::Home(home) = &mut self.screen
                        {
                            home.error = Some(e.to_string());
                        }
                    }
                    Some(HomeAction::SaveRoster) => {
                        if let Err(e) = h.roster.save() {
                            h.error = Some(format!("cannot save the driver list: {e}"));
                        }
                    }
                    None => {}
                }
            }
            Screen::Driving(_) => {
                let (quit, finished) = match &self.screen {
                    Screen::Driving(d) => (self.keys(&ctx, &d.session), d.session.is_finished()),
                    _ => (false, false),
                };
                egui::CentralPanel::default().frame(egui::Frame::NONE).show(ui, |ui| self.driving_ui(ui, frame));
                let shot_failed = self.screenshot_errors.as_ref().is_some_and(|e| e.lock().is_ok_and(|g| g.is_some()));
                let shot_pending = self.screenshot_asked && !self.screenshot_saved.load(Ordering::SeqCst) && !shot_failed;
                if quit || stopping || (finished && !shot_pending) {
                    let Screen::Driving(d) = std::mem::replace(&mut self.screen, Screen::Done(String::new())) else { return };
                    self.finish(*d);
                    if quit || stopping || self.opts.exit_when_done {
                        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                }
            }
            Screen::Done(text) => {
                let text = text.clone();
                egui::CentralPanel::default().show(ui, |ui| {
                    ui.heading(text);
                    if ui.button("Quit").clicked() {
                        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                });
            }
        }
    }

    fn on_exit(&mut self) {
        if let Screen::Driving(_) = &self.screen {
            let Screen::Driving(d) = std::mem::replace(&mut self.screen, Screen::Done(String::new())) else { return };
            self.finish(*d);
        }
    }
}
