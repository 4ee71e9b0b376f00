//! Temporary: trace one run.
use emtd3::{Algorithm, TuneConfig, tune};
use pid_plant::paper;
fn main() {
    let lp = paper::closed_loop().unwrap();
    let seed: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut cfg =
        TuneConfig { interactions: 1000, eval_every: 10, ..TuneConfig::case_i().with_algorithm(Algorithm::Emtd3) };
    if std::env::var("HANDOFF").is_ok() {
        cfg.agent.handoff = emtd3::HandOff::TrainDuringWarmup;
    }
    let r = tune(&lp, &paper::case_i_box(), &cfg, seed).unwrap();
    for (i, ise) in r.learning_curve.iter().step_by(5) {
        print!("{i}:{:.0} ", ise);
    }
    println!();
    for t in (0..1000).step_by(50) {
        println!("t={t} explored {:.2?} ise {:.0}", r.explored[t], r.explored_ise[t]);
    }
}
