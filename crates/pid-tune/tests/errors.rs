//! Bad input to the tuners: each refused with the variant that names it.

use pid_plant::*;
use pid_tune::*;

#[test]
fn a_grid_step_of_zero_is_refused() {
    let lp = paper::closed_loop().unwrap();
    let s = OptimumSearch::with_step([0.0, 1.0, 1.0]);
    assert!(matches!(
        find_optimum(&lp, &paper::case_i_box(), &s),
        Err(TuneError::InvalidParameter { name: "step kp", .. })
    ));
}

#[test]
fn the_loop_rules_sampling_refuses_what_it_cannot_sample() {
    use pid_tune::benchmark::sampling;
    // A zero leading more than the lag lags: T = 1 − 10 < 0.
    let lead = TransferFunction::new(&[10.0, 1.0], &[1.0, 1.0]).unwrap();
    assert!(matches!(sampling(&lead), Err(TuneError::InvalidParameter { name: "average residence time", .. })));
    // A dead time far below T/40 is a sample of its own: 20 T/θ samples, too many.
    let tiny = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap().with_dead_time(1e-9).unwrap();
    assert!(matches!(sampling(&tiny), Err(TuneError::TooLarge { what: "horizon (samples)", .. })));
    // Every plant of the batch is sampled by it, and its loop keeps that sampling.
    for p in benchmark::batch().unwrap() {
        let (dt, horizon) = sampling(&p.plant).unwrap();
        let (lp, _) = p.setup().unwrap();
        assert_eq!((lp.dt().to_bits(), lp.horizon()), (dt.to_bits(), horizon), "{}", p.name);
        assert!((horizon as f64 * dt / benchmark::residence_time(&p.plant) - 20.0).abs() < 1e-9, "{}", p.name);
    }
}

#[test]
fn tuning_rule_errors() {
    // (s + 1)/(s + 1)²: the zero cancels one lag, leaving 1/(s + 1) without dead time, which
    // AMIGO's formula divides by.
    let zero = TransferFunction::new(&[1.0, 1.0], &[1.0, 2.0, 1.0]).unwrap();
    assert!(matches!(tuning::Rule::Amigo.gains(&zero), Err(TuneError::InvalidParameter { name: "theta", .. })));
    let osc = TransferFunction::new(&[1.0], &[1.0, 0.2, 1.0]).unwrap().with_dead_time(1.0).unwrap();
    assert!(matches!(tuning::Rule::Amigo.gains(&osc), Err(TuneError::NotReducible { .. })));
    let no_delay = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap();
    assert!(matches!(
        tuning::Rule::ZieglerNichols.gains(&no_delay),
        Err(TuneError::InvalidParameter { name: "theta", .. })
    ));
}

#[test]
fn sizes_are_refused_before_anything_is_allocated() {
    // A simplex of 10⁵ dimensions is 80 GB: refused.
    let n = MAX_NELDER_MEAD_DIM + 1;
    let (x0, step, lo, hi) = (vec![0.0; n], vec![0.1; n], vec![-1.0; n], vec![1.0; n]);
    let r = nelder_mead(|_| 0.0, &x0, &step, &lo, &hi, NelderMeadOptions::default());
    assert!(matches!(r, Err(TuneError::TooLarge { what: "nelder_mead dimension", .. })));
    let lp = paper::closed_loop().unwrap();
    // A grid step of 1e-9 would run for ever, 1e-300 used to report a divergence.
    for step in [1e-9, 1e-300] {
        assert!(matches!(
            find_optimum(&lp, &paper::case_i_box(), &OptimumSearch::with_step([step; 3])),
            Err(TuneError::TooLarge { what: "grid points", .. })
        ));
    }
    assert!(matches!(
        find_optimum(&lp, &paper::case_i_box(), &OptimumSearch { grid: Grid::Points(usize::MAX), refine: None }),
        Err(TuneError::TooLarge { .. })
    ));
}

#[test]
fn a_grid_that_would_answer_the_wrong_question_is_refused() {
    let lp = paper::closed_loop().unwrap();
    // A step longer than the box searched one corner and called it the optimum.
    assert!(matches!(
        find_optimum(&lp, &paper::case_i_box(), &OptimumSearch::with_step([20.0, 1.0, 1.0])),
        Err(TuneError::InvalidParameter { name: "step kp", .. })
    ));
    assert!(matches!(
        find_optimum(&lp, &paper::case_i_box(), &OptimumSearch { grid: Grid::Points(7), refine: None }),
        Err(TuneError::InvalidParameter { name: "grid points", .. })
    ));
    // A degenerate box (one point) is one run, not an error.
    let point = GainBox::new([2.0, 10.0, 3.0], [2.0, 10.0, 3.0]).unwrap();
    let opt = find_optimum(&lp, &point, &OptimumSearch { grid: Grid::Points(1), refine: None }).unwrap();
    assert_eq!((opt.grid_points, opt.gains.to_array()), (1, [2.0, 10.0, 3.0]));
    // A loop that diverges for every gain in the box says so.
    let tf = TransferFunction::new(&[1.0], &[1.0, -0.5]).unwrap().with_dead_time(5.0).unwrap();
    let p = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let runaway = ClosedLoop::new(
        p,
        Saturation::new(-1e9, 1e9).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        2000,
    )
    .unwrap();
    let strong = GainBox::new([50.0, 0.0, 0.0], [60.0, 0.1, 0.0]).unwrap();
    assert!(matches!(
        find_optimum(&runaway, &strong, &OptimumSearch { grid: Grid::Points(4), refine: None }),
        Err(TuneError::NoStableGains { points: 4 })
    ));
}

#[test]
fn rules_name_the_real_reason_they_do_not_apply() {
    let reason = |num: &[f64], den: &[f64]| match tuning::Rule::Amigo
        .gains(&TransferFunction::new(num, den).unwrap().with_dead_time(1.0).unwrap())
    {
        Err(TuneError::NotReducible { reason }) => reason,
        other => panic!("expected NotReducible, got {other:?}"),
    };
    assert!(reason(&[1.0], &[1.0, -0.5]).contains("unstable"), "an unstable plant is not a gain-sign problem");
    assert!(reason(&[1.0], &[5.0, 1.0, 0.0]).contains("integrating"));
    assert!(reason(&[1.0], &[1.0, 0.2, 1.0]).contains("complex"));
    assert!(reason(&[-1.0], &[5.0, 1.0]).contains("positive process gain"));
    assert!(reason(&[1.0, 0.2, 1.0], &[1.0, 3.0, 3.0, 1.0]).contains("complex zeros"));
    assert!(reason(&[1.0, 0.0], &[1.0, 3.0, 3.0, 1.0]).contains("zero at s = 0"));
    assert!(reason(&[1.0], &[1.0, 1.0, 0.0, 0.0]).contains("more than one pole at s = 0"));
    assert!(matches!(TransferFunction::new(&[0.0], &[1.0, 1.0]), Err(PlantError::ZeroNumerator)));
}

#[test]
fn nelder_mead_refuses_a_non_finite_start() {
    let f = |x: &[f64]| x[0] * x[0];
    for x0 in [f64::NAN, f64::INFINITY] {
        let r = nelder_mead(f, &[x0], &[0.1], &[-1.0], &[1.0], NelderMeadOptions::default());
        assert!(matches!(r, Err(TuneError::InvalidParameter { name: "nelder_mead x0", .. })), "x0 = {x0}");
    }
    let r = nelder_mead(f, &[0.5], &[f64::NAN], &[-1.0], &[1.0], NelderMeadOptions::default());
    assert!(matches!(r, Err(TuneError::InvalidParameter { name: "nelder_mead step", .. })));
    let r = nelder_mead(f, &[0.5], &[0.1], &[f64::NAN], &[1.0], NelderMeadOptions::default());
    assert!(matches!(r, Err(TuneError::Plant(PlantError::InvalidGainBox { dim: 0, .. }))));
}

#[test]
fn step_data_with_a_non_finite_entry_is_refused_with_its_row() {
    use pid_tune::identify::StepResponse;
    let t: Vec<f64> = (0..40).map(|n| n as f64).collect();
    let u: Vec<f64> = t.iter().map(|&t| if t < 5.0 { 1.0 } else { 1.5 }).collect();
    let y: Vec<f64> = t.iter().map(|&t| if t < 5.0 { 0.0 } else { 1.0 - (-(t - 5.0) / 4.0).exp() }).collect();
    assert!(StepResponse::from_samples(&t, &u, &y).is_ok());
    let mut bad_t = t.clone();
    bad_t[7] = f64::NAN;
    let r = StepResponse::from_samples(&bad_t, &u, &y);
    assert!(matches!(r, Err(TuneError::NonFiniteSample { which: "step data t", index: 7, .. })), "{r:?}");
    let mut bad_u = u.clone();
    bad_u[2] = f64::INFINITY;
    let r = StepResponse::from_samples(&t, &bad_u, &y);
    assert!(matches!(r, Err(TuneError::NonFiniteSample { which: "step data u", index: 2, .. })), "{r:?}");
    let mut bad_y = y.clone();
    bad_y[1] = f64::NAN;
    let r = StepResponse::from_samples(&t, &u, &bad_y);
    assert!(matches!(r, Err(TuneError::NonFiniteSample { which: "step data y", index: 1, .. })), "{r:?}");
}

#[test]
fn messages_name_the_real_cause() {
    use pid_tune::relay::{RelayOptions, relay_test};
    use pid_tune::tuning::{Reduction, Rule};
    // (s + 1)³⁰: its 30-fold pole comes out of the root finder as a ring of complex roots; the
    // coefficients say it is one real pole.
    let den: Vec<f64> = (0..=30).map(|k| (1..=k).fold(1.0, |c: f64, i| c * (31 - i) as f64 / i as f64)).collect();
    let thirty = TransferFunction::new(&[1.0], &den).unwrap();
    let r = Reduction::of(&thirty).unwrap();
    assert_eq!(r.taus.len(), 30);
    assert!(r.taus.iter().all(|&t| (t - 1.0).abs() < 1e-9) && r.complex.is_none(), "{r:?}");
    // IMC's and SIMC's default time constant is the model's dead time: without one the error
    // names the default, not a λ the caller never gave.
    let lag = TransferFunction::fopdt(1.0, 5.0, 0.0).unwrap();
    for rule in [Rule::Imc { lambda: None }, Rule::Simc { tau_c: None }] {
        match rule.gains(&lag) {
            Err(TuneError::InvalidParameter { name, .. }) => {
                assert!(name.contains("by default the model's dead time"), "{name}")
            }
            other => panic!("{other:?}"),
        }
    }
    assert!(matches!(
        Rule::Imc { lambda: Some(0.0) }.gains(&lag),
        Err(TuneError::InvalidParameter { name: "lambda", .. })
    ));
    // A relay test with too few samples to show its cycles says so, and no amplitude.
    let p = DiscretePlant::new(
        &TransferFunction::fopdt(1.0, 5.0, 1.0).unwrap(),
        0.1,
        Discretisation::Zoh,
        DelayRounding::Exact,
    )
    .unwrap();
    let sat = Saturation::new(-10.0, 10.0).unwrap();
    for max_samples in [0, 19] {
        let options = RelayOptions { max_samples, ..RelayOptions::new(1.0, 0.0) };
        match relay_test(&mut p.clone(), sat, &options) {
            Err(e @ TuneError::InvalidParameter { name: "relay max_samples", .. }) => {
                assert!(!e.to_string().contains("amplitude"), "{e}");
            }
            other => panic!("{other:?}"),
        }
    }
    // Numbers print short: no 300 digits, no 20-digit usize::MAX.
    let e = TuneError::TooLarge { what: "budget", value: usize::MAX as f64, max: MAX_BUDGET };
    assert_eq!(e.to_string(), "budget = 1.84467e19 is too large: at most 1000000");
    let e = TuneError::InvalidParameter { name: "x", value: 1e300, expected: "small" };
    assert_eq!(e.to_string(), "parameter x = 1e300 is invalid: expected small");
}

#[test]
fn a_bump_test_that_shows_no_response_identifies_no_model() {
    use pid_tune::identify::{MIN_R_SQUARED, StepResponse, identify};
    // Flat, and noise alone (a fixed linear congruential sequence): no model, said so.
    let flat = StepResponse::new(0.5, 1.0, vec![2.0; 200]).unwrap();
    let mut state = 12345u64;
    let noise: Vec<f64> = (0..400)
        .map(|_| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect();
    for resp in [flat, StepResponse::new(0.5, 1.0, noise).unwrap()] {
        match identify(&resp) {
            Err(e @ TuneError::NotIdentified { r_squared, min, .. }) => {
                assert!(r_squared < MIN_R_SQUARED && min == MIN_R_SQUARED);
                assert!(e.to_string().contains("identified no model"), "{e}");
            }
            other => panic!("{other:?}"),
        }
    }
    // A response under noise of a tenth of its change is still identified.
    let p = DiscretePlant::new(
        &TransferFunction::fopdt(2.0, 5.0, 1.0).unwrap(),
        0.5,
        Discretisation::Zoh,
        DelayRounding::Exact,
    )
    .unwrap();
    let mut y = p.simulate(&[1.0; 200]);
    for (k, v) in y.iter_mut().enumerate() {
        *v += 0.2 * ((k * 7919 % 101) as f64 / 100.0 - 0.5);
    }
    let fits = identify(&StepResponse::new(0.5, 1.0, y).unwrap()).unwrap();
    assert!(fits[0].r_squared > 0.95, "{}", fits[0].r_squared);
}
