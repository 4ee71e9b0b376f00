//! The paper's case studies (§IV-A, §IV-B): EMTD3 beside TD3, with Fig. 2–7.

use std::path::PathBuf;

use emtd3::{Algorithm, TuneConfig, TuneResult, tune_with_progress};
use pid_plant::Gains;
use pid_tune::{Optimum, OptimumSearch, find_optimum};

use crate::plot::Series;
use crate::report::{Explored, explored_panel, learning_curves, progress, step_responses};
use crate::{Case, LabError, write_csv};

/// Which hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Preset {
    /// [`TuneConfig::tuned_for_paper_loop`]: this workspace's settings that reach the reproduction targets.
    Tuned,
    /// Table II as printed ([`TuneConfig::table_ii_case_i`] / [`TuneConfig::table_ii_case_ii`]).
    Paper,
}

impl Preset {
    /// The configuration for `case`.
    pub fn config(self, case: Case) -> TuneConfig {
        match (self, case) {
            (Preset::Tuned, _) => TuneConfig::tuned_for_paper_loop(),
            (Preset::Paper, Case::I) => TuneConfig::table_ii_case_i(),
            (Preset::Paper, Case::II) => TuneConfig::table_ii_case_ii(),
        }
    }
    /// `"tuned"` or `"paper"`.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Tuned => "tuned",
            Preset::Paper => "paper",
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = LabError;
    fn from_str(s: &str) -> Result<Self, LabError> {
        match s {
            "tuned" => Ok(Preset::Tuned),
            "paper" => Ok(Preset::Paper),
            _ => Err(LabError::UnknownPreset(s.into())),
        }
    }
}

/// Command-line options of a case study.
#[derive(Debug, Clone)]
pub struct StudyArgs {
    /// The case.
    pub case: Case,
    /// Output folder.
    pub out: PathBuf,
    /// Seed of both runs.
    pub seed: u64,
    /// Interactions per run.
    pub interactions: u64,
    /// Hyperparameters.
    pub preset: Preset,
}

impl StudyArgs {
    /// Parses `--out DIR --seed N --interactions N --preset tuned|paper` (case fixed by the example).
    pub fn from_env(case: Case) -> Result<Self, LabError> {
        use lexopt::prelude::*;
        let mut args = Self {
            case,
            out: PathBuf::from(format!("target/case_study_{}", case.number())),
            seed: 0,
            interactions: 1000,
            preset: Preset::Tuned,
        };
        let mut parser = lexopt::Parser::from_env();
        while let Some(arg) = parser.next()? {
            match arg {
                Long("out") => args.out = parser.value()?.into(),
                Long("seed") => args.seed = parser.value()?.parse()?,
                Long("interactions") => args.interactions = parser.value()?.parse()?,
                Long("preset") => args.preset = parser.value()?.string()?.parse()?,
                Long("help") | Short('h') => {
                    crate::out!(
                        "usage: case_study_{} [--out DIR] [--seed N] [--interactions N] [--preset tuned|paper]",
                        case.number()
                    );
                    std::process::exit(0);
                }
                _ => return Err(arg.unexpected().into()),
            }
        }
        Ok(args)
    }
}

/// The grid optimum of a case (step 0.1 plus Nelder–Mead).
pub fn optimum(case: Case) -> Result<Optimum, LabError> {
    Ok(find_optimum(&case.closed_loop()?, &case.gain_box(), &OptimumSearch::with_step([0.1; 3]))?)
}

/// Runs one algorithm with a progress bar.
pub fn run(
    case: Case,
    preset: Preset,
    algorithm: Option<Algorithm>,
    interactions: u64,
    seed: u64,
) -> Result<TuneResult, LabError> {
    let base = preset.config(case);
    let algorithm = algorithm.unwrap_or(base.agent.algorithm);
    let cfg = TuneConfig { interactions, ..base.with_algorithm(algorithm) };
    let bar = progress(interactions, algorithm.name());
    let result = tune_with_progress(&case.closed_loop()?, &case.gain_box(), &cfg, seed, |p| {
        if p.interaction % 10 == 0 {
            bar.set_position(p.interaction);
        }
    })?;
    bar.finish_and_clear();
    Ok(result)
}

/// The whole case study: both algorithms, the table, Fig. 2–4 (Case I) or 5–7 (Case II) and CSVs.
pub fn case_study(args: &StudyArgs) -> Result<(), LabError> {
    let case = args.case;
    let opt = optimum(case)?;
    // The preset's own EMTD3 (its warm-up and hand-off), then TD3 on the same settings.
    let runs = [None, Some(Algorithm::Td3)].map(|alg| run(case, args.preset, alg, args.interactions, args.seed));
    let [emtd3, td3] = runs;
    let (emtd3, td3) = (emtd3?, td3?);
    crate::out!("{case}, preset {}, seed {}, {} interactions", args.preset.name(), args.seed, args.interactions);
    crate::out!("{:<10} {:>9} {:>9} {:>9} {:>10} {:>9}", "", "Kp", "τI", "τD", "ISE", "ratio");
    let row = |name: &str, g: Gains, ise: f64| {
        crate::out!("{name:<10} {:>9.4} {:>9.4} {:>9.4} {:>10.2} {:>9.4}", g.kp(), g.ti(), g.td(), ise, ise / opt.ise)
    };
    row("optimum", opt.gains, opt.ise);
    row("EMTD3", emtd3.gains, emtd3.ise);
    row("TD3", td3.gains, td3.ise);

    let n = case.number();
    let (fig_explore, fig_curve, fig_step) = if case == Case::I { (2, 3, 4) } else { (5, 6, 7) };
    let out = &args.out;
    explored_panel(
        &out.join(format!("fig{fig_explore}_explored")),
        &format!("{case}"),
        &case.gain_box(),
        &[
            Explored { label: "TD3", gains: &td3.explored, colour: 1 },
            Explored { label: "EMTD3", gains: &emtd3.explored, colour: 0 },
        ],
        opt.gains,
    )?;
    let curve = |r: &TuneResult, label: &str, colour| {
        Series::line(label, r.learning_curve.iter().map(|&(i, ise)| (i as f64, ise / opt.ise)).collect(), colour)
    };
    learning_curves(
        &out.join(format!("fig{fig_curve}_learning_curves")),
        &format!("{case}: deterministic policy"),
        vec![curve(&emtd3, "EMTD3", 0), curve(&td3, "TD3", 1)],
    )?;
    step_responses(
        &out.join(format!("fig{fig_step}_step_response")),
        &format!("{case}"),
        &case.closed_loop()?,
        &[("optimum".into(), opt.gains, 6), ("EMTD3".into(), emtd3.gains, 0), ("TD3".into(), td3.gains, 1)],
    )?;
    for (name, r) in [("emtd3", &emtd3), ("td3", &td3)] {
        write_csv(
            &out.join(format!("case{n}_{name}_explored.csv")),
            &["interaction", "kp", "ti", "td", "ise"],
            r.explored
                .iter()
                .zip(&r.explored_ise)
                .enumerate()
                .map(|(t, (g, ise))| vec![t as f64, g.kp(), g.ti(), g.td(), *ise]),
        )?;
        write_csv(
            &out.join(format!("case{n}_{name}_learning_curve.csv")),
            &["interactions", "ise", "ratio"],
            r.learning_curve.iter().map(|&(i, ise)| vec![i as f64, ise, ise / opt.ise]),
        )?;
    }
    crate::out!("figures and CSV in {}", out.display());
    Ok(())
}
