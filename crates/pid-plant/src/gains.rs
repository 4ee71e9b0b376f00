//! PID gains in the ideal (ISA) form, the one shape every crate of the workspace uses.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, Result};

/// Ideal-form PID gains: `u = Kp [e + (1/τI) ∫e dt + τD de/dt]`.
///
/// `Kp ≥ 0` is in the loop's units (controller output per unit of error); the integral time
/// `τI > 0` and the derivative time `τD ≥ 0` are in **seconds** (for the integral that needs
/// `IntegralSum::Rectangle`, or `Δt = 1 s` with the paper's plain sum, which counts τI in
/// samples: `docs/CLOSED_LOOP.md`); `τI = ∞` is a controller without integral action (P or PD;
/// serialised as `"ti": null`). The ideal form cannot express a controller with integral but no
/// proportional action (`Kp = 0`, `Ki > 0`). The parallel form
/// `u = Kp e + Ki ∫e dt + Kd de/dt` is derived (`Ki = Kp/τI`, `Kd = Kp τD`, see [`Gains::ki`],
/// [`Gains::kd`]) or converted from ([`Gains::from_parallel`]).
///
/// A value of this type is always valid: finite, in domain, with finite parallel gains. The
/// fields are private and deserialisation validates, so a hand-edited file cannot smuggle in
/// `τI = 0`.
///
/// ```
/// use pid_plant::{Gains, PlantError};
/// let g = Gains::new(2.0, 5.0, 1.0)?;
/// assert_eq!((g.kp(), g.ki(), g.kd()), (2.0, 0.4, 2.0));
/// assert_eq!(Gains::from_parallel(2.0, 0.4, 2.0)?, g);
/// assert!(matches!(Gains::new(2.0, 0.0, 1.0), Err(PlantError::InvalidIntegralTime { .. })));
/// let json = serde_json::to_string(&g).unwrap();
/// assert_eq!(json, r#"{"kp":2.0,"ti":5.0,"td":1.0}"#);
/// assert!(serde_json::from_str::<Gains>(r#"{"kp":2.0,"ti":-1.0,"td":1.0}"#).is_err());
/// assert!(serde_json::from_str::<Gains>(r#"{"kp":2.0,"td":1.0}"#).is_err()); // "ti" is required
/// let p_only = Gains::new(1.5, f64::INFINITY, 0.0)?;
/// assert_eq!(p_only.ki(), 0.0);
/// assert_eq!(serde_json::to_string(&p_only).unwrap(), r#"{"kp":1.5,"ti":null,"td":0.0}"#);
/// # Ok::<(), PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GainsRepr", into = "GainsRepr")]
pub struct Gains {
    kp: f64,
    ti: f64,
    td: f64,
}

/// The serialised form of [`Gains`]: `{"kp", "ti", "td"}`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GainsRepr {
    kp: f64,
    /// `None` (JSON `null`): no integral action, `τI = ∞`. Required: a missing key is an error,
    /// not a controller without integral action.
    #[serde(deserialize_with = "required_nullable")]
    ti: Option<f64>,
    td: f64,
}

/// An `Option` that must be present (possibly `null`): with `deserialize_with` serde makes the
/// field required.
fn required_nullable<'de, D: serde::Deserializer<'de>>(d: D) -> core::result::Result<Option<f64>, D::Error> {
    Option::<f64>::deserialize(d)
}

impl TryFrom<GainsRepr> for Gains {
    type Error = PlantError;
    fn try_from(r: GainsRepr) -> Result<Self> {
        Gains::new(r.kp, r.ti.unwrap_or(f64::INFINITY), r.td)
    }
}

impl From<Gains> for GainsRepr {
    fn from(g: Gains) -> Self {
        GainsRepr { kp: g.kp, ti: g.ti.is_finite().then_some(g.ti), td: g.td }
    }
}

fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 { Ok(value) } else { Err(PlantError::InvalidGain { name, value }) }
}

/// The largest `Kp`, `Ki = Kp/τI` (1/s), `Kd = Kp τD` (s) and `τD` (s) a [`Gains`] may have: 10¹²
/// in its units, where the loop's divergence bound ([`crate::DIVERGENCE_BOUND`]) also lies.
pub const MAX_GAIN: f64 = 1e12;

impl Gains {
    /// Validated ideal-form gains: finite `Kp ≥ 0`, `τI > 0` (it divides; `+∞` for no integral
    /// action), finite `τD ≥ 0`, and finite derived gains `Kp/τI`, `Kp τD` (a τI of `1e-320`
    /// would make `Ki` infinite); each of `Kp`, `Ki`, `Kd`, `τD` at most [`MAX_GAIN`].
    pub fn new(kp: f64, ti: f64, td: f64) -> Result<Self> {
        non_negative("kp", kp)?;
        non_negative("td", td)?;
        if ti.is_nan() || ti <= 0.0 {
            return Err(PlantError::InvalidIntegralTime { value: ti });
        }
        // `−0` is 0 (so that it prints and serialises as 0).
        let g = Self { kp: kp + 0.0, ti, td: td + 0.0 };
        non_negative("ki = kp/ti", g.ki())?;
        non_negative("kd = kp*td", g.kd())?;
        for (name, v) in [("kp", kp), ("td", td), ("ki = kp/ti", g.ki()), ("kd = kp*td", g.kd())] {
            if v > MAX_GAIN {
                return Err(PlantError::InvalidParameter {
                    name,
                    value: v,
                    expected: "at most pid_plant::MAX_GAIN = 1e12 in its units: beyond it a controller only switches \
                               between its limits, and its terms overflow",
                });
            }
        }
        Ok(g)
    }

    /// Gains past [`MAX_GAIN`], for the batch's tests of overflowing arithmetic (which no
    /// validated gains reach, and which the kernels still must match the scalar loop on).
    #[cfg(test)]
    pub(crate) fn unchecked(kp: f64, ti: f64, td: f64) -> Self {
        Self { kp, ti, td }
    }

    /// From the parallel form `Kp e + Ki ∫e dt + Kd de/dt` (`Ki` in 1/s, `Kd` in s):
    /// `τI = Kp/Ki` (`∞` for `Ki = 0`), `τD = Kd/Kp`. The ideal form needs `Kp > 0`.
    pub fn from_parallel(kp: f64, ki: f64, kd: f64) -> Result<Self> {
        non_negative("kd", kd)?;
        non_negative("ki", ki)?;
        if !(kp.is_finite() && kp > 0.0) {
            return Err(PlantError::InvalidParameter {
                name: "kp",
                value: kp,
                expected: "Kp > 0 (the ideal form carries Ki and Kd through Kp)",
            });
        }
        Self::new(kp, if ki > 0.0 { kp / ki } else { f64::INFINITY }, kd / kp)
    }

    /// Proportional gain `Kp`.
    pub fn kp(&self) -> f64 {
        self.kp
    }
    /// Integral (reset) time `τI`, seconds (`∞`: no integral action).
    pub fn ti(&self) -> f64 {
        self.ti
    }
    /// Derivative time `τD`, seconds.
    pub fn td(&self) -> f64 {
        self.td
    }
    /// Parallel integral gain `Ki = Kp/τI` (per second).
    pub fn ki(&self) -> f64 {
        self.kp / self.ti
    }
    /// Parallel derivative gain `Kd = Kp τD` (seconds).
    pub fn kd(&self) -> f64 {
        self.kp * self.td
    }
    /// `[Kp, τI, τD]`, the coordinates of a point of a [`crate::GainBox`].
    pub fn to_array(&self) -> [f64; 3] {
        [self.kp, self.ti, self.td]
    }
}

impl fmt::Display for Gains {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = f.precision().unwrap_or(4);
        // Fixed to `p` decimals, unless that would print a nonzero value as 0 or take more
        // than nine digits before the point: then in scientific notation.
        let num = |v: f64| {
            if v != 0.0 && (v.abs() < 0.5 * 10f64.powi(-(p as i32)) || v.abs() >= 1e9) {
                format!("{v:.p$e}")
            } else {
                format!("{v:.p$}")
            }
        };
        write!(f, "Kp = {}, τI = {} s, τD = {} s", num(self.kp), num(self.ti), num(self.td))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_never_prints_a_nonzero_gain_as_zero_nor_a_negative_zero() {
        let tiny = Gains::new(1e-300, 2.5, 3e-7).unwrap();
        assert_eq!(format!("{tiny}"), "Kp = 1.0000e-300, τI = 2.5000 s, τD = 3.0000e-7 s");
        assert_eq!(format!("{tiny:.2}"), "Kp = 1.00e-300, τI = 2.50 s, τD = 3.00e-7 s");
        let huge = Gains::new(2e11, 1e10, 0.0).unwrap();
        assert_eq!(format!("{huge}"), "Kp = 2.0000e11, τI = 1.0000e10 s, τD = 0.0000 s");
        let zero = Gains::new(-0.0, 1.0, -0.0).unwrap();
        assert_eq!(format!("{zero}"), "Kp = 0.0000, τI = 1.0000 s, τD = 0.0000 s");
        assert!(zero.kp().is_sign_positive() && zero.td().is_sign_positive());
        assert_eq!(
            format!("{}", Gains::new(1.23456, 10.0, 0.5).unwrap()),
            "Kp = 1.2346, τI = 10.0000 s, τD = 0.5000 s"
        );
    }
}
