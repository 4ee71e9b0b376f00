//! Tunes the paper's plant with EMTD3 (Case I, seed 0) and prints the gains beside the optimum
//! and the classical rules.
//!
//! ```text
//! cargo run --release --example quickstart
//! ```
//!
//! `G(s) = 0.3 e^{−10s} / (25s² + 10s + 1)`, `Δt = 1 s`, 200 samples, `y_sp = 7.5`,
//! `u ∈ [−20, 100]`, gains in `[0,15]×[0,15]×[0,10]`. Figures go to `target/quickstart/`.

use std::path::Path;
use std::time::Instant;

use emtd3_lab::plot::Series;
use emtd3_lab::report::{learning_curves, step_responses};
use emtd3_lab::study::{Preset, optimum, run};
use emtd3_lab::{Case, LabError};
use pid_plant::{Gains, Trajectory, paper};
use pid_tune::tuning;

fn main() {
    emtd3_lab::no_arguments();
    emtd3_lab::exit_on_error(quickstart());
}

fn quickstart() -> Result<(), LabError> {
    let case = Case::I;
    let mut lp = case.closed_loop()?;
    let start = Instant::now();
    let opt = optimum(case)?;
    let t_opt = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let tuned = run(case, Preset::Tuned, None, 1000, 0)?;
    let t_tune = start.elapsed().as_secs_f64();
    let paper_preset = run(case, Preset::Paper, None, 1000, 0)?;

    let mut traj = Trajectory::with_capacity(lp.horizon());
    let plant = paper::plant()?;
    let mut rules = Vec::new();
    for rule in tuning::Rule::ALL {
        let g = rule.gains(&plant)?;
        rules.push((rule.name(), g, lp.ise_or_inf(g, &mut traj)));
    }
    let best_rule = rules.iter().min_by(|a, b| a.2.total_cmp(&b.2)).copied().unwrap_or(rules[0]);

    emtd3_lab::out!("EMTD3 PID tuning of G(s) = 0.3 e^(-10s) / (25 s^2 + 10 s + 1), Case I, seed 0");
    emtd3_lab::out!();
    emtd3_lab::out!("{:<32} {:>8} {:>8} {:>8} {:>10} {:>8}", "", "Kp", "τI", "τD", "ISE", "ratio");
    let row = |name: &str, g: Gains, ise: f64| {
        emtd3_lab::out!(
            "{name:<32} {:>8.3} {:>8.3} {:>8.3} {:>10.2} {:>8.4}",
            g.kp(),
            g.ti(),
            g.td(),
            ise,
            ise / opt.ise
        )
    };
    row("EMTD3 (tuned preset)", tuned.gains, tuned.ise);
    row("optimum (grid 0.1 + Nelder-Mead)", opt.gains, opt.ise);
    row(&format!("best classical rule ({})", best_rule.0), best_rule.1, best_rule.2);
    row("EMTD3 (Table II as printed)", paper_preset.gains, paper_preset.ise);
    emtd3_lab::out!();
    emtd3_lab::out!(
        "EMTD3: 1000 closed-loop runs in {t_tune:.2} s; the optimum took {} runs in {t_opt:.2} s.",
        opt.evaluations
    );

    let out = Path::new("target/quickstart");
    step_responses(
        &out.join("step_response"),
        "Case I",
        &lp,
        &[("EMTD3".into(), tuned.gains, 0), ("optimum".into(), opt.gains, 6), (best_rule.0.into(), best_rule.1, 2)],
    )?;
    let curve = |r: &emtd3::TuneResult, label: &str, c| {
        Series::line(label, r.learning_curve.iter().map(|&(i, ise)| (i as f64, ise / opt.ise)).collect(), c)
    };
    learning_curves(
        &out.join("learning_curve"),
        "Case I: EMTD3's deterministic policy",
        vec![curve(&tuned, "tuned preset", 0), curve(&paper_preset, "Table II preset", 1)],
    )?;
    emtd3_lab::out!("Figures: {}/step_response_{{y,u}}.{{svg,png}}, learning_curve.{{svg,png}}", out.display());
    Ok(())
}
