//! A reset with nobody at the pool: a trial that ends without the object in the jaws leaves it
//! on the floor, and the next reset must get it back (`regrasp`: grasp again at base speed),
//! or ask a person and wait. Run in-process on the simulator (tasks/grasping_mavlink.yaml, the
//! task a real vehicle runs); the same over MAVLink with a person answering is in mavlink.rs.

mod common;

use std::process::Stdio;

use common::{aquabot, grasping_mavlink_task};

fn sql(db: &std::path::Path, query: &str) -> Vec<String> {
    let out = aquabot().args(["sql", "--db"]).arg(db).args(["--csv", query]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().skip(1).map(str::to_string).collect()
}

#[test]
fn a_trial_that_leaves_the_rock_on_the_floor_is_followed_by_a_reset_that_grasps_it_again() {
    let dir = tempfile::tempdir().unwrap();
    // Three seconds are too short to grasp: every trial ends with the rock on the floor.
    let task = grasping_mavlink_task(dir.path(), &[("    timeout_s: 60\nreward", "    timeout_s: 3\nreward")]);
    let exp = dir.path().join("exp.yaml");
    std::fs::write(
        &exp,
        format!(
            "name: regrasp\nkind: evaluate\ntask: {}\nepisodes: 3\nseed: 2101\nstore: trials.db\n\
             params: {{surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0}}\n",
            task.display()
        ),
    )
    .unwrap();
    // Nobody at the terminal: the reset must manage by itself.
    let run = aquabot().arg("run").arg(&exp).stdin(Stdio::null()).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let db = dir.path().join("trials.db");
    let trials = sql(&db, "SELECT number, state, success, failure_reason FROM trial_summary ORDER BY number");
    assert_eq!(trials.len(), 3, "{trials:?}");
    for t in &trials {
        assert!(t.contains(",COMPLETE,0,timeout: stage `grasp`"), "judged, and failed on time: {trials:?}");
    }
    let looks = sql(
        &db,
        "SELECT t.number, e.detail FROM aquabot_events e JOIN trial_summary t ON t.trial_id = e.trial_id \
         WHERE e.kind = 'regrasp' ORDER BY t.number, e.t_s",
    );
    // The rock handed over at the start is found held; after each failed trial it is not, and
    // the first attempt grasps it again.
    let expected = [
        r#"0,"{""attempt"":0,""held"":true,""reason"":null}""#,
        r#"1,"{""attempt"":0,""held"":false,""reason"":null}""#,
        r#"1,"{""attempt"":1,""held"":true,""reason"":null}""#,
        r#"2,"{""attempt"":0,""held"":false,""reason"":null}""#,
        r#"2,"{""attempt"":1,""held"":true,""reason"":null}""#,
    ];
    assert_eq!(looks, expected, "{looks:?}");
    let asked = sql(&db, "SELECT count(*) FROM aquabot_events WHERE kind LIKE 'operator_%'");
    assert_eq!(asked, ["0"], "nobody was asked");
}

#[test]
fn a_reset_that_cannot_get_the_rock_back_asks_and_with_nobody_to_answer_fails_saying_why() {
    let dir = tempfile::tempdir().unwrap();
    // Nobody handed the robot the rock, and it lies far from where the grasp looks for it.
    let task = grasping_mavlink_task(
        dir.path(),
        &[
            ("  held_at_start: rock\n", ""),
            (
                "start: {min: [0.3, -0.2, 0.0], max: [0.6, 0.2, 0.0]}",
                "start: {min: [1.2, 1.2, 0.0], max: [1.3, 1.3, 0.0]}",
            ),
            ("retries: 2", "retries: 0"),
            (
                "{kind: regrasp, attempts: 2, timeout_s: 60, then: ask}",
                "{kind: regrasp, attempts: 1, timeout_s: 8, then: ask}",
            ),
        ],
    );
    let out = aquabot().arg("episode").arg(&task).arg("--json").stdin(Stdio::null()).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {stderr}"));
    assert!(
        stderr.contains("the jaws hold nothing after 1 grasp attempt. Hand the object to the robot"),
        "the question is on the terminal: {stderr}"
    );
    assert_eq!(v["outcome"], "resetfailed", "{v}");
    let reason = v["failure_reason"].as_str().unwrap_or_default();
    assert!(reason.contains("nobody could be asked (standard input is closed)"), "{reason}");
    let kinds: Vec<&str> = v["events"].as_array().unwrap().iter().filter_map(|e| e["kind"].as_str()).collect();
    let asked = kinds.iter().position(|k| *k == "operator_asked").expect("asked");
    assert_eq!(kinds.get(asked + 1), Some(&"operator_answered"), "{kinds:?}");
    let answered = &v["events"].as_array().unwrap()[asked + 1]["detail"];
    assert_eq!(answered["answer"], "nobody", "{answered}");
    let looks: Vec<&serde_json::Value> =
        v["events"].as_array().unwrap().iter().filter(|e| e["kind"] == "regrasp").collect();
    assert_eq!(looks.len(), 2, "a look, one attempt: {looks:?}");
    assert_eq!(looks[1]["detail"]["reason"], "no grasp within 8 s", "{looks:?}");
}
