//! Bad input at every door (issue 20, item 5). Every command's path arguments are given a
//! missing path, an empty file, a folder instead of a file (or a file instead of a folder), an
//! unreadable file and a file of the wrong kind: each ends in exit 2 within a second, with a
//! message naming the argument and the path, no panic, and nothing written. The table is held
//! against `aquabot --help`: a new command without a row fails the test.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use common::{aquabot, repo};

/// What an argument must be (the kinds of src/cli/doors.rs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Task,
    Experiment,
    Rig,
    Text,
    /// A trial store that may be missing (it is created).
    NewStore,
    /// A trial store that must exist.
    Store,
    /// Any SQLite file.
    Sqlite,
    NewDataset,
    Dataset,
    Checkpoint,
    Image,
    Folder,
    OutFile,
    OutFolder,
    /// A folder that must not exist yet.
    NewFolder,
}

/// A command, its arguments with `@` where the path under test goes, the argument's name, and
/// what it must be. Other paths point into the fixture folder, so that a write shows.
struct Row {
    command: &'static str,
    args: &'static str,
    arg: &'static str,
    kind: Kind,
}

const fn row(command: &'static str, args: &'static str, arg: &'static str, kind: Kind) -> Row {
    Row { command, args, arg, kind }
}

/// Every path argument of every command. `F` is the fixture folder.
const ROWS: &[Row] = &[
    row("schema", "schema --out @", "--out", Kind::OutFolder),
    row("sql", "sql --db @ SELECT_1", "--db", Kind::Sqlite),
    row("report", "report --db @ --out F/rep", "--db", Kind::Store),
    row("report", "report --db F/store.db --out @", "--out", Kind::OutFolder),
    row("run", "run @ --db F/s.db", "<EXPERIMENT>", Kind::Experiment),
    row("run", "run EXP --db @ --episodes 1", "--db", Kind::NewStore),
    row("run", "run EXP --db F/s.db --episodes 1 --rerun-dir @", "--rerun-dir", Kind::OutFolder),
    row("worker", "worker @ --db F/s.db", "<EXPERIMENT>", Kind::Experiment),
    row("worker", "worker EXP --db @ --episodes 1", "--db", Kind::NewStore),
    row("episode", "episode @", "<TASK>", Kind::Task),
    row("episode", "episode TASK --rig @", "--rig", Kind::Rig),
    row("episode", "episode TASK --rerun @", "--rerun", Kind::OutFile),
    row("ask", "ask --db @ --study x --experiment EXP", "--db", Kind::NewStore),
    row("ask", "ask --db F/s.db --study x --experiment @", "--experiment", Kind::Experiment),
    // Without --experiment the study, and so its store, must exist.
    row("ask", "ask --db @ --study x", "--db", Kind::Store),
    row("tell", "tell --db @ --study x --trial 0 --value 1", "--db", Kind::Store),
    row("demos collect", "demos collect --task @ --episodes 1 --out F/d.db", "--task", Kind::Task),
    row("demos collect", "demos collect --task TASK --episodes 1 --out @", "--out", Kind::NewDataset),
    row(
        "demos collect",
        "demos collect --task TASK --episodes 1 --dagger @ --out F/d.db",
        "--dagger",
        Kind::Checkpoint,
    ),
    row("demos collect", "demos collect --task TASK --episodes 1 --rig @ --out F/d.db", "--rig", Kind::Rig),
    row("demos list", "demos list --dataset @", "--dataset", Kind::Dataset),
    row("demos show", "demos show --dataset @ --episode 1", "--dataset", Kind::Dataset),
    row("demos show", "demos show --dataset F/dataset.db --episode 1 --out @", "--out", Kind::OutFolder),
    row("demos show", "demos show --dataset F/dataset.db --episode 1 --rerun @", "--rerun", Kind::OutFile),
    row("demos export", "demos export --dataset @ --out F/lerobot", "--dataset", Kind::Dataset),
    row("demos export", "demos export --dataset F/dataset.db --out @", "--out", Kind::NewFolder),
    row("demos import", "demos import @ --out F/imported.db", "<DIR>", Kind::Folder),
    row("demos import", "demos import F/adir --out @", "--out", Kind::OutFile),
    row("demos replay", "demos replay --dataset @ --episode 1 --task TASK", "--dataset", Kind::Dataset),
    row("demos replay", "demos replay --dataset F/dataset.db --episode 1 --task @", "--task", Kind::Task),
    row("teleop", "teleop --task @ --out F/t.db --input script:F/script.json", "--task", Kind::Task),
    row("teleop", "teleop --task TASK --out @ --input script:F/script.json", "--out", Kind::NewDataset),
    row("teleop", "teleop --task TASK --out F/t.db --input script:@", "--input", Kind::Text),
    row("teleop", "teleop --task TASK --out F/t.db --rig @ --input script:F/script.json", "--rig", Kind::Rig),
    row("train", "train --task @ --dataset F/dataset.db --epochs 1", "--task", Kind::Task),
    row("train", "train --task TASK --dataset @ --epochs 1", "--dataset", Kind::Dataset),
    row("train", "train --task TASK --dataset F/dataset.db --init @ --epochs 1", "--init", Kind::Checkpoint),
    row("train", "train --task TASK --dataset F/dataset.db --epochs 1 --out @", "--out", Kind::OutFile),
    row("classifier collect", "classifier collect --task @ --out F/cls", "--task", Kind::Task),
    row("classifier collect", "classifier collect --task TASK --out @", "--out", Kind::NewFolder),
    row("classifier collect", "classifier collect --task TASK --out F/cls --rig @", "--rig", Kind::Rig),
    row("classifier train", "classifier train --data @ --out F/c.safetensors", "--data", Kind::Folder),
    row("classifier train", "classifier train --data F/adir --out @", "--out", Kind::OutFile),
    row("rig check", "rig check @ --seconds 1", "<RIG>", Kind::Rig),
    row(
        "calibrate intrinsics",
        "calibrate intrinsics --pattern 9x6 --square-m 0.02 --out F/i.yaml @",
        "<IMAGES>",
        Kind::Image,
    ),
    row(
        "calibrate intrinsics",
        "calibrate intrinsics --pattern 9x6 --square-m 0.02 --out @ F/img.png",
        "--out",
        Kind::OutFile,
    ),
    row("calibrate jaws", "calibrate jaws --out F/j.yaml @=1", "<SAMPLES>", Kind::Image),
    row("calibrate jaws", "calibrate jaws --out @ F/img.png=1", "--out", Kind::OutFile),
    row("calibrate rig", "calibrate rig --out-dir F/rigout @", "<VIEWS>", Kind::Text),
    row("calibrate rig", "calibrate rig --out-dir @ F/views.yaml", "--out-dir", Kind::OutFolder),
    row("sim survey", "sim survey --out F/sv @", "<TASK>", Kind::Task),
    row("sim survey", "sim survey --out @ TASK", "--out", Kind::OutFolder),
    row("sim serve", "sim serve @ --duration 1", "<TASK>", Kind::Task),
    row("sim serve", "sim serve TASK --duration 1 --signing-key-file @", "--signing-key-file", Kind::Text),
    row("sim snapshot", "sim snapshot --out F/snap @", "<TASK>", Kind::Task),
    row("sim snapshot", "sim snapshot --out @ TASK", "--out", Kind::OutFolder),
    row("bench sim", "bench sim --seconds 1 --task @", "--task", Kind::Task),
    row("bench localisation", "bench localisation --fixes 1 --task @", "--task", Kind::Task),
    row("bench mavlink", "bench mavlink --seconds 1 --task @", "--task", Kind::Task),
    row("bench engine", "bench engine --episodes 1 --task @", "--task", Kind::Task),
    row("bench train", "bench train --steps 1 --task @", "--task", Kind::Task),
    row("bench workers", "bench workers --episodes 1 --experiment @", "--experiment", Kind::Experiment),
    row(
        "bench self-learning",
        "bench self-learning --episodes 1 --seeds 1 --experiment @",
        "--experiment",
        Kind::Experiment,
    ),
    row("bench self-learning", "bench self-learning --episodes 1 --seeds 1 --db @", "--db", Kind::NewStore),
];

/// Commands that take no path (their inputs are numbers and flags).
const NO_PATHS: &[&str] = &["validate", "doctor", "bench surrogate", "bench optimisers", "bench policy", "bench host"];

/// The bad paths for an argument of `kind`, as (what it is, fixture name).
fn bad_inputs(kind: Kind) -> Vec<(&'static str, &'static str)> {
    use Kind::*;
    match kind {
        OutFile => return vec![("a folder", "adir"), ("under a file", "afile/under_a_file")],
        OutFolder => return vec![("a file", "afile"), ("under a file", "afile/sub")],
        NewFolder => return vec![("an existing folder", "adir"), ("under a file", "afile/sub")],
        Folder => return vec![("missing", "nope"), ("a file", "afile")],
        _ => {}
    }
    let mut v = Vec::new();
    // A store or dataset to create may be missing, or empty (SQLite's new database).
    if !matches!(kind, NewStore | NewDataset) {
        v.push(("missing", "nope"));
        v.push(("empty", "empty"));
    }
    v.push(("a folder", "adir"));
    v.push(("unreadable", "UNREADABLE"));
    let wrong = match kind {
        Task | Rig => "experiment.yaml",
        Experiment => "task.yaml",
        NewStore | Store => "dataset.db",
        NewDataset | Dataset => "store.db",
        Sqlite | Image => "task.yaml",
        Checkpoint => "cut.safetensors",
        Text | OutFile | OutFolder | NewFolder | Folder => "binary.bin",
    };
    v.push(("the wrong kind", wrong));
    if matches!(kind, Task | Experiment | Rig) {
        v.push(("not text", "binary.bin"));
    }
    v
}

/// The fixtures, each a file of one kind.
fn fixtures(dir: &Path) -> PathBuf {
    let f = |name: &str| dir.join(name);
    std::fs::create_dir_all(f("adir")).unwrap();
    std::fs::write(f("empty"), "").unwrap();
    std::fs::write(f("afile"), "a file\n").unwrap();
    std::fs::write(f("binary.bin"), [0x89u8, 0xff, 0xfe, 0x00, 0x80, 0x81]).unwrap();
    std::fs::copy(repo().join("tasks/grasping.yaml"), f("task.yaml")).unwrap();
    std::fs::copy(repo().join("experiments/grasping_expert_baseline.yaml"), f("experiment.yaml")).unwrap();
    // A checkpoint cut short: its header says 4096 bytes of JSON, the file has 40.
    let mut cut = 4096u64.to_le_bytes().to_vec();
    cut.extend_from_slice(b"{\"__metadata__\":{\"format\":\"pt\"},\"w\":");
    std::fs::write(f("cut.safetensors"), cut).unwrap();
    std::fs::write(f("img.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    std::fs::write(f("views.yaml"), "target: {}\n").unwrap();
    std::fs::write(f("script.json"), "[]").unwrap();
    common::rt().block_on(async {
        aquabot_store::SqliteStore::open(&f("store.db")).await.unwrap().close().await;
        aquabot_store::demos::DemoStore::open(&f("dataset.db"), true).await.unwrap().close().await;
    });
    // Unreadable: a file without permissions, unless this process may read it anyway (root),
    // then a file whose every read fails (procfs's memory file of the reading process).
    let locked = f("locked");
    std::fs::write(&locked, "x").unwrap();
    set_mode(&locked, 0o000);
    if std::fs::read(&locked).is_err() {
        locked
    } else {
        PathBuf::from("/proc/self/mem")
    }
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// Every file and folder under `dir`, with sizes and modification times.
fn listing(dir: &Path) -> BTreeSet<(PathBuf, bool, u64, std::time::SystemTime)> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let m = e.metadata().unwrap();
            out.insert((e.path(), m.is_dir(), m.len(), m.modified().unwrap()));
            if m.is_dir() {
                stack.push(e.path());
            }
        }
    }
    out
}

fn words(args: &str, dir: &Path, bad: &Path) -> Vec<String> {
    let task = repo().join("tasks/grasping.yaml");
    let exp = repo().join("experiments/grasping_self_learning_expert.yaml");
    args.split(' ')
        .map(|w| {
            w.replace('@', &bad.display().to_string())
                .replace("F/", &format!("{}/", dir.display()))
                .replace("TASK", &task.display().to_string())
                .replace("EXP", &exp.display().to_string())
                .replace("SELECT_1", "SELECT 1")
        })
        .collect()
}

#[test]
fn every_door_refuses_bad_paths_with_exit_2_naming_the_argument() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("f");
    let unreadable = fixtures(&dir);
    let mut before = listing(&dir);
    let mut failures = Vec::new();
    let mut cases = 0;
    for r in ROWS {
        for (what, name) in bad_inputs(r.kind) {
            let bad = if name == "UNREADABLE" { unreadable.clone() } else { dir.join(name) };
            let args = words(r.args, &dir, &bad);
            let out = aquabot().args(&args).current_dir(repo()).output().unwrap();
            cases += 1;
            let stderr = String::from_utf8_lossy(&out.stderr);
            let named = stderr.contains(r.arg) && stderr.contains(&bad.display().to_string());
            if out.status.code() != Some(2) || !named || stderr.contains("panicked") {
                failures.push(format!(
                    "{} {} = {what} ({}): exit {:?}, stderr: {}",
                    r.command,
                    r.arg,
                    bad.display(),
                    out.status.code(),
                    stderr.trim()
                ));
            }
            let after = listing(&dir);
            if after != before {
                let new: Vec<_> = after.difference(&before).map(|e| e.0.display().to_string()).collect();
                failures.push(format!("{} {} = {what}: wrote {new:?}", r.command, r.arg));
                std::fs::remove_dir_all(&dir).unwrap();
                fixtures(&dir);
                before = listing(&dir);
            }
        }
    }
    // `validate` reports each of its files itself, by file, line and column.
    for (what, name) in [("missing", "nope"), ("empty", "empty"), ("a folder", "adir"), ("not text", "binary.bin")]
        .into_iter()
        .chain([("unreadable", "UNREADABLE"), ("the wrong kind", "store.db")])
    {
        let bad = if name == "UNREADABLE" { unreadable.clone() } else { dir.join(name) };
        let out = aquabot().arg("validate").arg(&bad).output().unwrap();
        cases += 1;
        let stderr = String::from_utf8_lossy(&out.stderr);
        if out.status.code() != Some(2) || !stderr.contains(&format!("{}:1:1:", bad.display())) {
            failures.push(format!("validate {what}: exit {:?}, stderr: {}", out.status.code(), stderr.trim()));
        }
    }
    if listing(&dir) != before {
        failures.push("validate wrote".into());
    }
    set_mode(&dir.join("locked"), 0o600);
    assert!(failures.is_empty(), "{} of {cases} cases:\n{}", failures.len(), failures.join("\n"));
    assert!(cases > 200, "{cases} cases");
}

/// Every leaf command `aquabot --help` lists (`demos collect`, `bench sim`, ...).
fn leaf_commands(prefix: &[&str]) -> Vec<String> {
    let mut args: Vec<&str> = prefix.to_vec();
    args.push("--help");
    let help = String::from_utf8(aquabot().args(&args).output().unwrap().stdout).unwrap();
    let names: Vec<String> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        // A name is indented two spaces; a wrapped description, more.
        .filter(|l| !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|n| n != "help")
        .collect();
    if names.is_empty() {
        return vec![prefix.join(" ")];
    }
    let mut out = Vec::new();
    for n in names {
        let mut p = prefix.to_vec();
        p.push(&n);
        out.extend(leaf_commands(&p));
    }
    out
}

#[test]
fn the_table_covers_every_command() {
    let leaves = leaf_commands(&[]);
    assert!(leaves.len() > 25, "{leaves:?}");
    let covered: BTreeSet<&str> = ROWS.iter().map(|r| r.command).chain(NO_PATHS.iter().copied()).collect();
    let missing: Vec<_> = leaves.iter().filter(|l| !covered.contains(l.as_str())).collect();
    assert!(missing.is_empty(), "commands without a row in ROWS (or NO_PATHS): {missing:?}");
}

/// Stores and datasets that a newer AquaBot migrated past this build: refused by name, the
/// file byte for byte as it was.
#[test]
fn a_newer_schema_is_refused_and_left_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let (store, dataset) = (tmp.path().join("store.db"), tmp.path().join("dataset.db"));
    common::rt().block_on(async {
        aquabot_store::SqliteStore::open(&store).await.unwrap().close().await;
        aquabot_store::demos::DemoStore::open(&dataset, true).await.unwrap().close().await;
        for path in [&store, &dataset] {
            let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", path.display())).await.unwrap();
            sqlx::query(
                "INSERT INTO _sqlx_migrations (version, description, success, checksum, execution_time) \
                 VALUES (999, 'from the future', 1, x'00', 0)",
            )
            .execute(&pool)
            .await
            .unwrap();
            sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)").execute(&pool).await.unwrap();
            pool.close().await;
        }
    });
    let (store_bytes, dataset_bytes) = (std::fs::read(&store).unwrap(), std::fs::read(&dataset).unwrap());
    let exp = repo().join("experiments/grasping_expert_baseline.yaml");
    let task = repo().join("tasks/grasping.yaml");
    let cases: Vec<(Vec<String>, &str, &Path)> = vec![
        (vec!["run".into(), exp.display().to_string(), "--db".into(), store.display().to_string()], "--db", &store),
        (vec!["demos".into(), "list".into(), "--dataset".into(), dataset.display().to_string()], "--dataset", &dataset),
        (
            vec![
                "train".into(),
                "--task".into(),
                task.display().to_string(),
                "--dataset".into(),
                dataset.display().to_string(),
            ],
            "--dataset",
            &dataset,
        ),
    ];
    for (args, arg, path) in cases {
        let out = aquabot().args(&args).current_dir(repo()).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(arg) && stderr.contains("newer AquaBot") && stderr.contains("999"), "{stderr}");
        assert!(stderr.contains(&path.display().to_string()), "{stderr}");
    }
    // The library refuses it too (a campaign whose store comes from its spec, not a door).
    let err = common::rt().block_on(aquabot_store::SqliteStore::open(&store)).unwrap_err();
    assert!(
        matches!(
            err,
            aquabot_store::StoreError::WrongFile { why: aquabot_store::Mismatch::Newer { version: 999, .. }, .. }
        ),
        "{err}"
    );
    let err = common::rt().block_on(aquabot_store::demos::DemoStore::open(&dataset, false)).unwrap_err();
    assert!(err.to_string().contains("newer AquaBot"), "{err}");
    assert_eq!(std::fs::read(&store).unwrap(), store_bytes, "the store was changed");
    assert_eq!(std::fs::read(&dataset).unwrap(), dataset_bytes, "the dataset was changed");
}

/// A dataset cut short or with flipped bits, and a checkpoint whose header is damaged or whose
/// body is cut: each command that reads one names the file and says what to do, and none
/// panics (issue 20, item 3).
#[test]
fn damaged_datasets_and_checkpoints_are_named_with_what_to_do() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let task = repo().join("tasks/grasping.yaml");
    let good = dir.join("good.db");
    let out = aquabot()
        .args(["demos", "collect", "--episodes", "2", "--task"])
        .arg(&task)
        .arg("--out")
        .arg(&good)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&good).unwrap();
    let mut flipped = bytes.clone();
    for i in (100..flipped.len()).step_by(997) {
        flipped[i] ^= 0x5a;
    }
    for (name, content) in [("cut.db", bytes[..bytes.len() / 3].to_vec()), ("flipped.db", flipped)] {
        let dataset = dir.join(name);
        std::fs::write(&dataset, content).unwrap();
        for args in [vec!["demos", "list", "--dataset"], vec!["train", "--task", task.to_str().unwrap(), "--dataset"]] {
            let out = aquabot().args(&args).arg(&dataset).output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success() && !stderr.contains("panicked"), "{args:?} {name}: {stderr}");
            assert!(stderr.contains(name) && stderr.contains("damaged"), "{args:?} {name}: {stderr}");
        }
    }
    // A safetensors file as `aquabot train` writes them (a tensor and its JSON header), then
    // its header's bytes flipped, or its tensor data cut off.
    let real = dir.join("real.safetensors");
    let t = tch::Tensor::from_slice(&[0.5f32; 4096]);
    tch::Tensor::write_safetensors(&[("w", &t)], &real).unwrap();
    let bytes = std::fs::read(&real).unwrap();
    let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut flipped = bytes.clone();
    for b in &mut flipped[9..8 + header - 1] {
        *b ^= 0x21;
    }
    for (name, content) in [("flipped.safetensors", flipped), ("cut.safetensors", bytes[..8 + header + 100].to_vec())] {
        let ckpt = dir.join(name);
        std::fs::write(&ckpt, content).unwrap();
        let runs = [
            vec!["train", "--task", task.to_str().unwrap(), "--dataset", good.to_str().unwrap(), "--init"],
            vec!["demos", "collect", "--task", task.to_str().unwrap(), "--episodes", "1", "--dagger"],
        ];
        for args in runs {
            let out = aquabot().args(&args).arg(&ckpt).arg("--out").arg(dir.join("out")).output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success() && !stderr.contains("panicked"), "{args:?} {name}: {stderr}");
            assert!(
                stderr.contains(name) && stderr.contains("damaged or is not a safetensors checkpoint"),
                "{args:?} {name}: {stderr}"
            );
        }
    }
    assert!(!dir.join("out").exists(), "a damaged input led to output");
}
