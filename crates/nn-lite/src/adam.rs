//! Adam (Kingma & Ba, 2015) with bias correction, optional L2 weight decay and gradient clipping.

use serde::{Deserialize, Serialize};

use crate::error::{NnError, Result, check_shape};
use crate::mlp::{Gradients, Mlp};

/// Adam's hyperparameters.
///
/// One step, with `g` the gradient (plus `λ θ` for weight decay, as `torch.optim.Adam`) after
/// optional clipping of its global norm to `max_grad_norm`:
///
/// ```text
/// m ← β₁ m + (1 − β₁) g          v ← β₂ v + (1 − β₂) g²
/// m̂ = m / (1 − β₁ᵗ)               v̂ = v / (1 − β₂ᵗ)
/// θ ← θ − lr · m̂ / (√v̂ + ε)
/// ```
///
/// ```
/// let cfg = nn_lite::AdamConfig::new(0.02);
/// assert_eq!((cfg.beta1, cfg.beta2, cfg.eps), (0.9, 0.999, 1e-8));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay `β₁`.
    pub beta1: f64,
    /// Second-moment decay `β₂`.
    pub beta2: f64,
    /// `ε` in the denominator.
    pub eps: f64,
    /// L2 weight decay `λ` (0: none).
    pub weight_decay: f64,
    /// Clip the gradient's global L2 norm to this value first (`None`: no clipping).
    pub max_grad_norm: Option<f64>,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0, max_grad_norm: None }
    }
}

impl AdamConfig {
    /// The defaults with learning rate `lr`.
    pub fn new(lr: f64) -> Self {
        Self { lr, ..Self::default() }
    }
    /// Checks every value's domain.
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value, expected| Err(NnError::InvalidConfig { what, value, expected });
        if !(self.lr.is_finite() && self.lr >= 0.0) {
            return bad("lr", self.lr, "finite and >= 0");
        }
        if !(0.0..1.0).contains(&self.beta1) {
            return bad("beta1", self.beta1, "in [0, 1)");
        }
        if !(0.0..1.0).contains(&self.beta2) {
            return bad("beta2", self.beta2, "in [0, 1)");
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return bad("eps", self.eps, "finite and > 0");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("weight_decay", self.weight_decay, "finite and >= 0");
        }
        if let Some(c) = self.max_grad_norm
            && !(c.is_finite() && c > 0.0)
        {
            return bad("max_grad_norm", c, "finite and > 0");
        }
        Ok(())
    }
}

/// Adam's state for one parameter vector.
///
/// ```
/// use nn_lite::{Adam, AdamConfig};
/// let mut p = vec![1.0];
/// let mut opt = Adam::new(AdamConfig::new(0.1), 1)?;
/// opt.step(&mut p, &[2.0])?;
/// // First step: m̂ = g, v̂ = g², so θ moves by lr·g/(|g| + ε) ≈ lr.
/// assert!((p[0] - 0.9).abs() < 1e-7);
/// # Ok::<(), nn_lite::NnError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "AdamRepr", into = "AdamRepr")]
pub struct Adam {
    config: AdamConfig,
    m: Vec<f64>,
    v: Vec<f64>,
    t: u64,
}

/// The serialised form of [`Adam`], validated on the way in.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct AdamRepr {
    config: AdamConfig,
    m: Vec<f64>,
    v: Vec<f64>,
    t: u64,
}

impl TryFrom<AdamRepr> for Adam {
    type Error = NnError;
    fn try_from(r: AdamRepr) -> Result<Self> {
        r.config.validate()?;
        if r.m.len() != r.v.len() {
            return Err(NnError::BadState {
                reason: format!("Adam moments of lengths {} and {} (expected equal)", r.m.len(), r.v.len()),
            });
        }
        if let Some(index) = r.m.iter().position(|x| !x.is_finite()) {
            return Err(NnError::NonFinite { context: "Adam first moment", index, value: r.m[index] });
        }
        if let Some(index) = r.v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(NnError::BadState {
                reason: format!("Adam second moment {index} = {} (expected finite and >= 0)", r.v[index]),
            });
        }
        if r.t > Adam::MAX_STEPS {
            return Err(NnError::BadState {
                reason: format!("Adam step count {} (expected at most Adam::MAX_STEPS = {})", r.t, Adam::MAX_STEPS),
            });
        }
        Ok(Self { config: r.config, m: r.m, v: r.v, t: r.t })
    }
}

impl From<Adam> for AdamRepr {
    fn from(a: Adam) -> Self {
        AdamRepr { config: a.config, m: a.m, v: a.v, t: a.t }
    }
}

impl Adam {
    /// The most steps one state takes (`i32::MAX`): the bias corrections raise `β₁`, `β₂` to the
    /// power `t` as an `i32`. A deserialised state with more is refused, and [`Adam::step`]
    /// refuses the step past it.
    pub const MAX_STEPS: u64 = i32::MAX as u64;

    /// State for `n` parameters.
    pub fn new(config: AdamConfig, n: usize) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, m: vec![0.0; n], v: vec![0.0; n], t: 0 })
    }
    /// State sized for `net`.
    pub fn for_mlp(config: AdamConfig, net: &Mlp) -> Result<Self> {
        Self::new(config, net.num_params())
    }
    /// The hyperparameters.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }
    /// Changes the learning rate (schedules).
    pub fn set_lr(&mut self, lr: f64) -> Result<()> {
        AdamConfig { lr, ..self.config }.validate()?;
        self.config.lr = lr;
        Ok(())
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }
    /// Number of parameters the state is sized for.
    pub fn len(&self) -> usize {
        self.m.len()
    }
    /// `true` when sized for no parameters.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// One update of `params` with `grads`. Errors on a length mismatch ([`NnError::Shape`]), a
    /// non-finite gradient ([`NnError::NonFinite`]) or when [`Adam::MAX_STEPS`] steps have been
    /// taken ([`NnError::InvalidConfig`]); nothing is changed then.
    pub fn step(&mut self, params: &mut [f64], grads: &[f64]) -> Result<()> {
        if self.t >= Self::MAX_STEPS {
            return Err(NnError::InvalidConfig {
                what: "Adam step count",
                value: self.t as f64,
                expected: "fewer than Adam::MAX_STEPS steps taken",
            });
        }
        check_shape("Adam::step params", params.len(), 1, self.m.len(), 1)?;
        check_shape("Adam::step grads", grads.len(), 1, self.m.len(), 1)?;
        // Every gradient finite: an OR over the slice (vectorised; a loop that returns at the
        // first bad entry is not), then the first bad entry's index only when there is one.
        let all_finite = crate::dense::arch().dispatch(|| !grads.iter().fold(false, |bad, g| bad | !g.is_finite()));
        if !all_finite {
            let index = grads.iter().position(|g| !g.is_finite()).unwrap_or(0);
            return Err(NnError::NonFinite { context: "Adam gradient", index, value: grads[index] });
        }
        let c = self.config;
        // ‖g‖ only when clipping: a sum in order is a chain of dependent additions, as long as
        // the vectorised update below.
        let scale = match c.max_grad_norm {
            Some(max) => {
                let norm = grads.iter().fold(0.0, |sq, g| sq + g * g).sqrt();
                if norm > max { max / (norm + 1e-6) } else { 1.0 }
            }
            None => 1.0,
        };
        self.t += 1;
        let t = self.t as i32;
        let (bc1, bc2) = (1.0 - c.beta1.powi(t), 1.0 - c.beta2.powi(t));
        let step = c.lr / bc1;
        let inv_sqrt_bc2 = 1.0 / bc2.sqrt();
        let (m, v) = (&mut self.m, &mut self.v);
        // Compiled for the widest vector unit available (pulp's safe runtime dispatch); the
        // arithmetic is the same IEEE operations element by element, so results are identical.
        crate::dense::arch().dispatch(|| {
            for (((p, &g), m), v) in params.iter_mut().zip(grads).zip(m.iter_mut()).zip(v.iter_mut()) {
                let g = g * scale + c.weight_decay * *p;
                *m = flush(c.beta1 * *m + (1.0 - c.beta1) * g);
                *v = flush(c.beta2 * *v + (1.0 - c.beta2) * g * g);
                *p -= step * *m / (v.sqrt() * inv_sqrt_bc2 + c.eps);
            }
        });
        Ok(())
    }

    /// [`Adam::step`] on a network with its gradients.
    pub fn step_mlp(&mut self, net: &mut Mlp, grads: &Gradients) -> Result<()> {
        self.step(net.params_mut(), grads.as_slice())
    }
}

/// `x`, or a zero of its sign where `x` is subnormal (`|x| < f64::MIN_POSITIVE ≈ 2.2e-308`).
///
/// A moment whose gradient stays zero (a dead ReLU unit) decays as `β₁ᵗ`, `β₂ᵗ` into subnormal
/// range after about 7 000 steps (`0.9ᵗ < 2.2e-308`); arithmetic on subnormals takes a microcode
/// assist on many x86 cores (on an Intel Xeon, an Adam step over 6 401 parameters went from
/// 15.5 µs to 146 µs). Flushed, in safe code, to the zero it is heading to, such a value changes
/// no step by more than rounding as long as `ε ≫ √(2.2e-308) ≈ 1.5e-154` (the default is
/// `1e-8`): `lr·m/(√v + ε)` with `m` or `v` subnormal is then far below any parameter's last
/// bit. Normal numbers pass unchanged, bit for bit.
#[inline(always)]
pub(crate) fn flush(x: f64) -> f64 {
    if x.abs() < f64::MIN_POSITIVE { 0.0f64.copysign(x) } else { x }
}

/// `target ← (1 − τ) target + τ online`, `τ ∈ [0, 1]` (subnormal results flushed to 0, as
/// [`Adam::step`]'s moments).
///
/// ```
/// let mut t = vec![0.0, 10.0];
/// nn_lite::polyak_update(&mut t, &[1.0, 0.0], 0.25)?;
/// assert_eq!(t, vec![0.25, 7.5]);
/// # Ok::<(), nn_lite::NnError>(())
/// ```
pub fn polyak_update(target: &mut [f64], online: &[f64], tau: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&tau) {
        return Err(NnError::InvalidConfig { what: "tau", value: tau, expected: "in [0, 1]" });
    }
    check_shape("polyak_update", online.len(), 1, target.len(), 1)?;
    let keep = 1.0 - tau;
    crate::dense::arch().dispatch(|| {
        for (t, &o) in target.iter_mut().zip(online) {
            *t = flush(keep * *t + tau * o);
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_repr_with_step_count_past_max_steps_is_bad_state() {
        for t in [Adam::MAX_STEPS + 1, u64::MAX] {
            let r = AdamRepr { config: AdamConfig::default(), m: vec![0.0], v: vec![0.0], t };
            assert!(matches!(Adam::try_from(r), Err(NnError::BadState { .. })), "t = {t}");
        }
        let r = AdamRepr { config: AdamConfig::default(), m: vec![0.0], v: vec![0.0], t: Adam::MAX_STEPS };
        assert!(Adam::try_from(r).is_ok());
    }
}
