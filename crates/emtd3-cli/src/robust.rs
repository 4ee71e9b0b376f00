//! Robustness on the command line: the spec and objective flags, every gain's margins (printed
//! and plotted), `optimum` under a spec and the `tradeoff` command.

use std::time::Instant;

use clap::{Args, ValueEnum};
use emtd3_lab::out;
use pid_plant::{ClosedLoop, Gains, Margins};
use pid_tune::{
    ConstrainedOptimum, ConstrainedSearch, Grid, Objective, Spec, TuneError, find_constrained_optimum_from,
};
use serde_json::json;

use crate::cli::LoopArgs;
use crate::setup::{Failure, fail, num};

/// What a search minimises (`--objective`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ObjectiveKind {
    /// Setpoint ISE, Σ e² Δt (the paper's).
    Ise,
    /// Setpoint IAE, Σ |e| Δt.
    Iae,
    /// Load-step IAE, Σ |e| Δt: a step load of --load at the plant input, the setpoint held.
    Load,
    /// Setpoint IAE plus load-step IAE.
    Both,
}

/// A robustness preset (`--robustness`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Preset {
    /// Ms ≤ 1.4.
    Robust,
    /// Ms ≤ 1.6.
    Balanced,
    /// Ms ≤ 2.0.
    Aggressive,
    /// Stability only.
    None,
}

/// The objective and the robustness spec of a search.
#[derive(Args, Clone)]
pub(crate) struct RobustArgs {
    /// What to minimise [default: both].
    #[arg(long, value_enum)]
    pub(crate) objective: Option<ObjectiveKind>,
    /// The load step of --objective load|both, in actuator units [default: the steady input
    /// the setpoint needs].
    #[arg(long, value_name = "SIZE", allow_hyphen_values = true)]
    pub(crate) load: Option<f64>,
    /// A preset spec: robust (Ms ≤ 1.4), balanced (1.6), aggressive (2.0), none (stable only)
    /// [default: balanced; --ms, --mt, --gm, --pm, --mks add to it or replace its Ms].
    #[arg(long, value_enum)]
    pub(crate) robustness: Option<Preset>,
    /// Sensitivity peak bound, Ms = max |1/(1 + L)| ≤ MS.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) ms: Option<f64>,
    /// Complementary sensitivity peak bound, Mt = max |L/(1 + L)| ≤ MT.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) mt: Option<f64>,
    /// Gain margin ≥ GM.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) gm: Option<f64>,
    /// Phase margin ≥ PM degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) pm: Option<f64>,
    /// Noise sensitivity peak bound, Mks = max |C/(1 + L)| ≤ MKS (actuator units per unit of y).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) mks: Option<f64>,
}

impl RobustArgs {
    /// Whether the arguments ask for the paper's problem: setpoint ISE without a spec.
    pub(crate) fn is_paper_problem(&self) -> bool {
        self.objective == Some(ObjectiveKind::Ise)
            && self.robustness == Some(Preset::None)
            && [self.ms, self.mt, self.gm, self.pm, self.mks].iter().all(Option::is_none)
    }

    /// The spec: the preset, then each bound given.
    pub(crate) fn spec(&self) -> Result<Spec, Failure> {
        let mut s = match self.robustness.unwrap_or(Preset::Balanced) {
            Preset::Robust => Spec::robust(),
            Preset::Balanced => Spec::balanced(),
            Preset::Aggressive => Spec::aggressive(),
            Preset::None => Spec::none(),
        };
        let flag = |name: &'static str, v: f64, r: pid_tune::Result<Spec>| r.or_else(|e| fail(name, num(v), e));
        if let Some(v) = self.ms {
            s = flag("--ms", v, s.with_ms(v))?;
        }
        if let Some(v) = self.mt {
            s = flag("--mt", v, s.with_mt(v))?;
        }
        if let Some(v) = self.gm {
            s = flag("--gm", v, s.with_gm(v))?;
        }
        if let Some(v) = self.pm {
            s = flag("--pm", v, s.with_pm(v))?;
        }
        if let Some(v) = self.mks {
            s = flag("--mks", v, s.with_mks(v))?;
        }
        Ok(s)
    }

    /// The objective, its load step `default_load` unless --load gives one.
    pub(crate) fn objective(&self, default_load: Option<f64>) -> Result<Objective, Failure> {
        let kind = self.objective.unwrap_or(ObjectiveKind::Both);
        let has_load = matches!(kind, ObjectiveKind::Load | ObjectiveKind::Both);
        if let Some(load) = self.load
            && !has_load
        {
            return fail("--load", num(load), "is the load step of --objective load or both; add one of them");
        }
        let load = match (self.load, default_load) {
            (Some(load), _) | (None, Some(load)) => load,
            (None, None) if has_load => {
                return fail(
                    "--load",
                    "(default)",
                    "the default load step is the steady input the setpoint needs, none at --setpoint 0: give --load SIZE",
                );
            }
            (None, None) => 1.0, // unused by ise and iae
        };
        let o = match kind {
            ObjectiveKind::Ise => Objective::Ise,
            ObjectiveKind::Iae => Objective::Iae,
            ObjectiveKind::Load => Objective::Load { size: load },
            ObjectiveKind::Both => Objective::Both { load },
        };
        o.validate().or_else(|e| fail("--load", num(load), e))?;
        Ok(o)
    }
}

/// The margins of `g` on `lp`, `None` where the plant has no linear model.
pub(crate) fn margins_of(lp: &ClosedLoop, g: Gains) -> Option<Margins> {
    lp.margins(g).ok()
}

/// The margins as JSON: `{"stable", "ms", "mt", "gm", "w180", "pm", "wc", "delay_margin", "mks",
/// "bandwidth"}`, null where a margin does not exist.
pub(crate) fn margins_json(m: Option<&Margins>) -> serde_json::Value {
    m.map_or(serde_json::Value::Null, |m| serde_json::to_value(m).unwrap_or(serde_json::Value::Null))
}

/// `Ms 1.52  GM 3.1  PM 61°` (or `unstable`), for a table row.
pub(crate) fn margins_short(m: Option<&Margins>) -> String {
    margins_line(&margins_json(m), 3)
}

/// [`margins_short`] from the margins' JSON (a table row's), `Ms` to `ms_digits` decimals.
pub(crate) fn margins_line(m: &serde_json::Value, ms_digits: usize) -> String {
    if m.is_null() {
        return "margins n/a".into();
    }
    if m["stable"] == false {
        return "unstable loop".into();
    }
    let opt = |k: &str, unit: &str| m[k].as_f64().map_or("∞".into(), |v| format!("{}{unit}", fixed(v, 2)));
    let ms = m["ms"].as_f64().map_or("n/a".into(), |v| fixed(v, ms_digits));
    format!("Ms {ms}  GM {}  PM {}", opt("gm", ""), opt("pm", "°"))
}

/// `v` to `digits` decimals, or in scientific notation where that would print more than a dozen
/// digits before the point or only zeros after it (a gain margin of 4e300, a gain of 1e-300).
pub(crate) fn fixed(v: f64, digits: usize) -> String {
    if v.is_finite() && v != 0.0 && !(1e-3..1e9).contains(&v.abs()) {
        format!("{v:.digits$e}")
    } else {
        format!("{v:.digits$}")
    }
}

/// Every margin, one per line.
pub(crate) fn print_margins(m: &Margins) {
    let opt = |v: Option<f64>, unit: &str| v.map_or("none".into(), |v| format!("{}{unit}", fixed(v, 4)));
    out!("stable          {}", if m.stable { "yes" } else { "NO: the closed loop is unstable" });
    out!("Ms  max |S|     {}", fixed(m.ms, 4));
    out!("Mt  max |T|     {}", fixed(m.mt, 4));
    out!("gain margin     {}  at ω180 {}", opt(m.gm, ""), opt(m.w180, " rad/s"));
    out!("phase margin    {}  at ωc {}", opt(m.pm, "°"), opt(m.wc, " rad/s"));
    out!("delay margin    {}", opt(m.delay_margin, " s"));
    out!("Mks max |C S|   {}", fixed(m.mks, 4));
    out!("bandwidth       {}", opt(m.bandwidth, " rad/s"));
}

/// A constrained optimum as JSON.
pub(crate) fn optimum_json(o: &ConstrainedOptimum, objective: Objective, spec: Spec) -> serde_json::Value {
    json!({"kp": o.gains.kp(), "ti": o.gains.ti(), "td": o.gains.td(),
           "objective": {"kind": objective.name(), "value": o.value, "load": objective.load()},
           "spec": spec, "margins": margins_json(Some(&o.margins)), "active": o.active,
           "evaluations": o.evaluations, "margin_evaluations": o.margin_evaluations,
           "grid_points": o.grid_points})
}

/// The rows of `emtd3 rules`: each rule's gains with its objective value, margins and whether
/// they meet the spec.
pub(crate) struct RuleRows {
    pub(crate) objective: Objective,
    pub(crate) spec: Spec,
    evaluator: pid_tune::Evaluator<pid_plant::DiscretePlant>,
}

impl RuleRows {
    pub(crate) fn new(r: &RobustArgs, a: &LoopArgs, p: &crate::setup::Plant, lp: &ClosedLoop) -> Result<Self, Failure> {
        let (spec, objective) = (r.spec()?, r.objective(default_load(a, p))?);
        let evaluator = objective.evaluator(lp).or_else(|e| fail("--load", "", e))?;
        Ok(Self { objective, spec, evaluator })
    }

    /// One rule's JSON row: gains, ISE (Σ e²), the objective, the margins, whether they meet
    /// the spec.
    pub(crate) fn row(
        &mut self,
        name: &str,
        g: Gains,
        lp: &mut ClosedLoop,
        traj: &mut pid_plant::Trajectory,
    ) -> serde_json::Value {
        let ise = lp.ise_or_inf(g, traj) * lp.dt();
        let m = margins_of(lp, g);
        let meets = m.as_ref().map(|m| self.spec.satisfied_by(m));
        json!({"name": name, "kp": g.kp(), "ti": g.ti(), "td": g.td(), "ise": ise,
               "objective": {"kind": self.objective.name(), "value": self.evaluator.value(g)},
               "margins": margins_json(m.as_ref()), "meets_spec": meets})
    }
}

/// The default load step: the steady input the setpoint needs (`u₁`, the actuator rule's unit).
/// `None` at `--setpoint 0`, where there is no such input.
fn default_load(a: &LoopArgs, p: &crate::setup::Plant) -> Option<f64> {
    let setpoint = a.setpoint.unwrap_or(1.0);
    (setpoint != 0.0)
        .then(|| crate::setup::steady_input(p, setpoint))
        .filter(|u| u.is_finite() && *u > f64::MIN_POSITIVE)
}

/// Why a constrained search failed, as the flag to change.
fn search_failure<T>(spec: Spec, grid_points: usize, e: TuneError) -> Result<T, Failure> {
    match e {
        TuneError::SpecInfeasible { .. } => {
            fail("--robustness/--ms/--mt/--gm/--pm/--mks", spec, format!("{e} (--box)"))
        }
        TuneError::NoStableGains { .. } => fail(
            "--load/--setpoint",
            "",
            format!("{e}: every run diverged; a smaller --load or --setpoint, wider --u-min/--u-max, or a wider --box"),
        ),
        e => fail("--grid-points", grid_points, e),
    }
}

/// The classical rules' gains on the plant (its model), and SIMC tuned to the spec's `Ms`: the
/// constrained search's seeds, so that its answer is never worse than a rule that meets the spec.
fn rule_seeds(p: &crate::setup::Plant, lp: &ClosedLoop, spec: Spec) -> Vec<Gains> {
    use pid_tune::tuning::Rule;
    // The very gains `emtd3 rules` prints.
    let mut seeds: Vec<Gains> = Rule::ALL
        .iter()
        .filter_map(|&r| crate::commands::rules::rule_model(p, r).and_then(|m| r.gains(&m)).ok())
        .collect();
    if let Some(ms) = spec.ms()
        && let Ok(s) = crate::commands::rules::rule_model(p, Rule::Simc { tau_c: None })
            .and_then(|m| pid_tune::simc_for_ms(lp, &m, ms))
    {
        seeds.push(s.gains);
    }
    seeds
}

/// `emtd3 optimum` but for the paper's problem.
pub(crate) fn constrained_optimum(a: &LoopArgs, r: &RobustArgs, grid_points: Option<usize>) -> Result<(), Failure> {
    let grid_points = grid_points.unwrap_or(40_000);
    let p = crate::setup::plant(a)?;
    let mut lp = crate::setup::closed_loop(a, &p)?;
    let b = crate::setup::gain_box(a, &p)?;
    let (spec, objective) = (r.spec()?, r.objective(default_load(a, &p))?);
    let search = ConstrainedSearch { grid: Grid::Points(grid_points), ..ConstrainedSearch::new(objective, spec) };
    let start = Instant::now();
    let spinner = crate::setup::spinner(a.json, format!("searching {grid_points} grid points under {spec}"));
    let seeds = rule_seeds(&p, &lp, spec);
    let opt = find_constrained_optimum_from(&lp, &b, &search, &seeds);
    spinner.finish_and_clear();
    let opt = opt.or_else(|e| search_failure(spec, grid_points, e))?;
    let seconds = start.elapsed().as_secs_f64();
    if opt.gains.kp() == 0.0 {
        eprintln!("warning: the best gains under {spec} are Kp = 0, no control at all: loosen the spec or widen --box");
    } else {
        crate::setup::warn_edges(&b, opt.gains);
    }
    let mut v = optimum_json(&opt, objective, spec);
    v["seconds"] = json!(seconds);
    // Whether a rule's gains beat every grid point (the polish then ran from both).
    v["seed_beat_grid"] = json!(opt.seed.is_some());
    v["box"] = json!({"low": b.low(), "high": b.high()});
    v["at_box_edge"] = json!(crate::setup::box_edges(&b, opt.gains));
    v["dt"] = json!(lp.dt());
    v["samples"] = json!(lp.horizon());
    crate::setup::print(a.json, v, || {
        out!("{}", crate::setup::loop_line(&lp));
        out!("{}", crate::setup::box_line(&b));
        out!("spec      {spec}");
        out!("optimum   {:.4}", opt.gains);
        out!("{:<9} {:.6}  (integral, × Δt)", objective.name(), opt.value);
        out!("margins   {}", margins_short(Some(&opt.margins)));
        if !opt.active.is_empty() {
            out!("active    {}", opt.active.join(", "));
        }
        out!(
            "{} closed-loop runs ({} grid points), {} margins refined, in {seconds:.2} s",
            opt.evaluations,
            opt.grid_points,
            opt.margin_evaluations
        );
    });
    crate::setup::plot(a, &mut lp, &[("optimum", opt.gains)])
}

/// `emtd3 tradeoff`.
pub(crate) fn tradeoff(a: &LoopArgs, r: &RobustArgs, ms_values: &[f64], grid_points: usize) -> Result<(), Failure> {
    if r.ms.is_some() || r.robustness.is_some() {
        return fail(
            if r.ms.is_some() { "--ms" } else { "--robustness" },
            "",
            "the curve sets Ms itself; give its bounds with --ms-values",
        );
    }
    if ms_values.is_empty() || ms_values.len() > 64 {
        return fail("--ms-values", ms_values.len(), "from 1 to 64 Ms bounds");
    }
    let p = crate::setup::plant(a)?;
    let lp = crate::setup::closed_loop(a, &p)?;
    let b = crate::setup::gain_box(a, &p)?;
    let (spec, objective) = (r.spec()?, r.objective(default_load(a, &p))?);
    for &ms in ms_values {
        spec.with_ms(ms).or_else(|e| fail("--ms-values", num(ms), e))?;
    }
    let search = ConstrainedSearch { grid: Grid::Points(grid_points), ..ConstrainedSearch::new(objective, spec) };
    let spinner =
        crate::setup::spinner(a.json, format!("{} constrained optima of {grid_points} grid points", ms_values.len()));
    // Each bound's search seeded with the rules and SIMC tuned to it (see `rule_seeds`).
    let mut curve = Vec::with_capacity(ms_values.len());
    for &ms in ms_values {
        let spec = spec.with_ms(ms).or_else(|e| fail("--ms-values", num(ms), e))?;
        let s = ConstrainedSearch { spec, ..search };
        let optimum = match find_constrained_optimum_from(&lp, &b, &s, &rule_seeds(&p, &lp, spec)) {
            Ok(o) => Some(o),
            Err(TuneError::SpecInfeasible { .. }) => None,
            Err(e) => {
                spinner.finish_and_clear();
                return search_failure(spec, grid_points, e);
            }
        };
        curve.push(pid_tune::TradeoffPoint { ms_bound: ms, optimum });
    }
    spinner.finish_and_clear();
    let none: Vec<String> = curve
        .iter()
        .filter(|pt| pt.optimum.as_ref().is_some_and(|o| o.gains.kp() == 0.0))
        .map(|pt| num(pt.ms_bound))
        .collect();
    if !none.is_empty() {
        eprintln!(
            "warning: under Ms ≤ {} the best gains are Kp = 0, no control at all: loosen those bounds or widen --box",
            none.join(", ")
        );
    }
    if curve.iter().all(|p| p.optimum.is_none()) {
        let list: Vec<String> = ms_values.iter().map(|&m| num(m)).collect();
        return fail(
            "--ms-values",
            list.join(","),
            "no gains in the box meet any of these bounds; loosen them or widen --box",
        );
    }
    let rows: Vec<serde_json::Value> = curve
        .iter()
        .map(|pt| match &pt.optimum {
            Some(o) => {
                let mut v = optimum_json(o, objective, spec.with_ms(pt.ms_bound).unwrap_or(spec));
                v["ms_bound"] = json!(pt.ms_bound);
                v
            }
            None => json!({"ms_bound": pt.ms_bound, "error": "no grid point meets the spec"}),
        })
        .collect();
    crate::setup::print(a.json, json!({"objective": objective.name(), "curve": rows, "dt": lp.dt()}), || {
        out!("{}", crate::setup::loop_line(&lp));
        out!("objective {objective}");
        out!(
            "{:>8} {:>12} {:>9} {:>9} {:>9} {:>7} {:>7} {:>7}",
            "Ms ≤",
            "objective",
            "Kp",
            "τI (s)",
            "τD (s)",
            "Ms",
            "GM",
            "PM"
        );
        for pt in &curve {
            match &pt.optimum {
                Some(o) => {
                    let m = &o.margins;
                    out!(
                        "{:>8.2} {:>12.6} {:>9.4} {:>9.4} {:>9.4} {:>7.3} {:>7} {:>7}",
                        pt.ms_bound,
                        o.value,
                        o.gains.kp(),
                        o.gains.ti(),
                        o.gains.td(),
                        m.ms,
                        m.gm.map_or("∞".into(), |v| format!("{v:.2}")),
                        m.pm.map_or("∞".into(), |v| format!("{v:.1}°"))
                    );
                }
                None => out!("{:>8.2} no grid point meets it", pt.ms_bound),
            }
        }
    });
    match &a.plot {
        Some(dir) => plot_tradeoff(dir, objective, &curve),
        None => Ok(()),
    }
}

/// `margins --plot DIR`: `bode.{png,svg}` (|L| in dB and its phase, the crossovers marked) and
/// `nyquist.{png,svg}` (L with −1 and the circle of radius 1/Ms about it).
pub(crate) fn plot_margins(dir: &std::path::Path, lp: &ClosedLoop, g: Gains, m: &Margins) -> Result<(), Failure> {
    use emtd3_lab::plot::{Axes, Series, line_chart, panel};
    let fr =
        lp.frequency_response(pid_plant::DEFAULT_FREQUENCY_POINTS).or_else(|e| fail("--plot", dir.display(), e))?;
    let points = fr.loop_response(g, &lp.options());
    let (mut phase, mut last) = (Vec::with_capacity(points.len()), None::<f64>);
    for p in &points {
        // The phase unwrapped along the frequency, in degrees.
        let a = p.l.arg().to_degrees();
        let v = match last {
            Some(prev) => prev + (a - prev + 180.0).rem_euclid(360.0) - 180.0,
            None => a,
        };
        phase.push((p.omega, v));
        last = Some(v);
    }
    let magnitude: Vec<(f64, f64)> = points.iter().map(|p| (p.omega, 20.0 * p.l.norm().log10())).collect();
    let (w0, w1) = (points[0].omega, points[points.len() - 1].omega);
    let mut mag_series =
        vec![Series::line(format!("|L|, {g:.3}"), magnitude, 0), Series::line("", vec![(w0, 0.0), (w1, 0.0)], 5)];
    let mut phase_series = vec![Series::line("arg L", phase.clone(), 0)];
    if let (Some(pm), Some(wc)) = (m.pm, m.wc) {
        // The phase at ωc on the unwrapped curve's branch, and −180° on the same branch.
        let at = phase.iter().min_by(|a, b| (a.0 - wc).abs().total_cmp(&(b.0 - wc).abs())).map_or(pm - 180.0, |p| p.1);
        let reference = at - pm;
        phase_series.push(Series::line("", vec![(w0, reference), (w1, reference)], 5));
        phase_series.push(Series::line(format!("PM {pm:.1}° at ωc {wc:.3} rad/s"), vec![(wc, reference), (wc, at)], 3));
    }
    if let (Some(gm), Some(w180)) = (m.gm, m.w180) {
        let db = -20.0 * gm.log10();
        mag_series.push(Series::line(
            format!("GM {gm:.2} ({:.1} dB) at ω180 {w180:.3} rad/s", -db),
            vec![(w180, db), (w180, 0.0)],
            1,
        ));
    }
    let mut bode_mag = Axes::new("Bode: |L| at z = e^(jωΔt)", "ω (rad/s)", "dB");
    bode_mag.log_x = true;
    let mut bode_phase = Axes::new("Bode: arg L", "ω (rad/s)", "degrees");
    bode_phase.log_x = true;
    panel(&dir.join("bode"), &[(bode_mag, mag_series), (bode_phase, phase_series)])
        .or_else(|e| fail("--plot", dir.display(), e))?;
    let curve: Vec<(f64, f64)> = points.iter().filter(|p| p.l.norm() < 3.0).map(|p| (p.l.re, p.l.im)).collect();
    let r = 1.0 / m.ms;
    let circle: Vec<(f64, f64)> = (0..=200)
        .map(|k| core::f64::consts::TAU * k as f64 / 200.0)
        .map(|t| (-1.0 + r * t.cos(), r * t.sin()))
        .collect();
    let mut axes = Axes::new("Nyquist: L at z = e^(jωΔt), 0 < ω ≤ π/Δt", "Re L", "Im L");
    (axes.x_range, axes.y_range) = (Some((-2.5, 1.5)), Some((-2.0, 1.0)));
    let series = [
        Series::line(format!("L, {g:.3}"), curve, 0),
        Series::line(format!("|1 + L| = 1/Ms (Ms {:.3})", m.ms), circle, 3),
        Series::line("−1", vec![(-1.05, 0.0), (-0.95, 0.0)], 1),
        Series::line("", vec![(-1.0, -0.05), (-1.0, 0.05)], 1),
    ];
    line_chart(&dir.join("nyquist"), &axes, &series).or_else(|e| fail("--plot", dir.display(), e))?;
    eprintln!("wrote {}/bode.{{png,svg}} and {0}/nyquist.{{png,svg}}", dir.display());
    Ok(())
}

/// `tradeoff --plot DIR`: `tradeoff.{png,svg}`, the objective of the constrained optimum
/// against its Ms bound.
fn plot_tradeoff(
    dir: &std::path::Path,
    objective: Objective,
    curve: &[pid_tune::TradeoffPoint],
) -> Result<(), Failure> {
    use emtd3_lab::plot::{Axes, Series, line_chart};
    let points: Vec<(f64, f64)> =
        curve.iter().filter_map(|p| p.optimum.as_ref().map(|o| (p.ms_bound, o.value))).collect();
    let axes = Axes::new("the trade-off: performance against robustness", "Ms bound", objective.name());
    let series = [Series::line(objective.to_string(), points.clone(), 0), Series::dots("", points, 0)];
    line_chart(&dir.join("tradeoff"), &axes, &series).or_else(|e| fail("--plot", dir.display(), e))?;
    eprintln!("wrote {}/tradeoff.{{png,svg}}", dir.display());
    Ok(())
}
