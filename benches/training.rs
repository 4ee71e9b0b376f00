//! One agent update, one training interaction, one whole training run (Case I).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use emtd3::{Algorithm, Emtd3, Emtd3Config, PidEnvConfig, PidTuningEnv, TuneConfig, tune};
use pid_plant::paper;
use rl_core::{Agent, Env, Transition, UniformReplay};

/// An agent and a buffer after `warm` interactions on the paper's Case I.
fn warmed(
    algorithm: Algorithm,
    warm: usize,
    hidden: usize,
    batch: usize,
    critic: nn_lite::Activation,
) -> (Emtd3, UniformReplay, PidTuningEnv, Vec<f64>) {
    let mut env =
        PidTuningEnv::new(paper::closed_loop().unwrap(), paper::case_i_box(), PidEnvConfig::tuned_for_paper_loop())
            .unwrap();
    let cfg = Emtd3Config {
        hidden: vec![hidden, hidden],
        batch_size: batch,
        critic_activation: critic,
        ..Emtd3Config::tuned_for_paper_loop().with_algorithm(algorithm)
    };
    let mut agent = Emtd3::new(cfg, 30, 3, 0).unwrap();
    let mut buf = UniformReplay::new(100_000, 30, 3).unwrap();
    let mut obs = env.reset(0).unwrap();
    for _ in 0..warm {
        interaction(&mut agent, &mut buf, &mut env, &mut obs);
    }
    (agent, buf, env, obs)
}

/// One closed-loop run plus one agent update.
fn interaction(agent: &mut Emtd3, buf: &mut UniformReplay, env: &mut PidTuningEnv, obs: &mut Vec<f64>) {
    let (mut u, mut a) = ([0.0; 3], [0.0; 3]);
    let step = rl_core::interact(env, agent, buf, obs, &mut u, &mut a).unwrap();
    agent.update(buf).unwrap();
    *obs = if step.done() { env.reset(0).unwrap() } else { step.observation };
}

/// One time-step's bookkeeping and one update. Time-steps alternate, as in training (the actor
/// updates on every second one).
fn step(agent: &mut Emtd3, buf: &UniformReplay) -> rl_core::UpdateStats {
    agent
        .observe(&Transition {
            observation: &[0.0; 30],
            action: &[0.0; 3],
            reward: 0.0,
            next_observation: &[0.0; 30],
            terminated: false,
        })
        .unwrap();
    black_box(agent.update(buf).unwrap())
}

/// The floating-point operations (a multiply-add is two) of a forward pass's products over an MLP
/// with layer `sizes` on `batch` rows: `X Wᵀ`, layer by layer.
fn forward_flops(sizes: &[usize], batch: usize) -> f64 {
    sizes.windows(2).map(|w| 2.0 * (batch * w[0] * w[1]) as f64).sum()
}

/// The same of a backward pass as `nn_lite::Mlp` runs it: `Δᵀ X` of every layer if `weights`, and
/// `Δ W` of every layer but the first, whose `first_dx` input columns alone are computed.
fn backward_flops(sizes: &[usize], batch: usize, weights: bool, first_dx: usize) -> f64 {
    let mut flops = 0.0;
    for (l, w) in sizes.windows(2).enumerate() {
        let (i, o) = (w[0], w[1]);
        let inputs = if l == 0 { first_dx } else { i };
        flops += 2.0 * (batch * o * (if weights { i } else { 0 } + inputs)) as f64;
    }
    flops
}

/// The update's arithmetic against the layers' measured speed, for a TD3 update with `γ = 0` (the
/// tuned preset: no target networks). Per update both critics fit (line 19: forward, and backward
/// for the parameters only); every second update the actor steps (lines 26–27: the actor's
/// forward, critic 1's forward, its `∂Q/∂a` — the action's columns only — and the actor's
/// backward for its parameters). Adam's steps are timed apart: a square root and a division per
/// parameter, work the products' rate does not measure.
fn print_bound(hidden: usize, batch: usize) {
    let (obs, act) = (30, 3);
    let critic = [obs + act, hidden, hidden, 1];
    let actor = [obs, hidden, hidden, act];
    let fit = forward_flops(&critic, batch) + backward_flops(&critic, batch, true, 0);
    let actor_step = forward_flops(&actor, batch)
        + forward_flops(&critic, batch)
        + backward_flops(&critic, batch, false, act)
        + backward_flops(&actor, batch, true, 0);
    let flops = 2.0 * fit + actor_step / 2.0;
    let best_of_five = |f: &mut dyn FnMut()| {
        (0..200).for_each(|_| f());
        (0..5)
            .map(|_| {
                let start = std::time::Instant::now();
                (0..2000).for_each(|_| f());
                start.elapsed().as_secs_f64() / 2000.0
            })
            .fold(f64::INFINITY, f64::min)
    };
    // The products' speed at these shapes: forward + backward of a critic (every product, the
    // whole first layer's `∂L/∂x` included), timed; the best of five: the machine's rate, not its noise.
    let net = nn_lite::MlpConfig::new(&critic).build(0).unwrap();
    let x = faer::Mat::from_fn(batch, obs + act, |i, j| ((i * 31 + j * 7) % 13) as f64 / 13.0 - 0.5);
    let d = faer::Mat::from_fn(batch, 1, |i, _| (i % 5) as f64 * 0.01);
    let (mut ws, mut grads) = (nn_lite::Workspace::default(), net.zero_grad());
    let pass = best_of_five(&mut || {
        net.forward(x.as_ref(), &mut ws).unwrap();
        net.backward(&mut ws, d.as_ref(), Some(&mut grads)).unwrap();
    });
    let rate = (forward_flops(&critic, batch) + backward_flops(&critic, batch, true, obs + act)) / pass;
    // Adam: both critics every update, the actor every second one.
    let mut params = net.params().to_vec();
    let g: Vec<f64> = (0..params.len()).map(|i| ((i % 7) as f64 - 3.0) * 1e-3).collect();
    let mut adam = nn_lite::Adam::new(nn_lite::AdamConfig::new(1e-3), params.len()).unwrap();
    let adam_step = best_of_five(&mut || adam.step(&mut params, &g).unwrap());
    let actor_params = nn_lite::MlpConfig::new(&actor).build(0).unwrap().num_params();
    let stepped = 2.0 * net.num_params() as f64 + actor_params as f64 / 2.0;
    let adam_time = adam_step / net.num_params() as f64 * stepped;
    let products = flops / rate;
    eprintln!(
        "bound: td3_h{hidden}_b{batch} is {:.2} MFLOP of products an update; the layers run at {:.1} GFLOP/s here, \
         so at least {:.0} µs; with its Adam steps ({stepped:.0} parameters, {:.1} ns each) at least {:.0} µs",
        flops / 1e6,
        rate / 1e9,
        products * 1e6,
        adam_step / net.num_params() as f64 * 1e9,
        (products + adam_time) * 1e6
    );
}

fn updates(c: &mut Criterion) {
    eprintln!("machine: {}", emtd3_lab::machine());
    print_bound(64, 40);
    let mut g = c.benchmark_group("update");
    use nn_lite::Activation::{Relu, Tanh};
    for (name, alg, hidden, batch, act) in [
        ("td3_h64_b40", Algorithm::Td3, 64, 40, Relu),
        ("td3_h64_b40_tanh_critics", Algorithm::Td3, 64, 40, Tanh),
        ("emtd3_warmup_h64_b40", Algorithm::Sac, 64, 40, Relu),
        ("td3_h64_b256", Algorithm::Td3, 64, 256, Relu),
        ("td3_h256_b40", Algorithm::Td3, 256, 40, Relu),
    ] {
        let (mut agent, buf, _, _) = warmed(alg, 200, hidden, batch, act);
        g.bench_function(name, |b| b.iter(|| step(&mut agent, &buf)));
    }
    // The same update after 100 000 interactions (a full replay buffer's worth of training, as
    // a long run reaches): it must cost what it costs after 200 (Adam's subnormals flushed).
    let (mut agent, buf, _, _) = warmed(Algorithm::Td3, 100_000, 64, 40, Tanh);
    g.sample_size(20);
    g.bench_function("td3_h64_b40_tanh_critics_after_100k", |b| b.iter(|| step(&mut agent, &buf)));
    g.finish();
}

fn training(c: &mut Criterion) {
    let mut g = c.benchmark_group("training");
    let (mut agent, mut buf, mut env, mut obs) =
        warmed(Emtd3Config::tuned_for_paper_loop().algorithm, 200, 64, 40, nn_lite::Activation::Tanh);
    g.bench_function("interaction", |b| b.iter(|| interaction(&mut agent, &mut buf, &mut env, &mut obs)));
    g.sample_size(10);
    let lp = paper::closed_loop().unwrap();
    let cfg = TuneConfig::tuned_for_paper_loop();
    g.bench_function("case_i_run_1000", |b| {
        b.iter(|| tune(&lp, &paper::case_i_box(), &cfg, black_box(0)).unwrap().ise)
    });
    g.finish();
}

criterion_group!(benches, updates, training);
criterion_main!(benches);
