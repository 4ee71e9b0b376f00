//! Every tuner on the standard benchmark batch (Åström & Hägglund, IFAC PID'00).
//!
//! ```text
//! cargo run --release --example benchmark -- [--json] [--out docs/figures]
//! ```
//!
//! For each plant of `pid_tune::benchmark::batch()`, with its loop from the documented rule:
//! the ISE optimum of the box (a grid of 250 000 points and a Nelder–Mead polish), and the ratio
//! ISE / ISE_optimum of every classical rule (from the true plant), of `autotune` and of
//! Nelder–Mead from the box centre after 5, 10 and 20 closed-loop runs (autotune's bump test is
//! not counted), of `autotune` started from a relay test instead (`"autotune_relay"`; the relay
//! test is not counted either), and of EMTD3 (the preset tuned on the paper's loop, 1000 runs). Identification
//! is checked separately: the rules from a model identified on a bump test with 1 % measurement
//! noise (Gaussian, σ = 1 % of the output's change five residence times after the step), against
//! the same rules from the true plant (`"identified_rules"`: ISE ratio of the two) and from the
//! models fitted to the same bump test without noise (`"identified_rules_vs_noise_free_fit"`).
//! The relay test (`"relay"`, the loop's default `RelayOptions::for_loop`) is checked against the
//! plant's exact ultimate point: the describing function's and the refined `Ku`, `Tu`; the rules from
//! the exact ultimate point are among `"rules"` (`zn_ultimate`, `tyreus_luyben`,
//! `amigo_ultimate`). `"autotune_noisy"` and `"autotune_relay_noisy"`: `autotune` with every
//! experiment (the bump or relay test and each closed-loop run) measured with the same 1 %
//! noise, a new draw every sample (the relay with a hysteresis of 4 σ); the ratio is the
//! answer's ISE on the noise-free loop.
//! Writes `benchmark_ratios.{svg,png}` (median and worst ratio against runs) into `--out`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use emtd3::{TuneConfig, tune};
use emtd3_lab::plot::{Axes, Series, line_chart};
use emtd3_lab::stats::quantile;
use emtd3_lab::{LabError, ensure_dir};
use pid_plant::{ClosedLoop, Gains, MeasurementNoise, Plant, Trajectory};
use pid_tune::identify::{StepResponse, identify, model_for_rule};
use pid_tune::relay::{RelayOptions, UltimatePoint, UltimateRule, relay_test};
use pid_tune::{AutotuneOptions, autotune, benchmark, best_of, search_loop, tuning::Rule};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::Serialize;

const BUDGETS: [usize; 3] = [5, 10, 20];

#[derive(Serialize)]
struct Optimum {
    kp: f64,
    ti: f64,
    td: f64,
    ise: f64,
}

#[derive(Serialize)]
struct Row {
    name: String,
    formula: String,
    optimum: Optimum,
    rules: BTreeMap<String, Option<f64>>,
    autotune: BTreeMap<String, f64>,
    autotune_relay: BTreeMap<String, f64>,
    relay: Option<RelayRow>,
    nelder_mead: BTreeMap<String, f64>,
    emtd3: f64,
    identified_model: String,
    identified_rules: BTreeMap<String, Option<f64>>,
    /// Each rule's ISE from the noisy bump test's models over its ISE from the models `identify`
    /// fits to the same bump test without noise: what the noise costs the identification.
    identified_rules_vs_noise_free_fit: BTreeMap<String, Option<f64>>,
    /// `autotune` with every experiment measured with the 1 % noise, its answer's ratio on the
    /// noise-free loop, from a bump test …
    autotune_noisy: BTreeMap<String, f64>,
    /// … and from a relay test with a hysteresis of four noise standard deviations.
    autotune_relay_noisy: BTreeMap<String, f64>,
}

#[derive(Serialize)]
struct Point {
    ku: f64,
    tu: f64,
}

impl From<UltimatePoint> for Point {
    fn from(p: UltimatePoint) -> Self {
        Point { ku: p.ku(), tu: p.tu() }
    }
}

/// The relay test against the exact ultimate point (`null` for a plant without one).
#[derive(Serialize)]
struct RelayRow {
    exact: Point,
    describing_function: Point,
    refined: Point,
    model: String,
    samples: usize,
}

#[derive(Serialize)]
struct Report {
    plants: Vec<Row>,
}

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut json, mut out) = (false, PathBuf::from("target/benchmark"));
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("json") => json = true,
            Long("out") => out = parser.value()?.into(),
            Long("help") | Short('h') => {
                emtd3_lab::out!("usage: benchmark [--json] [--out DIR]");
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let batch = benchmark::batch()?;
    let rows = batch.par_iter().enumerate().map(|(k, p)| plant_row(k as u64, p)).collect::<Result<Vec<_>, _>>()?;
    figure(&rows, &out)?;
    if json {
        let text = serde_json::to_string_pretty(&Report { plants: rows }).unwrap_or_default();
        emtd3_lab::out!("{text}");
        return Ok(());
    }
    emtd3_lab::out!(
        "{:<10} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>14}",
        "plant",
        "best rule",
        "at 5",
        "at 10",
        "at 20",
        "rel 5",
        "rel 10",
        "rel 20",
        "NM 5",
        "NM 10",
        "NM 20",
        "EMTD3",
        "ident",
        "relay Ku/Tu err"
    );
    for r in &rows {
        let best_rule = r.rules.values().flatten().copied().fold(f64::INFINITY, f64::min);
        let worst_ident = r.identified_rules.values().flatten().copied().fold(0.0, f64::max);
        let a = |m: &BTreeMap<String, f64>, b: usize| m[&b.to_string()];
        emtd3_lab::out!(
            "{:<10} {:>8.3} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>8.4} {:>14}",
            r.name,
            best_rule,
            a(&r.autotune, 5),
            a(&r.autotune, 10),
            a(&r.autotune, 20),
            a(&r.autotune_relay, 5),
            a(&r.autotune_relay, 10),
            a(&r.autotune_relay, 20),
            a(&r.nelder_mead, 5),
            a(&r.nelder_mead, 10),
            a(&r.nelder_mead, 20),
            r.emtd3,
            worst_ident,
            r.relay.as_ref().map_or("-".to_string(), |x| format!(
                "{:+.3}/{:+.3}",
                x.refined.ku / x.exact.ku - 1.0,
                x.refined.tu / x.exact.tu - 1.0
            ))
        );
    }
    for b in BUDGETS {
        let col = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).collect::<Vec<_>>();
        let an = col(&|r: &Row| r.autotune_noisy[&b.to_string()]);
        let rn = col(&|r: &Row| r.autotune_relay_noisy[&b.to_string()]);
        emtd3_lab::out!(
            "{b:>2} runs, 1 % noise: autotune median {:.4}, worst {:.4}; from a relay test median {:.4}, worst {:.4}",
            quantile(&an, 0.5).unwrap_or(f64::NAN),
            quantile(&an, 1.0).unwrap_or(f64::NAN),
            quantile(&rn, 0.5).unwrap_or(f64::NAN),
            quantile(&rn, 1.0).unwrap_or(f64::NAN)
        );
        let at = col(&|r: &Row| r.autotune[&b.to_string()]);
        let ar = col(&|r: &Row| r.autotune_relay[&b.to_string()]);
        let nm = col(&|r: &Row| r.nelder_mead[&b.to_string()]);
        emtd3_lab::out!(
            "{b:>2} runs: autotune median {:.4}, worst {:.4}; from a relay test median {:.4}, worst {:.4}; \
             Nelder–Mead median {:.4}, worst {:.4}",
            quantile(&at, 0.5).unwrap_or(f64::NAN),
            quantile(&at, 1.0).unwrap_or(f64::NAN),
            quantile(&ar, 0.5).unwrap_or(f64::NAN),
            quantile(&ar, 1.0).unwrap_or(f64::NAN),
            quantile(&nm, 0.5).unwrap_or(f64::NAN),
            quantile(&nm, 1.0).unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

fn plant_row(seed: u64, p: &benchmark::BenchmarkPlant) -> Result<Row, LabError> {
    let (mut lp, b) = p.setup()?;
    let opt = p.optimum()?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let ratio = |g: Gains, lp: &mut pid_plant::ClosedLoop, traj: &mut Trajectory| lp.ise_or_inf(g, traj) / opt.ise;
    let mut rules = BTreeMap::new();
    let mut rule_ise = BTreeMap::new();
    for rule in Rule::ALL {
        let r =
            rule.gains(&p.plant).ok().and_then(|g| b.gains(g.to_array()).ok()).map(|g| ratio(g, &mut lp, &mut traj));
        rules.insert(rule.name().to_string(), r);
        rule_ise.insert(rule.name(), r);
    }
    let exact = UltimatePoint::of(&p.plant).ok();
    for rule in UltimateRule::ALL {
        let r = exact
            .and_then(|u| rule.gains(&u).ok())
            .and_then(|g| b.gains(g.to_array()).ok())
            .map(|g| ratio(g, &mut lp, &mut traj));
        rules.insert(rule.name().to_string(), r);
    }
    let relay_options = RelayOptions::for_loop(&lp);
    let relay = match exact {
        Some(exact) => {
            let actuator = lp.actuator();
            let t = relay_test(&mut lp.plant().clone(), actuator, &relay_options)?;
            Some(RelayRow {
                exact: exact.into(),
                describing_function: t.describing_function.into(),
                refined: t.refined.into(),
                model: t.fits[0].model.name().into(),
                samples: t.u.len(),
            })
        }
        None => None,
    };
    let mut autotune_relay = BTreeMap::new();
    for n in BUDGETS {
        let r = autotune(&mut lp.clone(), &b, &AutotuneOptions::relay(relay_options, n))?;
        autotune_relay.insert(n.to_string(), r.best.ise / opt.ise);
    }
    // The bump: a tenth of the actuator's span.
    let bump = 0.1 * (lp.actuator().max() - lp.actuator().min());
    let mut autotuned = BTreeMap::new();
    for n in BUDGETS {
        let r = autotune(&mut lp.clone(), &b, &AutotuneOptions::new(bump, n))?;
        autotuned.insert(n.to_string(), r.best.ise / opt.ise);
    }
    let mut nm = BTreeMap::new();
    let (lo, hi) = (b.low(), b.high());
    let step: [f64; 3] = core::array::from_fn(|i| 0.1 * (hi[i] - lo[i]));
    for n in BUDGETS {
        let best = best_of(&search_loop(&mut lp, &b, b.centre(), step, n)?)?;
        nm.insert(n.to_string(), best.ise / opt.ise);
    }
    let rl = tune(&lp, &b, &TuneConfig::tuned_for_paper_loop(), seed)?;
    // Identification with 1 % measurement noise (of the response's final change).
    let plant = lp.plant_mut();
    plant.reset();
    let mut y = Vec::with_capacity(lp.horizon());
    let horizon = lp.horizon();
    let plant = lp.plant_mut();
    for _ in 0..horizon {
        y.push(plant.output());
        plant.advance(bump);
    }
    // 1 % of the output's change five residence times after the step: the settled change of a
    // self-regulating plant, and a scale that does not grow with the test's length for an
    // integrating one.
    let five = ((5.0 * benchmark::residence_time(&p.plant) / lp.dt()).round() as usize).min(y.len() - 1);
    let scale = 0.01 * y[five].abs();
    let noise = Normal::new(0.0, scale.max(1e-12)).map_err(|_| LabError::TooManyInteractions(0))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + seed);
    let noisy: Vec<f64> = y.iter().map(|v| v + noise.sample(&mut rng)).collect();
    let fits = identify(&StepResponse::new(lp.dt(), bump, noisy)?)?;
    // autotune on the plant measured with the same noise in every experiment (bump or relay test
    // and closed-loop runs): the answer's ISE on the noise-free loop.
    let mut autotune_noisy = BTreeMap::new();
    let mut autotune_relay_noisy = BTreeMap::new();
    for n in BUDGETS {
        let r = autotune(&mut with_noise(&lp, scale, 2000 + seed)?, &b, &AutotuneOptions::new(bump, n))?;
        autotune_noisy.insert(n.to_string(), ratio(r.best.gains, &mut lp, &mut traj));
        // The relay's hysteresis above the noise: four standard deviations.
        let relay = RelayOptions { hysteresis: 4.0 * scale, ..relay_options };
        let r = autotune(&mut with_noise(&lp, scale, 3000 + seed)?, &b, &AutotuneOptions::relay(relay, n))?;
        autotune_relay_noisy.insert(n.to_string(), ratio(r.best.gains, &mut lp, &mut traj));
    }
    let clean_fits = identify(&StepResponse::new(lp.dt(), bump, y.clone())?)?;
    let mut identified_rules = BTreeMap::new();
    let mut identified_rules_vs_noise_free_fit = BTreeMap::new();
    for rule in Rule::ALL {
        let mut from = |fits: &[pid_tune::identify::Fit]| {
            let g = model_for_rule(fits, rule, lp.dt()).and_then(|m| rule.gains(&m));
            g.ok().and_then(|g| b.gains(g.to_array()).ok()).map(|g| ratio(g, &mut lp, &mut traj))
        };
        let (r, clean) = (from(&fits), from(&clean_fits));
        let rel = |t: Option<f64>| match (r, t) {
            (Some(r), Some(t)) => Some(r / t),
            _ => None,
        };
        identified_rules.insert(rule.name().to_string(), rel(rule_ise.get(rule.name()).copied().flatten()));
        identified_rules_vs_noise_free_fit.insert(rule.name().to_string(), rel(clean));
    }
    Ok(Row {
        name: p.name.clone(),
        formula: p.formula.clone(),
        optimum: Optimum { kp: opt.gains.kp(), ti: opt.gains.ti(), td: opt.gains.td(), ise: opt.ise },
        rules,
        autotune: autotuned,
        autotune_relay,
        relay,
        nelder_mead: nm,
        emtd3: rl.ise / opt.ise,
        identified_model: fits[0].model.name().into(),
        identified_rules,
        identified_rules_vs_noise_free_fit,
        autotune_noisy,
        autotune_relay_noisy,
    })
}

/// `lp` measured through [`MeasurementNoise`] of standard deviation `sigma`, seeded.
fn with_noise(
    lp: &ClosedLoop,
    sigma: f64,
    seed: u64,
) -> Result<ClosedLoop<MeasurementNoise<pid_plant::DiscretePlant>>, LabError> {
    let plant = MeasurementNoise::new(lp.plant().clone(), sigma, seed)?;
    Ok(ClosedLoop::new(plant, lp.actuator(), lp.options(), lp.setpoint().clone(), lp.horizon())?)
}

fn figure(rows: &[Row], out: &std::path::Path) -> Result<(), LabError> {
    ensure_dir(out)?;
    let mut series = Vec::new();
    type Pick = fn(&Row, &str) -> f64;
    let picks: [(&str, Pick); 3] = [
        ("autotune", |r, b| r.autotune[b]),
        ("autotune from a relay test", |r, b| r.autotune_relay[b]),
        ("Nelder–Mead from the centre", |r, b| r.nelder_mead[b]),
    ];
    for (k, (label, pick)) in picks.into_iter().enumerate() {
        for (q, name) in [(0.5, "median"), (1.0, "worst")] {
            let points = BUDGETS
                .iter()
                .map(|&b| {
                    let v: Vec<f64> = rows.iter().map(|r| pick(r, &b.to_string())).collect();
                    (b as f64, quantile(&v, q).unwrap_or(f64::NAN))
                })
                .collect();
            series.push(Series::line(format!("{label}, {name}"), points, 2 * k + usize::from(q == 1.0)));
        }
    }
    let mut axes = Axes::new(
        "Benchmark batch: ISE / optimum against closed-loop runs",
        "closed-loop runs",
        "ISE / ISE at the optimum",
    );
    axes.log_y = true;
    line_chart(&out.join("benchmark_ratios"), &axes, &series)
}
