//! Low-order models from a recorded open-loop step response (a bump test).
//!
//! Each model's step response has a closed form, so a fit is a small least-squares problem: the
//! gain enters linearly (solved exactly for every shape), the dead time and time constants are
//! found by a bounded [`nelder_mead`] from the two-point (28 % / 63 %) estimates. Dead times are
//! continuous, not rounded to samples.

use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError, check_dt};
use crate::optimum::{NelderMeadOptions, nelder_mead};
use crate::tuning::{Fopdt, Ipdt, Sopdt};
use pid_plant::TransferFunction;

/// A recorded open-loop step response: `y[n]` is the output's change from its value before the
/// step, at `t = n Δt` after a step of size `step` in the input applied at `t = 0`.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// use pid_tune::identify::StepResponse;
/// let g = TransferFunction::fopdt(2.0, 5.0, 1.5)?;
/// let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
/// let r = StepResponse::new(0.5, 0.1, p.simulate(&[0.1; 100]))?;
/// assert_eq!(r.len(), 100);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepResponse {
    dt: f64,
    step: f64,
    y: Vec<f64>,
}

impl StepResponse {
    /// A response sampled every `dt` seconds after a step of size `step ≠ 0`; at least 10 finite
    /// samples.
    pub fn new(dt: f64, step: f64, y: Vec<f64>) -> Result<Self> {
        let dt = check_dt(dt)?;
        if !(step.is_finite() && step != 0.0) {
            return Err(TuneError::InvalidParameter {
                name: "step size",
                value: step,
                expected: "finite and non-zero",
            });
        }
        if y.len() < 10 {
            return Err(TuneError::InvalidParameter {
                name: "step response samples",
                value: y.len() as f64,
                expected: "at least 10",
            });
        }
        if let Some(index) = y.iter().position(|v| !v.is_finite()) {
            return Err(TuneError::NonFiniteSample { which: "step response", index, value: y[index] });
        }
        Ok(Self { dt, step, y })
    }

    /// From uniformly sampled columns `t, u, y` of a bump test: the step is `u`'s largest jump
    /// between two samples, its size the change of `u`'s level (its mean before and after, or
    /// its value where it is constant); the baseline of `y` is its mean before the step. Noise
    /// on a recorded `u` is fine up to a tenth of the step around either level; beyond that
    /// it is a sequence of steps, not a bump test ([`TuneError::InvalidParameter`],
    /// `"step data input"`). Needs at least one sample before the step and ten after. A NaN or infinite entry of any column is
    /// [`TuneError::NonFiniteSample`] naming the column (`"step data t"`, `"step data u"`,
    /// `"step data y"`) and the row.
    ///
    /// ```
    /// use pid_tune::identify::StepResponse;
    /// let t: Vec<f64> = (0..40).map(|n| n as f64).collect();
    /// let u: Vec<f64> = t.iter().map(|&t| if t < 5.0 { 1.0 } else { 1.5 }).collect();
    /// let y: Vec<f64> = t.iter().map(|&t| 3.0 + if t < 5.0 { 0.0 } else { 1.0 - (-(t - 5.0) / 4.0).exp() }).collect();
    /// let r = StepResponse::from_samples(&t, &u, &y)?;
    /// assert_eq!((r.dt(), r.step(), r.len()), (1.0, 0.5, 35));
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    pub fn from_samples(t: &[f64], u: &[f64], y: &[f64]) -> Result<Self> {
        let bad = |name, value: f64, expected| Err(TuneError::InvalidParameter { name, value, expected });
        if t.len() != u.len() || t.len() != y.len() {
            return bad("step data columns", t.len() as f64, "columns t, u, y of one length");
        }
        if t.len() < 2 {
            return bad("step data rows", t.len() as f64, "at least 11 rows");
        }
        // Before the sampling check: NaN fails every comparison, so a NaN time would pass it.
        for (which, column) in [("step data t", t), ("step data u", u), ("step data y", y)] {
            if let Some(index) = column.iter().position(|v| !v.is_finite()) {
                return Err(TuneError::NonFiniteSample { which, index, value: column[index] });
            }
        }
        let dt = t[1] - t[0];
        if !(dt.is_finite() && dt > 0.0) {
            return bad("step data time step", dt, "strictly increasing times");
        }
        if let Some(k) = (1..t.len()).find(|&k| ((t[k] - t[k - 1]) - dt).abs() > 1e-6 * dt.max(t[k].abs() * 1e-9)) {
            return bad("step data time step", t[k] - t[k - 1], "uniform sampling (one Δt throughout)");
        }
        // The largest jump (the first of equals); where u changes once, its only change.
        let mut k = 0;
        for j in 1..u.len() {
            if (u[j] - u[j - 1]).abs() > if k == 0 { 0.0 } else { (u[k] - u[k - 1]).abs() } {
                k = j;
            }
        }
        if k == 0 {
            return bad("step data input", u[0], "a step in u (u changes once)");
        }
        // A constant level is itself (a mean of copies can round away from it).
        let level =
            |s: &[f64]| if s.iter().all(|v| *v == s[0]) { s[0] } else { s.iter().sum::<f64>() / s.len() as f64 };
        let (before, after) = (level(&u[..k]), level(&u[k..]));
        let tolerance = 0.1 * (after - before).abs();
        if let Some(j) = (0..u.len()).find(|&j| (u[j] - if j < k { before } else { after }).abs() > tolerance) {
            return bad(
                "step data input",
                u[j],
                "one step: u within a tenth of the step of its level before and after it (a bump test, not a \
                 sequence)",
            );
        }
        let baseline = y[..k].iter().sum::<f64>() / k as f64;
        Self::new(dt, after - before, y[k..].iter().map(|v| v - baseline).collect())
    }

    /// The sampling interval (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// The input step.
    pub fn step(&self) -> f64 {
        self.step
    }
    /// Samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }
    /// `false` (a response has at least 10 samples).
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
    /// The output's change, sample by sample.
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    /// A squared error that is an exact fit of this record: `10⁻¹²·Σ y²`.
    fn negligible(&self) -> f64 {
        1e-12 * self.y.iter().map(|y| y * y).sum::<f64>()
    }

    fn duration(&self) -> f64 {
        self.dt * (self.y.len() - 1) as f64
    }
}

/// An identified model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Model {
    /// `K e^{−θs}/(τs + 1)`.
    Fopdt(Fopdt),
    /// `K e^{−θs}/((τ₁s + 1)(τ₂s + 1))`.
    Sopdt(Sopdt),
    /// `K' e^{−θs}/(s(τs + 1))`.
    Integrating(Ipdt),
}

impl Model {
    /// `"fopdt"`, `"sopdt"` or `"integrating"`.
    pub fn name(&self) -> &'static str {
        match self {
            Model::Fopdt(_) => "fopdt",
            Model::Sopdt(_) => "sopdt",
            Model::Integrating(_) => "integrating",
        }
    }

    /// The model as a transfer function (its dead time continuous).
    pub fn transfer_function(&self) -> Result<TransferFunction> {
        match *self {
            Model::Fopdt(m) => Ok(TransferFunction::new(&[m.gain], &[m.tau, 1.0])?.with_dead_time(m.theta)?),
            Model::Sopdt(m) if m.tau2 > 0.0 => {
                Ok(TransferFunction::new(&[m.gain], &[m.tau1 * m.tau2, m.tau1 + m.tau2, 1.0])?
                    .with_dead_time(m.theta)?)
            }
            // A second time constant fitted to 0 is a first-order model.
            Model::Sopdt(m) => Ok(TransferFunction::new(&[m.gain], &[m.tau1, 1.0])?.with_dead_time(m.theta)?),
            Model::Integrating(m) if m.tau > 0.0 => {
                Ok(TransferFunction::new(&[m.gain], &[m.tau, 1.0, 0.0])?.with_dead_time(m.theta)?)
            }
            Model::Integrating(m) => Ok(TransferFunction::new(&[m.gain], &[1.0, 0.0])?.with_dead_time(m.theta)?),
        }
    }

    /// The unit-step response at time `t` (seconds after the step).
    pub fn step_response(&self, t: f64) -> f64 {
        match *self {
            Model::Fopdt(m) => m.gain * shape_lag(t - m.theta, m.tau, 0.0),
            Model::Sopdt(m) => m.gain * shape_lag(t - m.theta, m.tau1, m.tau2),
            Model::Integrating(m) => m.gain * shape_integrating(t - m.theta, m.tau),
        }
    }
}

/// `1 − (τ₁e^{−t/τ₁} − τ₂e^{−t/τ₂})/(τ₁ − τ₂)` for `t > 0` (its limit at `τ₁ = τ₂`), else 0.
pub(crate) fn shape_lag(t: f64, t1: f64, t2: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    if (t1 - t2).abs() <= 1e-9 * t1 {
        return 1.0 - (1.0 + t / t1) * (-t / t1).exp();
    }
    1.0 - (t1 * (-t / t1).exp() - if t2 > 0.0 { t2 * (-t / t2).exp() } else { 0.0 }) / (t1 - t2)
}

/// `t − τ(1 − e^{−t/τ})` for `t > 0`, else 0.
pub(crate) fn shape_integrating(t: f64, tau: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    if tau <= 0.0 { t } else { t - tau * (1.0 - (-t / tau).exp()) }
}

/// A fitted model and how well it fits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// The model.
    pub model: Model,
    /// Root-mean-square error of the fitted response (output units).
    pub rmse: f64,
    /// `1 − SSE/SST`.
    pub r_squared: f64,
    /// Samples of the record it was fitted to (`SSE = samples · rmse²`). [`model_for_rule`]'s
    /// test of a SOPDT's second lag needs it; a `Fit` made by hand with fewer than 9 samples
    /// never passes that test, so SIMC then takes the FOPDT.
    pub samples: usize,
}

/// The best gain for a shape: `argmin_K Σ (y − K step s)²`, and the residual sum of squares.
fn fit_gain(resp: &StepResponse, shape: impl Fn(f64) -> f64) -> (f64, f64) {
    let (mut sy, mut ss) = (0.0, 0.0);
    let s: Vec<f64> = (0..resp.y.len()).map(|n| resp.step * shape(n as f64 * resp.dt)).collect();
    for (y, s) in resp.y.iter().zip(&s) {
        sy += y * s;
        ss += s * s;
    }
    let k = if ss > 0.0 { sy / ss } else { 0.0 };
    let sse = resp.y.iter().zip(&s).map(|(y, s)| (y - k * s).powi(2)).sum();
    (k, sse) // K per unit input: s already carries the step
}

/// The time at which `y` first crosses `level` (linear interpolation), if it does.
fn crossing(resp: &StepResponse, level: f64) -> Option<f64> {
    let y = &resp.y;
    (1..y.len()).find(|&k| (y[k] - level) * level.signum() >= 0.0).map(|k| {
        let (a, b) = (y[k - 1], y[k]);
        let frac = if b != a { ((level - a) / (b - a)).clamp(0.0, 1.0) } else { 0.0 };
        ((k - 1) as f64 + frac) * resp.dt
    })
}

fn summary(resp: &StepResponse, model: Model, sse: f64) -> Fit {
    fit_summary(&resp.y, model, sse)
}

/// A fit's quality on data `y` from its residual sum of squares.
pub(crate) fn fit_summary(y: &[f64], model: Model, sse: f64) -> Fit {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let sst: f64 = y.iter().map(|y| (y - mean).powi(2)).sum();
    Fit { model, rmse: (sse / n).sqrt(), r_squared: if sst > 0.0 { 1.0 - sse / sst } else { 0.0 }, samples: y.len() }
}

/// Readings at rest a bump test averages for its baseline ([`crate::Experiments::bump_test`]'s
/// `rest`), as [`crate::autotune`] runs it: one reading would offset the whole record by that
/// reading's noise.
///
/// ```
/// assert_eq!(pid_tune::identify::REST_SAMPLES, 8);
/// ```
pub const REST_SAMPLES: usize = 8;

pub(crate) const SEARCH: NelderMeadOptions = NelderMeadOptions { max_evaluations: 3000, f_tol: 1e-12, x_tol: 1e-9 };

/// Restarts of [`fit_search`] after the first search, at most.
const RESTARTS: usize = 4;

/// A least-squares fit's search: [`nelder_mead`] with [`SEARCH`] from `x0` with `step`, then
/// restarted from its answer `x` with a fresh simplex of `restart(x)` while a restart lowers the
/// error by more than a relative 10⁻⁹ and more than `negligible` (at most [`RESTARTS`] times);
/// not at all when the first answer's error is at most `negligible` (an exact fit, as on a
/// noise-free record of a plant the model contains, where each restart would only refine
/// digits at full cost).
///
/// A Nelder–Mead in a box can collapse onto a face: once every vertex has been projected onto
/// `θ = 0`, no later step leaves it, and the search ends at a dead time of zero however much the
/// data favour another (seen on `e^{−s}/(1 + 100s)` with 1 % noise: `θ = 0` where the error's
/// minimum is at `θ = 1.1`). A fresh simplex has a vertex off the face again, and it needs a
/// step of the model's own time scale: a restart with the first search's step (a tenth of the
/// record, 200 s there) collapsed again.
pub(crate) fn fit_search(
    mut f: impl FnMut(&[f64]) -> f64,
    (x0, step): (&[f64], &[f64]),
    (lo, hi): (&[f64], &[f64]),
    restart: impl Fn(&[f64]) -> Vec<f64>,
    negligible: f64,
) -> Result<crate::optimum::NelderMeadResult> {
    let mut best = nelder_mead(&mut f, x0, step, lo, hi, SEARCH)?;
    if best.f <= negligible {
        return Ok(best);
    }
    for _ in 0..RESTARTS {
        let mut next = nelder_mead(&mut f, &best.x, &restart(&best.x), lo, hi, SEARCH)?;
        next.evaluations += best.evaluations;
        let improved = next.f < best.f - (1e-9 * best.f.abs()).max(negligible);
        if next.f < best.f {
            best = next;
        } else {
            best.evaluations = next.evaluations;
        }
        if !improved {
            break;
        }
    }
    Ok(best)
}

/// Fits `K e^{−θs}/(τs + 1)`.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// use pid_tune::identify::{fit_fopdt, Model, StepResponse};
/// let g = TransferFunction::fopdt(2.0, 5.0, 1.5)?;
/// let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
/// let fit = fit_fopdt(&StepResponse::new(0.5, 0.1, p.simulate(&[0.1; 100]))?)?;
/// let Model::Fopdt(m) = fit.model else { unreachable!() };
/// assert!((m.gain - 2.0).abs() < 1e-4 && (m.tau - 5.0).abs() < 1e-3 && (m.theta - 1.5).abs() < 1e-3);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn fit_fopdt(resp: &StepResponse) -> Result<Fit> {
    let t_end = resp.duration();
    let tail = resp.y.len() / 10 + 1;
    let y_final = resp.y[resp.y.len() - tail..].iter().sum::<f64>() / tail as f64;
    // Two-point estimates: 28.3 % at θ + τ/3, 63.2 % at θ + τ.
    let (t28, t63) = (crossing(resp, 0.283 * y_final), crossing(resp, 0.632 * y_final));
    let (tau0, theta0) = match (t28, t63) {
        (Some(a), Some(b)) if b > a => (1.5 * (b - a), (b - 1.5 * (b - a)).max(0.0)),
        _ => (t_end / 3.0, 0.0),
    };
    let sse = |x: &[f64]| fit_gain(resp, |t| shape_lag(t - x[0], x[1].exp(), 0.0)).1;
    let lo = [0.0, (resp.dt / 20.0).ln()];
    let hi = [0.5 * t_end, (5.0 * t_end).ln()];
    let x0 = [theta0.min(hi[0]), tau0.max(resp.dt / 10.0).ln().clamp(lo[1], hi[1])];
    // Restarts step a tenth of the model's time scale θ + τ.
    let restart = |x: &[f64]| vec![0.1 * (x[0] + x[1].exp()) + resp.dt, 0.3];
    let r = fit_search(sse, (&x0, &[0.1 * t_end.max(resp.dt), 0.3]), (&lo, &hi), restart, resp.negligible())?;
    let (theta, tau) = (r.x[0], r.x[1].exp());
    let gain = fit_gain(resp, |t| shape_lag(t - theta, tau, 0.0)).0;
    Ok(summary(resp, Model::Fopdt(Fopdt { gain, tau, theta }), r.f))
}

/// Fits `K e^{−θs}/((τ₁s + 1)(τ₂s + 1))`, `τ₁ ≥ τ₂`, starting from the FOPDT fit.
pub fn fit_sopdt(resp: &StepResponse) -> Result<Fit> {
    let Model::Fopdt(f) = fit_fopdt(resp)?.model else { unreachable!("fit_fopdt returns a FOPDT") };
    fit_sopdt_from(resp, f)
}

/// [`fit_sopdt`] from the record's FOPDT fit `f`.
fn fit_sopdt_from(resp: &StepResponse, f: Fopdt) -> Result<Fit> {
    let t_end = resp.duration();
    // x = [θ, ln τ₁, r] with τ₂ = r τ₁.
    let sse = |x: &[f64]| fit_gain(resp, |t| shape_lag(t - x[0], x[1].exp(), x[2] * x[1].exp())).1;
    let lo = [0.0, (resp.dt / 20.0).ln(), 0.0];
    let hi = [0.5 * t_end, (5.0 * t_end).ln(), 1.0];
    let step = [0.05 * t_end.max(resp.dt), 0.2, 0.2];
    let mut best: Option<(f64, Vec<f64>)> = None;
    // `r = 0` starts at the FOPDT fit itself, an SOPDT with `τ₂ = 0`: the SOPDT's error is never
    // above the FOPDT's, as the nesting of the models demands (without it, a search that had
    // turned the delay into a small lag, `θ = 0`, could end worse than the FOPDT fit).
    for r0 in [0.0, 0.1, 0.4, 0.9] {
        // Split the FOPDT's lag and part of its delay between the two time constants (for
        // `r = 0`, exactly the FOPDT fit's point, which lies in this box too).
        let x0 = if r0 == 0.0 {
            [f.theta, f.tau.ln(), 0.0]
        } else {
            let t1 = (f.tau / (1.0 + r0 / 2.0)).max(resp.dt / 10.0);
            [(f.theta - r0 * t1 / 2.0).clamp(0.0, hi[0]), t1.ln().clamp(lo[1], hi[1]), r0]
        };
        let r = nelder_mead(sse, &x0, &step, &lo, &hi, SEARCH)?;
        if best.as_ref().is_none_or(|b| r.f < b.0) {
            best = Some((r.f, r.x));
        }
    }
    let (f0, x0) = best.unwrap_or((f64::INFINITY, vec![f.theta, f.tau.ln(), 0.0]));
    // The best start searched again from fresh simplices of the model's time scale.
    let restart = |x: &[f64]| vec![0.1 * (x[0] + x[1].exp() * (1.0 + x[2])) + resp.dt, 0.2, 0.2];
    let r = fit_search(sse, (&x0, &restart(&x0)), (&lo, &hi), restart, resp.negligible())?;
    let (f_best, x) = if r.f < f0 { (r.f, r.x) } else { (f0, x0) };
    let (theta, tau1, tau2) = (x[0], x[1].exp(), x[2] * x[1].exp());
    let gain = fit_gain(resp, |t| shape_lag(t - theta, tau1, tau2)).0;
    Ok(summary(resp, Model::Sopdt(Sopdt { gain, tau1, tau2, theta }), f_best))
}

/// Fits `K' e^{−θs}/(s(τs + 1))`, from the response's final slope; `τ = 0` (the pure integrator
/// with delay) unless the lag lowers the squared error by more than the noise explains (an F-test
/// at the 1 % level against the pure integrator, which needs at least 8 samples).
pub fn fit_integrating(resp: &StepResponse) -> Result<Fit> {
    let t_end = resp.duration();
    let y = &resp.y;
    let k = (y.len() / 5).max(1);
    let slope = (y[y.len() - 1] - y[y.len() - 1 - k]) / (k as f64 * resp.dt);
    // The final line y = slope (t − L) crosses zero at L = θ + τ.
    let l = if slope != 0.0 { (t_end - y[y.len() - 1] / slope).clamp(0.0, 0.5 * t_end) } else { 0.0 };
    let sse = |x: &[f64]| fit_gain(resp, |t| shape_integrating(t - x[0], x[1].exp())).1;
    let lo = [0.0, (resp.dt / 20.0).ln()];
    let hi = [0.5 * t_end, (5.0 * t_end).ln()];
    let x0 = [0.5 * l, (0.5 * l).max(resp.dt / 10.0).ln().clamp(lo[1], hi[1])];
    let restart = |x: &[f64]| vec![0.1 * (x[0] + x[1].exp()) + resp.dt, 0.3];
    let r = fit_search(sse, (&x0, &[0.1 * t_end.max(resp.dt), 0.3]), (&lo, &hi), restart, resp.negligible())?;
    // The pure integrator with delay K' e^{−Ls}/s: with noise the lag and the delay trade off
    // against each other, and the simpler model (all of L = θ + τ as delay) is kept unless the
    // lag lowers the error by more than the noise explains (the F-test of
    // `extra_parameter_supported`). A fixed share of the error (a fifth, before) is diluted by
    // noise: on one of 60 noisy records of `e^{−s}/(s(1 + s))` the pure model won and SIMC's
    // gains from it gave 2.3× the ISE.
    let sse_pure = |x: &[f64]| fit_gain(resp, |t| shape_integrating(t - x[0], 0.0)).1;
    let (x0, step) = ([l.min(hi[0])], [0.1 * t_end.max(resp.dt)]);
    let restart = |x: &[f64]| vec![0.1 * x[0] + resp.dt];
    let pure = fit_search(sse_pure, (&x0, &step), (&lo[..1], &hi[..1]), restart, resp.negligible())?;
    let lag = extra_parameter_supported(pure.f, r.f, resp.y.len(), 3);
    let (theta, tau, f) = if lag { (r.x[0], r.x[1].exp(), r.f) } else { (pure.x[0], 0.0, pure.f) };
    let gain = fit_gain(resp, |t| shape_integrating(t - theta, tau)).0;
    Ok(summary(resp, Model::Integrating(Ipdt { gain, tau, theta }), f))
}

/// The three fits, best first: integrating when it fits within 10 % of the better lag (it has
/// fewer parameters than SOPDT, and a settled response cannot be fitted by a ramp), else SOPDT
/// when it reduces the error by more than 10 % against FOPDT, else FOPDT.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// use pid_tune::identify::{identify, StepResponse};
/// // 0.2 e^{−3s}/(s(5s + 1)): an integrating plant.
/// let g = TransferFunction::new(&[0.2], &[5.0, 1.0, 0.0])?.with_dead_time(3.0)?;
/// let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
/// let fits = identify(&StepResponse::new(0.5, 1.0, p.simulate(&[1.0; 200]))?)?;
/// assert_eq!(fits[0].model.name(), "integrating");
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn identify(resp: &StepResponse) -> Result<Vec<Fit>> {
    let fopdt = fit_fopdt(resp)?;
    let Model::Fopdt(f) = fopdt.model else { unreachable!("fit_fopdt returns a FOPDT") };
    identified(rank_fits(fopdt, fit_sopdt_from(resp, f)?, fit_integrating(resp)?))
}

/// The least coefficient of determination of the best fit for [`identify`] to call a bump test
/// identified: a model that explains less than half of a response's variance is no model of it
/// (a bump test with noise of a tenth of its change has `R²` near 0.99).
pub const MIN_R_SQUARED: f64 = 0.5;

/// `fits` (best first) if the best one is a model: [`TuneError::NotIdentified`] otherwise.
pub(crate) fn identified(fits: Vec<Fit>) -> Result<Vec<Fit>> {
    match fits.first() {
        Some(best) if best.r_squared.is_nan() || best.r_squared < MIN_R_SQUARED => {
            Err(TuneError::NotIdentified { model: best.model.name(), r_squared: best.r_squared, min: MIN_R_SQUARED })
        }
        _ => Ok(fits),
    }
}

/// The FOPDT, SOPDT and integrating fits of one record, best first by [`identify`]'s rule.
pub(crate) fn rank_fits(f: Fit, s: Fit, i: Fit) -> Vec<Fit> {
    let lag = if s.rmse < 0.9 * f.rmse { [s, f] } else { [f, s] };
    let integrating = i.rmse <= 1.1 * f.rmse.min(s.rmse) && matches!(i.model, Model::Integrating(m) if m.gain > 0.0);
    if integrating { vec![i, lag[0], lag[1]] } else { vec![lag[0], lag[1], i] }
}

/// The 99 % quantile of `F(1, ν)`, the square of Student's `t` quantile at 0.995 by its
/// Cornish–Fisher expansion in `1/ν` (Abramowitz & Stegun 26.7.5, four terms): within 0.2 % for
/// `ν ≥ 5` (13.736 at `ν = 6` against the tables' 13.745, 10.044 at 10, 6.635 in the limit), too
/// low below.
fn f_quantile_99(nu: f64) -> f64 {
    let z: f64 = 2.575_829_303_548_901; // the standard normal quantile at 0.995
    let p = |k: i32| z.powi(k);
    let g1 = (p(3) + z) / 4.0;
    let g2 = (5.0 * p(5) + 16.0 * p(3) + 3.0 * z) / 96.0;
    let g3 = (3.0 * p(7) + 19.0 * p(5) + 17.0 * p(3) - 15.0 * z) / 384.0;
    let g4 = (79.0 * p(9) + 776.0 * p(7) + 1482.0 * p(5) - 1920.0 * p(3) - 945.0 * z) / 92_160.0;
    let t = z + g1 / nu + g2 / nu.powi(2) + g3 / nu.powi(3) + g4 / nu.powi(4);
    t * t
}

/// Whether the SOPDT fit `s`'s second lag is supported by the record against the FOPDT fit `f`
/// of the same record: the F-test of the nested models at the 1 % level,
/// `(SSE_f − SSE_s) / (SSE_s/(n − 4)) > F₀.₉₉(1, n − 4)`. On white noise and a FOPDT plant
/// the statistic is zero about half the time (`τ₂ = 0` is on the boundary of the SOPDT's
/// parameters), so noise passes for a second lag in about 0.5 % of records; a noise-free record
/// of a plant with a real second lag passes however small the lag (`SSE_s` is then nearly 0),
/// and a noise-free record of a FOPDT plant is decided by the optimiser's last digits (either
/// model then gives SIMC the same gains). Records of fewer than 9 samples (`n − 4 < 5`, where the
/// quantile above is not accurate) and fits whose error is not finite never pass.
fn second_lag_supported(s: &Fit, f: &Fit) -> bool {
    let n = s.samples.min(f.samples);
    let sse = |fit: &Fit| n as f64 * fit.rmse * fit.rmse;
    extra_parameter_supported(sse(f), sse(s), n, 4)
}

/// The F-test at the 1 % level of a model with `p` parameters against the same model with one
/// fewer, on `n` samples: `(SSE_simple − SSE_full) / (SSE_full/(n − p)) > F₀.₉₉(1, n − p)`.
/// False unless both errors are finite and `n − p ≥ 5` (where [`f_quantile_99`] is accurate).
fn extra_parameter_supported(sse_simple: f64, sse_full: f64, n: usize, p: usize) -> bool {
    let nu = n.saturating_sub(p) as f64;
    sse_simple.is_finite()
        && sse_full.is_finite()
        && nu >= 5.0
        && sse_simple - sse_full > f_quantile_99(nu) * sse_full / nu
}

/// The model a classical rule should be computed from, among identified `fits` (best first):
/// the integrating fit for every rule if it is the best; otherwise, for SIMC, the SOPDT fit (its
/// derivative comes from `τ₂`) when its second lag is supported by the record — it lowers the
/// squared error by more than the noise explains (an F-test at the 1 % level) — and the FOPDT
/// fit (SIMC's PI) when it is not; the FOPDT fit for the first-order rules. The test matters on
/// noisy records of lag-dominant plants: there the SOPDT can trade part of the dead time for a
/// lag that fits the noise no worse, and SIMC's gain, which grows as `1/θ`, came out up to 6×
/// too high from it (its ISE up to 9×, in the workspace's `docs/BENCHMARKS.md`). Noise adds
/// about the same to both fits' errors, so their difference, which the test weighs against the
/// noise, keeps its size where `identify`'s ranking (by a 10 % lower error, a ratio that noise
/// pulls toward 1) can flip between noisy records of one plant. A dead time below
/// half a sampling interval is raised to `Δt/2`, the delay a sample-and-hold adds to a sampled
/// loop (Skogestad's rule for digital control), so that the rules that divide by `θ` apply.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// use pid_tune::{identify::{identify, model_for_rule, StepResponse}, tuning::Rule};
/// let g = TransferFunction::fopdt(1.0, 10.0, 2.0)?;
/// let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
/// let fits = identify(&StepResponse::new(0.5, 1.0, p.simulate(&[1.0; 200]))?)?;
/// let gains = Rule::Amigo.gains(&model_for_rule(&fits, Rule::Amigo, 0.5)?)?;
/// assert!((gains.kp() - Rule::Amigo.gains(&g)?.kp()).abs() < 1e-3);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn model_for_rule(fits: &[Fit], rule: crate::tuning::Rule, dt: f64) -> Result<TransferFunction> {
    let find = |name: &str| fits.iter().find(|f| f.model.name() == name);
    let (sopdt, fopdt) = (find("sopdt"), find("fopdt"));
    let model = match (fits.first().map(|f| f.model), rule) {
        (Some(m @ Model::Integrating(_)), _) => Some(m),
        (_, crate::tuning::Rule::Simc { .. }) => match (sopdt, fopdt) {
            (Some(s), Some(f)) if !second_lag_supported(s, f) && f.rmse.is_finite() => Some(f.model),
            _ => sopdt.or(fopdt).map(|f| f.model),
        },
        _ => fopdt.or(sopdt).map(|f| f.model),
    }
    .ok_or(TuneError::InvalidParameter { name: "fits", value: 0.0, expected: "at least one identified model" })?;
    let tf = model.transfer_function()?;
    if tf.dead_time() < dt / 2.0 { Ok(tf.with_dead_time(dt / 2.0)?) } else { Ok(tf) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The F quantile against the tables (scipy's `f.ppf(0.99, 1, ν)`): within 0.2 % from ν = 5.
    #[test]
    fn the_f_quantile_matches_the_tables() {
        for (nu, table) in [
            (5.0, 16.258_177),
            (6.0, 13.745_023),
            (10.0, 10.044_289),
            (30.0, 7.562_476),
            (100.0, 6.895_301),
            (1000.0, 6.660_295),
        ] {
            let q = f_quantile_99(nu);
            assert!((q / table - 1.0).abs() < 2e-3, "ν = {nu}: {q} against {table}");
        }
    }

    /// The test's edges: too short a record, or a fit whose error is not finite, never passes.
    #[test]
    fn the_lag_test_refuses_short_records_and_non_finite_errors() {
        let fit = |rmse: f64, samples: usize| Fit {
            model: Model::Fopdt(crate::tuning::Fopdt { gain: 1.0, tau: 1.0, theta: 1.0 }),
            rmse,
            r_squared: 0.0,
            samples,
        };
        assert!(second_lag_supported(&fit(0.1, 100), &fit(1.0, 100)));
        assert!(!second_lag_supported(&fit(0.1, 8), &fit(1.0, 8)));
        assert!(!second_lag_supported(&fit(f64::NAN, 100), &fit(1.0, 100)));
        assert!(!second_lag_supported(&fit(0.1, 100), &fit(f64::INFINITY, 100)));
        // At the threshold: SSE_f − SSE_s against F·SSE_s/(n − 4).
        let (s, q) = (0.1f64, f_quantile_99(100.0));
        let at = (s * s * (1.0 + q / 100.0)).sqrt();
        assert!(second_lag_supported(&fit(s, 104), &fit(at * 1.001, 104)));
        assert!(!second_lag_supported(&fit(s, 104), &fit(at * 0.999, 104)));
    }
}
