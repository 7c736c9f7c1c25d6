//! Unit tests of detectors and reset steps on hand-made inputs.

use crate::core::detect::{self, DetectorInput};
use crate::core::policy::EpisodeContext;
use crate::core::reset::{self, StepStatus};
use aquabot_robot::{action, Command, FixQuality, GroundTruth, ObjectTruth, PoseEstimate, Proprioception};
use aquabot_spec::task;

fn pose(p: [f64; 3]) -> PoseEstimate {
    PoseEstimate { t_s: 0.0, position_m: p, rpy_rad: [0.0; 3], quality: FixQuality::Good }
}

fn closing() -> Command {
    let mut c = Command::IDLE;
    c.action[action::CLOSE] = 1.0;
    c
}

fn input<'a>(
    t: f64,
    proprio: &'a Proprioception,
    pose: &'a PoseEstimate,
    cmd: &'a Command,
    truth: Option<&'a GroundTruth>,
    ctx: &'a EpisodeContext,
) -> DetectorInput<'a> {
    DetectorInput {
        t_s: t,
        proprio,
        pose,
        command: cmd,
        truth,
        policy_done: false,
        decision: None,
        context: ctx,
        front: None,
    }
}

#[test]
fn gripper_stall_fires_only_after_hold_and_resets_when_the_gripper_moves() {
    let spec = task::Detector::GripperStall {
        hold_s: 1.0,
        closed_below: 0.05,
        moving_above: 0.05,
        opening: task::OpeningSource::Proprioception,
    };
    let mut d = detect::build(&spec, &detect::DetectorEnv { has_truth: true, jaw_gauge: None }).unwrap();
    let ctx = EpisodeContext::default();
    let p = pose([0.0; 3]);
    let cmd = closing();
    let still = Proprioception { gripper_opening: 0.5, gripper_rate: 0.0, ..Default::default() };
    let moving = Proprioception { gripper_opening: 0.5, gripper_rate: -0.8, ..Default::default() };
    let mut t = 0.0;
    // 0.9 s of stall: not yet.
    for _ in 0..90 {
        assert!(!d.update(&input(t, &still, &p, &cmd, None, &ctx)));
        t += 0.01;
    }
    // The jaws move: the hold starts over.
    assert!(!d.update(&input(t, &moving, &p, &cmd, None, &ctx)));
    t += 0.01;
    let mut fired_at = None;
    for _ in 0..150 {
        if d.update(&input(t, &still, &p, &cmd, None, &ctx)) {
            fired_at = Some(t);
            break;
        }
        t += 0.01;
    }
    let fired = fired_at.expect("a 1 s stall must fire");
    assert!((fired - (0.91 + 1.0)).abs() < 0.02, "fired at {fired}");
    // Fully closed (a miss) never fires, nor does a stall without a close command.
    d.reset();
    let closed = Proprioception { gripper_opening: 0.01, gripper_rate: 0.0, ..Default::default() };
    let idle = Command::IDLE;
    for k in 0..300 {
        let t = k as f64 * 0.01;
        assert!(!d.update(&input(t, &closed, &p, &cmd, None, &ctx)));
    }
    d.reset();
    for k in 0..300 {
        let t = k as f64 * 0.01;
        assert!(!d.update(&input(t, &still, &p, &idle, None, &ctx)));
    }
}

fn zone(name: &str, min: [f64; 3], max: [f64; 3]) -> task::Zone {
    task::Zone {
        name: name.into(),
        kind: task::ZoneKind::Bin,
        region: aquabot_spec::Region { min, max },
        category: Some("rock".into()),
    }
}

fn truth_with(obj: [f64; 3], held: bool) -> GroundTruth {
    GroundTruth {
        t_s: 0.0,
        position_m: [0.0; 3],
        rpy_rad: [0.0; 3],
        velocity_body: [0.0; 6],
        objects: vec![ObjectTruth {
            name: "rock".into(),
            category: "rock".into(),
            position_m: obj,
            yaw_rad: 0.0,
            velocity_mps: [0.0; 3],
            resting_on_floor: !held,
            grips: Vec::new(),
        }],
        held: held.then(|| "rock".to_string()),
        jaw_center_m: [0.0; 3],
    }
}

#[test]
fn object_in_region_needs_the_object_inside_released_for_the_hold_time() {
    let spec = task::Detector::ObjectInRegion {
        object: Some("rock".into()),
        zone: "bin_for_class".into(),
        hold_s: 0.5,
        released: true,
    };
    let mut d = detect::build(&spec, &detect::DetectorEnv { has_truth: true, jaw_gauge: None }).unwrap();
    assert!(
        detect::build(&spec, &detect::DetectorEnv::default()).is_err(),
        "without object positions it must refuse to build"
    );
    let ctx = EpisodeContext {
        zones: vec![zone("bin_rock", [1.0, 1.0, 0.0], [1.6, 1.6, 0.3])],
        classified: Some("rock".into()),
        ..Default::default()
    };
    let (pr, p, cmd) = (Proprioception::default(), pose([0.0; 3]), Command::IDLE);
    let outside = truth_with([0.0, 0.0, 0.03], false);
    let inside_held = truth_with([1.3, 1.3, 0.03], true);
    let inside = truth_with([1.3, 1.3, 0.03], false);
    for k in 0..100 {
        assert!(!d.update(&input(k as f64 * 0.01, &pr, &p, &cmd, Some(&outside), &ctx)));
    }
    for k in 100..200 {
        assert!(!d.update(&input(k as f64 * 0.01, &pr, &p, &cmd, Some(&inside_held), &ctx)), "still held");
    }
    let mut fired = None;
    for k in 200..300 {
        if d.update(&input(k as f64 * 0.01, &pr, &p, &cmd, Some(&inside), &ctx)) {
            fired = Some(k);
            break;
        }
    }
    assert_eq!(fired, Some(250));
}

#[test]
fn sequence_fires_with_its_last_detector_in_order() {
    let spec = task::Detector::Sequence { of: vec![task::Detector::PolicyDone {}, task::Detector::Classified {}] };
    let mut d = detect::build(&spec, &detect::DetectorEnv { has_truth: true, jaw_gauge: None }).unwrap();
    let ctx = EpisodeContext::default();
    let (pr, p, cmd) = (Proprioception::default(), pose([0.0; 3]), Command::IDLE);
    let mut i = input(0.0, &pr, &p, &cmd, None, &ctx);
    i.decision = Some("rock");
    assert!(!d.update(&i), "classified before policy_done must not complete the sequence");
    i.policy_done = true;
    assert!(d.update(&i));
}

#[test]
fn navigate_to_reaches_its_tolerance_and_fails_at_its_timeout() {
    let spec = task::ResetStep::NavigateTo {
        position_m: [0.5, 0.0, 0.5],
        jitter_m: [0.0; 3],
        yaw_deg: None,
        tolerance_m: 0.1,
        yaw_tolerance_deg: 15.0,
        timeout_s: 5.0,
        pid: None,
    };
    let scene =
        aquabot_spec::load_task(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks/grasping.yaml"))
            .unwrap()
            .spec
            .scene;
    let mut step = reset::build(&spec, &scene, 1).expect("a plain reset step");
    let mut robot = sim_robot();
    aquabot_robot::reset_scene(robot.as_mut(), &scene, 1, None).unwrap();
    let mut rng = aquabot_types::rng::Rng::new(1);
    step.start(robot.as_mut(), 0.0, &mut rng).unwrap();
    let mut done_at = None;
    for k in 0..3000 {
        let t = k as f64 * 0.01;
        let pose = robot.pose_estimate();
        match step.step(t, &pose, &robot.proprioception()) {
            StepStatus::Done => {
                done_at = Some(t);
                break;
            }
            StepStatus::Failed(r) => panic!("failed: {r}"),
            StepStatus::Running(a) => {
                robot.send(&Command { action: a, ..Command::IDLE }).unwrap();
                robot.advance(0.01).unwrap();
            }
        }
    }
    assert!(done_at.is_some(), "navigate_to never reached its goal");
    let p = robot.privileged().unwrap().position_m;
    let d = ((p[0] - 0.5).powi(2) + p[1].powi(2) + (p[2] - 0.5).powi(2)).sqrt();
    assert!(d < 0.1 + 0.03, "ended {d:.3} m from the goal");
    // An unreachable goal (the robot is never stepped) fails at the timeout with a reason.
    let mut step = reset::build(&spec, &scene, 1).expect("a plain reset step");
    step.start(robot.as_mut(), 0.0, &mut rng).unwrap();
    let far = pose([-1.5, -1.5, 0.2]);
    let mut failed = None;
    for k in 0..700 {
        if let StepStatus::Failed(r) = step.step(k as f64 * 0.01, &far, &Proprioception::default()) {
            failed = Some((k, r));
            break;
        }
    }
    let (k, reason) = failed.expect("must time out");
    assert!((500..=502).contains(&k), "timed out at tick {k}");
    assert!(reason.contains("did not reach"), "{reason}");
}

#[test]
fn back_off_runs_its_velocity_for_its_duration() {
    let spec = task::ResetStep::BackOff {
        velocity: [(aquabot_spec::Axis::Surge, -0.5), (aquabot_spec::Axis::Heave, 0.5)].into_iter().collect(),
        duration_s: 2.0,
    };
    let scene =
        aquabot_spec::load_task(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks/grasping.yaml"))
            .unwrap()
            .spec
            .scene;
    let mut step = reset::build(&spec, &scene, 1).expect("a plain reset step");
    let mut robot = sim_robot();
    let mut rng = aquabot_types::rng::Rng::new(1);
    step.start(robot.as_mut(), 10.0, &mut rng).unwrap();
    let (p, pr) = (pose([0.0; 3]), Proprioception::default());
    let mut running = 0;
    let mut k = 0;
    loop {
        match step.step(10.0 + k as f64 * 0.01, &p, &pr) {
            StepStatus::Running(a) => {
                assert_eq!((a[action::SURGE], a[action::HEAVE]), (-0.5, 0.5));
                running += 1;
            }
            StepStatus::Done => break,
            StepStatus::Failed(r) => panic!("{r}"),
        }
        k += 1;
    }
    assert_eq!(running, 200, "2 s at 100 Hz");
}

/// The embedded simulator, from the robot factory as the workflows get it.
fn sim_robot() -> Box<dyn aquabot_robot::Robot> {
    aquabot_backends::for_rig(None, &aquabot_robot::RobotRequest::default()).unwrap().build().unwrap()
}

/// This test binary installs no native side: a learned kind whose checkpoint exists is refused
/// as needing libtorch before anything moves, and the jaw gauge's maker is not there.
#[test]
fn learned_kinds_and_the_jaw_gauge_need_the_native_side() {
    use crate::core::policy::PolicyError;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = aquabot_spec::load_task(&dir.join("../../tasks/grasping.yaml")).unwrap();
    for kind in ["bc", "classifier"] {
        let spec: task::Policy =
            serde_json::from_str(&format!(r#"{{"{kind}": {{"checkpoint": "Cargo.toml"}}}}"#)).unwrap();
        let err = crate::policies::build(&spec, dir, &task.spec.scene).err().map(|e| e.to_string());
        assert_eq!(err, Some(PolicyError::NotLoaded(spec.kind()).to_string()));
    }
    assert!(matches!(crate::native::learned("a test"), Err(crate::native::NativeError::NotLoaded("a test", _))));
    assert!(matches!(crate::native::vision("a test"), Err(crate::native::NativeError::NotLoaded("a test", _))));
}

/// The scripted expert's labels on ten seconds of a robot 0.4 m short of the rock, level with
/// it, moving at `velocity` (pool frame, yaw 0) while the vehicle is given `stick` (surge,
/// sway): the first label and the last.
fn expert_labels(velocity: [f64; 2], stick: [f64; 2]) -> ([f64; action::DIM], [f64; action::DIM]) {
    use crate::core::policy::{Observation, Policy};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = aquabot_spec::load_task(&dir.join("../../tasks/grasping.yaml")).unwrap();
    let mut expert =
        crate::policies::expert::ScriptedExpert::new(task::Skill::Grasp, None, 0.5, 0.0, 0.0, 10.0, &task.spec.scene);
    expert.start(1);
    let ctx = EpisodeContext { pool_m: [4.0, 4.0, 1.5], zones: Vec::new(), classified: None, released_at: None };
    let mut truth = truth_with([0.65, 0.0, 0.03], false);
    truth.jaw_center_m = [0.25, 0.0, 0.03];
    truth.velocity_body[..2].copy_from_slice(&velocity);
    let mut motion = [0.0; 6];
    motion[..2].copy_from_slice(&stick);
    let mut labels = Vec::new();
    for k in 0..100 {
        truth.t_s = k as f64 * 0.1;
        let obs = Observation {
            t_s: truth.t_s,
            proprio: Proprioception { t_s: truth.t_s, gripper_opening: 1.0, ..Proprioception::default() },
            pose: pose(truth.position_m),
            frames: &[],
            privileged: Some(&truth),
            context: &ctx,
            last_motion: motion,
        };
        labels.push(expert.act(&obs)[0]);
    }
    (labels[0], labels[99])
}

/// Labelling a DAgger episode the expert sees another policy's stick move the vehicle. A driver
/// that hesitates (no stick, no motion) is no current: the label after ten seconds of it is the
/// first one (judged against its own stick, the expert took the motion its stick did not bring
/// for a drift and leaned to full stick: sorting's and grasping's DAgger labels ran past 0.85 on
/// 10-35 % of steps, where its own demonstrations never pass 0.65). A vehicle drifting sideways
/// under a still stick is a current, and the label leans against it.
#[test]
fn the_expert_leans_against_a_drift_the_stick_does_not_explain_and_not_against_a_still_driver() {
    let (first, last) = expert_labels([0.0, 0.0], [0.0, 0.0]);
    assert!(first[action::SURGE] > 0.1, "the expert drives toward the rock: {first:?}");
    for i in 0..action::DIM {
        assert!((first[i] - last[i]).abs() < 1e-9, "axis {i}: {} then {} after 10 s", first[i], last[i]);
    }
    // The vehicle moves as the stick says (0.5 m/s per unit of stick): no drift either.
    let (first, last) = expert_labels([0.2, 0.0], [0.4, 0.0]);
    assert!(first.iter().zip(last).all(|(a, b)| (a - b).abs() < 1e-9), "{first:?} then {last:?}");
    // Drifting left (+y) at 0.1 m/s with the stick still: after a few seconds a lean to the right.
    let (first, last) = expert_labels([0.0, 0.1], [0.0, 0.0]);
    assert!(last[action::SWAY] < first[action::SWAY] - 0.05, "{first:?} then {last:?}");
}
