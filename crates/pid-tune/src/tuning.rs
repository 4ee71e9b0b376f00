//! Classical PID tuning rules on low-order models, and Skogestad's half rule to get those models
//! ([`Reduction`]: repeated poles, zeros in either half-plane, an integrator, a complex pair).
//!
//! Every rule returns ideal-form [`Gains`] (τI and τD in seconds); a rule stated in series
//! (interacting) form is converted with `Kp = Kc(1 + τD/τI)`, `τI' = τI + τD`,
//! `τD' = τI τD/(τI + τD)`. Notation: process gain `K`, time constant(s) `τ`, dead time `θ`.
//!
//! | rule | model | formula | source |
//! |---|---|---|---|
//! | SIMC | SOPDT | `Kc = τ₁/(K(τc+θ))`, `τI = min(τ₁, 4(τc+θ))`, `τD = τ₂` (series), `τc = θ` by default | Skogestad, *J. Process Control* 13 (2003) |
//! | SIMC, integrating | IPDT | `Kc = 1/(K'(τc+θ))`, `τI = 4(τc+θ)`, `τD = τ` (series) | the same |
//! | SIMC, complex poles | underdamped SOPDT | `Kc = 2ζτ₀/(K(τc+θ))`, `τI = min(2ζτ₀, 4(τc+θ))`, `τD = τ₀/(2ζ)` | the same |
//! | IMC | FOPDT | `Kp = (2τ+θ)/(K(2λ+θ))`, `τI = τ+θ/2`, `τD = τθ/(2τ+θ)`, `λ = θ` by default | Rivera, Morari & Skogestad, *Ind. Eng. Chem. Process Des. Dev.* 25 (1986) |
//! | AMIGO | FOPDT | `Kp = (0.2 + 0.45 τ/θ)/K`, `τI = θ(0.4θ+0.8τ)/(θ+0.1τ)`, `τD = 0.5θτ/(0.3θ+τ)` (weights b = c = 1) | Åström & Hägglund, *J. Process Control* 14 (2004) |
//! | Ziegler–Nichols (step) | FOPDT or IPDT | `Kp = 1.2/a` with `a = Kθ/τ` (or `K'L`, `L = θ + τ`), `τI = 2L`, `τD = L/2` | Ziegler & Nichols, *Trans. ASME* 64 (1942) |
//! | Cohen–Coon | FOPDT | `Kp = (τ/(Kθ))(4/3 + θ/(4τ))`, `τI = θ(32+6θ/τ)/(13+8θ/τ)`, `τD = 4θ/(11+2θ/τ)` | Cohen & Coon, *Trans. ASME* 75 (1953) |
//!
//! ```
//! use pid_plant::paper;
//! use pid_tune::tuning::Rule;
//! let g = Rule::Simc { tau_c: None }.gains(&paper::plant()?)?;
//! // SOPDT (K, τ₁, τ₂, θ) = (0.3, 5, 5, 10), τc = 10: Kc = 5/6, τI = 5, τD = 5 (series).
//! assert!((g.kp() - 5.0 / 3.0).abs() < 1e-6 && (g.ti() - 10.0).abs() < 1e-6 && (g.td() - 2.5).abs() < 1e-6);
//! # Ok::<(), pid_tune::TuneError>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError};
use pid_plant::Gains;
use pid_plant::{TransferFunction, modulus};

/// First order plus dead time `K e^{−θs}/(τs + 1)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fopdt {
    /// Process gain `K`.
    pub gain: f64,
    /// Time constant `τ` (s).
    pub tau: f64,
    /// Dead time `θ` (s).
    pub theta: f64,
}

/// Second order plus dead time `K e^{−θs}/((τ₁s + 1)(τ₂s + 1))`, `τ₁ ≥ τ₂ ≥ 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sopdt {
    /// Process gain `K`.
    pub gain: f64,
    /// Dominant time constant `τ₁` (s).
    pub tau1: f64,
    /// Second time constant `τ₂` (s).
    pub tau2: f64,
    /// Dead time `θ` (s).
    pub theta: f64,
}

/// Integrating plus dead time `K' e^{−θs}/(s(τs + 1))` (`τ = 0`: an integrator with delay).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ipdt {
    /// Integrating gain `K'` (output rate per unit input, 1/s).
    pub gain: f64,
    /// Lag `τ` (s).
    pub tau: f64,
    /// Dead time `θ` (s).
    pub theta: f64,
}

/// Underdamped second order plus dead time `K e^{−θs}/(τ₀²s² + 2ζτ₀s + 1)`, `0 < ζ < 1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Underdamped {
    /// Process gain `K`.
    pub gain: f64,
    /// Natural period `τ₀ = 1/ω₀` (s).
    pub tau0: f64,
    /// Damping ratio `ζ`.
    pub zeta: f64,
    /// Dead time `θ` (s).
    pub theta: f64,
}

/// A plant taken apart for Skogestad's half rule: its gain, real time constants, a complex pair,
/// an integrator, and the dead time that right-half-plane zeros add.
///
/// Poles and zeros are computed as eigenvalues, then **clustered**: a repeated pole such as
/// `1/(s+1)⁸` comes out of any root finder as a ring of radius ≈ ε^{1/8} ≈ 1 % around −1, and
/// roots within 5 % of each other are replaced by their mean (a symmetric function of the
/// roots, computed accurately). Left-half-plane zeros `(T₀s + 1)` are cancelled against the
/// nearest denominator time constant `τ₀` by Skogestad's rules: `T₀/τ₀` (for `T₀ ≥ τ₀ ≥ θ`),
/// `T₀/θ` (`T₀ ≥ θ ≥ τ₀`), `1` (`θ ≥ T₀ ≥ τ₀`), `T₀/τ₀` (`τ₀ ≥ T₀ ≥ 5θ`), and
/// `(τ̃₀/τ₀)/((τ̃₀ − T₀)s + 1)` with `τ̃₀ = min(τ₀, 5θ)` otherwise; a right-half-plane zero
/// `(−T₀s + 1)` adds `T₀` to the dead time.
///
/// ```
/// use pid_plant::TransferFunction;
/// use pid_tune::tuning::Reduction;
/// // (1 − 0.5 s)/(s + 1)³: three equal lags, and a zero that acts as 0.5 s of dead time.
/// let g = TransferFunction::new(&[-0.5, 1.0], &[1.0, 3.0, 3.0, 1.0])?;
/// let r = Reduction::of(&g)?;
/// assert_eq!((r.taus.len(), r.integrating), (3, false));
/// assert!(r.taus.iter().all(|t| (t - 1.0).abs() < 1e-9) && (r.theta - 0.5).abs() < 1e-9);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reduction {
    /// `K` (self-regulating) or `K'` (integrating), after the zeros' factors; `> 0`.
    pub gain: f64,
    /// One pole at `s = 0`.
    pub integrating: bool,
    /// Real time constants, largest first.
    pub taus: Vec<f64>,
    /// A complex pole pair as `(τ₀, ζ)`.
    pub complex: Option<(f64, f64)>,
    /// Dead time plus the right-half-plane zeros' time constants (s).
    pub theta: f64,
}

/// What a rule's default closed-loop time constant is called when it is the model's dead time and
/// the model has none: the caller gave no `τc` (`λ`), so the error names its default.
const DEFAULT_TAU_C: &str = "tau_c (by default the model's dead time θ, which is 0 here: give tau_c)";
/// See [`DEFAULT_TAU_C`].
const DEFAULT_LAMBDA: &str = "lambda (by default the model's dead time θ, which is 0 here: give lambda)";

/// Roots within this relative distance of each other are one (repeated) root.
const CLUSTER: f64 = 0.05;

/// The roots of a polynomial (descending powers), clustered: `(re, im)` means with multiplicities.
fn clustered_roots(coeffs: &[f64]) -> Result<Vec<((f64, f64), usize)>> {
    if coeffs.len() < 2 {
        return Ok(Vec::new());
    }
    // A perfect power a₀ (s − c)ⁿ: any root finder returns its n-fold root as a ring of radius
    // about |c| ε^{1/n} (a third of |c| for n = 30), too wide to cluster and complex where the
    // root is real; its coefficients say it exactly.
    if let Some(c) = perfect_power(coeffs) {
        return Ok(vec![((c, 0.0), coeffs.len() - 1)]);
    }
    let mut roots = TransferFunction::new(&[1.0], coeffs)?.poles();
    roots.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    // Each cluster: its members and its first member (the one others are compared with).
    type Cluster = (Vec<(f64, f64)>, (f64, f64));
    let mut clusters: Vec<Cluster> = Vec::new();
    for r in roots {
        let near = |c: (f64, f64)| {
            let (dr, di) = (r.0 - c.0, r.1 - c.1);
            modulus(dr, di) <= CLUSTER * modulus(r.0, r.1).max(modulus(c.0, c.1))
        };
        match clusters.iter_mut().find(|(_, first)| near(*first)) {
            Some((members, _)) => members.push(r),
            None => clusters.push((vec![r], r)),
        }
    }
    Ok(clusters
        .into_iter()
        .map(|(m, _)| {
            let n = m.len() as f64;
            let mean = (m.iter().map(|r| r.0).sum::<f64>() / n, m.iter().map(|r| r.1).sum::<f64>() / n);
            let real = mean.1.abs() <= 1e-6 * modulus(mean.0, mean.1);
            ((mean.0, if real { 0.0 } else { mean.1 }), m.len())
        })
        .collect())
}

/// `c` if `coeffs` (descending powers, degree `n ≥ 2`) are those of `a₀ (s − c)ⁿ` to 10⁻⁹
/// relative, coefficient by coefficient.
fn perfect_power(coeffs: &[f64]) -> Option<f64> {
    let n = coeffs.len().checked_sub(1).filter(|&n| n >= 2)?;
    let a0 = coeffs[0];
    let c = -coeffs[1] / (n as f64 * a0);
    // a₀ C(n, k) (−c)^k, k = 0 … n.
    let (mut binomial, mut power) = (1.0f64, 1.0f64);
    for (k, &have) in coeffs.iter().enumerate() {
        let want = a0 * binomial * power;
        if !want.is_finite() || (have - want).abs() > 1e-9 * want.abs() {
            return None;
        }
        binomial = binomial * (n - k) as f64 / (k + 1) as f64;
        power *= -c;
    }
    (c.is_finite() && c != 0.0).then_some(c)
}

impl Reduction {
    /// Takes `tf` apart, or says why no rule here covers it.
    pub fn of(tf: &TransferFunction) -> Result<Self> {
        let not = |reason| Err(TuneError::NotReducible { reason });
        let (num, den) = (tf.numerator(), tf.denominator());
        // Poles at s = 0: exact zero coefficients at the end of the denominator.
        let at_origin = den.iter().rev().take_while(|&&c| c == 0.0).count();
        if at_origin > 1 {
            return not("the plant has more than one pole at s = 0; no rule here covers it");
        }
        if num.last() == Some(&0.0) {
            return not("the plant has a zero at s = 0 (it differentiates: no steady-state gain)");
        }
        let den = &den[..den.len() - at_origin];
        let mut taus = Vec::new();
        let mut complex = None;
        for ((re, im), m) in clustered_roots(den)? {
            if re >= -1e-12 * modulus(re, im) {
                return not("the plant is unstable (a pole in the closed right half-plane)");
            }
            if im == 0.0 {
                taus.extend(core::iter::repeat_n(-1.0 / re, m));
            } else if im > 0.0 {
                if complex.is_some() || m > 1 {
                    return not(
                        "the plant has more than one pair of complex poles as computed (a pole repeated many times comes \
                         out of any root finder as a ring of complex roots); no rule here covers it: give a lower-order \
                         model, a SOPDT say",
                    );
                }
                let w0 = modulus(re, im);
                complex = Some((1.0 / w0, -re / w0));
            }
        }
        let mut theta = tf.dead_time();
        let mut lhp = Vec::new();
        for ((re, im), m) in clustered_roots(num)? {
            if im != 0.0 {
                return not("the plant has complex zeros; the half rule does not cover them");
            }
            if re > 0.0 {
                theta += m as f64 / re; // (−T₀s + 1) ≈ e^{−T₀s}
            } else {
                lhp.extend(core::iter::repeat_n(-1.0 / re, m));
            }
        }
        let mut gain = num[num.len() - 1] / den[den.len() - 1];
        if gain.is_nan() || gain <= 0.0 {
            return not("the rules here need a positive process gain (a direct-acting plant)");
        }
        taus.sort_by(|a, b| b.total_cmp(a));
        for t0 in lhp {
            let Some(k) =
                (0..taus.len()).min_by(|&a, &b| (taus[a] / t0).ln().abs().total_cmp(&(taus[b] / t0).ln().abs()))
            else {
                return not("a left-half-plane zero has no real time constant to cancel against");
            };
            let tau0 = taus.remove(k);
            // The effective delay of the rest, by the first-order half rule.
            let th = theta + taus.get(1).map_or(0.0, |t| t / 2.0) + taus.iter().skip(2).sum::<f64>();
            let (factor, lag) = if t0 >= tau0 {
                if tau0 >= th {
                    (t0 / tau0, None)
                } else if t0 >= th {
                    (t0 / th, None)
                } else {
                    (1.0, None)
                }
            } else if t0 >= 5.0 * th {
                (t0 / tau0, None)
            } else {
                let tilde = tau0.min(5.0 * th);
                (tilde / tau0, Some(tilde - t0))
            };
            gain *= factor;
            if let Some(l) = lag.filter(|&l| l > 0.0) {
                taus.push(l);
                taus.sort_by(|a, b| b.total_cmp(a));
            }
        }
        Ok(Self { gain, integrating: at_origin == 1, taus, complex, theta })
    }

    fn self_regulating(&self) -> Result<()> {
        if self.integrating {
            return Err(TuneError::NotReducible {
                reason: "the plant is integrating (a pole at s = 0); this rule needs a self-regulating plant",
            });
        }
        if self.complex.is_some() {
            return Err(TuneError::NotReducible {
                reason: "the plant has complex poles; of the rules here only SIMC's second-order rule covers them",
            });
        }
        if self.taus.is_empty() {
            return Err(TuneError::NotReducible { reason: "a static gain has no time constant" });
        }
        Ok(())
    }
}

impl Fopdt {
    /// Skogestad's half rule: `τ = τ₁ + τ₂/2`, `θ = θ₀ + τ₂/2 + Σ_{i≥3} τᵢ` (after
    /// [`Reduction::of`]).
    pub fn half_rule(tf: &TransferFunction) -> Result<Self> {
        let r = Reduction::of(tf)?;
        r.self_regulating()?;
        let t = &r.taus;
        let t2 = t.get(1).copied().unwrap_or(0.0);
        let rest: f64 = t.iter().skip(2).sum();
        Ok(Self { gain: r.gain, tau: t[0] + t2 / 2.0, theta: r.theta + t2 / 2.0 + rest })
    }
}

impl Sopdt {
    /// Skogestad's half rule to second order: `τ₂' = τ₂ + τ₃/2`, `θ = θ₀ + τ₃/2 + Σ_{i≥4} τᵢ`.
    pub fn half_rule(tf: &TransferFunction) -> Result<Self> {
        let r = Reduction::of(tf)?;
        r.self_regulating()?;
        let t = &r.taus;
        let get = |i: usize| t.get(i).copied().unwrap_or(0.0);
        let rest: f64 = t.iter().skip(3).sum();
        Ok(Self { gain: r.gain, tau1: t[0], tau2: get(1) + get(2) / 2.0, theta: r.theta + get(2) / 2.0 + rest })
    }
}

impl Ipdt {
    /// The half rule for an integrating plant (the integrator is the dominant "time constant"):
    /// `τ = τ₁ + τ₂/2`, `θ = θ₀ + τ₂/2 + Σ_{i≥3} τᵢ` over the lags.
    ///
    /// ```
    /// use pid_plant::TransferFunction;
    /// use pid_tune::tuning::Ipdt;
    /// let g = TransferFunction::new(&[0.2], &[5.0, 1.0, 0.0])?.with_dead_time(3.0)?; // 0.2 e^{−3s}/(s(5s+1))
    /// let m = Ipdt::half_rule(&g)?;
    /// assert!((m.gain - 0.2).abs() < 1e-12 && (m.tau - 5.0).abs() < 1e-9 && m.theta == 3.0);
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    pub fn half_rule(tf: &TransferFunction) -> Result<Self> {
        let r = Reduction::of(tf)?;
        if !r.integrating {
            return Err(TuneError::NotReducible { reason: "the plant is not integrating" });
        }
        if r.complex.is_some() {
            return Err(TuneError::NotReducible { reason: "an integrating plant with complex poles is not covered" });
        }
        let t = &r.taus;
        let t2 = t.get(1).copied().unwrap_or(0.0);
        let rest: f64 = t.iter().skip(2).sum();
        Ok(Self { gain: r.gain, tau: t.first().map_or(0.0, |t1| t1 + t2 / 2.0), theta: r.theta + t2 / 2.0 + rest })
    }
}

impl Underdamped {
    /// The complex pair of `tf` with its gain; the real lags are added to the dead time.
    pub fn of(tf: &TransferFunction) -> Result<Self> {
        let r = Reduction::of(tf)?;
        let Some((tau0, zeta)) = r.complex.filter(|_| !r.integrating) else {
            return Err(TuneError::NotReducible { reason: "the plant has no complex pole pair" });
        };
        Ok(Self { gain: r.gain, tau0, zeta, theta: r.theta + r.taus.iter().sum::<f64>() })
    }
}

/// A classical tuning rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Rule {
    /// Skogestad's SIMC on the half-rule SOPDT; `tau_c` defaults to `θ`.
    Simc {
        /// Desired closed-loop time constant `τc` (s).
        tau_c: Option<f64>,
    },
    /// Rivera–Morari–Skogestad IMC-PID on the half-rule FOPDT; `lambda` defaults to `θ`.
    Imc {
        /// IMC filter time constant `λ` (s).
        lambda: Option<f64>,
    },
    /// Åström–Hägglund AMIGO on the half-rule FOPDT.
    Amigo,
    /// Ziegler–Nichols open-loop (reaction-curve) rule on the half-rule FOPDT.
    ZieglerNichols,
    /// Cohen–Coon on the half-rule FOPDT.
    CohenCoon,
}

impl Rule {
    /// Every rule with its default parameters, in a fixed order.
    pub const ALL: [Rule; 5] =
        [Rule::Simc { tau_c: None }, Rule::Imc { lambda: None }, Rule::Amigo, Rule::ZieglerNichols, Rule::CohenCoon];

    /// A short stable name (`"simc"`, `"imc"`, `"amigo"`, `"ziegler_nichols"`, `"cohen_coon"`).
    pub fn name(&self) -> &'static str {
        match self {
            Rule::Simc { .. } => "simc",
            Rule::Imc { .. } => "imc",
            Rule::Amigo => "amigo",
            Rule::ZieglerNichols => "ziegler_nichols",
            Rule::CohenCoon => "cohen_coon",
        }
    }
}

fn positive(name: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(TuneError::InvalidParameter { name, value: v, expected: "a finite value > 0" })
    }
}

/// Series (interacting) `Kc (1 + 1/(τI s))(1 + τD s)` to the ideal form:
/// `Kp = Kc(1 + τD/τI)`, `τI' = τI + τD`, `τD' = τI τD/(τI + τD)`.
///
/// ```
/// let g = pid_tune::tuning::series_to_ideal(1.0, 4.0, 1.0)?;
/// assert_eq!(g.to_array(), [1.25, 5.0, 0.8]);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn series_to_ideal(kc: f64, ti: f64, td: f64) -> Result<Gains> {
    Ok(Gains::new(kc * (1.0 + td / ti), ti + td, ti * td / (ti + td))?)
}

impl Rule {
    /// The rule's ideal-form gains for `plant`.
    ///
    /// Errors with [`TuneError::NotReducible`] naming the reason when the plant is outside the
    /// rule's model (see [`Reduction::of`]: unstable, more than one integrator or complex pair,
    /// complex zeros, a non-positive gain; an integrating or complex-pole plant for the
    /// first-order rules), and [`TuneError::InvalidParameter`] when a rule needs a dead time
    /// `θ > 0` (and `τc = θ` by default for SIMC) or a parameter is out of domain.
    pub fn gains(&self, plant: &TransferFunction) -> Result<Gains> {
        match *self {
            Rule::Simc { tau_c } => {
                let r = Reduction::of(plant)?;
                if r.integrating {
                    // k' e^{−θs}/(s(τ₂s + 1)): Kc = 1/(k'(τc + θ)), τI = 4(τc + θ), τD = τ₂ (series).
                    let m = Ipdt::half_rule(plant)?;
                    let tau_c = match tau_c {
                        Some(t) => positive("tau_c", t)?,
                        None => positive(DEFAULT_TAU_C, m.theta)?,
                    };
                    let (kc, ti) = (1.0 / (m.gain * (tau_c + m.theta)), 4.0 * (tau_c + m.theta));
                    return if m.tau > 0.0 { series_to_ideal(kc, ti, m.tau) } else { Ok(Gains::new(kc, ti, 0.0)?) };
                }
                if r.complex.is_some() {
                    // k e^{−θs}/(τ₀²s² + 2ζτ₀s + 1): Kc = 2ζτ₀/(k(τc + θ)), τI = min(2ζτ₀, 4(τc + θ)),
                    // τD = τ₀/(2ζ), ideal form.
                    let m = Underdamped::of(plant)?;
                    let tau_c = match tau_c {
                        Some(t) => positive("tau_c", t)?,
                        None => positive(DEFAULT_TAU_C, m.theta)?,
                    };
                    let kc = 2.0 * m.zeta * m.tau0 / (m.gain * (tau_c + m.theta));
                    return Ok(Gains::new(
                        kc,
                        (2.0 * m.zeta * m.tau0).min(4.0 * (tau_c + m.theta)),
                        m.tau0 / (2.0 * m.zeta),
                    )?);
                }
                let m = Sopdt::half_rule(plant)?;
                let tau_c = match tau_c {
                    Some(t) => positive("tau_c", t)?,
                    None => positive(DEFAULT_TAU_C, m.theta)?,
                };
                let kc = m.tau1 / (m.gain * (tau_c + m.theta));
                let ti = m.tau1.min(4.0 * (tau_c + m.theta));
                if m.tau2 > 0.0 { series_to_ideal(kc, ti, m.tau2) } else { Ok(Gains::new(kc, ti, 0.0)?) }
            }
            Rule::Imc { lambda } => {
                let m = Fopdt::half_rule(plant)?;
                let lambda = match lambda {
                    Some(l) => positive("lambda", l)?,
                    None => positive(DEFAULT_LAMBDA, m.theta)?,
                };
                let (k, t, th) = (m.gain, m.tau, m.theta);
                Ok(Gains::new((2.0 * t + th) / (k * (2.0 * lambda + th)), t + th / 2.0, t * th / (2.0 * t + th))?)
            }
            Rule::Amigo => {
                let m = Fopdt::half_rule(plant)?;
                let (k, t, l) = (m.gain, m.tau, positive("theta", m.theta)?);
                Ok(Gains::new(
                    (0.2 + 0.45 * t / l) / k,
                    l * (0.4 * l + 0.8 * t) / (l + 0.1 * t),
                    0.5 * l * t / (0.3 * l + t),
                )?)
            }
            Rule::ZieglerNichols => {
                // The reaction curve's slope times delay: a = Kθ/τ (self-regulating), a = K'θ
                // (integrating); Kp = 1.2/a.
                if Reduction::of(plant)?.integrating {
                    let m = Ipdt::half_rule(plant)?;
                    let l = positive("theta", m.theta + m.tau)?;
                    return Ok(Gains::new(1.2 / (m.gain * l), 2.0 * l, 0.5 * l)?);
                }
                let m = Fopdt::half_rule(plant)?;
                let l = positive("theta", m.theta)?;
                Ok(Gains::new(1.2 * m.tau / (m.gain * l), 2.0 * l, 0.5 * l)?)
            }
            Rule::CohenCoon => {
                let m = Fopdt::half_rule(plant)?;
                let (k, t, l) = (m.gain, m.tau, positive("theta", m.theta)?);
                let r = l / t;
                Ok(Gains::new(
                    (t / (k * l)) * (4.0 / 3.0 + r / 4.0),
                    l * (32.0 + 6.0 * r) / (13.0 + 8.0 * r),
                    4.0 * l / (11.0 + 2.0 * r),
                )?)
            }
        }
    }
}
