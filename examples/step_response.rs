//! Step responses `y` and `u` of the optimum and the classical rules, as SVG and PNG.
//!
//! ```text
//! cargo run --release --example step_response -- [--case 1] [--out target/figures] [--step 0.1]
//! ```

use std::path::PathBuf;

use emtd3_lab::plot::{Axes, Series, line_chart};
use emtd3_lab::{Case, LabError};
use pid_plant::{Trajectory, paper};
use pid_tune::{OptimumSearch, find_optimum, tuning};

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut case, mut out, mut step) = (Case::I, PathBuf::from("target/figures"), 0.1);
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("case") => case = parser.value()?.string()?.parse()?,
            Long("out") => out = parser.value()?.into(),
            Long("step") => step = parser.value()?.parse::<f64>()?,
            Long("help") | Short('h') => {
                emtd3_lab::out!("usage: step_response [--case 1|2] [--out DIR] [--step GRID_STEP]");
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let mut lp = case.closed_loop()?;
    let opt = find_optimum(&lp, &case.gain_box(), &OptimumSearch::with_step([step; 3]))?;
    let mut tunings = vec![("optimum".to_string(), opt.gains)];
    for rule in [tuning::Rule::Simc { tau_c: None }, tuning::Rule::Amigo, tuning::Rule::ZieglerNichols] {
        tunings.push((rule.name().to_string(), rule.gains(&paper::plant()?)?));
    }
    let (mut ys, mut us) = (Vec::new(), Vec::new());
    let mut traj = Trajectory::with_capacity(lp.horizon());
    for (i, (name, g)) in tunings.iter().enumerate() {
        let ise = lp.simulate(*g, &mut traj)?;
        let label = format!("{name} ({g:.2}; ISE {ise:.1})");
        ys.push(Series::line(
            label.clone(),
            traj.y.iter().enumerate().map(|(n, &y)| (n as f64 * lp.dt(), y)).collect(),
            i,
        ));
        us.push(Series::line(label, traj.u.iter().enumerate().map(|(n, &u)| (n as f64 * lp.dt(), u)).collect(), i));
    }
    ys.push(Series::line("setpoint", traj.y_sp.iter().enumerate().map(|(n, &r)| (n as f64 * lp.dt(), r)).collect(), 6));
    let stem = out.join(format!("step_response_case{}", case.number()));
    line_chart(
        &stem.with_file_name(format!("step_response_case{}_y", case.number())),
        &Axes::new(&format!("{case}: controlled variable"), "time (s)", "y"),
        &ys,
    )?;
    line_chart(
        &stem.with_file_name(format!("step_response_case{}_u", case.number())),
        &Axes::new(&format!("{case}: manipulated variable"), "time (s)", "u"),
        &us,
    )?;
    emtd3_lab::out!("wrote {}_{{y,u}}.{{svg,png}}", stem.display());
    Ok(())
}
