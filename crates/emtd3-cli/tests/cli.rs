//! The `emtd3` binary, run as a user runs it: every command, the JSON schemas, bad arguments.

use std::process::{Command, Output};

fn emtd3(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_emtd3")).args(args).output().expect("the binary runs")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = emtd3(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// The paper's loop on the command line (Δt = 1 s, 200 samples, as the paper samples it; its
/// controller, derivative on the error and unfiltered).
const PAPER: [&str; 18] = [
    "--derivative",
    "error",
    "--filter",
    "0",
    "--tf",
    "0.3/(25s^2+10s+1)",
    "--delay",
    "10",
    "--setpoint",
    "7.5",
    "--u-min",
    "-20",
    "--u-max",
    "100",
    "--dt",
    "1",
    "--samples",
    "200",
];

fn with<'a>(cmd: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![cmd];
    v.extend_from_slice(&PAPER);
    v.extend_from_slice(extra);
    v
}

#[test]
fn evaluate_reports_the_libraries_numbers_with_the_documented_keys() {
    let v = json(&with("evaluate", &["--kp", "2.8052", "--ti", "12.683", "--td", "5.3143", "--json"]));
    for key in ["kp", "ti", "td", "ise", "iae", "itae", "overshoot", "settling_time"] {
        assert!(v.get(key).is_some(), "evaluate lacks {key}");
    }
    // The paper's optimum (Δt = 1: the integral in seconds is the paper's plain sum).
    assert!((v["ise"].as_f64().unwrap() - 797.49).abs() < 0.01, "{v}");
}

#[test]
fn optimum_rules_and_step_print_their_schemas() {
    let paper_problem = ["--objective", "ise", "--robustness", "none"];
    let v = json(&with(
        "optimum",
        &[&["--box", "15,15,10", "--grid-points", "2000", "--json"][..], &paper_problem].concat(),
    ));
    for key in ["kp", "ti", "td", "ise", "evaluations", "seconds"] {
        assert!(v.get(key).is_some(), "optimum lacks {key}");
    }
    assert!(v["ise"].as_f64().unwrap() < 800.0, "{v}");
    let v = json(&with("rules", &["--json"]));
    assert!(v["model"]["fopdt"]["theta"].as_f64().is_some(), "{v}");
    let rules = v["rules"].as_array().unwrap();
    // The five rules and, for the default spec's Ms ≤ 1.6, SIMC with τc tuned to it.
    assert_eq!(rules.len(), 6);
    for r in rules {
        for key in ["name", "kp", "ti", "td", "ise", "objective", "margins", "meets_spec"] {
            assert!(r.get(key).is_some(), "rule lacks {key}: {r}");
        }
    }
    let simc_ms = rules.iter().find(|r| r["name"] == "simc_ms").unwrap();
    assert!((simc_ms["margins"]["ms"].as_f64().unwrap() - 1.6).abs() < 0.01, "{simc_ms}");
    assert_eq!(simc_ms["meets_spec"], true);
    // --robustness robust: SIMC tuned to Ms 1.4.
    let v = json(&with("rules", &["--robustness", "robust", "--json"]));
    let simc_ms = v["rules"].as_array().unwrap().iter().find(|r| r["name"] == "simc_ms").unwrap().clone();
    assert!((simc_ms["margins"]["ms"].as_f64().unwrap() - 1.4).abs() < 0.01, "{simc_ms}");
    let v = json(&with("step", &["--kp", "1", "--ti", "10", "--json"]));
    assert_eq!(v["y"].as_array().unwrap().len(), 200);
}

#[test]
fn tune_runs_every_method_within_its_budget() {
    for (method, budget) in
        [("autotune", "5"), ("pretrained", "3"), ("nelder-mead", "15"), ("random", "15"), ("emtd3", "100")]
    {
        // The pretrained policy chooses from its own range (no --box).
        let b: &[&str] = if method == "pretrained" { &[] } else { &["--box", "15,15,10"] };
        let v = json(&with("tune", &[&["--method", method, "--budget", budget, "--json"], b].concat()));
        for key in ["method", "kp", "ti", "td", "ise", "runs", "seconds", "margins", "objective"] {
            assert!(v.get(key).is_some(), "{method} lacks {key}");
        }
        assert_eq!(v["objective"]["kind"], "ise");
        assert!(v["margins"]["ms"].as_f64().is_some_and(|ms| ms > 0.5), "{v}");
        assert_eq!(v["runs"].as_u64().unwrap(), budget.parse::<u64>().unwrap(), "{method}");
        assert!(v["ise"].as_f64().unwrap().is_finite(), "{v}");
    }
    // autotune on the paper's loop is within 2 % of the optimum (797.49) after 5 runs.
    let v = json(&with("tune", &["--method", "autotune", "--budget", "5", "--box", "15,15,10", "--json"]));
    assert!(v["ise"].as_f64().unwrap() < 797.49 * 1.02, "{v}");
}

#[test]
fn identify_and_rules_work_from_a_recorded_bump_test() {
    // 2 e^{−1.5 s}/(5 s + 1), sampled at 0.5 s, a step of 0.5 at t = 2 s on top of u = 1, y = 4.
    let mut csv = String::from("t,u,y\n");
    for n in 0..120 {
        let t = 0.5 * n as f64;
        let u = if t < 2.0 { 1.0 } else { 1.5 };
        let tt = t - 2.0 - 1.5;
        let y = 4.0 + if tt > 0.0 { 2.0 * 0.5 * (1.0 - (-tt / 5.0).exp()) } else { 0.0 };
        csv.push_str(&format!("{t},{u},{y}\n"));
    }
    let path = std::env::temp_dir().join(format!("emtd3-cli-bump-{}.csv", std::process::id()));
    std::fs::write(&path, csv).unwrap();
    let file = path.to_str().unwrap();
    let v = json(&["identify", "--step-data", file, "--json"]);
    let fits = v["fits"].as_array().unwrap();
    let fopdt = fits.iter().find(|f| f["model"] == "fopdt").unwrap();
    assert!((fopdt["params"]["gain"].as_f64().unwrap() - 2.0).abs() < 1e-3, "{fopdt}");
    assert!((fopdt["params"]["tau"].as_f64().unwrap() - 5.0).abs() < 1e-2, "{fopdt}");
    let v = json(&["rules", "--step-data", file, "--dt", "0.5", "--json"]);
    assert!(v["rules"].as_array().unwrap().iter().all(|r| r.get("kp").is_some()), "{v}");
    let v = json(&["tune", "--step-data", file, "--dt", "0.5", "--samples", "120", "--budget", "5", "--json"]);
    assert!(v["ise"].as_f64().unwrap().is_finite());
    let _ = std::fs::remove_file(path);
}

#[test]
fn every_bad_argument_is_one_line_naming_the_flag_and_exit_status_2() {
    let cases: [(&[&str], &str); 42] = [
        (&["tune", "--tf", "1/(s+1)^2", "--method", "pretrained", "--box", "5,5,5"], "--box"),
        // The pretrained policy needs a plant that settles after a bump.
        (&["tune", "--tf", "1/(s(5s+1))", "--delay", "3", "--dt", "0.5", "--method", "pretrained"], "--method"),
        (&["identify", "--tf", "1/(s+1)^3", "--hysteresis", "0.1"], "--hysteresis"),
        (&["tune", "--tf", "1/(s+1)^3", "--relay-bias", "1"], "--relay-bias"),
        (
            &["identify", "--tf", "1/(s+1)^3", "--dt", "0.1", "--relay", "--relay-max-samples", "30"],
            "--relay-max-samples",
        ),
        (&["identify", "--tf", "1/(s+1)^3", "--dt", "0.1", "--relay", "--relay-amplitude", "0"], "--relay-amplitude"),
        (&["identify", "--tf", "1/(s+1)^3", "--dt", "0.1", "--relay", "--cycles", "1"], "--cycles"),
        (&["identify", "--tf", "1/(s+1)^3", "--dt", "0.1", "--relay", "--relay-amplitude", "0.1"], "--relay"),
        (&["identify", "--step-data", "bump.csv", "--relay"], "--tf"),
        (&["tune", "--tf", "1/(s+1)^3", "--method", "nelder-mead", "--start", "relay"], "--start"),
        (&["rules", "--tf", "1/(s+1)", "--dt", "0"], "--dt"),
        (&["tune", "--tf", "1/(s+1)", "--budget", "18446744073709551615"], "--budget"),
        (&["rules", "--num", "1,2,3", "--den", "1,1"], "--num/--den"),
        (&["rules", "--tf", "1/((((s+1)^64)^64)^64)^64"], "--tf"),
        (&["rules", "--tf", "1/(s+1"], "--tf"),
        (&["rules", "--tf", "s^2/(s+1)"], "--tf"),
        (&["rules", "--tf", "1/(s+1)", "--dt", "1", "--delay", "0.5"], "--delay"),
        (&["rules", "--tf", "1/(s+1)", "--box", "1:0,1,1"], "--box"),
        (&["rules", "--tf", "1/(s+1)", "--box", "1,2"], "--box"),
        (&["rules", "--step-data", "/nonexistent/bump.csv"], "--step-data"),
        (&["evaluate", "--tf", "1/(s+1)", "--ti", "1"], "--kp"),
        (&["evaluate", "--tf", "1/(s+1)", "--kp", "1", "--ti", "-1"], "--kp/--ti/--td"),
        (&["tune", "--tf", "1/(s+1)", "--method", "gradient"], "--method"),
        (&["rules"], "--tf"),
        // Negative numbers reach the flag's own check (not "unexpected argument '-1'").
        (&["rules", "--tf", "1/(s+1)", "--dt", "-1"], "--dt"),
        (&["rules", "--tf", "1/(s+1)", "--samples", "-5"], "--samples"),
        (&["tune", "--tf", "1/(s+1)", "--budget", "-3"], "--budget"),
        // A reverse-acting plant: refused with what to do, not tuned to Kp = 0.
        (&["tune", "--tf", "-2/(10s+1)", "--box", "5,50,10"], "--tf"),
        (&["rules", "--num", "-1", "--den", "1,0"], "--num/--den"),
        // `^1.5` once parsed as `^1` times 0.5.
        (&["rules", "--tf", "1/(s+1)^1.5"], "--tf"),
        (&["rules", "--tf", "e^(-10s)/(s+1)"], "--tf"),
        // Flags a command does not use are refused, not ignored.
        (&["evaluate", "--tf", "1/(s+1)", "--kp", "1", "--ti", "1", "--box", "1,1,1"], "--box"),
        (&["rules", "--tf", "1/(s+1)", "--box", "1,1,1"], "--box"),
        (&["rules", "--step-data", "bump.csv", "--delay", "1"], "--delay"),
        (&["rules", "--step-data", "bump.csv", "--den", "1,1"], "--step-data"),
        // Blamed on what the user gave.
        (&["evaluate", "--tf", "1/(s+1)", "--kp", "1", "--ti", "1", "--setpoint", "1e308"], "--setpoint"),
        (&["tune", "--tf", "1/(s+1)", "--method", "emtd3", "--budget", "70"], "--budget"),
        // A pure integrator has no time scale to sample by.
        (&["evaluate", "--tf", "1/s", "--kp", "2", "--ti", "5"], "--dt"),
        (&["rules", "--tf", "1/(s+1)^2 .5"], "--tf"),
        (&["tune", "--tf", "1/(s+1)", "--method", "autotune", "--seed", "3"], "--seed"),
        (&["identify", "--tf", "1/(s+1)^3", "--relay", "--plot", "out"], "--plot"),
        (&["identify", "--step-data", "bump.csv", "--tf", "1/(s+1)"], "--tf"),
    ];
    for (args, flag) in cases {
        let out = emtd3(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(flag), "{args:?} should name {flag}: {stderr}");
        assert!(out.stdout.is_empty());
    }
    // The parse error says where.
    let out = emtd3(&["rules", "--tf", "1/(s+1"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("column 7"));
    // A fractional delay says what to give instead.
    let out = emtd3(&["rules", "--tf", "1/(s+1)", "--dt", "1", "--delay", "0.5"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("multiple of --dt"));
    // --help is not an error.
    assert_eq!(emtd3(&["--help"]).status.code(), Some(0));
}

#[test]
fn a_relay_test_finds_the_ultimate_point_and_autotune_starts_from_it() {
    // 1/(s + 1)⁴: the phase crossover is at ω = 1, where |G| = 1/4.
    let v = json(&["identify", "--tf", "1/(s+1)^4", "--dt", "0.1", "--relay", "--json"]);
    for key in ["ku", "tu", "amplitude", "hysteresis", "cycles", "describing_function", "refined"] {
        assert!(v["relay"].get(key).is_some(), "relay lacks {key}: {v}");
    }
    let (ku, tu) = (v["relay"]["ku"].as_f64().unwrap(), v["relay"]["tu"].as_f64().unwrap());
    assert!((ku / 4.0 - 1.0).abs() < 0.05 && (tu / std::f64::consts::TAU - 1.0).abs() < 0.02, "{ku} {tu}");
    assert!((v["exact"]["ku"].as_f64().unwrap() - 4.0).abs() < 1e-9);
    assert_eq!(v["rules"].as_array().map(Vec::len), Some(3));
    // autotune from the relay test: within 2 % of the optimum after 10 runs.
    let loop_args = ["--tf", "1/(s+1)^4", "--dt", "0.1", "--samples", "400"];
    let paper_problem = ["--objective", "ise", "--robustness", "none"];
    let opt = json(&[&["optimum"][..], &loop_args, &["--grid-points", "20000", "--json"], &paper_problem].concat());
    let tuned = json(&[&["tune"][..], &loop_args, &["--start", "relay", "--budget", "10", "--json"]].concat());
    assert_eq!(tuned["runs"], 10);
    let ratio = tuned["ise"].as_f64().unwrap() / opt["ise"].as_f64().unwrap();
    assert!(ratio < 1.02, "{ratio}");
}

#[test]
fn odd_but_valid_requests_work() {
    // A delay-free plant: every rule applies (with the sampling's half-interval delay).
    let v = json(&["rules", "--tf", "1/(s+1)", "--dt", "0.1", "--json"]);
    assert!(v["rules"].as_array().unwrap().iter().all(|r| r.get("kp").is_some()), "{v}");
    // A PI box (τD fixed at 0) for Nelder–Mead: exactly the budget, τD stays 0.
    let v = json(&with("tune", &["--method", "nelder-mead", "--budget", "12", "--box", "15,15,0", "--json"]));
    assert_eq!((v["runs"].as_u64(), v["td"].as_f64()), (Some(12), Some(0.0)), "{v}");
    // Integrating plants get a default box and rules.
    let v = json(&["rules", "--tf", "0.2/(s(5s+1))", "--delay", "3", "--dt", "0.5", "--samples", "400", "--json"]);
    let simc = v["rules"].as_array().unwrap().iter().find(|r| r["name"] == "simc").unwrap().clone();
    assert!(simc["ise"].as_f64().unwrap().is_finite(), "{v}");
}

/// stderr of a successful run.
fn warnings(args: &[&str]) -> String {
    let out = emtd3(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn the_loop_is_sampled_for_the_plant_unless_told() {
    // The paper's plant: T = 20 s, so Δt = T/40 = 0.5 s and twenty residence times, 800 samples.
    let v = json(&["rules", "--tf", "0.3/(25s^2+10s+1)", "--delay", "10", "--json"]);
    assert_eq!((v["dt"].as_f64(), v["samples"].as_u64()), (Some(0.5), Some(800)), "{v}");
    // A slow plant: T = 1100 s; Δt = 27.5 s shortened to 25 (four samples of dead time).
    let v = json(&["optimum", "--tf", "1/(1000s+1)", "--delay", "100", "--grid-points", "2000", "--json"]);
    assert_eq!((v["dt"].as_f64(), v["samples"].as_u64()), (Some(25.0), Some(880)), "{v}");
    // Its old default, 200 samples of 1 s, tunes on a sixth of the plant's residence time: warned.
    let stderr =
        warnings(&["tune", "--tf", "1/(1000s+1)", "--delay", "100", "--dt", "1", "--samples", "200", "--budget", "3"]);
    assert!(stderr.contains("shorter than five") && stderr.contains("--samples 22000"), "{stderr}");
    // A plant as fast as the sampling: warned.
    let stderr = warnings(&["rules", "--tf", "1/(s+1)", "--dt", "1"]);
    assert!(stderr.contains("more than a tenth"), "{stderr}");
    assert!(warnings(&with("rules", &[])).is_empty(), "the paper's own sampling draws no warning");
    // A lightly damped pair: its residence time (0.01 s) says nothing of its 6.3 s period; the
    // poles' scale (2 s) samples it at 0.05 s for 40 s, and an unstable plant by its pole too.
    let v = json(&["rules", "--tf", "1/(s^2+0.01s+1)", "--json"]);
    assert_eq!((v["dt"].as_f64(), v["samples"].as_u64()), (Some(0.05), Some(800)), "{v}");
    let v = json(&["evaluate", "--tf", "1/(s-1)", "--kp", "2", "--ti", "5", "--json"]);
    assert_eq!((v["dt"].as_f64(), v["samples"].as_u64()), (Some(0.025), Some(800)), "{v}");
}

#[test]
fn results_say_where_they_stand() {
    // A fast plant: the box's τI range ends below the old fixed 0.01 s floor; the optimum stays
    // inside the box.
    let v =
        json(&["optimum", "--tf", "1/(0.001s+1)", "--delay", "0.0002", "--dt", "0.0001", "--samples", "200", "--json"]);
    let ti_max = v["box"]["high"][1].as_f64().unwrap();
    assert!(ti_max < 0.01 && v["ti"].as_f64().unwrap() <= ti_max, "{v}");
    // An integrating plant's default box holds its optimum at τI's top: flagged, in the JSON too.
    let args = [
        "optimum",
        "--tf",
        "1/(s(1+s))",
        "--delay",
        "1",
        "--grid-points",
        "10000",
        "--objective",
        "ise",
        "--robustness",
        "none",
    ];
    let v = json(&[&args[..], &["--json"]].concat());
    assert_eq!(v["at_box_edge"], serde_json::json!(["τI"]), "{v}");
    assert!(warnings(&args).contains("box's edge"));
    // A run far too short for its plant makes the τI floor the best: said so, not "widen --box".
    let args = ["tune", "--tf", "1/(1000s+1)", "--delay", "100", "--dt", "1", "--samples", "200", "--budget", "5"];
    let v = json(&[&args[..], &["--json"]].concat());
    assert_eq!(v["at_box_edge"], serde_json::json!(["τI floor"]), "{v}");
    let stderr = warnings(&args);
    assert!(stderr.contains("at its floor") && !stderr.contains("widen --box"), "{stderr}");
    // The pretrained policy has no box: no edges to speak of.
    let v = json(&with("tune", &["--method", "pretrained", "--budget", "2", "--json"]));
    assert!(v["at_box_edge"].is_null(), "{v}");
    // A diverging run is reported as such: where, and an ISE of null (∞) in the JSON.
    let args = ["evaluate", "--tf", "1/(s-1)", "--dt", "0.1", "--samples", "1000", "--kp", "0.5", "--ti", "5"];
    let v = json(&[&args[..], &["--json"]].concat());
    assert!(v["diverged_at"].as_u64().is_some() && v["ise"].is_null(), "{v}");
    assert!(warnings(&args).contains("diverged at sample"));
    // ... and plotted up to where it diverged.
    let dir = std::env::temp_dir().join(format!("emtd3-cli-diverged-{}", std::process::id()));
    let _ = warnings(&[&args[..], &["--plot", dir.to_str().unwrap()]].concat());
    assert!(dir.join("step_y.svg").exists());
    let _ = std::fs::remove_dir_all(dir);
    let v = json(&with("evaluate", &["--kp", "2.8", "--ti", "12.7", "--json"]));
    assert!(v["diverged_at"].is_null(), "{v}");
}

#[test]
fn a_bump_test_with_a_bad_line_names_the_line() {
    let mut csv = String::from("t,u,y\n");
    for n in 0..60 {
        let y = if n == 50 {
            "NaN".to_string()
        } else {
            format!("{}", if n < 5 { 0.0 } else { 1.0 - (-(n as f64 - 5.0) / 10.0).exp() })
        };
        csv.push_str(&format!("{n},{},{y}\n", if n < 5 { 0.0 } else { 1.0 }));
    }
    let path = std::env::temp_dir().join(format!("emtd3-cli-nan-{}.csv", std::process::id()));
    std::fs::write(&path, csv).unwrap();
    let out = emtd3(&["identify", "--step-data", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(2) && stderr.contains("line 52"), "{stderr}");
    let out = emtd3(&["identify", "--step-data", path.to_str().unwrap(), "--setpoint", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--setpoint"), "flags identify does not use are refused");
    let _ = std::fs::remove_file(path);
}

/// `e^{−s}/(10s + 1)` sampled at 0.1 s: a plant the library's tests do not use.
const LAG: [&str; 6] = ["--tf", "1/(10s+1)", "--delay", "1", "--dt", "0.1"];

#[test]
fn margins_equal_an_independent_computation_of_the_same_discrete_loop() {
    // Unfiltered, as the independent computation (on the error or the measurement: one loop).
    let v =
        json(&[&["margins"][..], &LAG, &["--kp", "5", "--ti", "8", "--td", "0.4", "--filter", "0", "--json"]].concat());
    let m = &v["margins"];
    // scipy: the ZOH plant with its 10-sample delay and the discrete PID, on 10⁶ frequencies
    // refined by bounded scalar searches.
    for (key, want) in [("ms", 1.486839095233789), ("gm", 3.156426866092571), ("pm", 68.50834443939718)] {
        let got = m[key].as_f64().unwrap();
        assert!((got - want).abs() < 1e-7 * want, "{key}: {got} against {want}");
    }
    assert_eq!(m["stable"], true);
    for key in ["mt", "w180", "wc", "delay_margin", "mks", "bandwidth"] {
        assert!(m[key].is_f64(), "margins lack {key}: {m}");
    }
    // The continuous model under the continuous PID, from numpy/scipy: |S| on 8·10⁶ frequencies,
    // the crossovers by Brent's method. Unfiltered, |C S| grows without bound (null).
    let c = &v["continuous_margins"];
    for (key, want) in [("ms", 1.4198988883847297), ("gm", 3.5087371302292714), ("pm", 70.05610947953014)] {
        let got = c[key].as_f64().unwrap();
        assert!((got - want).abs() < 1e-9 * want, "continuous {key}: {got} against {want}");
    }
    assert_eq!((&c["stable"], &c["mks"]), (&serde_json::json!(true), &serde_json::Value::Null));
}

#[test]
fn every_gains_row_carries_its_margins() {
    let rules = json(&[&["rules"][..], &LAG, &["--json"]].concat());
    for r in rules["rules"].as_array().unwrap() {
        if r.get("error").is_none() {
            assert!(r["margins"]["ms"].as_f64().unwrap() >= 1.0, "{r}");
        }
    }
    let e = json(&[&["evaluate"][..], &LAG, &["--kp", "5", "--ti", "8", "--json"]].concat());
    assert!(e["margins"]["pm"].as_f64().unwrap() > 0.0, "{e}");
    let o = json(&[&["optimum"][..], &LAG, &["--grid-points", "4000", "--json"]].concat());
    // The default problem: setpoint IAE plus load IAE under Ms ≤ 1.6.
    assert!(o["margins"]["ms"].as_f64().unwrap() <= 1.6 && o["objective"]["kind"] == "both", "{o}");
}

#[test]
fn optimum_under_a_spec_meets_it_and_says_what_binds() {
    let args = [&["optimum"][..], &LAG, &["--objective", "load", "--ms", "1.6", "--grid-points", "8000", "--json"]];
    let v = json(&args.concat());
    assert!(v["margins"]["ms"].as_f64().unwrap() <= 1.6 + 1e-9, "{v}");
    assert_eq!(v["objective"]["kind"], "load");
    assert!(v["objective"]["value"].as_f64().unwrap() > 0.0);
    assert_eq!(v["active"], serde_json::json!(["ms"]), "{v}");
    // The same loop without the spec: better load rejection, a higher peak.
    let free = json(
        &[&["optimum"][..], &LAG, &["--objective", "load", "--robustness", "none", "--grid-points", "8000", "--json"]]
            .concat(),
    );
    assert!(free["objective"]["value"].as_f64() < v["objective"]["value"].as_f64(), "{free}");
    assert!(free["margins"]["ms"].as_f64().unwrap() > 1.6, "{free}");
}

#[test]
fn the_tradeoff_curve_falls_as_ms_loosens() {
    let v =
        json(&[&["tradeoff"][..], &LAG, &["--ms-values", "1.3,1.6,2.0", "--grid-points", "4000", "--json"]].concat());
    let values: Vec<f64> =
        v["curve"].as_array().unwrap().iter().map(|p| p["objective"]["value"].as_f64().unwrap()).collect();
    assert!(values.windows(2).all(|w| w[1] <= w[0]), "{values:?}");
}

#[test]
fn bad_robustness_arguments_name_their_flag() {
    for (args, flag) in [
        (&["--ms", "0.5"][..], "--ms"),
        (&["--gm", "1"][..], "--gm"),
        (&["--pm", "120"][..], "--pm"),
        (&["--objective", "ise", "--load", "2"][..], "--load"),
        (&["--filter", "-1"][..], "--filter"),
        (&["--filter", "nan"][..], "--filter"),
        // The paper's problem has no load: refused, not ignored.
        (&["--objective", "ise", "--robustness", "none", "--load", "2"][..], "--load"),
        // At setpoint 0 there is no steady input to size the default load by.
        (&["--setpoint", "0", "--u-min", "-5", "--u-max", "5"][..], "--load"),
        (&["--objective", "load", "--load", "0"][..], "--load"),
        // Kp = 0 meets every spec (no feedback, S = 1): a box without it can meet none.
        (&["--ms", "1.0001", "--box", "1:20,0:30,0:5", "--grid-points", "100"][..], "--robustness/--ms"),
    ] {
        let out = emtd3(&[&["optimum"][..], &LAG, args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
    }
}

#[test]
fn margins_and_tradeoff_plot_their_figures() {
    let dir = std::env::temp_dir().join(format!("emtd3-cli-margins-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    warnings(&[&["margins"][..], &LAG, &["--kp", "5", "--ti", "8", "--td", "0.4", "--plot", d]].concat());
    warnings(&[&["tradeoff"][..], &LAG, &["--ms-values", "1.4,2.0", "--grid-points", "2000", "--plot", d]].concat());
    for f in ["bode.png", "bode.svg", "nyquist.png", "nyquist.svg", "tradeoff.png", "tradeoff.svg"] {
        let len = std::fs::metadata(dir.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{f}: {len} bytes");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn margins_and_tradeoff_refuse_what_they_cannot_use_or_find() {
    let out = emtd3(&[&["margins"][..], &LAG, &["--kp", "1", "--ti", "5", "--samples", "10"]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(2) && err.contains("--samples"), "{err}");
    // No gains in a box without Kp = 0 meet Ms ≤ 1.001: an error, not an empty curve.
    let args = ["--box", "1:20,0:30,0:5", "--ms-values", "1.001", "--grid-points", "100"];
    let out = emtd3(&[&["tradeoff"][..], &LAG, &args].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(2) && err.contains("--ms-values"), "{err}");
}

#[test]
fn answers_no_engineer_should_commission_are_flagged_and_absurd_numbers_print_short() {
    let stderr = |args: &[&str]| {
        let out = emtd3(args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    // One Nelder–Mead run from the box centre: an unstable loop, said so.
    let (code, err, _) = stderr(&["tune", "--tf", "1/(s+1)^3", "--method", "nelder-mead", "--budget", "1"]);
    assert_eq!(code, Some(0));
    assert!(err.contains("unstable loop"), "{err}");
    // A load no gains hold: the error names the load, not the grid or the spec.
    let (code, err, _) = stderr(&["optimum", "--tf", "1/(s+1)^3", "--load", "1e300", "--grid-points", "512"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--load/--setpoint") && err.contains("diverged"), "{err}");
    // A gain of 1e300 is refused and echoed short; a gain margin of 4e300 prints short.
    let (code, err, _) = stderr(&["evaluate", "--tf", "1/(s+1)^3", "--kp", "1e300", "--ti", "1", "--td", "0"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("1e300") && err.len() < 400, "{err}");
    let (_, _, out) = stderr(&["evaluate", "--tf", "1/(s+1)^3", "--kp", "1e-300", "--ti", "2", "--td", "0"]);
    assert!(out.contains("GM 3.96e300") && out.lines().all(|l| l.len() < 200), "{out}");
    // A model the sampled realisation cannot represent is refused, not simulated as y ≡ 0.
    let (code, err, _) = stderr(&["evaluate", "--tf", "1/(s+1)^60", "--kp", "0.1", "--ti", "64", "--td", "0"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("model order") && !err.contains("smaller --dt"), "{err}");
}

#[test]
fn what_a_careless_input_means_is_said_where_it_is_given() {
    let stderr = |args: &[&str]| {
        let out = emtd3(args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    // A dead time far below the plant's time scale: the default sampling shrinks to it, and the
    // error names --delay, not --dt.
    let (code, err, _) = stderr(&["optimum", "--tf", "1/(s+1)", "--delay", "1e-300"]);
    assert_eq!(code, Some(2));
    assert!(err.starts_with("error: --delay 1e-300") && err.contains("2e301"), "{err}");
    // "1/s+1" is the grammar's 1/(s+1): it runs, and says how it read it.
    let (code, err, _) = stderr(&["margins", "--tf", "1/s+1", "--kp", "1", "--ti", "1", "--td", "0"]);
    assert_eq!(code, Some(0));
    assert!(err.contains("reads as (1)/(s+1)"), "{err}");
    let (_, err, _) = stderr(&["margins", "--tf", "1/(s+1)", "--kp", "1", "--ti", "1", "--td", "0"]);
    assert!(!err.contains("reads as"), "{err}");
    // A fit that explains less than half the response is listed as no model.
    let (code, _, out) = stderr(&["identify", "--step-data", "data/bump.csv"]);
    assert_eq!(code, Some(0));
    let flagged: Vec<&str> = out.lines().filter(|l| l.contains("not a model")).collect();
    assert_eq!(flagged.len(), 1, "{out}");
    assert!(flagged[0].starts_with("integrating"), "{out}");
    // Gains too small for four decimals print in scientific notation, a spec bound short.
    let (_, _, out) = stderr(&["margins", "--tf", "1/(s+1)", "--kp", "1e-300", "--ti", "1", "--td", "-0"]);
    assert!(out.contains("Kp = 1.0000e-300") && out.contains("τD = 0.0000 s"), "{out}");
    let (_, _, out) = stderr(&["optimum", "--tf", "1/(s+1)", "--ms", "1e300", "--grid-points", "512"]);
    assert!(out.contains("Ms <= 1.0000e300") && out.lines().all(|l| l.len() < 200), "{out}");
    // An actuator that cannot hold the setpoint, and relay levels the actuator clamps, are said;
    // the defaults say neither, nor does an integrating plant (which needs no steady input).
    let eval = ["evaluate", "--tf", "2/(s+1)", "--kp", "1", "--ti", "1", "--td", "0"];
    let (code, err, _) = stderr(&[&eval[..], &["--u-max", "0.4"]].concat());
    assert_eq!(code, Some(0));
    assert!(err.contains("steady input of 0.5") && err.contains("--u-max"), "{err}");
    let (_, err, _) = stderr(&eval);
    assert!(!err.contains("steady input"), "{err}");
    let (_, err, _) =
        stderr(&["evaluate", "--tf", "1/(s(s+1))", "--kp", "1", "--ti", "10", "--td", "0", "--u-max", "0.1"]);
    assert!(!err.contains("steady input"), "{err}");
    let relay = ["identify", "--tf", "1/(s+1)^3", "--relay"];
    let (code, err, _) = stderr(&[&relay[..], &["--relay-amplitude", "100", "--u-max", "2"]].concat());
    assert_eq!(code, Some(0));
    assert!(err.contains("clamped") && err.contains("levels -10 / 2"), "{err}");
    let (_, err, _) = stderr(&relay);
    assert!(!err.contains("clamped"), "{err}");
}
