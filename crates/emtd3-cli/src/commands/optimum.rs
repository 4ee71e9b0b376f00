//! `emtd3 optimum --objective ise --robustness none`: the paper's problem, the setpoint-ISE optimum
//! of the box without a spec (with a spec, `robust::constrained_optimum`).

use crate::prelude::*;

/// `emtd3 optimum` without a spec.
pub(crate) fn ise_optimum(a: LoopArgs, r: robust::RobustArgs, grid_points: Option<usize>) -> Result<(), Failure> {
    if let Some(load) = r.load {
        return fail("--load", num(load), "is the load step of --objective load or both; add one of them");
    }
    let grid_points = grid_points.unwrap_or(1_000_000);
    let p = plant(&a)?;
    let mut lp = closed_loop(&a, &p)?;
    let b = gain_box(&a, &p)?;
    let start = Instant::now();
    let search = OptimumSearch { grid: Grid::Points(grid_points), ..OptimumSearch::default() };
    let spinner = spinner(a.json, format!("searching {grid_points} grid points"));
    let opt = find_optimum(&lp, &b, &search).or_else(|e| fail("--grid-points", grid_points, e));
    spinner.finish_and_clear();
    let opt = opt?;
    let seconds = start.elapsed().as_secs_f64();
    let m = robust::margins_of(&lp, opt.gains);
    if opt.gains.kp() == 0.0 {
        eprintln!("warning: the best gains are Kp = 0, no control at all: widen --box");
    } else {
        warn_edges(&b, opt.gains);
    }
    if m.as_ref().is_some_and(|m| !m.stable) {
        eprintln!(
            "warning: the ISE optimum closes an unstable linear loop: it stays bounded only through the \
             actuator's limits (or the run is too short to show it); a spec (--robustness balanced) keeps it stable"
        );
    }
    let ise = opt.ise * lp.dt();
    let v = json!({"kp": opt.gains.kp(), "ti": opt.gains.ti(), "td": opt.gains.td(), "ise": ise,
                   "objective": {"kind": "ise", "value": ise},
                   "margins": robust::margins_json(m.as_ref()),
                   "evaluations": opt.evaluations, "seconds": seconds, "grid_points": opt.grid_points,
                   "box": {"low": b.low(), "high": b.high()}, "at_box_edge": box_edges(&b, opt.gains),
                   "dt": lp.dt(), "samples": lp.horizon()});
    print(a.json, v, || {
        out!("{}", loop_line(&lp));
        out!("{}", box_line(&b));
        out!("optimum   {:.4}", opt.gains);
        out!("ISE       {ise:.6}  (Σ e² Δt)");
        out!("margins   {}", robust::margins_short(m.as_ref()));
        out!(
            "{} closed-loop runs ({} grid points, most stopped early past the best ISE so far) in {seconds:.2} s",
            opt.evaluations,
            opt.grid_points
        );
    });
    plot(&a, &mut lp, &[("optimum", opt.gains)])
}
