//! The thin force-feedback backend: one constant-force effect on the
//! wheel's Linux event device, updated with the effect [`super::ffb`]
//! builds (its direction follows the kernel's convention; see
//! [`super::ffb::ConstantEffect`]). While ours runs, the device's gain
//! (`FF_GAIN`) is at full and its own autocentre spring is off. When this
//! is dropped (end of session, error, panic unwinding) the force is set to
//! zero, the effect stopped, and the autocentre set back to what the
//! driver said it was, where it says (`new-lg4ff`'s sysfs `autocenter`).
//! `FF_GAIN` cannot be read back: it stays at full, the value the kernel's
//! force-feedback layer starts with. A device without a constant-force
//! effect, or a device node we may not write, gives an error and the
//! session runs without force feedback.

use std::path::{Path, PathBuf};

use evdev::{Device, EventType, FFEffect, FFEffectCode, FFEffectData, FFEffectKind, FFEnvelope, FFReplay, FFTrigger, InputEvent};

use super::ffb::{ConstantEffect, constant_effect};

/// Why force feedback could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum ForceError {
    /// The device node could not be opened or written. (The OS error is
    /// in the message, so it is not also the `source`: a chain printed
    /// in full would say it twice.)
    #[error("{path}: {error}")]
    Device {
        /// The event device.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// The device has no constant-force effect.
    #[error("{0}: the device has no constant-force effect")]
    NoConstantForce(PathBuf),
    /// The device refused an update of the effect (it was unplugged, say).
    #[error(transparent)]
    Update(std::io::Error),
}

/// A wheel's constant-force effect.
pub struct EvdevForce {
    device: Device,
    effect: FFEffect,
    last: ConstantEffect,
    /// The autocentre strength to put back at exit, where it was read.
    autocentre_before: Option<u16>,
}

impl std::fmt::Debug for EvdevForce {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EvdevForce").field("last", &self.last).finish_non_exhaustive()
    }
}

fn effect_data(e: ConstantEffect) -> FFEffectData {
    FFEffectData {
        direction: e.direction,
        trigger: FFTrigger::default(),
        // Length 0: plays until stopped.
        replay: FFReplay { length: 0, delay: 0 },
        kind: FFEffectKind::Constant {
            level: e.level,
            envelope: FFEnvelope { attack_length: 0, attack_level: 0, fade_length: 0, fade_level: 0 },
        },
    }
}

fn ff_event(code: FFEffectCode, value: u16) -> InputEvent {
    InputEvent::new(EventType::FORCEFEEDBACK.0, code.0, i32::from(value))
}

impl EvdevForce {
    /// Opens `devpath` (e.g. `/dev/input/event7`) for force feedback.
    /// `autocentre_before` is the device's autocentre strength as its
    /// driver reports it (0 … 65535), put back at exit; `None` leaves it off.
    ///
    /// # Errors
    /// When the node cannot be opened or has no constant-force effect.
    pub fn open(devpath: &Path, autocentre_before: Option<u16>) -> Result<Self, ForceError> {
        let what = |error: std::io::Error| ForceError::Device { path: devpath.to_owned(), error };
        let mut device = Device::open(devpath).map_err(what)?;
        let has = |code: FFEffectCode| device.supported_ff().is_some_and(|ff| ff.contains(code));
        if !has(FFEffectCode::FF_CONSTANT) {
            return Err(ForceError::NoConstantForce(devpath.to_owned()));
        }
        let (gain, autocentre) = (has(FFEffectCode::FF_GAIN), has(FFEffectCode::FF_AUTOCENTER));
        if gain {
            device.send_events(&[ff_event(FFEffectCode::FF_GAIN, u16::MAX)]).map_err(what)?;
        }
        if autocentre {
            device.send_events(&[ff_event(FFEffectCode::FF_AUTOCENTER, 0)]).map_err(what)?;
        }
        let zero = constant_effect(0.0);
        let mut effect = device.upload_ff_effect(effect_data(zero)).map_err(what)?;
        effect.play(1).map_err(what)?;
        Ok(Self { device, effect, last: zero, autocentre_before: autocentre_before.filter(|_| autocentre) })
    }

    /// Sets the force, a share of the device's maximum (positive turns right).
    ///
    /// # Errors
    /// When the device refuses the update (it was unplugged, say).
    pub fn set(&mut self, force: f64) -> Result<(), ForceError> {
        let e = constant_effect(force);
        if e == self.last {
            return Ok(());
        }
        self.effect.update(effect_data(e)).map_err(ForceError::Update)?;
        self.last = e;
        Ok(())
    }
}

impl Drop for EvdevForce {
    fn drop(&mut self) {
        let _ = self.effect.update(effect_data(constant_effect(0.0)));
        let _ = self.effect.stop();
        if let Some(a) = self.autocentre_before {
            let _ = self.device.send_events(&[ff_event(FFEffectCode::FF_AUTOCENTER, a)]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_effect_sent_holds_the_kernels_direction_and_a_positive_level() {
        let sent = |force: f64| match effect_data(constant_effect(force)) {
            FFEffectData { direction, replay, kind: FFEffectKind::Constant { level, .. }, .. } => (direction, level, replay.length),
            _ => (0, 0, 1),
        };
        // A push to the right: 0xC000 (270°); to the left: 0x4000 (90°).
        assert_eq!(sent(0.25), (0xC000, 8192, 0));
        assert_eq!(sent(-0.25), (0x4000, 8192, 0));
        assert_eq!(sent(0.0).1, 0);
        assert_eq!(ff_event(FFEffectCode::FF_GAIN, u16::MAX).value(), 0xFFFF);
    }
}
