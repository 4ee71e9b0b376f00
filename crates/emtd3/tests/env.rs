//! The PID-tuning environment (paper §III-B, docs/ENVIRONMENT.md).

use emtd3::*;
use pid_plant::{
    ClosedLoop, DelayRounding, DiscretePlant, Discretisation, GainBox, Gains, PidOptions, Profile, Saturation,
    Trajectory, TransferFunction, paper,
};
use rl_core::{Env, RlError};

fn env(cfg: PidEnvConfig) -> PidTuningEnv {
    PidTuningEnv::new(paper::closed_loop().unwrap(), paper::case_i_box(), cfg).unwrap()
}

#[test]
fn reward_is_scaled_negative_ise_and_info_keeps_the_ise() {
    let mut e = env(PidEnvConfig::default());
    let obs = e.reset(0).unwrap();
    assert_eq!(obs.len(), 30);
    assert_eq!(e.reward_scale(), 1.0 / (200.0 * 7.5 * 7.5));
    let step = e.step(&[2.0, 5.0, 1.0]).unwrap();
    let mut t = Trajectory::default();
    let ise = paper::closed_loop().unwrap().simulate(Gains::new(2.0, 5.0, 1.0).unwrap(), &mut t).unwrap();
    assert_eq!(step.info.ise, ise);
    assert!((step.reward + ise / 11250.0).abs() < 1e-15);
    let mut log = env(PidEnvConfig { reward_shape: RewardShape::Log, ..PidEnvConfig::default() });
    log.reset(0).unwrap();
    assert!((log.step(&[2.0, 5.0, 1.0]).unwrap().reward + (ise / 11250.0).ln()).abs() < 1e-12);
}

#[test]
fn the_state_is_every_twentieth_sample_of_y_u_and_setpoint() {
    let mut e = env(PidEnvConfig::default());
    let reset = e.reset(0).unwrap();
    assert!(reset[..20].iter().all(|&v| v == 0.0), "no control: y = u = 0");
    assert!(reset[20..].iter().all(|&v| v == 1.0), "y_sp / max|y_sp|");
    let s = e.step(&[2.8, 12.7, 5.3]).unwrap();
    let t = e.trajectory();
    for k in 0..10 {
        assert_eq!(s.observation[k], t.y[20 * k] / 7.5);
        assert_eq!(s.observation[10 + k], t.u[20 * k] / 100.0);
    }
}

#[test]
fn episodes_end_in_truncation_never_termination() {
    let mut e = env(PidEnvConfig { runs_per_episode: 3, ..PidEnvConfig::default() });
    e.reset(0).unwrap();
    let flags: Vec<(bool, bool)> =
        (0..3).map(|_| e.step(&[1.0, 5.0, 1.0]).map(|s| (s.terminated, s.truncated)).unwrap()).collect();
    assert_eq!(flags, vec![(false, false), (false, false), (false, true)]);
}

#[test]
fn ti_is_floored_and_actions_are_clamped_to_the_box() {
    let mut e = env(PidEnvConfig::default());
    e.reset(0).unwrap();
    let s = e.step(&[20.0, 0.0, 3.0]).unwrap();
    assert_eq!(s.info.gains.to_array(), [15.0, 0.01, 3.0]);
    // The floor is the box's: another box, another floor.
    let lp = paper::closed_loop().unwrap();
    let b = paper::case_i_box().with_ti_floor(0.5).unwrap();
    let mut e = PidTuningEnv::new(lp, b, PidEnvConfig::default()).unwrap();
    assert_eq!(e.step(&[2.0, 0.0, 3.0]).unwrap().info.gains.ti(), 0.5);
}

#[test]
fn a_diverging_loop_gives_a_finite_capped_reward() {
    // An open-loop unstable plant with a weak controller blows up.
    let tf = TransferFunction::new(&[1.0], &[1.0, -0.5]).unwrap().with_dead_time(3.0).unwrap();
    let plant = DiscretePlant::new(&tf, 1.0, Discretisation::Zoh, DelayRounding::Exact).unwrap();
    let lp = ClosedLoop::new(
        plant,
        Saturation::new(-1e9, 1e9).unwrap(),
        PidOptions::default(),
        Profile::constant(1.0).unwrap(),
        400,
    )
    .unwrap();
    let mut e = PidTuningEnv::new(lp, GainBox::new([0.0; 3], [10.0; 3]).unwrap(), PidEnvConfig::default()).unwrap();
    e.reset(0).unwrap();
    let s = e.step(&[10.0, 0.01, 10.0]).unwrap();
    assert!(s.info.diverged && s.info.ise.is_infinite());
    assert_eq!(s.reward, -10.0);
    assert!(s.observation.iter().all(|v| v.is_finite() && v.abs() <= 10.0));
}

#[test]
fn bad_actions_and_settings_are_errors() {
    let mut e = env(PidEnvConfig::default());
    assert!(matches!(e.step(&[1.0, 2.0]), Err(RlError::Length { .. })));
    assert!(matches!(e.step(&[1.0, f64::NAN, 2.0]), Err(RlError::NonFinite { index: 1, .. })));
    let lp = paper::closed_loop().unwrap();
    assert!(matches!(
        GainBox::new([-1.0, 0.0, 0.0], [1.0; 3]),
        Err(pid_plant::PlantError::InvalidGainBox { dim: 0, .. })
    ));
    for bad in [
        PidEnvConfig { stride: 0, ..PidEnvConfig::default() },
        PidEnvConfig { runs_per_episode: 0, ..PidEnvConfig::default() },
        PidEnvConfig { reward_scale: RewardScale::Fixed(-1.0), ..PidEnvConfig::default() },
    ] {
        assert!(
            matches!(PidTuningEnv::new(lp.clone(), paper::case_i_box(), bad), Err(Emtd3Error::InvalidConfig { .. })),
            "{bad:?}"
        );
    }
}

#[test]
fn an_env_with_nothing_to_control_or_a_stride_past_the_run_is_refused_by_name() {
    // A setpoint of 0 and no disturbance: the loop has nothing to control.
    let lp = paper::closed_loop().unwrap();
    let zero =
        ClosedLoop::new(lp.plant().clone(), lp.actuator(), lp.options(), Profile::constant(0.0).unwrap(), 200).unwrap();
    match PidTuningEnv::new(zero, paper::case_i_box(), PidEnvConfig::default()) {
        Err(e @ Emtd3Error::InvalidConfig { .. }) => assert!(e.to_string().contains("something to control"), "{e}"),
        other => panic!("{:?}", other.err()),
    }
    let long = PidEnvConfig { stride: 201, ..PidEnvConfig::default() };
    assert!(matches!(
        PidTuningEnv::new(paper::closed_loop().unwrap(), paper::case_i_box(), long),
        Err(Emtd3Error::InvalidConfig { what: "stride", .. })
    ));
}
