//! `emtd3`: a command-line PID tuner for any transfer function or recorded bump test.
//!
//! ```text
//! emtd3 rules    --tf "0.3/(25s^2+10s+1)" --delay 10
//! emtd3 optimum  --tf "(1-0.5s)/(s+1)^3" --dt 0.1 --samples 300 --json
//! emtd3 optimum  --tf "1/(10s+1)" --delay 1 --objective load --ms 1.6
//! emtd3 margins  --tf "1/(10s+1)" --delay 1 --kp 5 --ti 8 --td 0.4
//! emtd3 tradeoff --tf "1/(10s+1)" --delay 1 --objective both
//! emtd3 tune     --tf "1/(s+1)^4" --method autotune --budget 10
//! emtd3 tune     --tf "2/((30s+1)(8s+1))" --delay 6 --method pretrained --budget 3
//! emtd3 identify --step-data bump.csv
//! emtd3 identify --tf "1/(s+1)^4" --relay --json
//! emtd3 tune     --tf "1/(s(1+s))" --delay 1 --dt 0.05 --samples 800 --method autotune --start relay
//! ```
//!
//! Gains are ideal-form, τI and τD in seconds (the integral is `Σ e Δt`). Every bad argument is
//! one line on stderr naming the flag, and exit status 2.

mod cli;
mod commands;
mod robust;
mod setup;
mod tf_parse;

/// What the commands share, imported whole by each module: the arguments, the setup, the
/// helpers of the other commands, and the crates' items they use.
mod prelude {
    // `println!` that ends quietly (status 0) when stdout is closed (`emtd3 step ... | head`)
    // instead of panicking on the broken pipe, and reports any other write error (status 2).
    pub(crate) use emtd3_lab::out;

    pub(crate) use std::io::IsTerminal;
    pub(crate) use std::path::PathBuf;
    pub(crate) use std::time::Instant;

    pub(crate) use emtd3::{Algorithm, TuneConfig};
    pub(crate) use pid_plant::{
        ClosedLoop, DelayRounding, DerivativeFilter, DerivativeOn, DiscretePlant, Discretisation, GainBox, Gains,
        MAX_HORIZON, Metrics, PidOptions, PlantError, Profile, Saturation, Trajectory, TransferFunction,
    };
    pub(crate) use pid_tune::identify::{Fit, Model, StepResponse, identify, model_for_rule};
    pub(crate) use pid_tune::relay::{RelayOptions, UltimatePoint, UltimateRule, relay_test};
    pub(crate) use pid_tune::tuning::{Fopdt, Reduction, Rule, Sopdt};
    pub(crate) use pid_tune::{
        AutotuneOptions, Grid, OptimumSearch, TuneError, autotune, benchmark::sampling_for, benchmark::time_scale,
        best_of, find_optimum, search_loop,
    };
    pub(crate) use rand::{RngExt, SeedableRng};
    pub(crate) use serde_json::json;

    pub(crate) use crate::cli::*;
    pub(crate) use crate::commands::identify::*;
    pub(crate) use crate::commands::rules::*;
    pub(crate) use crate::robust;
    pub(crate) use crate::setup::*;
    pub(crate) use crate::tf_parse;
}

use std::process::ExitCode;

use clap::Parser;

use crate::cli::{Cli, Command};
use crate::commands::{evaluate, identify, margins, optimum, rules, tune};
use crate::setup::{Failure, fail};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // clap's message on one line: what is wrong, with the flag it concerns.
            let text = e.render().to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .collect();
            eprintln!("{} (try --help)", line.join(" "));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
    }
}

/// The command, run.
fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Evaluate { lp: a, gains: g } => evaluate::evaluate(a, g),
        Command::Step { lp: a, gains: g } => evaluate::step(a, g),
        Command::Optimum { lp: a, robust: r, grid_points } if !r.is_paper_problem() => {
            crate::robust::constrained_optimum(&a, &r, grid_points)
        }
        Command::Optimum { lp: a, grid_points, robust: r } => optimum::ise_optimum(a, r, grid_points),
        Command::Margins { lp: a, gains: g } => margins::margins(a, g),
        Command::Tradeoff { lp: a, robust: r, ms_values, grid_points } => {
            crate::robust::tradeoff(&a, &r, &ms_values, grid_points)
        }
        Command::Rules { lp: a, robust: r } => rules::rules(a, r),
        Command::Identify { lp: a, relay: true, relay_args } => identify::identify_relay(&a, &relay_args),
        Command::Identify { relay: false, relay_args, .. } if relay_args.given().is_some() => {
            fail(relay_args.given().unwrap_or_default(), "", "needs a relay test: add --relay")
        }
        Command::Identify { lp: a, relay: false, .. } => identify::identify_bump(a),
        Command::Tune { lp: a, method, budget, seed, start, relay_args } => {
            tune::tune(&a, method, budget, seed, start, &relay_args)
        }
    }
}
