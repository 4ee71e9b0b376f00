//! Robust tuning: objectives beyond setpoint ISE, a robustness spec on the loop's exact margins,
//! and the best gains of a box under that spec.
//!
//! Every objective is an integral in the loop's time units (`Σ e² Δt`, `Σ |e| Δt`): at the
//! paper's `Δt = 1 s` the setpoint ISE is the paper's number bit for bit.

use core::fmt;

use pid_plant::batch::LANES;
use pid_plant::{
    ClosedLoop, DEFAULT_FREQUENCY_POINTS, Disturbance, DisturbanceInput, FrequencyResponse, GainBox, Gains, Margins,
    PeakBounds, PidOptions, Plant, Profile, Trajectory,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError};
use crate::optimum::{Grid, Layout, NelderMeadOptions, nelder_mead};

/// What a tuning minimises. Each is an integral over the loop's horizon in its own time units.
///
/// * **setpoint ISE** `Σ e_n² Δt` and **IAE** `Σ |e_n| Δt`: the loop as given (its setpoint
///   profile, and its disturbance if it has one);
/// * **load IAE**: the same loop at rest with its setpoint held at zero and a step load of
///   `size` entering at the plant input from the first sample (`w_n = u_n + size`, through the
///   plant's dead time): `Σ |e_n| Δt`, how well the loop rejects a disturbance;
/// * **both**: setpoint IAE plus load IAE.
///
/// ```
/// use pid_plant::{paper, Gains};
/// use pid_tune::Objective;
/// let lp = paper::closed_loop()?;
/// let g = Gains::new(2.0, 12.0, 4.0)?;
/// let mut ev = Objective::Ise.evaluator(&lp)?;
/// let mut traj = pid_plant::Trajectory::default();
/// assert_eq!(ev.value(g), lp.clone().simulate(g, &mut traj)?); // Δt = 1 s: Σ e² Δt = Σ e²
/// assert!(Objective::Load { size: 5.0 }.evaluator(&lp)?.value(g) > 0.0);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Objective {
    /// Setpoint ISE, `Σ e² Δt`.
    Ise,
    /// Setpoint IAE, `Σ |e| Δt`.
    Iae,
    /// Load-step IAE, `Σ |e| Δt`, for a step load of `size` at the plant input.
    Load {
        /// The load step, in actuator units (non-zero, finite).
        size: f64,
    },
    /// Setpoint IAE plus load-step IAE.
    Both {
        /// The load step, in actuator units (non-zero, finite).
        load: f64,
    },
}

impl Objective {
    /// Its name: `ise`, `iae`, `load`, `both`.
    pub fn name(&self) -> &'static str {
        match self {
            Objective::Ise => "ise",
            Objective::Iae => "iae",
            Objective::Load { .. } => "load",
            Objective::Both { .. } => "both",
        }
    }

    /// The load step, for the objectives that have one.
    pub fn load(&self) -> Option<f64> {
        match *self {
            Objective::Load { size } | Objective::Both { load: size } => Some(size),
            _ => None,
        }
    }

    /// Checks the load step: finite and non-zero ([`TuneError::InvalidParameter`], `"load"`).
    pub fn validate(&self) -> Result<()> {
        if let Some(size) = self.load()
            && !(size.is_finite() && size != 0.0)
        {
            return Err(TuneError::InvalidParameter {
                name: "load",
                value: size,
                expected: "a finite, non-zero load step",
            });
        }
        Ok(())
    }

    /// An evaluator of this objective on `lp` (and, for the load objectives, on `lp` at rest with
    /// the load step): it owns its loops and record, so it evaluates without allocating.
    pub fn evaluator<P: Plant + Clone>(&self, lp: &ClosedLoop<P>) -> Result<Evaluator<P>> {
        self.validate()?;
        let load = match self.load() {
            Some(size) => Some(
                ClosedLoop::new(
                    lp.plant().clone(),
                    lp.actuator(),
                    lp.options(),
                    Profile::constant(0.0)?,
                    lp.horizon(),
                )?
                .with_disturbance(Disturbance {
                    input: DisturbanceInput::PlantInput,
                    profile: Profile::constant(size)?,
                }),
            ),
            None => None,
        };
        Ok(Evaluator {
            objective: *self,
            setpoint: lp.clone(),
            load,
            traj: Trajectory::with_capacity(lp.horizon()),
            ring: Vec::new(),
        })
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Objective::Ise => f.write_str("setpoint ISE"),
            Objective::Iae => f.write_str("setpoint IAE"),
            Objective::Load { size } => write!(f, "load IAE (step {})", short(*size)),
            Objective::Both { load } => write!(f, "setpoint IAE + load IAE (step {})", short(*load)),
        }
    }
}

/// A bound on `Σ e² Δt` as a bound on the run's own `Σ e²`, a few ulps loose: `(s Δt)/Δt` can
/// round below `s`, and a run whose value is the bound must not be stopped (the value itself is
/// compared with the bound afterwards, in its own units).
fn raw_bound(bound: f64, dt: f64) -> f64 {
    bound / dt * (1.0 + 8.0 * f64::EPSILON)
}

/// A number in a few significant digits (a load step of `1e-300` is not 300 digits long).
fn short(x: f64) -> String {
    if x != 0.0 && !(1e-3..1e6).contains(&x.abs()) {
        format!("{x:.4e}")
    } else {
        let s = format!("{x:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// An [`Objective`] bound to a loop: [`Evaluator::value`] runs it for given gains.
#[derive(Debug, Clone)]
pub struct Evaluator<P> {
    objective: Objective,
    setpoint: ClosedLoop<P>,
    load: Option<ClosedLoop<P>>,
    traj: Trajectory,
    /// The SIMD lanes' delay line ([`ClosedLoop::simd_lanes`]).
    ring: Vec<f64>,
}

impl<P: Plant> Evaluator<P> {
    /// The objective's value for `gains`, `+∞` for a run that diverges.
    pub fn value(&mut self, gains: Gains) -> f64 {
        self.bounded(gains, f64::INFINITY)
    }

    /// [`Evaluator::value`], or `+∞` as soon as it is known to exceed `bound` (setpoint ISE
    /// stops its run early there; the others run to the end).
    pub fn bounded(&mut self, gains: Gains, bound: f64) -> f64 {
        let dt = self.setpoint.dt();
        // The load loop exists for the objectives that have a load (`Objective::evaluator`).
        let iae = |lp: Option<&mut ClosedLoop<P>>, traj: &mut Trajectory| match lp.map(|lp| lp.simulate(gains, traj)) {
            Some(Ok(_)) => traj.e.iter().map(|e| e.abs()).sum::<f64>() * dt,
            _ => f64::INFINITY,
        };
        let v = match self.objective {
            Objective::Ise => match self.setpoint.simulate_bounded(gains, &mut self.traj, raw_bound(bound, dt)) {
                Ok(Some(ise)) => ise * dt,
                _ => f64::INFINITY,
            },
            Objective::Iae => iae(Some(&mut self.setpoint), &mut self.traj),
            Objective::Load { .. } => iae(self.load.as_mut(), &mut self.traj),
            Objective::Both { .. } => {
                let a = iae(Some(&mut self.setpoint), &mut self.traj);
                if a > bound { a } else { a + iae(self.load.as_mut(), &mut self.traj) }
            }
        };
        if v.is_nan() || v > bound { f64::INFINITY } else { v }
    }

    /// [`Evaluator::bounded`] for each of `gains` (at most [`LANES`]) into `out`: setpoint ISE
    /// in SIMD lanes where the plant allows ([`ClosedLoop::simd_lanes`], the scalar run's very
    /// bits), the rest one by one.
    fn bounded_lanes(&mut self, gains: &[Gains], bound: f64, out: &mut [f64]) {
        let dt = self.setpoint.dt();
        let simd = self.objective == Objective::Ise
            && matches!(self.setpoint.simd_lanes(gains, raw_bound(bound, dt), &mut self.ring, out), Ok(true));
        for (o, &g) in out.iter_mut().zip(gains) {
            *o = if simd && !o.is_nan() {
                let v = *o * dt;
                if v.is_nan() || v > bound { f64::INFINITY } else { v }
            } else {
                self.bounded(g, bound)
            };
        }
    }

    /// The objective.
    pub fn objective(&self) -> Objective {
        self.objective
    }
}

/// A robustness spec: bounds on the loop's exact margins ([`Margins`]), each optional. An
/// unstable closed loop never satisfies a spec, not even [`Spec::none`].
///
/// ```
/// use pid_tune::{Spec, TuneError};
/// let s = Spec::balanced().with_gm(2.0)?.with_pm(45.0)?;
/// assert_eq!((s.ms(), s.gm(), s.pm()), (Some(1.6), Some(2.0), Some(45.0)));
/// assert!(matches!(Spec::none().with_ms(0.9), Err(TuneError::InvalidParameter { name: "ms", .. })));
/// let json = serde_json::to_string(&Spec::robust()).unwrap();
/// assert_eq!(json, r#"{"ms":1.4,"mt":null,"gm":null,"pm":null,"mks":null}"#);
/// assert!(serde_json::from_str::<Spec>(r#"{"ms":0.5,"mt":null,"gm":null,"pm":null,"mks":null}"#).is_err());
/// # Ok::<(), TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(try_from = "SpecRepr", into = "SpecRepr")]
pub struct Spec {
    ms: Option<f64>,
    mt: Option<f64>,
    gm: Option<f64>,
    pm: Option<f64>,
    mks: Option<f64>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecRepr {
    ms: Option<f64>,
    mt: Option<f64>,
    gm: Option<f64>,
    pm: Option<f64>,
    mks: Option<f64>,
}

impl TryFrom<SpecRepr> for Spec {
    type Error = TuneError;
    fn try_from(r: SpecRepr) -> Result<Self> {
        let mut s = Spec::none();
        if let Some(v) = r.ms {
            s = s.with_ms(v)?;
        }
        if let Some(v) = r.mt {
            s = s.with_mt(v)?;
        }
        if let Some(v) = r.gm {
            s = s.with_gm(v)?;
        }
        if let Some(v) = r.pm {
            s = s.with_pm(v)?;
        }
        if let Some(v) = r.mks {
            s = s.with_mks(v)?;
        }
        Ok(s)
    }
}

impl From<Spec> for SpecRepr {
    fn from(s: Spec) -> Self {
        SpecRepr { ms: s.ms, mt: s.mt, gm: s.gm, pm: s.pm, mks: s.mks }
    }
}

fn bound(name: &'static str, v: f64, ok: bool, expected: &'static str) -> Result<Option<f64>> {
    if v.is_finite() && ok { Ok(Some(v)) } else { Err(TuneError::InvalidParameter { name, value: v, expected }) }
}

impl Spec {
    /// No bound: only closed-loop stability.
    pub fn none() -> Self {
        Self::default()
    }
    /// `Ms ≤ 1.4`: robust (Åström–Hägglund's MIGO/AMIGO design value).
    pub fn robust() -> Self {
        Self { ms: Some(1.4), ..Self::default() }
    }
    /// `Ms ≤ 1.6`: balanced.
    pub fn balanced() -> Self {
        Self { ms: Some(1.6), ..Self::default() }
    }
    /// `Ms ≤ 2.0`: aggressive, the edge of what the field accepts.
    pub fn aggressive() -> Self {
        Self { ms: Some(2.0), ..Self::default() }
    }
    /// The preset of this name: `robust`, `balanced`, `aggressive` or `none`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "robust" => Some(Self::robust()),
            "balanced" => Some(Self::balanced()),
            "aggressive" => Some(Self::aggressive()),
            "none" => Some(Self::none()),
            _ => None,
        }
    }
    /// With `Ms ≤ ms` (finite, `≥ 1`: `Ms < 1` is impossible for a loop with integral action).
    pub fn with_ms(self, ms: f64) -> Result<Self> {
        Ok(Self { ms: bound("ms", ms, ms >= 1.0, "a finite Ms bound >= 1")?, ..self })
    }
    /// With `Mt ≤ mt` (finite, `≥ 1`).
    pub fn with_mt(self, mt: f64) -> Result<Self> {
        Ok(Self { mt: bound("mt", mt, mt >= 1.0, "a finite Mt bound >= 1")?, ..self })
    }
    /// With a gain margin `≥ gm` (finite, `> 1`).
    pub fn with_gm(self, gm: f64) -> Result<Self> {
        Ok(Self { gm: bound("gm", gm, gm > 1.0, "a finite gain margin > 1")?, ..self })
    }
    /// With a phase margin `≥ pm` degrees (in `(0, 90]`).
    pub fn with_pm(self, pm: f64) -> Result<Self> {
        Ok(Self { pm: bound("pm", pm, pm > 0.0 && pm <= 90.0, "a phase margin in (0, 90] degrees")?, ..self })
    }
    /// With `Mks ≤ mks` (finite, `> 0`; actuator units per unit of measurement).
    pub fn with_mks(self, mks: f64) -> Result<Self> {
        Ok(Self { mks: bound("mks", mks, mks > 0.0, "a finite Mks bound > 0")?, ..self })
    }
    /// The `Ms` bound.
    pub fn ms(&self) -> Option<f64> {
        self.ms
    }
    /// The `Mt` bound.
    pub fn mt(&self) -> Option<f64> {
        self.mt
    }
    /// The gain-margin bound.
    pub fn gm(&self) -> Option<f64> {
        self.gm
    }
    /// The phase-margin bound, degrees.
    pub fn pm(&self) -> Option<f64> {
        self.pm
    }
    /// The `Mks` bound.
    pub fn mks(&self) -> Option<f64> {
        self.mks
    }
    /// `true` without any bound.
    pub fn is_none(&self) -> bool {
        *self == Self::none()
    }

    /// Each bound of the spec with its relative violation by `m` (`≤ 0` when met), peaks first:
    /// `(name, violation, is a peak bound)`.
    fn violations(&self, m: &Margins) -> impl Iterator<Item = (&'static str, f64, bool)> {
        let peak = |name, bound: Option<f64>, v: f64| bound.map(|b| (name, v / b - 1.0, true));
        // No phase crossover: an infinite gain margin. No gain crossover of a stable loop: |L| < 1
        // everywhere, an infinite phase margin.
        let floor = |name, bound: Option<f64>, v: Option<f64>| {
            bound.map(|b| (name, v.map_or(f64::NEG_INFINITY, |v| 1.0 - v / b), false))
        };
        [
            peak("ms", self.ms, m.ms),
            peak("mt", self.mt, m.mt),
            peak("mks", self.mks, m.mks),
            floor("gm", self.gm, m.gm),
            floor("pm", self.pm, m.pm),
        ]
        .into_iter()
        .flatten()
    }

    /// The largest relative violation of the spec by `m`: `≤ 0` when it is met (`−1` at the
    /// least), `+∞` for an unstable loop.
    pub fn violation(&self, m: &Margins) -> f64 {
        if !m.stable {
            return f64::INFINITY;
        }
        self.violations(m).fold(-1.0, |w, (_, v, _)| w.max(v))
    }

    /// The bounds within `tol` (relative) of being violated, or violated: the active
    /// constraints (`["stability"]` for an unstable loop).
    pub fn active(&self, m: &Margins, tol: f64) -> Vec<&'static str> {
        if !m.stable {
            return vec!["stability"];
        }
        self.violations(m).filter(|&(_, v, _)| v >= -tol).map(|(name, _, _)| name).collect()
    }

    /// [`Spec::violation`] and [`Spec::active`] together.
    pub fn check(&self, m: &Margins, tol: f64) -> (f64, Vec<&'static str>) {
        (self.violation(m), self.active(m, tol))
    }

    /// The largest relative violation of the peak bounds (`Ms`, `Mt`, `Mks`) alone; `≤ 0` when
    /// none is violated. The grid's peaks are lower bounds of the true ones, so a positive value
    /// from any grid is a true violation.
    pub fn peak_violation(&self, m: &Margins) -> f64 {
        self.violations(m).filter(|&(_, _, peak)| peak).fold(f64::NEG_INFINITY, |w, (_, v, _)| w.max(v))
    }

    /// The spec's peak bounds (`+∞` where it has none), for [`FrequencyResponse::exceeds`].
    ///
    /// ```
    /// let b = pid_tune::Spec::balanced().with_mks(20.0)?.peak_bounds();
    /// assert_eq!((b.ms, b.mt, b.mks), (1.6, f64::INFINITY, 20.0));
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    pub fn peak_bounds(&self) -> PeakBounds {
        let inf = f64::INFINITY;
        PeakBounds { ms: self.ms.unwrap_or(inf), mt: self.mt.unwrap_or(inf), mks: self.mks.unwrap_or(inf) }
    }

    /// Whether `m` meets the spec: stable, and every bound (a margin that does not exist, no
    /// crossover, is infinite and meets its floor; a NaN meets no bound).
    pub fn satisfied_by(&self, m: &Margins) -> bool {
        let below = |bound: Option<f64>, v: f64| bound.is_none_or(|b| v <= b);
        let above = |bound: Option<f64>, v: Option<f64>| bound.is_none_or(|b| v.is_none_or(|v| v >= b));
        m.stable
            && below(self.ms, m.ms)
            && below(self.mt, m.mt)
            && below(self.mks, m.mks)
            && above(self.gm, m.gm)
            && above(self.pm, m.pm)
    }
}

impl fmt::Display for Spec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if let Some(v) = self.ms {
            parts.push(format!("Ms <= {}", short(v)));
        }
        if let Some(v) = self.mt {
            parts.push(format!("Mt <= {}", short(v)));
        }
        if let Some(v) = self.gm {
            parts.push(format!("GM >= {}", short(v)));
        }
        if let Some(v) = self.pm {
            parts.push(format!("PM >= {} deg", short(v)));
        }
        if let Some(v) = self.mks {
            parts.push(format!("Mks <= {}", short(v)));
        }
        if parts.is_empty() { f.write_str("stable") } else { f.write_str(&parts.join(", ")) }
    }
}

/// How [`find_constrained_optimum`] searches: the grid, the polish, the frequency grid.
///
/// ```
/// use pid_tune::{ConstrainedSearch, Grid, Objective, Spec};
/// let s = ConstrainedSearch::new(Objective::Load { size: 1.0 }, Spec::balanced());
/// assert_eq!(s.grid, Grid::Points(40_000));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstrainedSearch {
    /// What to minimise.
    pub objective: Objective,
    /// The robustness spec every answer meets.
    pub spec: Spec,
    /// The grid over the box.
    pub grid: Grid,
    /// The polish from the best feasible grid point (a Nelder–Mead that refuses infeasible
    /// points); `None` keeps the grid point.
    pub refine: Option<NelderMeadOptions>,
    /// Frequencies of the margins' grid ([`pid_plant::FrequencyResponse::of`]).
    pub frequency_points: usize,
}

impl ConstrainedSearch {
    /// A grid of about 40 000 points (34 along each free axis), a polish of 200 evaluations per
    /// Nelder–Mead (a simplex against a bound converges slowly; the restarts do more than a
    /// larger budget), and the default frequency grid.
    pub fn new(objective: Objective, spec: Spec) -> Self {
        Self {
            objective,
            spec,
            grid: Grid::Points(40_000),
            refine: Some(NelderMeadOptions { max_evaluations: 200, f_tol: 1e-10, x_tol: 1e-7 }),
            frequency_points: DEFAULT_FREQUENCY_POINTS,
        }
    }
}

/// The best gains of a box under a spec, with their margins.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstrainedOptimum {
    /// The gains (after the polish).
    pub gains: Gains,
    /// Their objective value (an integral, in the loop's units × seconds).
    pub value: f64,
    /// Their margins.
    pub margins: Margins,
    /// The spec's bounds that the answer meets with equality (within 0.5 %): the constraints
    /// that cost performance.
    pub active: Vec<&'static str>,
    /// The gains on the box's edge: `"kp"`, `"ti"`, `"td"` at the upper bound, `"kp low"`, … at
    /// a lower bound above 0 (a larger box may do better).
    pub on_edge: Vec<&'static str>,
    /// The best feasible grid point and its value (`+∞` if none: a seed started the polish).
    pub grid_gains: Gains,
    /// Its value.
    pub grid_value: f64,
    /// The best seed, when one beat the grid's best point: the polish ran from it as well as
    /// from the grid's point ([`find_constrained_optimum_from`]).
    pub seed: Option<usize>,
    /// Grid points.
    pub grid_points: usize,
    /// Objective runs, pruned or not (the grid's passes and the polish; a point of the polish
    /// that the cheap test rejects makes no run).
    pub evaluations: usize,
    /// Refined margin evaluations: the candidates that beat the best feasible point before them
    /// and that [`FrequencyResponse::exceeds`] could not reject, in the grid's passes and the
    /// polish.
    pub margin_evaluations: usize,
}

/// The strides of [`find_constrained_optimum`]'s passes along each axis: every fourth point,
/// every second, then all. A spec leaves a small part of a box feasible (`Ms ≤ 1.6` often a
/// tenth of its `Kp` range), so the fourth points alone may find no better bound than a loop
/// without control.
const PASS_STRIDES: [usize; 3] = [4, 2, 1];

/// What one pass of the constrained grid needs, shared by its workers: the problem and the grid
/// laid over its box.
struct Pass<'a, P> {
    problem: Problem<'a, P>,
    layout: &'a Layout,
    /// Whether any run of the passes had a finite objective (none: every loop diverged).
    finite: core::sync::atomic::AtomicBool,
}

impl<P: Plant + Clone + Send + Sync> Pass<'_, P> {
    /// The candidates `(value, index)` among the grid points whose every axis index is a
    /// multiple of `stride`: those of value at most `bound` that no frequency of the grid rejects
    /// ([`FrequencyResponse::exceeds`], from the frequency that rejected the plane's last point:
    /// a reject is exact, since a peak is a supremum). Each run stops as soon as it passes
    /// `bound`. The candidates come sorted by `(value, index)`, so the same at any thread count.
    fn candidates(&self, stride: usize, bound: f64) -> Vec<(f64, usize)> {
        let dims = self.layout.dims;
        let peaks = self.problem.spec.peak_bounds();
        let mut found: Vec<(f64, usize)> = (0..dims[0].div_ceil(stride))
            .into_par_iter()
            .map_init(
                || (self.problem.evaluator.clone(), Vec::with_capacity(LANES)),
                |(ev, batch), a| {
                    let a = a * stride;
                    let mut found = Vec::new();
                    let mut witness = 0usize;
                    let mut flush = |batch: &mut Vec<(Gains, usize)>, found: &mut Vec<(f64, usize)>| {
                        let gains: [Gains; LANES] = core::array::from_fn(|l| batch[l.min(batch.len() - 1)].0);
                        let mut out = [f64::INFINITY; LANES];
                        ev.bounded_lanes(&gains[..batch.len()], bound, &mut out[..batch.len()]);
                        for (l, &(g, idx)) in batch.iter().enumerate() {
                            if out[l].is_finite() {
                                self.finite.store(true, core::sync::atomic::Ordering::Relaxed);
                            }
                            if out[l] > bound || !out[l].is_finite() {
                                continue;
                            }
                            match self.problem.fr.exceeds(g, &self.problem.options, peaks, witness) {
                                Some(k) => witness = k,
                                None => found.push((out[l], idx)),
                            }
                        }
                        batch.clear();
                    };
                    for idx in self.layout.plane(a, stride) {
                        let Ok(g) = self.problem.bounds.gains(self.layout.point(idx)) else { continue };
                        batch.push((g, idx));
                        if batch.len() == LANES {
                            flush(batch, &mut found);
                        }
                    }
                    if !batch.is_empty() {
                        flush(batch, &mut found);
                    }
                    found
                },
            )
            .flatten()
            .collect();
        found.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        found
    }

    /// The first of `candidates` (sorted) whose margins, refined and checked in full
    /// (stability, every bound), meet the spec, and the margin evaluations that took.
    fn first_feasible(&self, candidates: &[(f64, usize)]) -> (Option<(f64, usize)>, usize) {
        for (checks, &(v, idx)) in candidates.iter().enumerate() {
            let Ok(g) = self.problem.bounds.gains(self.layout.point(idx)) else { continue };
            if self.problem.spec.satisfied_by(&self.problem.margins(g)) {
                return (Some((v, idx)), checks + 1);
            }
        }
        (None, candidates.len())
    }

    /// The first of `candidates` (sorted) more than one grid step from grid point `from` along
    /// some axis whose margins meet the spec, and the margin evaluations that took.
    fn feasible_apart(&self, candidates: &[(f64, usize)], from: usize) -> (Option<(f64, usize)>, usize) {
        let (at, step) = (self.layout.point(from), self.layout.step);
        let apart = |idx: usize| {
            let x = self.layout.point(idx);
            (0..3).any(|i| (x[i] - at[i]).abs() > 1.5 * step[i])
        };
        let far: Vec<(f64, usize)> = candidates.iter().copied().filter(|&(_, idx)| apart(idx)).collect();
        self.first_feasible(&far)
    }

    /// The smallest violation of the spec ([`Spec::violation`]) among the grid points whose
    /// every axis index is a multiple of `stride`: what [`TuneError::SpecInfeasible`] reports.
    fn least_violation(&self, stride: usize) -> f64 {
        let dims = self.layout.dims;
        (0..dims[0].div_ceil(stride))
            .into_par_iter()
            .map(|a| {
                let mut least = f64::INFINITY;
                for idx in self.layout.plane(a * stride, stride) {
                    if let Ok(g) = self.problem.bounds.gains(self.layout.point(idx)) {
                        least =
                            least.min(self.problem.spec.violation(&self.problem.fr.margins(g, &self.problem.options)));
                    }
                }
                least
            })
            .reduce(|| f64::INFINITY, f64::min)
    }
}

/// The best gains of `lp` in `bounds` for `search.objective` under `search.spec`.
///
/// 1. **First passes** over every fourth and every second grid point along each axis find a
///    feasible value that the whole grid's best cannot exceed, so that the full pass prunes from
///    its first point on.
/// 2. **The grid**, every point in parallel (rayon; bit-identical at any thread count): the
///    objective first (setpoint ISE in SIMD lanes where the plant allows, every run stopped once
///    it cannot beat the best feasible value before it), then an exact reject on the frequency
///    grid ([`FrequencyResponse::exceeds`]: one frequency where a peak breaks its bound), and
///    only for the few points that survive both, the margins refined and checked in full
///    (stability, every bound).
/// 3. **The polish**, a Nelder–Mead from the best feasible grid point on the cheap test
///    ([`FrequencyResponse::exceeds_refined`]: the grid's reject, and a peak near its bound
///    refined between grid frequencies), its best points checked in full afterwards (the answer
///    always meets the spec; the grid point if no polished point beats it). Where its best
///    points' refined peaks still lie just over a bound, it runs again with the cheap test
///    tightened; it restarts from its answer while that improves; and where it gained more than
///    5 % on the grid's point (a grid coarse against the feasible region), it runs again from
///    the best feasible grid point more than a grid step away.
///
/// Needs the plant's linear model for the margins ([`pid_plant::PlantError::NotLinear`]
/// otherwise). Errors: [`TuneError::SpecInfeasible`] when no grid point is stable and meets the
/// spec (a looser spec, or a larger box), with the smallest violation among its points (every
/// fourth along each axis of a grid of more than 20 000); [`TuneError::NoStableGains`] when every
/// run of the grid diverged (an objective no gains in the box keep finite: a load or setpoint
/// beyond the loop's reach), whatever the spec.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::{find_constrained_optimum, ConstrainedSearch, Grid, Objective, Spec};
/// let lp = paper::closed_loop()?;
/// let mut search = ConstrainedSearch::new(Objective::Ise, Spec::balanced());
/// search.grid = Grid::Points(4000);
/// let opt = find_constrained_optimum(&lp, &paper::case_i_box(), &search)?;
/// assert!(opt.margins.ms <= 1.6 && opt.margins.stable);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn find_constrained_optimum<P: Plant + Clone + Send + Sync>(
    lp: &ClosedLoop<P>,
    bounds: &GainBox,
    search: &ConstrainedSearch,
) -> Result<ConstrainedOptimum> {
    find_constrained_optimum_from(lp, bounds, search, &[])
}

/// [`find_constrained_optimum`] with seeds: gains the caller already knows (a rule's, SIMC tuned
/// to the spec's `Ms`, last week's). Each seed inside the box is run and, if it beats the grid's
/// best, checked; the polish runs from the best feasible one as well as from the grid's point,
/// and the better answer is kept. The answer is then never worse than the unseeded search's nor
/// than the best feasible seed — where a spec's feasible region is too thin for the grid to land
/// in, a seed finds it — and no grid point meeting the spec is no error when a seed does.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::{find_constrained_optimum_from, simc_for_ms, ConstrainedSearch, Grid, Objective, Spec};
/// let lp = paper::closed_loop()?;
/// let simc = simc_for_ms(&lp, &paper::plant()?, 1.4)?;
/// let mut search = ConstrainedSearch::new(Objective::Iae, Spec::robust());
/// search.grid = Grid::Points(64); // a grid too coarse to meet Ms ≤ 1.4 well
/// let opt = find_constrained_optimum_from(&lp, &paper::case_i_box(), &search, &[simc.gains])?;
/// let mut ev = Objective::Iae.evaluator(&lp)?;
/// assert!(opt.value <= ev.value(simc.gains) && opt.margins.ms <= 1.4);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn find_constrained_optimum_from<P: Plant + Clone + Send + Sync>(
    lp: &ClosedLoop<P>,
    bounds: &GainBox,
    search: &ConstrainedSearch,
    seeds: &[Gains],
) -> Result<ConstrainedOptimum> {
    search.objective.validate()?;
    let fr = lp.frequency_response(search.frequency_points)?;
    let layout = Layout::new(&search.grid, bounds)?;
    let (step, dims, grid_points) = (layout.step, layout.dims, layout.points);
    let (lo, hi) = (bounds.low(), bounds.high());
    let (options, spec) = (lp.options(), search.spec);
    let evaluator = search.objective.evaluator(lp)?;
    let problem = Problem { evaluator: &evaluator, fr: &fr, spec, options, bounds };
    let pass = Pass { problem, layout: &layout, finite: core::sync::atomic::AtomicBool::new(false) };
    // 1. The first passes, on every fourth and every second point along each axis, then 2. the
    // grid, each pruned by the best feasible value of the pass before.
    let (mut bound, mut margin_evaluations, mut evaluations) = (f64::INFINITY, 0usize, 0usize);
    let (mut best, mut last) = (None, Vec::new());
    for stride in PASS_STRIDES {
        last = pass.candidates(stride, bound);
        let (found, checks) = pass.first_feasible(&last);
        margin_evaluations += checks;
        evaluations += dims.iter().map(|&d| d.div_ceil(stride)).product::<usize>();
        // A pass's best bounds the next, which contains it: it can only be found again or beaten.
        if let Some((v, _)) = found {
            (bound, best) = (v, found);
        }
    }
    let grid = match best {
        Some((v, idx)) => Some((v, bounds.gains(layout.point(idx))?)),
        None => None,
    };
    let grid_index = best.map(|(_, idx)| idx);
    // The caller's seeds: the best that beats the grid's best and meets the spec is polished too.
    let (mut start, mut seed) = (grid, None);
    let mut ev = evaluator.clone();
    for (k, &g) in seeds.iter().enumerate() {
        if !bounds.contains(g.to_array()) {
            continue;
        }
        let v = ev.value(g);
        evaluations += 1;
        if v.is_finite() && start.is_none_or(|(best, _)| v < best) {
            margin_evaluations += 1;
            if spec.satisfied_by(&pass.problem.margins(g)) {
                (start, seed) = (Some((v, g)), Some(k));
            }
        }
    }
    let Some((start_value, start_gains)) = start else {
        // Every run diverged (a load or setpoint no controller in the box holds): no spec is
        // to blame.
        if !pass.finite.load(core::sync::atomic::Ordering::Relaxed) {
            return Err(TuneError::NoStableGains { points: grid_points });
        }
        // Every point of a small grid, every fourth along each axis of a large one.
        let stride = if grid_points <= 20_000 { 1 } else { PASS_STRIDES[0] };
        let least_violation = pass.least_violation(stride);
        return Err(TuneError::SpecInfeasible { spec: spec.to_string(), points: grid_points, least_violation });
    };
    let (grid_value, grid_gains) = grid.unwrap_or((f64::INFINITY, start_gains));
    let (mut gains, mut value) = (start_gains, start_value);
    if let Some(nm_options) = search.refine {
        // 3. The polish (see `polish`), from the grid's best and from the best seed when that
        // beat it: a seed on a bound (SIMC tuned to the spec's Ms) can pin a simplex that the
        // grid's point would not; the better answer is kept (the grid's on a tie).
        let starts = [grid.filter(|_| seed.is_some()), Some((start_value, start_gains))];
        for (v0, g0) in starts.into_iter().flatten() {
            let (v, g, runs, checks) = polish(&pass.problem, g0, v0, step, nm_options)?;
            evaluations += runs;
            margin_evaluations += checks;
            if v < value {
                (value, gains) = (v, g);
            }
        }
        // Where the polish gained much on the grid's point, the grid resolves the feasible region
        // coarsely and the simplex's path decides which part of the spec's boundary it ends on:
        // it runs again from the best feasible grid point away from the first.
        if let Some(from) = grid_index.filter(|_| value < (1.0 - SECOND_START_GAIN) * grid_value) {
            let (apart, checks) = pass.feasible_apart(&last, from);
            margin_evaluations += checks;
            if let Some((v0, idx)) = apart {
                let (v, g, runs, checks) =
                    polish(&pass.problem, bounds.gains(layout.point(idx))?, v0, step, nm_options)?;
                evaluations += runs;
                margin_evaluations += checks;
                if v < value {
                    (value, gains) = (v, g);
                }
            }
        }
    }
    let margins = fr.margins(gains, &options);
    let active = spec.active(&margins, 5e-3);
    let x = gains.to_array();
    let mut on_edge = Vec::new();
    for (i, name) in ["kp", "ti", "td"].into_iter().enumerate() {
        let span = (hi[i] - lo[i]).max(f64::MIN_POSITIVE);
        if hi[i] > lo[i] && (hi[i] - x[i]) <= 1e-6 * span {
            on_edge.push(name);
        }
        // A lower edge at 0 is no limit of the box (no derivative: a PI controller).
        if hi[i] > lo[i] && lo[i] > 0.0 && (x[i] - lo[i]) <= 1e-6 * span {
            on_edge.push(["kp low", "ti low", "td low"][i]);
        }
    }
    Ok(ConstrainedOptimum {
        gains,
        value,
        margins,
        active,
        on_edge,
        grid_gains,
        grid_value,
        seed,
        grid_points,
        evaluations,
        margin_evaluations,
    })
}

/// How much better than the grid's point (relative) the polish must end for it to run again from
/// a second grid point: 5 %.
const SECOND_START_GAIN: f64 = 0.05;

/// Rounds of one Nelder–Mead of the polish: each after the first tightens the cheap test's peak
/// bounds by what the last round's refined peaks exceeded them by.
const POLISH_ROUNDS: usize = 3;

/// The points of one Nelder–Mead of the polish checked in full, best first.
const POLISH_CHECKS: usize = 8;

/// Nelder–Mead restarts of the polish: a simplex that presses against a bound collapses along
/// it, and a fresh one from its best point (half the size) moves on.
const POLISH_RESTARTS: usize = 4;

/// The objective, its spec and its loop's frequency response, in a box: what the grid's passes
/// and the polish run on.
struct Problem<'a, P> {
    evaluator: &'a Evaluator<P>,
    fr: &'a FrequencyResponse,
    spec: Spec,
    options: PidOptions,
    bounds: &'a GainBox,
}

impl<P> Problem<'_, P> {
    /// The margins that decide whether `gains` meet the spec: with a gain or phase margin in it,
    /// all of them refined; otherwise only its peaks ([`FrequencyResponse::margins_refining`]),
    /// which decide it the same way at a fraction of the cost.
    fn margins(&self, gains: Gains) -> Margins {
        if self.spec.gm().is_some() || self.spec.pm().is_some() {
            self.fr.margins(gains, &self.options)
        } else {
            self.fr.margins_refining(gains, &self.options, self.spec.peak_bounds())
        }
    }
}

/// The polish of [`find_constrained_optimum`] from the feasible grid point `start` of value
/// `start_value`: `(value, gains, objective runs, refined margin evaluations)`, the grid point
/// itself if nothing feasible beats it.
///
/// Each Nelder–Mead runs on the cheap test: a point that [`FrequencyResponse::exceeds_refined`]
/// rejects (a grid frequency, or a peak near its bound refined between grid frequencies) is
/// `+∞`, every other keeps its value and is recorded. Afterwards the recorded points are checked
/// in full, best first, up to [`POLISH_CHECKS`] of them; the first that meets the spec is the
/// answer. A peak sharper than the cheap test's parabola can still lie over the bound between
/// grid frequencies, so the simplex, which presses against the bound, may end on points whose
/// refined peak is just over it: then the next round runs again with the peak bounds tightened
/// by twice the largest relative excess seen, up to [`POLISH_ROUNDS`] rounds. A gain or phase margin has no cheap test: with one in the spec, a
/// point that would beat the best point checked so far is checked in full at once. The whole
/// restarts from its answer, with half the simplex, while that improves (up to
/// [`POLISH_RESTARTS`] times).
fn polish<P: Plant + Clone>(
    problem: &Problem<'_, P>,
    start: Gains,
    start_value: f64,
    step: [f64; 3],
    nm_options: NelderMeadOptions,
) -> Result<(f64, Gains, usize, usize)> {
    let (mut best, mut runs, mut checks) = ((start_value, start), 0usize, 0usize);
    let mut step = step;
    for _ in 0..=POLISH_RESTARTS {
        let (found, r, c) = nelder_mead_on_cheap_test(problem, best.1, best.0, step, nm_options)?;
        (runs, checks) = (runs + r, checks + c);
        match found {
            Some(f) if f.0 < best.0 - 1e-9 * best.0.abs() => best = f,
            Some(f) if f.0 < best.0 => return Ok((f.0, f.1, runs, checks)),
            _ => break,
        }
        step = step.map(|s| s / 2.0);
    }
    Ok((best.0, best.1, runs, checks))
}

/// A feasible point `(value, gains)`, if one was found.
type Found = Option<(f64, Gains)>;

/// One Nelder–Mead of [`polish`] with its rounds: the best feasible point it found below
/// `start_value`, objective runs, refined margin evaluations.
fn nelder_mead_on_cheap_test<P: Plant + Clone>(
    problem: &Problem<'_, P>,
    start: Gains,
    start_value: f64,
    step: [f64; 3],
    nm_options: NelderMeadOptions,
) -> Result<(Found, usize, usize)> {
    let Problem { evaluator, fr, spec, options, bounds } = *problem;
    let (lo, hi) = (bounds.low(), bounds.high());
    let eager = spec.gm().is_some() || spec.pm().is_some();
    let (mut runs, mut checks) = (0usize, 0usize);
    let mut tighten = 1.0f64;
    for _ in 0..POLISH_ROUNDS {
        let base = spec.peak_bounds();
        let peaks = PeakBounds { ms: base.ms * tighten, mt: base.mt * tighten, mks: base.mks * tighten };
        let mut ev = evaluator.clone();
        let mut witness = 0usize;
        let mut ran: Vec<(f64, Gains)> = Vec::new();
        let mut best_checked = start_value;
        let mut round_runs = 0usize;
        let mut objective = |x: &[f64]| {
            let Ok(g) = bounds.gains([x[0], x[1], x[2]]) else { return f64::INFINITY };
            // The cheap reject first: it costs a fraction of a run.
            if let Some(k) = fr.exceeds_refined(g, &options, peaks, witness) {
                witness = k;
                return f64::INFINITY;
            }
            let v = ev.value(g);
            round_runs += 1;
            if v >= start_value {
                return v; // not better than the start (or +∞: the objective is never NaN)
            }
            if eager && v < best_checked {
                checks += 1;
                if !spec.satisfied_by(&problem.margins(g)) {
                    return f64::INFINITY;
                }
                best_checked = v;
            }
            ran.push((v, g));
            v
        };
        nelder_mead(&mut objective, &start.to_array(), &step, &lo, &hi, nm_options)?;
        runs += round_runs;
        ran.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut excess = 0.0f64;
        for &(v, g) in ran.iter().take(POLISH_CHECKS) {
            checks += 1;
            let m = problem.margins(g);
            if spec.satisfied_by(&m) {
                return Ok((Some((v, g)), runs, checks));
            }
            excess = excess.max(spec.peak_violation(&m));
        }
        if !(excess > 0.0 && excess.is_finite()) {
            break; // nothing recorded, or no peak between grid frequencies: tightening won't help
        }
        tighten /= 1.0 + 2.0 * excess;
    }
    Ok((None, runs, checks))
}

/// SIMC with its closed-loop time constant `τc` chosen to meet an `Ms` bound: the "Ms-tuned
/// SIMC" (Skogestad's rule, with `τc` the one tuning knob it has).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MsTunedSimc {
    /// The gains.
    pub gains: Gains,
    /// The `τc` that gives them, seconds.
    pub tau_c: f64,
    /// Their margins on the loop.
    pub margins: Margins,
}

/// SIMC's gains for `model` ([`crate::tuning::Rule::Simc`]) with the smallest `τc` whose loop
/// `lp` is stable with `Ms ≤ ms`: a bisection on `log τc` between `10⁻³ θ` and `30 (θ + T)`
/// (`T` the model's time scale), to `Ms` within `10⁻⁴` of the bound where the bound is active.
/// The margins are `lp`'s, the exact discrete loop, whatever the model the rule reads.
///
/// Errors: the rule's own (a model outside it); [`TuneError::InvalidParameter`] (`"ms"`) for an
/// `ms` below 1 or not finite, or one that even the slowest `τc` misses.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::simc_for_ms;
/// let lp = paper::closed_loop()?;
/// let s = simc_for_ms(&lp, &paper::plant()?, 1.4)?;
/// assert!(s.margins.stable && (s.margins.ms - 1.4).abs() < 0.01);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn simc_for_ms<P: Plant>(lp: &ClosedLoop<P>, model: &pid_plant::TransferFunction, ms: f64) -> Result<MsTunedSimc> {
    let spec = Spec::none().with_ms(ms)?;
    let fr = lp.frequency_response(DEFAULT_FREQUENCY_POINTS)?;
    let options = lp.options();
    let scale = crate::benchmark::time_scale(model);
    let theta = model.dead_time();
    let at = |tau_c: f64| -> Result<(Gains, Margins)> {
        let g = crate::tuning::Rule::Simc { tau_c: Some(tau_c) }.gains(model)?;
        Ok((g, fr.margins(g, &options)))
    };
    // The slowest τc keeps the loop's crossover well inside the frequency grid.
    let (mut lo, mut hi) = ((theta.max(scale * 1e-3)) * 1e-3, 30.0 * (theta + scale));
    let (g_hi, m_hi) = at(hi)?;
    if !spec.satisfied_by(&m_hi) {
        return Err(TuneError::InvalidParameter {
            name: "ms",
            value: ms,
            expected: "an Ms bound that SIMC meets with some τc up to 30 (θ + T)",
        });
    }
    let (g_lo, m_lo) = at(lo)?;
    if spec.satisfied_by(&m_lo) {
        return Ok(MsTunedSimc { gains: g_lo, tau_c: lo, margins: m_lo });
    }
    let mut best = MsTunedSimc { gains: g_hi, tau_c: hi, margins: m_hi };
    for _ in 0..100 {
        let mid = (lo * hi).sqrt();
        let (g, m) = at(mid)?;
        if spec.satisfied_by(&m) {
            hi = mid;
            best = MsTunedSimc { gains: g, tau_c: mid, margins: m };
            if ms - m.ms < 1e-4 {
                break;
            }
        } else {
            lo = mid;
        }
        if hi / lo < 1.0 + 1e-12 {
            break;
        }
    }
    Ok(best)
}

/// One point of a trade-off curve: the constrained optimum at one `Ms` bound.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TradeoffPoint {
    /// The `Ms` bound.
    pub ms_bound: f64,
    /// The optimum under it (`None` if no grid point meets it).
    pub optimum: Option<ConstrainedOptimum>,
}

/// The trade-off curve: the constrained optimum's objective for each `Ms` bound in `ms` (the
/// Pareto front between performance and robustness that engineers choose on). The other bounds
/// of `search.spec` stay.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::{tradeoff, ConstrainedSearch, Grid, Objective, Spec};
/// let lp = paper::closed_loop()?;
/// let mut search = ConstrainedSearch::new(Objective::Ise, Spec::none());
/// (search.grid, search.refine) = (Grid::Points(2000), None);
/// let curve = tradeoff(&lp, &paper::case_i_box(), &search, &[1.4, 2.0])?;
/// let (a, b) = (curve[0].optimum.as_ref().unwrap(), curve[1].optimum.as_ref().unwrap());
/// assert!(b.value <= a.value); // a looser bound never costs performance
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn tradeoff<P: Plant + Clone + Send + Sync>(
    lp: &ClosedLoop<P>,
    bounds: &GainBox,
    search: &ConstrainedSearch,
    ms: &[f64],
) -> Result<Vec<TradeoffPoint>> {
    ms.iter()
        .map(|&bound| {
            let s = ConstrainedSearch { spec: search.spec.with_ms(bound)?, ..*search };
            match find_constrained_optimum(lp, bounds, &s) {
                Ok(o) => Ok(TradeoffPoint { ms_bound: bound, optimum: Some(o) }),
                Err(TuneError::SpecInfeasible { .. }) => Ok(TradeoffPoint { ms_bound: bound, optimum: None }),
                Err(e) => Err(e),
            }
        })
        .collect()
}
