//! How a downstream user tunes their own plant: a third-order process with dead time.
//!
//! ```text
//! cargo run --release --example custom_plant
//! ```
//!
//! `G(s) = 2 e^{−4s} / ((8s + 1)(3s + 1)(s + 1))`, sampled at 0.5 s for 300 samples, setpoint
//! step to 1 at t = 0 and a load disturbance of −0.5 at the plant input from t = 75 s, actuator
//! in `[0, 5]`, derivative filter `T_f = 0.5 s`, back-calculation anti-windup, the integral in
//! seconds (`Σ e Δt`, so τI means what SIMC means by it); gains in `[0, 5] × [0, 30] × [0, 10]`.

use emtd3::{TuneConfig, tune};
use pid_plant::{
    AntiWindup, ClosedLoop, DelayRounding, DerivativeFilter, DiscretePlant, Discretisation, Disturbance,
    DisturbanceInput, GainBox, IntegralSum, PidOptions, Profile, Saturation, Trajectory, TransferFunction,
};
use pid_tune::{OptimumSearch, find_optimum, tuning};

fn main() {
    emtd3_lab::no_arguments();
    emtd3_lab::exit_on_error(run());
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    // (8s + 1)(3s + 1)(s + 1) = 24 s³ + 35 s² + 12 s + 1
    let plant = TransferFunction::new(&[2.0], &[24.0, 35.0, 12.0, 1.0])?.with_dead_time(4.0)?;
    let discrete = DiscretePlant::new(&plant, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
    let options = PidOptions {
        derivative_filter: Some(DerivativeFilter::Time(0.5)),
        anti_windup: AntiWindup::BackCalculation { tracking_time: 5.0 },
        integral: IntegralSum::Rectangle,
        ..PidOptions::default()
    };
    let mut lp =
        ClosedLoop::new(discrete, Saturation::new(0.0, 5.0)?, options, Profile::constant(1.0)?, 300)?.with_disturbance(
            Disturbance { input: DisturbanceInput::PlantInput, profile: Profile::steps(0.0, &[(150, -0.5)])? },
        );
    let gain_box = GainBox::new([0.0; 3], [5.0, 30.0, 10.0])?;

    let result = tune(&lp, &gain_box, &TuneConfig::tuned_for_paper_loop(), 0)?;
    let opt = find_optimum(&lp, &gain_box, &OptimumSearch::with_step([0.1, 0.5, 0.2]))?;
    let simc = tuning::Rule::Simc { tau_c: None }.gains(&plant)?;
    let simc_ise = lp.ise_or_inf(simc, &mut Trajectory::default());

    emtd3_lab::out!("{:<10} {:>8} {:>8} {:>8} {:>10} {:>8}", "", "Kp", "τI", "τD", "ISE", "ratio");
    for (name, g, ise) in
        [("EMTD3", result.gains, result.ise), ("optimum", opt.gains, opt.ise), ("SIMC", simc, simc_ise)]
    {
        emtd3_lab::out!(
            "{name:<10} {:>8.3} {:>8.3} {:>8.3} {:>10.3} {:>8.4}",
            g.kp(),
            g.ti(),
            g.td(),
            ise,
            ise / opt.ise
        );
    }
    Ok(())
}
