//! What every command builds first, from the flags: the plant (a transfer function or a
//! recorded bump test, with its sampling), the closed loop, the gain box; and how a command
//! fails (one line naming the flag), prints (a table or JSON) and plots.

use crate::prelude::*;

/// The controller's options of the arguments.
pub(crate) fn pid_options(a: &LoopArgs) -> Result<PidOptions, Failure> {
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

/// One line for the user: the flag (or what) and why.
pub(crate) struct Failure(pub(crate) String);

impl<E: std::error::Error> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure(e.to_string())
    }
}

pub(crate) fn fail<T>(flag: &str, value: impl std::fmt::Display, why: impl std::fmt::Display) -> Result<T, Failure> {
    let value = value.to_string();
    if value.is_empty() {
        Err(Failure(format!("{flag}: {why}")))
    } else {
        Err(Failure(format!("{flag} {value}: {why}")))
    }
}

/// The plant as the user gave it (a transfer function, or a model identified from a bump test)
/// and the loop's sampling.
pub(crate) struct Plant {
    pub(crate) tf: TransferFunction,
    pub(crate) fits: Option<Vec<Fit>>,
    /// The loop's sampling interval (s).
    pub(crate) dt: f64,
    /// The run's length (samples).
    pub(crate) samples: usize,
    /// The plant's time scale `T` (`benchmark::time_scale`): the sampling's, the box's and the
    /// actuator limits'.
    pub(crate) t: f64,
    /// Warnings on the sampling, printed once the loop is built.
    pub(crate) warnings: Vec<String>,
    /// The flag and value the plant came from, for errors about it.
    pub(crate) source: (&'static str, String),
}

/// `x` for a message: exponent notation where the digits would run on (`1e300`, not 301 digits).
pub(crate) fn num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e15).contains(&x.abs()) { format!("{x:e}") } else { format!("{x}") }
}

pub(crate) fn plant(a: &LoopArgs) -> Result<Plant, Failure> {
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
pub(crate) fn tf_gain(tf: &TransferFunction) -> f64 {
    if tf.poles().iter().any(|&(re, _)| re > 0.0) {
        return f64::NAN;
    }
    let low = |p: &[f64]| p.iter().rev().copied().find(|&c| c != 0.0).unwrap_or(0.0);
    low(tf.numerator()) / low(tf.denominator())
}

pub(crate) fn check_dt(dt: f64) -> Result<f64, Failure> {
    if dt.is_finite() && dt > 0.0 { Ok(dt) } else { fail("--dt", num(dt), "a sampling interval > 0 seconds") }
}

pub(crate) fn read_step_data(path: &PathBuf) -> Result<StepResponse, Failure> {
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
pub(crate) fn unused(flags: &[(bool, &str)], why: &str) -> Result<(), Failure> {
    match flags.iter().find(|(given, _)| *given) {
        Some((_, flag)) => fail(flag, "", why),
        None => Ok(()),
    }
}

/// The steady input the setpoint needs (or, integrating, the input that moves y by the setpoint
/// in one time scale): the default actuator limits are ten times it either way.
pub(crate) fn steady_input(p: &Plant, setpoint: f64) -> f64 {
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
pub(crate) fn closed_loop(a: &LoopArgs, p: &Plant) -> Result<ClosedLoop, Failure> {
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
    // A stable, non-integrating plant holds the setpoint only at the input y_sp/K.
    let k = tf_gain(&p.tf);
    let integrating = p.tf.denominator().last() == Some(&0.0);
    let needed = setpoint / k;
    if !integrating && k.is_finite() && k > 0.0 && !(u_min..=u_max).contains(&needed) {
        eprintln!(
            "warning: the setpoint {} needs a steady input of {} (y_sp/K, K = {}), outside the actuator's range [{}, \
             {}] (--u-min/--u-max): no controller holds it, and every objective includes the offset that remains",
            num(setpoint),
            num(needed),
            num(k),
            num(u_min),
            num(u_max)
        );
    }
    Ok(lp)
}

/// The gain box of the arguments: `--box`, or the benchmark batch's rule (with the plant's time
/// scale for its residence time, the same but for a lightly damped or unstable plant).
pub(crate) fn gain_box(a: &LoopArgs, p: &Plant) -> Result<GainBox, Failure> {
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
pub(crate) fn box_edges(b: &GainBox, g: Gains) -> Vec<&'static str> {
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
pub(crate) fn warn_edges(b: &GainBox, g: Gains) {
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
pub(crate) fn box_line(b: &GainBox) -> String {
    let (lo, hi) = (b.low(), b.high());
    format!(
        "box       Kp ∈ [{:.4}, {:.4}], τI ∈ [{:.4}, {:.4}] s, τD ∈ [{:.4}, {:.4}] s",
        lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
    )
}

/// A spinner on stderr while a search that reports no progress works (none with --json or
/// when stderr is not a terminal).
pub(crate) fn spinner(json: bool, message: String) -> indicatif::ProgressBar {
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
pub(crate) fn loop_line(lp: &ClosedLoop) -> String {
    let (dt, n) = (lp.dt(), lp.horizon());
    format!("loop      Δt {} s, {n} samples ({} s)", num(dt), num(dt * n as f64))
}

pub(crate) fn parse_box(text: &str) -> Result<GainBox, Failure> {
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

pub(crate) fn gains(g: &GainArgs) -> Result<Gains, Failure> {
    Gains::new(g.kp, g.ti, g.td)
        .or_else(|e| fail("--kp/--ti/--td", format!("{}, {}, {}", num(g.kp), num(g.ti), num(g.td)), e))
}

pub(crate) fn print(json: bool, value: serde_json::Value, table: impl FnOnce()) {
    if json {
        out!("{value}");
    } else {
        table();
    }
}

pub(crate) fn plot(a: &LoopArgs, lp: &mut ClosedLoop, named: &[(&str, Gains)]) -> Result<(), Failure> {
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
pub(crate) struct Run {
    /// The plant's model (the identified one for `--step-data`).
    pub(crate) model: TransferFunction,
    pub(crate) lp: ClosedLoop,
    pub(crate) gains: Gains,
    pub(crate) traj: Trajectory,
    /// `+∞` if the run diverged (the record then ends where it did).
    pub(crate) ise: f64,
    /// The sample at which it diverged.
    pub(crate) diverged_at: Option<usize>,
}

pub(crate) fn run_once(a: &LoopArgs, g: &GainArgs, command: &str) -> Result<Run, Failure> {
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
