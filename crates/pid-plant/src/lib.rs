//! # pid-plant
//!
//! Plants, discrete PID controllers and closed-loop simulation for PID tuning — exact, fast,
//! and with a clear error for anything malformed. The tuning methods (rules, identification,
//! relay tests, the optimum search, autotune, the benchmark batch) are the sibling crate
//! `pid-tune`.
//!
//! * [`Gains`] — ideal-form PID gains (`Kp`; `τI`, `τD` in seconds), validated, with the parallel
//!   form derived; [`GainBox`] — the search space, and the one place the τI floor lives.
//! * [`Plant`] — what a loop drives one sampling interval at a time: any simulator or process.
//! * [`TransferFunction`] — `N(s)/D(s) · e^{−θs}` in descending powers of `s`, DC gain, poles.
//! * [`DiscretePlant`] — a [`Plant`] by exact zero-order hold (scaling-and-squaring Padé
//!   [`expm`] of `[[A, B], [0, 0]]·Δt`, as scipy's `cont2discrete(method="zoh")`) or Tustin, with
//!   the dead time as a whole number of samples.
//! * [`Saturation`], [`DeadTime`], [`Pid`] (the paper's eq. (1); derivative on error or
//!   measurement; derivative filter; anti-windup by clamping only, conditional integration or
//!   back-calculation).
//! * [`ClosedLoop`] — any [`Plant`] under a PID for `K` samples into a reusable [`Trajectory`]
//!   without allocating; [`Metrics`] — ISE, IAE, ITAE, overshoot, rise and settling time,
//!   steady-state error, total variation of `u`.
//! * [`Margins`] — the loop's robustness margins (`Ms`, `Mt`, gain and phase margins with their
//!   crossovers, delay margin, `Mks`, bandwidth) from its exact discrete frequency response
//!   ([`FrequencyResponse`], [`ClosedLoop::margins`]), and a continuous-time model's under the
//!   continuous PID ([`TransferFunction::margins`]).
//! * [`batch`] — [`ClosedLoop::ise_batch`]: many gain triples on one loop at once, in SIMD lanes,
//!   bit-identical to one run at a time (the optimum search and random search use it).
//! * [`paper`] — the paper's plant, loop and gain boxes.
//!
//! ## The closed-loop convention
//!
//! Start at rest ([`Plant::reset`]; the PID's states zero, `e_{−1} = 0`). At each sample
//! `n = 0, 1, …, K−1`:
//!
//! 1. measure `y_n = plant.output()` (plus an output disturbance, if any);
//! 2. `e_n = y_sp,n − y_n`;
//! 3. the PID: `u_n = Kp [e_n + (1/τI) Σ_{i=0..n} e_i Δt + τD (e_n − e_{n−1})/Δt]` with
//!    `e_{−1} = 0` (a derivative kick at `n = 0`): the integral in seconds by default; the
//!    paper's eq. (1) writes it without `Δt` ([`PidOptions::paper`], the same at `Δt = 1 s`);
//! 4. clamp `u_n` to `[u_min, u_max]` (eq. (2), the paper's anti-reset windup);
//! 5. `plant.advance(u_n + load_n)`: for a [`DiscretePlant`] the state sees `w_n = u_{n−d}` (dead
//!    time `d = θ/Δt` samples), `x_{n+1} = A_d x_n + B_d w_n`, `y_n = C_d x_n`.
//!
//! `ISE = Σ_{n=0..K−1} e_n²`.
//!
//! ```
//! use pid_plant::{paper, Gains, Metrics, Trajectory};
//! let mut lp = paper::closed_loop()?;             // G(s) = 0.3 e^{−10s}/(25s² + 10s + 1)
//! let mut traj = Trajectory::with_capacity(lp.horizon());
//! let ise = lp.simulate(Gains::new(2.0, 10.0, 2.0)?, &mut traj)?;
//! let m = Metrics::from_trajectory(&traj, lp.dt());
//! assert_eq!(ise, m.ise);
//! # Ok::<(), pid_plant::PlantError>(())
//! ```

/// The crate's README, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

pub mod batch;
mod closed_loop;
mod continuous;
mod dead_time;
mod discrete;
mod error;
mod expm;
mod frequency;
mod gain_box;
mod gains;
mod metrics;
pub mod paper;
mod pid;
mod plant;
mod saturation;
mod tf;
pub use closed_loop::{ClosedLoop, DIVERGENCE_BOUND, Disturbance, DisturbanceInput, MAX_HORIZON, Profile, Trajectory};
pub use dead_time::DeadTime;
pub use discrete::{DelayRounding, DiscretePlant, Discretisation, MAX_DELAY_SAMPLES};
pub use error::{PlantError, Result, SAMPLING_RANGE};
pub use expm::expm;
pub use frequency::{
    DEFAULT_FREQUENCY_POINTS, FrequencyResponse, LoopPoint, MAX_FREQUENCY_POINTS, Margins, NEAR_BOUND, PARABOLA_TRUST,
    PeakBounds, closed_loop_poles,
};
pub use gain_box::{DEFAULT_TI_FLOOR, GainBox};
pub use gains::{Gains, MAX_GAIN};
pub use metrics::Metrics;
pub use pid::{AntiWindup, DerivativeFilter, DerivativeOn, IntegralSum, Pid, PidOptions};
pub use plant::{Feedback, MeasurementNoise, Plant};
pub use saturation::Saturation;
pub use tf::{StateSpace, TransferFunction, modulus};
