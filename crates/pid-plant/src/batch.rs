//! Many gain triples on one loop at once: the closed loop of [`crate::ClosedLoop`] run in SIMD
//! lanes, one candidate per lane.
//!
//! Independent runs of one loop differ only in their gains, so a batch of runs is the same
//! recurrence on arrays of values, one per run: every operation of the scalar loop, in the same
//! order, lane by lane. The arrays compile to the vector unit pulp's safe runtime dispatch
//! selects — [`LANES`] lanes as two AVX-512 registers, or two batches of eight as two AVX2
//! registers each — and because each lane performs exactly the scalar loop's IEEE operations
//! (no fused multiply-adds), every ISE is **bit-identical** to
//! [`crate::ClosedLoop::simulate_bounded`]'s at any width. A lane that diverges or whose partial
//! ISE passes the bound stops counting, as the scalar run stops; the batch ends when every lane
//! has.

use crate::closed_loop::{ClosedLoop, DIVERGENCE_BOUND, DisturbanceInput};
use crate::discrete::DiscretePlant;
use crate::error::{PlantError, Result};
use crate::gains::Gains;
use crate::pid::{AntiWindup, DerivativeOn, Pid};
use crate::plant::Plant;

/// Runs per batch: sixteen, as two AVX-512 registers of f64 on a machine with AVX-512, or as two
/// batches of eight (two AVX2 registers each) without it; eight lanes is the fastest width
/// measured with AVX2, sixteen with AVX-512 (see `docs/PERFORMANCE.md`).
pub const LANES: usize = 16;

impl<P: Plant> ClosedLoop<P> {
    /// The ISE of the loop under each of `gains`, into `out`: exactly
    /// `simulate_bounded(g, traj, bound)`'s ISE, or `+∞` where that run diverges or its partial
    /// ISE passes `bound` (`f64::INFINITY`: no bound).
    ///
    /// For a [`DiscretePlant`] of order up to 4 (see [`Plant::linear`]) the runs go [`LANES`] at
    /// a time in SIMD lanes, several times faster than one by one; any other plant runs them one
    /// by one. The results are the same bits either way.
    ///
    /// ```
    /// use pid_plant::{paper, Gains, Trajectory};
    /// let mut lp = paper::closed_loop()?;
    /// let gains: Vec<Gains> = (1..=20).map(|k| Gains::new(0.2 * k as f64, 10.0, 3.0)).collect::<Result<_, _>>()?;
    /// let mut ise = vec![0.0; gains.len()];
    /// lp.ise_batch(&gains, f64::INFINITY, &mut ise)?;
    /// let mut traj = Trajectory::with_capacity(lp.horizon());
    /// for (g, batch) in gains.iter().zip(&ise) {
    ///     assert_eq!(lp.ise_or_inf(*g, &mut traj).to_bits(), batch.to_bits());
    /// }
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn ise_batch(&mut self, gains: &[Gains], bound: f64, out: &mut [f64]) -> Result<()> {
        if gains.len() != out.len() {
            return Err(PlantError::InvalidParameter {
                name: "ise_batch out",
                value: out.len() as f64,
                expected: "one slot per gain triple",
            });
        }
        if bound.is_nan() {
            return Err(PlantError::InvalidParameter { name: "bound", value: bound, expected: "a number (or +inf)" });
        }
        let mut ring = Vec::new();
        let mut traj = None;
        for (g, o) in gains.chunks(LANES).zip(out.chunks_mut(LANES)) {
            let lanes = self.simd_lanes(g, bound, &mut ring, o)?;
            for (g, o) in g.iter().zip(o.iter_mut()) {
                // One by one: every run when the plant has no lanes, else the rare one the lanes
                // left undecided (NaN).
                if lanes && !o.is_nan() {
                    continue;
                }
                let traj = traj.get_or_insert_with(|| crate::closed_loop::Trajectory::with_capacity(self.horizon()));
                *o = match self.simulate_bounded(*g, traj, bound) {
                    Ok(Some(ise)) => ise,
                    Ok(None) | Err(PlantError::Diverged { .. }) => f64::INFINITY,
                    Err(e) => return Err(e),
                };
            }
        }
        Ok(())
    }

    /// Up to [`LANES`] runs in SIMD lanes into `out` (as [`ClosedLoop::ise_batch`]), with `ring`
    /// as the lanes' delay line (sized here, kept by the caller to not allocate again); `false`,
    /// with nothing done, when the plant has no fixed-order linear kernel.
    ///
    /// A lane's result is NaN when the lanes cannot decide it: its ISE passed
    /// [`undecided_above`] (but not `bound`), so its output may have left the divergence bound.
    /// The caller runs that gain triple one by one. Otherwise it is the scalar run's result, bit
    /// for bit: its ISE, or `+∞` where that run diverges or passes `bound`.
    pub(crate) fn simd_lanes(&self, gains: &[Gains], bound: f64, ring: &mut Vec<f64>, out: &mut [f64]) -> Result<bool> {
        self.simd_lanes_at(gains, bound, ring, out, None)
    }

    /// [`ClosedLoop::simd_lanes`] with the lanes per batch forced to `width` (8 or 16; `None`:
    /// the machine's), so the tests run both on any machine.
    fn simd_lanes_at(
        &self,
        gains: &[Gains],
        bound: f64,
        ring: &mut Vec<f64>,
        out: &mut [f64],
        width: Option<usize>,
    ) -> Result<bool> {
        let Some(plant) = self.plant().linear().filter(|p| p.order() <= 4 && !p.direct_feedthrough()) else {
            return Ok(false);
        };
        let Some(undecided) = undecided_above(self.setpoint().max_abs()) else {
            return Ok(false);
        };
        let Some(&first) = gains.first() else {
            return Ok(true);
        };
        // The options, Δt and limits are the same for every lane: `Pid::new` checks them once.
        Pid::new(first, self.options(), self.dt(), Some(self.actuator()))?;
        ring.resize(plant.delay_samples() * LANES, 0.0);
        let wide = width.map_or_else(|| arch().dispatch(Wide), |w| w == LANES);
        if wide {
            batches::<LANES, P>(self, plant, gains, bound, undecided, ring, out);
        } else {
            batches::<{ LANES / 2 }, P>(self, plant, gains, bound, undecided, ring, out);
        }
        Ok(true)
    }
}

/// The ISE above which a lane's run may have diverged, for setpoints within `±r_max`; `None`
/// when the setpoint itself comes near the divergence bound `B` (the lanes do not run then).
///
/// The lanes do not watch the output for divergence: that took a running `max |y|` a lane-sample
/// and two registers a variable. They use the ISE instead. A run whose output leaves `±B` at
/// some sample has `|e| = |r − y| > B − r_max` there, so its ISE from then on is at least
/// `(B − r_max)²` (up to three roundings: the ISE is a sum of non-negative terms, and rounding
/// is monotone). A lane whose final ISE is at most half that never diverged, and its ISE is the
/// scalar run's. A lane above it is left to the scalar run: on a stable plant behind an
/// actuator's limits the output stays far below `B`, so that never happens; a diverging lane
/// on an unstable plant costs one scalar run, which stops at the divergence.
fn undecided_above(r_max: f64) -> Option<f64> {
    let margin = DIVERGENCE_BOUND - r_max;
    (margin >= 0.5 * DIVERGENCE_BOUND).then_some(0.5 * margin * margin)
}

fn arch() -> &'static pulp::Arch {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    ARCH.get_or_init(pulp::Arch::new)
}

/// Whether the vector unit pulp selected holds eight f64 (AVX-512), so that a batch runs as
/// sixteen lanes at once rather than as two batches of eight.
struct Wide;

impl pulp::WithSimd for Wide {
    type Output = bool;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> bool {
        core::mem::size_of::<S::f64s>() >= 64
    }
}

/// One batch of `L` lanes as a pulp operation: `with_simd` is inlined into the function pulp
/// compiles for the machine's vector unit, and so is everything it calls (`#[inline(always)]`).
struct Kernel<'a, P, const L: usize> {
    lp: &'a ClosedLoop<P>,
    plant: &'a DiscretePlant,
    lanes: &'a Lanes<L>,
    /// A lane stops counting once its ISE passes this.
    limit: f64,
    ring: &'a mut [[f64; L]],
}

impl<P: Plant, const L: usize> pulp::WithSimd for Kernel<'_, P, L> {
    type Output = [f64; L];
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> [f64; L] {
        let Kernel { lp, plant, lanes, limit, ring } = self;
        match plant.order() {
            0 => run::<0, L, P>(lp, plant, lanes, limit, ring),
            1 => run::<1, L, P>(lp, plant, lanes, limit, ring),
            2 => run::<2, L, P>(lp, plant, lanes, limit, ring),
            3 => run::<3, L, P>(lp, plant, lanes, limit, ring),
            _ => run::<4, L, P>(lp, plant, lanes, limit, ring),
        }
    }
}

/// `gains` in batches of `L` lanes into `out`, as [`ClosedLoop::simd_lanes`] describes.
fn batches<const L: usize, P: Plant>(
    lp: &ClosedLoop<P>,
    plant: &DiscretePlant,
    gains: &[Gains],
    bound: f64,
    undecided: f64,
    ring: &mut [f64],
    out: &mut [f64],
) {
    let ring = &mut ring.as_chunks_mut::<L>().0[..plant.delay_samples()];
    // The lanes' own bound: past `undecided` (if lower), a lane stops counting too.
    let limit = bound.min(undecided);
    for (g, o) in gains.chunks(L).zip(out.chunks_mut(L)) {
        let lanes = Lanes::<L>::new(lp, g);
        let ise = arch().dispatch(Kernel { lp, plant, lanes: &lanes, limit, ring: &mut *ring });
        for (o, ise) in o.iter_mut().zip(ise) {
            *o = if ise <= limit {
                ise
            } else if ise <= bound {
                f64::NAN
            } else {
                f64::INFINITY
            };
        }
    }
}

/// Each lane's PID coefficients, computed as the scalar [`Pid`] computes its own (so they are
/// its very numbers).
struct Lanes<const L: usize> {
    kp: [f64; L],
    ki: [f64; L],
    kd_gain: [f64; L],
    filter_a: f64,
    /// No derivative filter, and no lane's `Kd/Δt · Δe` can overflow while its output stays
    /// within [`DIVERGENCE_BOUND`]: then the scalar loop's `0 · D_{n−1}` is always a zero, and
    /// the derivative term is `Kd/Δt · Δe` alone, up to the sample where the scalar run
    /// diverges (by which the lane's ISE has passed [`undecided_above`], so that its later
    /// samples do not count).
    plain_derivative: bool,
}

impl<const L: usize> Lanes<L> {
    /// Up to `L` (at least one) gain triples, on a loop whose options `Pid::new` has accepted;
    /// a short batch repeats its last triple in the spare lanes.
    #[inline(always)]
    fn new<P: Plant>(lp: &ClosedLoop<P>, gains: &[Gains]) -> Self {
        let last = gains.len() - 1;
        let gains: [Gains; L] = core::array::from_fn(|l| gains[l.min(last)]);
        let ([kp, ki, kd_gain], filter_a) = Pid::coefficients_of(&gains, &lp.options(), lp.dt());
        // Up to the divergence |y| ≤ B at every sample, so |Δe| ≤ 2 (B + max |r|) and
        // |Δy| ≤ 2B.
        let delta_max = 2.0 * (DIVERGENCE_BOUND + lp.setpoint().max_abs());
        let plain_derivative = filter_a == 0.0 && kd_gain.iter().all(|k| (k.abs() * delta_max).is_finite());
        Self { kp, ki, kd_gain, filter_a, plain_derivative }
    }
}

/// One batch of the loop on a plant of order `N` in `L` lanes, with the PID's options fixed for
/// the run (one straight-line loop per combination): each lane's ISE, which is only final where
/// it is at most `bound` (a lane past it stops counting; a NaN is past every bound).
#[inline(always)]
fn run<const N: usize, const L: usize, P: Plant>(
    lp: &ClosedLoop<P>,
    plant: &DiscretePlant,
    lanes: &Lanes<L>,
    bound: f64,
    ring: &mut [[f64; L]],
) -> [f64; L] {
    let o = lp.options();
    match (o.derivative_on, o.anti_windup) {
        (DerivativeOn::Error, AntiWindup::ClampOnly) => run_with::<N, L, false, 0, P>(lp, plant, lanes, bound, ring),
        (DerivativeOn::Error, AntiWindup::Conditional) => run_with::<N, L, false, 1, P>(lp, plant, lanes, bound, ring),
        (DerivativeOn::Error, AntiWindup::BackCalculation { .. }) => {
            run_with::<N, L, false, 2, P>(lp, plant, lanes, bound, ring)
        }
        (DerivativeOn::Measurement, AntiWindup::ClampOnly) => {
            run_with::<N, L, true, 0, P>(lp, plant, lanes, bound, ring)
        }
        (DerivativeOn::Measurement, AntiWindup::Conditional) => {
            run_with::<N, L, true, 1, P>(lp, plant, lanes, bound, ring)
        }
        (DerivativeOn::Measurement, AntiWindup::BackCalculation { .. }) => {
            run_with::<N, L, true, 2, P>(lp, plant, lanes, bound, ring)
        }
    }
}

/// [`run`] for one combination of the PID's options (see [`PidLanes::step`]): the scalar loop's
/// operations, lane by lane.
#[inline(always)]
fn run_with<const N: usize, const L: usize, const MEAS: bool, const AW: u8, P: Plant>(
    lp: &ClosedLoop<P>,
    plant: &DiscretePlant,
    lanes: &Lanes<L>,
    bound: f64,
    ring: &mut [[f64; L]],
) -> [f64; L] {
    let a: [[f64; N]; N] = core::array::from_fn(|i| core::array::from_fn(|j| plant.a()[i * N + j]));
    let b: [f64; N] = core::array::from_fn(|i| plant.b()[i]);
    let c: [f64; N] = core::array::from_fn(|i| plant.c()[i]);
    let d = plant.feedthrough();
    let feedthrough = d != 0.0;
    let (limits, options) = (lp.actuator(), lp.options());
    let tracking = match options.anti_windup {
        AntiWindup::BackCalculation { tracking_time } => lp.dt() / tracking_time,
        _ => 0.0,
    };
    let mut x = [[0.0; L]; N];
    let mut pid = PidLanes {
        integral: [0.0; L],
        derivative: [0.0; L],
        prev_e: [0.0; L],
        prev_y: [0.0; L],
        limits: (limits.min(), limits.max()),
        tracking,
    };
    let mut ise = [0.0; L];
    ring.fill([0.0; L]);
    let mut head = 0;
    let mut setpoint = lp.setpoint().cursor();
    let mut dist = lp.disturbance().map(|d| (d.profile.cursor(), d.input == DisturbanceInput::PlantInput));
    let horizon = lp.horizon();
    for k in 0..horizon {
        // y_n = D u_{n−d} + C x_n (the input on its way when there is feedthrough). Without
        // feedthrough the scalar loop's `D·0 + c₀x₀` is `c₀x₀` here, and without a disturbance
        // its `+ 0`s are left out: they only change the sign of a zero, which no later operation
        // (no division) can turn into another value.
        let mut y = [0.0; L];
        if feedthrough {
            let w_known = ring.get(head).copied().unwrap_or([0.0; L]);
            for l in 0..L {
                y[l] = d * w_known[l];
            }
            for i in 0..N {
                for l in 0..L {
                    y[l] += c[i] * x[i][l];
                }
            }
        } else if N > 0 {
            for l in 0..L {
                y[l] = c[0] * x[0][l];
            }
            for i in 1..N {
                for l in 0..L {
                    y[l] += c[i] * x[i][l];
                }
            }
        }
        let mut load = 0.0;
        if let Some((cursor, at_input)) = dist.as_mut() {
            let disturbance = cursor.at(k);
            let out_dist = if *at_input { 0.0 } else { disturbance };
            load = if *at_input { disturbance } else { 0.0 };
            for v in y.iter_mut() {
                *v += out_dist;
            }
        }
        // No divergence test: see `undecided_above`. A NaN output makes the ISE NaN for good.
        let r = setpoint.at(k);
        // The PID of `Pid::update` and the ISE, as in the scalar run.
        let mut u = [0.0; L];
        let first = k == 0;
        pid.step::<MEAS, AW>(lanes, r, &y, first, &mut u, &mut ise);
        // A lane is out once its ISE has passed `bound` (or is NaN), and stays so (the ISE only
        // grows, a NaN stays): the batch ends when every lane is, checked every few samples.
        if k % 8 == 7 && !ise.iter().any(|&v| v <= bound) {
            return ise;
        }
        // u_n (plus a load) into the delay line; x_{n+1} = A x_n + B u_{n−d}.
        let mut w = u;
        if dist.is_some() {
            for l in 0..L {
                w[l] = u[l] + load;
            }
        }
        if let Some(slot) = ring.get_mut(head) {
            w = core::mem::replace(slot, w);
            head += 1;
            if head == ring.len() {
                head = 0;
            }
        }
        let xs = x;
        for i in 0..N {
            for l in 0..L {
                let mut acc = b[i] * w[l];
                for j in 0..N {
                    acc += a[i][j] * xs[j][l];
                }
                x[i][l] = acc;
            }
        }
    }
    ise
}

/// The PID's state in every lane.
struct PidLanes<const L: usize> {
    integral: [f64; L],
    derivative: [f64; L],
    prev_e: [f64; L],
    prev_y: [f64; L],
    /// `(u_min, u_max)`.
    limits: (f64, f64),
    /// `Δt/T_t` of back-calculation.
    tracking: f64,
}

impl<const L: usize> PidLanes<L> {
    /// `Saturation::apply` as a `max` and a `min`: `u_min` from `u ≤ u_min` or NaN, then `u_max`
    /// from that at or above `u_max` (the same value as the scalar clamp, since `u_min < u_max`).
    #[inline(always)]
    fn apply(&self, u: f64) -> f64 {
        let low = if u > self.limits.0 { u } else { self.limits.0 };
        if low < self.limits.1 { low } else { self.limits.1 }
    }

    /// One `Pid::update` in every lane: derivative on the measurement (`MEAS`) or the error,
    /// anti-windup by clamping only (`AW = 0`), conditional integration (1) or back-calculation (2);
    /// and `e²` added to the ISE.
    #[inline(always)]
    fn step<const MEAS: bool, const AW: u8>(
        &mut self,
        lanes: &Lanes<L>,
        r: f64,
        y: &[f64; L],
        first: bool,
        u: &mut [f64; L],
        ise: &mut [f64; L],
    ) {
        for l in 0..L {
            let e = r - y[l];
            let delta = if MEAS { -(y[l] - if first { y[l] } else { self.prev_y[l] }) } else { e - self.prev_e[l] };
            self.prev_e[l] = e;
            self.prev_y[l] = y[l];
            let dd = if lanes.plain_derivative {
                lanes.kd_gain[l] * delta
            } else {
                lanes.filter_a * self.derivative[l] + lanes.kd_gain[l] * delta
            };
            self.derivative[l] = dd;
            let p = lanes.kp[l] * e;
            let candidate = self.integral[l] + lanes.ki[l] * e;
            let v = p + candidate + dd;
            let clamped = self.apply(v);
            u[l] = match AW {
                0 => {
                    self.integral[l] = candidate;
                    clamped
                }
                1 => {
                    let winding = (v > clamped) & (e > 0.0) | (v < clamped) & (e < 0.0);
                    let held = self.apply(p + self.integral[l] + dd);
                    self.integral[l] = if winding { self.integral[l] } else { candidate };
                    if winding { held } else { clamped }
                }
                _ => {
                    self.integral[l] = candidate + self.tracking * (clamped - v);
                    clamped
                }
            };
            ise[l] += e * e;
        }
    }
}

/// A plant that hides [`Plant::linear`], so [`ClosedLoop::ise_batch`] and the searches run it one
/// gain triple at a time — the same ISEs, bit for bit; for measuring or checking the scalar path
/// against the lanes. Everything else, [`Plant::run`] included, is the inner plant's.
///
/// ```
/// use pid_plant::{batch::OneByOne, paper, ClosedLoop, Gains};
/// let lp = paper::closed_loop()?;
/// let mut one = ClosedLoop::new(OneByOne(lp.plant().clone()), lp.actuator(), lp.options(), lp.setpoint().clone(), 200)?;
/// let gains = [Gains::new(2.8, 12.7, 5.3)?; 3];
/// let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
/// one.ise_batch(&gains, f64::INFINITY, &mut a)?;
/// lp.clone().ise_batch(&gains, f64::INFINITY, &mut b)?;
/// assert_eq!(a, b);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct OneByOne<P>(pub P);

impl<P: Plant> Plant for OneByOne<P> {
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    fn reset(&mut self) {
        self.0.reset();
    }
    fn output(&self) -> f64 {
        self.0.output()
    }
    fn advance(&mut self, w: f64) {
        self.0.advance(w);
    }
    fn direct_feedthrough(&self) -> bool {
        self.0.direct_feedthrough()
    }
    fn run<F: crate::plant::Feedback>(&mut self, samples: usize, feedback: &mut F) {
        self.0.run(samples, feedback);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::{Disturbance, Profile, Trajectory};
    use crate::discrete::{DelayRounding, Discretisation};
    use crate::pid::{IntegralSum, PidOptions};
    use crate::saturation::Saturation;
    use crate::tf::TransferFunction;

    fn scalar(lp: &mut ClosedLoop, g: Gains, bound: f64) -> f64 {
        let mut traj = Trajectory::with_capacity(lp.horizon());
        lp.simulate_bounded(g, &mut traj, bound).ok().flatten().unwrap_or(f64::INFINITY)
    }

    /// `ise_batch` with the lanes per batch forced to `width`, so both widths run on any machine;
    /// and how many lanes were left undecided (run one by one).
    fn batch_at_counted(lp: &ClosedLoop, gains: &[Gains], bound: f64, width: usize) -> (Vec<f64>, usize) {
        let (mut ring, mut out, mut undecided) = (Vec::new(), vec![0.0; gains.len()], 0);
        for (g, o) in gains.chunks(LANES).zip(out.chunks_mut(LANES)) {
            assert!(lp.simd_lanes_at(g, bound, &mut ring, o, Some(width)).unwrap());
            for (g, o) in g.iter().zip(o.iter_mut()) {
                if o.is_nan() {
                    undecided += 1;
                    *o = scalar(&mut lp.clone(), *g, bound);
                }
            }
        }
        (out, undecided)
    }

    fn batch_at(lp: &ClosedLoop, gains: &[Gains], bound: f64, width: usize) -> Vec<f64> {
        batch_at_counted(lp, gains, bound, width).0
    }

    /// Gains from gentle to unstable (and one absurd `Kd`), a count that is not a multiple of the
    /// lanes.
    fn spread() -> Vec<Gains> {
        (0..37)
            .map(|k| {
                let k = k as f64;
                Gains::new(0.3 * k, 2.0 + (k * 1.7) % 13.0, (k * 0.9) % 6.0).unwrap()
            })
            .chain([Gains::new(1.0, f64::INFINITY, 0.0).unwrap(), Gains::new(0.0, 1.0, 0.0).unwrap()])
            // Kd/Δt overflows to ∞: the derivative term is ±∞ or NaN from the first sample, and
            // without a filter the scalar loop's `0 · D_{n−1}` is then NaN, not a zero.
            .chain([Gains::new(1.0, 4.0, 1e308).unwrap()])
            .collect()
    }

    #[test]
    fn every_option_orders_zero_to_four_and_a_bound_give_the_scalar_bits() {
        let plants = [
            TransferFunction::new(&[2.0], &[1.0]).unwrap().with_dead_time(2.0).unwrap(),
            TransferFunction::fopdt(1.0, 5.0, 3.0).unwrap(),
            crate::paper::plant().unwrap(),
            TransferFunction::new(&[-0.5, 1.0], &[1.0, 3.0, 3.0, 1.0]).unwrap(),
            TransferFunction::new(&[1.0], &[1.0, 4.0, 6.0, 4.0, 1.0]).unwrap().with_dead_time(1.0).unwrap(),
            // Feedthrough with a dead time: y_n sees u_{n−d}.
            TransferFunction::new(&[1.0, 2.0], &[1.0, 1.0]).unwrap().with_dead_time(1.0).unwrap(),
        ];
        let options = [
            PidOptions::default(),
            PidOptions::paper(),
            PidOptions { derivative_on: DerivativeOn::Measurement, derivative_filter: Some(0.7), ..Default::default() },
            PidOptions { anti_windup: AntiWindup::Conditional, integral: IntegralSum::PlainSum, ..Default::default() },
            PidOptions { anti_windup: AntiWindup::BackCalculation { tracking_time: 3.0 }, ..Default::default() },
            PidOptions { derivative_filter: Some(0.4), anti_windup: AntiWindup::Conditional, ..Default::default() },
            PidOptions {
                derivative_on: DerivativeOn::Measurement,
                anti_windup: AntiWindup::Conditional,
                ..Default::default()
            },
            PidOptions {
                derivative_on: DerivativeOn::Measurement,
                derivative_filter: Some(2.0),
                anti_windup: AntiWindup::BackCalculation { tracking_time: 0.7 },
                ..Default::default()
            },
        ];
        for g in &plants {
            for o in options {
                let plant = DiscretePlant::new(g, 0.5, Discretisation::Zoh, DelayRounding::Exact).unwrap();
                let sp = Profile::steps(1.0, &[(60, -0.5)]).unwrap();
                let plain = ClosedLoop::new(plant, Saturation::new(-3.0, 4.0).unwrap(), o, sp, 150).unwrap();
                let loaded = plain.clone().with_disturbance(Disturbance {
                    input: DisturbanceInput::PlantInput,
                    profile: Profile::steps(0.0, &[(100, 0.3)]).unwrap(),
                });
                let gains = spread();
                // Without a disturbance the lanes leave out the scalar loop's `+ 0`s.
                for (mut lp, bound) in [(plain, f64::INFINITY), (loaded.clone(), f64::INFINITY), (loaded, 40.0)] {
                    let mut out = vec![0.0; gains.len()];
                    lp.ise_batch(&gains, bound, &mut out).unwrap();
                    let (eight, sixteen) = (batch_at(&lp, &gains, bound, 8), batch_at(&lp, &gains, bound, 16));
                    for (i, gi) in gains.iter().enumerate() {
                        let want = scalar(&mut lp, *gi, bound).to_bits();
                        assert_eq!(want, out[i].to_bits(), "{g:?} {gi:?} {bound}");
                        assert_eq!((want, want), (eight[i].to_bits(), sixteen[i].to_bits()), "{g:?} {gi:?} {bound}");
                    }
                }
            }
        }
    }

    #[test]
    fn an_output_disturbance_and_divergent_lanes_match_too() {
        let plant = DiscretePlant::new(&crate::paper::plant().unwrap(), 1.0, Discretisation::Zoh, DelayRounding::Exact)
            .unwrap();
        let mut lp = ClosedLoop::new(
            plant,
            Saturation::new(-1e15, 1e15).unwrap(),
            PidOptions::default(),
            Profile::constant(7.5).unwrap(),
            400,
        )
        .unwrap()
        .with_disturbance(Disturbance {
            input: DisturbanceInput::Output,
            profile: Profile::steps(0.0, &[(50, 1.0)]).unwrap(),
        });
        // Kp = 50 on a loop that barely limits u: most of these diverge. The last batch has a
        // Kd whose `Kd/Δt · Δe` can overflow, so it runs the derivative's full recurrence
        // (`0 · ∞` is NaN), which the first two batches (no filter) skip.
        let mut gains: Vec<Gains> = (0..40).map(|k| Gains::new(2.5 * k as f64, 4.0, 1.0).unwrap()).collect();
        gains.extend([Gains::new(1e-3, 4.0, 1e303).unwrap(), Gains::new(1e300, 1.0, 1.0).unwrap()]);
        let mut out = vec![0.0; gains.len()];
        lp.ise_batch(&gains, f64::INFINITY, &mut out).unwrap();
        let (eight, sixteen) = (batch_at(&lp, &gains, f64::INFINITY, 8), batch_at(&lp, &gains, f64::INFINITY, 16));
        for (i, g) in gains.iter().enumerate() {
            let want = scalar(&mut lp, *g, f64::INFINITY).to_bits();
            assert_eq!((want, want, want), (out[i].to_bits(), eight[i].to_bits(), sixteen[i].to_bits()), "{g:?}");
        }
        assert!(out.iter().filter(|v| v.is_infinite()).count() > 5, "{out:?}");
    }

    #[test]
    fn a_stable_plant_behind_limits_leaves_no_lane_undecided() {
        // The paper's loop: the actuator's limits hold the output far below the divergence
        // bound, so every lane is decided in the lanes, even the unstable gains.
        let lp = crate::paper::closed_loop().unwrap();
        let gains: Vec<Gains> =
            (0..64).map(|k| Gains::new(0.25 * k as f64, 2.0 + k as f64 * 0.2, 4.0).unwrap()).collect();
        for width in [8, 16] {
            let (out, undecided) = batch_at_counted(&lp, &gains, f64::INFINITY, width);
            assert_eq!(undecided, 0);
            for (g, o) in gains.iter().zip(&out) {
                assert_eq!(scalar(&mut lp.clone(), *g, f64::INFINITY).to_bits(), o.to_bits());
            }
        }
    }

    #[test]
    fn a_large_ise_without_divergence_is_run_one_by_one_and_kept() {
        // A setpoint of 2·10¹¹ on a loop that can follow it: the first samples' errors alone
        // pass the lanes' threshold (3.2·10²³), though the output never nears 10¹². The lanes
        // leave those runs to the scalar loop, which finishes them with a finite ISE; a bound
        // below the threshold prunes them in the lanes instead.
        let plant = DiscretePlant::new(
            &TransferFunction::fopdt(1.0, 2.0, 1.0).unwrap(),
            0.5,
            Discretisation::Zoh,
            DelayRounding::Exact,
        )
        .unwrap();
        let mut lp = ClosedLoop::new(
            plant,
            Saturation::new(-1e12, 1e12).unwrap(),
            PidOptions::default(),
            Profile::constant(2e11).unwrap(),
            100,
        )
        .unwrap();
        let gains: Vec<Gains> = (1..=20).map(|k| Gains::new(0.01 * k as f64, 3.0, 0.0).unwrap()).collect();
        for bound in [f64::INFINITY, 1e23] {
            let (out, undecided) = batch_at_counted(&lp, &gains, bound, 16);
            assert_eq!(undecided, if bound.is_finite() { 0 } else { gains.len() });
            let mut via = vec![0.0; gains.len()];
            lp.ise_batch(&gains, bound, &mut via).unwrap();
            for (i, g) in gains.iter().enumerate() {
                let want = scalar(&mut lp, *g, bound);
                assert_eq!(want.is_finite(), bound.is_infinite(), "{g:?}");
                assert_eq!((want.to_bits(), want.to_bits()), (out[i].to_bits(), via[i].to_bits()), "{g:?}");
            }
        }
        // A setpoint near the divergence bound: no lanes at all, the same results one by one.
        let near =
            ClosedLoop::new(lp.plant().clone(), lp.actuator(), lp.options(), Profile::constant(6e11).unwrap(), 100)
                .unwrap();
        assert!(!near.simd_lanes(&gains, f64::INFINITY, &mut Vec::new(), &mut [0.0; 20][..]).unwrap());
    }

    #[test]
    fn find_optimum_in_lanes_finds_the_same_bits_as_one_by_one() {
        let lp = crate::paper::closed_loop().unwrap();
        let scalar = ClosedLoop::new(
            OneByOne(lp.plant().clone()),
            lp.actuator(),
            lp.options(),
            lp.setpoint().clone(),
            lp.horizon(),
        )
        .unwrap();
        let search = crate::OptimumSearch { grid: crate::Grid::Points(20_000), refine: None };
        let (a, b) = (
            crate::find_optimum(&lp, &crate::paper::case_i_box(), &search).unwrap(),
            crate::find_optimum(&scalar, &crate::paper::case_i_box(), &search).unwrap(),
        );
        assert_eq!(a.grid_ise.to_bits(), b.grid_ise.to_bits());
        assert_eq!(a.grid_gains, b.grid_gains);
        // And the loop without `linear` answers `ise_batch` one by one with the same bits.
        let gains = spread();
        let (mut x, mut y) = (vec![0.0; gains.len()], vec![0.0; gains.len()]);
        lp.clone().ise_batch(&gains, 5000.0, &mut x).unwrap();
        scalar.clone().ise_batch(&gains, 5000.0, &mut y).unwrap();
        assert_eq!(
            x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            y.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn bad_arguments_are_refused() {
        let mut lp = crate::paper::closed_loop().unwrap();
        let g = [Gains::new(1.0, 1.0, 0.0).unwrap()];
        assert!(matches!(lp.ise_batch(&g, 1.0, &mut []), Err(PlantError::InvalidParameter { .. })));
        assert!(matches!(lp.ise_batch(&g, f64::NAN, &mut [0.0]), Err(PlantError::InvalidParameter { .. })));
        lp.ise_batch(&[], 1.0, &mut []).unwrap();
    }
}
