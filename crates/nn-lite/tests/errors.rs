//! Every bad input to nn-lite gets its typed error: configurations, shapes, snapshots.

use nn_lite::*;

#[test]
fn adam_state_read_from_a_file_is_checked() {
    let opt = Adam::new(AdamConfig::new(0.01), 3).unwrap();
    let good = serde_json::to_value(&opt).unwrap();
    assert_eq!(serde_json::from_value::<Adam>(good.clone()).unwrap(), opt);
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        serde_json::from_value::<Adam>(v)
    };
    // Moments of different lengths would be zipped short and silently skip parameters.
    assert!(edit(&|v| v["m"] = serde_json::json!([0.0, 0.0])).is_err());
    assert!(edit(&|v| v["v"] = serde_json::json!([0.0, -1.0, 0.0])).is_err(), "a negative second moment");
    assert!(edit(&|v| v["config"]["lr"] = serde_json::json!(-0.1)).is_err(), "a negative learning rate");
    assert!(edit(&|v| v["config"]["beta2"] = serde_json::json!(1.0)).is_err());
    assert!(edit(&|v| v["m"] = serde_json::json!([0.0, null, 0.0])).is_err());
}

#[test]
fn optimiser_and_network_mismatches_are_errors() {
    let mut net = MlpConfig::new(&[3, 4, 1]).build(0).unwrap();
    let mut opt = Adam::new(AdamConfig::new(0.01), 7).unwrap();
    assert_eq!(opt.len(), 7);
    let zero = net.zero_grad();
    assert!(matches!(opt.step_mlp(&mut net, &zero), Err(NnError::Shape { .. })));
    let mut opt = Adam::for_mlp(AdamConfig::new(0.01), &net).unwrap();
    let mut g = net.zero_grad();
    g.as_mut_slice()[2] = f64::NAN;
    assert!(matches!(opt.step_mlp(&mut net, &g), Err(NnError::NonFinite { index: 2, .. })));
    assert!(matches!(Adam::new(AdamConfig::new(f64::INFINITY), 3), Err(NnError::InvalidConfig { what: "lr", .. })));
    assert!(matches!(polyak_update(&mut [0.0], &[1.0], 1.5), Err(NnError::InvalidConfig { what: "tau", .. })));
    assert!(matches!(MlpConfig::new(&[3]).build(0), Err(NnError::InvalidConfig { .. })));
    assert!(matches!(MlpConfig::new(&[3, 0, 1]).build(0), Err(NnError::InvalidConfig { .. })));
    // Too large to hold: refused before allocating, not an abort.
    let huge = MlpConfig::new(&[1 << 20, 1 << 20, 1]).build(0);
    assert!(matches!(huge, Err(NnError::InvalidConfig { what: "parameter count", .. })));
}

#[test]
fn network_snapshots_are_checked() {
    let net = MlpConfig::new(&[2, 3, 1]).build(1).unwrap();
    let mut s = net.state();
    s.params[4] = f64::NAN;
    assert!(matches!(Mlp::from_state(s), Err(NnError::BadState { .. })));
    let mut s = net.state();
    s.format = "something else".into();
    assert!(matches!(Mlp::from_state(s), Err(NnError::BadState { .. })));
    let mut s = net.state();
    s.sizes = vec![2, 3, 2];
    assert!(matches!(Mlp::from_state(s), Err(NnError::BadState { .. })));
    assert!(net.layer_params(2).is_none());
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]

    /// Arbitrary numbers in an optimiser or network file: refused, or a value that steps.
    #[test]
    fn arbitrary_json_is_refused_or_works(
        m in proptest::collection::vec(proptest::num::f64::ANY, 0..4),
        v in proptest::collection::vec(proptest::num::f64::ANY, 0..4),
        lr in proptest::num::f64::ANY,
        params in proptest::collection::vec(-1e3f64..1e3, 0..12),
        width in 0usize..4,
    ) {
        let config = serde_json::to_value(AdamConfig::new(0.01)).unwrap();
        let mut adam = serde_json::json!({"config": config, "m": m, "v": v, "t": 3});
        adam["config"]["lr"] = serde_json::json!(lr);
        if let Ok(mut opt) = serde_json::from_value::<Adam>(adam) {
            let n = opt.len();
            let mut p = vec![0.5; n];
            // Lengths match and the gradient is finite: the step runs (huge moments may still
            // move a parameter far; that is the file's business, not a panic).
            proptest::prop_assert!(opt.step(&mut p, &vec![0.1; n]).is_ok());
        }
        let net = MlpConfig::new(&[2, 1]).build(0).unwrap();
        let mut state = serde_json::to_value(net.state()).unwrap();
        state["sizes"] = serde_json::json!([2, width, 1]);
        state["params"] = serde_json::json!(params);
        if let Ok(s) = serde_json::from_value::<MlpState>(state)
            && let Ok(net) = Mlp::from_state(s)
        {
            let mut ws = Workspace::default();
            proptest::prop_assert!(net.forward_row(&[0.1, 0.2], &mut ws).unwrap()[0].is_finite());
        }
    }
}

#[test]
fn linear_json_with_wrong_lengths_is_refused() {
    let err = serde_json::from_str::<Linear>(r#"{"in_dim":2,"out_dim":1,"weight":[],"bias":[]}"#).unwrap_err();
    assert!(err.to_string().contains("shape mismatch in Linear weight"), "{err}");
    let err = serde_json::from_str::<Linear>(r#"{"in_dim":0,"out_dim":1,"weight":[],"bias":[0.0]}"#).unwrap_err();
    assert!(err.to_string().contains("layer width"), "{err}");
    let layer = Linear::from_parts(2, 1, vec![1.0, -2.0], vec![0.5]).unwrap();
    let back: Linear = serde_json::from_str(&serde_json::to_string(&layer).unwrap()).unwrap();
    assert_eq!(back, layer);
}

#[test]
fn linear_new_refuses_too_many_parameters_and_bad_init() {
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let overflow = Linear::new(usize::MAX, 2, Init::PyTorch, &mut rng);
    assert!(matches!(overflow, Err(NnError::InvalidConfig { what: "parameter count", .. })));
    let huge = Linear::new(1 << 20, 1 << 10, Init::PyTorch, &mut rng);
    assert!(matches!(huge, Err(NnError::InvalidConfig { what: "parameter count", .. })));
    let wide = Linear::new(2, 2, Init::Uniform(1e308), &mut rng);
    assert!(matches!(wide, Err(NnError::InvalidConfig { what: "uniform init bound", .. })));
}

#[test]
fn linear_backward_checks_each_gradient_length() {
    let layer = Linear::from_parts(2, 1, vec![1.0, -2.0], vec![0.5]).unwrap();
    let x = faer::Mat::<f64>::zeros(1, 2);
    let dy = faer::Mat::<f64>::zeros(1, 1);
    let mut dx = faer::Mat::<f64>::zeros(1, 2);
    // Same total length (3) as the layer's, split wrongly.
    let mut grad = LinearGrad { weight: vec![0.0; 3], bias: vec![] };
    let r = layer.backward(x.as_ref(), dy.as_ref(), &mut grad, dx.as_mut());
    assert!(matches!(r, Err(NnError::Shape { context: "Linear::backward grad weight", .. })));
    let mut grad = LinearGrad { weight: vec![0.0; 2], bias: vec![0.0; 2] };
    let r = layer.backward(x.as_ref(), dy.as_ref(), &mut grad, dx.as_mut());
    assert!(matches!(r, Err(NnError::Shape { context: "Linear::backward grad bias", .. })));
    let mut grad = layer.zero_grad();
    assert!(layer.backward(x.as_ref(), dy.as_ref(), &mut grad, dx.as_mut()).is_ok());
}

#[test]
fn uniform_init_bound_beyond_the_cap_is_refused() {
    for s in [1e308, Init::MAX_UNIFORM_BOUND * 2.0, f64::INFINITY, -1.0, f64::NAN] {
        let r = MlpConfig::new(&[2, 2]).init(Init::Uniform(s)).build(0);
        assert!(matches!(r, Err(NnError::InvalidConfig { what: "uniform init bound", .. })), "s = {s}");
        let r = MlpConfig::new(&[2, 2]).output_init(Init::Uniform(s)).build(0);
        assert!(matches!(r, Err(NnError::InvalidConfig { what: "uniform init bound", .. })), "s = {s}");
    }
    assert!(MlpConfig::new(&[2, 2]).init(Init::Uniform(Init::MAX_UNIFORM_BOUND)).build(0).is_ok());
}

#[test]
fn param_count_overflow_is_an_error() {
    let cfg = MlpConfig::new(&[usize::MAX, 2]);
    assert!(matches!(cfg.param_count(), Err(NnError::InvalidConfig { what: "parameter count", .. })));
    assert_eq!(MlpConfig::new(&[3, 4, 1]).param_count().unwrap(), 3 * 4 + 4 + 4 + 1);
}

#[test]
fn adam_step_count_is_capped() {
    let opt = Adam::new(AdamConfig::new(0.01), 1).unwrap();
    let mut v = serde_json::to_value(&opt).unwrap();
    for t in [u64::MAX, Adam::MAX_STEPS + 1] {
        v["t"] = serde_json::json!(t);
        let err = serde_json::from_value::<Adam>(v.clone()).unwrap_err();
        assert!(err.to_string().contains("Adam step count"), "{err}");
    }
    v["t"] = serde_json::json!(Adam::MAX_STEPS);
    let mut opt: Adam = serde_json::from_value(v).unwrap();
    let mut p = vec![1.0];
    let r = opt.step(&mut p, &[0.5]);
    assert!(matches!(r, Err(NnError::InvalidConfig { what: "Adam step count", .. })));
    assert_eq!((p[0], opt.steps()), (1.0, Adam::MAX_STEPS), "nothing changed");
}

#[test]
fn element_wise_activations_refuse_slices_of_other_lengths() {
    // A tanh over 4 inputs into 3 outputs once filled the 3 from the 4 without a word.
    let mut a = [0.0; 3];
    for act in [Activation::Identity, Activation::Relu, Activation::Tanh, Activation::Sigmoid] {
        assert!(matches!(act.apply_slice(&[0.5; 4], &mut a), Err(NnError::Shape { .. })), "{act:?}");
        let mut d = [1.0; 3];
        assert!(matches!(act.backward_slice(&[0.5; 3], &[0.5; 2], &mut d), Err(NnError::Shape { .. })));
        assert!(matches!(act.backward_slice(&[0.5; 4], &[0.5; 3], &mut d), Err(NnError::Shape { .. })));
        act.apply_slice(&[0.5; 3], &mut a).unwrap();
        assert_eq!(a[0].to_bits(), act.apply(0.5).to_bits(), "{act:?}");
    }
}

#[test]
fn gradcheck_refuses_a_step_or_floor_that_makes_its_answer_nan() {
    let f = |x: &[f64]| x[0] * x[0];
    for h in [0.0, -1e-5, f64::NAN, f64::INFINITY] {
        let r = gradcheck(f, &[1.0], &[2.0], h, 1e-4);
        assert!(matches!(r, Err(NnError::InvalidConfig { what: "gradcheck h", .. })), "{h}");
    }
    // At x = 0 both gradients vanish: a zero floor made the error 0/0.
    let r = gradcheck(f, &[0.0], &[0.0], 1e-5, 0.0);
    assert!(matches!(r, Err(NnError::InvalidConfig { what: "gradcheck floor", .. })));
    assert!(gradcheck(f, &[0.0], &[0.0], 1e-5, 1e-8).unwrap().max_rel_error < 1e-6);
}
