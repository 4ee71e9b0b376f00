//! A test environment with a known optimum.

use crate::env::{Env, Step};
use crate::error::{Result, RlError, check_finite, check_len};
use crate::space::BoxSpace;

/// A quadratic bandit over a box: reward `r(a) = −Σ_i ((a_i − a*_i)/(high_i − low_i))²`,
/// maximal (0) at the known optimum `a*`.
///
/// The observation is the last action mapped to `[-1, 1]` (zeros after a reset), so — like the
/// PID-tuning environment — the state carries the previous attempt. Episodes are truncated
/// after `horizon` steps. `Info` is the Euclidean distance `‖a − a*‖` in box units.
///
/// ```
/// use rl_core::{Env, QuadraticBandit};
/// let mut env = QuadraticBandit::new(vec![0.0], vec![2.0], vec![0.5], 3)?;
/// env.reset(0)?;
/// let s = env.step(&[1.5])?;
/// assert_eq!((s.reward, s.info), (-0.25, 1.0));
/// # Ok::<(), rl_core::RlError>(())
/// ```
#[derive(Debug, Clone)]
pub struct QuadraticBandit {
    space: BoxSpace,
    optimum: Vec<f64>,
    horizon: usize,
    t: usize,
}

impl QuadraticBandit {
    /// A bandit over `[low, high]` with optimum `optimum` (inside the box) and episodes of `horizon ≥ 1` steps.
    pub fn new(low: Vec<f64>, high: Vec<f64>, optimum: Vec<f64>, horizon: usize) -> Result<Self> {
        let space = BoxSpace::new(low, high)?;
        check_len("QuadraticBandit optimum", space.dim(), optimum.len())?;
        if !space.contains(&optimum) {
            return Err(RlError::InvalidConfig {
                what: "bandit optimum",
                value: optimum[0],
                expected: "inside the box",
            });
        }
        if horizon == 0 {
            return Err(RlError::InvalidConfig { what: "bandit horizon", value: 0.0, expected: ">= 1" });
        }
        Ok(Self { space, optimum, horizon, t: 0 })
    }
    /// The optimum `a*`.
    pub fn optimum(&self) -> &[f64] {
        &self.optimum
    }
}

impl Env for QuadraticBandit {
    type Info = f64;
    fn observation_dim(&self) -> usize {
        self.space.dim()
    }
    fn action_space(&self) -> &BoxSpace {
        &self.space
    }
    fn reset(&mut self, _seed: u64) -> Result<Vec<f64>> {
        self.t = 0;
        Ok(vec![0.0; self.space.dim()])
    }
    fn step(&mut self, action: &[f64]) -> Result<Step<f64>> {
        check_len("QuadraticBandit::step action", self.space.dim(), action.len())?;
        check_finite("QuadraticBandit::step action", action)?;
        let (lo, hi) = (self.space.low(), self.space.high());
        let mut reward = 0.0;
        let mut dist = 0.0;
        for i in 0..action.len() {
            let w = (hi[i] - lo[i]).max(f64::MIN_POSITIVE);
            let z = (action[i] - self.optimum[i]) / w;
            reward -= z * z;
            dist += (action[i] - self.optimum[i]).powi(2);
        }
        let mut observation = vec![0.0; action.len()];
        self.space.to_unit(action, &mut observation)?;
        self.t += 1;
        Ok(Step { observation, reward, terminated: false, truncated: self.t >= self.horizon, info: dist.sqrt() })
    }
}
