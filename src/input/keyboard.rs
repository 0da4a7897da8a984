//! The keyboard (arrow keys or WASD) as a fallback for anyone without a
//! wheel. Keys are on/off, so steering and pedals ramp toward their targets
//! the way a driver's hands and feet would, and steering returns to the
//! centre when released. The app's window writes key states into a
//! [`KeyboardShared`]; the control loop polls a [`KeyboardInput`].

use std::sync::{Arc, Mutex};

use super::mapping::{AxisReading, Command, MappedState};
use super::{InputFrame, InputSource};

/// Which driving keys are held.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Keys {
    /// Steer left.
    pub left: bool,
    /// Steer right.
    pub right: bool,
    /// Throttle.
    pub up: bool,
    /// Brake.
    pub down: bool,
    /// Take over from the co-driver (held).
    pub takeover: bool,
}

/// How fast the keyboard's controls move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyboardRates {
    /// Steering travel per second toward full lock while a key is held.
    pub steer_per_s: f64,
    /// Steering travel per second back toward the centre when released.
    pub centre_per_s: f64,
    /// Pedal travel per second while pressed.
    pub pedal_per_s: f64,
    /// Pedal travel per second when released.
    pub release_per_s: f64,
}

impl Default for KeyboardRates {
    fn default() -> Self {
        Self { steer_per_s: 1.6, centre_per_s: 3.0, pedal_per_s: 2.5, release_per_s: 5.0 }
    }
}

fn approach(x: f64, target: f64, rate: f64, dt: f64) -> f64 {
    let step = rate * dt.max(0.0);
    if (target - x).abs() <= step { target } else { x + step.copysign(target - x) }
}

/// The pure keyboard model: held keys and elapsed time → controls.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KeyboardModel {
    /// Ramp rates.
    pub rates: KeyboardRates,
    steer: f64,
    throttle: f64,
    brake: f64,
}

impl KeyboardModel {
    /// Advances `dt_s` with `keys` held; returns the state.
    pub fn update(&mut self, keys: Keys, dt_s: f64) -> MappedState {
        let r = self.rates;
        let target = f64::from(i8::from(keys.right) - i8::from(keys.left));
        let rate = if target == 0.0 || target * self.steer < 0.0 { r.centre_per_s.max(r.steer_per_s) } else { r.steer_per_s };
        self.steer = approach(self.steer, target, rate, dt_s);
        let pedal = |x: f64, held: bool| approach(x, f64::from(u8::from(held)), if held { r.pedal_per_s } else { r.release_per_s }, dt_s);
        self.throttle = pedal(self.throttle, keys.up);
        self.brake = pedal(self.brake, keys.down);
        let a = |v: f64| AxisReading { position: v, value: v };
        MappedState { axes: [a(self.steer), a(self.throttle), a(self.brake), a(0.0)], takeover_held: keys.takeover }
    }
}

/// What the window shares with the control loop.
#[derive(Debug, Default)]
pub struct KeyboardShared {
    /// Keys held now.
    pub keys: Keys,
    /// Commands typed since the last poll.
    pub commands: Vec<Command>,
}

/// The keyboard as an input source.
#[derive(Debug, Clone)]
pub struct KeyboardInput {
    shared: Arc<Mutex<KeyboardShared>>,
    model: KeyboardModel,
    last_t: Option<f64>,
}

impl KeyboardInput {
    /// A keyboard fed through `shared`.
    #[must_use]
    pub fn new(shared: Arc<Mutex<KeyboardShared>>) -> Self {
        Self { shared, model: KeyboardModel::default(), last_t: None }
    }
}

impl InputSource for KeyboardInput {
    fn describe(&self) -> String {
        "keyboard (arrows or WASD)".to_owned()
    }

    fn poll(&mut self, t_s: f64) -> InputFrame {
        let dt = self.last_t.map_or(0.0, |l| t_s - l);
        self.last_t = Some(t_s);
        let (keys, commands) = match self.shared.lock() {
            Ok(mut s) => (s.keys, std::mem::take(&mut s.commands)),
            Err(_) => (Keys::default(), Vec::new()),
        };
        InputFrame { state: self.model.update(keys, dt), commands, connected: true }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_ramp_and_steering_recentres() {
        let mut m = KeyboardModel::default();
        let right = Keys { right: true, up: true, ..Keys::default() };
        let s = m.update(right, 0.25);
        assert!((s.axes[0].value - 0.4).abs() < 1e-9, "{s:?}");
        assert!((s.axes[1].value - 0.625).abs() < 1e-9);
        let s = m.update(right, 10.0);
        assert_eq!((s.axes[0].value, s.axes[1].value), (1.0, 1.0));
        // Released: back to the centre and pedal up, faster than it went.
        let s = m.update(Keys::default(), 0.2);
        assert!((s.axes[0].value - 0.4).abs() < 1e-9);
        assert_eq!(s.axes[1].value, 0.0);
        let s = m.update(Keys { left: true, right: true, ..Keys::default() }, 1.0);
        assert_eq!(s.axes[0].value, 0.0, "both keys cancel");
        assert!(s.controls().steer == 0.0 && s.controls().throttle == 0.0);
    }
}
