//! Relay-feedback autotuning (Åström & Hägglund, *Automatica* 20 (1984)): replace the controller
//! by a relay, let the loop settle into a limit cycle, and read the plant's **ultimate point** —
//! the gain `Ku` that would put a proportional loop on the stability limit and the period `Tu` of
//! that oscillation — from it.
//!
//! * [`UltimatePoint`] — `(Ku, Tu)` and the gain ratio `κ = 1/(K·Ku)`; [`UltimatePoint::of`]
//!   computes it exactly from a transfer function's frequency response (the phase crossover
//!   `arg G(jωu) = −π`, `Ku = 1/|G(jωu)|`, `Tu = 2π/ωu`).
//! * [`relay_test`] — the experiment through the [`Plant`] trait (a simulator or a real process)
//!   and both estimates: the **describing function**'s `Ku ≈ 4d sin(πD)/(πa)` (relay amplitude
//!   `d`, duty `D` — the fraction of a cycle at the upper level, ½ for a symmetric oscillation —
//!   and output amplitude `a`) with `Tu` the measured period, and a **refined** one — FOPDT, SOPDT and
//!   integrating models fitted to the whole recorded experiment (the relay's actual square wave,
//!   hysteresis and sampling included), and the best model's exact ultimate point.
//! * [`UltimateRule`] — Ziegler–Nichols' closed-loop rule, Tyreus–Luyben and AMIGO's
//!   frequency-response rule from `(Ku, Tu, κ)`.
//!
//! The describing function treats the plant's output as a pure sinusoid; it is biased where the
//! output is not one (a plant whose dead time dominates oscillates in a near-triangle wave), and
//! with hysteresis `ε` the loop oscillates where `arg G = −π + arcsin(ε/a)`, not at the phase
//! crossover. The refined estimate has neither bias, as far as the fitted models (FOPDT, SOPDT,
//! integrating) describe the plant around its crossover: on the benchmark batch it is within 3.1 %
//! of the exact `Ku` and 1.3 % of `Tu`.
//!
//! ```
//! use pid_plant::{DelayRounding, DiscretePlant, Discretisation, Saturation, TransferFunction};
//! use pid_tune::relay::{relay_test, RelayOptions, UltimatePoint, UltimateRule};
//! let g = TransferFunction::fopdt(1.0, 5.0, 1.0)?;
//! let mut plant = DiscretePlant::new(&g, 0.05, Discretisation::Zoh, DelayRounding::Exact)?;
//! let test = relay_test(&mut plant, Saturation::new(-1.0, 1.0)?, &RelayOptions::new(0.5, 0.0))?;
//! let exact = UltimatePoint::of(&g)?;
//! assert!((test.refined.tu() / exact.tu() - 1.0).abs() < 0.01);
//! assert!((test.refined.ku() / exact.ku() - 1.0).abs() < 0.02);
//! let gains = UltimateRule::ZieglerNichols.gains(&test.refined)?;
//! assert!((gains.kp() - 0.6 * test.refined.ku()).abs() < 1e-12);
//! # Ok::<(), pid_tune::TuneError>(())
//! ```

use core::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError};
use crate::identify::{Fit, Model, SEARCH, fit_search, fit_summary, rank_fits, shape_integrating, shape_lag};
use crate::optimum::nelder_mead;
use crate::tuning::{Fopdt, Ipdt, Sopdt};
use pid_plant::Gains;
use pid_plant::Plant;
use pid_plant::PlantError;
use pid_plant::Saturation;
use pid_plant::{ClosedLoop, DIVERGENCE_BOUND};
use pid_plant::{TransferFunction, modulus};

/// A plant's ultimate point: the ultimate gain `Ku`, the ultimate period `Tu` (s) and the gain
/// ratio `κ = 1/(K·Ku)` (`K` the static gain; `0` for an integrating plant), validated.
///
/// ```
/// use pid_plant::TransferFunction;
/// use pid_tune::relay::UltimatePoint;
/// // 1/(s + 1)³: the phase is −π at ω = √3, where |G| = 1/8.
/// let p = UltimatePoint::of(&TransferFunction::new(&[1.0], &[1.0, 3.0, 3.0, 1.0])?)?;
/// assert!((p.ku() - 8.0).abs() < 1e-12 && (p.tu() - 2.0 * std::f64::consts::PI / 3f64.sqrt()).abs() < 1e-12);
/// assert!((p.kappa() - 1.0 / 8.0).abs() < 1e-12);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "UltimateRepr", into = "UltimateRepr")]
pub struct UltimatePoint {
    ku: f64,
    tu: f64,
    kappa: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct UltimateRepr {
    ku: f64,
    tu: f64,
    kappa: f64,
}

impl TryFrom<UltimateRepr> for UltimatePoint {
    type Error = TuneError;
    fn try_from(r: UltimateRepr) -> Result<Self> {
        Self::new(r.ku, r.tu, r.kappa)
    }
}

impl From<UltimatePoint> for UltimateRepr {
    fn from(p: UltimatePoint) -> Self {
        Self { ku: p.ku, tu: p.tu, kappa: p.kappa }
    }
}

impl UltimatePoint {
    /// `Ku > 0`, `Tu > 0` (s), `κ ≥ 0`, all finite.
    pub fn new(ku: f64, tu: f64, kappa: f64) -> Result<Self> {
        let check = |name, v: f64, positive: bool| {
            if v.is_finite() && (v > 0.0 || (!positive && v == 0.0)) {
                Ok(())
            } else {
                Err(TuneError::InvalidParameter { name, value: v, expected: if positive { "> 0" } else { ">= 0" } })
            }
        };
        check("ultimate gain ku", ku, true)?;
        check("ultimate period tu", tu, true)?;
        check("gain ratio kappa", kappa, false)?;
        Ok(Self { ku, tu, kappa })
    }

    /// The exact ultimate point of `tf` from its frequency response: the smallest proportional
    /// gain that puts the loop on the stability limit, `Ku = 1/|G(jωu)|`, at the crossing of the
    /// negative real axis (continuous phase −π, −3π, …) where `|G|` is largest — the first one
    /// (phase −π) for every plant whose gain falls with frequency. The plant needs a positive static gain (or a single
    /// integrator with a positive gain) and enough phase lag: a dead time, or three more poles
    /// than zeros, or a right-half-plane zero with two more poles.
    pub fn of(tf: &TransferFunction) -> Result<Self> {
        let not = |reason| Err(TuneError::NoPhaseCrossover { reason });
        let (num, den) = (tf.numerator(), tf.denominator());
        let at_origin = den.iter().rev().take_while(|&&c| c == 0.0).count();
        if at_origin > 1 {
            return not("the plant has more than one pole at s = 0 (its phase starts at -180 degrees)");
        }
        if num.last() == Some(&0.0) {
            return not("the plant has a zero at s = 0 (no static gain to tune around)");
        }
        let low_gain = num[num.len() - 1] / den[den.len() - 1 - at_origin];
        if low_gain.is_nan() || low_gain <= 0.0 {
            return not("the rules from the ultimate point need a positive process gain (a direct-acting plant)");
        }
        let stable_part = TransferFunction::new(&[1.0], &den[..den.len() - at_origin])?;
        if stable_part.poles().iter().any(|&(re, _)| re >= 0.0) {
            return not("the plant is unstable (a pole in the closed right half-plane besides one integrator)");
        }
        // A frequency range that holds every corner and the dead time's scale.
        let mut scales: Vec<f64> = tf.poles().iter().map(|&(re, im)| modulus(re, im)).filter(|&m| m > 0.0).collect();
        if num.len() > 1 {
            let zeros = TransferFunction::new(&[1.0], num)?.poles();
            scales.extend(zeros.iter().map(|&(re, im)| modulus(re, im)).filter(|&m| m > 0.0));
        }
        if tf.dead_time() > 0.0 {
            scales.push(1.0 / tf.dead_time());
        }
        let (lo, hi) = scales.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &m| (a.min(m), b.max(m)));
        if !(lo.is_finite() && hi > 0.0) {
            return not("a static gain has no phase lag");
        }
        let (w_lo, w_hi) = (1e-4 * lo, 1e4 * hi);
        // The phase, continued from ω → 0 (where it is 0, or −π/2 with an integrator), along a
        // logarithmic grid fine enough that the rational part turns by far less than π per step.
        let start = if at_origin == 1 { -PI / 2.0 } else { 0.0 };
        let steps = 20_000usize;
        let ratio = (w_hi / w_lo).powf(1.0 / steps as f64);
        let turn = |a: (f64, f64), b: (f64, f64)| {
            // arg(b/a), in (−π, π].
            (a.0 * b.1 - a.1 * b.0).atan2(a.0 * b.0 + a.1 * b.1)
        };
        let (mut w_prev, mut g_prev) = (w_lo, tf.rational_response(w_lo));
        let mut phase_prev = start + (turn((1.0, 0.0), g_prev) - start).rem_euclid(2.0 * PI);
        // The principal phase at w_lo is within a hair of `start`; take the branch nearest it.
        if phase_prev - start > PI {
            phase_prev -= 2.0 * PI;
        }
        let theta = tf.dead_time();
        let total = |rational: f64, w: f64| rational - theta * w;
        // Every crossing of the negative real axis (phase −π, −3π, …) in the range; the loop
        // first reaches the stability limit at the one with the largest |G|.
        let mut level = -PI;
        let mut best: Option<(f64, f64)> = None;
        for _ in 0..steps {
            let w = w_prev * ratio;
            let g = tf.rational_response(w);
            if !(g.0.is_finite() && g.1.is_finite()) {
                break; // beyond the range the polynomials can be evaluated in
            }
            let phase = phase_prev + turn(g_prev, g);
            while total(phase, w) <= level {
                // Bisect on [w_prev, w], the phase continued from w_prev.
                let (g0, p0) = (g_prev, phase_prev);
                let f = |w: f64| total(p0 + turn(g0, tf.rational_response(w)), w) - level;
                let (mut a, mut b) = (w_prev, w);
                for _ in 0..200 {
                    let m = 0.5 * (a + b);
                    if m <= a || m >= b {
                        break;
                    }
                    if f(m) > 0.0 { a = m } else { b = m }
                }
                let wu = if f(a).abs() <= f(b).abs() { a } else { b };
                let (re, im) = tf.rational_response(wu);
                let ku = 1.0 / modulus(re, im);
                if best.is_none_or(|(k, _)| ku < k) {
                    best = Some((ku, wu));
                }
                level -= 2.0 * PI;
            }
            (w_prev, g_prev, phase_prev) = (w, g, phase);
        }
        let Some((ku, wu)) = best else {
            return not(
                "the phase never reaches -180 degrees (too little lag: no dead time and fewer than three net poles)",
            );
        };
        let kappa = match tf.dc_gain() {
            Some(k) => 1.0 / (k * ku),
            None => 0.0,
        };
        Self::new(ku, 2.0 * PI / wu, kappa)
    }

    /// The ultimate gain `Ku`.
    pub fn ku(&self) -> f64 {
        self.ku
    }
    /// The ultimate period `Tu` (s).
    pub fn tu(&self) -> f64 {
        self.tu
    }
    /// The gain ratio `κ = 1/(K·Ku)` (0 for an integrating plant).
    pub fn kappa(&self) -> f64 {
        self.kappa
    }
    /// The phase-crossover frequency `ωu = 2π/Tu` (rad/s).
    pub fn omega(&self) -> f64 {
        2.0 * PI / self.tu
    }
}

/// A PID rule from the ultimate point; every one returns ideal-form [`Gains`] (τI, τD in s).
///
/// | rule | `Kp` | `τI` | `τD` | source |
/// |---|---|---|---|---|
/// | Ziegler–Nichols | `0.6 Ku` | `Tu/2` | `Tu/8` | Ziegler & Nichols, *Trans. ASME* 64 (1942) |
/// | Tyreus–Luyben | `Ku/2.2` | `2.2 Tu` | `Tu/6.3` | Tyreus & Luyben, *Ind. Eng. Chem. Res.* 31 (1992) |
/// | AMIGO | `(0.3 − 0.1κ⁴) Ku` | `0.6 Tu/(1 + 2κ)` | `0.15 (1 − κ) Tu/(1 − 0.95κ)` | Åström & Hägglund, *Advanced PID Control* (2006) |
///
/// ```
/// use pid_tune::relay::{UltimatePoint, UltimateRule};
/// let p = UltimatePoint::new(4.0, 10.0, 0.0)?;
/// let g = UltimateRule::TyreusLuyben.gains(&p)?;
/// assert!((g.kp() - 4.0 / 2.2).abs() < 1e-12 && (g.ti() - 22.0).abs() < 1e-12 && (g.td() - 10.0 / 6.3).abs() < 1e-12);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum UltimateRule {
    /// Ziegler–Nichols' closed-loop (ultimate-sensitivity) rule.
    ZieglerNichols,
    /// Tyreus–Luyben: more damping than Ziegler–Nichols, for lag-dominant plants.
    TyreusLuyben,
    /// AMIGO's frequency-response rule; uses `κ` and needs `κ < 1`.
    Amigo,
}

impl UltimateRule {
    /// Every rule, in the table's order.
    pub const ALL: [UltimateRule; 3] = [UltimateRule::ZieglerNichols, UltimateRule::TyreusLuyben, UltimateRule::Amigo];

    /// `"zn_ultimate"`, `"tyreus_luyben"`, `"amigo_ultimate"`.
    pub fn name(&self) -> &'static str {
        match self {
            UltimateRule::ZieglerNichols => "zn_ultimate",
            UltimateRule::TyreusLuyben => "tyreus_luyben",
            UltimateRule::Amigo => "amigo_ultimate",
        }
    }

    /// The gains for `point`.
    pub fn gains(&self, point: &UltimatePoint) -> Result<Gains> {
        let (ku, tu, k) = (point.ku, point.tu, point.kappa);
        match self {
            UltimateRule::ZieglerNichols => Ok(Gains::new(0.6 * ku, tu / 2.0, tu / 8.0)?),
            UltimateRule::TyreusLuyben => Ok(Gains::new(ku / 2.2, 2.2 * tu, tu / 6.3)?),
            UltimateRule::Amigo if k >= 1.0 => Err(TuneError::NoPhaseCrossover {
                reason: "AMIGO's frequency-response rule needs kappa = 1/(K Ku) < 1 (a resonant plant has kappa >= 1)",
            }),
            UltimateRule::Amigo => Ok(Gains::new(
                (0.3 - 0.1 * k.powi(4)) * ku,
                0.6 * tu / (1.0 + 2.0 * k),
                0.15 * (1.0 - k) * tu / (1.0 - 0.95 * k),
            )?),
        }
    }
}

/// How [`relay_test`] runs.
///
/// The relay: `u = bias + d` while the error `e = setpoint − y` has last been above `+ε`, and
/// `u = bias − d` once it falls below `−ε` (hysteresis `ε`), clamped to the actuator's limits.
/// Like the bump test, the test starts from rest ([`Plant::reset`]), where the input is taken to
/// be 0: write a real process's adapter in deviations from its operating point.
///
/// ```
/// let o = pid_tune::relay::RelayOptions::new(0.5, 1.0);
/// assert_eq!((o.amplitude, o.setpoint, o.bias, o.hysteresis, o.cycles), (0.5, 1.0, 0.0, 0.0, 4));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelayOptions {
    /// The relay's amplitude `d > 0` (actuator units).
    pub amplitude: f64,
    /// The relay's centre (actuator units): with a setpoint away from the output at rest, the
    /// two levels `bias ± d` must straddle the input that holds the setpoint.
    pub bias: f64,
    /// The hysteresis `ε ≥ 0` (output units): set it above the measurement noise's peak (with
    /// none, noise makes the relay switch on every crossing it causes).
    pub hysteresis: f64,
    /// The output level the relay switches around.
    pub setpoint: f64,
    /// Steady cycles measured (≥ 2), after at least one cycle of transient.
    pub cycles: usize,
    /// The time limit, in samples.
    pub max_samples: usize,
}

impl RelayOptions {
    /// Amplitude `d` around `setpoint`: no bias, no hysteresis, 4 cycles, at most 100 000 samples.
    pub fn new(amplitude: f64, setpoint: f64) -> Self {
        Self { amplitude, bias: 0.0, hysteresis: 0.0, setpoint, cycles: 4, max_samples: 100_000 }
    }

    /// The default test for a loop: the relay switches around the loop's (final) setpoint between
    /// the actuator range's quarter points (centre `(u_min + u_max)/2`, `d = (u_max − u_min)/4`),
    /// with no hysteresis, 4 cycles and at most 20 horizons (at most [`pid_plant::MAX_HORIZON`]).
    ///
    /// ```
    /// let o = pid_tune::relay::RelayOptions::for_loop(&pid_plant::paper::closed_loop()?);
    /// assert_eq!((o.bias, o.amplitude, o.setpoint, o.max_samples), (40.0, 30.0, 7.5, 4000));
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    pub fn for_loop<P: Plant>(lp: &ClosedLoop<P>) -> Self {
        let a = lp.actuator();
        Self {
            amplitude: (a.max() - a.min()) / 4.0,
            bias: (a.max() + a.min()) / 2.0,
            setpoint: lp.setpoint().final_value(),
            max_samples: lp.horizon().saturating_mul(20).min(pid_plant::MAX_HORIZON),
            ..Self::new(1.0, 0.0)
        }
    }

    fn validate(&self) -> Result<()> {
        let bad = |name, value, expected| Err(TuneError::InvalidParameter { name, value, expected });
        if !(self.amplitude.is_finite() && self.amplitude > 0.0) {
            return bad("relay amplitude", self.amplitude, "finite and > 0");
        }
        if !self.bias.is_finite() {
            return bad("relay bias", self.bias, "finite");
        }
        if !(self.hysteresis.is_finite() && self.hysteresis >= 0.0) {
            return bad("relay hysteresis", self.hysteresis, "finite and >= 0");
        }
        if !self.setpoint.is_finite() {
            return bad("relay setpoint", self.setpoint, "finite");
        }
        if self.cycles < 2 {
            return bad("relay cycles", self.cycles as f64, ">= 2 steady cycles");
        }
        // Each steady cycle takes two switches of at least two samples each, and the cycles
        // before them one more at the least: fewer samples cannot show the cycles asked for.
        let least = self.cycles.saturating_add(1).saturating_mul(4);
        if self.max_samples < least {
            return bad(
                "relay max_samples",
                self.max_samples as f64,
                "at least 4 samples for each of the cycles asked and one cycle to settle (4 (cycles + 1))",
            );
        }
        if self.max_samples > pid_plant::MAX_HORIZON {
            return Err(TuneError::TooLarge {
                what: "relay max_samples",
                value: self.max_samples as f64,
                max: pid_plant::MAX_HORIZON,
            });
        }
        Ok(())
    }
}

/// A relay experiment and what it shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelayTest {
    /// The sampling interval (s).
    pub dt: f64,
    /// The options it ran with.
    pub options: RelayOptions,
    /// The relay's lower and upper levels after the actuator's clamp.
    pub levels: (f64, f64),
    /// The relay's amplitude after the actuator's clamp, `d = (u_high − u_low)/2`.
    pub amplitude: f64,
    /// The input applied at each sample (from rest).
    pub u: Vec<f64>,
    /// The output measured at each sample, one more than `u` (the last is where the test stopped).
    pub y: Vec<f64>,
    /// The samples at which the relay switched.
    pub switches: Vec<usize>,
    /// The steady cycles' (`options.cycles`) mean period (s).
    pub period: f64,
    /// Their mean output amplitude `a`, half the peak-to-peak (output units).
    pub output_amplitude: f64,
    /// The fraction of a steady cycle spent at the upper level (½: a symmetric oscillation).
    pub duty: f64,
    /// The describing function's estimate: `Ku = 4d sin(πD)/(πa)`, `Tu` = the period (`κ` from
    /// the best fitted model's gain).
    pub describing_function: UltimatePoint,
    /// FOPDT, SOPDT and integrating models fitted to the whole experiment, best first.
    pub fits: Vec<Fit>,
    /// The index in `fits` of the model `refined` comes from: the best fit that has a phase
    /// crossover (`None`: none has, and `refined` is the describing function's point).
    pub refined_fit: Option<usize>,
    /// The refined estimate: that fit's exact ultimate point.
    pub refined: UltimatePoint,
}

/// Runs a relay experiment on `plant` behind `actuator` and estimates the ultimate point.
///
/// From rest, the relay starts at its upper level (lower if the output starts above the setpoint
/// plus the hysteresis) and drives the plant until the mean period (between upward switches) and
/// output amplitude of the last `options.cycles` cycles agree within 2 % and 5 % with those of
/// the `options.cycles` before, after at least one cycle of transient. Errors:
/// [`TuneError::NoLimitCycle`] when no steady oscillation forms within `options.max_samples`
/// (the output never crosses back: the levels do not straddle the input that holds the setpoint,
/// or the hysteresis is wider than the oscillation; or a plant with too little phase lag chatters
/// at the sampling rate), [`PlantError::Diverged`] when the output leaves every bound.
///
/// The plant must be direct-acting (a positive gain: a higher input raises the output) and
/// stable or integrating. A reverse-acting plant turns the relay into positive feedback (it
/// diverges or never switches back); an open-loop unstable plant may still oscillate, but the
/// fitted models (stable or integrating) then misread it.
///
/// ```
/// use pid_plant::{Saturation, paper};
/// use pid_tune::{relay::{relay_test, RelayOptions}, TuneError};
/// let mut lp = paper::closed_loop()?;
/// let t = relay_test(lp.plant_mut(), Saturation::new(-20.0, 100.0)?, &RelayOptions::new(10.0, 0.0))?;
/// assert_eq!(t.levels, (-10.0, 10.0));
/// assert!((t.refined.tu() - 37.0).abs() < 1.0, "{}", t.refined.tu());
/// // Levels 0 ± 1 cannot hold the output at 7.5 (that needs u = 25):
/// let e = relay_test(lp.plant_mut(), Saturation::new(-20.0, 100.0)?, &RelayOptions::new(1.0, 7.5));
/// assert!(matches!(e, Err(TuneError::NoLimitCycle { .. })));
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn relay_test<P: Plant>(plant: &mut P, actuator: Saturation, options: &RelayOptions) -> Result<RelayTest> {
    options.validate()?;
    let dt = crate::error::check_dt(plant.dt())?;
    let (u_high, u_low) =
        (actuator.apply(options.bias + options.amplitude), actuator.apply(options.bias - options.amplitude));
    if u_high <= u_low {
        return Err(TuneError::InvalidParameter {
            name: "relay bias",
            value: options.bias,
            expected: "levels bias +- amplitude that stay apart inside the actuator's limits",
        });
    }
    let (r, eps) = (options.setpoint, options.hysteresis);
    plant.reset();
    let mut u = Vec::new();
    let mut y = Vec::new();
    let mut switches = Vec::new();
    let mut ups: Vec<usize> = Vec::new();
    let mut high = true;
    let mut steady = None;
    for n in 0..=options.max_samples {
        let yn = plant.output();
        if !yn.is_finite() || yn.abs() > DIVERGENCE_BOUND {
            return Err(PlantError::Diverged { sample: n, value: yn }.into());
        }
        y.push(yn);
        let e = r - yn;
        if high && e < -eps {
            high = false;
            switches.push(n);
        } else if !high && e > eps {
            high = true;
            switches.push(n);
            ups.push(n);
            if let Some(s) = steady_cycles(&ups, &y, options.cycles) {
                steady = Some(s);
                break;
            }
        }
        if n == options.max_samples {
            break;
        }
        let un = if high { u_high } else { u_low };
        u.push(un);
        plant.advance(un);
    }
    let fail = |reason| TuneError::NoLimitCycle { samples: u.len(), switches: switches.len(), reason };
    let Some((period, output_amplitude)) = steady else {
        return Err(fail(if ups.len() < 2 {
            "the output did not cross the setpoint +- hysteresis both ways in time: the levels bias +- amplitude must \
             straddle the input that holds the setpoint (raise the amplitude or move the bias), and the hysteresis \
             must be narrower than the oscillation"
        } else {
            "the oscillation did not settle within the time limit (raise max_samples, or the hysteresis if the \
             measurement is noisy)"
        }));
    };
    if period < 4.0 {
        return Err(fail(
            "the relay chatters at the sampling rate (a period under 4 samples): the plant shows too little phase \
             lag between samples; sample faster",
        ));
    }
    let d = (u_high - u_low) / 2.0;
    // The input's fundamental: a square wave of duty D has amplitude (4d/π) sin(πD).
    let window = &u[ups[ups.len() - 1 - options.cycles]..ups[ups.len() - 1]];
    let duty = window.iter().filter(|&&v| v == u_high).count() as f64 / window.len() as f64;
    // Fit on at most about 100 samples per period (the record's input changes stay exact).
    let stride = ((period / 100.0).floor() as usize).max(1);
    let record = Record::new(dt, &u, &y, stride);
    let df = (4.0 * d * (PI * duty).sin() / (PI * output_amplitude), period * dt);
    let fits = fit_record(&record, 2.0 * PI / df.1)?;
    // The best fit with a phase crossover (a fit with no dead time and too few lags has none).
    let refined_fit = fits.iter().position(|f| f.model.transfer_function().and_then(|g| UltimatePoint::of(&g)).is_ok());
    let gain = match refined_fit.map(|k| fits[k].model) {
        Some(Model::Integrating(_)) => None,
        Some(Model::Fopdt(m)) => Some(m.gain),
        Some(Model::Sopdt(m)) => Some(m.gain),
        None => None,
    };
    let kappa = |ku: f64| gain.filter(|k| *k > 0.0).map_or(0.0, |k| 1.0 / (k * ku));
    let describing_function = UltimatePoint::new(df.0, df.1, kappa(df.0))?;
    let refined = match refined_fit {
        Some(k) => UltimatePoint::of(&fits[k].model.transfer_function()?)?,
        None => describing_function,
    };
    Ok(RelayTest {
        dt,
        options: *options,
        levels: (u_low, u_high),
        amplitude: d,
        u,
        y,
        switches,
        period: period * dt,
        output_amplitude,
        duty,
        describing_function,
        fits,
        refined_fit,
        refined,
    })
}

/// The mean period (samples) and amplitude of the last `cycles` cycles between upward switches
/// `ups`, if the oscillation is steady: both within 2 % (period) and 5 % (amplitude) of the
/// `cycles` cycles before, after at least one cycle of transient. Windows, not single cycles: a
/// sampled relay's cycles need not repeat one by one (the switching instants fall on samples), only
/// on average.
fn steady_cycles(ups: &[usize], y: &[f64], cycles: usize) -> Option<(f64, f64)> {
    if ups.len() < 2 * cycles + 2 {
        return None;
    }
    let window = |end: usize| {
        let w = &ups[end - cycles..=end];
        let period = (w[cycles] - w[0]) as f64 / cycles as f64;
        let amplitude = w
            .windows(2)
            .map(|c| {
                let (lo, hi) =
                    y[c[0]..c[1]].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                (hi - lo) / 2.0
            })
            .sum::<f64>()
            / cycles as f64;
        (period, amplitude)
    };
    let (p, a) = window(ups.len() - 1);
    let (p0, a0) = window(ups.len() - 1 - cycles);
    ((p - p0).abs() <= 0.02 * p && (a - a0).abs() <= 0.05 * a && a > 0.0).then_some((p, a))
}

/// A recorded experiment from rest: the input's changes `(time, Δu)` and the output's change,
/// kept every `dt` seconds.
struct Record {
    dt: f64,
    changes: Vec<(f64, f64)>,
    y: Vec<f64>,
}

impl Record {
    /// `u[n]` held over `[nΔt, (n+1)Δt)`, the input 0 before; `y[n]` at `nΔt`, every `stride`-th
    /// sample kept.
    fn new(dt: f64, u: &[f64], y: &[f64], stride: usize) -> Self {
        let mut changes = Vec::new();
        let mut prev = 0.0;
        for (n, &v) in u.iter().enumerate() {
            if v != prev {
                changes.push((n as f64 * dt, v - prev));
                prev = v;
            }
        }
        let y0 = y[0];
        Self { dt: dt * stride as f64, changes, y: y.iter().step_by(stride).map(|v| v - y0).collect() }
    }

    fn duration(&self) -> f64 {
        self.dt * (self.y.len() - 1) as f64
    }

    /// `argmin_K Σ (y − K s)²` with `s[n] = Σ_j Δu_j shape(nΔt − t_j)`, and its residual.
    fn fit_gain(&self, shape: impl Fn(f64) -> f64, s: &mut Vec<f64>) -> (f64, f64) {
        s.clear();
        s.resize(self.y.len(), 0.0);
        for &(t, du) in &self.changes {
            let first = (t / self.dt).floor() as usize;
            for (n, v) in s.iter_mut().enumerate().skip(first) {
                *v += du * shape(n as f64 * self.dt - t);
            }
        }
        let (sy, ss) = self.y.iter().zip(s.iter()).fold((0.0, 0.0), |(a, b), (y, s)| (a + y * s, b + s * s));
        let k = if ss > 0.0 { sy / ss } else { 0.0 };
        (k, self.y.iter().zip(s.iter()).map(|(y, s)| (y - k * s).powi(2)).sum())
    }
}

/// FOPDT, SOPDT and integrating fits of a relay record, started from the describing function's
/// frequency `ωu`, ranked as [`crate::identify::identify`] ranks a bump test's.
fn fit_record(rec: &Record, wu: f64) -> Result<Vec<Fit>> {
    let t_end = rec.duration();
    let mut buf = Vec::new();
    let lo_tau = (rec.dt / 20.0).ln();
    let hi_tau = (1000.0 * t_end).ln();
    let hi_theta = 0.5 * t_end;
    let best = |f: &mut dyn FnMut(&[f64]) -> f64, starts: &[Vec<f64>], step: &[f64], lo: &[f64], hi: &[f64]| {
        let mut out: Option<(f64, Vec<f64>)> = None;
        for x0 in starts {
            let x0: Vec<f64> = x0.iter().zip(lo.iter().zip(hi)).map(|(v, (a, b))| v.clamp(*a, *b)).collect();
            let r = nelder_mead(&mut *f, &x0, step, lo, hi, SEARCH)?;
            if out.as_ref().is_none_or(|o| r.f < o.0) {
                out = Some((r.f, r.x));
            }
        }
        let (f0, x) =
            out.ok_or(TuneError::InvalidParameter { name: "fit starts", value: 0.0, expected: "at least one" })?;
        // The best start's answer searched again from fresh simplices (a search can collapse onto
        // a face of the box; see `fit_search`).
        let negligible = 1e-12 * rec.y.iter().map(|y| y * y).sum::<f64>();
        let r = fit_search(&mut *f, (&x, step), (lo, hi), |_| step.to_vec(), negligible)?;
        Ok::<_, TuneError>(if r.f < f0 { (r.f, r.x) } else { (f0, x) })
    };
    // FOPDT K e^{−θs}/(τs + 1), x = [θ, ln τ]: from the point (Ku, ωu) for a range of κ.
    let starts: Vec<Vec<f64>> = [0.05, 0.2, 0.5, 0.8]
        .iter()
        .map(|&k: &f64| {
            let wt = (1.0 / (k * k) - 1.0).sqrt();
            vec![(PI - wt.atan()) / wu, (wt / wu).ln()]
        })
        .collect();
    let step = [0.1 / wu, 0.3];
    let (f_sse, fx) = best(
        &mut |x: &[f64]| rec.fit_gain(|t| shape_lag(t - x[0], x[1].exp(), 0.0), &mut buf).1,
        &starts,
        &step,
        &[0.0, lo_tau],
        &[hi_theta, hi_tau],
    )?;
    let (theta, tau) = (fx[0], fx[1].exp());
    let gain = rec.fit_gain(|t| shape_lag(t - theta, tau, 0.0), &mut buf).0;
    let fopdt = fit_summary(&rec.y, Model::Fopdt(Fopdt { gain, tau, theta }), f_sse);
    // SOPDT, x = [θ, ln τ₁, τ₂/τ₁], from the FOPDT fit as a bump test's is: `r = 0` is the FOPDT
    // fit itself, so the SOPDT's error is never above the FOPDT's.
    let starts: Vec<Vec<f64>> = [0.0, 0.1, 0.4, 0.9]
        .iter()
        .map(|&r0: &f64| {
            let t1 = tau / (1.0 + r0 / 2.0);
            vec![(theta - r0 * t1 / 2.0).max(0.0), t1.ln(), r0]
        })
        .collect();
    let (s_sse, sx) = best(
        &mut |x: &[f64]| rec.fit_gain(|t| shape_lag(t - x[0], x[1].exp(), x[2] * x[1].exp()), &mut buf).1,
        &starts,
        &[0.05 / wu, 0.2, 0.2],
        &[0.0, lo_tau, 0.0],
        &[hi_theta, hi_tau, 1.0],
    )?;
    let (theta2, tau1, tau2) = (sx[0], sx[1].exp(), sx[2] * sx[1].exp());
    let gain2 = rec.fit_gain(|t| shape_lag(t - theta2, tau1, tau2), &mut buf).0;
    let sopdt = fit_summary(&rec.y, Model::Sopdt(Sopdt { gain: gain2, tau1, tau2, theta: theta2 }), s_sse);
    // Integrating K' e^{−θs}/(s(τs + 1)), x = [θ, ln τ]: phase −π/2 − atan(ωτ) − θω = −π.
    let starts: Vec<Vec<f64>> =
        [0.05, 0.3, 1.0].iter().map(|&c: &f64| vec![(PI / 2.0 - c.atan()) / wu, (c / wu).ln()]).collect();
    let (i_sse, ix) = best(
        &mut |x: &[f64]| rec.fit_gain(|t| shape_integrating(t - x[0], x[1].exp()), &mut buf).1,
        &starts,
        &step,
        &[0.0, lo_tau],
        &[hi_theta, hi_tau],
    )?;
    let (theta3, tau3) = (ix[0], ix[1].exp());
    let gain3 = rec.fit_gain(|t| shape_integrating(t - theta3, tau3), &mut buf).0;
    let integrating = fit_summary(&rec.y, Model::Integrating(Ipdt { gain: gain3, tau: tau3, theta: theta3 }), i_sse);
    crate::identify::identified(rank_fits(fopdt, sopdt, integrating))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pid_plant::{DelayRounding, DiscretePlant, Discretisation};

    #[test]
    fn the_ultimate_point_of_a_fopdt_plant_is_its_closed_form() {
        // K e^{−θs}/(τs + 1): atan(ωτ) + θω = π, Ku = √(1 + ω²τ²)/K.
        for &(k, tau, theta) in &[(1.0, 1.0, 1.0), (2.0, 10.0, 0.5), (0.3, 0.2, 3.0)] {
            let p = UltimatePoint::of(&TransferFunction::fopdt(k, tau, theta).unwrap()).unwrap();
            let w = p.omega();
            assert!(((w * tau).atan() + theta * w - PI).abs() < 1e-12);
            assert!((p.ku() - (1.0 + (w * tau).powi(2)).sqrt() / k).abs() < 1e-9 * p.ku());
            assert!((p.kappa() - 1.0 / (k * p.ku())).abs() < 1e-15);
        }
        // K' e^{−θs}/s: ωu = π/(2θ), Ku = ωu/K'.
        let g = TransferFunction::new(&[0.5], &[1.0, 0.0]).unwrap().with_dead_time(2.0).unwrap();
        let p = UltimatePoint::of(&g).unwrap();
        assert!((p.omega() - PI / 4.0).abs() < 1e-12 && (p.ku() - PI / 4.0 / 0.5).abs() < 1e-12);
        assert_eq!(p.kappa(), 0.0);
    }

    #[test]
    fn a_resonance_beyond_the_first_crossover_sets_the_ultimate_gain() {
        // 25 e^{−s}/((s + 1)(s² + 0.1 s + 25)): |G| at the −3π crossing (ω ≈ 5.2, on the
        // resonance) is larger than at the −π one (ω ≈ 2), so a P loop goes unstable there first.
        let den = [1.0, 1.1, 25.1, 25.0];
        let g = TransferFunction::new(&[25.0], &den).unwrap().with_dead_time(1.0).unwrap();
        let p = UltimatePoint::of(&g).unwrap();
        // Independently: every sign change of Im G(jω) with Re G < 0 on a fine grid.
        let mut best: f64 = 0.0;
        let mut prev = g.frequency_response(1e-3);
        for k in 1..2_000_000 {
            let w = 1e-3 + k as f64 * 1e-5;
            let now = g.frequency_response(w);
            if now.1.signum() != prev.1.signum() && now.0 < 0.0 {
                best = best.max(now.0.hypot(now.1));
            }
            prev = now;
        }
        assert!((p.ku() * best - 1.0).abs() < 1e-3, "{} vs {}", p.ku(), 1.0 / best);
        assert!(p.omega() > 4.0, "{}", p.omega());
        let (re, im) = g.frequency_response(p.omega());
        assert!(re < 0.0 && im.abs() < 1e-9 * re.abs());
    }

    #[test]
    fn plants_without_a_phase_crossover_are_refused_by_name() {
        for g in [
            TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap(),
            TransferFunction::new(&[1.0], &[1.0, 3.0, 1.0]).unwrap(),
            TransferFunction::new(&[-1.0], &[1.0, 1.0]).unwrap().with_dead_time(1.0).unwrap(),
            TransferFunction::new(&[1.0], &[1.0, 0.0, 0.0]).unwrap(),
            TransferFunction::new(&[1.0], &[1.0, -1.0, 1.0]).unwrap().with_dead_time(1.0).unwrap(),
        ] {
            assert!(matches!(UltimatePoint::of(&g), Err(TuneError::NoPhaseCrossover { .. })), "{g:?}");
        }
    }

    #[test]
    fn the_amigo_rule_refuses_a_resonant_gain_ratio() {
        let p = UltimatePoint::new(1.0, 1.0, 1.2).unwrap();
        assert!(matches!(UltimateRule::Amigo.gains(&p), Err(TuneError::NoPhaseCrossover { .. })));
        assert!(UltimateRule::ZieglerNichols.gains(&p).is_ok());
    }

    #[test]
    fn bad_relay_options_are_refused_by_name() {
        let g = TransferFunction::fopdt(1.0, 1.0, 1.0).unwrap();
        let mut plant = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let sat = Saturation::new(-1.0, 1.0).unwrap();
        let base = RelayOptions::new(0.5, 0.0);
        for (o, name) in [
            (RelayOptions { amplitude: 0.0, ..base }, "relay amplitude"),
            (RelayOptions { amplitude: f64::NAN, ..base }, "relay amplitude"),
            (RelayOptions { hysteresis: -1.0, ..base }, "relay hysteresis"),
            (RelayOptions { setpoint: f64::INFINITY, ..base }, "relay setpoint"),
            (RelayOptions { cycles: 1, ..base }, "relay cycles"),
            (RelayOptions { bias: 5.0, ..base }, "relay bias"),
        ] {
            match relay_test(&mut plant, sat, &o) {
                Err(TuneError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{o:?}: {other:?}"),
            }
        }
        let long = RelayOptions { max_samples: usize::MAX, ..base };
        assert!(matches!(relay_test(&mut plant, sat, &long), Err(TuneError::TooLarge { .. })));
    }

    #[test]
    fn a_plant_with_too_little_lag_chatters_and_is_refused() {
        // 1/(s + 1) sampled at 0.1 s: the only lag between samples is the sample itself.
        let g = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap();
        let mut plant = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let e = relay_test(&mut plant, Saturation::new(-1.0, 1.0).unwrap(), &RelayOptions::new(0.5, 0.0));
        assert!(matches!(e, Err(TuneError::NoLimitCycle { .. })), "{e:?}");
    }

    #[test]
    fn serde_refuses_an_invalid_ultimate_point() {
        let p = UltimatePoint::new(2.0, 3.0, 0.1).unwrap();
        let s = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<UltimatePoint>(&s).unwrap(), p);
        assert!(serde_json::from_str::<UltimatePoint>(r#"{"ku":-1,"tu":3,"kappa":0}"#).is_err());
    }
}
