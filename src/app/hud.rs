//! The driving HUD over the 3D view: speed, throttle and brake bars, the
//! steering angle, lane offset, time, episode n of N, the recording
//! indicator, the last outcome, and big centre notices for the countdown,
//! pauses and outcomes. It draws only from a [`HudData`] (built from the
//! live loop's status, whose clock is the session's simulated clock), so it
//! shows the same thing for the same data: tests drive it with a fixed one.

use egui::{Align2, Color32, FontId, RichText};

use super::layer::OpaqueFill;

use crate::session::live::{LiveStatus, PauseReason, Phase};

/// The throttle bar's colour (tests look for it in screenshots).
pub const THROTTLE_COLOUR: Color32 = Color32::from_rgb(40, 200, 60);
/// The brake bar's colour.
pub const BRAKE_COLOUR: Color32 = Color32::from_rgb(220, 50, 40);
/// The HUD panels' background.
pub const PANEL_COLOUR: Color32 = Color32::from_rgba_premultiplied(10, 12, 20, 200);
/// The recording dot.
pub const RECORDING_COLOUR: Color32 = Color32::from_rgb(235, 30, 30);

/// What the HUD shows.
#[derive(Debug, Clone, PartialEq)]
pub struct HudData {
    /// The driver's name.
    pub driver: String,
    /// The scenario's name.
    pub scenario: String,
    /// The camera's name.
    pub view: String,
    /// The live loop's status.
    pub status: LiveStatus,
    /// Steering, degrees of road-wheel angle per unit of steer (to show an angle).
    pub max_wheel_angle_deg: f64,
    /// What the co-driver is doing, where one drives (`una codrive`).
    pub authority: Option<String>,
}

/// The big notice in the centre, if any.
#[must_use]
pub fn centre_notice(status: &LiveStatus) -> Option<(String, Color32)> {
    match &status.phase {
        Phase::Ready => Some(("Press Enter (or the start button) to begin".to_owned(), Color32::WHITE)),
        Phase::Countdown(left) => Some((format!("{}", left.ceil().max(1.0) as u32), Color32::WHITE)),
        Phase::Paused(PauseReason::Driver) => Some(("PAUSED — Space to resume".to_owned(), Color32::YELLOW)),
        Phase::Paused(PauseReason::Disconnected) => {
            Some(("Input device disconnected — paused until it is back".to_owned(), Color32::YELLOW))
        }
        Phase::Outcome(o, _) => Some((o.to_uppercase(), if o == "success" { THROTTLE_COLOUR } else { BRAKE_COLOUR })),
        Phase::Finished => Some((format!("Done: {} episode(s) saved", status.saved), Color32::WHITE)),
        Phase::Driving => None,
    }
}

/// The panels' colour where they are painted opaque ([`hud_ui`]'s `opaque`):
/// [`PANEL_COLOUR`] without its transparency.
pub const PANEL_OPAQUE_COLOUR: Color32 = Color32::from_rgb(13, 15, 25);

fn panel() -> egui::Frame {
    egui::Frame::new().fill(PANEL_COLOUR).inner_margin(10.0).corner_radius(6.0)
}

/// A HUD panel holding `add`: on egui's translucent fill, or on an opaque
/// background painted by `opaque` (of [`PANEL_OPAQUE_COLOUR`]).
pub fn show_panel(ui: &mut egui::Ui, opaque: Option<&OpaqueFill>, add: impl FnOnce(&mut egui::Ui)) {
    match opaque {
        Some(fill) => {
            let background = ui.painter().add(egui::Shape::Noop);
            let inner = panel().fill(Color32::TRANSPARENT).show(ui, add);
            ui.painter().set(background, fill.shape(inner.response.rect));
        }
        None => {
            panel().show(ui, add);
        }
    }
}

/// Draws the HUD over `rect` (the 3D view's area), its panels translucent,
/// or opaque when `opaque` paints them: egui's blended fills cost a
/// software rasteriser several milliseconds of every frame
/// (`docs/benchmarks.md`, "The app"), so the windows pass one on a
/// software adapter.
pub fn hud_ui(ui: &mut egui::Ui, rect: egui::Rect, hud: &HudData, opaque: Option<&OpaqueFill>) {
    let s = &hud.status;
    let ctx = ui.ctx().clone();
    // Top left: episode, recording, time, driver.
    egui::Area::new(egui::Id::unique("hud-top-left"))
        .fixed_pos(rect.left_top() + egui::vec2(12.0, 12.0))
        .order(egui::Order::Foreground)
        .show(&ctx, |ui| {
            show_panel(ui, opaque, |ui| {
                ui.horizontal(|ui| {
                    let (dot, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                    if s.recording {
                        ui.painter().circle_filled(dot.center(), 5.0, RECORDING_COLOUR);
                        ui.label(RichText::new("REC").color(RECORDING_COLOUR).strong());
                    } else {
                        ui.painter().circle_stroke(dot.center(), 5.0, (1.5, Color32::GRAY));
                        ui.label(RichText::new("not recording").color(Color32::GRAY));
                    }
                    let episode =
                        if s.episodes == 0 { format!("Episode {}", s.episode) } else { format!("Episode {} of {}", s.episode, s.episodes) };
                    ui.label(RichText::new(episode).color(Color32::WHITE).strong());
                });
                ui.label(RichText::new(format!("Time {:.1} s", s.episode_time_s)).color(Color32::WHITE));
                ui.label(RichText::new(format!("Driver {} · {}", hud.driver, hud.scenario)).color(Color32::LIGHT_GRAY));
                ui.label(RichText::new(format!("Saved {}", s.saved)).color(Color32::LIGHT_GRAY));
                if let Some(o) = &s.last_outcome {
                    ui.label(RichText::new(format!("Last outcome: {o}")).color(Color32::LIGHT_GRAY));
                }
            });
        });
    // Top right: input and camera.
    egui::Area::new(egui::Id::unique("hud-top-right"))
        .pivot(Align2::RIGHT_TOP)
        .fixed_pos(rect.right_top() + egui::vec2(-12.0, 12.0))
        .order(egui::Order::Foreground)
        .show(&ctx, |ui| {
            show_panel(ui, opaque, |ui| {
                let dev = if s.connected { s.input.clone() } else { format!("{} — DISCONNECTED", s.input) };
                ui.label(RichText::new(format!("Input: {dev}")).color(if s.connected { Color32::LIGHT_GRAY } else { Color32::YELLOW }));
                ui.label(RichText::new(format!("View: {} (V to switch)", hud.view)).color(Color32::LIGHT_GRAY));
                if let Some(a) = &hud.authority {
                    ui.label(RichText::new(a).color(Color32::WHITE));
                }
                if s.takeover {
                    ui.label(RichText::new("DRIVER INTERVENING").color(Color32::YELLOW).strong());
                }
            });
        });
    // Bottom centre: speed, pedals, steering, lane offset.
    egui::Area::new(egui::Id::unique("hud-bottom"))
        .pivot(Align2::CENTER_BOTTOM)
        .fixed_pos(rect.center_bottom() + egui::vec2(0.0, -12.0))
        .order(egui::Order::Foreground)
        .show(&ctx, |ui| {
            show_panel(ui, opaque, |ui| {
                ui.horizontal(|ui| {
                    ui.label(RichText::new(format!("{:.0} km/h", s.speed_mps * 3.6)).size(28.0).color(Color32::WHITE).strong());
                    ui.add_space(12.0);
                    ui.vertical(|ui| {
                        let c = s.controls;
                        ui.add(
                            egui::ProgressBar::new(c.throttle as f32)
                                .fill(THROTTLE_COLOUR)
                                .desired_width(160.0)
                                .text(format!("throttle {:.0}%", c.throttle * 100.0)),
                        );
                        ui.add(
                            egui::ProgressBar::new(c.brake as f32)
                                .fill(BRAKE_COLOUR)
                                .desired_width(160.0)
                                .text(format!("brake {:.0}%", c.brake * 100.0)),
                        );
                    });
                    ui.add_space(12.0);
                    ui.vertical(|ui| {
                        let angle = s.controls.steer * hud.max_wheel_angle_deg;
                        ui.label(RichText::new(format!("Steering {angle:+.1}°")).color(Color32::WHITE));
                        steering_gauge(ui, s.controls.steer);
                        ui.label(RichText::new(format!("Lane offset {:+.2} m", s.lane_offset_m)).color(Color32::WHITE));
                    });
                });
            });
        });
    // Bottom left: the last event, on one line (an area pinned by its
    // bottom corner is laid out in the width it had the frame before, so a
    // wrapping label would keep the width of the shortest message).
    egui::Area::new(egui::Id::unique("hud-message"))
        .pivot(Align2::LEFT_BOTTOM)
        .fixed_pos(rect.left_bottom() + egui::vec2(12.0, -12.0))
        .order(egui::Order::Foreground)
        .show(&ctx, |ui| {
            ui.add(egui::Label::new(RichText::new(&s.message).color(Color32::LIGHT_GRAY).background_color(PANEL_COLOUR)).extend());
        });
    if let Some((text, colour)) = centre_notice(s) {
        let size = if matches!(s.phase, Phase::Countdown(_)) { 96.0 } else { 36.0 };
        egui::Area::new(egui::Id::unique("hud-centre"))
            .pivot(Align2::CENTER_CENTER)
            .fixed_pos(rect.center())
            .order(egui::Order::Foreground)
            .show(&ctx, |ui| {
                show_panel(ui, opaque, |ui| {
                    ui.label(RichText::new(text).font(FontId::proportional(size)).color(colour).strong());
                });
            });
    }
    if let Some(e) = &s.error {
        egui::Area::new(egui::Id::unique("hud-error"))
            .pivot(Align2::CENTER_TOP)
            .fixed_pos(rect.center_top() + egui::vec2(0.0, 60.0))
            .order(egui::Order::Foreground)
            .show(&ctx, |ui| {
                show_panel(ui, opaque, |ui| {
                    ui.label(RichText::new(format!("error: {e}")).color(BRAKE_COLOUR).strong());
                });
            });
    }
}

/// A horizontal gauge of the steering command, −1 … 1.
fn steering_gauge(ui: &mut egui::Ui, steer: f64) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(160.0, 10.0), egui::Sense::hover());
    let p = ui.painter();
    p.rect_filled(rect, 3.0, Color32::from_gray(60));
    let x = rect.center().x + (steer.clamp(-1.0, 1.0) as f32) * rect.width() / 2.0;
    p.line_segment([egui::pos2(rect.center().x, rect.top()), egui::pos2(rect.center().x, rect.bottom())], (1.0, Color32::GRAY));
    p.rect_filled(egui::Rect::from_center_size(egui::pos2(x, rect.center().y), egui::vec2(6.0, 12.0)), 2.0, Color32::WHITE);
}
