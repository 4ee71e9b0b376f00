//! Every malformed input gives its own error variant, never a panic.

use pid_plant::*;

#[test]
fn transfer_function_errors() {
    assert!(matches!(TransferFunction::new(&[], &[1.0]), Err(PlantError::EmptyCoefficients { which: "numerator" })));
    assert!(matches!(TransferFunction::new(&[1.0], &[]), Err(PlantError::EmptyCoefficients { which: "denominator" })));
    assert!(matches!(
        TransferFunction::new(&[f64::NAN], &[1.0]),
        Err(PlantError::NonFiniteCoefficient { which: "numerator", index: 0, .. })
    ));
    assert!(matches!(
        TransferFunction::new(&[1.0], &[1.0, f64::INFINITY]),
        Err(PlantError::NonFiniteCoefficient { which: "denominator", index: 1, .. })
    ));
    assert!(matches!(TransferFunction::new(&[1.0], &[0.0, 1.0]), Err(PlantError::ZeroLeadingDenominator)));
    assert!(matches!(
        TransferFunction::new(&[1.0, 0.0, 0.0], &[1.0, 1.0]),
        Err(PlantError::ImproperTransferFunction { num_degree: 2, den_degree: 1 })
    ));
    // Leading numerator zeros are not an improper TF.
    assert!(TransferFunction::new(&[0.0, 0.0, 1.0], &[1.0, 1.0]).is_ok());
    let tf = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap();
    assert!(matches!(tf.clone().with_dead_time(-1.0), Err(PlantError::InvalidDeadTime { .. })));
    assert!(matches!(tf.clone().with_dead_time(f64::NAN), Err(PlantError::InvalidDeadTime { .. })));
}

#[test]
fn discretisation_errors() {
    let tf = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap().with_dead_time(1.5).unwrap();
    for dt in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            DiscretePlant::new(&tf, dt, Discretisation::Zoh, DelayRounding::Exact),
            Err(PlantError::InvalidSamplingInterval { .. })
        ));
    }
    assert!(matches!(
        DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact),
        Err(PlantError::FractionalDeadTime { samples, .. }) if samples == 1.5
    ));
    // A pole at s = 2/Δt makes Tustin singular.
    let bad = TransferFunction::new(&[1.0], &[1.0, -2.0]).unwrap();
    assert!(matches!(
        DiscretePlant::new(&bad, 1.0, Discretisation::Tustin, DelayRounding::Exact),
        Err(PlantError::Singular { .. })
    ));
}

#[test]
fn controller_errors() {
    assert!(matches!(Saturation::new(1.0, 1.0), Err(PlantError::InvalidSaturation { .. })));
    assert!(matches!(Saturation::new(2.0, 1.0), Err(PlantError::InvalidSaturation { .. })));
    assert!(matches!(Saturation::new(f64::NEG_INFINITY, 1.0), Err(PlantError::InvalidSaturation { .. })));
    assert!(matches!(Gains::new(-1.0, 1.0, 0.0), Err(PlantError::InvalidGain { name: "kp", .. })));
    assert!(matches!(Gains::new(1.0, 1.0, f64::NAN), Err(PlantError::InvalidGain { name: "td", .. })));
    assert!(matches!(Gains::new(1.0, 0.0, 0.0), Err(PlantError::InvalidIntegralTime { .. })));
    assert!(matches!(Gains::new(1.0, -3.0, 0.0), Err(PlantError::InvalidIntegralTime { .. })));
    assert!(matches!(Gains::from_parallel(1.0, -1.0, 0.0), Err(PlantError::InvalidGain { name: "ki", .. })));
    assert!(matches!(Gains::from_parallel(0.0, 1.0, 0.0), Err(PlantError::InvalidParameter { name: "kp", .. })));
    // Derived parallel gains that overflow are refused, not simulated with u pinned to a limit.
    assert!(matches!(Gains::new(1.0, 1e-320, 0.0), Err(PlantError::InvalidGain { name: "ki = kp/ti", .. })));
    assert!(matches!(Gains::new(1e300, 1.0, 1e300), Err(PlantError::InvalidGain { name: "kd = kp*td", .. })));
    assert!(matches!(Gains::new(1.0, f64::NAN, 0.0), Err(PlantError::InvalidIntegralTime { .. })));
    // Deserialisation validates: a hand-edited file cannot smuggle in τI = 0.
    let err = serde_json::from_str::<Gains>(r#"{"kp": 1.0, "ti": 0.0, "td": 0.0}"#).unwrap_err();
    assert!(err.to_string().contains("integral time"), "{err}");
    for f in [DerivativeFilter::Time(0.0), DerivativeFilter::Ratio(0.0), DerivativeFilter::Ratio(f64::NAN)] {
        let opts = PidOptions { derivative_filter: Some(f), ..PidOptions::default() };
        assert!(matches!(opts.validate(), Err(PlantError::InvalidParameter { name: "derivative_filter", .. })));
    }
    let opts = PidOptions { anti_windup: AntiWindup::BackCalculation { tracking_time: -1.0 }, ..PidOptions::default() };
    assert!(matches!(opts.validate(), Err(PlantError::InvalidParameter { name: "tracking_time", .. })));
    let opts = PidOptions { anti_windup: AntiWindup::Conditional, ..PidOptions::default() };
    let g = Gains::new(1.0, 1.0, 0.0).unwrap();
    assert!(matches!(Pid::new(g, opts, 1.0, None), Err(PlantError::InvalidParameter { name: "anti_windup", .. })));
}

#[test]
fn loop_and_box_errors() {
    let tf = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap();
    let p = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let sat = Saturation::new(-1.0, 1.0).unwrap();
    let sp = Profile::constant(1.0).unwrap();
    assert!(matches!(ClosedLoop::new(p, sat, PidOptions::default(), sp.clone(), 0), Err(PlantError::ZeroHorizon)));
    let tustin = DiscretePlant::new(&tf, 1.0, Discretisation::Tustin, DelayRounding::Exact).unwrap();
    assert!(matches!(ClosedLoop::new(tustin, sat, PidOptions::default(), sp, 10), Err(PlantError::AlgebraicLoop)));
    assert!(matches!(GainBox::new([0.0, 2.0, 0.0], [1.0, 1.0, 1.0]), Err(PlantError::InvalidGainBox { dim: 1, .. })));
    assert!(matches!(
        GainBox::new([0.0, 0.0, f64::NAN], [1.0, 1.0, 1.0]),
        Err(PlantError::InvalidGainBox { dim: 2, .. })
    ));
    // A box whose corner is not a controller (Kp·τD past MAX_GAIN), a bound past it, or
    // negative gains.
    assert!(matches!(
        GainBox::new([0.0; 3], [1e7, 1.0, 1e6]),
        Err(PlantError::InvalidParameter { name: "gain box", .. })
    ));
    assert!(matches!(GainBox::new([0.0; 3], [1e300, 1.0, 1.0]), Err(PlantError::InvalidGainBox { dim: 0, .. })));
    assert!(matches!(GainBox::new([-1.0, 0.0, 0.0], [1.0; 3]), Err(PlantError::InvalidGainBox { dim: 0, .. })));
    assert!(matches!(
        paper::case_i_box().with_ti_floor(0.0),
        Err(PlantError::InvalidParameter { name: "ti_floor", .. })
    ));
    assert!(matches!(Profile::steps(0.0, &[(5, 1.0), (5, 2.0)]), Err(PlantError::InvalidParameter { .. })));
    assert!(matches!(Profile::constant(f64::NAN), Err(PlantError::InvalidParameter { .. })));
}

#[test]
fn a_box_keeps_its_tau_i_floor_inside_it() {
    // A fast plant's box: τI ≤ 2 ms. The fixed 0.01 s floor once put every τI = 0 point at
    // 0.01 s, outside the box.
    let fast = GainBox::new([0.0; 3], [2.0, 0.002, 0.001]).unwrap();
    assert_eq!(fast.ti_floor(), 0.002 / 100.0);
    assert!(matches!(fast.with_ti_floor(0.01), Err(PlantError::InvalidParameter { name: "ti_floor", .. })));
    assert!(fast.with_ti_floor(0.002).is_ok(), "a floor at the τI maximum is inside the box");
    // Deserialised without a floor: the constructor's; with one above the τI maximum: refused.
    let b: GainBox = serde_json::from_str(r#"{"low": [0, 0, 0], "high": [2, 0.002, 0.001]}"#).unwrap();
    assert_eq!(b, fast);
    let e = serde_json::from_str::<GainBox>(r#"{"low": [0, 0, 0], "high": [2, 0.002, 0.001], "ti_floor": 0.01}"#);
    assert!(e.unwrap_err().to_string().contains("τI maximum"));
    // The paper's boxes keep the 0.01 s floor (their published results do not move).
    assert_eq!(paper::case_i_box().ti_floor(), DEFAULT_TI_FLOOR);
    assert_eq!(paper::case_ii_box().ti_floor(), DEFAULT_TI_FLOOR);
    let round_trip: GainBox = serde_json::from_str(&serde_json::to_string(&fast).unwrap()).unwrap();
    assert_eq!(round_trip, fast);
}

#[test]
fn an_unstable_loop_reports_divergence_not_nan() {
    // 1/(s − 0.5): open-loop unstable; with zero gain nothing holds it, and the initial
    // condition is zero, so give it a kick through an input disturbance.
    let tf = TransferFunction::new(&[1.0], &[1.0, -0.5]).unwrap();
    let p = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let mut lp = ClosedLoop::new(
        p,
        Saturation::new(-1.0, 1.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        10_000,
    )
    .unwrap()
    .with_disturbance(Disturbance { input: DisturbanceInput::PlantInput, profile: Profile::constant(1.0).unwrap() });
    let mut t = Trajectory::default();
    let err = lp.simulate(Gains::new(0.0, 1.0, 0.0).unwrap(), &mut t).unwrap_err();
    let PlantError::Diverged { sample, value } = err else { panic!("expected divergence, got {err:?}") };
    assert!(value.abs() > DIVERGENCE_BOUND || !value.is_finite());
    assert_eq!(t.len(), sample);
    assert!(t.y.iter().all(|v| v.is_finite()));
    assert_eq!(lp.ise_or_inf(Gains::new(0.0, 1.0, 0.0).unwrap(), &mut t), f64::INFINITY);
}

#[test]
fn sizes_are_refused_before_anything_is_allocated() {
    // A delay line of 2⁴⁰ samples is 8 TiB: refused, as the plants' own delays are.
    assert!(matches!(DeadTime::new(1 << 40), Err(PlantError::TooLarge { what: "delay (samples)", .. })));
    assert_eq!(DeadTime::new(MAX_DELAY_SAMPLES).unwrap().delay(), MAX_DELAY_SAMPLES);
    // A dead time of 1e12 s at Δt = 0.1 would be 1e13 delay slots: an abort, not an error.
    let g = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap().with_dead_time(1e12).unwrap();
    for rounding in [DelayRounding::Exact, DelayRounding::Nearest] {
        assert!(matches!(
            DiscretePlant::new(&g, 0.1, Discretisation::Zoh, rounding),
            Err(PlantError::TooLarge { what: "dead time (samples)", .. })
        ));
    }
    assert!(matches!(
        DiscretePlant::from_matrices(vec![0.5], vec![1.0], vec![1.0], 0.0, MAX_DELAY_SAMPLES + 1, 1.0),
        Err(PlantError::TooLarge { .. })
    ));
    let lp = paper::closed_loop().unwrap();
    let (p, sat, sp) = (lp.plant().clone(), lp.actuator(), lp.setpoint().clone());
    assert!(matches!(
        ClosedLoop::new(p, sat, PidOptions::default(), sp, 100_000_000_000),
        Err(PlantError::TooLarge { what: "horizon (samples)", .. })
    ));
}

#[test]
fn hand_edited_files_are_validated_as_the_constructors_validate() {
    let err = |json: &str| serde_json::from_str::<TransferFunction>(json).unwrap_err().to_string();
    assert!(err(r#"{"num": [1.0], "den": [0.0, 1.0]}"#).contains("leading denominator"));
    assert!(err(r#"{"num": [1.0, 2.0, 3.0], "den": [1.0, 1.0]}"#).contains("improper"));
    assert!(err(r#"{"num": [1.0], "den": [1.0, 1.0], "dead_time": -1.0}"#).contains("dead time"));
    assert!(err(r#"{"num": [], "den": [1.0]}"#).contains("no coefficients"));
    assert!(
        serde_json::from_str::<Saturation>(r#"{"min": 5.0, "max": -5.0}"#).is_err(),
        "an inverted clamp gave u = 0"
    );
    assert!(serde_json::from_str::<Profile>(r#"{"initial": 0.0, "steps": [[20, 1.0], [10, 2.0]]}"#).is_err());
    assert!(serde_json::from_str::<GainBox>(r#"{"low": [0, 0, 0], "high": [1, 1, 1], "ti_floor": 0}"#).is_err());
    let plant = r#"{"a": [0.5], "b": [1.0, 2.0], "c": [1.0], "d": 0.0, "delay": 0, "dt": 1.0}"#;
    assert!(serde_json::from_str::<DiscretePlant>(plant).is_err(), "order() underflowed on this");
    let plant = r#"{"a": [0.5], "b": [1.0], "c": [1.0], "d": 0.0, "delay": 0, "dt": 0.0}"#;
    assert!(serde_json::from_str::<DiscretePlant>(plant).is_err());
    // And what validates round-trips.
    let p = paper::closed_loop().unwrap().plant().clone();
    assert_eq!(serde_json::from_str::<DiscretePlant>(&serde_json::to_string(&p).unwrap()).unwrap(), p);
}

#[test]
fn a_model_whose_matrix_norm_overflows_is_refused_not_squared_for_ever() {
    // Finite coefficients, an infinite 1-norm of A Δt: the scaling count would saturate.
    let tf = TransferFunction::new(&[1.0], &[1e-300, 1e10, 1.0]).unwrap();
    let r = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact);
    assert!(
        matches!(r, Err(PlantError::InvalidParameter { name: "expm matrix entry" | "expm matrix 1-norm", .. })),
        "{r:?}"
    );
    let big = faer::Mat::from_fn(2, 2, |_, _| 1e308);
    assert!(matches!(expm(big.as_ref()), Err(PlantError::InvalidParameter { name: "expm matrix 1-norm", .. })));
}

#[test]
fn a_transfer_function_above_max_order_is_refused() {
    let long = vec![1.0; 60_000];
    let r = TransferFunction::new(&[1.0], &long);
    assert!(matches!(
        r,
        Err(PlantError::TooLarge { what: "transfer function order", max: TransferFunction::MAX_ORDER, .. })
    ));
    let den = vec![1.0; TransferFunction::MAX_ORDER + 2];
    assert!(matches!(TransferFunction::new(&[1.0], &den), Err(PlantError::TooLarge { .. })));
    assert!(TransferFunction::new(&[1.0], &den[1..]).is_ok(), "order MAX_ORDER itself is fine");
    // Deserialising goes through the same check.
    let json = serde_json::json!({"num": [1.0], "den": long, "dead_time": 0.0});
    let err = serde_json::from_value::<TransferFunction>(json).unwrap_err();
    assert!(err.to_string().contains("transfer function order"), "{err}");
}

#[test]
fn back_calculation_with_tracking_time_at_most_half_dt_is_refused() {
    let g = Gains::new(1.0, 1.0, 0.0).unwrap();
    let limits = Some(Saturation::new(-1.0, 1.0).unwrap());
    let bc = |tracking_time| PidOptions {
        anti_windup: AntiWindup::BackCalculation { tracking_time },
        ..PidOptions::default()
    };
    for tt in [0.5, 0.25, 1e-9] {
        let r = Pid::new(g, bc(tt), 1.0, limits);
        assert!(matches!(r, Err(PlantError::InvalidParameter { name: "tracking_time", .. })), "T_t = {tt}");
    }
    assert!(Pid::new(g, bc(0.500_001), 1.0, limits).is_ok());
    assert!(matches!(bc(1.0).validate_for(f64::NAN), Err(PlantError::InvalidSamplingInterval { .. })));
    // The paper's loop has Δt = 1 s: a loop with T_t = Δt/2 is refused, at construction and on
    // replacing the options.
    let lp = paper::closed_loop().unwrap();
    let r = lp.clone().with_options(bc(0.5));
    assert!(matches!(r, Err(PlantError::InvalidParameter { name: "tracking_time", .. })));
    let plant = DiscretePlant::new(&paper::plant().unwrap(), 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let r =
        ClosedLoop::new(plant, Saturation::new(-20.0, 100.0).unwrap(), bc(0.5), Profile::constant(1.0).unwrap(), 50);
    assert!(matches!(r, Err(PlantError::InvalidParameter { name: "tracking_time", .. })));
    assert!(lp.with_options(bc(2.0)).is_ok());
}

#[test]
fn messages_name_the_real_cause_and_print_numbers_short() {
    // A biproper plant under ZOH: the message names the feedthrough, not a switch to ZOH.
    let biproper = TransferFunction::new(&[1.0, 2.0], &[1.0, 1.0]).unwrap();
    let p = DiscretePlant::new(&biproper, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let e = ClosedLoop::new(
        p,
        Saturation::new(-1.0, 1.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        10,
    )
    .err()
    .unwrap();
    assert!(matches!(e, PlantError::AlgebraicLoop));
    let m = e.to_string();
    assert!(
        m.contains("biproper") && m.contains("strictly proper model under ZOH") && !m.contains("or use ZOH"),
        "{m}"
    );
    for (e, want) in [
        (
            PlantError::InvalidSamplingInterval { value: -1e300 },
            "sampling interval must be a number of seconds from 1e-12 to 1e12 (a picosecond to 30 000 years), got -1e300",
        ),
        (PlantError::InvalidDeadTime { value: f64::NAN }, "dead time must be finite and >= 0, got NaN"),
        (
            PlantError::InvalidSaturation { min: 1e300, max: 0.5 },
            "saturation needs finite u_min < u_max, got [1e300, 0.5]",
        ),
        (
            PlantError::TooLarge { what: "horizon (samples)", value: 2e7, max: MAX_HORIZON },
            "horizon (samples) = 20000000 is too large: at most 16777216",
        ),
    ] {
        assert_eq!(e.to_string(), want);
    }
}

#[test]
fn absurd_scales_are_refused_with_their_range() {
    let lag = TransferFunction::fopdt(1.0, 1.0, 0.0).unwrap();
    for dt in [1e-300, 1e-13, 1e13, 1e300] {
        assert!(
            matches!(
                DiscretePlant::new(&lag, dt, Discretisation::Zoh, DelayRounding::Exact),
                Err(PlantError::InvalidSamplingInterval { .. })
            ),
            "{dt}"
        );
        assert!(matches!(
            DiscretePlant::new(&lag, dt, Discretisation::Tustin, DelayRounding::Exact),
            Err(PlantError::InvalidSamplingInterval { .. })
        ));
    }
    assert!(DiscretePlant::new(&lag, 1e-12, Discretisation::Zoh, DelayRounding::Exact).is_ok());
    // Sampled 10¹³ times slower than its time constant: nothing of the plant's motion is left.
    let fast = TransferFunction::fopdt(1.0, 1e-3, 0.0).unwrap();
    assert!(matches!(
        DiscretePlant::new(&fast, 1e10, Discretisation::Zoh, DelayRounding::Exact),
        Err(PlantError::InvalidParameter { name: "dt × the plant's fastest pole" | "model order", .. })
    ));
    assert!(DiscretePlant::new(&fast, 1.0, Discretisation::Zoh, DelayRounding::Exact).is_ok());
    // Gains past MAX_GAIN in their units.
    for (g, name) in [
        (Gains::new(1e300, 1.0, 0.0), "kp"),
        (Gains::new(1.0, 1.0, 1e308), "td"),
        (Gains::new(1e7, 1e-6, 0.0), "ki = kp/ti"),
        (Gains::new(1e7, 1.0, 1e6), "kd = kp*td"),
    ] {
        assert!(matches!(g, Err(PlantError::InvalidParameter { name: n, .. }) if n == name), "{name}: {g:?}");
    }
    assert!(Gains::new(MAX_GAIN, f64::INFINITY, 0.0).is_ok());
}

#[test]
fn a_model_whose_realisation_loses_its_gain_is_refused() {
    // (s + 1)ⁿ in descending coefficients: C(n, k).
    let power = |n: usize| -> Vec<f64> {
        (0..=n).map(|k| (1..=k).fold(1.0, |c: f64, i| c * (n + 1 - i) as f64 / i as f64)).collect()
    };
    for n in [3, 20, 30] {
        let g = TransferFunction::new(&[1.0], &power(n)).unwrap();
        let p = DiscretePlant::new(&g, n as f64 / 40.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let y = p.simulate(&vec![1.0; 4000]);
        assert!((y[3999] - 1.0).abs() < 1e-6, "(s+1)^{n} settles at {}", y[3999]);
    }
    for n in [60, 64] {
        let g = TransferFunction::new(&[1.0], &power(n)).unwrap();
        assert!(matches!(
            DiscretePlant::new(&g, n as f64 / 40.0, Discretisation::Zoh, DelayRounding::Exact),
            Err(PlantError::InvalidParameter { name: "model order", .. })
        ));
    }
}
