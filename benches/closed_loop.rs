//! Closed-loop simulation and the optimum search.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use pid_plant::batch::OneByOne;
use pid_plant::{ClosedLoop, Gains, PidOptions, Profile, Trajectory, paper};
use pid_tune::{
    ConstrainedSearch, Grid, Objective, OptimumSearch, Spec, benchmark, find_constrained_optimum, find_optimum,
};

fn closed_loop(c: &mut Criterion) {
    eprintln!("machine: {}", emtd3_lab::machine());
    let mut lp = paper::closed_loop().unwrap();
    let gains = Gains::new(2.8, 12.7, 5.3).unwrap();
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut g = c.benchmark_group("closed_loop");
    g.bench_function("paper_200", |b| b.iter(|| lp.simulate(black_box(gains), &mut traj).unwrap()));
    for k in [50usize, 200, 800, 3200] {
        let mut lpk = ClosedLoop::new(
            lp.plant().clone(),
            lp.actuator(),
            PidOptions::default(),
            Profile::constant(7.5).unwrap(),
            k,
        )
        .unwrap();
        g.bench_function(format!("paper_k{k}"), |b| b.iter(|| lpk.simulate(black_box(gains), &mut traj).unwrap()));
    }
    // 1024 gain triples of the Case I box, in SIMD lanes and one by one (the same bits).
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = |hi: f64| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        hi * (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let candidates: Vec<Gains> =
        (0..1024).map(|_| Gains::new(0.1 + uniform(14.9), 1.0 + uniform(14.0), uniform(10.0)).unwrap()).collect();
    let mut out = vec![0.0; candidates.len()];
    g.throughput(criterion::Throughput::Elements(candidates.len() as u64));
    g.bench_function("batch_1024", |b| {
        b.iter(|| lp.ise_batch(black_box(&candidates), f64::INFINITY, &mut out).unwrap())
    });
    g.bench_function("scalar_1024", |b| {
        b.iter(|| {
            for (g, o) in candidates.iter().zip(out.iter_mut()) {
                *o = lp.ise_or_inf(black_box(*g), &mut traj);
            }
        })
    });
    g.finish();
}

fn optimum(c: &mut Criterion) {
    let lp = paper::closed_loop().unwrap();
    let mut g = c.benchmark_group("optimum");
    g.sample_size(10);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let coarse = OptimumSearch::with_step([0.5; 3]);
    g.bench_function("case_i_step_0.5_1thread", |b| {
        b.iter(|| pool.install(|| find_optimum(&lp, &paper::case_i_box(), &coarse).unwrap()))
    });
    let fine = OptimumSearch::with_step([0.1; 3]);
    g.bench_function("case_i_step_0.1_1thread", |b| {
        b.iter(|| pool.install(|| find_optimum(&lp, &paper::case_i_box(), &fine).unwrap()))
    });
    // The same search one run at a time: the plant without `Plant::linear`, its fast kernel kept.
    let scalar =
        ClosedLoop::new(OneByOne(lp.plant().clone()), lp.actuator(), lp.options(), lp.setpoint().clone(), 200).unwrap();
    g.bench_function("case_i_step_0.1_1thread_one_by_one", |b| {
        b.iter(|| pool.install(|| find_optimum(&scalar, &paper::case_i_box(), &fine).unwrap()))
    });
    // A batch plant (e^{−s}/(1 + s)) on 40 000 grid points, without and with a spec: the same
    // objective (setpoint ISE), grid and pool; the constrained search's polish is its default.
    let (lp, bounds) = benchmark::batch().unwrap()[2].setup().unwrap();
    let unconstrained = OptimumSearch { grid: Grid::Points(40_000), ..OptimumSearch::default() };
    g.bench_function("unconstrained", |b| b.iter(|| find_optimum(&lp, &bounds, &unconstrained).unwrap()));
    let constrained = ConstrainedSearch::new(Objective::Ise, Spec::balanced());
    g.bench_function("constrained", |b| b.iter(|| find_constrained_optimum(&lp, &bounds, &constrained).unwrap()));
    let grid_only = ConstrainedSearch { refine: None, ..constrained };
    g.bench_function("constrained_grid_only", |b| {
        b.iter(|| find_constrained_optimum(&lp, &bounds, &grid_only).unwrap())
    });
    let load = ConstrainedSearch::new(Objective::Both { load: 1.0 }, Spec::balanced());
    g.bench_function("constrained_both", |b| b.iter(|| find_constrained_optimum(&lp, &bounds, &load).unwrap()));
    g.finish();
}

criterion_group!(benches, closed_loop, optimum);
criterion_main!(benches);
