//! Performance metrics of one closed-loop run.

use serde::{Deserialize, Serialize};

use crate::closed_loop::Trajectory;

/// Tracking and effort metrics of a [`Trajectory`].
///
/// The integrals are rectangle-rule sums in the loop's time units: `ISE = Σ e_n² Δt`,
/// `IAE = Σ |e_n| Δt`, `ITAE = Σ t_n |e_n| Δt` with `t_n = n Δt` (at the paper's `Δt = 1 s`,
/// `ISE` is its eq. 15, `Σ e_n²`, bit for bit).
/// The step-response metrics refer to the move from `y_0` to the **final** setpoint
/// `r = y_sp,K−1` (`Δ = r − y_0`):
///
/// * `overshoot`: `max(0, max_n (y_n − r)·sign Δ) / |Δ|` (a fraction; 0 when `Δ = 0`);
/// * `rise_time`: time from 10 % to 90 % of `Δ`, with linear interpolation between samples
///   (`None` if 90 % is never reached);
/// * `settling_time`: the first time after which `|y − r| ≤ 2 % |Δ|` for the rest of the run
///   (`None` if not settled at the last sample);
/// * `steady_state_error`: `e_{K−1}`;
/// * `total_variation`: `Σ_{n≥1} |u_n − u_{n−1}|`, the control effort's wear on the actuator.
///
/// ```
/// use pid_plant::{paper, Gains, Metrics, Trajectory};
/// let mut lp = paper::closed_loop()?;
/// let mut t = Trajectory::default();
/// lp.simulate(Gains::new(2.0, 5.0, 1.0)?, &mut t)?;
/// let m = Metrics::from_trajectory(&t, lp.dt());
/// assert!(m.ise > 0.0 && m.iae > 0.0);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Integral of squared error, `Σ e² Δt`.
    pub ise: f64,
    /// Integral of absolute error, `Σ |e| Δt`.
    pub iae: f64,
    /// Integral of time-weighted absolute error, `Σ t |e| Δt`.
    pub itae: f64,
    /// Overshoot as a fraction of the setpoint change.
    pub overshoot: f64,
    /// 10–90 % rise time in seconds.
    pub rise_time: Option<f64>,
    /// 2 % settling time in seconds.
    pub settling_time: Option<f64>,
    /// Error at the last sample.
    pub steady_state_error: f64,
    /// Total variation of the control signal.
    pub total_variation: f64,
}

impl Metrics {
    /// Computes every metric of `traj` sampled at `dt` seconds. An empty trajectory gives zeros.
    pub fn from_trajectory(traj: &Trajectory, dt: f64) -> Self {
        let (y, u, e) = (&traj.y, &traj.u, &traj.e);
        let ise = e.iter().map(|e| e * e).sum::<f64>() * dt;
        let iae = e.iter().map(|e| e.abs()).sum::<f64>() * dt;
        let itae = e.iter().enumerate().map(|(n, e)| n as f64 * dt * e.abs()).sum::<f64>() * dt;
        let total_variation = u.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
        let (Some(&y0), Some(&r)) = (y.first(), traj.y_sp.last()) else {
            return Self {
                ise,
                iae,
                itae,
                overshoot: 0.0,
                rise_time: None,
                settling_time: None,
                steady_state_error: 0.0,
                total_variation,
            };
        };
        let delta = r - y0;
        let steady_state_error = *e.last().unwrap_or(&0.0);
        if delta == 0.0 {
            return Self {
                ise,
                iae,
                itae,
                overshoot: 0.0,
                rise_time: Some(0.0),
                settling_time: Some(0.0),
                steady_state_error,
                total_variation,
            };
        }
        let sign = delta.signum();
        let peak = y.iter().map(|&v| (v - r) * sign).fold(f64::NEG_INFINITY, f64::max);
        let overshoot = peak.max(0.0) / delta.abs();
        // Progress toward the target as a fraction of Δ.
        let frac = |v: f64| (v - y0) / delta;
        let crossing = |level: f64| -> Option<f64> {
            (0..y.len()).find(|&n| frac(y[n]) >= level).map(|n| {
                if n == 0 {
                    0.0
                } else {
                    let (f0, f1) = (frac(y[n - 1]), frac(y[n]));
                    (n as f64 - 1.0 + (level - f0) / (f1 - f0)) * dt
                }
            })
        };
        let rise_time = match (crossing(0.1), crossing(0.9)) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        let band = 0.02 * delta.abs();
        let settling_time = match y.iter().rposition(|&v| (v - r).abs() > band) {
            None => Some(0.0),
            Some(last) if last + 1 == y.len() => None,
            Some(last) => Some((last + 1) as f64 * dt),
        };
        Self { ise, iae, itae, overshoot, rise_time, settling_time, steady_state_error, total_variation }
    }
}
