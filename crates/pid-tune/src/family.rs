//! A seeded family of plants, and the loop a bump test alone decides — for training and judging
//! tuners on many plants rather than one.
//!
//! * [`Family`] — `K e^{−θs}/((τ₁s + 1)(τ₂s + 1))` with `K` and `τ₁` log-uniform over two decades,
//!   `τ₂/τ₁` uniform in `[0, 1]`, `θ/(τ₁ + τ₂)` log-uniform in `[0.05, 2]`, and the loop's
//!   **headroom** `u_max/u_ss` (the actuator's top over the steady input the setpoint needs)
//!   log-uniform in `[2, 20]`; [`Family::sample`] draws a [`Member`] from an explicit random
//!   number generator.
//! * [`BumpScales`] — what a bump test shows without a model: the gain `K̂` (the settled change
//!   over the step) and `T̂₆₃`, the time from the step to 63 % of that change.
//! * [`LoopRule`] — the loop from those scales only, so the same rule sizes a real plant's loop:
//!   `Δt = T̂₆₃/20`, a horizon of `15 T̂₆₃`, the setpoint, and the actuator `[0, h·y_sp/K̂]` for a
//!   headroom `h`.
//!
//! ```
//! use pid_tune::family::{Family, LoopRule};
//! use rand::SeedableRng;
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
//! let member = Family::sopdt().sample(&mut rng)?;
//! let test = member.bump_test()?;                       // the member's open-loop step response
//! let lp = LoopRule::default().closed_loop(&member, &test)?;
//! assert_eq!(lp.horizon(), 300);
//! # Ok::<(), pid_tune::TuneError>(())
//! ```

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError};
use crate::identify::StepResponse;
use pid_plant::PidOptions;
use pid_plant::Saturation;
use pid_plant::TransferFunction;
use pid_plant::{ClosedLoop, Profile};
use pid_plant::{DelayRounding, DiscretePlant, Discretisation};

/// The ranges a [`Family`] draws from: `[low, high]`, each validated.
///
/// ```
/// let f = pid_tune::family::Family::sopdt();
/// assert_eq!((f.gain, f.tau1, f.tau_ratio, f.delay_ratio, f.headroom),
///            ([0.1, 10.0], [1.0, 100.0], [0.0, 1.0], [0.05, 2.0], [2.0, 20.0]));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Family {
    /// Process gain `K`, log-uniform (`0 < low ≤ high`).
    pub gain: [f64; 2],
    /// Dominant time constant `τ₁` (s), log-uniform (`0 < low ≤ high`).
    pub tau1: [f64; 2],
    /// `τ₂/τ₁`, uniform (`0 ≤ low ≤ high ≤ 1`).
    pub tau_ratio: [f64; 2],
    /// `θ/(τ₁ + τ₂)`, log-uniform (`0 < low ≤ high`).
    pub delay_ratio: [f64; 2],
    /// `u_max/u_ss`, log-uniform (`1 < low ≤ high`).
    pub headroom: [f64; 2],
}

/// One plant of a [`Family`] and its loop's headroom (validated, also when deserialised).
///
/// ```
/// let m = pid_tune::family::Member::new(2.0, 10.0, 3.0, 1.5, 5.0)?;
/// assert_eq!(m.transfer_function()?.dead_time(), 1.5);
/// assert!(pid_tune::family::Member::new(2.0, 10.0, 30.0, 1.5, 5.0).is_err()); // τ₂ > τ₁
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MemberRepr", into = "MemberRepr")]
pub struct Member {
    /// `K`.
    pub gain: f64,
    /// `τ₁` (s).
    pub tau1: f64,
    /// `τ₂` (s), `≤ τ₁`.
    pub tau2: f64,
    /// `θ` (s).
    pub theta: f64,
    /// `u_max/u_ss`.
    pub headroom: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MemberRepr {
    gain: f64,
    tau1: f64,
    tau2: f64,
    theta: f64,
    headroom: f64,
}

impl TryFrom<MemberRepr> for Member {
    type Error = TuneError;
    fn try_from(r: MemberRepr) -> Result<Self> {
        Member::new(r.gain, r.tau1, r.tau2, r.theta, r.headroom)
    }
}

impl From<Member> for MemberRepr {
    fn from(m: Member) -> Self {
        MemberRepr { gain: m.gain, tau1: m.tau1, tau2: m.tau2, theta: m.theta, headroom: m.headroom }
    }
}

impl Family {
    /// The second-order-plus-dead-time family described in the module docs.
    pub fn sopdt() -> Self {
        Self {
            gain: [0.1, 10.0],
            tau1: [1.0, 100.0],
            tau_ratio: [0.0, 1.0],
            delay_ratio: [0.05, 2.0],
            headroom: [2.0, 20.0],
        }
    }

    /// Checks every range; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let check = |name, [lo, hi]: [f64; 2], min: f64, inclusive: bool, max: f64| {
            let low_ok = if inclusive { lo >= min } else { lo > min };
            if lo.is_finite() && hi.is_finite() && low_ok && lo <= hi && hi <= max {
                Ok(())
            } else {
                Err(TuneError::InvalidParameter {
                    name,
                    value: if lo.is_finite() && low_ok && lo <= hi { hi } else { lo },
                    expected: "a finite range low <= high within the field's domain (see Family)",
                })
            }
        };
        check("family gain", self.gain, 0.0, false, f64::MAX)?;
        check("family tau1", self.tau1, 0.0, false, f64::MAX)?;
        check("family tau_ratio", self.tau_ratio, 0.0, true, 1.0)?;
        check("family delay_ratio", self.delay_ratio, 0.0, false, f64::MAX)?;
        check("family headroom", self.headroom, 1.0, false, f64::MAX)
    }

    /// Draws a member: five numbers from `rng`, in the order gain, `τ₁`, `τ₂/τ₁`, `θ/(τ₁ + τ₂)`,
    /// headroom (so a seed gives the same member on every machine).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Member> {
        self.validate()?;
        let log_uniform = |rng: &mut R, [lo, hi]: [f64; 2]| (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp();
        let gain = log_uniform(rng, self.gain);
        let tau1 = log_uniform(rng, self.tau1);
        let ratio = self.tau_ratio[0] + (self.tau_ratio[1] - self.tau_ratio[0]) * rng.random::<f64>();
        let theta = log_uniform(rng, self.delay_ratio) * tau1 * (1.0 + ratio);
        let headroom = log_uniform(rng, self.headroom);
        Member::new(gain, tau1, ratio * tau1, theta, headroom)
    }
}

impl Member {
    /// A member: `K > 0`, `τ₁ > 0`, `0 ≤ τ₂ ≤ τ₁`, `θ ≥ 0`, headroom `> 1`, all finite.
    pub fn new(gain: f64, tau1: f64, tau2: f64, theta: f64, headroom: f64) -> Result<Self> {
        let bad = |name, value, expected| Err(TuneError::InvalidParameter { name, value, expected });
        if !(gain.is_finite() && gain > 0.0) {
            return bad("member gain", gain, "finite and > 0");
        }
        if !(tau1.is_finite() && tau1 > 0.0) {
            return bad("member tau1", tau1, "finite and > 0");
        }
        if !(tau2 >= 0.0 && tau2 <= tau1) {
            return bad("member tau2", tau2, "0 <= tau2 <= tau1");
        }
        if !(theta.is_finite() && theta >= 0.0) {
            return bad("member theta", theta, "finite and >= 0");
        }
        if !(headroom.is_finite() && headroom > 1.0) {
            return bad("member headroom", headroom, "finite and > 1");
        }
        Ok(Self { gain, tau1, tau2, theta, headroom })
    }

    /// `K e^{−θs}/((τ₁s + 1)(τ₂s + 1))` (first order when `τ₂ = 0`).
    pub fn transfer_function(&self) -> Result<TransferFunction> {
        let den = if self.tau2 > 0.0 {
            vec![self.tau1 * self.tau2, self.tau1 + self.tau2, 1.0]
        } else {
            vec![self.tau1, 1.0]
        };
        Ok(TransferFunction::new(&[self.gain], &den)?.with_dead_time(self.theta)?)
    }

    /// The member's open-loop unit-step response from rest, as a bump test records it: sampled
    /// at a hundredth of its residence time `t = τ₁ + τ₂ + θ` — shortened (at most halved) so
    /// that a dead time of at least `t/100` is whole samples, a shorter one rounded to the
    /// nearest — for twenty residence times (2000–4000 samples).
    pub fn bump_test(&self) -> Result<StepResponse> {
        let t = self.tau1 + self.tau2 + self.theta;
        let mut dt = t / 100.0;
        if self.theta >= dt {
            dt = self.theta / (self.theta / dt).ceil();
        }
        let samples = (20.0 * t / dt).ceil() as usize;
        let plant = DiscretePlant::new(&self.transfer_function()?, dt, Discretisation::Zoh, DelayRounding::Nearest)?;
        StepResponse::new(dt, 1.0, plant.simulate(&vec![1.0; samples]))
    }
}

/// What a bump test shows without a model: `K̂` and `T̂₆₃`.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// use pid_tune::{family::BumpScales, identify::StepResponse};
/// // 2 e^{−3s}/(5s + 1): 63 % of the change at θ + τ = 8 s.
/// let p = DiscretePlant::new(&TransferFunction::fopdt(2.0, 5.0, 3.0)?, 0.1, Discretisation::Zoh, DelayRounding::Exact)?;
/// let s = BumpScales::of(&StepResponse::new(0.1, 0.5, p.simulate(&[0.5; 1000]))?)?;
/// assert!((s.gain - 2.0).abs() < 1e-6 && (s.t63 - 8.0).abs() < 0.01);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BumpScales {
    /// `K̂`: the settled change (the mean of the last tenth of the record) over the step.
    pub gain: f64,
    /// `T̂₆₃` (s): from the step until the change reaches 63.2 % of its settled value — the
    /// midpoint of the first and the last upward crossing of that level (one and the same for a
    /// noise-free response), each interpolated between samples.
    pub t63: f64,
}

impl BumpScales {
    /// The scales of `resp`. Errors when the response has not settled (the two halves of its
    /// last tenth differ by more than 2 % of the change: an integrating or too short test), does
    /// not rise in the step's direction (`K̂ ≤ 0`), or starts above the 63 % level.
    pub fn of(resp: &StepResponse) -> Result<Self> {
        let y = resp.y();
        let tail = y.len() / 10 + 1;
        let last = &y[y.len() - tail..];
        let settled = last.iter().sum::<f64>() / tail as f64;
        let gain = settled / resp.step();
        if !(gain.is_finite() && gain > 0.0) {
            return Err(TuneError::InvalidParameter {
                name: "bump test gain",
                value: gain,
                expected: "a response that settles in the step's direction (a direct-acting, self-regulating plant)",
            });
        }
        let half = last.len() / 2;
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let drift = (mean(&last[half..]) - mean(&last[..half.max(1)])).abs();
        if drift > 0.02 * settled.abs() {
            return Err(TuneError::InvalidParameter {
                name: "bump test drift",
                value: drift / settled.abs(),
                expected: "a settled response (its last tenth within 2 % of the change): record longer if the plant is \
                           slow; a plant that integrates or is unstable never settles, and the pretrained policy \
                           takes only plants that do",
            });
        }
        let level = 0.632 * settled;
        let above = |v: f64| (v - level) * settled.signum() >= 0.0;
        if above(y[0]) {
            return Err(TuneError::InvalidParameter {
                name: "bump test t63",
                value: y[0],
                expected: "a response that starts below 63 % of its change (the step at sample 0)",
            });
        }
        // Upward crossings of the level, interpolated: noise can add a few around the true one.
        let crossings: Vec<f64> = (1..y.len())
            .filter(|&k| above(y[k]) && !above(y[k - 1]))
            .map(|k| {
                let (a, b) = (y[k - 1], y[k]);
                ((k - 1) as f64 + ((level - a) / (b - a)).clamp(0.0, 1.0)) * resp.dt()
            })
            .collect();
        let (first, last) = (crossings.first().copied().unwrap_or(0.0), crossings.last().copied().unwrap_or(0.0));
        Ok(Self { gain, t63: 0.5 * (first + last) })
    }
}

/// The loop a bump test sizes: every number from [`BumpScales`] and the user's setpoint and
/// headroom, nothing from a model.
///
/// ```
/// let r = pid_tune::family::LoopRule::default();
/// assert_eq!((r.samples_per_t63, r.horizon_t63, r.setpoint), (20.0, 15.0, 1.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopRule {
    /// Samples per `T̂₆₃`: `Δt = T̂₆₃/samples_per_t63`.
    pub samples_per_t63: f64,
    /// The horizon in `T̂₆₃`s.
    pub horizon_t63: f64,
    /// The setpoint step from rest (output units).
    pub setpoint: f64,
}

impl Default for LoopRule {
    fn default() -> Self {
        Self { samples_per_t63: 20.0, horizon_t63: 15.0, setpoint: 1.0 }
    }
}

impl LoopRule {
    /// Checks the fields (the error names the field): finite, `samples_per_t63 ≥ 1`,
    /// `horizon_t63 > 0`, `setpoint > 0`, and at most [`pid_plant::MAX_HORIZON`] samples.
    ///
    /// ```
    /// use pid_tune::family::LoopRule;
    /// assert!(LoopRule::default().validate().is_ok());
    /// assert!(LoopRule { horizon_t63: 0.0, ..LoopRule::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value, expected| Err(TuneError::InvalidParameter { name, value, expected });
        if !(self.samples_per_t63.is_finite() && self.samples_per_t63 >= 1.0) {
            return bad("samples_per_t63", self.samples_per_t63, ">= 1");
        }
        if !(self.horizon_t63.is_finite() && self.horizon_t63 > 0.0) {
            return bad("horizon_t63", self.horizon_t63, "> 0");
        }
        if !(self.setpoint.is_finite() && self.setpoint > 0.0) {
            return bad("setpoint", self.setpoint, "> 0 (a step up from rest)");
        }
        let samples = (self.horizon_t63 * self.samples_per_t63).round();
        if samples > pid_plant::MAX_HORIZON as f64 {
            return Err(TuneError::TooLarge { what: "horizon (samples)", value: samples, max: pid_plant::MAX_HORIZON });
        }
        Ok(())
    }

    /// `(Δt, horizon in samples, actuator)` for a plant with these scales and `headroom`: the
    /// actuator is `[0, headroom · setpoint/K̂]`.
    pub fn sizes(&self, scales: &BumpScales, headroom: f64) -> Result<(f64, usize, Saturation)> {
        let bad = |name, value, expected| Err(TuneError::InvalidParameter { name, value, expected });
        self.validate()?;
        if !(headroom.is_finite() && headroom > 1.0) {
            return bad("headroom", headroom, "> 1 (the actuator must reach past the setpoint's input)");
        }
        if !(scales.gain.is_finite() && scales.gain > 0.0) {
            return bad("bump test gain", scales.gain, "finite and > 0");
        }
        let dt = scales.t63 / self.samples_per_t63;
        let samples = (self.horizon_t63 * self.samples_per_t63).round();
        if !(dt.is_finite() && dt > 0.0) {
            return bad("bump test t63", scales.t63, "> 0");
        }
        // (validate() bounded the horizon.)
        let u_max = headroom * self.setpoint / scales.gain;
        Ok((dt, (samples as usize).max(1), Saturation::new(0.0, u_max)?))
    }

    /// A family member's loop: its bump test's scales, then [`LoopRule::sizes`]; the plant
    /// discretised at that `Δt` (its dead time rounded to the nearest sample: up to `Δt/2`
    /// shorter or longer than the member's), the crate's default PID.
    pub fn closed_loop(&self, member: &Member, bump_test: &StepResponse) -> Result<ClosedLoop> {
        let scales = BumpScales::of(bump_test)?;
        let (dt, horizon, actuator) = self.sizes(&scales, member.headroom)?;
        let plant = DiscretePlant::new(&member.transfer_function()?, dt, Discretisation::Zoh, DelayRounding::Nearest)?;
        Ok(ClosedLoop::new(plant, actuator, PidOptions::default(), Profile::constant(self.setpoint)?, horizon)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_seed_gives_the_same_members_within_the_ranges() {
        let f = Family::sopdt();
        let draw = |seed| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            (0..500).map(|_| f.sample(&mut rng).unwrap()).collect::<Vec<_>>()
        };
        let (a, b) = (draw(3), draw(3));
        assert_eq!(a, b);
        assert_ne!(a, draw(4));
        for m in &a {
            assert!((0.1..=10.0).contains(&m.gain) && (1.0..=100.0).contains(&m.tau1));
            assert!(m.tau2 <= m.tau1 && m.tau2 >= 0.0 && (2.0..=20.0).contains(&m.headroom));
            let r = m.theta / (m.tau1 + m.tau2);
            assert!((0.05 * (1.0 - 1e-12)..=2.0 * (1.0 + 1e-12)).contains(&r), "{r}");
        }
        // Log-uniform: about half the gains on each side of the range's geometric middle, 1.
        let below = a.iter().filter(|m| m.gain < 1.0).count();
        assert!((200..300).contains(&below), "{below} of 500");
    }

    #[test]
    fn the_scales_of_a_sopdt_bump_test_are_its_closed_form() {
        // 1 − (τ₁e^{−t/τ₁} − τ₂e^{−t/τ₂})/(τ₁ − τ₂) = 0.632 at t − θ, solved by bisection.
        let m = Member::new(3.0, 10.0, 4.0, 2.5, 5.0).unwrap();
        let s = BumpScales::of(&m.bump_test().unwrap()).unwrap();
        let step = |t: f64| 1.0 - (10.0 * (-t / 10.0).exp() - 4.0 * (-t / 4.0).exp()) / 6.0;
        let (mut lo, mut hi) = (0.0, 100.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if step(mid) < 0.632 * step(1e4) { lo = mid } else { hi = mid }
        }
        assert!((s.gain / 3.0 - 1.0).abs() < 1e-6, "{}", s.gain);
        assert!((s.t63 - (lo + 2.5)).abs() < 0.01, "{} vs {}", s.t63, lo + 2.5);
        let lp = LoopRule::default().closed_loop(&m, &m.bump_test().unwrap()).unwrap();
        assert!((lp.dt() - s.t63 / 20.0).abs() < 1e-12);
        assert!((lp.actuator().max() - 5.0 / s.gain).abs() < 1e-12 && lp.actuator().min() == 0.0);
    }

    #[test]
    fn a_bump_test_with_one_percent_noise_gives_the_scales_within_two_percent() {
        use rand_distr::{Distribution, Normal};
        let m = Member::new(3.0, 10.0, 4.0, 2.5, 5.0).unwrap();
        let clean = m.bump_test().unwrap();
        let exact = BumpScales::of(&clean).unwrap();
        let noise = Normal::new(0.0, 0.01 * 3.0).unwrap();
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let y: Vec<f64> = clean.y().iter().map(|v| v + noise.sample(&mut rng)).collect();
            let s = BumpScales::of(&StepResponse::new(clean.dt(), 1.0, y).unwrap()).unwrap();
            assert!((s.gain / exact.gain - 1.0).abs() < 0.02, "{seed}: {}", s.gain);
            assert!((s.t63 / exact.t63 - 1.0).abs() < 0.02, "{seed}: {} vs {}", s.t63, exact.t63);
        }
    }

    #[test]
    fn bad_ranges_and_unsettled_tests_are_refused_by_name() {
        let f = Family::sopdt();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        for (bad, name) in [
            (Family { gain: [0.0, 1.0], ..f }, "family gain"),
            (Family { tau1: [5.0, 1.0], ..f }, "family tau1"),
            (Family { tau_ratio: [0.0, 1.5], ..f }, "family tau_ratio"),
            (Family { delay_ratio: [f64::NAN, 1.0], ..f }, "family delay_ratio"),
            (Family { headroom: [1.0, 3.0], ..f }, "family headroom"),
        ] {
            match bad.sample(&mut rng) {
                Err(TuneError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{bad:?}: {other:?}"),
            }
        }
        // An integrating plant never settles.
        let g = TransferFunction::new(&[1.0], &[1.0, 0.0]).unwrap();
        let p = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let resp = StepResponse::new(0.1, 1.0, p.simulate(&[1.0; 200])).unwrap();
        assert!(matches!(BumpScales::of(&resp), Err(TuneError::InvalidParameter { name: "bump test drift", .. })));
        // A reverse-acting one falls.
        let p = DiscretePlant::new(
            &TransferFunction::fopdt(-1.0, 1.0, 0.0).unwrap(),
            0.1,
            Discretisation::Zoh,
            DelayRounding::Exact,
        )
        .unwrap();
        let resp = StepResponse::new(0.1, 1.0, p.simulate(&[1.0; 200])).unwrap();
        assert!(matches!(BumpScales::of(&resp), Err(TuneError::InvalidParameter { name: "bump test gain", .. })));
        let s = BumpScales { gain: 1.0, t63: 1.0 };
        assert!(LoopRule::default().sizes(&s, 0.5).is_err());
        assert!(matches!(
            LoopRule::default().sizes(&BumpScales { gain: f64::NAN, t63: 1.0 }, 5.0),
            Err(TuneError::InvalidParameter { name: "bump test gain", .. })
        ));
        for (args, name) in [
            ((0.0, 1.0, 0.0, 0.0, 2.0), "member gain"),
            ((1.0, 1.0, -0.1, 0.0, 2.0), "member tau2"),
            ((1.0, 1.0, f64::NAN, 0.0, 2.0), "member tau2"),
            ((1.0, 1.0, 0.5, -1.0, 2.0), "member theta"),
            ((1.0, 1.0, 0.5, 1.0, 1.0), "member headroom"),
        ] {
            let (k, t1, t2, th, h) = args;
            assert!(
                matches!(Member::new(k, t1, t2, th, h), Err(TuneError::InvalidParameter { name: n, .. }) if n == name)
            );
        }
        assert!(serde_json::from_str::<Member>(r#"{"gain":1,"tau1":1,"tau2":2,"theta":0,"headroom":3}"#).is_err());
        assert!(LoopRule { setpoint: -1.0, ..LoopRule::default() }.sizes(&s, 5.0).is_err());
    }
}
