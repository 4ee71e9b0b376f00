//! What the pretrained policy sees and what its actions mean: everything normalised by the bump
//! test's `K̂` and `T̂₆₃`, so one policy serves plants of any gain and time scale.

use pid_plant::{ClosedLoop, Gains, Plant, Trajectory};
use pid_tune::family::BumpScales;
use pid_tune::identify::StepResponse;
use rl_core::BoxSpace;
use serde::{Deserialize, Serialize};

use crate::error::{Emtd3Error, Result};

/// The observation's layout and the action's ranges.
///
/// **Observation** (length [`Features::observation_dim`]):
/// 1. the bump test: `y(t)/(K̂ · step)` averaged over `bump_points` equal windows of
///    `t/T̂₆₃ ∈ [0, bump_span]` — the exact mean of the samples' linear interpolation, so a noisy
///    record is smoothed and the features hardly depend on the record's `Δt`;
/// 2. the loop's headroom `h = u_max/u_ss`, `u_ss = y_sp/K̂` the input the setpoint needs (from
///    rest at `u = 0`; the family's actuators start at 0, a lower limit is not seen), as
///    `log₁₀ h − 1`;
/// 3. when `run_points > 0` (policies that refine over several runs): the last run's
///    `y/y_sp` and `u/u_max` averaged over `run_points` windows of the horizon, its action and
///    the best action so far (in `[-1, 1]³`), and `log₁₀` of their ISEs in `T̂₆₃ · y_sp²` units
///    (`ISE · Δt/(T̂₆₃ y_sp²)`); zeros before the first run.
///
/// **Action**, in [`Features::action_space`]'s units: `(ln Kp·K̂, ln τI/T̂₆₃, τD/T̂₆₃)` — so
/// `Kp = e^{a₀}/K̂`, `τI = e^{a₁} T̂₆₃` and `τD = a₂ T̂₆₃`, in seconds whatever `Δt` is.
///
/// ```
/// let f = emtd3::pretrained::Features::default();
/// assert_eq!(f.observation_dim(), 25);
/// let space = f.action_space()?;
/// assert_eq!(space.high()[2], 2.0);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Features {
    /// Windows of the bump test.
    pub bump_points: usize,
    /// The bump test's span seen, in `T̂₆₃`s.
    pub bump_span: f64,
    /// Windows of the last run (`0`: one-run policies, which see only the bump test).
    pub run_points: usize,
    /// `Kp·K̂` range (log-uniform in the action).
    pub kp: [f64; 2],
    /// `τI/T̂₆₃` range (log-uniform in the action).
    pub ti: [f64; 2],
    /// `τD/T̂₆₃` range (linear in the action).
    pub td: [f64; 2],
}

impl Default for Features {
    /// 24 windows over `4 T̂₆₃`, no run block, `Kp·K̂ ∈ [0.1, 100]`, `τI/T̂₆₃ ∈ [0.1, 20]`,
    /// `τD/T̂₆₃ ∈ [0, 2]`.
    fn default() -> Self {
        Self { bump_points: 24, bump_span: 4.0, run_points: 0, kp: [0.1, 100.0], ti: [0.1, 20.0], td: [0.0, 2.0] }
    }
}

/// The most windows either block may have.
pub const MAX_POINTS: usize = 1024;

fn bad(what: &'static str, value: f64, expected: &'static str) -> Emtd3Error {
    Emtd3Error::InvalidConfig { what, value, expected }
}

impl Features {
    /// The same layout with a run block of `points` windows.
    pub fn with_run_points(self, points: usize) -> Self {
        Self { run_points: points, ..self }
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_POINTS).contains(&self.bump_points) {
            return Err(bad("features bump_points", self.bump_points as f64, "1 ..= 1024"));
        }
        if self.run_points > MAX_POINTS {
            return Err(bad("features run_points", self.run_points as f64, "0 ..= 1024"));
        }
        if !(self.bump_span.is_finite() && self.bump_span >= 1.0) {
            return Err(bad("features bump_span", self.bump_span, "finite and >= 1 (T63s)"));
        }
        let range = |what, [lo, hi]: [f64; 2], positive: bool| {
            let ok = lo.is_finite() && hi.is_finite() && lo < hi && (if positive { lo > 0.0 } else { lo >= 0.0 });
            if ok {
                Ok(())
            } else {
                Err(bad(what, lo, "a finite range low < high (low > 0 for kp and ti, >= 0 for td)"))
            }
        };
        range("features kp", self.kp, true)?;
        range("features ti", self.ti, true)?;
        range("features td", self.td, false)
    }

    /// The observation's length.
    pub fn observation_dim(&self) -> usize {
        self.bump_points + 1 + if self.run_points > 0 { 2 * self.run_points + 8 } else { 0 }
    }

    /// The action box: `[ln kp₀, ln kp₁] × [ln ti₀, ln ti₁] × [td₀, td₁]`.
    pub fn action_space(&self) -> Result<BoxSpace> {
        self.validate()?;
        Ok(BoxSpace::new(
            vec![self.kp[0].ln(), self.ti[0].ln(), self.td[0]],
            vec![self.kp[1].ln(), self.ti[1].ln(), self.td[1]],
        )?)
    }

    /// The gains of an action (clamped into the box first) for a plant with these scales.
    /// [`Emtd3Error::InvalidConfig`] if `self` fails [`Features::validate`] (e.g. a reversed
    /// range) or the scales are not finite and positive; a non-finite action is
    /// [`rl_core::RlError::NonFinite`].
    pub fn gains(&self, scales: &BumpScales, action: [f64; 3]) -> Result<Gains> {
        self.validate()?;
        check_scales(scales)?;
        if let Some(i) = action.iter().position(|a| !a.is_finite()) {
            return Err(rl_core::RlError::NonFinite { context: "pretrained action", index: i, value: action[i] }.into());
        }
        let a0 = action[0].clamp(self.kp[0].ln(), self.kp[1].ln());
        let a1 = action[1].clamp(self.ti[0].ln(), self.ti[1].ln());
        let a2 = action[2].clamp(self.td[0], self.td[1]);
        Ok(Gains::new(a0.exp() / scales.gain, a1.exp() * scales.t63, a2 * scales.t63)?)
    }

    /// The action of gains (the inverse of [`Features::gains`] inside the box; `Kp ≤ 0` maps to
    /// the box's lowest `Kp`). [`Emtd3Error::InvalidConfig`] if `self` fails
    /// [`Features::validate`] or the scales are not finite and positive.
    pub fn action(&self, scales: &BumpScales, gains: Gains) -> Result<[f64; 3]> {
        self.validate()?;
        check_scales(scales)?;
        let ln = |v: f64, lo: f64| v.max(lo).ln();
        Ok([
            ln(gains.kp() * scales.gain, self.kp[0]).min(self.kp[1].ln()),
            ln(gains.ti() / scales.t63, self.ti[0]).min(self.ti[1].ln()),
            (gains.td() / scales.t63).clamp(self.td[0], self.td[1]),
        ])
    }

    /// Writes blocks 1 and 2 of the observation (`bump_points + 1` values) into `out`.
    pub fn bump_block(&self, test: &StepResponse, scales: &BumpScales, headroom: f64, out: &mut [f64]) -> Result<()> {
        check_scales(scales)?;
        if out.len() != self.bump_points + 1 {
            return Err(rl_core::RlError::Length {
                context: "pretrained bump block",
                expected: self.bump_points + 1,
                got: out.len(),
            }
            .into());
        }
        if !(headroom.is_finite() && headroom > 1.0) {
            return Err(bad("headroom", headroom, "finite and > 1: the actuator must reach past the setpoint's input"));
        }
        let recorded = test.dt() * test.len() as f64;
        if recorded < self.bump_span * scales.t63 {
            return Err(Emtd3Error::Plant(pid_plant::PlantError::InvalidParameter {
                name: "bump test length",
                value: recorded,
                expected: "a record of at least bump_span T63s (4 by default): run the bump test longer",
            }));
        }
        let norm = 1.0 / (scales.gain * test.step());
        window_means(test.y(), test.dt(), self.bump_span * scales.t63, &mut out[..self.bump_points]);
        for v in &mut out[..self.bump_points] {
            *v *= norm;
        }
        out[self.bump_points] = headroom.log10() - 1.0;
        Ok(())
    }

    /// Writes block 3 (`2 run_points + 8` values) from the last run and the best so far.
    pub fn run_block<P: Plant>(
        &self,
        lp: &ClosedLoop<P>,
        traj: &Trajectory,
        scales: &BumpScales,
        last: ([f64; 3], f64),
        best: ([f64; 3], f64),
        out: &mut [f64],
    ) -> Result<()> {
        let n = self.run_points;
        if out.len() != 2 * n + 8 {
            return Err(rl_core::RlError::Length {
                context: "pretrained run block",
                expected: 2 * n + 8,
                got: out.len(),
            }
            .into());
        }
        let y_sp = lp.setpoint().final_value();
        let u_max = lp.actuator().max().abs().max(lp.actuator().min().abs());
        if !(y_sp > 0.0 && u_max > 0.0 && scales.t63 > 0.0) {
            // The block is in units of y_sp, u_max and T̂₆₃: a zero one would write NaN.
            return Err(pid_plant::PlantError::InvalidParameter {
                name: "run block scale",
                value: if y_sp > 0.0 { u_max.min(scales.t63) } else { y_sp },
                expected: "a setpoint above rest, an actuator reaching past 0 and a bump-test T63 > 0",
            }
            .into());
        }
        let span = lp.dt() * lp.horizon() as f64;
        // A run that diverged stopped early: the missing samples count as the last one.
        let pad = |v: &[f64], scale: f64, out: &mut [f64]| {
            window_means(v, lp.dt(), span, out);
            for o in out.iter_mut() {
                *o = (*o * scale).clamp(-10.0, 10.0);
            }
        };
        pad(&traj.y, 1.0 / y_sp, &mut out[..n]);
        pad(&traj.u, 1.0 / u_max, &mut out[n..2 * n]);
        let space = self.action_space()?;
        let mut unit = [0.0; 3];
        let ise_units = lp.dt() / (scales.t63 * y_sp * y_sp);
        for (k, (a, ise)) in [last, best].into_iter().enumerate() {
            space.to_unit(&a, &mut unit)?;
            out[2 * n + 4 * k..2 * n + 4 * k + 3].copy_from_slice(&unit);
            out[2 * n + 4 * k + 3] = (ise * ise_units).max(1e-6).log10().min(6.0);
        }
        Ok(())
    }
}

/// Means of `y` (sampled every `dt` from 0) over `out.len()` equal windows of `[0, span]`: the
/// exact integral of the samples' linear interpolation over each window, over its width — so the
/// features do not depend on where the sampling instants fall, nor (beyond the interpolation's
/// accuracy) on `Δt`; time past the record takes its last value.
fn window_means(y: &[f64], dt: f64, span: f64, out: &mut [f64]) {
    let n = out.len();
    let Some(&last) = y.last() else {
        out.fill(0.0);
        return;
    };
    // ∫₀ᵗ of the interpolant, for t increasing from one call to the next (k and the sum so far
    // carried along): one pass over the record.
    let (mut k, mut whole) = (0usize, 0.0);
    let mut integral = |t: f64| {
        while k + 1 < y.len() && ((k + 1) as f64) * dt <= t {
            whole += 0.5 * dt * (y[k] + y[k + 1]);
            k += 1;
        }
        let x = t / dt - k as f64;
        if k + 1 < y.len() {
            whole + dt * (x * y[k] + 0.5 * x * x * (y[k + 1] - y[k]))
        } else {
            whole + (t - k as f64 * dt) * last
        }
    };
    let mut before = integral(0.0);
    for (j, o) in out.iter_mut().enumerate() {
        let (t0, t1) = (span * j as f64 / n as f64, span * (j + 1) as f64 / n as f64);
        let after = integral(t1);
        *o = (after - before) / (t1 - t0);
        before = after;
    }
}

fn check_scales(s: &BumpScales) -> Result<()> {
    if s.gain.is_finite() && s.gain > 0.0 && s.t63.is_finite() && s.t63 > 0.0 {
        Ok(())
    } else {
        Err(bad(
            "bump scales",
            if s.gain.is_finite() && s.gain > 0.0 { s.t63 } else { s.gain },
            "K and T63 finite and > 0",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_means_of_a_ramp_are_the_window_centres() {
        let y: Vec<f64> = (0..1000).map(|k| k as f64 * 0.01).collect(); // y = t at dt 0.01
        let mut out = [0.0; 4];
        window_means(&y, 0.01, 4.0, &mut out);
        for (j, o) in out.iter().enumerate() {
            assert!((o - (j as f64 + 0.5)).abs() < 1e-12, "{j}: {o}");
        }
        // Coarse sampling, windows that do not align with the samples: the interpolant's mean.
        // y = t² sampled at 0, 2, 4, 6 is interpolated by chords 2t, 6t − 8, 10t − 24.
        let y = [0.0, 4.0, 16.0, 36.0];
        window_means(&y, 2.0, 3.0, &mut out[..3]);
        // [0, 1] and [1, 2] on 2t; [2, 3] on 6t − 8: ∫ = 7.
        assert!(out[..3].iter().zip([1.0, 3.0, 7.0]).all(|(o, e)| (o - e).abs() < 1e-12), "{out:?}");
        window_means(&y, 2.0, 6.0, &mut out[..2]);
        // [0, 3]: ∫₀² 2t + ∫₂³ (6t − 8) = 4 + 7 = 11 → 11/3; [3, 6]: ∫₃⁴ (6t − 8) + ∫₄⁶ (10t − 24) = 13 + 52 = 65 → 65/3.
        assert!((out[0] - 11.0 / 3.0).abs() < 1e-12 && (out[1] - 65.0 / 3.0).abs() < 1e-12, "{out:?}");
        // Past the record: its last value.
        window_means(&[1.0, 3.0], 1.0, 4.0, &mut out[..2]);
        assert!((out[0] - 2.5).abs() < 1e-12 && (out[1] - 3.0).abs() < 1e-12, "{out:?}"); // [0,2]: (2 + 3)/2
    }

    #[test]
    fn a_run_block_in_units_of_zero_is_refused_not_nan() {
        use pid_plant::{
            DelayRounding, DiscretePlant, Discretisation, PidOptions, PlantError, Profile, Saturation, paper,
        };
        let f = Features::default();
        let plant =
            DiscretePlant::new(&paper::plant().unwrap(), 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let at_rest = |y_sp| {
            ClosedLoop::new(
                plant.clone(),
                Saturation::new(-20.0, 100.0).unwrap(),
                PidOptions::default(),
                Profile::constant(y_sp).unwrap(),
                200,
            )
            .unwrap()
        };
        let mut traj = Trajectory::with_capacity(200);
        let g = Gains::new(1.0, 10.0, 0.0).unwrap();
        let mut out = vec![0.0; 2 * f.run_points + 8];
        let s = BumpScales { gain: 0.3, t63: 20.0 };
        let (last, best) = (([1.0, 10.0, 0.0], 900.0), ([1.0, 10.0, 0.0], 900.0));
        let mut zero = at_rest(0.0);
        zero.simulate(g, &mut traj).unwrap();
        let r = f.run_block(&zero, &traj, &s, last, best, &mut out);
        assert!(
            matches!(r, Err(Emtd3Error::Plant(PlantError::InvalidParameter { name: "run block scale", .. }))),
            "{r:?}"
        );
        let r = f.run_block(&at_rest(7.5), &traj, &BumpScales { gain: 0.3, t63: 0.0 }, last, best, &mut out);
        assert!(
            matches!(r, Err(Emtd3Error::Plant(PlantError::InvalidParameter { name: "run block scale", .. }))),
            "{r:?}"
        );
        let mut lp = at_rest(7.5);
        lp.simulate(g, &mut traj).unwrap();
        f.run_block(&lp, &traj, &s, last, best, &mut out).unwrap();
        assert!(out.iter().all(|v| v.is_finite()), "{out:?}");
    }

    #[test]
    fn gains_and_actions_are_inverse_inside_the_box() {
        let f = Features::default();
        let s = BumpScales { gain: 2.5, t63: 40.0 };
        let g = f.gains(&s, [1.0, -0.5, 0.3]).unwrap();
        assert!((g.kp() - 1f64.exp() / 2.5).abs() < 1e-12 && (g.ti() - 40.0 * (-0.5f64).exp()).abs() < 1e-12);
        assert!((g.td() - 12.0).abs() < 1e-12);
        let a = f.action(&s, g).unwrap();
        assert!((a[0] - 1.0).abs() < 1e-12 && (a[1] + 0.5).abs() < 1e-12 && (a[2] - 0.3).abs() < 1e-12);
        // Outside the box: clamped.
        let g = f.gains(&s, [100.0, -100.0, 5.0]).unwrap();
        assert!((g.kp() - 100.0 / 2.5).abs() < 1e-9 && (g.ti() - 4.0).abs() < 1e-9 && (g.td() - 80.0).abs() < 1e-9);
        assert!(f.gains(&s, [f64::NAN, 0.0, 0.0]).is_err());
        assert!(matches!(
            f.gains(&BumpScales { gain: 0.0, t63: 1.0 }, [0.0; 3]),
            Err(Emtd3Error::InvalidConfig { what: "bump scales", .. })
        ));
    }

    #[test]
    fn gains_and_action_refuse_a_reversed_range() {
        let s = BumpScales { gain: 2.5, t63: 40.0 };
        let g = Features::default().gains(&s, [0.0; 3]).unwrap();
        for (bad, name) in [
            (Features { kp: [10.0, 1.0], ..Features::default() }, "features kp"),
            (Features { ti: [2.0, 1.0], ..Features::default() }, "features ti"),
            (Features { td: [1.0, 0.5], ..Features::default() }, "features td"),
            (Features { td: [0.0, f64::NAN], ..Features::default() }, "features td"),
        ] {
            let r = bad.gains(&s, [0.0; 3]);
            assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what, .. }) if what == name), "gains {name}");
            let r = bad.action(&s, g);
            assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what, .. }) if what == name), "action {name}");
        }
        let r = Features::default().action(&BumpScales { gain: 1.0, t63: 0.0 }, g);
        assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "bump scales", .. })));
    }

    #[test]
    fn bad_layouts_are_refused_by_name() {
        let f = Features::default();
        for (bad, name) in [
            (Features { bump_points: 0, ..f }, "features bump_points"),
            (Features { bump_span: 0.5, ..f }, "features bump_span"),
            (Features { kp: [0.0, 1.0], ..f }, "features kp"),
            (Features { ti: [2.0, 1.0], ..f }, "features ti"),
            (Features { td: [-1.0, 1.0], ..f }, "features td"),
            (Features { run_points: 5000, ..f }, "features run_points"),
        ] {
            assert!(matches!(bad.validate(), Err(Emtd3Error::InvalidConfig { what, .. }) if what == name), "{name}");
        }
    }
}
