//! Tait equation of state, seed eqs. (5)-(6).
//!
//! P = P0 ((rho / rho0)^gamma - 1) with gamma P0 / rho0 = c_s^2 = (10 V)^2, where V
//! is the characteristic (largest) flow speed; c_s = 10 V keeps density
//! variations near 1 %, so the fluid behaves as incompressible.

use crate::simd::powi_inline;

/// The Tait equation of state for one fluid.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tait {
    /// Reference density rho0 [kg/m^3].
    pub rho0: f64,
    /// Exponent gamma (7 for water, seed eq. 5).
    pub gamma: i32,
    /// Pressure scale P0 = rho0 c_s^2 / gamma \[Pa\] (seed eq. 6).
    pub p0: f64,
    /// Numerical speed of sound c_s [m/s].
    pub sound_speed: f64,
}

impl Tait {
    /// Builds the equation of state from the speed of sound c_s (seed eq. 6).
    pub fn new(rho0: f64, sound_speed: f64, gamma: i32) -> Self {
        Self {
            rho0,
            gamma,
            p0: rho0 * sound_speed * sound_speed / gamma as f64,
            sound_speed,
        }
    }

    /// c_s = 10 V for a characteristic speed V (seed eq. 6).
    pub fn sound_speed_for_velocity(v: f64) -> f64 {
        10.0 * v
    }

    /// V estimated as the free-fall speed sqrt(2 g H) from a drop height H.
    pub fn velocity_for_drop_height(g: f64, height: f64) -> f64 {
        (2.0 * g * height).sqrt()
    }

    /// Pressure from density, eq. (5). gamma = 7 (water) is unrolled at
    /// compile time: `powi` with a run-time exponent is a library call per
    /// particle and step. The same multiplications, so the same bits.
    #[inline(always)]
    pub fn pressure(&self, rho: f64) -> f64 {
        let ratio = rho / self.rho0;
        let power = match self.gamma {
            7 => powi_inline(ratio, 7),
            n => powi_inline(ratio, n),
        };
        self.p0 * (power - 1.0)
    }

    /// Density that gives pressure `p`: the inverse of eq. (5).
    pub fn density(&self, p: f64) -> f64 {
        self.rho0 * (p / self.p0 + 1.0).powf(1.0 / self.gamma as f64)
    }
}

/// Whether c_s may change during a run. Eq. (6) asks c_s = 10 V with V the
/// largest flow speed, which a case can only guess before the run (free fall
/// from the highest water to the lowest ground, say: far too fast on a long
/// terrain); following the flow takes V as the largest speed reached so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SoundSpeedRule {
    /// c_s stays as the case set it.
    #[default]
    Fixed,
    /// Whenever `factor` times the flow's speed V exceeds c_s, c_s is
    /// raised to `headroom` times that (so that it is raised a few times in a
    /// run, not every step); it is never lowered. The case's c_s is the floor.
    ///
    /// V is the largest fluid speed once the fastest `fastest_ignored` of
    /// the fluid particles (a fraction, 0 for none) are left out: the speed
    /// of the flow, not of the few drops a dam break flings ahead of it
    /// (README, Performance: at Malpasset up to twelve particles in 47,904
    /// at a time run faster than 30 m/s, while the 48th fastest, the 0.1 %
    /// mark, never passes 25 m/s).
    FollowFlow {
        factor: f64,
        headroom: f64,
        #[serde(default)]
        fastest_ignored: f64,
    },
}

impl SoundSpeedRule {
    /// Eq. (6)'s c_s = 10 V with V the largest speed, raised by 10 % at a time.
    pub const SEED_FOLLOW_FLOW: SoundSpeedRule = SoundSpeedRule::bulk_flow(0.0);

    /// The seed's rule with V the bulk of the flow's speed: the largest once
    /// the fastest `fastest_ignored` of the fluid are left out.
    pub const fn bulk_flow(fastest_ignored: f64) -> Self {
        SoundSpeedRule::FollowFlow {
            factor: 10.0,
            headroom: 1.1,
            fastest_ignored,
        }
    }

    /// The most of the fluid a rule may leave out of V: beyond a percent
    /// they are no longer a few drops but part of the flow.
    pub const MAX_FASTEST_IGNORED: f64 = 0.01;

    /// How many of `n` fluid particles are left out of V (the fastest).
    pub fn ignored(&self, n: usize) -> usize {
        match *self {
            SoundSpeedRule::Fixed => 0,
            SoundSpeedRule::FollowFlow {
                fastest_ignored, ..
            } => (fastest_ignored * n as f64).floor() as usize,
        }
    }

    /// The raised c_s for the flow's speed `v` (the largest speed, less the
    /// [`SoundSpeedRule::ignored`] fastest), or `None` while `c` is fast enough.
    pub fn raised(&self, c: f64, v: f64) -> Option<f64> {
        match *self {
            SoundSpeedRule::Fixed => None,
            SoundSpeedRule::FollowFlow {
                factor, headroom, ..
            } => (factor * v > c).then_some(factor * v * headroom),
        }
    }

    /// Checks the factors; the message names the first that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            SoundSpeedRule::Fixed => Ok(()),
            SoundSpeedRule::FollowFlow {
                factor,
                headroom,
                fastest_ignored,
            } => {
                if !(factor.is_finite() && factor >= 1.0) {
                    Err(format!(
                        "sound speed factor = {factor}, expected a finite value >= 1 (c_s = factor V)"
                    ))
                } else if !(headroom.is_finite() && headroom >= 1.0) {
                    Err(format!(
                        "sound speed headroom = {headroom}, expected a finite value >= 1"
                    ))
                } else if !(0.0..=Self::MAX_FASTEST_IGNORED).contains(&fastest_ignored) {
                    Err(format!(
                        "fastest particles left out of V = {fastest_ignored}, expected a fraction from 0 to {}",
                        Self::MAX_FASTEST_IGNORED
                    ))
                } else {
                    Ok(())
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_and_density_are_inverse() {
        let eos = Tait::new(1000.0, 62.6, 7);
        for p in [-1e4, 0.0, 9810.0, 2e5] {
            assert!((eos.pressure(eos.density(p)) - p).abs() < 1e-6 * (1.0 + p.abs()));
        }
        assert_eq!(eos.pressure(1000.0), 0.0);
    }

    #[test]
    fn the_unrolled_power_is_powi_bit_for_bit() {
        for gamma in [7, 1, 3] {
            let eos = Tait::new(1000.0, 33.0, gamma);
            for k in 0..2000 {
                let rho = 800.0 + 0.225 * k as f64 + 1e-3 * (k as f64).sin();
                // A run-time exponent, as the field was: a constant one
                // lets the compiler group the product differently.
                let n = std::hint::black_box(gamma);
                let powi = eos.p0 * ((rho / eos.rho0).powi(n) - 1.0);
                assert_eq!(eos.pressure(rho).to_bits(), powi.to_bits(), "{rho}^{gamma}");
            }
        }
    }

    #[test]
    fn linearised_sound_speed_matches() {
        // dP/drho at rho0 is c_s^2 (seed eq. 6).
        let eos = Tait::new(1000.0, 50.0, 7);
        let d = 1e-4;
        let dpdrho = (eos.pressure(1000.0 + d) - eos.pressure(1000.0 - d)) / (2.0 * d);
        assert!((dpdrho - 2500.0).abs() / 2500.0 < 1e-6);
    }

    #[test]
    fn following_the_flow_raises_c_only_past_ten_times_the_speed() {
        let rule = SoundSpeedRule::SEED_FOLLOW_FLOW;
        assert_eq!(rule.raised(100.0, 9.9), None);
        assert_eq!(rule.raised(100.0, 10.0), None);
        let c = rule.raised(100.0, 12.0).unwrap();
        assert!((c - 132.0).abs() < 1e-12, "{c}");
        assert_eq!(SoundSpeedRule::Fixed.raised(100.0, 1e3), None);
        assert!(rule.validate().is_ok());
        let bad = SoundSpeedRule::FollowFlow {
            factor: 10.0,
            headroom: 0.9,
            fastest_ignored: 0.0,
        };
        assert!(bad.validate().unwrap_err().contains("headroom"));
    }

    #[test]
    fn the_bulk_flow_rule_leaves_out_a_whole_number_of_the_fastest() {
        let rule = SoundSpeedRule::bulk_flow(0.001);
        assert_eq!(rule.ignored(999), 0);
        assert_eq!(rule.ignored(1000), 1);
        assert_eq!(rule.ignored(47_904), 47);
        assert_eq!(SoundSpeedRule::SEED_FOLLOW_FLOW.ignored(47_904), 0);
        assert_eq!(SoundSpeedRule::Fixed.ignored(47_904), 0);
        // It raises c_s as the seed's rule does, for the speed it is given.
        assert_eq!(
            rule.raised(100.0, 12.0),
            SoundSpeedRule::SEED_FOLLOW_FLOW.raised(100.0, 12.0)
        );
        assert!(rule.validate().is_ok());
        for wrong in [-0.001, 0.02, f64::NAN] {
            let err = SoundSpeedRule::bulk_flow(wrong).validate().unwrap_err();
            assert!(err.contains("left out of V"), "{err}");
        }
    }
}
