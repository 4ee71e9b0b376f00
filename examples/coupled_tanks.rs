//! A nonlinear plant tuned end to end through the public `Plant` trait: two coupled tanks with
//! √h outflows and a saturating pump (`emtd3_lab::tanks`), no transfer function anywhere.
//!
//! ```text
//! cargo run --release --example coupled_tanks
//! ```
//!
//! The loop: `Δt = 2 s`, 300 samples (10 minutes), the lower tank's level from empty to 0.30 m,
//! pump command `u ∈ [0, 1]`, the integral in seconds (`Σ e Δt`) with conditional integration; gains in
//! `Kp ∈ [0, 50]` (pump fraction per metre), `τI ∈ [0, 300] s`, `τD ∈ [0, 60] s`. It prints the
//! gains of EMTD3 (tuned preset, 1000 closed-loop runs), of Nelder–Mead from the box centre on
//! 60 runs, and the optimum of a grid search with a Nelder–Mead polish.

use std::time::Instant;

use emtd3::{TuneConfig, tune};
use emtd3_lab::tanks::CoupledTanks;
use pid_plant::{AntiWindup, ClosedLoop, GainBox, Gains, IntegralSum, PidOptions, Profile, Saturation, Trajectory};
use pid_tune::{NelderMeadOptions, OptimumSearch, find_optimum, nelder_mead};

fn main() {
    emtd3_lab::no_arguments();
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let options =
        PidOptions { integral: IntegralSum::Rectangle, anti_windup: AntiWindup::Conditional, ..PidOptions::default() };
    let mut lp =
        ClosedLoop::new(CoupledTanks::lab_scale(), Saturation::new(0.0, 1.0)?, options, Profile::constant(0.3)?, 300)?;
    let gain_box = GainBox::new([0.0; 3], [50.0, 300.0, 60.0])?;

    let start = Instant::now();
    let rl = tune(&lp, &gain_box, &TuneConfig::tuned_for_paper_loop(), 0)?;
    let t_rl = start.elapsed().as_secs_f64();

    let start = Instant::now();
    let opt = find_optimum(&lp, &gain_box, &OptimumSearch::with_step([2.5, 15.0, 5.0]))?;
    let t_opt = start.elapsed().as_secs_f64();

    let mut traj = Trajectory::with_capacity(lp.horizon());
    let (lo, hi) = (gain_box.low(), gain_box.high());
    let step: Vec<f64> = (0..3).map(|i| 0.1 * (hi[i] - lo[i])).collect();
    let nm = nelder_mead(
        |x| gain_box.gains([x[0], x[1], x[2]]).map_or(f64::INFINITY, |g| lp.ise_or_inf(g, &mut traj)),
        &gain_box.centre(),
        &step,
        &lo,
        &hi,
        NelderMeadOptions { max_evaluations: 60, f_tol: 0.0, x_tol: 0.0 },
    )?;
    let nm_gains = gain_box.gains([nm.x[0], nm.x[1], nm.x[2]])?;

    emtd3_lab::out!("Coupled tanks (√h outflows, pump u ∈ [0, 1], 4 s pipe), level 0 → 0.30 m in 600 s");
    emtd3_lab::out!();
    emtd3_lab::out!("{:<30} {:>8} {:>9} {:>8} {:>10} {:>8}", "", "Kp", "τI (s)", "τD (s)", "Σ e² (m²)", "ratio");
    let row = |name: &str, g: Gains, ise: f64| {
        emtd3_lab::out!(
            "{name:<30} {:>8.3} {:>9.2} {:>8.2} {:>10.5} {:>8.4}",
            g.kp(),
            g.ti(),
            g.td(),
            ise,
            ise / opt.ise
        )
    };
    row("EMTD3 (tuned preset, 1000)", rl.gains, rl.ise);
    row("Nelder–Mead from centre (60)", nm_gains, nm.f);
    row("optimum (grid + Nelder–Mead)", opt.gains, opt.ise);
    emtd3_lab::out!();
    emtd3_lab::out!("EMTD3: 1000 runs in {t_rl:.2} s; the optimum: {} runs in {t_opt:.2} s.", opt.evaluations);
    lp.simulate(opt.gains, &mut traj)?;
    emtd3_lab::out!("At the optimum the level ends at {:.4} m.", traj.y[traj.len() - 1]);
    Ok(())
}
