//! `emtd3`: a command-line PID tuner for any transfer function or recorded bump test.
//!
//! ```text
//! emtd3 rules    --tf "0.3/(25s^2+10s+1)" --delay 10
//! emtd3 optimum  --tf "(1-0.5s)/(s+1)^3" --dt 0.1 --samples 300 --json
//! emtd3 tune     --tf "1/(s+1)^4" --method autotune --budget 10
//! emtd3 tune     --tf "2/((30s+1)(8s+1))" --delay 6 --method pretrained --budget 3
//! emtd3 identify --step-data bump.csv
//! emtd3 identify --tf "1/(s+1)^4" --relay --json
//! emtd3 tune     --tf "1/(s(1+s))" --delay 1 --dt 0.05 --samples 800 --method autotune --start relay
//! ```
//!
//! Gains are ideal-form, τI and τD in seconds (the integral is `Σ e Δt`). Every bad argument is
//! one line on stderr naming the flag, and exit status 2.

mod tf_parse;

/// `println!` that ends quietly when stdout is closed (`emtd3 step ... | head`), instead of
/// panicking on a broken pipe.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand, ValueEnum};
use emtd3::{Algorithm, TuneConfig};
use pid_plant::identify::{Fit, Model, StepResponse, identify, model_for_rule};
use pid_plant::relay::{RelayOptions, UltimatePoint, UltimateRule, relay_test};
use pid_plant::tuning::{Fopdt, Ipdt, Reduction, Rule, Sopdt, Underdamped};
use pid_plant::{
    AutotuneOptions, ClosedLoop, DelayRounding, DiscretePlant, Discretisation, GainBox, Gains, Grid, Metrics,
    OptimumSearch, PidOptions, PlantError, Profile, Saturation, Trajectory, TransferFunction, autotune,
    benchmark::residence_time, best_of, find_optimum, search_loop,
};
use rand::{RngExt, SeedableRng};
use serde_json::json;

/// A PID tuner for any plant: classical rules, the ISE optimum, bump-test identification,
/// autotune, and EMTD3 (entropy-maximising TD3). Gains are ideal form; τI, τD in seconds.
#[derive(Parser)]
#[command(name = "emtd3", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The plant and the loop, shared by every command.
#[derive(Args, Clone)]
struct LoopArgs {
    /// The plant as "NUM/DEN", polynomials in s: "0.3/(25s^2+10s+1)", "(1-0.5s)/(s+1)^3".
    #[arg(long, value_name = "NUM/DEN")]
    tf: Option<String>,
    /// Numerator coefficients, highest power first (with --den instead of --tf).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "C,C,...")]
    num: Option<Vec<f64>>,
    /// Denominator coefficients, highest power first.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "C,C,...")]
    den: Option<Vec<f64>>,
    /// Dead time in seconds (a whole number of sampling intervals).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS", allow_hyphen_values = true)]
    delay: f64,
    /// A recorded bump test, CSV with columns t,u,y (a header row is skipped).
    #[arg(long, value_name = "FILE.csv")]
    step_data: Option<PathBuf>,
    /// Sampling interval in seconds [default: 1, or the bump test's with --step-data].
    #[arg(long)]
    dt: Option<f64>,
    /// Closed-loop run length in samples.
    #[arg(long, default_value_t = 200)]
    samples: usize,
    /// Setpoint step (from rest).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    setpoint: f64,
    /// Lower actuator limit (default: −10 × the steady input the setpoint needs).
    #[arg(long, allow_hyphen_values = true)]
    u_min: Option<f64>,
    /// Upper actuator limit (default: +10 × the steady input the setpoint needs).
    #[arg(long, allow_hyphen_values = true)]
    u_max: Option<f64>,
    /// Gain box "KP_MAX,TI_MAX,TD_MAX" or "lo:hi,lo:hi,lo:hi" [default: Kp ≤ 4T/(K θe),
    /// τI ≤ 2T, τD ≤ T, with T the plant's average residence time, K its gain (K'T if
    /// integrating) and θe its half-rule delay, at least Δt].
    #[arg(long = "box", value_name = "BOX")]
    gain_box: Option<String>,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    json: bool,
    /// Write the step responses (y and u) as PNG and SVG into this folder.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(Args)]
struct GainArgs {
    /// Proportional gain.
    #[arg(long, allow_hyphen_values = true)]
    kp: f64,
    /// Integral time τI in seconds.
    #[arg(long, allow_hyphen_values = true)]
    ti: f64,
    /// Derivative time τD in seconds.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    td: f64,
}

/// The relay test's settings (`identify --relay`, `tune --start relay`).
#[derive(Args, Clone)]
struct RelayArgs {
    /// Relay amplitude d in actuator units [default: a quarter of the actuator's span].
    #[arg(long, value_name = "D", allow_hyphen_values = true)]
    relay_amplitude: Option<f64>,
    /// The relay's centre in actuator units [default: the middle of the actuator's span].
    #[arg(long, value_name = "U", allow_hyphen_values = true)]
    relay_bias: Option<f64>,
    /// Relay hysteresis in output units, above the measurement noise's peak [default: 0].
    #[arg(long, value_name = "H", allow_hyphen_values = true)]
    hysteresis: Option<f64>,
    /// Steady relay cycles to measure [default: 4].
    #[arg(long, value_name = "N")]
    cycles: Option<usize>,
    /// The relay test's time limit in samples [default: 20 × --samples].
    #[arg(long, value_name = "N")]
    relay_max_samples: Option<usize>,
}

impl RelayArgs {
    /// The first relay flag given, if any (they need a relay test to act on).
    fn given(&self) -> Option<&'static str> {
        [
            (self.relay_amplitude.is_some(), "--relay-amplitude"),
            (self.relay_bias.is_some(), "--relay-bias"),
            (self.hysteresis.is_some(), "--hysteresis"),
            (self.cycles.is_some(), "--cycles"),
            (self.relay_max_samples.is_some(), "--relay-max-samples"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }
}

/// What autotune identifies the plant from.
#[derive(Clone, Copy, ValueEnum)]
enum StartWith {
    /// An open-loop step of a tenth of the actuator's span.
    Bump,
    /// A relay test (closed loop, around the setpoint).
    Relay,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    Autotune,
    /// The policy pretrained over a plant family (a bump test, then `--budget` runs).
    Pretrained,
    Emtd3,
    Td3,
    Sac,
    NelderMead,
    Random,
}

#[derive(Subcommand)]
enum Command {
    /// ISE, IAE, ITAE, overshoot and settling time of given gains.
    Evaluate {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        gains: GainArgs,
    },
    /// The ISE-optimal gains in the box (a grid, then Nelder–Mead).
    Optimum {
        #[command(flatten)]
        lp: LoopArgs,
        /// Grid points (spread over the box), before the Nelder–Mead polish.
        #[arg(long, default_value_t = 1_000_000)]
        grid_points: usize,
    },
    /// The reduced model and every classical rule that applies, with its ISE.
    Rules {
        #[command(flatten)]
        lp: LoopArgs,
    },
    /// FOPDT, SOPDT and integrating models fitted to --step-data, or (--relay) the ultimate
    /// gain and period from a relay test on the plant.
    Identify {
        #[command(flatten)]
        lp: LoopArgs,
        /// Run a relay test on the plant (--tf) instead of reading a bump test.
        #[arg(long)]
        relay: bool,
        #[command(flatten)]
        relay_args: RelayArgs,
    },
    /// Gains after a budget of closed-loop runs.
    Tune {
        #[command(flatten)]
        lp: LoopArgs,
        /// The tuner.
        #[arg(long, value_enum, default_value_t = Method::Autotune)]
        method: Method,
        /// Closed-loop runs (after autotune's bump or relay test).
        #[arg(long, default_value_t = 20)]
        budget: u64,
        /// What autotune identifies the plant from.
        #[arg(long, value_enum, default_value_t = StartWith::Bump)]
        start: StartWith,
        #[command(flatten)]
        relay_args: RelayArgs,
        /// Seed (RL methods and random search).
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// The step response of given gains.
    Step {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        gains: GainArgs,
    },
}

/// One line for the user: the flag (or what) and why.
struct Failure(String);

impl<E: std::error::Error> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure(e.to_string())
    }
}

fn fail<T>(flag: &str, value: impl std::fmt::Display, why: impl std::fmt::Display) -> Result<T, Failure> {
    Err(Failure(format!("{flag} {value}: {why}")))
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // clap's message on one line: what is wrong, with the flag it concerns.
            let text = e.render().to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .collect();
            eprintln!("{} (try --help)", line.join(" "));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
    }
}

/// The plant as the user gave it: a transfer function, or a model identified from a bump test.
struct Plant {
    tf: TransferFunction,
    fits: Option<Vec<Fit>>,
    /// The loop's sampling interval.
    dt: f64,
}

fn plant(a: &LoopArgs) -> Result<Plant, Failure> {
    if let Some(path) = &a.step_data {
        if a.tf.is_some() || a.num.is_some() {
            return fail(
                "--step-data",
                path.display(),
                "give either a plant (--tf/--num/--den) or bump-test data, not both",
            );
        }
        let data = read_step_data(path)?;
        let dt = check_dt(a.dt.unwrap_or(data.dt()))?;
        let fits = identify(&data).or_else(|e| fail("--step-data", path.display(), e))?;
        let tf = fits[0].model.transfer_function().or_else(|e| fail("--step-data", path.display(), e))?;
        return Ok(Plant { tf, fits: Some(fits), dt });
    }
    let dt = check_dt(a.dt.unwrap_or(1.0))?;
    let (num, den) = match (&a.tf, &a.num, &a.den) {
        (Some(t), None, None) => tf_parse::parse(t).or_else(|e| fail("--tf", format!("{t:?}"), e))?,
        (None, Some(n), Some(d)) => (n.clone(), d.clone()),
        (None, Some(_), None) | (None, None, Some(_)) => return fail("--num/--den", "", "give both --num and --den"),
        (None, None, None) => {
            return fail("--tf", "(missing)", "give the plant: --tf \"NUM/DEN\", --num/--den, or --step-data FILE.csv");
        }
        _ => return fail("--tf", "", "give either --tf or --num/--den, not both"),
    };
    let tf = TransferFunction::new(&num, &den).or_else(|e| match &a.tf {
        Some(t) => fail("--tf", format!("{t:?}"), e),
        None => fail("--num/--den", format!("{num:?}/{den:?}"), e),
    })?;
    let tf = tf.with_dead_time(a.delay).or_else(|e| fail("--delay", a.delay, e))?;
    Ok(Plant { tf, fits: None, dt })
}

fn check_dt(dt: f64) -> Result<f64, Failure> {
    if dt.is_finite() && dt > 0.0 { Ok(dt) } else { fail("--dt", dt, "a sampling interval > 0 seconds") }
}

fn read_step_data(path: &PathBuf) -> Result<StepResponse, Failure> {
    let text = std::fs::read_to_string(path).or_else(|e| fail("--step-data", path.display(), e))?;
    let (mut t, mut u, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let nums: Option<Vec<f64>> = cols.iter().map(|c| c.parse::<f64>().ok()).collect();
        match nums {
            Some(v) if v.len() == 3 => {
                t.push(v[0]);
                u.push(v[1]);
                y.push(v[2]);
            }
            None if k == 0 => {} // a header
            _ => return fail("--step-data", path.display(), format!("line {}: expected three numbers t,u,y", k + 1)),
        }
    }
    StepResponse::from_samples(&t, &u, &y).or_else(|e| fail("--step-data", path.display(), e))
}

/// The loop and the box of the arguments.
fn closed_loop(a: &LoopArgs, p: &Plant) -> Result<(ClosedLoop, GainBox), Failure> {
    let dt = p.dt;
    let rounding = if p.fits.is_some() { DelayRounding::Nearest } else { DelayRounding::Exact };
    let discrete = DiscretePlant::new(&p.tf, dt, Discretisation::Zoh, rounding).or_else(|e| match e {
        PlantError::FractionalDeadTime { dead_time, dt, .. } => {
            fail("--delay", dead_time, format!("not a whole number of --dt {dt} s samples; give a multiple of --dt"))
        }
        PlantError::TooLarge { .. } => fail("--delay", a.delay, e),
        e => fail("--tf", format!("{:?}", a.tf.clone().unwrap_or_default()), e),
    })?;
    let red = Reduction::of(&p.tf).ok();
    let t = residence_time(&p.tf).max(dt);
    // The steady input the setpoint needs (or, integrating, the input that moves y by the
    // setpoint in one residence time).
    let u1 = match &red {
        Some(r) if r.integrating => a.setpoint / (r.gain * t),
        Some(r) => a.setpoint / r.gain,
        None => p.tf.dc_gain().filter(|g| *g != 0.0).map_or(a.setpoint, |g| a.setpoint / g),
    }
    .abs()
    .max(f64::MIN_POSITIVE);
    let (u_min, u_max) = (a.u_min.unwrap_or(-10.0 * u1), a.u_max.unwrap_or(10.0 * u1));
    let sat = Saturation::new(u_min, u_max).or_else(|e| fail("--u-min/--u-max", format!("{u_min}, {u_max}"), e))?;
    let sp = Profile::constant(a.setpoint).or_else(|e| fail("--setpoint", a.setpoint, e))?;
    let lp = ClosedLoop::new(discrete, sat, PidOptions::default(), sp, a.samples)
        .or_else(|e| fail("--samples", a.samples, e))?;
    let b = match &a.gain_box {
        Some(text) => parse_box(text)?,
        None => {
            let Some(r) = red else {
                return fail(
                    "--box",
                    "(default)",
                    "this plant has no half-rule model to size a box from; give --box KP_MAX,TI_MAX,TD_MAX",
                );
            };
            let theta = if r.integrating {
                Ipdt::half_rule(&p.tf).map(|m| m.theta)
            } else if r.complex.is_some() {
                Underdamped::of(&p.tf).map(|m| m.theta)
            } else {
                Fopdt::half_rule(&p.tf).map(|m| m.theta)
            };
            let theta_e = theta.unwrap_or(r.theta).max(dt);
            let k = if r.integrating { r.gain * t } else { r.gain };
            GainBox::new([0.0; 3], [4.0 * t / (k * theta_e), 2.0 * t, t])
                .or_else(|e| fail("--box", "(default)", format!("{e}; give --box KP_MAX,TI_MAX,TD_MAX")))?
        }
    };
    Ok((lp, b))
}

fn parse_box(text: &str) -> Result<GainBox, Failure> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return fail("--box", format!("{text:?}"), "expected KP_MAX,TI_MAX,TD_MAX or lo:hi,lo:hi,lo:hi");
    }
    let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
    for (i, part) in parts.iter().enumerate() {
        let num = |s: &str| {
            s.parse::<f64>().or_else(|_| fail("--box", format!("{text:?}"), format!("{s:?} is not a number")))
        };
        match part.split_once(':') {
            Some((a, b)) => (lo[i], hi[i]) = (num(a)?, num(b)?),
            None => hi[i] = num(part)?,
        }
    }
    GainBox::new(lo, hi).or_else(|e| fail("--box", format!("{text:?}"), e))
}

fn gains(g: &GainArgs) -> Result<Gains, Failure> {
    Gains::new(g.kp, g.ti, g.td).or_else(|e| fail("--kp/--ti/--td", format!("{}, {}, {}", g.kp, g.ti, g.td), e))
}

fn print(json: bool, value: serde_json::Value, table: impl FnOnce()) {
    if json {
        out!("{value}");
    } else {
        table();
    }
}

fn plot(a: &LoopArgs, lp: &mut ClosedLoop, named: &[(&str, Gains)]) -> Result<(), Failure> {
    let Some(dir) = &a.plot else { return Ok(()) };
    use emtd3_lab::plot::{Axes, Series, line_chart};
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let (mut ys, mut us) = (Vec::new(), Vec::new());
    let dt = lp.dt();
    for (k, (name, g)) in named.iter().enumerate() {
        lp.simulate(*g, &mut traj)?;
        let label = format!("{name}: {g:.3}");
        ys.push(Series::line(label.clone(), traj.y.iter().enumerate().map(|(n, &y)| (n as f64 * dt, y)).collect(), k));
        us.push(Series::line(label, traj.u.iter().enumerate().map(|(n, &u)| (n as f64 * dt, u)).collect(), k));
    }
    ys.push(Series::line("setpoint", traj.y_sp.iter().enumerate().map(|(n, &r)| (n as f64 * dt, r)).collect(), 6));
    line_chart(&dir.join("step_y"), &Axes::new("controlled variable", "time (s)", "y"), &ys)
        .or_else(|e| fail("--plot", dir.display(), e))?;
    line_chart(&dir.join("step_u"), &Axes::new("manipulated variable", "time (s)", "u"), &us)
        .or_else(|e| fail("--plot", dir.display(), e))?;
    if !a.json {
        eprintln!("wrote {}/step_{{y,u}}.{{png,svg}}", dir.display());
    }
    Ok(())
}

/// The arguments' loop run once with their gains: the loop, the gains, the record and the ISE
/// (`+∞` if the run diverged; the record then ends where it did).
fn run_once(a: &LoopArgs, g: &GainArgs) -> Result<(ClosedLoop, Gains, Trajectory, f64), Failure> {
    let p = plant(a)?;
    let (mut lp, _) = closed_loop(a, &p)?;
    let g = gains(g)?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let ise = lp.simulate(g, &mut traj).map_or(f64::INFINITY, |v| v);
    Ok((lp, g, traj, ise))
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Evaluate { lp: a, gains: g } => {
            let (mut lp, g, traj, ise) = run_once(&a, &g)?;
            let m = Metrics::from_trajectory(&traj, lp.dt());
            let v = json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise, "iae": m.iae, "itae": m.itae,
                           "overshoot": m.overshoot, "settling_time": m.settling_time});
            print(a.json, v, || {
                out!("gains           {g:.4}");
                out!("ISE             {ise:.6}");
                out!("IAE             {:.6}", m.iae);
                out!("ITAE            {:.6}", m.itae);
                out!("overshoot       {:.2} %", 100.0 * m.overshoot);
                out!("settling time   {}", m.settling_time.map_or("not settled".into(), |t| format!("{t:.2} s")));
            });
            plot(&a, &mut lp, &[("gains", g)])
        }
        Command::Step { lp: a, gains: g } => {
            let (mut lp, g, traj, ise) = run_once(&a, &g)?;
            let t: Vec<f64> = (0..traj.len()).map(|n| n as f64 * lp.dt()).collect();
            let v = json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise, "t": t, "y": traj.y, "u": traj.u});
            print(a.json, v, || {
                out!("{:>10} {:>12} {:>12}", "t (s)", "y", "u");
                for n in 0..traj.len() {
                    out!("{:>10.3} {:>12.6} {:>12.6}", t[n], traj.y[n], traj.u[n]);
                }
            });
            plot(&a, &mut lp, &[("gains", g)])
        }
        Command::Optimum { lp: a, grid_points } => {
            let p = plant(&a)?;
            let (mut lp, b) = closed_loop(&a, &p)?;
            let start = Instant::now();
            let search = OptimumSearch { grid: Grid::Points(grid_points), ..OptimumSearch::default() };
            // The grid search reports no progress: a spinner says it is working.
            let spinner = if !a.json && std::io::stderr().is_terminal() {
                let s = indicatif::ProgressBar::new_spinner();
                s.set_message(format!("searching {grid_points} grid points"));
                s.enable_steady_tick(std::time::Duration::from_millis(100));
                s
            } else {
                indicatif::ProgressBar::hidden()
            };
            let opt = find_optimum(&lp, &b, &search).or_else(|e| fail("--grid-points", grid_points, e));
            spinner.finish_and_clear();
            let opt = opt?;
            let seconds = start.elapsed().as_secs_f64();
            let v = json!({"kp": opt.gains.kp(), "ti": opt.gains.ti(), "td": opt.gains.td(), "ise": opt.ise,
                           "evaluations": opt.evaluations, "seconds": seconds, "grid_points": opt.grid_points,
                           "box": {"low": b.low(), "high": b.high()}});
            print(a.json, v, || {
                let (lo, hi) = (b.low(), b.high());
                out!(
                    "box       Kp ∈ [{:.4}, {:.4}], τI ∈ [{:.4}, {:.4}] s, τD ∈ [{:.4}, {:.4}] s",
                    lo[0],
                    hi[0],
                    lo[1],
                    hi[1],
                    lo[2],
                    hi[2]
                );
                out!("optimum   {:.4}", opt.gains);
                out!("ISE       {:.6}", opt.ise);
                out!("{} closed-loop runs ({} grid points) in {seconds:.2} s", opt.evaluations, opt.grid_points);
            });
            plot(&a, &mut lp, &[("optimum", opt.gains)])
        }
        Command::Rules { lp: a } => {
            let p = plant(&a)?;
            let (mut lp, _) = closed_loop(&a, &p)?;
            let mut traj = Trajectory::with_capacity(lp.horizon());
            let mut rules = Vec::new();
            let mut named = Vec::new();
            for rule in Rule::ALL {
                // A sampled loop has at least half an interval of delay (Skogestad's rule for
                // digital control): a delay-free plant gets it, so that every rule applies.
                let g = match &p.fits {
                    Some(fits) => model_for_rule(fits, rule, p.dt).and_then(|m| rule.gains(&m)),
                    None if p.tf.dead_time() < p.dt / 2.0 => {
                        p.tf.clone().with_dead_time(p.dt / 2.0).and_then(|m| rule.gains(&m))
                    }
                    None => rule.gains(&p.tf),
                };
                match g {
                    Ok(g) => {
                        let ise = lp.ise_or_inf(g, &mut traj);
                        rules.push(json!({"name": rule.name(), "kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise}));
                        named.push((rule.name(), g));
                    }
                    Err(e) => rules.push(json!({"name": rule.name(), "error": e.to_string()})),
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
            print(a.json, json!({"model": model, "rules": rules}), || {
                out!("model  {}", describe(&model));
                print_rules(&rules);
            });
            plot(&a, &mut lp, &named)
        }
        Command::Identify { lp: a, relay: true, relay_args } => identify_relay(&a, &relay_args),
        Command::Identify { relay: false, relay_args, .. } if relay_args.given().is_some() => {
            fail(relay_args.given().unwrap_or_default(), "", "needs a relay test: add --relay")
        }
        Command::Identify { lp: a, relay: false, .. } => {
            let Some(path) = a.step_data.clone() else {
                return fail(
                    "--step-data",
                    "(missing)",
                    "identify needs a recorded bump test (--step-data FILE.csv, columns t,u,y) or a relay test on \
                     a plant (--tf NUM/DEN --relay)",
                );
            };
            let fits = identify(&read_step_data(&path)?).or_else(|e| fail("--step-data", path.display(), e))?;
            let list = fits_json(&fits);
            print(a.json, json!({"fits": list, "best": fits[0].model.name()}), || print_fits(&fits));
            Ok(())
        }
        Command::Tune { lp: a, method, budget, seed, start, relay_args } => {
            tune(&a, method, budget, seed, start, &relay_args)
        }
    }
}

/// The rules' table: name, gains and ISE, or the reason a rule does not apply.
fn print_rules(rules: &[serde_json::Value]) {
    out!("{:<16} {:>9} {:>9} {:>9} {:>12}", "rule", "Kp", "τI (s)", "τD (s)", "ISE");
    for r in rules {
        let name = r["name"].as_str().unwrap_or("");
        match r.get("error") {
            Some(e) => out!("{name:<16} {}", e.as_str().unwrap_or("")),
            None => {
                let v = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
                out!("{name:<16} {:>9.4} {:>9.4} {:>9.4} {:>12.6}", v("kp"), v("ti"), v("td"), v("ise"));
            }
        }
    }
}

fn fits_json(fits: &[Fit]) -> Vec<serde_json::Value> {
    fits.iter()
        .map(|f| json!({"model": f.model.name(), "params": model_json(&f.model), "rmse": f.rmse, "r_squared": f.r_squared}))
        .collect()
}

fn print_fits(fits: &[Fit]) {
    for f in fits {
        out!("{:<12} rmse {:>10.6}  R² {:>8.5}  {}", f.model.name(), f.rmse, f.r_squared, model_json(&f.model));
    }
}

/// The relay test's options for the loop, with the user's overrides.
fn relay_options(lp: &ClosedLoop, r: &RelayArgs) -> RelayOptions {
    let mut o = RelayOptions::for_loop(lp);
    o.amplitude = r.relay_amplitude.unwrap_or(o.amplitude);
    o.bias = r.relay_bias.unwrap_or(o.bias);
    o.hysteresis = r.hysteresis.unwrap_or(o.hysteresis);
    o.cycles = r.cycles.unwrap_or(o.cycles);
    o.max_samples = r.relay_max_samples.unwrap_or(o.max_samples);
    o
}

/// A relay test's error, on the flag to change.
fn relay_failure<T>(o: &RelayOptions, e: PlantError) -> Result<T, Failure> {
    match &e {
        PlantError::InvalidParameter { name: "relay amplitude", .. } => fail("--relay-amplitude", o.amplitude, e),
        PlantError::InvalidParameter { name: "relay bias", .. } => {
            fail("--relay-bias", o.bias, format!("{e} (the levels are --relay-bias ± --relay-amplitude)"))
        }
        PlantError::InvalidParameter { name: "relay hysteresis", .. } => fail("--hysteresis", o.hysteresis, e),
        PlantError::InvalidParameter { name: "relay cycles", .. } => fail("--cycles", o.cycles, e),
        PlantError::TooLarge { what: "relay max_samples", .. } => fail("--relay-max-samples", o.max_samples, e),
        PlantError::NoLimitCycle { reason, .. } if reason.contains("did not settle") => fail(
            "--relay-max-samples",
            o.max_samples,
            format!("{e} (--relay-max-samples, or --hysteresis for a noisy measurement)"),
        ),
        PlantError::NoLimitCycle { .. } => fail(
            "--relay",
            format!("(levels {} and {}, around y = {})", o.bias - o.amplitude, o.bias + o.amplitude, o.setpoint),
            format!("{e} (--relay-amplitude, --relay-bias, --hysteresis, --setpoint, --relay-max-samples)"),
        ),
        _ => fail("--start relay", "", e),
    }
}

fn point_json(p: &UltimatePoint) -> serde_json::Value {
    json!({"ku": p.ku(), "tu": p.tu(), "kappa": p.kappa()})
}

fn identify_relay(a: &LoopArgs, r: &RelayArgs) -> Result<(), Failure> {
    if let Some(path) = &a.step_data {
        return fail(
            "--relay",
            path.display(),
            "a relay test drives a plant: give --tf (or --num/--den), not --step-data",
        );
    }
    let p = plant(a)?;
    let (mut lp, _) = closed_loop(a, &p)?;
    let o = relay_options(&lp, r);
    let actuator = lp.actuator();
    let test = relay_test(&mut lp.plant().clone(), actuator, &o).or_else(|e| relay_failure(&o, e))?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let mut rules = Vec::new();
    for rule in UltimateRule::ALL {
        // The rule's own gains, as `rules` prints them (not projected onto a box).
        match rule.gains(&test.refined) {
            Ok(g) => {
                let ise = lp.ise_or_inf(g, &mut traj);
                rules.push(json!({"name": rule.name(), "kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise}));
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
                   "rules": rules});
    print(a.json, v, || {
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
fn describe(model: &serde_json::Value) -> String {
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

fn model_json(m: &Model) -> serde_json::Value {
    match m {
        Model::Fopdt(f) => json!({"type": "fopdt", "gain": f.gain, "tau": f.tau, "theta": f.theta}),
        Model::Sopdt(s) => json!({"type": "sopdt", "gain": s.gain, "tau1": s.tau1, "tau2": s.tau2, "theta": s.theta}),
        Model::Integrating(i) => json!({"type": "integrating", "gain": i.gain, "tau": i.tau, "theta": i.theta}),
    }
}

fn tune(
    a: &LoopArgs,
    method: Method,
    budget: u64,
    seed: u64,
    start_with: StartWith,
    r: &RelayArgs,
) -> Result<(), Failure> {
    if matches!(start_with, StartWith::Relay) && !matches!(method, Method::Autotune) {
        return fail("--start", "relay", "only --method autotune starts from an experiment");
    }
    if let (StartWith::Bump, Some(flag)) = (start_with, r.given()) {
        return fail(flag, "", "needs a relay test: add --method autotune --start relay");
    }
    if budget == 0 || budget > 1_000_000 {
        return fail("--budget", budget, "from 1 to 1000000 closed-loop runs");
    }
    let n = usize::try_from(budget).or_else(|_| fail("--budget", budget, "too large"))?;
    let p = plant(a)?;
    let (mut lp, b) = closed_loop(a, &p)?;
    let start = Instant::now();
    let show = !a.json && std::io::stderr().is_terminal();
    let bar = indicatif::ProgressBar::new(budget);
    if !show {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let (name, gains, ise, runs) = match method {
        Method::Autotune => {
            let result = match start_with {
                StartWith::Bump => {
                    let bump = 0.1 * (lp.actuator().max() - lp.actuator().min());
                    autotune(&mut lp, &b, &AutotuneOptions::new(bump, n))
                        .or_else(|e| fail("--method", "autotune", e))?
                }
                StartWith::Relay => {
                    let o = relay_options(&lp, r);
                    autotune(&mut lp, &b, &AutotuneOptions::relay(o, n)).or_else(|e| relay_failure(&o, e))?
                }
            };
            ("autotune", result.best.gains, result.best.ise, result.experiments.len())
        }
        Method::Pretrained => {
            if a.gain_box.is_some() {
                return fail(
                    "--box",
                    "with --method pretrained",
                    "the pretrained policy proposes from its own range; --box is for the other methods",
                );
            }
            let policy =
                emtd3::pretrained::PretrainedPolicy::embedded().or_else(|e| fail("--method", "pretrained", e))?;
            let bump = 0.1 * (lp.actuator().max() - lp.actuator().min());
            let o = emtd3::pretrained::PretrainedOptions::new(bump, n);
            let result = emtd3::pretrained::tune(&mut lp, &policy, &o).or_else(|e| match e {
                emtd3::Emtd3Error::Plant(PlantError::InvalidParameter { name: "bump test drift", .. }) => {
                    let hint = "the policy needs a plant that settles after a bump; --method autotune does not";
                    fail("--method", "pretrained", format!("{e} ({hint})"))
                }
                e => fail("--method", "pretrained", e),
            })?;
            if !result.outside_family.is_empty() {
                eprintln!(
                    "warning: the bump test is unlike the policy's training plants ({} of its features outside their range): \
                     its gains are an extrapolation; compare with --method autotune",
                    result.outside_family.len()
                );
            }
            ("pretrained", result.best.gains, result.best.ise, result.experiments.len())
        }
        Method::Emtd3 | Method::Td3 | Method::Sac => {
            let mut cfg = TuneConfig { interactions: budget, ..TuneConfig::tuned_for_paper_loop() };
            cfg.agent.algorithm = match method {
                Method::Td3 => Algorithm::Td3,
                Method::Sac => Algorithm::Sac,
                _ => cfg.agent.algorithm,
            };
            let r = emtd3::tune_with_progress(&lp, &b, &cfg, seed, |pr| bar.set_position(pr.interaction))
                .or_else(|e| fail("--method/--budget", format!("{} {budget}", cfg.agent.algorithm.name()), e))?;
            (cfg.agent.algorithm.name(), r.gains, r.ise, r.explored.len())
        }
        Method::NelderMead => {
            let (lo, hi) = (b.low(), b.high());
            // From the box centre, a tenth of the box (any positive step along a fixed axis).
            let step: [f64; 3] = core::array::from_fn(|i| (0.1 * (hi[i] - lo[i])).max(1e-9));
            let runs = search_loop(&mut lp, &b, b.centre(), step, n)?;
            let best = best_of(&runs)?;
            ("nelder-mead", best.gains, best.ise, runs.len())
        }
        Method::Random => {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let (lo, hi) = (b.low(), b.high());
            let mut best = (f64::INFINITY, b.gains(b.centre())?);
            // Drawn in order, run 1024 at a time in SIMD lanes (the same ISEs as one by one).
            let (mut gains, mut ise) = (Vec::with_capacity(1024), vec![0.0; 1024]);
            let mut done = 0;
            while done < n {
                gains.clear();
                for _ in 0..(n - done).min(1024) {
                    let x: [f64; 3] =
                        core::array::from_fn(|i| if hi[i] > lo[i] { rng.random_range(lo[i]..=hi[i]) } else { lo[i] });
                    gains.push(b.gains(x)?);
                }
                lp.ise_batch(&gains, f64::INFINITY, &mut ise[..gains.len()])?;
                for (g, &v) in gains.iter().zip(&ise) {
                    if v < best.0 {
                        best = (v, *g);
                    }
                }
                done += gains.len();
                bar.set_position(done as u64);
            }
            ("random", best.1, best.0, n)
        }
    };
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let v = json!({"method": name, "kp": gains.kp(), "ti": gains.ti(), "td": gains.td(), "ise": ise, "runs": runs, "seconds": seconds});
    print(a.json, v, || {
        out!("{name}: {gains:.4}");
        out!("ISE {ise:.6} after {runs} closed-loop runs ({seconds:.2} s)");
    });
    plot(a, &mut lp, &[(name, gains)])
}
