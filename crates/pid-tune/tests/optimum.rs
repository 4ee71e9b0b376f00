//! The global-optimum search: exact against brute force, deterministic across threads.

use pid_plant::*;
use pid_tune::*;

fn coarse() -> OptimumSearch {
    OptimumSearch::with_step([1.0, 1.0, 1.0])
}

#[test]
fn grid_matches_brute_force_and_polish_improves() {
    let mut lp = paper::closed_loop().unwrap();
    let bounds = paper::case_i_box();
    let opt = find_optimum(&lp, &bounds, &coarse()).unwrap();
    let mut t = Trajectory::default();
    let mut best = (f64::INFINITY, [0.0; 3]);
    for a in 0..=15 {
        for b in 0..=15 {
            for c in 0..=10 {
                let g = [a as f64, b as f64, c as f64];
                // τI = 0 stands for the box's floor, 0.01 s.
                let ise = lp.ise_or_inf(Gains::new(g[0], g[1].max(0.01), g[2]).unwrap(), &mut t);
                if ise < best.0 {
                    best = (ise, g);
                }
            }
        }
    }
    assert_eq!(opt.grid_ise, best.0);
    assert_eq!(opt.grid_gains, bounds.gains(best.1).unwrap());
    assert!(opt.ise <= opt.grid_ise);
    assert!(bounds.contains(opt.gains.to_array()));
    assert!(opt.evaluations > 16 * 16 * 11);
    // The polished point really has the ISE it claims.
    assert_eq!(lp.ise_or_inf(opt.gains, &mut t), opt.ise);
}

#[test]
fn optimum_is_bit_identical_for_any_thread_count() {
    let lp = paper::closed_loop().unwrap();
    let s = OptimumSearch { grid: Grid::Step([0.5; 3]), refine: None };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| find_optimum(&lp, &paper::case_ii_box(), &s).unwrap())
    };
    let one = run(1);
    for threads in [2, 3, 7] {
        assert_eq!(one, run(threads));
    }
}

#[test]
fn nelder_mead_finds_a_bounded_quadratic_minimum() {
    let f = |x: &[f64]| (x[0] - 0.3).powi(2) + 10.0 * (x[1] - 0.7).powi(2) + (x[2] + 1.0).powi(2);
    let r = nelder_mead(f, &[0.5; 3], &[0.1; 3], &[0.0; 3], &[1.0; 3], NelderMeadOptions::default()).unwrap();
    assert!(r.converged);
    assert!((r.x[0] - 0.3).abs() < 1e-6 && (r.x[1] - 0.7).abs() < 1e-6 && r.x[2].abs() < 1e-9, "{:?}", r.x);
}

/// The pruned search (a coarse first pass for the bound, then the whole grid in SIMD lanes)
/// finds exactly the brute-force minimum, first in index order, on a grid whose axes are not
/// multiples of the coarse pass's stride, a lag with dead time and a setpoint step.
#[test]
fn pruned_grid_is_exact_on_another_loop() {
    let plant = DiscretePlant::new(
        &TransferFunction::fopdt(1.5, 5.0, 2.0).unwrap(),
        0.5,
        Discretisation::Zoh,
        DelayRounding::Exact,
    )
    .unwrap();
    let mut lp = ClosedLoop::new(
        plant,
        Saturation::new(-2.0, 3.0).unwrap(),
        PidOptions::default(),
        Profile::steps(1.0, &[(70, 0.4)]).unwrap(),
        120,
    )
    .unwrap();
    let bounds = GainBox::new([0.1, 0.5, 0.0], [8.0, 12.0, 3.0]).unwrap();
    let step = [0.3, 0.7, 0.4];
    let opt = find_optimum(&lp, &bounds, &OptimumSearch { grid: Grid::Step(step), refine: None }).unwrap();
    let mut t = Trajectory::default();
    let mut best = (f64::INFINITY, [0.0; 3]);
    for a in 0..27 {
        for b in 0..17 {
            for c in 0..8 {
                let g = [0.1 + a as f64 * step[0], 0.5 + b as f64 * step[1], c as f64 * step[2]];
                let ise = lp.ise_or_inf(bounds.gains(g).unwrap(), &mut t);
                if ise < best.0 {
                    best = (ise, g);
                }
            }
        }
    }
    assert_eq!(opt.grid_points, 27 * 17 * 8);
    assert_eq!(opt.grid_ise.to_bits(), best.0.to_bits());
    assert_eq!(opt.grid_gains, bounds.gains(best.1).unwrap());
}

/// On a plant measured with noise every run is one draw: the search still answers (the best
/// draw), however the first pass's bound compares with the grid's draws.
#[test]
fn a_noisy_plant_still_gets_an_answer() {
    let lp = paper::closed_loop().unwrap();
    for sigma in [0.01, 0.5] {
        let noisy = ClosedLoop::new(
            MeasurementNoise::new(lp.plant().clone(), sigma, 11).unwrap(),
            lp.actuator(),
            lp.options(),
            lp.setpoint().clone(),
            lp.horizon(),
        )
        .unwrap();
        let opt = find_optimum(&noisy, &paper::case_i_box(), &OptimumSearch { grid: Grid::Points(2000), refine: None })
            .unwrap();
        assert!(opt.grid_ise.is_finite() && opt.grid_ise > 0.0, "{opt:?}");
    }
}

#[test]
fn find_optimum_in_lanes_finds_the_same_bits_as_one_by_one() {
    let lp = pid_plant::paper::closed_loop().unwrap();
    let scalar = pid_plant::ClosedLoop::new(
        pid_plant::batch::OneByOne(lp.plant().clone()),
        lp.actuator(),
        lp.options(),
        lp.setpoint().clone(),
        lp.horizon(),
    )
    .unwrap();
    let search = pid_tune::OptimumSearch { grid: pid_tune::Grid::Points(20_000), refine: None };
    let (a, b) = (
        pid_tune::find_optimum(&lp, &pid_plant::paper::case_i_box(), &search).unwrap(),
        pid_tune::find_optimum(&scalar, &pid_plant::paper::case_i_box(), &search).unwrap(),
    );
    assert_eq!(a.grid_ise.to_bits(), b.grid_ise.to_bits());
    assert_eq!(a.grid_gains, b.grid_gains);
    // And the loop without `linear` answers `ise_batch` one by one with the same bits.
    let gains: Vec<Gains> = (0..38)
        .map(|k| {
            let k = k as f64;
            Gains::new(0.3 * k, 2.0 + (k * 1.7) % 13.0, (k * 0.9) % 6.0).unwrap()
        })
        .collect();
    let (mut x, mut y) = (vec![0.0; gains.len()], vec![0.0; gains.len()]);
    lp.clone().ise_batch(&gains, 5000.0, &mut x).unwrap();
    scalar.clone().ise_batch(&gains, 5000.0, &mut y).unwrap();
    assert_eq!(x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
}
