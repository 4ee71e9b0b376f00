//! Every bad input to rl-core gets its typed error: constructors, deserialisation, sizes.

use rl_core::*;

#[test]
fn a_box_space_is_validated_when_built_and_when_read() {
    assert!(matches!(BoxSpace::new(vec![1.0], vec![0.0]), Err(RlError::InvalidBounds { dim: 0, .. })));
    assert!(matches!(BoxSpace::new(vec![], vec![]), Err(RlError::InvalidConfig { what: "box dimension", .. })));
    assert!(matches!(BoxSpace::new(vec![0.0, 0.0], vec![1.0]), Err(RlError::Length { .. })));
    // Finite bounds whose extent overflows would map [-1, 1] to infinities.
    assert!(matches!(BoxSpace::new(vec![-1e308], vec![1e308]), Err(RlError::InvalidBounds { dim: 0, .. })));
    // A hand-edited file: inverted bounds are refused, not turned into a clamp that panics later.
    let err = serde_json::from_str::<BoxSpace>(r#"{"low": [0.0, 5.0], "high": [1.0, 2.0]}"#).unwrap_err();
    assert!(err.to_string().contains("dimension 1"), "{err}");
    assert!(serde_json::from_str::<BoxSpace>(r#"{"low": [], "high": []}"#).is_err());
    assert!(serde_json::from_str::<BoxSpace>(r#"{"low": [0.0], "high": [1.0], "extra": 1}"#).is_err());
    let ok: BoxSpace = serde_json::from_str(r#"{"low": [0.0], "high": [1.0]}"#).unwrap();
    assert_eq!(ok, BoxSpace::new(vec![0.0], vec![1.0]).unwrap());
}

#[test]
fn a_replay_buffer_refuses_sizes_before_allocating() {
    for (capacity, od, ad) in [(usize::MAX / 2, 30, 3), (1 << 27, 30, 3), (10, usize::MAX, 1)] {
        assert!(
            matches!(UniformReplay::new(capacity, od, ad), Err(RlError::InvalidConfig { what: "replay capacity", .. })),
            "{capacity} x ({od}, {ad})"
        );
    }
    assert!(matches!(UniformReplay::new(0, 3, 3), Err(RlError::InvalidConfig { what: "replay capacity", .. })));
    // Just below the limit is fine in principle; a small buffer certainly.
    assert!(UniformReplay::new(1000, 30, 3).is_ok());
}

#[test]
fn a_replay_buffer_read_from_a_file_is_checked() {
    let mut buf = UniformReplay::new(4, 2, 1).unwrap();
    buf.push(Transition {
        observation: &[1.0, 2.0],
        action: &[0.5],
        reward: -1.0,
        next_observation: &[0.0, 1.0],
        terminated: true,
    })
    .unwrap();
    let good = serde_json::to_value(&buf).unwrap();
    let back: UniformReplay = serde_json::from_value(good.clone()).unwrap();
    assert_eq!(back, buf);
    let edit = |key: &str, value: serde_json::Value| {
        let mut v = good.clone();
        v[key] = value;
        serde_json::from_value::<UniformReplay>(v)
    };
    assert!(edit("head", 4.into()).is_err(), "head past the capacity would index out of bounds");
    assert!(edit("len", 5.into()).is_err());
    let err = edit("head", 3.into()).unwrap_err();
    assert!(err.to_string().contains("replay head"), "a head away from len before the ring is full: {err}");
    assert!(edit("capacity", 0.into()).is_err());
    assert!(edit("rewards", serde_json::json!([0.0, 0.0])).is_err(), "storage of the wrong length");
    assert!(edit("dones", serde_json::json!([0.5, 0.0, 0.0, 0.0])).is_err());
    assert!(edit("observations", serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, null])).is_err());
}

#[test]
fn training_refuses_a_record_it_cannot_hold_and_bad_schedules() {
    let mut env = QuadraticBandit::new(vec![0.0], vec![1.0], vec![0.5], 1).unwrap();
    let mut agent = RandomAgent::new(1, 1, 0).unwrap();
    let mut buf = UniformReplay::new(10, 1, 1).unwrap();
    let cfg = TrainConfig { interactions: u64::MAX, eval_every: 0, ..Default::default() };
    let err = train(&mut env, None, &mut agent, &mut buf, &cfg, |_| {}).unwrap_err();
    assert!(matches!(err, RlError::InvalidConfig { what: "interactions", .. }), "{err:?}");
    let cfg = TrainConfig { interactions: 0, ..Default::default() };
    assert!(matches!(cfg.validate(), Err(RlError::InvalidConfig { what: "interactions", .. })));
    let cfg = TrainConfig { train_freq: 0, ..Default::default() };
    assert!(matches!(cfg.validate(), Err(RlError::InvalidConfig { what: "train_freq", .. })));
    assert!(Schedule::Exponential { start: 1.0, decay: 1.5, floor: 0.0 }.validate().is_err());
    assert!(Schedule::Constant(f64::NAN).validate().is_err());
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]

    /// Arbitrary numbers in a box-space or replay file: refused, or a value that works.
    #[test]
    fn arbitrary_json_is_refused_or_works(
        low in proptest::collection::vec(proptest::num::f64::ANY, 0..4),
        high in proptest::collection::vec(proptest::num::f64::ANY, 0..4),
        head in 0usize..6, len in 0usize..6, done in proptest::num::f64::ANY,
    ) {
        if let Ok(b) = serde_json::from_value::<BoxSpace>(serde_json::json!({"low": low, "high": high})) {
            let mut x = vec![0.0; b.dim()];
            b.from_unit(&vec![0.3; b.dim()], &mut x).unwrap();
            proptest::prop_assert!(b.contains(&x));
        }
        let v = serde_json::json!({
            "capacity": 4, "observation_dim": 1, "action_dim": 1, "len": len, "head": head,
            "observations": [0.0, 1.0, 2.0, 3.0], "actions": [0.0, 0.0, 0.0, 0.0], "rewards": [0.0, 0.0, 0.0, 0.0],
            "next_observations": [0.0, 0.0, 0.0, 0.0], "dones": [0.0, done, 1.0, 0.0],
        });
        if let Ok(buf) = serde_json::from_value::<UniformReplay>(v) {
            proptest::prop_assert!(buf.len() <= 4);
            if !buf.is_empty() {
                let mut batch = Batch::default();
                let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
                buf.sample(8, &mut rng, &mut batch).unwrap();
                proptest::prop_assert!(batch.dones.iter().all(|&d| d == 0.0 || d == 1.0));
            }
        }
    }
}
