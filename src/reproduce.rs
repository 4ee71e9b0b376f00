//! The multi-seed comparison behind `docs/REPRODUCTION.md` (its measures are defined there).
//!
//! Every method gets the same budget of closed-loop runs per seed. The RL methods' curve is the
//! ISE of their deterministic policy every 10 runs; a black-box baseline's "policy" is its best
//! gains so far. Records are deterministic per `(method, seed)`, so any split over threads,
//! shards or machines gives the same summary (`seconds_per_run` aside, which is wall time).

use std::time::Instant;

use std::collections::BTreeMap;

use emtd3::{Algorithm, Emtd3Error};
use pid_plant::{Gains, Trajectory, paper};
use pid_tune::{NelderMeadOptions, nelder_mead, tuning};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::report::{coverage, interactions_to};
use crate::stats::{Summary, quantile};
use crate::study::Preset;
use crate::{Case, LabError};

/// The methods compared, in report order.
pub const METHODS: [&str; 5] = ["emtd3", "td3", "sac", "random_search", "nelder_mead"];

/// Evaluation period of every curve (interactions).
pub const EVAL_EVERY: u64 = 10;

/// One method on one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedRecord {
    /// Method name (one of [`METHODS`]).
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// The method's answer.
    pub final_gains: Gains,
    /// Its ISE.
    pub final_ise: f64,
    /// `(interactions, ISE)` every [`EVAL_EVERY`] runs.
    pub curve: Vec<(u64, f64)>,
    /// Executed gains of every run.
    pub explored: Vec<Gains>,
    /// Wall time of the run.
    pub seconds: f64,
}

/// Gains with their ISE, written `{"kp", "ti", "td", "ise"}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// The gains.
    #[serde(flatten)]
    pub gains: Gains,
    /// Their ISE.
    pub ise: f64,
}

/// What one shard writes (and a full run holds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// Case number.
    pub case: u8,
    /// Interactions per run.
    pub interactions: u64,
    /// Preset name.
    pub preset: String,
    /// Seeds of the whole sweep.
    pub seeds: u64,
    /// The optimum.
    pub optimum: Scored,
    /// The records of this shard.
    pub records: Vec<SeedRecord>,
}

/// Runs one method on one seed.
pub fn run_one(case: Case, preset: Preset, method: &str, seed: u64, interactions: u64) -> Result<SeedRecord, LabError> {
    let start = Instant::now();
    let mut lp = case.closed_loop()?;
    let bounds = case.gain_box();
    let base = preset.config(case);
    let algorithm = match method {
        "emtd3" => Some(base.agent.algorithm),
        "td3" => Some(Algorithm::Td3),
        "sac" => Some(Algorithm::Sac),
        _ => None,
    };
    if let Some(alg) = algorithm {
        let cfg = emtd3::TuneConfig { interactions, eval_every: EVAL_EVERY, ..base.with_algorithm(alg) };
        let r = emtd3::tune(&lp, &bounds, &cfg, seed)?;
        return Ok(SeedRecord {
            method: method.into(),
            seed,
            final_gains: r.gains,
            final_ise: r.ise,
            curve: r.learning_curve,
            explored: r.explored,
            seconds: start.elapsed().as_secs_f64(),
        });
    }
    // Black-box baselines: every evaluation is one closed-loop run, recorded in order.
    let n = usize::try_from(interactions).map_err(|_| LabError::TooManyInteractions(interactions))?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut explored = Vec::with_capacity(n);
    let mut ises = Vec::with_capacity(n);
    let mut bad_point = None;
    let mut eval = |g: [f64; 3], explored: &mut Vec<Gains>, ises: &mut Vec<f64>| {
        // The box turns the point into its controller (projected, τI floored), as the RL env does.
        match bounds.gains(g) {
            Ok(gains) => {
                let ise = lp.ise_or_inf(gains, &mut traj);
                explored.push(gains);
                ises.push(ise);
                ise
            }
            Err(e) => {
                bad_point.get_or_insert(e);
                f64::INFINITY
            }
        }
    };
    let (lo, hi) = (bounds.low(), bounds.high());
    match method {
        "random_search" => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..interactions {
                let g: [f64; 3] =
                    core::array::from_fn(|i| if hi[i] > lo[i] { rng.random_range(lo[i]..=hi[i]) } else { lo[i] });
                eval(g, &mut explored, &mut ises);
            }
        }
        "nelder_mead" => {
            // From the box centre, initial steps of a tenth of the box; the seed perturbs the start
            // by up to 5 % of the box so that seeds differ (Nelder–Mead itself is deterministic).
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let c = bounds.centre();
            let x0: Vec<f64> = (0..3).map(|i| c[i] + (hi[i] - lo[i]) * rng.random_range(-0.05..=0.05)).collect();
            let step: Vec<f64> = (0..3).map(|i| ((hi[i] - lo[i]) * 0.1).max(1e-6)).collect();
            let opts = NelderMeadOptions { max_evaluations: n, f_tol: 0.0, x_tol: 0.0 };
            nelder_mead(|x| eval([x[0], x[1], x[2]], &mut explored, &mut ises), &x0, &step, &lo, &hi, opts)?;
        }
        other => return Err(LabError::UnknownMethod(other.into())),
    }
    if let Some(e) = bad_point {
        return Err(e.into());
    }
    explored.truncate(n);
    ises.truncate(n);
    let first = *explored.first().ok_or(LabError::TooManyInteractions(0))?;
    let mut best = (f64::INFINITY, first);
    let mut curve = Vec::new();
    for (t, (g, &ise)) in (1u64..).zip(explored.iter().zip(&ises)) {
        if ise < best.0 {
            best = (ise, *g);
        }
        if t % EVAL_EVERY == 0 {
            curve.push((t, best.0));
        }
    }
    Ok(SeedRecord {
        method: method.into(),
        seed,
        final_gains: best.1,
        final_ise: best.0,
        curve,
        explored,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Runs every method on the seeds `s` with `s % shards == shard`, in parallel over (method, seed).
pub fn run_shard(
    case: Case,
    preset: Preset,
    seeds: u64,
    interactions: u64,
    shard: u64,
    shards: u64,
    optimum: Scored,
    on_done: impl Fn() + Sync,
) -> Result<Partial, LabError> {
    // In (method, seed) order, as `merge` orders them.
    let jobs: Vec<(&str, u64)> =
        METHODS.iter().flat_map(|&m| (0..seeds).filter(|s| s % shards == shard).map(move |s| (m, s))).collect();
    let records = jobs
        .par_iter()
        .map(|&(m, s)| {
            let r = run_one(case, preset, m, s, interactions);
            on_done();
            r
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Partial { case: case.number(), interactions, preset: preset.name().into(), seeds, optimum, records })
}

/// Merges shards of one sweep (same case, budget, preset, optimum), ordering records by (method, seed).
///
/// Refuses shards of different sweeps, a record present twice, and a sweep with records missing
/// (a summary whose header claims seeds it does not hold).
pub fn merge(parts: Vec<Partial>) -> Result<Partial, LabError> {
    let mut parts = parts.into_iter();
    let mut all = parts.next().ok_or(LabError::MergeEmpty)?;
    for p in parts {
        if (p.case, p.interactions, &p.preset, p.seeds) != (all.case, all.interactions, &all.preset, all.seeds)
            || p.optimum != all.optimum
        {
            return Err(LabError::MergeMismatch);
        }
        all.records.extend(p.records);
    }
    let order = |m: &str| METHODS.iter().position(|&x| x == m).unwrap_or(usize::MAX);
    all.records.sort_by(|a, b| order(&a.method).cmp(&order(&b.method)).then(a.seed.cmp(&b.seed)));
    if let Some(w) = all.records.windows(2).find(|w| w[0].method == w[1].method && w[0].seed == w[1].seed) {
        return Err(LabError::DuplicateRecord { method: w[0].method.clone(), seed: w[0].seed });
    }
    for m in METHODS {
        let have = all.records.iter().filter(|r| r.method == m).count() as u64;
        if have != all.seeds {
            return Err(LabError::MissingRecords { method: m.into(), have, seeds: all.seeds });
        }
    }
    Ok(all)
}

/// Median, 90th percentile and maximum (`null` when empty).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Median.
    pub median: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
    /// Maximum.
    pub max: Option<f64>,
}

impl Spread {
    fn of(values: &[f64]) -> Self {
        let s = Summary::of(values);
        Self { median: s.map(|s| s.median), p90: s.map(|s| s.p90), max: s.map(|s| s.max) }
    }
}

/// The interactions after which a method stays within 5 % of the optimum, over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reached {
    /// Over the seeds that get there.
    #[serde(flatten)]
    pub spread: Spread,
    /// Seeds that never do.
    pub never: usize,
}

/// A median alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Median {
    /// The median (`null` when empty).
    pub median: Option<f64>,
}

/// One method's line of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// Final ISE / optimal ISE over seeds.
    pub final_ise_ratio: Spread,
    /// Interactions to stay within 5 % of the optimum.
    pub interactions_to_5pct: Reached,
    /// Fraction of a 10×10×10 grid over the box visited.
    pub coverage: Median,
    /// Wall time per seed.
    pub seconds_per_run: Median,
    /// Seeds summarised.
    pub seeds: usize,
    /// Seeds ending within 1 % of the optimum.
    pub within_1pct: usize,
    /// Seeds ending within 5 %.
    pub within_5pct: usize,
}

/// A classical rule's gains and their ISE ratio.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RuleSummary {
    /// The rule's gains.
    #[serde(flatten)]
    pub gains: Gains,
    /// Their ISE / optimal ISE.
    pub ise_ratio: f64,
}

/// `summary.json`: the sweep, every method's figures and the classical rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSummary {
    /// Case number.
    pub case: u8,
    /// Seeds of the sweep.
    pub seeds: u64,
    /// Closed-loop runs per seed.
    pub interactions: u64,
    /// Preset name.
    pub preset: String,
    /// The optimum everything is measured against.
    pub optimum: Scored,
    /// By method name.
    pub algorithms: BTreeMap<String, MethodSummary>,
    /// By rule name.
    pub classical_rules: BTreeMap<String, RuleSummary>,
}

/// The summary of a (merged) sweep.
pub fn summary(all: &Partial) -> Result<SweepSummary, LabError> {
    let case: Case = all.case.to_string().parse()?;
    let bounds = case.gain_box();
    let opt = all.optimum;
    let mut algorithms = BTreeMap::new();
    for m in METHODS {
        let recs: Vec<&SeedRecord> = all.records.iter().filter(|r| r.method == m).collect();
        if recs.is_empty() {
            continue;
        }
        let ratios: Vec<f64> = recs.iter().map(|r| r.final_ise / opt.ise).collect();
        let reached: Vec<f64> = recs
            .iter()
            .filter_map(|r| {
                interactions_to(&r.curve.iter().map(|&(i, ise)| (i, ise / opt.ise)).collect::<Vec<_>>(), 0.05)
            })
            .map(|i| i as f64)
            .collect();
        let cov: Vec<f64> = recs.iter().map(|r| coverage(&r.explored, &bounds)).collect();
        let secs: Vec<f64> = recs.iter().map(|r| r.seconds).collect();
        algorithms.insert(
            m.to_string(),
            MethodSummary {
                final_ise_ratio: Spread::of(&ratios),
                interactions_to_5pct: Reached { spread: Spread::of(&reached), never: recs.len() - reached.len() },
                coverage: Median { median: quantile(&cov, 0.5) },
                seconds_per_run: Median { median: quantile(&secs, 0.5) },
                seeds: recs.len(),
                within_1pct: ratios.iter().filter(|&&r| r <= 1.01).count(),
                within_5pct: ratios.iter().filter(|&&r| r <= 1.05).count(),
            },
        );
    }
    let mut lp = case.closed_loop()?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut classical_rules = BTreeMap::new();
    let plant = paper::plant()?;
    for rule in tuning::Rule::ALL {
        let gains = rule.gains(&plant)?;
        let ise = lp.ise_or_inf(gains, &mut traj);
        classical_rules.insert(rule.name().to_string(), RuleSummary { gains, ise_ratio: ise / opt.ise });
    }
    Ok(SweepSummary {
        case: all.case,
        seeds: all.seeds,
        interactions: all.interactions,
        preset: all.preset.clone(),
        optimum: opt,
        algorithms,
        classical_rules,
    })
}

impl From<Emtd3Error> for LabError {
    fn from(e: Emtd3Error) -> Self {
        LabError::Tune(Box::new(e))
    }
}
