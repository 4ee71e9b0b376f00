//! `emtd3`: a command-line PID tuner for any transfer function or recorded bump test.
//!
//! ```text
//! emtd3 rules    --tf "0.3/(25s^2+10s+1)" --delay 10
//! emtd3 optimum  --tf "(1-0.5s)/(s+1)^3" --dt 0.1 --samples 300 --json
//! emtd3 optimum  --tf "1/(10s+1)" --delay 1 --objective load --ms 1.6
//! emtd3 margins  --tf "1/(10s+1)" --delay 1 --kp 5 --ti 8 --td 0.4
//! emtd3 tradeoff --tf "1/(10s+1)" --delay 1 --objective both
//! emtd3 tune     --tf "1/(s+1)^4" --method autotune --budget 10
//! emtd3 tune     --tf "2/((30s+1)(8s+1))" --delay 6 --method pretrained --budget 3
//! emtd3 identify --step-data bump.csv
//! emtd3 identify --tf "1/(s+1)^4" --relay --json
//! emtd3 tune     --tf "1/(s(1+s))" --delay 1 --dt 0.05 --samples 800 --method autotune --start relay
//! ```
//!
//! Gains are ideal-form, τI and τD in seconds (the integral is `Σ e Δt`). Every bad argument is
//! one line on stderr naming the flag, and exit status 2.

mod robust;
mod tf_parse;

// `println!` that ends quietly (status 0) when stdout is closed (`emtd3 step ... | head`)
// instead of panicking on the broken pipe, and reports any other write error (status 2).
use emtd3_lab::out;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand, ValueEnum};
use emtd3::{Algorithm, TuneConfig};
use pid_plant::{
    ClosedLoop, DelayRounding, DerivativeFilter, DerivativeOn, DiscretePlant, Discretisation, GainBox, Gains,
    MAX_HORIZON, Metrics, PidOptions, PlantError, Profile, Saturation, Trajectory, TransferFunction,
};
use pid_tune::identify::{Fit, Model, StepResponse, identify, model_for_rule};
use pid_tune::relay::{RelayOptions, UltimatePoint, UltimateRule, relay_test};
use pid_tune::tuning::{Fopdt, Reduction, Rule, Sopdt};
use pid_tune::{
    AutotuneOptions, Grid, OptimumSearch, TuneError, autotune, benchmark::sampling_for, benchmark::time_scale, best_of,
    find_optimum, search_loop,
};
use rand::{RngExt, SeedableRng};
use serde_json::json;

/// A PID tuner for any plant: classical rules, the ISE optimum, bump-test identification,
/// autotune, and EMTD3 (entropy-maximising TD3). Gains are ideal form; τI, τD in seconds.
///
/// The controller simulated is u_n = Kp (e_n + Σ_{k≤n} e_k Δt/τI) + D_n, e = r − y, with the
/// derivative D_n = a D_{n−1} − Kp τD (1 − a)(y_n − y_{n−1})/Δt, a = T_f/(T_f + Δt),
/// T_f = τD/N (--derivative measurement --filter 10, the defaults: what most industrial
/// controllers run), the output clamped to [--u-min, --u-max] while the sum keeps integrating.
/// The paper's form is --derivative error --filter 0: D_n = Kp τD (e_n − e_{n−1})/Δt with
/// e_{−1} = 0 (a kick at t = 0). The loop starts at rest with a setpoint step at t = 0.
/// Every ISE, IAE and ITAE printed is an integral in seconds, by the rectangle rule: Σ e² Δt,
/// Σ |e| Δt, Σ t|e| Δt (at Δt = 1 s the paper's sums).
///
/// `optimum` and `tradeoff` minimise setpoint IAE plus load IAE by default (--objective both)
/// under Ms ≤ 1.6 (--robustness balanced); the paper's problem is --objective ise
/// --robustness none.
///
/// Without --dt and --samples the loop samples at T/40 for twenty time scales T (T: the sum of
/// the plant's lags and dead time less its zeros' leads, or of its poles' 1/|p| for a lightly
/// damped or unstable plant), the rule of the benchmark batch; give both for your controller's
/// sampling. The plant must be direct-acting (positive
/// gain); for a reverse-acting one tune −G and run the controller reverse-acting.
#[derive(Parser)]
#[command(name = "emtd3", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The plant and the loop, shared by every command.
#[derive(Args, Clone)]
struct LoopArgs {
    /// The plant as "NUM/DEN", polynomials in s: "0.3/(25s^2+10s+1)", "(1-0.5s)/(s+1)^3"
    /// (dead time apart, with --delay). A negative gain is a reverse-acting loop: see `emtd3
    /// --help`.
    #[arg(long, value_name = "NUM/DEN", allow_hyphen_values = true)]
    tf: Option<String>,
    /// Numerator coefficients, highest power first (with --den instead of --tf).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "C,C,...")]
    num: Option<Vec<f64>>,
    /// Denominator coefficients, highest power first.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "C,C,...")]
    den: Option<Vec<f64>>,
    /// Dead time in seconds (a whole number of sampling intervals) [default: 0].
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    delay: Option<f64>,
    /// A recorded bump test: CSV with columns t,u,y (t in seconds, evenly spaced; u steps once,
    /// noise within a tenth of the step around its levels; a header row is skipped). The loop then works in deviations
    /// from the record's starting point: --setpoint, --u-min and --u-max are changes from the
    /// y and u before the step.
    #[arg(long, value_name = "FILE.csv")]
    step_data: Option<PathBuf>,
    /// Sampling interval in seconds [default: the bump test's with --step-data, else T/40,
    /// shortened so that the dead time is a whole number of samples; T is the plant's time
    /// scale, see `emtd3 --help`].
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f64>,
    /// Closed-loop run length in samples [default: 20 T / Δt, twenty time scales].
    #[arg(long, allow_negative_numbers = true)]
    samples: Option<usize>,
    /// Setpoint step from rest [default: 1].
    #[arg(long, allow_hyphen_values = true)]
    setpoint: Option<f64>,
    /// Lower actuator limit (default: −10 × the steady input the setpoint needs).
    #[arg(long, allow_hyphen_values = true)]
    u_min: Option<f64>,
    /// Upper actuator limit (default: +10 × the steady input the setpoint needs).
    #[arg(long, allow_hyphen_values = true)]
    u_max: Option<f64>,
    /// Gain box of optimum and tune, "KP_MAX,TI_MAX,TD_MAX" or "lo:hi,lo:hi,lo:hi" [default:
    /// Kp ≤ 4T/(K θe), τI ≤ 2T (10T integrating), τD ≤ T, with T the plant's time scale (see
    /// `emtd3 --help`), K its gain (K'T if integrating) and θe the dead time of its half-rule
    /// SOPDT (IPDT, underdamped) model, at least Δt and T/100].
    #[arg(long = "box", value_name = "BOX", allow_hyphen_values = true)]
    gain_box: Option<String>,
    /// What the derivative acts on: the measurement (no kick when the setpoint steps, what most
    /// industrial controllers do) or the error (the paper's form).
    #[arg(long, value_enum, default_value_t = Derivative::Measurement)]
    derivative: Derivative,
    /// The derivative filter's N, T_f = τD/N (0: unfiltered, the paper's form).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true, value_name = "N")]
    filter: f64,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    json: bool,
    /// Write the step responses (y and u) as PNG and SVG into this folder.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

/// What the derivative acts on (`--derivative`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Derivative {
    /// −dy/dt: no kick on setpoint steps.
    Measurement,
    /// de/dt: the paper's form.
    Error,
}

/// The controller's options of the arguments.
fn pid_options(a: &LoopArgs) -> Result<PidOptions, Failure> {
    if !(a.filter.is_finite() && a.filter >= 0.0) {
        return fail("--filter", num(a.filter), "the derivative filter's N (T_f = τD/N): a number > 0, or 0 for none");
    }
    Ok(PidOptions {
        derivative_on: match a.derivative {
            Derivative::Measurement => DerivativeOn::Measurement,
            Derivative::Error => DerivativeOn::Error,
        },
        derivative_filter: (a.filter > 0.0).then_some(DerivativeFilter::Ratio(a.filter)),
        ..PidOptions::default()
    })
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
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    cycles: Option<usize>,
    /// The relay test's time limit in samples [default: 20 × --samples].
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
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
    /// ISE, IAE, ITAE (integrals), overshoot, settling time and margins of given gains.
    Evaluate {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        gains: GainArgs,
    },
    /// The optimal gains in the box (a grid, then Nelder–Mead) for --objective (default: setpoint
    /// IAE plus load IAE) under a robustness spec (default: Ms ≤ 1.6), with their margins;
    /// --objective ise --robustness none is the paper's problem.
    Optimum {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        robust: robust::RobustArgs,
        /// Grid points (spread over the box), before the Nelder–Mead polish [default: 40000;
        /// 1000000 for the paper's problem, --objective ise --robustness none].
        #[arg(long, allow_negative_numbers = true)]
        grid_points: Option<usize>,
    },
    /// The loop's robustness margins with given gains: Ms, Mt, gain margin, phase margin, delay
    /// margin, Mks, bandwidth, of the exact discrete loop.
    Margins {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        gains: GainArgs,
    },
    /// The trade-off curve: the constrained optimum's objective for each Ms bound, the Pareto
    /// front between performance and robustness.
    Tradeoff {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        robust: robust::RobustArgs,
        /// The Ms bounds.
        #[arg(long, value_delimiter = ',', default_value = "1.2,1.4,1.6,1.8,2.0,2.2,2.4", value_name = "MS,MS,...")]
        ms_values: Vec<f64>,
        /// Grid points of each constrained optimum.
        #[arg(long, default_value_t = 40_000, allow_negative_numbers = true)]
        grid_points: usize,
    },
    /// The reduced model and every classical rule that applies, with its objective and margins
    /// (and SIMC with τc tuned to the spec's Ms).
    Rules {
        #[command(flatten)]
        lp: LoopArgs,
        #[command(flatten)]
        robust: robust::RobustArgs,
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
        #[arg(long, default_value_t = 20, allow_negative_numbers = true)]
        budget: u64,
        /// What autotune identifies the plant from.
        #[arg(long, value_enum, default_value_t = StartWith::Bump)]
        start: StartWith,
        #[command(flatten)]
        relay_args: RelayArgs,
        /// Seed of the RL methods and random search [default: 0].
        #[arg(long, allow_negative_numbers = true)]
        seed: Option<u64>,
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
    let value = value.to_string();
    if value.is_empty() {
        Err(Failure(format!("{flag}: {why}")))
    } else {
        Err(Failure(format!("{flag} {value}: {why}")))
    }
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

/// The plant as the user gave it (a transfer function, or a model identified from a bump test)
/// and the loop's sampling.
struct Plant {
    tf: TransferFunction,
    fits: Option<Vec<Fit>>,
    /// The loop's sampling interval (s).
    dt: f64,
    /// The run's length (samples).
    samples: usize,
    /// The plant's time scale `T` (`benchmark::time_scale`): the sampling's, the box's and the
    /// actuator limits'.
    t: f64,
    /// Warnings on the sampling, printed once the loop is built.
    warnings: Vec<String>,
    /// The flag and value the plant came from, for errors about it.
    source: (&'static str, String),
}

/// `x` for a message: exponent notation where the digits would run on (`1e300`, not 301 digits).
fn num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e15).contains(&x.abs()) { format!("{x:e}") } else { format!("{x}") }
}

fn plant(a: &LoopArgs) -> Result<Plant, Failure> {
    let (tf, fits, data_dt, source) = match &a.step_data {
        Some(path) => {
            let given = [(a.tf.is_some(), "--tf"), (a.num.is_some(), "--num"), (a.den.is_some(), "--den")];
            // (Refused here for every command, `identify --step-data` included.)
            if let Some((_, flag)) = given.iter().find(|(g, _)| *g) {
                return fail(
                    "--step-data",
                    path.display(),
                    format!("give either a plant ({flag}) or bump-test data, not both"),
                );
            }
            if let Some(delay) = a.delay {
                return fail("--delay", num(delay), "the bump test's model has its own dead time; leave --delay out");
            }
            let data = read_step_data(path)?;
            let fits = identify(&data).or_else(|e| fail("--step-data", path.display(), e))?;
            let tf = fits[0].model.transfer_function().or_else(|e| fail("--step-data", path.display(), e))?;
            if tf_gain(&tf) < 0.0 {
                return fail(
                    "--step-data",
                    path.display(),
                    format!(
                        "the bump test's gain is negative ({} per unit of u): a reverse-acting loop, which the \
                         tuners do not take; negate the y column (and --setpoint), tune that, and run the controller \
                         reverse-acting (e = y - r)",
                        num(tf_gain(&tf))
                    ),
                );
            }
            (tf, Some(fits), Some(data.dt()), ("--step-data", path.display().to_string()))
        }
        None => {
            let (num_c, den_c) = match (&a.tf, &a.num, &a.den) {
                (Some(t), None, None) => tf_parse::parse(t).or_else(|e| fail("--tf", format!("{t:?}"), e))?,
                (None, Some(n), Some(d)) => (n.clone(), d.clone()),
                (None, Some(_), None) | (None, None, Some(_)) => {
                    return fail("--num/--den", "", "give both --num and --den");
                }
                (None, None, None) => {
                    return fail(
                        "--tf",
                        "(missing)",
                        "give the plant: --tf \"NUM/DEN\", --num/--den, or --step-data FILE.csv",
                    );
                }
                _ => return fail("--tf", "", "give either --tf or --num/--den, not both"),
            };
            let what = || match &a.tf {
                Some(t) => ("--tf", format!("{t:?}")),
                None => ("--num/--den", format!("{num_c:?}/{den_c:?}")),
            };
            let tf = TransferFunction::new(&num_c, &den_c).or_else(|e| fail(what().0, what().1, e))?;
            let delay = a.delay.unwrap_or(0.0);
            let tf = tf.with_dead_time(delay).or_else(|e| fail("--delay", num(delay), e))?;
            if tf_gain(&tf) < 0.0 {
                let (flag, text) = what();
                return fail(
                    flag,
                    text,
                    "the plant's gain is negative: a reverse-acting loop, which the tuners do not take; tune -G \
                     (the numerator's sign flipped) with the actuator range flipped (--u-min -U_MAX --u-max \
                     -U_MIN), and run the controller reverse-acting (e = y - r)",
                );
            }
            let source = what();
            (tf, None, None, source)
        }
    };
    // The loop's sampling: the user's, else the bump test's Δt, else the benchmark batch's rule
    // (Δt = T/40, twenty time scales).
    let t = time_scale(&tf);
    let dt = match (a.dt, data_dt) {
        (Some(dt), _) => check_dt(dt)?,
        (None, Some(dt)) => dt,
        (None, None) => sampling_for(t, tf.dead_time()).map(|(dt, _)| dt).or_else(|e| {
            let theta = tf.dead_time();
            if theta > 0.0 && theta < t / 40.0 {
                // The default Δt shrank to the dead time: the dead time is the cause.
                fail(
                    "--delay",
                    num(theta),
                    format!(
                        "a dead time this short against the plant's time scale (T = {} s) shrinks the default \
                         sampling (T/40, shortened to divide the dead time) until the run's {e}; give --dt SECONDS \
                         and --samples N, or leave out a dead time shorter than the sampling interval",
                        num(t)
                    ),
                )
            } else {
                fail("--dt", "(default)", format!("{e}; give --dt SECONDS and --samples N"))
            }
        })?,
    };
    let default_run = (20.0 * t / dt).round();
    let samples = match a.samples {
        Some(n) => n,
        None if t.is_finite() && t > 0.0 && (1.0..=MAX_HORIZON as f64).contains(&default_run) => default_run as usize,
        None => {
            return fail(
                "--samples",
                "(default)",
                format!(
                    "twenty time scales (T = {} s) at Δt = {} s are {} samples; give --samples N",
                    num(t),
                    num(dt),
                    num(default_run)
                ),
            );
        }
    };
    let mut warnings = Vec::new();
    if t.is_finite() && t > 0.0 {
        let run = samples as f64 * dt;
        if run < 5.0 * t {
            warnings.push(format!(
                "the run ({samples} samples of {} s, {} s) is shorter than five of the plant's time scale \
                 (T = {} s): gains tuned on it need not settle after it; twenty (the default) are --samples {}",
                num(dt),
                num(run),
                num(t),
                num(default_run)
            ));
        }
        if dt > t / 10.0 {
            warnings.push(format!(
                "Δt = {} s is more than a tenth of the plant's time scale (T = {} s): the sampled loop is far \
                 from the continuous one; about T/40 is --dt {}",
                num(dt),
                num(t),
                num(t / 40.0)
            ));
        }
    }
    if let Some(t) = a.tf.as_deref().filter(|t| tf_parse::bare_sum_beside_slash(t)) {
        warnings.push(format!(
            "--tf {t:?} reads as ({})/({}): NUM/DEN divides the whole of one side by the whole of the other; \
             parenthesise each side to say so, or write the sum you mean over one denominator",
            tf_parse::poly_text(tf.numerator()),
            tf_parse::poly_text(tf.denominator())
        ));
    }
    Ok(Plant { tf, fits, dt, samples, t, warnings, source })
}

/// The plant's low-frequency gain: `N(0)/D(0)`, or for a plant with poles or zeros at the origin
/// the ratio of the lowest non-zero coefficients (`K'` of an integrating plant); for a plant
/// without poles in the right half-plane its sign is the loop's direction of action. An unstable
/// plant gives `NaN` (its `N(0)/D(0)` says nothing of the direction: `1/(s − 1)` is direct-acting).
fn tf_gain(tf: &TransferFunction) -> f64 {
    if tf.poles().iter().any(|&(re, _)| re > 0.0) {
        return f64::NAN;
    }
    let low = |p: &[f64]| p.iter().rev().copied().find(|&c| c != 0.0).unwrap_or(0.0);
    low(tf.numerator()) / low(tf.denominator())
}

fn check_dt(dt: f64) -> Result<f64, Failure> {
    if dt.is_finite() && dt > 0.0 { Ok(dt) } else { fail("--dt", num(dt), "a sampling interval > 0 seconds") }
}

fn read_step_data(path: &PathBuf) -> Result<StepResponse, Failure> {
    let text = std::fs::read_to_string(path).or_else(|e| fail("--step-data", path.display(), e))?;
    let (mut t, mut u, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let nums: Option<Vec<f64>> = cols.iter().map(|c| c.parse::<f64>().ok()).collect();
        match nums {
            Some(v) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => {
                t.push(v[0]);
                u.push(v[1]);
                y.push(v[2]);
            }
            Some(v) if v.len() == 3 => {
                return fail("--step-data", path.display(), format!("line {}: t,u,y must be finite numbers", k + 1));
            }
            None if k == 0 => {} // a header
            _ => return fail("--step-data", path.display(), format!("line {}: expected three numbers t,u,y", k + 1)),
        }
    }
    StepResponse::from_samples(&t, &u, &y).or_else(|e| fail("--step-data", path.display(), e))
}

/// Flags the command does not use: an error naming the first one given, with `why`.
fn unused(flags: &[(bool, &str)], why: &str) -> Result<(), Failure> {
    match flags.iter().find(|(given, _)| *given) {
        Some((_, flag)) => fail(flag, "", why),
        None => Ok(()),
    }
}

/// The steady input the setpoint needs (or, integrating, the input that moves y by the setpoint
/// in one time scale): the default actuator limits are ten times it either way.
fn steady_input(p: &Plant, setpoint: f64) -> f64 {
    let t = p.t.max(p.dt);
    match Reduction::of(&p.tf) {
        Ok(r) if r.integrating => setpoint / (r.gain * t),
        Ok(r) => setpoint / r.gain,
        Err(_) => p.tf.dc_gain().filter(|g| *g != 0.0).map_or(setpoint, |g| setpoint / g),
    }
    .abs()
    .max(f64::MIN_POSITIVE)
}

/// The loop of the arguments.
fn closed_loop(a: &LoopArgs, p: &Plant) -> Result<ClosedLoop, Failure> {
    let dt = p.dt;
    let rounding = if p.fits.is_some() { DelayRounding::Nearest } else { DelayRounding::Exact };
    let discrete = DiscretePlant::new(&p.tf, dt, Discretisation::Zoh, rounding).or_else(|e| match e {
        PlantError::FractionalDeadTime { dead_time, dt, .. } => fail(
            "--delay",
            num(dead_time),
            format!("not a whole number of --dt {} s samples; give a multiple of --dt", num(dt)),
        ),
        PlantError::TooLarge { .. } => fail("--delay", num(a.delay.unwrap_or(0.0)), e),
        e @ (PlantError::InvalidParameter { name: "model order", .. } | PlantError::InvalidSamplingInterval { .. }) => {
            fail(p.source.0, &p.source.1, format!("at Δt = {} s: {e}", num(dt)))
        }
        e => fail(p.source.0, &p.source.1, format!("at Δt = {} s: {e} (a smaller --dt may do)", num(dt))),
    })?;
    let setpoint = a.setpoint.unwrap_or(1.0);
    let u1 = steady_input(p, setpoint);
    let (u_min, u_max) = (a.u_min.unwrap_or(-10.0 * u1), a.u_max.unwrap_or(10.0 * u1));
    if a.u_min.is_none() && !u_min.is_finite() || a.u_max.is_none() && !u_max.is_finite() {
        return fail(
            "--setpoint",
            num(setpoint),
            "the default actuator limits, ±10 × the steady input it needs, are not finite; give --u-min and --u-max",
        );
    }
    let sat = Saturation::new(u_min, u_max)
        .or_else(|e| fail("--u-min/--u-max", format!("{}, {}", num(u_min), num(u_max)), e))?;
    let sp = Profile::constant(setpoint).or_else(|e| fail("--setpoint", num(setpoint), e))?;
    let lp = ClosedLoop::new(discrete, sat, pid_options(a)?, sp, p.samples).or_else(|e| match e {
        PlantError::TooLarge { .. } | PlantError::ZeroHorizon => fail("--samples", p.samples, e),
        e => fail(p.source.0, &p.source.1, e),
    })?;
    for w in &p.warnings {
        eprintln!("warning: {w}");
    }
    Ok(lp)
}

/// The gain box of the arguments: `--box`, or the benchmark batch's rule (with the plant's time
/// scale for its residence time, the same but for a lightly damped or unstable plant).
fn gain_box(a: &LoopArgs, p: &Plant) -> Result<GainBox, Failure> {
    if let Some(text) = &a.gain_box {
        return parse_box(text);
    }
    let t = p.t.max(p.dt);
    pid_tune::benchmark::gain_box(&p.tf, t, p.dt).or_else(|e| match e {
        TuneError::NotReducible { .. } => fail(
            "--box",
            "(default)",
            format!("{e}: this plant has no half-rule model to size a box from; give --box KP_MAX,TI_MAX,TD_MAX"),
        ),
        e => fail("--box", "(default)", format!("{e}; give --box KP_MAX,TI_MAX,TD_MAX")),
    })
}

/// Gains on an edge of the box that `--box` could move: a gain at its top, or at a bottom above
/// 0 (`τD = 0` is a PI controller, `Kp = 0` no control: no box reaches below them). `τI` at its
/// floor is `"τI floor"`: no box goes lower, but the floor being best says the loop is not
/// what the plant needs (see [`warn_edges`]).
fn box_edges(b: &GainBox, g: Gains) -> Vec<&'static str> {
    let (x, lo, hi) = (g.to_array(), b.low(), b.high());
    let mut edges = Vec::new();
    for (i, name) in ["Kp", "τI", "τD"].into_iter().enumerate() {
        // Within rounding of the edge (a gain read back from the controller's coefficients).
        let tol = 1e-9 * (hi[i] - lo[i]);
        if hi[i] > lo[i] && (x[i] >= hi[i] - tol || lo[i] > 0.0 && x[i] <= lo[i] + tol) {
            edges.push(name);
        }
    }
    if hi[1] > lo[1] && lo[1] < b.ti_floor() && x[1] <= b.ti_floor() {
        edges.push("τI floor");
    }
    edges
}

/// Warnings on stderr when `g` lies on an edge of the box (see [`box_edges`]).
fn warn_edges(b: &GainBox, g: Gains) {
    let all = box_edges(b, g);
    if all.contains(&"τI floor") {
        eprintln!(
            "warning: τI is at its floor ({} s): the fastest integral the box allows is the best, which a run \
             too short for the plant (--samples) or too coarse a sampling (--dt) can cause",
            num(b.ti_floor())
        );
    }
    let edges: Vec<&str> = all.into_iter().filter(|e| *e != "τI floor").collect();
    if !edges.is_empty() {
        let (lo, hi) = (b.low(), b.high());
        eprintln!(
            "warning: {} on the box's edge (Kp ∈ [{}, {}], τI ∈ [{}, {}] s, τD ∈ [{}, {}] s): better gains may lie \
             outside it; widen --box and run again",
            edges.join(", "),
            num(lo[0]),
            num(hi[0]),
            num(lo[1]),
            num(hi[1]),
            num(lo[2]),
            num(hi[2])
        );
    }
}

/// The box, for the tables.
fn box_line(b: &GainBox) -> String {
    let (lo, hi) = (b.low(), b.high());
    format!(
        "box       Kp ∈ [{:.4}, {:.4}], τI ∈ [{:.4}, {:.4}] s, τD ∈ [{:.4}, {:.4}] s",
        lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
    )
}

/// A spinner on stderr while a search that reports no progress works (none with --json or
/// when stderr is not a terminal).
fn spinner(json: bool, message: String) -> indicatif::ProgressBar {
    if !json && std::io::stderr().is_terminal() {
        let s = indicatif::ProgressBar::new_spinner();
        s.set_message(message);
        s.enable_steady_tick(std::time::Duration::from_millis(100));
        s
    } else {
        indicatif::ProgressBar::hidden()
    }
}

/// The loop's sampling, for the tables.
fn loop_line(lp: &ClosedLoop) -> String {
    let (dt, n) = (lp.dt(), lp.horizon());
    format!("loop      Δt {} s, {n} samples ({} s)", num(dt), num(dt * n as f64))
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
    Gains::new(g.kp, g.ti, g.td)
        .or_else(|e| fail("--kp/--ti/--td", format!("{}, {}, {}", num(g.kp), num(g.ti), num(g.td)), e))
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
        // A diverging run is plotted up to where it diverged (its record ends there).
        match lp.simulate(*g, &mut traj) {
            Ok(_) | Err(PlantError::Diverged { .. }) => {}
            Err(e) => return Err(e.into()),
        }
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

/// One run of the arguments' loop with their gains.
struct Run {
    /// The plant's model (the identified one for `--step-data`).
    model: TransferFunction,
    lp: ClosedLoop,
    gains: Gains,
    traj: Trajectory,
    /// `+∞` if the run diverged (the record then ends where it did).
    ise: f64,
    /// The sample at which it diverged.
    diverged_at: Option<usize>,
}

fn run_once(a: &LoopArgs, g: &GainArgs, command: &str) -> Result<Run, Failure> {
    unused(
        &[(a.gain_box.is_some(), "--box")],
        &format!("{command} runs the gains given; a box is for optimum and tune"),
    )?;
    let p = plant(a)?;
    let mut lp = closed_loop(a, &p)?;
    let gains = gains(g)?;
    let mut traj = Trajectory::with_capacity(lp.horizon());
    let (ise, diverged_at) = match lp.simulate(gains, &mut traj) {
        Ok(ise) => (ise * lp.dt(), None),
        Err(PlantError::Diverged { sample, .. }) => (f64::INFINITY, Some(sample)),
        Err(e) => return fail("--kp/--ti/--td", gains, e),
    };
    if let Some(n) = diverged_at {
        eprintln!(
            "warning: the loop diverged at sample {n} (t = {} s): these gains make it unstable",
            num(n as f64 * lp.dt())
        );
    }
    Ok(Run { model: p.tf, lp, gains, traj, ise, diverged_at })
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Evaluate { lp: a, gains: g } => {
            let Run { mut lp, gains: g, traj, ise, diverged_at, .. } = run_once(&a, &g, "evaluate")?;
            let m = Metrics::from_trajectory(&traj, lp.dt());
            let margins = robust::margins_of(&lp, g);
            let v = json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise, "iae": m.iae, "itae": m.itae,
                           "margins": robust::margins_json(margins.as_ref()),
                           "overshoot": m.overshoot, "settling_time": m.settling_time, "diverged_at": diverged_at,
                           "dt": lp.dt(), "samples": lp.horizon()});
            print(a.json, v, || {
                out!("{}", loop_line(&lp));
                out!("gains           {g:.4}");
                if let Some(n) = diverged_at {
                    out!(
                        "diverged        at sample {n} (t = {} s): the figures below are of the run up to it",
                        num(n as f64 * lp.dt())
                    );
                }
                out!("ISE  Σ e² Δt    {ise:.6}");
                out!("IAE  Σ |e| Δt   {:.6}", m.iae);
                out!("ITAE Σ t|e| Δt  {:.6}", m.itae);
                out!("overshoot       {:.2} %", 100.0 * m.overshoot);
                out!("settling time   {}", m.settling_time.map_or("not settled".into(), |t| format!("{t:.2} s")));
                out!("margins         {}", robust::margins_short(margins.as_ref()));
            });
            plot(&a, &mut lp, &[("gains", g)])
        }
        Command::Step { lp: a, gains: g } => {
            let Run { mut lp, gains: g, traj, ise, diverged_at, .. } = run_once(&a, &g, "step")?;
            let t: Vec<f64> = (0..traj.len()).map(|n| n as f64 * lp.dt()).collect();
            let v = json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise, "diverged_at": diverged_at,
                           "t": t, "y": traj.y, "u": traj.u});
            print(a.json, v, || {
                out!("{:>10} {:>12} {:>12}", "t (s)", "y", "u");
                for n in 0..traj.len() {
                    out!("{:>10.3} {:>12.6} {:>12.6}", t[n], traj.y[n], traj.u[n]);
                }
            });
            plot(&a, &mut lp, &[("gains", g)])
        }
        Command::Optimum { lp: a, robust: r, grid_points } if !r.is_paper_problem() => {
            robust::constrained_optimum(&a, &r, grid_points)
        }
        Command::Optimum { lp: a, grid_points, robust: r } => {
            if let Some(load) = r.load {
                return fail("--load", num(load), "is the load step of --objective load or both; add one of them");
            }
            let grid_points = grid_points.unwrap_or(1_000_000);
            let p = plant(&a)?;
            let mut lp = closed_loop(&a, &p)?;
            let b = gain_box(&a, &p)?;
            let start = Instant::now();
            let search = OptimumSearch { grid: Grid::Points(grid_points), ..OptimumSearch::default() };
            let spinner = spinner(a.json, format!("searching {grid_points} grid points"));
            let opt = find_optimum(&lp, &b, &search).or_else(|e| fail("--grid-points", grid_points, e));
            spinner.finish_and_clear();
            let opt = opt?;
            let seconds = start.elapsed().as_secs_f64();
            let m = robust::margins_of(&lp, opt.gains);
            if opt.gains.kp() == 0.0 {
                eprintln!("warning: the best gains are Kp = 0, no control at all: widen --box");
            } else {
                warn_edges(&b, opt.gains);
            }
            if m.as_ref().is_some_and(|m| !m.stable) {
                eprintln!(
                    "warning: the ISE optimum closes an unstable linear loop: it stays bounded only through the \
                     actuator's limits (or the run is too short to show it); a spec (--robustness balanced) keeps it stable"
                );
            }
            let ise = opt.ise * lp.dt();
            let v = json!({"kp": opt.gains.kp(), "ti": opt.gains.ti(), "td": opt.gains.td(), "ise": ise,
                           "objective": {"kind": "ise", "value": ise},
                           "margins": robust::margins_json(m.as_ref()),
                           "evaluations": opt.evaluations, "seconds": seconds, "grid_points": opt.grid_points,
                           "box": {"low": b.low(), "high": b.high()}, "at_box_edge": box_edges(&b, opt.gains),
                           "dt": lp.dt(), "samples": lp.horizon()});
            print(a.json, v, || {
                out!("{}", loop_line(&lp));
                out!("{}", box_line(&b));
                out!("optimum   {:.4}", opt.gains);
                out!("ISE       {ise:.6}  (Σ e² Δt)");
                out!("margins   {}", robust::margins_short(m.as_ref()));
                out!(
                    "{} closed-loop runs ({} grid points, most stopped early past the best ISE so far) in {seconds:.2} s",
                    opt.evaluations,
                    opt.grid_points
                );
            });
            plot(&a, &mut lp, &[("optimum", opt.gains)])
        }
        Command::Margins { lp: a, gains: g } => {
            unused(
                &[
                    (a.samples.is_some(), "--samples"),
                    (a.setpoint.is_some(), "--setpoint"),
                    (a.u_min.is_some(), "--u-min"),
                    (a.u_max.is_some(), "--u-max"),
                ],
                "the margins are of the linear loop: no run, no setpoint, no actuator limits",
            )?;
            let Run { model, lp, gains: g, .. } = run_once(&a, &g, "margins")?;
            let m = lp.margins(g).or_else(|e| fail("--tf/--num/--step-data", "", e))?;
            // The continuous-time model under the continuous PID: what a textbook or another
            // tool reports for the model, beside the sampled loop's exact margins.
            let continuous = model.margins(g, lp.options().derivative_filter);
            let continuous_json = match &continuous {
                Ok(c) => robust::margins_json(Some(c)),
                Err(e) => json!({"error": e.to_string()}),
            };
            print(
                a.json,
                json!({"kp": g.kp(), "ti": g.ti(), "td": g.td(), "margins": robust::margins_json(Some(&m)),
                                 "dt": lp.dt(), "continuous_margins": continuous_json}),
                || {
                    // The linear loop has no run length: its sampling alone.
                    out!("loop      Δt {} s", num(lp.dt()));
                    out!("gains           {g:.4}");
                    robust::print_margins(&m);
                    match &continuous {
                        Ok(c) => out!(
                            "continuous model (the continuous PID, no sampling): {}",
                            robust::margins_short(Some(c))
                        ),
                        Err(e) => out!("continuous model: no margins ({e})"),
                    }
                },
            );
            match &a.plot {
                Some(dir) => robust::plot_margins(dir, &lp, g, &m),
                None => Ok(()),
            }
        }
        Command::Tradeoff { lp: a, robust: r, ms_values, grid_points } => {
            robust::tradeoff(&a, &r, &ms_values, grid_points)
        }
        Command::Rules { lp: a, robust: r } => {
            unused(
                &[(a.gain_box.is_some(), "--box")],
                "rules prints each rule's own gains; a box is for optimum and tune",
            )?;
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
        Command::Tune { lp: a, method, budget, seed, start, relay_args } => {
            tune(&a, method, budget, seed, start, &relay_args)
        }
    }
}

/// The model `rule` reads: with a bump test, the fit `model_for_rule` picks for it; else the
/// plant, with at least half an interval of delay (Skogestad's rule for digital control: a
/// sampled loop has it, and a delay-free plant gets it so that every rule applies).
fn rule_model(p: &Plant, rule: Rule) -> Result<TransferFunction, TuneError> {
    match &p.fits {
        Some(fits) => model_for_rule(fits, rule, p.dt),
        None if p.tf.dead_time() < p.dt / 2.0 => Ok(p.tf.clone().with_dead_time(p.dt / 2.0)?),
        None => Ok(p.tf.clone()),
    }
}

/// The rules' table: name, gains, the objective (or ISE, Σ e²) and the margins, or the reason a
/// rule does not apply; a rule that misses the spec is marked.
fn print_rules(rules: &[serde_json::Value]) {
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

/// Whether a fit explains enough of the response to be a model at all
/// ([`pid_tune::identify::MIN_R_SQUARED`]); the others are listed, flagged, for comparison.
fn is_model(f: &Fit) -> bool {
    f.r_squared >= pid_tune::identify::MIN_R_SQUARED
}

fn fits_json(fits: &[Fit]) -> Vec<serde_json::Value> {
    fits.iter()
        .map(|f| {
            json!({"model": f.model.name(), "params": model_json(&f.model), "rmse": f.rmse, "r_squared": f.r_squared,
                   "is_model": is_model(f)})
        })
        .collect()
}

fn print_fits(fits: &[Fit]) {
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
fn relay_failure<T>(o: &RelayOptions, e: TuneError) -> Result<T, Failure> {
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
    seed: Option<u64>,
    start_with: StartWith,
    r: &RelayArgs,
) -> Result<(), Failure> {
    if matches!(start_with, StartWith::Relay) && !matches!(method, Method::Autotune) {
        return fail("--start", "relay", "only --method autotune starts from an experiment");
    }
    if let (StartWith::Bump, Some(flag)) = (start_with, r.given()) {
        return fail(flag, "", "needs a relay test: add --method autotune --start relay");
    }
    if seed.is_some() && matches!(method, Method::Autotune | Method::Pretrained | Method::NelderMead) {
        return fail("--seed", "", "this method draws nothing at random; --seed is for emtd3, td3, sac and random");
    }
    let seed = seed.unwrap_or(0);
    if budget == 0 || budget > pid_tune::MAX_BUDGET as u64 {
        return fail("--budget", budget, "from 1 to 1000000 closed-loop runs");
    }
    let n = usize::try_from(budget).or_else(|_| fail("--budget", budget, "too large"))?;
    let p = plant(a)?;
    let mut lp = closed_loop(a, &p)?;
    let start = Instant::now();
    let show = !a.json && std::io::stderr().is_terminal();
    let bar = indicatif::ProgressBar::new(budget);
    if !show {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    // Each method's name, gains, ISE, runs and box (the pretrained policy proposes from its own
    // range: no box).
    let (name, gains, ise, runs, b) = match method {
        Method::Autotune => {
            let b = gain_box(a, &p)?;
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
            ("autotune", result.best.gains, result.best.ise, result.experiments.len(), Some(b))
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
                emtd3::Emtd3Error::Tune(TuneError::InvalidParameter { name: "bump test drift", .. }) => {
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
            ("pretrained", result.best.gains, result.best.ise, result.experiments.len(), None)
        }
        Method::Emtd3 | Method::Td3 | Method::Sac => {
            let b = gain_box(a, &p)?;
            let mut cfg = TuneConfig { interactions: budget, ..TuneConfig::tuned_for_paper_loop() };
            cfg.agent.algorithm = match method {
                Method::Td3 => Algorithm::Td3,
                Method::Sac => Algorithm::Sac,
                _ => cfg.agent.algorithm,
            };
            let warmup = cfg.agent.algorithm.warmup();
            let r =
                emtd3::tune_with_progress(&lp, &b, &cfg, seed, |pr| bar.set_position(pr.interaction)).or_else(|e| {
                    match e {
                        emtd3::Emtd3Error::InvalidConfig { what: "warmup", .. } => fail(
                            "--budget",
                            budget,
                            format!(
                                "EMTD3 hands off to TD3 after a warm-up of {warmup} runs: give --budget above {warmup}"
                            ),
                        ),
                        emtd3::Emtd3Error::InvalidConfig { what: "batch_size", .. } => fail(
                            "--budget",
                            budget,
                            format!(
                                "the agent learns from minibatches of {} runs: give --budget {} or more",
                                cfg.agent.batch_size, cfg.agent.batch_size
                            ),
                        ),
                        e => fail("--method/--budget", format!("{} {budget}", cfg.agent.algorithm.name()), e),
                    }
                })?;
            (cfg.agent.algorithm.name(), r.gains, r.ise, r.explored.len(), Some(b))
        }
        Method::NelderMead => {
            let b = gain_box(a, &p)?;
            let (lo, hi) = (b.low(), b.high());
            // From the box centre, a tenth of the box (any positive step along a fixed axis).
            let step: [f64; 3] = core::array::from_fn(|i| (0.1 * (hi[i] - lo[i])).max(1e-9));
            let runs = search_loop(&mut lp, &b, b.centre(), step, n)?;
            let best = best_of(&runs)?;
            ("nelder-mead", best.gains, best.ise, runs.len(), Some(b))
        }
        Method::Random => {
            let b = gain_box(a, &p)?;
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
            ("random", best.1, best.0, n, Some(b))
        }
    };
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let edges = b.map(|b| {
        warn_edges(&b, gains);
        box_edges(&b, gains)
    });
    let m = robust::margins_of(&lp, gains);
    // An answer no engineer should commission says so: no control, or an unstable loop.
    if gains.kp() == 0.0 {
        eprintln!("warning: {name}'s best gains are Kp = 0, no control at all: a larger --budget, or widen --box");
    } else if m.as_ref().is_some_and(|m| !m.stable) {
        let other = if name == "autotune" { "" } else { ", or --method autotune" };
        eprintln!(
            "warning: {name}'s best gains close an unstable loop (its margins): its runs did not tell it from a \
             stabilising controller; a longer run (--samples: an unstable loop's error must grow within it), a larger \
             --budget{other}"
        );
    }
    let ise = ise * lp.dt(); // the integral, Σ e² Δt
    let v = json!({"method": name, "kp": gains.kp(), "ti": gains.ti(), "td": gains.td(), "ise": ise, "runs": runs,
                   "objective": {"kind": "ise", "value": ise}, "margins": robust::margins_json(m.as_ref()),
                   "seconds": seconds, "at_box_edge": edges, "dt": lp.dt(), "samples": lp.horizon()});
    print(a.json, v, || {
        out!("{}", loop_line(&lp));
        out!("{name}: {gains:.4}");
        out!("ISE {ise:.6} (Σ e² Δt) after {runs} closed-loop runs ({seconds:.2} s)");
        out!("margins {}", robust::margins_short(m.as_ref()));
    });
    plot(a, &mut lp, &[(name, gains)])
}
