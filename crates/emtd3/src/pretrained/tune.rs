//! `pretrained::tune`: a bump test, the policy's proposal, then a short refinement — on any plant.

use pid_plant::{ClosedLoop, Plant, Trajectory};
use pid_tune::family::BumpScales;
use pid_tune::identify::StepResponse;
use pid_tune::{Experiment, Experiments, NelderMeadOptions, best_of, nelder_mead};
use serde::{Deserialize, Serialize};

use super::env::{FamilyEnv, headroom};
use super::policy::PretrainedPolicy;
use crate::error::{Emtd3Error, Result};

/// How [`tune`] runs.
///
/// ```
/// let o = emtd3::pretrained::PretrainedOptions::new(0.5, 10);
/// assert_eq!((o.bump, o.budget, o.bump_samples), (0.5, 10, None));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainedOptions {
    /// The bump test's input step (actuator units, clamped to the actuator's limits; finite,
    /// non-zero). The test is not counted in the budget.
    pub bump: f64,
    /// The bump test's length in samples at the loop's `Δt` (`None`: the loop's horizon). It must
    /// settle (the record's last tenth flat within 2 %) and cover the policy's
    /// `bump_span` (4 `T̂₆₃`).
    pub bump_samples: Option<usize>,
    /// Closed-loop runs after the bump test (≥ 1); the first is the policy's proposal.
    pub budget: usize,
    /// The refinement's initial simplex in the action's units (`ln Kp·K̂`, `ln τI/T̂₆₃`,
    /// `τD/T̂₆₃`), used by one-run policies after their proposal.
    pub simplex: [f64; 3],
}

impl PretrainedOptions {
    /// A bump of `bump`, `budget` runs, the loop's horizon as the test's length, a simplex of
    /// `(0.25, 0.3, 0.08)`: first steps of 28 % in `Kp`, 35 % in `τI` and 0.08 `T̂₆₃` in `τD`
    /// (each up, or down where up leaves the box).
    pub fn new(bump: f64, budget: usize) -> Self {
        Self { bump, bump_samples: None, budget, simplex: [0.25, 0.3, 0.08] }
    }
}

/// What [`tune`] did and found (see its example).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PretrainedTune {
    /// The bump test.
    pub bump_test: StepResponse,
    /// Its scales `K̂`, `T̂₆₃`.
    pub scales: BumpScales,
    /// `u_max/u_ss` of the loop (`u_ss = y_sp/K̂`).
    pub headroom: f64,
    /// The policy's proposal (the first experiment), in the action's units.
    pub proposal: [f64; 3],
    /// Every closed-loop run, in order; the best of the first `n` is the answer at budget `n`.
    pub experiments: Vec<Experiment>,
    /// The best of them.
    pub best: Experiment,
    /// The bump-test features outside the range the policy was trained on
    /// ([`PretrainedPolicy::training_envelope`], widened by 0.02): empty for a
    /// plant like the family's; otherwise the proposal is an extrapolation — check it, or use
    /// `pid_tune::autotune`.
    pub outside_family: Vec<OutsideFamily>,
}

/// A bump-test feature outside the policy's training range.
///
/// ```
/// use emtd3::pretrained::{tune, PretrainedOptions, PretrainedPolicy};
/// use pid_plant::{ClosedLoop, DelayRounding, DiscretePlant, Discretisation, PidOptions, Profile, Saturation, TransferFunction};
/// // e^{−s}/(0.1s + 1): a dead time ten times the lag, far outside the family's (at most twice).
/// let p = DiscretePlant::new(&TransferFunction::fopdt(1.0, 0.1, 1.0)?, 0.025, Discretisation::Zoh, DelayRounding::Exact)?;
/// let mut lp = ClosedLoop::new(p, Saturation::new(0.0, 10.0)?, PidOptions::default(), Profile::constant(1.0)?, 880)?;
/// let r = tune(&mut lp, &PretrainedPolicy::embedded()?, &PretrainedOptions::new(1.0, 1))?;
/// let o = r.outside_family[0];
/// assert!(o.value < o.range[0] || o.value > o.range[1]);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OutsideFamily {
    /// The feature's index in the observation ([`super::Features`]: the bump windows, then the
    /// headroom).
    pub feature: usize,
    /// Its value on this plant.
    pub value: f64,
    /// The training range.
    pub range: [f64; 2],
}

/// Samples at rest, input 0, averaged into the bump test's baseline before the step (the same
/// as [`pid_tune::autotune`]'s, [`pid_tune::identify::REST_SAMPLES`]).
pub const REST_SAMPLES: usize = pid_tune::identify::REST_SAMPLES;

/// How far past the training range a feature may go before it is reported.
const ENVELOPE_MARGIN: f64 = 0.02;

/// Tunes `lp` with a pretrained policy, without a model of its plant.
///
/// 1. **Bump test** (not counted in the budget): from rest, [`REST_SAMPLES`] samples at input 0
///    for the baseline, then the input held at `options.bump` for `bump_samples` samples; `K̂` and
///    `T̂₆₃` from it ([`BumpScales::of`]).
/// 2. **Proposal**: the policy's action for the normalised bump test and the loop's headroom
///    ([`FamilyEnv::first_observation`]) — run 1.
/// 3. **Refinement**, runs 2…`budget`: a policy that sees its last run (`run_points > 0`) is
///    asked again with it; a one-run policy's proposal starts a bounded Nelder–Mead in the
///    action's coordinates, simplex `options.simplex`.
///
/// Everything runs through the [`Plant`] trait. The answer is the best run; the policy was
/// trained on loops sized by its [`pid_tune::family::LoopRule`] (`Δt = T̂₆₃/20`, a setpoint step
/// from rest over `15 T̂₆₃`), and on other loops its proposal is the same gains in seconds.
///
/// ```
/// use emtd3::pretrained::{tune, PretrainedOptions, PretrainedPolicy};
/// use pid_tune::family::{LoopRule, Member};
/// let m = Member::new(2.0, 30.0, 8.0, 6.0, 5.0)?;              // 2e^{−6s}/((30s+1)(8s+1))
/// let mut lp = LoopRule::default().closed_loop(&m, &m.bump_test()?)?;
/// let policy = PretrainedPolicy::embedded()?;
/// let r = tune(&mut lp, &policy, &PretrainedOptions::new(1.0, 5))?;
/// assert_eq!(r.experiments.len(), 5);
/// assert!(r.best.ise <= r.experiments[0].ise);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
pub fn tune<P: Plant>(
    lp: &mut ClosedLoop<P>,
    policy: &PretrainedPolicy,
    options: &PretrainedOptions,
) -> Result<PretrainedTune> {
    // The options are the tuner's own: a bad one is a configuration error, not the plant's.
    let invalid = |what, value, expected| Emtd3Error::InvalidConfig { what, value, expected };
    if options.budget == 0 {
        return Err(invalid("budget", 0.0, ">= 1 closed-loop run"));
    }
    if options.budget > pid_tune::MAX_BUDGET {
        return Err(invalid(
            "budget",
            options.budget as f64,
            "at most pid_tune::MAX_BUDGET (1 000 000) closed-loop runs",
        ));
    }
    if !(options.bump.is_finite() && options.bump != 0.0) {
        return Err(invalid("bump", options.bump, "finite and non-zero"));
    }
    if let Some(i) = options.simplex.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(invalid("simplex", options.simplex[i], "finite and > 0 on every axis"));
    }
    let samples = options.bump_samples.unwrap_or(lp.horizon());
    if !(2..=pid_plant::MAX_HORIZON).contains(&samples) {
        return Err(invalid("bump_samples", samples as f64, "2 ..= MAX_HORIZON"));
    }
    // 1. The bump test, from rest, within the actuator's limits; the baseline averaged over a
    //    few samples at rest (one reading of a noisy sensor would offset the whole record).
    let bump_test = lp.bump_test(options.bump, REST_SAMPLES, samples)?;
    let scales = BumpScales::of(&bump_test)?;
    let features = policy.env().features;
    let headroom = headroom(lp, &scales)?;
    let mut obs = FamilyEnv::first_observation(&features, &bump_test, &scales, lp)?;
    // 2. The proposal, and whether the policy has seen a bump test like this one.
    let proposal = policy.act(&obs)?;
    let outside_family = policy
        .training_envelope()?
        .iter()
        .zip(&obs)
        .enumerate()
        .filter(|(_, (r, v))| **v < r[0] - ENVELOPE_MARGIN || **v > r[1] + ENVELOPE_MARGIN)
        .map(|(feature, (range, &value))| OutsideFamily { feature, value, range: *range })
        .collect();
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut experiments = Vec::with_capacity(options.budget.min(1 << 16));
    let run = |lp: &mut ClosedLoop<P>, a: [f64; 3], traj: &mut Trajectory, experiments: &mut Vec<Experiment>| {
        let gains = features.gains(&scales, a)?;
        let ise = lp.ise_or_inf(gains, traj);
        experiments.push(Experiment { gains, ise });
        Ok::<f64, Emtd3Error>(ise)
    };
    let first = run(lp, proposal, &mut traj, &mut experiments)?;
    // 3. The refinement.
    if features.run_points > 0 {
        let start = features.bump_points + 1;
        let (mut last, mut best) = ((proposal, first), (proposal, first));
        while experiments.len() < options.budget {
            features.run_block(lp, &traj, &scales, last, best, &mut obs[start..])?;
            let a = policy.act(&obs)?;
            let ise = run(lp, a, &mut traj, &mut experiments)?;
            last = (a, ise);
            if ise < best.1 {
                best = (a, ise);
            }
        }
    } else if options.budget > 1 {
        let space = features.action_space()?;
        let mut failure = None;
        // The proposal counts as the first of its evaluations (answered from the run above).
        // Negative tolerances: never "converged", so a collapsed simplex still spends the budget.
        let nm = NelderMeadOptions { max_evaluations: options.budget, f_tol: -1.0, x_tol: -1.0 };
        let step = options.simplex;
        let mut seen = 0usize;
        nelder_mead(
            |x| {
                // Nelder–Mead starts by evaluating its first vertex: the proposal, already run.
                seen += 1;
                if seen == 1 {
                    return first;
                }
                if experiments.len() >= options.budget {
                    return f64::INFINITY;
                }
                match run(lp, [x[0], x[1], x[2]], &mut traj, &mut experiments) {
                    Ok(ise) => ise,
                    Err(e) => {
                        failure.get_or_insert(e);
                        f64::INFINITY
                    }
                }
            },
            &proposal,
            &step,
            space.low(),
            space.high(),
            nm,
        )?;
        if let Some(e) = failure {
            return Err(e);
        }
    }
    let best = best_of(&experiments)?;
    Ok(PretrainedTune { bump_test, scales, headroom, proposal, experiments, best, outside_family })
}
