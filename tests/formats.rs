//! The field's formats, checked by the other side's tools: a dataset exported as LeRobot v3.0
//! loads in Python's `lerobot` with our frames and actions, imports back exactly and trains the
//! same; datasets recorded or edited with LeRobot's own tools import; bad folders are refused.
// Scenario tests read as one story each, however long.
#![allow(clippy::too_many_lines)]

mod common;

use std::path::Path;
use std::process::Output;

use aquabot_store::demos::{DemoFrame, DemoStep, DemoStore};
use common::*;

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs a Python peer of `tests/peers/` in the venv; its last stdout line is one JSON object.
fn python_peer<S: AsRef<std::ffi::OsStr>>(script: &str, args: &[S]) -> serde_json::Value {
    let out = std::process::Command::new(venv_python())
        .arg(repo().join("tests/peers").join(script))
        .args(args)
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .unwrap();
    let text = ok(&out);
    serde_json::from_str(text.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("{e}: {text}"))
}

fn peer(args: &[&str]) -> serde_json::Value {
    python_peer("lerobot_peer.py", args)
}

/// Every episode of a dataset: its header (id aside), steps and frames per camera.
type Whole = Vec<(String, u64, String, bool, Option<f64>, f64, f64, Vec<DemoStep>, Vec<DemoFrame>, Vec<DemoFrame>)>;

fn whole(db: &Path) -> Whole {
    rt().block_on(async {
        let s = DemoStore::open(db, false).await.unwrap();
        let mut out = Vec::new();
        for h in s.episodes().await.unwrap() {
            out.push((
                h.task_name.clone(),
                h.seed,
                h.source.clone(),
                h.success,
                h.completion_time_s,
                h.frame_hz,
                h.action_hz,
                s.steps(h.episode_id).await.unwrap(),
                s.frames(h.episode_id, "top").await.unwrap(),
                s.frames(h.episode_id, "front").await.unwrap(),
            ));
        }
        s.close().await;
        out
    })
}

/// `aquabot train`'s first epoch line, one step of one epoch in fp32: the loss of the first batch.
fn first_batch_loss(task: &Path, db: &Path, out: &Path) -> String {
    let text = ok(&aquabot()
        .args(["train", "--task"])
        .arg(task)
        .arg("--dataset")
        .arg(db)
        .arg("--out")
        .arg(out)
        .args(["--epochs", "1", "--max-steps-per-epoch", "1", "--precision", "fp32", "--seed", "3"])
        .output()
        .unwrap());
    text.lines()
        .find(|l| l.trim_start().starts_with("epoch"))
        .unwrap_or_else(|| panic!("no epoch line: {text}"))
        .to_string()
}

#[test]
fn an_export_loads_in_lerobot_with_our_frames_and_actions_imports_back_exactly_and_trains_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.db");
    let task = repo().join("tasks/grasping.yaml");
    ok(&aquabot()
        .args(["demos", "collect", "--task"])
        .arg(&task)
        .args(["--episodes", "3", "--seed", "21", "--out"])
        .arg(&db)
        .output()
        .unwrap());
    let ours = whole(&db);
    let steps: usize = ours.iter().map(|e| e.7.len()).sum();

    let lr = dir.path().join("lerobot");
    let text = ok(&aquabot()
        .args(["demos", "export", "--dataset"])
        .arg(&db)
        .args(["--format", "lerobot", "--out"])
        .arg(&lr)
        .output()
        .unwrap());
    assert!(text.contains(&format!("3 episodes, {steps} rows at 30 fps")), "{text}");
    for f in [
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ] {
        assert!(lr.join(f).is_file(), "{f} written");
    }
    assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains("partial")));

    // Row k of episode 1 (LeRobot's episode_index 1): what our store says it is.
    let (k, e) = (40usize, &ours[1]);
    let row = ours[0].7.len() + k;
    let step = &e.7[k];
    let shown =
        |frames: &[DemoFrame]| frames.iter().rev().find(|f| f.t_s <= step.t_s + 1e-9).unwrap_or(&frames[0]).clone();
    let (top, front) = (shown(&e.8), shown(&e.9));
    std::fs::write(dir.path().join("top.jpg"), &top.jpeg).unwrap();
    std::fs::write(dir.path().join("front.jpg"), &front.jpeg).unwrap();
    let row_s = row.to_string();
    let top_s = format!("observation.images.top={}", dir.path().join("top.jpg").display());
    let front_s = format!("observation.images.front={}", dir.path().join("front.jpg").display());
    let got = peer(&["load", lr.to_str().unwrap(), &row_s, &top_s, &front_s]);
    assert_eq!(got["num_frames"], steps);
    assert_eq!(got["num_episodes"], 3);
    assert_eq!(got["fps"], 30);
    assert_eq!(got["features"]["observation.state"], serde_json::json!([9]));
    assert_eq!(got["features"]["action"], serde_json::json!([8]));
    assert_eq!(got["features"]["observation.images.top"], serde_json::json!([96, 96, 3]));
    let mut cameras: Vec<&str> = got["camera_keys"].as_array().unwrap().iter().filter_map(|c| c.as_str()).collect();
    cameras.sort_unstable();
    assert_eq!(cameras, ["observation.images.front", "observation.images.top"]);
    // LeRobot's policies see exactly these; our extras ride beside them.
    assert_eq!(
        got["policy_features"],
        serde_json::json!(["action", "observation.images.front", "observation.images.top", "observation.state"])
    );
    for key in ["action", "observation.state", "observation.images.top", "timestamp"] {
        assert!(got["stats"].as_array().unwrap().iter().any(|s| s == key), "stats.json has {key}: {got}");
    }
    assert_eq!(got["task"], "grasping");
    assert_eq!(got["episode_index"], 1);
    let want_action = step.label.unwrap_or(step.action);
    for (a, b) in got["action"].as_array().unwrap().iter().zip(want_action) {
        assert_eq!(a.as_f64().unwrap() as f32, b as f32, "row {row}'s action: {got}");
    }
    let want_state =
        [step.gripper_opening, step.gripper_rate, step.rpy_rad[0], step.rpy_rad[1], step.rpy_rad[2], step.depth_m];
    for (a, b) in got["state"].as_array().unwrap().iter().zip(want_state) {
        assert_eq!(a.as_f64().unwrap() as f32, b as f32, "row {row}'s state: {got}");
    }
    assert_eq!(
        got["image_max_abs_diff"],
        serde_json::json!([["observation.images.top", 0.0], ["observation.images.front", 0.0]]),
        "row {row} holds the frames it showed: {got}"
    );

    // Back: every header, step (to the bit) and frame (to the byte).
    let back = dir.path().join("back.db");
    let text = ok(&aquabot()
        .args(["demos", "import", "--format", "lerobot"])
        .arg(&lr)
        .arg("--out")
        .arg(&back)
        .output()
        .unwrap());
    assert!(text.contains("restored exactly"), "{text}");
    assert_eq!(whole(&back), ours);

    // The same first batch, the same loss.
    let a = first_batch_loss(&task, &db, &dir.path().join("a.safetensors"));
    let b = first_batch_loss(&task, &back, &dir.path().join("b.safetensors"));
    assert_eq!(a, b);

    // An export never overwrites, an import never appends: both refuse, and write nothing.
    let before = snapshot(dir.path());
    let out = aquabot().args(["demos", "export", "--dataset"]).arg(&db).arg("--out").arg(&lr).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let out = aquabot().args(["demos", "import"]).arg(&lr).arg("--out").arg(&back).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("already exists"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(snapshot(dir.path()), before);

    // Edited with LeRobot's tools: episode 1 deleted. The others come back, seeds and frames
    // kept (their source is gone with LeRobot's rebuilt episode table).
    let edited = dir.path().join("edited");
    let got = peer(&["delete", lr.to_str().unwrap(), edited.to_str().unwrap(), "1"]);
    assert_eq!(got["episodes"], 2);
    let from_edit = dir.path().join("edited.db");
    let text = ok(&aquabot().args(["demos", "import"]).arg(&edited).arg("--out").arg(&from_edit).output().unwrap());
    assert!(!text.contains("restored exactly"), "{text}");
    let kept = whole(&from_edit);
    assert_eq!(kept.len(), 2);
    for (k, o) in kept.iter().zip([&ours[0], &ours[2]]) {
        assert_eq!((k.1, k.3, k.4, k.5), (o.1, o.3, o.4, o.5), "seed, success, time and frame rate kept");
        assert_eq!(k.2, "lerobot");
        assert_eq!((&k.7, &k.8, &k.9), (&o.7, &o.8, &o.9), "steps and frames kept");
    }
}

#[test]
fn a_dataset_recorded_with_lerobots_writer_imports_every_row_a_frame_and_state_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recorded");
    peer(&["record", rec.to_str().unwrap()]);
    let db = dir.path().join("rec.db");
    let text = ok(&aquabot().args(["demos", "import"]).arg(&rec).arg("--out").arg(&db).output().unwrap());
    assert!(text.contains("2 episodes, 10 steps, 10 frames"), "{text}");
    let eps = whole(&db);
    assert_eq!(eps.iter().map(|e| e.7.len()).collect::<Vec<_>>(), [6, 4]);
    let (task, _, source, success, _, frame_hz, action_hz, steps, top, front) = &eps[1];
    assert_eq!(
        (task.as_str(), source.as_str(), *success, *frame_hz, *action_hz),
        ("grasp the rock", "lerobot", true, 10.0, 10.0)
    );
    // The recorder's state order was x, y, z, gripper opening, rate, roll, pitch, yaw, depth:
    // row i of episode 1 holds 10 + 0.5 i + its position in that order.
    let s = &steps[2];
    assert_eq!(s.position_m, [11.0, 12.0, 13.0]);
    assert_eq!((s.gripper_opening, s.gripper_rate, s.depth_m), (14.0, 15.0, 19.0));
    assert_eq!(s.action, [1.25f32 as f64; 8]);
    assert!((s.t_s - 0.2).abs() < 1e-6);
    assert!(front.is_empty());
    assert_eq!(top.len(), 4);
    assert_eq!((top[0].width, top[0].height), (32, 24));
    assert!(top[0].jpeg.starts_with(b"\x89PNG"), "LeRobot's PNG bytes kept as they are");
}

#[test]
fn a_dataset_recorded_with_video_features_imports_each_rows_frame_as_lerobot_decodes_it() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recorded");
    let got = peer(&["record-videos", rec.to_str().unwrap()]);
    assert_eq!(got["frames"], 21, "{got}");
    let db = dir.path().join("rec.db");
    // The light binary hands a folder with video features to aquabot-vision (OpenCV's FFmpeg).
    let text = ok(&aquabot().args(["demos", "import"]).arg(&rec).arg("--out").arg(&db).output().unwrap());
    assert!(text.contains("3 episodes, 21 steps, 42 frames (42 decoded from video features"), "{text}");
    let eps = whole(&db);
    assert_eq!(
        eps.iter().map(|e| (e.7.len(), e.8.len(), e.9.len())).collect::<Vec<_>>(),
        [(7, 7, 7), (5, 5, 5), (9, 9, 9)]
    );
    let (_, _, _, _, _, _, _, steps, top, front) = &eps[2];
    assert_eq!(steps[3].action, [2.375f32 as f64; 8]);
    assert_eq!((top[0].width, top[0].height, front[0].width, front[0].height), (96, 64, 128, 72));
    assert!(top.iter().chain(front).all(|f| f.jpeg.starts_with(&[0xff, 0xd8])), "kept as JPEG");
    // Rows of the second and third episodes (their videos start later in the files): each
    // frame is the one LeRobot's own loader returns for that row. Neighbouring rows differ by
    // at least 0.12 in every pixel, so a frame off by one cannot pass.
    for (ep, i, row) in [(1usize, 0usize, 7usize), (1, 4, 11), (2, 3, 15), (2, 8, 20)] {
        let (top_file, front_file) =
            (dir.path().join(format!("top{row}.jpg")), dir.path().join(format!("front{row}.jpg")));
        std::fs::write(&top_file, &eps[ep].8[i].jpeg).unwrap();
        std::fs::write(&front_file, &eps[ep].9[i].jpeg).unwrap();
        let got = peer(&[
            "load",
            rec.to_str().unwrap(),
            &row.to_string(),
            &format!("observation.images.top={}", top_file.display()),
            &format!("observation.images.front={}", front_file.display()),
        ]);
        assert_eq!(got["episode_index"], ep, "{got}");
        for (key, diff) in
            got["image_mean_abs_diff"].as_array().unwrap().iter().map(|d| (d[0].clone(), d[1].as_f64().unwrap()))
        {
            assert!(diff < 0.02, "row {row}, {key}: mean difference {diff} from LeRobot's frame: {got}");
        }
    }
}

#[test]
fn folders_that_are_not_lerobot_v3_are_refused_naming_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recorded");
    peer(&["record", rec.to_str().unwrap()]);
    let info_path = rec.join("meta/info.json");
    let info = std::fs::read_to_string(&info_path).unwrap();
    let refused = |why: &str| {
        let db = dir.path().join("x.db");
        let out = aquabot().args(["demos", "import"]).arg(&rec).arg("--out").arg(&db).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{why}: {err}");
        assert!(!db.exists(), "{why}: nothing written");
        assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains("partial")));
        err
    };
    std::fs::write(&info_path, info.replacen("\"fps\": 10,", "\"fps\": 10", 1)).unwrap();
    let err = refused("broken JSON");
    assert!(err.contains("meta/info.json: line") && err.contains("column"), "{err}");
    std::fs::write(&info_path, info.replacen("\"v3.0\"", "\"v2.1\"", 1)).unwrap();
    let err = refused("an older layout");
    assert!(err.contains("codebase_version is `v2.1`") && err.contains("v3.0"), "{err}");
    std::fs::write(&info_path, info.replacen("\"dtype\": \"image\"", "\"dtype\": \"video\"", 1)).unwrap();
    let err = refused("videos without a path to them");
    assert!(err.contains("field `video_path`"), "{err}");
    std::fs::write(&info_path, info.replacen("\"x_m\"", "\"north_m\"", 1)).unwrap();
    let err = refused("another robot's state");
    assert!(err.contains("features.observation.state.names") && err.contains("x_m"), "{err}");
    // Rows that disagree with the episode table.
    std::fs::write(&info_path, &info).unwrap();
    std::fs::remove_file(rec.join("meta/episodes/chunk-000/file-000.parquet")).unwrap();
    let err = refused("no episode table");
    assert!(err.contains("meta/episodes"), "{err}");
}

/// A plain HTTP/1.0 GET on loopback: the status line's code and the body.
fn http_get(port: u16, path: &str) -> std::io::Result<(u16, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port))?;
    s.set_read_timeout(Some(std::time::Duration::from_secs(30)))?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")?;
    let mut text = String::new();
    s.read_to_string(&mut text)?;
    let code = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    Ok((code, body))
}

#[test]
fn optuna_dashboard_serves_a_campaigns_store_with_our_trials() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.db");
    ok(&aquabot()
        .args(["run", "experiments/grasping_self_learning_expert.yaml", "--episodes", "6", "--db"])
        .arg(&db)
        .current_dir(repo())
        .output()
        .unwrap());
    // What our store says: every trial's number, state, params and value.
    let csv = ok(&aquabot()
        .args(["sql", "--db"])
        .arg(&db)
        .args([
            "--csv",
            "SELECT t.number, t.state, (SELECT COUNT(*) FROM trial_params p WHERE p.trial_id = t.trial_id), \
             (SELECT param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'surge'), \
             (SELECT value FROM trial_values v WHERE v.trial_id = t.trial_id) FROM trials t ORDER BY t.number",
        ])
        .output()
        .unwrap());
    let ours: Vec<Vec<String>> = csv.lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect();
    assert!(ours.len() > 6, "the campaign and its confirmation trials: {csv}");

    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let exe = repo().join(".venv/bin/optuna-dashboard");
    assert!(exe.is_file(), "{} is missing: run the README's test command, which installs it", exe.display());
    let _server = KillOnDrop(
        std::process::Command::new(&exe)
            .arg(format!("sqlite:///{}", db.display()))
            .args(["--host", "127.0.0.1", "--port", &port.to_string()])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    // Wait for it to serve (a busy host may take a while to start Python), not a fixed time.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let studies = loop {
        match http_get(port, "/api/studies") {
            Ok((200, body)) => break body,
            _ if std::time::Instant::now() < deadline => std::thread::sleep(std::time::Duration::from_millis(100)),
            other => panic!("optuna-dashboard did not answer on port {port}: {other:?}"),
        }
    };
    let studies: serde_json::Value = serde_json::from_str(&studies).unwrap();
    let summary = &studies["study_summaries"][0];
    assert_eq!(summary["study_name"], "grasping_self_learning_expert", "{studies}");
    assert_eq!(summary["directions"], serde_json::json!(["minimize"]));
    let (code, body) = http_get(port, &format!("/api/studies/{}?after=0", summary["study_id"])).unwrap();
    assert_eq!(code, 200, "{body}");
    let study: serde_json::Value = serde_json::from_str(&body).unwrap();
    let trials = study["trials"].as_array().unwrap();
    assert_eq!(trials.len(), ours.len(), "every trial listed");
    for (t, o) in trials.iter().zip(&ours) {
        assert_eq!(t["number"].to_string(), o[0]);
        assert_eq!(t["state"].as_str().unwrap().to_uppercase(), o[1]);
        let params = t["params"].as_array().unwrap();
        assert_eq!(params.len().to_string(), o[2], "trial {}'s params", o[0]);
        let surge = params.iter().find(|p| p["name"] == "surge").map(|p| p["param_internal_value"].as_f64().unwrap());
        assert_eq!(surge, o[3].parse::<f64>().ok(), "trial {}'s surge", o[0]);
        let value = t["values"].as_array().and_then(|v| v.first()).and_then(serde_json::Value::as_f64);
        assert_eq!(value, o[4].parse::<f64>().ok(), "trial {}'s value", o[0]);
    }

    // Its page, as a person sees it: headless Chromium renders the study's history.
    let shots = repo().join("target/test-artifacts");
    std::fs::create_dir_all(&shots).unwrap();
    let shot = shots.join("optuna-dashboard.png");
    let _ = std::fs::remove_file(&shot);
    let out = std::process::Command::new("chromium")
        .args(["--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=1400,1000"])
        .arg("--virtual-time-budget=15000")
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("http://127.0.0.1:{port}/dashboard/studies/{}", summary["study_id"]))
        .output()
        .expect("chromium (Debian's package, installed by the README's commands)");
    assert!(out.status.success() && shot.is_file(), "{}", String::from_utf8_lossy(&out.stderr));
    // A rendered page has colour (the app bar, the plotted trials); a blank or error page has none.
    let img = opencv::imgcodecs::imread(shot.to_str().unwrap(), opencv::imgcodecs::IMREAD_COLOR).unwrap();
    let mut hsv = opencv::core::Mat::default();
    opencv::imgproc::cvt_color_def(&img, &mut hsv, opencv::imgproc::COLOR_BGR2HSV).unwrap();
    let mut saturated = opencv::core::Mat::default();
    opencv::core::in_range(
        &hsv,
        &opencv::core::Scalar::new(0.0, 100.0, 80.0, 0.0),
        &opencv::core::Scalar::new(180.0, 255.0, 255.0, 0.0),
        &mut saturated,
    )
    .unwrap();
    let coloured = opencv::core::count_non_zero(&saturated).unwrap();
    assert!(coloured > 20_000, "the page rendered ({coloured} coloured pixels in {})", shot.display());
}

fn rerun_peer(args: &[&std::ffi::OsStr]) -> serde_json::Value {
    python_peer("rerun_peer.py", args)
}

fn rows(summary: &serde_json::Value, entity: &str) -> u64 {
    summary["entities"][entity]["rows"].as_u64().unwrap_or(0)
}

#[test]
fn episodes_trials_and_demonstrations_record_for_rerun_and_rerun_sdk_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    // An episode as it runs.
    let rrd = dir.path().join("episode.rrd");
    let text = ok(&aquabot()
        .args(["episode", "tasks/grasping.yaml", "--seed", "3", "--json", "--rerun"])
        .arg(&rrd)
        .current_dir(repo())
        .output()
        .unwrap());
    let result: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(result["success"], true, "{text}");
    let s = rerun_peer(&["summary".as_ref(), rrd.as_os_str()]);
    for cam in ["/robot/camera/top", "/robot/camera/front"] {
        // 10 Hz frames over an episode of several seconds, each logged once.
        let n = rows(&s, cam);
        let t = result["completion_time_s"].as_f64().unwrap();
        assert!(n as f64 >= 8.0 * t && n as f64 <= 10.0 * t + 3.0, "{cam}: {n} frames in {t} s: {s}");
    }
    let steps = rows(&s, "/robot/action/surge");
    assert!(steps > 50, "{s}");
    for e in
        ["/robot/action/gripper_close", "/robot/gripper_opening", "/robot/depth_m", "/robot/stage", "/pool/truth/robot"]
    {
        assert_eq!(rows(&s, e), steps, "{e} logged with every step: {s}");
    }
    assert!(rows(&s, "/pool/robot") >= steps, "the pose with every step: {s}");
    assert!(rows(&s, "/robot/speed_gain/surge") >= 1, "{s}");
    let objects: Vec<&String> =
        s["entities"].as_object().unwrap().keys().filter(|k| k.starts_with("/pool/truth/objects/")).collect();
    assert!(!objects.is_empty(), "the scene's objects: {s}");
    assert_eq!(rows(&s, "/events") as usize, result["events"].as_array().unwrap().len(), "every event: {s}");
    let sim = &s["entities"]["/robot/action/surge"]["sim"];
    assert!(
        sim[0].as_f64().unwrap() < 0.1
            && sim[1].as_f64().unwrap() <= result["completion_time_s"].as_f64().unwrap() + 0.1,
        "{s}"
    );
    // Its frames, as the README shows them.
    let shots = repo().join("target/test-artifacts");
    std::fs::create_dir_all(&shots).unwrap();
    let sheet = shots.join("rerun-episode-frames.png");
    let f = rerun_peer(&["frames".as_ref(), rrd.as_os_str(), sheet.as_os_str()]);
    assert_eq!(f["/robot/camera/top"]["frames"], rows(&s, "/robot/camera/top"));
    assert!(sheet.is_file());

    // A stored demonstration: every frame and step it holds.
    let db = dir.path().join("d.db");
    ok(&aquabot()
        .args(["demos", "collect", "--task", "tasks/grasping.yaml", "--episodes", "1", "--seed", "4", "--out"])
        .arg(&db)
        .current_dir(repo())
        .output()
        .unwrap());
    let ep = whole(&db).remove(0);
    let demo = dir.path().join("demo.rrd");
    ok(&aquabot()
        .args(["demos", "show", "--dataset"])
        .arg(&db)
        .args(["--episode", "1", "--rerun"])
        .arg(&demo)
        .output()
        .unwrap());
    let s = rerun_peer(&["summary".as_ref(), demo.as_os_str()]);
    assert_eq!(rows(&s, "/robot/camera/top") as usize, ep.8.len(), "{s}");
    assert_eq!(rows(&s, "/robot/camera/front") as usize, ep.9.len(), "{s}");
    assert_eq!(rows(&s, "/robot/action/surge") as usize, ep.7.len(), "{s}");
    assert_eq!(rows(&s, "/pool/robot") as usize, ep.7.len() + 1, "a pose per step, and the hull's box: {s}");

    // A campaign: one recording per trial.
    let trials = dir.path().join("trials");
    ok(&aquabot()
        .args(["run", "experiments/grasping_self_learning_expert.yaml", "--episodes", "2", "--confirm", "0", "--db"])
        .arg(dir.path().join("s.db"))
        .arg("--rerun-dir")
        .arg(&trials)
        .current_dir(repo())
        .output()
        .unwrap());
    for n in 0..2 {
        let f = trials.join(format!("grasping_self_learning_expert/trial-000{n}.rrd"));
        let s = rerun_peer(&["summary".as_ref(), f.as_os_str()]);
        assert!(rows(&s, "/robot/camera/top") > 10 && rows(&s, "/events") > 3, "trial {n}: {s}");
    }
    assert_eq!(std::fs::read_dir(trials.join("grasping_self_learning_expert")).unwrap().count(), 2);
}
