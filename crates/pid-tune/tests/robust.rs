//! Robust tuning: objectives against closed forms, specs refused and checked, the constrained
//! optimum against brute force, across thread counts and along its trade-off curve.

use pid_plant::*;
use pid_tune::*;

/// `e^{−s}/(10s + 1)` at `Δt = 0.1 s`, 400 samples, actuator ±10.
fn lag_loop() -> ClosedLoop {
    let g = TransferFunction::fopdt(1.0, 10.0, 1.0).unwrap();
    let p = DiscretePlant::new(&g, 0.1, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    ClosedLoop::new(
        p,
        Saturation::new(-10.0, 10.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        400,
    )
    .unwrap()
}

fn small_box() -> GainBox {
    GainBox::new([0.0; 3], [12.0, 20.0, 2.0]).unwrap()
}

#[test]
fn the_load_objective_integrates_to_the_integral_actions_closed_form() {
    // At rest with the setpoint at 0 and a load ℓ, the integral must end at −ℓ: Σ e Δt = −ℓ τI/Kp.
    // A sluggish controller never overshoots, so the IAE is that integral's magnitude.
    let g = TransferFunction::fopdt(2.0, 5.0, 1.0).unwrap();
    let p = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let lp = ClosedLoop::new(
        p,
        Saturation::new(-100.0, 100.0).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        4000,
    )
    .unwrap();
    let (kp, ti, load) = (0.4, 6.0, 1.5);
    let v = Objective::Load { size: load }.evaluator(&lp).unwrap().value(Gains::new(kp, ti, 0.0).unwrap());
    assert!((v - load * ti / kp).abs() < 1e-9 * v, "{v} vs {}", load * ti / kp);
    // Both = setpoint IAE + load IAE.
    let gains = Gains::new(1.0, 5.0, 0.5).unwrap();
    let both = Objective::Both { load }.evaluator(&lp).unwrap().value(gains);
    let iae = Objective::Iae.evaluator(&lp).unwrap().value(gains);
    let ld = Objective::Load { size: load }.evaluator(&lp).unwrap().value(gains);
    assert_eq!(both, iae + ld);
    // ISE is Σ e² Δt.
    let mut traj = Trajectory::default();
    let ise = lp.clone().simulate(gains, &mut traj).unwrap();
    assert_eq!(Objective::Ise.evaluator(&lp).unwrap().value(gains), ise * 0.5);
}

#[test]
fn bad_objectives_and_specs_are_refused_with_their_variant() {
    let lp = lag_loop();
    for size in [0.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            Objective::Load { size }.evaluator(&lp),
            Err(TuneError::InvalidParameter { name: "load", .. })
        ));
    }
    assert!(matches!(Spec::none().with_ms(f64::NAN), Err(TuneError::InvalidParameter { name: "ms", .. })));
    assert!(matches!(Spec::none().with_mt(0.5), Err(TuneError::InvalidParameter { name: "mt", .. })));
    assert!(matches!(Spec::none().with_gm(1.0), Err(TuneError::InvalidParameter { name: "gm", .. })));
    assert!(matches!(Spec::none().with_pm(120.0), Err(TuneError::InvalidParameter { name: "pm", .. })));
    assert!(matches!(Spec::none().with_mks(-1.0), Err(TuneError::InvalidParameter { name: "mks", .. })));
    assert!(serde_json::from_str::<Spec>(r#"{"ms":1.6,"mt":null,"gm":0.5,"pm":null,"mks":null}"#).is_err());
    assert!(serde_json::from_str::<Objective>(r#"{"kind":"load","size":0.0}"#).is_ok()); // checked on use
    assert_eq!(Spec::preset("balanced"), Some(Spec::balanced()));
    assert_eq!(Spec::preset("fancy"), None);
    // A spec no point of the box meets: an error with the least violation, not an answer.
    let hot = GainBox::new([10.0, 0.5, 0.0], [12.0, 1.0, 0.1]).unwrap();
    let mut search = ConstrainedSearch::new(Objective::Iae, Spec::robust());
    search.grid = Grid::Points(64);
    match find_constrained_optimum(&lp, &hot, &search) {
        Err(TuneError::SpecInfeasible { points, least_violation, .. }) => {
            assert_eq!(points, 64);
            assert!(least_violation > 0.0);
        }
        other => panic!("{other:?}"),
    }
    // A plant without a linear model has no margins.
    let hidden = ClosedLoop::new(
        batch::OneByOne(lp.plant().clone()),
        lp.actuator(),
        lp.options(),
        lp.setpoint().clone(),
        lp.horizon(),
    )
    .unwrap();
    assert!(matches!(
        find_constrained_optimum(&hidden, &small_box(), &search),
        Err(TuneError::Plant(PlantError::NotLinear))
    ));
}

#[test]
fn an_unstable_loop_never_meets_a_spec() {
    let lp = lag_loop();
    let m = lp.margins(Gains::new(40.0, 1.0, 0.0).unwrap()).unwrap();
    assert!(!m.stable);
    assert!(!Spec::none().satisfied_by(&m));
    assert_eq!(Spec::balanced().check(&m, 0.0), (f64::INFINITY, vec!["stability"]));
}

#[test]
fn a_spec_is_met_on_its_bounds_and_never_by_a_nan() {
    let lp = lag_loop();
    let m = lp.margins(Gains::new(1.0, 2.0, 0.0).unwrap()).unwrap();
    assert!(m.stable);
    // Met with equality, missed by one ulp, on each bound (a margin that is absent meets its floor).
    let up = |v: f64| f64::from_bits(v.to_bits() + 1);
    assert!(Spec::none().with_ms(m.ms).unwrap().satisfied_by(&m));
    assert!(!Spec::none().with_ms(m.ms.next_down()).unwrap().satisfied_by(&m));
    assert!(Spec::none().with_mt(m.mt).unwrap().satisfied_by(&m));
    assert!(!Spec::none().with_mt(m.mt.next_down()).unwrap().satisfied_by(&m));
    if let Some(pm) = m.pm {
        assert!(Spec::none().with_pm(pm).unwrap().satisfied_by(&m));
        assert!(!Spec::none().with_pm(up(pm)).unwrap().satisfied_by(&m));
    }
    let no_gm = pid_plant::Margins { gm: None, ..m };
    assert!(Spec::none().with_gm(10.0).unwrap().satisfied_by(&no_gm));
    // A peak that could not be computed meets no bound on it.
    let nan = pid_plant::Margins { ms: f64::NAN, ..m };
    assert!(!Spec::balanced().satisfied_by(&nan));
    assert!(Spec::none().with_mt(2.0).unwrap().satisfied_by(&nan));
}

#[test]
fn the_constrained_optimum_meets_its_spec_and_no_feasible_grid_point_beats_it() {
    let lp = lag_loop();
    let b = small_box();
    for (objective, spec) in [
        (Objective::Load { size: 1.0 }, Spec::balanced()),
        (Objective::Ise, Spec::robust().with_gm(2.5).unwrap()),
        (Objective::Both { load: 1.0 }, Spec::aggressive().with_pm(50.0).unwrap()),
    ] {
        let mut search = ConstrainedSearch::new(objective, spec);
        search.grid = Grid::Points(1000);
        let opt = find_constrained_optimum(&lp, &b, &search).unwrap();
        assert!(spec.satisfied_by(&opt.margins), "{objective:?}: {:?}", opt.margins);
        assert!(opt.value <= opt.grid_value);
        assert_eq!(opt.margins, lp.margins(opt.gains).unwrap());
        // Brute force over the same grid, each point's margins computed.
        let step = Grid::Points(1000).steps(&b).unwrap();
        let mut ev = objective.evaluator(&lp).unwrap();
        let mut best = f64::INFINITY;
        for i in 0..10 {
            for j in 0..10 {
                for k in 0..10 {
                    let Ok(g) = b.gains([i as f64 * step[0], j as f64 * step[1], k as f64 * step[2]]) else { continue };
                    let v = ev.value(g);
                    if v < best && spec.satisfied_by(&lp.margins(g).unwrap()) {
                        best = v;
                    }
                }
            }
        }
        assert_eq!(opt.grid_value, best, "{objective:?}");
        // The spec has a price: the same search without it does at least as well, and where it
        // does strictly better the bound is active.
        let free = find_constrained_optimum(&lp, &b, &ConstrainedSearch { spec: Spec::none(), ..search }).unwrap();
        assert!(free.value <= opt.value, "{objective:?}: {} > {}", free.value, opt.value);
        if free.value < opt.value * (1.0 - 1e-6) && free.margins.ms > spec.ms().unwrap_or(f64::INFINITY) {
            assert!(opt.active.contains(&"ms"), "{objective:?}: {:?} {:?}", opt.active, opt.margins);
        }
    }
}

#[test]
fn seeds_never_make_the_answer_worse_and_find_what_a_coarse_grid_misses() {
    let lp = lag_loop();
    let model = TransferFunction::fopdt(1.0, 10.0, 1.0).unwrap();
    for (objective, points) in [(Objective::Both { load: 1.0 }, 64), (Objective::Ise, 1000), (Objective::Iae, 8)] {
        let spec = Spec::robust();
        let search = ConstrainedSearch { grid: Grid::Points(points), ..ConstrainedSearch::new(objective, spec) };
        let simc = simc_for_ms(&lp, &model, 1.4).unwrap();
        let plain = find_constrained_optimum(&lp, &small_box(), &search).unwrap();
        let seeded = find_constrained_optimum_from(&lp, &small_box(), &search, &[simc.gains]).unwrap();
        assert!(seeded.value <= plain.value, "{objective:?}: {} > {}", seeded.value, plain.value);
        let mut ev = objective.evaluator(&lp).unwrap();
        if small_box().contains(simc.gains.to_array()) {
            assert!(seeded.value <= ev.value(simc.gains), "{objective:?}");
        }
        assert!(seeded.margins.stable && seeded.margins.ms <= 1.4, "{objective:?}: {:?}", seeded.margins);
    }
}

#[test]
fn the_constrained_optimum_is_the_same_bits_on_one_thread_and_on_two() {
    let lp = lag_loop();
    // Both runs one by one; setpoint ISE in SIMD lanes.
    for objective in [Objective::Both { load: 1.0 }, Objective::Ise] {
        let mut search = ConstrainedSearch::new(objective, Spec::balanced());
        search.grid = Grid::Points(2000);
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| find_constrained_optimum(&lp, &small_box(), &search).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.gains, b.gains, "{objective:?}");
        assert_eq!(a.value.to_bits(), b.value.to_bits(), "{objective:?}");
        assert_eq!(a.margin_evaluations, b.margin_evaluations, "{objective:?}");
    }
}

#[test]
fn the_tradeoff_curve_never_rises_as_the_bound_loosens() {
    let lp = lag_loop();
    let mut search = ConstrainedSearch::new(Objective::Load { size: 1.0 }, Spec::none());
    search.grid = Grid::Points(1000);
    let curve = tradeoff(&lp, &small_box(), &search, &[1.2, 1.4, 1.6, 2.0, 2.4]).unwrap();
    let values: Vec<f64> = curve.iter().map(|p| p.optimum.as_ref().unwrap().value).collect();
    for w in values.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-9), "{values:?}");
    }
    for p in &curve {
        assert!(p.optimum.as_ref().unwrap().margins.ms <= p.ms_bound);
    }
    assert!(values[0] > values[4], "a tighter bound costs something here: {values:?}");
}

#[test]
fn ms_tuned_simc_meets_its_ms_within_a_hundredth_on_the_batch() {
    for p in pid_tune::benchmark::batch().unwrap().iter().step_by(3) {
        let (lp, _) = p.setup().unwrap();
        let model = if p.plant.dead_time() > 0.0 {
            p.plant.clone()
        } else {
            p.plant.clone().with_dead_time(lp.dt() / 2.0).unwrap()
        };
        for ms in [1.4, 1.6, 2.0] {
            let s = match pid_tune::simc_for_ms(&lp, &model, ms) {
                Ok(s) => s,
                // Outside SIMC's models (the batch has a few): the rule's own error.
                Err(TuneError::NotReducible { .. }) => continue,
                Err(e) => panic!("{}: {e}", p.name),
            };
            assert!(s.margins.stable && s.margins.ms <= ms, "{}: {:?}", p.name, s.margins);
            // Either the bound is met within 0.01, or τc is at its fastest and the loop below it.
            assert!(ms - s.margins.ms < 0.01 || s.tau_c < 1e-2 * model.dead_time().max(1e-9), "{}: {:?}", p.name, s);
            // The independent check: the margins recomputed on a finer grid.
            let fine = lp.frequency_response(8001).unwrap().margins(s.gains, &lp.options());
            assert!((fine.ms - s.margins.ms).abs() < 1e-3, "{}: {} vs {}", p.name, fine.ms, s.margins.ms);
        }
    }
}

#[test]
fn an_objective_that_diverges_everywhere_is_no_stable_gains_not_a_spec() {
    // A load step of 1e14 drives every loop past the divergence bound: no run has a finite
    // objective, and the error says so instead of blaming the spec.
    let lp = lag_loop();
    let search = ConstrainedSearch {
        grid: Grid::Points(512),
        ..ConstrainedSearch::new(Objective::Load { size: 1e14 }, Spec::balanced())
    };
    assert!(matches!(find_constrained_optimum(&lp, &small_box(), &search), Err(TuneError::NoStableGains { .. })));
}

#[test]
fn a_spec_prints_its_bounds_short_whatever_their_size() {
    let spec = Spec::none().with_ms(1e300).unwrap().with_pm(45.0).unwrap();
    assert_eq!(spec.to_string(), "Ms <= 1.0000e300, PM >= 45 deg");
    assert_eq!(Spec::balanced().to_string(), "Ms <= 1.6");
    assert_eq!(Spec::none().to_string(), "stable");
}
