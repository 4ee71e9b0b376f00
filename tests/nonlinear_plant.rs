//! A nonlinear plant (two coupled tanks) through the public `Plant` trait: simulated, tuned by
//! `emtd3::tune` and by `find_optimum`, end to end.

use emtd3::{TuneConfig, tune};
use emtd3_lab::tanks::CoupledTanks;
use pid_plant::{
    AntiWindup, ClosedLoop, GainBox, Gains, IntegralSum, PidOptions, Plant, Profile, Saturation, Trajectory,
};
use pid_tune::{OptimumSearch, find_optimum};

fn tank_loop() -> ClosedLoop<CoupledTanks> {
    let options =
        PidOptions { integral: IntegralSum::Rectangle, anti_windup: AntiWindup::Conditional, ..PidOptions::default() };
    ClosedLoop::new(
        CoupledTanks::lab_scale(),
        Saturation::new(0.0, 1.0).unwrap(),
        options,
        Profile::constant(0.3).unwrap(),
        300,
    )
    .unwrap()
}

fn gain_box() -> GainBox {
    GainBox::new([0.0; 3], [50.0, 300.0, 60.0]).unwrap()
}

#[test]
fn the_simulator_is_converged_in_its_sub_steps_and_settles_at_the_closed_form_level() {
    // 20 RK4 sub-steps per 2 s interval against 200: the same trajectory to a micrometre (√h
    // is not smooth at an empty tank, so the start converges slowest).
    let mut coarse = CoupledTanks::lab_scale();
    let mut fine = CoupledTanks::new([0.01, 0.01], [5e-5, 5e-5], 2.4e-4, 2.0, 200, 2).unwrap();
    coarse.reset();
    fine.reset();
    let mut worst: f64 = 0.0;
    for n in 0..400 {
        let u = if n < 200 { 0.7 } else { 0.3 };
        worst = worst.max((coarse.output() - fine.output()).abs());
        coarse.advance(u);
        fine.advance(u);
    }
    assert!(worst < 1e-6, "20 vs 200 sub-steps differ by {worst} m");
    // Outflow = inflow at rest: h = (k u / a)² / (2 g) in both tanks.
    for _ in 0..5000 {
        coarse.advance(0.3);
    }
    let h = coarse.steady_level(0.3);
    assert!((coarse.levels()[0] - h).abs() < 1e-9 && (coarse.output() - h).abs() < 1e-9);
    // The pipe delays the pump by two samples: nothing moves before n = 2.
    coarse.reset();
    coarse.advance(1.0);
    coarse.advance(1.0);
    assert_eq!(coarse.levels(), [0.0, 0.0]);
    coarse.advance(1.0);
    assert!(coarse.levels()[0] > 0.0);
}

#[test]
fn find_optimum_and_tune_both_tune_the_nonlinear_loop() {
    let mut lp = tank_loop();
    let b = gain_box();
    let opt = find_optimum(&lp, &b, &OptimumSearch::with_step([10.0, 60.0, 20.0])).unwrap();
    let mut traj = Trajectory::default();
    // The polished optimum has the ISE it claims, and holds the level at the setpoint.
    assert_eq!(lp.simulate(opt.gains, &mut traj).unwrap(), opt.ise);
    assert!((traj.y[299] - 0.3).abs() < 0.003, "final level {}", traj.y[299]);
    // It beats every point of the coarse grid and a plain PI from the box's middle.
    assert!(opt.ise <= opt.grid_ise);
    let pi = lp.ise_or_inf(Gains::new(25.0, 150.0, 0.0).unwrap(), &mut traj);
    assert!(opt.ise < pi, "{} vs {pi}", opt.ise);

    let cfg = TuneConfig { interactions: 150, ..TuneConfig::tuned_for_paper_loop() };
    let r = tune(&lp, &b, &cfg, 3).unwrap();
    assert_eq!(r.explored.len(), 150);
    assert!(b.contains(r.gains.to_array()) || r.gains.ti() == b.ti_floor());
    // The ISE it reports is the loop's, and no tuner beats the optimum.
    assert_eq!(lp.ise_or_inf(r.gains, &mut traj), r.ise);
    assert!(r.ise >= opt.ise * (1.0 - 1e-12));
    // Bit-identical for the same seed.
    assert_eq!(tune(&lp, &b, &cfg, 3).unwrap(), r);
}
