//! Temporary: a few seeds of each algorithm, Case I.
use emtd3::{Algorithm, TuneConfig, tune};
use pid_plant::{OptimumSearch, find_optimum, paper};
use std::time::Instant;
fn main() {
    let lp = paper::closed_loop().unwrap();
    let args: Vec<String> = std::env::args().collect();
    let case = args.get(1).map(|s| s.as_str()).unwrap_or("1");
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let inter: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let bx = if case == "1" { paper::case_i_box() } else { paper::case_ii_box() };
    let opt = find_optimum(&lp, &bx, &OptimumSearch { step: [0.25; 3], ..Default::default() }).unwrap();
    println!("optimum {:?} {}", opt.gains, opt.ise);
    let algs: Vec<Algorithm> = match std::env::var("ALGS").as_deref() {
        Ok("e") => vec![Algorithm::Emtd3],
        Ok("et") => vec![Algorithm::Emtd3, Algorithm::Td3],
        _ => vec![Algorithm::Emtd3, Algorithm::Td3, Algorithm::Sac],
    };
    for alg in algs {
        let mut ratios = vec![];
        let t0 = Instant::now();
        for seed in 0..n {
            let base = if case == "1" { TuneConfig::case_i() } else { TuneConfig::case_ii() };
            let mut cfg = TuneConfig { interactions: inter, ..base.with_algorithm(alg) };
            let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
            if let Some(v) = env("GAMMA") {
                cfg.agent.gamma = v;
            }
            if let Some(v) = env("ALR") {
                cfg.agent.actor_lr = v;
            }
            if let Some(v) = env("CLR") {
                cfg.agent.critic_lr = v;
            }
            if let Some(v) = env("WARM") {
                cfg.agent.warmup_steps = v as u64;
            }
            if let Some(v) = env("TAU") {
                cfg.agent.tau = v;
            }
            if let Some(v) = env("RPE") {
                cfg.env.runs_per_episode = v as usize;
            }
            if let Some(v) = env("PEN") {
                cfg.env.divergence_penalty = v;
            }
            if env("HANDOFF").is_some() {
                cfg.agent.handoff = emtd3::HandOff::TrainDuringWarmup;
            }
            if let Some(v) = env("NOISE") {
                cfg.agent.exploration_noise = rl_core::Schedule::Exponential {
                    start: v,
                    decay: env("DECAY").unwrap_or(0.005),
                    floor: env("FLOOR").unwrap_or(0.0),
                };
            }
            let r = tune(&lp, &bx, &cfg, seed).unwrap();
            ratios.push(r.ise / opt.ise);
            let best = r.best_explored().unwrap();
            println!(
                "  {} seed {seed}: gains {:.3?} ratio {:.4}  best explored ratio {:.4}",
                alg.name(),
                r.gains,
                r.ise / opt.ise,
                best.1 / opt.ise
            );
        }
        ratios.sort_by(f64::total_cmp);
        println!(
            "{}: median {:.4} max {:.4}  ({:.2} s per run)",
            alg.name(),
            ratios[ratios.len() / 2],
            ratios[ratios.len() - 1],
            t0.elapsed().as_secs_f64() / n as f64
        );
    }
}
