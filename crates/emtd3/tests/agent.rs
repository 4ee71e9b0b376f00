//! EMTD3, TD3 and SAC: learning, determinism, phases, delayed updates, checkpoints, errors.

use emtd3::*;
use rl_core::{
    ActMode, Agent, AgentExt, Checkpoint, Env, QuadraticBandit, ReplayBuffer, Schedule, TrainConfig, UniformReplay,
    train,
};

fn bandit() -> QuadraticBandit {
    QuadraticBandit::new(vec![0.0; 3], vec![1.0; 3], vec![0.2, 0.7, 0.45], 1).unwrap()
}

/// EMTD3 with a warm-up of `warmup` interactions and Table I's fresh hand-off.
fn emtd3(warmup: u64) -> Algorithm {
    Algorithm::Emtd3 { warmup, handoff: HandOff::Fresh }
}

fn small(algorithm: Algorithm) -> Emtd3Config {
    // The bandit is not the PID problem: ReLU critics (the library default) learn it in 400 steps.
    let cfg = Emtd3Config {
        hidden: vec![32, 32],
        critic_activation: nn_lite::Activation::Relu,
        ..Emtd3Config::tuned_for_paper_loop().with_algorithm(algorithm)
    };
    match algorithm {
        // Table II's β schedule is still 0.4 at t = 400, heavier than the bandit's rewards in
        // [−3, 0]: plain SAC learns its temperature instead.
        Algorithm::Sac => {
            Emtd3Config { temperature: Temperature::Auto { initial: 0.1, target_entropy: None, lr: 0.01 }, ..cfg }
        }
        _ => cfg,
    }
}

/// Trains on the bandit and returns the deterministic action's distance to the optimum.
fn learn(algorithm: Algorithm, seed: u64) -> f64 {
    let mut env = bandit();
    let mut agent = Emtd3::new(small(algorithm), 3, 3, seed).unwrap();
    let mut buf = UniformReplay::new(10_000, 3, 3).unwrap();
    let cfg = TrainConfig { interactions: 400, eval_every: 0, seed, ..Default::default() };
    train(&mut env, None, &mut agent, &mut buf, &cfg, |_| {}).unwrap();
    let a = agent.act_in(env.action_space(), &[0.0; 3], ActMode::Deterministic).unwrap();
    a.iter().zip(env.optimum()).map(|(x, o)| (x - o).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn every_algorithm_learns_the_quadratic_bandit() {
    // Over five seeds, not one: a single seed's distance varies by ±0.02 around the median.
    for alg in [emtd3(40), Algorithm::Td3, Algorithm::Sac] {
        let mut d: Vec<f64> = (0..5).map(|seed| learn(alg, seed)).collect();
        d.sort_by(f64::total_cmp);
        assert!(d[2] < 0.05 && d[4] < 0.1, "{}: distances {d:?}", alg.name());
    }
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let cfg = TuneConfig { interactions: 120, ..TuneConfig::tuned_for_paper_loop() };
    let lp = pid_plant::paper::closed_loop().unwrap();
    let run = |seed| tune(&lp, &pid_plant::paper::case_i_box(), &cfg, seed).unwrap();
    let (a, b) = (run(5), run(5));
    assert_eq!(a, b);
    assert!(a.gains.to_array().iter().zip(b.gains.to_array()).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_ne!(a.explored, run(6).explored);
}

fn push(buf: &mut UniformReplay, env: &mut QuadraticBandit, agent: &mut Emtd3, obs: &mut Vec<f64>) {
    let (mut u, mut a) = ([0.0; 3], [0.0; 3]);
    let step = rl_core::interact(env, agent, buf, obs, &mut u, &mut a).unwrap();
    *obs = step.observation;
}

#[test]
fn the_phase_switches_exactly_at_the_warm_up_boundary() {
    let cfg = Emtd3Config { policy_delay: 2, ..small(emtd3(5)) };
    let mut agent = Emtd3::new(cfg, 3, 3, 0).unwrap();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for t in 0..12u64 {
        assert_eq!(agent.phase(), if t < 5 { Phase::Stochastic } else { Phase::Deterministic }, "acting at t = {t}");
        push(&mut buf, &mut env, &mut agent, &mut obs);
        let stats = agent.update(&buf).unwrap();
        // The update after interaction t belongs to the same time-step.
        assert_eq!(stats.temperature.is_some(), t < 5, "update after t = {t}");
    }
    assert_eq!(agent.counters().stochastic_actor_updates, 5);
    // Deterministic-actor steps at t = 6, 8, 10 (t ≥ 5 and t % 2 == 0).
    assert_eq!(agent.counters().deterministic_actor_updates, 3);
}

#[test]
fn td3_updates_its_actor_every_d_steps() {
    for d in [1u64, 2, 3, 5] {
        let cfg = Emtd3Config { policy_delay: d, ..small(Algorithm::Td3) };
        let mut agent = Emtd3::new(cfg, 3, 3, 1).unwrap();
        let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
        for t in 0..30u64 {
            push(&mut buf, &mut env, &mut agent, &mut obs);
            let before = agent.counters().deterministic_actor_updates;
            let stats = agent.update(&buf).unwrap();
            assert_eq!(
                agent.counters().deterministic_actor_updates - before,
                u64::from(t % d == 0),
                "d = {d}, t = {t}"
            );
            assert_eq!(stats.actor_loss.is_some(), t % d == 0);
        }
        assert_eq!(agent.counters().deterministic_actor_updates, 30u64.div_ceil(d));
        assert_eq!(agent.counters().stochastic_actor_updates, 0);
    }
}

#[test]
fn sac_never_leaves_the_entropy_phase_and_auto_temperature_moves() {
    let cfg = Emtd3Config {
        temperature: Temperature::Auto { initial: 1.0, target_entropy: None, lr: 0.01 },
        ..small(Algorithm::Sac)
    };
    let mut agent = Emtd3::new(cfg, 3, 3, 2).unwrap();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for _ in 0..50 {
        push(&mut buf, &mut env, &mut agent, &mut obs);
        agent.update(&buf).unwrap();
    }
    assert_eq!(agent.phase(), Phase::Stochastic);
    assert_eq!(agent.counters().deterministic_actor_updates, 0);
    assert_ne!(agent.temperature(0), 1.0);
}

#[test]
fn a_checkpoint_resumes_bit_identically() {
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(1000, 3, 3).unwrap(), vec![0.0; 3]);
    let cfg = small(emtd3(30));
    let mut agent = Emtd3::new(cfg.clone(), 3, 3, 4).unwrap();
    for _ in 0..25 {
        push(&mut buf, &mut env, &mut agent, &mut obs);
        agent.update(&buf).unwrap();
    }
    // Through JSON, as a file on disk would be.
    let text = serde_json::to_string(&agent.checkpoint()).unwrap();
    let mut resumed = Emtd3::new(cfg, 3, 3, 99).unwrap();
    resumed.restore(serde_json::from_str(&text).unwrap()).unwrap();
    let (mut env2, mut buf2, mut obs2) = (env.clone(), buf.clone(), obs.clone());
    for _ in 0..20 {
        // Across the hand-off at 30.
        push(&mut buf, &mut env, &mut agent, &mut obs);
        push(&mut buf2, &mut env2, &mut resumed, &mut obs2);
        let (s1, s2) = (agent.update(&buf).unwrap(), resumed.update(&buf2).unwrap());
        assert_eq!(s1, s2);
    }
    assert_eq!(
        serde_json::to_string(&agent.checkpoint()).unwrap(),
        serde_json::to_string(&resumed.checkpoint()).unwrap()
    );
    assert_eq!(obs, obs2);
}

#[test]
fn a_mismatched_checkpoint_is_an_error() {
    /// The error a restore returned, unboxed to this crate's variant.
    fn restore_err(agent: &mut Emtd3, state: Emtd3State) -> Emtd3Error {
        Emtd3Error::from(agent.restore(state).expect_err("a mismatched checkpoint must be refused"))
    }
    let agent = Emtd3::new(small(emtd3(40)), 3, 3, 0).unwrap();
    let mut other = Emtd3::new(small(emtd3(40)), 3, 3, 1).unwrap();
    let before = serde_json::to_string(&other.checkpoint()).unwrap();
    let mut state = agent.checkpoint();
    state.critic_1.network = nn_lite::MlpConfig::new(&[6, 5, 1]).build(0).unwrap().state();
    assert!(matches!(restore_err(&mut other, state), Emtd3Error::BadCheckpoint(m) if m.contains("critic 1")));
    // Optimiser moments of the wrong length are refused here, not found later as a "divergence".
    let mut state = agent.checkpoint();
    state.stochastic_actor.optimiser = nn_lite::Adam::new(nn_lite::AdamConfig::new(0.01), 3).unwrap();
    assert!(matches!(restore_err(&mut other, state), Emtd3Error::BadCheckpoint(m) if m.contains("optimiser")));
    let mut state = agent.checkpoint();
    state.deterministic_actor.target = None;
    assert!(matches!(restore_err(&mut other, state), Emtd3Error::BadCheckpoint(m) if m.contains("target")));
    let mut state = agent.checkpoint();
    state.version = 1;
    assert!(matches!(restore_err(&mut other, state), Emtd3Error::BadCheckpoint(m) if m.contains("version")));
    // A TD3 checkpoint does not turn an EMTD3 agent into TD3, nor other widths into these.
    let td3 = Emtd3::new(small(Algorithm::Td3), 3, 3, 0).unwrap();
    assert!(
        matches!(restore_err(&mut other, td3.checkpoint()), Emtd3Error::BadCheckpoint(m) if m.contains("configuration"))
    );
    let wide = Emtd3::new(small(emtd3(40)), 4, 3, 0).unwrap();
    assert!(matches!(restore_err(&mut other, wide.checkpoint()), Emtd3Error::BadCheckpoint(m) if m.contains("dims")));
    // A refused restore leaves the agent as it was.
    assert_eq!(serde_json::to_string(&other.checkpoint()).unwrap(), before);
}

#[test]
fn a_divergence_reaches_the_caller_of_tune_as_its_own_variant() {
    let lp = pid_plant::paper::closed_loop().unwrap();
    // Rewards of −1e300 (a fixed scale and no cap to speak of): the critic's squared error overflows.
    let mut cfg = TuneConfig { interactions: 100, ..TuneConfig::tuned_for_paper_loop() };
    cfg.env = PidEnvConfig {
        reward_scale: RewardScale::Fixed(1e300),
        reward_shape: RewardShape::Linear,
        max_scaled_ise: 1e300,
        ..cfg.env
    };
    let err = tune(&lp, &pid_plant::paper::case_i_box(), &cfg, 0).unwrap_err();
    assert!(matches!(&err, Emtd3Error::Diverged { update: 0, what } if what.contains("critic 1")), "{err:?}");
}

#[test]
fn acting_deterministically_changes_nothing() {
    // Also at the moment an inherit-mean hand-off is due but has not happened yet.
    let cfg = Emtd3Config { ..small(Algorithm::Emtd3 { warmup: 4, handoff: HandOff::InheritMean }) };
    let mut agent = Emtd3::new(cfg, 3, 3, 3).unwrap();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for t in 0..8 {
        let before = serde_json::to_string(&agent.checkpoint()).unwrap();
        agent.act_vec(&obs, ActMode::Deterministic).unwrap();
        assert_eq!(serde_json::to_string(&agent.checkpoint()).unwrap(), before, "t = {t}");
        push(&mut buf, &mut env, &mut agent, &mut obs);
        if t != 3 {
            agent.update(&buf).unwrap(); // no update after t = 3: the hand-off is pending at t = 4
        }
    }
}

#[test]
fn divergence_stops_training_with_an_error_that_says_where() {
    let mut agent = Emtd3::new(small(Algorithm::Td3), 3, 3, 0).unwrap();
    let mut buf = UniformReplay::new(100, 3, 3).unwrap();
    // Transitions whose rewards overflow the critic's squared error.
    let (o, a) = ([0.1, 0.2, 0.3], [0.0, 0.5, -0.5]);
    for _ in 0..10 {
        let t = rl_core::Transition {
            observation: &o,
            action: &a,
            reward: -1e300,
            next_observation: &o,
            terminated: false,
        };
        buf.push(t).unwrap();
    }
    let msg = agent.update(&buf).unwrap_err().to_string();
    assert!(msg.contains("diverged at update 0") && msg.contains("critic 1 (line 19)"), "{msg}");
    // Nothing was changed by the refused step: the next update says the same.
    assert_eq!(agent.update(&buf).unwrap_err().to_string(), msg);
}

#[test]
fn bad_configurations_are_errors() {
    let c = Emtd3Config::table_ii_case_i;
    assert!(matches!(
        Emtd3Config { batch_size: 0, ..c() }.validate(),
        Err(Emtd3Error::InvalidConfig { what: "batch_size", .. })
    ));
    assert!(matches!(Emtd3Config { tau: 0.0, ..c() }.validate(), Err(Emtd3Error::InvalidConfig { what: "tau", .. })));
    assert!(matches!(Emtd3Config { tau: 1.5, ..c() }.validate(), Err(Emtd3Error::InvalidConfig { what: "tau", .. })));
    assert!(matches!(
        Emtd3Config { gamma: 1.01, ..c() }.validate(),
        Err(Emtd3Error::InvalidConfig { what: "gamma", .. })
    ));
    assert!(matches!(
        Emtd3Config { policy_delay: 0, ..c() }.validate(),
        Err(Emtd3Error::InvalidConfig { what: "policy_delay", .. })
    ));
    assert!(matches!(
        Emtd3Config { actor_lr: Schedule::Constant(f64::NAN), ..c() }.validate(),
        Err(Emtd3Error::InvalidConfig { what: "actor_lr", .. })
    ));
    assert!(matches!(Emtd3Config { hidden: vec![64, 0], ..c() }.validate(), Err(Emtd3Error::InvalidConfig { .. })));
    assert!(
        Emtd3Config { exploration_noise: Schedule::Exponential { start: 0.2, decay: 2.0, floor: 0.0 }, ..c() }
            .validate()
            .is_err()
    );
    assert!(matches!(c().validate_for(70), Err(Emtd3Error::InvalidConfig { what: "warmup", .. })));
    assert!(c().validate_for(71).is_ok());
    assert!(c().with_algorithm(Algorithm::Td3).validate_for(10).is_ok());
    // Configurations that cannot train: each refused with the setting named.
    let what = |r: emtd3::Result<()>| match r {
        Err(Emtd3Error::InvalidConfig { what, .. }) => what,
        other => panic!("{other:?}"),
    };
    assert_eq!(what(Emtd3Config { buffer_size: 1, ..c() }.validate()), "buffer_size");
    assert_eq!(what(Emtd3Config { hidden: vec![], ..c() }.validate()), "hidden layers");
    assert_eq!(what(Emtd3Config { log_std_bounds: (-1e300, 2.0), ..c() }.validate()), "log_std_bounds low");
    assert_eq!(what(Emtd3Config { log_std_bounds: (-20.0, 1e300), ..c() }.validate()), "log_std_bounds high");
    assert_eq!(what(c().with_algorithm(Algorithm::Emtd3 { warmup: 0, handoff: HandOff::Fresh }).validate()), "warmup");
    let lp = pid_plant::paper::closed_loop().unwrap();
    // A minibatch larger than the whole run (TD3's batch of 40 in 30 interactions).
    let tiny =
        TuneConfig { interactions: 30, agent: c().with_algorithm(Algorithm::Td3), ..TuneConfig::table_ii_case_i() };
    assert!(matches!(
        tune(&lp, &pid_plant::paper::case_i_box(), &tiny, 0),
        Err(Emtd3Error::InvalidConfig { what: "batch_size", .. })
    ));
    let short = TuneConfig { interactions: 50, ..TuneConfig::table_ii_case_i() };
    assert!(matches!(
        tune(&lp, &pid_plant::paper::case_i_box(), &short, 0),
        Err(Emtd3Error::InvalidConfig { what: "warmup", .. })
    ));
    let none = TuneConfig { interactions: 0, ..TuneConfig::table_ii_case_i() };
    assert!(matches!(
        tune(&lp, &pid_plant::paper::case_i_box(), &none, 0),
        Err(Emtd3Error::InvalidConfig { what: "interactions", .. })
    ));
    assert!(Emtd3::new(c(), 0, 3, 0).is_err());
}

#[test]
fn acting_checks_its_inputs() {
    let mut agent = Emtd3::new(small(emtd3(40)), 3, 3, 0).unwrap();
    let mut a = [0.0; 3];
    assert!(agent.act(&[0.0; 2], ActMode::Explore, &mut a).is_err());
    assert!(agent.act(&[0.0, f64::NAN, 0.0], ActMode::Deterministic, &mut a).is_err());
    let empty = UniformReplay::new(10, 3, 3).unwrap();
    assert!(empty.is_empty());
    assert!(agent.update(&empty).is_err());
}

#[test]
fn train_during_warmup_hand_off_also_trains_the_deterministic_actor() {
    let cfg =
        Emtd3Config { policy_delay: 2, ..small(Algorithm::Emtd3 { warmup: 10, handoff: HandOff::TrainDuringWarmup }) };
    let mut agent = Emtd3::new(cfg, 3, 3, 0).unwrap();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for _ in 0..10 {
        push(&mut buf, &mut env, &mut agent, &mut obs);
        agent.update(&buf).unwrap();
    }
    assert_eq!(agent.phase(), Phase::Deterministic);
    assert_eq!(agent.counters().stochastic_actor_updates, 10);
    assert_eq!(agent.counters().deterministic_actor_updates, 5, "t = 0, 2, 4, 6, 8");
}

#[test]
fn the_averaged_policy_answers_with_the_target_actor() {
    let run = |policy, tau| {
        let cfg = Emtd3Config { deterministic_policy: policy, tau, policy_delay: 1, ..small(Algorithm::Td3) };
        let mut agent = Emtd3::new(cfg, 3, 3, 7).unwrap();
        let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
        for _ in 0..15 {
            push(&mut buf, &mut env, &mut agent, &mut obs);
            agent.update(&buf).unwrap();
        }
        agent.act_vec(&[0.1, -0.2, 0.3], ActMode::Deterministic).unwrap()
    };
    let (online, averaged) = (run(DeterministicPolicy::Online, 0.006), run(DeterministicPolicy::Averaged, 0.006));
    assert_ne!(online, averaged, "a slow average lags the online actor");
    // With τ = 1 the target is the online actor after every (undelayed) actor step.
    assert_eq!(run(DeterministicPolicy::Online, 1.0), run(DeterministicPolicy::Averaged, 1.0));
}

/// `(checkpoint at the start, checkpoint after 16 interactions)` of a small EMTD3 agent.
fn trained_states(gamma: f64, policy: DeterministicPolicy) -> (Emtd3State, Emtd3State) {
    let cfg = Emtd3Config { gamma, deterministic_policy: policy, ..small(emtd3(6)) };
    let mut agent = Emtd3::new(cfg, 3, 3, 3).unwrap();
    let start = agent.checkpoint();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for _ in 0..16 {
        push(&mut buf, &mut env, &mut agent, &mut obs);
        agent.update(&buf).unwrap();
    }
    (start, agent.checkpoint())
}

#[test]
fn targets_nothing_reads_are_not_averaged() {
    let target = |n: &NetworkState| n.target.clone().unwrap();
    // γ = 0 with the online actor: no target is read, none is averaged.
    let (start, end) = trained_states(0.0, DeterministicPolicy::Online);
    assert_eq!(target(&end.critic_1), target(&start.critic_1));
    assert_eq!(target(&end.critic_2), target(&start.critic_2));
    assert_eq!(target(&end.deterministic_actor), target(&start.deterministic_actor));
    assert_ne!(end.critic_1.network, start.critic_1.network, "the critics did train");
    assert_ne!(end.deterministic_actor.network, start.deterministic_actor.network, "and the actor");
    // The averaged policy reads μ_φ2': it is averaged, the critics' targets still not.
    let (start, end) = trained_states(0.0, DeterministicPolicy::Averaged);
    assert_ne!(target(&end.deterministic_actor), target(&start.deterministic_actor));
    assert_eq!(target(&end.critic_1), target(&start.critic_1));
    // γ > 0 reads every target.
    let (start, end) = trained_states(0.99, DeterministicPolicy::Online);
    assert_ne!(target(&end.critic_1), target(&start.critic_1));
    assert_ne!(target(&end.deterministic_actor), target(&start.deterministic_actor));
}

#[test]
fn at_gamma_zero_the_targets_change_no_result() {
    // Two copies of one agent, one with every target network replaced by another network, train
    // on: with γ = 0 and the online actor nothing reads a target, so they stay equal bit for bit.
    for handoff in [HandOff::Fresh, HandOff::TrainDuringWarmup, HandOff::InheritMean] {
        let cfg = Emtd3Config {
            gamma: 0.0,
            deterministic_policy: DeterministicPolicy::Online,
            policy_delay: 2,
            ..small(Algorithm::Emtd3 { warmup: 6, handoff })
        };
        let mut agent = Emtd3::new(cfg.clone(), 3, 3, 3).unwrap();
        let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
        for _ in 0..3 {
            push(&mut buf, &mut env, &mut agent, &mut obs);
            agent.update(&buf).unwrap();
        }
        let mut state = agent.checkpoint();
        let other = Emtd3::new(cfg.clone(), 3, 3, 99).unwrap().checkpoint();
        for (mine, theirs) in [
            (&mut state.critic_1, &other.critic_1),
            (&mut state.critic_2, &other.critic_2),
            (&mut state.deterministic_actor, &other.deterministic_actor),
        ] {
            assert_ne!(mine.target, theirs.target);
            mine.target = theirs.target.clone();
        }
        let mut twin = Emtd3::new(cfg, 3, 3, 3).unwrap();
        twin.restore(state).unwrap();
        let (mut env2, mut buf2, mut obs2) = (env.clone(), buf.clone(), obs.clone());
        for _ in 0..15 {
            push(&mut buf, &mut env, &mut agent, &mut obs);
            agent.update(&buf).unwrap();
            push(&mut buf2, &mut env2, &mut twin, &mut obs2);
            twin.update(&buf2).unwrap();
        }
        assert_eq!(agent.phase(), Phase::Deterministic);
        let (a, b) = (agent.checkpoint(), twin.checkpoint());
        assert_eq!(a.critic_1.network, b.critic_1.network, "{handoff:?}");
        assert_eq!(a.critic_2.network, b.critic_2.network, "{handoff:?}");
        assert_eq!(a.stochastic_actor.network, b.stochastic_actor.network, "{handoff:?}");
        assert_eq!(a.deterministic_actor.network, b.deterministic_actor.network, "{handoff:?}");
        let observation = [0.1, -0.2, 0.3];
        assert_eq!(
            agent.act_vec(&observation, ActMode::Deterministic).unwrap(),
            twin.act_vec(&observation, ActMode::Deterministic).unwrap()
        );
    }
}

#[test]
fn the_actor_learning_rate_follows_its_schedule() {
    let schedule = Schedule::Linear { start: 0.01, end: 0.001, steps: 100 };
    let cfg = Emtd3Config { actor_lr: schedule, ..small(emtd3(40)) };
    let mut agent = Emtd3::new(cfg, 3, 3, 0).unwrap();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for _ in 0..30 {
        push(&mut buf, &mut env, &mut agent, &mut obs);
        agent.update(&buf).unwrap();
    }
    let state = agent.checkpoint();
    // The last update belonged to time-step 29.
    for actor in [&state.stochastic_actor, &state.deterministic_actor] {
        assert_eq!(actor.optimiser.config().lr, schedule.value(29));
    }
    assert_eq!(state.critic_1.optimiser.config().lr, Emtd3Config::tuned_for_paper_loop().critic_lr);
}

#[test]
fn inherit_mean_hands_off_to_the_stochastic_actors_mean_exactly() {
    let cfg = small(Algorithm::Emtd3 { warmup: 8, handoff: HandOff::InheritMean });
    let mut agent = Emtd3::new(cfg, 3, 3, 5).unwrap();
    let (mut env, mut buf, mut obs) = (bandit(), UniformReplay::new(100, 3, 3).unwrap(), vec![0.0; 3]);
    for _ in 0..8 {
        push(&mut buf, &mut env, &mut agent, &mut obs);
        agent.update(&buf).unwrap();
    }
    // The warm-up's deterministic policy (tanh of π_φ1's mean), read from a checkpoint taken just before the hand-off.
    let mut before = agent.clone();
    let s = [0.3, -0.1, 0.7];
    let mut warm = agent.checkpoint();
    warm.counters.interactions = 7; // still in the warm-up
    before.restore(warm).unwrap();
    let expected = before.act_vec(&s, ActMode::Deterministic).unwrap();
    assert_eq!(agent.phase(), Phase::Deterministic);
    let got = agent.act_vec(&s, ActMode::Deterministic).unwrap();
    assert_eq!(got, expected);
}
