//! `una replay`: plays back a recorded episode in the 3D view, with a
//! timeline scrubber, play/pause, a speed control, and the recorded inputs
//! drawn as bars (steering, throttle, brake from the device where one was
//! read, else from the action; the human's and the AI's actions and the
//! intervention flag where the episode has them).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use egui::{Color32, RichText};

use super::hud::{BRAKE_COLOUR, PANEL_OPAQUE_COLOUR, THROTTLE_COLOUR, show_panel};
use super::layer::OpaqueFill;
use super::scene::SceneView;
use crate::dataset::{EpisodeMeta, Frame};
use crate::render::{FrameState, View};
use crate::sim::{Pose2, Task, wrap_angle};

/// Playback speeds offered.
pub const SPEEDS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// The replay screen's state (no GPU: the 3D view is drawn by the app).
#[derive(Debug, Clone)]
pub struct ReplayState {
    /// The episode's metadata.
    pub meta: EpisodeMeta,
    /// Its frames.
    pub frames: Vec<Frame>,
    /// Seconds per frame.
    pub frame_dt_s: f64,
    /// Playback position, frames (fractional between frames).
    pub position: f64,
    /// Playing or paused.
    pub playing: bool,
    /// Playback speed (1 = as recorded).
    pub speed: f64,
    /// The camera.
    pub view: View,
}

impl ReplayState {
    /// A paused replay at the first frame.
    #[must_use]
    pub fn new(meta: EpisodeMeta, frames: Vec<Frame>, frame_dt_s: f64, speed: f64) -> Self {
        Self { meta, frames, frame_dt_s, position: 0.0, playing: true, speed, view: View::Chase }
    }

    fn last(&self) -> f64 {
        self.frames.len().saturating_sub(1) as f64
    }

    /// Advances playback by `dt_s` of wall time; stops at the end.
    pub fn advance(&mut self, dt_s: f64) {
        if self.playing {
            self.position = (self.position + dt_s * self.speed / self.frame_dt_s).min(self.last());
            if self.position >= self.last() {
                self.playing = false;
            }
        }
    }

    /// The frame index shown.
    #[must_use]
    pub fn index(&self) -> usize {
        (self.position.floor() as usize).min(self.frames.len().saturating_sub(1))
    }

    /// The scene at the playback position: the car between the two
    /// recorded frames around it, the trail so far.
    #[must_use]
    pub fn frame_state(&self, task: &Task) -> FrameState {
        let i = self.index();
        let Some(f) = self.frames.get(i) else { return FrameState::at_start(task, self.meta.seed) };
        let next = self.frames.get(i + 1).unwrap_or(f);
        let t = self.position - i as f64;
        let (a, b) = (&f.vehicle, &next.vehicle);
        let pose = Pose2 { x_m: a[0] + (b[0] - a[0]) * t, y_m: a[1] + (b[1] - a[1]) * t, yaw_rad: a[2] + wrap_angle(b[2] - a[2]) * t };
        let mut trail: Vec<[f64; 2]> = self.frames[..=i].iter().map(|f| [f.vehicle[0], f.vehicle[1]]).collect();
        trail.push([pose.x_m, pose.y_m]);
        let mut fs = FrameState::from_recorded(task, &f.vehicle, &f.traffic, trail);
        fs.ego = pose;
        fs
    }
}

fn bar(ui: &mut egui::Ui, label: &str, value: f64, signed: bool, colour: Color32) {
    ui.horizontal(|ui| {
        ui.label(RichText::new(format!("{label:<9}")).monospace().color(Color32::WHITE));
        if signed {
            let (rect, _) = ui.allocate_exact_size(egui::vec2(200.0, 14.0), egui::Sense::hover());
            let p = ui.painter();
            p.rect_filled(rect, 3.0, Color32::from_gray(50));
            let c = rect.center().x;
            let x = c + (value.clamp(-1.0, 1.0) as f32) * rect.width() / 2.0;
            p.rect_filled(egui::Rect::from_x_y_ranges(c.min(x)..=c.max(x), rect.y_range()), 2.0, colour);
            p.line_segment([egui::pos2(c, rect.top()), egui::pos2(c, rect.bottom())], (1.0, Color32::WHITE));
        } else {
            ui.add(egui::ProgressBar::new(value.clamp(0.0, 1.0) as f32).fill(colour).desired_width(200.0));
        }
        ui.label(RichText::new(format!("{value:+.2}")).monospace().color(Color32::WHITE));
    });
}

/// Draws the playback controls, the timeline and the input bars, on a
/// translucent panel or an opaque one painted by `opaque` (see
/// [`super::hud::hud_ui`]).
pub fn replay_ui(ui: &mut egui::Ui, st: &mut ReplayState, opaque: Option<&OpaqueFill>) {
    let n = st.frames.len();
    let i = st.index();
    show_panel(ui, opaque, |ui| {
        ui.label(
            RichText::new(format!(
                "Episode {} · {} · {} · {} · seed {}",
                st.meta.episode_index, st.meta.driver, st.meta.scenario, st.meta.outcome, st.meta.seed
            ))
            .color(Color32::WHITE)
            .strong(),
        );
        ui.horizontal(|ui| {
            let label = if st.playing { "Pause" } else { "Play" };
            if ui.button(label).clicked() {
                if !st.playing && st.position >= st.last() {
                    st.position = 0.0;
                }
                st.playing = !st.playing;
            }
            if ui.button("Step back").clicked() {
                st.playing = false;
                st.position = (st.position.floor() - 1.0).max(0.0);
            }
            if ui.button("Step forward").clicked() {
                st.playing = false;
                st.position = (st.position.floor() + 1.0).min(st.last());
            }
            let l = ui.label(RichText::new("Speed").color(Color32::WHITE));
            egui::ComboBox::from_id_salt("speed")
                .selected_text(format!("{}×", st.speed))
                .show_ui(ui, |ui| {
                    for s in SPEEDS {
                        ui.selectable_value(&mut st.speed, s, format!("{s}×"));
                    }
                })
                .response
                .labelled_by(l.id);
            let l = ui.label(RichText::new("View").color(Color32::WHITE));
            egui::ComboBox::from_id_salt("view")
                .selected_text(st.view.as_str())
                .show_ui(ui, |ui| {
                    for v in View::ALL {
                        ui.selectable_value(&mut st.view, v, v.as_str());
                    }
                })
                .response
                .labelled_by(l.id);
        });
        let mut pos = st.position;
        let l = ui.label(RichText::new(format!("Frame {} of {} · {:.2} s", i, n, i as f64 * st.frame_dt_s)).color(Color32::WHITE));
        if ui.add(egui::Slider::new(&mut pos, 0.0..=st.last()).show_value(false)).labelled_by(l.id).changed() {
            st.position = pos;
        }
        if let Some(f) = st.frames.get(i) {
            let (steer, throttle, brake, from) = match f.raw_input {
                Some(r) => (f64::from(r[0]), f64::from(r[1]), f64::from(r[2]), "device"),
                None => (f64::from(f.action[0]), f64::from(f.action[1]).max(0.0), f64::from(-f.action[1]).max(0.0), "action"),
            };
            ui.label(RichText::new(format!("Recorded inputs ({from})")).color(Color32::LIGHT_GRAY));
            bar(ui, "steering", steer, true, Color32::from_rgb(90, 160, 255));
            bar(ui, "throttle", throttle, false, THROTTLE_COLOUR);
            bar(ui, "brake", brake, false, BRAKE_COLOUR);
            if let Some(h) = f.action_human {
                bar(ui, "human ↔", f64::from(h[0]), true, Color32::from_rgb(250, 200, 60));
            }
            if let Some(a) = f.action_ai {
                bar(ui, "AI ↔", f64::from(a[0]), true, Color32::from_rgb(200, 120, 255));
            }
            let who = if f.intervention { "human in control" } else { "shared control" };
            ui.label(RichText::new(format!("{who} · reward {:+.3}", f.reward)).color(Color32::LIGHT_GRAY));
        }
    });
}

/// What `una replay` was asked to do.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The episode.
    pub state: ReplayState,
    /// Its task.
    pub task: Arc<Task>,
    /// Save a screenshot here once playback reaches `screenshot_frame`, then close.
    pub screenshot: Option<(PathBuf, usize)>,
}

/// The `una replay` application.
pub struct ReplayApp {
    st: ReplayState,
    task: Arc<Task>,
    /// The 3D view and the panel's opaque background (software adapters).
    scene: Option<(SceneView, Option<OpaqueFill>)>,
    last: Option<Instant>,
    screenshot: Option<(PathBuf, usize)>,
    asked: bool,
    saved: Arc<AtomicBool>,
    error: Arc<Mutex<Option<String>>>,
}

impl ReplayApp {
    /// The app for one episode; `saved` is set once the screenshot is written.
    #[must_use]
    pub fn new(opts: ReplayOptions, saved: Arc<AtomicBool>, error: Arc<Mutex<Option<String>>>) -> Self {
        Self { st: opts.state, task: opts.task, scene: None, last: None, screenshot: opts.screenshot, asked: false, saved, error }
    }
}

impl eframe::App for ReplayApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        let now = Instant::now();
        let dt = self.last.map_or(0.0, |l| now.duration_since(l).as_secs_f64());
        self.last = Some(now);
        if ctx.input(|i| i.key_pressed(egui::Key::Space)) {
            self.st.playing = !self.st.playing;
        }
        self.st.advance(dt);
        egui::CentralPanel::default().frame(egui::Frame::NONE).show(ui, |ui| {
            let rect = ui.max_rect();
            if let Some(rs) = frame.wgpu_render_state() {
                let (scene, _) =
                    self.scene.get_or_insert_with(|| (SceneView::new(rs, &self.task), OpaqueFill::on_software(rs, PANEL_OPAQUE_COLOUR)));
                scene.paint(ui, rs, rect, self.st.view, &self.st.frame_state(&self.task));
            }
            let opaque = self.scene.as_ref().and_then(|(_, f)| f.as_ref());
            egui::Area::new(egui::Id::unique("replay-panel"))
                .pivot(egui::Align2::LEFT_BOTTOM)
                .fixed_pos(rect.left_bottom() + egui::vec2(12.0, -12.0))
                .order(egui::Order::Foreground)
                .show(&ctx, |ui| replay_ui(ui, &mut self.st, opaque));
        });
        if let Some((path, at)) = self.screenshot.clone().filter(|(_, at)| !self.asked && self.st.index() >= *at) {
            self.asked = true;
            self.st.playing = false;
            self.st.position = at as f64;
            super::scene::request_screenshot(&ctx, path, Arc::clone(&self.saved), Arc::clone(&self.error));
        }
        if self.asked && (self.saved.load(Ordering::SeqCst) || self.error.lock().is_ok_and(|e| e.is_some())) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ctx.request_repaint();
    }
}
