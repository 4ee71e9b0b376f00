//! Temporary: EMTD3 over seeds with env-var overrides.
use emtd3::{Algorithm, TuneConfig, tune};
use pid_plant::paper;
use rayon::prelude::*;
fn main() {
    let lp = paper::closed_loop().unwrap();
    let a: Vec<String> = std::env::args().collect();
    let case = a.get(1).map(|s| s.as_str()).unwrap_or("1");
    let n: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let alg = match a.get(3).map(|s| s.as_str()) {
        Some("td3") => Algorithm::Td3,
        Some("sac") => Algorithm::Sac,
        _ => Algorithm::Emtd3,
    };
    let bx = if case == "1" { paper::case_i_box() } else { paper::case_ii_box() };
    let opt = 797.4880746225334;
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let mut cfg = TuneConfig::tuned().with_algorithm(alg);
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
    if let Some(v) = env("PRE") {
        cfg.agent.pre_activation_penalty = v;
    }
    if let Some(v) = env("Z0") {
        cfg.agent.pre_activation_threshold = v;
    }
    if let Some(v) = env("N") {
        cfg.interactions = v as usize;
    }
    if let Some(v) = env("BATCH") {
        cfg.agent.batch_size = v as usize;
    }
    if let Some(v) = env("HID") {
        cfg.agent.hidden = vec![v as usize; 2];
    }
    if env("CTANH").is_some() {
        cfg.agent.critic_activation = nn_lite::Activation::Tanh;
    }
    if env("ATANH").is_some() {
        cfg.agent.actor_activation = nn_lite::Activation::Tanh;
    }
    if env("AVG").is_some() {
        cfg.agent.deterministic_policy = emtd3::DeterministicPolicy::Averaged;
    }
    if let Some(v) = env("TAU") {
        cfg.agent.tau = v;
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
    if let Some(v) = env("BINC") {
        cfg.agent.temperature = emtd3::Temperature::Scheduled(rl_core::Schedule::InverseLinear {
            start: env("BETA").unwrap_or(2.0),
            increment: v,
        });
    }
    if let Some(v) = env("RPE") {
        cfg.env.runs_per_episode = v as usize;
    }
    if let Some(v) = env("LRDECAY") {
        cfg.agent.actor_lr_schedule = Some(rl_core::Schedule::Linear {
            start: cfg.agent.actor_lr,
            end: cfg.agent.actor_lr * v,
            steps: cfg.interactions as u64,
        });
    }
    let off = env("OFF").unwrap_or(0.0) as u64;
    let mut r: Vec<f64> = (off..off + n).into_par_iter().map(|s| tune(&lp, &bx, &cfg, s).unwrap().ise / opt).collect();
    r.sort_by(f64::total_cmp);
    let q = |p: f64| r[((r.len() - 1) as f64 * p).round() as usize];
    println!(
        "median {:.4} p90 {:.4} max {:.4}  within5 {}/{}",
        q(0.5),
        q(0.9),
        r[r.len() - 1],
        r.iter().filter(|&&x| x <= 1.05).count(),
        r.len()
    );
}
