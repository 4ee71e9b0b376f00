//! The ISE-optimal gains of a case's box (the paper's "pentagram"), beside the classical rules.
//!
//! ```text
//! cargo run --release --example optimum -- --case 1 [--json] [--step 0.1] [--threads N]
//! ```

use std::time::Instant;

use emtd3_lab::{Case, LabError};
use pid_plant::{Gains, Trajectory, paper};
use pid_tune::{OptimumSearch, find_optimum, tuning};

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut case, mut json, mut step, mut threads) = (Case::I, false, 0.1, None);
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("case") => case = parser.value()?.string()?.parse()?,
            Long("json") => json = true,
            Long("step") => step = parser.value()?.parse::<f64>()?,
            Long("threads") => threads = Some(parser.value()?.parse::<usize>()?),
            Long("help") | Short('h') => {
                emtd3_lab::out!("usage: optimum --case 1|2 [--json] [--step 0.1] [--threads N]");
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let mut lp = case.closed_loop()?;
    let search = OptimumSearch::with_step([step; 3]);
    let start = Instant::now();
    let opt = match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|_| LabError::BadFlag {
                flag: "threads",
                value: n.to_string(),
                expected: "a startable thread count",
            })?
            .install(|| find_optimum(&lp, &case.gain_box(), &search))?,
        None => find_optimum(&lp, &case.gain_box(), &search)?,
    };
    let seconds = start.elapsed().as_secs_f64();
    if json {
        let v = serde_json::json!({
            "case": case.number(), "kp": opt.gains.kp(), "ti": opt.gains.ti(), "td": opt.gains.td(), "ise": opt.ise,
            "grid": {"kp": opt.grid_gains.kp(), "ti": opt.grid_gains.ti(), "td": opt.grid_gains.td(), "ise": opt.grid_ise},
            "step": step, "evaluations": opt.evaluations, "seconds": seconds,
        });
        emtd3_lab::out!("{v}");
        return Ok(());
    }
    let bx = case.gain_box();
    emtd3_lab::out!(
        "{case}: box Kp ∈ [{}, {}], τI ∈ [{}, {}], τD ∈ [{}, {}], grid step {step}",
        bx.low()[0],
        bx.high()[0],
        bx.low()[1],
        bx.high()[1],
        bx.low()[2],
        bx.high()[2]
    );
    emtd3_lab::out!("{:<18} {:>9} {:>9} {:>9} {:>12} {:>9}", "method", "Kp", "τI", "τD", "ISE", "ratio");
    let row = |name: &str, g: Gains, ise: f64| {
        emtd3_lab::out!(
            "{name:<18} {:>9.4} {:>9.4} {:>9.4} {:>12.4} {:>9.4}",
            g.kp(),
            g.ti(),
            g.td(),
            ise,
            ise / opt.ise
        );
    };
    row("optimum", opt.gains, opt.ise);
    row("grid best", opt.grid_gains, opt.grid_ise);
    let plant = paper::plant()?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    for rule in tuning::Rule::ALL {
        let g = rule.gains(&plant)?;
        row(rule.name(), g, lp.ise_or_inf(g, &mut traj));
    }
    emtd3_lab::out!("{} closed-loop runs in {seconds:.2} s", opt.evaluations);
    Ok(())
}
