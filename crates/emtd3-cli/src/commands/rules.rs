//! `emtd3 rules`: every classical rule's gains, objective and margins, with SIMC tuned to the
//! spec's Ms.

use crate::prelude::*;

/// `emtd3 rules`.
pub(crate) fn rules(a: LoopArgs, r: robust::RobustArgs) -> Result<(), Failure> {
    unused(&[(a.gain_box.is_some(), "--box")], "rules prints each rule's own gains; a box is for optimum and tune")?;
    let p = plant(&a)?;
    let mut lp = closed_loop(&a, &p)?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut rows = robust::RuleRows::new(&r, &a, &p, &lp)?;
    let mut rules = Vec::new();
    let mut named = Vec::new();
    for rule in Rule::ALL {
        let g = rule_model(&p, rule).and_then(|m| rule.gains(&m));
        match g {
            Ok(g) => {
                rules.push(rows.row(rule.name(), g, &mut lp, &mut traj));
                named.push((rule.name(), g));
            }
            Err(e) => rules.push(json!({"name": rule.name(), "error": e.to_string()})),
        }
    }
    // SIMC with τc for the spec's Ms, beside its default τc = θ.
    if let Some(ms) = rows.spec.ms() {
        match rule_model(&p, Rule::Simc { tau_c: None }).and_then(|m| pid_tune::simc_for_ms(&lp, &m, ms)) {
            Ok(s) => {
                let mut row = rows.row("simc_ms", s.gains, &mut lp, &mut traj);
                row["tau_c"] = json!(s.tau_c);
                rules.push(row);
                named.push(("simc_ms", s.gains));
            }
            Err(e) => rules.push(json!({"name": "simc_ms", "error": e.to_string()})),
        }
    }
    let model = match (&p.fits, Sopdt::half_rule(&p.tf), Fopdt::half_rule(&p.tf)) {
        (Some(fits), _, _) => model_json(&fits[0].model),
        (None, Ok(s), Ok(f)) => json!({"fopdt": {"gain": f.gain, "tau": f.tau, "theta": f.theta},
                                       "sopdt": {"gain": s.gain, "tau1": s.tau1, "tau2": s.tau2, "theta": s.theta}}),
        (None, _, _) => match Reduction::of(&p.tf) {
            Ok(r) => json!({"reduction": r}),
            Err(e) => json!({"error": e.to_string()}),
        },
    };
    let v = json!({"model": model, "rules": rules, "objective": rows.objective.name(), "spec": rows.spec,
                   "dt": lp.dt(), "samples": lp.horizon()});
    print(a.json, v, || {
        out!("{}", loop_line(&lp));
        out!("model  {}", describe(&model));
        out!("objective {}; spec {}", rows.objective, rows.spec);
        print_rules(&rules);
    });
    plot(&a, &mut lp, &named)
}

/// The model `rule` reads: with a bump test, the fit `model_for_rule` picks for it; else the
/// plant, with at least half an interval of delay (Skogestad's rule for digital control: a
/// sampled loop has it, and a delay-free plant gets it so that every rule applies).
pub(crate) fn rule_model(p: &Plant, rule: Rule) -> Result<TransferFunction, TuneError> {
    match &p.fits {
        Some(fits) => model_for_rule(fits, rule, p.dt),
        None if p.tf.dead_time() < p.dt / 2.0 => Ok(p.tf.clone().with_dead_time(p.dt / 2.0)?),
        None => Ok(p.tf.clone()),
    }
}

/// The rules' table: name, gains, the objective (or ISE, Σ e²) and the margins, or the reason a
/// rule does not apply; a rule that misses the spec is marked.
pub(crate) fn print_rules(rules: &[serde_json::Value]) {
    let column = rules.iter().find_map(|r| r["objective"]["kind"].as_str()).unwrap_or("ISE");
    out!("{:<16} {:>9} {:>9} {:>9} {:>12}  margins", "rule", "Kp", "τI (s)", "τD (s)", column);
    for r in rules {
        let name = r["name"].as_str().unwrap_or("");
        match r.get("error") {
            Some(e) => out!("{name:<16} {}", e.as_str().unwrap_or("")),
            None => {
                let v = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
                let value = r["objective"]["value"].as_f64().unwrap_or(v("ise"));
                let margins = robust::margins_line(&r["margins"], 2);
                let miss = if r["meets_spec"] == false { "  ✗ misses the spec" } else { "" };
                out!("{name:<16} {:>9.4} {:>9.4} {:>9.4} {:>12.6}  {margins}{miss}", v("kp"), v("ti"), v("td"), value);
            }
        }
    }
}
