//! Hand-written backprop against central finite differences, in f64.

use faer::{Mat, MatRef};
use nn_lite::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOL: f64 = 1e-6;

fn random(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Mat<f64> {
    Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

/// L = Σ C ⊙ f(x), so ∂L/∂y = C.
fn loss(net: &Mlp, x: MatRef<'_, f64>, c: &Mat<f64>) -> f64 {
    let mut ws = Workspace::default();
    let y = net.forward(x, &mut ws).unwrap();
    (0..y.nrows()).flat_map(|i| (0..y.ncols()).map(move |j| (i, j))).map(|(i, j)| c[(i, j)] * y[(i, j)]).sum()
}

fn check_mlp(cfg: MlpConfig, batch: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let net = cfg.build(seed).unwrap();
    let x = random(batch, net.input_dim(), &mut rng);
    let c = random(batch, net.output_dim(), &mut rng);
    let mut ws = Workspace::default();
    let mut grads = net.zero_grad();
    net.forward(x.as_ref(), &mut ws).unwrap();
    let dx = net.backward(&mut ws, c.as_ref(), Some(&mut grads)).unwrap().to_owned();

    // Parameters.
    let f = |p: &[f64]| {
        let mut n = net.clone();
        n.params_mut().copy_from_slice(p);
        loss(&n, x.as_ref(), &c)
    };
    let r = gradcheck(f, net.params(), grads.as_slice(), 1e-5, 1e-4).unwrap();
    assert!(r.max_rel_error < TOL, "{cfg:?} params: {r:?}");

    // Inputs.
    let flat: Vec<f64> = (0..batch).flat_map(|i| (0..x.ncols()).map(move |j| (i, j))).map(|(i, j)| x[(i, j)]).collect();
    let analytic: Vec<f64> =
        (0..batch).flat_map(|i| (0..x.ncols()).map(move |j| (i, j))).map(|(i, j)| dx[(i, j)]).collect();
    let cols = x.ncols();
    let g = |v: &[f64]| loss(&net, MatRef::from_row_major_slice(v, batch, cols), &c);
    let r = gradcheck(g, &flat, &analytic, 1e-5, 1e-4).unwrap();
    assert!(r.max_rel_error < TOL, "{cfg:?} inputs: {r:?}");
}

#[test]
fn every_activation_matches_finite_differences() {
    let acts = [Activation::Identity, Activation::Relu, Activation::Tanh, Activation::Sigmoid];
    for (k, &hidden) in acts.iter().enumerate() {
        for (m, &output) in [Activation::Identity, Activation::Tanh, Activation::Sigmoid].iter().enumerate() {
            check_mlp(MlpConfig::new(&[5, 7, 6, 3]).hidden(hidden).output(output), 4, (10 * k + m) as u64);
        }
    }
}

#[test]
fn critic_and_actor_shapes_match_finite_differences() {
    check_mlp(MlpConfig::new(&[33, 64, 64, 1]), 6, 1);
    check_mlp(MlpConfig::new(&[30, 64, 64, 6]).output(Activation::Tanh), 3, 2);
}

#[test]
fn linear_layer_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let layer = Linear::new(4, 3, Init::XavierUniform, &mut rng).unwrap();
    let x = random(5, 4, &mut rng);
    let c = random(5, 3, &mut rng);
    let mut grad = layer.zero_grad();
    let mut dx = Mat::zeros(5, 4);
    layer.backward(x.as_ref(), c.as_ref(), &mut grad, dx.as_mut()).unwrap();
    let eval = |l: &Linear, x: MatRef<'_, f64>| {
        let mut y = Mat::zeros(5, 3);
        l.forward(x, y.as_mut()).unwrap();
        (0..5).flat_map(|i| (0..3).map(move |j| (i, j))).map(|(i, j)| c[(i, j)] * y[(i, j)]).sum::<f64>()
    };
    let mut params: Vec<f64> =
        layer.weight().transpose().to_owned().col_iter().flat_map(|c| c.iter().copied().collect::<Vec<_>>()).collect();
    params.extend_from_slice(layer.bias());
    let mut analytic = grad.weight.clone();
    analytic.extend_from_slice(&grad.bias);
    let f = |p: &[f64]| {
        let l = Linear::from_parts(4, 3, p[..12].to_vec(), p[12..].to_vec()).unwrap();
        eval(&l, x.as_ref())
    };
    let r = gradcheck(f, &params, &analytic, 1e-5, 1e-4).unwrap();
    assert!(r.max_rel_error < TOL, "{r:?}");
    let flat: Vec<f64> = (0..5).flat_map(|i| (0..4).map(move |j| (i, j))).map(|(i, j)| x[(i, j)]).collect();
    let dflat: Vec<f64> = (0..5).flat_map(|i| (0..4).map(move |j| (i, j))).map(|(i, j)| dx[(i, j)]).collect();
    let r = gradcheck(|v| eval(&layer, MatRef::from_row_major_slice(v, 5, 4)), &flat, &dflat, 1e-5, 1e-4).unwrap();
    assert!(r.max_rel_error < TOL, "{r:?}");
}

#[test]
fn gradients_accumulate_and_input_only_backward_agrees() {
    let net = MlpConfig::new(&[3, 5, 2]).hidden(Activation::Tanh).build(4).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (x, c) = (random(4, 3, &mut rng), random(4, 2, &mut rng));
    let mut ws = Workspace::default();
    let (mut once, mut twice) = (net.zero_grad(), net.zero_grad());
    net.forward(x.as_ref(), &mut ws).unwrap();
    let dx_full = net.backward(&mut ws, c.as_ref(), Some(&mut once)).unwrap().to_owned();
    net.forward(x.as_ref(), &mut ws).unwrap();
    net.backward(&mut ws, c.as_ref(), Some(&mut twice)).unwrap();
    net.forward(x.as_ref(), &mut ws).unwrap();
    net.backward(&mut ws, c.as_ref(), Some(&mut twice)).unwrap();
    for (a, b) in once.as_slice().iter().zip(twice.as_slice()) {
        assert!((2.0 * a - b).abs() <= 1e-15 * a.abs().max(1.0));
    }
    net.forward(x.as_ref(), &mut ws).unwrap();
    let dx_only = net.backward(&mut ws, c.as_ref(), None).unwrap().to_owned();
    assert_eq!(dx_full, dx_only);
}

#[test]
fn workspace_is_reused_without_reallocating() {
    let net = MlpConfig::new(&[33, 64, 64, 1]).build(0).unwrap();
    let x = Mat::from_fn(40, 33, |i, j| ((i * j) % 7) as f64 * 0.1);
    let d = Mat::from_fn(40, 1, |_, _| 0.01);
    let mut ws = Workspace::default();
    let mut g = net.zero_grad();
    net.forward(x.as_ref(), &mut ws).unwrap();
    net.backward(&mut ws, d.as_ref(), Some(&mut g)).unwrap();
    let ptr = ws.output().as_ptr();
    for _ in 0..10 {
        net.forward(x.as_ref(), &mut ws).unwrap();
        net.backward(&mut ws, d.as_ref(), Some(&mut g)).unwrap();
        assert_eq!(ptr, ws.output().as_ptr());
    }
}

#[test]
fn parameter_only_backward_gives_the_same_gradients() {
    let net = MlpConfig::new(&[4, 6, 3]).build(8).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (x, c) = (random(5, 4, &mut rng), random(5, 3, &mut rng));
    let mut ws = Workspace::default();
    let (mut full, mut params) = (net.zero_grad(), net.zero_grad());
    net.forward(x.as_ref(), &mut ws).unwrap();
    net.backward(&mut ws, c.as_ref(), Some(&mut full)).unwrap();
    net.forward(x.as_ref(), &mut ws).unwrap();
    net.backward_params(&mut ws, c.as_ref(), &mut params).unwrap();
    assert_eq!(full, params);
}

#[test]
fn input_columns_backward_gives_those_columns_of_the_full_input_gradient_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // A critic's shapes (the action's three columns of 33), and others: one column, all of
    // them, none, the first; wide and narrow batches; the gradient of both kinds of output.
    for (sizes, batch, act) in [
        (vec![33, 64, 64, 1], 40, Activation::Tanh),
        (vec![33, 64, 64, 1], 1, Activation::Relu),
        (vec![7, 16, 2], 9, Activation::Relu),
        (vec![5, 3], 4, Activation::Identity),
    ] {
        let net = MlpConfig::new(&sizes).hidden(act).build(3).unwrap();
        let x = random(batch, sizes[0], &mut rng);
        let d = random(batch, *sizes.last().unwrap(), &mut rng);
        let mut ws = Workspace::default();
        net.forward(x.as_ref(), &mut ws).unwrap();
        let full = net.backward(&mut ws, d.as_ref(), None).unwrap().to_owned();
        let n = sizes[0];
        for cols in [n - 3..n, n - 1..n, 0..n, 2..2, 0..1] {
            net.forward(x.as_ref(), &mut ws).unwrap();
            let part = net.backward_input_columns(&mut ws, d.as_ref(), cols.clone()).unwrap();
            assert_eq!((part.nrows(), part.ncols()), (batch, cols.len()));
            for r in 0..batch {
                for (j, c) in cols.clone().enumerate() {
                    assert_eq!(
                        part[(r, j)].to_bits(),
                        full[(r, c)].to_bits(),
                        "{sizes:?} b{batch} {cols:?} ({r}, {c})"
                    );
                }
            }
        }
        net.forward(x.as_ref(), &mut ws).unwrap();
        let err = net.backward_input_columns(&mut ws, d.as_ref(), n - 1..n + 1).unwrap_err();
        assert!(matches!(err, NnError::InvalidConfig { what: "input columns' end", .. }), "{err}");
        #[allow(clippy::reversed_empty_ranges)]
        let reversed = 3..2;
        let err = net.backward_input_columns(&mut ws, d.as_ref(), reversed).unwrap_err();
        assert!(matches!(err, NnError::InvalidConfig { what: "input columns' start", .. }), "{err}");
    }
}
