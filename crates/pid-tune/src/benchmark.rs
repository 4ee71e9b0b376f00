//! The standard benchmark batch of Åström & Hägglund, "Benchmark systems for PID control"
//! (IFAC PID'00), as data, each plant with its loop chosen by one stated rule.
//!
//! **The loop rule.** With `T` the plant's average residence time,
//! `T = D'(0)/D(0) − N'(0)/N(0) + θ` (the sum of its lags and delay minus its left-half-plane
//! zeros' time constants, over the lags only for an integrating plant):
//! - `Δt = T/40`, shortened so that the dead time is a whole number of samples;
//! - `K = 20 T/Δt` samples (twenty residence times), setpoint 1, starting at rest;
//! - actuator `u ∈ [−10 u₁, 10 u₁]` with `u₁ = 1/K_p` (the steady input for `y = 1`) for a
//!   self-regulating plant, `u₁ = 1/(K' T)` (the input that moves `y` by 1 in `T`) for an
//!   integrating one;
//! - gain box `Kp ∈ [0, 4 T/(K_p θ_e)]` (or `[0, 4/(K' θ_e)]`), `τI ∈ [0, 2T]` (`[0, 10 T]`
//!   integrating), `τD ∈ [0, T]`, with `θ_e` the dead time of the half-rule model a PID is tuned
//!   on (SOPDT, IPDT or underdamped) ([`gain_box`]);
//! - the PID of the crate's defaults (integral in seconds, derivative on the error, clamp-only
//!   anti-windup).

use crate::error::{Result, TuneError};
use crate::optimum::{Grid, NelderMeadOptions, Optimum, OptimumSearch, find_optimum};
use crate::tuning::Reduction;
use pid_plant::GainBox;
use pid_plant::PidOptions;
use pid_plant::Saturation;
use pid_plant::TransferFunction;
use pid_plant::{ClosedLoop, MAX_HORIZON, Profile};
use pid_plant::{DelayRounding, DiscretePlant, Discretisation};

/// One plant of the batch.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchmarkPlant {
    /// A short stable name, e.g. `"p1_t10"` for `e^{−s}/(1 + 10s)`.
    pub name: String,
    /// The plant, written out.
    pub formula: String,
    /// The transfer function.
    pub plant: TransferFunction,
}

/// Polynomial product (descending powers).
fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn lags(taus: &[f64]) -> Vec<f64> {
    taus.iter().fold(vec![1.0], |acc, &t| mul(&acc, &[t, 1.0]))
}

/// The batch: `e^{−s}/(1 + sT)` and `e^{−s}/(1 + sT)²` for `T ∈ {0.1, 0.3, 1, 3, 10, 30, 100}`,
/// `1/(s + 1)ⁿ` for `n = 3, 4, 8`, `1/((1 + s)(1 + αs)(1 + α²s)(1 + α³s))` for `α = 0.2, 0.5`,
/// `(1 − αs)/(s + 1)³` for `α = 0.5, 1`, and the integrating `e^{−s}/(s(1 + s))` and
/// `0.2 e^{−3s}/(s(5s + 1))`.
///
/// ```
/// let batch = pid_tune::benchmark::batch()?;
/// assert_eq!(batch.len(), 23);
/// assert!(batch.iter().any(|p| p.name == "p3_n8"));
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn batch() -> Result<Vec<BenchmarkPlant>> {
    let mut out = Vec::new();
    let mut add = |name: String, formula: String, tf: TransferFunction| {
        out.push(BenchmarkPlant { name, formula, plant: tf });
    };
    let ts = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0];
    for t in ts {
        add(
            format!("p1_t{t}"),
            format!("e^(-s)/(1+{t}s)"),
            TransferFunction::new(&[1.0], &lags(&[t]))?.with_dead_time(1.0)?,
        );
    }
    for t in ts {
        let den = lags(&[t, t]);
        add(
            format!("p2_t{t}"),
            format!("e^(-s)/(1+{t}s)^2"),
            TransferFunction::new(&[1.0], &den)?.with_dead_time(1.0)?,
        );
    }
    for n in [3, 4, 8] {
        add(format!("p3_n{n}"), format!("1/(s+1)^{n}"), TransferFunction::new(&[1.0], &lags(&vec![1.0; n]))?);
    }
    for a in [0.2, 0.5] {
        let den = lags(&[1.0, a, a * a, a * a * a]);
        add(format!("p4_a{a}"), format!("1/((1+s)(1+{a}s)(1+{a}^2s)(1+{a}^3s))"), TransferFunction::new(&[1.0], &den)?);
    }
    for a in [0.5, 1.0] {
        add(format!("p5_a{a}"), format!("(1-{a}s)/(s+1)^3"), TransferFunction::new(&[-a, 1.0], &lags(&[1.0; 3]))?);
    }
    add(
        "p6_int1".into(),
        "e^(-s)/(s(1+s))".into(),
        TransferFunction::new(&[1.0], &[1.0, 1.0, 0.0])?.with_dead_time(1.0)?,
    );
    add(
        "p6_int5".into(),
        "0.2e^(-3s)/(s(5s+1))".into(),
        TransferFunction::new(&[0.2], &[5.0, 1.0, 0.0])?.with_dead_time(3.0)?,
    );
    Ok(out)
}

/// The box rule (see the module docs) for `tf` with time scale `t`, sampled at `dt`:
/// `Kp ≤ 4 T/(K θ_e)` (`4/(K' θ_e)` for an integrating plant), `τI ≤ 2T` (`10 T` integrating),
/// `τD ≤ T`, with `θ_e` the dead time of the half-rule model a PID is tuned on (SOPDT, whose
/// second lag the derivative cancels; IPDT; the underdamped model of a complex pair), at least
/// `max(Δt, T/100)`. The constrained optimum of the setpoint-plus-load objective at `Ms ≤ 1.4`,
/// `1.6` and `2.0` is inside it on every plant of the batch but one (`e^{−s}/(1 + 100s)` at
/// `Ms ≤ 2.0`, `τI = 2T`, on a flat valley).
///
/// ```
/// use pid_plant::TransferFunction;
/// use pid_tune::benchmark::gain_box;
/// // 1/(s+1)⁴: T = 4, the SOPDT half rule's θ = 1.5, so Kp ≤ 16/1.5.
/// let b = gain_box(&TransferFunction::new(&[1.0], &[1.0, 4.0, 6.0, 4.0, 1.0])?, 4.0, 0.1)?;
/// assert!((b.high()[0] - 16.0 / 1.5).abs() < 1e-12 && b.high()[1..] == [8.0, 4.0]);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn gain_box(tf: &TransferFunction, t: f64, dt: f64) -> Result<GainBox> {
    use crate::tuning::{Ipdt, Sopdt, Underdamped};
    let r = Reduction::of(tf)?;
    let theta = if r.integrating {
        Ipdt::half_rule(tf)?.theta
    } else if r.complex.is_some() {
        Underdamped::of(tf)?.theta
    } else {
        Sopdt::half_rule(tf)?.theta
    };
    let theta_e = theta.max(dt).max(t / 100.0);
    let (kp_max, ti_max) =
        if r.integrating { (4.0 / (r.gain * theta_e), 10.0 * t) } else { (4.0 * t / (r.gain * theta_e), 2.0 * t) };
    if !(kp_max.is_finite() && kp_max > 0.0) {
        return Err(TuneError::InvalidParameter {
            name: "gain box",
            value: kp_max,
            expected: "a plant whose gain and time scale size a finite box",
        });
    }
    Ok(GainBox::new([0.0; 3], [kp_max, ti_max, t])?)
}

/// The average residence time of `tf` (see the module docs).
pub fn residence_time(tf: &TransferFunction) -> f64 {
    let (num, den) = (tf.numerator(), tf.denominator());
    let den = &den[..den.len() - den.iter().rev().take_while(|&&c| c == 0.0).count()];
    // Coefficients of s¹ and s⁰ (descending storage: the last two).
    let ratio = |p: &[f64]| if p.len() >= 2 { p[p.len() - 2] / p[p.len() - 1] } else { 0.0 };
    ratio(den) - ratio(num) + tf.dead_time()
}

/// The loop rule's sampling of `tf` (see the module docs): `Δt = T/40`, shortened so that the
/// dead time is a whole number of samples, and `20 T/Δt` samples (twenty residence times).
///
/// Errors ([`TuneError::InvalidParameter`]) when `T` is not finite and above 0 (a plant whose
/// zeros lead more than its lags and delay lag), and ([`TuneError::TooLarge`]) when the run
/// would be longer than [`MAX_HORIZON`] samples (a dead time far below `T/40`).
///
/// ```
/// use pid_plant::TransferFunction;
/// use pid_tune::benchmark::sampling;
/// // The paper's plant: T = 10 + 10 s, so Δt = 0.5 s and 800 samples (400 s).
/// let paper = TransferFunction::new(&[0.3], &[25.0, 10.0, 1.0])?.with_dead_time(10.0)?;
/// assert_eq!(sampling(&paper)?, (0.5, 800));
/// // A dead time of 0.3 s and T = 2.3 s: Δt = 0.3/6 = 0.05 s (T/40 = 0.0575, shortened).
/// let tf = TransferFunction::new(&[1.0], &[2.0, 1.0])?.with_dead_time(0.3)?;
/// let (dt, horizon) = sampling(&tf)?;
/// assert_eq!(((0.3 / dt).round(), horizon), (6.0, 920));
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn sampling(tf: &TransferFunction) -> Result<(f64, usize)> {
    sampling_for(residence_time(tf), tf.dead_time())
}

/// A time scale to sample `tf` by (seconds): its average residence time (see the module docs),
/// unless that is not above 0 or shorter than some complex pole's `1/|p|`; then the sum of
/// `1/|p|` over its non-zero poles plus the dead time, to three digits (the eigenvalues' last
/// bits are not the plant's). The same as [`residence_time`] for every plant of the batch (real
/// lags); a lightly damped pair or an unstable pole gets a scale the residence time misses. NaN
/// or `≤ 0` where neither gives one (`1/s`): [`sampling_for`] then refuses it.
///
/// ```
/// use pid_plant::TransferFunction;
/// use pid_tune::benchmark::{residence_time, time_scale};
/// let lightly_damped = TransferFunction::new(&[1.0], &[1.0, 0.01, 1.0])?;
/// assert_eq!((residence_time(&lightly_damped), time_scale(&lightly_damped)), (0.01, 2.0));
/// let lags = TransferFunction::new(&[0.3], &[25.0, 10.0, 1.0])?.with_dead_time(10.0)?;
/// assert_eq!(time_scale(&lags), residence_time(&lags));
/// assert_eq!(time_scale(&TransferFunction::new(&[1.0], &[1.0, -1.0])?), 1.0); // unstable
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn time_scale(tf: &TransferFunction) -> f64 {
    let poles = tf.poles();
    let modulus = |&(re, im): &(f64, f64)| pid_plant::modulus(re, im);
    let t = residence_time(tf);
    let complex_slower = poles.iter().any(|p| p.1 != 0.0 && modulus(p) > 0.0 && 1.0 / modulus(p) > t);
    if t.is_finite() && t > 0.0 && !complex_slower {
        return t;
    }
    let by_poles: f64 = poles.iter().map(modulus).filter(|m| *m > 0.0).map(|m| 1.0 / m).sum::<f64>() + tf.dead_time();
    if !(by_poles.is_finite() && by_poles > 0.0) {
        return by_poles;
    }
    let digits = 10f64.powi(2 - by_poles.log10().floor() as i32);
    (by_poles * digits).round() / digits
}

/// [`sampling`]'s rule for a time scale `t` of one's own choosing (seconds) and a dead time
/// `dead_time`: `Δt = t/40`, shortened so that the dead time is a whole number of samples, and
/// `20 t/Δt` samples. The same errors, with `t` for `T`.
///
/// ```
/// use pid_tune::benchmark::sampling_for;
/// // A lightly damped pair, 1/(s² + 0.01 s + 1): T = 0.01 s says nothing of its 6.3 s period;
/// // a scale of 2 s (twice 1/|p|) samples it at 0.05 s for 40 s.
/// assert_eq!(sampling_for(2.0, 0.0)?, (0.05, 800));
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn sampling_for(t: f64, dead_time: f64) -> Result<(f64, usize)> {
    if !(t.is_finite() && t > 0.0) {
        return Err(TuneError::InvalidParameter {
            name: "average residence time",
            value: t,
            expected: "finite and > 0 (lags and delay outweighing the zeros' leads)",
        });
    }
    let theta = dead_time;
    let mut dt = t / 40.0;
    if theta > 0.0 {
        dt = theta / (theta / dt).ceil().max(1.0);
    }
    let horizon = (20.0 * t / dt).round();
    if horizon > MAX_HORIZON as f64 {
        return Err(TuneError::TooLarge { what: "horizon (samples)", value: horizon, max: MAX_HORIZON });
    }
    Ok((dt, horizon as usize))
}

impl BenchmarkPlant {
    /// The plant's loop and gain box by the module's rule.
    ///
    /// ```
    /// let p = &pid_tune::benchmark::batch()?[2]; // e^{−s}/(1 + s): T = 2
    /// let (lp, b) = p.setup()?;
    /// assert_eq!((lp.dt(), lp.horizon(), lp.plant().delay_samples()), (0.05, 800, 20));
    /// assert_eq!(b.high()[1], 4.0);
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    pub fn setup(&self) -> Result<(ClosedLoop, GainBox)> {
        let t = residence_time(&self.plant);
        let r = Reduction::of(&self.plant)?;
        let (dt, horizon) = sampling(&self.plant)?;
        let u1 = if r.integrating { 1.0 / (r.gain * t) } else { 1.0 / r.gain };
        if !(u1.is_finite() && horizon > 0) {
            return Err(TuneError::InvalidParameter {
                name: "benchmark plant",
                value: t,
                expected: "a finite time scale",
            });
        }
        let bounds = gain_box(&self.plant, t, dt)?;
        let plant = DiscretePlant::new(&self.plant, dt, Discretisation::Zoh, DelayRounding::Nearest)?;
        let lp = ClosedLoop::new(
            plant,
            Saturation::new(-10.0 * u1, 10.0 * u1)?,
            PidOptions::default(),
            Profile::constant(1.0)?,
            horizon,
        )?;
        Ok((lp, bounds))
    }

    /// The plant's ISE optimum in its box: [`find_optimum`] with 250 000 grid points and the
    /// default Nelder–Mead polish (the reference every ratio of `docs/BENCHMARKS.md` divides by).
    pub fn optimum(&self) -> Result<Optimum> {
        let (lp, b) = self.setup()?;
        find_optimum(
            &lp,
            &b,
            &OptimumSearch { grid: Grid::Points(250_000), refine: Some(NelderMeadOptions::default()) },
        )
    }
}
