//! Discretisation of a transfer function into a sampled plant with an integer dead time.

use faer::Mat;
use serde::{Deserialize, Serialize};

use crate::dead_time::DeadTime;
use crate::error::{PlantError, Result, check_dt};
use crate::expm::{expm, solve};
use crate::plant::{Feedback, Plant, run_samples};
use crate::tf::{StateSpace, TransferFunction};

/// How the rational part is discretised.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// let g = TransferFunction::new(&[1.0], &[1.0, 1.0])?;
/// let zoh = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact)?;
/// let tustin = DiscretePlant::new(&g, 0.1, Discretisation::Tustin, DelayRounding::Exact)?;
/// assert!(zoh.feedthrough() == 0.0 && tustin.feedthrough() > 0.0);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Discretisation {
    /// Exact zero-order hold: `[[A_d, B_d], [0, I]] = exp([[A, B], [0, 0]] Δt)` (scipy's `zoh`).
    #[default]
    Zoh,
    /// Bilinear (Tustin) transform `s = (2/Δt)(z − 1)/(z + 1)` (scipy's `bilinear`):
    /// `A_d = (I − AΔt/2)⁻¹(I + AΔt/2)`, `B_d = (I − AΔt/2)⁻¹BΔt`, `C_d = C(I − AΔt/2)⁻¹`,
    /// `D_d = D + C(I − AΔt/2)⁻¹BΔt/2`.
    Tustin,
}

/// What to do with a dead time that is not a whole number of samples.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, PlantError, TransferFunction};
/// let g = TransferFunction::new(&[1.0], &[1.0, 1.0])?.with_dead_time(2.4)?;
/// let exact = DiscretePlant::new(&g, 1.0, Discretisation::Zoh, DelayRounding::Exact);
/// assert!(matches!(exact, Err(PlantError::FractionalDeadTime { .. })));
/// let rounded = DiscretePlant::new(&g, 1.0, Discretisation::Zoh, DelayRounding::Nearest)?;
/// assert_eq!(rounded.delay_samples(), 2);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum DelayRounding {
    /// `θ/Δt` must be an integer (within `1e-9` relative); otherwise an error.
    #[default]
    Exact,
    /// Round `θ/Δt` to the nearest integer.
    Nearest,
}

/// A sampled SISO plant `x_{n+1} = A_d x_n + B_d w_n`, `y_n = C_d x_n + D_d w_n`, whose input `w_n`
/// is its applied input delayed by `d` whole samples: `w_n = u_{n−d}` (in a loop, `u` is the
/// clamped control plus any load disturbance at the plant's input).
///
/// It is both the model (matrices, delay, `Δt`) and, as a [`Plant`], its own running state (the
/// state vector and the delay line, at rest after [`Plant::reset`]). Comparison and serialisation
/// look at the model only; deserialisation validates it like [`DiscretePlant::from_matrices`].
///
/// The matrices are stored row-major in plain vectors so that the closed-loop hot loop can run
/// without faer's dispatch; [`DiscretePlant::a_matrix`] returns a faer copy.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
/// // First order, τ = 2, K = 3, Δt = 1: a = e^{−1/2}, b = K (1 − a).
/// let g = TransferFunction::new(&[3.0], &[2.0, 1.0])?;
/// let p = DiscretePlant::new(&g, 1.0, Discretisation::Zoh, DelayRounding::Exact)?;
/// let a = (-0.5f64).exp();
/// assert!((p.a()[0] - a).abs() < 1e-15);
/// assert!((p.b()[0] * p.c()[0] - 3.0 * (1.0 - a)).abs() < 1e-14);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "DiscreteRepr", into = "DiscreteRepr")]
pub struct DiscretePlant {
    n: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    delay: usize,
    dt: f64,
    /// Running state `x_n`.
    x: Vec<f64>,
    /// Scratch of `advance`.
    tmp: Vec<f64>,
    /// The inputs on their way: `u_{n−d} … u_{n−1}`.
    line: DeadTime,
}

/// The model part of a [`DiscretePlant`], as serialised.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DiscreteRepr {
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    delay: usize,
    dt: f64,
}

impl TryFrom<DiscreteRepr> for DiscretePlant {
    type Error = PlantError;
    fn try_from(r: DiscreteRepr) -> Result<Self> {
        DiscretePlant::from_matrices(r.a, r.b, r.c, r.d, r.delay, r.dt)
    }
}

impl From<DiscretePlant> for DiscreteRepr {
    fn from(p: DiscretePlant) -> Self {
        DiscreteRepr { a: p.a, b: p.b, c: p.c, d: p.d, delay: p.delay, dt: p.dt }
    }
}

impl PartialEq for DiscretePlant {
    /// Equal models (the running state is not compared).
    fn eq(&self, other: &Self) -> bool {
        (self.n, &self.a, &self.b, &self.c, self.d, self.delay, self.dt)
            == (other.n, &other.a, &other.b, &other.c, other.d, other.delay, other.dt)
    }
}

/// The largest dead time, in samples, that a plant may carry (its delay line is allocated).
pub const MAX_DELAY_SAMPLES: usize = 1 << 24;

impl DiscretePlant {
    /// Discretises `tf` at sampling interval `dt` with the chosen method and delay rounding.
    pub fn new(tf: &TransferFunction, dt: f64, method: Discretisation, rounding: DelayRounding) -> Result<Self> {
        let dt = check_dt(dt)?;
        // The fastest pole against the sampling: beyond 10¹² per sample e^{AΔt} of an unstable
        // pole overflows and that of a stable one is all rounding.
        let fastest = tf.poles().iter().map(|&(re, im)| re.hypot(im)).fold(0.0f64, f64::max);
        if fastest * dt > 1e12 {
            return Err(PlantError::InvalidParameter {
                name: "dt × the plant's fastest pole",
                value: fastest * dt,
                expected: "at most 1e12: a sampling that slow, against the plant's fastest mode, leaves nothing of it to \
                           represent (sample faster, or drop the fast mode from the model)",
            });
        }
        let delay = delay_samples(tf.dead_time(), dt, rounding)?;
        let ss = tf.state_space();
        let (ad, bd, cd, dd) = match method {
            Discretisation::Zoh => zoh(&ss, dt)?,
            Discretisation::Tustin => tustin(&ss, dt)?,
        };
        let n = ss.order();
        let plant = Self::from_matrices(
            (0..n * n).map(|k| ad[(k / n.max(1), k % n.max(1))]).collect(),
            (0..n).map(|i| bd[(i, 0)]).collect(),
            (0..n).map(|j| cd[(0, j)]).collect(),
            dd,
            delay,
            dt,
        )?;
        // Both discretisations keep the steady-state gain exactly (s = 0 is z = 1): a sampled
        // model that does not has lost its accuracy, in the companion realisation of a
        // high-order polynomial ((s + 1)⁶⁰'s coefficients span 17 decades) or at a sampling far
        // slower than its modes, and would simulate something else, silently.
        if let Some(k) = tf.dc_gain().filter(|k| k.is_finite() && *k != 0.0) {
            let kd = crate::frequency::steady_state_gain(&plant);
            // 10⁻³: a sampling fine against the plant's poles leaves `I − A` with few digits
            // (at Δt = 10⁻¹² τ about four), where a broken realisation is wrong in the first.
            if kd.is_nan() || (kd - k).abs() > 1e-3 * k.abs() {
                return Err(PlantError::InvalidParameter {
                    name: "model order",
                    value: n as f64,
                    expected: "a model whose sampled state-space realisation keeps its steady-state gain (to 1e-3): \
                               this polynomial's coefficients span too many decades for f64; give a lower-order model \
                               (a SOPDT, say) or its factors' time constants",
                });
            }
        }
        Ok(plant)
    }

    /// Builds a plant directly from discrete matrices (`a` row-major `n × n`, `b`, `c` of length `n`).
    ///
    /// ```
    /// // y_{n} = 0.5 y_{n-1} + u_{n-1}: a pure first-order difference equation.
    /// let p = pid_plant::DiscretePlant::from_matrices(vec![0.5], vec![1.0], vec![1.0], 0.0, 0, 1.0)?;
    /// assert_eq!(p.order(), 1);
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn from_matrices(a: Vec<f64>, b: Vec<f64>, c: Vec<f64>, d: f64, delay: usize, dt: f64) -> Result<Self> {
        let dt = check_dt(dt)?;
        let n = b.len();
        if n.checked_mul(n) != Some(a.len()) || c.len() != n {
            return Err(PlantError::InvalidParameter {
                name: "matrix length",
                value: a.len() as f64,
                expected: "a of length n², b and c of length n",
            });
        }
        for (index, &value) in a.iter().chain(&b).chain(&c).chain(core::iter::once(&d)).enumerate() {
            if !value.is_finite() {
                return Err(PlantError::NonFiniteCoefficient { which: "state-space", index, value });
            }
        }
        if delay > MAX_DELAY_SAMPLES {
            return Err(PlantError::TooLarge {
                what: "dead time (samples)",
                value: delay as f64,
                max: MAX_DELAY_SAMPLES,
            });
        }
        Ok(Self { n, a, b, c, d, delay, dt, x: vec![0.0; n], tmp: vec![0.0; n], line: DeadTime::new(delay)? })
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.n
    }
    /// `A_d`, row-major.
    pub fn a(&self) -> &[f64] {
        &self.a
    }
    /// `B_d`.
    pub fn b(&self) -> &[f64] {
        &self.b
    }
    /// `C_d`.
    pub fn c(&self) -> &[f64] {
        &self.c
    }
    /// `D_d` (0 for exact ZOH of a strictly proper plant).
    pub fn feedthrough(&self) -> f64 {
        self.d
    }
    /// Dead time in whole samples, `d`.
    pub fn delay_samples(&self) -> usize {
        self.delay
    }
    /// Sampling interval `Δt` in seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// `A_d` as a faer matrix.
    pub fn a_matrix(&self) -> Mat<f64> {
        Mat::from_fn(self.n, self.n, |i, j| self.a[i * self.n + j])
    }

    /// Discrete DC gain `C (I − A_d)⁻¹ B + D`; `None` if `I − A_d` is singular (integrator).
    pub fn dc_gain(&self) -> Option<f64> {
        let n = self.n;
        let m = Mat::from_fn(n, n, |i, j| f64::from(u8::from(i == j)) - self.a[i * n + j]);
        let b = Mat::from_fn(n, 1, |i, _| self.b[i]);
        let x = solve(&m, b, "dc gain").ok()?;
        Some((0..n).map(|i| self.c[i] * x[(i, 0)]).sum::<f64>() + self.d)
    }

    /// Open-loop response to an input sequence `u` (the delay included), starting at rest.
    ///
    /// Allocates its output and works on a copy (`self` is not advanced).
    ///
    /// ```
    /// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction};
    /// let g = TransferFunction::new(&[2.0], &[1.0, 1.0])?.with_dead_time(3.0)?;
    /// let p = DiscretePlant::new(&g, 1.0, Discretisation::Zoh, DelayRounding::Exact)?;
    /// let y = p.simulate(&[1.0; 50]);
    /// assert_eq!(y[3], 0.0); // the step has not arrived yet (and ZOH has no feedthrough)
    /// assert!((y[49] - 2.0).abs() < 1e-9);
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn simulate(&self, u: &[f64]) -> Vec<f64> {
        let mut p = self.clone();
        p.reset();
        u.iter()
            .map(|&w| {
                // Open loop, y_n may see u_n itself (feedthrough without dead time).
                let y = if p.direct_feedthrough() { p.state_output() + p.d * w } else { p.output() };
                p.advance(w);
                y
            })
            .collect()
    }

    /// `C x_n`.
    fn state_output(&self) -> f64 {
        self.c.iter().zip(&self.x).map(|(c, x)| c * x).sum()
    }

    /// The loop on a plant of order `N`, with its matrices and state on the stack (in registers).
    #[inline(always)]
    fn run_fixed<const N: usize, F: Feedback>(&mut self, samples: usize, feedback: &mut F) {
        let mut k = Fixed::<N>::new(self);
        let feedthrough = self.d != 0.0;
        // The delay line as a local for the loop (an empty line allocates nothing).
        let mut line = core::mem::take(&mut self.line);
        for n in 0..samples {
            // With feedthrough, y_n sees the input already on its way, u_{n−d}.
            let w_known = if feedthrough { line.peek() } else { 0.0 };
            let Some(u) = feedback.respond(n, k.output(w_known)) else { break };
            k.advance(line.shift(u));
        }
        self.line = line;
        self.x.copy_from_slice(&k.x);
    }
}

impl Plant for DiscretePlant {
    fn dt(&self) -> f64 {
        self.dt
    }
    fn reset(&mut self) {
        self.x.fill(0.0);
        self.line.reset(self.delay);
    }
    /// `y_n = C x_n + D u_{n−d}`. With feedthrough and no dead time `y_n` needs `u_n`, which is
    /// not known yet: the output is NaN (such a plant reports [`Plant::direct_feedthrough`], and
    /// [`crate::ClosedLoop::new`] refuses it).
    #[inline]
    fn output(&self) -> f64 {
        if self.direct_feedthrough() {
            return f64::NAN;
        }
        let mut y = if self.d != 0.0 { self.d * self.line.peek() } else { 0.0 };
        for (c, x) in self.c.iter().zip(&self.x) {
            y += c * x;
        }
        y
    }
    /// Pushes `u_n` into the delay line and advances `x ← A x + B u_{n−d}`.
    #[inline]
    fn advance(&mut self, u: f64) {
        let w = self.line.shift(u);
        let n = self.n;
        for i in 0..n {
            let row = &self.a[i * n..(i + 1) * n];
            let mut acc = self.b[i] * w;
            for (a, x) in row.iter().zip(self.x.iter()) {
                acc += a * x;
            }
            self.tmp[i] = acc;
        }
        self.x.copy_from_slice(&self.tmp);
    }
    fn direct_feedthrough(&self) -> bool {
        self.d != 0.0 && self.delay == 0
    }
    fn linear(&self) -> Option<&DiscretePlant> {
        Some(self)
    }
    /// Orders 0–4 run on stack arrays the compiler keeps in registers; larger ones sample by sample.
    #[inline(always)]
    fn run<F: Feedback>(&mut self, samples: usize, feedback: &mut F) {
        match self.n {
            0 => self.run_fixed::<0, F>(samples, feedback),
            1 => self.run_fixed::<1, F>(samples, feedback),
            2 => self.run_fixed::<2, F>(samples, feedback),
            3 => self.run_fixed::<3, F>(samples, feedback),
            4 => self.run_fixed::<4, F>(samples, feedback),
            _ => run_samples(self, samples, feedback),
        }
    }
}

/// A plant of order `N` on stack arrays.
struct Fixed<const N: usize> {
    a: [[f64; N]; N],
    b: [f64; N],
    c: [f64; N],
    d: f64,
    x: [f64; N],
}

impl<const N: usize> Fixed<N> {
    fn new(p: &DiscretePlant) -> Self {
        Self {
            a: core::array::from_fn(|i| core::array::from_fn(|j| p.a[i * N + j])),
            b: core::array::from_fn(|i| p.b[i]),
            c: core::array::from_fn(|i| p.c[i]),
            d: p.d,
            x: core::array::from_fn(|i| p.x[i]),
        }
    }

    #[inline(always)]
    fn output(&self, w: f64) -> f64 {
        let mut y = self.d * w;
        for i in 0..N {
            y += self.c[i] * self.x[i];
        }
        y
    }

    #[inline(always)]
    fn advance(&mut self, w: f64) {
        let x = self.x;
        for i in 0..N {
            let mut acc = self.b[i] * w;
            for j in 0..N {
                acc += self.a[i][j] * x[j];
            }
            self.x[i] = acc;
        }
    }
}

pub(crate) fn delay_samples(theta: f64, dt: f64, rounding: DelayRounding) -> Result<usize> {
    let samples = theta / dt;
    let nearest = samples.round();
    // Refuse before converting: `as usize` would saturate silently, and the delay line is allocated.
    if nearest.is_nan() || nearest > MAX_DELAY_SAMPLES as f64 {
        return Err(PlantError::TooLarge { what: "dead time (samples)", value: samples, max: MAX_DELAY_SAMPLES });
    }
    match rounding {
        DelayRounding::Nearest => Ok(nearest as usize),
        DelayRounding::Exact if (samples - nearest).abs() <= 1e-9 * samples.max(1.0) => Ok(nearest as usize),
        DelayRounding::Exact => Err(PlantError::FractionalDeadTime { dead_time: theta, dt, samples }),
    }
}

type Discrete = (Mat<f64>, Mat<f64>, Mat<f64>, f64);

fn zoh(ss: &StateSpace, dt: f64) -> Result<Discrete> {
    let n = ss.order();
    // exp([[A, B], [0, 0]] Δt) = [[A_d, B_d], [0, 1]].
    let m = Mat::from_fn(n + 1, n + 1, |i, j| {
        if i < n && j < n {
            ss.a[(i, j)] * dt
        } else if i < n {
            ss.b[(i, 0)] * dt
        } else {
            0.0
        }
    });
    let e = expm(m.as_ref())?;
    let ad = Mat::from_fn(n, n, |i, j| e[(i, j)]);
    let bd = Mat::from_fn(n, 1, |i, _| e[(i, n)]);
    Ok((ad, bd, ss.c.clone(), ss.d))
}

fn tustin(ss: &StateSpace, dt: f64) -> Result<Discrete> {
    let n = ss.order();
    let h = dt / 2.0;
    let ident = |i: usize, j: usize| f64::from(u8::from(i == j));
    let lhs = Mat::from_fn(n, n, |i, j| ident(i, j) - h * ss.a[(i, j)]);
    // Solve for [ (I + AΔt/2) | BΔt ] and for Cᵀ through the transpose.
    let rhs = Mat::from_fn(n, n + 1, |i, j| if j < n { ident(i, j) + h * ss.a[(i, j)] } else { ss.b[(i, 0)] * dt });
    let x = solve(&lhs, rhs, "Tustin (a pole at s = 2/Δt)")?;
    let ad = Mat::from_fn(n, n, |i, j| x[(i, j)]);
    let bd = Mat::from_fn(n, 1, |i, _| x[(i, n)]);
    let lhs_t = Mat::from_fn(n, n, |i, j| lhs[(j, i)]);
    let ct = solve(&lhs_t, Mat::from_fn(n, 1, |i, _| ss.c[(0, i)]), "Tustin output map")?;
    let cd = Mat::from_fn(1, n, |_, j| ct[(j, 0)]);
    let dd = ss.d + (0..n).map(|j| ct[(j, 0)] * ss.b[(j, 0)]).sum::<f64>() * h;
    Ok((ad, bd, cd, dd))
}
