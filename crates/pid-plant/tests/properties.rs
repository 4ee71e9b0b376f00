//! proptest invariants of the building blocks.

use pid_plant::*;
use proptest::prelude::*;

fn stable_plant() -> impl Strategy<Value = (TransferFunction, usize)> {
    (0.1f64..5.0, 0.5f64..20.0, 0.5f64..20.0, 0usize..6).prop_map(|(k, t1, t2, d)| {
        let tf = TransferFunction::new(&[k], &[t1 * t2, t1 + t2, 1.0]).unwrap().with_dead_time(d as f64).unwrap();
        (tf, d)
    })
}

proptest! {
    #[test]
    fn saturation_output_is_always_in_bounds(lo in -1e3f64..1e3, width in 1e-6f64..1e3, u in proptest::num::f64::ANY) {
        let s = Saturation::new(lo, lo + width).unwrap();
        let v = s.apply(u);
        prop_assert!(v >= s.min() && v <= s.max());
        if u.is_finite() && u >= s.min() && u <= s.max() { prop_assert_eq!(v, u); }
    }

    #[test]
    fn delay_line_reproduces_the_input_d_samples_later(d in 0usize..40, xs in proptest::collection::vec(-1e6f64..1e6, 0..200)) {
        let mut line = DeadTime::new(d).unwrap();
        for (n, &x) in xs.iter().enumerate() {
            let out = line.shift(x);
            prop_assert_eq!(out, if n >= d { xs[n - d] } else { 0.0 });
        }
    }

    #[test]
    fn open_loop_plant_is_linear((tf, _) in stable_plant(), a in -3.0f64..3.0, b in -3.0f64..3.0,
                                 u1 in proptest::collection::vec(-1.0f64..1.0, 60), u2 in proptest::collection::vec(-1.0f64..1.0, 60)) {
        let p = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let mix: Vec<f64> = u1.iter().zip(&u2).map(|(x, y)| a * x + b * y).collect();
        let (y1, y2, y) = (p.simulate(&u1), p.simulate(&u2), p.simulate(&mix));
        for n in 0..60 {
            prop_assert!((y[n] - (a * y1[n] + b * y2[n])).abs() <= 1e-10 * (1.0 + y[n].abs()));
        }
    }

    #[test]
    fn zero_gains_give_zero_control(sp in -10.0f64..10.0, ys in proptest::collection::vec(-10.0f64..10.0, 1..50)) {
        let mut pid = Pid::new(Gains::new(0.0, 1.0, 0.0).unwrap(), PidOptions::default(), 1.0, Some(Saturation::new(-1.0, 1.0).unwrap())).unwrap();
        for y in ys { prop_assert_eq!(pid.update(sp, y), 0.0); }
    }

    #[test]
    fn conditional_integration_keeps_the_integral_bounded(kp in 0.01f64..5.0, ki in 0.01f64..5.0, e in 0.1f64..100.0, n in 10usize..500) {
        // Sustained saturation: the error never goes away. The integral may grow only while the
        // output is unsaturated, so it stays below u_max + |P| (in output units).
        let limits = Saturation::new(-1.0, 1.0).unwrap();
        let opts = PidOptions { anti_windup: AntiWindup::Conditional, ..PidOptions::default() };
        let mut pid = Pid::new(Gains::from_parallel(kp, ki, 0.0).unwrap(), opts, 1.0, Some(limits)).unwrap();
        for _ in 0..n {
            let u = pid.update(e, 0.0);
            prop_assert!(u <= 1.0);
            prop_assert!(pid.integral() <= 1.0 + ki * e + 1e-12, "integral {}", pid.integral());
        }
    }

    #[test]
    fn stable_step_response_settles_at_dc_gain((tf, d) in stable_plant()) {
        let p = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let y = p.simulate(&vec![1.0; 2000 + d]);
        let gain = tf.dc_gain().unwrap();
        prop_assert!((y[y.len() - 1] - gain).abs() <= 1e-9 * gain.abs().max(1.0));
        prop_assert!(y[..=d].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn closed_loop_output_and_control_stay_finite_and_clamped(kp in 0.0f64..20.0, ti in 0.01f64..20.0, td in 0.0f64..20.0) {
        let mut lp = paper::closed_loop().unwrap();
        let mut t = Trajectory::default();
        let ise = lp.simulate(Gains::new(kp, ti, td).unwrap(), &mut t).unwrap();
        prop_assert!(ise.is_finite());
        prop_assert!(t.u.iter().all(|&u| (paper::U_MIN..=paper::U_MAX).contains(&u)));
    }

    #[test]
    fn gains_round_trip_through_the_parallel_form(kp in 0.01f64..100.0, ti in 0.01f64..1000.0, td in 0.0f64..100.0) {
        let g = Gains::new(kp, ti, td).unwrap();
        let back = Gains::from_parallel(g.kp(), g.ki(), g.kd()).unwrap();
        prop_assert!((back.ti() - ti).abs() <= 1e-12 * ti && (back.td() - td).abs() <= 1e-12 * td.max(1e-300));
        prop_assert_eq!(back.kp(), kp);
    }

    #[test]
    fn any_box_turns_any_finite_point_into_gains_inside_it(
        decades in proptest::array::uniform3(-6.0f64..2.0), p in proptest::array::uniform3(-1e3f64..1e3),
    ) {
        // With the default floor too: a box whose τI range ends below it (a quarter of the
        // cases: 10⁻⁶ to 10⁻² s) keeps its points in it.
        let hi = decades.map(|d| 10f64.powf(d));
        let b = GainBox::new([0.0; 3], hi).unwrap();
        prop_assert!(b.contains(b.gains(p).unwrap().to_array()), "{:?} from {:?} in {:?}", b.gains(p), p, hi);
    }

    #[test]
    fn the_box_turns_any_finite_point_into_gains_inside_it(p in proptest::array::uniform3(-1e3f64..1e3), floor in 1e-3f64..1.0) {
        let b = paper::case_i_box().with_ti_floor(floor).unwrap();
        let g = b.gains(p).unwrap();
        let c = b.clamp(p);
        prop_assert_eq!(g.kp(), c[0]);
        prop_assert_eq!(g.ti(), c[1].max(floor));
        prop_assert_eq!(g.td(), c[2]);
    }

    #[test]
    fn arbitrary_json_for_a_validated_type_is_refused_or_valid(
        a in proptest::num::f64::ANY, b in proptest::num::f64::ANY, c in proptest::num::f64::ANY,
        steps in proptest::collection::vec((0usize..50, -5.0f64..5.0), 0..4),
    ) {
        // serde_json writes non-finite floats as null, which the validated types refuse too.
        let json = |v: serde_json::Value| v;
        if let Ok(g) = serde_json::from_value::<Gains>(json(serde_json::json!({"kp": a, "ti": b, "td": c}))) {
            prop_assert!(Gains::new(g.kp(), g.ti(), g.td()).is_ok());
        }
        if let Ok(s) = serde_json::from_value::<Saturation>(json(serde_json::json!({"min": a, "max": b}))) {
            prop_assert!(s.min() < s.max());
        }
        let boxed = serde_json::json!({"low": [a, 0.0, 0.0], "high": [b, 1.0, c], "ti_floor": 0.01});
        if let Ok(bx) = serde_json::from_value::<GainBox>(boxed) {
            prop_assert!(bx.gains(bx.centre()).is_ok());
        }
        if let Ok(p) = serde_json::from_value::<Profile>(serde_json::json!({"initial": a, "steps": steps})) {
            prop_assert!(p.initial_value().is_finite());
            prop_assert!(steps.windows(2).all(|w| w[0].0 < w[1].0));
        }
        let tf = serde_json::json!({"num": [a], "den": [b, c, 1.0], "dead_time": 0.0});
        if let Ok(tf) = serde_json::from_value::<TransferFunction>(tf) {
            // A valid model discretises or says why not; it never panics.
            let _ = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact);
        }
        let plant = serde_json::json!({"a": [a, 0.0, 0.0, b], "b": [c, 1.0], "c": [1.0], "d": 0.0, "delay": 1, "dt": 1.0});
        prop_assert!(serde_json::from_value::<DiscretePlant>(plant).is_err(), "c has the wrong length");
    }
}
