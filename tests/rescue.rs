//! Rescue retrieval: the task's demonstrator (the scripted expert) lines up in front of a
//! forearm of the 6.8 kg humanoid, closes on it and drags the body into the rescue area.

mod common;

use common::*;

#[test]
fn the_demonstrator_grasps_the_humanoid_by_an_arm_and_drags_it_into_the_rescue_area() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("tasks/rescue_retrieval.yaml")).unwrap();
    let bc = text.lines().find(|l| l.starts_with("policy: {kind: bc")).unwrap().to_string();
    let task = dir.path().join("rescue_expert.yaml");
    std::fs::write(&task, text.replace(&bc, "policy: {kind: scripted_expert, skill: drag, target: humanoid}")).unwrap();
    for seed in [0, 1, 2] {
        let out = aquabot().arg("episode").arg(&task).args(["--json", "--seed", &seed.to_string()]).output().unwrap();
        let r: serde_json::Value =
            serde_json::from_slice(&out.stdout).unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)));
        assert_eq!(r["outcome"], "success", "seed {seed}: {r}");
        let events = r["events"].as_array().unwrap();
        let done: Vec<_> =
            events.iter().filter(|e| e["kind"] == "stage_success").map(|e| e["detail"]["stage"].clone()).collect();
        assert_eq!(done, ["grasp", "drag"], "seed {seed}");
    }
}
