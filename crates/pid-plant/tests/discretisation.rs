//! Discretisation against closed forms and hand computations.

use approx::assert_relative_eq;
use faer::Mat;
use pid_plant::{DelayRounding, DiscretePlant, Discretisation, TransferFunction, expm, paper};

fn zoh(tf: &TransferFunction, dt: f64) -> DiscretePlant {
    DiscretePlant::new(tf, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap()
}

#[test]
fn first_order_zoh_matches_closed_form() {
    for &(k, tau, dt) in &[(1.0, 1.0, 0.1), (3.0, 2.0, 1.0), (0.3, 25.0, 0.5), (-2.0, 0.01, 1.0)] {
        let p = zoh(&TransferFunction::new(&[k], &[tau, 1.0]).unwrap(), dt);
        let a = (-dt / tau).exp();
        assert_relative_eq!(p.a()[0], a, max_relative = 1e-14);
        // b·c is the realisation-independent part: y_{n+1} = a y_n + K(1 − a) u_n.
        assert_relative_eq!(p.b()[0] * p.c()[0], k * (1.0 - a), max_relative = 1e-12);
        assert_eq!(p.feedthrough(), 0.0);
    }
}

#[test]
fn paper_plant_step_response_equals_continuous_response_at_samples() {
    let p = zoh(&paper::plant().unwrap(), 1.0);
    assert_eq!(p.delay_samples(), 10);
    let y = p.simulate(&[1.0; 200]);
    // 0.3/(5s+1)²: y(t) = 0.3 (1 − e^{−t/5}(1 + t/5)), delayed by 10 s.
    for (n, &yn) in y.iter().enumerate() {
        let t = n as f64 - 10.0;
        let exact = if t <= 0.0 { 0.0 } else { 0.3 * (1.0 - (-t / 5.0).exp() * (1.0 + t / 5.0)) };
        assert!((yn - exact).abs() < 1e-12, "n = {n}: {yn} vs {exact}");
    }
}

#[test]
fn dc_gain_is_preserved_by_both_methods() {
    let tf = TransferFunction::new(&[2.0, 3.0], &[1.0, 4.0, 5.0, 2.0]).unwrap();
    assert_eq!(tf.dc_gain(), Some(1.5));
    for m in [Discretisation::Zoh, Discretisation::Tustin] {
        let p = DiscretePlant::new(&tf, 0.2, m, DelayRounding::Exact).unwrap();
        assert_relative_eq!(p.dc_gain().unwrap(), 1.5, max_relative = 1e-10);
    }
    let integrator = TransferFunction::new(&[1.0], &[1.0, 0.0]).unwrap();
    assert_eq!(integrator.dc_gain(), None);
}

#[test]
fn tustin_first_order_matches_hand_computation() {
    // K/(τs+1) with s = (2/Δt)(z−1)/(z+1):
    // y_n = a y_{n−1} + b (u_n + u_{n−1}),  a = (2τ − Δt)/(2τ + Δt),  b = KΔt/(2τ + Δt).
    let (k, tau, dt) = (2.0, 3.0, 0.5);
    let p = DiscretePlant::new(
        &TransferFunction::new(&[k], &[tau, 1.0]).unwrap(),
        dt,
        Discretisation::Tustin,
        DelayRounding::Exact,
    )
    .unwrap();
    let (a, b) = ((2.0 * tau - dt) / (2.0 * tau + dt), k * dt / (2.0 * tau + dt));
    let u: Vec<f64> = (0..40).map(|n| ((n * 7 % 5) as f64) - 2.0).collect();
    let y = p.simulate(&u);
    let (mut prev_y, mut prev_u) = (0.0, 0.0);
    for n in 0..u.len() {
        let expected = a * prev_y + b * (u[n] + prev_u);
        assert_relative_eq!(y[n], expected, epsilon = 1e-13);
        (prev_y, prev_u) = (expected, u[n]);
    }
}

#[test]
fn tustin_second_order_matches_hand_computed_difference_equation() {
    // 1/(s² + 3s + 2) at Δt = 1, c = 2/Δt = 2: denominator c²(z−1)² + 3c(z−1)(z+1) + 2(z+1)²
    // = 12 z² − 4 z, so H(z) = (1 + 2z⁻¹ + z⁻²)/(12 − 4z⁻¹):
    // y_n = y_{n−1}/3 + (u_n + 2u_{n−1} + u_{n−2})/12.
    let tf = TransferFunction::new(&[1.0], &[1.0, 3.0, 2.0]).unwrap();
    let p = DiscretePlant::new(&tf, 1.0, Discretisation::Tustin, DelayRounding::Exact).unwrap();
    let u: Vec<f64> = (0..30).map(|n| (n as f64 * 0.7).sin()).collect();
    let y = p.simulate(&u);
    let mut prev = 0.0;
    for n in 0..u.len() {
        let at = |k: usize| if n >= k { u[n - k] } else { 0.0 };
        let expected = prev / 3.0 + (at(0) + 2.0 * at(1) + at(2)) / 12.0;
        assert_relative_eq!(y[n], expected, epsilon = 1e-13);
        prev = expected;
    }
}

#[test]
fn expm_known_cases() {
    // Diagonal.
    let d = Mat::from_fn(3, 3, |i, j| if i == j { [0.5, -2.0, 3.0][i] } else { 0.0 });
    let e = expm(d.as_ref()).unwrap();
    for (i, v) in [0.5f64, -2.0, 3.0].iter().enumerate() {
        assert_relative_eq!(e[(i, i)], v.exp(), max_relative = 1e-14);
    }
    // Rotation generator, large angle (scaling and squaring path).
    for &t in &[0.01, 1.0, 10.0, 50.0] {
        let r = expm(faer::mat![[0.0, -t], [t, 0.0]].as_ref()).unwrap();
        assert!((r[(0, 0)] - t.cos()).abs() < 1e-12 * t.max(1.0));
        assert!((r[(1, 0)] - t.sin()).abs() < 1e-12 * t.max(1.0));
    }
    // Upper triangular with distinct eigenvalues: off-diagonal b (e^a − e^c)/(a − c).
    let (a, b, c) = (-1.5, 4.0, 0.25);
    let e = expm(faer::mat![[a, b], [0.0, c]].as_ref()).unwrap();
    assert_relative_eq!(e[(0, 1)], b * (a.exp() - c.exp()) / (a - c), max_relative = 1e-13);
    assert_eq!(e[(1, 0)], 0.0);
    // e^A e^{−A} = I for a dense matrix in every Padé degree's range (‖A‖₁ from 1e-3 to ≈ 10,
    // beyond θ₁₃ so that scaling and squaring runs; larger norms make the product itself
    // ill-conditioned, so the rotation above covers them).
    for &s in &[1e-3, 0.02, 0.2, 0.9, 2.0, 5.0] {
        let m = Mat::from_fn(4, 4, |i, j| s * (((i * 4 + j) * 37 % 11) as f64 / 11.0 - 0.5));
        let neg = Mat::from_fn(4, 4, |i, j| -m[(i, j)]);
        let p = expm(m.as_ref()).unwrap() * expm(neg.as_ref()).unwrap();
        for i in 0..4 {
            for j in 0..4 {
                let target = if i == j { 1.0 } else { 0.0 };
                assert!((p[(i, j)] - target).abs() < 1e-9, "s = {s}: {} at ({i},{j})", p[(i, j)]);
            }
        }
    }
}

#[test]
fn expm_matches_taylor_series_for_small_norm() {
    let m = Mat::from_fn(3, 3, |i, j| 0.05 * (i as f64 - 2.0 * j as f64 + 0.3));
    let mut term = Mat::<f64>::identity(3, 3);
    let mut sum = term.clone();
    for k in 1..30 {
        term = &term * &m * (1.0 / k as f64);
        sum += &term;
    }
    let e = expm(m.as_ref()).unwrap();
    for i in 0..3 {
        for j in 0..3 {
            assert_relative_eq!(e[(i, j)], sum[(i, j)], epsilon = 1e-15, max_relative = 1e-14);
        }
    }
}

#[test]
fn poles_and_stability() {
    let tf = TransferFunction::new(&[1.0], &[1.0, 3.0, 2.0]).unwrap();
    let mut poles: Vec<f64> = tf.poles().iter().map(|p| p.0).collect();
    poles.sort_by(f64::total_cmp);
    assert_relative_eq!(poles[0], -2.0, max_relative = 1e-12);
    assert_relative_eq!(poles[1], -1.0, max_relative = 1e-12);
    assert!(tf.is_stable());
    assert!(!TransferFunction::new(&[1.0], &[1.0, -1.0]).unwrap().is_stable());
}

#[test]
fn fractional_dead_time_rounds_only_on_request() {
    let tf = TransferFunction::new(&[1.0], &[1.0, 1.0]).unwrap().with_dead_time(2.5).unwrap();
    assert!(DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).is_err());
    assert_eq!(DiscretePlant::new(&tf, 0.5, Discretisation::Zoh, DelayRounding::Exact).unwrap().delay_samples(), 5);
    assert_eq!(DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Nearest).unwrap().delay_samples(), 3);
}
