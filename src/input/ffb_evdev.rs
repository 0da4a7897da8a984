//! The thin force-feedback backend: one constant-force effect on the
//! wheel's Linux event device, updated with the level [`super::ffb`]
//! computes. The device's own autocentre spring is switched off while ours
//! runs; the force is set to zero and the effect stopped when this is
//! dropped (end of session, error, panic unwinding). A device without a
//! constant-force effect, or a device node we may not write, gives an
//! error and the session runs without force feedback.

use std::path::Path;

use evdev::{Device, EventType, FFEffect, FFEffectCode, FFEffectData, FFEffectKind, FFEnvelope, FFReplay, FFTrigger, InputEvent};

/// A wheel's constant-force effect.
pub struct EvdevForce {
    device: Device,
    effect: FFEffect,
    last: i16,
}

impl std::fmt::Debug for EvdevForce {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EvdevForce").field("last", &self.last).finish_non_exhaustive()
    }
}

fn constant(level: i16) -> FFEffectData {
    FFEffectData {
        // 0x4000 (90°): a positive level pushes the wheel to the right.
        direction: 0x4000,
        trigger: FFTrigger::default(),
        // Length 0: plays until stopped.
        replay: FFReplay { length: 0, delay: 0 },
        kind: FFEffectKind::Constant { level, envelope: FFEnvelope { attack_length: 0, attack_level: 0, fade_length: 0, fade_level: 0 } },
    }
}

impl EvdevForce {
    /// Opens `devpath` (e.g. `/dev/input/event7`) for force feedback.
    ///
    /// # Errors
    /// When the node cannot be opened or has no constant-force effect.
    pub fn open(devpath: &Path) -> Result<Self, String> {
        let what = |e: std::io::Error| format!("{}: {e}", devpath.display());
        let mut device = Device::open(devpath).map_err(what)?;
        let constant_ok = device.supported_ff().is_some_and(|ff| ff.contains(FFEffectCode::FF_CONSTANT));
        if !constant_ok {
            return Err(format!("{}: the device has no constant-force effect", devpath.display()));
        }
        if device.supported_ff().is_some_and(|ff| ff.contains(FFEffectCode::FF_AUTOCENTER)) {
            device.send_events(&[InputEvent::new(EventType::FORCEFEEDBACK.0, FFEffectCode::FF_AUTOCENTER.0, 0)]).map_err(what)?;
        }
        let mut effect = device.upload_ff_effect(constant(0)).map_err(what)?;
        effect.play(1).map_err(what)?;
        Ok(Self { device, effect, last: 0 })
    }

    /// Sets the force, a share of the device's maximum (positive turns right).
    ///
    /// # Errors
    /// When the device refuses the update (it was unplugged, say).
    pub fn set(&mut self, force: f64) -> Result<(), String> {
        let f = if force.is_finite() { force.clamp(-1.0, 1.0) } else { 0.0 };
        let level = (f * f64::from(i16::MAX)).round() as i16;
        if level == self.last {
            return Ok(());
        }
        self.effect.update(constant(level)).map_err(|e| e.to_string())?;
        self.last = level;
        Ok(())
    }
}

impl Drop for EvdevForce {
    fn drop(&mut self) {
        let _ = self.effect.update(constant(0));
        let _ = self.effect.stop();
        let _ = &self.device;
    }
}
