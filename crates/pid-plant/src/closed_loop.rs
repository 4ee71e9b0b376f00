//! The closed loop: plant, dead time, PID, saturation, setpoint and disturbance.

use serde::{Deserialize, Serialize};

use crate::discrete::DiscretePlant;
use crate::error::{PlantError, Result, check_dt};
use crate::gains::Gains;
use crate::pid::{Pid, PidOptions};
use crate::plant::{Feedback, Plant};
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
#[serde(try_from = "ProfileRepr", into = "ProfileRepr")]
pub struct Profile {
    initial: f64,
    steps: Vec<(usize, f64)>,
}

/// The serialised form of a [`Profile`], validated on the way in.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileRepr {
    initial: f64,
    steps: Vec<(usize, f64)>,
}

impl TryFrom<ProfileRepr> for Profile {
    type Error = PlantError;
    fn try_from(r: ProfileRepr) -> Result<Self> {
        Profile::steps(r.initial, &r.steps)
    }
}

impl From<Profile> for ProfileRepr {
    fn from(p: Profile) -> Self {
        ProfileRepr { initial: p.initial, steps: p.steps }
    }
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

    /// The largest `|value|` over the profile.
    pub(crate) fn max_abs(&self) -> f64 {
        self.steps.iter().fold(self.initial.abs(), |m, &(_, v)| m.max(v.abs()))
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
    pub(crate) fn cursor(&self) -> ProfileCursor<'_> {
        ProfileCursor { profile: self, next: 0, value: self.initial }
    }
}

pub(crate) struct ProfileCursor<'a> {
    profile: &'a Profile,
    next: usize,
    value: f64,
}

impl ProfileCursor<'_> {
    #[inline]
    pub(crate) fn at(&mut self, n: usize) -> f64 {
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
    /// Added to the plant's input after the actuator clamp, `w_n = u_n + d_n`: a load at the
    /// process inlet (it passes the plant's dead time like the control does).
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
/// Index `n` is sample `n` (time `n Δt`): the measurement, the clamped control, the setpoint and
/// the error of that sample.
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
}

impl Trajectory {
    /// An empty trajectory with room for `k` samples.
    pub fn with_capacity(k: usize) -> Self {
        Self {
            y: Vec::with_capacity(k),
            u: Vec::with_capacity(k),
            y_sp: Vec::with_capacity(k),
            e: Vec::with_capacity(k),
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
/// The plant is any [`Plant`]; [`DiscretePlant`] (the default type parameter) is an exactly
/// discretised transfer function. The convention (`docs/CLOSED_LOOP.md` has it in full): reset
/// the plant to rest; at each sample `n = 0..K−1` measure `y_n` (plus an output disturbance),
/// compute `e_n = y_sp,n − y_n` and the PID output, clamp it to the actuator's limits, and apply
/// it (plus an input disturbance) to the plant for one interval. The PID's gains are given per
/// run, the rest is fixed.
///
/// ```
/// use pid_plant::{paper, Gains, Trajectory};
/// let mut lp = paper::closed_loop()?;
/// let mut traj = Trajectory::with_capacity(lp.horizon());
/// let ise = lp.simulate(Gains::new(2.0, 5.0, 1.0)?, &mut traj)?;
/// assert_eq!(traj.len(), 200);
/// assert!((ise - traj.e.iter().map(|e| e * e).sum::<f64>()).abs() < 1e-9);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop<P = DiscretePlant> {
    plant: P,
    actuator: Saturation,
    options: PidOptions,
    setpoint: Profile,
    disturbance: Option<Disturbance>,
    horizon: usize,
}

/// The longest run a loop may be asked for, in samples (a trajectory of this length takes 4 × 8 ×
/// 2²⁴ bytes = 512 MiB).
pub const MAX_HORIZON: usize = 1 << 24;

impl<P: Plant> ClosedLoop<P> {
    /// A loop of `horizon` samples. Errors on `horizon = 0` or above [`MAX_HORIZON`], invalid
    /// options ([`PidOptions::validate_for`] at the plant's `Δt`), an invalid sampling interval, or an algebraic loop (a plant with direct
    /// feedthrough and no dead time).
    pub fn new(plant: P, actuator: Saturation, options: PidOptions, setpoint: Profile, horizon: usize) -> Result<Self> {
        if horizon == 0 {
            return Err(PlantError::ZeroHorizon);
        }
        if horizon > MAX_HORIZON {
            return Err(PlantError::TooLarge { what: "horizon (samples)", value: horizon as f64, max: MAX_HORIZON });
        }
        check_dt(plant.dt())?;
        options.validate_for(plant.dt())?;
        if plant.direct_feedthrough() {
            return Err(PlantError::AlgebraicLoop);
        }
        Ok(Self { plant, actuator, options, setpoint, disturbance: None, horizon })
    }

    /// Adds a load disturbance.
    pub fn with_disturbance(mut self, disturbance: Disturbance) -> Self {
        self.disturbance = Some(disturbance);
        self
    }

    /// Replaces the PID options (checked by [`PidOptions::validate_for`] at the plant's `Δt`).
    pub fn with_options(mut self, options: PidOptions) -> Result<Self> {
        options.validate_for(self.plant.dt())?;
        self.options = options;
        Ok(self)
    }

    /// The number of samples `K`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }
    /// The plant, mutably (e.g. to change a parameter of a simulator between runs).
    pub fn plant_mut(&mut self) -> &mut P {
        &mut self.plant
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
    /// The disturbance, if any.
    pub fn disturbance(&self) -> Option<&Disturbance> {
        self.disturbance.as_ref()
    }
    /// The sampling interval `Δt` (the plant's).
    pub fn dt(&self) -> f64 {
        self.plant.dt()
    }

    /// Runs the loop with `gains` into `traj` and returns `ISE = Σ_{n<K} e_n²`.
    ///
    /// Allocates only the first time `traj` is used. A run whose output leaves
    /// `±DIVERGENCE_BOUND` or becomes non-finite stops there with [`PlantError::Diverged`];
    /// `traj` then holds the samples before it.
    pub fn simulate(&mut self, gains: Gains, traj: &mut Trajectory) -> Result<f64> {
        // With an infinite bound the run always completes (a NaN ISE is caught as divergence).
        self.simulate_bounded(gains, traj, f64::INFINITY).map(|ise| ise.unwrap_or(f64::INFINITY))
    }

    /// Like [`ClosedLoop::simulate`], but stops early and returns `Ok(None)` as soon as the partial
    /// ISE exceeds `bound` (ISE only grows with `n`). Searches use it to skip hopeless gains.
    pub fn simulate_bounded(&mut self, gains: Gains, traj: &mut Trajectory, bound: f64) -> Result<Option<f64>> {
        let pid = Pid::new(gains, self.options, self.plant.dt(), Some(self.actuator))?;
        clear_upper_state();
        let h = self.horizon;
        // Size the buffers once (no allocation when they are already this large).
        for v in [&mut traj.y, &mut traj.u, &mut traj.y_sp, &mut traj.e] {
            v.clear();
            v.resize(h, 0.0);
        }
        let (dist, dist_at_input) = match &self.disturbance {
            Some(d) => (Some(d.profile.cursor()), d.input == DisturbanceInput::PlantInput),
            None => (None, false),
        };
        let mut run = Run {
            pid,
            setpoint: self.setpoint.cursor(),
            dist,
            dist_at_input,
            rows: traj.y.iter_mut().zip(traj.u.iter_mut()).zip(traj.y_sp.iter_mut().zip(traj.e.iter_mut())),
            ise: 0.0,
            bound,
            done: h,
            outcome: Ok(false),
        };
        self.plant.reset();
        self.plant.run(h, &mut run);
        let (done, ise, outcome) = (run.done, run.ise, run.outcome);
        for v in [&mut traj.y, &mut traj.u, &mut traj.y_sp, &mut traj.e] {
            v.truncate(done);
        }
        outcome.map(|pruned| if pruned { None } else { Some(ise) })
    }

    /// Convenience: ISE of one run, or `f64::INFINITY` if the run diverged (for searches).
    pub fn ise_or_inf(&mut self, gains: Gains, traj: &mut Trajectory) -> f64 {
        self.simulate(gains, traj).unwrap_or(f64::INFINITY)
    }
}

type Rows<'a> = core::iter::Zip<
    core::iter::Zip<core::slice::IterMut<'a, f64>, core::slice::IterMut<'a, f64>>,
    core::iter::Zip<core::slice::IterMut<'a, f64>, core::slice::IterMut<'a, f64>>,
>;

/// One run of the loop, as the plant's [`Feedback`]: PID, clamp, disturbances and the record.
struct Run<'a> {
    pid: Pid,
    setpoint: ProfileCursor<'a>,
    dist: Option<ProfileCursor<'a>>,
    dist_at_input: bool,
    /// The record's rows `((y_n, u_n), (y_sp,n, e_n))`, written in order.
    rows: Rows<'a>,
    ise: f64,
    bound: f64,
    /// Samples recorded.
    done: usize,
    /// `Ok(true)`: stopped by the bound; `Err`: diverged.
    outcome: Result<bool>,
}

impl Feedback for Run<'_> {
    #[inline(always)]
    fn respond(&mut self, k: usize, y: f64) -> Option<f64> {
        let disturbance = self.dist.as_mut().map_or(0.0, |c| c.at(k));
        let (load, out_dist) = if self.dist_at_input { (disturbance, 0.0) } else { (0.0, disturbance) };
        let y = y + out_dist;
        if y.is_nan() || y.abs() > DIVERGENCE_BOUND {
            (self.done, self.outcome) = (k, Err(PlantError::Diverged { sample: k, value: y }));
            return None;
        }
        let ((y_k, u_k), (r_k, e_k)) = self.rows.next()?;
        let r = self.setpoint.at(k);
        let e = r - y;
        let u = self.pid.update(r, y);
        self.ise += e * e;
        (*y_k, *u_k, *r_k, *e_k) = (y, u, r, e);
        if self.ise > self.bound {
            (self.done, self.outcome) = (k + 1, Ok(true));
            return None;
        }
        // u_k (plus a load at the plant's input) enters the plant.
        Some(u + load)
    }
}
/// Returns the vector unit to a clean upper state (`vzeroupper`) before the hot loop, without
/// `unsafe`: pulp's safe runtime dispatch runs a small vectorised loop inside a function compiled
/// for AVX2/AVX-512, which LLVM ends with `vzeroupper`. faer 0.24's x86 kernels return with the
/// upper halves of the vector registers dirty; this crate's loop, compiled for baseline x86-64
/// (SSE2), then carries a false dependency on every instruction and runs about 3× slower
/// (`docs/PERFORMANCE.md`). The guard costs about 10 ns. (`nn-lite` has the same guard after its
/// products.)
fn clear_upper_state() {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    ARCH.get_or_init(pulp::Arch::new).dispatch(|| {
        let mut buf = [0.0f64; 16];
        let b = core::hint::black_box(&mut buf);
        b.iter_mut().for_each(|x| *x += 1.0);
        core::hint::black_box(b);
    });
}
