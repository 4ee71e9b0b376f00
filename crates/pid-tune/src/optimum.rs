//! The global-optimum search: a dense grid over a gain box, then a bounded Nelder–Mead polish.
//!
//! This is the paper's "pentagram" — the ISE-minimal ideal-form gains in the box — against which
//! every learned result is measured. The grid is split over `Kp` planes and run with rayon; each
//! plane keeps its best point in index order and the planes are reduced with a total order on
//! `(ISE, index)`, so the result is bit-identical whatever the thread count. A run stops as soon
//! as its partial ISE exceeds a bound (ISE only grows with `n`), which changes the cost, never
//! the answer: the bound is the lower of the plane's best so far and the best of a first pass
//! over every fourth point along each axis, which is run first so that even the first planes
//! prune well (3.6× faster on the paper's loop than the planes' own bests alone).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError};
use pid_plant::GainBox;
use pid_plant::Gains;
use pid_plant::Plant;
use pid_plant::PlantError;
use pid_plant::batch::LANES;
use pid_plant::{ClosedLoop, Trajectory};

/// Options of the Nelder–Mead polish.
///
/// ```
/// let o = pid_tune::NelderMeadOptions::default();
/// assert_eq!(o.max_evaluations, 2000);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NelderMeadOptions {
    /// Evaluation budget.
    pub max_evaluations: usize,
    /// Stop when `f_worst − f_best ≤ f_tol · max(|f_best|, 1e-300)` …
    pub f_tol: f64,
    /// … and every vertex is within `x_tol` of the best (max-norm). A negative tolerance never
    /// stops it early: it spends `max_evaluations`.
    pub x_tol: f64,
}

impl Default for NelderMeadOptions {
    fn default() -> Self {
        Self { max_evaluations: 2000, f_tol: 1e-12, x_tol: 1e-9 }
    }
}

/// The result of [`nelder_mead`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NelderMeadResult {
    /// Best point found.
    pub x: Vec<f64>,
    /// Its objective value.
    pub f: f64,
    /// Evaluations used.
    pub evaluations: usize,
    /// `true` if the tolerances were met before the budget ran out.
    pub converged: bool,
}

/// The most dimensions [`nelder_mead`] takes: its simplex is `n + 1` points of `n` coordinates
/// (4096 dimensions: 128 MiB), and its budget of evaluations grows with `n` too.
pub const MAX_NELDER_MEAD_DIM: usize = 1 << 12;

/// Minimises `f` over the box `[lo, hi]` by Nelder–Mead (reflection 1, expansion 2, contraction
/// ½, shrink ½), projecting every trial point onto the box. The initial simplex is `x0` plus
/// `step[i]` along each axis (minus, where plus leaves the box). Deterministic. Errors on
/// lengths that differ, a box that is not finite and ordered (([`pid_plant::PlantError::InvalidGainBox`])),
/// or a step that is not finite and `> 0` or an `x0` that is not finite
/// ([`TuneError::InvalidParameter`]), and on more than [`MAX_NELDER_MEAD_DIM`] dimensions
/// ([`TuneError::TooLarge`]: the simplex holds `n + 1` points of `n`).
///
/// ```
/// use pid_tune::{nelder_mead, NelderMeadOptions};
/// let r = nelder_mead(|x| (x[0] - 1.0).powi(2) + (x[1] + 3.0).powi(2), &[0.0, 0.0], &[0.5, 0.5],
///                     &[-5.0, -2.0], &[5.0, 5.0], NelderMeadOptions::default())?;
/// assert!((r.x[0] - 1.0).abs() < 1e-6 && (r.x[1] + 2.0).abs() < 1e-9); // x₁ = −3 is outside: bound
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn nelder_mead(
    mut f: impl FnMut(&[f64]) -> f64,
    x0: &[f64],
    step: &[f64],
    lo: &[f64],
    hi: &[f64],
    options: NelderMeadOptions,
) -> Result<NelderMeadResult> {
    let n = x0.len();
    if n == 0 || step.len() != n || lo.len() != n || hi.len() != n {
        return Err(TuneError::InvalidParameter {
            name: "nelder_mead dimension",
            value: n as f64,
            expected: "x0, step, lo, hi of one non-zero length",
        });
    }
    if n > MAX_NELDER_MEAD_DIM {
        return Err(TuneError::TooLarge { what: "nelder_mead dimension", value: n as f64, max: MAX_NELDER_MEAD_DIM });
    }
    for i in 0..n {
        if !(lo[i].is_finite() && hi[i].is_finite() && lo[i] <= hi[i]) {
            return Err(PlantError::InvalidGainBox { dim: i, lo: lo[i], hi: hi[i] }.into());
        }
        if !x0[i].is_finite() {
            // A NaN would pass the projection and every comparison: "converged" at once.
            return Err(TuneError::InvalidParameter {
                name: "nelder_mead x0",
                value: x0[i],
                expected: "a finite starting point",
            });
        }
        if !(step[i].is_finite() && step[i] > 0.0) {
            return Err(TuneError::InvalidParameter {
                name: "nelder_mead step",
                value: step[i],
                expected: "a finite step > 0",
            });
        }
    }
    let project = |x: &mut [f64]| x.iter_mut().enumerate().for_each(|(i, v)| *v = v.clamp(lo[i], hi[i]));
    let mut evals = 0usize;
    let mut eval = |x: &[f64], evals: &mut usize| {
        *evals += 1;
        let v = f(x);
        if v.is_nan() { f64::INFINITY } else { v }
    };
    let mut simplex: Vec<Vec<f64>> = Vec::with_capacity(n + 1);
    let mut start = x0.to_vec();
    project(&mut start);
    simplex.push(start.clone());
    for i in 0..n {
        let mut v = start.clone();
        v[i] = if v[i] + step[i] <= hi[i] { v[i] + step[i] } else { v[i] - step[i] };
        project(&mut v);
        simplex.push(v);
    }
    let mut fv: Vec<f64> = simplex.iter().map(|x| eval(x, &mut evals)).collect();
    let mut converged = false;
    let mut order: Vec<usize> = (0..=n).collect();
    let trial = |c: &[f64], dir: &[f64], t: f64| -> Vec<f64> {
        let mut x: Vec<f64> = (0..n).map(|i| c[i] + t * (dir[i] - c[i])).collect();
        project(&mut x);
        x
    };
    while evals < options.max_evaluations {
        order.sort_by(|&a, &b| fv[a].total_cmp(&fv[b]).then(a.cmp(&b)));
        let (best, worst, second) = (order[0], order[n], order[n - 1]);
        let spread = (0..=n)
            .map(|k| (0..n).map(|i| (simplex[k][i] - simplex[best][i]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        if fv[worst] - fv[best] <= options.f_tol * fv[best].abs().max(1e-300) && spread <= options.x_tol {
            converged = true;
            break;
        }
        let centroid: Vec<f64> =
            (0..n).map(|i| order[..n].iter().map(|&k| simplex[k][i]).sum::<f64>() / n as f64).collect();
        let xr = trial(&centroid, &simplex[worst], -1.0);
        let fr = eval(&xr, &mut evals);
        if fr < fv[best] {
            let xe = trial(&centroid, &simplex[worst], -2.0);
            let fe = eval(&xe, &mut evals);
            (simplex[worst], fv[worst]) = if fe < fr { (xe, fe) } else { (xr, fr) };
            continue;
        }
        if fr < fv[second] {
            (simplex[worst], fv[worst]) = (xr, fr);
            continue;
        }
        let (xc, fc, accept) = if fr < fv[worst] {
            let xc = trial(&centroid, &xr, 0.5);
            let fc = eval(&xc, &mut evals);
            (xc, fc, fc <= fr)
        } else {
            let xc = trial(&centroid, &simplex[worst], 0.5);
            let fc = eval(&xc, &mut evals);
            (xc, fc, fc < fv[worst])
        };
        if accept {
            (simplex[worst], fv[worst]) = (xc, fc);
            continue;
        }
        let xb = simplex[best].clone();
        for &k in &order[1..] {
            let x = trial(&xb, &simplex[k], 0.5);
            fv[k] = eval(&x, &mut evals);
            simplex[k] = x;
        }
    }
    let best = (0..=n).min_by(|&a, &b| fv[a].total_cmp(&fv[b]).then(a.cmp(&b))).unwrap_or(0);
    Ok(NelderMeadResult { x: simplex[best].clone(), f: fv[best], evaluations: evals, converged })
}

/// How the grid of [`find_optimum`] is laid out.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::{find_optimum, Grid, OptimumSearch};
/// // About 1000 points: 10 along each axis of the paper's Case I box.
/// let search = OptimumSearch { grid: Grid::Points(1000), refine: None };
/// let opt = find_optimum(&paper::closed_loop()?, &paper::case_i_box(), &search)?;
/// assert_eq!((opt.grid_points, opt.grid_step), (1000, [15.0 / 9.0, 15.0 / 9.0, 10.0 / 9.0]));
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Grid {
    /// A step per dimension `[ΔKp, ΔτI, ΔτD]` (τI and τD in seconds), each no longer than the
    /// box's extent along it.
    Step([f64; 3]),
    /// At most this many points in all, the same count `m ≥ 2` along every axis the box does not
    /// fix (`m^k ≤ n` for `k` such axes): the steps follow from the box.
    Points(usize),
}

impl Grid {
    /// The steps for `bounds`.
    pub fn steps(&self, bounds: &GainBox) -> Result<[f64; 3]> {
        let (lo, hi) = (bounds.low(), bounds.high());
        match *self {
            Grid::Step(step) => {
                for i in 0..3 {
                    let name = ["step kp", "step ti", "step td"][i];
                    if !(step[i].is_finite() && step[i] > 0.0) {
                        return Err(TuneError::InvalidParameter {
                            name,
                            value: step[i],
                            expected: "a finite step > 0",
                        });
                    }
                    // A step longer than the box would search one corner of it and call that the optimum.
                    if hi[i] > lo[i] && step[i] > hi[i] - lo[i] {
                        return Err(TuneError::InvalidParameter {
                            name,
                            value: step[i],
                            expected: "a step no longer than the box's extent along it",
                        });
                    }
                }
                Ok(step)
            }
            Grid::Points(n) => {
                if n > MAX_GRID_POINTS {
                    return Err(TuneError::TooLarge { what: "grid points", value: n as f64, max: MAX_GRID_POINTS });
                }
                let k = (0..3).filter(|&i| hi[i] > lo[i]).count() as u32;
                if k == 0 {
                    return Ok([1.0; 3]); // a box that is one point: one run
                }
                // The largest m with m^k <= n: the float root (n ≤ MAX_GRID_POINTS, so the cast is
                // exact), corrected by exact integer powers.
                let fits = |m: usize| m.checked_pow(k).is_some_and(|p| p <= n);
                let mut m = ((n as f64).powf(1.0 / f64::from(k)).floor() as usize).max(2);
                while m > 2 && !fits(m) {
                    m -= 1;
                }
                while fits(m + 1) {
                    m += 1;
                }
                if !fits(2) {
                    return Err(TuneError::InvalidParameter {
                        name: "grid points",
                        value: n as f64,
                        expected: "at least 2 points along each free axis of the box: 2^k in all for k free axes (8 with three)",
                    });
                }
                Ok(core::array::from_fn(|i| if hi[i] > lo[i] { (hi[i] - lo[i]) / (m - 1) as f64 } else { 1.0 }))
            }
        }
    }
}

/// How to search a gain box: the grid, then (optionally) a bounded Nelder–Mead polish.
///
/// ```
/// use pid_tune::{Grid, OptimumSearch};
/// let s = OptimumSearch::default();
/// assert_eq!(s.grid, Grid::Points(1_000_000));
/// assert_eq!(OptimumSearch::with_step([0.1; 3]).grid, Grid::Step([0.1; 3]));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OptimumSearch {
    /// The grid.
    pub grid: Grid,
    /// The polish; `None` keeps the grid point.
    pub refine: Option<NelderMeadOptions>,
}

impl OptimumSearch {
    /// A grid of the given steps, polished by the default Nelder–Mead.
    pub fn with_step(step: [f64; 3]) -> Self {
        Self { grid: Grid::Step(step), ..Self::default() }
    }
}

impl Default for OptimumSearch {
    /// About a million grid points (100 along each free axis), then the default polish.
    fn default() -> Self {
        Self { grid: Grid::Points(1_000_000), refine: Some(NelderMeadOptions::default()) }
    }
}

/// The most grid points [`find_optimum`] runs (16 s on one core of a 2-vCPU Xeon for the paper's
/// plant in the command line's default box).
pub const MAX_GRID_POINTS: usize = 200_000_000;

/// The best gains in a box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Optimum {
    /// The gains after the polish (τI floored by the box).
    pub gains: Gains,
    /// Their ISE.
    pub ise: f64,
    /// The best grid point.
    pub grid_gains: Gains,
    /// Its ISE.
    pub grid_ise: f64,
    /// The grid's step per dimension.
    pub grid_step: [f64; 3],
    /// The grid's points.
    pub grid_points: usize,
    /// Closed-loop runs, pruned or not: the grid's points, its first pass's (every fourth point
    /// along each axis, about 1/64 of them, run first for a pruning bound) and the polish's.
    pub evaluations: usize,
}

/// A grid laid over a box: its steps, its points along each axis and in all (at most
/// [`MAX_GRID_POINTS`]), and the point of each index (`(a · dims₁ + b) · dims₂ + c`).
pub(crate) struct Layout {
    lo: [f64; 3],
    pub(crate) step: [f64; 3],
    pub(crate) dims: [usize; 3],
    pub(crate) points: usize,
}

impl Layout {
    pub(crate) fn new(grid: &Grid, bounds: &GainBox) -> Result<Self> {
        let step = grid.steps(bounds)?;
        let (lo, hi) = (bounds.low(), bounds.high());
        let too_many = |value: f64| TuneError::TooLarge { what: "grid points", value, max: MAX_GRID_POINTS };
        let mut dims = [0usize; 3];
        for i in 0..3 {
            dims[i] = grid_axis(lo[i], hi[i], step[i]).ok_or_else(|| too_many((hi[i] - lo[i]) / step[i]))?;
        }
        let points = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).filter(|&n| n <= MAX_GRID_POINTS);
        let points = points.ok_or_else(|| too_many(dims.iter().map(|&d| d as f64).product()))?;
        Ok(Self { lo, step, dims, points })
    }

    /// The `k`-th grid value along axis `i`.
    pub(crate) fn coord(&self, i: usize, k: usize) -> f64 {
        self.lo[i] + k as f64 * self.step[i]
    }

    /// The flat indices of the `Kp` plane `a` whose `τI` and `τD` indices are multiples of
    /// `stride`, in index order (one worker's share of a pass).
    pub(crate) fn plane(&self, a: usize, stride: usize) -> impl Iterator<Item = usize> + use<> {
        let [_, d1, d2] = self.dims;
        (0..d1).step_by(stride).flat_map(move |b| (0..d2).step_by(stride).map(move |c| (a * d1 + b) * d2 + c))
    }

    /// The point of a flat index.
    pub(crate) fn point(&self, idx: usize) -> [f64; 3] {
        let d = self.dims;
        [self.coord(0, idx / (d[1] * d[2])), self.coord(1, (idx / d[2]) % d[1]), self.coord(2, idx % d[2])]
    }
}

/// Grid points along one axis, or `None` if there would be more than `MAX_GRID_POINTS`.
/// (`lo ≤ hi` and `step > 0` are finite, so `n` is a finite number ≥ 0 or `+∞` before the cast.)
fn grid_axis(lo: f64, hi: f64, step: f64) -> Option<usize> {
    let n = ((hi - lo) / step + 1e-9).floor();
    (n < MAX_GRID_POINTS as f64).then(|| n as usize + 1)
}

/// The stride of [`find_optimum`]'s first pass along each axis.
const COARSE_STRIDE: usize = 4;

/// The best `(ISE, index)` over the grid points whose every axis index is a multiple of `stride`,
/// runs pruned by `bound` from the start (exact: a run is stopped only once its partial ISE is
/// above `bound`, so a point whose ISE is at most `bound` always completes). `(+∞, usize::MAX)` if
/// no point completes.
fn scan<P: Plant + Clone + Send + Sync>(
    lp: &ClosedLoop<P>,
    bounds: &GainBox,
    layout: &Layout,
    stride: usize,
    bound: f64,
) -> (f64, usize) {
    let dims = layout.dims;
    (0..dims[0].div_ceil(stride))
        .into_par_iter()
        .map_init(
            || (lp.clone(), Trajectory::with_capacity(lp.horizon()), Vec::new(), Vec::with_capacity(LANES)),
            |(lp, traj, ring, batch), a| {
                let a = a * stride;
                let mut best = (f64::INFINITY, usize::MAX);
                // `LANES` points at a time in SIMD lanes where the plant allows it, each batch
                // pruned by the best ISE before it or `bound`, whichever is lower.
                let mut flush = |batch: &mut Vec<(Gains, usize)>, best: &mut (f64, usize)| {
                    let gains: [Gains; LANES] = core::array::from_fn(|l| batch[l.min(batch.len() - 1)].0);
                    let mut out = [f64::INFINITY; LANES];
                    let limit = best.0.min(bound);
                    let simd = lp.simd_lanes(&gains[..batch.len()], limit, ring, &mut out[..batch.len()]);
                    for (l, &(g, idx)) in batch.iter().enumerate() {
                        // One by one where the plant has no lanes or the lanes left it undecided.
                        let ise = match simd {
                            Ok(true) if !out[l].is_nan() => out[l],
                            _ => lp.simulate_bounded(g, traj, limit).ok().flatten().unwrap_or(f64::INFINITY),
                        };
                        if ise < best.0 {
                            *best = (ise, idx);
                        }
                    }
                    batch.clear();
                };
                for idx in layout.plane(a, stride) {
                    let Ok(g) = bounds.gains(layout.point(idx)) else { continue };
                    batch.push((g, idx));
                    if batch.len() == LANES {
                        flush(batch, &mut best);
                    }
                }
                if !batch.is_empty() {
                    flush(batch, &mut best);
                }
                best
            },
        )
        .reduce(
            || (f64::INFINITY, usize::MAX),
            |x, y| if y.0.total_cmp(&x.0).then(y.1.cmp(&x.1)).is_lt() { y } else { x },
        )
}

/// Finds the ISE-minimal ideal-form gains of `lp` in `bounds` (grid, then Nelder–Mead).
///
/// The grid runs in parallel on rayon's pool, each worker on its own clone of the loop; the
/// result is bit-identical whatever the thread count. That, and the pruning's exactness, assume
/// that a run depends only on its gains, as on any noise-free plant; on a plant measured with
/// noise ([`pid_plant::MeasurementNoise`]) every run is one draw, and the answer is the best draw.
///
/// ```
/// use pid_plant::{paper, GainBox};
/// use pid_tune::{find_optimum, OptimumSearch};
/// let lp = paper::closed_loop()?;
/// let coarse = OptimumSearch::with_step([1.0; 3]);
/// let opt = find_optimum(&lp, &paper::case_i_box(), &coarse)?;
/// assert!(opt.ise <= opt.grid_ise);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn find_optimum<P: Plant + Clone + Send + Sync>(
    lp: &ClosedLoop<P>,
    bounds: &GainBox,
    search: &OptimumSearch,
) -> Result<Optimum> {
    let layout = Layout::new(&search.grid, bounds)?;
    let (step, dims, grid_points) = (layout.step, layout.dims, layout.points);
    let (lo, hi) = (bounds.low(), bounds.high());
    let k = lp.horizon();
    // A first pass over every fourth point along each axis (about 1/64 of the grid) finds an ISE
    // that the whole grid's best cannot exceed; with it as the bound from the first run on, the
    // full pass prunes most runs early instead of only once its own planes have found good points.
    let coarse = scan(lp, bounds, &layout, COARSE_STRIDE, f64::INFINITY);
    let mut best = scan(lp, bounds, &layout, 1, coarse.0);
    if best.1 == usize::MAX && coarse.1 != usize::MAX {
        // Only a plant whose runs differ from one run to the next (a noisy sensor) gets here: the
        // first pass's draw was below every draw of the whole grid. Search it again unbounded.
        best = scan(lp, bounds, &layout, 1, f64::INFINITY);
    }
    let (grid_ise, idx) = best;
    if idx == usize::MAX {
        return Err(TuneError::NoStableGains { points: grid_points });
    }
    let grid_point = layout.point(idx);
    let grid_gains = bounds.gains(grid_point)?;
    let mut result = Optimum {
        gains: grid_gains,
        ise: grid_ise,
        grid_gains,
        grid_ise,
        grid_step: step,
        grid_points,
        evaluations: grid_points + dims.iter().map(|&d| d.div_ceil(COARSE_STRIDE)).product::<usize>(),
    };
    if let Some(options) = search.refine {
        let mut lp = lp.clone();
        let mut traj = Trajectory::with_capacity(k);
        let mut objective =
            |x: &[f64]| bounds.gains([x[0], x[1], x[2]]).map_or(f64::INFINITY, |g| lp.ise_or_inf(g, &mut traj));
        let nm = nelder_mead(&mut objective, &grid_point, &step, &lo, &hi, options)?;
        result.evaluations += nm.evaluations;
        if nm.f < grid_ise {
            result.gains = bounds.gains([nm.x[0], nm.x[1], nm.x[2]])?;
            result.ise = nm.f;
        }
    }
    Ok(result)
}
