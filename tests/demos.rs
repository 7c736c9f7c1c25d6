//! Demonstrations: collected from the scripted expert, stored at 10 Hz frames / 30 Hz actions,
//! listed, shown and replayed through the simulator.
// Scenario tests read as one story each, however long.
#![allow(clippy::too_many_lines)]

mod common;

use aquabot_store::demos::DemoStore;
use common::*;

/// `aquabot demos collect` of `episodes` expert demonstrations of `task` from `seed` into `db`.
fn collect(task: &std::path::Path, episodes: u32, seed: u64, db: &std::path::Path) {
    let out = aquabot()
        .args(["demos", "collect", "--task"])
        .arg(task)
        .args(["--episodes", &episodes.to_string(), "--seed", &seed.to_string(), "--out"])
        .arg(db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn collected_demos_have_frames_and_actions_at_their_rates_and_replay_closely() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.db");
    let task = repo().join("tasks/grasping.yaml");
    collect(&task, 3, 5, &db);
    let (episodes, frames, steps) = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        let frames = store.frames(eps[0].episode_id, "front").await.unwrap();
        let steps = store.steps(eps[0].episode_id).await.unwrap();
        store.close().await;
        (eps, frames, steps)
    });
    assert_eq!(episodes.len(), 3, "the expert succeeds at base speed: all 3 are kept");
    let e = &episodes[0];
    let duration = steps.last().unwrap().t_s;
    // 30 Hz actions and 10 Hz frames per camera over the episode's stages.
    let action_rate = steps.len() as f64 / duration;
    let frame_rate = frames.len() as f64 / duration;
    assert!((28.0..=32.0).contains(&action_rate), "action rate {action_rate:.1} Hz");
    assert!((9.0..=11.0).contains(&frame_rate), "frame rate {frame_rate:.1} Hz");
    assert_eq!(e.frames as usize, 2 * frames.len(), "top and front");
    let (w, h, rgb) = aquabot_perception::decode_image(&frames[0].jpeg).unwrap();
    assert_eq!((w, h, rgb.len()), (96, 96, 96 * 96 * 3));
    assert!(steps.iter().any(|s| s.action[7] > 0.5), "the demo closes the gripper");

    // Rerunning a collection skips the seeds already stored: asking for 4 adds only the 4th.
    let again = aquabot()
        .args(["demos", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "4", "--seed", "5", "--out"])
        .arg(&db)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&again.stdout).to_string();
    assert!(again.status.success() && text.contains("saved 1 ") && text.contains("3 were already stored"), "{text}");
    let list = aquabot().args(["demos", "list", "--dataset"]).arg(&db).output().unwrap();
    assert!(String::from_utf8_lossy(&list.stdout).contains("(4 episodes)"));
    let seeds: std::collections::BTreeSet<u64> = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        store.close().await;
        eps.iter().map(|e| e.seed).collect()
    });
    assert_eq!(seeds.len(), 4, "no seed is stored twice");
    let shown = dir.path().join("show");
    let show = aquabot()
        .args(["demos", "show", "--dataset"])
        .arg(&db)
        .args(["--episode", &e.episode_id.to_string(), "--out"])
        .arg(&shown)
        .output()
        .unwrap();
    assert!(show.status.success());
    assert!(shown.join(format!("episode{}_front_last.png", e.episode_id)).is_file());

    // Replaying the recorded actions from the same seed reproduces the demo closely.
    let loaded = aquabot_spec::load_task(&task).unwrap();
    let (dev, success, _) = rt()
        .block_on(aquabot_engine::workflows::demos::replay(&loaded, sim_robots().as_ref(), e.seed, &e.source, &steps))
        .unwrap();
    assert!(success, "the replay should grasp too");
    assert!(dev < 0.15, "replay drifted {dev:.3} m from the recording");
}

#[test]
fn a_policy_trained_on_demos_runs_in_episodes_and_campaigns() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.db");
    let task = repo().join("tasks/grasping.yaml");
    collect(&task, 3, 9, &db);
    let ckpt = dir.path().join("grasping.safetensors");
    let out = aquabot()
        .args(["train", "--task"])
        .arg(&task)
        .arg("--dataset")
        .arg(&db)
        .arg("--out")
        .arg(&ckpt)
        .args(["--epochs", "2", "--max-steps-per-epoch", "3", "--lr", "1e-3"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(text.contains("best validation loss"), "{text}");
    assert!(ckpt.is_file());
    let (decoded, cached) = frame_counts(&text);
    assert!(decoded > 0 && cached == 0, "a first training decodes every frame: {text}");
    // The checkpoint names the dataset it was trained on.
    let net = aquabot_bc::bc::BcNet::load(&ckpt, tch::Device::Cpu).unwrap();
    let p = net.provenance.expect("provenance saved with the weights");
    assert_eq!(p["episodes"], 3);
    assert_eq!(p["dataset"], db.display().to_string());
    assert_eq!(p["dataset_sha256"].as_str().map(str::len), Some(64));

    // A task and an experiment that use it, written beside it.
    let spec = std::fs::read_to_string(&task).unwrap();
    let i = spec.find("policy:\n  kind: scripted_expert").unwrap();
    let j = spec.find("reset:").unwrap();
    let bc_task = format!("{}policy: {{kind: bc, checkpoint: grasping.safetensors}}\n{}", &spec[..i], &spec[j..]);
    std::fs::write(dir.path().join("grasp_bc.yaml"), bc_task).unwrap();
    std::fs::write(
        dir.path().join("eval.yaml"),
        "name: bc_eval_test\nkind: evaluate\ntask: grasp_bc.yaml\nepisodes: 2\nseed: 4\nstore: e.db\n",
    )
    .unwrap();
    let out = aquabot().arg("run").arg(dir.path().join("eval.yaml")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sha = rt().block_on(async {
        let q = aquabot_store::query::run_read_only(
            &dir.path().join("e.db"),
            "SELECT DISTINCT policy_kind, checkpoint_sha256 FROM aquabot_trials",
        )
        .await
        .unwrap();
        q.rows
    });
    assert_eq!(sha.len(), 1);
    assert_eq!(sha[0][0].as_deref(), Some("bc"));
    assert_eq!(sha[0][1].as_ref().map(|s| s.len()), Some(64), "the checkpoint's SHA-256 is recorded");

    // DAgger: the barely trained policy drives (with a short stage so the test stays quick), the
    // expert labels; both episodes are kept whether or not they succeed.
    let out = aquabot()
        .args(["demos", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "2", "--seed", "77", "--stage-timeout", "6", "--out"])
        .arg(&db)
        .arg("--dagger")
        .arg(&ckpt)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success() && text.contains("saved 2 DAgger episodes"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dagger_steps = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        assert_eq!(eps.len(), 5, "3 demonstrations and 2 DAgger episodes");
        let mut steps = Vec::new();
        for e in eps.iter().filter(|e| e.source.starts_with("dagger:")) {
            steps.extend(store.steps(e.episode_id).await.unwrap());
        }
        let demo = store.steps(eps[0].episode_id).await.unwrap();
        assert!(demo.iter().all(|s| s.label.is_none()), "the expert's own demos need no label");
        store.close().await;
        steps
    });
    // DAgger at random speed vectors: the episode records the range its gains were drawn from,
    // and its labels stay the expert's base-speed actions.
    let out = aquabot()
        .args(["demos", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "1", "--seed", "78", "--stage-timeout", "6", "--speed-gains", "2:3", "--out"])
        .arg(&db)
        .arg("--dagger")
        .arg(&ckpt)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bad = aquabot()
        .args(["demos", "collect", "--task"])
        .arg(&task)
        .args(["--speed-gains", "3:2", "--dagger"])
        .arg(&ckpt)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2), "a reversed range is bad input");

    // Failure-focused DAgger on trash sorting's grasp (its scene holds one of 18 objects): each
    // episode records the object drawn for it and the collection says how each fared; a rerun
    // finds them stored and rebuilds the same tally; a replay rebuilds that object's scene.
    let text = std::fs::read_to_string(repo().join("tasks/trash_sorting.yaml")).unwrap();
    let (i, j) = (text.find("  - name: classify").unwrap(), text.find("reward:").unwrap());
    let sorting = dir.path().join("sorting_grasp.yaml");
    std::fs::write(&sorting, format!("{}{}", &text[..i], &text[j..])).unwrap();
    let focus_db = dir.path().join("focus.db");
    let focused_into = |task: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        let out = aquabot()
            .args(["demos", "collect", "--task"])
            .arg(task)
            .args(["--episodes", "3", "--seed", "11", "--stage-timeout", "2", "--focus-failures", "--out"])
            .arg(out)
            .args(extra)
            .arg("--dagger")
            .arg(&ckpt)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).to_string(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let focused = |task: &std::path::Path| focused_into(task, &focus_db, &[]);
    let tally = |text: &str| text.lines().find(|l| l.starts_with("failed per object")).map(str::to_string);
    let (code, first, err) = focused(&sorting);
    assert!(code == Some(0) && first.contains("saved 3 DAgger episodes"), "{first}{err}");
    let drawn = tally(&first).unwrap_or_else(|| panic!("no tally: {first}"));
    let (code, again, err) = focused(&sorting);
    assert!(code == Some(0) && again.contains("3 were already stored"), "{again}{err}");
    assert_eq!(tally(&again).as_ref(), Some(&drawn), "a resumed collection counts what it stored");
    let spec = aquabot_spec::load_task(&sorting).unwrap().spec;
    let names: Vec<&str> = spec.scene.objects.iter().map(|o| o.name.as_str()).collect();
    let (focused_eps, steps) = rt().block_on(async {
        let store = DemoStore::open(&focus_db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        let steps = store.steps(eps[0].episode_id).await.unwrap();
        store.close().await;
        (eps, steps)
    });
    let objects: Vec<&str> =
        focused_eps.iter().filter_map(|e| aquabot_engine::workflows::demos::source_object(&e.source)).collect();
    assert_eq!(objects.len(), 3, "{:?}", focused_eps.iter().map(|e| &e.source).collect::<Vec<_>>());
    assert!(objects.iter().all(|o| names.contains(o) && drawn.contains(o)), "{objects:?} {drawn}");
    // A replay's scene holds the object the episode was drawn, whatever the seed alone draws.
    for e in &focused_eps {
        let scene = aquabot_engine::workflows::demos::recorded_scene(&spec, &e.source).unwrap().scene;
        let w = aquabot_sim::world::World::new(&scene, e.seed, None).unwrap();
        assert_eq!(Some(w.objects[0].name.as_str()), aquabot_engine::workflows::demos::source_object(&e.source));
    }
    let e = &focused_eps[0];
    let loaded = aquabot_spec::load_task(&sorting).unwrap();
    let (dev, success, _) = rt()
        .block_on(aquabot_engine::workflows::demos::replay(&loaded, sim_robots().as_ref(), e.seed, &e.source, &steps))
        .unwrap();
    assert!(dev < 0.15 && success == e.success, "the replay of {} drifted {dev:.3} m", e.source);
    // The expert on the same scene gets its objects dealt in turn: each episode names the object
    // dealt to it (the first 18 hold no object twice) and is recorded in that object's scene.
    let dealt_db = dir.path().join("dealt.db");
    collect(&sorting, 3, 11, &dealt_db);
    let dealt_eps = rt().block_on(async {
        let store = DemoStore::open(&dealt_db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        store.close().await;
        eps
    });
    assert!(dealt_eps.len() >= 2, "the expert grasps most of sorting's objects: {dealt_eps:?}");
    let deal = aquabot_engine::workflows::focus::Deal::new(&spec, 11).unwrap();
    let mut dealt: Vec<&str> = Vec::new();
    for e in &dealt_eps {
        let k = (0..3).find(|&k| aquabot_types::rng::trial_seed(11, k) == e.seed).expect("one of the 3 seeds");
        let object = aquabot_engine::workflows::demos::source_object(&e.source);
        assert_eq!(object, Some(deal.object(k as u32)), "{}", e.source);
        assert!(e.source.starts_with("scripted_expert object="), "{}", e.source);
        let scene = aquabot_engine::workflows::demos::recorded_scene(&spec, &e.source).unwrap().scene;
        assert_eq!(
            Some(aquabot_sim::world::World::new(&scene, e.seed, None).unwrap().objects[0].name.as_str()),
            object
        );
        dealt.extend(object);
    }
    dealt.sort();
    dealt.dedup();
    assert_eq!(dealt.len(), dealt_eps.len(), "no object twice in a run: {dealt:?}");
    // A scene that holds every object has nothing to draw: refused before the first episode.
    let (code, _, err) = focused(&task);
    assert!(code == Some(2) && err.contains("spawn: one_of"), "{err}");
    // Nor does a scene that --kind cuts down to one object; the refusal names --kind and
    // leaves no dataset behind.
    let one_rock: String = std::fs::read_to_string(&sorting)
        .unwrap()
        .lines()
        .filter(|l| !l.contains("kind: rock,") || l.contains("name: rock_flat,"))
        .map(|l| format!("{l}\n"))
        .collect();
    let one_rock_task = dir.path().join("one_rock.yaml");
    std::fs::write(&one_rock_task, one_rock).unwrap();
    let untouched = dir.path().join("untouched.db");
    let (code, _, err) = focused_into(&one_rock_task, &untouched, &["--kind", "rock"]);
    assert!(code == Some(2) && err.contains("--kind rock") && err.contains("spawn: one_of"), "{err}");
    assert!(!untouched.exists());
    let (fast, fast_steps) = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        let fast: Vec<_> = eps.iter().filter(|e| e.source.contains(" gains=2:3")).cloned().collect();
        assert_eq!(fast.len(), 1, "{:?}", eps.iter().map(|e| &e.source).collect::<Vec<_>>());
        let steps = store.steps(fast[0].episode_id).await.unwrap();
        assert!(steps.iter().filter_map(|s| s.label).all(|l| l[6] + l[7] == 1.0));
        store.close().await;
        (fast[0].clone(), steps)
    });
    // Its replay runs at the gains it was driven at, so it retraces the recording.
    let loaded = aquabot_spec::load_task(&task).unwrap();
    let (dev, _, _) = rt()
        .block_on(aquabot_engine::workflows::demos::replay(
            &loaded,
            sim_robots().as_ref(),
            fast.seed,
            &fast.source,
            &fast_steps,
        ))
        .unwrap();
    assert!(dev < 0.15, "the replay at its own gains drifted {dev:.3} m from the recording");
    let spec = aquabot_spec::load_task(&task).unwrap().spec;
    let g = aquabot_engine::workflows::demos::episode_gains(&spec, 78, (2.0, 3.0));
    assert_eq!(g.len(), spec.speed.dimensions.len());
    assert!(g.iter().all(|(_, v)| (2.0..=3.0).contains(v)), "{g:?}");
    assert_ne!(g, aquabot_engine::workflows::demos::episode_gains(&spec, 79, (2.0, 3.0)), "each episode its own");
    let in_stage: Vec<_> = dagger_steps.iter().filter(|s| s.label.is_some()).collect();
    assert!(in_stage.len() > 100, "{} labelled steps", in_stage.len());
    // The labels are the expert's: its gripper buttons are always one or the other while it
    // approaches; the driver's actions are the policy's, which differ from them.
    assert!(in_stage.iter().all(|s| s.label.unwrap()[6] + s.label.unwrap()[7] == 1.0));
    let differ = in_stage.iter().filter(|s| s.label.unwrap() != s.action).count();
    assert!(differ > in_stage.len() / 2, "{differ} of {} labels differ from the driver's actions", in_stage.len());
    // Training reads the aggregated dataset, labels and all, starting from the driver's weights.
    let again = dir.path().join("again.safetensors");
    let train_again = |extra: &[&str]| {
        aquabot()
            .args(["train", "--task"])
            .arg(&task)
            .arg("--dataset")
            .arg(&db)
            .arg("--out")
            .arg(&again)
            .arg("--init")
            .arg(&ckpt)
            .args(["--epochs", "1", "--max-steps-per-epoch", "2"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = train_again(&[]);
    assert!(out.status.success() && again.is_file(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(text.contains("6 episodes"), "{text}");
    // The three demonstrations' frames are read back from the first training's frame cache;
    // only the DAgger episodes' are decoded.
    let (decoded, cached) = frame_counts(&text);
    assert!(decoded > 0 && cached > 0, "{text}");
    assert!(dir.path().join("d.db.frames").is_dir());
    // A checkpoint of another network size is refused, naming it.
    std::fs::remove_file(&again).unwrap();
    let out = train_again(&["--paper-size"]);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success() && err.contains("grasping.safetensors") && err.contains("not the one asked for"),
        "{err}"
    );
    assert!(!again.exists(), "nothing is written when the start checkpoint does not fit");
}

/// The frames `aquabot train` says it decoded and read from the frame cache.
fn frame_counts(text: &str) -> (usize, usize) {
    let line = text.lines().find(|l| l.contains("frames decoded")).unwrap_or_else(|| panic!("no load line: {text}"));
    let number_before = |what: &str| -> usize {
        let head = &line[..line.find(what).unwrap()];
        head.split([' ', ';', ',']).rfind(|w| !w.is_empty()).unwrap().parse().unwrap()
    };
    (number_before(" frames decoded"), number_before(" read from the frame cache"))
}

/// Mean absolute step-to-step change of the motion commands: the demonstrator's hand jitter.
fn jitter(steps: &[aquabot_store::demos::DemoStep]) -> f64 {
    let n = steps.len().saturating_sub(1).max(1) as f64;
    steps.windows(2).map(|w| (0..6).map(|k| (w[1].action[k] - w[0].action[k]).abs()).sum::<f64>()).sum::<f64>() / n
}

#[test]
fn demo_action_noise_makes_the_recorded_demonstrator_noisier() {
    let dir = tempfile::tempdir().unwrap();
    let spec = std::fs::read_to_string(repo().join("tasks/grasping.yaml")).unwrap();
    let mut jitters = Vec::new();
    for noise in [0.0, 0.3] {
        let task = dir.path().join(format!("grasping_{noise}.yaml"));
        let text = spec.replace("training:\n", &format!("training:\n  demo_action_noise: {noise}\n"));
        assert_ne!(text, spec, "the task has a training section to extend");
        std::fs::write(&task, text).unwrap();
        let db = dir.path().join(format!("d{noise}.db"));
        let out = aquabot()
            .args(["demos", "collect", "--task"])
            .arg(&task)
            .args(["--episodes", "1", "--seed", "3", "--out"])
            .arg(&db)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let steps = rt().block_on(async {
            let store = DemoStore::open(&db, false).await.unwrap();
            let eps = store.episodes().await.unwrap();
            assert_eq!(eps.len(), 1, "noise {noise}: the expert still succeeds");
            let steps = store.steps(eps[0].episode_id).await.unwrap();
            store.close().await;
            steps
        });
        jitters.push(jitter(&steps));
    }
    assert!(jitters[1] > 3.0 * jitters[0], "hand jitter without and with noise: {jitters:?}");
}

#[test]
fn collecting_with_kind_spawns_only_those_objects_records_it_and_replays_it() {
    use aquabot_engine::workflows::demos::{restrict_kinds, source_kinds};
    use aquabot_spec::task::ObjectKind;

    // The restriction itself, on sorting's 18 objects: every seed spawns a toy.
    let mut spec = aquabot_spec::load_task(&repo().join("tasks/trash_sorting.yaml")).unwrap().spec;
    let all = spec.clone();
    restrict_kinds(&mut spec, &[ObjectKind::Toy]).unwrap();
    assert_eq!(spec.scene.objects.len(), 6);
    for seed in 0..40 {
        let w = aquabot_sim::world::World::new(&spec.scene, seed, None).unwrap();
        assert!(w.objects.iter().all(|o| o.name.starts_with("toy_")), "seed {seed}: {}", w.objects[0].name);
    }
    let mut none = all.clone();
    let e = restrict_kinds(&mut none, &[ObjectKind::Humanoid]).unwrap_err().to_string();
    assert!(e.contains("no object of kind humanoid"), "{e}");

    // Through the CLI: a kind the task lacks is bad input and writes nothing.
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kind.db");
    let task = repo().join("tasks/grasping.yaml");
    let collect = |kind: &str| {
        aquabot()
            .args(["demos", "collect", "--task"])
            .arg(&task)
            .args(["--episodes", "2", "--seed", "31", "--kind", kind, "--out"])
            .arg(&db)
            .output()
            .unwrap()
    };
    let out = collect("toy");
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("its kinds: rock"));
    assert!(!db.exists(), "nothing is written for bad input");

    // A kind it has: the episodes say so, and a replay rebuilds the same restricted scene.
    let out = collect("rock");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let eps = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        store.close().await;
        eps
    });
    assert_eq!(eps.len(), 2);
    for e in &eps {
        assert_eq!(e.source, "scripted_expert kinds=rock");
        assert_eq!(source_kinds(&e.source), [ObjectKind::Rock]);
    }
    assert!(source_kinds("scripted_expert").is_empty());
    use aquabot_engine::workflows::demos::source_gains;
    assert_eq!(source_gains("dagger:r0.safetensors gains=0.5:3 kinds=rock world=current_mps:0.1"), Some((0.5, 3.0)));
    assert_eq!(source_gains("scripted_expert kinds=rock"), None);
    let replay = aquabot()
        .args(["demos", "replay", "--dataset"])
        .arg(&db)
        .args(["--episode", &eps[0].episode_id.to_string(), "--task"])
        .arg(&task)
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    assert!(String::from_utf8_lossy(&replay.stdout).contains("success true"));
}

/// The embedded simulator's robots, from the factory the workflows use.
fn sim_robots() -> Box<dyn aquabot_robot::RobotFactory> {
    aquabot_backends::for_rig(None, &aquabot_robot::RobotRequest::default()).expect("the simulator's factory")
}

/// `training.randomise` draws each demonstration's world from its seed (here the current's speed
/// and heading and the rock's mass), records what it drew in the episode's `source`, and a replay
/// runs in the same world.
#[test]
fn randomised_demonstrations_draw_their_world_per_episode_and_say_so() {
    use aquabot_engine::workflows::demos::randomised;
    let dir = tempfile::tempdir().unwrap();
    let spec = std::fs::read_to_string(repo().join("tasks/grasping.yaml")).unwrap();
    let spec = spec.replace(
        "training:\n",
        "training:\n  randomise: {current_mps: [0.0, 0.1], current_heading_deg: [0, 360], object_mass_kg: [0.3, 0.6]}\n",
    );
    let task = dir.path().join("grasping.yaml");
    std::fs::write(&task, spec).unwrap();
    let db = dir.path().join("d.db");
    let out = aquabot()
        .args(["demos", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "2", "--seed", "5", "--out"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let episodes = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let eps = store.episodes().await.unwrap();
        store.close().await;
        eps
    });
    assert!(!episodes.is_empty(), "the expert grasps in a current of at most 0.1 m/s");
    let loaded = aquabot_spec::load_task(&task).unwrap().spec;
    let mut drawn = Vec::new();
    for e in &episodes {
        let (world, said) = randomised(&loaded, e.seed).unwrap();
        assert!(e.source.ends_with(&said), "{} does not end with {said}", e.source);
        assert!(said.contains("current_mps:") && said.contains("object_mass_kg:"), "{said}");
        let speed = world.scene.current.mean_mps[0].hypot(world.scene.current.mean_mps[1]);
        assert!(speed <= 0.1 + 1e-12 && (0.3..=0.6).contains(&world.scene.objects[0].mass_kg), "{said}");
        drawn.push(said);
    }
    // Replayed in the world it was recorded in (a current of up to 0.1 m/s would otherwise
    // carry the replay far off the recording).
    let e = &episodes[0];
    let loaded = aquabot_spec::load_task(&task).unwrap();
    let steps = rt().block_on(async {
        let store = DemoStore::open(&db, false).await.unwrap();
        let steps = store.steps(e.episode_id).await.unwrap();
        store.close().await;
        steps
    });
    let (dev, success, _) = rt()
        .block_on(aquabot_engine::workflows::demos::replay(&loaded, sim_robots().as_ref(), e.seed, &e.source, &steps))
        .unwrap();
    assert!(success && dev < 0.15, "replay: success {success}, drifted {dev:.3} m from the recording");
    drawn.dedup();
    assert_eq!(drawn.len(), episodes.len(), "each episode draws its own world: {drawn:?}");
}

#[test]
fn diffusion_and_act_policies_train_run_and_are_recorded_as_their_decoder() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.db");
    let task = repo().join("tasks/grasping.yaml");
    collect(&task, 3, 9, &db);
    let train = |decoder: &str, horizon: &str, out: &str| {
        aquabot()
            .args(["train", "--task"])
            .arg(&task)
            .arg("--dataset")
            .arg(&db)
            .arg("--out")
            .arg(dir.path().join(out))
            .args(["--decoder", decoder, "--action-horizon", horizon])
            .args(["--epochs", "1", "--max-steps-per-epoch", "2"])
            .output()
            .unwrap()
    };
    // A diffusion U-Net halves the time axis twice: its horizon must divide by 4.
    let bad = train("diffusion", "6", "bad.safetensors");
    let err = String::from_utf8_lossy(&bad.stderr).to_string();
    assert_eq!(bad.status.code(), Some(2), "{err}");
    assert!(err.contains("training.action_horizon") && err.contains("multiple of 4"), "{err}");
    assert!(!dir.path().join("bad.safetensors").exists());
    for (decoder, horizon, file) in [("diffusion", "16", "dp.safetensors"), ("act", "8", "act.safetensors")] {
        let out = train(decoder, horizon, file);
        assert!(out.status.success(), "{decoder}: {}", String::from_utf8_lossy(&out.stderr));
        let net = aquabot_bc::bc::BcNet::load(&dir.path().join(file), tch::Device::Cpu).unwrap();
        assert_eq!(net.config.decoder.name(), decoder);
        assert_eq!(net.config.action_horizon.to_string(), horizon);
    }
    // One episode each: diffusion executing 8 of its 16, ACT temporally ensembled.
    std::fs::write(
        dir.path().join("eval.yaml"),
        format!(
            "name: decoders_test\nkind: evaluate\ntask: {}\nepisodes: 1\nseed: 4\nstore: e.db\nvariants:\n\
             \x20 - {{name: dp, policy: {{kind: bc, checkpoint: dp.safetensors, action_horizon: 8, diffusion_steps: 4}}}}\n\
             \x20 - {{name: act, policy: {{kind: bc, checkpoint: act.safetensors, temporal_ensemble: 0.01}}}}\n",
            task.display()
        ),
    )
    .unwrap();
    let out = aquabot().arg("run").arg(dir.path().join("eval.yaml")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows = rt().block_on(async {
        aquabot_store::query::run_read_only(
            &dir.path().join("e.db"),
            "SELECT a.variant, s.value_json FROM aquabot_trials a JOIN trial_system_attributes s \
             ON s.trial_id = a.trial_id AND s.key = 'aquabot:decoder' ORDER BY a.variant",
        )
        .await
        .unwrap()
        .rows
    });
    let got: Vec<(String, String)> =
        rows.into_iter().map(|r| (r[0].clone().unwrap_or_default(), r[1].clone().unwrap_or_default())).collect();
    assert_eq!(got, [("act".into(), "\"act\"".into()), ("dp".into(), "\"diffusion\"".into())]);
}

#[test]
fn bench_train_reports_each_decoders_throughput_beside_a_reference() {
    let out = aquabot().args(["bench", "train", "--steps", "1", "--batch", "8", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["reference_gflops"].as_f64().is_some_and(|g| g > 0.0), "{v}");
    for d in ["mlp", "diffusion", "act"] {
        let r = &v["decoders"][d];
        assert!(r["samples_per_s"].as_f64().is_some_and(|s| s > 0.0), "{d}: {r}");
        assert!(r["images_per_s"].as_f64() > r["samples_per_s"].as_f64(), "{d}: two cameras a sample: {r}");
    }
    assert_eq!(v["decoders"]["diffusion"]["action_horizon"], 16);
    // bf16 mixed precision where the CPU computes bf16 natively, with the MLP in fp32 beside it.
    let native = std::fs::read_to_string("/proc/cpuinfo")
        .is_ok_and(|s| s.split_whitespace().any(|f| f == "amx_bf16" || f == "avx512_bf16"));
    assert_eq!(v["precision"], if native { "bf16" } else { "fp32" }, "{v}");
    assert_eq!(v["mlp_fp32"].is_object(), native, "{v}");
    // And always the earlier default, fp32 on NCHW frames, with the ratio to it.
    assert_eq!(v["mlp_fp32_nchw"]["precision"], "fp32_nchw", "{v}");
    let ratio = v["mlp_speedup_vs_fp32_nchw"].as_f64().unwrap_or(f64::NAN);
    let by_hand = v["decoders"]["mlp"]["samples_per_s"].as_f64().unwrap_or(0.0)
        / v["mlp_fp32_nchw"]["samples_per_s"].as_f64().unwrap_or(f64::NAN);
    assert!(ratio > 0.0 && (ratio - by_hand).abs() < 1e-9 * by_hand, "{v}");
    // Each camera's encoder on a thread of its own where there is a core per camera, and the
    // MLP with the operations split across the cores beside it.
    let own = v["threads"].as_i64().unwrap_or(0) >= 2;
    assert_eq!(v["decoders"]["mlp"]["camera_threads"], own, "{v}");
    assert_eq!(v["mlp_shared_threads"]["camera_threads"], false, "{v}");
    assert_eq!(v["mlp_shared_threads"]["precision"], v["precision"], "{v}");
    assert_eq!(v["mlp_fp32_nchw"]["camera_threads"], false, "{v}");
    let host = aquabot().args(["bench", "host", "--json"]).output().unwrap();
    assert!(host.status.success(), "{}", String::from_utf8_lossy(&host.stderr));
    let h: serde_json::Value = serde_json::from_slice(&host.stdout).unwrap();
    assert!(h["reference_gflops"].as_f64().is_some_and(|g| g > 0.0), "{h}");
}
