//! `emtd3 identify`: models fitted to a bump test (recorded, or run on the plant), or a relay
//! test's ultimate point and the rules it feeds.

use crate::prelude::*;

/// `emtd3 identify` from a bump test (`--relay`: [`identify_relay`]).
pub(crate) fn identify_bump(a: LoopArgs) -> Result<(), Failure> {
    let Some(path) = a.step_data.clone() else {
        return fail(
            "--step-data",
            "(missing)",
            "identify needs a recorded bump test (--step-data FILE.csv, columns t,u,y) or a relay test on \
             a plant (--tf NUM/DEN --relay)",
        );
    };
    unused(
        &[
            (a.gain_box.is_some(), "--box"),
            (a.plot.is_some(), "--plot"),
            (a.setpoint.is_some(), "--setpoint"),
            (a.samples.is_some(), "--samples"),
            (a.dt.is_some(), "--dt"),
            (a.u_min.is_some(), "--u-min"),
            (a.u_max.is_some(), "--u-max"),
            (a.delay.is_some(), "--delay"),
            (a.tf.is_some(), "--tf"),
            (a.num.is_some(), "--num"),
            (a.den.is_some(), "--den"),
        ],
        "identify --step-data fits models to the record alone; this flag is for the loop commands",
    )?;
    let fits = identify(&read_step_data(&path)?).or_else(|e| fail("--step-data", path.display(), e))?;
    let list = fits_json(&fits);
    print(a.json, json!({"fits": list, "best": fits[0].model.name()}), || print_fits(&fits));
    Ok(())
}

/// Whether a fit explains enough of the response to be a model at all
/// ([`pid_tune::identify::MIN_R_SQUARED`]); the others are listed, flagged, for comparison.
pub(crate) fn is_model(f: &Fit) -> bool {
    f.r_squared >= pid_tune::identify::MIN_R_SQUARED
}

pub(crate) fn fits_json(fits: &[Fit]) -> Vec<serde_json::Value> {
    fits.iter()
        .map(|f| {
            json!({"model": f.model.name(), "params": model_json(&f.model), "rmse": f.rmse, "r_squared": f.r_squared,
                   "is_model": is_model(f)})
        })
        .collect()
}

pub(crate) fn print_fits(fits: &[Fit]) {
    for f in fits {
        let flag =
            if is_model(f) { "" } else { "  ✗ not a model (R² below 0.5: explains less than half the response)" };
        out!(
            "{:<12} rmse {:>10.6}  R² {:>8.5}  {}{flag}",
            f.model.name(),
            f.rmse,
            f.r_squared,
            describe(&model_json(&f.model))
        );
    }
}

/// The relay test's options for the loop, with the user's overrides.
pub(crate) fn relay_options(lp: &ClosedLoop, r: &RelayArgs) -> RelayOptions {
    let mut o = RelayOptions::for_loop(lp);
    o.amplitude = r.relay_amplitude.unwrap_or(o.amplitude);
    o.bias = r.relay_bias.unwrap_or(o.bias);
    o.hysteresis = r.hysteresis.unwrap_or(o.hysteresis);
    o.cycles = r.cycles.unwrap_or(o.cycles);
    o.max_samples = r.relay_max_samples.unwrap_or(o.max_samples);
    // Levels the actuator clamps: the test runs, with another amplitude than the one asked for.
    let (low, high) = (o.bias - o.amplitude, o.bias + o.amplitude);
    let (u_min, u_max) = (lp.actuator().min(), lp.actuator().max());
    if (r.relay_amplitude.is_some() || r.relay_bias.is_some()) && (low < u_min || high > u_max) {
        eprintln!(
            "warning: the relay's levels {} / {} (--relay-bias ± --relay-amplitude) pass the actuator's range [{}, {}] \
             (--u-min/--u-max) and are clamped to it: the test runs at levels {} / {}",
            num(low),
            num(high),
            num(u_min),
            num(u_max),
            num(low.clamp(u_min, u_max)),
            num(high.clamp(u_min, u_max))
        );
    }
    o
}

/// A relay test's error, on the flag to change.
pub(crate) fn relay_failure<T>(o: &RelayOptions, e: TuneError) -> Result<T, Failure> {
    match &e {
        TuneError::InvalidParameter { name: "relay amplitude", .. } => fail("--relay-amplitude", o.amplitude, e),
        TuneError::InvalidParameter { name: "relay bias", .. } => {
            fail("--relay-bias", o.bias, format!("{e} (the levels are --relay-bias ± --relay-amplitude)"))
        }
        TuneError::InvalidParameter { name: "relay hysteresis", .. } => fail("--hysteresis", o.hysteresis, e),
        TuneError::InvalidParameter { name: "relay cycles", .. } => fail("--cycles", o.cycles, e),
        TuneError::TooLarge { what: "relay max_samples", .. }
        | TuneError::InvalidParameter { name: "relay max_samples", .. } => {
            fail("--relay-max-samples", o.max_samples, format!("{e} (with --cycles {})", o.cycles))
        }
        TuneError::NoLimitCycle { reason, .. } if reason.contains("did not settle") => fail(
            "--relay-max-samples",
            o.max_samples,
            format!("{e} (--relay-max-samples, or --hysteresis for a noisy measurement)"),
        ),
        TuneError::NoLimitCycle { .. } => fail(
            "--relay",
            format!("(levels {} and {}, around y = {})", o.bias - o.amplitude, o.bias + o.amplitude, o.setpoint),
            format!("{e} (--relay-amplitude, --relay-bias, --hysteresis, --setpoint, --relay-max-samples)"),
        ),
        _ => fail("--relay / --start relay", "", e),
    }
}

pub(crate) fn point_json(p: &UltimatePoint) -> serde_json::Value {
    json!({"ku": p.ku(), "tu": p.tu(), "kappa": p.kappa()})
}

pub(crate) fn identify_relay(a: &LoopArgs, r: &RelayArgs) -> Result<(), Failure> {
    if let Some(path) = &a.step_data {
        return fail(
            "--relay",
            path.display(),
            "a relay test drives a plant: give --tf (or --num/--den), not --step-data",
        );
    }
    unused(
        &[(a.gain_box.is_some(), "--box")],
        "identify --relay prints each rule's own gains; a box is for optimum and tune",
    )?;
    unused(
        &[(a.plot.is_some(), "--plot")],
        "identify --relay plots nothing; --plot is for evaluate, step, optimum, rules and tune",
    )?;
    let p = plant(a)?;
    let mut lp = closed_loop(a, &p)?;
    let o = relay_options(&lp, r);
    let actuator = lp.actuator();
    let test = relay_test(&mut lp.plant().clone(), actuator, &o).or_else(|e| relay_failure(&o, e))?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut rules = Vec::new();
    for rule in UltimateRule::ALL {
        // The rule's own gains, as `rules` prints them (not projected onto a box).
        match rule.gains(&test.refined) {
            Ok(g) => {
                let ise = lp.ise_or_inf(g, &mut traj) * lp.dt();
                let m = robust::margins_of(&lp, g);
                rules.push(json!({"name": rule.name(), "kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise,
                                  "margins": robust::margins_json(m.as_ref())}));
            }
            Err(e) => rules.push(json!({"name": rule.name(), "error": e.to_string()})),
        }
    }
    let relay = json!({
        "ku": test.refined.ku(), "tu": test.refined.tu(), "kappa": test.refined.kappa(),
        "amplitude": test.amplitude, "levels": [test.levels.0, test.levels.1], "bias": o.bias,
        "hysteresis": o.hysteresis, "cycles": o.cycles,
        "setpoint": o.setpoint, "period": test.period, "output_amplitude": test.output_amplitude,
        "duty": test.duty, "samples": test.u.len(),
        "describing_function": point_json(&test.describing_function), "refined": point_json(&test.refined),
    });
    let exact = UltimatePoint::of(&p.tf).ok().map(|u| point_json(&u));
    let v = json!({"relay": relay, "exact": exact, "fits": fits_json(&test.fits), "best": test.fits[0].model.name(),
                   "rules": rules, "dt": lp.dt(), "samples": lp.horizon()});
    print(a.json, v, || {
        out!("{}", loop_line(&lp));
        out!(
            "relay     levels {:.4} / {:.4} around y = {}, hysteresis {}: {} steady cycles after {} samples",
            test.levels.0,
            test.levels.1,
            o.setpoint,
            o.hysteresis,
            o.cycles,
            test.u.len()
        );
        out!("period    {:.4} s, output amplitude {:.6}, duty {:.3}", test.period, test.output_amplitude, test.duty);
        let df = &test.describing_function;
        out!("{:<38} Ku {:.5}  Tu {:.5} s", "describing function", df.ku(), df.tu());
        let refined = match test.refined_fit {
            Some(k) => format!("refined ({} fitted to the record)", test.fits[k].model.name()),
            None => "refined (no fit has a crossover)".to_string(),
        };
        out!("{refined:<38} Ku {:.5}  Tu {:.5} s", test.refined.ku(), test.refined.tu());
        if let Ok(u) = UltimatePoint::of(&p.tf) {
            out!("{:<38} Ku {:.5}  Tu {:.5} s", "exact (the plant's frequency response)", u.ku(), u.tu());
        }
        print_fits(&test.fits);
        print_rules(&rules);
    });
    Ok(())
}

/// A model's JSON as a line for people: `fopdt: gain 0.3000, tau 7.5000, theta 12.5000; …`.
pub(crate) fn describe(model: &serde_json::Value) -> String {
    let Some(map) = model.as_object() else { return model.to_string() };
    let field = |v: &serde_json::Value| match v {
        serde_json::Value::Object(o) => o
            .iter()
            .filter(|(k, _)| k.as_str() != "type")
            .map(|(k, v)| v.as_f64().map_or(format!("{k} {v}"), |x| format!("{k} {x:.4}")))
            .collect::<Vec<_>>()
            .join(", "),
        other => other.to_string(),
    };
    if map.contains_key("type") {
        return format!("{}: {}", map["type"].as_str().unwrap_or(""), field(model));
    }
    map.iter().map(|(k, v)| format!("{k}: {}", field(v))).collect::<Vec<_>>().join("; ")
}

pub(crate) fn model_json(m: &Model) -> serde_json::Value {
    match m {
        Model::Fopdt(f) => json!({"type": "fopdt", "gain": f.gain, "tau": f.tau, "theta": f.theta}),
        Model::Sopdt(s) => json!({"type": "sopdt", "gain": s.gain, "tau1": s.tau1, "tau2": s.tau2, "theta": s.theta}),
        Model::Integrating(i) => json!({"type": "integrating", "gain": i.gain, "tau": i.tau, "theta": i.theta}),
    }
}
