//! rl-core's invariants, errors and the loop's conventions.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rl_core::*;

fn boxes() -> impl Strategy<Value = BoxSpace> {
    proptest::collection::vec((-1e3f64..1e3, 0.0f64..1e3), 1..6).prop_map(|dims| {
        BoxSpace::new(dims.iter().map(|d| d.0).collect(), dims.iter().map(|d| d.0 + d.1).collect()).unwrap()
    })
}

proptest! {
    #[test]
    fn unit_maps_round_trip(b in boxes(), seed in 0u64..1000) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = vec![0.0; b.dim()];
        b.sample(&mut rng, &mut x).unwrap();
        prop_assert!(b.contains(&x));
        let mut u = vec![0.0; b.dim()];
        b.to_unit(&x, &mut u).unwrap();
        prop_assert!(u.iter().all(|v| (-1.0 - 1e-12..=1.0 + 1e-12).contains(v)));
        let mut back = vec![0.0; b.dim()];
        b.from_unit(&u, &mut back).unwrap();
        for i in 0..b.dim() {
            let w = b.high()[i] - b.low()[i];
            prop_assert!((back[i] - x[i]).abs() <= 1e-12 * (1.0 + x[i].abs() + w));
        }
    }

    #[test]
    fn clamp_and_contains_agree(b in boxes(), raw in proptest::collection::vec(-3e3f64..3e3, 6)) {
        let mut x = raw[..b.dim()].to_vec();
        let inside = b.contains(&x);
        let before = x.clone();
        b.clamp(&mut x).unwrap();
        prop_assert!(b.contains(&x));
        prop_assert_eq!(inside, x == before);
    }

    #[test]
    fn per_dimension_maps_are_independent(lo in -10.0f64..0.0, w1 in 0.1f64..5.0, w2 in 10.0f64..100.0) {
        let b = BoxSpace::new(vec![lo, lo], vec![lo + w1, lo + w2]).unwrap();
        let mut x = [0.0; 2];
        b.from_unit(&[1.0, 1.0], &mut x).unwrap();
        prop_assert!((x[0] - (lo + w1)).abs() < 1e-12 && (x[1] - (lo + w2)).abs() < 1e-12);
    }
}

fn t<'a>(o: &'a [f64], a: &'a [f64], r: f64) -> Transition<'a> {
    Transition { observation: o, action: a, reward: r, next_observation: o, terminated: false }
}

#[test]
fn sampling_without_next_draws_the_same_transitions_and_leaves_next_alone() {
    let mut b = UniformReplay::new(30, 2, 1).unwrap();
    for r in 0..30 {
        let (o, n) = ([r as f64, -1.0], [r as f64 + 0.5, 7.0]);
        let tr = Transition {
            observation: &o,
            action: &[0.1 * r as f64],
            reward: r as f64,
            next_observation: &n,
            terminated: r % 7 == 0,
        };
        b.push(tr).unwrap();
    }
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
    let (mut all, mut some) = (Batch::new(16, 2, 1), Batch::new(16, 2, 1));
    some.next_observations.fill(-9.0);
    b.sample(16, &mut r1, &mut all).unwrap();
    b.sample_without_next(16, &mut r2, &mut some).unwrap();
    assert_eq!(
        (&all.observations, &all.actions, &all.rewards, &all.dones),
        (&some.observations, &some.actions, &some.rewards, &some.dones)
    );
    assert!(some.next_observations.iter().all(|&v| v == -9.0));
    // The next observation of row k is its observation plus one half, and the rng streams agree.
    assert!(all.next_observations.chunks(2).zip(all.observations.chunks(2)).all(|(n, o)| n[0] == o[0] + 0.5));
    assert_eq!(rand::Rng::next_u64(&mut r1), rand::Rng::next_u64(&mut r2));
}

#[test]
fn ring_buffer_overwrites_the_oldest_first() {
    let mut b = UniformReplay::new(3, 1, 1).unwrap();
    for r in 0..5 {
        b.push(t(&[0.0], &[0.0], r as f64)).unwrap();
    }
    assert_eq!((b.len(), b.capacity()), (3, 3));
    assert_eq!((0..3).map(|i| b.reward_at(i).unwrap()).collect::<Vec<_>>(), vec![2.0, 3.0, 4.0]);
    assert_eq!(b.reward_at(3), None);
}

#[test]
fn sampling_is_uniform_chi_square() {
    // 10 stored transitions, 100 000 draws: χ² with 9 degrees of freedom; the 99.9 % quantile is 27.88.
    let n = 10;
    let mut b = UniformReplay::new(n, 1, 1).unwrap();
    for r in 0..n {
        b.push(t(&[0.0], &[0.0], r as f64)).unwrap();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut batch = Batch::default();
    let mut counts = vec![0usize; n];
    for _ in 0..1000 {
        b.sample(100, &mut rng, &mut batch).unwrap();
        for &r in &batch.rewards {
            counts[r as usize] += 1;
        }
    }
    let expected = 100_000.0 / n as f64;
    let chi2: f64 = counts.iter().map(|&c| (c as f64 - expected).powi(2) / expected).sum();
    assert!(chi2 < 27.88, "χ² = {chi2}, counts {counts:?}");
}

#[test]
fn sampling_reuses_the_batch_storage() {
    let mut b = UniformReplay::new(50, 3, 2).unwrap();
    for r in 0..50 {
        b.push(t(&[1.0, 2.0, 3.0], &[0.1, 0.2], r as f64)).unwrap();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut batch = Batch::new(40, 3, 2);
    let ptrs = (batch.observations.as_ptr(), batch.actions.as_ptr(), batch.next_observations.as_ptr());
    for _ in 0..20 {
        b.sample(40, &mut rng, &mut batch).unwrap();
        assert_eq!(ptrs, (batch.observations.as_ptr(), batch.actions.as_ptr(), batch.next_observations.as_ptr()));
    }
    assert_eq!(&batch.observations[..3], &[1.0, 2.0, 3.0]);
}

#[test]
fn bad_inputs_give_their_variants() {
    assert!(matches!(BoxSpace::new(vec![0.0, 1.0], vec![1.0]), Err(RlError::Length { .. })));
    assert!(matches!(BoxSpace::new(vec![0.0, f64::NAN], vec![1.0, 1.0]), Err(RlError::InvalidBounds { dim: 1, .. })));
    assert!(matches!(BoxSpace::new(vec![], vec![]), Err(RlError::InvalidConfig { .. })));
    let b = UniformReplay::new(4, 2, 1).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(matches!(b.sample(4, &mut rng, &mut Batch::default()), Err(RlError::EmptyBuffer)));
    let mut b = b;
    b.push(t(&[0.0, 0.0], &[0.0], 0.0)).unwrap();
    assert!(matches!(
        b.sample(0, &mut rng, &mut Batch::default()),
        Err(RlError::InvalidConfig { what: "batch_size", .. })
    ));
    assert!(matches!(b.push(t(&[0.0], &[0.0], 0.0)), Err(RlError::Length { .. })));
    assert!(matches!(b.push(t(&[0.0, 0.0], &[f64::NAN], 0.0)), Err(RlError::NonFinite { .. })));
    assert!(matches!(b.push(t(&[0.0, 0.0], &[0.0], f64::INFINITY)), Err(RlError::NonFinite { .. })));
    assert!(matches!(UniformReplay::new(0, 1, 1), Err(RlError::InvalidConfig { .. })));
    let mut env = QuadraticBandit::new(vec![0.0], vec![1.0], vec![0.5], 2).unwrap();
    assert!(matches!(env.step(&[0.1, 0.2]), Err(RlError::Length { .. })));
    assert!(matches!(env.step(&[f64::NAN]), Err(RlError::NonFinite { .. })));
    assert!(QuadraticBandit::new(vec![0.0], vec![1.0], vec![2.0], 2).is_err());
    assert!(Schedule::Exponential { start: 1.0, decay: 1.0, floor: 0.0 }.validate().is_err());
    assert!(Schedule::InverseLinear { start: 0.0, increment: 0.1 }.validate().is_err());
    assert!(Schedule::Linear { start: 0.0, end: 1.0, steps: 0 }.validate().is_err());
    assert!(TrainConfig { interactions: 0, ..Default::default() }.validate().is_err());
    assert!(TrainConfig { train_freq: 0, ..Default::default() }.validate().is_err());
}

#[test]
fn schedules_by_hand() {
    let lin = Schedule::Linear { start: 1.0, end: 0.0, steps: 4 };
    assert_eq!([lin.value(0), lin.value(1), lin.value(4), lin.value(100)], [1.0, 0.75, 0.0, 0.0]);
    let exp = Schedule::Exponential { start: 0.05, decay: 0.005, floor: 0.0 };
    assert!((exp.value(200) - 0.05 * 0.995f64.powi(200)).abs() < 1e-15);
    let inv = Schedule::InverseLinear { start: 2.0, increment: 0.005 };
    assert!((inv.value(70) - 1.0 / (0.5 + 0.35)).abs() < 1e-15);
}

/// An agent that records what the loop tells it, to pin the time convention down.
struct Recorder {
    acted: Vec<usize>,
    updated_after: Vec<usize>,
    observed: usize,
}

impl Agent for Recorder {
    fn observation_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn act(&mut self, _: &[f64], mode: ActMode, a: &mut [f64]) -> Result<()> {
        if mode == ActMode::Explore {
            self.acted.push(self.observed);
        }
        a[0] = 2.0; // outside [-1, 1]: the loop must clamp into the box
        Ok(())
    }
    fn observe(&mut self, _: &Transition<'_>) -> Result<()> {
        self.observed += 1;
        Ok(())
    }
    fn update(&mut self, _: &dyn ReplayBuffer) -> Result<UpdateStats> {
        self.updated_after.push(self.observed);
        Ok(UpdateStats::default())
    }
}

#[test]
fn the_loop_keeps_its_time_convention() {
    let mut env = QuadraticBandit::new(vec![0.0], vec![1.0], vec![0.5], 4).unwrap();
    let mut agent = Recorder { acted: vec![], updated_after: vec![], observed: 0 };
    let mut buf = UniformReplay::new(100, 1, 1).unwrap();
    let cfg = TrainConfig {
        interactions: 10,
        learning_starts: 3,
        train_freq: 2,
        gradient_steps: 2,
        eval_every: 0,
        ..Default::default()
    };
    let r = train(&mut env, None, &mut agent, &mut buf, &cfg, |_| {}).unwrap();
    assert_eq!(agent.acted, (0..10).collect::<Vec<_>>());
    // Buffer ≥ 3 and (t + 1) even: after t = 3, 5, 7, 9, twice each.
    assert_eq!(agent.updated_after, vec![4, 4, 6, 6, 8, 8, 10, 10]);
    assert_eq!(r.episodes, 2);
    assert!(r.actions.iter().all(|&a| a == 1.0));
    // One action a step, and none past the last (it sliced out of bounds).
    assert_eq!(r.action(9), Some(&[1.0][..]));
    assert_eq!((r.action(10), r.action(usize::MAX)), (None, None));
}

#[test]
fn the_loop_is_deterministic_for_a_seed() {
    let run = |seed| {
        let mut env = QuadraticBandit::new(vec![0.0; 3], vec![1.0; 3], vec![0.1, 0.5, 0.9], 5).unwrap();
        let mut eval = env.clone();
        let mut agent = RandomAgent::new(3, 3, seed).unwrap();
        let mut buf = UniformReplay::new(64, 3, 3).unwrap();
        train(
            &mut env,
            Some(&mut eval),
            &mut agent,
            &mut buf,
            &TrainConfig { interactions: 200, seed, ..Default::default() },
            |_| {},
        )
        .unwrap()
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3).rewards, run(4).rewards);
}

#[test]
fn evaluations_do_not_perturb_training() {
    let run = |eval_every| {
        let mut env = QuadraticBandit::new(vec![0.0; 2], vec![1.0; 2], vec![0.3, 0.3], 5).unwrap();
        let mut eval = env.clone();
        let mut agent = RandomAgent::new(2, 2, 9).unwrap();
        let mut buf = UniformReplay::new(64, 2, 2).unwrap();
        train(
            &mut env,
            Some(&mut eval),
            &mut agent,
            &mut buf,
            &TrainConfig { interactions: 100, eval_every, ..Default::default() },
            |_| {},
        )
        .unwrap()
    };
    let (a, b) = (run(0), run(7));
    assert_eq!(a.rewards, b.rewards);
    assert_eq!(b.evaluations.len(), 100 / 7);
    // The random agent's deterministic action is the box centre.
    assert_eq!(b.evaluations[0].action, vec![0.5, 0.5]);
}
