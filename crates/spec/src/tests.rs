//! Unit tests of the YAML front end and spec loading.

use super::yaml::{from_node, parse, Value};
use super::*;

#[test]
fn core_schema_scalars() {
    let n = parse("a: 1\nb: 1.5\nc: true\nd: ~\ne: '1'\nf: .inf\ng: 0x10\nh: hello\n").unwrap();
    let get = |k: &str| n.get(&yaml::Path::root().key(k)).unwrap().value.clone();
    assert!(matches!(get("a"), Value::Int(1)));
    assert!(matches!(get("b"), Value::Float(x) if x == 1.5));
    assert!(matches!(get("c"), Value::Bool(true)));
    assert!(matches!(get("d"), Value::Null));
    assert!(matches!(get("e"), Value::Str(ref s) if s == "1"));
    assert!(matches!(get("f"), Value::Float(x) if x.is_infinite()));
    assert!(matches!(get("g"), Value::Int(16)));
    assert!(matches!(get("h"), Value::Str(ref s) if s == "hello"));
}

#[test]
fn kind_tagged_components_keep_error_locations() {
    let text = "steps:\n  - kind: wait\n    duration_s: 1\n  - kind: back_off\n    velocity: {surge: -0.5}\n    duration_s: [1]\n";
    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct R {
        steps: Vec<task::ResetStep>,
    }
    let n = parse(text).unwrap();
    let e = from_node::<R>(&n).unwrap_err();
    assert_eq!(e.path.to_string(), "steps[1].duration_s");
    assert_eq!(e.mark.map(|m| (m.line, m.column)), Some((6, 17)));
    assert!(e.message.contains("expected a number"), "{}", e.message);
}

#[test]
fn aliases_and_anchors_resolve() {
    let n = parse("a: &x {min: [0, 0, 0], max: [1, 1, 1]}\nb: *x\n").unwrap();
    let r: std::collections::BTreeMap<String, Region> = from_node(&n).unwrap();
    assert_eq!(r["a"], r["b"]);
}

#[test]
fn duplicate_keys_are_errors() {
    let e = parse("a: 1\nb:\n  c: 1\n  c: 2\n").unwrap_err();
    assert_eq!(e.path.to_string(), "b.c");
    assert_eq!(e.mark.map(|m| m.line), Some(4));
}

#[test]
fn parameter_space_defaults_to_the_paper() {
    let exp = load_experiment(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/grasping_expert_baseline.yaml"),
    )
    .unwrap();
    let space = exp.parameter_space();
    let names: Vec<_> = space.iter().map(|p| p.name.name()).collect();
    assert_eq!(names, ["surge", "sway", "heave", "yaw", "pitch"]);
    assert!(space.iter().all(|p| p.low == 0.5 && p.high == 3.0));
    assert!(exp.store_path().ends_with("runs/aquabot.db"));
}

#[test]
fn an_experiments_checkpoints_are_resolved_from_its_own_folder() {
    // Loaded by a relative path, as `aquabot run experiments/X.yaml` does from the repository.
    let exp = load_experiment(Path::new("../../experiments/decoder_comparison.yaml")).unwrap();
    let task_dir = exp.task.dir().to_path_buf();
    for v in exp.experiment.spec.variants.iter().flatten() {
        let Some(task::Policy::Bc { checkpoint, .. }) = &v.policy else { panic!("{}: a bc policy", v.name) };
        assert!(checkpoint.is_absolute(), "{}", checkpoint.display());
        assert!(checkpoint.starts_with(std::path::absolute("../../experiments").unwrap()), "{}", checkpoint.display());
        // Whatever the engine joins it to (the task's folder), it stays the same file.
        assert_eq!(&task_dir.join(checkpoint), checkpoint);
    }
    // A task's own policy is left to the engine, from the task's folder.
    let task::Policy::ScriptedExpert { .. } = &exp.task.spec.policy else { panic!("grasping's policy") };
}
