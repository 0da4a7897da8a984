//! The pure, device-independent mapping from raw device values to
//! simulator controls and app commands. Every device backend (gilrs, a
//! replayed script) produces [`RawEvent`]s; a [`Mapper`] turns them into
//! [`Controls`] with the profile's range, inversion, dead zone, curve and
//! rotation range. Non-finite raw values are dropped (the axis keeps its last
//! good value) and out-of-range values are clamped, so nothing the device
//! sends can put a NaN or an out-of-range value into the simulator.

use std::collections::BTreeSet;

use super::profile::{AxisMap, ButtonCode, CombinedPedals, WheelProfile};
use crate::sim::Controls;

/// One thing a device reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RawEvent {
    /// An absolute axis moved to a raw value (device units).
    Axis {
        /// `ABS_*` code.
        code: u16,
        /// The raw value as the device reports it.
        value: f64,
    },
    /// A button changed.
    Button {
        /// `BTN_*` code.
        code: u16,
        /// Down (true) or up.
        pressed: bool,
    },
    /// The device (re)appeared.
    Connected,
    /// The device went away.
    Disconnected,
}

/// A command for the app, from a button press or a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Command {
    /// Start the next episode.
    Start,
    /// End the episode now and keep it.
    End,
    /// Throw the episode in progress away.
    Discard,
    /// Throw the last saved episode away and drive it again.
    Rerecord,
    /// Pause or resume.
    Pause,
    /// Next camera view.
    View,
}

/// Where one axis is, before and after the response settings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisReading {
    /// Position over the travel after range and inversion: 0 … 1 for pedals
    /// (0 = released), −1 … 1 for steering (−1 = full left).
    pub position: f64,
    /// The control value after dead zone, curve and rotation range.
    pub value: f64,
}

/// Position over the travel, 0 … 1 after inversion; `None` for a
/// non-finite raw value.
#[must_use]
pub fn travel(map: &AxisMap, raw: f64) -> Option<f64> {
    if !raw.is_finite() {
        return None;
    }
    let [a, b] = map.range;
    let u = ((raw - a) / (b - a)).clamp(0.0, 1.0);
    Some(if map.invert { 1.0 - u } else { u })
}

fn dead_and_curve(x: f64, deadzone: f64, gamma: f64) -> f64 {
    let m = x.abs();
    let y = if m <= deadzone { 0.0 } else { ((m - deadzone) / (1.0 - deadzone)).powf(gamma) };
    y.copysign(x).clamp(-1.0, 1.0)
}

/// A pedal: raw value → `(position, value)` with value 0 … 1.
#[must_use]
pub fn pedal(map: &AxisMap, raw: f64) -> Option<AxisReading> {
    Some(pedal_at(map, travel(map, raw)?))
}

/// A pedal at travel `u` (0 … 1), shaped by its map's dead zone and curve.
fn pedal_at(map: &AxisMap, u: f64) -> AxisReading {
    AxisReading { position: u, value: dead_and_curve(u, map.deadzone, map.gamma).max(0.0) }
}

/// The throttle's axis when a second pedal shares it
/// ([`CombinedPedals`]): `(throttle, other)`, each a pedal reading 0 … 1.
/// Its travel (after the throttle's range and inversion) is 1 at full
/// throttle, ½ with both released and 0 with the other pedal fully
/// pressed; each half is one pedal's travel, shaped by that pedal's dead
/// zone and curve (`other`'s map; the throttle's where it has none).
#[must_use]
pub fn combined_pedals(throttle: &AxisMap, other: Option<&AxisMap>, raw: f64) -> Option<(AxisReading, AxisReading)> {
    let c = 2.0 * travel(throttle, raw)? - 1.0;
    Some((pedal_at(throttle, c.max(0.0)), pedal_at(other.unwrap_or(throttle), (-c).max(0.0))))
}

/// The steering wheel: raw value → `(position, steer)` with steer −1 … 1;
/// full steer is reached at ± half of the profile's steering lock.
#[must_use]
pub fn steering(profile: &WheelProfile, raw: f64) -> Option<AxisReading> {
    let map = &profile.steering;
    let pos = 2.0 * travel(map, raw)? - 1.0;
    let centred = dead_and_curve(pos, map.deadzone, 1.0);
    let angle_deg = centred * profile.rotation_deg / 2.0;
    let steer = (angle_deg / (profile.steer_lock_deg() / 2.0)).clamp(-1.0, 1.0);
    Some(AxisReading { position: pos, value: dead_and_curve(steer, 0.0, map.gamma) })
}

/// The raw value a device reports for pedal value `value` (0 … 1): the
/// inverse of [`pedal`], up to the device's resolution.
#[must_use]
pub fn pedal_raw(map: &AxisMap, value: f64) -> f64 {
    let v = if value.is_finite() { value.clamp(0.0, 1.0) } else { 0.0 };
    let x = if v <= 0.0 { 0.0 } else { map.deadzone + v.powf(1.0 / map.gamma) * (1.0 - map.deadzone) };
    let u = if map.invert { 1.0 - x } else { x };
    map.range[0] + u * (map.range[1] - map.range[0])
}

/// The raw value a wheel reports for steering value `steer` (−1 … 1): the
/// inverse of [`steering`], up to the device's resolution.
#[must_use]
pub fn steering_raw(profile: &WheelProfile, steer: f64) -> f64 {
    let map = &profile.steering;
    let s = if steer.is_finite() { steer.clamp(-1.0, 1.0) } else { 0.0 };
    let shaped = s.abs().powf(1.0 / map.gamma).copysign(s);
    let centred = (shaped * profile.steer_lock_deg() / profile.rotation_deg).clamp(-1.0, 1.0);
    let pos = if centred == 0.0 { 0.0 } else { (map.deadzone + centred.abs() * (1.0 - map.deadzone)).copysign(centred) };
    let u = (pos + 1.0) / 2.0;
    let u = if map.invert { 1.0 - u } else { u };
    map.range[0] + u * (map.range[1] - map.range[0])
}

/// What the mapped device says now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MappedState {
    /// Steering, throttle, brake, clutch.
    pub axes: [AxisReading; 4],
    /// The takeover button is held.
    pub takeover_held: bool,
}

impl MappedState {
    /// The controls for the simulator (always finite and in range).
    #[must_use]
    pub fn controls(&self) -> Controls {
        Controls { steer: self.axes[0].value, throttle: self.axes[1].value, brake: self.axes[2].value }.sanitized()
    }

    /// The device positions recorded with each frame (`raw_input`:
    /// steering −1 … 1 over the wheel's rotation, pedals 0 … 1 of travel).
    #[must_use]
    pub fn raw_input(&self) -> [f32; 4] {
        self.axes.map(|a| a.position as f32)
    }
}

/// Applies a profile to a stream of raw events.
#[derive(Debug, Clone)]
pub struct Mapper {
    profile: WheelProfile,
    state: MappedState,
    held: BTreeSet<u16>,
    connected: bool,
    rejected: u64,
}

impl Mapper {
    /// A mapper with every axis at rest (pedals released, wheel centred)
    /// until the device first reports it, and the device connected.
    #[must_use]
    pub fn new(profile: WheelProfile) -> Self {
        Self { profile, state: MappedState::default(), held: BTreeSet::new(), connected: true, rejected: 0 }
    }

    /// The profile in use.
    #[must_use]
    pub fn profile(&self) -> &WheelProfile {
        &self.profile
    }

    /// Current mapped state.
    #[must_use]
    pub fn state(&self) -> MappedState {
        self.state
    }

    /// Whether the device is connected.
    #[must_use]
    pub fn connected(&self) -> bool {
        self.connected
    }

    /// Raw values dropped because they were not finite.
    #[must_use]
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    fn command_for(&self, code: u16) -> Option<Command> {
        let b = &self.profile.buttons;
        let is = |c: Option<ButtonCode>| c.is_some_and(|c| c.0 == code);
        [
            (b.start, Command::Start),
            (b.end, Command::End),
            (b.discard, Command::Discard),
            (b.rerecord, Command::Rerecord),
            (b.pause, Command::Pause),
            (b.view, Command::View),
        ]
        .into_iter()
        .find(|(c, _)| is(*c))
        .map(|(_, cmd)| cmd)
    }

    /// Takes one event; a button press bound to a command returns it.
    pub fn apply(&mut self, ev: RawEvent) -> Option<Command> {
        match ev {
            RawEvent::Axis { code, value } => {
                let p = &self.profile;
                let (other_slot, other_map) = match p.combined_pedals {
                    CombinedPedals::Off => (None, None),
                    CombinedPedals::Brake => (Some(2), Some(&p.brake)),
                    CombinedPedals::Clutch => (Some(3), p.clutch.as_ref()),
                };
                if let Some(other) = other_slot {
                    if code == p.throttle.code.0 {
                        match combined_pedals(&p.throttle, other_map, value) {
                            Some((t, o)) => (self.state.axes[1], self.state.axes[other]) = (t, o),
                            None => self.rejected += 1,
                        }
                        return None;
                    }
                    if other_map.is_some_and(|m| m.code.0 == code) {
                        // Its own axis reads a constant while it is combined.
                        return None;
                    }
                }
                let slot = if code == p.steering.code.0 {
                    Some((0, steering(p, value)))
                } else if code == p.throttle.code.0 {
                    Some((1, pedal(&p.throttle, value)))
                } else if code == p.brake.code.0 {
                    Some((2, pedal(&p.brake, value)))
                } else if p.clutch.as_ref().is_some_and(|c| c.code.0 == code) {
                    Some((3, p.clutch.as_ref().and_then(|c| pedal(c, value))))
                } else {
                    None
                };
                match slot {
                    Some((i, Some(r))) => self.state.axes[i] = r,
                    Some((_, None)) => self.rejected += 1,
                    None => {}
                }
                None
            }
            RawEvent::Button { code, pressed } => {
                let newly = if pressed {
                    self.held.insert(code)
                } else {
                    self.held.remove(&code);
                    false
                };
                self.state.takeover_held = self.profile.buttons.takeover.is_some_and(|t| self.held.contains(&t.0));
                if newly { self.command_for(code) } else { None }
            }
            RawEvent::Connected => {
                self.connected = true;
                None
            }
            RawEvent::Disconnected => {
                // Nothing is known about the device any more: back to rest.
                self.connected = false;
                self.state = MappedState::default();
                self.held.clear();
                None
            }
        }
    }
}
