//! `emtd3 margins`: given gains, the exact discrete loop's margins, and the continuous model's
//! beside them.

use crate::prelude::*;

/// `emtd3 margins`.
pub(crate) fn margins(a: LoopArgs, g: GainArgs) -> Result<(), Failure> {
    unused(
        &[
            (a.samples.is_some(), "--samples"),
            (a.setpoint.is_some(), "--setpoint"),
            (a.u_min.is_some(), "--u-min"),
            (a.u_max.is_some(), "--u-max"),
        ],
        "the margins are of the linear loop: no run, no setpoint, no actuator limits",
    )?;
    let Run { model, lp, gains: g, .. } = run_once(&a, &g, "margins")?;
    let m = lp.margins(g).or_else(|e| fail("--tf/--num/--step-data", "", e))?;
    // The continuous-time model under the continuous PID: what a textbook or another
    // tool reports for the model, beside the sampled loop's exact margins.
    let continuous = model.margins(g, lp.options().derivative_filter);
    let continuous_json = match &continuous {
        Ok(c) => robust::margins_json(Some(c)),
        Err(e) => json!({"error": e.to_string()}),
    };
    print(
        a.json,
        json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "margins": robust::margins_json(Some(&m)),
                         "dt": lp.dt(), "continuous_margins": continuous_json}),
        || {
            // The linear loop has no run length: its sampling alone.
            out!("loop      Δt {} s", num(lp.dt()));
            out!("gains           {g:.4}");
            robust::print_margins(&m);
            match &continuous {
                Ok(c) => out!("continuous model (the continuous PID, no sampling): {}", robust::margins_short(Some(c))),
                Err(e) => out!("continuous model: no margins ({e})"),
            }
        },
    );
    match &a.plot {
        Some(dir) => robust::plot_margins(dir, &lp, g, &m),
        None => Ok(()),
    }
}
