//! Forward + backward of the networks EMTD3 trains, at the paper's shapes and larger.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use faer::Mat;
use nn_lite::{Adam, AdamConfig, MlpConfig, Workspace};

/// Multiply-adds of forward + backward (3 products per layer: Z, ∂W, ∂X) → FLOPs (×2).
fn flops(sizes: &[usize], batch: usize) -> u64 {
    sizes.windows(2).map(|w| 3 * 2 * (batch * w[0] * w[1]) as u64).sum()
}

fn forward_backward(c: &mut Criterion) {
    eprintln!("machine: {}", emtd3_lab::machine());
    let mut g = c.benchmark_group("mlp");
    for (name, sizes, batch) in [
        ("critic_33_64_64_1_b40", vec![33, 64, 64, 1], 40),
        ("actor_30_64_64_3_b40", vec![30, 64, 64, 3], 40),
        ("critic_33_256_256_1_b256", vec![33, 256, 256, 1], 256),
    ] {
        let net = MlpConfig::new(&sizes).build(0).unwrap();
        let x = Mat::from_fn(batch, sizes[0], |i, j| ((i * 31 + j * 7) % 13) as f64 / 13.0 - 0.5);
        let d = Mat::from_fn(batch, *sizes.last().unwrap(), |i, _| (i % 5) as f64 * 0.01);
        let mut ws = Workspace::default();
        let mut grads = net.zero_grad();
        g.throughput(Throughput::Elements(flops(&sizes, batch)));
        g.bench_function(format!("{name}/forward_backward"), |b| {
            b.iter(|| {
                net.forward(black_box(x.as_ref()), &mut ws).unwrap();
                net.backward(&mut ws, d.as_ref(), Some(&mut grads)).unwrap();
            })
        });
        g.throughput(Throughput::Elements(flops(&sizes, batch) / 3));
        g.bench_function(format!("{name}/forward"), |b| {
            b.iter(|| net.forward(black_box(x.as_ref()), &mut ws).unwrap().nrows())
        });
        // Non-zero gradients: exactly-zero entries (dead ReLUs under a fixed input) make Adam's
        // second moment decay into subnormal range over millions of identical steps, which
        // measures the FPU's subnormal path rather than the optimiser.
        grads
            .as_mut_slice()
            .iter_mut()
            .enumerate()
            .for_each(|(k, g)| *g = ((k * 37 % 101) as f64 - 50.0) * 1e-3 + 1e-4);
        let mut p = net.clone();
        let mut opt = Adam::for_mlp(AdamConfig::new(1e-3), &net).unwrap();
        g.throughput(Throughput::Elements(net.num_params() as u64));
        g.bench_function(format!("{name}/adam_step"), |b| b.iter(|| opt.step_mlp(&mut p, &grads).unwrap()));
    }
    g.finish();
}

/// Adam on zero gradients (every unit dead) after one real step, fresh and after 20 000 steps:
/// by then `0.9ᵗ` has taken every first moment below the smallest normal number, and the step
/// must cost the same (subnormals flushed).
fn adam_zero_gradients(c: &mut Criterion) {
    let mut g = c.benchmark_group("adam");
    let net = MlpConfig::new(&[33, 64, 64, 1]).build(0).unwrap();
    let mut grads = net.zero_grad();
    grads.as_mut_slice().iter_mut().enumerate().for_each(|(k, g)| *g = ((k * 37 % 101) as f64 - 50.0) * 1e-3);
    let zero = net.zero_grad();
    let (mut fresh_net, mut fresh) = (net.clone(), Adam::for_mlp(AdamConfig::new(1e-3), &net).unwrap());
    fresh.step_mlp(&mut fresh_net, &grads).unwrap();
    let (mut aged_net, mut aged) = (fresh_net.clone(), fresh.clone());
    for _ in 0..20_000 {
        aged.step_mlp(&mut aged_net, &zero).unwrap();
    }
    g.throughput(Throughput::Elements(net.num_params() as u64));
    g.bench_function("zero_grads_after_1_step", |b| b.iter(|| fresh.clone().step_mlp(&mut fresh_net, &zero).unwrap()));
    g.bench_function("zero_grads_after_20000_steps", |b| {
        b.iter(|| aged.clone().step_mlp(&mut aged_net, &zero).unwrap())
    });
    g.finish();
}

/// The hidden activations of one critic layer at the tuned preset's shapes (40 rows × 64
/// units): `tanh` against a ReLU, the element-wise work a tanh critic adds to an update.
fn activations(c: &mut Criterion) {
    let mut g = c.benchmark_group("activation");
    let z: Vec<f64> = (0..40 * 64).map(|i| ((i * 37 % 211) as f64 - 105.0) / 40.0).collect();
    let mut a = vec![0.0; z.len()];
    g.throughput(Throughput::Elements(z.len() as u64));
    for (name, act) in [("tanh_40x64", nn_lite::Activation::Tanh), ("relu_40x64", nn_lite::Activation::Relu)] {
        g.bench_function(name, |b| b.iter(|| act.apply_slice(black_box(&z), &mut a).expect("equal lengths")));
    }
    g.finish();
}

criterion_group!(benches, forward_backward, adam_zero_gradients, activations);
criterion_main!(benches);
