//! The loop's margins against closed forms, a hand-derived discretisation, brute force and the
//! closed-loop poles.

use core::f64::consts::PI;

use num_complex::Complex64;
use pid_plant::*;
use proptest::prelude::*;

fn fopdt_plant(k: f64, tau: f64, theta: f64, dt: f64) -> DiscretePlant {
    let g = TransferFunction::fopdt(k, tau, theta).unwrap();
    DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Nearest).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn p_control_of_a_first_order_lag_has_its_closed_form_margins() {
    // P(z) = b/(z − a), a = e^{−Δt/τ}, b = K(1 − a); L = Kp b/(z − a). The phase crossover is
    // z = −1: GM = (1 + a)/(Kp b). |S|² = |z − a|²/|z − p|², p = a − Kp b, is monotone in cos θ:
    // Ms is at θ = 0 or π.
    for (k, tau, dt, kp) in [(2.0, 5.0, 0.5, 1.5), (1.0, 1.0, 0.1, 8.0), (0.5, 3.0, 1.0, 2.0)] {
        let plant = fopdt_plant(k, tau, 0.0, dt);
        let fr = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap();
        let gains = Gains::new(kp, f64::INFINITY, 0.0).unwrap();
        let m = fr.margins(gains, &PidOptions::default());
        let a = (-dt / tau).exp();
        let b = k * (1.0 - a);
        let p = a - kp * b;
        assert!(m.stable == (p.abs() < 1.0));
        let gm = (1.0 + a) / (kp * b);
        assert!(rel(m.gm.unwrap(), gm) < 1e-12, "{} vs {gm}", m.gm.unwrap());
        assert!(rel(m.w180.unwrap(), PI / dt) < 1e-15);
        let ms = ((1.0 + a) / (1.0 + p)).abs().max(((1.0 - a) / (1.0 - p)).abs());
        assert!(rel(m.ms, ms) < 1e-9, "{} vs {ms}", m.ms);
        // T = Kp b/(z − p): its peak is at θ = 0 or π too.
        let mt = (kp * b / (1.0 - p)).abs().max((kp * b / (1.0 + p)).abs());
        assert!(rel(m.mt, mt) < 1e-9, "{} vs {mt}", m.mt);
        // C S = Kp S.
        assert!(rel(m.mks, kp * ms) < 1e-9);
    }
}

#[test]
fn integral_control_of_a_pure_delay_has_its_closed_form_margins() {
    // P = z^{−d}, C = Ki'/(1 − z⁻¹): |L| = Ki'/(2 sin(θ/2)), arg L = −dθ − π/2 + θ/2, so
    // θc = 2 asin(Ki'/2), PM = π/2 − (d − 1/2) θc, θ180 = (π/2)/(d − 1/2), GM = 2 sin(θ180/2)/Ki'.
    // The ideal form needs Kp > 0: Kp = 1e-12 and τI = Kp/Ki' (the plain sum: Ki' = Kp/τI).
    for (d, ki, dt) in [(4usize, 0.1, 0.5), (1, 0.5, 2.0), (25, 0.01, 0.04)] {
        let plant = DiscretePlant::from_matrices(vec![], vec![], vec![], 1.0, d, dt).unwrap();
        let fr = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap();
        let kp = 1e-12;
        let m = fr.margins(Gains::new(kp, kp / ki, 0.0).unwrap(), &PidOptions::paper());
        let thc = 2.0 * (ki / 2.0f64).asin();
        let th180 = (PI / 2.0) / (d as f64 - 0.5);
        assert!(rel(m.wc.unwrap(), thc / dt) < 1e-9, "d = {d}");
        assert!(rel(m.pm.unwrap(), (PI / 2.0 - (d as f64 - 0.5) * thc).to_degrees()) < 1e-9);
        assert!(rel(m.delay_margin.unwrap(), (PI / 2.0 - (d as f64 - 0.5) * thc) / (thc / dt)) < 1e-9);
        assert!(rel(m.w180.unwrap(), th180 / dt) < 1e-9);
        assert!(rel(m.gm.unwrap(), 2.0 * (th180 / 2.0).sin() / ki) < 1e-9);
        assert!(m.stable);
    }
}
/// `P(z)` of `K e^{−θs}/(τs + 1)` under ZOH, derived by hand: `K(1 − a) z^{−1−d}/(1 − a z^{−1})`.
fn fopdt_by_hand(k: f64, tau: f64, d: usize, dt: f64, th: f64) -> Complex64 {
    let a = (-dt / tau).exp();
    let zinv = Complex64::from_polar(1.0, -th);
    k * (1.0 - a) * zinv.powu(1 + d as u32) / (1.0 - a * zinv)
}

#[test]
fn margins_match_a_hand_derived_discretisation_for_every_linear_option() {
    let (k, tau, d, dt) = (1.7, 6.0, 7usize, 0.25);
    let plant = fopdt_plant(k, tau, d as f64 * dt, dt);
    let fr = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap();
    let gains = Gains::new(1.9, 5.5, 0.9).unwrap();
    for options in [
        PidOptions::default(),
        PidOptions::paper(),
        PidOptions { derivative_filter: Some(DerivativeFilter::Time(0.09)), ..PidOptions::default() },
        PidOptions {
            derivative_on: DerivativeOn::Measurement,
            derivative_filter: Some(DerivativeFilter::Ratio(1.5)),
            ..PidOptions::default()
        },
    ] {
        let m = fr.margins(gains, &options);
        // The controller by hand: Kp + Ki'/(1 − z⁻¹) + Kd'(1 − z⁻¹)/(1 − a z⁻¹).
        let ki = gains.ki() * if options.integral == IntegralSum::Rectangle { dt } else { 1.0 };
        let a = options.derivative_filter.map_or(0.0, |f| {
            let tf = f.time_constant(gains.td());
            tf / (tf + dt)
        });
        let kd = (1.0 - a) * gains.kd() / dt;
        let l = |th: f64| {
            let zinv = Complex64::from_polar(1.0, -th);
            let c = gains.kp() + ki / (1.0 - zinv) + kd * (1.0 - zinv) / (1.0 - a * zinv);
            c * fopdt_by_hand(k, tau, d, dt, th)
        };
        let n = 1_000_000;
        let (mut ms, mut mt) = (0.0f64, 0.0f64);
        for i in 1..=n {
            let li = l(PI * i as f64 / n as f64);
            ms = ms.max((1.0 + li).inv().norm());
            mt = mt.max((li / (1.0 + li)).norm());
        }
        assert!(rel(m.ms, ms) < 1e-6, "{options:?}: {} vs {ms}", m.ms);
        assert!(rel(m.mt, mt) < 1e-6, "{options:?}: {} vs {mt}", m.mt);
        let lc = l(m.wc.unwrap() * dt);
        assert!((lc.norm() - 1.0).abs() < 1e-9, "{options:?}");
        assert!((m.pm.unwrap() - (lc.arg() + PI).to_degrees()).abs() < 1e-6);
        let l180 = l(m.w180.unwrap() * dt);
        assert!(l180.im.abs() < 1e-9 * l180.norm() && l180.re < 0.0);
        assert!(rel(m.gm.unwrap(), 1.0 / l180.norm()) < 1e-9);
        // Derivative on the measurement closes the same loop.
        let flipped = PidOptions {
            derivative_on: match options.derivative_on {
                DerivativeOn::Error => DerivativeOn::Measurement,
                DerivativeOn::Measurement => DerivativeOn::Error,
            },
            ..options
        };
        assert_eq!(fr.margins(gains, &flipped), m);
    }
}

#[test]
fn a_plant_without_a_linear_model_has_no_margins() {
    let lp = paper::closed_loop().unwrap();
    let hidden = ClosedLoop::new(
        batch::OneByOne(lp.plant().clone()),
        lp.actuator(),
        lp.options(),
        lp.setpoint().clone(),
        lp.horizon(),
    )
    .unwrap();
    assert!(matches!(hidden.margins(Gains::new(1.0, 10.0, 1.0).unwrap()), Err(PlantError::NotLinear)));
    assert!(matches!(
        FrequencyResponse::of(lp.plant(), 3),
        Err(PlantError::InvalidParameter { name: "frequency points", .. })
    ));
    assert!(matches!(FrequencyResponse::of(lp.plant(), usize::MAX), Err(PlantError::TooLarge { .. })));
}

fn sopdt(k: f64, t1: f64, t2: f64, theta: f64, dt: f64) -> DiscretePlant {
    let g = TransferFunction::new(&[k], &[t1 * t2, t1 + t2, 1.0]).unwrap().with_dead_time(theta).unwrap();
    DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Nearest).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The Nyquist count agrees with the closed-loop poles, stable or not.
    #[test]
    fn stability_agrees_with_the_closed_loop_poles(
        k in 0.2f64..5.0, t1 in 0.5f64..20.0, r in 0.05f64..1.0, theta in 0.0f64..5.0,
        kp in 0.0f64..20.0, ti in 0.3f64..50.0, td in 0.0f64..5.0, filter in prop::option::of(0.01f64..1.0),
        unstable in any::<bool>(),
    ) {
        let dt = (t1 / 20.0).min(0.5);
        let plant = if unstable {
            // An unstable pole: K/((t1 s − 1)(t2 s + 1)).
            let g = TransferFunction::new(&[k], &[t1 * r * t1, t1 * r - t1, -1.0]).unwrap().with_dead_time(theta / 4.0).unwrap();
            DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Nearest).unwrap()
        } else {
            sopdt(k, t1, r * t1, theta, dt)
        };
        prop_assume!(plant.delay_samples() < 120);
        let gains = Gains::new(kp, ti, td).unwrap();
        let options = PidOptions { derivative_filter: filter.map(DerivativeFilter::Time), ..PidOptions::default() };
        let fr = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap();
        let m = fr.margins(gains, &options);
        let poles = closed_loop_poles(&plant, gains, &options).unwrap();
        let radius = poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
        // Loops within 1e-6 of the circle are marginal for both: skip them.
        prop_assume!((radius - 1.0).abs() > 1e-6);
        prop_assert_eq!(m.stable, radius < 1.0, "radius {}", radius);
    }

    /// S + T = 1 at every frequency, and the margins do not move when the grid is finer.
    #[test]
    fn s_plus_t_is_one_and_the_margins_are_the_grids_limit(
        k in 0.2f64..5.0, t1 in 0.5f64..20.0, r in 0.05f64..1.0, theta in 0.05f64..5.0,
        kp_frac in 0.1f64..0.9, ti in 0.5f64..40.0, td in 0.0f64..3.0,
    ) {
        let dt = (t1 / 20.0).min(0.5);
        let plant = sopdt(k, t1, r * t1, theta, dt);
        let coarse = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap();
        let options = PidOptions { derivative_filter: Some(DerivativeFilter::Time(td.max(dt) / 10.0)), ..PidOptions::default() };
        // A gain below the P controller's ultimate gain keeps most loops stable.
        let g1 = Gains::new(1.0, ti, td).unwrap();
        let ku = coarse.margins(g1, &options).gm.unwrap_or(10.0);
        let gains = Gains::new(kp_frac * ku, ti, td).unwrap();
        for p in coarse.loop_response(gains, &options) {
            let one = p.s() + p.t();
            prop_assert!((one - Complex64::new(1.0, 0.0)).norm() < 1e-9 * (1.0 + p.l.norm()));
        }
        let fine = FrequencyResponse::of(&plant, 4 * DEFAULT_FREQUENCY_POINTS + 1).unwrap();
        let (a, b) = (coarse.margins(gains, &options), fine.margins(gains, &options));
        // A near-marginal loop (Ms ≥ 5) has resonances sharper than the default grid resolves:
        // the regime margins are used in is below it.
        prop_assume!(b.ms < 5.0 && b.mt < 5.0);
        prop_assert_eq!(a.stable, b.stable);
        prop_assert!(rel(a.ms, b.ms) < 1e-7, "{} {}", a.ms, b.ms);
        prop_assert!(rel(a.mt, b.mt) < 1e-7);
        prop_assert!(rel(a.mks, b.mks) < 1e-7);
        for (x, y) in [(a.gm, b.gm), (a.pm, b.pm), (a.wc, b.wc), (a.w180, b.w180)] {
            match (x, y) {
                (Some(x), Some(y)) => prop_assert!(rel(x, y) < 1e-7, "{} {}", x, y),
                (None, None) => {}
                other => prop_assert!(false, "{:?}", other),
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// `exceeds` agrees with the grid's own peaks: a frequency it returns breaks a bound there
    /// (recomputed independently by `loop_at`), and it returns none exactly when the grid's
    /// peaks are all within the bounds, whichever index it starts from.
    #[test]
    fn exceeds_names_a_breaking_frequency_exactly_when_the_grids_peaks_break_a_bound(
        k in 0.2f64..5.0, t1 in 0.5f64..20.0, r in 0.05f64..1.0, theta in 0.05f64..5.0,
        kp in 0.0f64..10.0, ti in 0.3f64..40.0, td in 0.0f64..3.0, filter in prop::option::of(0.01f64..1.0),
        ms in 1.0f64..3.0, mt in prop::option::of(1.0f64..3.0), mks in prop::option::of(0.1f64..30.0),
        start in 0usize..3000, ratio in any::<bool>(),
    ) {
        let dt = (t1 / 20.0).min(0.5);
        let plant = sopdt(k, t1, r * t1, theta, dt);
        let fr = FrequencyResponse::of(&plant, 500).unwrap();
        // A fixed T_f, or T_f = τD/N with N from 1 to 100.
        let filter = filter.map(|f| if ratio { DerivativeFilter::Ratio(1.0 / f) } else { DerivativeFilter::Time(f) });
        let options = PidOptions { derivative_filter: filter, ..PidOptions::default() };
        let gains = Gains::new(kp, ti, td).unwrap();
        let bounds = PeakBounds { ms, mt: mt.unwrap_or(f64::INFINITY), mks: mks.unwrap_or(f64::INFINITY) };
        let grid = fr.loop_response(gains, &options);
        let breaks = |p: &LoopPoint| {
            let cs = (p.c * p.s()).norm();
            p.s().norm() > bounds.ms || p.t().norm() > bounds.mt || cs > bounds.mks
        };
        // Within rounding of a bound the two computations may disagree: skip those loops.
        let near = grid.iter().any(|p| {
            [(p.s().norm(), bounds.ms), (p.t().norm(), bounds.mt), ((p.c * p.s()).norm(), bounds.mks)]
                .iter()
                .any(|&(v, b)| b.is_finite() && rel(v, b) < 1e-9)
        });
        prop_assume!(!near);
        match fr.exceeds(gains, &options, bounds, start) {
            Some(i) => {
                let w = fr.omega()[i];
                prop_assert!(breaks(&fr.loop_at(gains, &options, w)), "index {} does not break a bound", i);
            }
            None => prop_assert!(!grid.iter().any(breaks), "a grid frequency breaks a bound"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// `margins_refining` refines exactly the peaks it is given bounds for: those and `stable`
    /// equal `margins`' bit for bit, the others are the grid's (never above the refined ones).
    #[test]
    fn margins_refining_equals_margins_on_the_bounded_peaks(
        k in 0.2f64..5.0, t1 in 0.5f64..20.0, r in 0.05f64..1.0, theta in 0.05f64..5.0,
        kp in 0.0f64..10.0, ti in 0.3f64..40.0, td in 0.0f64..3.0, ratio in 2.0f64..20.0,
        which in 0usize..8,
    ) {
        let dt = (t1 / 20.0).min(0.5);
        let fr = FrequencyResponse::of(&sopdt(k, t1, r * t1, theta, dt), 600).unwrap();
        let options = PidOptions { derivative_filter: Some(DerivativeFilter::Ratio(ratio)), ..PidOptions::default() };
        let gains = Gains::new(kp, ti, td).unwrap();
        let inf = f64::INFINITY;
        let pick = |bit: usize| if which & (1 << bit) != 0 { 1.5 } else { inf };
        let bounds = PeakBounds { ms: pick(0), mt: pick(1), mks: pick(2) };
        let (full, some, grid) =
            (fr.margins(gains, &options), fr.margins_refining(gains, &options, bounds), fr.grid_margins(gains, &options));
        prop_assert_eq!(some.stable, full.stable);
        for (bound, a, b, g) in [(bounds.ms, some.ms, full.ms, grid.ms), (bounds.mt, some.mt, full.mt, grid.mt), (bounds.mks, some.mks, full.mks, grid.mks)] {
            if bound.is_finite() {
                prop_assert_eq!(a.to_bits(), b.to_bits());
            } else {
                prop_assert_eq!(a.to_bits(), g.to_bits());
                prop_assert!(a <= b || b.is_nan(), "{} above the refined {}", a, b);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// `exceeds_refined`'s answers: a frequency it names has the peak above the bound next to
    /// it (recomputed by `loop_at` on a fine sampling around it), it names none for a bound just
    /// over the refined peak of `margins`, and one for a bound under the grid's own peak, from
    /// any start. (Between the grid's peak and the refined one it decides by the parabola
    /// through the grid values: a cheap test, not a proof.)
    #[test]
    fn exceeds_refined_names_a_frequency_only_where_a_bound_breaks(
        k in 0.2f64..5.0, t1 in 0.5f64..20.0, r in 0.05f64..1.0, theta in 0.05f64..5.0,
        kp in 0.0f64..10.0, ti in 0.3f64..40.0, td in 0.0f64..3.0, ratio in 2.0f64..20.0,
        which in 0usize..3, start in 0usize..700, fraction in 0.0f64..1.0,
    ) {
        let dt = (t1 / 20.0).min(0.5);
        let fr = FrequencyResponse::of(&sopdt(k, t1, r * t1, theta, dt), 600).unwrap();
        let options = PidOptions { derivative_filter: Some(DerivativeFilter::Ratio(ratio)), ..PidOptions::default() };
        let gains = Gains::new(kp, ti, td).unwrap();
        let m = fr.margins(gains, &options);
        let peak = [m.ms, m.mt, m.mks][which];
        prop_assume!(peak > 0.0 && peak.is_finite());
        let bound = |v: f64| {
            let mut b = PeakBounds::NONE;
            *[&mut b.ms, &mut b.mt, &mut b.mks][which] = v;
            b
        };
        let value = |p: &LoopPoint| [p.s().norm(), p.t().norm(), (p.c * p.s()).norm()][which];
        let grid_peak = fr.loop_response(gains, &options).iter().map(value).fold(0.0f64, f64::max);
        let omega = fr.omega();
        // Any bound from a tenth of the grid's peak to the refined peak.
        let b = (0.1 + 0.9 * fraction) * peak;
        match fr.exceeds_refined(gains, &options, bound(b), start) {
            Some(i) => {
                let (lo, hi) = (omega[i.saturating_sub(1)], omega[(i + 1).min(omega.len() - 1)]);
                let highest = (0..=4000)
                    .map(|s| value(&fr.loop_at(gains, &options, lo + (hi - lo) * s as f64 / 4000.0)))
                    .fold(0.0f64, f64::max);
                prop_assert!(highest > b * (1.0 - 1e-9), "around index {}: {} under {}", i, highest, b);
            }
            None => prop_assert!(b >= grid_peak, "the grid's peak {} breaks {}", grid_peak, b),
        }
        prop_assert_eq!(fr.exceeds_refined(gains, &options, bound(peak * (1.0 + 1e-7)), start), None);
    }
}

#[test]
fn no_control_is_stable_only_on_a_stable_plant() {
    // Kp = 0 (so Ki = Kd = 0): the loop is the plant itself. The count of 1 + L's winding sees
    // none of the plant's poles then; the margins must not call an integrator stable.
    let gains = Gains::new(0.0, 1.0, 0.0).unwrap();
    let integrating = TransferFunction::new(&[1.0], &[1.0, 1.0, 0.0]).unwrap().with_dead_time(0.5).unwrap();
    let lag = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap().with_dead_time(0.5).unwrap();
    let unstable = TransferFunction::new(&[1.0], &[1.0, -1.0]).unwrap();
    for (g, want) in [(&integrating, false), (&lag, true), (&unstable, false)] {
        let plant = DiscretePlant::new(g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let fr = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap();
        let m = fr.margins(gains, &PidOptions::default());
        assert_eq!(m.stable, want, "{g:?}");
        // The closed-loop poles say the same.
        let radius = closed_loop_poles(&plant, gains, &PidOptions::default())
            .unwrap()
            .iter()
            .map(|p| p.norm())
            .fold(0.0, f64::max);
        assert_eq!(radius < 1.0 - 1e-12, want, "{g:?}: radius {radius}");
    }
}

// The continuous-time model's margins (`TransferFunction::margins`).

#[test]
fn p_control_of_a_continuous_lag_has_its_closed_form_margins() {
    // K/(Ts + 1) under Kp: |L| = 1 at ω = √((Kp K)² − 1)/T, PM = 180° − atan(ωT), no phase
    // crossover; |S| rises from 1/(1 + Kp K) at ω = 0 towards 1 as ω → ∞ (Ms = 1, a supremum),
    // |T| is largest at ω = 0 (Mt = Kp K/(1 + Kp K)), |C S| tends to Kp.
    let (k, t, kp) = (2.0, 5.0, 3.0);
    let g = TransferFunction::new(&[k], &[t, 1.0]).unwrap();
    let m = g.margins(Gains::new(kp, f64::INFINITY, 0.0).unwrap(), None).unwrap();
    let wc = ((kp * k).powi(2) - 1.0).sqrt() / t;
    assert!(m.stable);
    assert!(rel(m.wc.unwrap(), wc) < 1e-12, "{:?}", m.wc);
    assert!(rel(m.pm.unwrap(), 180.0 - (wc * t).atan().to_degrees()) < 1e-12);
    assert_eq!((m.gm, m.w180), (None, None));
    assert!(rel(m.ms, 1.0) < 1e-6 && m.ms <= 1.0 + 1e-12, "{}", m.ms);
    assert!(rel(m.mt, kp * k / (1.0 + kp * k)) < 1e-12);
    assert!(rel(m.mks, kp) < 1e-6);
}

#[test]
fn p_control_of_a_pure_delay_has_its_closed_form_margins_beyond_any_grid() {
    // L = Kp e^{−jωθ} circles at radius Kp for ever: Ms = 1/(1 − Kp), Mt = Kp/(1 − Kp), GM = 1/Kp
    // at ω = π/θ; Kp ≥ 1 is unstable (infinitely many right-half-plane poles).
    let g = TransferFunction::new(&[1.0], &[1.0]).unwrap().with_dead_time(0.7).unwrap();
    for kp in [0.2, 0.5, 0.9] {
        let m = g.margins(Gains::new(kp, f64::INFINITY, 0.0).unwrap(), None).unwrap();
        assert!(m.stable, "{kp}");
        assert!(rel(m.ms, 1.0 / (1.0 - kp)) < 1e-12, "{kp}: {}", m.ms);
        assert!(rel(m.mt, kp / (1.0 - kp)) < 1e-12);
        assert!(rel(m.gm.unwrap(), 1.0 / kp) < 1e-12);
        assert!(rel(m.w180.unwrap(), PI / 0.7) < 1e-9);
        assert_eq!(m.pm, None);
    }
    assert!(!g.margins(Gains::new(1.2, f64::INFINITY, 0.0).unwrap(), None).unwrap().stable);
}

#[test]
fn a_continuous_unstable_lag_is_stabilised_where_its_closed_loop_poles_say() {
    // 1/(s − 1) under PI: s² + (Kp − 1) s + Ki = 0, stable iff Kp > 1 (Ki > 0). With a delay of
    // 0.2 s under P control, s − 1 + Kp e^{−0.2 s} = 0: a root crosses at s = 0 for Kp = 1 and at
    // s = ±jω with atan ω = 0.2 ω (ω = 7.1602) for Kp = √(1 + ω²) = 7.2297.
    let g = TransferFunction::new(&[1.0], &[1.0, -1.0]).unwrap();
    for (kp, want) in [(0.5, false), (0.99, false), (1.01, true), (3.0, true)] {
        let m = g.margins(Gains::new(kp, 4.0, 0.0).unwrap(), None).unwrap();
        assert_eq!(m.stable, want, "Kp {kp}");
    }
    let delayed = g.with_dead_time(0.2).unwrap();
    for (kp, want) in [(0.95, false), (1.05, true), (4.0, true), (7.2, true), (7.26, false)] {
        let m = delayed.margins(Gains::new(kp, f64::INFINITY, 0.0).unwrap(), None).unwrap();
        assert_eq!(m.stable, want, "Kp {kp}");
    }
}

/// The continuous loop's |S| by brute force: a linear grid of a million frequencies, the PID and
/// the plant evaluated from their formulas.
fn brute_force_ms(k: f64, t1: f64, t2: f64, theta: f64, g: Gains, tf: f64) -> f64 {
    let j = Complex64::new(0.0, 1.0);
    let hi = 200.0 / theta.max(0.05).min(t2);
    (1..=1_000_000)
        .map(|i| {
            let w = hi * i as f64 / 1e6;
            let s = j * w;
            let p = k * (-s * theta).exp() / ((t1 * s + 1.0) * (t2 * s + 1.0));
            let c = g.kp() * (1.0 + 1.0 / (g.ti() * s) + g.td() * s / (tf * s + 1.0));
            (1.0 / (1.0 + c * p)).norm()
        })
        .fold(0.0, f64::max)
}

#[test]
fn continuous_margins_match_a_brute_force_evaluation_and_the_sampled_loops_limit() {
    for (k, t1, t2, theta, gains) in [
        (1.0, 10.0, 2.0, 1.0, Gains::new(3.0, 9.0, 1.5).unwrap()),
        (2.5, 4.0, 0.5, 0.3, Gains::new(1.2, 3.0, 0.4).unwrap()),
        (0.4, 30.0, 5.0, 6.0, Gains::new(4.0, 25.0, 4.0).unwrap()),
    ] {
        let filter = DerivativeFilter::Ratio(10.0);
        let tf = TransferFunction::new(&[k], &[t1 * t2, t1 + t2, 1.0]).unwrap().with_dead_time(theta).unwrap();
        let m = tf.margins(gains, Some(filter)).unwrap();
        assert!(m.stable);
        let brute = brute_force_ms(k, t1, t2, theta, gains, gains.td() / 10.0);
        assert!(rel(m.ms, brute) < 1e-6, "{tf:?}: {} against {brute}", m.ms);
        // The loop sampled ever faster (ZOH, the discrete PID) approaches the continuous one: its
        // margins' errors shrink in proportion to Δt (a hold is half a sample's delay).
        let sampled = |dt: f64| {
            let plant = DiscretePlant::new(&tf, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap();
            let options = PidOptions { derivative_filter: Some(filter), ..PidOptions::default() };
            FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap().margins(gains, &options)
        };
        let (coarse, fine) = (theta / 20.0, theta / 200.0);
        let (a, b) = (sampled(coarse), sampled(fine));
        for (x, y, z) in [
            (a.ms, b.ms, m.ms),
            (a.pm.unwrap(), b.pm.unwrap(), m.pm.unwrap()),
            (a.gm.unwrap(), b.gm.unwrap(), m.gm.unwrap()),
        ] {
            assert!(rel(y, z) < 0.2 * rel(x, z) + 1e-9, "{tf:?}: {x} → {y}, continuous {z}");
            assert!(rel(y, z) < 0.01, "{tf:?}: {y} against {z}");
        }
    }
}

#[test]
fn a_continuous_loop_that_cannot_be_evaluated_is_an_error() {
    let biproper = TransferFunction::new(&[1.0, 1.0], &[2.0, 1.0]).unwrap();
    let pid = Gains::new(1.0, 2.0, 0.5).unwrap();
    assert!(matches!(biproper.margins(pid, None), Err(PlantError::InvalidParameter { name: "derivative filter", .. })));
    assert!(biproper.margins(pid, Some(DerivativeFilter::Ratio(10.0))).is_ok());
    let oscillator = TransferFunction::new(&[1.0], &[1.0, 0.0, 4.0]).unwrap();
    assert!(matches!(oscillator.margins(pid, None), Err(PlantError::InvalidParameter { name: "model", .. })));
}

/// `a · b` for polynomials in descending powers.
fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

/// `a + b` for polynomials in descending powers.
fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let n = a.len().max(b.len());
    let at = |p: &[f64], k: usize| if k + p.len() >= n { p[k + p.len() - n] } else { 0.0 };
    (0..n).map(|k| at(a, k) + at(b, k)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Without a dead time the continuous loop's poles are the roots of
    /// `s (1 + T_f s) D(s) + N(s) (Kp s (1 + T_f s) + Ki (1 + T_f s) + Kd s²)`: the Nyquist count
    /// of `TransferFunction::margins` agrees with them, for stable and unstable plants.
    #[test]
    fn continuous_stability_agrees_with_the_closed_loop_poles(
        a1 in -2.0f64..3.0, a0 in -1.0f64..2.0, b0 in 0.2f64..3.0, zero in prop::option::of(-2.0f64..2.0),
        kp in 0.05f64..10.0, ti in 0.2f64..20.0, td in 0.0f64..2.0, n in 2.0f64..20.0,
    ) {
        let num = match zero { Some(z) => vec![b0, -b0 * z], None => vec![b0] };
        let den = [1.0, a1, a0];
        let plant = TransferFunction::new(&num, &den).unwrap();
        let gains = Gains::new(kp, ti, td).unwrap();
        let tf = td / n;
        let filter = if td > 0.0 { Some(DerivativeFilter::Ratio(n)) } else { None };
        // Skip plants with poles on or within rounding of the imaginary axis (refused, or decided
        // by rounding), and loops with a closed-loop pole within rounding of it.
        prop_assume!(plant.poles().iter().all(|&(re, _)| re.abs() > 1e-3));
        let (ki, kd) = (gains.ki(), gains.kd());
        let filt = [tf, 1.0];
        let c_num = poly_add(&poly_add(&poly_mul(&[kp, 0.0], &filt), &poly_mul(&[ki], &filt)), &[kd, 0.0, 0.0]);
        let char = poly_add(&poly_mul(&poly_mul(&[1.0, 0.0], &filt), &den), &poly_mul(&num, &c_num));
        let poles = TransferFunction::new(&[1.0], &char).unwrap().poles();
        let max_re = poles.iter().map(|&(re, _)| re).fold(f64::NEG_INFINITY, f64::max);
        prop_assume!(max_re.abs() > 1e-4);
        let m = plant.margins(gains, filter).unwrap();
        prop_assert_eq!(m.stable, max_re < 0.0, "poles {:?}", poles);
    }
}

#[test]
fn a_fast_sampling_or_a_slow_integral_below_the_grid_keeps_its_nyquist_count() {
    // 1/(s + 1)³: at Δt = 10⁻⁵ s the grid's five decades below π/Δt start at 3 rad/s, above the
    // loop's dynamics; the margins extend the grid below it (and below a slow integral's
    // corner), and agree with the continuous model and the closed-loop poles.
    let g = TransferFunction::new(&[1.0], &[1.0, 3.0, 3.0, 1.0]).unwrap();
    let continuous = g.margins(Gains::new(1.0, 2.0, 0.0).unwrap(), None).unwrap();
    for (dt, ti) in [(1e-5, 2.0), (1e-4, 2.0), (0.01, 2000.0), (0.05, 2e5)] {
        let plant = DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let gains = Gains::new(1.0, ti, 0.0).unwrap();
        let m = FrequencyResponse::of(&plant, DEFAULT_FREQUENCY_POINTS).unwrap().margins(gains, &PidOptions::default());
        let radius = closed_loop_poles(&plant, gains, &PidOptions::default())
            .unwrap()
            .iter()
            .map(|p| p.norm())
            .fold(0.0, f64::max);
        assert!(m.stable && radius < 1.0, "Δt {dt}, τI {ti}: {m:?}");
        if ti == 2.0 {
            assert!(rel(m.ms, continuous.ms) < 1e-3, "Δt {dt}: {} against {}", m.ms, continuous.ms);
        }
    }
}
