//! Discrete PID controllers: the paper's eq. (1) and the usual industrial variants.

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, Result, check_dt};
use crate::gains::Gains;
use crate::saturation::Saturation;

/// What the derivative acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum DerivativeOn {
    /// `Δe_n = e_n − e_{n−1}` with `e_{−1} = 0` — the paper's form, with a derivative kick at `n = 0`.
    #[default]
    Error,
    /// `−Δy_n = −(y_n − y_{n−1})` with `y_{−1} = y_0`: no kick on setpoint changes.
    Measurement,
}

/// How the integral sum is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum IntegralSum {
    /// `Σ e_i` exactly as eq. (1) writes it (no `Δt`): the paper's form, in which τI counts
    /// samples. With `Δt = 1 s` the two agree bit for bit.
    PlainSum,
    /// `Σ e_i Δt`, the rectangle rule of `∫ e dt`: τI in seconds, as every tuning rule means it.
    /// The default.
    #[default]
    Rectangle,
}

/// The derivative's first-order filter `T_f`: a fixed time constant, or a fraction of `τD`.
///
/// ```
/// use pid_plant::DerivativeFilter;
/// assert_eq!(DerivativeFilter::Time(0.5).time_constant(2.0), 0.5);
/// assert_eq!(DerivativeFilter::Ratio(10.0).time_constant(2.0), 0.2); // T_f = τD/N
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum DerivativeFilter {
    /// `T_f` in seconds, whatever the gains.
    Time(f64),
    /// `T_f = τD/N` with this `N` (industrial controllers use 5 to 20, most often 8 or 10): the
    /// derivative's high-frequency gain is `N Kp` for any `τD`.
    Ratio(f64),
}

impl DerivativeFilter {
    /// `T_f` in seconds for a derivative time `td`.
    pub fn time_constant(&self, td: f64) -> f64 {
        match *self {
            DerivativeFilter::Time(tf) => tf,
            DerivativeFilter::Ratio(n) => td / n,
        }
    }
}

/// Anti-windup strategy.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum AntiWindup {
    /// Clamp the output only, integrate always: the paper's "anti-reset windup" (eq. 2).
    #[default]
    ClampOnly,
    /// Conditional integration: skip `e_n` in the sum when the output saturates and `e_n`
    /// would push it further into saturation.
    Conditional,
    /// Back-calculation: `I_n ← I_n + (Δt/T_t)(sat(v_n) − v_n)` with tracking time `T_t > 0`.
    ///
    /// The discrete correction is a contraction only for `T_t > Δt/2`, so a controller or loop
    /// with `T_t ≤ Δt/2` is refused ([`PidOptions::validate_for`]); the usual choice is
    /// `T_t ≈ √(τI τD)` or `τI`, well above `Δt`.
    BackCalculation {
        /// Tracking time `T_t` in seconds.
        tracking_time: f64,
    },
}

/// Everything about a PID but its gains: structure, filter, anti-windup, integral scaling.
///
/// The defaults are the paper's structure (derivative on the error, no filter, clamp-only
/// anti-windup) with the integral in seconds (`Σ e Δt`); [`PidOptions::paper`] is eq. (1)
/// exactly, with its plain sum.
///
/// ```
/// use pid_plant::{AntiWindup, DerivativeFilter, DerivativeOn, PidOptions};
/// let opts = PidOptions {
///     derivative_on: DerivativeOn::Measurement,
///     derivative_filter: Some(DerivativeFilter::Time(0.5)),
///     anti_windup: AntiWindup::BackCalculation { tracking_time: 2.0 },
///     ..PidOptions::default()
/// };
/// assert!(opts.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PidOptions {
    /// Derivative on error (paper) or on measurement.
    pub derivative_on: DerivativeOn,
    /// The derivative's first-order filter (`None`: unfiltered).
    pub derivative_filter: Option<DerivativeFilter>,
    /// Anti-windup strategy.
    pub anti_windup: AntiWindup,
    /// Integral scaling.
    pub integral: IntegralSum,
}

impl PidOptions {
    /// The paper's eq. (1) and (2) exactly: derivative on the error, no filter, clamp-only
    /// anti-windup, the plain-sum integral.
    ///
    /// ```
    /// use pid_plant::{IntegralSum, PidOptions};
    /// assert_eq!(PidOptions::paper(), PidOptions { integral: IntegralSum::PlainSum, ..PidOptions::default() });
    /// ```
    pub fn paper() -> Self {
        Self { integral: IntegralSum::PlainSum, ..Self::default() }
    }

    /// Checks the filter and tracking time constants.
    pub fn validate(&self) -> Result<()> {
        match self.derivative_filter {
            Some(DerivativeFilter::Time(tf)) if !(tf.is_finite() && tf > 0.0) => {
                return Err(PlantError::InvalidParameter {
                    name: "derivative_filter",
                    value: tf,
                    expected: "a time constant > 0",
                });
            }
            Some(DerivativeFilter::Ratio(n)) if !(n.is_finite() && n > 0.0) => {
                return Err(PlantError::InvalidParameter {
                    name: "derivative_filter",
                    value: n,
                    expected: "a ratio N > 0 (T_f = τD/N)",
                });
            }
            _ => {}
        }
        if let AntiWindup::BackCalculation { tracking_time } = self.anti_windup
            && !(tracking_time.is_finite() && tracking_time > 0.0)
        {
            return Err(PlantError::InvalidParameter {
                name: "tracking_time",
                value: tracking_time,
                expected: "a time constant > 0",
            });
        }
        Ok(())
    }

    /// [`PidOptions::validate`], a valid `dt` ([`PlantError::InvalidSamplingInterval`]), and a
    /// back-calculation's tracking time above `dt/2`, half the sampling interval (at or below
    /// it the correction overshoots, the integral grows without bound and a run ends in NaN):
    /// [`PlantError::InvalidParameter`] (`"tracking_time"`) otherwise. [`Pid::new`],
    /// [`crate::ClosedLoop::new`] and [`crate::ClosedLoop::with_options`] check this.
    ///
    /// ```
    /// use pid_plant::{AntiWindup, PidOptions, PlantError};
    /// let opts = PidOptions { anti_windup: AntiWindup::BackCalculation { tracking_time: 0.5 }, ..PidOptions::default() };
    /// assert!(opts.validate_for(0.5).is_ok());
    /// assert!(matches!(opts.validate_for(1.0), Err(PlantError::InvalidParameter { name: "tracking_time", .. })));
    /// ```
    pub fn validate_for(&self, dt: f64) -> Result<()> {
        let dt = check_dt(dt)?;
        self.validate()?;
        if let AntiWindup::BackCalculation { tracking_time } = self.anti_windup
            && tracking_time <= dt / 2.0
        {
            return Err(PlantError::InvalidParameter {
                name: "tracking_time",
                value: tracking_time,
                expected: "a time constant > dt/2 (half the sampling interval)",
            });
        }
        Ok(())
    }
}

/// A discrete PID controller with its state.
///
/// Each call of [`Pid::update`] computes, with `Δt` the sampling interval and sums over `i = 0..n`,
///
/// ```text
/// P_n = Kp e_n
/// I_n = I_{n−1} + Ki' e_n            (Ki' = Ki, or Ki Δt with IntegralSum::Rectangle)
/// D_n = a D_{n−1} + Kd (1 − a) Δe_n / Δt,   a = T_f/(T_f + Δt)   (a = 0 unfiltered;
///                                             T_f fixed, or τD/N)
/// u_n = sat(P_n + I_n + D_n)
/// ```
///
/// which with [`PidOptions::paper`] is exactly paper eq. (1) followed by eq. (2).
///
/// ```
/// use pid_plant::{Gains, Pid, PidOptions, Saturation};
/// let mut pid = Pid::new(Gains::new(2.0, 4.0, 1.0)?, PidOptions::default(), 1.0, Some(Saturation::new(-20.0, 100.0)?))?;
/// // n = 0, e_0 = 1, e_{-1} = 0: u = 2 (1 + 1/4 + 1) = 4.5.
/// assert_eq!(pid.update(1.0, 0.0), 4.5);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    kp: f64,
    ki: f64,
    dt: f64,
    filter_a: f64,
    /// `(1 − a) Kd / Δt`, the derivative's coefficient on `Δe`.
    kd_gain: f64,
    options: PidOptions,
    limits: Option<Saturation>,
    integral: f64,
    derivative: f64,
    prev_e: f64,
    prev_y: Option<f64>,
}

impl Pid {
    /// A controller at rest. `limits` are the actuator's (needed by the anti-windup strategies
    /// other than [`AntiWindup::ClampOnly`]; without limits the output is not clamped). Errors on
    /// an invalid `dt`, or options that fail [`PidOptions::validate_for`] at this `dt`.
    pub fn new(gains: Gains, options: PidOptions, dt: f64, limits: Option<Saturation>) -> Result<Self> {
        let dt = check_dt(dt)?;
        options.validate_for(dt)?;
        if limits.is_none() && options.anti_windup != AntiWindup::ClampOnly {
            return Err(PlantError::InvalidParameter {
                name: "anti_windup",
                value: f64::NAN,
                expected: "actuator limits for conditional integration or back-calculation",
            });
        }
        let ([[kp], [ki], [kd_gain]], [filter_a]) = Self::coefficients_of(&[gains], &options, dt);
        Ok(Self {
            kp,
            ki,
            dt,
            filter_a,
            kd_gain,
            options,
            limits,
            integral: 0.0,
            derivative: 0.0,
            prev_e: 0.0,
            prev_y: None,
        })
    }

    /// `([Kp, Ki (per sample), Kd/Δt after the filter], each one's filter pole)` of `L` controllers whose
    /// `options` and `dt` [`Pid::new`] has accepted: a scalar controller's very numbers (it is
    /// `L = 1`), and what the batched loop runs in its lanes, computed lane-wise (vectorised).
    #[inline(always)]
    pub(crate) fn coefficients_of<const L: usize>(
        gains: &[Gains; L],
        options: &PidOptions,
        dt: f64,
    ) -> ([[f64; L]; 3], [f64; L]) {
        let kp: [f64; L] = core::array::from_fn(|l| gains[l].kp());
        let mut ki: [f64; L] = core::array::from_fn(|l| gains[l].ki());
        let kd: [f64; L] = core::array::from_fn(|l| gains[l].kd());
        if options.integral == IntegralSum::Rectangle {
            for k in &mut ki {
                *k *= dt;
            }
        }
        let filter_a: [f64; L] = core::array::from_fn(|l| match options.derivative_filter {
            None => 0.0,
            Some(f) => {
                let tf = f.time_constant(gains[l].td());
                tf / (tf + dt)
            }
        });
        let kd_gain = core::array::from_fn(|l| (1.0 - filter_a[l]) * kd[l] / dt);
        ([kp, ki, kd_gain], filter_a)
    }

    /// Back to rest: zero integral, zero derivative state, `e_{−1} = 0`.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.derivative = 0.0;
        self.prev_e = 0.0;
        self.prev_y = None;
    }

    /// The integral term `I_n` (in output units).
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// One sample: setpoint and measurement in, (saturated) control out.
    #[inline]
    pub fn update(&mut self, setpoint: f64, measurement: f64) -> f64 {
        let e = setpoint - measurement;
        let delta = match self.options.derivative_on {
            DerivativeOn::Error => e - self.prev_e,
            DerivativeOn::Measurement => -(measurement - self.prev_y.unwrap_or(measurement)),
        };
        self.prev_e = e;
        self.prev_y = Some(measurement);
        let d = self.filter_a * self.derivative + self.kd_gain * delta;
        self.derivative = d;
        let p = self.kp * e;
        let candidate = self.integral + self.ki * e;
        let v = p + candidate + d;
        let Some(limits) = self.limits else {
            self.integral = candidate;
            return v;
        };
        let u = limits.apply(v);
        match self.options.anti_windup {
            AntiWindup::ClampOnly => {
                self.integral = candidate;
                u
            }
            AntiWindup::Conditional => {
                let winding = (v > u && e > 0.0) || (v < u && e < 0.0);
                if winding {
                    limits.apply(p + self.integral + d)
                } else {
                    self.integral = candidate;
                    u
                }
            }
            AntiWindup::BackCalculation { tracking_time } => {
                self.integral = candidate + self.dt / tracking_time * (u - v);
                u
            }
        }
    }
}
