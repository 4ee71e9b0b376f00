//! Identification from a noisy bump test over many noise draws: how often the classical rules
//! from the identified model stay within 5 % of the same rules from the true plant.
//!
//! ```text
//! cargo run --release --example identification_seeds -- [--seeds 20]
//! ```
//!
//! For every plant of `pid_tune::benchmark::batch()`, with its loop and bump test as in the
//! `benchmark` example (a bump of 10 % of the actuator's range, the loop's horizon, Gaussian
//! noise of σ = 1 % of the output's change five residence times after the step), `--seeds`
//! independent noise draws. For each draw and rule, the rule's ISE on the true loop from the
//! noisy record's models (`identify`, `model_for_rule`) is divided by the same rule's ISE
//! - from the true transfer function (`true`; Skogestad's half rule where the plant is not of
//!   the rule's order), and
//! - from the models `identify` fits to the same bump test without noise (`clean`).
//!
//! Per plant it prints the worst rule's ratio range over the draws and the fraction of draws in
//! which every rule is within 5 % (either way), the FOPDT fit's dead time over the draws (mean and
//! standard deviation) beside the Cramér–Rao standard deviation of `θ` (from the Fisher
//! information of `(K, τ, θ)` at the noise-free FOPDT fit: the least any unbiased estimator can
//! reach from such a record where the plant is a FOPDT, and only a scale where it is not), and at
//! the end the number of draws in which every plant passes.

use pid_plant::{Plant, Trajectory};
use pid_tune::identify::{Fit, Model, StepResponse, identify, model_for_rule};
use pid_tune::{benchmark, tuning::Rule};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use emtd3_lab::LabError;

fn main() {
    emtd3_lab::exit_on_error(run());
}

/// One plant's results over the draws.
struct PlantSeeds {
    name: String,
    /// Per draw: the worst two-sided deviation `max_rule |ratio − 1|` and the ratios' extremes,
    /// against the true plant's rules and against the noise-free fit's.
    against_true: Vec<(f64, f64)>,
    against_clean: Vec<(f64, f64)>,
    /// The rule furthest from 1 against the noise-free fit, over all draws.
    worst_rule: &'static str,
    /// The FOPDT fit's `θ̂` per draw.
    theta: Vec<f64>,
    /// The Cramér–Rao standard deviation of `θ` at the noise-free FOPDT fit (`None` where the
    /// noise-free record's best model has no FOPDT fit).
    theta_cr: Option<f64>,
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let mut seeds = 20u64;
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("seeds") => seeds = parser.value()?.parse()?,
            Long("help") | Short('h') => {
                emtd3_lab::out!("usage: identification_seeds [--seeds 20]");
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    if seeds == 0 {
        return Err(LabError::BadFlag { flag: "seeds", value: "0".into(), expected: "at least 1" });
    }
    let batch = benchmark::batch()?;
    let rows = batch.par_iter().map(|p| plant_seeds(p, seeds)).collect::<Result<Vec<_>, _>>()?;
    emtd3_lab::out!("{seeds} noise draws a plant; a rule passes when its ratio is within 5 % either way");
    emtd3_lab::out!(
        "{:<10} {:>22} {:>8} {:>22} {:>8} {:>16} {:>16} {:>8}",
        "plant",
        "vs true: range",
        "all in",
        "vs clean: range",
        "all in",
        "(furthest rule)",
        "θ̂ mean ± sd",
        "CR sd"
    );
    let share =
        |v: &[(f64, f64)]| v.iter().filter(|(lo, hi)| *lo >= 0.95 && *hi <= 1.05).count() as f64 / v.len() as f64;
    let range = |v: &[(f64, f64)]| {
        let lo = v.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
        let hi = v.iter().map(|x| x.1).fold(0.0, f64::max);
        // No rule gave gains from both models in any draw: nothing to compare.
        if lo.is_finite() { format!("{lo:.3}–{hi:.3}") } else { "-".into() }
    };
    for r in &rows {
        let n = r.theta.len() as f64;
        let mean = r.theta.iter().sum::<f64>() / n;
        let sd = (r.theta.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
        let theta = if r.theta.is_empty() { "-".to_string() } else { format!("{mean:.3} ± {sd:.3}") };
        emtd3_lab::out!(
            "{:<10} {:>22} {:>7.0}% {:>22} {:>7.0}% {:>16} {:>16} {:>8}",
            r.name,
            range(&r.against_true),
            100.0 * share(&r.against_true),
            range(&r.against_clean),
            100.0 * share(&r.against_clean),
            r.worst_rule,
            theta,
            r.theta_cr.map_or("-".into(), |s| format!("{s:.3}"))
        );
    }
    // Every plant at once, draw by draw.
    let every = |f: &dyn Fn(&PlantSeeds) -> &Vec<(f64, f64)>| {
        (0..seeds as usize)
            .filter(|&s| {
                rows.iter().all(|r| {
                    let (lo, hi) = f(r)[s];
                    lo >= 0.95 && hi <= 1.05
                })
            })
            .count()
    };
    emtd3_lab::out!(
        "draws in which every plant passes: {} of {seeds} against the true plant's rules, {} of {seeds} against the noise-free fit's",
        every(&|r| &r.against_true),
        every(&|r| &r.against_clean)
    );
    Ok(())
}

fn plant_seeds(p: &benchmark::BenchmarkPlant, seeds: u64) -> Result<PlantSeeds, LabError> {
    let (mut lp, b) = p.setup()?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut ise = |g: pid_plant::Gains, lp: &mut pid_plant::ClosedLoop| lp.ise_or_inf(g, &mut traj);
    let true_ise: Vec<Option<f64>> = Rule::ALL
        .iter()
        .map(|rule| rule.gains(&p.plant).ok().and_then(|g| b.gains(g.to_array()).ok()).map(|g| ise(g, &mut lp)))
        .collect();
    // The noise-free bump test, as the benchmark example records it.
    let bump = 0.1 * (lp.actuator().max() - lp.actuator().min());
    let horizon = lp.horizon();
    let plant = lp.plant_mut();
    plant.reset();
    let mut y = Vec::with_capacity(horizon);
    for _ in 0..horizon {
        y.push(plant.output());
        plant.advance(bump);
    }
    let five = ((5.0 * benchmark::residence_time(&p.plant) / lp.dt()).round() as usize).min(y.len() - 1);
    let sigma = (0.01 * y[five].abs()).max(1e-12);
    let noise = Normal::new(0.0, sigma).map_err(|_| pid_plant::PlantError::InvalidParameter {
        name: "noise σ",
        value: sigma,
        expected: "finite",
    })?;
    let clean_fits = identify(&StepResponse::new(lp.dt(), bump, y.clone())?)?;
    let rule_ise = |fits: &[Fit],
                    lp: &mut pid_plant::ClosedLoop,
                    ise: &mut dyn FnMut(pid_plant::Gains, &mut pid_plant::ClosedLoop) -> f64| {
        Rule::ALL
            .iter()
            .map(|&rule| {
                model_for_rule(fits, rule, lp.dt())
                    .and_then(|m| rule.gains(&m))
                    .ok()
                    .and_then(|g| b.gains(g.to_array()).ok())
                    .map(|g| ise(g, lp))
            })
            .collect::<Vec<_>>()
    };
    let clean_ise = rule_ise(&clean_fits, &mut lp, &mut ise);
    let fopdt = |fits: &[Fit]| {
        fits.iter().find_map(|f| match f.model {
            Model::Fopdt(m) => Some(m),
            _ => None,
        })
    };
    let theta_cr = fopdt(&clean_fits).map(|m| cramer_rao_theta(m, lp.dt(), bump, horizon, sigma));
    let (mut against_true, mut against_clean, mut theta) = (Vec::new(), Vec::new(), Vec::new());
    let (mut worst_rule, mut furthest) = ("-", 0.0);
    for seed in 0..seeds {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10_000 + seed);
        let noisy: Vec<f64> = y.iter().map(|v| v + noise.sample(&mut rng)).collect();
        let fits = identify(&StepResponse::new(lp.dt(), bump, noisy)?)?;
        if let Some(m) = fopdt(&fits) {
            theta.push(m.theta);
        }
        let from_noisy = rule_ise(&fits, &mut lp, &mut ise);
        // The extremes of `noisy / reference` over the rules both give gains for.
        let extremes = |reference: &[Option<f64>]| {
            from_noisy
                .iter()
                .zip(reference)
                .filter_map(|(a, r)| Some(a.as_ref()? / r.as_ref()?))
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)))
        };
        against_true.push(extremes(&true_ise));
        against_clean.push(extremes(&clean_ise));
        for ((rule, a), c) in Rule::ALL.iter().zip(&from_noisy).zip(&clean_ise) {
            if let (Some(a), Some(c)) = (a, c) {
                let off = (a / c).ln().abs();
                if off > furthest {
                    (worst_rule, furthest) = (rule.name(), off);
                }
            }
        }
    }
    Ok(PlantSeeds { name: p.name.clone(), against_true, against_clean, worst_rule, theta, theta_cr })
}

/// The Cramér–Rao standard deviation of `θ` for a FOPDT `m` fitted to `n` samples `Δt` apart of a
/// step of size `step` with white measurement noise `σ`: `√((F⁻¹)_θθ)`, `F = JᵀJ/σ²`, `J` the
/// response's sensitivities to `(K, τ, θ)` (central differences of the closed form).
fn cramer_rao_theta(m: pid_tune::tuning::Fopdt, dt: f64, step: f64, n: usize, sigma: f64) -> f64 {
    let response = |p: [f64; 3], t: f64| {
        Model::Fopdt(pid_tune::tuning::Fopdt { gain: p[0], tau: p[1], theta: p[2] }).step_response(t) * step
    };
    let p = [m.gain, m.tau, m.theta];
    let mut f = [[0.0; 3]; 3];
    for k in 0..n {
        let t = k as f64 * dt;
        let j: [f64; 3] = core::array::from_fn(|i| {
            let h = 1e-6 * p[i].abs().max(1e-3);
            let (mut up, mut down) = (p, p);
            up[i] += h;
            down[i] -= h;
            (response(up, t) - response(down, t)) / (2.0 * h)
        });
        for (a, row) in f.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                *v += j[a] * j[b] / (sigma * sigma);
            }
        }
    }
    // (F⁻¹)_θθ = cofactor(θ, θ) / det F.
    let det = f[0][0] * (f[1][1] * f[2][2] - f[1][2] * f[2][1]) - f[0][1] * (f[1][0] * f[2][2] - f[1][2] * f[2][0])
        + f[0][2] * (f[1][0] * f[2][1] - f[1][1] * f[2][0]);
    ((f[0][0] * f[1][1] - f[0][1] * f[1][0]) / det).sqrt()
}
