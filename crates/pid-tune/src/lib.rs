//! # pid-tune
//!
//! Tuning methods for the loops of [`pid_plant`]: everything that chooses gains, beside the
//! crate that says what a plant and a loop are.
//!
//! * [`tuning`] — SIMC, IMC, AMIGO, Ziegler–Nichols and Cohen–Coon on half-rule models.
//! * [`find_optimum`] — the ISE-optimal gains in a box: dense grid (rayon, bit-identical at any
//!   thread count, through `pid_plant`'s SIMD batch) and a bounded [`nelder_mead`] polish.
//! * [`find_constrained_optimum`] — the best gains for an [`Objective`] (setpoint ISE or IAE, load
//!   IAE, both) under a robustness [`Spec`] (`Ms`, `Mt`, gain and phase margins, `Mks`, on the
//!   loop's exact margins, `pid_plant::Margins`); [`tradeoff`], the curve of its objective over
//!   the `Ms` bound.
//! * [`identify`] — FOPDT, SOPDT and integrating models fitted to a recorded bump test
//!   ([`Experiments::bump_test`] records one on a loop's plant).
//! * [`relay`] — relay-feedback autotuning: the experiment ([`Experiments::relay_test`]), the
//!   ultimate gain and period by the describing function and refined by a fitted model,
//!   Ziegler–Nichols, Tyreus–Luyben and AMIGO's rules from them.
//! * [`autotune`] — bump or relay test → model → the model's best gains → a short search on the
//!   loop.
//! * [`benchmark`] — Åström & Hägglund's benchmark batch, each plant with its loop, and the
//!   sampling rule that sizes a loop for a plant.
//! * [`family`] — a seeded family of second-order-plus-dead-time plants and the loop a bump test
//!   alone sizes (for tuners judged, or trained, on many plants).
//!
//! Errors are [`TuneError`]; a plant's or a loop's own error arrives as
//! [`TuneError::Plant`], so a caller matches every layer's variant.
//!
//! ```
//! use pid_plant::paper;
//! use pid_tune::{find_optimum, tuning::Rule, OptimumSearch};
//! let lp = paper::closed_loop()?;
//! let simc = Rule::Simc { tau_c: None }.gains(&paper::plant()?)?;
//! let best = find_optimum(&lp, &paper::case_i_box(), &OptimumSearch::default())?;
//! let mut rule_lp = lp.clone();
//! let mut traj = pid_plant::Trajectory::with_capacity(lp.horizon());
//! assert!(best.ise <= rule_lp.simulate(simc, &mut traj)?);
//! # Ok::<(), pid_tune::TuneError>(())
//! ```

/// The crate's README, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

mod autotune;
pub mod benchmark;
mod error;
mod experiments;
pub mod family;
pub mod identify;
mod optimum;
pub mod relay;
mod robust;
pub mod tuning;

pub use autotune::{Autotune, AutotuneOptions, Experiment, MAX_BUDGET, Start, autotune, best_of, search_loop};
pub use error::{Result, TuneError};
pub use experiments::Experiments;
pub use optimum::{
    Grid, MAX_GRID_POINTS, MAX_NELDER_MEAD_DIM, NelderMeadOptions, NelderMeadResult, Optimum, OptimumSearch,
    find_optimum, nelder_mead,
};
pub use robust::{
    ConstrainedOptimum, ConstrainedSearch, Evaluator, MsTunedSimc, Objective, Spec, TradeoffPoint,
    find_constrained_optimum, find_constrained_optimum_from, simc_for_ms, tradeoff,
};
