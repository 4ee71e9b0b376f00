//! Schedules for temperatures, exploration noise and learning rates.

use serde::{Deserialize, Serialize};

use crate::error::{Result, RlError};

/// A value as a function of a step count `t = 0, 1, …`.
///
/// | variant | `value(t)` |
/// |---|---|
/// | `Constant(v)` | `v` |
/// | `Linear { start, end, steps }` | `start + (end − start) · min(t/steps, 1)` |
/// | `Exponential { start, decay, floor }` | `max(start · (1 − decay)^t, floor)` |
/// | `InverseLinear { start, increment }` | `1 / (1/start + increment · t)` — the reciprocal grows linearly |
///
/// `InverseLinear` is how this workspace reads Table II's "1/β incremental factor": `1/β` grows
/// by `increment` per step.
///
/// ```
/// use rl_core::Schedule;
/// let beta = Schedule::InverseLinear { start: 2.0, increment: 0.005 };
/// assert_eq!(beta.value(0), 2.0);
/// assert!((1.0 / beta.value(100) - (0.5 + 0.5)).abs() < 1e-12);
/// let noise = Schedule::Exponential { start: 0.2, decay: 0.5, floor: 0.01 };
/// assert_eq!(noise.value(1), 0.1);
/// assert_eq!(noise.value(100), 0.01);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Schedule {
    /// A constant.
    Constant(f64),
    /// Linear interpolation over `steps` steps, then constant.
    Linear {
        /// Value at `t = 0`.
        start: f64,
        /// Value from `t = steps` on.
        end: f64,
        /// Length of the ramp (≥ 1).
        steps: u64,
    },
    /// Geometric decay with a floor.
    Exponential {
        /// Value at `t = 0`.
        start: f64,
        /// Fraction lost per step, in `[0, 1)`.
        decay: f64,
        /// Lower bound (≥ 0).
        floor: f64,
    },
    /// Reciprocal growing linearly.
    InverseLinear {
        /// Value at `t = 0` (> 0).
        start: f64,
        /// Increment of `1/value` per step (≥ 0).
        increment: f64,
    },
}

impl Schedule {
    /// The value at step `t`.
    pub fn value(&self, t: u64) -> f64 {
        match *self {
            Schedule::Constant(v) => v,
            Schedule::Linear { start, end, steps } => start + (end - start) * (t as f64 / steps.max(1) as f64).min(1.0),
            Schedule::Exponential { start, decay, floor } => (start * (1.0 - decay).powf(t as f64)).max(floor),
            Schedule::InverseLinear { start, increment } => 1.0 / (1.0 / start + increment * t as f64),
        }
    }

    /// Checks the parameters' domains (all finite; see the table).
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value, expected| Err(RlError::InvalidConfig { what, value, expected });
        match *self {
            Schedule::Constant(v) if !v.is_finite() => bad("schedule constant", v, "finite"),
            Schedule::Linear { start, end, steps } => {
                if !(start.is_finite() && end.is_finite()) {
                    bad("linear schedule bound", if start.is_finite() { end } else { start }, "finite")
                } else if steps == 0 {
                    bad("linear schedule steps", 0.0, ">= 1")
                } else {
                    Ok(())
                }
            }
            Schedule::Exponential { start, decay, floor } => {
                if !start.is_finite() {
                    bad("exponential schedule start", start, "finite")
                } else if !(0.0..1.0).contains(&decay) {
                    bad("exponential schedule decay", decay, "in [0, 1)")
                } else if !(floor.is_finite() && floor >= 0.0) {
                    bad("exponential schedule floor", floor, "finite and >= 0")
                } else {
                    Ok(())
                }
            }
            Schedule::InverseLinear { start, increment } => {
                if !(start.is_finite() && start > 0.0) {
                    bad("inverse-linear schedule start", start, "finite and > 0")
                } else if !(increment.is_finite() && increment >= 0.0) {
                    bad("inverse-linear schedule increment", increment, "finite and >= 0")
                } else {
                    Ok(())
                }
            }
            Schedule::Constant(_) => Ok(()),
        }
    }
}
