//! Replayed input: a CSV file of timed raw device events, played back by
//! session time. It drives the app in tests exactly as a wheel would, through
//! the same profile mapping.
//!
//! ```text
//! # t_s,event,code,value
//! t_s,event,code,value
//! 0.00,axis,ABS_X,32767
//! 0.50,axis,ABS_Z,80
//! 1.20,button,BTN_TOP2,1
//! 1.30,button,BTN_TOP2,0
//! 9.00,disconnect,,
//! 9.50,connect,,
//! ```
//!
//! `event` is `axis` (raw value in device units), `button` (1 down, 0 up),
//! `connect` or `disconnect`; codes are names (`ABS_X`, `BTN_TRIGGER`) or
//! numbers; times never decrease. Lines starting with `#` are comments.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::codes::{abs_code, abs_name, btn_code, btn_name};
use super::mapping::{pedal_raw, steering_raw};
use super::profile::WheelProfile;
use super::{RawDevice, RawEvent};

/// A malformed script.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// A line does not parse.
    #[error("{path}:{line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// A timed raw event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedEvent {
    /// Session time, s.
    pub t_s: f64,
    /// The event.
    pub event: RawEvent,
}

/// Parses script text (`path` only names it in errors).
///
/// # Errors
/// The first bad line.
pub fn parse(path: &Path, text: &str) -> Result<Vec<TimedEvent>, ScriptError> {
    let mut out = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for (i, line) in text.lines().enumerate() {
        let bad = |message: String| ScriptError::Line { path: path.to_owned(), line: i + 1, message };
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || l.replace(' ', "") == "t_s,event,code,value" {
            continue;
        }
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != 4 {
            return Err(bad(format!("expected 4 fields t_s,event,code,value, found {}", f.len())));
        }
        let t_s: f64 = f[0].parse().map_err(|_| bad(format!("time '{}' is not a number", f[0])))?;
        if !t_s.is_finite() || t_s < 0.0 {
            return Err(bad(format!("time {t_s} must be finite and not negative")));
        }
        if t_s < last_t {
            return Err(bad(format!("time {t_s} is before the previous line's {last_t}")));
        }
        last_t = t_s;
        let event = match f[1] {
            "axis" => {
                let code = abs_code(f[2]).ok_or_else(|| bad(format!("unknown axis code '{}'", f[2])))?;
                // NaN and out-of-range values are kept: the mapping must cope with them.
                let value: f64 = f[3].parse().map_err(|_| bad(format!("axis value '{}' is not a number", f[3])))?;
                RawEvent::Axis { code, value }
            }
            "button" => {
                let code = btn_code(f[2]).ok_or_else(|| bad(format!("unknown button code '{}'", f[2])))?;
                let pressed = match f[3] {
                    "1" => true,
                    "0" => false,
                    v => return Err(bad(format!("button value '{v}' must be 0 or 1"))),
                };
                RawEvent::Button { code, pressed }
            }
            "connect" => RawEvent::Connected,
            "disconnect" => RawEvent::Disconnected,
            e => return Err(bad(format!("unknown event '{e}' (axis, button, connect, disconnect)"))),
        };
        out.push(TimedEvent { t_s, event });
    }
    Ok(out)
}

/// Script text for events (the inverse of [`parse`]).
#[must_use]
pub fn to_text(events: &[TimedEvent]) -> String {
    let mut s = String::from("t_s,event,code,value\n");
    for e in events {
        let _ = match e.event {
            RawEvent::Axis { code, value } => writeln!(s, "{:.4},axis,{},{}", e.t_s, abs_name(code), value),
            RawEvent::Button { code, pressed } => writeln!(s, "{:.4},button,{},{}", e.t_s, btn_name(code), u8::from(pressed)),
            RawEvent::Connected => writeln!(s, "{:.4},connect,,", e.t_s),
            RawEvent::Disconnected => writeln!(s, "{:.4},disconnect,,", e.t_s),
        };
    }
    s
}

/// A script that makes a device with `profile` apply `controls[k]` from
/// time `t0_s + k·dt_s` on (raw values rounded to whole device units, as a
/// real device reports them; only changes are written). Turns a recorded or
/// scripted drive into input the app replays through the same mapping.
#[must_use]
pub fn from_controls(profile: &WheelProfile, t0_s: f64, dt_s: f64, controls: &[crate::sim::Controls]) -> Vec<TimedEvent> {
    let mut out = Vec::new();
    let mut last = [f64::NAN; 3];
    for (k, c) in controls.iter().enumerate() {
        let t_s = t0_s + k as f64 * dt_s;
        let raw =
            [steering_raw(profile, c.steer), pedal_raw(&profile.throttle, c.throttle), pedal_raw(&profile.brake, c.brake)].map(f64::round);
        let codes = [profile.steering.code.0, profile.throttle.code.0, profile.brake.code.0];
        for i in 0..3 {
            if raw[i] != last[i] {
                out.push(TimedEvent { t_s, event: RawEvent::Axis { code: codes[i], value: raw[i] } });
                last[i] = raw[i];
            }
        }
    }
    out
}

/// A script played back by session time.
#[derive(Debug, Clone)]
pub struct ScriptedDevice {
    name: String,
    events: Vec<TimedEvent>,
    next: usize,
}

impl ScriptedDevice {
    /// Reads a script file.
    ///
    /// # Errors
    /// When the file cannot be read or a line is malformed.
    pub fn open(path: &Path) -> Result<Self, ScriptError> {
        let text = crate::config::read_text_file(path)
            .map_err(|e| ScriptError::Io { path: path.to_owned(), message: format!("cannot read: {e}") })?;
        Ok(Self::new(format!("script {}", path.display()), parse(path, &text)?))
    }

    /// Plays these events.
    #[must_use]
    pub fn new(name: String, events: Vec<TimedEvent>) -> Self {
        Self { name, events, next: 0 }
    }

    /// Time of the last event, s.
    #[must_use]
    pub fn duration_s(&self) -> f64 {
        self.events.last().map_or(0.0, |e| e.t_s)
    }

    /// Starts over (a new episode replays the script from its beginning).
    pub fn rewind(&mut self) {
        self.next = 0;
    }
}

impl RawDevice for ScriptedDevice {
    fn describe(&self) -> String {
        self.name.clone()
    }

    fn events(&mut self, t_s: f64, out: &mut Vec<RawEvent>) {
        while let Some(e) = self.events.get(self.next).filter(|e| e.t_s <= t_s) {
            out.push(e.event);
            self.next += 1;
        }
    }
}
