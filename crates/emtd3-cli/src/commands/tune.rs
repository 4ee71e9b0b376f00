//! `emtd3 tune`: gains after a budget of closed-loop runs, by autotune, the pretrained policy,
//! EMTD3, TD3, SAC, Nelder–Mead or random search.

use crate::prelude::*;

pub(crate) fn tune(
    a: &LoopArgs,
    method: Method,
    budget: u64,
    seed: Option<u64>,
    start_with: StartWith,
    r: &RelayArgs,
) -> Result<(), Failure> {
    if matches!(start_with, StartWith::Relay) && !matches!(method, Method::Autotune) {
        return fail("--start", "relay", "only --method autotune starts from an experiment");
    }
    if let (StartWith::Bump, Some(flag)) = (start_with, r.given()) {
        return fail(flag, "", "needs a relay test: add --method autotune --start relay");
    }
    if seed.is_some() && matches!(method, Method::Autotune | Method::Pretrained | Method::NelderMead) {
        return fail("--seed", "", "this method draws nothing at random; --seed is for emtd3, td3, sac and random");
    }
    let seed = seed.unwrap_or(0);
    if budget == 0 || budget > pid_tune::MAX_BUDGET as u64 {
        return fail("--budget", budget, "from 1 to 1000000 closed-loop runs");
    }
    let n = usize::try_from(budget).or_else(|_| fail("--budget", budget, "too large"))?;
    let p = plant(a)?;
    let mut lp = closed_loop(a, &p)?;
    let start = Instant::now();
    let show = !a.json && std::io::stderr().is_terminal();
    let bar = indicatif::ProgressBar::new(budget);
    if !show {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    // Each method's name, gains, ISE, runs and box (the pretrained policy proposes from its own
    // range: no box).
    let (name, gains, ise, runs, b) = match method {
        Method::Autotune => {
            let b = gain_box(a, &p)?;
            let result = match start_with {
                StartWith::Bump => {
                    let bump = 0.1 * (lp.actuator().max() - lp.actuator().min());
                    autotune(&mut lp, &b, &AutotuneOptions::new(bump, n))
                        .or_else(|e| fail("--method", "autotune", e))?
                }
                StartWith::Relay => {
                    let o = relay_options(&lp, r);
                    autotune(&mut lp, &b, &AutotuneOptions::relay(o, n)).or_else(|e| relay_failure(&o, e))?
                }
            };
            ("autotune", result.best.gains, result.best.ise, result.experiments.len(), Some(b))
        }
        Method::Pretrained => {
            if a.gain_box.is_some() {
                return fail(
                    "--box",
                    "with --method pretrained",
                    "the pretrained policy proposes from its own range; --box is for the other methods",
                );
            }
            let policy =
                emtd3::pretrained::PretrainedPolicy::embedded().or_else(|e| fail("--method", "pretrained", e))?;
            let bump = 0.1 * (lp.actuator().max() - lp.actuator().min());
            let o = emtd3::pretrained::PretrainedOptions::new(bump, n);
            let result = emtd3::pretrained::tune(&mut lp, &policy, &o).or_else(|e| match e {
                emtd3::Emtd3Error::Tune(TuneError::InvalidParameter { name: "bump test drift", .. }) => {
                    let hint = "the policy needs a plant that settles after a bump; --method autotune does not";
                    fail("--method", "pretrained", format!("{e} ({hint})"))
                }
                e => fail("--method", "pretrained", e),
            })?;
            if !result.outside_family.is_empty() {
                eprintln!(
                    "warning: the bump test is unlike the policy's training plants ({} of its features outside their range): \
                     its gains are an extrapolation; compare with --method autotune",
                    result.outside_family.len()
                );
            }
            ("pretrained", result.best.gains, result.best.ise, result.experiments.len(), None)
        }
        Method::Emtd3 | Method::Td3 | Method::Sac => {
            let b = gain_box(a, &p)?;
            let mut cfg = TuneConfig { interactions: budget, ..TuneConfig::tuned_for_paper_loop() };
            cfg.agent.algorithm = match method {
                Method::Td3 => Algorithm::Td3,
                Method::Sac => Algorithm::Sac,
                _ => cfg.agent.algorithm,
            };
            let warmup = cfg.agent.algorithm.warmup();
            let r =
                emtd3::tune_with_progress(&lp, &b, &cfg, seed, |pr| bar.set_position(pr.interaction)).or_else(|e| {
                    match e {
                        emtd3::Emtd3Error::InvalidConfig { what: "warmup", .. } => fail(
                            "--budget",
                            budget,
                            format!(
                                "EMTD3 hands off to TD3 after a warm-up of {warmup} runs: give --budget above {warmup}"
                            ),
                        ),
                        emtd3::Emtd3Error::InvalidConfig { what: "batch_size", .. } => fail(
                            "--budget",
                            budget,
                            format!(
                                "the agent learns from minibatches of {} runs: give --budget {} or more",
                                cfg.agent.batch_size, cfg.agent.batch_size
                            ),
                        ),
                        e => fail("--method/--budget", format!("{} {budget}", cfg.agent.algorithm.name()), e),
                    }
                })?;
            (cfg.agent.algorithm.name(), r.gains, r.ise, r.explored.len(), Some(b))
        }
        Method::NelderMead => {
            let b = gain_box(a, &p)?;
            let (lo, hi) = (b.low(), b.high());
            // From the box centre, a tenth of the box (any positive step along a fixed axis).
            let step: [f64; 3] = core::array::from_fn(|i| (0.1 * (hi[i] - lo[i])).max(1e-9));
            let runs = search_loop(&mut lp, &b, b.centre(), step, n)?;
            let best = best_of(&runs)?;
            ("nelder-mead", best.gains, best.ise, runs.len(), Some(b))
        }
        Method::Random => {
            let b = gain_box(a, &p)?;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let (lo, hi) = (b.low(), b.high());
            let mut best = (f64::INFINITY, b.gains(b.centre())?);
            // Drawn in order, run 1024 at a time in SIMD lanes (the same ISEs as one by one).
            let (mut gains, mut ise) = (Vec::with_capacity(1024), vec![0.0; 1024]);
            let mut done = 0;
            while done < n {
                gains.clear();
                for _ in 0..(n - done).min(1024) {
                    let x: [f64; 3] =
                        core::array::from_fn(|i| if hi[i] > lo[i] { rng.random_range(lo[i]..=hi[i]) } else { lo[i] });
                    gains.push(b.gains(x)?);
                }
                lp.ise_batch(&gains, f64::INFINITY, &mut ise[..gains.len()])?;
                for (g, &v) in gains.iter().zip(&ise) {
                    if v < best.0 {
                        best = (v, *g);
                    }
                }
                done += gains.len();
                bar.set_position(done as u64);
            }
            ("random", best.1, best.0, n, Some(b))
        }
    };
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let edges = b.map(|b| {
        warn_edges(&b, gains);
        box_edges(&b, gains)
    });
    let m = robust::margins_of(&lp, gains);
    // An answer no engineer should commission says so: no control, or an unstable loop.
    if gains.kp() == 0.0 {
        eprintln!("warning: {name}'s best gains are Kp = 0, no control at all: a larger --budget, or widen --box");
    } else if m.as_ref().is_some_and(|m| !m.stable) {
        let other = if name == "autotune" { "" } else { ", or --method autotune" };
        eprintln!(
            "warning: {name}'s best gains close an unstable loop (its margins): its runs did not tell it from a \
             stabilising controller; a longer run (--samples: an unstable loop's error must grow within it), a larger \
             --budget{other}"
        );
    }
    let ise = ise * lp.dt(); // the integral, Σ e² Δt
    let v = json!({"method": name, "kp": gains.kp(), "ti": gains.ti(), "td": gains.td(), "ise": ise, "runs": runs,
                   "objective": {"kind": "ise", "value": ise}, "margins": robust::margins_json(m.as_ref()),
                   "seconds": seconds, "at_box_edge": edges, "dt": lp.dt(), "samples": lp.horizon()});
    print(a.json, v, || {
        out!("{}", loop_line(&lp));
        out!("{name}: {gains:.4}");
        out!("ISE {ise:.6} (Σ e² Δt) after {runs} closed-loop runs ({seconds:.2} s)");
        out!("margins {}", robust::margins_short(m.as_ref()));
    });
    plot(a, &mut lp, &[(name, gains)])
}
