//! The house's layering, as ARCHITECTURE.md draws it: which crate may use which, what only the
//! simulator's crates name, what the light binary links, and the engine's one-way roles.
//! Cargo already refuses a cycle between crates; this holds each crate to its row of the table.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use common::repo;

/// Each crate and the crates of ours it may depend on (ARCHITECTURE.md's module map).
const ALLOWED: &[(&str, &[&str])] = &[
    ("types", &[]),
    ("store", &[]),
    ("datasets", &["store"]),
    ("spec", &["types"]),
    ("robot", &["types", "spec"]),
    ("sim", &["types", "robot", "spec"]),
    ("optim", &["types", "spec", "store"]),
    ("perception", &["types", "robot", "spec"]),
    ("report", &["types", "spec", "store"]),
    ("bc", &["types", "spec", "store", "perception"]),
    ("mavlink", &["types", "robot", "spec"]),
    ("backends", &["types", "robot", "spec", "sim", "perception", "mavlink"]),
    ("engine", &["types", "robot", "spec", "store", "optim"]),
    ("learned", &["types", "robot", "spec", "bc", "engine"]),
    ("vision", &["types", "perception", "engine"]),
    ("recording", &["types", "store", "engine"]),
    ("bench", &["types", "robot", "spec", "store", "perception", "optim", "bc", "engine", "backends", "mavlink"]),
];

/// The crate names in a Cargo.toml's `[dependencies]` section.
fn dependencies(manifest: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(manifest).unwrap();
    let mut in_deps = false;
    let mut out = BTreeSet::new();
    for line in text.lines() {
        if line.starts_with('[') {
            in_deps = line.trim() == "[dependencies]";
        } else if in_deps {
            if let Some(name) = line.split(['.', ' ', '=']).next().filter(|n| !n.is_empty() && !n.starts_with('#')) {
                out.insert(name.to_string());
            }
        }
    }
    out
}

/// The `aquabot-*` names in a Cargo.toml's `[dependencies]` section.
fn our_dependencies(manifest: &Path) -> BTreeSet<String> {
    dependencies(manifest).iter().filter_map(|n| n.strip_prefix("aquabot-")).map(str::to_string).collect()
}

/// A source file without its comment lines (docs may name what the code must not use).
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    common::files_under(dir).into_iter().filter(|p| p.extension().is_some_and(|x| x == "rs")).collect()
}

#[test]
fn every_crate_uses_only_the_crates_below_it() {
    let crates: BTreeSet<String> = std::fs::read_dir(repo().join("crates"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let listed: BTreeSet<String> = ALLOWED.iter().map(|(c, _)| c.to_string()).collect();
    assert_eq!(crates, listed, "every crate has a row in the table, and every row a crate");
    for (krate, allowed) in ALLOWED {
        let deps = our_dependencies(&repo().join("crates").join(krate).join("Cargo.toml"));
        let allowed: BTreeSet<String> = allowed.iter().map(|s| s.to_string()).collect();
        let extra: Vec<_> = deps.difference(&allowed).collect();
        assert!(extra.is_empty(), "crate `{krate}` depends on {extra:?}, which ARCHITECTURE.md says it must never use");
    }
}

#[test]
fn only_the_simulator_and_the_robot_factory_name_the_simulated_robot() {
    let allowed = [repo().join("crates/sim"), repo().join("crates/backends")];
    let mut offenders = Vec::new();
    for dir in ["src", "crates", "tests"] {
        for f in rust_files(&repo().join(dir)) {
            if allowed.iter().any(|a| f.starts_with(a)) || f.ends_with("tests/layers.rs") {
                continue;
            }
            let text = std::fs::read_to_string(&f).unwrap();
            if text.contains("SimRobot") || text.contains("SimConfig") {
                offenders.push(f);
            }
        }
    }
    assert!(offenders.is_empty(), "outside the sim crate and the robot factory: {offenders:?}");
}

#[test]
fn the_engine_relies_on_what_a_robot_declares_never_on_its_backends_name() {
    let mut offenders = Vec::new();
    for f in rust_files(&repo().join("crates/engine/src")) {
        // The engine's own unit tests build their robots from the factory, as the CLI does.
        if f.ends_with("src/tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        for name in ["Backend::Sim", "Backend::Mavlink", "aquabot_sim", "aquabot_mavlink", "aquabot_backends"] {
            if text.contains(name) {
                offenders.push(format!("{}: {name}", f.display()));
            }
        }
    }
    assert!(offenders.is_empty(), "the engine names a backend: {offenders:?}");
}

#[test]
fn the_engine_and_the_crates_below_it_bind_neither_libtorch_nor_opencv() {
    for krate in ["types", "store", "spec", "robot", "sim", "optim", "report", "mavlink", "engine"] {
        let native =
            ["tch", "torch-sys", "opencv", "aquabot-bc", "aquabot-perception", "aquabot-learned", "aquabot-vision"];
        let deps = dependencies(&repo().join("crates").join(krate).join("Cargo.toml"));
        let found: Vec<_> = deps.iter().filter(|d| native.contains(&d.as_str())).collect();
        assert!(
            found.is_empty(),
            "crate `{krate}` depends on {found:?}: its native side belongs in `learned` or `vision`"
        );
    }
}

/// The light binary and `aquabot-vision` alone in a folder, without `aquabot-full` beside them:
/// what the light one runs, it runs itself; what needs OpenCV runs in `aquabot-vision`; what
/// needs libtorch is handed to `aquabot-full`, fails to start, and says so.
#[test]
fn the_light_binary_runs_the_experts_episodes_and_campaigns_itself_and_hands_the_rest_over() {
    let dir = tempfile::tempdir().unwrap();
    let lone = dir.path().join("aquabot");
    std::fs::copy(env!("CARGO_BIN_EXE_aquabot"), &lone).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_aquabot-vision"), dir.path().join("aquabot-vision")).unwrap();
    let task = repo().join("tasks/grasping.yaml");
    let here = std::process::Command::new(&lone).arg("episode").arg(&task).args(["--seed", "5"]).output().unwrap();
    assert!(here.status.success(), "{}", String::from_utf8_lossy(&here.stderr));
    let full = std::process::Command::new(env!("CARGO_BIN_EXE_aquabot-full"))
        .arg("episode")
        .arg(&task)
        .args(["--seed", "5"])
        .output()
        .unwrap();
    assert_eq!(here.stdout, full.stdout, "the same episode in either binary");
    // A campaign of the expert, recorded as aquabot-full records it.
    let exp = repo().join("experiments/grasping_expert_baseline.yaml");
    let db = dir.path().join("t.db");
    let out = std::process::Command::new(&lone)
        .arg("run")
        .arg(&exp)
        .args(["--episodes", "2", "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let trials = common::rt().block_on(async {
        aquabot_store::query::run_read_only(&db, "SELECT count(*) FROM trial_summary WHERE state = 'COMPLETE'")
            .await
            .unwrap()
            .rows
    });
    assert_eq!(trials[0][0].as_deref(), Some("2"));
    // A learned policy is aquabot-full's to run.
    let bc_exp = dir.path().join("bc.yaml");
    std::fs::write(
        &bc_exp,
        format!(
            "name: lone_bc\nkind: evaluate\ntask: {}\nepisodes: 1\nstore: b.db\n\
             policy: {{kind: bc, checkpoint: none.safetensors}}\n",
            task.display()
        ),
    )
    .unwrap();
    let out = std::process::Command::new(&lone).arg("run").arg(&bc_exp).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("cannot start") && err.contains("aquabot-full"),
        "handed over (and, alone here, not found): {err}"
    );
    assert!(!dir.path().join("b.db").exists(), "nothing ran here");
    // Demonstrations of a task whose stage runs a trained network (sorting's classifier) are
    // aquabot-full's to collect too, though the expert drives.
    let sorted = dir.path().join("sorting.db");
    let out = std::process::Command::new(&lone)
        .args(["demos", "collect", "--episodes", "1", "--task"])
        .arg(repo().join("tasks/trash_sorting.yaml"))
        .arg("--out")
        .arg(&sorted)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot start") && err.contains("aquabot-full"), "handed over: {err}");
    assert!(!sorted.exists(), "nothing collected here");
    let camera = std::fs::read_to_string(&task)
        .unwrap()
        .replace("moving_above: 0.05}", "moving_above: 0.05, opening: front_camera}");
    assert!(camera.contains("opening: front_camera"));
    let camera_task = dir.path().join("camera.yaml");
    std::fs::write(&camera_task, camera).unwrap();
    // The jaws read from the front camera: OpenCV's gauge, in aquabot-vision. Only the jaw
    // reading differs from the plain episode: it succeeds, a front-camera latency later.
    let out =
        std::process::Command::new(&lone).arg("episode").arg(&camera_task).args(["--seed", "5"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let time = |o: &[u8]| -> f64 {
        let text = String::from_utf8_lossy(o).into_owned();
        let line =
            text.lines().find(|l| l.starts_with("completion time")).unwrap_or_else(|| panic!("{text}")).to_string();
        line.split_whitespace().nth(2).unwrap().parse().unwrap()
    };
    let (plain, camera) = (time(&here.stdout), time(&out.stdout));
    assert!(camera > plain + 0.3 && camera < plain + 3.0, "proprioception {plain} s, front camera {camera} s");
}

#[test]
fn the_light_binary_names_no_crate_that_links_libtorch_or_opencv() {
    let heavy = [
        "aquabot_learned",
        "aquabot_vision",
        "aquabot_bc",
        "aquabot_perception",
        "aquabot_backends",
        "aquabot_bench",
        "tch::",
        "opencv::",
    ];
    let mut files = rust_files(&repo().join("src/cli"));
    files.push(repo().join("src/main.rs"));
    for f in files {
        let text = code(&f);
        for h in heavy {
            assert!(!text.contains(h), "{} names `{h}`: the light `aquabot` binary would load it", f.display());
        }
    }
}

#[test]
fn the_engine_core_names_no_policy_kind_workflow_or_driver() {
    for f in rust_files(&repo().join("crates/engine/src/core")) {
        let text = code(&f);
        for upper in ["crate::policies", "crate::workflows", "crate::teleop", "crate::episode", "aquabot_bc"] {
            assert!(!text.contains(upper), "{} uses `{upper}`: the core is below the roles that use it", f.display());
        }
    }
    for f in rust_files(&repo().join("crates/engine/src/policies")) {
        let text = code(&f);
        for upper in ["crate::workflows", "crate::teleop", "crate::episode"] {
            assert!(!text.contains(upper), "{} uses `{upper}`", f.display());
        }
    }
}

/// Setup errors are types a caller can match on, not strings: no `Setup(String)` variant, and no
/// engine or factory function returns `Result<_, String>`.
#[test]
fn engine_and_factory_errors_are_types_not_strings() {
    for dir in ["crates/engine/src", "crates/backends/src"] {
        for f in rust_files(&repo().join(dir)) {
            let text = code(&f);
            for stringly in ["Setup(String)", ", String>"] {
                assert!(!text.contains(stringly), "{} has `{stringly}`: give the error a type", f.display());
            }
        }
    }
}

#[test]
fn the_light_binary_loads_neither_libtorch_nor_opencv_the_vision_one_opencv_and_the_full_one_both() {
    let libs = |exe: &str| {
        let out = std::process::Command::new("ldd").arg(exe).output().expect("ldd");
        assert!(out.status.success(), "ldd {exe}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let light = libs(env!("CARGO_BIN_EXE_aquabot"));
    assert!(!light.contains("libtorch") && !light.contains("libopencv"), "aquabot links:\n{light}");
    let vision = libs(env!("CARGO_BIN_EXE_aquabot-vision"));
    assert!(!vision.contains("libtorch") && vision.contains("libopencv_core"), "aquabot-vision links:\n{vision}");
    let full = libs(env!("CARGO_BIN_EXE_aquabot-full"));
    assert!(full.contains("libtorch_cpu") && full.contains("libopencv_core"), "aquabot-full links:\n{full}");
    // libtorch's CUDA part is loaded at start where a GPU is asked for and present, never linked.
    assert!(!full.contains("libtorch_cuda"), "aquabot-full links:\n{full}");
}

#[test]
fn cuda_is_loaded_only_where_asked_for_and_present() {
    let doctor = |device: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_aquabot-full"))
            .arg("doctor")
            .env("AQUABOT_DEVICE", device)
            .output()
            .unwrap()
    };
    let bad = doctor("gpu");
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("AQUABOT_DEVICE=gpu: expected cpu, cuda or auto"));
    let cpu = doctor("cpu");
    assert!(cpu.status.success(), "{}", String::from_utf8_lossy(&cpu.stderr));
    assert!(String::from_utf8_lossy(&cpu.stdout).contains("CUDA not available"), "asked for the CPU");
    if !Path::new("/dev/nvidiactl").exists() {
        let cuda = doctor("cuda");
        assert_eq!(cuda.status.code(), Some(1), "asked for a GPU this machine does not have");
        assert!(String::from_utf8_lossy(&cuda.stderr).contains("shows no NVIDIA device"));
    }
}

#[test]
fn a_command_the_light_binary_leaves_runs_in_the_vision_one_in_the_same_process() {
    // `sim snapshot` needs OpenCV (PNG): handed to aquabot-vision by exec, with the arguments
    // and exit code.
    let dir = tempfile::tempdir().unwrap();
    let out = common::aquabot()
        .args(["sim", "snapshot"])
        .arg(repo().join("tasks/grasping.yaml"))
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(dir.path().join("front.png").is_file());
    // Bad input in the handed-over command is still exit 2 with its message.
    let out =
        common::aquabot().args(["sim", "snapshot", "no/such/task.yaml", "--out"]).arg(dir.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/task.yaml"));
}
