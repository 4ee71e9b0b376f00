//! The crates composed through their traits, and the reproduction runner's guarantees.

use emtd3::{PidEnvConfig, PidTuningEnv};
use emtd3_lab::Case;
use emtd3_lab::LabError;
use emtd3_lab::reproduce::{Scored, merge, run_one, run_shard, summary};
use emtd3_lab::study::Preset;
use pid_plant::{Gains, paper};
use pid_tune::{OptimumSearch, find_optimum};
use rl_core::{Env, RandomAgent, TrainConfig, UniformReplay, train};

#[test]
fn any_agent_tunes_the_pid_environment_through_the_traits() {
    let mut env =
        PidTuningEnv::new(paper::closed_loop().unwrap(), paper::case_i_box(), PidEnvConfig::default()).unwrap();
    let mut eval = env.clone();
    let mut agent = RandomAgent::new(env.observation_dim(), 3, 1).unwrap();
    let mut buf = UniformReplay::new(100, env.observation_dim(), 3).unwrap();
    let cfg = TrainConfig { interactions: 50, eval_every: 25, ..Default::default() };
    let report = train(&mut env, Some(&mut eval), &mut agent, &mut buf, &cfg, |_| {}).unwrap();
    assert_eq!(report.infos.len(), 50);
    assert_eq!(report.episodes, 5);
    // Every info's ISE is the loop's ISE of the gains it reports.
    let mut lp = paper::closed_loop().unwrap();
    let mut t = pid_plant::Trajectory::default();
    for info in report.infos.iter().take(5) {
        assert_eq!(lp.ise_or_inf(info.gains, &mut t), info.ise);
    }
    // The random agent's deterministic action is the box centre.
    assert_eq!(report.evaluations[0].action, vec![7.5, 7.5, 5.0]);
}

#[test]
fn the_environment_and_the_optimum_search_see_the_same_loop() {
    let lp = paper::closed_loop().unwrap();
    let opt = find_optimum(&lp, &paper::case_i_box(), &OptimumSearch::with_step([1.0; 3])).unwrap();
    let mut env = PidTuningEnv::new(lp, paper::case_i_box(), PidEnvConfig::default()).unwrap();
    env.reset(0).unwrap();
    assert_eq!(env.step(&opt.gains.to_array()).unwrap().info.ise, opt.ise);
    // τI = 0 on the grid is the environment's floor too: the box's.
    assert_eq!(env.step(&[1.0, 0.0, 1.0]).unwrap().info.gains.ti(), paper::case_i_box().ti_floor());
}

fn without_time(mut p: emtd3_lab::reproduce::Partial) -> emtd3_lab::reproduce::Partial {
    p.records.iter_mut().for_each(|r| r.seconds = 0.0);
    p
}

#[test]
fn shards_merge_into_the_same_result_as_one_run() {
    let opt = Scored { gains: Gains::new(2.8, 12.7, 5.3).unwrap(), ise: 797.49 };
    let (seeds, n) = (3, 80);
    let whole = run_shard(Case::I, Preset::Tuned, seeds, n, 0, 1, opt, || {}).unwrap();
    let parts = (0..2).map(|i| run_shard(Case::I, Preset::Tuned, seeds, n, i, 2, opt, || {}).unwrap()).collect();
    let parts: Vec<_> = parts;
    let merged = merge(parts.clone()).unwrap();
    assert!(without_time(merged.clone()) == without_time(whole.clone()), "merged shards differ from one run");
    // A missing shard or a shard given twice is refused, not merged into a summary claiming all seeds.
    assert!(matches!(merge(vec![parts[0].clone()]), Err(LabError::MissingRecords { have: 2, seeds: 3, .. })));
    assert!(matches!(merge(vec![]), Err(LabError::MergeEmpty)));
    let mut other = parts[1].clone();
    other.interactions += 1;
    assert!(matches!(merge(vec![parts[0].clone(), other]), Err(LabError::MergeMismatch)));
    let twice = vec![parts[0].clone(), parts[0].clone(), parts[1].clone()];
    assert!(matches!(merge(twice), Err(LabError::DuplicateRecord { seed: 0, .. })));
    let (a, b) = (summary(&without_time(merged)).unwrap(), summary(&without_time(whole)).unwrap());
    assert_eq!(a, b);
    assert_eq!(a.algorithms["emtd3"].seeds, 3);
    // The documented keys of summary.json.
    let mut a = serde_json::to_value(&a).unwrap();
    assert_eq!(a["optimum"]["kp"], 2.8);
    for key in ["case", "seeds", "interactions", "optimum", "algorithms", "classical_rules"] {
        assert!(a.get(key).is_some(), "summary.json lacks {key}");
    }
    for m in ["emtd3", "td3", "sac", "random_search", "nelder_mead"] {
        let alg = a["algorithms"][m].take();
        for key in ["final_ise_ratio", "interactions_to_5pct", "coverage", "seconds_per_run"] {
            assert!(alg.get(key).is_some(), "{m} lacks {key}");
        }
        assert!(alg["interactions_to_5pct"].get("never").is_some());
    }
}

#[test]
fn the_same_seed_gives_the_same_record_whatever_the_thread_count() {
    let opt = Scored { gains: Gains::new(2.8, 12.7, 5.3).unwrap(), ise: 797.49 };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run_shard(Case::II, Preset::Tuned, 2, 120, 0, 1, opt, || {}).unwrap());
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| run_shard(Case::II, Preset::Tuned, 2, 120, 0, 1, opt, || {}).unwrap());
    assert!(without_time(one) == without_time(two), "thread count changed a record");
}

#[test]
fn black_box_baselines_respect_the_budget_and_improve_monotonically() {
    for m in ["random_search", "nelder_mead"] {
        let r = run_one(Case::I, Preset::Tuned, m, 4, 200).unwrap();
        assert_eq!(r.explored.len(), 200, "{m}");
        assert_eq!(r.curve.len(), 20);
        assert!(r.curve.windows(2).all(|w| w[1].1 <= w[0].1), "{m}: best-so-far never worsens");
        assert_eq!(r.final_ise, r.curve.last().unwrap().1);
        assert!(paper::case_i_box().contains(r.final_gains.to_array()) || r.final_gains.ti() == 0.01);
    }
    assert!(matches!(run_one(Case::I, Preset::Tuned, "gradient_descent", 0, 10), Err(LabError::UnknownMethod(_))));
}
