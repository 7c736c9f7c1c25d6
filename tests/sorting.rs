//! Trash sorting's classifier: frames of held objects collected by the project's command, a
//! classifier trained on them, and the classify stage deciding the category in an episode.

mod common;

use common::*;

fn probe_task(dir: &std::path::Path, checkpoint: &std::path::Path) -> std::path::PathBuf {
    // The shipped task with the expert grasping, and only the grasp and classify stages.
    let text = std::fs::read_to_string(repo().join("tasks/trash_sorting.yaml")).unwrap();
    let bc = text.lines().find(|l| l.starts_with("policy: {kind: bc")).unwrap().to_string();
    let mut text = text.replace(&bc, "policy: {kind: scripted_expert, skill: grasp}");
    text = text.replace("../runs/checkpoints/trash_classifier.safetensors", &checkpoint.display().to_string());
    let cut = text.find("  - name: transport").unwrap();
    let rest = text[cut..].find("reward:").unwrap() + cut;
    text.replace_range(cut..rest, "");
    let path = dir.join("sorting_probe.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_classifier_trained_on_collected_frames_decides_the_held_objects_category() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("held");
    let task = repo().join("tasks/trash_sorting.yaml");
    let out = aquabot()
        .args(["classifier", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "90", "--frames", "8", "--seed", "7", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for class in ["toy", "rock", "plastic_bag"] {
        let n = std::fs::read_dir(data.join(class)).unwrap().count();
        assert!(n >= 6 * 10, "{class}: {n} images");
    }
    // Collecting into an existing folder is refused and changes nothing.
    let before = snapshot(&data);
    let again = aquabot()
        .args(["classifier", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "2", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    // An existing folder is refused before anything runs (bad input, exit 2).
    assert_eq!(again.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("--out")
            && String::from_utf8_lossy(&again.stderr).contains("exists")
    );
    assert_eq!(before, snapshot(&data));

    let ckpt = dir.path().join("cls.safetensors");
    let out = aquabot()
        .args(["classifier", "train", "--data"])
        .arg(&data)
        .args(["--epochs", "15", "--out"])
        .arg(&ckpt)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let best: f64 = stdout
        .split("best held-out accuracy ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(best >= 0.9, "{stdout}");

    // Loaded back, it is the same classifier.
    let model = aquabot_bc::classifier::Classifier::load(&ckpt).unwrap();
    assert_eq!(model.classes, ["plastic_bag", "rock", "toy"]);
    let img = std::fs::read_dir(data.join("rock")).unwrap().flatten().next().unwrap().path();
    let (w, h, rgb) = aquabot_perception::decode_png(&img).unwrap();
    let p = model.probabilities(&rgb, w, h);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-4 && p[1] > 0.5, "{p:?}");

    // In episodes: the expert grasps, the classify stage decides from the front camera.
    let probe = probe_task(dir.path(), &ckpt);
    for seed in [0, 2, 4] {
        let out = aquabot().arg("episode").arg(&probe).args(["--json", "--seed", &seed.to_string()]).output().unwrap();
        let r: serde_json::Value =
            serde_json::from_slice(&out.stdout).unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)));
        let events = r["events"].as_array().unwrap();
        let kind = events.iter().find(|e| e["kind"] == "scene").unwrap()["detail"]["objects"][0]["kind"].clone();
        let decided = events.iter().find(|e| e["kind"] == "classified").map(|e| e["detail"]["category"].clone());
        assert_eq!(r["outcome"], "success", "seed {seed}: {r}");
        assert_eq!(decided, Some(kind), "seed {seed}");
    }
    // A folder that is not an image folder is bad input.
    let bad = aquabot()
        .args(["classifier", "train", "--data"])
        .arg(dir.path().join("nope"))
        .args(["--out"])
        .arg(dir.path().join("x.safetensors"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}
