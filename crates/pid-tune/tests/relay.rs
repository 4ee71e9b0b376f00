//! Relay-feedback tests against the exact frequency response: the whole benchmark batch,
//! hysteresis, an asymmetric relay, measurement noise, and autotune started from a relay test.

use pid_plant::{DelayRounding, DiscretePlant, Discretisation, Plant, Saturation, TransferFunction};
use pid_tune::{
    AutotuneOptions, Experiments, TuneError, autotune,
    benchmark::batch,
    relay::{RelayOptions, UltimatePoint, relay_test},
};

fn discrete(g: &TransferFunction, dt: f64) -> DiscretePlant {
    DiscretePlant::new(g, dt, Discretisation::Zoh, DelayRounding::Exact).unwrap()
}

#[test]
fn the_refined_ultimate_point_is_within_target_on_every_batch_plant_with_a_crossover() {
    let (mut worst, mut worst_df, mut tested) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64), 0);
    for p in batch().unwrap() {
        let exact = match UltimatePoint::of(&p.plant) {
            Ok(u) => u,
            Err(TuneError::NoPhaseCrossover { .. }) => continue,
            Err(e) => panic!("{}: {e}", p.name),
        };
        let (mut lp, _) = p.setup().unwrap();
        let t = lp.relay_test(&RelayOptions::for_loop(&lp)).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        let err = |a: &UltimatePoint| (a.ku() / exact.ku() - 1.0, a.tu() / exact.tu() - 1.0);
        let (r, d) = (err(&t.refined), err(&t.describing_function));
        println!("{:10} describing function {:+.3} {:+.3}, refined {:+.4} {:+.4}", p.name, d.0, d.1, r.0, r.1);
        assert!(r.0.abs() <= 0.10 && r.1.abs() <= 0.05, "{}: refined Ku, Tu off by {r:?}", p.name);
        worst = (worst.0.max(r.0.abs()), worst.1.max(r.1.abs()));
        worst_df = (worst_df.0.max(d.0.abs()), worst_df.1.max(d.1.abs()));
        tested += 1;
    }
    println!("worst: refined {worst:?}, describing function {worst_df:?}");
    // Every plant of the batch has a phase crossover (each has a delay or three lags).
    assert_eq!(tested, 23);
    // The refinement is the point: the plain describing function is far off somewhere.
    assert!(worst_df.0 > 3.0 * worst.0 && worst_df.1 > 3.0 * worst.1);
}

#[test]
fn hysteresis_moves_the_oscillation_but_not_the_refined_estimate() {
    // e^{−s}/(3s + 1): with hysteresis the loop oscillates where arg G = −π + arcsin(ε/a), a
    // longer period than Tu.
    let g = TransferFunction::fopdt(1.0, 3.0, 1.0).unwrap();
    let exact = UltimatePoint::of(&g).unwrap();
    let sat = Saturation::new(-1.0, 1.0).unwrap();
    let plain = relay_test(&mut discrete(&g, 0.05), sat, &RelayOptions::new(0.5, 0.0)).unwrap();
    let o = RelayOptions { hysteresis: 0.05, ..RelayOptions::new(0.5, 0.0) };
    let t = relay_test(&mut discrete(&g, 0.05), sat, &o).unwrap();
    assert!(t.period > plain.period * 1.05, "{} vs {}", t.period, plain.period);
    let a = t.output_amplitude;
    let predicted_shift = (o.hysteresis / a).asin();
    assert!(predicted_shift > 0.1, "the hysteresis matters here: {predicted_shift}");
    assert!((t.refined.tu() / exact.tu() - 1.0).abs() < 0.01, "{} vs {}", t.refined.tu(), exact.tu());
    assert!((t.refined.ku() / exact.ku() - 1.0).abs() < 0.02, "{} vs {}", t.refined.ku(), exact.ku());
}

#[test]
fn an_asymmetric_relay_around_a_setpoint_and_an_integrating_plant() {
    // The paper's plant, 0.3 e^{−10s}/(5s + 1)², relayed around y = 7.5 (input 25) between 10 and
    // 70: the duty is far from ½, the refined point still exact.
    let g = pid_plant::paper::plant().unwrap();
    let exact = UltimatePoint::of(&g).unwrap();
    let mut lp = pid_plant::paper::closed_loop().unwrap();
    let o = RelayOptions::for_loop(&lp);
    let t = lp.relay_test(&o).unwrap();
    assert!((t.duty - 0.5).abs() > 0.1, "duty {}", t.duty);
    assert!((t.refined.tu() / exact.tu() - 1.0).abs() < 0.01 && (t.refined.ku() / exact.ku() - 1.0).abs() < 0.02);
    assert!((t.refined.kappa() / exact.kappa() - 1.0).abs() < 0.05, "{} {}", t.refined.kappa(), exact.kappa());
    // 0.2 e^{−3s}/(s(5s + 1)) around y = 1: the integrating fit, κ = 0.
    let g = TransferFunction::new(&[0.2], &[5.0, 1.0, 0.0]).unwrap().with_dead_time(3.0).unwrap();
    let t =
        relay_test(&mut discrete(&g, 0.25), Saturation::new(-1.0, 1.0).unwrap(), &RelayOptions::new(0.3, 1.0)).unwrap();
    let exact = UltimatePoint::of(&g).unwrap();
    assert_eq!(t.fits[0].model.name(), "integrating");
    assert_eq!(t.refined.kappa(), 0.0);
    assert!((t.refined.tu() / exact.tu() - 1.0).abs() < 0.01 && (t.refined.ku() / exact.ku() - 1.0).abs() < 0.02);
}

/// A plant whose measurement carries seeded uniform noise of ± `level`.
struct Noisy {
    inner: DiscretePlant,
    level: f64,
    state: u64,
    noise: f64,
}

impl Plant for Noisy {
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn output(&self) -> f64 {
        self.inner.output() + self.noise
    }
    fn advance(&mut self, w: f64) {
        self.inner.advance(w);
        // xorshift64: a fixed, dependency-free noise sequence.
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        self.noise = self.level * (2.0 * (self.state >> 11) as f64 / (1u64 << 53) as f64 - 1.0);
    }
}

#[test]
fn with_noise_and_hysteresis_above_it_the_refined_point_stays_close() {
    // 1/(s + 1)⁴ (Ku = 4, Tu = 2π), output amplitude ≈ 0.3 for d = 1; noise ± 0.01.
    let g = TransferFunction::new(&[1.0], &[1.0, 4.0, 6.0, 4.0, 1.0]).unwrap();
    let mut plant = Noisy { inner: discrete(&g, 0.05), level: 0.01, state: 0x9E37_79B9_7F4A_7C15, noise: 0.0 };
    let o = RelayOptions { hysteresis: 0.03, ..RelayOptions::new(1.0, 0.0) };
    let t = relay_test(&mut plant, Saturation::new(-2.0, 2.0).unwrap(), &o).unwrap();
    assert!((t.refined.ku() / 4.0 - 1.0).abs() < 0.10, "{}", t.refined.ku());
    assert!((t.refined.tu() / std::f64::consts::TAU - 1.0).abs() < 0.05, "{}", t.refined.tu());
}

#[test]
fn autotune_from_a_relay_test_gets_within_two_percent_in_ten_runs() {
    // e^{−s}/(1 + 3s)² of the batch: autotune's budget counts only the closed-loop runs.
    let p = batch().unwrap().into_iter().find(|p| p.name == "p2_t3").unwrap();
    let (mut lp, b) = p.setup().unwrap();
    let opt = p.optimum().unwrap();
    let options = AutotuneOptions::relay(RelayOptions::for_loop(&lp), 10);
    let r = autotune(&mut lp, &b, &options).unwrap();
    assert_eq!(r.experiments.len(), 10);
    assert!(r.rules.iter().any(|(name, _, _)| name == "tyreus_luyben"));
    assert!(r.best.ise / opt.ise < 1.02, "{}", r.best.ise / opt.ise);
}
