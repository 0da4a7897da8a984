//! The window's frame rate. On a GPU the display paces the frames (the
//! surface presents with vsync). A software rasteriser (Mesa's lavapipe)
//! draws on the same CPU cores as the physics, the recorder and a co-driving
//! session's trainer, and with no display to wait for (Xvfb) it would draw
//! as fast as it can and take every core: there the frames are capped
//! (`--max-fps`, by default [`SOFTWARE_MAX_FPS`]), which leaves the time
//! between frames to the rest. Measured in `docs/benchmarks.md`, "The app".

use std::time::{Duration, Instant};

/// The frame-rate cap on a software adapter when none is asked for:
/// 25 ms a frame, with 8 ms to spare under the 33 ms goal.
pub const SOFTWARE_MAX_FPS: f64 = 40.0;

/// Paces the window's frames at most `max_fps` a second.
#[derive(Debug, Clone, Copy, Default)]
pub struct FramePacer {
    interval: Option<Duration>,
    started: Option<Instant>,
}

impl FramePacer {
    /// A cap of `max_fps` frames a second; `None`, zero or a non-finite
    /// value: none (the display's rate).
    #[must_use]
    pub fn new(max_fps: Option<f64>) -> Self {
        let interval = max_fps.filter(|f| f.is_finite() && *f > 0.0).map(|f| Duration::from_secs_f64(1.0 / f));
        Self { interval, started: None }
    }

    /// The cap for a window on this adapter: the one asked for (`Some(0)`:
    /// none), else [`SOFTWARE_MAX_FPS`] on a software rasteriser and none on
    /// a GPU.
    #[must_use]
    pub fn for_adapter(asked: Option<f64>, software: bool) -> Self {
        Self::new(asked.or(software.then_some(SOFTWARE_MAX_FPS)))
    }

    /// The time between frames, if capped.
    #[must_use]
    pub fn interval(&self) -> Option<Duration> {
        self.interval
    }

    /// Notes that a frame starts at `now`.
    pub fn frame_started(&mut self, now: Instant) {
        self.started = Some(now);
    }

    /// How long after `now` the next frame should start: `None` at once (no
    /// cap, or no frame started yet), else what is left of the interval since
    /// this frame started (zero if the frame took longer).
    #[must_use]
    pub fn wait(&self, now: Instant) -> Option<Duration> {
        let (interval, started) = (self.interval?, self.started?);
        Some((started + interval).saturating_duration_since(now))
    }

    /// Asks egui for the next frame when it is due.
    pub fn request_next(&self, ctx: &egui::Context) {
        match self.wait(Instant::now()) {
            Some(d) if !d.is_zero() => ctx.request_repaint_after(d),
            _ => ctx.request_repaint(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_next_frame_waits_for_what_is_left_of_the_interval() {
        let t0 = Instant::now();
        let mut p = FramePacer::new(Some(40.0));
        assert_eq!(p.interval(), Some(Duration::from_millis(25)));
        assert_eq!(p.wait(t0), None, "no frame started yet: at once");
        p.frame_started(t0);
        assert_eq!(p.wait(t0 + Duration::from_millis(10)), Some(Duration::from_millis(15)));
        assert_eq!(p.wait(t0 + Duration::from_millis(25)), Some(Duration::ZERO));
        assert_eq!(p.wait(t0 + Duration::from_millis(40)), Some(Duration::ZERO), "a slow frame: the next at once");
    }

    #[test]
    fn a_software_adapter_is_capped_by_default_and_a_gpu_is_not() {
        assert_eq!(FramePacer::for_adapter(None, true).interval(), Some(Duration::from_millis(25)));
        assert_eq!(FramePacer::for_adapter(None, false).interval(), None);
        assert_eq!(FramePacer::for_adapter(Some(0.0), true).interval(), None, "0 turns the cap off");
        assert_eq!(FramePacer::for_adapter(Some(50.0), false).interval(), Some(Duration::from_millis(20)));
        let mut off = FramePacer::for_adapter(Some(f64::NAN), true);
        off.frame_started(Instant::now());
        assert_eq!(off.wait(Instant::now()), None, "no cap: every frame at once");
    }
}
