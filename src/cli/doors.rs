//! Bad input at every door: each path a command takes is checked before the command starts
//! (and before `aquabot` hands it to a heavier binary), so a missing, unreadable or empty
//! file, a folder where a file belongs, or a file of the wrong kind ends in exit 2 with a
//! message naming the argument and the path, never in a raw library error or minutes into a
//! campaign. [`doors`] lists every command's paths and what each must be; the checks read at
//! most a file's first bytes (an SQLite file's tables, read-only), and change nothing.
//!
//! `validate` is the exception: it checks each of its files itself and reports them all, each
//! error with the file, line and column.

use std::io::Read;
use std::path::{Path, PathBuf};

use aquabot_spec::SpecKind;
use aquabot_store::Holds;

use super::{
    BenchCommand, CalibrateCommand, ClassifierCommand, CliError, Command, DemosCommand, RigCommand, SimCommand,
};

/// What the path of an argument must be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Want {
    /// A YAML spec of this kind.
    Spec(SpecKind),
    /// A text file read whole (a views file, a signing key, a teleop script).
    Text,
    /// Any SQLite file (`aquabot sql` reads datasets too).
    Sqlite,
    /// A trial store (created when missing if `create`).
    Store { create: bool },
    /// A demonstration dataset (created when missing if `create`).
    Dataset { create: bool },
    /// A safetensors checkpoint that `aquabot train` wrote.
    Checkpoint,
    /// A PNG or JPEG image.
    Image,
    /// A folder to read.
    Folder,
    /// A file to write (its folder is created if needed).
    OutFile,
    /// A folder to write into (created if needed).
    OutFolder,
    /// A folder to create: it must not exist yet.
    NewFolder,
}

/// One path argument of a command.
#[derive(Debug)]
pub(crate) struct Door {
    /// The argument as the user typed it: `--task`, or `<EXPERIMENT>` for a positional one.
    pub arg: &'static str,
    pub path: PathBuf,
    pub want: Want,
    /// What to do when it does not exist, where the kind's own hint would not say.
    pub if_missing: Option<&'static str>,
}

fn door(arg: &'static str, path: &Path, want: Want) -> Door {
    Door { arg, path: path.to_path_buf(), want, if_missing: None }
}

fn maybe(arg: &'static str, path: &Option<PathBuf>, want: Want) -> Option<Door> {
    path.as_deref().map(|p| door(arg, p, want))
}

/// Every path argument of `command` and what it must be (none for `validate`: see the module).
pub(crate) fn doors(command: &Command) -> Vec<Door> {
    use Want::*;
    let task = Spec(SpecKind::Task);
    let rig = Spec(SpecKind::Rig);
    let experiment = Spec(SpecKind::Experiment);
    let mut d: Vec<Option<Door>> = Vec::new();
    match command {
        Command::Validate { .. } | Command::Doctor => {}
        Command::Schema { out, .. } => d.push(Some(door("--out", out, OutFolder))),
        Command::Sql { db, .. } => d.push(Some(door("--db", db, Sqlite))),
        Command::Report(args) => {
            d.push(Some(door("--db", &args.db, Store { create: false })));
            d.push(Some(door("--out", &args.out, OutFolder)));
        }
        Command::Run(args) | Command::Worker(args) => {
            d.push(Some(door("<EXPERIMENT>", &args.experiment, experiment)));
            d.push(maybe("--db", &args.db, Store { create: true }));
            d.push(maybe("--rerun-dir", &args.rerun_dir, OutFolder));
        }
        Command::Episode { task: t, rig: r, rerun, .. } => {
            d.push(Some(door("<TASK>", t, task)));
            d.push(maybe("--rig", r, rig));
            d.push(maybe("--rerun", rerun, OutFile));
        }
        Command::Ask { db, experiment: e, .. } => {
            // Without --experiment the study must exist already, and so its store.
            let mut store = door("--db", db, Store { create: e.is_some() });
            store.if_missing = Some(": create the study with --experiment FILE");
            d.push(Some(store));
            d.push(maybe("--experiment", e, experiment));
        }
        Command::Tell { db, .. } => d.push(Some(door("--db", db, Store { create: false }))),
        Command::Demos { command } => demos_doors(command, &mut d),
        Command::Teleop { task: t, out, input, rig: r, .. } => {
            d.push(Some(door("--task", t, task)));
            d.push(Some(door("--out", out, Dataset { create: true })));
            d.push(maybe("--rig", r, rig));
            let script = input.as_deref().and_then(|i| i.strip_prefix("script:")).map(PathBuf::from);
            d.push(maybe("--input", &script, Text));
        }
        Command::Train(a) => {
            d.push(Some(door("--task", &a.task, task)));
            d.push(Some(door("--dataset", &a.dataset, Dataset { create: false })));
            d.push(maybe("--out", &a.out, OutFile));
            d.push(maybe("--init", &a.init, Checkpoint));
        }
        Command::Sim { command } => match command {
            SimCommand::Survey { task: t, out, .. } | SimCommand::Snapshot { task: t, out, .. } => {
                d.push(Some(door("<TASK>", t, task)));
                d.push(Some(door("--out", out, OutFolder)));
            }
            SimCommand::Serve(a) => {
                d.push(Some(door("<TASK>", &a.task, task)));
                d.push(maybe("--signing-key-file", &a.signing_key_file, Text));
            }
        },
        Command::Classifier { which } => match which {
            ClassifierCommand::Collect { task: t, out, rig: r, .. } => {
                d.push(Some(door("--task", t, task)));
                d.push(Some(door("--out", out, NewFolder)));
                d.push(maybe("--rig", r, rig));
            }
            ClassifierCommand::Train { data, out, .. } => {
                d.push(Some(door("--data", data, Folder)));
                d.push(Some(door("--out", out, OutFile)));
            }
        },
        Command::Rig { which: RigCommand::Check { rig: r, .. } } => d.push(Some(door("<RIG>", r, rig))),
        Command::Calibrate { which } => match which {
            CalibrateCommand::Intrinsics { out, images, .. } => {
                d.push(Some(door("--out", out, OutFile)));
                d.extend(images.iter().map(|i| Some(door("<IMAGES>", i, Image))));
            }
            CalibrateCommand::Jaws { out, samples, .. } => {
                d.push(Some(door("--out", out, OutFile)));
                // IMAGE=OPENING: the opening is checked by the command.
                let images = samples.iter().map(|s| PathBuf::from(s.rsplit_once('=').map_or(s.as_str(), |(i, _)| i)));
                d.extend(images.map(|i| Some(door("<SAMPLES>", &i, Image))));
            }
            CalibrateCommand::Rig { views, out_dir } => {
                d.push(Some(door("<VIEWS>", views, Text)));
                d.push(Some(door("--out-dir", out_dir, OutFolder)));
            }
        },
        Command::Bench { which } => match which {
            BenchCommand::Sim { task: t, .. }
            | BenchCommand::Localisation { task: t, .. }
            | BenchCommand::Mavlink { task: t, .. }
            | BenchCommand::Engine { task: t, .. }
            | BenchCommand::Train { task: t, .. } => d.push(Some(door("--task", t, task))),
            BenchCommand::Workers { experiment: e, .. } => d.push(Some(door("--experiment", e, experiment))),
            BenchCommand::SelfLearning { experiment: e, db, .. } => {
                d.push(Some(door("--experiment", e, experiment)));
                d.push(maybe("--db", db, Store { create: true }));
            }
            BenchCommand::Surrogate { .. }
            | BenchCommand::Optimisers { .. }
            | BenchCommand::Policy { .. }
            | BenchCommand::Host { .. } => {}
        },
    }
    d.into_iter().flatten().collect()
}

fn demos_doors(command: &DemosCommand, d: &mut Vec<Option<Door>>) {
    use Want::*;
    match command {
        DemosCommand::Collect { task, out, dagger, rig, .. } => {
            d.push(Some(door("--task", task, Spec(SpecKind::Task))));
            d.push(maybe("--out", out, Dataset { create: true }));
            d.push(maybe("--dagger", dagger, Checkpoint));
            d.push(maybe("--rig", rig, Spec(SpecKind::Rig)));
        }
        DemosCommand::List { dataset } => d.push(Some(door("--dataset", dataset, Dataset { create: false }))),
        DemosCommand::Show { dataset, out, rerun, .. } => {
            d.push(Some(door("--dataset", dataset, Dataset { create: false })));
            d.push(maybe("--out", out, OutFolder));
            d.push(maybe("--rerun", rerun, OutFile));
        }
        DemosCommand::Export { dataset, out, .. } => {
            d.push(Some(door("--dataset", dataset, Dataset { create: false })));
            d.push(Some(door("--out", out, NewFolder)));
        }
        DemosCommand::Import { dir, out, .. } => {
            d.push(Some(door("<DIR>", dir, Folder)));
            d.push(Some(door("--out", out, OutFile)));
        }
        DemosCommand::Replay { dataset, task, .. } => {
            d.push(Some(door("--dataset", dataset, Dataset { create: false })));
            d.push(Some(door("--task", task, Spec(SpecKind::Task))));
        }
    }
}

/// Checks every door of `command`: the first that is wrong is exit 2, `--arg `path`: why`.
pub(crate) fn check(command: &Command) -> Result<(), CliError> {
    for d in doors(command) {
        check_door(&d).map_err(|why| CliError::bad(format!("{} `{}`: {why}", d.arg, d.path.display())))?;
    }
    Ok(())
}

fn check_door(d: &Door) -> Result<(), String> {
    let path = d.path.as_path();
    // A PostgreSQL database named by URL is no file: its server says what is wrong with it.
    if matches!(d.want, Want::Store { .. } | Want::Sqlite) && aquabot_store::postgres::url_of(path).is_some() {
        return Ok(());
    }
    match d.want {
        Want::OutFile => {
            if path.is_dir() {
                return Err("is a folder: give the path of the file to write".into());
            }
            return writable_folder(path.parent());
        }
        Want::OutFolder => {
            if path.exists() && !path.is_dir() {
                return Err("is a file, not a folder: give a folder to write into (created if missing)".into());
            }
            return writable_folder(Some(path));
        }
        Want::NewFolder => {
            if path.exists() {
                return Err("exists: give a new folder (it is created and filled), or remove this one".into());
            }
            return writable_folder(path.parent());
        }
        Want::Store { create: true } | Want::Dataset { create: true } if !path.exists() => {
            return writable_folder(path.parent());
        }
        Want::Folder => {
            if !path.exists() {
                return Err("does not exist".into());
            }
            if !path.is_dir() {
                return Err("is a file, not a folder".into());
            }
            return std::fs::read_dir(path).map(|_| ()).map_err(|e| format!("cannot read the folder: {e}"));
        }
        _ => {}
    }
    if !path.exists() {
        return Err(format!("does not exist{}", d.if_missing.unwrap_or(hint(d.want))));
    }
    if path.is_dir() {
        return Err(format!("is a folder, not a file{}", hint(d.want)));
    }
    let head = read_head(path)?;
    if head.is_empty() {
        let mut wal = path.as_os_str().to_owned();
        wal.push("-wal");
        return match d.want {
            // A new store in WAL mode is all in its -wal file until the first checkpoint.
            Want::Store { .. } | Want::Dataset { .. } | Want::Sqlite if Path::new(&wal).is_file() => Ok(()),
            // SQLite takes an empty file as a new database.
            Want::Store { create: true } | Want::Dataset { create: true } => Ok(()),
            _ => Err(format!("is empty{}", hint(d.want))),
        };
    }
    match d.want {
        Want::Spec(kind) => spec_kind(path, kind),
        Want::Text => std::fs::read_to_string(path).map(|_| ()).map_err(|e| format!("cannot read it as text: {e}")),
        Want::Sqlite if !head.starts_with(SQLITE_MAGIC) => Err(format!("is not an SQLite file: {NOT_SQLITE}")),
        Want::Sqlite => Ok(()),
        Want::Store { .. } => sqlite_kind(path, &head, Holds::TrialStore),
        Want::Dataset { .. } => sqlite_kind(path, &head, Holds::Dataset),
        Want::Checkpoint => safetensors(path, &head),
        Want::Image => {
            let png = head.starts_with(b"\x89PNG\r\n\x1a\n");
            let jpeg = head.starts_with(&[0xff, 0xd8, 0xff]);
            if png || jpeg {
                Ok(())
            } else {
                Err("is neither a PNG nor a JPEG image".into())
            }
        }
        Want::Folder | Want::OutFile | Want::OutFolder | Want::NewFolder => Ok(()),
    }
}

/// What the argument should be, for a message about a missing or wrong file.
fn hint(want: Want) -> &'static str {
    match want {
        Want::Spec(SpecKind::Task) => " (a task spec, e.g. tasks/grasping.yaml)",
        Want::Spec(SpecKind::Experiment) => " (an experiment spec, e.g. experiments/grasping_self_learning.yaml)",
        Want::Spec(SpecKind::Rig) => " (a rig spec, e.g. rigs/sim_mavlink.yaml)",
        Want::Sqlite => " (an SQLite file: a trial store or a demonstration dataset)",
        Want::Store { .. } => " (a trial store, the .db file `aquabot run` records campaigns in)",
        Want::Dataset { .. } => " (a demonstration dataset from `aquabot demos collect`)",
        Want::Checkpoint => " (a checkpoint that `aquabot train` wrote)",
        Want::Image => " (a PNG or JPEG image)",
        Want::Text | Want::Folder | Want::OutFile | Want::OutFolder | Want::NewFolder => "",
    }
}

/// The first bytes of the file (enough for every kind's signature).
fn read_head(path: &Path) -> Result<Vec<u8>, String> {
    let mut head = Vec::with_capacity(64);
    std::fs::File::open(path)
        .and_then(|f| f.take(64).read_to_end(&mut head))
        .map_err(|e| format!("cannot read it: {e}"))?;
    Ok(head)
}

/// An error if the nearest existing folder of `dir` (itself or an ancestor) is a file, so that
/// the folders to write cannot be created.
fn writable_folder(dir: Option<&Path>) -> Result<(), String> {
    let Some(dir) = dir.filter(|d| !d.as_os_str().is_empty()) else { return Ok(()) };
    match dir.ancestors().find(|a| a.exists()) {
        Some(a) if !a.is_dir() => Err(format!("cannot be created: `{}` is a file, not a folder", a.display())),
        _ => Ok(()),
    }
}

fn spec_kind(path: &Path, want: SpecKind) -> Result<(), String> {
    std::fs::read_to_string(path).map_err(|e| format!("cannot read it as text (a YAML {} spec): {e}", want.name()))?;
    match aquabot_spec::detect_kind(path) {
        Ok(kind) if kind != want => {
            Err(format!("is {} {} spec, not {} {} spec", article(kind), kind.name(), article(want), want.name()))
        }
        // What the spec itself gets wrong is the loader's to say, with its line and column.
        _ => Ok(()),
    }
}

fn article(kind: SpecKind) -> &'static str {
    match kind {
        SpecKind::Experiment => "an",
        SpecKind::Task | SpecKind::Rig => "a",
    }
}

/// What to do about a file that should be SQLite and is not.
const NOT_SQLITE: &str =
    "if it was a store or a dataset, it is damaged or is not a store; keep a copy and point at a good one";

/// The first 16 bytes of every SQLite database file.
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

fn sqlite_kind(path: &Path, head: &[u8], want: Holds) -> Result<(), String> {
    if !head.starts_with(SQLITE_MAGIC) {
        return Err(format!("is not an SQLite file, so not {}: {NOT_SQLITE}", want.describe()));
    }
    // Refused on what the file is found to hold; a file that cannot be read now (a writer at
    // work) is left to the command's own open, which says why.
    let Ok(rt) = super::runtime_or_fail() else { return Ok(()) };
    let Ok(found) = rt.block_on(aquabot_store::inspect_untouched(path)) else { return Ok(()) };
    match found.mismatch(want) {
        Some(why) => Err(why.to_string()),
        None => Ok(()),
    }
}

/// A safetensors file whole: an 8-byte little-endian header length, that much JSON naming each
/// tensor's byte range, and the tensors' bytes, ending where the last range ends. A header with
/// flipped bits or a file cut short is found here, before anything runs.
fn safetensors(path: &Path, head: &[u8]) -> Result<(), String> {
    let damaged = |why: &str| {
        format!(
            "is damaged or is not a safetensors checkpoint ({why}); train it again with `aquabot train`, or give \
             another"
        )
    };
    let n = match head.get(..8) {
        Some(b) => u64::from_le_bytes(b.try_into().unwrap_or([0; 8])),
        None => return Err(damaged("shorter than its 8-byte header length")),
    };
    let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    if n < 2 || n.saturating_add(8) > len {
        return Err(damaged(&format!("its header claims {n} bytes of a {len}-byte file")));
    }
    let mut header = vec![0u8; n as usize];
    let mut f = std::fs::File::open(path).map_err(|e| format!("cannot read it: {e}"))?;
    f.read_exact(&mut [0u8; 8]).and_then(|_| f.read_exact(&mut header)).map_err(|e| format!("cannot read it: {e}"))?;
    let Ok(serde_json::Value::Object(tensors)) = serde_json::from_slice::<serde_json::Value>(&header) else {
        return Err(damaged("its header is not the JSON of a tensor table"));
    };
    let end = tensors
        .iter()
        .filter(|(name, _)| name.as_str() != "__metadata__")
        .filter_map(|(_, t)| t.get("data_offsets")?.get(1)?.as_u64())
        .max()
        .unwrap_or(0);
    if 8 + n + end != len {
        return Err(damaged(&format!("its tensors end at byte {}, the file at {len}", 8 + n + end)));
    }
    Ok(())
}
