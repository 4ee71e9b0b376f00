//! The seam between a loop and what it controls: any sampled process, linear or not, simulated or real.

/// A process that a sampled loop drives one interval `Δt` at a time.
///
/// The loop's convention (see [`crate::ClosedLoop`]): after [`Plant::reset`] the process is at
/// rest; at each sample `n` the loop reads `y_n = output()`, computes its input `w_n` and calls
/// `advance(w_n)`, which holds `w_n` over `[nΔt, (n+1)Δt)` (zero-order hold) and moves the process
/// to sample `n + 1`. Everything between the actuator and the sensor belongs to the plant,
/// including its dead time; the actuator's limits belong to the loop.
///
/// [`crate::DiscretePlant`] (an exactly discretised transfer function) implements it with a fast
/// fixed-order kernel; any user type can, e.g. a nonlinear simulator integrated with its own
/// scheme, or an adapter to a real process.
///
/// ```
/// use pid_plant::{ClosedLoop, Gains, Plant, PidOptions, Profile, Saturation, Trajectory};
///
/// /// A tank with √h outflow: A dh/dt = q_in − c √h, integrated by explicit Euler sub-steps.
/// #[derive(Clone)]
/// struct Tank { h: f64 }
/// impl Plant for Tank {
///     fn dt(&self) -> f64 { 1.0 }
///     fn reset(&mut self) { self.h = 0.0; }
///     fn output(&self) -> f64 { self.h }
///     fn advance(&mut self, q_in: f64) {
///         for _ in 0..10 { self.h = (self.h + 0.1 * (q_in - 0.5 * self.h.max(0.0).sqrt()) / 2.0).max(0.0); }
///     }
/// }
///
/// let mut lp = ClosedLoop::new(Tank { h: 0.0 }, Saturation::new(0.0, 2.0)?, PidOptions::default(),
///                              Profile::constant(1.0)?, 300)?;
/// let mut traj = Trajectory::with_capacity(300);
/// let ise = lp.simulate(Gains::new(2.0, 10.0, 0.0)?, &mut traj)?;
/// assert!(ise.is_finite() && (traj.y[299] - 1.0).abs() < 0.05);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
pub trait Plant {
    /// The sampling interval `Δt` in seconds (finite, `> 0`).
    fn dt(&self) -> f64;

    /// Returns the process to rest, the state every closed-loop run starts from.
    fn reset(&mut self);

    /// The measured output `y_n` at the current sample. It may depend on inputs up to `w_{n−1}`
    /// (and, for a plant with [`Plant::direct_feedthrough`], on nothing it has not yet received).
    fn output(&self) -> f64;

    /// Applies `w` over one sampling interval and moves to the next sample.
    fn advance(&mut self, w: f64);

    /// `true` if `y_n` would depend on the input of the same sample `w_n`: such a plant cannot close
    /// a loop that measures before it acts, and [`crate::ClosedLoop::new`] refuses it. Default `false`.
    fn direct_feedthrough(&self) -> bool {
        false
    }

    /// This plant as an exactly discretised linear plant, if it is one: searches such as
    /// `pid_tune::find_optimum` and [`crate::ClosedLoop::ise_batch`] then run many gains at once in
    /// SIMD lanes ([`crate::batch`]). Default `None`; [`crate::DiscretePlant`] returns itself.
    fn linear(&self) -> Option<&crate::DiscretePlant> {
        None
    }

    /// Runs `samples` samples of the loop: `y = output()`, `w = feedback.respond(n, y)`,
    /// `advance(w)`, stopping early when the feedback answers `None`.
    ///
    /// The provided method is exactly that; a plant may override it with a faster kernel that
    /// computes the same numbers (as [`crate::DiscretePlant`] does for orders up to 4).
    fn run<F: Feedback>(&mut self, samples: usize, feedback: &mut F)
    where
        Self: Sized,
    {
        run_samples(self, samples, feedback);
    }
}

/// What drives a [`Plant`] in a run: the controller, actuator and bookkeeping of a loop.
///
/// [`crate::ClosedLoop`] drives its plant through a private implementation; implement it to drive
/// a plant by hand.
///
/// ```
/// use pid_plant::{DelayRounding, DiscretePlant, Discretisation, Feedback, Plant, TransferFunction};
/// /// A proportional controller that records what it saw.
/// struct P { kp: f64, setpoint: f64, seen: Vec<f64> }
/// impl Feedback for P {
///     fn respond(&mut self, _n: usize, y: f64) -> Option<f64> {
///         self.seen.push(y);
///         Some(self.kp * (self.setpoint - y))
///     }
/// }
/// let g = TransferFunction::new(&[1.0], &[5.0, 1.0])?;
/// let mut plant = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
/// let mut p = P { kp: 4.0, setpoint: 1.0, seen: Vec::new() };
/// plant.reset();
/// plant.run(400, &mut p);
/// // A P controller leaves the offset 1/(1 + K Kp) = 0.2.
/// assert!((p.seen[399] - 0.8).abs() < 1e-9);
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
pub trait Feedback {
    /// Given the measurement `y` at sample `n`, the plant's input for the next interval, or `None`
    /// to end the run before advancing.
    fn respond(&mut self, n: usize, y: f64) -> Option<f64>;
}

/// The sample-by-sample loop of [`Plant::run`], for overriding implementations to fall back on.
pub(crate) fn run_samples<P: Plant + ?Sized, F: Feedback>(plant: &mut P, samples: usize, feedback: &mut F) {
    for n in 0..samples {
        let y = plant.output();
        let Some(w) = feedback.respond(n, y) else { return };
        plant.advance(w);
    }
}

impl<P: Plant> Plant for &mut P {
    fn dt(&self) -> f64 {
        (**self).dt()
    }
    fn reset(&mut self) {
        (**self).reset();
    }
    fn output(&self) -> f64 {
        (**self).output()
    }
    fn advance(&mut self, w: f64) {
        (**self).advance(w);
    }
    fn direct_feedthrough(&self) -> bool {
        (**self).direct_feedthrough()
    }
    fn linear(&self) -> Option<&crate::DiscretePlant> {
        (**self).linear()
    }
    fn run<F: Feedback>(&mut self, samples: usize, feedback: &mut F) {
        (**self).run(samples, feedback);
    }
}

/// A plant measured through a noisy sensor: its output plus Gaussian white noise of standard
/// deviation `sigma`, a new draw from a seeded stream at every [`Plant::advance`] (the first
/// sample of a new adapter is clean; a [`Plant::reset`] restarts the plant, not the sensor).
///
/// The loop sees the noise — in its error, its ISE, a bump or relay test — exactly as it would on
/// a real process; [`Plant::linear`] is `None`, so batched runs go one by one.
///
/// ```
/// use pid_plant::{paper, ClosedLoop, Gains, MeasurementNoise, Plant, Trajectory};
/// let lp = paper::closed_loop()?;
/// let noisy = MeasurementNoise::new(lp.plant().clone(), 0.05, 7)?;
/// let mut nl = ClosedLoop::new(noisy, lp.actuator(), lp.options(), lp.setpoint().clone(), lp.horizon())?;
/// let mut traj = Trajectory::with_capacity(nl.horizon());
/// let g = Gains::new(2.8, 12.7, 5.3)?;
/// let (a, b) = (nl.simulate(g, &mut traj)?, nl.simulate(g, &mut traj)?);
/// assert_ne!(a, b);                                     // a new draw every run
/// assert!(MeasurementNoise::new(lp.plant().clone(), -1.0, 7).is_err());
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone)]
pub struct MeasurementNoise<P> {
    inner: P,
    sigma: f64,
    rng: rand_chacha::ChaCha8Rng,
    noise: f64,
}

impl<P: Plant> MeasurementNoise<P> {
    /// `inner` measured with noise of standard deviation `sigma ≥ 0` (finite), seeded.
    pub fn new(inner: P, sigma: f64, seed: u64) -> crate::Result<Self> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(crate::PlantError::InvalidParameter {
                name: "sigma",
                value: sigma,
                expected: "finite and >= 0",
            });
        }
        use rand::SeedableRng;
        Ok(Self { inner, sigma, rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed), noise: 0.0 })
    }

    /// The plant behind the sensor.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The noise's standard deviation.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl<P: Plant> Plant for MeasurementNoise<P> {
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn output(&self) -> f64 {
        self.inner.output() + self.noise
    }
    fn advance(&mut self, w: f64) {
        use rand::RngExt as _;
        self.inner.advance(w);
        let z: f64 = self.rng.sample(rand_distr::StandardNormal);
        self.noise = self.sigma * z;
    }
    fn direct_feedthrough(&self) -> bool {
        self.inner.direct_feedthrough()
    }
}
