//! Trains the pretrained tuner's policy over the SOPDT family (`docs/PRETRAINED.md`).
//!
//! ```text
//! cargo run --release --example train_family -- [--interactions N] [--seed S] [--envs E]
//!     [--algorithm emtd3|td3|sac] [--runs-per-episode N] [--actor-lr-end LR] [--out FILE]
//!     [--checkpoint FILE [--checkpoint-every N]] [--resume FILE]
//! ```
//!
//! Defaults: 200 000 interactions, seed 3 (the embedded policy's), 8 environments, EMTD3, one run per episode, the
//! policy written to `target/pretrained/sopdt-v1.json` (copy it to
//! `crates/emtd3/policies/sopdt-v1.json` to ship it). With `--checkpoint`, the whole trainer
//! (agent, replay buffer, environments' positions) is written every `--checkpoint-every`
//! interactions (default 50 000); `--resume` continues one bit-identically.

use std::path::PathBuf;
use std::time::Instant;

use emtd3::Algorithm;
use emtd3::pretrained::{FamilyTrainer, FamilyTrainerState, FamilyTrainingConfig};
use emtd3_lab::LabError;

fn main() {
    emtd3_lab::exit_on_error(run());
}

fn tune_err(e: emtd3::Emtd3Error) -> LabError {
    LabError::Tune(Box::new(e))
}

fn run() -> Result<(), LabError> {
    use lexopt::prelude::*;
    let (mut interactions, mut seed, mut envs, mut runs) = (200_000u64, 3u64, 8usize, 1usize);
    let mut algorithm = "emtd3".to_string();
    let mut actor_lr_end: Option<f64> = None;
    let mut out = PathBuf::from("target/pretrained/sopdt-v1.json");
    let (mut checkpoint, mut every, mut resume): (Option<PathBuf>, u64, Option<PathBuf>) = (None, 50_000, None);
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("interactions") => interactions = parser.value()?.parse()?,
            Long("seed") => seed = parser.value()?.parse()?,
            Long("envs") => envs = parser.value()?.parse()?,
            Long("runs-per-episode") => runs = parser.value()?.parse()?,
            Long("algorithm") => algorithm = parser.value()?.string()?,
            Long("actor-lr-end") => actor_lr_end = Some(parser.value()?.parse()?),
            Long("out") => out = parser.value()?.into(),
            Long("checkpoint") => checkpoint = Some(parser.value()?.into()),
            Long("checkpoint-every") => every = parser.value()?.parse()?,
            Long("resume") => resume = Some(parser.value()?.into()),
            Long("help") | Short('h') => {
                emtd3_lab::out!(
                    "usage: train_family [--interactions N] [--seed S] [--envs E] [--algorithm emtd3|td3|sac] \
                     [--runs-per-episode N] [--actor-lr-end LR] [--out FILE] [--checkpoint FILE [--checkpoint-every N]] [--resume FILE]"
                );
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let mut trainer = match &resume {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|source| LabError::Io { path: path.display().to_string(), source })?;
            let state: FamilyTrainerState =
                serde_json::from_str(&text).map_err(|e| tune_err(emtd3::Emtd3Error::BadCheckpoint(e.to_string())))?;
            FamilyTrainer::resume(state).map_err(tune_err)?
        }
        None => {
            let mut cfg = match runs {
                1 => FamilyTrainingConfig::one_run(interactions),
                n => FamilyTrainingConfig::several_runs(interactions, n),
            };
            cfg.envs = envs;
            if let Some(end) = actor_lr_end {
                // The actors' learning rate falls linearly to `end` over the run.
                let start = cfg.agent.actor_lr.value(0);
                cfg.agent.actor_lr = rl_core::Schedule::Linear { start, end, steps: interactions };
            }
            cfg.agent.algorithm = match algorithm.as_str() {
                "emtd3" => cfg.agent.algorithm,
                "td3" => Algorithm::Td3,
                "sac" => Algorithm::Sac,
                other => return Err(LabError::UnknownMethod(other.to_string())),
            };
            FamilyTrainer::new(cfg, seed).map_err(tune_err)?
        }
    };
    let total = trainer.config().interactions;
    eprintln!(
        "{} · {} environments · {} interactions · machine: {}",
        trainer.config().agent.algorithm.name(),
        trainer.config().envs,
        total,
        emtd3_lab::machine()
    );
    let bar = emtd3_lab::report::progress(total, "training");
    bar.set_position(trainer.interactions());
    let start = Instant::now();
    let begun = trainer.interactions();
    while trainer.interactions() < total {
        let chunk = match &checkpoint {
            Some(_) => every.max(1) - trainer.interactions() % every.max(1),
            None => total,
        };
        trainer
            .run(chunk, |p| {
                bar.set_position(p.interactions);
                bar.set_message(format!("median best ratio, last 1000 plants: {:.3}", p.recent_median_ratio));
            })
            .map_err(tune_err)?;
        if let Some(path) = &checkpoint {
            let state = trainer.checkpoint().map_err(tune_err)?;
            write_compact(path, &state)?;
        }
    }
    bar.finish();
    let secs = start.elapsed().as_secs_f64();
    let done = trainer.interactions() - begun;
    eprintln!("{done} interactions in {secs:.1} s: {:.0} interactions/s", done as f64 / secs);
    let policy = trainer.policy().map_err(tune_err)?;
    write_compact(&out, &policy)?;
    eprintln!("policy written to {}", out.display());
    Ok(())
}

/// One line of JSON (the policy's and the checkpoint's arrays are long).
fn write_compact(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), LabError> {
    let text =
        serde_json::to_string(value).map_err(|source| LabError::Json { path: path.display().to_string(), source })?;
    if let Some(dir) = path.parent() {
        emtd3_lab::ensure_dir(dir)?;
    }
    std::fs::write(path, text + "\n").map_err(|source| LabError::Io { path: path.display().to_string(), source })
}
