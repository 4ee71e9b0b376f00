//! Model-free tuning of a loop: bump or relay test → identified model → the model's best gains → a short
//! local search on the loop itself, every closed-loop run counted.
//!
//! Everything runs through the [`Plant`] trait, so the same code drives a simulator or a real
//! process; no transfer function of the plant is needed.

use serde::{Deserialize, Serialize};

use crate::error::{Result, TuneError};
use crate::experiments::Experiments;
use crate::identify::{Fit, REST_SAMPLES, StepResponse, identify, model_for_rule};
use crate::optimum::{Grid, NelderMeadOptions, OptimumSearch, find_optimum, nelder_mead};
use crate::relay::{RelayOptions, RelayTest, UltimateRule, relay_test};
use crate::tuning::Rule;
use pid_plant::GainBox;
use pid_plant::Gains;
use pid_plant::Plant;
use pid_plant::{ClosedLoop, Trajectory};
use pid_plant::{DelayRounding, DiscretePlant, Discretisation};

/// The open- or closed-loop experiment [`autotune`] identifies the plant from.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::{relay::RelayOptions, Start};
/// let bump = Start::Bump { step: 10.0 };
/// let relay = Start::Relay(RelayOptions::for_loop(&paper::closed_loop()?));
/// assert_ne!(bump, relay);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Start {
    /// A bump test: from rest (its baseline the mean of
    /// [`REST_SAMPLES`](crate::identify::REST_SAMPLES) readings), hold the input at `step`
    /// (actuator units, clamped to the actuator's limits) for the loop's horizon.
    Bump {
        /// The input step, finite and non-zero.
        step: f64,
    },
    /// A relay test ([`relay_test`]); it runs in closed loop, so it keeps an integrating or
    /// drifting process near its setpoint.
    Relay(RelayOptions),
}

/// The most closed-loop runs [`autotune`] and [`search_loop`] take: each is recorded in the
/// answer (16 bytes of gains and ISE apiece, and a run on the plant each), so a budget is work
/// and memory both; a million runs is hours on a real process.
pub const MAX_BUDGET: usize = 1_000_000;

/// How [`autotune`] runs.
///
/// ```
/// let o = pid_tune::AutotuneOptions::new(0.5, 20);
/// assert_eq!((o.start, o.budget, o.model_grid_points), (pid_tune::Start::Bump { step: 0.5 }, 20, 20_000));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AutotuneOptions {
    /// The identification experiment (not counted in the budget).
    pub start: Start,
    /// Closed-loop runs on the plant after the experiment.
    pub budget: usize,
    /// Grid points of the search on the identified model (simulation only, no experiments).
    pub model_grid_points: usize,
    /// The local search's initial simplex, as a fraction of the starting gains.
    pub simplex: f64,
}

impl AutotuneOptions {
    /// A bump test of `bump`, `budget` closed-loop runs, a 20 000-point model search, a 15 % simplex.
    pub fn new(bump: f64, budget: usize) -> Self {
        Self { start: Start::Bump { step: bump }, budget, model_grid_points: 20_000, simplex: 0.15 }
    }

    /// The same, started from a relay test with `relay`'s options.
    ///
    /// ```
    /// use pid_plant::paper;
    /// use pid_tune::{autotune, AutotuneOptions, relay::RelayOptions};
    /// let mut lp = paper::closed_loop()?;
    /// let o = AutotuneOptions::relay(RelayOptions::for_loop(&lp), 10);
    /// let r = autotune(&mut lp, &paper::case_i_box(), &o)?;
    /// assert!(r.relay_test.is_some() && r.bump_test.is_none());
    /// assert!(r.best.ise < 797.49 * 1.02, "within 2 % of the optimum: {}", r.best.ise);
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    pub fn relay(relay: RelayOptions, budget: usize) -> Self {
        Self { start: Start::Relay(relay), ..Self::new(1.0, budget) }
    }
}

/// One closed-loop experiment on the plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Experiment {
    /// The gains tried.
    pub gains: Gains,
    /// Their ISE (`+∞` if the run diverged).
    pub ise: f64,
}

/// What [`autotune`] did and found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Autotune {
    /// The bump test, when it started from one.
    pub bump_test: Option<StepResponse>,
    /// The relay test, when it started from one.
    pub relay_test: Option<RelayTest>,
    /// The identified models, best first.
    pub fits: Vec<Fit>,
    /// Every rule that applies to the identified model (and, after a relay test, every rule from
    /// its refined ultimate point), with its ISE predicted on the model.
    pub rules: Vec<(String, Gains, f64)>,
    /// The best gains on the identified model (where the search on the plant starts).
    pub model_optimum: Gains,
    /// Every closed-loop run on the plant, in order.
    pub experiments: Vec<Experiment>,
    /// The best of them.
    pub best: Experiment,
}

/// Tunes `lp` inside `gain_box` without a model of its plant.
///
/// 1. **Experiment** ([`Start`], not counted in the budget): a bump test — from rest, average
///    [`REST_SAMPLES`] readings at input 0 for the baseline, hold the input at the step (clamped
///    to the actuator's limits) for the loop's horizon and record the output's change from the
///    baseline — or a relay test ([`relay_test`]).
/// 2. **Identify** FOPDT, SOPDT and integrating models ([`identify`] for a bump test; a relay
///    test fits them to its whole record).
/// 3. **On the model** (simulation only): every applicable rule's gains and predicted ISE (after
///    a relay test also Ziegler–Nichols', Tyreus–Luyben's and AMIGO's from the refined ultimate
///    point), and the model's ISE optimum in the box ([`find_optimum`]).
/// 4. **On the plant**: a bounded Nelder–Mead from the model's optimum with a simplex of
///    `options.simplex` of each gain, exactly `options.budget` closed-loop runs (never more);
///    the answer is the best run.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::{autotune, AutotuneOptions};
/// let mut lp = paper::closed_loop()?;
/// let r = autotune(&mut lp, &paper::case_i_box(), &AutotuneOptions::new(10.0, 10))?;
/// assert_eq!(r.experiments.len(), 10);
/// assert!(r.best.ise < 797.49 * 1.02, "within 2 % of the optimum: {}", r.best.ise);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn autotune<P: Plant>(lp: &mut ClosedLoop<P>, gain_box: &GainBox, options: &AutotuneOptions) -> Result<Autotune> {
    check_budget(options.budget)?;
    if !(options.simplex.is_finite() && options.simplex > 0.0) {
        return Err(TuneError::InvalidParameter { name: "simplex", value: options.simplex, expected: "> 0" });
    }
    let dt = lp.dt();
    let horizon = lp.horizon();
    // 1–2. The experiment, from rest, and the models it identifies.
    let (bump_test, relay, fits) = match options.start {
        Start::Bump { step } => {
            // Within the actuator's limits, as any input the loop applies; the baseline is the
            // mean of `REST_SAMPLES` readings at rest.
            let test = lp.bump_test(step, REST_SAMPLES, horizon)?;
            let fits = identify(&test)?;
            (Some(test), None, fits)
        }
        Start::Relay(relay) => {
            let actuator = lp.actuator();
            let test = relay_test(lp.plant_mut(), actuator, &relay)?;
            let fits = test.fits.clone();
            (None, Some(test), fits)
        }
    };
    let model_tf = fits[0].model.transfer_function()?;
    // 3. The model's loop: the same actuator, options, setpoint, disturbance and horizon.
    let model_plant = DiscretePlant::new(&model_tf, dt, Discretisation::Zoh, DelayRounding::Nearest)?;
    let mut model_loop = ClosedLoop::new(model_plant, lp.actuator(), lp.options(), lp.setpoint().clone(), horizon)?;
    if let Some(d) = lp.disturbance() {
        model_loop = model_loop.with_disturbance(d.clone());
    }
    let mut traj = Trajectory::with_capacity(horizon);
    let mut rules = Vec::new();
    for rule in Rule::ALL {
        if let Ok(g) = model_for_rule(&fits, rule, dt).and_then(|m| rule.gains(&m)) {
            let g = gain_box.gains(g.to_array())?;
            rules.push((rule.name().to_string(), g, model_loop.ise_or_inf(g, &mut traj)));
        }
    }
    if let Some(test) = &relay {
        for rule in UltimateRule::ALL {
            if let Ok(g) = rule.gains(&test.refined) {
                let g = gain_box.gains(g.to_array())?;
                rules.push((rule.name().to_string(), g, model_loop.ise_or_inf(g, &mut traj)));
            }
        }
    }
    let search =
        OptimumSearch { grid: Grid::Points(options.model_grid_points), refine: Some(NelderMeadOptions::default()) };
    let model_optimum = find_optimum(&model_loop, gain_box, &search)?.gains;
    // 4. The local search on the plant itself.
    let x0 = model_optimum.to_array();
    let (lo, hi) = (gain_box.low(), gain_box.high());
    let step: Vec<f64> =
        (0..3).map(|i| (options.simplex * x0[i]).max(1e-3 * (hi[i] - lo[i])).max(f64::MIN_POSITIVE)).collect();
    let experiments = search_loop(lp, gain_box, x0, [step[0], step[1], step[2]], options.budget)?;
    let best = best_of(&experiments)?;
    Ok(Autotune { bump_test, relay_test: relay, fits, rules, model_optimum, experiments, best })
}

/// A bounded Nelder–Mead on the loop itself: from `start` with initial steps `step` (a positive
/// step along an axis the box fixes is harmless), exactly `budget` closed-loop runs, every one
/// returned in order. Each point is turned into gains by the box ([`GainBox::gains`]).
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::search_loop;
/// let (mut lp, b) = (paper::closed_loop()?, paper::case_i_box());
/// let runs = search_loop(&mut lp, &b, b.centre(), [1.5, 1.5, 1.0], 30)?;
/// assert_eq!(runs.len(), 30);
/// assert!(runs.iter().map(|r| r.ise).fold(f64::INFINITY, f64::min) < runs[0].ise);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub fn search_loop<P: Plant>(
    lp: &mut ClosedLoop<P>,
    gain_box: &GainBox,
    start: [f64; 3],
    step: [f64; 3],
    budget: usize,
) -> Result<Vec<Experiment>> {
    check_budget(budget)?;
    let (lo, hi) = (gain_box.low(), gain_box.high());
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut experiments = Vec::with_capacity(budget.min(1 << 16));
    let mut failure = None;
    // Negative tolerances: never "converged", so a collapsed simplex still spends the budget.
    let nm = NelderMeadOptions { max_evaluations: budget, f_tol: -1.0, x_tol: -1.0 };
    nelder_mead(
        |x| match gain_box.gains([x[0], x[1], x[2]]) {
            // Nelder–Mead may ask for a few points past its budget; those are not run.
            Ok(_) if experiments.len() >= budget => f64::INFINITY,
            Ok(gains) => {
                let ise = lp.ise_or_inf(gains, &mut traj);
                experiments.push(Experiment { gains, ise });
                ise
            }
            Err(e) => {
                failure.get_or_insert(e);
                f64::INFINITY
            }
        },
        &start,
        &step,
        &lo,
        &hi,
        nm,
    )?;
    match failure {
        Some(e) => Err(e.into()),
        None => Ok(experiments),
    }
}

/// The run with the least ISE (the first of equals).
pub fn best_of(experiments: &[Experiment]) -> Result<Experiment> {
    experiments.iter().copied().min_by(|a, b| a.ise.total_cmp(&b.ise)).ok_or(TuneError::InvalidParameter {
        name: "experiments",
        value: 0.0,
        expected: "at least one closed-loop run",
    })
}

/// A budget of closed-loop runs: at least 1 ([`TuneError::InvalidParameter`]), at most
/// [`MAX_BUDGET`] ([`TuneError::TooLarge`]), checked before any experiment runs.
fn check_budget(budget: usize) -> Result<()> {
    if budget == 0 {
        return Err(TuneError::InvalidParameter { name: "budget", value: 0.0, expected: ">= 1 closed-loop run" });
    }
    if budget > MAX_BUDGET {
        return Err(TuneError::TooLarge { what: "budget (closed-loop runs)", value: budget as f64, max: MAX_BUDGET });
    }
    Ok(())
}
