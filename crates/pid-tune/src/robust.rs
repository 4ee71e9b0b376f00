//! Robust tuning: objectives beyond setpoint ISE, a robustness spec on the loop's exact margins,
//! and the best gains of a box under that spec.
//!
//! Every objective is an integral in the loop's time units (`Σ e² Δt`, `Σ |e| Δt`): at the
//! paper's `Δt = 1 s` the setpoint ISE is the paper's number bit for bit.

use core::fmt;

use pid_plant::{
    ClosedLoop, DEFAULT_FREQUENCY_POINTS, Disturbance, DisturbanceInput, GainBox, Gains, Margins, Plant, Profile,
    Trajectory,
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
        Ok(Evaluator { objective: *self, setpoint: lp.clone(), load, traj: Trajectory::with_capacity(lp.horizon()) })
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Objective::Ise => f.write_str("setpoint ISE"),
            Objective::Iae => f.write_str("setpoint IAE"),
            Objective::Load { size } => write!(f, "load IAE (step {size})"),
            Objective::Both { load } => write!(f, "setpoint IAE + load IAE (step {load})"),
        }
    }
}

/// An [`Objective`] bound to a loop: [`Evaluator::value`] runs it for given gains.
#[derive(Debug, Clone)]
pub struct Evaluator<P> {
    objective: Objective,
    setpoint: ClosedLoop<P>,
    load: Option<ClosedLoop<P>>,
    traj: Trajectory,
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
            Objective::Ise => match self.setpoint.simulate_bounded(gains, &mut self.traj, bound / dt) {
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

    /// Whether `m` meets the spec (stable, and every bound).
    pub fn satisfied_by(&self, m: &Margins) -> bool {
        self.violation(m) <= 0.0
    }
}

impl fmt::Display for Spec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if let Some(v) = self.ms {
            parts.push(format!("Ms <= {v}"));
        }
        if let Some(v) = self.mt {
            parts.push(format!("Mt <= {v}"));
        }
        if let Some(v) = self.gm {
            parts.push(format!("GM >= {v}"));
        }
        if let Some(v) = self.pm {
            parts.push(format!("PM >= {v} deg"));
        }
        if let Some(v) = self.mks {
            parts.push(format!("Mks <= {v}"));
        }
        if parts.is_empty() { f.write_str("stable") } else { f.write_str(&parts.join(", ")) }
    }
}

/// Frequencies of the coarse grid that screens candidates before their margins are refined.
const SCREEN_POINTS: usize = 200;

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
    /// A grid of about 40 000 points (34 along each free axis), the default polish and the
    /// default frequency grid.
    pub fn new(objective: Objective, spec: Spec) -> Self {
        Self {
            objective,
            spec,
            grid: Grid::Points(40_000),
            refine: Some(NelderMeadOptions { max_evaluations: 600, ..NelderMeadOptions::default() }),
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
    /// the lower (a larger box may do better).
    pub on_edge: Vec<&'static str>,
    /// The best feasible grid point and its value.
    pub grid_gains: Gains,
    /// Its value.
    pub grid_value: f64,
    /// Grid points.
    pub grid_points: usize,
    /// Objective runs (grid and polish).
    pub evaluations: usize,
    /// Refined margin evaluations (the candidates that beat the best feasible point before them
    /// and pass the coarse screen, and the polish's).
    pub margin_evaluations: usize,
}

/// The best gains of `lp` in `bounds` for `search.objective` under `search.spec`: every grid
/// point in parallel (rayon; bit-identical at any thread count), the margins computed only for
/// a point that beats the best feasible one before it in its plane (and first on a coarse
/// 200-point grid, whose peaks, lower bounds of the true ones, reject most infeasible points
/// exactly), then a Nelder–Mead polish
/// that treats an infeasible point as `+∞`. Needs the plant's linear model for the margins
/// ([`pid_plant::PlantError::NotLinear`] otherwise).
///
/// Errors: [`TuneError::SpecInfeasible`] when no grid point is stable and meets the spec (a
/// looser spec, or a larger box), with the smallest violation found.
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
    search.objective.validate()?;
    let fr = lp.frequency_response(search.frequency_points)?;
    let screen = lp.frequency_response(SCREEN_POINTS.min(search.frequency_points))?;
    let layout = Layout::new(&search.grid, bounds)?;
    let (step, dims, grid_points) = (layout.step, layout.dims, layout.points);
    let (lo, hi) = (bounds.low(), bounds.high());
    let at = |i: usize, k: usize| layout.coord(i, k);
    let options = lp.options();
    let spec = search.spec;
    let evaluator = search.objective.evaluator(lp)?;
    // Per Kp plane: the best feasible (value, index), the least violation seen, margin evaluations.
    let (best, least_violation, margin_evaluations) = (0..dims[0])
        .into_par_iter()
        .map_init(
            || evaluator.clone(),
            |ev, a| {
                let mut best = (f64::INFINITY, usize::MAX);
                let mut least = f64::INFINITY;
                let mut checks = 0usize;
                for b in 0..dims[1] {
                    for c in 0..dims[2] {
                        let idx = (a * dims[1] + b) * dims[2] + c;
                        let Ok(g) = bounds.gains([at(0, a), at(1, b), at(2, c)]) else { continue };
                        let v = ev.bounded(g, best.0);
                        if v >= best.0 || v.is_nan() {
                            continue;
                        }
                        // The coarse grid's peaks are lower bounds of the true ones: a point
                        // whose coarse peak already breaks a bound is out, without refining.
                        let rough = screen.grid_margins(g, &options);
                        let over = spec.peak_violation(&rough);
                        if over > 0.0 {
                            least = least.min(over);
                            continue;
                        }
                        checks += 1;
                        let violation = spec.violation(&fr.margins(g, &options));
                        if violation <= 0.0 {
                            best = (v, idx);
                        } else {
                            least = least.min(violation);
                        }
                    }
                }
                (best, least, checks)
            },
        )
        .reduce(
            || ((f64::INFINITY, usize::MAX), f64::INFINITY, 0),
            |x, y| {
                let b = if y.0.0.total_cmp(&x.0.0).then(y.0.1.cmp(&x.0.1)).is_lt() { y.0 } else { x.0 };
                (b, x.1.min(y.1), x.2 + y.2)
            },
        );
    let (grid_value, idx) = best;
    if idx == usize::MAX {
        return Err(TuneError::SpecInfeasible { spec: spec.to_string(), points: grid_points, least_violation });
    }
    let grid_point = layout.point(idx);
    let grid_gains = bounds.gains(grid_point)?;
    let (mut gains, mut value) = (grid_gains, grid_value);
    let mut evaluations = grid_points;
    let mut margin_evaluations = margin_evaluations;
    if let Some(nm_options) = search.refine {
        let mut ev = evaluator.clone();
        let mut objective = |x: &[f64]| {
            let Ok(g) = bounds.gains([x[0], x[1], x[2]]) else { return f64::INFINITY };
            let v = ev.value(g);
            if !v.is_finite() {
                return v;
            }
            margin_evaluations += 1;
            if spec.satisfied_by(&fr.margins(g, &options)) { v } else { f64::INFINITY }
        };
        let nm = nelder_mead(&mut objective, &grid_point, &step, &lo, &hi, nm_options)?;
        evaluations += nm.evaluations;
        if nm.f < grid_value {
            gains = bounds.gains([nm.x[0], nm.x[1], nm.x[2]])?;
            value = nm.f;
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
        if hi[i] > lo[i] && (x[i] - lo[i]) <= 1e-6 * span && i != 0 {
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
        grid_points,
        evaluations,
        margin_evaluations,
    })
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
