//! Synthetic "humans" for Pendulum-v1, the known-answer check of the
//! arbitration: a good controller (an energy-pumping swing-up, a PD
//! controller near the top: about −125 on its own), and three bad ones —
//! the same controller with its sign flipped (about −1,700), an erratic one
//! (full torque one way or the other, a hash of the state: deterministic
//! and useless) and a passive one (no torque, ever).

/// A Pendulum controller standing in for the human.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PendulumHuman {
    /// Swing-up and balance.
    Good,
    /// The good controller's torque, negated.
    SignFlipped,
    /// Full torque, its sign a hash of the state.
    Erratic,
    /// No torque.
    Passive,
}

/// A name that is no Pendulum human.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown Pendulum human '{0}' (one of good, sign-flipped, erratic, passive)")]
pub struct UnknownPendulumHuman(pub String);

/// Every Pendulum human, good first.
pub const PENDULUM_HUMANS: [PendulumHuman; 4] =
    [PendulumHuman::Good, PendulumHuman::SignFlipped, PendulumHuman::Erratic, PendulumHuman::Passive];

impl PendulumHuman {
    /// Its name on the command line (`--human scripted:NAME`).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Good => "good",
            Self::SignFlipped => "sign-flipped",
            Self::Erratic => "erratic",
            Self::Passive => "passive",
        }
    }

    /// Parses a name.
    ///
    /// # Errors
    /// [`UnknownPendulumHuman`] when it names none; its message lists them.
    pub fn parse(name: &str) -> Result<Self, UnknownPendulumHuman> {
        PENDULUM_HUMANS.into_iter().find(|h| h.as_str() == name).ok_or_else(|| UnknownPendulumHuman(name.to_owned()))
    }

    /// The action in `[-1, 1]` (torque / 2) for an observation
    /// `[cos θ, sin θ, θ̇]`.
    #[must_use]
    pub fn action(self, obs: &[f32]) -> f32 {
        let (c, s, w) = (obs[0], obs[1], obs[2]);
        match self {
            Self::Passive => 0.0,
            Self::Erratic => {
                let h = (c * 12.9898 + s * 78.233 + w * 37.719).sin() * 43_758.545;
                if h.fract().abs() < 0.5 { 1.0 } else { -1.0 }
            }
            Self::Good | Self::SignFlipped => {
                let th = s.atan2(c);
                let u = if c > 0.85 {
                    -10.0 * th - 2.0 * w
                } else {
                    // θ̈ = 15 sin θ + 3u, so E = ½θ̇² + 15(cos θ − 1) changes as 3uθ̇: pump toward E = 0.
                    let e = 0.5 * w * w + 15.0 * (c - 1.0);
                    if w.abs() < 0.1 { 2.0 } else { -w * e }
                };
                let sign = if self == Self::Good { 1.0 } else { -1.0 };
                (sign * u / 2.0).clamp(-1.0, 1.0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, Pendulum};

    fn own_return(h: PendulumHuman) -> f64 {
        let mut env = Pendulum::new();
        (0..5u64)
            .map(|seed| {
                let mut obs = env.reset(seed);
                let mut ret = 0.0;
                loop {
                    let s = env.step(&[h.action(&obs)]);
                    ret += s.reward;
                    obs = s.obs;
                    if s.terminated || s.truncated {
                        break ret;
                    }
                }
            })
            .sum::<f64>()
            / 5.0
    }

    #[test]
    fn the_good_human_swings_up_and_the_bad_ones_do_not() {
        let good = own_return(PendulumHuman::Good);
        assert!(good > -300.0, "good: {good}");
        for h in [PendulumHuman::SignFlipped, PendulumHuman::Erratic, PendulumHuman::Passive] {
            let r = own_return(h);
            assert!(r < good - 500.0, "{}: {r} against the good human's {good}", h.as_str());
        }
        for h in PENDULUM_HUMANS {
            assert_eq!(PendulumHuman::parse(h.as_str()), Ok(h));
        }
        let names: Vec<&str> = PENDULUM_HUMANS.iter().map(|h| h.as_str()).collect();
        let e = PendulumHuman::parse("kind").unwrap_err().to_string();
        assert_eq!(e, format!("unknown Pendulum human 'kind' (one of {})", names.join(", ")));
    }
}
