//! The command line's arguments: the commands and the flags they share (the loop, the gains, the
//! relay test), as `clap` reads them.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::robust;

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
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The plant and the loop, shared by every command.
#[derive(Args, Clone)]
pub(crate) struct LoopArgs {
    /// The plant as "NUM/DEN", polynomials in s: "0.3/(25s^2+10s+1)", "(1-0.5s)/(s+1)^3"
    /// (dead time apart, with --delay). A negative gain is a reverse-acting loop: see `emtd3
    /// --help`.
    #[arg(long, value_name = "NUM/DEN", allow_hyphen_values = true)]
    pub(crate) tf: Option<String>,
    /// Numerator coefficients, highest power first (with --den instead of --tf).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "C,C,...")]
    pub(crate) num: Option<Vec<f64>>,
    /// Denominator coefficients, highest power first.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "C,C,...")]
    pub(crate) den: Option<Vec<f64>>,
    /// Dead time in seconds (a whole number of sampling intervals) [default: 0].
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    pub(crate) delay: Option<f64>,
    /// A recorded bump test: CSV with columns t,u,y (t in seconds, evenly spaced; u steps once,
    /// noise within a tenth of the step around its levels; a header row is skipped). The loop then works in deviations
    /// from the record's starting point: --setpoint, --u-min and --u-max are changes from the
    /// y and u before the step.
    #[arg(long, value_name = "FILE.csv")]
    pub(crate) step_data: Option<PathBuf>,
    /// Sampling interval in seconds [default: the bump test's with --step-data, else T/40,
    /// shortened so that the dead time is a whole number of samples; T is the plant's time
    /// scale, see `emtd3 --help`].
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) dt: Option<f64>,
    /// Closed-loop run length in samples [default: 20 T / Δt, twenty time scales].
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) samples: Option<usize>,
    /// Setpoint step from rest [default: 1].
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) setpoint: Option<f64>,
    /// Lower actuator limit (default: −10 × the steady input the setpoint needs).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) u_min: Option<f64>,
    /// Upper actuator limit (default: +10 × the steady input the setpoint needs).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) u_max: Option<f64>,
    /// Gain box of optimum and tune, "KP_MAX,TI_MAX,TD_MAX" or "lo:hi,lo:hi,lo:hi" [default:
    /// Kp ≤ 4T/(K θe), τI ≤ 2T (10T integrating), τD ≤ T, with T the plant's time scale (see
    /// `emtd3 --help`), K its gain (K'T if integrating) and θe the dead time of its half-rule
    /// SOPDT (IPDT, underdamped) model, at least Δt and T/100].
    #[arg(long = "box", value_name = "BOX", allow_hyphen_values = true)]
    pub(crate) gain_box: Option<String>,
    /// What the derivative acts on: the measurement (no kick when the setpoint steps, what most
    /// industrial controllers do) or the error (the paper's form).
    #[arg(long, value_enum, default_value_t = Derivative::Measurement)]
    pub(crate) derivative: Derivative,
    /// The derivative filter's N, T_f = τD/N (0: unfiltered, the paper's form).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true, value_name = "N")]
    pub(crate) filter: f64,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    pub(crate) json: bool,
    /// Write the step responses (y and u) as PNG and SVG into this folder.
    #[arg(long, value_name = "DIR")]
    pub(crate) plot: Option<PathBuf>,
}

/// What the derivative acts on (`--derivative`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Derivative {
    /// −dy/dt: no kick on setpoint steps.
    Measurement,
    /// de/dt: the paper's form.
    Error,
}

#[derive(Args)]
pub(crate) struct GainArgs {
    /// Proportional gain.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) kp: f64,
    /// Integral time τI in seconds.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) ti: f64,
    /// Derivative time τD in seconds.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) td: f64,
}

/// The relay test's settings (`identify --relay`, `tune --start relay`).
#[derive(Args, Clone)]
pub(crate) struct RelayArgs {
    /// Relay amplitude d in actuator units [default: a quarter of the actuator's span].
    #[arg(long, value_name = "D", allow_hyphen_values = true)]
    pub(crate) relay_amplitude: Option<f64>,
    /// The relay's centre in actuator units [default: the middle of the actuator's span].
    #[arg(long, value_name = "U", allow_hyphen_values = true)]
    pub(crate) relay_bias: Option<f64>,
    /// Relay hysteresis in output units, above the measurement noise's peak [default: 0].
    #[arg(long, value_name = "H", allow_hyphen_values = true)]
    pub(crate) hysteresis: Option<f64>,
    /// Steady relay cycles to measure [default: 4].
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub(crate) cycles: Option<usize>,
    /// The relay test's time limit in samples [default: 20 × --samples].
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub(crate) relay_max_samples: Option<usize>,
}

impl RelayArgs {
    /// The first relay flag given, if any (they need a relay test to act on).
    pub(crate) fn given(&self) -> Option<&'static str> {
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
pub(crate) enum StartWith {
    /// An open-loop step of a tenth of the actuator's span.
    Bump,
    /// A relay test (closed loop, around the setpoint).
    Relay,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum Method {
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
pub(crate) enum Command {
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
