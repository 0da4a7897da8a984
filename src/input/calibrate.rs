//! The calibration walk-through behind `una calibrate`, as a pure state
//! machine fed with raw device events: centre the wheel and release the
//! pedals, turn fully left, fully right, press each pedal fully, press the
//! takeover button. At each step the axis that moved furthest (relative to
//! its range) is the candidate; confirming takes it. The result is a
//! [`WheelProfile`] with codes, ranges, inversion and default dead zones.

use std::collections::BTreeMap;

use super::mapping::RawEvent;
use super::profile::{AxisCode, AxisMap, ButtonCode, CombinedPedals, DeviceMatch, ProfileError, WheelProfile};

/// Why a step of the walk-through cannot be taken yet, or its profile made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Nothing turned at the left step.
    #[error("no axis moved far enough: turn the wheel fully left")]
    NoSteering,
    /// The steering axis did not move at the right step.
    #[error("the steering axis has not moved: turn the wheel fully right")]
    SteeringStill,
    /// The wheel turned to the same side as at the left step.
    #[error("the wheel has not turned the other way: turn it fully right")]
    SameSide,
    /// The wheel's driver reports the pedals on one axis.
    #[error(
        "the driver combines the {pedal} with the throttle on one axis: switch it off to calibrate the pedals one by one (`echo 0 | sudo tee {file}`, or Oversteer's \"combine pedals\"), then start over"
    )]
    CombinedPedals {
        /// The pedal combined with the throttle.
        pedal: &'static str,
        /// The driver's sysfs file that switches it.
        file: String,
    },
    /// No pedal moved at a pedal step.
    #[error("no pedal moved far enough: press it fully")]
    NoPedal,
    /// No button pressed at the takeover step.
    #[error("no button pressed yet")]
    NoButton,
    /// The step cannot be skipped.
    #[error("the {0:?} step cannot be skipped")]
    NotSkippable(Step),
    /// A profile was asked for before the walk-through ended.
    #[error("calibration is not finished")]
    Unfinished,
    /// The profile made is not usable.
    #[error(transparent)]
    Profile(#[from] ProfileError),
}

/// The walk-through's steps, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Step {
    /// Wheel centred, pedals released.
    Centre,
    /// Wheel turned fully left.
    Left,
    /// Wheel turned fully right.
    Right,
    /// Throttle fully pressed.
    Throttle,
    /// Brake fully pressed.
    Brake,
    /// Clutch fully pressed (skippable).
    Clutch,
    /// The takeover button pressed (skippable).
    Takeover,
    /// Finished.
    Done,
}

impl Step {
    /// What to ask the user to do.
    #[must_use]
    pub fn instruction(self) -> &'static str {
        match self {
            Self::Centre => "Centre the wheel and take your feet off the pedals, then confirm.",
            Self::Left => "Turn the wheel fully to the LEFT and hold it there, then confirm.",
            Self::Right => "Turn the wheel fully to the RIGHT and hold it there, then confirm.",
            Self::Throttle => "Press the THROTTLE fully, then confirm (keep it pressed).",
            Self::Brake => "Release the throttle and press the BRAKE fully, then confirm.",
            Self::Clutch => "Release the brake and press the CLUTCH fully, then confirm (or skip: no clutch).",
            Self::Takeover => "Press the button you want for TAKEOVER (or skip).",
            Self::Done => "Done: name the profile and save it.",
        }
    }

    fn next(self) -> Self {
        match self {
            Self::Centre => Self::Left,
            Self::Left => Self::Right,
            Self::Right => Self::Throttle,
            Self::Throttle => Self::Brake,
            Self::Brake => Self::Clutch,
            Self::Clutch => Self::Takeover,
            Self::Takeover | Self::Done => Self::Done,
        }
    }
}

/// The axis that moved furthest in the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Its code.
    pub code: u16,
    /// Its value at rest (from the centre step, else its first value).
    pub rest: f64,
    /// The value furthest from rest seen in this step.
    pub extreme: f64,
    /// `|extreme − rest|` as a share of the axis's range.
    pub share: f64,
}

/// Moves smaller than this share of an axis's range are noise, not a choice.
pub const MIN_SHARE: f64 = 0.25;

/// The walk-through's state.
#[derive(Debug, Clone)]
pub struct Calibration {
    step: Step,
    ranges: BTreeMap<u16, (f64, f64)>,
    current: BTreeMap<u16, f64>,
    rest: BTreeMap<u16, f64>,
    extreme: BTreeMap<u16, f64>,
    seen: BTreeMap<u16, (f64, f64)>,
    pressed: Option<u16>,
    steering: Option<(u16, f64)>,
    right: Option<f64>,
    throttle: Option<(u16, f64, f64)>,
    brake: Option<(u16, f64, f64)>,
    clutch: Option<(u16, f64, f64)>,
    takeover: Option<u16>,
    /// The driver's pedal combination and the file that sets it.
    combined: Option<(CombinedPedals, String)>,
}

impl Calibration {
    /// Starts at [`Step::Centre`]. `ranges` are the device's declared axis
    /// ranges where known (code → (min, max)); other axes use what is seen.
    #[must_use]
    pub fn new(ranges: BTreeMap<u16, (f64, f64)>) -> Self {
        Self {
            step: Step::Centre,
            ranges,
            current: BTreeMap::new(),
            rest: BTreeMap::new(),
            extreme: BTreeMap::new(),
            seen: BTreeMap::new(),
            pressed: None,
            steering: None,
            right: None,
            throttle: None,
            brake: None,
            clutch: None,
            takeover: None,
            combined: None,
        }
    }

    /// Says that the device's driver combines a pedal with the throttle on
    /// one axis (`file`: the sysfs file that sets it). The pedal steps
    /// then refuse, saying how to switch it off: one axis for two pedals
    /// cannot be calibrated as two (driving reads it as one all the same).
    pub fn set_combined_pedals(&mut self, combined: CombinedPedals, file: &str) {
        self.combined = (!combined.is_off()).then(|| (combined, file.to_owned()));
    }

    /// The step the user is at.
    #[must_use]
    pub fn step(&self) -> Step {
        self.step
    }

    /// The latest raw value of every axis seen so far.
    #[must_use]
    pub fn values(&self) -> &BTreeMap<u16, f64> {
        &self.current
    }

    /// Takes one raw event.
    pub fn observe(&mut self, ev: RawEvent) {
        match ev {
            RawEvent::Axis { code, value } if value.is_finite() => {
                self.current.insert(code, value);
                self.rest.entry(code).or_insert(value);
                let s = self.seen.entry(code).or_insert((value, value));
                *s = (s.0.min(value), s.1.max(value));
                let rest = self.rest[&code];
                // Turning right counts only on the other side of the centre from left.
                let wrong_side = match (self.step, self.steering) {
                    (Step::Right, Some((sc, left))) if sc == code => (value - rest).signum() == (left - rest).signum(),
                    _ => false,
                };
                let e = self.extreme.entry(code).or_insert(rest);
                if !wrong_side && (value - rest).abs() > (*e - rest).abs() {
                    *e = value;
                }
            }
            RawEvent::Button { code, pressed: true } if self.step == Step::Takeover => self.pressed = Some(code),
            _ => {}
        }
    }

    fn span(&self, code: u16) -> f64 {
        let (lo, hi) = self.ranges.get(&code).copied().or_else(|| self.seen.get(&code).copied()).unwrap_or((0.0, 0.0));
        (hi - lo).abs()
    }

    fn taken(&self, code: u16) -> bool {
        let s = self.steering.map(|s| s.0);
        [s, self.throttle.map(|t| t.0), self.brake.map(|t| t.0), self.clutch.map(|t| t.0)].contains(&Some(code))
    }

    /// The axis that moved furthest in this step (for the steps that pick
    /// one); `None` until something moved by at least [`MIN_SHARE`].
    #[must_use]
    pub fn candidate(&self) -> Option<Candidate> {
        if let (Step::Right, Some((code, _))) = (self.step, self.steering) {
            let rest = self.rest[&code];
            let extreme = *self.extreme.get(&code)?;
            let share = (extreme - rest).abs() / self.span(code).max(f64::MIN_POSITIVE);
            return Some(Candidate { code, rest, extreme, share });
        }
        if !matches!(self.step, Step::Left | Step::Throttle | Step::Brake | Step::Clutch) {
            return None;
        }
        self.extreme
            .iter()
            .filter(|(c, _)| !self.taken(**c))
            .map(|(c, e)| {
                let rest = self.rest[c];
                Candidate { code: *c, rest, extreme: *e, share: (e - rest).abs() / self.span(*c).max(f64::MIN_POSITIVE) }
            })
            .filter(|c| c.share >= MIN_SHARE)
            .max_by(|a, b| a.share.total_cmp(&b.share))
    }

    /// Accepts the current step and moves on.
    ///
    /// # Errors
    /// When the step has nothing to accept yet (say, nothing moved).
    pub fn confirm(&mut self) -> Result<Step, CalibrationError> {
        match self.step {
            Step::Centre => {
                // What the device reports now is "at rest".
                self.rest.clone_from(&self.current);
            }
            Step::Left => {
                let c = self.candidate().ok_or(CalibrationError::NoSteering)?;
                self.steering = Some((c.code, c.extreme));
            }
            Step::Right => {
                let c = self.candidate().ok_or(CalibrationError::SteeringStill)?;
                let left = self.steering.map_or(c.rest, |s| s.1);
                if (c.extreme - c.rest).signum() == (left - c.rest).signum() || c.share < MIN_SHARE {
                    return Err(CalibrationError::SameSide);
                }
                self.right = Some(c.extreme);
            }
            Step::Throttle | Step::Brake | Step::Clutch => {
                if let Some((c, file)) = &self.combined {
                    return Err(CalibrationError::CombinedPedals { pedal: c.pedal(), file: file.clone() });
                }
                let c = self.candidate().ok_or(CalibrationError::NoPedal)?;
                let v = Some((c.code, c.rest, c.extreme));
                match self.step {
                    Step::Throttle => self.throttle = v,
                    Step::Brake => self.brake = v,
                    _ => self.clutch = v,
                }
            }
            Step::Takeover => {
                let b = self.pressed.ok_or(CalibrationError::NoButton)?;
                self.takeover = Some(b);
            }
            Step::Done => return Ok(Step::Done),
        }
        self.step = self.step.next();
        // Each step judges movement from where it starts.
        self.extreme.clone_from(&self.current);
        if let (Step::Right, Some((code, _))) = (self.step, self.steering) {
            self.extreme.insert(code, self.rest[&code]);
        }
        Ok(self.step)
    }

    /// Skips the clutch or takeover step.
    ///
    /// # Errors
    /// At a step that cannot be skipped.
    pub fn skip(&mut self) -> Result<Step, CalibrationError> {
        match self.step {
            Step::Clutch | Step::Takeover => {
                self.step = self.step.next();
                self.extreme.clone_from(&self.current);
                Ok(self.step)
            }
            s => Err(CalibrationError::NotSkippable(s)),
        }
    }

    /// The profile from the finished walk-through. `rotation_deg` is the
    /// wheel's lock-to-lock rotation (the user enters it; a G29 ships at
    /// 900); `device` identifies the device; buttons other than takeover
    /// and the force-feedback settings come from `base` where given.
    ///
    /// # Errors
    /// When the walk-through is not finished or the profile is invalid.
    pub fn profile(
        &self,
        name: &str,
        rotation_deg: f64,
        device: DeviceMatch,
        base: Option<&WheelProfile>,
    ) -> Result<WheelProfile, CalibrationError> {
        let (Some((sc, left)), Some(right), Some(t), Some(b)) = (self.steering, self.right, self.throttle, self.brake) else {
            return Err(CalibrationError::Unfinished);
        };
        let axis = |code: u16, from: f64, to: f64, deadzone: f64| AxisMap {
            code: AxisCode(code),
            range: [from.min(to), from.max(to)],
            invert: to < from,
            deadzone,
            gamma: 1.0,
        };
        let mut buttons = base.map(|p| p.buttons.clone()).unwrap_or_default();
        if let Some(tk) = self.takeover {
            buttons.takeover = Some(ButtonCode(tk));
        }
        let p = WheelProfile {
            name: name.to_owned(),
            device,
            rotation_deg,
            steer_lock_deg: base.and_then(|p| p.steer_lock_deg).filter(|l| *l <= rotation_deg),
            steering: axis(sc, left, right, 0.0),
            throttle: axis(t.0, t.1, t.2, 0.03),
            brake: axis(b.0, b.1, b.2, 0.03),
            clutch: self.clutch.map(|c| axis(c.0, c.1, c.2, 0.03)),
            combined_pedals: CombinedPedals::Off,
            buttons,
            force_feedback: base.map(|p| p.force_feedback.clone()).unwrap_or_default(),
        };
        p.validate()?;
        Ok(p)
    }
}
