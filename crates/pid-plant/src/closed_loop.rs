//! The closed loop: plant, dead time, PID, saturation, setpoint and disturbance.

use serde::{Deserialize, Serialize};

use crate::dead_time::DeadTime;
use crate::discrete::DiscretePlant;
use crate::error::{PlantError, Result};
use crate::pid::{Pid, PidGains, PidOptions};
use crate::saturation::Saturation;

/// A piecewise-constant signal: an initial value and steps `(sample, new value)`.
///
/// ```
/// let p = pid_plant::Profile::steps(1.0, &[(10, 2.0), (20, 0.5)])?;
/// assert_eq!(p.value_at(9), 1.0);
/// assert_eq!(p.value_at(10), 2.0);
/// assert_eq!(p.value_at(25), 0.5);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    initial: f64,
    steps: Vec<(usize, f64)>,
}

impl Profile {
    /// A constant signal.
    pub fn constant(value: f64) -> Result<Self> {
        Self::steps(value, &[])
    }

    /// `initial` until the first step; each `(n, v)` sets the value `v` from sample `n` on.
    /// Steps must be finite and at strictly increasing samples.
    pub fn steps(initial: f64, steps: &[(usize, f64)]) -> Result<Self> {
        if !initial.is_finite() {
            return Err(PlantError::InvalidParameter {
                name: "profile value",
                value: initial,
                expected: "a finite value",
            });
        }
        for (k, &(n, v)) in steps.iter().enumerate() {
            if !v.is_finite() {
                return Err(PlantError::InvalidParameter {
                    name: "profile value",
                    value: v,
                    expected: "a finite value",
                });
            }
            if k > 0 && n <= steps[k - 1].0 {
                return Err(PlantError::InvalidParameter {
                    name: "profile step sample",
                    value: n as f64,
                    expected: "strictly increasing step samples",
                });
            }
        }
        Ok(Self { initial, steps: steps.to_vec() })
    }

    /// The value at sample `n`.
    pub fn value_at(&self, n: usize) -> f64 {
        self.steps.iter().take_while(|(m, _)| *m <= n).last().map_or(self.initial, |&(_, v)| v)
    }

    /// The value after the last step.
    pub fn final_value(&self) -> f64 {
        self.steps.last().map_or(self.initial, |&(_, v)| v)
    }

    /// The value at sample 0.
    pub fn initial_value(&self) -> f64 {
        self.value_at(0)
    }

    /// Iterates the values for samples `0..len` without allocating.
    fn cursor(&self) -> ProfileCursor<'_> {
        ProfileCursor { profile: self, next: 0, value: self.initial }
    }
}

struct ProfileCursor<'a> {
    profile: &'a Profile,
    next: usize,
    value: f64,
}

impl ProfileCursor<'_> {
    #[inline]
    fn at(&mut self, n: usize) -> f64 {
        while let Some(&(m, v)) = self.profile.steps.get(self.next) {
            if m > n {
                break;
            }
            self.value = v;
            self.next += 1;
        }
        self.value
    }
}

/// Where a load disturbance enters the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DisturbanceInput {
    /// Added to the plant input `w_n` (after the actuator and the dead time): a load disturbance.
    PlantInput,
    /// Added to the measured output `y_n`.
    Output,
}

/// A load disturbance: a profile and where it enters.
///
/// ```
/// use pid_plant::{Disturbance, DisturbanceInput, Profile};
/// let d = Disturbance { input: DisturbanceInput::PlantInput, profile: Profile::steps(0.0, &[(100, -5.0)])? };
/// assert_eq!(d.profile.value_at(150), -5.0);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Disturbance {
    /// Where it enters.
    pub input: DisturbanceInput,
    /// Its value per sample.
    pub profile: Profile,
}

/// The recorded signals of one closed-loop run, reused across runs (no allocation once sized).
///
/// Index `n` is sample `n` (time `n Δt`). `w` is the plant input after the dead time.
///
/// ```
/// let t = pid_plant::Trajectory::with_capacity(200);
/// assert!(t.is_empty());
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Measured output `y_n`.
    pub y: Vec<f64>,
    /// Saturated control `u_n`.
    pub u: Vec<f64>,
    /// Setpoint `y_sp,n`.
    pub y_sp: Vec<f64>,
    /// Error `e_n = y_sp,n − y_n`.
    pub e: Vec<f64>,
    x: Vec<f64>,
    tmp: Vec<f64>,
    delay: Option<DeadTime>,
}

/// One sampled plant, as the loop sees it: `y = C x + D w`, then `x ← A x + B w`.
trait Kernel {
    fn output(&self, w: f64) -> f64;
    fn advance(&mut self, w: f64);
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
            a: core::array::from_fn(|i| core::array::from_fn(|j| p.a()[i * N + j])),
            b: core::array::from_fn(|i| p.b()[i]),
            c: core::array::from_fn(|i| p.c()[i]),
            d: p.feedthrough(),
            x: [0.0; N],
        }
    }
}

impl<const N: usize> Kernel for Fixed<N> {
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

/// A plant of any order on heap slices.
struct Dynamic<'a> {
    plant: &'a DiscretePlant,
    x: &'a mut [f64],
    tmp: &'a mut [f64],
}

impl Kernel for Dynamic<'_> {
    #[inline(always)]
    fn output(&self, w: f64) -> f64 {
        self.plant.output(self.x, w)
    }
    #[inline(always)]
    fn advance(&mut self, w: f64) {
        self.plant.advance(self.x, self.tmp, w);
    }
}

impl Trajectory {
    /// An empty trajectory with room for `k` samples.
    pub fn with_capacity(k: usize) -> Self {
        Self {
            y: Vec::with_capacity(k),
            u: Vec::with_capacity(k),
            y_sp: Vec::with_capacity(k),
            e: Vec::with_capacity(k),
            ..Self::default()
        }
    }
    /// Number of recorded samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }
    /// `true` before the first run.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
}

/// Outputs beyond this magnitude count as a diverged loop.
pub const DIVERGENCE_BOUND: f64 = 1e12;

/// A plant in closed loop with a PID and an actuator clamp, simulated for `K` samples.
///
/// The convention (documented in the crate root): start at rest; at each sample `n = 0..K−1`
/// measure `y_n`, compute `e_n = y_sp,n − y_n` and the PID output, clamp it, and feed it to the
/// plant through the `d`-sample dead time. The PID's gains are given per run, the rest is fixed.
///
/// ```
/// use pid_plant::{paper, PidGains, Trajectory};
/// let lp = paper::closed_loop()?;
/// let mut traj = Trajectory::with_capacity(lp.horizon());
/// let ise = lp.simulate(PidGains::ideal(2.0, 5.0, 1.0)?, &mut traj)?;
/// assert_eq!(traj.len(), 200);
/// assert!((ise - traj.e.iter().map(|e| e * e).sum::<f64>()).abs() < 1e-9);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    plant: DiscretePlant,
    actuator: Saturation,
    options: PidOptions,
    setpoint: Profile,
    disturbance: Option<Disturbance>,
    horizon: usize,
}

impl ClosedLoop {
    /// A loop of `horizon` samples. Errors on `horizon = 0`, invalid options, or an algebraic
    /// loop (feedthrough without dead time).
    pub fn new(
        plant: DiscretePlant,
        actuator: Saturation,
        options: PidOptions,
        setpoint: Profile,
        horizon: usize,
    ) -> Result<Self> {
        if horizon == 0 {
            return Err(PlantError::ZeroHorizon);
        }
        options.validate()?;
        if plant.feedthrough() != 0.0 && plant.delay_samples() == 0 {
            return Err(PlantError::AlgebraicLoop { d: plant.feedthrough() });
        }
        Ok(Self { plant, actuator, options, setpoint, disturbance: None, horizon })
    }

    /// Adds a load disturbance.
    pub fn with_disturbance(mut self, disturbance: Disturbance) -> Self {
        self.disturbance = Some(disturbance);
        self
    }

    /// Replaces the PID options.
    pub fn with_options(mut self, options: PidOptions) -> Result<Self> {
        options.validate()?;
        self.options = options;
        Ok(self)
    }

    /// The number of samples `K`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// The sampled plant.
    pub fn plant(&self) -> &DiscretePlant {
        &self.plant
    }
    /// The actuator limits.
    pub fn actuator(&self) -> Saturation {
        self.actuator
    }
    /// The PID options.
    pub fn options(&self) -> PidOptions {
        self.options
    }
    /// The setpoint profile.
    pub fn setpoint(&self) -> &Profile {
        &self.setpoint
    }
    /// The sampling interval `Δt`.
    pub fn dt(&self) -> f64 {
        self.plant.dt()
    }

    /// Runs the loop with `gains` into `traj` and returns `ISE = Σ_{n<K} e_n²`.
    ///
    /// Allocates only the first time `traj` is used (or when the plant order or delay grows).
    /// A run whose output leaves `±DIVERGENCE_BOUND` or becomes non-finite stops there with
    /// [`PlantError::Diverged`]; `traj` then holds the samples before it.
    pub fn simulate(&self, gains: PidGains, traj: &mut Trajectory) -> Result<f64> {
        // With an infinite bound the run always completes (a NaN ISE is caught as divergence).
        self.simulate_bounded(gains, traj, f64::INFINITY).map(|ise| ise.unwrap_or(f64::INFINITY))
    }

    /// Like [`ClosedLoop::simulate`], but stops early and returns `Ok(None)` as soon as the partial
    /// ISE exceeds `bound` (ISE only grows with `n`). Searches use it to skip hopeless gains.
    pub fn simulate_bounded(&self, gains: PidGains, traj: &mut Trajectory, bound: f64) -> Result<Option<f64>> {
        let mut pid = Pid::new(gains, self.options, self.plant.dt(), Some(self.actuator))?;
        clear_upper_state();
        let h = self.horizon;
        // Size the buffers once (no allocation when they are already this large).
        for v in [&mut traj.y, &mut traj.u, &mut traj.y_sp, &mut traj.e] {
            v.clear();
            v.resize(h, 0.0);
        }
        let d = self.plant.delay_samples();
        let mut line = traj.delay.take().unwrap_or_else(|| DeadTime::new(d));
        line.reset(d);
        // Small plants run on stack arrays the compiler keeps in registers; larger ones on slices.
        let (done, result) = match self.plant.order() {
            0 => self.run(Fixed::<0>::new(&self.plant), &mut pid, &mut line, traj, bound),
            1 => self.run(Fixed::<1>::new(&self.plant), &mut pid, &mut line, traj, bound),
            2 => self.run(Fixed::<2>::new(&self.plant), &mut pid, &mut line, traj, bound),
            3 => self.run(Fixed::<3>::new(&self.plant), &mut pid, &mut line, traj, bound),
            4 => self.run(Fixed::<4>::new(&self.plant), &mut pid, &mut line, traj, bound),
            n => {
                let (mut x, mut tmp) = (core::mem::take(&mut traj.x), core::mem::take(&mut traj.tmp));
                x.clear();
                x.resize(n, 0.0);
                tmp.clear();
                tmp.resize(n, 0.0);
                let out = self.run(
                    Dynamic { plant: &self.plant, x: &mut x, tmp: &mut tmp },
                    &mut pid,
                    &mut line,
                    traj,
                    bound,
                );
                (traj.x, traj.tmp) = (x, tmp);
                out
            }
        };
        for v in [&mut traj.y, &mut traj.u, &mut traj.y_sp, &mut traj.e] {
            v.truncate(done);
        }
        traj.delay = Some(line);
        result
    }

    /// The loop of the crate-level convention. Returns the number of samples written and the result.
    #[inline(always)]
    fn run<P: Kernel>(
        &self,
        mut plant: P,
        pid: &mut Pid,
        line: &mut DeadTime,
        traj: &mut Trajectory,
        bound: f64,
    ) -> (usize, Result<Option<f64>>) {
        let h = self.horizon;
        let (ys, us, sps, es) = (&mut traj.y[..h], &mut traj.u[..h], &mut traj.y_sp[..h], &mut traj.e[..h]);
        let mut sp = self.setpoint.cursor();
        let (mut dist, dist_at_input) = match &self.disturbance {
            Some(d) => (Some(d.profile.cursor()), d.input == DisturbanceInput::PlantInput),
            None => (None, false),
        };
        let feedthrough = self.plant.feedthrough() != 0.0;
        let mut ise = 0.0;
        for k in 0..h {
            let disturbance = dist.as_mut().map_or(0.0, |c| c.at(k));
            let (load, out_dist) = if dist_at_input { (disturbance, 0.0) } else { (0.0, disturbance) };
            // Measure y_k (with feedthrough: of the input already on its way, u_{k−d}).
            let w_known = if feedthrough { line.peek() + load } else { 0.0 };
            let y = plant.output(w_known) + out_dist;
            if y.is_nan() || y.abs() > DIVERGENCE_BOUND {
                return (k, Err(PlantError::Diverged { sample: k, value: y }));
            }
            let r = sp.at(k);
            let e = r - y;
            let u = pid.update(r, y);
            ise += e * e;
            ys[k] = y;
            us[k] = u;
            sps[k] = r;
            es[k] = e;
            if ise > bound {
                return (k + 1, Ok(None));
            }
            // u_k enters the delay line; the plant receives u_{k−d}.
            let w = line.shift(u) + load;
            plant.advance(w);
        }
        (h, Ok(Some(ise)))
    }

    /// Convenience: ISE of one run, or `f64::INFINITY` if the run diverged (for searches).
    pub fn ise_or_inf(&self, gains: PidGains, traj: &mut Trajectory) -> f64 {
        self.simulate(gains, traj).unwrap_or(f64::INFINITY)
    }
}

/// Returns the vector unit to a clean upper state (`vzeroupper`) before the hot loop, without
/// `unsafe`: pulp's safe runtime dispatch runs a small vectorised loop inside a function compiled
/// for AVX2/AVX-512, which LLVM ends with `vzeroupper`. faer 0.24's x86 kernels return with the
/// upper halves of the vector registers dirty; this crate's loop, compiled for baseline x86-64
/// (SSE2), then carries a false dependency on every instruction: 891 ns → 2653 ns per paper run
/// on this machine's AMD EPYC. About 10 ns. (`nn-lite` has the same guard after its products.)
fn clear_upper_state() {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    ARCH.get_or_init(pulp::Arch::new).dispatch(|| {
        let mut buf = [0.0f64; 16];
        let b = core::hint::black_box(&mut buf);
        b.iter_mut().for_each(|x| *x += 1.0);
        core::hint::black_box(b);
    });
}
