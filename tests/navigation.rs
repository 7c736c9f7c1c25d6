//! `navigate_to` holds its goal as a pilot does: integral action takes out a steady current and
//! a held object's weight, which a proportional controller leaves as a standing error.

mod common;

use aquabot_engine::core::reset::{self, StepStatus};
use aquabot_robot::Command;
use common::repo;

/// Runs one `navigate_to` to `goal` (tolerance 0.05 m, 30 s) from the grasping scene's start
/// with the rock in the jaws, in a steady current of `current_mps` across the pool (y).
/// Returns the final distance to the goal by ground truth, or why the step failed.
fn navigate(seed: u64, goal: [f64; 3], current_mps: f64) -> Result<f64, String> {
    let mut task = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec;
    task.scene.current =
        aquabot_spec::task::Current { mean_mps: [0.0, current_mps, 0.0], sigma_mps: 0.0, ..Default::default() };
    let spec = aquabot_spec::task::ResetStep::NavigateTo {
        position_m: goal,
        jitter_m: [0.0; 3],
        yaw_deg: None,
        tolerance_m: 0.05,
        yaw_tolerance_deg: 15.0,
        timeout_s: 30.0,
        pid: None,
    };
    let robots = aquabot_backends::for_rig(None, &aquabot_robot::RobotRequest::default()).unwrap();
    let mut robot = robots.build().unwrap();
    aquabot_robot::reset_scene(robot.as_mut(), &task.scene, seed, Some("rock")).unwrap();
    let mut step = reset::build(&spec, &task.scene, seed).expect("a plain reset step");
    let mut rng = aquabot_types::rng::Rng::new(seed);
    let t0 = robot.time_s();
    step.start(robot.as_mut(), t0, &mut rng).unwrap();
    loop {
        let (t, pose, proprio) = (robot.time_s(), robot.pose_estimate(), robot.proprioception());
        match step.step(t, &pose, &proprio) {
            StepStatus::Done => break,
            StepStatus::Failed(r) => return Err(r),
            StepStatus::Running(a) => {
                robot.send(&Command { action: a, ..Command::IDLE }).unwrap();
                robot.advance(0.01).unwrap();
            }
        }
    }
    let truth = robot.privileged().unwrap();
    assert_eq!(truth.held.as_deref(), Some("rock"), "seed {seed}: the rock stays in the jaws");
    let p = truth.position_m;
    Ok((0..3).map(|i| (p[i] - goal[i]).powi(2)).sum::<f64>().sqrt())
}

/// 20 seeds per water: goal heights spread over 0.2-1.2 m, the goal's x and y drawn per seed
/// inside the reset's area; in still water and in a steady 0.15 m/s cross current.
#[test]
fn navigate_to_reaches_5_cm_at_every_height_holding_the_rock_in_still_water_and_a_cross_current() {
    let mut failures = Vec::new();
    for current in [0.0, 0.15] {
        for seed in 0..20u64 {
            let mut rng = aquabot_types::rng::Rng::new(1000 + seed);
            let height = 0.2 + 1.0 * seed as f64 / 19.0;
            let goal = [rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), height];
            match navigate(seed, goal, current) {
                // Settled within tolerance by its own (localised) fix; ground truth within 2 cm more.
                Ok(d) if d < 0.07 => {}
                Ok(d) => {
                    failures.push(format!("{current} m/s, seed {seed} at {height:.2} m: ended {d:.3} m from the goal"))
                }
                Err(r) => failures.push(format!("{current} m/s, seed {seed} at {height:.2} m: {r}")),
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The shipped cross-current variant of grasping: the reset holds its goal in the current and
/// the scripted expert leans into the drift (20 episodes of experiments/grasping_current_expert.yaml).
#[test]
fn the_expert_grasps_in_a_steady_cross_current_and_the_resets_hold() {
    let csv = common::run_and_query(
        "experiments/grasping_current_expert.yaml",
        &[],
        "SELECT sum(state = 'COMPLETE'), sum(success = 1), count(*) FROM trial_summary",
    );
    let row: Vec<usize> = csv.lines().nth(1).unwrap().split(',').map(|v| v.trim().parse().unwrap()).collect();
    let (judged, grasped, trials) = (row[0], row[1], row[2]);
    assert_eq!(trials, 20, "{csv}");
    // A trial whose reset fails is FAIL (not judged); a judged one is COMPLETE.
    assert!(judged >= 19, "resets held on {judged} of 20: {csv}");
    assert!(grasped >= 18, "the expert grasped {grasped} of 20: {csv}");
}

/// A sweep over the current's speed (`grid: {disturbance: current_mps}`) runs each value on its
/// own copy of the task, as a sweep over gains runs each gain: the expert grasps in still water
/// and cannot at 0.3 m/s (the thrust limit the README gives).
#[test]
fn a_sweep_over_the_current_runs_each_speed_and_finds_where_the_expert_gives_out() {
    let csv = common::run_and_query(
        "experiments/grasping_current_sweep.yaml",
        &["--episodes", "3"],
        "SELECT variant, sum(state = 'COMPLETE'), sum(success = 1) FROM trial_summary GROUP BY variant",
    );
    let row = |v: &str| -> (usize, usize) {
        let line = csv.lines().find(|l| l.starts_with(&format!("{v},"))).unwrap_or_else(|| panic!("no {v}: {csv}"));
        let f: Vec<usize> = line.split(',').skip(1).map(|x| x.trim().parse().unwrap()).collect();
        (f[0], f[1])
    };
    assert_eq!(csv.lines().count(), 1 + 7, "one arm per value: {csv}");
    assert_eq!(row("current_mps=0"), (3, 3), "{csv}");
    let (judged, grasped) = row("current_mps=0.3");
    assert_eq!((judged, grasped), (3, 0), "{csv}");
}
