//! The multi-seed comparison behind `docs/REPRODUCTION.md` (DESIGN §5).
//!
//! Every method gets the same budget of closed-loop runs per seed. The RL methods' curve is the
//! ISE of their deterministic policy every 10 runs; a black-box baseline's "policy" is its best
//! gains so far. Records are deterministic per `(method, seed)`, so any split over threads,
//! shards or machines gives the same summary (`seconds_per_run` aside, which is wall time).

use std::time::Instant;

use emtd3::Algorithm;
use pid_plant::{DEFAULT_TI_MIN, NelderMeadOptions, Trajectory, floored_gains, nelder_mead, paper, tuning};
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
pub const EVAL_EVERY: usize = 10;

/// One method on one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedRecord {
    /// Method name (one of [`METHODS`]).
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// The method's answer.
    pub final_gains: [f64; 3],
    /// Its ISE.
    pub final_ise: f64,
    /// `(interactions, ISE)` every [`EVAL_EVERY`] runs.
    pub curve: Vec<(usize, f64)>,
    /// Executed gains of every run.
    pub explored: Vec<[f64; 3]>,
    /// Wall time of the run.
    pub seconds: f64,
}

/// The optimum a partial result was measured against.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OptimumRecord {
    /// `Kp`.
    pub kp: f64,
    /// `τI`.
    pub ti: f64,
    /// `τD`.
    pub td: f64,
    /// Its ISE.
    pub ise: f64,
}

/// What one shard writes (and a full run holds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// Case number.
    pub case: u8,
    /// Interactions per run.
    pub interactions: usize,
    /// Preset name.
    pub preset: String,
    /// Seeds of the whole sweep.
    pub seeds: u64,
    /// The optimum.
    pub optimum: OptimumRecord,
    /// The records of this shard.
    pub records: Vec<SeedRecord>,
}

/// Runs one method on one seed.
pub fn run_one(
    case: Case,
    preset: Preset,
    method: &str,
    seed: u64,
    interactions: usize,
) -> Result<SeedRecord, LabError> {
    let start = Instant::now();
    let lp = case.closed_loop()?;
    let bounds = case.gain_box();
    let algorithm = match method {
        "emtd3" => Some(Algorithm::Emtd3),
        "td3" => Some(Algorithm::Td3),
        "sac" => Some(Algorithm::Sac),
        _ => None,
    };
    if let Some(alg) = algorithm {
        let cfg = emtd3::TuneConfig { interactions, eval_every: EVAL_EVERY, ..preset.config(case).with_algorithm(alg) };
        let r = emtd3::tune(&lp, &bounds, &cfg, seed).map_err(|e| LabError::Cli(e.to_string()))?;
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
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut explored = Vec::with_capacity(interactions);
    let mut ises = Vec::with_capacity(interactions);
    let mut eval = |g: [f64; 3], explored: &mut Vec<[f64; 3]>, ises: &mut Vec<f64>| {
        let g = bounds.clamp(g);
        let ise = floored_gains(g, DEFAULT_TI_MIN).map_or(f64::INFINITY, |p| lp.ise_or_inf(p, &mut traj));
        explored.push(g);
        ises.push(ise);
        ise
    };
    let (lo, hi) = (bounds.lo(), bounds.hi());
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
            let opts = NelderMeadOptions { max_evaluations: interactions, f_tol: 0.0, x_tol: 0.0 };
            nelder_mead(|x| eval([x[0], x[1], x[2]], &mut explored, &mut ises), &x0, &step, &lo, &hi, opts)?;
        }
        other => return Err(LabError::Cli(format!("unknown method {other:?}"))),
    }
    explored.truncate(interactions);
    ises.truncate(interactions);
    let mut best = (f64::INFINITY, [0.0; 3]);
    let mut curve = Vec::new();
    for (t, (g, &ise)) in explored.iter().zip(&ises).enumerate() {
        if ise < best.0 {
            best = (ise, *g);
        }
        if (t + 1) % EVAL_EVERY == 0 {
            curve.push((t + 1, best.0));
        }
    }
    let final_gains = [best.1[0], best.1[1].max(DEFAULT_TI_MIN), best.1[2]];
    Ok(SeedRecord {
        method: method.into(),
        seed,
        final_gains,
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
    interactions: usize,
    shard: u64,
    shards: u64,
    optimum: OptimumRecord,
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
pub fn merge(parts: Vec<Partial>) -> Result<Partial, LabError> {
    let mut parts = parts.into_iter();
    let mut all = parts.next().ok_or_else(|| LabError::Cli("nothing to merge".into()))?;
    for p in parts {
        if (p.case, p.interactions, &p.preset, p.seeds) != (all.case, all.interactions, &all.preset, all.seeds)
            || p.optimum != all.optimum
        {
            return Err(LabError::Cli("the partial results are from different sweeps".into()));
        }
        all.records.extend(p.records);
    }
    let order = |m: &str| METHODS.iter().position(|&x| x == m).unwrap_or(usize::MAX);
    all.records.sort_by(|a, b| order(&a.method).cmp(&order(&b.method)).then(a.seed.cmp(&b.seed)));
    all.records.dedup_by(|a, b| a.method == b.method && a.seed == b.seed);
    Ok(all)
}

/// `{median, p90, max}` as JSON (`null`s when empty).
fn summary_json(values: &[f64]) -> serde_json::Value {
    match Summary::of(values) {
        Some(s) => serde_json::json!({"median": s.median, "p90": s.p90, "max": s.max}),
        None => serde_json::json!({"median": null, "p90": null, "max": null}),
    }
}

/// The summary of DESIGN §5 / issue 6, with exactly the documented keys (and a few more).
pub fn summary(all: &Partial) -> Result<serde_json::Value, LabError> {
    let case: Case = all.case.to_string().parse()?;
    let bounds = case.gain_box();
    let opt = all.optimum;
    let mut algorithms = serde_json::Map::new();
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
        let never = recs.len() - reached.len();
        let cov: Vec<f64> = recs.iter().map(|r| coverage(&r.explored, &bounds)).collect();
        let secs: Vec<f64> = recs.iter().map(|r| r.seconds).collect();
        let mut to5 = summary_json(&reached);
        to5["never"] = never.into();
        algorithms.insert(
            m.into(),
            serde_json::json!({
                "final_ise_ratio": summary_json(&ratios),
                "interactions_to_5pct": to5,
                "coverage": {"median": quantile(&cov, 0.5)},
                "seconds_per_run": {"median": quantile(&secs, 0.5)},
                "seeds": recs.len(),
                "within_1pct": ratios.iter().filter(|&&r| r <= 1.01).count(),
                "within_5pct": ratios.iter().filter(|&&r| r <= 1.05).count(),
            }),
        );
    }
    let lp = case.closed_loop()?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut rules = serde_json::Map::new();
    let plant = paper::plant()?;
    for rule in tuning::Rule::ALL {
        let g = tuning::tune(rule, &plant)?;
        let ise = floored_gains(g, DEFAULT_TI_MIN).map_or(f64::INFINITY, |p| lp.ise_or_inf(p, &mut traj));
        rules.insert(
            rule.name().into(),
            serde_json::json!({"kp": g[0], "ti": g[1], "td": g[2], "ise_ratio": ise / opt.ise}),
        );
    }
    Ok(serde_json::json!({
        "case": all.case,
        "seeds": all.seeds,
        "interactions": all.interactions,
        "preset": all.preset,
        "optimum": {"kp": opt.kp, "ti": opt.ti, "td": opt.td, "ise": opt.ise},
        "algorithms": algorithms,
        "classical_rules": rules,
    }))
}
