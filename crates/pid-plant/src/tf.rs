//! Continuous-time transfer functions with dead time and their state-space realisation.

use faer::Mat;
use serde::{Deserialize, Serialize};

use crate::error::{PlantError, Result};

/// A continuous SISO transfer function `G(s) = N(s)/D(s) · e^{−θ s}`.
///
/// Coefficients are in **descending powers of `s`**, as in scipy and MATLAB:
/// `[25.0, 10.0, 1.0]` is `25 s² + 10 s + 1`. Leading zeros of the numerator are dropped (an all-zero one is an error); the
/// leading denominator coefficient must be non-zero; the function must be proper
/// (`deg N ≤ deg D`); the dead time `θ` must be finite and `≥ 0`; the order `deg D` must be at
/// most [`TransferFunction::MAX_ORDER`] ([`PlantError::TooLarge`] otherwise, also when
/// deserialising).
///
/// ```
/// use pid_plant::TransferFunction;
/// // The paper's plant: 0.3 / (25 s² + 10 s + 1) · e^{−10 s}.
/// let g = TransferFunction::new(&[0.3], &[25.0, 10.0, 1.0])?.with_dead_time(10.0)?;
/// assert_eq!(g.dc_gain(), Some(0.3));
/// assert!(g.is_stable());
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TransferFunctionRepr", into = "TransferFunctionRepr")]
pub struct TransferFunction {
    num: Vec<f64>,
    den: Vec<f64>,
    dead_time: f64,
}

/// The serialised form of a [`TransferFunction`], validated on the way in.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TransferFunctionRepr {
    num: Vec<f64>,
    den: Vec<f64>,
    #[serde(default)]
    dead_time: f64,
}

impl TryFrom<TransferFunctionRepr> for TransferFunction {
    type Error = PlantError;
    fn try_from(r: TransferFunctionRepr) -> Result<Self> {
        TransferFunction::new(&r.num, &r.den)?.with_dead_time(r.dead_time)
    }
}

impl From<TransferFunction> for TransferFunctionRepr {
    fn from(g: TransferFunction) -> Self {
        TransferFunctionRepr { num: g.num, den: g.den, dead_time: g.dead_time }
    }
}

/// `|re + i·im|`, from IEEE basic operations only, so the same bits on every platform.
///
/// `f64::hypot` is the C library's, which rounds differently on different platforms (glibc's
/// differs between x86-64 and aarch64); this one scales by the larger part first, so it neither
/// overflows nor underflows where the modulus itself does not. Within 2 ulp of glibc's `hypot`
/// (a division, `√(1 + r²)` and one product, each rounded once; tested on random arguments).
pub fn modulus(re: f64, im: f64) -> f64 {
    let (a, b) = (re.abs(), im.abs());
    if a.is_infinite() || b.is_infinite() {
        return f64::INFINITY; // even with a NaN part, as `hypot`
    }
    let (big, small) = if a >= b { (a, b) } else { (b, a) };
    if big == 0.0 || big.is_nan() || small.is_nan() {
        return big + small; // 0, or NaN
    }
    let r = small / big;
    big * (1.0 + r * r).sqrt()
}

fn check_coefficients(which: &'static str, c: &[f64]) -> Result<()> {
    if c.is_empty() {
        return Err(PlantError::EmptyCoefficients { which });
    }
    if let Some((index, &value)) = c.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PlantError::NonFiniteCoefficient { which, index, value });
    }
    Ok(())
}

impl TransferFunction {
    /// The highest order (denominator degree) a transfer function may have: 100. Its
    /// state-space realisation and discretisation hold `n × n` matrices (and `expm` costs `n³`),
    /// so a much longer denominator would exhaust memory or time; a polynomial of such a degree
    /// is numerically meaningless long before.
    pub const MAX_ORDER: usize = 100;

    /// Builds `N(s)/D(s)` from coefficients in descending powers of `s`, with no dead time.
    /// A denominator of degree above [`TransferFunction::MAX_ORDER`] is [`PlantError::TooLarge`].
    pub fn new(num: &[f64], den: &[f64]) -> Result<Self> {
        if den.len() > Self::MAX_ORDER + 1 {
            return Err(PlantError::TooLarge {
                what: "transfer function order",
                value: (den.len() - 1) as f64,
                max: Self::MAX_ORDER,
            });
        }
        check_coefficients("numerator", num)?;
        check_coefficients("denominator", den)?;
        if den[0] == 0.0 {
            return Err(PlantError::ZeroLeadingDenominator);
        }
        let Some(first) = num.iter().position(|&v| v != 0.0) else {
            return Err(PlantError::ZeroNumerator);
        };
        let num = num[first..].to_vec();
        if num.len() > den.len() {
            return Err(PlantError::ImproperTransferFunction { num_degree: num.len() - 1, den_degree: den.len() - 1 });
        }
        Ok(Self { num, den: den.to_vec(), dead_time: 0.0 })
    }

    /// Returns the same rational part with dead time `θ` seconds.
    pub fn with_dead_time(mut self, theta: f64) -> Result<Self> {
        if !(theta.is_finite() && theta >= 0.0) {
            return Err(PlantError::InvalidDeadTime { value: theta });
        }
        self.dead_time = theta;
        Ok(self)
    }

    /// A first-order-plus-dead-time model `K e^{−θ s} / (τ s + 1)`.
    ///
    /// ```
    /// let g = pid_plant::TransferFunction::fopdt(2.0, 5.0, 1.0)?;
    /// assert_eq!(g.dc_gain(), Some(2.0));
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn fopdt(gain: f64, tau: f64, theta: f64) -> Result<Self> {
        if !(tau.is_finite() && tau > 0.0) {
            return Err(PlantError::InvalidParameter {
                name: "tau",
                value: tau,
                expected: "a finite time constant > 0",
            });
        }
        Self::new(&[gain], &[tau, 1.0])?.with_dead_time(theta)
    }

    /// Numerator coefficients, descending powers of `s`.
    pub fn numerator(&self) -> &[f64] {
        &self.num
    }

    /// Denominator coefficients, descending powers of `s`.
    pub fn denominator(&self) -> &[f64] {
        &self.den
    }

    /// Dead time `θ` in seconds.
    pub fn dead_time(&self) -> f64 {
        self.dead_time
    }

    /// Order `n = deg D` (the number of states of a minimal realisation when `N`, `D` are coprime).
    pub fn order(&self) -> usize {
        self.den.len() - 1
    }

    /// `true` when `deg N < deg D` (no direct feedthrough).
    pub fn is_strictly_proper(&self) -> bool {
        self.num.len() < self.den.len()
    }

    /// Steady-state gain `G(0) = N(0)/D(0)`; `None` when `D(0) = 0` (a pole at the origin).
    pub fn dc_gain(&self) -> Option<f64> {
        let d0 = *self.den.last().unwrap_or(&0.0);
        let n0 = *self.num.last().unwrap_or(&0.0);
        (d0 != 0.0).then(|| n0 / d0)
    }

    /// Evaluates `N(s)/D(s)` (without the dead time) at a real `s`.
    pub fn eval_rational(&self, s: f64) -> f64 {
        let horner = |c: &[f64]| c.iter().fold(0.0, |acc, &v| acc * s + v);
        horner(&self.num) / horner(&self.den)
    }

    /// The frequency response `G(jω)` at `ω ≥ 0` rad/s, dead time included, as `(re, im)`.
    ///
    /// ```
    /// // e^{−s}/(s + 1) at ω = 1: |G| = 1/√2, phase −π/4 − 1 rad.
    /// let g = pid_plant::TransferFunction::fopdt(1.0, 1.0, 1.0)?;
    /// let (re, im) = g.frequency_response(1.0);
    /// assert!((re.hypot(im) - 0.5f64.sqrt()).abs() < 1e-15);
    /// assert!((im.atan2(re) + std::f64::consts::FRAC_PI_4 + 1.0).abs() < 1e-15);
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn frequency_response(&self, omega: f64) -> (f64, f64) {
        let (re, im) = self.rational_response(omega);
        let (c, s) = ((self.dead_time * omega).cos(), -(self.dead_time * omega).sin());
        (re * c - im * s, re * s + im * c)
    }

    /// `N(jω)/D(jω)`, without the dead time, as `(re, im)`.
    ///
    /// ```
    /// use pid_plant::TransferFunction;
    /// let g = TransferFunction::fopdt(1.0, 1.0, 3.0)?;     // e^{−3s}/(s + 1)
    /// assert_eq!(g.rational_response(1.0), (0.5, -0.5));  // 1/(1 + j)
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn rational_response(&self, omega: f64) -> (f64, f64) {
        // Horner in complex arithmetic: p ← p·(jω) + c.
        let horner = |c: &[f64]| c.iter().fold((0.0, 0.0), |(re, im), &v| (v - im * omega, re * omega));
        let (n, d) = (horner(&self.num), horner(&self.den));
        let dd = d.0 * d.0 + d.1 * d.1;
        ((n.0 * d.0 + n.1 * d.1) / dd, (n.1 * d.0 - n.0 * d.1) / dd)
    }

    /// Poles: the roots of `D(s)`, as `(re, im)` pairs, computed as the eigenvalues of the
    /// companion matrix.
    pub fn poles(&self) -> Vec<(f64, f64)> {
        let ss = self.state_space();
        if ss.order() == 0 {
            return Vec::new();
        }
        match ss.a.eigenvalues() {
            Ok(ev) => ev.iter().map(|z| (z.re, z.im)).collect(),
            Err(_) => Vec::new(),
        }
    }

    /// `true` when every pole has a strictly negative real part.
    pub fn is_stable(&self) -> bool {
        let poles = self.poles();
        poles.len() == self.order() && poles.iter().all(|&(re, _)| re < 0.0)
    }

    /// Controllable canonical state-space realisation of the rational part.
    ///
    /// With `D(s) = s^n + a₁ s^{n−1} + … + a_n` (after normalising by the leading coefficient)
    /// and the strictly proper remainder `b₁ s^{n−1} + … + b_n`:
    /// `A` has first row `[−a₁ … −a_n]` and ones on the sub-diagonal, `B = e₁`,
    /// `C = [b₁ … b_n]`, `D` is the feedthrough.
    pub fn state_space(&self) -> StateSpace {
        let n = self.order();
        let lead = self.den[0];
        let den: Vec<f64> = self.den.iter().map(|v| v / lead).collect();
        // Pad the numerator to n + 1 coefficients and split off the feedthrough.
        let mut num = vec![0.0; n + 1 - self.num.len()];
        num.extend(self.num.iter().map(|v| v / lead));
        let d = num[0];
        let c: Vec<f64> = (1..=n).map(|k| num[k] - d * den[k]).collect();
        let a = Mat::from_fn(n, n, |i, j| {
            if i == 0 {
                -den[j + 1]
            } else if i == j + 1 {
                1.0
            } else {
                0.0
            }
        });
        let b = Mat::from_fn(n, 1, |i, _| if i == 0 { 1.0 } else { 0.0 });
        let c = Mat::from_fn(1, n, |_, j| c[j]);
        StateSpace { a, b, c, d }
    }
}

/// A continuous state-space model `ẋ = A x + B u`, `y = C x + D u` (SISO).
///
/// ```
/// let g = pid_plant::TransferFunction::new(&[1.0], &[2.0, 1.0])?;
/// let ss = g.state_space();
/// assert_eq!(ss.order(), 1);
/// assert_eq!(ss.a[(0, 0)], -0.5);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// `n × n` state matrix.
    pub a: Mat<f64>,
    /// `n × 1` input matrix.
    pub b: Mat<f64>,
    /// `1 × n` output matrix.
    pub c: Mat<f64>,
    /// Feedthrough.
    pub d: f64,
}

impl StateSpace {
    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }
}

#[cfg(test)]
mod tests {
    use super::modulus;

    /// The number of doubles between two non-negative values.
    fn ulps(a: f64, b: f64) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn modulus_is_hypot_within_two_ulp_without_overflow_or_underflow() {
        assert_eq!(modulus(3.0, -4.0), 5.0);
        assert_eq!(modulus(-0.0, 0.0), 0.0);
        assert_eq!(modulus(0.0, -2.5), 2.5);
        assert_eq!(modulus(f64::NEG_INFINITY, f64::NAN), f64::INFINITY);
        assert!(modulus(1.0, f64::NAN).is_nan());
        // Where the squares would overflow or underflow, the scaled form does not.
        assert_eq!(ulps(modulus(3e300, 4e300), 5e300), 0);
        assert!(ulps(modulus(3e-310, 4e-310), 5e-310) <= 1);
        let mut state: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut worst = 0;
        for _ in 0..100_000 {
            // Random signs, mantissas and exponents over 2^-60 ... 2^60.
            let draw =
                |bits: u64| f64::from_bits((bits & 0x800f_ffff_ffff_ffff) | ((1023 - 60 + (bits >> 52) % 121) << 52));
            let (re, im) = (draw(next()), draw(next()));
            worst = worst.max(ulps(modulus(re, im), re.hypot(im)));
        }
        assert!(worst <= 2, "{worst} ulp");
    }
}
