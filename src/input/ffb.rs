//! Wheel force feedback, computed purely: speed-dependent self-centring and
//! a short jolt on a kerb strike or a collision, capped by the profile's
//! `max_force`, changed by a ramp (never a step up), and zero at once
//! whenever the session is not actively driving (paused, disconnected,
//! finished, exiting). Backends only send the number this returns.

use super::profile::ForceFeedbackSettings;

/// What the force depends on at one physics step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FfbInput {
    /// Car speed, m/s.
    pub speed_mps: f64,
    /// Wheel position, −1 (full left) … 1 (full right).
    pub wheel_position: f64,
    /// A kerb strike or collision happened at this step.
    pub jolt: bool,
    /// The driver is driving (not paused, not in a countdown, device there).
    pub active: bool,
}

/// The self-centring force (share of the device's maximum, positive turns
/// right) before cap and ramp: a spring toward the centre whose stiffness
/// grows linearly with speed up to the reference speed.
#[must_use]
pub fn centring_force(s: &ForceFeedbackSettings, speed_mps: f64, wheel_position: f64) -> f64 {
    let v = if speed_mps.is_finite() { speed_mps.max(0.0) } else { 0.0 };
    let x = if wheel_position.is_finite() { wheel_position.clamp(-1.0, 1.0) } else { 0.0 };
    let k = s.centring_at_rest + (s.centring - s.centring_at_rest) * (v / s.reference_speed_mps).min(1.0);
    -k * x
}

/// Force feedback state: the force sent last and any jolt in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceFeedback {
    settings: ForceFeedbackSettings,
    level: f64,
    jolt_left_s: f64,
    jolt_sign: f64,
}

impl ForceFeedback {
    /// Starts at zero force.
    #[must_use]
    pub fn new(settings: ForceFeedbackSettings) -> Self {
        Self { settings, level: 0.0, jolt_left_s: 0.0, jolt_sign: 1.0 }
    }

    /// The force sent last.
    #[must_use]
    pub fn level(&self) -> f64 {
        self.level
    }

    /// A jolt is still in progress.
    #[must_use]
    pub fn jolting(&self) -> bool {
        self.jolt_left_s > 0.0
    }

    /// Zero force now (pause, exit, panic, disconnect); returns 0.
    pub fn stop(&mut self) -> f64 {
        self.level = 0.0;
        self.jolt_left_s = 0.0;
        0.0
    }

    /// Advances `dt_s` and returns the force to send.
    pub fn update(&mut self, dt_s: f64, input: FfbInput) -> f64 {
        let s = &self.settings;
        if !input.active || !s.enabled || !dt_s.is_finite() {
            return self.stop();
        }
        let dt = dt_s.max(0.0);
        if input.jolt {
            self.jolt_left_s = s.jolt_s;
            // The front wheels kick back against the turn (right if straight).
            self.jolt_sign = if input.wheel_position > 0.0 { -1.0 } else { 1.0 };
        }
        let mut target = centring_force(s, input.speed_mps, input.wheel_position);
        if self.jolt_left_s > 0.0 {
            target += self.jolt_sign * s.jolt;
            self.jolt_left_s -= dt;
        }
        let cap = s.max_force;
        let target = target.clamp(-cap, cap);
        let step = s.ramp_per_s * dt;
        self.level = (self.level + (target - self.level).clamp(-step, step)).clamp(-cap, cap);
        self.level
    }
}

/// A constant-force effect as the kernel takes it (`struct ff_effect` in
/// `linux/input.h`): a direction and a level.
///
/// The kernel's convention: "Direction of the effect is encoded as follows:
/// 0 deg -> 0x0000 (down), 90 deg -> 0x4000 (left), 180 deg -> 0x8000 (up),
/// 270 deg -> 0xC000 (right)", and the force points along the direction
/// with strength `level`. So a push to the right is `0xC000` with a
/// positive level, a push to the left `0x4000`. Oversteer's force test
/// plays its left and right pushes exactly so.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConstantEffect {
    /// `ff_effect.direction`: [`PUSH_RIGHT`] or [`PUSH_LEFT`].
    pub direction: u16,
    /// `ff_constant_effect.level`, 0 … 32767 (never negative here).
    pub level: i16,
}

/// The kernel's direction for a force that turns the wheel to the left.
pub const PUSH_LEFT: u16 = 0x4000;
/// The kernel's direction for a force that turns the wheel to the right.
pub const PUSH_RIGHT: u16 = 0xC000;

/// The effect that plays `force` (a share of the device's maximum,
/// positive turns the wheel right; non-finite is no force). No force is
/// one effect whatever the sign it rounded from.
#[must_use]
pub fn constant_effect(force: f64) -> ConstantEffect {
    let f = if force.is_finite() { force.clamp(-1.0, 1.0) } else { 0.0 };
    let level = (f.abs() * f64::from(i16::MAX)).round() as i16;
    ConstantEffect { direction: if f < 0.0 && level > 0 { PUSH_LEFT } else { PUSH_RIGHT }, level }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_effect_pushes_the_way_the_kernel_reads_it() {
        // Right: 270° (0xC000) with a positive level; left: 90° (0x4000).
        assert_eq!(constant_effect(0.5), ConstantEffect { direction: 0xC000, level: 16384 });
        assert_eq!(constant_effect(-0.5), ConstantEffect { direction: 0x4000, level: 16384 });
        assert_eq!(constant_effect(1.0), ConstantEffect { direction: 0xC000, level: i16::MAX });
        assert_eq!(constant_effect(-3.0), ConstantEffect { direction: 0x4000, level: i16::MAX });
        for none in [0.0, -0.0, f64::NAN, f64::INFINITY] {
            assert_eq!(constant_effect(none).level, 0, "{none}");
        }
        assert_eq!(constant_effect(-1e-9), constant_effect(1e-9), "no force has one effect");
        // The centring spring with the wheel turned right pushes it left,
        // back to the centre — never toward full lock.
        let s = ForceFeedbackSettings::default();
        assert_eq!(constant_effect(centring_force(&s, 20.0, 0.5)).direction, PUSH_LEFT);
        assert_eq!(constant_effect(centring_force(&s, 20.0, -0.5)).direction, PUSH_RIGHT);
    }

    fn settings() -> ForceFeedbackSettings {
        ForceFeedbackSettings {
            max_force: 0.5,
            centring_at_rest: 0.1,
            centring: 0.8,
            reference_speed_mps: 10.0,
            jolt: 0.4,
            jolt_s: 0.1,
            ramp_per_s: 5.0,
            enabled: true,
        }
    }

    fn settle(f: &mut ForceFeedback, input: FfbInput) -> f64 {
        (0..200).map(|_| f.update(0.01, input)).last().unwrap_or(0.0)
    }

    #[test]
    fn centring_grows_with_speed_and_pulls_to_the_centre() {
        let s = settings();
        assert!((centring_force(&s, 0.0, 0.5) + 0.05).abs() < 1e-12);
        assert!((centring_force(&s, 5.0, 0.5) + 0.225).abs() < 1e-12);
        assert!((centring_force(&s, 10.0, 0.5) + 0.4).abs() < 1e-12);
        assert_eq!(centring_force(&s, 30.0, 0.5), centring_force(&s, 10.0, 0.5));
        assert!(centring_force(&s, 10.0, -0.5) > 0.0);
        assert_eq!(centring_force(&s, f64::NAN, f64::NAN), 0.0);
    }

    #[test]
    fn force_ramps_is_capped_and_stops_at_once() {
        let mut f = ForceFeedback::new(settings());
        let hard = FfbInput { speed_mps: 20.0, wheel_position: 1.0, jolt: false, active: true };
        // A ramp: 5 per second → at most 0.05 in 10 ms.
        assert!((f.update(0.01, hard) + 0.05).abs() < 1e-12);
        assert!((f.update(0.01, hard) + 0.10).abs() < 1e-12);
        // Capped at max_force although the spring asks for 0.8.
        assert!((settle(&mut f, hard) + 0.5).abs() < 1e-12);
        // Inactive (pause, disconnect, exit): zero immediately, not ramped.
        assert_eq!(f.update(0.01, FfbInput { active: false, ..hard }), 0.0);
        assert_eq!(f.level(), 0.0);
        // Disabled in the profile: always zero.
        let mut off = ForceFeedback::new(ForceFeedbackSettings { enabled: false, ..settings() });
        assert_eq!(settle(&mut off, hard), 0.0);
    }

    #[test]
    fn a_jolt_kicks_against_the_turn_and_fades() {
        let mut f = ForceFeedback::new(settings());
        let steady = FfbInput { speed_mps: 0.0, wheel_position: 0.0, jolt: false, active: true };
        assert_eq!(settle(&mut f, steady), 0.0);
        let mut peak: f64 = 0.0;
        f.update(0.01, FfbInput { jolt: true, ..steady });
        for _ in 0..30 {
            peak = peak.max(f.update(0.01, steady));
        }
        assert!(peak > 0.3 && peak <= 0.4 + 1e-12, "peak {peak}");
        assert!(settle(&mut f, steady).abs() < 1e-12, "the jolt fades");
    }
}
