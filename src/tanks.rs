//! A nonlinear plant through the public [`Plant`] trait: two coupled tanks with √h outflows,
//! fed by a saturating pump through a pipe with transport delay.
//!
//! ```text
//! A₁ dh₁/dt = q(t − θ) − a₁ √(2 g h₁)          q = k_p u,  u ∈ [0, 1] (the loop's actuator limits)
//! A₂ dh₂/dt = a₁ √(2 g h₁) − a₂ √(2 g h₂)       y = h₂ (metres)
//! ```
//!
//! The levels are integrated with classical Runge–Kutta (RK4) sub-steps inside each sampling
//! interval, the pump command held constant over the interval (zero-order hold); a level cannot
//! go below zero (an empty tank has no outflow). At rest both tanks are empty.
//!
//! ```
//! use emtd3_lab::tanks::CoupledTanks;
//! use pid_plant::Plant;
//! let mut tanks = CoupledTanks::lab_scale();
//! tanks.reset();
//! for _ in 0..5000 { tanks.advance(0.5); }       // a constant pump command…
//! assert!((tanks.output() - tanks.steady_level(0.5)).abs() < 1e-6); // …settles where outflow = inflow
//! # Ok::<(), pid_plant::PlantError>(())
//! ```

use pid_plant::{DeadTime, Plant, PlantError};

/// Two coupled tanks in series (see the module docs). Every length in metres, time in seconds.
///
/// ```
/// use emtd3_lab::tanks::CoupledTanks;
/// use pid_plant::{Plant, PlantError};
/// let tanks = CoupledTanks::new([0.01, 0.02], [5e-5, 4e-5], 2.4e-4, 1.0, 10, 3)?;
/// assert_eq!((tanks.dt(), tanks.levels()), (1.0, [0.0, 0.0]));
/// assert!(matches!(CoupledTanks::new([f64::NAN, 0.01], [5e-5; 2], 2.4e-4, 1.0, 10, 0), Err(PlantError::InvalidParameter { .. })));
/// # Ok::<(), PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CoupledTanks {
    /// Cross-sections `A₁, A₂` (m²).
    area: [f64; 2],
    /// Outlet areas `a₁, a₂` (m²).
    outlet: [f64; 2],
    /// Pump flow per unit command `k_p` (m³/s).
    pump_gain: f64,
    /// Sampling interval `Δt` (s).
    dt: f64,
    /// RK4 sub-steps per interval.
    substeps: usize,
    /// Levels `h₁, h₂`.
    h: [f64; 2],
    /// The pump commands on their way through the pipe.
    pipe: DeadTime,
    delay: usize,
}

/// Gravity (m/s²).
const G: f64 = 9.81;

impl CoupledTanks {
    /// Tanks of cross-sections `area` and outlets `outlet` (m², all `> 0`), a pump of `pump_gain`
    /// m³/s per unit command, sampled every `dt` s with `substeps` RK4 steps, and a pipe delay of
    /// `delay_samples` intervals.
    pub fn new(
        area: [f64; 2],
        outlet: [f64; 2],
        pump_gain: f64,
        dt: f64,
        substeps: usize,
        delay_samples: usize,
    ) -> Result<Self, PlantError> {
        let positive = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PlantError::InvalidParameter { name, value: v, expected: "finite and > 0" })
            }
        };
        for v in area {
            positive("tank area", v)?;
        }
        for v in outlet {
            positive("outlet area", v)?;
        }
        positive("pump gain", pump_gain)?;
        positive("dt", dt)?;
        if substeps == 0 {
            return Err(PlantError::InvalidParameter { name: "substeps", value: 0.0, expected: ">= 1" });
        }
        Ok(Self {
            area,
            outlet,
            pump_gain,
            dt,
            substeps,
            h: [0.0; 2],
            pipe: DeadTime::new(delay_samples)?,
            delay: delay_samples,
        })
    }

    /// A laboratory rig: 10 cm × 10 cm tanks, 0.5 cm² outlets, a 0.24 l/s pump, `Δt = 2 s`, 20 RK4
    /// sub-steps, a 4 s pipe. Half the pump's range holds the lower tank at about 0.30 m; near
    /// that level each tank's time constant is about 50 s.
    pub fn lab_scale() -> Self {
        Self {
            area: [0.01, 0.01],
            outlet: [5e-5, 5e-5],
            pump_gain: 2.4e-4,
            dt: 2.0,
            substeps: 20,
            h: [0.0; 2],
            pipe: DeadTime::new(2).unwrap_or_else(|_| unreachable!("a 2-sample delay is valid")),
            delay: 2,
        }
    }

    /// The lower tank's level once a constant command `u` has settled: outflow `a₂ √(2 g h₂)`
    /// equals the inflow `k_p u`, so `h₂ = (k_p u / a₂)² / (2 g)` (and `h₁` likewise with `a₁`).
    pub fn steady_level(&self, u: f64) -> f64 {
        let q = self.pump_gain * u.max(0.0);
        (q / self.outlet[1]).powi(2) / (2.0 * G)
    }

    /// Both levels `[h₁, h₂]`.
    pub fn levels(&self) -> [f64; 2] {
        self.h
    }

    /// `dh/dt` at levels `h` with inflow `q`.
    fn slope(&self, h: [f64; 2], q: f64) -> [f64; 2] {
        let out = |i: usize| self.outlet[i] * (2.0 * G * h[i].max(0.0)).sqrt();
        [(q - out(0)) / self.area[0], (out(0) - out(1)) / self.area[1]]
    }
}

impl Plant for CoupledTanks {
    fn dt(&self) -> f64 {
        self.dt
    }

    fn reset(&mut self) {
        self.h = [0.0; 2];
        self.pipe.reset(self.delay);
    }

    fn output(&self) -> f64 {
        self.h[1]
    }

    fn advance(&mut self, u: f64) {
        // The pump saturates physically too: it cannot pull water back.
        let q = self.pump_gain * self.pipe.shift(u).max(0.0);
        let s = self.dt / self.substeps as f64;
        let add = |h: [f64; 2], k: [f64; 2], c: f64| [h[0] + c * k[0], h[1] + c * k[1]];
        for _ in 0..self.substeps {
            let h = self.h;
            let k1 = self.slope(h, q);
            let k2 = self.slope(add(h, k1, s / 2.0), q);
            let k3 = self.slope(add(h, k2, s / 2.0), q);
            let k4 = self.slope(add(h, k3, s), q);
            for i in 0..2 {
                self.h[i] = (h[i] + s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])).max(0.0);
            }
        }
    }
}
