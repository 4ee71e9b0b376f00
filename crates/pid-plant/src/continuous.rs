//! The margins of a continuous-time model: a [`TransferFunction`] (an identified model, say) with
//! its dead time, under the continuous PID
//! `C(s) = Kp (1 + 1/(τI s) + τD s/(1 + T_f s))`.
//!
//! These are the margins a textbook, MATLAB's `margin` or python-control's `stability_margins`
//! give for the model; the margins of the loop a [`crate::ClosedLoop`] simulates (the sampled
//! plant, the discrete PID) are [`crate::FrequencyResponse::margins`]'s, which approach these as
//! `Δt → 0`. The same definitions ([`Margins`]), on the imaginary axis `s = jω`, `0 < ω < ∞`,
//! with the Nyquist count of the right half plane's poles.

use core::f64::consts::PI;

use num_complex::Complex64;

use crate::error::{PlantError, Result};
use crate::frequency::{LoopPoint, LoopSource, Margins, Refine, margins_of};
use crate::gains::Gains;
use crate::pid::DerivativeFilter;
use crate::tf::TransferFunction;

/// Grid points a decade (as the discrete grid's default).
const PER_DECADE: f64 = 400.0;

/// The grid spans the loop's time scales with this many decades to spare on each side.
const SPARE_DECADES: f64 = 3.0;

/// Grid points per period `2π/θ` of the dead time's phase, at the least.
const PER_DELAY_PERIOD: f64 = 32.0;

/// The most frequencies of a continuous grid: a model whose time scales span more decades is
/// refused.
const MAX_POINTS: usize = 200_000;

/// The continuous PID in parallel form: `Kp + Ki/s + Kd s/(1 + T_f s)`.
#[derive(Debug, Clone, Copy)]
struct Pid {
    kp: f64,
    ki: f64,
    kd: f64,
    tf: f64,
}

impl Pid {
    fn at(&self, s: Complex64) -> Complex64 {
        let mut c = Complex64::new(self.kp, 0.0);
        if self.ki != 0.0 {
            c += self.ki / s;
        }
        if self.kd != 0.0 {
            c += self.kd * s / (1.0 + self.tf * s);
        }
        c
    }
}

/// A model and a controller on a grid of the imaginary axis.
struct Continuous<'a> {
    model: &'a TransferFunction,
    pid: Pid,
    omega: Vec<f64>,
    grid: Vec<(Complex64, Complex64)>,
    /// Poles at the origin, poles in the open right half plane, poles on the axis elsewhere.
    poles: (usize, usize, bool),
    beyond: ([f64; 3], bool),
    /// The argument of `1 + L(j∞)`: 0 with a delay (the contour closes through the right half
    /// plane, where `e^{−θs} → 0`) or a loop that rolls off; that of `1 + L∞` otherwise.
    closing: f64,
}

impl Continuous<'_> {
    fn plant_at(&self, w: f64) -> Complex64 {
        let (re, im) = self.model.frequency_response(w);
        Complex64::new(re, im)
    }
}

impl LoopSource for Continuous<'_> {
    fn omega(&self) -> &[f64] {
        &self.omega
    }
    fn grid(&self, k: usize) -> (Complex64, Complex64) {
        self.grid[k]
    }
    fn exact(&self, w: f64) -> (Complex64, Complex64) {
        let c = self.pid.at(Complex64::new(0.0, w));
        (c, c * self.plant_at(w))
    }
    fn plant_dc(&self) -> Complex64 {
        Complex64::new(self.model.dc_gain().unwrap_or(f64::INFINITY), 0.0)
    }
    fn feedback(&self) -> (f64, bool, bool) {
        let p = self.pid;
        (p.kp, p.ki != 0.0, !(p.kp == 0.0 && p.ki == 0.0 && p.kd == 0.0))
    }
    fn poles(&self) -> (usize, usize) {
        (self.poles.0, self.poles.1)
    }
    fn on_boundary(&self) -> bool {
        self.poles.2
    }
    fn stable_otherwise(&self) -> bool {
        false // refused before: see `margins`
    }
    fn ends_at_nyquist(&self) -> bool {
        false
    }
    fn closing_arg(&self) -> Option<f64> {
        Some(self.closing)
    }
    fn low_extension(&self) -> Vec<f64> {
        Vec::new() // the grid starts three decades below the loop's slowest time scale
    }
    fn beyond(&self) -> ([f64; 3], bool) {
        self.beyond
    }
}

impl TransferFunction {
    /// The margins of this continuous-time model, dead time included, under the continuous PID
    /// `C(s) = Kp (1 + 1/(τI s) + τD s/(1 + T_f s))` (`T_f` from `filter`; `None`: unfiltered).
    ///
    /// The grid is log-spaced, 400 points a decade, from a thousandth of the slowest time scale
    /// of the loop (poles, zeros, dead time, `τI`, `τD`, `T_f`) to a thousand times the fastest
    /// and on to where `|L|` has rolled off below `10⁻³`, with at least 32 points a period
    /// `2π/θ` of the dead time's phase up to ten times that roll-off (and at least `100/θ`).
    /// Beyond the grid the limits count: with a delay and a loop gain that tends to a constant
    /// `ρ` (an unfiltered derivative on a plant of relative degree one) the locus circles at
    /// radius `ρ` for ever, so `Ms ≥ 1/(1 − ρ)`, and `ρ ≥ 1` is an unstable loop (infinitely
    /// many poles in the right half plane).
    ///
    /// Errors: [`PlantError::InvalidParameter`] for a loop `C P` that is improper (an unfiltered
    /// derivative on a plant with direct feedthrough) or a plant with poles on the imaginary axis
    /// other than at the origin (an undamped oscillator: use the discrete loop's margins, which
    /// decide it from the closed-loop poles); [`PlantError::TooLarge`] for time scales that span
    /// more than about 490 decades.
    ///
    /// ```
    /// use pid_plant::{DerivativeFilter, Gains, TransferFunction};
    /// // P control of a pure delay, L = Kp e^{−jωθ}: GM = 1/Kp at ω = π/θ, Ms = 1/(1 − Kp).
    /// let delay = TransferFunction::new(&[1.0], &[1.0])?.with_dead_time(2.0)?;
    /// let m = delay.margins(Gains::new(0.5, f64::INFINITY, 0.0)?, None)?;
    /// assert!(m.stable && (m.gm.unwrap() - 2.0).abs() < 1e-12 && (m.ms - 2.0).abs() < 1e-12);
    /// assert!((m.w180.unwrap() - std::f64::consts::PI / 2.0).abs() < 1e-9);
    /// let lag = TransferFunction::fopdt(1.0, 10.0, 1.0)?;
    /// let m = lag.margins(Gains::new(3.0, 8.0, 0.5)?, Some(DerivativeFilter::Ratio(10.0)))?;
    /// assert!(m.stable && m.ms > 1.0 && m.gm.unwrap() > 1.0 && m.pm.unwrap() > 0.0);
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn margins(&self, gains: Gains, filter: Option<DerivativeFilter>) -> Result<Margins> {
        Ok(margins_of(&self.continuous(gains, filter)?, Refine::ALL))
    }

    /// The loop `C(jω) P(jω)` on the grid of [`TransferFunction::margins`], for Bode and Nyquist
    /// plots.
    ///
    /// ```
    /// use pid_plant::{Gains, TransferFunction};
    /// let lag = TransferFunction::fopdt(1.0, 10.0, 1.0)?;
    /// let points = lag.loop_response(Gains::new(3.0, 8.0, 0.0)?, None)?;
    /// assert!(points.windows(2).all(|w| w[0].omega < w[1].omega));
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn loop_response(&self, gains: Gains, filter: Option<DerivativeFilter>) -> Result<Vec<LoopPoint>> {
        let src = self.continuous(gains, filter)?;
        Ok(src.omega.iter().zip(&src.grid).map(|(&omega, &(c, l))| LoopPoint { omega, l, c }).collect())
    }

    fn continuous(&self, gains: Gains, filter: Option<DerivativeFilter>) -> Result<Continuous<'_>> {
        let tf = filter.map_or(0.0, |f| f.time_constant(gains.td()));
        if !(tf.is_finite() && tf >= 0.0) {
            return Err(PlantError::InvalidParameter {
                name: "derivative filter",
                value: tf,
                expected: "a finite filter time constant ≥ 0",
            });
        }
        let pid = Pid { kp: gains.kp(), ki: gains.ki(), kd: gains.kd(), tf };
        let (num, den) = (self.numerator(), self.denominator());
        // Relative degrees: the plant's, and the controller's at high frequency (−1 for an
        // unfiltered derivative, C ~ Kd s).
        let plant_degree = den.len() as i64 - num.len() as i64;
        let (c_degree, c_lead) = if pid.kd != 0.0 && tf == 0.0 {
            (-1, pid.kd)
        } else if pid.kd != 0.0 {
            (0, pid.kp + pid.kd / tf)
        } else if pid.kp != 0.0 {
            (0, pid.kp)
        } else {
            (1, pid.ki)
        };
        let degree = plant_degree + c_degree;
        if degree < 0 && c_lead != 0.0 {
            return Err(PlantError::InvalidParameter {
                name: "derivative filter",
                value: 0.0,
                expected: "a derivative filter: without one C(s) P(s) is improper on a plant with direct feedthrough",
            });
        }
        // The poles: at the origin, in the right half plane, on the axis elsewhere.
        let (mut at_origin, mut unstable, mut on_axis) = (0usize, 0usize, false);
        let mut scales: Vec<f64> = Vec::new();
        let poles = self.poles();
        if poles.len() != self.order() {
            return Err(PlantError::Singular { context: "the model's poles" });
        }
        let scale_of = |re: f64, im: f64| re.hypot(im);
        for &(re, im) in &poles {
            let r = scale_of(re, im);
            if r <= 1e-12 * (1.0 + r) {
                at_origin += 1;
                continue;
            }
            scales.push(r);
            if re > 1e-12 * r {
                unstable += 1;
            } else if re >= -1e-12 * r {
                on_axis = true;
            }
        }
        if on_axis {
            return Err(PlantError::InvalidParameter {
                name: "model",
                value: 0.0,
                expected: "no poles on the imaginary axis but at the origin (the discrete loop's margins decide an undamped oscillator)",
            });
        }
        if num.len() > 1 {
            let zeros = TransferFunction::new(&[1.0], num)?.poles();
            scales.extend(zeros.iter().map(|&(re, im)| scale_of(re, im)).filter(|&r| r > 0.0));
        }
        let theta = self.dead_time();
        for t in [theta, gains.ti(), gains.td(), tf] {
            if t > 0.0 && t.is_finite() {
                scales.push(1.0 / t);
            }
        }
        let (slow, fast) = scales.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &r| (lo.min(r), hi.max(r)));
        let (slow, fast) = if scales.is_empty() { (1.0, 1.0) } else { (slow, fast) };
        // Where |L| ≈ |c_lead b₀/a₀| ω^{−degree} has rolled off below 10⁻³.
        let lead = (c_lead * num[0] / den[0]).abs();
        let roll_off = if degree >= 1 { (lead / 1e-3).powf(1.0 / degree as f64) } else { 0.0 };
        let spare = 10f64.powf(SPARE_DECADES);
        let (lo, hi) = (slow / spare, (fast * spare).max(10.0 * roll_off));
        let decades = (hi / lo).log10();
        let ratio = 10f64.powf(1.0 / PER_DECADE);
        let max_step = if theta > 0.0 { 2.0 * PI / (PER_DELAY_PERIOD * theta) } else { f64::INFINITY };
        // The delay's phase is resolved while the loop's gain matters: to ten times its roll-off
        // (and at least 100/θ); beyond, the ripples of a vanishing |L| move no margin, and a gain
        // that tends to a constant is counted in closed form (`beyond`).
        let linear_until = if theta > 0.0 { (10.0 * roll_off).max(100.0 / theta).min(hi) } else { 0.0 };
        let estimate = (decades * PER_DECADE + if theta > 0.0 { linear_until / max_step } else { 0.0 }).ceil();
        if !(estimate.is_finite() && estimate <= MAX_POINTS as f64) {
            return Err(PlantError::TooLarge {
                what: "continuous frequency grid points",
                value: estimate,
                max: MAX_POINTS,
            });
        }
        let mut omega = Vec::with_capacity(estimate as usize + 2);
        let mut w = lo;
        while w < hi {
            omega.push(w);
            w = if w < linear_until { (w * ratio).min(w + max_step) } else { w * ratio };
        }
        omega.push(hi);
        let mut src = Continuous {
            model: self,
            pid,
            omega: Vec::new(),
            grid: Vec::new(),
            poles: (at_origin, unstable, false),
            beyond: ([0.0; 3], false),
            closing: 0.0,
        };
        src.grid = omega.iter().map(|&w| src.exact(w)).collect();
        src.omega = omega;
        // Beyond the grid: the limits as ω → ∞.
        let c_inf = if c_degree == 0 {
            c_lead.abs()
        } else if c_degree < 0 {
            f64::INFINITY
        } else {
            0.0
        };
        src.beyond = if degree >= 1 {
            ([1.0, 0.0, c_inf], false)
        } else {
            // degree 0: L tends to the real constant c_lead b₀/a₀.
            let l_inf = c_lead * num[0] / den[0];
            if theta > 0.0 {
                let rho = l_inf.abs();
                if rho >= 1.0 {
                    ([f64::INFINITY; 3], true)
                } else {
                    ([1.0 / (1.0 - rho), rho / (1.0 - rho), c_inf / (1.0 - rho)], false)
                }
            } else {
                src.closing = if 1.0 + l_inf < 0.0 { PI } else { 0.0 };
                let f = (1.0 + l_inf).abs();
                ([1.0 / f, l_inf.abs() / f, c_inf / f], f == 0.0)
            }
        };
        Ok(src)
    }
}
