//! The training data of trash sorting's classify stage: labelled front-camera frames of held
//! objects (the policy that uses the trained model is `aquabot_learned::classifier_policy`).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use crate::core::clock::SimClock;
use crate::episode::{run_episode, EpisodePlan};
use crate::EngineError;
use aquabot_robot::{action, CameraId, Command, RobotFactory};
use aquabot_spec::task::Policy as PolicySpec;
use aquabot_spec::{Loaded, TaskSpec};
use aquabot_types::rng::Rng;

/// What [`collect_held_frames`] wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HeldFrames {
    pub episodes: usize,
    /// Episodes in which the expert's own grasp held the object (the others put it in the jaws).
    pub grasped: usize,
    pub images: usize,
    /// Images per category.
    pub per_class: std::collections::BTreeMap<String, usize>,
}

/// Writes an image folder of front-camera frames of held objects. Per episode the scripted
/// expert grasps the scene's object (the task's first stage; with `spawn: one_of`, the object the
/// episode's seed draws); where its grasp fails the object is put in the jaws instead. Then the
/// robot hovers and turns with random stick for `frames` frames at 5 Hz, each saved as
/// `<out>/<category>/<object>_<seed>_<k>.png`. The folder is written beside `out` and renamed
/// into place when complete; an existing `out` is refused.
pub async fn collect_held_frames(
    task: &Loaded<TaskSpec>,
    episodes: usize,
    frames: usize,
    seed: u64,
    robots: &dyn RobotFactory,
    out: &Path,
) -> Result<HeldFrames, EngineError> {
    let io = |p: &Path, source: std::io::Error| EngineError::Io { path: p.to_path_buf(), source };
    if out.exists() {
        return Err(EngineError::OutputExists(out.to_path_buf()));
    }
    let tmp = out.with_extension("partial");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    }
    let scene = &task.spec.scene;
    let mut grasp_task = task.spec.clone();
    grasp_task.stages.truncate(1);
    let expert: PolicySpec = serde_json::from_value(serde_json::json!({"scripted_expert": {"skill": "grasp"}}))
        .expect("the grasp expert's spec is a constant that parses");
    let jaw_gauge = super::gauge::jaw_gauge(&grasp_task, None, robots)?;
    let stop = AtomicBool::new(false);
    let mut robot = robots.build()?;
    let backend = robots.backend();
    let no_sim = || EngineError::Unsupported {
        backend,
        what: "collecting held frames places objects in the jaws: it needs a simulator",
    };
    let (mut per_class, mut images, mut grasped) = (std::collections::BTreeMap::new(), 0, 0);
    for e in 0..episodes {
        let ep_seed = aquabot_types::rng::trial_seed(seed, e as i64);
        let plan = EpisodePlan {
            task: &grasp_task,
            task_dir: task.dir(),
            policy_override: Some(&expert),
            gains: [1.0; 6],
            seed: ep_seed,
            telemetry_hz: 1.0,
            record_cameras: Vec::new(),
            jaw_gauge: jaw_gauge.as_ref(),
            operator: None,
        };
        let result = run_episode(robot.as_mut(), &mut SimClock::new(), &plan, &mut Vec::new(), &stop).await?;
        let truth = robot.privileged().ok_or_else(no_sim)?;
        let Some(obj) = truth.objects.first().cloned() else {
            return Err(EngineError::EmptyScene(grasp_task.name.clone()));
        };
        if result.success() && truth.held.as_deref() == Some(obj.name.as_str()) {
            grasped += 1;
        } else {
            aquabot_robot::reset_scene(robot.as_mut(), scene, ep_seed, Some(&obj.name))?;
        }
        let dir = tmp.join(&obj.category);
        std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
        let mut rng = Rng::derive(ep_seed, 0xC1A55);
        for k in 0..frames {
            let mut cmd = Command::IDLE;
            for axis in [action::SURGE, action::SWAY, action::HEAVE, action::YAW] {
                cmd.action[axis] = 0.4 * (2.0 * rng.range(0.0, 1.0) - 1.0);
            }
            cmd.action[action::CLOSE] = 1.0;
            robot.send(&cmd)?;
            robot.advance(0.2)?;
            let frame = robot
                .simulation_mut()
                .ok_or_else(no_sim)?
                .render_now(CameraId::Front)
                .ok_or(EngineError::Unsupported { backend, what: "it renders no front camera" })?;
            let path = dir.join(format!("{}_{ep_seed}_{k:02}.png", obj.name));
            crate::native::vision("writing training frames")?.write_png(&path, &frame)?;
            images += 1;
            *per_class.entry(obj.category.clone()).or_insert(0) += 1;
        }
    }
    std::fs::rename(&tmp, out).map_err(|e| io(out, e))?;
    Ok(HeldFrames { episodes, grasped, images, per_class })
}
