//! The multi-seed comparison: EMTD3, TD3, SAC, random search, Nelder–Mead and the classical
//! rules, on one case.
//!
//! ```text
//! cargo run --release --example reproduce -- --case 1 --seeds 20 --interactions 1000 --out DIR [--preset tuned|paper]
//! cargo run --release --example reproduce -- --case 1 --seeds 20 --shard 0/4 --out DIR     # one share of the seeds
//! cargo run --release --example reproduce -- --merge DIR/partial_*.json --out DIR          # the same summary as one run
//! ```
//!
//! Writes `DIR/summary.json`, per-seed CSVs under `DIR/curves/` and `DIR/explored/`, and the
//! figures (median learning curves with interquartile bands, explored gains, step responses,
//! coverage). Runs are parallel over seeds and bit-identical whatever the thread count.

use std::path::{Path, PathBuf};

use emtd3_lab::plot::{Axes, Series, line_chart};
use emtd3_lab::report::{Explored, coverage, explored_panel, learning_curves, progress, step_responses};
use emtd3_lab::reproduce::{METHODS, Partial, Scored, SweepSummary, merge, run_shard, summary};
use emtd3_lab::stats::quantile;
use emtd3_lab::study::{Preset, optimum};
use emtd3_lab::{Case, LabError, write_csv, write_json};

struct Args {
    case: Case,
    seeds: u64,
    interactions: u64,
    out: PathBuf,
    preset: Preset,
    shard: Option<(u64, u64)>,
    merge: Vec<PathBuf>,
}

fn parse() -> Result<Args, LabError> {
    use lexopt::prelude::*;
    let mut a = Args {
        case: Case::I,
        seeds: 20,
        interactions: 1000,
        out: PathBuf::from("target/reproduce"),
        preset: Preset::Tuned,
        shard: None,
        merge: vec![],
    };
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("case") => a.case = parser.value()?.string()?.parse()?,
            Long("seeds") => a.seeds = parser.value()?.parse()?,
            Long("interactions") => a.interactions = parser.value()?.parse()?,
            Long("out") => a.out = parser.value()?.into(),
            Long("preset") => a.preset = parser.value()?.string()?.parse()?,
            Long("shard") => {
                let v = parser.value()?.string()?;
                let bad = || LabError::BadFlag { flag: "shard", value: v.clone(), expected: "i/n with 0 <= i < n" };
                let (i, n) = v.split_once('/').ok_or_else(bad)?;
                let (i, n) = (i.parse::<u64>().map_err(|_| bad())?, n.parse::<u64>().map_err(|_| bad())?);
                if n == 0 || i >= n {
                    return Err(bad());
                }
                a.shard = Some((i, n));
            }
            Long("merge") => {
                // One or more files after the flag.
                a.merge.extend(parser.values()?.map(PathBuf::from));
            }
            Long("help") | Short('h') => {
                emtd3_lab::out!(
                    "usage: reproduce --case 1|2 [--seeds 20] [--interactions 1000] [--out DIR] [--preset tuned|paper] [--shard i/n] [--merge FILES…]"
                );
                std::process::exit(0);
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    if a.seeds == 0 {
        return Err(LabError::BadFlag { flag: "seeds", value: "0".into(), expected: "at least 1" });
    }
    if a.interactions < emtd3_lab::reproduce::EVAL_EVERY {
        let value = a.interactions.to_string();
        return Err(LabError::BadFlag { flag: "interactions", value, expected: "at least 10" });
    }
    Ok(a)
}

fn main() {
    emtd3_lab::exit_on_error(reproduce());
}

fn reproduce() -> Result<(), LabError> {
    let args = parse()?;
    let all = if !args.merge.is_empty() {
        let parts = args
            .merge
            .iter()
            .map(|p| {
                let text = std::fs::read_to_string(p)
                    .map_err(|source| LabError::Io { path: p.display().to_string(), source })?;
                serde_json::from_str::<Partial>(&text)
                    .map_err(|source| LabError::Json { path: p.display().to_string(), source })
            })
            .collect::<Result<Vec<_>, _>>()?;
        merge(parts)?
    } else {
        let o = optimum(args.case)?;
        let opt = Scored { gains: o.gains, ise: o.ise };
        let (shard, shards) = args.shard.unwrap_or((0, 1));
        let jobs = (0..args.seeds).filter(|s| s % shards == shard).count() * METHODS.len();
        let bar = progress(jobs as u64, "runs");
        let part = run_shard(args.case, args.preset, args.seeds, args.interactions, shard, shards, opt, || bar.inc(1))?;
        bar.finish_and_clear();
        if args.shard.is_some() {
            let path = args.out.join(format!("partial_{shard}_of_{shards}.json"));
            write_json(&path, &part)?;
            emtd3_lab::out!("wrote {} ({} runs); merge the shards with --merge", path.display(), part.records.len());
            return Ok(());
        }
        part
    };
    let s = summary(&all)?;
    write_json(&args.out.join("summary.json"), &s)?;
    outputs(&all, &args.out)?;
    print_table(&s);
    emtd3_lab::out!("summary, CSVs and figures in {}", args.out.display());
    Ok(())
}

fn print_table(s: &SweepSummary) {
    emtd3_lab::out!(
        "Case {}: {} seeds × {} interactions, preset {}; optimum ISE {:.3}",
        s.case,
        s.seeds,
        s.interactions,
        s.preset,
        s.optimum.ise
    );
    emtd3_lab::out!(
        "{:<14} {:>9} {:>9} {:>9} {:>10} {:>8} {:>9} {:>9}",
        "method",
        "median",
        "p90",
        "max",
        "to 5% med",
        "never",
        "coverage",
        "s/run"
    );
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.4}"));
    for m in METHODS {
        let Some(a) = s.algorithms.get(m) else { continue };
        let r = &a.final_ise_ratio;
        emtd3_lab::out!(
            "{m:<14} {:>9} {:>9} {:>9} {:>10} {:>8} {:>9} {:>9}",
            f(r.median),
            f(r.p90),
            f(r.max),
            a.interactions_to_5pct.spread.median.map_or("-".into(), |x| format!("{x:.0}")),
            a.interactions_to_5pct.never,
            f(a.coverage.median),
            f(a.seconds_per_run.median)
        );
    }
    for (name, r) in &s.classical_rules {
        emtd3_lab::out!("{name:<14} {:>9}   ({:.3})", f(Some(r.ise_ratio)), r.gains);
    }
}

fn outputs(all: &Partial, out: &Path) -> Result<(), LabError> {
    let case: Case = all.case.to_string().parse()?;
    let opt = all.optimum;
    for r in &all.records {
        write_csv(
            &out.join("curves").join(format!("{}_seed{}.csv", r.method, r.seed)),
            &["interactions", "ise", "ratio"],
            r.curve.iter().map(|&(i, ise)| vec![i as f64, ise, ise / opt.ise]),
        )?;
        write_csv(
            &out.join("explored").join(format!("{}_seed{}.csv", r.method, r.seed)),
            &["interaction", "kp", "ti", "td"],
            r.explored.iter().enumerate().map(|(t, g)| vec![t as f64, g.kp(), g.ti(), g.td()]),
        )?;
    }
    // Median learning curves with interquartile bands, and median coverage over time.
    let mut curves = Vec::new();
    let mut cov = Vec::new();
    for (k, m) in METHODS.iter().enumerate() {
        let recs: Vec<_> = all.records.iter().filter(|r| r.method == *m).collect();
        let Some(first) = recs.first() else { continue };
        let points: Vec<u64> = first.curve.iter().map(|p| p.0).collect();
        let (mut med, mut band, mut cmed) = (Vec::new(), Vec::new(), Vec::new());
        for (j, &i) in points.iter().enumerate() {
            let v: Vec<f64> = recs.iter().filter_map(|r| r.curve.get(j)).map(|p| p.1 / opt.ise).collect();
            let (q1, q2, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
            if let (Some(q1), Some(q2), Some(q3)) = (q1, q2, q3) {
                med.push((i as f64, q2));
                band.push((i as f64, q1, q3));
            }
            let c: Vec<f64> = recs
                .iter()
                .map(|r| coverage(&r.explored[..(i as usize).min(r.explored.len())], &case.gain_box()))
                .collect();
            cmed.push((i as f64, quantile(&c, 0.5).unwrap_or(0.0)));
        }
        let mut s = Series::line(*m, med, k);
        s.band = Some(band);
        curves.push(s);
        cov.push(Series::line(*m, cmed, k));
    }
    learning_curves(
        &out.join("learning_curves"),
        &format!("{case}: median over {} seeds (band: interquartile range)", all.seeds),
        curves,
    )?;
    line_chart(
        &out.join("coverage"),
        &Axes::new(
            &format!("{case}: explored cells of a 10×10×10 grid (median)"),
            "interactions",
            "fraction of cells visited",
        ),
        &cov,
    )?;
    let seed0 = |m: &str| all.records.iter().find(|r| r.method == m && r.seed == 0);
    if let (Some(e), Some(t)) = (seed0("emtd3"), seed0("td3")) {
        explored_panel(
            &out.join("explored_seed0"),
            &format!("{case}, seed 0"),
            &case.gain_box(),
            &[
                Explored { label: "TD3", gains: &t.explored, colour: 1 },
                Explored { label: "EMTD3", gains: &e.explored, colour: 0 },
            ],
            opt.gains,
        )?;
    }
    let mut tunings = vec![("optimum".to_string(), opt.gains, 6)];
    for (k, m) in METHODS.iter().enumerate() {
        if let Some(r) = seed0(m) {
            tunings.push((m.to_string(), r.final_gains, k));
        }
    }
    step_responses(&out.join("step_responses_seed0"), &format!("{case}, seed 0"), &case.closed_loop()?, &tunings)
}
