//! The loop's frequency response and its robustness margins, exactly for the discrete loop that
//! [`ClosedLoop`] simulates.
//!
//! The loop transfer function is `L(z) = C(z) P(z)` at `z = e^{jωΔt}`, `0 < ω ≤ π/Δt`:
//!
//! * `P(z) = z^{−d} (C_d (zI − A_d)^{−1} B_d + D_d)`: the [`DiscretePlant`] with its whole-sample
//!   dead time `d`, as the loop drives it;
//! * `C(z) = Kp + Ki'/(1 − z^{−1}) + Kd' (1 − z^{−1})/(1 − a z^{−1})`: the [`crate::Pid`] exactly
//!   as it computes (`Ki' = Ki Δt` with the rectangle integral, `Ki` with the paper's plain sum;
//!   `a = T_f/(T_f + Δt)` the derivative filter's pole, 0 unfiltered; `Kd' = (1 − a) Kd/Δt`).
//!
//! Derivative on the measurement and on the error give the same feedback `C(z)`: they differ
//! only in how the setpoint enters, not in the loop the measurement closes. The saturation and
//! the anti-windup are not linear and not part of `L`: the margins are those of the loop inside
//! its limits.
//!
//! From `L`: the sensitivity `S = 1/(1 + L)`, the complementary sensitivity `T = L/(1 + L)`
//! (`S + T = 1`) and the noise sensitivity `C S` (how measurement noise reaches the actuator),
//! and their peaks [`Margins::ms`], [`Margins::mt`], [`Margins::mks`]; the gain margin at the
//! phase crossover, the phase margin at the gain crossover, the delay margin, and Skogestad's
//! sensitivity bandwidth (`docs/ROBUSTNESS.md` has the definitions in full).

use core::f64::consts::PI;

use faer::Mat;
use num_complex::Complex64;
use serde::Serialize;

use crate::batch::Unit;
use crate::closed_loop::ClosedLoop;
use crate::discrete::DiscretePlant;
use crate::error::{PlantError, Result};
use crate::gains::Gains;
use crate::pid::{Pid, PidOptions};
use crate::plant::Plant;

/// The frequency grid's default size: log-spaced over the five decades below the Nyquist
/// frequency `π/Δt`, 400 points a decade.
pub const DEFAULT_FREQUENCY_POINTS: usize = 2000;

/// The most points a frequency grid may have.
pub const MAX_FREQUENCY_POINTS: usize = 1 << 22;

/// Decades of the grid below the Nyquist frequency.
const DECADES: f64 = 5.0;

/// Robustness margins of a loop, from its exact frequency response.
///
/// Frequencies are in rad/s, the phase margin in degrees, the delay margin in seconds. A margin
/// that does not exist (no phase crossover: no gain margin) is `None`, serialised as `null`.
/// The peaks are over `0 < ω ≤ π/Δt`, refined beyond the grid to the peak itself (a
/// golden-section search about each local maximum of the grid at least half the largest).
///
/// ```
/// use pid_plant::{paper, Gains};
/// let lp = paper::closed_loop()?;
/// let m = lp.margins(Gains::new(2.0, 12.0, 4.0)?)?;
/// assert!(m.stable && m.ms > 1.0 && m.gm.unwrap() > 1.0 && m.pm.unwrap() > 0.0);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    /// Every closed-loop pole strictly inside the unit circle. The other numbers are computed
    /// either way; of an unstable loop they do not mean robustness.
    pub stable: bool,
    /// `Ms = max |S|`, the sensitivity peak: `1/Ms` is the shortest distance from `L` to `−1`.
    pub ms: f64,
    /// `Mt = max |T|`, the complementary sensitivity peak.
    pub mt: f64,
    /// Gain margin: `1/|L(ω180)|` at the phase crossover (`L` real and negative, `|L| < 1`)
    /// nearest to `−1`; the factor by which `Kp` can grow before the loop oscillates.
    pub gm: Option<f64>,
    /// The phase-crossover frequency of [`Margins::gm`], rad/s.
    pub w180: Option<f64>,
    /// Phase margin in degrees, `180° + arg L(ωc)` at the gain crossover `|L(ωc)| = 1` where it
    /// is smallest.
    pub pm: Option<f64>,
    /// The gain-crossover frequency of [`Margins::pm`], rad/s.
    pub wc: Option<f64>,
    /// Delay margin in seconds: the smallest extra dead time that destabilises the loop, `PM/ωc`
    /// (radians over rad/s) minimised over the gain crossovers.
    pub delay_margin: Option<f64>,
    /// `Mks = max |C S|`, the peak gain from measurement noise to the actuator (in actuator units
    /// per unit of measurement).
    pub mks: f64,
    /// Sensitivity bandwidth, rad/s: the lowest frequency at which `|S|` reaches `1/√2` from
    /// below (where feedback stops helping). `None` when `|S|` starts above it (no integral
    /// action and a low loop gain) or never reaches it.
    pub bandwidth: Option<f64>,
}

/// One frequency of a loop's response: what a Bode or Nyquist plot draws.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopPoint {
    /// Frequency, rad/s.
    pub omega: f64,
    /// `L(e^{jωΔt})`.
    #[serde(serialize_with = "complex")]
    pub l: Complex64,
    /// `C(e^{jωΔt})`.
    #[serde(serialize_with = "complex")]
    pub c: Complex64,
}

impl LoopPoint {
    /// `S = 1/(1 + L)`.
    pub fn s(&self) -> Complex64 {
        (Complex64::new(1.0, 0.0) + self.l).inv()
    }
    /// `T = L/(1 + L)`.
    pub fn t(&self) -> Complex64 {
        self.l / (Complex64::new(1.0, 0.0) + self.l)
    }
}

fn complex<S: serde::Serializer>(z: &Complex64, s: S) -> core::result::Result<S::Ok, S::Error> {
    [z.re, z.im].serialize(s)
}

/// The linear controller `C(z)` of a [`crate::Pid`]: `Kp + Ki'/(1 − z⁻¹) + Kd'(1 − z⁻¹)/(1 − a z⁻¹)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Controller {
    kp: f64,
    ki: f64,
    kd: f64,
    a: f64,
}

impl Controller {
    fn new(gains: Gains, options: &PidOptions, dt: f64) -> Self {
        let ([[kp], [ki], [kd]], [a]) = Pid::coefficients_of(&[gains], options, dt);
        Self { kp, ki, kd, a }
    }

    /// `C` at `z⁻¹ = zinv`.
    #[inline]
    fn at(&self, zinv: Complex64) -> Complex64 {
        let one = Complex64::new(1.0, 0.0);
        let diff = one - zinv;
        let mut c = Complex64::new(self.kp, 0.0);
        if self.ki != 0.0 {
            c += self.ki / diff;
        }
        if self.kd != 0.0 {
            c += self.kd * diff / (one - self.a * zinv);
        }
        c
    }

    /// `C` at a grid point, from its precomputed `z⁻¹` and `1/(1 − z⁻¹)`: one complex
    /// division (none unfiltered), where [`Controller::at`] takes two.
    #[inline(always)]
    fn at_grid(&self, zinv: Complex64, integ: Complex64) -> Complex64 {
        let one = Complex64::new(1.0, 0.0);
        let mut c = Complex64::new(self.kp, 0.0) + integ * self.ki;
        if self.kd != 0.0 {
            let diff = one - zinv;
            c += if self.a == 0.0 { diff * self.kd } else { diff * self.kd / (one - zinv * self.a) };
        }
        c
    }
}

/// Upper bounds on the peaks `Ms`, `Mt`, `Mks` (`+∞`: unbounded), for
/// [`FrequencyResponse::exceeds`].
///
/// ```
/// let b = pid_plant::PeakBounds { ms: 1.6, ..pid_plant::PeakBounds::NONE };
/// assert!(b.mt.is_infinite() && b.mks.is_infinite());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakBounds {
    /// `max |S| ≤ ms`.
    pub ms: f64,
    /// `max |T| ≤ mt`.
    pub mt: f64,
    /// `max |C S| ≤ mks`.
    pub mks: f64,
}

impl PeakBounds {
    /// No bound at all.
    pub const NONE: Self = Self { ms: f64::INFINITY, mt: f64::INFINITY, mks: f64::INFINITY };
}

/// A plant's frequency response on a log-spaced grid up to the Nyquist frequency, computed once
/// and then combined with any number of controllers (a search evaluates thousands).
///
/// ```
/// use pid_plant::{paper, FrequencyResponse, Gains, PidOptions};
/// let lp = paper::closed_loop()?;
/// let fr = FrequencyResponse::of(lp.plant(), pid_plant::DEFAULT_FREQUENCY_POINTS)?;
/// let m = fr.margins(Gains::new(2.0, 12.0, 4.0)?, &PidOptions::paper());
/// assert_eq!(m, lp.margins(Gains::new(2.0, 12.0, 4.0)?)?);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone)]
pub struct FrequencyResponse {
    plant: DiscretePlant,
    omega: Vec<f64>,
    /// `e^{−jωΔt}` at each grid frequency.
    zinv: Vec<Complex64>,
    /// `1/(1 − e^{−jωΔt})`, the integral's factor, at each grid frequency.
    integ: Vec<Complex64>,
    /// `P(e^{jωΔt})`.
    response: Vec<Complex64>,
    /// The same, split for [`FrequencyResponse::exceeds`]'s lanes.
    split: Split,
    /// Plant poles strictly outside the unit circle.
    unstable_poles: usize,
    /// Plant poles at `z = 1` (integrators).
    integrators: usize,
    /// Plant poles on the unit circle elsewhere: the grid passes through them and the
    /// closed-loop poles are computed instead of counting encirclements.
    on_circle: bool,
    /// The slowest rate `|ln z|/Δt` of the plant's poles other than at `z = 1`, rad/s (`+∞`
    /// without any).
    slowest: f64,
}

impl FrequencyResponse {
    /// The plant's response at `points` log-spaced frequencies from `10⁻⁵ π/Δt` to `π/Δt`.
    /// Errors on fewer than 16 points or more than [`MAX_FREQUENCY_POINTS`], or a plant whose
    /// poles cannot be computed.
    pub fn of(plant: &DiscretePlant, points: usize) -> Result<Self> {
        if points < 16 {
            return Err(PlantError::InvalidParameter {
                name: "frequency points",
                value: points as f64,
                expected: "at least 16",
            });
        }
        if points > MAX_FREQUENCY_POINTS {
            return Err(PlantError::TooLarge {
                what: "frequency points",
                value: points as f64,
                max: MAX_FREQUENCY_POINTS,
            });
        }
        let dt = plant.dt();
        let nyquist = PI / dt;
        let omega: Vec<f64> = (0..points)
            .map(|k| {
                if k + 1 == points {
                    nyquist
                } else {
                    nyquist * 10f64.powf(-DECADES * (1.0 - k as f64 / (points - 1) as f64))
                }
            })
            .collect();
        let zinv: Vec<Complex64> = omega.iter().map(|&w| Complex64::from_polar(1.0, -w * dt)).collect();
        let integ = zinv.iter().map(|&z| (Complex64::new(1.0, 0.0) - z).inv()).collect();
        let (mut unstable_poles, mut integrators, mut on_circle) = (0, 0, false);
        let mut slowest = f64::INFINITY;
        if plant.order() > 0 {
            let poles = plant.a_matrix().eigenvalues().map_err(|_| PlantError::Singular { context: "plant poles" })?;
            for p in poles {
                let (r, one) = (p.norm(), (p - Complex64::new(1.0, 0.0)).norm());
                if one < 1e-9 {
                    integrators += 1;
                    continue;
                }
                if r > 0.0 {
                    slowest = slowest.min(p.ln().norm() / dt);
                }
                if r > 1.0 + 1e-12 {
                    unstable_poles += 1;
                } else if r > 1.0 - 1e-12 {
                    on_circle = true;
                }
            }
        }
        let mut fr = Self {
            plant: plant.clone(),
            omega,
            zinv,
            integ,
            response: Vec::new(),
            split: Split::default(),
            unstable_poles,
            integrators,
            on_circle,
            slowest,
        };
        fr.response = fr.omega.iter().map(|&w| fr.plant_at(w)).collect();
        fr.split = Split::of(&fr.zinv, &fr.integ, &fr.response);
        Ok(fr)
    }

    /// The grid's frequencies, rad/s (ascending; the last is `π/Δt`).
    pub fn omega(&self) -> &[f64] {
        &self.omega
    }

    /// `P(e^{jωΔt})` at the grid's frequencies.
    pub fn plant_response(&self) -> &[Complex64] {
        &self.response
    }

    /// The sampling interval, seconds.
    pub fn dt(&self) -> f64 {
        self.plant.dt()
    }

    /// `P(e^{jωΔt})` at any `ω`: `z^{−d} (C (zI − A)^{−1} B + D)` by a complex LU solve.
    pub fn plant_at(&self, omega: f64) -> Complex64 {
        let p = &self.plant;
        let (n, dt) = (p.order(), p.dt());
        let z = Complex64::from_polar(1.0, omega * dt);
        let delay = Complex64::from_polar(1.0, -omega * dt * p.delay_samples() as f64);
        if n == 0 {
            return delay * p.feedthrough();
        }
        // (zI − A) x = B, on the stack for the orders of most plants.
        let zero = Complex64::new(0.0, 0.0);
        let cx: Complex64 = if n <= STACK_ORDER {
            let (mut m, mut x) = ([zero; STACK_ORDER * STACK_ORDER], [zero; STACK_ORDER]);
            solve_shifted(p.a(), p.b(), z, &mut m[..n * n], &mut x[..n]);
            (0..n).map(|i| p.c()[i] * x[i]).sum()
        } else {
            let (mut m, mut x) = (vec![zero; n * n], vec![zero; n]);
            solve_shifted(p.a(), p.b(), z, &mut m, &mut x);
            (0..n).map(|i| p.c()[i] * x[i]).sum()
        };
        delay * (cx + p.feedthrough())
    }

    /// The loop at the grid's frequencies: `L`, and `C`, for plotting (Bode, Nyquist).
    pub fn loop_response(&self, gains: Gains, options: &PidOptions) -> Vec<LoopPoint> {
        let c = Controller::new(gains, options, self.dt());
        (0..self.omega.len())
            .map(|k| {
                let ck = c.at_grid(self.zinv[k], self.integ[k]);
                LoopPoint { omega: self.omega[k], l: ck * self.response[k], c: ck }
            })
            .collect()
    }

    /// The loop at one frequency.
    pub fn loop_at(&self, gains: Gains, options: &PidOptions, omega: f64) -> LoopPoint {
        let c = Controller::new(gains, options, self.dt()).at(Complex64::from_polar(1.0, -omega * self.dt()));
        LoopPoint { omega, l: c * self.plant_at(omega), c }
    }

    /// The margins of the loop with these gains, refined beyond the grid.
    pub fn margins(&self, gains: Gains, options: &PidOptions) -> Margins {
        self.margins_with(Controller::new(gains, options, self.dt()), Refine::ALL)
    }

    /// The margins on the grid alone (peaks at grid points, crossovers interpolated between
    /// them): the fast form a search screens candidates with, within the grid's resolution
    /// (`0.6 %` in frequency with the default grid) of [`FrequencyResponse::margins`].
    pub fn grid_margins(&self, gains: Gains, options: &PidOptions) -> Margins {
        self.margins_with(Controller::new(gains, options, self.dt()), Refine::NONE)
    }

    /// A grid frequency at which the loop breaks one of `bounds` — `|S| > ms`, `|T| > mt` or
    /// `|C S| > mks` — as its index into [`FrequencyResponse::omega`], scanning from index
    /// `start` on (round the grid's end); `None` where the grid has none.
    ///
    /// A peak is a supremum over frequency, so one frequency that breaks a bound proves the
    /// bound broken: a `Some` is exact, whatever the grid. A `None` only says so for the grid
    /// (the peak between its points may be higher: [`FrequencyResponse::margins`] refines it),
    /// and says nothing of stability. This is the search's cheap reject: no square root and no
    /// division but the derivative filter's, and a caller that passes the index it last got
    /// back usually rejects its next candidate at the first frequency it looks at.
    ///
    /// ```
    /// use pid_plant::{paper, Gains, PeakBounds};
    /// let lp = paper::closed_loop()?;
    /// let fr = lp.frequency_response(2000)?;
    /// let g = Gains::new(2.0, 12.0, 4.0)?;
    /// let ms = fr.margins(g, &lp.options()).ms;
    /// let k = fr.exceeds(g, &lp.options(), PeakBounds { ms: 0.99 * ms, ..PeakBounds::NONE }, 0);
    /// assert!(fr.loop_at(g, &lp.options(), fr.omega()[k.unwrap()]).s().norm() > 0.99 * ms);
    /// assert_eq!(fr.exceeds(g, &lp.options(), PeakBounds { ms: ms, ..PeakBounds::NONE }, 0), None);
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn exceeds(&self, gains: Gains, options: &PidOptions, bounds: PeakBounds, start: usize) -> Option<usize> {
        self.exceeds_on(Unit::Machine, gains, options, bounds, start)
    }

    /// [`FrequencyResponse::exceeds`], and beyond the grid where it matters: each stretch of the
    /// grid where a bounded peak comes within [`NEAR_BOUND`] (1 %) of its bound has its local
    /// maxima looked at between their grid neighbours (refined as [`FrequencyResponse::margins`]
    /// refines them where the parabola through the grid values could reach the bound). `Some(k)`: the loop breaks a bound at grid frequency `k` or within one grid step of
    /// it; like `exceeds`' answer, it is exact. `None`: no grid frequency breaks a bound and no
    /// refined peak near one does. A peak that rises between two grid frequencies by more than
    /// 1 % above both (a resonance sharper than the grid resolves), or by more than
    /// [`PARABOLA_TRUST`] times what the parabola through the grid values says, is still
    /// missed: [`FrequencyResponse::margins`] alone decides those.
    ///
    /// The cheap test of a search that presses against a bound, where most candidates have a
    /// grid peak just under it: one grid scan (at the frequency `start` first, the one that broke
    /// a bound for the caller's last candidate), and where a local maximum comes near its bound,
    /// the parabola through it and its neighbours; only where that parabola rises to within
    /// [`PARABOLA_TRUST`] times its rise of the bound, a golden-section search off the grid.
    ///
    /// ```
    /// use pid_plant::{paper, Gains, PeakBounds};
    /// let lp = paper::closed_loop()?;
    /// let fr = lp.frequency_response(2000)?;
    /// let g = Gains::new(2.0, 12.0, 4.0)?;
    /// let ms = fr.margins(g, &lp.options()).ms;
    /// let grid_ms = fr.grid_margins(g, &lp.options()).ms;
    /// // A bound between the grid's peak and the refined one: only the refined test sees it broken.
    /// let b = PeakBounds { ms: 0.5 * (ms + grid_ms), ..PeakBounds::NONE };
    /// assert!(grid_ms < b.ms && b.ms < ms);
    /// assert_eq!(fr.exceeds(g, &lp.options(), b, 0), None);
    /// assert!(fr.exceeds_refined(g, &lp.options(), b, 0).is_some());
    /// assert_eq!(fr.exceeds_refined(g, &lp.options(), PeakBounds { ms, ..PeakBounds::NONE }, 0), None);
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn exceeds_refined(
        &self,
        gains: Gains,
        options: &PidOptions,
        bounds: PeakBounds,
        start: usize,
    ) -> Option<usize> {
        let src = Discrete { fr: self, c: Controller::new(gains, options, self.dt()) };
        let limits = [bounds.ms, bounds.mt, bounds.mks];
        let near = limits.map(|b| b / (1.0 + NEAR_BOUND));
        let (omega, n) = (&self.omega, self.omega.len());
        let none = [f64::NEG_INFINITY; 3];
        let at = |k: usize| if k < n { grid_peaks(&src, k) } else { none };
        let breaks = |v: [f64; 3]| (0..3).any(|i| v[i] > limits[i]);
        // The frequency that broke a bound for the caller's last candidate first.
        if start < n && breaks(at(start)) {
            return Some(start);
        }
        let mut pos = 0;
        while pos < n {
            // The next grid frequency where a peak comes near its bound.
            let scan = Exceeds {
                split: &self.split,
                c: src.c,
                squared: near.map(|v| v * v),
                check: [near[1].is_finite(), near[2].is_finite()],
                range: (pos, n),
            };
            let Some(first) = Unit::Machine.run(scan).flatten() else { break };
            // Its stretch, each local maximum of a near peak refined.
            let (mut prev, mut here, mut k) = (if first > 0 { at(first - 1) } else { none }, at(first), first);
            while (0..3).any(|i| here[i] > near[i]) {
                if breaks(here) {
                    return Some(k);
                }
                let next = at(k + 1);
                for i in 0..3 {
                    if here[i] > near[i] && here[i] >= prev[i] && here[i] >= next[i] {
                        let x = [omega[k.saturating_sub(1)], omega[k], omega[(k + 1).min(n - 1)]];
                        if rises_above(x, [prev[i], here[i], next[i]], limits[i], &|w| peak_at(&src, i, w)) {
                            return Some(k);
                        }
                    }
                }
                (prev, here, k) = (here, next, k + 1);
            }
            pos = k + 1;
        }
        None
    }

    /// [`FrequencyResponse::exceeds`] on a given vector unit (the tests run each).
    fn exceeds_on(&self, unit: Unit, gains: Gains, options: &PidOptions, b: PeakBounds, start: usize) -> Option<usize> {
        let n = self.omega.len();
        let start = if start < n { start } else { 0 };
        let mut scan = Exceeds {
            split: &self.split,
            c: Controller::new(gains, options, self.dt()),
            squared: [b.ms * b.ms, b.mt * b.mt, b.mks * b.mks],
            check: [b.mt.is_finite(), b.mks.is_finite()],
            range: (start, n),
        };
        // From `start` to the grid's end, then round from its beginning.
        unit.run(scan).flatten().or_else(|| {
            scan.range = (0, start);
            unit.run(scan).flatten()
        })
    }

    /// [`FrequencyResponse::margins`] with only the peaks that `bounds` bounds refined beyond the
    /// grid; the other peaks and the crossovers are the grid's, as in
    /// [`FrequencyResponse::grid_margins`]. `stable` and the bounded peaks equal those of
    /// `margins` bit for bit: what a search that checks a peak spec needs, at a fraction of the
    /// cost.
    ///
    /// ```
    /// use pid_plant::{paper, Gains, PeakBounds};
    /// let lp = paper::closed_loop()?;
    /// let fr = lp.frequency_response(2000)?;
    /// let g = Gains::new(2.0, 12.0, 4.0)?;
    /// let (full, ms_only) = (fr.margins(g, &lp.options()), fr.margins_refining(g, &lp.options(), PeakBounds { ms: 1.6, ..PeakBounds::NONE }));
    /// assert_eq!((ms_only.stable, ms_only.ms), (full.stable, full.ms));
    /// assert!(ms_only.mt <= full.mt); // the grid's peak, a lower bound of the refined one
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn margins_refining(&self, gains: Gains, options: &PidOptions, bounds: PeakBounds) -> Margins {
        let what = Refine { peaks: [bounds.ms, bounds.mt, bounds.mks].map(|b| b.is_finite()), crossings: false };
        self.margins_with(Controller::new(gains, options, self.dt()), what)
    }

    fn margins_with(&self, c: Controller, what: Refine) -> Margins {
        margins_of(&Discrete { fr: self, c }, what)
    }
}

/// A loop's response as the margins read it: on a grid of frequencies and at any frequency, with
/// what the Nyquist count needs to know of the plant. The discrete loop on the unit circle
/// ([`FrequencyResponse`]) and a continuous-time model on the imaginary axis
/// ([`crate::TransferFunction::margins`]).
pub(crate) trait LoopSource {
    /// The grid's frequencies, rad/s, ascending.
    fn omega(&self) -> &[f64];
    /// `(C, L)` at grid point `k`.
    fn grid(&self, k: usize) -> (Complex64, Complex64);
    /// `(C, L)` at any frequency.
    fn exact(&self, w: f64) -> (Complex64, Complex64);
    /// The plant's steady-state response `P` at `ω = 0` (where it has no integrator).
    fn plant_dc(&self) -> Complex64;
    /// `(Kp, Ki ≠ 0, any feedback at all)`.
    fn feedback(&self) -> (f64, bool, bool);
    /// The plant's poles at the origin of its plane (`z = 1`, `s = 0`), and strictly on the
    /// unstable side of its boundary (outside the unit circle, in the right half plane).
    fn poles(&self) -> (usize, usize);
    /// Plant poles on the boundary elsewhere: the count of encirclements is then not used, and
    /// [`LoopSource::stable_otherwise`] decides.
    fn on_boundary(&self) -> bool;
    /// Stability decided from the closed loop's poles.
    fn stable_otherwise(&self) -> bool;
    /// Whether the grid ends at the Nyquist frequency `π/Δt` (`z = −1`, itself a phase crossover
    /// when `L` is real and negative there).
    fn ends_at_nyquist(&self) -> bool;
    /// Frequencies below the grid's first, ascending, that the loop's slowest dynamics (a slow
    /// plant pole, a long integral time) need for the Nyquist count to start on its asymptote
    /// and for the peaks there; empty where the grid reaches low enough.
    fn low_extension(&self) -> Vec<f64>;
    /// The argument of `1 + L` where the contour closes beyond the grid's last frequency, if it
    /// does not end on the real axis: the winding from the last grid point on is the principal
    /// difference (`|L|` has rolled off, or keeps a constant modulus below 1, past the grid).
    fn closing_arg(&self) -> Option<f64>;
    /// The suprema of `|S|`, `|T|`, `|C S|` beyond the grid's last frequency, and whether the
    /// loop is unstable from there (a delay turning a loop gain of 1 or more at every frequency
    /// above the grid).
    fn beyond(&self) -> ([f64; 3], bool);
}

/// The discrete loop of a [`FrequencyResponse`] with one controller.
struct Discrete<'a> {
    fr: &'a FrequencyResponse,
    c: Controller,
}

impl LoopSource for Discrete<'_> {
    fn omega(&self) -> &[f64] {
        &self.fr.omega
    }
    #[inline]
    fn grid(&self, k: usize) -> (Complex64, Complex64) {
        let ck = self.c.at_grid(self.fr.zinv[k], self.fr.integ[k]);
        (ck, ck * self.fr.response[k])
    }
    fn exact(&self, w: f64) -> (Complex64, Complex64) {
        let ck = self.c.at(Complex64::from_polar(1.0, -w * self.fr.dt()));
        (ck, ck * self.fr.plant_at(w))
    }
    fn plant_dc(&self) -> Complex64 {
        self.fr.plant_at(0.0)
    }
    fn feedback(&self) -> (f64, bool, bool) {
        let c = self.c;
        (c.kp, c.ki != 0.0, !(c.kp == 0.0 && c.ki == 0.0 && c.kd == 0.0))
    }
    fn poles(&self) -> (usize, usize) {
        (self.fr.integrators, self.fr.unstable_poles)
    }
    fn on_boundary(&self) -> bool {
        self.fr.on_circle
    }
    fn stable_otherwise(&self) -> bool {
        closed_loop_stable(&self.fr.plant, &self.c)
    }
    fn ends_at_nyquist(&self) -> bool {
        true
    }
    fn closing_arg(&self) -> Option<f64> {
        None // z = −1, where L is real: the two halves of the circle meet there
    }
    fn low_extension(&self) -> Vec<f64> {
        // Two decades below the slowest of the plant's poles and the integral's corner
        // (|Ki'/(1 − z⁻¹)| = Kp near ω Ki'/(Kp Δt)), at the grid's own spacing.
        let (omega, dt) = (&self.fr.omega, self.fr.dt());
        let corner = if self.c.ki != 0.0 && self.c.kp > 0.0 { self.c.ki / (self.c.kp * dt) } else { f64::INFINITY };
        let need = 1e-2 * self.fr.slowest.min(corner);
        let (first, ratio) = (omega[0], omega[1] / omega[0]);
        if !(need < first && need > 0.0 && ratio > 1.0) {
            return Vec::new();
        }
        let count = ((first / need).ln() / ratio.ln()).ceil().min(MAX_LOW_EXTENSION as f64) as usize;
        (1..=count).rev().map(|k| first / ratio.powi(k as i32)).collect()
    }
    fn beyond(&self) -> ([f64; 3], bool) {
        ([0.0; 3], false)
    }
}

/// The margins of the loop `src` (see [`Margins`]), refining what `what` says beyond the grid.
pub(crate) fn margins_of(src: &impl LoopSource, what: Refine) -> Margins {
    let refine = what.crossings;
    let one = Complex64::new(1.0, 0.0);
    // The grid, led by the frequencies below it that the loop's slowest dynamics need.
    let low = src.low_extension();
    let ext: Vec<(Complex64, Complex64)> = low.iter().map(|&w| src.exact(w)).collect();
    let joined: Vec<f64>;
    let omega: &[f64] = if low.is_empty() {
        src.omega()
    } else {
        joined = low.iter().chain(src.omega()).copied().collect();
        &joined
    };
    let (e, n) = (low.len(), omega.len());
    let (kp, has_integral, has_feedback) = src.feedback();
    let (integrators, unstable_poles) = src.poles();
    // Poles of L at z = 1 (s = 0): the plant's integrators and the controller's integral.
    let m = integrators + usize::from(has_integral);
    let exact = |w: f64| src.exact(w);
    // |S|, |T|, |C S|: their largest grid values and their largest local maxima, to refine
    // each (a grid can rank two resonances the wrong way round).
    let (mut ms, mut mt, mut mks) = (Peak::new(), Peak::new(), Peak::new());
    let (mut prev_l, mut prev_s) = (Complex64::new(0.0, 0.0), 0.0);
    // |L| and arg(1 + L) at the grid point before.
    let (mut prev_norm, mut prev_arg) = (0.0, 0.0);
    let mut winding = 0.0;
    let mut start_angle = 0.0;
    let mut gm: Option<(f64, f64)> = None; // (|L|, ω)
    let mut pm: Option<(f64, f64, f64)> = None; // (pm degrees, ω, delay margin)
    let mut delay_margin: Option<f64> = None;
    let mut bandwidth: Option<f64> = None;
    let s_target = core::f64::consts::FRAC_1_SQRT_2;
    let mut s_started_below = false;
    for k in 0..n {
        let (ck, l) = if k < e { ext[k] } else { src.grid(k - e) };
        let f = one + l;
        let (f_norm, l_norm, arg) = (norm(f), norm(l), f.arg());
        let [s, t, cs] = peaks_of(ck, l_norm, f_norm);
        for (peak, v) in [(&mut ms, s), (&mut mt, t), (&mut mks, cs)] {
            peak.push(k, v);
        }
        if k == 0 {
            // The phase of 1 + L as ω → 0⁺ is that of K/(jω)^m for the m poles of L at z = 1
            // (K real): of the two candidates, the one within π/2 of the first grid point.
            let base = -(m as f64) * PI / 2.0;
            let near = |cand: f64| principal(arg - cand).abs();
            let cand = if near(base) <= near(base + PI) { base } else { base + PI };
            start_angle = cand;
            winding = cand + principal(arg - cand);
            s_started_below = s < s_target;
        } else {
            winding += principal(arg - prev_arg);
            let (w0, w1) = (omega[k - 1], omega[k]);
            // Phase crossover: Im L changes sign with Re L < 0.
            if (prev_l.im < 0.0) != (l.im < 0.0) || l.im == 0.0 {
                let cross = if refine {
                    bisect(w0, w1, |w| exact(w).1.im, prev_l.im)
                } else {
                    interpolate(w0, w1, prev_l.im, l.im)
                };
                let lc = if refine { exact(cross).1 } else { lerp(prev_l, l, w0, w1, cross) };
                if lc.re < 0.0 && lc.norm() < 1.0 && gm.is_none_or(|(mag, _)| lc.norm() > mag) {
                    gm = Some((lc.norm(), cross));
                }
            }
            // Gain crossover: |L| − 1 changes sign.
            let (g0, g1) = (prev_norm - 1.0, l_norm - 1.0);
            if (g0 < 0.0) != (g1 < 0.0) {
                let cross =
                    if refine { bisect(w0, w1, |w| exact(w).1.norm() - 1.0, g0) } else { interpolate(w0, w1, g0, g1) };
                let lc = if refine { exact(cross).1 } else { lerp(prev_l, l, w0, w1, cross) };
                let margin = principal(lc.arg() + PI);
                let deg = margin.to_degrees();
                let dm = margin.rem_euclid(2.0 * PI) / cross;
                if pm.is_none_or(|(p, _, _)| deg < p) {
                    pm = Some((deg, cross, dm));
                }
                delay_margin = Some(delay_margin.map_or(dm, |d: f64| d.min(dm)));
            }
            if bandwidth.is_none() && s_started_below && (prev_s < s_target) != (s < s_target) {
                bandwidth = Some(if refine {
                    bisect(w0, w1, |w| (one + exact(w).1).inv().norm() - s_target, prev_s - s_target)
                } else {
                    interpolate(w0, w1, prev_s - s_target, s - s_target)
                });
            }
        }
        (prev_l, prev_s, prev_norm, prev_arg) = (l, s, l_norm, arg);
    }
    // z = −1 (ω = π/Δt) is itself a phase crossover when L is real and negative there.
    let last = prev_l;
    if src.ends_at_nyquist() && last.re < 0.0 && last.im.abs() <= 1e-12 * last.norm() && last.norm() < 1.0 {
        let w = omega[n - 1];
        if gm.is_none_or(|(mag, _)| last.norm() > mag) {
            gm = Some((last.norm(), w));
        }
    }
    let (beyond, unstable_beyond) = src.beyond();
    let stable = if !has_feedback {
        // No feedback: L ≡ 0 hides the plant's poles from the count, and the loop is the
        // plant itself, stable only if every pole is strictly on the stable side.
        unstable_poles == 0 && integrators == 0 && !src.on_boundary()
    } else if unstable_beyond {
        false
    } else if src.on_boundary() {
        src.stable_otherwise()
    } else {
        // The Nyquist criterion on the unit circle, indented outside each pole at z = 1: the
        // winding of 1 + L equals the plant's poles outside the circle.
        let winding = src.closing_arg().map_or(winding, |a| winding + principal(a - prev_arg));
        let turns = (2.0 * (winding - start_angle) - m as f64 * PI) / (2.0 * PI);
        ms.max.is_finite() && (turns - unstable_poles as f64).abs() < 0.25
    };
    let peak = |mut p: Peak, refine: bool, f: &dyn Fn(f64) -> f64| {
        p.finish(n - 1);
        let v = p.max;
        if !refine || !v.is_finite() {
            return v;
        }
        // Each local maximum of the grid at least half its largest, refined between its
        // neighbours.
        let mut best = v;
        for &(here, k) in &p.local {
            if here >= 0.5 * v {
                let lo = omega[k.saturating_sub(1)];
                let hi = omega[(k + 1).min(n - 1)];
                best = best.max(golden_max(lo, hi, f));
            }
        }
        best
    };
    // The peaks are suprema over 0 < ω ≤ π/Δt: the limit ω → 0⁺ counts (T → 1 with integral
    // action, so Mt ≥ 1; S → 1/(1 + L(1)) without).
    let (s0, t0, cs0) = if m == 0 {
        let (ck, l) = (Complex64::new(kp, 0.0), Complex64::new(kp, 0.0) * src.plant_dc());
        ((one + l).inv().norm(), (l / (one + l)).norm(), (ck / (one + l)).norm())
    } else if integrators == 0 {
        (0.0, 1.0, src.plant_dc().inv().norm())
    } else {
        (0.0, 1.0, 0.0)
    };
    // And beyond the grid's last frequency (nothing for the discrete loop, which ends at π/Δt).
    let [s_inf, t_inf, cs_inf] = beyond;
    for (peak, v) in [(&mut ms, s0.max(s_inf)), (&mut mt, t0.max(t_inf)), (&mut mks, cs0.max(cs_inf))] {
        if v > peak.max {
            peak.max = v;
        }
    }
    let s_at = |w: f64| peak_at(src, 0, w);
    let t_at = |w: f64| peak_at(src, 1, w);
    let cs_at = |w: f64| peak_at(src, 2, w);
    Margins {
        stable,
        ms: peak(ms, what.peaks[0], &s_at),
        mt: peak(mt, what.peaks[1], &t_at),
        gm: gm.map(|(mag, _)| 1.0 / mag),
        w180: gm.map(|(_, w)| w),
        pm: pm.map(|(p, _, _)| p),
        wc: pm.map(|(_, w, _)| w),
        delay_margin,
        mks: peak(mks, what.peaks[2], &cs_at),
        bandwidth,
    }
}

/// How near its bound a grid peak comes before [`FrequencyResponse::exceeds_refined`] refines
/// it: within 1 %. A peak between two grid frequencies rises above both by about
/// `c (Δ ln ω)² / 8` relative, `c` its curvature in `ln ω`: with the default grid's 0.58 %
/// spacing, `4 · 10⁻⁶ c`, so 1 % covers resonances to a curvature of 2 500.
pub const NEAR_BOUND: f64 = 0.01;

/// Whether the curve `f`, sampled at `x` with values `y` (`y[1]` no lower than its neighbours),
/// rises above `limit` between `x[0]` and `x[2]`. The parabola through the three points says
/// how far the peak rises above them: where [`PARABOLA_TRUST`] times that stays under `limit`,
/// it does not; otherwise the golden-section search of [`FrequencyResponse::margins`] decides,
/// stopping at the first value above `limit`. A `true` is exact (a value of `f` above `limit`).
fn rises_above(x: [f64; 3], y: [f64; 3], limit: f64, f: &dyn Fn(f64) -> f64) -> bool {
    if parabola_rise(x, y).is_some_and(|rise| y[1] + PARABOLA_TRUST * rise <= limit) {
        return false;
    }
    golden_max_until(x[0], x[2], f, limit) > limit
}

/// How many times the rise of the parabola through three grid values
/// [`FrequencyResponse::exceeds_refined`] allows a peak to rise before it calls the peak under a
/// bound without refining it: a resonance is asymmetric in `ω`, and the parabola can fall short
/// of its peak by a good fraction of its rise (and by more on a resonance sharper than the grid,
/// a near-marginal loop's: a cheap test, not a proof).
pub const PARABOLA_TRUST: f64 = 8.0;

/// How far the parabola through `(x[j], y[j])` rises above `y[1]`, if it opens downwards with
/// its vertex strictly inside `(x[0], x[2])`.
fn parabola_rise(x: [f64; 3], y: [f64; 3]) -> Option<f64> {
    let (d0, d2) = (x[0] - x[1], x[2] - x[1]);
    let (r0, r2) = (y[0] - y[1], y[2] - y[1]);
    let det = d0 * d2 * (d0 - d2);
    let a = (r0 * d2 - r2 * d0) / det;
    let b = (d0 * d0 * r2 - d2 * d2 * r0) / det;
    let (xv, rise) = (x[1] - b / (2.0 * a), -b * b / (4.0 * a));
    (a < 0.0 && rise.is_finite() && xv > x[0] && xv < x[2]).then_some(rise)
}

/// `|S|`, `|T|`, `|C S|` from `C`, `|L|` and `|1 + L|`: the grid values of the peaks.
#[inline]
fn peaks_of(c: Complex64, l_norm: f64, f_norm: f64) -> [f64; 3] {
    [1.0 / f_norm, l_norm / f_norm, norm(c) / f_norm]
}

/// The peaks' curves at grid point `k` ([`peaks_of`], as [`margins_of`] reads them).
fn grid_peaks(src: &impl LoopSource, k: usize) -> [f64; 3] {
    let (c, l) = src.grid(k);
    peaks_of(c, norm(l), norm(Complex64::new(1.0, 0.0) + l))
}

/// Peak curve `which` (`|S|`, `|T|`, `|C S|`) off the grid, at `ω = w`: what refines a peak.
fn peak_at(src: &impl LoopSource, which: usize, w: f64) -> f64 {
    let one = Complex64::new(1.0, 0.0);
    let (c, l) = src.exact(w);
    match which {
        0 => (one + l).inv().norm(),
        1 => (l / (one + l)).norm(),
        _ => (c / (one + l)).norm(),
    }
}

/// What [`margins_of`] refines beyond the grid: the peaks `Ms`, `Mt`, `Mks`,
/// and the crossings (gain and phase crossovers, the bandwidth).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Refine {
    peaks: [bool; 3],
    crossings: bool,
}

impl Refine {
    pub(crate) const ALL: Self = Self { peaks: [true; 3], crossings: true };
    pub(crate) const NONE: Self = Self { peaks: [false; 3], crossings: false };
}

/// The local maxima of a curve sampled on the grid that are refined beyond it: its largest few.
const LOCAL_PEAKS: usize = 8;

/// A curve's largest grid value and its [`LOCAL_PEAKS`] largest local maxima (a point no lower
/// than its neighbours), tracked one grid point at a time without allocating.
#[derive(Debug, Clone, Copy)]
struct Peak {
    /// The largest value (NaN once a NaN is seen).
    max: f64,
    /// `(value, grid index)`; unused slots hold `−∞`.
    local: [(f64, usize); LOCAL_PEAKS],
    /// The two values before the current point.
    prev: [f64; 2],
}

impl Peak {
    fn new() -> Self {
        Self { max: 0.0, local: [(f64::NEG_INFINITY, 0); LOCAL_PEAKS], prev: [f64::NEG_INFINITY; 2] }
    }

    /// The value at grid point `k` (called for `k = 0, 1, …` in order).
    fn push(&mut self, k: usize, v: f64) {
        if v > self.max || v.is_nan() {
            self.max = v;
        }
        if k >= 1 && self.prev[1] >= self.prev[0] && self.prev[1] >= v {
            self.keep(self.prev[1], k - 1);
        }
        self.prev = [self.prev[1], v];
    }

    /// After the last grid point, `last`: it is a local maximum if no lower than the one before.
    fn finish(&mut self, last: usize) {
        if self.prev[1] >= self.prev[0] {
            self.keep(self.prev[1], last);
        }
    }

    fn keep(&mut self, v: f64, k: usize) {
        let smallest = (0..LOCAL_PEAKS).min_by(|&a, &b| self.local[a].0.total_cmp(&self.local[b].0)).unwrap_or(0);
        if v > self.local[smallest].0 {
            self.local[smallest] = (v, k);
        }
    }
}

/// The grid's `z⁻¹`, `1/(1 − z⁻¹)` and `P`, each split into real and imaginary parts: the layout
/// [`FrequencyResponse::exceeds`] loads its lanes from.
#[derive(Debug, Clone, Default)]
struct Split {
    zr: Vec<f64>,
    zi: Vec<f64>,
    ir: Vec<f64>,
    ii: Vec<f64>,
    pr: Vec<f64>,
    pi: Vec<f64>,
}

impl Split {
    fn of(zinv: &[Complex64], integ: &[Complex64], response: &[Complex64]) -> Self {
        let re = |v: &[Complex64]| v.iter().map(|z| z.re).collect();
        let im = |v: &[Complex64]| v.iter().map(|z| z.im).collect();
        Self { zr: re(zinv), zi: im(zinv), ir: re(integ), ii: im(integ), pr: re(response), pi: im(response) }
    }
}

/// One scan of [`FrequencyResponse::exceeds`] over the grid indices `range`, as many frequencies
/// at once as the vector unit has lanes: the first index in the range where a bound breaks.
/// Each lane performs the operations of [`Controller::at_grid`] and of the complex products in
/// their order, with no fused multiply–add, so every unit finds the same index.
#[derive(Clone, Copy)]
struct Exceeds<'a> {
    split: &'a Split,
    c: Controller,
    /// `ms²`, `mt²`, `mks²`.
    squared: [f64; 3],
    /// Whether `Mt` and `Mks` are bounded.
    check: [bool; 2],
    range: (usize, usize),
}

impl Exceeds<'_> {
    /// The first lane of one register of grid frequencies that breaks a bound (the unit's lane
    /// count if none does).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn first_break<S: pulp::Simd>(
        &self,
        s: S,
        zr: S::f64s,
        zi: S::f64s,
        ir: S::f64s,
        ii: S::f64s,
        pr: S::f64s,
        pi: S::f64s,
    ) -> usize {
        let Controller { kp, ki, kd, a } = self.c;
        let [ms2, mt2, mks2] = self.squared.map(|v| s.splat_f64s(v));
        let (one, kp, ki, kd, a) =
            (s.splat_f64s(1.0), s.splat_f64s(kp), s.splat_f64s(ki), s.splat_f64s(kd), s.splat_f64s(a));
        // C = Kp + Ki/(1 − z⁻¹) + Kd (1 − z⁻¹)/(1 − a z⁻¹).
        let (mut cr, mut ci) = (s.add_f64s(kp, s.mul_f64s(ir, ki)), s.mul_f64s(ii, ki));
        if self.c.kd != 0.0 {
            let (dr, di) = (s.sub_f64s(one, zr), s.neg_f64s(zi));
            let (nr, ni) = (s.mul_f64s(dr, kd), s.mul_f64s(di, kd));
            if self.c.a != 0.0 {
                let (er, ei) = (s.sub_f64s(one, s.mul_f64s(zr, a)), s.neg_f64s(s.mul_f64s(zi, a)));
                let e2 = s.add_f64s(s.mul_f64s(er, er), s.mul_f64s(ei, ei));
                let qr = s.div_f64s(s.add_f64s(s.mul_f64s(nr, er), s.mul_f64s(ni, ei)), e2);
                let qi = s.div_f64s(s.sub_f64s(s.mul_f64s(ni, er), s.mul_f64s(nr, ei)), e2);
                (cr, ci) = (s.add_f64s(cr, qr), s.add_f64s(ci, qi));
            } else {
                (cr, ci) = (s.add_f64s(cr, nr), s.add_f64s(ci, ni));
            }
        }
        // L = C P, |1 + L|², and the bounds as in `exceeds` (a NaN breaks none).
        let lr = s.sub_f64s(s.mul_f64s(cr, pr), s.mul_f64s(ci, pi));
        let li = s.add_f64s(s.mul_f64s(cr, pi), s.mul_f64s(ci, pr));
        let fr = s.add_f64s(one, lr);
        let f2 = s.add_f64s(s.mul_f64s(fr, fr), s.mul_f64s(li, li));
        let mut broken = s.less_than_f64s(s.mul_f64s(f2, ms2), one);
        if self.check[0] {
            let l2 = s.add_f64s(s.mul_f64s(lr, lr), s.mul_f64s(li, li));
            broken = s.or_m64s(broken, s.greater_than_f64s(l2, s.mul_f64s(mt2, f2)));
        }
        if self.check[1] {
            let c2 = s.add_f64s(s.mul_f64s(cr, cr), s.mul_f64s(ci, ci));
            broken = s.or_m64s(broken, s.greater_than_f64s(c2, s.mul_f64s(mks2, f2)));
        }
        // The first lane set, read from memory: lane 0 first whatever the unit (pulp's
        // `first_true_m64s` counts from the other end of AVX-512's bit masks).
        let flags = s.select_f64s(broken, one, s.splat_f64s(0.0));
        let lanes: &[f64] = pulp::bytemuck::cast_slice(core::slice::from_ref(&flags));
        lanes.iter().position(|&f| f != 0.0).unwrap_or(lanes.len())
    }
}

impl pulp::WithSimd for Exceeds<'_> {
    type Output = Option<usize>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, s: S) -> Option<usize> {
        let (lo, hi) = self.range;
        let g = self.split;
        let lanes = core::mem::size_of::<S::f64s>() / core::mem::size_of::<f64>();
        let [zr, zi, ir, ii, pr, pi] = [&g.zr, &g.zi, &g.ir, &g.ii, &g.pr, &g.pi].map(|v| S::as_simd_f64s(&v[lo..hi]));
        for k in 0..zr.0.len() {
            let lane = self.first_break(s, zr.0[k], zi.0[k], ir.0[k], ii.0[k], pr.0[k], pi.0[k]);
            if lane < lanes {
                return Some(lo + k * lanes + lane);
            }
        }
        let tail = zr.1.len();
        if tail > 0 {
            let [zr, zi, ir, ii, pr, pi] = [zr, zi, ir, ii, pr, pi].map(|v| s.partial_load_f64s(v.1));
            let lane = self.first_break(s, zr, zi, ir, ii, pr, pi);
            if lane < tail {
                return Some(hi - tail + lane);
            }
        }
        None
    }
}

/// The most frequencies [`LoopSource::low_extension`] adds below a discrete grid (ten decades at
/// the default spacing).
const MAX_LOW_EXTENSION: usize = 4000;

/// `C (I − A)⁻¹ B + D` of a sampled plant: its steady-state gain (`NaN` or `∞` if it has a pole
/// at `z = 1`).
pub(crate) fn steady_state_gain(p: &DiscretePlant) -> f64 {
    let n = p.order();
    let zero = Complex64::new(0.0, 0.0);
    let (mut m, mut x) = (vec![zero; n * n], vec![zero; n]);
    solve_shifted(p.a(), p.b(), Complex64::new(1.0, 0.0), &mut m, &mut x);
    (0..n).map(|i| p.c()[i] * x[i].re).sum::<f64>() + p.feedthrough()
}

/// The plant orders whose [`FrequencyResponse::plant_at`] solve runs on the stack.
const STACK_ORDER: usize = 8;

/// `x = (zI − A)⁻¹ b` for the `n × n` row-major `a` (`n = x.len()`), by Gaussian elimination with
/// partial pivoting in `m` (`n²` long, overwritten).
fn solve_shifted(a: &[f64], b: &[f64], z: Complex64, m: &mut [Complex64], x: &mut [Complex64]) {
    let n = x.len();
    for (k, v) in m.iter_mut().enumerate() {
        *v = if k / n == k % n { z } else { Complex64::new(0.0, 0.0) } - a[k];
    }
    for (xi, &bi) in x.iter_mut().zip(b) {
        *xi = Complex64::new(bi, 0.0);
    }
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| m[i * n + col].norm().total_cmp(&m[j * n + col].norm())).unwrap_or(col);
        if piv != col {
            for k in 0..n {
                m.swap(col * n + k, piv * n + k);
            }
            x.swap(col, piv);
        }
        let d = m[col * n + col];
        for row in col + 1..n {
            let f = m[row * n + col] / d;
            if f != Complex64::new(0.0, 0.0) {
                for k in col..n {
                    let v = m[col * n + k];
                    m[row * n + k] -= f * v;
                }
                let v = x[col];
                x[row] -= f * v;
            }
        }
    }
    for col in (0..n).rev() {
        let mut s = x[col];
        for k in col + 1..n {
            s -= m[col * n + k] * x[k];
        }
        x[col] = s / m[col * n + col];
    }
}

/// `|z|`: `√(re² + im²)`, or `hypot` where the squares overflow or underflow.
#[inline(always)]
fn norm(z: Complex64) -> f64 {
    let n2 = z.norm_sqr();
    if n2.is_normal() { n2.sqrt() } else { z.norm() }
}

/// `x` wrapped to `(−π, π]`.
fn principal(x: f64) -> f64 {
    let y = (x + PI).rem_euclid(2.0 * PI) - PI;
    if y == -PI { PI } else { y }
}

/// The zero of `f` in `[a, b]` where it changes sign (`fa` its sign at `a`), by bisection to the
/// last bits.
fn bisect(mut a: f64, mut b: f64, f: impl Fn(f64) -> f64, fa: f64) -> f64 {
    let neg = fa < 0.0;
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        if (f(m) < 0.0) == neg {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// The zero of the line through `(a, fa)`, `(b, fb)`.
fn interpolate(a: f64, b: f64, fa: f64, fb: f64) -> f64 {
    if fa == fb { a } else { a + (b - a) * fa / (fa - fb) }
}

fn lerp(x: Complex64, y: Complex64, a: f64, b: f64, w: f64) -> Complex64 {
    let t = if b > a { (w - a) / (b - a) } else { 0.0 };
    x + (y - x) * t
}

/// The maximum of `f` on `[a, b]` by golden-section search (unimodal there).
fn golden_max(a: f64, b: f64, f: &dyn Fn(f64) -> f64) -> f64 {
    golden_max_until(a, b, f, f64::INFINITY)
}

/// [`golden_max`], stopping as soon as a value exceeds `stop`.
fn golden_max_until(mut a: f64, mut b: f64, f: &dyn Fn(f64) -> f64, stop: f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    let mut best = fc.max(fd).max(f(a)).max(f(b));
    for _ in 0..80 {
        if fc > fd {
            b = d;
            (d, fd) = (c, fc);
            c = b - r * (b - a);
            fc = f(c);
        } else {
            a = c;
            (c, fc) = (d, fd);
            d = a + r * (b - a);
            fd = f(d);
        }
        best = best.max(fc).max(fd);
        // Beyond a relative width of √ε a maximum's values differ by rounding alone.
        if b - a <= 1e-8 * b || best > stop {
            break;
        }
    }
    best
}

/// The loop's state matrix: plant states, the delay line, the controller's integral, derivative
/// and previous error, with the setpoint at zero.
fn closed_loop_matrix(plant: &DiscretePlant, kp: f64, ki: f64, kd: f64, a: f64) -> Mat<f64> {
    let (n, d) = (plant.order(), plant.delay_samples());
    let (ix, iq, ii, id, ie) = (0, n, n + d, n + d + 1, n + d + 2);
    let dim = n + d + 3;
    // y = C x + D q₁ (d ≥ 1), e = −y, as a row over the state.
    let mut e_row = vec![0.0; dim];
    for j in 0..n {
        e_row[ix + j] = -plant.c()[j];
    }
    if d >= 1 {
        e_row[iq] -= plant.feedthrough();
    }
    // u = (kp + ki + kd) e + I + a D − kd e_prev.
    let mut u_row: Vec<f64> = e_row.iter().map(|v| (kp + ki + kd) * v).collect();
    u_row[ii] += 1.0;
    u_row[id] += a;
    u_row[ie] -= kd;
    let mut m = Mat::<f64>::zeros(dim, dim);
    // x' = A x + B w, w = q₁ (d ≥ 1) or u.
    for i in 0..n {
        for j in 0..n {
            m[(ix + i, ix + j)] = plant.a()[i * n + j];
        }
        for j in 0..dim {
            let w = if d >= 1 { f64::from(u8::from(j == iq)) } else { u_row[j] };
            m[(ix + i, j)] += plant.b()[i] * w;
        }
    }
    // q' = [q₂ … q_d, u].
    for k in 0..d {
        if k + 1 < d {
            m[(iq + k, iq + k + 1)] = 1.0;
        } else {
            for j in 0..dim {
                m[(iq + k, j)] = u_row[j];
            }
        }
    }
    // I' = I + ki e; D' = a D + kd (e − e_prev); e_prev' = e.
    for j in 0..dim {
        m[(ii, j)] = f64::from(u8::from(j == ii)) + ki * e_row[j];
        m[(id, j)] = a * f64::from(u8::from(j == id)) + kd * e_row[j] - kd * f64::from(u8::from(j == ie));
        m[(ie, j)] = e_row[j];
    }
    m
}

/// Whether every pole of the loop is strictly inside the unit circle.
fn closed_loop_stable(plant: &DiscretePlant, c: &Controller) -> bool {
    poles_of(plant, c).is_ok_and(|ev| ev.iter().all(|p| p.norm() < 1.0))
}

/// The eigenvalues of the loop's state matrix; an unused integral state (`Ki = 0`, constant at
/// zero) is left out.
fn poles_of(plant: &DiscretePlant, c: &Controller) -> Result<Vec<Complex64>> {
    let m = closed_loop_matrix(plant, c.kp, c.ki, c.kd, c.a);
    let ii = plant.order() + plant.delay_samples();
    let keep: Vec<usize> = (0..m.nrows()).filter(|&i| c.ki != 0.0 || i != ii).collect();
    let sub = Mat::from_fn(keep.len(), keep.len(), |i, j| m[(keep[i], keep[j])]);
    sub.eigenvalues().map_err(|_| PlantError::Singular { context: "closed-loop poles" })
}

/// Closed-loop poles of the loop with `gains` (eigenvalues of its state matrix, `O((n + d)³)`):
/// the independent check of [`Margins::stable`].
///
/// ```
/// use pid_plant::{closed_loop_poles, paper, Gains, PidOptions};
/// let lp = paper::closed_loop()?;
/// let poles = closed_loop_poles(lp.plant(), Gains::new(2.0, 12.0, 4.0)?, &PidOptions::paper())?;
/// assert!(poles.iter().all(|p| p.norm() < 1.0));
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
pub fn closed_loop_poles(plant: &DiscretePlant, gains: Gains, options: &PidOptions) -> Result<Vec<Complex64>> {
    poles_of(plant, &Controller::new(gains, options, plant.dt()))
}

impl<P: Plant> ClosedLoop<P> {
    /// The loop's margins with `gains` ([`FrequencyResponse::margins`] on the default grid).
    /// Needs the plant's linear model ([`Plant::linear`]): [`PlantError::NotLinear`] otherwise.
    pub fn margins(&self, gains: Gains) -> Result<Margins> {
        Ok(self.frequency_response(DEFAULT_FREQUENCY_POINTS)?.margins(gains, &self.options()))
    }

    /// The plant's frequency response on `points` frequencies ([`FrequencyResponse::of`]).
    pub fn frequency_response(&self, points: usize) -> Result<FrequencyResponse> {
        let plant = self.plant().linear().ok_or(PlantError::NotLinear)?;
        FrequencyResponse::of(plant, points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discrete::{DelayRounding, Discretisation};
    use crate::pid::DerivativeFilter;
    use crate::tf::TransferFunction;

    /// `exceeds` one frequency at a time, in complex arithmetic: what every vector unit's lanes
    /// must reproduce.
    fn exceeds_one_by_one(
        fr: &FrequencyResponse,
        g: Gains,
        o: &PidOptions,
        b: PeakBounds,
        start: usize,
    ) -> Option<usize> {
        let c = Controller::new(g, o, fr.dt());
        let n = fr.omega.len();
        let start = if start < n { start } else { 0 };
        let breaks = |k: usize| {
            let ck = c.at_grid(fr.zinv[k], fr.integ[k]);
            let l = ck * fr.response[k];
            let f2 = (Complex64::new(1.0, 0.0) + l).norm_sqr();
            f2 * b.ms * b.ms < 1.0
                || (b.mt.is_finite() && l.norm_sqr() > b.mt * b.mt * f2)
                || (b.mks.is_finite() && ck.norm_sqr() > b.mks * b.mks * f2)
        };
        (start..n).chain(0..start).find(|&k| breaks(k))
    }

    #[test]
    fn every_vector_unit_finds_the_frequency_the_complex_arithmetic_finds() {
        #[cfg(target_arch = "x86_64")]
        let units = [Unit::Machine, Unit::Scalar, Unit::V3, Unit::V4];
        #[cfg(not(target_arch = "x86_64"))]
        let units = [Unit::Machine, Unit::Scalar];
        let tf = TransferFunction::new(&[2.0], &[6.0, 5.0, 1.0]).unwrap().with_dead_time(0.7).unwrap();
        let plant = DiscretePlant::new(&tf, 0.1, Discretisation::Zoh, DelayRounding::Nearest).unwrap();
        // 509 frequencies: no vector width divides the grid, so every scan has a tail.
        let fr = FrequencyResponse::of(&plant, 509).unwrap();
        let (mut found, mut none) = (0, 0);
        for (i, filter) in
            [None, Some(DerivativeFilter::Time(0.05)), Some(DerivativeFilter::Ratio(8.0))].into_iter().enumerate()
        {
            let o = PidOptions { derivative_filter: filter, ..PidOptions::default() };
            for kp in [0.0, 0.4, 1.0, 2.5] {
                for (ti, td) in [(3.0, 0.0), (5.0, 1.0), (1.0, 3.0)] {
                    let g = Gains::new(kp, ti, td).unwrap();
                    for (ms, mt, mks) in
                        [(1.2, f64::INFINITY, f64::INFINITY), (1.6, 1.3, f64::INFINITY), (2.0, f64::INFINITY, 4.0)]
                    {
                        for start in [0, 1, 250, 501, 503, 508, 509 + i] {
                            let b = PeakBounds { ms, mt, mks };
                            let want = exceeds_one_by_one(&fr, g, &o, b, start);
                            for unit in units {
                                let Some(got) = unit.run(Exceeds {
                                    split: &fr.split,
                                    c: Controller::new(g, &o, fr.dt()),
                                    squared: [ms * ms, mt * mt, mks * mks],
                                    check: [mt.is_finite(), mks.is_finite()],
                                    range: (0, 509),
                                }) else {
                                    continue; // the machine lacks the unit
                                };
                                // One scan from the grid's start: the first breaking frequency.
                                assert_eq!(got, exceeds_one_by_one(&fr, g, &o, b, 0), "{unit:?} {g:?}");
                                assert_eq!(fr.exceeds_on(unit, g, &o, b, start), want, "{unit:?} {g:?} from {start}");
                            }
                            if want.is_some() { found += 1 } else { none += 1 }
                        }
                    }
                }
            }
        }
        // The cases cover both answers.
        assert!(found > 100 && none > 100, "{found} {none}");
    }
}
