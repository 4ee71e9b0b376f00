//! The pretrained tuner on plants it never saw (`docs/PRETRAINED.md`).
//!
//! ```text
//! cargo run --release --example pretrained_eval -- [--json] [--plants N] [--emtd3-plants N]
//!     [--seed S] [--policy FILE] [--out DIR]
//! ```
//!
//! **Held-out plants**: `--plants` (default 200) members of the SOPDT family drawn from
//! `ChaCha8Rng::seed_from_u64(20261213)` (`--seed` draws another set: the embedded policy was
//! chosen among candidates on `--seed 7`, never on these) — a stream training never uses (training draws each
//! plant from a splitmix hash of its own seed) — each on its loop from the family's `LoopRule`.
//! For each: the optimum ([`normalised_optimum`] with `Effort::OPTIMUM`: 9 216 grid runs and a
//! 2 000-run polish, over the policy's whole action box), and the ratio `ISE/ISE_optimum` after
//! 1, 3 and 10 closed-loop runs (the bump test not counted; the best run so far) of
//! * `pretrained` — `emtd3::pretrained::tune` with the embedded policy (or `--policy`);
//! * `best_rule` — the best of every classical rule on the models identified from the same
//!   bump test (picked after running each: an oracle choice, in the rules' favour);
//! * `autotune` — `pid_tune::autotune` from the same bump test, box `[0, 20/K̂] × [0, 10 T̂₆₃] ×
//!   [0, 2 T̂₆₃]` (wide enough for every optimum of the family);
//! * `nelder_mead` — Nelder–Mead in the policy's coordinates from the box's centre, with the
//!   pretrained refinement's simplex;
//! * `emtd3_1000` — EMTD3 from scratch (the preset tuned on the paper's loop, 1000 runs, the same
//!   box) on the first `--emtd3-plants` (default 50) plants.
//!
//! Every experiment's bump is half the actuator's top; with noise (`held_out_noisy`) every
//! measurement carries Gaussian noise of 1 % of the bump test's settled change.
//!
//! **Batch**: the same on `pid_tune::benchmark::batch()` with each plant's own loop and optimum.
//! Writes `pretrained_ratios.{svg,png}` (median and p90 against runs; the distribution over plants
//! after one run) into `--out`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use emtd3::pretrained::{
    Effort, Features, PretrainedOptions, PretrainedPolicy, normalised_optimum, tune as pretrained_tune,
};
use emtd3::{TuneConfig, tune};
use emtd3_lab::plot::{Axes, Series};
use emtd3_lab::stats::Summary;
use emtd3_lab::{LabError, ensure_dir};
use pid_plant::{ClosedLoop, DiscretePlant, GainBox, MeasurementNoise, Plant, Trajectory};
use pid_tune::family::{BumpScales, Family, LoopRule, Member};
use pid_tune::identify::{identify, model_for_rule};
use pid_tune::{
    AutotuneOptions, Experiment, Experiments, NelderMeadOptions, autotune, benchmark, nelder_mead, tuning::Rule,
};
use rand::SeedableRng;
use rayon::prelude::*;
use serde::Serialize;

const RUNS: [usize; 3] = [1, 3, 10];
const HELD_OUT_SEED: u64 = 20_261_213;

#[derive(Serialize, Clone)]
struct PlantRow {
    name: String,
    optimum_ise: f64,
    /// `null` where the method could not run (the error is in `errors`).
    pretrained: Option<[f64; 3]>,
    /// Bump-test features outside the policy's training range (`PretrainedTune::outside_family`).
    outside_family: Option<usize>,
    best_rule: Option<f64>,
    best_rule_name: Option<String>,
    autotune: Option<[f64; 3]>,
    nelder_mead: Option<[f64; 3]>,
    emtd3_1000: Option<f64>,
    /// Wall-clock seconds of the `pretrained::tune` and `autotune` calls (10 runs each,
    /// bump test included; measured while other plants run on the other core).
    seconds: BTreeMap<String, f64>,
    errors: BTreeMap<String, String>,
}

#[derive(Serialize)]
struct Table {
    /// Runs → summary of the ratio.
    pretrained: BTreeMap<String, Summary>,
    autotune: BTreeMap<String, Summary>,
    nelder_mead: BTreeMap<String, Summary>,
    best_rule: Option<Summary>,
    emtd3_1000: Option<Summary>,
    /// Median wall-clock seconds of a 10-run `pretrained::tune` and `autotune`.
    seconds: BTreeMap<String, f64>,
    /// Fraction of plants where the pretrained tuner's first run beats the best rule.
    beats_best_rule_after_1: f64,
    plants: usize,
}

#[derive(Serialize)]
struct Report {
    machine: String,
    policy: String,
    held_out: BTreeMap<String, Summary>,
    /// The same plants with 1 % measurement noise in every experiment (bump test and runs).
    held_out_noisy: BTreeMap<String, Summary>,
    batch: BTreeMap<String, Summary>,
    baselines: BTreeMap<String, Table>,
    held_out_plants: Vec<PlantRow>,
    held_out_noisy_plants: Vec<PlantRow>,
    batch_plants: Vec<PlantRow>,
}

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The ratio, on the noise-free loop, of the gains a tuner answers after each budget of `RUNS`:
/// the best *measured* of its first `n` runs (with noise, the measurement can mislead it).
fn at_runs(experiments: &[Experiment], clean: &ClosedLoop, optimum: f64) -> [f64; 3] {
    let (mut lp, mut traj) = (clean.clone(), Trajectory::with_capacity(clean.horizon()));
    RUNS.map(|n| {
        let pick = experiments.iter().take(n).min_by(|a, b| a.ise.total_cmp(&b.ise));
        pick.map_or(f64::INFINITY, |e| lp.ise_or_inf(e.gains, &mut traj) / optimum)
    })
}

/// Where the methods run.
struct Setting<'a> {
    /// The loop the ratios are measured on.
    clean: &'a ClosedLoop,
    /// Its optimum ISE.
    optimum: f64,
    /// The bump test's input step.
    bump: f64,
    /// Measurement noise (standard deviation) in every experiment, or none.
    sigma: f64,
    /// The box of autotune and EMTD3.
    gain_box: GainBox,
    run_emtd3: bool,
    seed: u64,
}

/// Every method on one loop.
fn evaluate(name: String, s: &Setting<'_>, policy: &PretrainedPolicy) -> Result<PlantRow, LabError> {
    let mut row = PlantRow {
        name,
        optimum_ise: s.optimum,
        pretrained: None,
        outside_family: None,
        best_rule: None,
        best_rule_name: None,
        autotune: None,
        nelder_mead: None,
        emtd3_1000: None,
        seconds: BTreeMap::new(),
        errors: BTreeMap::new(),
    };
    let budget = *RUNS.last().unwrap_or(&10);
    // Each method gets its own sensor (its own noise draws); σ = 0 is the noise-free loop.
    let sensor = |k: u64| -> Result<ClosedLoop<MeasurementNoise<DiscretePlant>>, LabError> {
        let plant = MeasurementNoise::new(s.clean.plant().clone(), s.sigma, s.seed.wrapping_mul(16) + k)?;
        Ok(ClosedLoop::new(
            plant,
            s.clean.actuator(),
            s.clean.options(),
            s.clean.setpoint().clone(),
            s.clean.horizon(),
        )?)
    };
    let opts = PretrainedOptions::new(s.bump, budget);
    let (mut lp, clock) = (sensor(1)?, Instant::now());
    let result = pretrained_tune(&mut lp, policy, &opts);
    row.seconds.insert("pretrained".into(), clock.elapsed().as_secs_f64());
    match result {
        Ok(r) => {
            row.pretrained = Some(at_runs(&r.experiments, s.clean, s.optimum));
            row.outside_family = Some(r.outside_family.len());
        }
        Err(e) => {
            row.errors.insert("pretrained".into(), err(e));
        }
    }
    // The classical rules on the models identified from a bump test.
    let test = sensor(2)?.bump_test(s.bump, 0, s.clean.horizon())?;
    let mut traj = Trajectory::with_capacity(s.clean.horizon());
    let mut clean = s.clean.clone();
    match identify(&test) {
        Ok(fits) => {
            for rule in Rule::ALL {
                if let Ok(g) = model_for_rule(&fits, rule, clean.dt()).and_then(|m| rule.gains(&m)) {
                    let ratio = clean.ise_or_inf(g, &mut traj) / s.optimum;
                    if row.best_rule.is_none_or(|b| ratio < b) {
                        row.best_rule = Some(ratio);
                        row.best_rule_name = Some(rule.name().to_string());
                    }
                }
            }
        }
        Err(e) => {
            row.errors.insert("best_rule".into(), err(e));
        }
    }
    let scales = match BumpScales::of(&test) {
        Ok(sc) => sc,
        Err(e) => {
            row.errors.insert("scales".into(), err(e));
            return Ok(row);
        }
    };
    let features = policy.env().features;
    let b = s.gain_box;
    let mut at = AutotuneOptions::new(s.bump, budget);
    at.model_grid_points = 20_000;
    let (mut lp, clock) = (sensor(3)?, Instant::now());
    let result = autotune(&mut lp, &b, &at);
    row.seconds.insert("autotune".into(), clock.elapsed().as_secs_f64());
    match result {
        Ok(a) => row.autotune = Some(at_runs(&a.experiments, s.clean, s.optimum)),
        Err(e) => {
            row.errors.insert("autotune".into(), err(e));
        }
    }
    match nelder_mead_from_centre(&mut sensor(4)?, &features, &scales, budget, opts.simplex) {
        Ok(e) => row.nelder_mead = Some(at_runs(&e, s.clean, s.optimum)),
        Err(e) => {
            row.errors.insert("nelder_mead".into(), e);
        }
    }
    if s.run_emtd3 {
        match tune(s.clean, &b, &TuneConfig::tuned_for_paper_loop(), s.seed) {
            Ok(t) => row.emtd3_1000 = Some(t.ise / s.optimum),
            Err(e) => {
                row.errors.insert("emtd3_1000".into(), err(e));
            }
        }
    }
    Ok(row)
}

/// Nelder–Mead in the policy's coordinates from the centre of its box, `budget` runs.
fn nelder_mead_from_centre<P: Plant>(
    lp: &mut ClosedLoop<P>,
    f: &Features,
    s: &BumpScales,
    budget: usize,
    step: [f64; 3],
) -> Result<Vec<Experiment>, String> {
    let space = f.action_space().map_err(err)?;
    let (lo, hi) = (space.low(), space.high());
    let centre: Vec<f64> = (0..3).map(|i| 0.5 * (lo[i] + hi[i])).collect();
    let (mut traj, mut runs) = (Trajectory::with_capacity(lp.horizon()), Vec::new());
    let nm = NelderMeadOptions { max_evaluations: budget, f_tol: -1.0, x_tol: -1.0 };
    nelder_mead(
        |x| {
            if runs.len() >= budget {
                return f64::INFINITY;
            }
            match f.gains(s, [x[0], x[1], x[2]]) {
                Ok(gains) => {
                    let ise = lp.ise_or_inf(gains, &mut traj);
                    runs.push(Experiment { gains, ise });
                    ise
                }
                Err(_) => f64::INFINITY,
            }
        },
        &centre,
        &step,
        lo,
        hi,
        nm,
    )
    .map_err(err)?;
    Ok(runs)
}

fn summaries(rows: &[PlantRow], pick: impl Fn(&PlantRow) -> Option<[f64; 3]>) -> BTreeMap<String, Summary> {
    let mut out = BTreeMap::new();
    for (k, n) in RUNS.iter().enumerate() {
        let v: Vec<f64> = rows.iter().filter_map(|r| pick(r).map(|x| x[k])).collect();
        if let Some(s) = Summary::of(&v) {
            out.insert(n.to_string(), s);
        }
    }
    out
}

fn table(rows: &[PlantRow]) -> Table {
    let best: Vec<f64> = rows.iter().filter_map(|r| r.best_rule).collect();
    let emtd3: Vec<f64> = rows.iter().filter_map(|r| r.emtd3_1000).collect();
    // Only plants where both ran.
    let both: Vec<(f64, f64)> = rows.iter().filter_map(|r| Some((r.pretrained?[0], r.best_rule?))).collect();
    Table {
        pretrained: summaries(rows, |r| r.pretrained),
        autotune: summaries(rows, |r| r.autotune),
        nelder_mead: summaries(rows, |r| r.nelder_mead),
        best_rule: Summary::of(&best),
        emtd3_1000: Summary::of(&emtd3),
        seconds: ["pretrained", "autotune"]
            .iter()
            .filter_map(|m| {
                let v: Vec<f64> = rows.iter().filter_map(|r| r.seconds.get(*m).copied()).collect();
                Some((m.to_string(), emtd3_lab::stats::quantile(&v, 0.5)?))
            })
            .collect(),
        beats_best_rule_after_1: both.iter().filter(|(p, b)| p < b).count() as f64 / both.len().max(1) as f64,
        plants: rows.len(),
    }
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut json, mut plants, mut emtd3_plants, mut stream) = (false, 200usize, 50usize, HELD_OUT_SEED);
    let (mut policy_path, mut out): (Option<PathBuf>, PathBuf) = (None, PathBuf::from("target/pretrained"));
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("json") => json = true,
            Long("plants") => plants = parser.value()?.parse()?,
            Long("seed") => stream = parser.value()?.parse()?,
            Long("emtd3-plants") => emtd3_plants = parser.value()?.parse()?,
            Long("policy") => policy_path = Some(parser.value()?.into()),
            Long("out") => out = parser.value()?.into(),
            Long("help") | Short('h') => {
                emtd3_lab::out!(
                    "usage: pretrained_eval [--json] [--plants N] [--seed S] [--emtd3-plants N] [--policy FILE] [--out DIR]"
                );
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let tune_err = |e: emtd3::Emtd3Error| LabError::Tune(Box::new(e));
    let policy = match &policy_path {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).map_err(|source| LabError::Io { path: p.display().to_string(), source })?;
            PretrainedPolicy::from_json(&text).map_err(tune_err)?
        }
        None => PretrainedPolicy::embedded().map_err(tune_err)?,
    };
    let family = Family::sopdt();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(stream);
    let members: Vec<Member> = (0..plants).map(|_| family.sample(&mut rng)).collect::<Result<_, _>>()?;
    let bar = emtd3_lab::report::progress((2 * plants + benchmark::batch()?.len()) as u64, "evaluating");
    // Every held-out plant noise-free, then with 1 % measurement noise in every experiment.
    let held_out_rows = |sigma_fraction: f64, emtd3_plants: usize| -> Result<Vec<PlantRow>, LabError> {
        members
            .par_iter()
            .enumerate()
            .map(|(k, m)| -> Result<PlantRow, LabError> {
                let test = m.bump_test()?;
                let scales = BumpScales::of(&test)?;
                let mut lp = LoopRule::default().closed_loop(m, &test)?;
                let opt =
                    normalised_optimum(&mut lp, &scales, &policy.env().features, Effort::OPTIMUM).map_err(tune_err)?;
                let name = format!(
                    "K={:.3} tau1={:.3} tau2={:.3} theta={:.3} h={:.2}",
                    m.gain, m.tau1, m.tau2, m.theta, m.headroom
                );
                // A bump of half the actuator's top; noise a fraction of the change it makes.
                let bump = 0.5 * lp.actuator().max();
                let gain_box = GainBox::new([0.0; 3], [20.0 / scales.gain, 10.0 * scales.t63, 2.0 * scales.t63])?;
                let setting = Setting {
                    clean: &lp,
                    optimum: opt.ise,
                    bump,
                    sigma: sigma_fraction * m.gain * bump,
                    gain_box,
                    run_emtd3: k < emtd3_plants,
                    seed: k as u64,
                };
                let row = evaluate(name, &setting, &policy)?;
                bar.inc(1);
                Ok(row)
            })
            .collect()
    };
    let held_out = held_out_rows(0.0, emtd3_plants)?;
    let held_out_noisy = held_out_rows(0.01, 0)?;
    let batch: Vec<PlantRow> = benchmark::batch()?
        .par_iter()
        .enumerate()
        .map(|(k, p)| -> Result<PlantRow, LabError> {
            let (lp, b) = p.setup()?;
            let opt = p.optimum()?;
            // A bump of half the actuator's top, from rest; the batch's own box for the baselines.
            let setting = Setting {
                clean: &lp,
                optimum: opt.ise,
                bump: 0.5 * lp.actuator().max(),
                sigma: 0.0,
                gain_box: b,
                run_emtd3: true,
                seed: k as u64,
            };
            let row = evaluate(p.name.clone(), &setting, &policy)?;
            bar.inc(1);
            Ok(row)
        })
        .collect::<Result<_, _>>()?;
    bar.finish_and_clear();
    figure(&held_out, &held_out_noisy, &out)?;
    let report = Report {
        machine: emtd3_lab::machine(),
        policy: format!(
            "{} · seed {} · {} interactions · {} environments",
            policy.training().algorithm,
            policy.training().seed,
            policy.training().interactions,
            policy.training().envs
        ),
        held_out: summaries(&held_out, |r| r.pretrained),
        held_out_noisy: summaries(&held_out_noisy, |r| r.pretrained),
        batch: summaries(&batch, |r| r.pretrained),
        baselines: BTreeMap::from([
            ("held_out".to_string(), table(&held_out)),
            ("held_out_noisy".to_string(), table(&held_out_noisy)),
            ("batch".to_string(), table(&batch)),
        ]),
        held_out_plants: held_out,
        held_out_noisy_plants: held_out_noisy,
        batch_plants: batch,
    };
    if json {
        emtd3_lab::out!("{}", serde_json::to_string_pretty(&report).unwrap_or_default());
        return Ok(());
    }
    emtd3_lab::out!("policy: {} · machine: {}", report.policy, report.machine);
    for (set, t) in &report.baselines {
        emtd3_lab::out!("\n{set} ({} plants): ratio ISE/ISE_optimum, median / p90 / max", t.plants);
        let line = |name: &str, m: &BTreeMap<String, Summary>| {
            let cells: Vec<String> = RUNS
                .iter()
                .map(|n| {
                    m.get(&n.to_string()).map_or("-".into(), |s| format!("{:.3}/{:.3}/{:.2}", s.median, s.p90, s.max))
                })
                .collect();
            emtd3_lab::out!("  {name:<12} after 1: {:<22} after 3: {:<22} after 10: {}", cells[0], cells[1], cells[2]);
        };
        line("pretrained", &t.pretrained);
        line("autotune", &t.autotune);
        line("nelder_mead", &t.nelder_mead);
        if let Some(s) = t.best_rule {
            emtd3_lab::out!("  {:<12} {:.3}/{:.3}/{:.2}", "best rule", s.median, s.p90, s.max);
        }
        if let Some(s) = t.emtd3_1000 {
            emtd3_lab::out!("  {:<12} {:.3}/{:.3}/{:.2} (after 1000 runs)", "emtd3", s.median, s.p90, s.max);
        }
        emtd3_lab::out!(
            "  pretrained's first run beats the best rule on {:.0} % of plants",
            100.0 * t.beats_best_rule_after_1
        );
    }
    Ok(())
}

fn figure(clean: &[PlantRow], noisy: &[PlantRow], out: &std::path::Path) -> Result<(), LabError> {
    ensure_dir(out)?;
    // Left: the excess ratio against runs (log scale; below 10⁻⁴ drawn at 10⁻⁴).
    let excess = |v: f64| (v - 1.0).max(1e-4);
    let mut series = Vec::new();
    type Pick = fn(&PlantRow) -> Option<[f64; 3]>;
    let methods: [(&str, Pick, &[PlantRow], usize); 4] = [
        ("pretrained", |r| r.pretrained, clean, 0),
        ("pretrained, 1 % noise", |r| r.pretrained, noisy, 1),
        ("autotune", |r| r.autotune, clean, 2),
        ("autotune, 1 % noise", |r| r.autotune, noisy, 3),
    ];
    for (name, pick, rows, c) in methods {
        let s = summaries(rows, pick);
        let pts = |f: fn(&Summary) -> f64| -> Vec<(f64, f64)> {
            RUNS.iter().filter_map(|n| s.get(&n.to_string()).map(|v| (*n as f64, excess(f(v))))).collect()
        };
        series.push(Series::line(format!("{name}: median"), pts(|v| v.median), c));
        series.push(Series::dots(format!("{name}: p90"), pts(|v| v.p90), c));
    }
    let rule: Vec<f64> = clean.iter().filter_map(|r| r.best_rule).collect();
    if let Some(s) = Summary::of(&rule) {
        series.push(Series::line("best rule: median", vec![(1.0, excess(s.median)), (10.0, excess(s.median))], 4));
    }
    let mut runs = Axes::new("held-out plants", "closed-loop runs after the bump test", "ISE / ISE optimum − 1");
    runs.log_y = true;
    // Right: the distribution over plants after one run (each method's ratios sorted).
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len().max(1) as f64;
        v.iter().enumerate().map(|(k, x)| ((k + 1) as f64 / n, excess(*x))).collect::<Vec<_>>()
    };
    let first: Vec<f64> = clean.iter().filter_map(|r| r.pretrained.map(|x| x[0])).collect();
    let dist = vec![
        Series::line("pretrained, first run", sorted(first), 0),
        Series::line("best classical rule", sorted(rule), 4),
    ];
    let mut cdf = Axes::new("after one run, plants sorted", "fraction of plants", "ISE / ISE optimum − 1");
    cdf.log_y = true;
    emtd3_lab::plot::panel(&out.join("pretrained_ratios"), &[(runs, series), (cdf, dist)])
}
