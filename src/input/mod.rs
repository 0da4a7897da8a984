//! Driver input: wheels, pedals, gamepads, the keyboard and replayed
//! scripts, all behind one trait ([`InputSource`]) that the app's control
//! loop polls at every physics step.
//!
//! The layers (as in `STYLE.md`): [`mapping`] is the pure raw-values →
//! controls mapping a [`profile::WheelProfile`] describes; [`script`] and the
//! gilrs backend (`gilrs_backend`, feature `app`) only produce
//! [`RawEvent`]s; [`keyboard`] is the fallback for anyone without a wheel;
//! [`ffb`] computes wheel forces (pure) and [`calibrate`] is the
//! calibration walk-through (pure); [`wheel_driver`] reads what the
//! wheel's kernel driver says in sysfs (its rotation range, combined
//! pedals). Nothing here opens a window.

pub mod calibrate;
pub mod channel;
pub mod codes;
pub mod ffb;
#[cfg(all(feature = "app", target_os = "linux"))]
pub mod ffb_evdev;
#[cfg(feature = "app")]
pub mod gilrs_backend;
pub mod keyboard;
pub mod mapping;
pub mod profile;
pub mod script;
pub mod wheel_driver;

pub use mapping::{Command, MappedState, Mapper, RawEvent};
pub use profile::WheelProfile;

/// What an input source says at one poll.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InputFrame {
    /// Controls, device positions and the takeover button.
    pub state: MappedState,
    /// Commands pressed since the last poll, in order.
    pub commands: Vec<Command>,
    /// The device is there (a disconnected wheel pauses the episode).
    pub connected: bool,
}

/// Anything a driver steers with. Polled by the control loop at every
/// physics step with the session's time; never blocks.
pub trait InputSource: Send {
    /// One line naming the source (shown in the HUD and saved with runs).
    fn describe(&self) -> String;
    /// Everything that arrived up to session time `t_s`.
    fn poll(&mut self, t_s: f64) -> InputFrame;
    /// The force to put on the wheel (share of the device's maximum,
    /// positive turns right); sources without force feedback ignore it.
    fn set_force(&mut self, _force: f64) {}
    /// The force-feedback settings, where the source can take forces.
    fn force_settings(&self) -> Option<profile::ForceFeedbackSettings> {
        None
    }
}

/// Something that reports raw device events: a physical device or a script.
pub trait RawDevice: Send {
    /// One line naming the device.
    fn describe(&self) -> String;
    /// Appends the events that arrived up to session time `t_s`.
    fn events(&mut self, t_s: f64, out: &mut Vec<RawEvent>);
    /// Sends a force (see [`InputSource::set_force`]).
    fn set_force(&mut self, _force: f64) {}
}

/// A raw device read through a profile: the input source of a wheel.
pub struct DeviceInput<D: RawDevice> {
    device: D,
    mapper: Mapper,
    buf: Vec<RawEvent>,
}

impl<D: RawDevice> DeviceInput<D> {
    /// Reads `device` through `profile`.
    pub fn new(device: D, profile: WheelProfile) -> Self {
        Self { device, mapper: Mapper::new(profile), buf: Vec::new() }
    }

    /// The mapper (profile and state).
    pub fn mapper(&self) -> &Mapper {
        &self.mapper
    }
}

impl<D: RawDevice> InputSource for DeviceInput<D> {
    fn describe(&self) -> String {
        format!("{} ({})", self.device.describe(), self.mapper.profile().name)
    }

    fn poll(&mut self, t_s: f64) -> InputFrame {
        self.buf.clear();
        self.device.events(t_s, &mut self.buf);
        let commands = self.buf.iter().filter_map(|e| self.mapper.apply(*e)).collect();
        InputFrame { state: self.mapper.state(), commands, connected: self.mapper.connected() }
    }

    fn set_force(&mut self, force: f64) {
        self.device.set_force(if self.mapper.connected() && force.is_finite() { force } else { 0.0 });
    }

    fn force_settings(&self) -> Option<profile::ForceFeedbackSettings> {
        let f = &self.mapper.profile().force_feedback;
        f.enabled.then(|| f.clone())
    }
}

/// Holds an input source and zeroes its force whenever it is dropped — at
/// the end of a session, on an error, or while a panic unwinds.
pub struct ForceGuard(pub Box<dyn InputSource>);

impl Drop for ForceGuard {
    fn drop(&mut self) {
        self.0.set_force(0.0);
    }
}

#[cfg(test)]
mod tests;
