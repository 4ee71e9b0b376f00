//! The benchmark batch under a robustness spec: the constrained optimum at `Ms ≤ 1.4`, `1.6`
//! and `2.0`, and every classical rule's margins and ratio to it.
//!
//! ```text
//! cargo run --release --example benchmark_robust -- [--json] [--markdown] [--out docs/figures]
//! ```
//!
//! For each plant of `pid_tune::benchmark::batch()`, with its loop and box from the documented
//! rule (`BenchmarkPlant::setup`): the objective is setpoint IAE plus load IAE (a load step of
//! `u₁`, the steady input for `y = 1`, a tenth of the actuator's upper limit), the command
//! line's default; for each bound the constrained optimum (`find_constrained_optimum`, 40 000
//! grid points and its polish) with its margins, its active constraints and whether it lies on
//! the box's edge; and for each rule (from the true plant, and SIMC with `τc` tuned to the bound)
//! its `Ms` and its ratio `objective / objective_optimum`, a rule whose `Ms` breaks the bound
//! marked. Writes `tradeoff_batch.{svg,png}`, the trade-off curves of four plants (each bound's
//! search seeded with SIMC tuned to it), into `--out`.

use std::path::PathBuf;

use emtd3_lab::LabError;
use emtd3_lab::plot::{Axes, Series, line_chart};
use pid_plant::{ClosedLoop, Gains, Margins};
use pid_tune::tuning::Rule;
use pid_tune::{
    ConstrainedSearch, Objective, Spec, benchmark, find_constrained_optimum, find_constrained_optimum_from, simc_for_ms,
};
use rayon::prelude::*;
use serde::Serialize;

/// The `Ms` bounds of the tables.
const BOUNDS: [f64; 3] = [1.4, 1.6, 2.0];

#[derive(Serialize)]
struct RuleRow {
    name: String,
    kp: f64,
    ti: f64,
    td: f64,
    ms: f64,
    gm: Option<f64>,
    pm: Option<f64>,
    /// Its objective over the constrained optimum's.
    ratio: f64,
    meets_spec: bool,
}

#[derive(Serialize)]
struct AtBound {
    ms_bound: f64,
    kp: f64,
    ti: f64,
    td: f64,
    value: f64,
    margins: Margins,
    active: Vec<&'static str>,
    on_edge: Vec<&'static str>,
    rules: Vec<RuleRow>,
}

#[derive(Serialize)]
struct Row {
    name: String,
    formula: String,
    load: f64,
    bounds: Vec<AtBound>,
}

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut json, mut markdown, mut out) = (false, false, PathBuf::from("target/benchmark"));
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("json") => json = true,
            Long("markdown") => markdown = true,
            Long("out") => out = parser.value()?.into(),
            Long("help") | Short('h') => {
                emtd3_lab::out!("usage: benchmark_robust [--json] [--markdown] [--out DIR]");
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let batch = benchmark::batch()?;
    // The plants one after another, each search on the whole pool.
    let rows = batch.iter().map(plant_row).collect::<Result<Vec<_>, _>>()?;
    figure(&batch, &out)?;
    if json {
        emtd3_lab::out!("{}", serde_json::to_string_pretty(&rows).unwrap_or_default());
    } else if markdown {
        print_markdown(&rows);
    } else {
        for r in &rows {
            for b in &r.bounds {
                let best = best_rule(b).map_or("none".into(), |x| format!("{} {:.3}", x.name, x.ratio));
                emtd3_lab::out!(
                    "{:<10} Ms <= {:.1}  {:>9.4}  Ms {:.3}  edge {:<10}  best rule meeting it: {best}",
                    r.name,
                    b.ms_bound,
                    b.value,
                    b.margins.ms,
                    b.on_edge.join(",")
                );
            }
        }
    }
    Ok(())
}

fn objective_of(lp: &ClosedLoop) -> (Objective, f64) {
    // The loop's actuator is ±10 u₁.
    let load = lp.actuator().max() / 10.0;
    (Objective::Both { load }, load)
}

fn plant_row(p: &benchmark::BenchmarkPlant) -> Result<Row, LabError> {
    let (lp, b) = p.setup()?;
    let (objective, load) = objective_of(&lp);
    let mut evaluator = objective.evaluator(&lp)?;
    let fr = lp.frequency_response(pid_plant::DEFAULT_FREQUENCY_POINTS)?;
    // A sampled loop has at least half an interval of delay: the rules' model gets it.
    let model = if p.plant.dead_time() >= lp.dt() / 2.0 {
        p.plant.clone()
    } else {
        p.plant.clone().with_dead_time(lp.dt() / 2.0)?
    };
    let rule_gains: Vec<(String, Gains)> =
        Rule::ALL.iter().filter_map(|r| r.gains(&model).ok().map(|g| (r.name().to_string(), g))).collect();
    let mut bounds = Vec::new();
    for ms in BOUNDS {
        let spec = Spec::none().with_ms(ms)?;
        let opt = find_constrained_optimum(&lp, &b, &ConstrainedSearch::new(objective, spec))?;
        let mut gains = rule_gains.clone();
        if let Ok(s) = simc_for_ms(&lp, &model, ms) {
            gains.push(("simc_ms".into(), s.gains));
        }
        let rules = gains
            .into_iter()
            .map(|(name, g)| {
                let m = fr.margins(g, &lp.options());
                RuleRow {
                    name,
                    kp: g.kp(),
                    ti: g.ti(),
                    td: g.td(),
                    ms: m.ms,
                    gm: m.gm,
                    pm: m.pm,
                    ratio: evaluator.value(g) / opt.value,
                    meets_spec: spec.satisfied_by(&m),
                }
            })
            .collect();
        bounds.push(AtBound {
            ms_bound: ms,
            kp: opt.gains.kp(),
            ti: opt.gains.ti(),
            td: opt.gains.td(),
            value: opt.value,
            margins: opt.margins,
            active: opt.active,
            on_edge: opt.on_edge,
            rules,
        });
    }
    Ok(Row { name: p.name.clone(), formula: p.formula.clone(), load, bounds })
}

/// The rule with the lowest ratio among those that meet the spec.
fn best_rule(b: &AtBound) -> Option<&RuleRow> {
    b.rules.iter().filter(|r| r.meets_spec).min_by(|x, y| x.ratio.total_cmp(&y.ratio))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("∞".into(), |v| format!("{v:.digits$}"))
}

fn print_markdown(rows: &[Row]) {
    for (k, &ms) in BOUNDS.iter().enumerate() {
        emtd3_lab::out!("### Ms ≤ {ms}\n");
        emtd3_lab::out!(
            "| plant | optimum Kp, τI, τD | objective | Ms / GM / PM | on the box's edge | best rule meeting the spec | SIMC at this Ms | rules breaking it (their Ms) |"
        );
        emtd3_lab::out!("|---|---|---|---|---|---|---|---|");
        for r in rows {
            let b = &r.bounds[k];
            let m = &b.margins;
            let best = best_rule(b).map_or("none".into(), |x| format!("{:.3} ({})", x.ratio, x.name));
            let simc = b.rules.iter().find(|x| x.name == "simc_ms").map_or("—".into(), |x| format!("{:.3}", x.ratio));
            let breaking: Vec<String> =
                b.rules.iter().filter(|x| !x.meets_spec).map(|x| format!("{} {:.2}", x.name, x.ms)).collect();
            emtd3_lab::out!(
                "| `{}` | {:.3}, {:.3}, {:.3} | {:.4} | {:.3} / {} / {}° | {} | {best} | {simc} | {} |",
                r.formula,
                b.kp,
                b.ti,
                b.td,
                b.value,
                m.ms,
                opt(m.gm, 2),
                opt(m.pm, 1),
                if b.on_edge.is_empty() { "—".into() } else { b.on_edge.join(", ") },
                if breaking.is_empty() { "—".into() } else { breaking.join(", ") }
            );
        }
        emtd3_lab::out!("");
    }
}

/// The trade-off curves of four plants, each relative to its own value at `Ms ≤ 2.0`, each bound's
/// optimum seeded with SIMC tuned to it.
fn figure(batch: &[benchmark::BenchmarkPlant], out: &std::path::Path) -> Result<(), LabError> {
    let ms: Vec<f64> = (0..=12).map(|k| 1.2 + 0.1 * k as f64).collect();
    let picks = ["p1_t1", "p2_t10", "p3_n4", "p5_a1"];
    let chosen: Vec<&benchmark::BenchmarkPlant> = batch.iter().filter(|p| picks.contains(&p.name.as_str())).collect();
    let curves = chosen
        .par_iter()
        .map(|p| -> Result<(String, Vec<(f64, f64)>), LabError> {
            let (lp, b) = p.setup()?;
            let (objective, _) = objective_of(&lp);
            let model = if p.plant.dead_time() >= lp.dt() / 2.0 {
                p.plant.clone()
            } else {
                p.plant.clone().with_dead_time(lp.dt() / 2.0)?
            };
            // Each bound's optimum seeded with SIMC tuned to it: at Ms ≤ 1.2 the feasible
            // region of some plants is thinner than the grid.
            let mut curve = Vec::new();
            for &bound in &ms {
                let search = ConstrainedSearch::new(objective, Spec::none().with_ms(bound)?);
                let seeds: Vec<Gains> = simc_for_ms(&lp, &model, bound).map(|s| vec![s.gains]).unwrap_or_default();
                match find_constrained_optimum_from(&lp, &b, &search, &seeds) {
                    Ok(o) => curve.push((bound, o.value)),
                    Err(pid_tune::TuneError::SpecInfeasible { .. }) => {}
                    Err(e) => return Err(e.into()),
                }
            }
            let reference = curve.iter().find(|c| (c.0 - 2.0).abs() < 1e-9).map_or(1.0, |c| c.1);
            let points = curve.iter().map(|&(m, v)| (m, v / reference)).collect();
            Ok((p.formula.clone(), points))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let series: Vec<Series> =
        curves.into_iter().enumerate().map(|(k, (name, pts))| Series::line(name, pts, k)).collect();
    let axes = Axes::new(
        "robustness against performance: the constrained optimum (setpoint + load IAE)",
        "Ms bound",
        "objective / objective at Ms ≤ 2",
    );
    line_chart(&out.join("tradeoff_batch"), &axes, &series)
}
