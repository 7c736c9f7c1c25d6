//! `aquabot demos collect | list | show | replay`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

use aquabot_engine::workflows::demos::Demonstrator;
use aquabot_spec::task::ObjectKind;
use aquabot_store::demos::DemoStore;

fn default_dataset(task: &Path) -> PathBuf {
    let name = task.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "demos".into());
    PathBuf::from("runs/demos").join(format!("{name}.db"))
}

/// DAgger's arguments: the driving checkpoint, an optional stage timeout, an optional range
/// of speed gains to drive at and whether to draw objects toward failures (see
/// [`Demonstrator::Dagger`]).
pub type DaggerArgs<'a> = (&'a Path, Option<f64>, Option<(f64, f64)>, bool);

/// Collects demonstrations, or DAgger episodes with `dagger`.
pub fn collect(
    task: &Path,
    episodes: Option<u32>,
    seed: u64,
    out: Option<PathBuf>,
    dagger: Option<DaggerArgs<'_>>,
    kinds: &[String],
    rig: Option<&Path>,
) -> CliResult {
    let loaded = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    // --kind: each must name a kind of the task's objects.
    let present: Vec<ObjectKind> = loaded.spec.scene.objects.iter().map(|o| o.kind).collect();
    let mut only = Vec::new();
    for k in kinds {
        match present.iter().find(|p| p.name() == k.as_str()) {
            Some(p) => only.push(*p),
            None => {
                let mut names: Vec<&str> = present.iter().map(|p| p.name()).collect();
                names.sort_unstable();
                names.dedup();
                return Err(CliError::bad(format!(
                    "--kind {k}: task `{}` ({}) has no object of that kind (its kinds: {})",
                    loaded.spec.name,
                    task.display(),
                    names.join(", ")
                )));
            }
        }
    }
    if let Some((_, _, _, true)) = dagger {
        // Judged on the scene the collection draws from: the objects --kind leaves.
        let mut scene = loaded.spec.clone();
        aquabot_engine::workflows::demos::restrict_kinds(&mut scene, &only).map_err(CliError::bad)?;
        aquabot_engine::workflows::focus::FailureFocus::new(&scene).map_err(|e| {
            let by_kind = if only.is_empty() { String::new() } else { format!(" (with --kind {})", kinds.join(",")) };
            CliError::bad(format!("{}{by_kind}: {e}", task.display()))
        })?;
    }
    let demonstrator = loaded.spec.demonstrator();
    if demonstrator.kind() != "scripted_expert" {
        return Err(CliError::bad(format!(
            "{}: demos are collected from a scripted_expert policy, this task's is `{}` \
             (name one in `training.demonstrator`)",
            task.display(),
            demonstrator.kind()
        )));
    }
    let out = out.unwrap_or_else(|| default_dataset(task));
    let episodes = episodes.unwrap_or(loaded.spec.training.demos);
    let robots = super::rig_robots(rig, &loaded, aquabot_spec::OnRig::Demonstrations)?;
    let rt = crate::cli::runtime_or_fail()?;
    let result = rt.block_on(async {
        let store = DemoStore::open(&out, true).await.map_err(CliError::from_store)?;
        let mut robot = robots.build().map_err(CliError::failed)?;
        let bar = indicatif::ProgressBar::new(episodes as u64);
        let who = match dagger {
            Some((checkpoint, stage_timeout_s, speed_gains, focus_failures)) => {
                Demonstrator::Dagger { checkpoint, stage_timeout_s, speed_gains, focus_failures }
            }
            None => Demonstrator::Expert,
        };
        let r = aquabot_engine::workflows::demos::collect(
            &loaded,
            robot.as_mut(),
            &store,
            episodes,
            seed,
            who,
            &only,
            |_, _| bar.inc(1),
        )
        .await;
        bar.finish_and_clear();
        store.close().await;
        r.map_err(|e| CliError::failed(format!("{}: {e}", out.display())))
    });
    match result {
        Ok(r) => {
            let saved = if dagger.is_some() {
                format!("{} DAgger episodes ({} of them failed)", r.saved, r.failed)
            } else {
                format!("{} successful demonstrations ({} failed and were not saved)", r.saved, r.failed)
            };
            println!(
                "{}: saved {saved}, {} were already stored, {} frames, {} steps",
                out.display(),
                r.already_stored,
                r.frames,
                r.steps
            );
            if !r.focus.is_empty() {
                let mut by = r.focus.clone();
                by.sort_by(|a, b| (b.1 * a.2.max(1)).cmp(&(a.1 * b.2.max(1))).then(b.2.cmp(&a.2)));
                let line: Vec<String> = by.iter().map(|(n, f, all)| format!("{n} {f}/{all}")).collect();
                println!("failed per object (drawn toward failures): {}", line.join(", "));
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(e),
    }
}

pub fn list(dataset: &Path) -> CliResult {
    let rt = crate::cli::runtime_or_fail()?;
    rt.block_on(async {
        let store = open_dataset(dataset).await?;
        let eps = match store.episodes().await {
            Ok(e) => e,
            Err(e) => {
                return Err(CliError::failed(e));
            }
        };
        let mut t = comfy_table::Table::new();
        t.set_header(["episode", "task", "source", "seed", "time (s)", "frames", "steps"]);
        for e in &eps {
            t.add_row([
                e.episode_id.to_string(),
                e.task_name.clone(),
                e.source.clone(),
                e.seed.to_string(),
                e.completion_time_s.map_or("-".into(), |v| format!("{v:.2}")),
                e.frames.to_string(),
                e.steps.to_string(),
            ]);
        }
        println!("{t}");
        println!("({} episodes)", eps.len());
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

/// Prints an episode's steps summary and writes its first and last frames per camera as PNG.
pub fn show(dataset: &Path, episode: i64, out: Option<PathBuf>, rerun: Option<PathBuf>) -> CliResult {
    let rt = crate::cli::runtime_or_fail()?;
    rt.block_on(async {
        let store = open_dataset(dataset).await?;
        let steps = store.steps(episode).await.map_err(CliError::failed)?;
        if steps.is_empty() {
            return Err(CliError::bad(format!("{} has no episode {episode}", dataset.display())));
        }
        let last = steps.last().map_or(0.0, |s| s.t_s);
        println!("episode {episode}: {} steps over {last:.2} s", steps.len());
        for s in steps.iter().step_by((steps.len() / 10).max(1)) {
            let a: Vec<String> = s.action.iter().map(|x| format!("{x:+.2}")).collect();
            println!(
                "  t {:>6.2} s  stage {}  gripper {:.2}  action [{}]",
                s.t_s,
                s.stage,
                s.gripper_opening,
                a.join(" ")
            );
        }
        if let Some(dir) = out {
            std::fs::create_dir_all(&dir)
                .map_err(|e| CliError::failed(format!("cannot create {}: {e}", dir.display())))?;
            for cam in aquabot_engine::workflows::demos::DEMO_CAMERAS {
                let Ok(frames) = store.frames(episode, cam.name()).await else { continue };
                for (tag, f) in [("first", frames.first()), ("last", frames.last())] {
                    let Some(f) = f else { continue };
                    let Ok((w, h, rgb)) = aquabot_perception::decode_image(&f.jpeg) else { continue };
                    let frame = aquabot_robot::Frame {
                        camera: cam,
                        width: w,
                        height: h,
                        rgb,
                        captured_s: f.captured_s,
                        available_s: f.t_s,
                    };
                    let path = dir.join(format!("episode{episode}_{}_{tag}.png", cam.name()));
                    if aquabot_perception::write_png(&path, &frame).is_ok() {
                        println!("wrote {}", path.display());
                    }
                }
            }
        }
        if let Some(path) = rerun {
            let headers = store.episodes().await.map_err(CliError::failed)?;
            let header = headers
                .iter()
                .find(|h| h.episode_id == episode)
                .ok_or_else(|| CliError::bad(format!("{} has no episode {episode}", dataset.display())))?;
            let mut frames = Vec::new();
            for cam in aquabot_engine::workflows::demos::DEMO_CAMERAS {
                frames
                    .push((cam.name().to_string(), store.frames(episode, cam.name()).await.map_err(CliError::failed)?));
            }
            aquabot_recording::log_demo(&path, header, &steps, &frames).map_err(CliError::failed)?;
            println!("wrote {} (open it with `rerun {}`)", path.display(), path.display());
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn replay(dataset: &Path, episode: i64, task: &Path) -> CliResult {
    let loaded = match aquabot_spec::load_task(task) {
        Ok(t) => t,
        Err(e) => {
            return Err(CliError::BadInput(e.to_string()));
        }
    };
    let robots = super::default_robots(&aquabot_robot::RobotRequest::default())?;
    let rt = crate::cli::runtime_or_fail()?;
    rt.block_on(async {
        let store = open_dataset(dataset).await?;
        let eps = store.episodes().await.map_err(CliError::failed)?;
        let steps = store.steps(episode).await.map_err(CliError::failed)?;
        store.close().await;
        let Some(ep) = eps.iter().find(|e| e.episode_id == episode) else {
            return Err(CliError::bad(format!("{} has no episode {episode}", dataset.display())));
        };
        if ep.task_sha256 != loaded.sha256 {
            eprintln!("warning: {} differs from the task text the demo was recorded with", task.display());
        }
        match aquabot_engine::workflows::demos::replay(&loaded, robots.as_ref(), ep.seed, &ep.source, &steps).await {
            Ok((dev, success, _)) => {
                println!(
                    "replayed episode {episode}: success {success}, largest pose deviation {dev:.4} m over {} steps",
                    steps.len()
                );
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => Err(CliError::failed(e)),
        }
    })
}

/// Opens an existing dataset read-only; a missing or unreadable file is bad input (exit 2).
async fn open_dataset(dataset: &Path) -> Result<DemoStore, CliError> {
    DemoStore::open(dataset, false).await.map_err(CliError::bad)
}
