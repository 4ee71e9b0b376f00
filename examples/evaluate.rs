//! Evaluates one set of PID gains on the paper's loop.
//!
//! ```text
//! cargo run --release --example evaluate -- --case 1 --kp 2 --ti 5 --td 1 [--json] [--setpoint 7.5] [--horizon 200]
//! ```
//!
//! `τI` below the case box's floor (0.01 s) is raised to it, as the tuning environment does;
//! the JSON says so in `ti_floored`. A NaN or negative value is an error (exit status 2).

use emtd3_lab::{Case, LabError};
use pid_plant::{ClosedLoop, Gains, Metrics, Profile, Trajectory};

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut case, mut kp, mut ti, mut td, mut json) = (Case::I, None, None, None, false);
    let (mut setpoint, mut horizon) = (None, None);
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("case") => case = parser.value()?.string()?.parse()?,
            Long("kp") => kp = Some(parser.value()?.parse::<f64>()?),
            Long("ti") => ti = Some(parser.value()?.parse::<f64>()?),
            Long("td") => td = Some(parser.value()?.parse::<f64>()?),
            Long("setpoint") => setpoint = Some(parser.value()?.parse::<f64>()?),
            Long("horizon") => horizon = Some(parser.value()?.parse::<usize>()?),
            Long("json") => json = true,
            Long("help") | Short('h') => {
                emtd3_lab::out!(
                    "usage: evaluate --case 1|2 --kp KP --ti TI --td TD [--json] [--setpoint R] [--horizon K]"
                );
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let need = |v: Option<f64>, name: &'static str| v.ok_or(LabError::MissingFlag(name));
    let (kp, ti, td) = (need(kp, "kp")?, need(ti, "ti")?, need(td, "td")?);
    let mut lp = case.closed_loop()?;
    if setpoint.is_some() || horizon.is_some() {
        let sp = Profile::constant(setpoint.unwrap_or(pid_plant::paper::SETPOINT))?;
        lp = ClosedLoop::new(lp.plant().clone(), lp.actuator(), lp.options(), sp, horizon.unwrap_or(lp.horizon()))?;
    }
    let floor = case.gain_box().ti_floor();
    let floored = (0.0..floor).contains(&ti); // a negative or NaN τI is refused by Gains::new
    let ti_used = if floored { floor } else { ti };
    let gains = Gains::new(kp, ti_used, td)?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let outcome = lp.simulate(gains, &mut traj);
    let m = Metrics::from_trajectory(&traj, lp.dt());
    let diverged = outcome.is_err();
    if json {
        let v = serde_json::json!({
            "case": case.number(), "kp": kp, "ti": ti_used, "td": td, "ti_floored": floored,
            "ise": if diverged { None } else { Some(m.ise) }, "iae": m.iae, "itae": m.itae, "overshoot": m.overshoot,
            "rise_time": m.rise_time, "settling_time": m.settling_time, "steady_state_error": m.steady_state_error,
            "total_variation": m.total_variation, "diverged": diverged,
        });
        emtd3_lab::out!("{v}");
    } else {
        emtd3_lab::out!(
            "{case}, gains Kp = {kp}, τI = {ti_used}{}, τD = {td}",
            if floored { " (floored)" } else { "" }
        );
        if let Err(e) = outcome {
            emtd3_lab::out!("  {e}");
        }
        let opt = |v: Option<f64>| v.map_or("not reached".to_string(), |t| format!("{t:.2} s"));
        emtd3_lab::out!("  ISE                {:>12.4}", m.ise);
        emtd3_lab::out!("  IAE                {:>12.4}", m.iae);
        emtd3_lab::out!("  ITAE               {:>12.4}", m.itae);
        emtd3_lab::out!("  overshoot          {:>11.2} %", 100.0 * m.overshoot);
        emtd3_lab::out!("  rise time (10-90%) {:>12}", opt(m.rise_time));
        emtd3_lab::out!("  settling time (2%) {:>12}", opt(m.settling_time));
        emtd3_lab::out!("  steady-state error {:>12.4}", m.steady_state_error);
        emtd3_lab::out!("  total variation u  {:>12.4}", m.total_variation);
    }
    Ok(())
}
