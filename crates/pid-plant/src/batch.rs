//! Many gain triples on one loop at once: the closed loop of [`crate::ClosedLoop`] run in SIMD
//! lanes, one candidate per lane.
//!
//! Independent runs of one loop differ only in their gains, so a batch of runs is the same
//! recurrence on vectors of values, one per run: every operation of the scalar loop, in the same
//! order, lane by lane. The kernel is written on pulp's vector registers, two a variable, for the
//! unit pulp's safe runtime dispatch selects: sixteen lanes with AVX-512, eight with AVX2, four
//! with Arm's NEON, two on pulp's scalar unit. Because each lane performs exactly the scalar
//! loop's IEEE operations (no fused multiply-adds), every ISE is **bit-identical** to
//! [`crate::ClosedLoop::simulate_bounded`]'s on every unit. A lane whose partial ISE passes the
//! bound is out (its later samples no longer matter), as the scalar run stops there; the batch
//! ends early when every lane is. The lanes watch divergence through the ISE (see
//! `undecided_above` in the source): the rare run they cannot decide is run one by one.

use crate::closed_loop::{ClosedLoop, DIVERGENCE_BOUND, DisturbanceInput};
use crate::discrete::DiscretePlant;
use crate::error::{PlantError, Result};
use crate::gains::Gains;
use crate::pid::{AntiWindup, DerivativeOn, Pid};
use crate::plant::Plant;

/// The most runs a batch holds: sixteen, two AVX-512 registers of f64. With AVX2 a batch is
/// eight (two registers of four), with NEON four, with pulp's scalar unit two: two registers a
/// variable, the fastest measured (see `docs/PERFORMANCE.md`).
pub const LANES: usize = 16;

impl<P: Plant> ClosedLoop<P> {
    /// The ISE of the loop under each of `gains`, into `out`: exactly
    /// `simulate_bounded(g, traj, bound)`'s ISE, or `+∞` where that run diverges or its partial
    /// ISE passes `bound` (`f64::INFINITY`: no bound).
    ///
    /// For a [`DiscretePlant`] of order up to 4 (see [`Plant::linear`]) the runs go up to
    /// [`LANES`] at a time in SIMD lanes, several times faster than one by one; any other plant
    /// runs them one by one, and so do the rare runs whose ISE passes `(10¹² − max |r|)²/2`
    /// (one whose output may have left the divergence bound). The results are the same bits
    /// either way.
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

    /// The runs of `gains` in SIMD lanes into `out` (one slot each; `bound` not NaN), with
    /// `ring` as the lanes' delay line (sized here, kept by the caller to not allocate again);
    /// `false`, with nothing done, when the plant has no fixed-order linear kernel or the
    /// setpoint comes near the divergence bound.
    ///
    /// A lane's result is NaN when the lanes cannot decide it: its ISE passed the lanes' own
    /// threshold (below `bound`), beyond which its output may have left the divergence bound.
    /// The caller runs that gain triple one by one. Otherwise it is the scalar run's result, bit
    /// for bit: its ISE, or `+∞` where that run diverges or passes `bound`.
    ///
    /// Searches that manage their own batches call it (`pid-tune`'s grid); [`ClosedLoop::ise_batch`]
    /// is the whole job. Errors on `gains` and `out` of different lengths or a NaN `bound`
    /// ([`PlantError::InvalidParameter`]).
    pub fn simd_lanes(&self, gains: &[Gains], bound: f64, ring: &mut Vec<f64>, out: &mut [f64]) -> Result<bool> {
        if gains.len() != out.len() {
            return Err(PlantError::InvalidParameter {
                name: "simd_lanes: gain triples",
                value: gains.len() as f64,
                expected: "as many as out's slots",
            });
        }
        if bound.is_nan() {
            return Err(PlantError::InvalidParameter { name: "bound", value: bound, expected: "not NaN" });
        }
        self.simd_lanes_at(gains, bound, ring, out, Unit::Machine)
    }

    /// [`ClosedLoop::simd_lanes`] on a vector unit of choice, so the tests run every unit the
    /// machine has (`false` also where the machine lacks it).
    fn simd_lanes_at(
        &self,
        gains: &[Gains],
        bound: f64,
        ring: &mut Vec<f64>,
        out: &mut [f64],
        unit: Unit,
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
        let args = Args { lp: self, plant, gains, bound, undecided, ring, out };
        Ok(match (plant.order(), last_only(plant.c())) {
            (0, _) => dispatch::<0, false, P>(unit, args),
            (1, _) => dispatch::<1, false, P>(unit, args),
            (2, false) => dispatch::<2, false, P>(unit, args),
            (2, true) => dispatch::<2, true, P>(unit, args),
            (3, false) => dispatch::<3, false, P>(unit, args),
            (3, true) => dispatch::<3, true, P>(unit, args),
            (_, false) => dispatch::<4, false, P>(unit, args),
            (_, true) => dispatch::<4, true, P>(unit, args),
        })
    }
}

/// The ISE above which a lane's run may have diverged, for setpoints within `±r_max`; `None`
/// when the setpoint itself comes near the divergence bound `B = 10¹²` (the lanes do not run
/// then).
///
/// The lanes test no output against `B`, which would cost every lane-sample an absolute value
/// and a running maximum; they use the ISE instead. A run whose output leaves `±B` at some
/// sample has `|e| = |r − y| > B − r_max` there, so its ISE from then on is at least
/// `(B − r_max)²` (up to three roundings: the ISE is a sum of non-negative terms, and rounding
/// is monotone). A lane whose final ISE is at most half that never diverged, and its ISE is the
/// scalar run's. A lane above it (and within the caller's bound) is left to the scalar run.
/// That takes a horizon's worth of errors of order 10¹¹ — for the paper's loop, whose actuator
/// limits hold the output within ±10⁶, it never happens; a diverging lane on an unstable plant
/// costs one scalar run, which stops at the divergence.
fn undecided_above(r_max: f64) -> Option<f64> {
    let margin = DIVERGENCE_BOUND - r_max;
    (margin >= 0.5 * DIVERGENCE_BOUND).then_some(0.5 * margin * margin)
}

fn arch() -> &'static pulp::Arch {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    ARCH.get_or_init(pulp::Arch::new)
}

/// Which vector unit runs the lanes: the machine's (pulp's choice), or one forced, so the tests
/// run every unit the machine has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Unit {
    Machine,
    #[cfg(test)]
    Scalar,
    #[cfg(all(test, target_arch = "x86_64"))]
    V3,
    #[cfg(all(test, target_arch = "x86_64"))]
    V4,
}

impl Unit {
    /// `op` on this unit; `None` if the machine lacks it.
    pub(crate) fn run<Op: pulp::WithSimd>(self, op: Op) -> Option<Op::Output> {
        match self {
            Unit::Machine => Some(arch().dispatch(op)),
            #[cfg(test)]
            Unit::Scalar => Some(pulp::Simd::vectorize(pulp::Scalar::new(), op)),
            #[cfg(all(test, target_arch = "x86_64"))]
            Unit::V3 => pulp::x86::V3::try_new().map(|s| pulp::Simd::vectorize(s, op)),
            #[cfg(all(test, target_arch = "x86_64"))]
            Unit::V4 => pulp::x86::V4::try_new().map(|s| pulp::Simd::vectorize(s, op)),
        }
    }
}

/// Registers per variable: two, so that two independent chains interleave (one register a
/// variable leaves the unit waiting on each operation's latency; more spill).
const REGS: usize = 2;

/// A call's arguments, for the kernel of its plant's order and the PID's options.
struct Args<'a, P> {
    lp: &'a ClosedLoop<P>,
    plant: &'a DiscretePlant,
    gains: &'a [Gains],
    bound: f64,
    /// See [`undecided_above`].
    undecided: f64,
    ring: &'a mut [f64],
    out: &'a mut [f64],
}

/// A call's batches on a plant of order `N` with the PID's options fixed (one straight-line loop
/// per combination, see [`PidLanes::step`]) as one pulp operation: `with_simd` is inlined into
/// the function pulp compiles for the vector unit, and so is the kernel it calls
/// (`#[inline(always)]`, as are pulp's operations). One combination a function keeps each
/// function's stack frame small (all of them in one took more than a thread's stack in an
/// unoptimised build).
struct Kernel<'a, P, const N: usize, const LAST: bool, const MEAS: bool, const AW: u8>(Args<'a, P>);

/// [`Kernel`] for the PID's options of `args`' loop, on `unit`; `false` if the machine lacks it.
fn dispatch<const N: usize, const LAST: bool, P: Plant>(unit: Unit, args: Args<'_, P>) -> bool {
    let o = args.lp.options();
    match (o.derivative_on, o.anti_windup) {
        (DerivativeOn::Error, AntiWindup::ClampOnly) => unit.run(Kernel::<P, N, LAST, false, 0>(args)),
        (DerivativeOn::Error, AntiWindup::Conditional) => unit.run(Kernel::<P, N, LAST, false, 1>(args)),
        (DerivativeOn::Error, AntiWindup::BackCalculation { .. }) => unit.run(Kernel::<P, N, LAST, false, 2>(args)),
        (DerivativeOn::Measurement, AntiWindup::ClampOnly) => unit.run(Kernel::<P, N, LAST, true, 0>(args)),
        (DerivativeOn::Measurement, AntiWindup::Conditional) => unit.run(Kernel::<P, N, LAST, true, 1>(args)),
        (DerivativeOn::Measurement, AntiWindup::BackCalculation { .. }) => {
            unit.run(Kernel::<P, N, LAST, true, 2>(args))
        }
    }
    .is_some()
}

impl<P: Plant, const N: usize, const LAST: bool, const MEAS: bool, const AW: u8> pulp::WithSimd
    for Kernel<'_, P, N, LAST, MEAS, AW>
{
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Args { lp, plant, gains, bound, undecided, ring, out } = self.0;
        // Lanes a batch: `REGS` registers of f64 (16 with AVX-512, 8 with AVX2, 4 with NEON, 2
        // on the scalar unit).
        let lanes = REGS * (core::mem::size_of::<S::f64s>() / core::mem::size_of::<f64>());
        debug_assert!(lanes <= LANES);
        // The lanes' own bound: past `undecided` (if lower), a lane is out too.
        let limit = bound.min(undecided);
        let ring = &mut ring[..plant.delay_samples() * lanes];
        for (g, o) in gains.chunks(lanes).zip(out.chunks_mut(lanes)) {
            let coefficients = Lanes::new(lp, g);
            let ise = run::<S, N, LAST, MEAS, AW, P>(simd, lp, plant, &coefficients, limit, ring);
            let mut ise_lanes = [0.0; LANES];
            for (slot, v) in S::as_mut_simd_f64s(&mut ise_lanes).0.iter_mut().zip(ise.0) {
                *slot = v;
            }
            for (o, &ise) in o.iter_mut().zip(&ise_lanes) {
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
}

/// Whether the output map `C` is zero but for its last entry: `y = c_{N−1} x_{N−1}`, as for
/// every all-pole plant in the controllable canonical form.
///
/// The scalar loop's `0 · x_i` terms are then left out: for a finite `x_i` they are zeros, which
/// change at most the sign of a zero sum, and no later operation of the loop (no division) can
/// turn that into another value. Where some `x_i` is not finite at a sample, the scalar run's
/// output is NaN there and it stops as diverged; every row of `A x` adds all of `x`, so at the
/// next sample every state is infinite or NaN, hence the lanes' output too, and the lane's ISE
/// is past every bound; at the last sample the lanes test the state itself.
fn last_only(c: &[f64]) -> bool {
    matches!(c.split_last(), Some((&last, rest)) if last != 0.0 && rest.iter().all(|&ci| ci == 0.0))
}

/// One value per lane: [`REGS`] registers of the vector unit `S`. Every operation is the IEEE
/// operation of the scalar loop, lane by lane (no fused multiply-adds).
struct V<S: pulp::Simd>([S::f64s; REGS]);

impl<S: pulp::Simd> Clone for V<S> {
    #[inline(always)]
    fn clone(&self) -> Self {
        *self
    }
}
impl<S: pulp::Simd> Copy for V<S> {}

/// `s.op(a[r], b[r])` for each of the [`REGS`] registers, written out (no closure or loop to
/// instantiate: an unoptimised build compiles every kernel's many copies of these in seconds).
macro_rules! per_reg {
    ($s:ident . $op:ident ($a:expr, $b:expr)) => {
        [$s.$op($a[0], $b[0]), $s.$op($a[1], $b[1])]
    };
}
const _: () = assert!(REGS == 2, "per_reg! writes out two registers");

impl<S: pulp::Simd> V<S> {
    #[inline(always)]
    fn splat(s: S, v: f64) -> Self {
        Self([s.splat_f64s(v); REGS])
    }
    /// The lanes' values from the first lanes of `a`.
    #[inline(always)]
    fn load(a: &[f64; LANES]) -> Self {
        let regs = S::as_simd_f64s(a).0;
        Self([regs[0], regs[1]])
    }
    #[inline(always)]
    fn add(self, s: S, o: Self) -> Self {
        Self(per_reg!(s.add_f64s(self.0, o.0)))
    }
    #[inline(always)]
    fn sub(self, s: S, o: Self) -> Self {
        Self(per_reg!(s.sub_f64s(self.0, o.0)))
    }
    #[inline(always)]
    fn mul(self, s: S, o: Self) -> Self {
        Self(per_reg!(s.mul_f64s(self.0, o.0)))
    }
    #[inline(always)]
    fn neg(self, s: S) -> Self {
        Self([s.neg_f64s(self.0[0]), s.neg_f64s(self.0[1])])
    }
    /// `if self > o { self } else { o }` lane by lane (a NaN gives `o`). On x86 that is the
    /// `max` instruction itself (one operation, not a compare and a blend); pulp's scalar unit
    /// there, `f64::max`, may differ from it only in the sign of a zero, which no later operation
    /// of the loop can turn into another value. Elsewhere pulp's `max` need not return `o` for a
    /// NaN (Arm's propagates it), so it is the compare and the select.
    #[inline(always)]
    fn max_or(self, s: S, o: Self) -> Self {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        return Self(per_reg!(s.max_f64s(self.0, o.0)));
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        return self.select(s, self.gt(s, o), o);
    }
    /// `if self < o { self } else { o }` lane by lane (a NaN gives `o`), as [`V::max_or`].
    #[inline(always)]
    fn min_or(self, s: S, o: Self) -> Self {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        return Self(per_reg!(s.min_f64s(self.0, o.0)));
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        return self.select(s, self.lt(s, o), o);
    }
    /// `if mask { self } else { o }`.
    #[inline(always)]
    fn select(self, s: S, mask: [S::m64s; REGS], o: Self) -> Self {
        Self([s.select_f64s(mask[0], self.0[0], o.0[0]), s.select_f64s(mask[1], self.0[1], o.0[1])])
    }
    #[inline(always)]
    fn gt(self, s: S, o: Self) -> [S::m64s; REGS] {
        per_reg!(s.greater_than_f64s(self.0, o.0))
    }
    #[inline(always)]
    fn lt(self, s: S, o: Self) -> [S::m64s; REGS] {
        per_reg!(s.less_than_f64s(self.0, o.0))
    }
    #[inline(always)]
    fn le(self, s: S, o: Self) -> [S::m64s; REGS] {
        per_reg!(s.less_than_or_equal_f64s(self.0, o.0))
    }
}

/// Each lane's PID coefficients, computed as the scalar [`Pid`] computes its own (so they are
/// its very numbers).
struct Lanes {
    kp: [f64; LANES],
    ki: [f64; LANES],
    kd_gain: [f64; LANES],
    filter_a: [f64; LANES],
    /// No derivative filter, and no lane's `Kd/Δt · Δe` can overflow while its output stays
    /// within [`DIVERGENCE_BOUND`]: then the scalar loop's `0 · D_{n−1}` is always a zero, and
    /// the derivative term is `Kd/Δt · Δe` alone, up to the sample where the scalar run
    /// diverges (by which the lane's ISE has passed [`undecided_above`], so that its later
    /// samples do not count).
    plain_derivative: bool,
}

impl Lanes {
    /// Up to [`LANES`] (at least one) gain triples, on a loop whose options `Pid::new` has
    /// accepted; a short batch repeats its last triple in the spare lanes.
    #[inline(always)]
    fn new<P: Plant>(lp: &ClosedLoop<P>, gains: &[Gains]) -> Self {
        let last = gains.len() - 1;
        let gains: [Gains; LANES] = core::array::from_fn(|l| gains[l.min(last)]);
        let ([kp, ki, kd_gain], filter_a) = Pid::coefficients_of(&gains, &lp.options(), lp.dt());
        // Up to the divergence |y| ≤ B at every sample, so |Δe| ≤ 2 (B + max |r|) and
        // |Δy| ≤ 2B.
        let delta_max = 2.0 * (DIVERGENCE_BOUND + lp.setpoint().max_abs());
        let plain_derivative =
            filter_a.iter().all(|&a| a == 0.0) && kd_gain.iter().all(|k| (k.abs() * delta_max).is_finite());
        Self { kp, ki, kd_gain, filter_a, plain_derivative }
    }
}

/// One batch of the loop on a plant of order `N` for one combination of the PID's options (see
/// [`PidLanes::step`]): the scalar loop's operations, lane by lane (`LAST`: only `C`'s last
/// entry is not zero, see [`last_only`]); each lane's ISE, which is only final where it is at
/// most `bound` (a lane past it is out, and the run ends early when every lane is; a NaN is past
/// every bound).
#[inline(always)]
fn run<S: pulp::Simd, const N: usize, const LAST: bool, const MEAS: bool, const AW: u8, P: Plant>(
    s: S,
    lp: &ClosedLoop<P>,
    plant: &DiscretePlant,
    lanes: &Lanes,
    bound: f64,
    ring: &mut [f64],
) -> V<S> {
    let a: [[V<S>; N]; N] = core::array::from_fn(|i| core::array::from_fn(|j| V::splat(s, plant.a()[i * N + j])));
    let b: [V<S>; N] = core::array::from_fn(|i| V::splat(s, plant.b()[i]));
    let c: [V<S>; N] = core::array::from_fn(|i| V::splat(s, plant.c()[i]));
    let d = V::splat(s, plant.feedthrough());
    let feedthrough = plant.feedthrough() != 0.0;
    let (limits, options) = (lp.actuator(), lp.options());
    let tracking = match options.anti_windup {
        AntiWindup::BackCalculation { tracking_time } => lp.dt() / tracking_time,
        _ => 0.0,
    };
    let zero = V::splat(s, 0.0);
    let mut x = [zero; N];
    let mut pid = PidLanes {
        kp: V::load(&lanes.kp),
        ki: V::load(&lanes.ki),
        kd_gain: V::load(&lanes.kd_gain),
        filter_a: V::load(&lanes.filter_a),
        plain_derivative: lanes.plain_derivative,
        integral: zero,
        derivative: zero,
        prev_e: zero,
        prev_y: zero,
        limits: (V::splat(s, limits.min()), V::splat(s, limits.max())),
        tracking: V::splat(s, tracking),
    };
    let mut ise = zero;
    let bound_v = V::splat(s, bound);
    // The delay line: `REGS` registers a slot.
    let ring = S::as_mut_simd_f64s(ring).0;
    ring.fill(s.splat_f64s(0.0));
    let (ring, _) = ring.as_chunks_mut::<REGS>();
    let mut head = 0;
    let mut setpoint = lp.setpoint().cursor();
    let mut dist = lp.disturbance().map(|d| (d.profile.cursor(), d.input == DisturbanceInput::PlantInput));
    let horizon = lp.horizon();
    for k in 0..horizon {
        // y_n = D u_{n−d} + C x_n (the input on its way when there is feedthrough). Without
        // feedthrough the scalar loop's `D·0 + c₀x₀` is `c₀x₀` here, and without a disturbance
        // its `+ 0`s are left out: they only change the sign of a zero, which no later operation
        // (no division) can turn into another value.
        let mut y = zero;
        let from = if LAST { N - 1 } else { 0 };
        if feedthrough {
            let w_known = ring.get(head).map_or(zero, |w| V(*w));
            y = d.mul(s, w_known);
            for i in from..N {
                y = y.add(s, c[i].mul(s, x[i]));
            }
        } else if N > 0 {
            y = c[from].mul(s, x[from]);
            for i in from + 1..N {
                y = y.add(s, c[i].mul(s, x[i]));
            }
        }
        let mut load = 0.0;
        if let Some((cursor, at_input)) = dist.as_mut() {
            let disturbance = cursor.at(k);
            let out_dist = if *at_input { 0.0 } else { disturbance };
            load = if *at_input { disturbance } else { 0.0 };
            y = y.add(s, V::splat(s, out_dist));
        }
        // No divergence test: see `undecided_above`. A NaN output makes the ISE NaN for good.
        let r = V::splat(s, setpoint.at(k));
        // The PID of `Pid::update` and the ISE, as in the scalar run.
        let u = pid.step::<MEAS, AW>(s, r, y, k == 0, &mut ise);
        // A lane is out once its ISE has passed `bound` (or is NaN), and stays so (the ISE only
        // grows, a NaN stays): the batch ends when every lane is, checked every few samples.
        if k % 8 == 7 {
            let alive = ise.le(s, bound_v);
            if alive.iter().all(|&m| s.first_true_m64s(m) == core::mem::size_of::<S::f64s>() / 8) {
                return ise;
            }
        }
        // u_n (plus a load) into the delay line; x_{n+1} = A x_n + B u_{n−d}.
        let mut w = u;
        if dist.is_some() {
            w = u.add(s, V::splat(s, load));
        }
        if let Some(slot) = ring.get_mut(head) {
            w = V(core::mem::replace(slot, w.0));
            head += 1;
            if head == ring.len() {
                head = 0;
            }
        }
        if LAST && k + 1 == horizon {
            // The states the output left out, at the last sample: `x − x` is +0 where `x` is
            // finite (the ISE keeps its bits) and NaN where not (the ISE becomes NaN).
            for xi in &x[..N - 1] {
                ise = ise.add(s, xi.sub(s, *xi));
            }
        }
        let xs = x;
        for i in 0..N {
            let mut acc = b[i].mul(s, w);
            for j in 0..N {
                acc = acc.add(s, a[i][j].mul(s, xs[j]));
            }
            x[i] = acc;
        }
    }
    ise
}

/// The PID's coefficients and state in every lane.
struct PidLanes<S: pulp::Simd> {
    kp: V<S>,
    ki: V<S>,
    kd_gain: V<S>,
    filter_a: V<S>,
    plain_derivative: bool,
    integral: V<S>,
    derivative: V<S>,
    prev_e: V<S>,
    prev_y: V<S>,
    /// `(u_min, u_max)`.
    limits: (V<S>, V<S>),
    /// `Δt/T_t` of back-calculation.
    tracking: V<S>,
}

impl<S: pulp::Simd> PidLanes<S> {
    /// `Saturation::apply` as a `max` and a `min`: `u_min` from `u ≤ u_min` or NaN, then `u_max`
    /// from that at or above `u_max` (the same value as the scalar clamp, since `u_min < u_max`).
    #[inline(always)]
    fn apply(&self, s: S, u: V<S>) -> V<S> {
        u.max_or(s, self.limits.0).min_or(s, self.limits.1)
    }

    /// One `Pid::update` in every lane, returning `u`: derivative on the measurement (`MEAS`) or
    /// the error, anti-windup by clamping only (`AW = 0`), conditional integration (1) or
    /// back-calculation (2); and `e²` added to the ISE.
    #[inline(always)]
    fn step<const MEAS: bool, const AW: u8>(&mut self, s: S, r: V<S>, y: V<S>, first: bool, ise: &mut V<S>) -> V<S> {
        let e = r.sub(s, y);
        let delta = if MEAS { y.sub(s, if first { y } else { self.prev_y }).neg(s) } else { e.sub(s, self.prev_e) };
        self.prev_e = e;
        self.prev_y = y;
        let dd = if self.plain_derivative {
            self.kd_gain.mul(s, delta)
        } else {
            self.filter_a.mul(s, self.derivative).add(s, self.kd_gain.mul(s, delta))
        };
        self.derivative = dd;
        let p = self.kp.mul(s, e);
        let candidate = self.integral.add(s, self.ki.mul(s, e));
        let v = p.add(s, candidate).add(s, dd);
        let clamped = self.apply(s, v);
        let u = match AW {
            0 => {
                self.integral = candidate;
                clamped
            }
            1 => {
                let zero = V::splat(s, 0.0);
                let (up, down, pos, neg) = (v.gt(s, clamped), v.lt(s, clamped), e.gt(s, zero), e.lt(s, zero));
                let (up, down) = (per_reg!(s.and_m64s(up, pos)), per_reg!(s.and_m64s(down, neg)));
                let winding = per_reg!(s.or_m64s(up, down));
                let held = self.apply(s, p.add(s, self.integral).add(s, dd));
                self.integral = self.integral.select(s, winding, candidate);
                held.select(s, winding, clamped)
            }
            _ => {
                self.integral = candidate.add(s, self.tracking.mul(s, clamped.sub(s, v)));
                clamped
            }
        };
        *ise = ise.add(s, e.mul(s, e));
        u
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
    use crate::pid::{DerivativeFilter, IntegralSum, PidOptions};
    use crate::saturation::Saturation;
    use crate::tf::TransferFunction;

    fn scalar(lp: &mut ClosedLoop, g: Gains, bound: f64) -> f64 {
        let mut traj = Trajectory::with_capacity(lp.horizon());
        lp.simulate_bounded(g, &mut traj, bound).ok().flatten().unwrap_or(f64::INFINITY)
    }

    /// Every vector unit the tests can force on this machine (the scalar one on any).
    fn units() -> Vec<Unit> {
        #[cfg(target_arch = "x86_64")]
        let units = vec![Unit::Machine, Unit::Scalar, Unit::V3, Unit::V4];
        #[cfg(not(target_arch = "x86_64"))]
        let units = vec![Unit::Machine, Unit::Scalar];
        units
    }

    /// `ise_batch` on `unit` (`None` if the machine lacks it), and how many lanes were left
    /// undecided (run one by one).
    fn batch_at_counted(lp: &ClosedLoop, gains: &[Gains], bound: f64, unit: Unit) -> Option<(Vec<f64>, usize)> {
        let (mut ring, mut out, mut undecided) = (Vec::new(), vec![0.0; gains.len()], 0);
        for (g, o) in gains.chunks(LANES).zip(out.chunks_mut(LANES)) {
            if !lp.simd_lanes_at(g, bound, &mut ring, o, unit).unwrap() {
                return None;
            }
            for (g, o) in g.iter().zip(o.iter_mut()) {
                if o.is_nan() {
                    undecided += 1;
                    *o = scalar(&mut lp.clone(), *g, bound);
                }
            }
        }
        Some((out, undecided))
    }

    /// `ise_batch` on every unit the machine has.
    fn batch_on_units(lp: &ClosedLoop, gains: &[Gains], bound: f64) -> Vec<Vec<f64>> {
        let all: Vec<_> =
            units().into_iter().filter_map(|u| batch_at_counted(lp, gains, bound, u)).map(|r| r.0).collect();
        assert!(all.len() >= 2, "the machine's unit and the scalar one");
        all
    }

    /// Gains from gentle to unstable (and one absurd `Kd`), a count that is not a multiple of any
    /// unit's lanes.
    fn spread() -> Vec<Gains> {
        (0..38)
            .map(|k| {
                let k = k as f64;
                Gains::new(0.3 * k, 2.0 + (k * 1.7) % 13.0, (k * 0.9) % 6.0).unwrap()
            })
            .chain([Gains::new(1.0, f64::INFINITY, 0.0).unwrap(), Gains::new(0.0, 1.0, 0.0).unwrap()])
            // Kd/Δt overflows to ∞: the derivative term is ±∞ or NaN from the first sample, and
            // without a filter the scalar loop's `0 · D_{n−1}` is then NaN, not a zero.
            .chain([Gains::unchecked(1.0, 4.0, 1e308)])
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
            PidOptions {
                derivative_on: DerivativeOn::Measurement,
                derivative_filter: Some(DerivativeFilter::Time(0.7)),
                ..Default::default()
            },
            PidOptions { anti_windup: AntiWindup::Conditional, integral: IntegralSum::PlainSum, ..Default::default() },
            PidOptions { anti_windup: AntiWindup::BackCalculation { tracking_time: 3.0 }, ..Default::default() },
            PidOptions {
                derivative_filter: Some(DerivativeFilter::Ratio(4.0)),
                anti_windup: AntiWindup::Conditional,
                ..Default::default()
            },
            PidOptions {
                derivative_on: DerivativeOn::Measurement,
                anti_windup: AntiWindup::Conditional,
                ..Default::default()
            },
            PidOptions {
                derivative_on: DerivativeOn::Measurement,
                derivative_filter: Some(DerivativeFilter::Time(2.0)),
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
                    let each = batch_on_units(&lp, &gains, bound);
                    for (i, gi) in gains.iter().enumerate() {
                        let want = scalar(&mut lp, *gi, bound).to_bits();
                        assert_eq!(want, out[i].to_bits(), "{g:?} {gi:?} {bound}");
                        for on in &each {
                            assert_eq!(want, on[i].to_bits(), "{g:?} {gi:?} {bound}");
                        }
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
        // Kp up to 100 on a loop that barely limits u: most of these diverge. The batches with
        // the last two triples have a Kd whose `Kd/Δt · Δe` can overflow, so they run the
        // derivative's full recurrence (`0 · ∞` is NaN), which the other batches skip.
        let mut gains: Vec<Gains> = (0..40).map(|k| Gains::new(2.5 * k as f64, 4.0, 1.0).unwrap()).collect();
        gains.extend([Gains::unchecked(1e-3, 4.0, 1e303), Gains::unchecked(1e300, 1.0, 1.0)]);
        let mut out = vec![0.0; gains.len()];
        lp.ise_batch(&gains, f64::INFINITY, &mut out).unwrap();
        let each = batch_on_units(&lp, &gains, f64::INFINITY);
        for (i, g) in gains.iter().enumerate() {
            let want = scalar(&mut lp, *g, f64::INFINITY).to_bits();
            assert_eq!(want, out[i].to_bits(), "{g:?}");
            for on in &each {
                assert_eq!(want, on[i].to_bits(), "{g:?}");
            }
        }
        assert!(out.iter().filter(|v| v.is_infinite()).count() > 5, "{out:?}");
    }

    #[test]
    fn overflowing_states_at_every_horizon_match_the_scalar_loop() {
        // An unstable all-pole plant (only C's last entry is not zero) behind absurd limits: the
        // states overflow to infinity and NaN within the horizon; every horizon puts the first
        // non-finite sample elsewhere relative to the end.
        let g = TransferFunction::new(&[1.0], &[1.0, 0.5, -0.5]).unwrap();
        let plant = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        assert!(last_only(plant.c()), "{:?}", plant.c());
        let gains: Vec<Gains> = [1e-3, 0.5, 3.0, 1e150, 1e299]
            .iter()
            .flat_map(|&kp| [Gains::unchecked(kp, 2.0, 0.0), Gains::unchecked(kp, 1e-3, 1.0)])
            .collect();
        let (mut finite, mut infinite, mut absurd) = (0, 0, false);
        for horizon in 1..=90 {
            let mut lp = ClosedLoop::new(
                plant.clone(),
                Saturation::new(-1e300, 1e300).unwrap(),
                PidOptions::default(),
                Profile::constant(2.0).unwrap(),
                horizon,
            )
            .unwrap();
            for bound in [f64::INFINITY, 1e30, 5.0] {
                let each = batch_on_units(&lp, &gains, bound);
                for (i, gi) in gains.iter().enumerate() {
                    let want = scalar(&mut lp, *gi, bound);
                    (finite, infinite) =
                        (finite + usize::from(want.is_finite()), infinite + usize::from(want.is_infinite()));
                    for on in &each {
                        assert_eq!(want.to_bits(), on[i].to_bits(), "{gi:?} {horizon} {bound}");
                    }
                }
            }
            let mut traj = Trajectory::with_capacity(horizon);
            absurd |= gains.iter().any(|g| {
                let _ = lp.simulate(*g, &mut traj);
                traj.u.iter().any(|v| v.abs() > 1e250)
            });
        }
        // The lanes go on past the scalar runs' divergence with inputs like those, under which
        // the plant overflows well within the horizons.
        let open = plant.simulate(&[1e300; 90]);
        assert!(absurd && open.iter().any(|y| !y.is_finite()), "{open:?}");
        assert!(finite > 100 && infinite > 100, "{finite} {infinite}");
    }

    #[test]
    fn a_stable_plant_behind_limits_leaves_no_lane_undecided() {
        // The paper's loop: the actuator's limits hold the output far below the divergence
        // bound, so every lane is decided in the lanes, even the unstable gains.
        let lp = crate::paper::closed_loop().unwrap();
        let gains: Vec<Gains> =
            (0..64).map(|k| Gains::new(0.25 * k as f64, 2.0 + k as f64 * 0.2, 4.0).unwrap()).collect();
        for unit in units() {
            let Some((out, undecided)) = batch_at_counted(&lp, &gains, f64::INFINITY, unit) else { continue };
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
            let (out, undecided) = batch_at_counted(&lp, &gains, bound, Unit::Machine).unwrap();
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
    fn bad_arguments_are_refused() {
        let mut lp = crate::paper::closed_loop().unwrap();
        let g = [Gains::new(1.0, 1.0, 0.0).unwrap()];
        assert!(matches!(lp.ise_batch(&g, 1.0, &mut []), Err(PlantError::InvalidParameter { .. })));
        assert!(matches!(lp.ise_batch(&g, f64::NAN, &mut [0.0]), Err(PlantError::InvalidParameter { .. })));
        lp.ise_batch(&[], 1.0, &mut []).unwrap();
    }
}
