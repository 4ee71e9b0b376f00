//! The PID against eq. (1) computed by hand, the loop against its convention, and the metrics.

use approx::assert_relative_eq;
use pid_plant::*;

fn sat() -> Saturation {
    Saturation::new(paper::U_MIN, paper::U_MAX).unwrap()
}

#[test]
fn ideal_pid_is_paper_equation_one() {
    let (kp, ti, td, dt) = (1.7, 3.0, 0.8, 1.0);
    let mut pid = Pid::new(Gains::new(kp, ti, td).unwrap(), PidOptions::default(), dt, Some(sat())).unwrap();
    let errors = [2.0, 1.5, -0.5, 0.25, 3.0];
    let (mut sum, mut prev) = (0.0, 0.0);
    for &e in &errors {
        sum += e;
        let expected = (kp * (e + sum / ti + td * (e - prev) / dt)).clamp(paper::U_MIN, paper::U_MAX);
        prev = e;
        let u = pid.update(e, 0.0);
        assert_relative_eq!(u, expected, max_relative = 1e-14);
    }
}

#[test]
fn parallel_and_ideal_forms_agree() {
    let ideal = Gains::new(2.0, 4.0, 1.5).unwrap();
    let par = Gains::from_parallel(ideal.kp(), ideal.ki(), ideal.kd()).unwrap();
    assert_relative_eq!(par.ti(), 4.0, max_relative = 1e-15);
    let mut lp = paper::closed_loop().unwrap();
    let (mut a, mut b) = (Trajectory::default(), Trajectory::default());
    let ia = lp.simulate(ideal, &mut a).unwrap();
    let ib = lp.simulate(par, &mut b).unwrap();
    assert_relative_eq!(ia, ib, max_relative = 1e-12);
    for n in 0..a.len() {
        assert_relative_eq!(a.u[n], b.u[n], epsilon = 1e-10);
    }
}

#[test]
fn rectangle_integral_scales_by_dt() {
    let g = Gains::new(1.0, 1.0, 0.0).unwrap();
    let opts = PidOptions { integral: IntegralSum::Rectangle, ..PidOptions::default() };
    let mut pid = Pid::new(g, opts, 0.25, None).unwrap();
    for _ in 0..4 {
        pid.update(1.0, 0.0);
    }
    assert_relative_eq!(pid.integral(), 1.0, max_relative = 1e-15);
}

#[test]
fn derivative_on_measurement_has_no_kick_and_filter_smooths() {
    // PD (no integral action): u = e + D, so u − e is the derivative term.
    let g = Gains::new(1.0, f64::INFINITY, 1.0).unwrap();
    let mut on_error = Pid::new(g, PidOptions::default(), 1.0, None).unwrap();
    let opts = PidOptions { derivative_on: DerivativeOn::Measurement, ..PidOptions::default() };
    let mut on_meas = Pid::new(g, opts, 1.0, None).unwrap();
    assert_eq!(on_error.update(1.0, 0.0) - 1.0, 1.0); // kick: e_0 − e_{−1} = 1
    assert_eq!(on_meas.update(1.0, 0.0) - 1.0, 0.0);
    assert_eq!(on_meas.update(1.0, 0.5) - 0.5, -0.5);
    // Filtered: D_n = a D_{n−1} + (1 − a) Kd Δe/Δt with a = T_f/(T_f + Δt).
    let opts = PidOptions { derivative_filter: Some(DerivativeFilter::Time(3.0)), ..PidOptions::default() };
    let mut filtered = Pid::new(g, opts, 1.0, None).unwrap();
    assert_relative_eq!(filtered.update(1.0, 0.0) - 1.0, 0.25);
    assert_relative_eq!(filtered.update(1.0, 0.0) - 1.0, 0.75 * 0.25);
    assert_eq!(on_error.integral(), 0.0);
}

#[test]
fn a_filter_as_a_ratio_is_the_filter_of_its_time_constant() {
    // T_f = τD/N: N = 4 with τD = 2 s is T_f = 0.5 s, the same controller bit for bit.
    let g = Gains::new(1.5, 3.0, 2.0).unwrap();
    let of = |f| PidOptions { derivative_filter: Some(f), ..PidOptions::default() };
    let mut ratio = Pid::new(g, of(DerivativeFilter::Ratio(4.0)), 0.1, None).unwrap();
    let mut time = Pid::new(g, of(DerivativeFilter::Time(0.5)), 0.1, None).unwrap();
    for n in 0..50 {
        let y = (n as f64 * 0.37).sin();
        assert_eq!(ratio.update(1.0, y).to_bits(), time.update(1.0, y).to_bits());
    }
    // Without a derivative time there is nothing to filter: the PI controller itself.
    let pi = Gains::new(1.5, 3.0, 0.0).unwrap();
    let mut ratio = Pid::new(pi, of(DerivativeFilter::Ratio(10.0)), 0.1, None).unwrap();
    let mut plain = Pid::new(pi, PidOptions::default(), 0.1, None).unwrap();
    assert_eq!(ratio.update(1.0, 0.2), plain.update(1.0, 0.2));
}

#[test]
fn reset_returns_to_rest() {
    let mut pid = Pid::new(Gains::new(1.0, 2.0, 1.0).unwrap(), PidOptions::default(), 1.0, None).unwrap();
    let first = pid.update(1.0, 0.0);
    pid.update(2.0, 0.3);
    pid.reset();
    assert_eq!(pid.update(1.0, 0.0), first);
}

#[test]
fn back_calculation_tracks_the_limit() {
    // A huge integral drive saturates; with back-calculation the integral settles where
    // I = u_max − P (up to the tracking term), instead of growing without bound.
    let g = Gains::new(1.0, 1.0, 0.0).unwrap();
    let opts = PidOptions { anti_windup: AntiWindup::BackCalculation { tracking_time: 2.0 }, ..PidOptions::default() };
    let limits = Saturation::new(-1.0, 1.0).unwrap();
    let mut pid = Pid::new(g, opts, 1.0, Some(limits)).unwrap();
    for _ in 0..200 {
        assert_eq!(pid.update(5.0, 0.0), 1.0);
    }
    // I_n = I + Ki e + (Δt/T_t)(u_max − (Kp e + I + Ki e)) = 0.5 I + 0.5 with e = 5: fixed point I = 1.
    assert_relative_eq!(pid.integral(), 1.0, max_relative = 1e-9);
    let mut clamp_only = Pid::new(g, PidOptions::default(), 1.0, Some(limits)).unwrap();
    for _ in 0..200 {
        clamp_only.update(5.0, 0.0);
    }
    assert_eq!(clamp_only.integral(), 1000.0);
}

#[test]
fn closed_loop_follows_the_convention_step_by_step() {
    // Re-implement the loop of docs/CLOSED_LOOP.md independently with the plant's own simulate().
    let mut lp = paper::closed_loop().unwrap();
    let (kp, ti, td) = (2.2, 6.0, 3.0);
    let mut traj = Trajectory::default();
    let ise = lp.simulate(Gains::new(kp, ti, td).unwrap(), &mut traj).unwrap();
    let plant = lp.plant();
    let mut u_hist = Vec::new();
    let (mut sum, mut prev, mut my_ise) = (0.0, 0.0, 0.0);
    for n in 0..paper::HORIZON {
        // y_n from the open-loop response to the controls so far (u_n does not affect y_n).
        let mut inputs = u_hist.clone();
        inputs.push(0.0);
        let y = plant.simulate(&inputs)[n];
        let e = paper::SETPOINT - y;
        sum += e;
        let u = (kp * (e + sum / ti + td * (e - prev))).clamp(-20.0, 100.0);
        prev = e;
        my_ise += e * e;
        u_hist.push(u);
        assert!((traj.y[n] - y).abs() < 1e-9, "y at {n}");
        assert!((traj.u[n] - u).abs() < 1e-8, "u at {n}");
    }
    assert_relative_eq!(ise, my_ise, max_relative = 1e-10);
    assert_eq!(traj.y[0], 0.0);
    assert!(traj.y[..=10].iter().all(|&y| y == 0.0), "dead time of 10 samples");
}

#[test]
fn trajectory_buffers_are_reused_without_reallocation() {
    let mut lp = paper::closed_loop().unwrap();
    let mut traj = Trajectory::with_capacity(lp.horizon());
    lp.simulate(Gains::new(1.0, 5.0, 1.0).unwrap(), &mut traj).unwrap();
    let ptrs = (traj.y.as_ptr(), traj.u.as_ptr(), traj.e.as_ptr(), traj.y_sp.as_ptr());
    for k in 1..50 {
        lp.simulate(Gains::new(k as f64 * 0.1, 5.0, 1.0).unwrap(), &mut traj).unwrap();
        assert_eq!(ptrs, (traj.y.as_ptr(), traj.u.as_ptr(), traj.e.as_ptr(), traj.y_sp.as_ptr()));
    }
}

#[test]
fn setpoint_steps_and_load_disturbance() {
    let lp = paper::closed_loop().unwrap();
    let plant = lp.plant().clone();
    let sp = Profile::steps(0.0, &[(20, 5.0)]).unwrap();
    let mut lp2 =
        ClosedLoop::new(plant, lp.actuator(), PidOptions::default(), sp, 300).unwrap().with_disturbance(Disturbance {
            input: DisturbanceInput::PlantInput,
            profile: Profile::steps(0.0, &[(150, -3.0)]).unwrap(),
        });
    let mut t = Trajectory::default();
    lp2.simulate(Gains::new(1.5, 8.0, 2.0).unwrap(), &mut t).unwrap();
    assert!(t.y[..30].iter().all(|&y| y == 0.0), "nothing moves before the step plus the dead time");
    assert!((t.y[149] - 5.0).abs() < 0.05, "settled before the disturbance: {}", t.y[149]);
    assert!(t.y[175] < 4.9, "the load disturbance pulls y down");
    assert!((t.y[299] - 5.0).abs() < 0.05, "integral action rejects it: {}", t.y[299]);
}

#[test]
fn metrics_on_a_synthetic_response() {
    let mut t = Trajectory::default();
    // y: 0, 0.5, 1.2, 0.9, 1.01, 1.0 … towards setpoint 1.
    t.y = vec![0.0, 0.5, 1.2, 0.9, 1.01, 1.0, 1.0];
    t.y_sp = vec![1.0; 7];
    t.e = t.y.iter().map(|y| 1.0 - y).collect();
    t.u = vec![1.0, 3.0, 2.0, 2.0, 0.0, 1.0, 1.0];
    let m = Metrics::from_trajectory(&t, 2.0);
    assert_relative_eq!(m.overshoot, 0.2, max_relative = 1e-12);
    // 10 % at n = 0.2, 90 % at n = 1 + 0.4/0.7.
    assert_relative_eq!(m.rise_time.unwrap(), 2.0 * (1.0 + 0.4 / 0.7 - 0.2), max_relative = 1e-12);
    assert_eq!(m.settling_time, Some(8.0)); // last outside the 2 % band at n = 3
    // Integrals at Δt = 2 s: Σ e² Δt and Σ t |e| Δt.
    assert_relative_eq!(m.ise, 2.0 * (1.0 + 0.25 + 0.04 + 0.01 + 0.0001), max_relative = 1e-12);
    assert_relative_eq!(m.iae, 2.0 * (1.0 + 0.5 + 0.2 + 0.1 + 0.01), max_relative = 1e-12);
    assert_relative_eq!(m.itae, 2.0 * 2.0 * (0.5 + 2.0 * 0.2 + 3.0 * 0.1 + 4.0 * 0.01), max_relative = 1e-12);
    assert_relative_eq!(m.total_variation, 2.0 + 1.0 + 0.0 + 2.0 + 1.0, max_relative = 1e-12);
    assert_eq!(m.steady_state_error, 0.0);
}

#[test]
fn first_order_open_loop_metrics_match_closed_form() {
    // P-only on a first-order plant without delay is a first-order closed loop:
    // y_∞ = K Kp/(1 + K Kp) r, so the steady-state error is r/(1 + K Kp).
    let tf = TransferFunction::new(&[2.0], &[5.0, 1.0]).unwrap();
    let p = DiscretePlant::new(&tf, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let sat = Saturation::new(-1e6, 1e6).unwrap();
    let mut lp = ClosedLoop::new(p, sat, PidOptions::default(), Profile::constant(3.0).unwrap(), 2000).unwrap();
    let mut t = Trajectory::default();
    lp.simulate(Gains::new(1.5, f64::INFINITY, 0.0).unwrap(), &mut t).unwrap();
    let m = Metrics::from_trajectory(&t, 0.1);
    assert_relative_eq!(m.steady_state_error, 3.0 / (1.0 + 3.0), max_relative = 1e-9);
}

#[test]
fn the_integral_in_seconds_is_the_papers_plain_sum_bit_for_bit_at_dt_1() {
    let paper = paper::closed_loop().unwrap();
    assert_eq!(paper.options(), PidOptions::paper());
    let mut seconds = paper.clone().with_options(PidOptions::default()).unwrap();
    assert_eq!(PidOptions::default().integral, IntegralSum::Rectangle);
    let mut paper = paper;
    let (mut a, mut b) = (Trajectory::default(), Trajectory::default());
    for (kp, ti, td) in [(2.8, 12.7, 5.3), (1.0, 0.01, 0.0), (15.0, 3.0, 10.0), (0.3, 150.0, 1.0)] {
        let g = Gains::new(kp, ti, td).unwrap();
        let (x, y) = (paper.simulate(g, &mut a), seconds.simulate(g, &mut b));
        assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
        assert_eq!(a, b);
    }
}

#[test]
fn at_other_sampling_intervals_ti_is_in_seconds_only_with_the_rectangle_integral() {
    // Kp = 1, τI = 2 s, e ≡ 1: after t = 2 s the integral term equals the proportional one.
    let g = Gains::new(1.0, 2.0, 0.0).unwrap();
    for dt in [0.1, 0.5, 2.0] {
        let mut pid = Pid::new(g, PidOptions::default(), dt, None).unwrap();
        let n = (2.0 / dt).round() as usize;
        for _ in 0..n {
            pid.update(1.0, 0.0);
        }
        assert_relative_eq!(pid.integral(), 1.0, max_relative = 1e-12);
        let mut plain = Pid::new(g, PidOptions::paper(), dt, None).unwrap();
        for _ in 0..n {
            plain.update(1.0, 0.0);
        }
        assert_relative_eq!(plain.integral(), n as f64 / 2.0, max_relative = 1e-12); // τI counted in samples
    }
}
