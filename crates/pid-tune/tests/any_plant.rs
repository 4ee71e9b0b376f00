//! Tuning any plant: model reduction, the rules on the benchmark batch, identification from a
//! bump test, and autotune.

use approx::assert_relative_eq;
use pid_plant::*;
use pid_tune::identify::{Model, StepResponse, fit_sopdt, identify};
use pid_tune::tuning::{Fopdt, Ipdt, Reduction, Rule, Sopdt};
use pid_tune::*;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

fn tf(num: &[f64], den: &[f64], theta: f64) -> TransferFunction {
    TransferFunction::new(num, den).unwrap().with_dead_time(theta).unwrap()
}

#[test]
fn repeated_poles_reduce_to_their_exact_time_constants() {
    // (s + 1)ⁿ: a root finder returns a ring of radius ≈ ε^{1/n} around −1, not n real roots.
    for n in [3usize, 4, 8] {
        let den = (0..n).fold(vec![1.0], |acc, _| {
            let mut out = vec![0.0; acc.len() + 1];
            for (i, a) in acc.iter().enumerate() {
                out[i] += a;
                out[i + 1] += a;
            }
            out
        });
        let r = Reduction::of(&tf(&[1.0], &den, 0.0)).unwrap();
        assert_eq!(r.taus.len(), n);
        assert!(r.taus.iter().all(|t| (t - 1.0).abs() < 1e-9), "n = {n}: {:?}", r.taus);
        // The half rule: τ = 1.5, θ = 0.5 + (n − 2).
        let f = Fopdt::half_rule(&tf(&[1.0], &den, 0.0)).unwrap();
        assert_relative_eq!(f.tau, 1.5, max_relative = 1e-9);
        assert_relative_eq!(f.theta, 0.5 + (n - 2) as f64, max_relative = 1e-9);
    }
}

#[test]
fn zeros_follow_skogestads_rules() {
    // A right-half-plane zero (1 − 0.5 s) is 0.5 s of dead time: (1 − 0.5s)/(s + 1)³ → τ = 1.5, θ = 2.
    let f = Fopdt::half_rule(&tf(&[-0.5, 1.0], &[1.0, 3.0, 3.0, 1.0], 0.0)).unwrap();
    assert_relative_eq!(f.tau, 1.5, max_relative = 1e-9);
    assert_relative_eq!(f.theta, 2.0, max_relative = 1e-9);
    // (2s + 1) e^{−s}/((5s + 1)(s + 1)): the zero cancels the nearer lag τ₀ = 1 with T₀ ≥ τ₀ ≥ θ,
    // leaving the factor T₀/τ₀ = 2.
    let f = Fopdt::half_rule(&tf(&[2.0, 1.0], &[5.0, 6.0, 1.0], 1.0)).unwrap();
    assert_relative_eq!(f.gain, 2.0, max_relative = 1e-9);
    assert_relative_eq!(f.tau, 5.0, max_relative = 1e-9);
    assert_relative_eq!(f.theta, 1.0, max_relative = 1e-9);
    // (0.5s + 1)/((10s + 1)(s + 1)) e^{−2s}: τ₀ = 1 > T₀ = 0.5 and T₀ < 5θ: the pair becomes
    // (τ̃₀/τ₀)/((τ̃₀ − T₀)s + 1) with τ̃₀ = min(1, 5θ) = 1: a lag of 0.5.
    let s = Sopdt::half_rule(&tf(&[0.5, 1.0], &[10.0, 11.0, 1.0], 2.0)).unwrap();
    assert_relative_eq!((s.gain, s.tau1, s.tau2, s.theta).0, 1.0, max_relative = 1e-9);
    assert_relative_eq!(s.tau1, 10.0, max_relative = 1e-9);
    assert_relative_eq!(s.tau2, 0.5, max_relative = 1e-9);
}

#[test]
fn simc_covers_integrating_and_underdamped_plants_in_closed_form() {
    // 0.2 e^{−3s}/(s(5s + 1)), τc = θ = 3: Kc = 1/(0.2·6), τI = 24, τD = 5 (series).
    let g = Rule::Simc { tau_c: None }.gains(&tf(&[0.2], &[5.0, 1.0, 0.0], 3.0)).unwrap();
    let series = tuning::series_to_ideal(1.0 / 1.2, 24.0, 5.0).unwrap();
    assert_relative_eq!(g.kp(), series.kp(), max_relative = 1e-9);
    assert_relative_eq!(g.ti(), 29.0, max_relative = 1e-9);
    assert_relative_eq!(g.td(), 24.0 * 5.0 / 29.0, max_relative = 1e-9);
    let m = Ipdt::half_rule(&tf(&[0.2], &[5.0, 1.0, 0.0], 3.0)).unwrap();
    assert_eq!((m.tau, m.theta), (5.0, 3.0));
    // e^{−s}/(s² + 0.4s + 1): τ₀ = 1, ζ = 0.2: Kc = 2ζτ₀/(k(τc + θ)) = 0.2, τI = 0.4, τD = 2.5.
    let g = Rule::Simc { tau_c: None }.gains(&tf(&[1.0], &[1.0, 0.4, 1.0], 1.0)).unwrap();
    assert_relative_eq!(g.kp(), 0.2, max_relative = 1e-9);
    assert_relative_eq!(g.ti(), 0.4, max_relative = 1e-9);
    assert_relative_eq!(g.td(), 2.5, max_relative = 1e-9);
    // Ziegler–Nichols' reaction curve on an integrating plant: a = K'L, L = θ + τ.
    let g = Rule::ZieglerNichols.gains(&tf(&[0.2], &[5.0, 1.0, 0.0], 3.0)).unwrap();
    assert_relative_eq!(g.kp(), 1.2 / (0.2 * 8.0), max_relative = 1e-9);
}

#[test]
fn every_rule_gives_gains_on_every_batch_plant_its_model_covers() {
    for p in benchmark::batch().unwrap() {
        let integrating = Reduction::of(&p.plant).unwrap().integrating;
        for rule in Rule::ALL {
            match (rule.gains(&p.plant), rule, integrating) {
                (Ok(_), _, _) => {}
                // The first-order rules' model is self-regulating; they say so.
                (Err(TuneError::NotReducible { reason }), Rule::Imc { .. } | Rule::Amigo | Rule::CohenCoon, true) => {
                    assert!(reason.contains("integrating"), "{}: {reason}", p.name)
                }
                (Err(e), _, _) => panic!("{} on {}: {e}", rule.name(), p.name),
            }
        }
    }
}

#[test]
fn every_batch_plant_gets_its_loop_by_the_stated_rule() {
    let batch = benchmark::batch().unwrap();
    assert_eq!(batch.len(), 23);
    for p in &batch {
        let (lp, b) = p.setup().unwrap();
        let t = benchmark::residence_time(&p.plant);
        // A whole number of samples of dead time, twenty residence times of horizon.
        assert_relative_eq!(lp.plant().delay_samples() as f64 * lp.dt(), p.plant.dead_time(), max_relative = 1e-12);
        assert!((lp.horizon() as f64 * lp.dt() - 20.0 * t).abs() <= lp.dt(), "{}", p.name);
        assert!(lp.dt() <= t / 40.0 * (1.0 + 1e-12), "{}", p.name);
        // τI up to 2T, 10T for an integrating plant (its optimum under a spec wants more).
        let integrating = pid_tune::tuning::Reduction::of(&p.plant).unwrap().integrating;
        assert_eq!(b.high()[1..], [if integrating { 10.0 } else { 2.0 } * t, t], "{}", p.name);
        assert_eq!(b, benchmark::gain_box(&p.plant, t, lp.dt()).unwrap());
    }
}

/// A bump test on a plant: from rest, a step of `step` for `n` samples.
fn bump<P: Plant>(plant: &mut P, step: f64, n: usize) -> Vec<f64> {
    plant.reset();
    (0..n)
        .map(|_| {
            let y = plant.output();
            plant.advance(step);
            y
        })
        .collect()
}

#[test]
fn identification_recovers_the_models_it_fits() {
    // Noise-free: the parameters come back.
    let g = tf(&[1.5], &[6.0, 5.5, 1.0], 2.0); // 1.5 e^{−2s}/((4s + 1)(1.5s + 1))
    let mut p = DiscretePlant::new(&g, 0.25, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let fit = fit_sopdt(&StepResponse::new(0.25, 2.0, bump(&mut p, 2.0, 200)).unwrap()).unwrap();
    let Model::Sopdt(m) = fit.model else { panic!("{fit:?}") };
    assert_relative_eq!(m.gain, 1.5, max_relative = 1e-3);
    assert_relative_eq!(m.tau1, 4.0, max_relative = 1e-3);
    assert_relative_eq!(m.tau2, 1.5, max_relative = 1e-3);
    assert_relative_eq!(m.theta, 2.0, max_relative = 1e-3);
    assert!(fit.r_squared > 1.0 - 1e-9);
    // With 1 % noise on a FOPDT plant: within 5 %.
    let g = TransferFunction::fopdt(2.0, 5.0, 1.0).unwrap();
    let mut p = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let y = bump(&mut p, 1.0, 400);
    let noise = Normal::new(0.0, 0.02).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let noisy: Vec<f64> = y.iter().map(|v| v + noise.sample(&mut rng)).collect();
    let fits = identify(&StepResponse::new(0.1, 1.0, noisy).unwrap()).unwrap();
    let f = fits.iter().find_map(|f| if let Model::Fopdt(m) = f.model { Some(m) } else { None }).unwrap();
    assert!(
        (f.gain / 2.0 - 1.0).abs() < 0.05 && (f.tau / 5.0 - 1.0).abs() < 0.05 && (f.theta - 1.0).abs() < 0.1,
        "{f:?}"
    );
}

/// A least-squares fit is at least as good as the truth: on noisy bump tests of lag-dominant
/// plants with a one-sample dead time (where a search in a box can collapse onto `θ = 0`), the
/// FOPDT fit's squared error is never above the true model's, computed here by hand, its dead
/// time is within four Cramér–Rao standard deviations of the true one, and the SOPDT fit's error
/// is never above the FOPDT fit's.
#[test]
fn the_fopdt_fit_is_never_worse_than_the_truth_on_noisy_lag_dominant_plants() {
    // (τ, Δt, samples, the dead time's Cramér–Rao standard deviation for σ = 1 % of K·step,
    // computed from the Fisher information of (K, τ, θ) over the record).
    for (tau, dt, n, sd_theta) in [(100.0, 1.0, 2020, 0.20), (30.0, 0.5, 1240, 0.079)] {
        let g = TransferFunction::fopdt(1.0, tau, 1.0).unwrap();
        let clean = DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        let truth: Vec<f64> =
            (0..n).map(|k| Model::Fopdt(Fopdt { gain: 1.0, tau, theta: 1.0 }).step_response(k as f64 * dt)).collect();
        for seed in 0..12 {
            let y = bump(&mut MeasurementNoise::new(clean.clone(), 0.01, seed).unwrap(), 1.0, n);
            let fit = pid_tune::identify::fit_fopdt(&StepResponse::new(dt, 1.0, y.clone()).unwrap()).unwrap();
            let Model::Fopdt(m) = fit.model else { panic!("{fit:?}") };
            let sse_fit = fit.rmse.powi(2) * n as f64;
            let sse_truth: f64 = y.iter().zip(&truth).map(|(y, t)| (y - t).powi(2)).sum();
            assert!(sse_fit <= sse_truth * (1.0 + 1e-9), "τ = {tau}, seed {seed}: {sse_fit} > {sse_truth} at {m:?}");
            assert!((m.theta - 1.0).abs() < 4.0 * sd_theta, "τ = {tau}, seed {seed}: {m:?}");
            // The SOPDT contains the FOPDT (τ₂ = 0): its fit is never worse.
            let sopdt = fit_sopdt(&StepResponse::new(dt, 1.0, y).unwrap()).unwrap();
            assert!(sopdt.rmse <= fit.rmse * (1.0 + 1e-9), "τ = {tau}, seed {seed}: {sopdt:?} against {fit:?}");
        }
    }
}

/// SIMC takes its model's second lag only when the record supports it: on noisy bump tests of
/// a FOPDT plant (where the SOPDT fit can trade dead time for a lag that fits the noise) SIMC is
/// computed from the FOPDT fit, and its gain stays within 25 % of the true model's (it was up to 6×
/// from a SOPDT whose dead time had become a lag); on noisy bump tests of a plant with a real
/// second lag it keeps the SOPDT, and with it the derivative.
#[test]
fn simc_takes_the_second_lag_only_when_the_record_supports_it() {
    use pid_tune::identify::model_for_rule;
    let simc = Rule::Simc { tau_c: None };
    let cases = [
        // (plant, Δt, samples, whether the second lag is real)
        (TransferFunction::fopdt(1.0, 30.0, 1.0).unwrap(), 0.5, 1240, false),
        (TransferFunction::fopdt(1.0, 10.0, 1.0).unwrap(), 0.1, 1300, false),
        (tf(&[1.0], &[100.0, 20.0, 1.0], 1.0), 0.5, 600, true), // e^{−s}/(10s + 1)²
    ];
    for (g, dt, n, second_lag) in cases {
        let truth = simc.gains(&g).unwrap();
        let clean = DiscretePlant::new(&g, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap();
        for seed in 0..20 {
            let y = bump(&mut MeasurementNoise::new(clean.clone(), 0.01, seed).unwrap(), 1.0, n);
            let fits = identify(&StepResponse::new(dt, 1.0, y).unwrap()).unwrap();
            let model = model_for_rule(&fits, simc, dt).unwrap();
            let gains = simc.gains(&model).unwrap();
            let lags = model.denominator().len() - 1;
            assert_eq!(lags == 2, second_lag, "{g:?}, seed {seed}: {model:?} from {fits:?}");
            // (Two equal lags are not resolved apart by a noisy record, so the SOPDT plant's
            // gains vary more; its ISE does not: `docs/BENCHMARKS.md`.)
            if !second_lag {
                let off = gains.kp() / truth.kp() - 1.0;
                assert!(off.abs() < 0.25, "{g:?}, seed {seed}: {gains:?} against {truth:?}");
            }
        }
    }
}

/// The integrating fit keeps its lag when the record supports it: on noisy bump tests of
/// `e^{−s}/(s(1 + s))` it finds `τ` and `θ` near 1 s every time, where the old rule (keep the
/// lag only if it removes a fifth of the error) fell back to the pure integrator `e^{−2s}/s` on
/// some records, and SIMC's gains from that doubled the ISE; and on noisy bump tests of the pure
/// integrator `e^{−2s}/s` the noise is not taken for a lag (SIMC's gain within 10 % of the
/// truth's on every record).
#[test]
fn the_integrating_fit_keeps_a_real_lag_on_noisy_records() {
    let g = tf(&[1.0], &[1.0, 1.0, 0.0], 1.0);
    let clean = DiscretePlant::new(&g, 0.05, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    for seed in 0..60 {
        let y = bump(&mut MeasurementNoise::new(clean.clone(), 0.08, seed).unwrap(), 1.0, 800);
        let fits = identify(&StepResponse::new(0.05, 1.0, y).unwrap()).unwrap();
        let Model::Integrating(m) = fits[0].model else { panic!("seed {seed}: {fits:?}") };
        assert!((m.tau - 1.0).abs() < 0.3 && (m.theta - 1.0).abs() < 0.3, "seed {seed}: {m:?}");
    }
    // A pure integrator's noise is not taken for a lag: SIMC's gains stay near the truth's.
    let g = tf(&[1.0], &[1.0, 0.0], 2.0);
    let simc = Rule::Simc { tau_c: None };
    let truth = simc.gains(&g).unwrap();
    let clean = DiscretePlant::new(&g, 0.05, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    for seed in 0..60 {
        let y = bump(&mut MeasurementNoise::new(clean.clone(), 0.08, seed).unwrap(), 1.0, 800);
        let fits = identify(&StepResponse::new(0.05, 1.0, y).unwrap()).unwrap();
        let gains = simc.gains(&pid_tune::identify::model_for_rule(&fits, simc, 0.05).unwrap()).unwrap();
        assert!((gains.kp() / truth.kp() - 1.0).abs() < 0.1, "seed {seed}: {gains:?} against {truth:?}, {fits:?}");
    }
}

#[test]
fn a_bump_test_with_noise_on_u_is_read_by_its_levels() {
    // u from 30 to 35 at t = 10 with a sensor's noise (±0.05, deterministic) on it; y the same
    // first-order response either way.
    let t: Vec<f64> = (0..80).map(f64::from).collect();
    let wiggle = |n: usize| 0.05 * ((n * 7919 % 13) as f64 / 6.0 - 1.0);
    let clean: Vec<f64> = (0..80).map(|n| if n < 10 { 30.0 } else { 35.0 }).collect();
    let noisy: Vec<f64> = clean.iter().enumerate().map(|(n, u)| u + wiggle(n)).collect();
    let y: Vec<f64> =
        t.iter().map(|&t| 50.0 + if t < 10.0 { 0.0 } else { 10.0 * (1.0 - (-(t - 10.0) / 8.0).exp()) }).collect();
    let exact = StepResponse::from_samples(&t, &clean, &y).unwrap();
    assert_eq!(exact.step(), 5.0, "a constant level is itself");
    let read = StepResponse::from_samples(&t, &noisy, &y).unwrap();
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    assert_eq!(read.step(), mean(&noisy[10..]) - mean(&noisy[..10]));
    assert!((read.step() - 5.0).abs() < 0.05 && read.len() == exact.len(), "{}", read.step());
    assert_eq!(read.y(), exact.y(), "y's baseline does not depend on u");
    // A second step of a third of the first is a sequence, not noise.
    let mut two = clean.clone();
    two[50..].iter_mut().for_each(|u| *u += 5.0 / 3.0);
    assert!(matches!(
        StepResponse::from_samples(&t, &two, &y),
        Err(TuneError::InvalidParameter { name: "step data input", .. })
    ));
}

#[test]
fn bump_data_read_from_columns_is_checked() {
    let t: Vec<f64> = (0..30).map(f64::from).collect();
    let u = vec![1.0; 30];
    assert!(matches!(
        StepResponse::from_samples(&t, &u, &u),
        Err(TuneError::InvalidParameter { name: "step data input", .. })
    ));
    let mut t2 = t.clone();
    t2[5] = 4.5;
    let u2: Vec<f64> = (0..30).map(|n| if n < 3 { 0.0 } else { 1.0 }).collect();
    assert!(matches!(
        StepResponse::from_samples(&t2, &u2, &u2),
        Err(TuneError::InvalidParameter { name: "step data time step", .. })
    ));
    assert!(matches!(StepResponse::from_samples(&t, &u2[..29], &u2), Err(TuneError::InvalidParameter { .. })));
    assert!(matches!(
        StepResponse::new(1.0, 0.0, vec![0.0; 20]),
        Err(TuneError::InvalidParameter { name: "step size", .. })
    ));
    assert!(matches!(StepResponse::new(1.0, 1.0, vec![0.0; 5]), Err(TuneError::InvalidParameter { .. })));
}

#[test]
fn autotune_gets_within_two_percent_in_ten_runs_and_reports_every_run() {
    let p = benchmark::batch().unwrap().into_iter().find(|p| p.name == "p2_t1").unwrap();
    let (mut lp, b) = p.setup().unwrap();
    let opt = find_optimum(
        &lp,
        &b,
        &OptimumSearch { grid: Grid::Points(20_000), refine: Some(NelderMeadOptions::default()) },
    )
    .unwrap();
    let bump_size = 0.1 * (lp.actuator().max() - lp.actuator().min());
    let r = autotune(&mut lp, &b, &AutotuneOptions::new(bump_size, 10)).unwrap();
    assert_eq!(r.experiments.len(), 10);
    assert!(r.best.ise <= 1.02 * opt.ise, "{} vs the optimum {}", r.best.ise, opt.ise);
    // Every experiment's ISE is the loop's ISE of its gains, and the best is the minimum.
    let mut traj = Trajectory::default();
    for e in &r.experiments {
        assert_eq!(lp.ise_or_inf(e.gains, &mut traj), e.ise);
    }
    assert_eq!(r.best.ise, r.experiments.iter().map(|e| e.ise).fold(f64::INFINITY, f64::min));
    assert!(r.rules.len() >= 4 && r.fits.len() == 3);
    // Bad options are errors.
    assert!(matches!(
        autotune(&mut lp, &b, &AutotuneOptions::new(0.0, 5)),
        Err(TuneError::InvalidParameter { name: "bump", .. })
    ));
    assert!(matches!(
        autotune(&mut lp, &b, &AutotuneOptions::new(1.0, 0)),
        Err(TuneError::InvalidParameter { name: "budget", .. })
    ));
    // A budget past the cap is refused at once (every run is recorded: it grew without bound).
    for budget in [pid_tune::MAX_BUDGET + 1, usize::MAX] {
        assert!(matches!(
            autotune(&mut lp, &b, &AutotuneOptions::new(1.0, budget)),
            Err(TuneError::TooLarge { max: pid_tune::MAX_BUDGET, .. })
        ));
        assert!(matches!(
            search_loop(&mut lp, &b, b.centre(), [0.1; 3], budget),
            Err(TuneError::TooLarge { max: pid_tune::MAX_BUDGET, .. })
        ));
    }
}

#[test]
fn measurement_noise_adds_white_noise_of_its_sigma_and_nothing_else() {
    let g = TransferFunction::fopdt(2.0, 5.0, 1.0).unwrap();
    let clean = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    // σ = 0: the plant itself, sample for sample.
    let (mut a, mut b) = (clean.clone(), MeasurementNoise::new(clean.clone(), 0.0, 3).unwrap());
    for _ in 0..200 {
        assert_eq!(a.output(), b.output());
        a.advance(1.0);
        b.advance(1.0);
    }
    // σ = 0.1: the differences from the clean output have mean 0 and standard deviation σ
    // (20 000 draws: within 3 % and 0.005), and are uncorrelated from one sample to the next.
    let (mut a, mut b) = (clean.clone(), MeasurementNoise::new(clean, 0.1, 3).unwrap());
    a.advance(0.5);
    b.advance(0.5);
    let d: Vec<f64> = (0..20_000)
        .map(|_| {
            let e = b.output() - a.output();
            a.advance(0.5);
            b.advance(0.5);
            e
        })
        .collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let sd = (d.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
    let lag1 = d.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n * sd * sd);
    assert!(mean.abs() < 0.005 && (sd / 0.1 - 1.0).abs() < 0.03 && lag1.abs() < 0.03, "{mean} {sd} {lag1}");
    assert_eq!(b.sigma(), 0.1);
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            MeasurementNoise::new(b.inner().clone(), bad, 0),
            Err(PlantError::InvalidParameter { name: "sigma", .. })
        ));
    }
}

#[test]
fn classical_rules_on_the_paper_plant() {
    let g = paper::plant().unwrap();
    let f = pid_tune::tuning::Fopdt::half_rule(&g).unwrap();
    assert_relative_eq!(f.tau, 7.5, max_relative = 1e-6);
    assert_relative_eq!(f.theta, 12.5, max_relative = 1e-6);
    let zn = pid_tune::tuning::Rule::ZieglerNichols.gains(&g).unwrap();
    assert_relative_eq!(zn.kp(), 1.2 * 7.5 / (0.3 * 12.5), max_relative = 1e-6);
    assert_relative_eq!(zn.ti(), 25.0, max_relative = 1e-6);
    let imc = pid_tune::tuning::Rule::Imc { lambda: Some(5.0) }.gains(&g).unwrap();
    assert_relative_eq!(imc.kp(), (15.0 + 12.5) / (0.3 * (10.0 + 12.5)), max_relative = 1e-6);
    assert_relative_eq!(imc.td(), 7.5 * 12.5 / 27.5, max_relative = 1e-6);
    let mut lp = paper::closed_loop().unwrap();
    let mut t = Trajectory::default();
    for rule in pid_tune::tuning::Rule::ALL {
        let ise = lp.simulate(rule.gains(&g).unwrap(), &mut t).unwrap();
        assert!(ise.is_finite() && ise > 0.0, "{}: {ise}", rule.name());
    }
}
