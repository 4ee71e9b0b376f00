//! Every bad input to emtd3 gets its typed error, reachable from `tune()`; odd but valid loops
//! (an open-loop unstable plant) are tuned, not refused.

use emtd3::*;
use pid_plant::{
    ClosedLoop, DelayRounding, DiscretePlant, Discretisation, Disturbance, DisturbanceInput, GainBox, PidOptions,
    PlantError, Profile, Saturation, TransferFunction, paper,
};
use rl_core::{Env, RlError, Schedule};

fn quick() -> TuneConfig {
    TuneConfig { interactions: 100, ..TuneConfig::tuned_for_paper_loop() }
}

#[test]
fn learning_rates_that_only_train_noise_are_refused() {
    let c = Emtd3Config::tuned_for_paper_loop;
    for bad in [
        Emtd3Config { critic_lr: 1e6, ..c() },
        Emtd3Config { critic_lr: 0.0, ..c() },
        Emtd3Config { actor_lr: Schedule::Constant(1e6), ..c() },
        Emtd3Config { actor_lr: Schedule::Linear { start: 0.01, end: 50.0, steps: 100 }, ..c() },
        Emtd3Config { temperature: Temperature::Auto { initial: 1.0, target_entropy: None, lr: 10.0 }, ..c() },
    ] {
        assert!(matches!(bad.validate(), Err(Emtd3Error::InvalidConfig { .. })), "{bad:?}");
        let cfg = TuneConfig { agent: bad, ..quick() };
        assert!(matches!(
            tune(&paper::closed_loop().unwrap(), &paper::case_i_box(), &cfg, 0),
            Err(Emtd3Error::InvalidConfig { .. })
        ));
    }
    assert!(c().validate().is_ok());
    assert_eq!(MAX_LEARNING_RATE, 1.0);
}

#[test]
fn errors_from_every_layer_arrive_as_their_own_variant() {
    let lp = paper::closed_loop().unwrap();
    let b = paper::case_i_box();
    // rl-core's: a run too long to record.
    let long = TuneConfig { interactions: u64::MAX, ..quick() };
    assert!(matches!(
        tune(&lp, &b, &long, 0),
        Err(Emtd3Error::Rl(RlError::InvalidConfig { what: "interactions", .. }))
    ));
    // nn-lite's: networks too large to hold.
    let wide = TuneConfig { agent: Emtd3Config { hidden: vec![1 << 15, 1 << 15], ..quick().agent }, ..quick() };
    assert!(matches!(tune(&lp, &b, &wide, 0), Err(Emtd3Error::Nn(_))));
    // emtd3's own: an environment setting.
    let env = TuneConfig { env: PidEnvConfig { stride: 0, ..quick().env }, ..quick() };
    assert!(matches!(tune(&lp, &b, &env, 0), Err(Emtd3Error::InvalidConfig { what: "stride", .. })));
    // A replay buffer too large to allocate.
    let buffer = TuneConfig { agent: Emtd3Config { buffer_size: usize::MAX / 4, ..quick().agent }, ..quick() };
    assert!(matches!(
        tune(&lp, &b, &buffer, 0),
        Err(Emtd3Error::Rl(RlError::InvalidConfig { what: "replay capacity", .. }))
    ));
}

#[test]
fn an_open_loop_unstable_plant_with_a_load_is_tuned_not_refused() {
    // 1/(s − 0.2) with a 1 s dead time and a load step: without control it leaves ±1e12 (e^{0.2·150}).
    let tf = TransferFunction::new(&[1.0], &[1.0, -0.2]).unwrap().with_dead_time(1.0).unwrap();
    let plant = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let load = Disturbance { input: DisturbanceInput::PlantInput, profile: Profile::steps(0.0, &[(50, 0.5)]).unwrap() };
    let lp = ClosedLoop::new(
        plant,
        Saturation::new(-10.0, 10.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        200,
    )
    .unwrap()
    .with_disturbance(load);
    let b = GainBox::new([0.0; 3], [2.0, 20.0, 5.0]).unwrap();
    let mut env = PidTuningEnv::new(lp.clone(), b, PidEnvConfig::default()).unwrap();
    // The reference is the setpoint's energy, Σ y_sp² = 200.
    assert_eq!(env.reward_scale(), 1.0 / 200.0);
    assert!(env.reset(0).unwrap().iter().all(|v| v.is_finite()));
    let r = tune(&lp, &b, &quick(), 1).unwrap();
    assert!(r.ise.is_finite(), "the tuned loop is stable: {}", r.gains);
}

#[test]
fn a_loop_that_cannot_be_closed_or_scored_is_refused_with_its_cause() {
    // A zero plant cannot be built at all.
    assert!(matches!(TransferFunction::new(&[0.0, 0.0], &[1.0, 1.0]), Err(PlantError::ZeroNumerator)));
    // A setpoint of zero with no disturbance has nothing to score against.
    let lp = ClosedLoop::new(
        paper::closed_loop().unwrap().plant().clone(),
        Saturation::new(-1.0, 1.0).unwrap(),
        PidOptions::default(),
        Profile::constant(0.0).unwrap(),
        50,
    )
    .unwrap();
    assert!(matches!(
        PidTuningEnv::new(lp, paper::case_i_box(), PidEnvConfig::default()),
        Err(Emtd3Error::InvalidConfig { what: "the loop's ISE without control", .. })
    ));
    // NaN gains in an evaluation are the box's error, not silently floored.
    let mut env =
        PidTuningEnv::new(paper::closed_loop().unwrap(), paper::case_i_box(), PidEnvConfig::default()).unwrap();
    assert!(matches!(
        env.evaluate([1.0, f64::NAN, 1.0]),
        Err(Emtd3Error::Plant(PlantError::InvalidGain { name: "ti", .. }))
    ));
}

/// A replay buffer of its own whose batches come out short.
struct ShortBatches(usize, usize);

impl rl_core::ReplayBuffer for ShortBatches {
    fn observation_dim(&self) -> usize {
        self.0
    }
    fn action_dim(&self) -> usize {
        self.1
    }
    fn len(&self) -> usize {
        100
    }
    fn capacity(&self) -> usize {
        100
    }
    fn push(&mut self, _: rl_core::Transition<'_>) -> rl_core::Result<()> {
        Ok(())
    }
    fn sample(&self, batch_size: usize, _: &mut dyn rand::Rng, batch: &mut rl_core::Batch) -> rl_core::Result<()> {
        batch.resize(batch_size, self.0, self.1);
        batch.actions.truncate(batch_size * self.1 - 1);
        Ok(())
    }
}

#[test]
fn an_update_checks_the_buffer_widths_and_the_batch_lengths() {
    use rl_core::{Agent, ReplayBuffer, Transition};
    for cfg in [Emtd3Config::table_ii_case_i(), Emtd3Config::tuned_for_paper_loop()] {
        let mut agent = Emtd3::new(cfg, 2, 1, 0).unwrap();
        // A buffer of other widths than the agent's.
        let mut wide = rl_core::UniformReplay::new(10, 3, 1).unwrap();
        let t = Transition {
            observation: &[0.0; 3],
            action: &[0.0],
            reward: 0.0,
            next_observation: &[0.0; 3],
            terminated: false,
        };
        wide.push(t).unwrap();
        let r = agent.update(&wide);
        assert!(
            matches!(r, Err(RlError::Length { context: "Emtd3::update buffer observation_dim", expected: 2, got: 3 })),
            "{r:?}"
        );
        let narrow = rl_core::UniformReplay::new(10, 2, 2).unwrap();
        let r = agent.update(&narrow);
        assert!(matches!(r, Err(RlError::Length { context: "Emtd3::update buffer action_dim", .. })), "{r:?}");
        // A buffer of the right widths whose batch is one action short.
        let r = agent.update(&ShortBatches(2, 1));
        assert!(matches!(r, Err(RlError::Length { context: "Emtd3::update batch actions", .. })), "{r:?}");
    }
}

#[test]
fn a_checkpoint_with_a_counter_past_counters_max_is_refused() {
    use rl_core::Checkpoint;
    let mut agent = Emtd3::new(Emtd3Config::table_ii_case_i(), 2, 1, 0).unwrap();
    for edit in [
        (|c: &mut Counters| c.interactions = u64::MAX) as fn(&mut Counters),
        |c| c.updates = Counters::MAX + 1,
        |c| c.stochastic_actor_updates = u64::MAX,
        |c| c.deterministic_actor_updates = u64::MAX,
    ] {
        let mut state = agent.checkpoint();
        edit(&mut state.counters);
        let err = Emtd3Error::from(agent.restore(state).unwrap_err());
        assert!(matches!(err, Emtd3Error::BadCheckpoint(_)), "{err:?}");
    }
    let mut state = agent.checkpoint();
    state.counters.interactions = Counters::MAX;
    assert!(agent.restore(state).is_ok());
}

#[test]
fn a_batch_size_above_max_batch_size_is_refused() {
    let c = Emtd3Config::table_ii_case_i;
    let r = Emtd3Config { batch_size: MAX_BATCH_SIZE + 1, ..c() }.validate();
    assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "batch_size", .. })), "{r:?}");
    assert!(Emtd3Config { batch_size: MAX_BATCH_SIZE, ..c() }.validate().is_ok());
}

#[test]
fn scheduled_temperatures_and_noises_are_checked_at_their_end() {
    let c = Emtd3Config::table_ii_case_i;
    let falling = Schedule::Linear { start: 1.0, end: -0.5, steps: 100 };
    let r = Emtd3Config { temperature: Temperature::Scheduled(falling), ..c() }.validate();
    assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "temperature", .. })), "{r:?}");
    let r = Emtd3Config { exploration_noise: falling, ..c() }.validate();
    assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "exploration_noise", .. })), "{r:?}");
    let to_zero = Schedule::Linear { start: 1.0, end: 0.0, steps: 100 };
    assert!(Emtd3Config { temperature: Temperature::Scheduled(to_zero), ..c() }.validate().is_ok());
}

#[test]
fn a_family_trainer_that_could_never_update_is_refused() {
    use emtd3::pretrained::FamilyTrainingConfig;
    let mut cfg = FamilyTrainingConfig::one_run(1000);
    cfg.agent.buffer_size = 64; // below the batch of 128
    let r = cfg.validate();
    assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "batch_size", .. })), "{r:?}");
    cfg.agent.buffer_size = 128;
    assert!(cfg.validate().is_ok());
    // The preset's buffer holds a batch even for a short run.
    assert!(FamilyTrainingConfig::one_run(8).validate().is_ok());
}

#[test]
fn a_trainer_checkpoint_with_impossible_episode_counts_is_refused() {
    use emtd3::pretrained::{FamilyTrainer, FamilyTrainingConfig};
    let t = FamilyTrainer::new(FamilyTrainingConfig { envs: 2, ..FamilyTrainingConfig::one_run(8) }, 0).unwrap();
    let good = t.checkpoint().unwrap();
    let mut state = good.clone();
    state.finished = u64::MAX;
    assert!(matches!(FamilyTrainer::resume(state), Err(Emtd3Error::BadCheckpoint(_))));
    let mut state = good.clone();
    state.episodes[1] = u64::MAX;
    assert!(matches!(FamilyTrainer::resume(state), Err(Emtd3Error::BadCheckpoint(_))));
    assert!(FamilyTrainer::resume(good).is_ok());
}

#[test]
fn a_family_step_with_a_nan_action_is_refused() {
    use emtd3::pretrained::{FamilyEnv, FamilyEnvConfig};
    let mut env = FamilyEnv::new(FamilyEnvConfig::default()).unwrap();
    env.reset(3).unwrap();
    for (i, a) in [[f64::NAN, 0.0, 0.2], [1.0, f64::NEG_INFINITY, 0.2], [1.0, 0.0, f64::NAN]].iter().enumerate() {
        let r = env.step(a);
        assert!(
            matches!(r, Err(RlError::NonFinite { context: "FamilyEnv::step action", index, .. }) if index == i),
            "{r:?}"
        );
    }
    assert!(env.step(&[1.0, 0.0, 0.2]).is_ok(), "the episode is still at its first run");
}

#[test]
fn an_effort_beyond_max_effort_points_is_refused_before_allocating() {
    use emtd3::pretrained::{Effort, Features, normalised_optimum};
    use pid_tune::family::{BumpScales, LoopRule, Member};
    let m = Member::new(2.0, 10.0, 3.0, 2.0, 5.0).unwrap();
    let test = m.bump_test().unwrap();
    let scales = BumpScales::of(&test).unwrap();
    let mut lp = LoopRule::default().closed_loop(&m, &test).unwrap();
    let huge = Effort { grid: [4096, 4096, 4096], polish: 0 };
    let r = normalised_optimum(&mut lp, &scales, &Features::default(), huge);
    assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "effort grid", .. })), "{r:?}");
    let long = Effort { grid: [2, 2, 2], polish: 2_000_000 };
    let r = normalised_optimum(&mut lp, &scales, &Features::default(), long);
    assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "effort polish", .. })), "{r:?}");
}

#[test]
fn a_network_error_carried_through_the_training_loop_is_matched_as_nn() {
    // A custom agent's NnError, boxed by rl_core, comes out as Emtd3Error::Nn (it stayed
    // Rl(Agent(..)), unmatchable by its variant).
    let inner = nn_lite::NnError::InvalidConfig { what: "lr", value: -1.0, expected: "finite and >= 0" };
    let e = Emtd3Error::from(RlError::Agent(Box::new(inner)));
    assert!(matches!(e, Emtd3Error::Nn(nn_lite::NnError::InvalidConfig { what: "lr", .. })), "{e:?}");
    let plant = PlantError::InvalidGain { name: "kp", value: f64::NAN };
    assert!(matches!(
        Emtd3Error::from(RlError::Env(Box::new(plant))),
        Emtd3Error::Plant(PlantError::InvalidGain { .. })
    ));
    let other: Box<dyn std::error::Error + Send + Sync> = "another crate's".into();
    assert!(matches!(Emtd3Error::from(RlError::Agent(other)), Emtd3Error::Rl(RlError::Agent(_))));
}

#[test]
fn agent_widths_that_overflow_are_refused() {
    for (od, ad) in [(usize::MAX, 1), (1, usize::MAX), (1, usize::MAX / 2 + 1)] {
        let r = Emtd3::new(Emtd3Config::tuned_for_paper_loop(), od, ad, 0);
        assert!(matches!(r, Err(Emtd3Error::InvalidConfig { what: "observation_dim + action_dim", .. })), "{od} {ad}");
    }
}
