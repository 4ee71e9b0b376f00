//! The pretrained tuner: features, the family environment, training (determinism, checkpoints),
//! the policy file, `pretrained::tune` and the embedded policy on plants it never saw.

use emtd3::Emtd3Error;
use emtd3::pretrained::*;
use pid_plant::{
    ClosedLoop, DelayRounding, DiscretePlant, Discretisation, GainBox, PidOptions, PlantError, Profile, Saturation,
    TransferFunction,
};
use pid_tune::family::{BumpScales, Family, LoopRule, Member};
use pid_tune::{Grid, NelderMeadOptions, OptimumSearch, find_optimum};
use rand::SeedableRng;
use rl_core::Env;

fn member() -> Member {
    Member::new(2.0, 30.0, 8.0, 6.0, 5.0).unwrap()
}

fn family_loop(m: &Member) -> (ClosedLoop, BumpScales) {
    let test = m.bump_test().unwrap();
    (LoopRule::default().closed_loop(m, &test).unwrap(), BumpScales::of(&test).unwrap())
}

/// A small, quick training configuration (updates start at once).
fn small(interactions: u64, runs: usize) -> FamilyTrainingConfig {
    let mut c = if runs == 1 {
        FamilyTrainingConfig::one_run(interactions)
    } else {
        FamilyTrainingConfig::several_runs(interactions, runs)
    };
    c.envs = 4;
    c.agent.batch_size = 8;
    c.agent.hidden = vec![16, 16];
    c
}

#[test]
fn the_bump_block_is_the_normalised_step_response_averaged_over_windows() {
    // K e^{−θs}/(τs + 1): y(t)/K = 1 − e^{−(t−θ)/τ} after θ. Window means by quadrature.
    let m = Member::new(3.0, 12.0, 0.0, 4.0, 6.0).unwrap();
    let (lp, scales) = family_loop(&m);
    let test = m.bump_test().unwrap();
    let f = Features::default();
    let obs = FamilyEnv::first_observation(&f, &test, &scales, &lp).unwrap();
    let t63 = 4.0 + 12.0; // θ + τ
    assert!((scales.t63 / t63 - 1.0).abs() < 2e-3, "{}", scales.t63);
    let y = |t: f64| if t <= 4.0 { 0.0 } else { 1.0 - (-(t - 4.0) / 12.0).exp() };
    for j in 0..f.bump_points {
        let (a, b) = (j as f64 * 4.0 * scales.t63 / 24.0, (j + 1) as f64 * 4.0 * scales.t63 / 24.0);
        let mean = (0..1000).map(|i| y(a + (b - a) * (i as f64 + 0.5) / 1000.0)).sum::<f64>() / 1000.0;
        assert!((obs[j] - mean).abs() < 0.01, "window {j}: {} vs {mean}", obs[j]);
    }
    assert!((obs[24] - (6f64.log10() - 1.0)).abs() < 1e-9, "the headroom: {}", obs[24]);
}

#[test]
fn the_normalised_optimum_agrees_with_an_independent_grid_search() {
    let m = member();
    let (mut lp, scales) = family_loop(&m);
    let f = Features::default();
    let ours = normalised_optimum(&mut lp, &scales, &f, Effort::OPTIMUM).unwrap();
    // pid-plant's search on a linear grid in seconds, over a box around the answer.
    let g = ours.gains;
    let b = GainBox::new([0.5 * g.kp(), 0.5 * g.ti(), 0.0], [2.0 * g.kp(), 2.0 * g.ti(), 2.0 * g.td() + 1.0]).unwrap();
    let search = OptimumSearch { grid: Grid::Points(30_000), refine: Some(NelderMeadOptions::default()) };
    let theirs = find_optimum(&lp, &b, &search).unwrap();
    assert!((ours.ise / theirs.ise - 1.0).abs() < 1e-3, "{} vs {}", ours.ise, theirs.ise);
    // The training reference is a coarser search: above the optimum, and near it.
    let coarse = normalised_optimum(&mut lp, &scales, &f, Effort::REFERENCE).unwrap();
    assert!(coarse.ise >= ours.ise * (1.0 - 1e-9) && coarse.ise < 1.1 * ours.ise, "{}", coarse.ise / ours.ise);
    assert!(matches!(
        normalised_optimum(&mut lp, &scales, &f, Effort { grid: [1, 8, 8], polish: 0 }),
        Err(Emtd3Error::InvalidConfig { what: "effort grid", .. })
    ));
}

#[test]
fn an_episode_is_one_plant_and_its_return_is_minus_log_the_best_ratio() {
    let cfg = FamilyEnvConfig {
        runs_per_episode: 4,
        features: Features::default().with_run_points(8),
        ..FamilyEnvConfig::default()
    };
    let mut env = FamilyEnv::new(cfg).unwrap();
    let obs = env.reset(11).unwrap();
    assert_eq!(obs.len(), 25 + 2 * 8 + 8);
    assert!(obs[25..].iter().all(|&v| v == 0.0), "no run yet");
    // The same seed, the same plant.
    let (m, _, reference) = env.current().unwrap();
    let mut again = FamilyEnv::new(cfg).unwrap();
    assert_eq!(again.reset(11).unwrap(), obs);
    assert_eq!(again.current().unwrap().0, m);
    let actions = [[1.0, 0.0, 0.2], [0.5, 0.3, 0.1], [2.0, -1.0, 0.5], [1.2, 0.1, 0.25]];
    let (mut total, mut best) = (0.0, f64::INFINITY);
    for (k, a) in actions.iter().enumerate() {
        let step = env.step(a).unwrap();
        total += step.reward;
        best = best.min(step.info.ratio);
        assert_eq!(step.info.best_ratio, best);
        assert!((step.info.ratio - (step.info.ise / reference).min(100.0)).abs() < 1e-12);
        assert_eq!(step.terminated, k == 3);
        assert!(step.observation[25..].iter().any(|&v| v != 0.0), "the run block is filled");
        assert!(k == 0 || step.reward >= 0.0, "later runs only gain when they improve the best");
    }
    assert!((total + best.ln()).abs() < 1e-12, "{total} vs {}", -best.ln());
    // Several runs without a run block: refused by name.
    let bad = FamilyEnvConfig { runs_per_episode: 3, ..FamilyEnvConfig::default() };
    assert!(matches!(FamilyEnv::new(bad), Err(Emtd3Error::InvalidConfig { what: "features run_points", .. })));
    assert!(FamilyEnv::new(FamilyEnvConfig::default()).unwrap().step(&[0.0; 3]).is_err(), "step before reset");
}

#[test]
fn training_is_bit_identical_at_one_and_two_threads_and_across_a_checkpoint() {
    let cfg = small(96, 1);
    let train = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut t = FamilyTrainer::new(cfg.clone(), 5).unwrap();
            t.run(96, |_| {}).unwrap();
            t.policy().unwrap().network().clone()
        })
    };
    let one = train(1);
    assert_eq!(one, train(2));
    let mut t = FamilyTrainer::new(cfg.clone(), 5).unwrap();
    t.run(48, |_| {}).unwrap();
    let text = serde_json::to_string(&t.checkpoint().unwrap()).unwrap();
    let state: FamilyTrainerState = serde_json::from_str(&text).unwrap();
    let mut resumed = FamilyTrainer::resume(state).unwrap();
    resumed.run(48, |_| {}).unwrap();
    assert_eq!(resumed.policy().unwrap().network(), &one, "resumed from a checkpoint: the same bits");
    let mut other = FamilyTrainer::new(cfg, 6).unwrap();
    other.run(96, |_| {}).unwrap();
    assert_ne!(other.policy().unwrap().network(), &one, "another seed differs");
    // Progress survives a resume.
    let mut seen = 0;
    let state: FamilyTrainerState = serde_json::from_str(&text).unwrap();
    FamilyTrainer::resume(state).unwrap().run(48, |p| seen = p.episodes).unwrap();
    assert_eq!(seen, 96 / 4 * 4, "episodes counted across the checkpoint");
}

#[test]
fn bad_training_settings_are_refused_by_name() {
    let c = small(96, 1);
    for (bad, what) in [
        (FamilyTrainingConfig { envs: 0, ..c.clone() }, "envs"),
        (FamilyTrainingConfig { interactions: 97, ..c.clone() }, "interactions"),
        (FamilyTrainingConfig { interactions: 0, ..c.clone() }, "interactions"),
    ] {
        match FamilyTrainer::new(bad, 0) {
            Err(Emtd3Error::InvalidConfig { what: w, .. }) => assert_eq!(w, what),
            other => panic!("{what}: {other:?}"),
        }
    }
    for (bad, what) in [
        (Effort { grid: [4096; 3], polish: 0 }, "effort grid"),
        (Effort { grid: [1, 8, 8], polish: 0 }, "effort grid"),
        (Effort { grid: [8; 3], polish: 2_000_000 }, "effort polish"),
    ] {
        assert!(matches!(bad.validate(), Err(Emtd3Error::InvalidConfig { what: w, .. }) if w == what), "{bad:?}");
        let env = FamilyEnvConfig { reference: bad, ..FamilyEnvConfig::default() };
        assert!(matches!(FamilyEnv::new(env), Err(Emtd3Error::InvalidConfig { what: w, .. }) if w == what));
    }
    let rule = LoopRule { samples_per_t63: 0.5, ..LoopRule::default() };
    assert!(matches!(
        FamilyEnv::new(FamilyEnvConfig { loop_rule: rule, ..FamilyEnvConfig::default() }),
        Err(Emtd3Error::Tune(pid_tune::TuneError::InvalidParameter { name: "samples_per_t63", .. }))
    ));
    // A tampered checkpoint is refused by what is wrong with it.
    let mut t = FamilyTrainer::new(c.clone(), 0).unwrap();
    t.run(8, |_| {}).unwrap();
    let state = t.checkpoint().unwrap();
    for tamper in [
        (|s: &mut FamilyTrainerState| s.interactions = 100_000) as fn(&mut FamilyTrainerState),
        |s| s.interactions = 6,
        |s| s.episodes.push(1),
        |s| s.episodes[0] = 0,
        |s| s.recent = vec![1.0; 1001],
        |s| s.recent.push(f64::NAN),
    ] {
        let mut bad = state.clone();
        tamper(&mut bad);
        assert!(matches!(FamilyTrainer::resume(bad), Err(Emtd3Error::BadCheckpoint(_))));
    }
    // Counters that contradict each other: the agent's against the trainer's, the buffer's
    // transitions against the interactions.
    let mut bad = state.clone();
    bad.agent.counters.interactions += 2;
    assert!(matches!(FamilyTrainer::resume(bad), Err(Emtd3Error::BadCheckpoint(m)) if m.contains("interaction count")));
    let mut bad = state.clone();
    let (od, cap) =
        (rl_core::ReplayBuffer::observation_dim(&state.buffer), rl_core::ReplayBuffer::capacity(&state.buffer));
    bad.buffer = rl_core::UniformReplay::new(cap, od, 3).unwrap();
    assert!(matches!(FamilyTrainer::resume(bad), Err(Emtd3Error::BadCheckpoint(m)) if m.contains("replay buffer")));
    // Stepping past an episode's last run is refused.
    let mut env = FamilyEnv::new(FamilyEnvConfig::default()).unwrap();
    env.reset(0).unwrap();
    env.step(&[0.0; 3]).unwrap();
    assert!(env.step(&[0.0; 3]).is_err());
    // Mid-episode checkpoints are refused.
    let mut t = FamilyTrainer::new(small(96, 3), 0).unwrap();
    t.run(4, |_| {}).unwrap();
    assert!(matches!(t.checkpoint(), Err(Emtd3Error::BadCheckpoint(_))));
}

#[test]
fn a_policy_file_is_validated_before_it_runs() {
    let p = PretrainedPolicy::embedded().unwrap();
    let text = serde_json::to_string(&p).unwrap();
    assert_eq!(PretrainedPolicy::from_json(&text).unwrap(), p, "a round trip");
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut w = v.clone();
        f(&mut w);
        PretrainedPolicy::from_json(&w.to_string())
    };
    // A validation error prints its cause once, not inside serde's message.
    let m = edit(&|w| w["env"]["features"]["bump_points"] = 12.into()).unwrap_err().to_string();
    assert_eq!(m.matches("bad pretrained policy").count(), 1, "{m}");
    for (what, result) in [
        ("version", edit(&|w| w["version"] = 99.into())),
        ("an unknown field", edit(&|w| w["extra"] = 1.into())),
        ("the input width", edit(&|w| w["env"]["features"]["bump_points"] = 12.into())),
        ("a non-finite weight", edit(&|w| w["network"]["params"][0] = serde_json::Value::Null)),
        ("an absurd weight", edit(&|w| w["network"]["params"][3] = 1e300.into())),
        ("a bad range", edit(&|w| w["env"]["features"]["kp"][0] = (-1.0).into())),
    ] {
        assert!(matches!(result, Err(Emtd3Error::BadPolicy(_))), "{what}: {result:?}");
    }
    let mut network = p.network().clone();
    network.params[5] = f64::NAN;
    assert!(matches!(PretrainedPolicy::new(*p.env(), network, p.training().clone()), Err(Emtd3Error::BadPolicy(_))));
    v["training"]["seed"] = 7.into();
    assert!(PretrainedPolicy::from_json(&v.to_string()).is_ok(), "the record is not checked");
    assert!(p.act(&[0.0; 3]).is_err(), "a wrong-length observation");
    let mut obs = vec![0.5; p.env().features.observation_dim()];
    obs[3] = f64::NAN;
    assert!(p.act(&obs).is_err());
}

#[test]
fn tune_runs_exactly_its_budget_and_a_shorter_budget_is_a_prefix() {
    let policy = PretrainedPolicy::embedded().unwrap();
    let (lp, _) = family_loop(&member());
    let long = tune(&mut lp.clone(), &policy, &PretrainedOptions::new(1.0, 30)).unwrap();
    assert_eq!(long.experiments.len(), 30);
    // Every budget, including those that stop Nelder–Mead inside an expansion or a shrink.
    for budget in 1..=12 {
        let short = tune(&mut lp.clone(), &policy, &PretrainedOptions::new(1.0, budget)).unwrap();
        assert_eq!(short.experiments[..], long.experiments[..budget], "budget {budget}");
        assert_eq!(short.best, pid_tune::best_of(&short.experiments).unwrap());
    }
    let one = &long.experiments[0];
    assert_eq!(one.gains, policy.env().features.gains(&long.scales, long.proposal).unwrap());
    assert!(long.best.ise < one.ise, "the refinement improves on the proposal here");
    // The bump's size does not matter to a linear plant (only its sign and the limits).
    let half = tune(&mut lp.clone(), &policy, &PretrainedOptions::new(0.5, 1)).unwrap();
    assert!((half.experiments[0].ise / one.ise - 1.0).abs() < 1e-6);
}

#[test]
fn the_features_hardly_depend_on_the_bump_tests_sampling() {
    // The family's bump test (Δt = t/100) against the loop's own (Δt = T63/20) and a coarse one
    // (T63/8): the same plant, the same windows.
    let m = Member::new(1.0, 1.0, 0.0, 2.0, 5.0).unwrap(); // e^{−2s}/(s + 1)
    let f = Features::default();
    let fine = m.bump_test().unwrap();
    let scales = BumpScales::of(&fine).unwrap();
    let block = |dt: f64| {
        let g = m.transfer_function().unwrap();
        // The dead time exact (a real sensor samples the continuous output), not rounded.
        let p = DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let n = (20.0 * scales.t63 / dt) as usize;
        let test = pid_tune::identify::StepResponse::new(dt, 1.0, p.simulate(&vec![1.0; n])).unwrap();
        let mut out = vec![0.0; 25];
        f.bump_block(&test, &scales, 5.0, &mut out).unwrap();
        out
    };
    let mut reference = vec![0.0; 25];
    f.bump_block(&fine, &scales, 5.0, &mut reference).unwrap();
    // T63 = 3 s: Δt = 2/13 s ≈ T63/20 and 2/5 s ≈ T63/7.5, both whole samples of the dead time.
    for (dt, tol) in [(2.0 / 13.0, 0.006), (0.4, 0.02)] {
        let worst = block(dt).iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < tol, "Δt = {dt}: {worst}");
    }
}

#[test]
fn a_policy_that_sees_its_last_run_is_asked_again_after_each() {
    let mut t = FamilyTrainer::new(small(48, 3), 2).unwrap();
    t.run(48, |_| {}).unwrap();
    let policy = t.policy().unwrap();
    assert_eq!(policy.env().features.run_points, 16);
    let (lp, _) = family_loop(&member());
    let r = tune(&mut lp.clone(), &policy, &PretrainedOptions::new(1.0, 4)).unwrap();
    assert_eq!(r.experiments.len(), 4);
    // Its answers change with what it saw (it is not Nelder–Mead's simplex either: no fixed steps).
    assert_ne!(r.experiments[0].gains, r.experiments[1].gains);
    let short = tune(&mut lp.clone(), &policy, &PretrainedOptions::new(1.0, 2)).unwrap();
    assert_eq!(short.experiments[..], r.experiments[..2]);
}

#[test]
fn a_bump_test_unlike_the_familys_is_reported() {
    let policy = PretrainedPolicy::embedded().unwrap();
    let (lp, _) = family_loop(&member());
    assert!(tune(&mut lp.clone(), &policy, &PretrainedOptions::new(1.0, 1)).unwrap().outside_family.is_empty());
    // e^{−s}/(0.1s + 1): a dead time ten times the lag, five times the family's longest.
    let g = TransferFunction::fopdt(1.0, 0.1, 1.0).unwrap();
    let p = DiscretePlant::new(&g, 0.025, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let sat = Saturation::new(0.0, 10.0).unwrap();
    let mut far = ClosedLoop::new(p, sat, PidOptions::default(), Profile::constant(1.0).unwrap(), 880).unwrap();
    let r = tune(&mut far, &policy, &PretrainedOptions::new(1.0, 1)).unwrap();
    assert!(!r.outside_family.is_empty());
    for o in &r.outside_family {
        assert!(o.value < o.range[0] - 0.02 || o.value > o.range[1] + 0.02, "{o:?}");
    }
}

#[test]
fn tune_refuses_bad_options_and_plants_it_cannot_scale_by_name() {
    let policy = PretrainedPolicy::embedded().unwrap();
    let (lp, _) = family_loop(&member());
    let name = |r: Result<PretrainedTune, Emtd3Error>| match r {
        // The options are the tuner's own (a configuration); the loop's headroom is the loop's;
        // the bump test's scales are pid-tune's.
        Err(Emtd3Error::InvalidConfig { what, .. }) => what,
        Err(Emtd3Error::Plant(PlantError::InvalidParameter { name, .. })) => name,
        Err(Emtd3Error::Tune(pid_tune::TuneError::InvalidParameter { name, .. })) => name,
        other => panic!("{other:?}"),
    };
    let o = PretrainedOptions::new(1.0, 5);
    assert_eq!(name(tune(&mut lp.clone(), &policy, &PretrainedOptions { budget: 0, ..o })), "budget");
    // A budget past the cap is refused before the bump test runs (it would record every run).
    assert_eq!(name(tune(&mut lp.clone(), &policy, &PretrainedOptions { budget: usize::MAX, ..o })), "budget");
    assert_eq!(name(tune(&mut lp.clone(), &policy, &PretrainedOptions { bump: f64::NAN, ..o })), "bump");
    assert_eq!(name(tune(&mut lp.clone(), &policy, &PretrainedOptions { simplex: [0.1, 0.0, 0.1], ..o })), "simplex");
    assert_eq!(name(tune(&mut lp.clone(), &policy, &PretrainedOptions { bump_samples: Some(1), ..o })), "bump_samples");
    // Too short a bump test to settle.
    assert_eq!(
        name(tune(&mut lp.clone(), &policy, &PretrainedOptions { bump_samples: Some(30), ..o })),
        "bump test drift"
    );
    // An integrating plant never settles.
    let g = TransferFunction::new(&[0.2], &[5.0, 1.0, 0.0]).unwrap().with_dead_time(3.0).unwrap();
    let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let mut int = ClosedLoop::new(
        p,
        Saturation::new(0.0, 5.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        400,
    )
    .unwrap();
    assert_eq!(name(tune(&mut int, &policy, &o)), "bump test drift");
    // Nor does an unstable one; the message names both, and the length of the record.
    let g = TransferFunction::new(&[0.2], &[5.0, -1.0]).unwrap();
    let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let mut unstable = ClosedLoop::new(
        p,
        Saturation::new(0.0, 5.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        400,
    )
    .unwrap();
    let m = tune(&mut unstable, &policy, &o).unwrap_err().to_string();
    assert!(m.contains("integrates or is unstable") && m.contains("record longer"), "{m}");
    // An actuator that cannot hold the setpoint.
    let p = DiscretePlant::new(
        &TransferFunction::fopdt(1.0, 10.0, 2.0).unwrap(),
        0.5,
        Discretisation::Zoh,
        DelayRounding::Exact,
    )
    .unwrap();
    let mut weak = ClosedLoop::new(
        p,
        Saturation::new(0.0, 0.8).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        400,
    )
    .unwrap();
    assert_eq!(name(tune(&mut weak, &policy, &PretrainedOptions::new(0.5, 3))), "headroom");
}

#[test]
fn the_embedded_policy_tunes_unseen_family_plants_near_their_optimum() {
    // Plants from a stream neither training nor docs/PRETRAINED.md's evaluation uses.
    let policy = PretrainedPolicy::embedded().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x005E_ED0F_7E57);
    let mut first = Vec::new();
    let mut tenth = Vec::new();
    for _ in 0..16 {
        let m = Family::sopdt().sample(&mut rng).unwrap();
        let (mut lp, scales) = family_loop(&m);
        let opt = normalised_optimum(&mut lp, &scales, &policy.env().features, Effort::OPTIMUM).unwrap();
        let r = tune(&mut lp, &policy, &PretrainedOptions::new(1.0, 10)).unwrap();
        first.push(r.experiments[0].ise / opt.ise);
        tenth.push(r.best.ise / opt.ise);
    }
    first.sort_by(f64::total_cmp);
    tenth.sort_by(f64::total_cmp);
    let (m1, m10) = (first[8], tenth[8]);
    // docs/PRETRAINED.md's targets for the median (measured there over 200 plants).
    assert!(m1 < 1.05, "median after one run {m1}");
    assert!(m10 < 1.02, "median after ten runs {m10}");
    assert!(first.iter().all(|r| r.is_finite() && *r >= 0.999), "{first:?}");
}
