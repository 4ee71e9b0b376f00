//! `emtd3 evaluate` (given gains: the run's ISE, IAE, ITAE, overshoot, settling time and margins)
//! and `emtd3 step` (the run itself, t, y, u).

use crate::prelude::*;

/// `emtd3 evaluate`.
pub(crate) fn evaluate(a: LoopArgs, g: GainArgs) -> Result<(), Failure> {
    let Run { mut lp, gains: g, traj, ise, diverged_at, .. } = run_once(&a, &g, "evaluate")?;
    let m = Metrics::from_trajectory(&traj, lp.dt());
    let margins = robust::margins_of(&lp, g);
    let v = json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise, "iae": m.iae, "itae": m.itae,
                   "margins": robust::margins_json(margins.as_ref()),
                   "overshoot": m.overshoot, "settling_time": m.settling_time, "diverged_at": diverged_at,
                   "dt": lp.dt(), "samples": lp.horizon()});
    print(a.json, v, || {
        out!("{}", loop_line(&lp));
        out!("gains           {g:.4}");
        if let Some(n) = diverged_at {
            out!(
                "diverged        at sample {n} (t = {} s): the figures below are of the run up to it",
                num(n as f64 * lp.dt())
            );
        }
        out!("ISE  Σ e² Δt    {ise:.6}");
        out!("IAE  Σ |e| Δt   {:.6}", m.iae);
        out!("ITAE Σ t|e| Δt  {:.6}", m.itae);
        out!("overshoot       {:.2} %", 100.0 * m.overshoot);
        out!("settling time   {}", m.settling_time.map_or("not settled".into(), |t| format!("{t:.2} s")));
        out!("margins         {}", robust::margins_short(margins.as_ref()));
    });
    plot(&a, &mut lp, &[("gains", g)])
}

/// `emtd3 step`.
pub(crate) fn step(a: LoopArgs, g: GainArgs) -> Result<(), Failure> {
    let Run { mut lp, gains: g, traj, ise, diverged_at, .. } = run_once(&a, &g, "step")?;
    let t: Vec<f64> = (0..traj.len()).map(|n| n as f64 * lp.dt()).collect();
    let v = json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise, "diverged_at": diverged_at,
                   "t": t, "y": traj.y, "u": traj.u});
    print(a.json, v, || {
        out!("{:>10} {:>12} {:>12}", "t (s)", "y", "u");
        for n in 0..traj.len() {
            out!("{:>10.3} {:>12.6} {:>12.6}", t[n], traj.y[n], traj.u[n]);
        }
    });
    plot(&a, &mut lp, &[("gains", g)])
}
