//! `una codrive`: the online-correction session's window — the 3D view and
//! the HUD as in `una drive`, plus who has authority (the co-driver's fused
//! weights w̃ or λ, and σ_h), when the driver is intervening, and a dashboard of live
//! training curves (return, success rate, intervention rate, σ_h, V_ai,
//! V_h per episode; `F1` toggles it).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use egui::{Color32, RichText};
use egui_plot::{Legend, Line, Plot};

use super::drive::{interpolated_frame, next_view};
use super::hud::{HudData, PANEL_OPAQUE_COLOUR, hud_ui};
use super::layer::{LayerStack, OpaqueFill};
use super::pacing::FramePacer;
use super::scene::{SceneView, paint_views, request_screenshot};
use crate::input::Command;
use crate::input::keyboard::KeyboardShared;
use crate::render::View;
use crate::render::gpu::is_software_adapter;
use crate::session::codrive::{CodriveSession, CodriveStatus};
use crate::sim::Task;
use crate::train::codrive::CodriveTrainError;
use crate::train::trainer::EvalRecord;

/// How `una codrive` ended.
#[derive(Debug, Clone, Default)]
pub struct CodriveResult {
    /// Correction episodes saved.
    pub saved: Vec<u64>,
    /// The final status.
    pub status: Option<CodriveStatus>,
    /// The trainer's last evaluation (headless, after training).
    pub eval: Option<EvalRecord>,
    /// What went wrong, if anything.
    pub error: Option<String>,
    /// The screenshot was written.
    pub screenshot_saved: bool,
    /// Frame times.
    pub frame_times: super::FrameTimes,
    /// How many times the dashboard's curves were drawn (once per finished
    /// episode, and when the window's size changes; copied in between).
    pub dashboard_redraws: u64,
}

/// Points of one curve: `(episode, value)` for finite values.
fn curve(status: &CodriveStatus, f: impl Fn(&crate::session::codrive::EpisodePoint) -> Option<f64>) -> Vec<[f64; 2]> {
    status.episodes.iter().filter_map(|e| f(e).filter(|v| v.is_finite()).map(|v| [e.episode as f64, v])).collect()
}

/// Success rate over the last ten episodes, per episode.
fn rolling_success(status: &CodriveStatus) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for (i, e) in status.episodes.iter().enumerate() {
        let window: Vec<f64> =
            status.episodes[i.saturating_sub(9)..=i].iter().filter_map(|e| e.success.map(|s| f64::from(u8::from(s)))).collect();
        if !window.is_empty() {
            out.push([e.episode as f64, window.iter().sum::<f64>() / window.len() as f64]);
        }
    }
    out
}

/// The dashboard's background (opaque: its plots are a cached layer).
pub const DASHBOARD_COLOUR: Color32 = Color32::from_rgb(10, 12, 20);
const PLOT_WIDTH: f32 = 360.0;
const PLOT_HEIGHT: f32 = 110.0;

/// The dashboard's first lines: training progress (changes every step).
pub fn dashboard_header_ui(ui: &mut egui::Ui, status: &CodriveStatus) {
    ui.label(
        RichText::new(format!("Training step {} of {} · {} updates", status.train_steps, status.train_steps_total, status.train_updates))
            .color(Color32::WHITE)
            .strong(),
    );
    // Two short lines: one would wrap mid-phrase in the plots' width.
    let grey = |text: String| RichText::new(text).color(Color32::LIGHT_GRAY);
    ui.label(grey(format!("Episodes {} · {} physics steps held", status.episodes.len(), status.held_ticks)));
    ui.label(grey(format!("co-driver waited at most {:.0} ms", status.worst_wait_ms)));
    if let Some(e) = &status.train_error {
        ui.label(RichText::new(format!("training stopped: {e}")).color(Color32::from_rgb(230, 80, 60)));
    }
}

/// The dashboard's plots, top to bottom (see [`dashboard_plot_ui`]).
pub const DASHBOARD_PLOTS: usize = 3;

/// The size of one of [`dashboard_plot_ui`]'s plots.
pub const DASHBOARD_PLOT_SIZE: egui::Vec2 = egui::vec2(PLOT_WIDTH, PLOT_HEIGHT);

/// The dashboard's curves, one point per finished episode (they change only
/// when an episode ends: the window draws each plot as a cached layer):
/// every plot of [`dashboard_plot_ui`], top to bottom.
pub fn dashboard_plots_ui(ui: &mut egui::Ui, status: &CodriveStatus) {
    for i in 0..DASHBOARD_PLOTS {
        dashboard_plot_ui(ui, status, i);
    }
}

/// Plot `i` of the dashboard: 0 the return, 1 the success rate over the
/// last ten episodes and the intervention rate, 2 σ_h, V_ai and V_h.
pub fn dashboard_plot_ui(ui: &mut egui::Ui, status: &CodriveStatus, i: usize) {
    let plot = |ui: &mut egui::Ui, id: &str, lines: Vec<(&str, Vec<[f64; 2]>)>| {
        Plot::new(id)
            .height(PLOT_HEIGHT)
            .width(PLOT_WIDTH)
            .legend(Legend::default())
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .show(ui, |p| {
                for (name, pts) in lines {
                    p.line(Line::new(name, pts));
                }
            });
    };
    match i {
        0 => plot(ui, "plot-return", vec![("return", curve(status, |e| Some(e.episode_return)))]),
        1 => plot(
            ui,
            "plot-rates",
            vec![("success rate (last 10)", rolling_success(status)), ("intervention rate", curve(status, |e| Some(e.intervention_rate)))],
        ),
        _ => plot(
            ui,
            "plot-uncertainty",
            vec![
                ("σ_h", curve(status, |e| Some(e.sigma_h))),
                ("V_ai", curve(status, |e| Some(e.v_ai))),
                ("V_h", curve(status, |e| Some(e.v_h))),
            ],
        ),
    }
}

/// What `una codrive`'s window runs.
pub struct CodriveWindow {
    /// The session (control thread).
    pub session: CodriveSession,
    /// The training thread.
    pub worker: JoinHandle<Result<Option<EvalRecord>, CodriveTrainError>>,
    /// The task.
    pub task: Arc<Task>,
    /// The driver's name.
    pub driver: String,
    /// The keyboard, if it is the input.
    pub keyboard: Arc<Mutex<KeyboardShared>>,
    /// Start camera.
    pub view: View,
    /// Screenshot once the first episode has run this long.
    pub screenshot: Option<(PathBuf, f64)>,
    /// Close when training is done.
    pub exit_when_done: bool,
    /// The frame-rate cap (`--max-fps`; see [`FramePacer::for_adapter`]).
    pub max_fps: Option<f64>,
    /// Set from outside the window (Ctrl-C, SIGTERM): the session ends as
    /// Esc ends it (training stops with a checkpoint, the corrections saved).
    pub stop: Arc<AtomicBool>,
}

/// The `una codrive` application.
pub struct CodriveApp {
    w: Option<CodriveWindow>,
    /// The main view, the inset and the HUD panels' opaque background
    /// (software adapters).
    scene: Option<(SceneView, SceneView, Option<OpaqueFill>)>,
    plots: Option<LayerStack>,
    /// The dashboard's background.
    fill: Option<OpaqueFill>,
    view: View,
    view_presses: u32,
    dashboard: bool,
    result: Arc<Mutex<CodriveResult>>,
    shot_asked: bool,
    shot_saved: Arc<AtomicBool>,
    shot_error: Arc<Mutex<Option<String>>>,
    /// Chosen for the adapter at the first frame.
    pacer: Option<FramePacer>,
}

impl CodriveApp {
    /// The app over a started session.
    #[must_use]
    pub fn new(w: CodriveWindow, result: Arc<Mutex<CodriveResult>>) -> Self {
        let view = w.view;
        Self {
            w: Some(w),
            scene: None,
            plots: None,
            fill: None,
            view,
            view_presses: 0,
            dashboard: true,
            result,
            shot_asked: false,
            shot_saved: Arc::new(AtomicBool::new(false)),
            shot_error: Arc::new(Mutex::new(None)),
            pacer: None,
        }
    }

    fn finish(&mut self) {
        let Some(w) = self.w.take() else { return };
        w.session.request_stop();
        let trained = w.worker.join().unwrap_or(Err(CodriveTrainError::Panicked));
        let status = w.session.status();
        let saved = w.session.stop();
        let mut r = match self.result.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        r.status = Some(status);
        r.dashboard_redraws = self.plots.as_ref().map_or(0, LayerStack::redraws);
        match trained {
            Ok(e) => r.eval = e,
            Err(e) => r.error = Some(e.to_string()),
        }
        match saved {
            Ok(s) => r.saved = s,
            Err(e) => r.error = r.error.take().or(Some(e.to_string())),
        }
        r.screenshot_saved = self.shot_saved.load(Ordering::SeqCst);
        if let Some(e) = self.shot_error.lock().ok().and_then(|g| g.clone()) {
            r.error = r.error.take().or(Some(e));
        }
    }
}

impl eframe::App for CodriveApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if let Some(p) = self.pacer.as_mut() {
            p.frame_started(Instant::now());
        }
        if let Ok(mut r) = self.result.lock() {
            r.frame_times.tick();
        }
        let Some(w) = &self.w else {
            egui::CentralPanel::default().show(ui, |ui| ui.heading("Session ended."));
            return;
        };
        let stopping = w.stop.load(Ordering::SeqCst);
        let (keys, cmds, quit, toggle) = ctx.input(|i| {
            let keys = super::driving_keys(i);
            let cmds: Vec<Command> = [(egui::Key::Space, Command::Pause), (egui::Key::V, Command::View)]
                .iter()
                .filter(|(k, _)| i.key_pressed(*k))
                .map(|(_, c)| *c)
                .collect();
            (keys, cmds, i.key_pressed(egui::Key::Escape), i.key_pressed(egui::Key::F1))
        });
        if let Ok(mut k) = w.keyboard.lock() {
            k.keys = keys;
        }
        for c in cmds {
            w.session.send(c);
        }
        if toggle {
            self.dashboard = !self.dashboard;
        }
        let status = w.session.status();
        if let Ok(mut r) = self.result.lock() {
            let mark = if status.train_done { "training done".to_owned() } else { super::phase_mark(&status.live) };
            r.frame_times.mark(&mark);
        }
        for _ in 0..status.live.view_presses.saturating_sub(self.view_presses) {
            self.view = next_view(self.view);
        }
        self.view_presses = status.live.view_presses;
        let Some(rs) = frame.wgpu_render_state() else { return };
        let (main, inset, panels) = self.scene.get_or_insert_with(|| {
            (SceneView::new(rs, &w.task), SceneView::new(rs, &w.task), OpaqueFill::on_software(rs, PANEL_OPAQUE_COLOUR))
        });
        let pacer = *self.pacer.get_or_insert_with(|| {
            let mut p = FramePacer::for_adapter(w.max_fps, is_software_adapter(&rs.adapter));
            p.frame_started(Instant::now());
            p
        });
        let plots = self.plots.get_or_insert_with(|| LayerStack::new(rs, DASHBOARD_PLOTS));
        let fill = self.fill.get_or_insert_with(|| OpaqueFill::new(rs, DASHBOARD_COLOUR));
        let fs = interpolated_frame(&status.live, Instant::now());
        let view = self.view;
        let mut rect = egui::Rect::NOTHING;
        egui::CentralPanel::default().frame(egui::Frame::NONE).show(ui, |ui| rect = paint_views(ui, rs, main, inset, view, &fs));
        let authority = if status.intervening {
            format!("{} — DRIVER IN CONTROL", status.authority.describe())
        } else {
            format!("{} — co-driver in control", status.authority.describe())
        };
        let hud = HudData {
            driver: w.driver.clone(),
            scenario: w.task.scenario.name.clone(),
            view: view.as_str().to_owned(),
            status: status.live.clone(),
            max_wheel_angle_deg: w.task.vehicle.max_wheel_angle_rad().to_degrees(),
            authority: Some(authority),
        };
        hud_ui(ui, rect, &hud, panels.as_ref());
        if status.intervening {
            ui.painter().rect_stroke(rect.shrink(3.0), 0.0, (6.0, Color32::YELLOW), egui::StrokeKind::Inside);
        }
        if self.dashboard {
            egui::Area::new(egui::Id::unique("codrive-dashboard"))
                .pivot(egui::Align2::LEFT_TOP)
                .fixed_pos(rect.left_top() + egui::vec2(12.0, 130.0))
                .order(egui::Order::Foreground)
                .show(&ctx, |ui| {
                    // The panel's background: opaque, under everything the panel holds.
                    let background = ui.painter().add(egui::Shape::Noop);
                    let panel = egui::Frame::new().inner_margin(8.0).show(ui, |ui| {
                        dashboard_header_ui(ui, &status);
                        let rects: Vec<egui::Rect> =
                            (0..DASHBOARD_PLOTS).map(|_| ui.allocate_exact_size(DASHBOARD_PLOT_SIZE, egui::Sense::hover()).0).collect();
                        let key = status.episodes.len() as u64;
                        plots.show(ui, rs, &rects, key, DASHBOARD_COLOUR, |i, ui| dashboard_plot_ui(ui, &status, i));
                    });
                    ui.painter().set(background, fill.shape(panel.response.rect));
                });
        }
        if let Some((path, _)) =
            w.screenshot.clone().filter(|(_, at)| !self.shot_asked && (status.live.episode_time_s >= *at || status.train_done))
        {
            self.shot_asked = true;
            request_screenshot(&ctx, path, Arc::clone(&self.shot_saved), Arc::clone(&self.shot_error));
        }
        let shot_pending = self.shot_asked && !self.shot_saved.load(Ordering::SeqCst) && self.shot_error.lock().is_ok_and(|e| e.is_none());
        let shot_wanted = w.screenshot.is_some() && !self.shot_asked;
        let done = w.session.is_finished();
        let exit = w.exit_when_done;
        if quit || stopping || (done && !shot_pending && !shot_wanted) {
            self.finish();
            if quit || stopping || exit {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
        pacer.request_next(&ctx);
    }

    fn on_exit(&mut self) {
        self.finish();
    }
}
