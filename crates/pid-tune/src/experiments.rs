//! The open- and closed-loop experiments a tuner runs on a loop's plant, as methods of
//! [`ClosedLoop`] (an extension trait, as `rand`'s `Rng` extends `RngCore`).

use pid_plant::{ClosedLoop, MAX_HORIZON, Plant};

use crate::error::{Result, TuneError};
use crate::identify::StepResponse;
use crate::relay::{RelayOptions, RelayTest};

/// Experiments on the plant of a [`ClosedLoop`], behind its actuator: a bump test (open loop) and a
/// relay test (closed loop through a relay). Implemented for every `ClosedLoop<P>`; bring it into
/// scope with `use pid_tune::Experiments`.
///
/// ```
/// use pid_plant::paper;
/// use pid_tune::Experiments;
/// let mut lp = paper::closed_loop()?;
/// let bump = lp.bump_test(10.0, 0, 200)?;
/// assert_eq!(bump.len(), 200);
/// # Ok::<(), pid_tune::TuneError>(())
/// ```
pub trait Experiments {
    /// An open-loop bump test of the loop's plant, through the [`Plant`] trait: reset to rest;
    /// the baseline — the mean of `rest` readings at input 0 (each followed by one interval), or
    /// with `rest = 0` the one reading at rest; then the input held at `step`, clamped to the
    /// actuator's limits, for `samples` samples, each recorded as its change from the baseline.
    fn bump_test(&mut self, step: f64, rest: usize, samples: usize) -> Result<StepResponse>;

    /// [`relay_test`](crate::relay::relay_test) on this loop's plant behind its actuator.
    fn relay_test(&mut self, options: &RelayOptions) -> Result<RelayTest>;
}

impl<P: Plant> Experiments for ClosedLoop<P> {
    /// An open-loop bump test of the loop's plant, through the [`pid_plant::Plant`] trait: reset to
    /// rest; the baseline — the mean of `rest` readings at input 0 (each followed by one
    /// interval), or with `rest = 0` the one reading at rest; then the input held at `step`,
    /// clamped to the actuator's limits, for `samples` samples, each recorded as its change from
    /// the baseline.
    ///
    /// ```
    /// use pid_plant::paper;
    /// use pid_tune::Experiments;
    /// let mut lp = paper::closed_loop()?;
    /// let test = lp.bump_test(10.0, 0, 200)?;
    /// assert_eq!((test.step(), test.len()), (10.0, 200));
    /// assert!((test.y()[199] / 10.0 - 0.3).abs() < 1e-3);     // the plant's gain, 0.3
    /// assert!(lp.bump_test(0.0, 0, 200).is_err());
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    fn bump_test(&mut self, step: f64, rest: usize, samples: usize) -> Result<StepResponse> {
        let bad = |name, value, expected| Err(TuneError::InvalidParameter { name, value, expected });
        if !(step.is_finite() && step != 0.0) {
            return bad("bump", step, "finite and non-zero");
        }
        let u = self.actuator().apply(step);
        if u == 0.0 {
            return bad("bump", step, "a step the actuator can make (non-zero within its limits)");
        }
        for (name, n) in [("bump test rest samples", rest), ("bump test samples", samples)] {
            if n > MAX_HORIZON {
                return Err(TuneError::TooLarge { what: name, value: n as f64, max: MAX_HORIZON });
            }
        }
        let dt = self.dt();
        let plant = self.plant_mut();
        plant.reset();
        let baseline = if rest == 0 {
            plant.output()
        } else {
            let mut sum = 0.0;
            for _ in 0..rest {
                sum += plant.output();
                plant.advance(0.0);
            }
            sum / rest as f64
        };
        let mut y = Vec::with_capacity(samples);
        for _ in 0..samples {
            y.push(plant.output() - baseline);
            plant.advance(u);
        }
        StepResponse::new(dt, u, y)
    }

    /// [`relay_test`](crate::relay::relay_test) on this loop's plant behind its actuator.
    ///
    /// ```
    /// use pid_plant::paper;
    /// use pid_tune::Experiments;
    /// use pid_tune::relay::{RelayOptions, UltimatePoint};
    /// let mut lp = paper::closed_loop()?;
    /// let options = RelayOptions::for_loop(&lp); // between u = 10 and 70, around y = 7.5
    /// let test = lp.relay_test(&options)?;
    /// let exact = UltimatePoint::of(&paper::plant()?)?; // Ku = 5.80, Tu = 37.0 s
    /// assert!((test.refined.ku() / exact.ku() - 1.0).abs() < 0.01);
    /// # Ok::<(), pid_tune::TuneError>(())
    /// ```
    fn relay_test(&mut self, options: &RelayOptions) -> Result<RelayTest> {
        let actuator = self.actuator();
        crate::relay::relay_test(self.plant_mut(), actuator, options)
    }
}
