//! LeRobot's dataset layout, v3.0 (what `LeRobotDataset(repo_id, root=DIR)` of lerobot 0.4
//! loads):
//!
//! ```text
//! DIR/meta/info.json                           fps, features, totals, path templates
//! DIR/meta/stats.json                          per feature min/max/mean/std/count/q01..q99
//! DIR/meta/tasks.parquet                       task_index, indexed by the task's text
//! DIR/meta/episodes/chunk-000/file-000.parquet one row per episode: its rows' range, its file
//! DIR/data/chunk-000/file-000.parquet          one row per step, episodes one after another
//! ```
//!
//! A row is one **step** (our `action_hz`): `observation.state` (the proprioception a dataset
//! holds, [`STATE_NAMES`]), `action` (the label where DAgger recorded one, else the action sent)
//! and each camera as an **image** feature `observation.images.<camera>` holding the JPEG we
//! recorded, the newest frame at or before the step (frames come at `frame_hz`, slower). Images,
//! not videos: our frames are already JPEG, so storing their bytes keeps a round trip exact,
//! where a video (LeRobot's default, AV1) would re-encode them with loss. Parquet's dictionary
//! keeps a frame held over several rows once per episode.
//!
//! What LeRobot has no field for rides beside it as `aquabot.*` features (full-precision
//! action, label and proprioception, step times, stages, which frame a row holds and when it was
//! exposed) and `aquabot/*` episode columns (seed, source, success, completion time), so an
//! export imports back losslessly. LeRobot's policies read only `observation.*` and `action`.
//! A dataset without them (recorded with LeRobot's tools) imports with every row a frame.
//!
//! Import also reads **video** features (LeRobot's recorder's default: AV1 or H.264 in MP4,
//! episodes one after another in a file, each at meta/episodes' `from_timestamp`): a row's frame
//! is the video's frame at the episode's offset plus the row's `timestamp`, as LeRobot's loader
//! finds it. This crate has no video decoder of its own (the light binary links no codec); the
//! caller hands one in as a [`VideoDecoder`] (OpenCV's FFmpeg, in `aquabot-vision`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, ListArray, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use serde_json::{json, Value};

use aquabot_store::demos::{DemoEpisode, DemoFrame, DemoStep, DemoStore, NewDemo};

use crate::parquet_io::{self as pio, Column, Writer};
use crate::stats::{ImageStats, Numeric};
use crate::DatasetError;

pub const CODEBASE_VERSION: &str = "v3.0";

/// `observation.state`'s names: what a step records of the robot.
pub const STATE_NAMES: [&str; 9] =
    ["gripper_opening", "gripper_rate", "roll_rad", "pitch_rad", "yaw_rad", "depth_m", "x_m", "y_m", "z_m"];

/// `action`'s names: the paper's 8-D action.
pub const ACTION_NAMES: [&str; 8] = ["surge", "sway", "heave", "roll", "pitch", "yaw", "gripper_open", "gripper_close"];

/// The cameras a dataset here may hold, in the order they are written.
const CAMERAS: [&str; 2] = ["top", "front"];

/// LeRobot's defaults: files per chunk folder, and the size at which a new data file starts.
const CHUNKS_SIZE: usize = 1000;
const DATA_FILE_MB: usize = 100;

/// Every `SAMPLE_EVERY`-th frame of a camera is decoded for the image statistics.
const SAMPLE_EVERY: usize = 4;

const IMAGE_PREFIX: &str = "observation.images.";

/// What a video decoder reports when it cannot open or read a file.
pub type VideoError = Box<dyn std::error::Error + Send + Sync>;

/// Opens the videos a dataset's video features point at.
pub trait VideoDecoder {
    /// The frames of the video at `path`, in presentation order.
    fn open(&self, path: &Path) -> Result<Box<dyn VideoFrames>, VideoError>;
}

/// A video's frames, one at a time.
pub trait VideoFrames {
    /// The next frame, or `None` at the end.
    fn next_frame(&mut self) -> Result<Option<VideoFrame>, VideoError>;
}

/// One decoded frame: its presentation time in the file and its pixels as JPEG (how a dataset
/// here keeps frames).
#[derive(Clone, Debug)]
pub struct VideoFrame {
    pub t_s: f64,
    pub width: usize,
    pub height: usize,
    pub jpeg: Vec<u8>,
}

/// What an export wrote.
#[derive(Clone, Debug)]
pub struct Exported {
    pub episodes: usize,
    /// Rows (steps).
    pub rows: usize,
    /// Distinct camera frames, all cameras.
    pub frames: usize,
    pub cameras: Vec<String>,
    pub fps: f64,
    pub data_files: usize,
    /// The folder's size on disk.
    pub bytes: u64,
}

/// What an import read.
#[derive(Clone, Debug)]
pub struct Imported {
    pub episodes: usize,
    pub steps: usize,
    pub frames: usize,
    /// An export of ours, unedited (our `aquabot.*` features and `aquabot/*` episode columns
    /// both there): restored exactly.
    pub exact: bool,
    /// Of `frames`, those decoded from video features (re-encoded as JPEG: not exact).
    pub from_video: usize,
}

/// A feature as info.json declares it.
struct Feature {
    name: String,
    dtype: &'static str,
    shape: Vec<usize>,
    names: Value,
}

impl Feature {
    fn new(name: &str, dtype: &'static str, shape: Vec<usize>, names: Value) -> Self {
        Feature { name: name.to_string(), dtype, shape, names }
    }

    fn scalar(name: &str, dtype: &'static str) -> Self {
        Feature::new(name, dtype, vec![1], Value::Null)
    }

    fn arrow_type(&self) -> DataType {
        let element = match self.dtype {
            "float32" => DataType::Float32,
            "float64" => DataType::Float64,
            "int64" => DataType::Int64,
            "bool" => DataType::Boolean,
            _ => return pio::image_type(),
        };
        if self.shape == [1] && self.names.is_null() {
            element
        } else {
            pio::vector_type(element, self.shape[0])
        }
    }

    /// Hugging Face `datasets`' description of the column (the Parquet file's `huggingface`
    /// metadata, which `datasets` reads back).
    fn hf(&self) -> Value {
        match self.arrow_type() {
            DataType::Struct(_) => json!({"_type": "Image"}),
            DataType::FixedSizeList(..) => {
                json!({"feature": {"dtype": self.dtype, "_type": "Value"}, "length": self.shape[0], "_type": "List"})
            }
            _ => json!({"dtype": self.dtype, "_type": "Value"}),
        }
    }

    fn info(&self) -> Value {
        json!({"dtype": self.dtype, "shape": self.shape, "names": self.names})
    }
}

/// The data files' features, in column order.
fn data_features(cameras: &[(String, usize, usize)]) -> Vec<Feature> {
    let mut f = vec![
        Feature::new("observation.state", "float32", vec![STATE_NAMES.len()], json!(STATE_NAMES)),
        Feature::new("action", "float32", vec![ACTION_NAMES.len()], json!(ACTION_NAMES)),
    ];
    for (cam, h, w) in cameras {
        f.push(Feature::new(
            &format!("{IMAGE_PREFIX}{cam}"),
            "image",
            vec![*h, *w, 3],
            json!(["height", "width", "channel"]),
        ));
    }
    for (name, dtype) in [
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ] {
        f.push(Feature::scalar(name, dtype));
    }
    f.push(Feature::scalar("aquabot.t_s", "float64"));
    f.push(Feature::scalar("aquabot.stage", "int64"));
    f.push(Feature::new("aquabot.state", "float64", vec![STATE_NAMES.len()], json!(STATE_NAMES)));
    f.push(Feature::new("aquabot.action", "float64", vec![ACTION_NAMES.len()], json!(ACTION_NAMES)));
    f.push(Feature::new("aquabot.label", "float64", vec![ACTION_NAMES.len()], json!(ACTION_NAMES)));
    f.push(Feature::scalar("aquabot.labelled", "bool"));
    // The episode's header on each of its rows too: LeRobot's editing tools (delete_episodes,
    // split, merge) rebuild meta/episodes without our columns but carry every data feature.
    f.push(Feature::scalar("aquabot.seed", "int64"));
    f.push(Feature::scalar("aquabot.success", "bool"));
    f.push(Feature::scalar("aquabot.completion_time_s", "float64"));
    f.push(Feature::scalar("aquabot.frame_hz", "float64"));
    for (cam, _, _) in cameras {
        f.push(Feature::scalar(&format!("aquabot.frame.{cam}"), "int64"));
        f.push(Feature::scalar(&format!("aquabot.frame_t_s.{cam}"), "float64"));
        f.push(Feature::scalar(&format!("aquabot.frame_captured_s.{cam}"), "float64"));
    }
    f
}

/// The data files' schema, with Hugging Face's description of the features as its metadata.
fn schema_of(features: &[Feature]) -> Arc<Schema> {
    let fields: Vec<Field> = features.iter().map(|f| Field::new(&f.name, f.arrow_type(), true)).collect();
    let hf: serde_json::Map<String, Value> = features.iter().map(|f| (f.name.clone(), f.hf())).collect();
    let meta = json!({"info": {"features": hf}}).to_string();
    Arc::new(Schema::new(fields).with_metadata([("huggingface".to_string(), meta)].into()))
}

/// `DIR.partial-PID`, beside `out`: where a folder or file is written before it is renamed.
fn partial_path(out: &Path) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

fn folder_size(dir: &Path) -> u64 {
    let Ok(rd) = std::fs::read_dir(dir) else { return 0 };
    rd.filter_map(Result::ok)
        .map(|e| match e.metadata() {
            Ok(m) if m.is_dir() => folder_size(&e.path()),
            Ok(m) => m.len(),
            Err(_) => 0,
        })
        .sum()
}

/// Writes the dataset in `store` as a LeRobot v3.0 dataset folder `out`, which must not exist.
/// The folder appears whole or not at all (it is written beside and renamed).
pub async fn export(store: &DemoStore, out: &Path, robot_type: &str) -> Result<Exported, DatasetError> {
    if out.exists() {
        return Err(DatasetError::format(out, "already exists: an export writes a new folder"));
    }
    let partial = partial_path(out);
    let _ = std::fs::remove_dir_all(&partial);
    match export_into(store, &partial, robot_type).await {
        Ok(mut done) => {
            std::fs::rename(&partial, out).map_err(|e| DatasetError::io(out, e))?;
            done.bytes = folder_size(out);
            Ok(done)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&partial);
            Err(e)
        }
    }
}

/// Which frame each step shows: the newest at or before it (the first before any).
fn frame_per_step(frames: &[DemoFrame], steps: &[DemoStep]) -> Vec<usize> {
    let mut out = Vec::with_capacity(steps.len());
    let mut i = 0usize;
    for s in steps {
        while i + 1 < frames.len() && frames[i + 1].t_s <= s.t_s + 1e-9 {
            i += 1;
        }
        out.push(i);
    }
    out
}

/// One data file being filled, and where it goes.
struct DataFile {
    writer: Writer,
    chunk: usize,
    file: usize,
}

fn data_path(root: &Path, n: usize) -> (PathBuf, usize, usize) {
    let (chunk, file) = (n / CHUNKS_SIZE, n % CHUNKS_SIZE);
    (root.join(format!("data/chunk-{chunk:03}/file-{file:03}.parquet")), chunk, file)
}

/// Per episode, what meta/episodes holds.
struct EpisodeRow {
    /// LeRobot's `episode_index`: episodes numbered from 0 in the order written.
    index: usize,
    header: DemoEpisode,
    length: usize,
    from: usize,
    chunk: usize,
    file: usize,
}

/// What an export gathers beside the rows: the statistics and the tables of meta/.
struct Gathered {
    numeric: BTreeMap<String, Numeric>,
    images: Vec<ImageStats>,
    tasks: Vec<String>,
    episodes: Vec<EpisodeRow>,
    rows: usize,
    frames: usize,
}

async fn export_into(store: &DemoStore, root: &Path, robot_type: &str) -> Result<Exported, DatasetError> {
    let headers = store.episodes().await?;
    let Some(first) = headers.first() else {
        return Err(DatasetError::format(root, "the dataset holds no episodes"));
    };
    let fps = first.action_hz;
    if let Some(h) = headers.iter().find(|h| h.action_hz != fps) {
        return Err(DatasetError::format(
            root,
            format!(
                "episode {} records actions at {} Hz, episode {} at {fps} Hz: a LeRobot dataset has one fps",
                h.episode_id, h.action_hz, first.episode_id
            ),
        ));
    }
    let mut cameras: Vec<(String, usize, usize)> = Vec::new();
    for cam in CAMERAS {
        if let Some(f) = store.frames(first.episode_id, cam).await?.first() {
            cameras.push((cam.to_string(), f.height, f.width));
        }
    }
    let features = data_features(&cameras);
    let schema = schema_of(&features);
    let mut g = Gathered {
        numeric: features
            .iter()
            .filter(|f| f.dtype != "image" && !f.name.starts_with("aquabot."))
            .map(|f| (f.name.clone(), Numeric::new(f.shape[0], f.dtype == "int64")))
            .collect(),
        images: cameras.iter().map(|_| ImageStats::new()).collect(),
        tasks: Vec::new(),
        episodes: Vec::new(),
        rows: 0,
        frames: 0,
    };
    let mut current: Option<DataFile> = None;
    let mut files_started = 0usize;
    for (e, h) in headers.iter().enumerate() {
        let steps = store.steps(h.episode_id).await?;
        if steps.is_empty() {
            return Err(DatasetError::format(root, format!("episode {} has no steps", h.episode_id)));
        }
        let shown = shown_frames(store, root, h, &cameras, &steps, &mut g).await?;
        let task_index = match g.tasks.iter().position(|t| *t == h.task_name) {
            Some(i) => i,
            None => {
                g.tasks.push(h.task_name.clone());
                g.tasks.len() - 1
            }
        };
        let columns = episode_columns(h, e, task_index, &steps, &shown, fps, &mut g);
        if current.as_ref().is_some_and(|c| c.writer.bytes_written() >= DATA_FILE_MB << 20) {
            if let Some(done) = current.take() {
                done.writer.finish()?;
            }
        }
        let out = match current.as_mut() {
            Some(out) => out,
            None => {
                let (path, chunk, file) = data_path(root, files_started);
                files_started += 1;
                current.insert(DataFile { writer: Writer::create(&path, schema.clone())?, chunk, file })
            }
        };
        out.writer.write_group(columns)?;
        let (chunk, file) = (out.chunk, out.file);
        g.episodes.push(EpisodeRow { index: e, header: h.clone(), length: steps.len(), from: g.rows, chunk, file });
        g.rows += steps.len();
    }
    if let Some(done) = current.take() {
        done.writer.finish()?;
    }
    write_meta(root, &features, &cameras, &g, robot_type, fps)?;
    Ok(Exported {
        episodes: g.episodes.len(),
        rows: g.rows,
        frames: g.frames,
        cameras: cameras.into_iter().map(|c| c.0).collect(),
        fps,
        data_files: files_started,
        bytes: 0,
    })
}

/// Each camera's frames of episode `h` and which one each step shows; checks that every frame
/// is shown (none lost) and adds the sampled ones to the image statistics.
async fn shown_frames(
    store: &DemoStore,
    root: &Path,
    h: &DemoEpisode,
    cameras: &[(String, usize, usize)],
    steps: &[DemoStep],
    g: &mut Gathered,
) -> Result<Vec<(Vec<DemoFrame>, Vec<usize>)>, DatasetError> {
    let mut shown = Vec::new();
    for (c, (cam, height, width)) in cameras.iter().enumerate() {
        let frames = store.frames(h.episode_id, cam).await?;
        if frames.is_empty() {
            return Err(DatasetError::format(
                root,
                format!("episode {} has no `{cam}` frames, the first has", h.episode_id),
            ));
        }
        if let Some(f) = frames.iter().find(|f| (f.height, f.width) != (*height, *width)) {
            return Err(DatasetError::format(
                root,
                format!(
                    "episode {}: a `{cam}` frame is {}x{}, the dataset's are {width}x{height}",
                    h.episode_id, f.width, f.height
                ),
            ));
        }
        let per_step = frame_per_step(&frames, steps);
        let distinct = per_step.windows(2).filter(|w| w[0] != w[1]).count() + 1;
        if distinct != frames.len() {
            return Err(DatasetError::format(
                root,
                format!(
                    "episode {}: {} of its {} `{cam}` frames fall between two steps or after the last one; a LeRobot row is a step, so they would be lost",
                    h.episode_id,
                    frames.len() - distinct,
                    frames.len()
                ),
            ));
        }
        for (k, f) in frames.iter().enumerate().step_by(SAMPLE_EVERY) {
            let rgb = image::load_from_memory(&f.jpeg)
                .map_err(|err| {
                    DatasetError::format(root, format!("episode {} `{cam}` frame {k}: {err}", h.episode_id))
                })?
                .to_rgb8();
            g.images[c].push(rgb.as_raw());
        }
        g.frames += frames.len();
        shown.push((frames, per_step));
    }
    Ok(shown)
}

/// Episode `h`'s rows, column by column in [`data_features`]' order; adds them to the statistics.
fn episode_columns(
    h: &DemoEpisode,
    e: usize,
    task_index: usize,
    steps: &[DemoStep],
    shown: &[(Vec<DemoFrame>, Vec<usize>)],
    fps: f64,
    g: &mut Gathered,
) -> Vec<ArrayRef> {
    let n = steps.len();
    let state: Vec<Vec<f64>> = steps
        .iter()
        .map(|s| {
            let mut v = vec![s.gripper_opening, s.gripper_rate];
            v.extend(s.rpy_rad);
            v.push(s.depth_m);
            v.extend(s.position_m);
            v
        })
        .collect();
    let target: Vec<Vec<f64>> = steps.iter().map(|s| s.label.unwrap_or(s.action).to_vec()).collect();
    let timestamps: Vec<f32> = (0..n).map(|k| (k as f64 / fps) as f32).collect();
    let as_f32 =
        |rows: &[Vec<f64>]| -> Vec<Vec<f32>> { rows.iter().map(|v| v.iter().map(|x| *x as f32).collect()).collect() };
    let mut columns: Vec<ArrayRef> = vec![
        pio::f32_vectors(&as_f32(&state), STATE_NAMES.len()),
        pio::f32_vectors(&as_f32(&target), ACTION_NAMES.len()),
    ];
    for (frames, per_step) in shown {
        columns.push(pio::images(&per_step.iter().map(|i| frames[*i].jpeg.as_slice()).collect::<Vec<_>>()));
    }
    let (first_row, repeat) = (g.rows, |v| std::iter::repeat_n(v, n));
    columns.push(pio::f32s(timestamps.iter().copied()));
    columns.push(pio::i64s(0..n as i64));
    columns.push(pio::i64s(repeat(e as i64)));
    columns.push(pio::i64s(first_row as i64..(first_row + n) as i64));
    columns.push(pio::i64s(repeat(task_index as i64)));
    columns.push(pio::f64s(steps.iter().map(|s| s.t_s)));
    columns.push(pio::i64s(steps.iter().map(|s| s.stage as i64)));
    columns.push(pio::f64_vectors(&state, STATE_NAMES.len()));
    columns.push(pio::f64_vectors(&steps.iter().map(|s| s.action.to_vec()).collect::<Vec<_>>(), ACTION_NAMES.len()));
    columns.push(pio::f64_vectors(&target, ACTION_NAMES.len()));
    columns.push(pio::bools(steps.iter().map(|s| s.label.is_some())));
    columns.push(pio::i64s(repeat(h.seed as i64)));
    columns.push(pio::bools(std::iter::repeat_n(h.success, n)));
    columns.push(pio::f64s(std::iter::repeat_n(h.completion_time_s.unwrap_or(f64::NAN), n)));
    columns.push(pio::f64s(std::iter::repeat_n(h.frame_hz, n)));
    for (frames, per_step) in shown {
        columns.push(pio::i64s(per_step.iter().map(|i| *i as i64)));
        columns.push(pio::f64s(per_step.iter().map(|i| frames[*i].t_s)));
        columns.push(pio::f64s(per_step.iter().map(|i| frames[*i].captured_s)));
    }
    for k in 0..n {
        let mut put = |name: &str, v: &[f64]| {
            if let Some(s) = g.numeric.get_mut(name) {
                s.push(v);
            }
        };
        put("observation.state", &state[k]);
        put("action", &target[k]);
        put("timestamp", &[timestamps[k] as f64]);
        put("frame_index", &[k as f64]);
        put("episode_index", &[e as f64]);
        put("index", &[(first_row + k) as f64]);
        put("task_index", &[task_index as f64]);
    }
    columns
}

/// meta/: the episode and task tables, stats.json and info.json (last: a folder with it is whole).
fn write_meta(
    root: &Path,
    features: &[Feature],
    cameras: &[(String, usize, usize)],
    g: &Gathered,
    robot_type: &str,
    fps: f64,
) -> Result<(), DatasetError> {
    write_episodes(root, &g.episodes)?;
    write_tasks(root, &g.tasks)?;
    let mut stats = serde_json::Map::new();
    for (name, s) in &g.numeric {
        stats.insert(name.clone(), s.to_json());
    }
    for ((cam, _, _), s) in cameras.iter().zip(&g.images) {
        stats.insert(format!("{IMAGE_PREFIX}{cam}"), s.to_json());
    }
    write_json(&root.join("meta/stats.json"), &Value::Object(stats))?;
    let info = json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": g.episodes.len(),
        "total_frames": g.rows,
        "total_tasks": g.tasks.len(),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": 200,
        "fps": if fps.fract() == 0.0 { json!(fps as i64) } else { json!(fps) },
        "splits": {"train": format!("0:{}", g.episodes.len())},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features.iter().map(|f| (f.name.clone(), f.info())).collect::<serde_json::Map<_, _>>(),
    });
    write_json(&root.join("meta/info.json"), &info)
}

fn write_json(path: &Path, v: &Value) -> Result<(), DatasetError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
    }
    let text = serde_json::to_string_pretty(v).map_err(|e| DatasetError::format(path, e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| DatasetError::io(path, e))
}

fn write_episodes(root: &Path, episodes: &[EpisodeRow]) -> Result<(), DatasetError> {
    let path = root.join("meta/episodes/chunk-000/file-000.parquet");
    let fields = vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new("tasks", DataType::List(Arc::new(Field::new("element", DataType::Utf8, true))), true),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
        Field::new("meta/episodes/chunk_index", DataType::Int64, true),
        Field::new("meta/episodes/file_index", DataType::Int64, true),
        Field::new("aquabot/episode_id", DataType::Int64, true),
        Field::new("aquabot/task_sha256", DataType::Utf8, true),
        Field::new("aquabot/seed", DataType::Int64, true),
        Field::new("aquabot/source", DataType::Utf8, true),
        Field::new("aquabot/success", DataType::Boolean, true),
        Field::new("aquabot/completion_time_s", DataType::Float64, true),
        Field::new("aquabot/frame_hz", DataType::Float64, true),
        Field::new("aquabot/action_hz", DataType::Float64, true),
    ];
    let schema = Arc::new(Schema::new(fields));
    let task_lists = {
        let mut b = arrow_array::builder::ListBuilder::new(arrow_array::builder::StringBuilder::new())
            .with_field(Arc::new(Field::new("element", DataType::Utf8, true)));
        for e in episodes {
            b.values().append_value(&e.header.task_name);
            b.append(true);
        }
        let lists: ListArray = b.finish();
        Arc::new(lists) as ArrayRef
    };
    let int = |f: &dyn Fn(&EpisodeRow) -> i64| pio::i64s(episodes.iter().map(f));
    let completion: arrow_array::Float64Array = episodes.iter().map(|e| e.header.completion_time_s).collect();
    let columns = vec![
        int(&|e| e.index as i64),
        task_lists,
        int(&|e| e.length as i64),
        int(&|e| e.chunk as i64),
        int(&|e| e.file as i64),
        int(&|e| e.from as i64),
        int(&|e| (e.from + e.length) as i64),
        int(&|_| 0),
        int(&|_| 0),
        int(&|e| e.header.episode_id),
        pio::strings(episodes.iter().map(|e| e.header.task_sha256.as_str())),
        int(&|e| e.header.seed as i64),
        pio::strings(episodes.iter().map(|e| e.header.source.as_str())),
        pio::bools(episodes.iter().map(|e| e.header.success)),
        Arc::new(completion),
        pio::f64s(episodes.iter().map(|e| e.header.frame_hz)),
        pio::f64s(episodes.iter().map(|e| e.header.action_hz)),
    ];
    let mut w = Writer::create(&path, schema)?;
    w.write_group(columns)?;
    w.finish()
}

/// meta/tasks.parquet: `task_index`, indexed (pandas' way) by the task's text.
fn write_tasks(root: &Path, tasks: &[String]) -> Result<(), DatasetError> {
    let path = root.join("meta/tasks.parquet");
    let pandas = json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "aquabot", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.0.0"
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("__index_level_0__", DataType::Utf8, true),
    ])
    .with_metadata([("pandas".to_string(), pandas.to_string())].into());
    let mut w = Writer::create(&path, Arc::new(schema))?;
    w.write_group(vec![pio::i64s(0..tasks.len() as i64), pio::strings(tasks.iter().map(String::as_str))])?;
    w.finish()
}

/// One episode as it is read back.
#[derive(Default)]
struct Rebuilt {
    /// From the rows' `aquabot.*` header features.
    header: Option<RowHeader>,
    steps: Vec<DemoStep>,
    frames: BTreeMap<String, Vec<DemoFrame>>,
    /// Per camera, the `aquabot.frame` index of the frame kept last.
    last: BTreeMap<String, i64>,
    /// Per video camera, each kept frame's row `timestamp` (where in the episode's video it is).
    video_at: BTreeMap<String, Vec<f64>>,
}

/// An episode's header as its rows carry it: seed, success, completion time, frame rate.
type RowHeader = (u64, bool, Option<f64>, f64);

/// An episode's header as meta/episodes gives it.
struct EpisodeMeta {
    task: String,
    length: usize,
    header: Option<NewDemo>,
    /// Per video camera, where the episode's frames are.
    videos: BTreeMap<String, VideoSpan>,
}

/// An episode's place in a video: its file's chunk and file index and the episode's start in it.
struct VideoSpan {
    chunk: i64,
    file: i64,
    from_s: f64,
}

fn read_json(path: &Path) -> Result<Value, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| DatasetError::format(path, format!("line {}, column {}: {e}", e.line(), e.column())))
}

/// Reads the LeRobot v3.0 dataset folder `dir` into a new dataset file `out`, which must not
/// exist; the file appears whole or not at all.
/// `videos` decodes video features; without one a folder that has them is refused.
pub async fn import(dir: &Path, out: &Path, videos: Option<&dyn VideoDecoder>) -> Result<Imported, DatasetError> {
    if out.exists() {
        return Err(DatasetError::format(out, "already exists: an import writes a new dataset file"));
    }
    let Read { episodes, exact, from_video } = read_lerobot(dir, videos)?;
    let partial = partial_path(out);
    let _ = std::fs::remove_file(&partial);
    let result = async {
        let store = DemoStore::open(&partial, true).await?;
        let (mut steps, mut frames) = (0, 0);
        for d in &episodes {
            store.save(d).await?;
            steps += d.steps.len();
            frames += d.frames.len();
        }
        store.close().await;
        Ok::<_, DatasetError>((steps, frames))
    }
    .await;
    match result {
        Ok((steps, frames)) => {
            std::fs::rename(&partial, out).map_err(|e| DatasetError::io(out, e))?;
            Ok(Imported { episodes: episodes.len(), steps, frames, exact, from_video })
        }
        Err(e) => {
            let name = partial.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            for p in [
                partial.clone(),
                partial.with_file_name(format!("{name}-wal")),
                partial.with_file_name(format!("{name}-shm")),
            ] {
                let _ = std::fs::remove_file(p);
            }
            Err(e)
        }
    }
}

/// A camera feature as info.json declares it.
struct Camera {
    name: String,
    height: usize,
    width: usize,
    /// A video feature (its frames in MP4 files), else an image feature (bytes in the rows).
    video: bool,
}

/// What info.json says the rows hold.
struct Layout {
    fps: f64,
    cameras: Vec<Camera>,
    /// info.json's `video_path` template (a dataset with video features).
    video_path: Option<String>,
    /// Our `aquabot.*` features are there (an export of ours).
    ours: bool,
    /// `observation.state`'s length, and where each of [`STATE_NAMES`] sits in it.
    state_len: usize,
    state_at: Vec<usize>,
}

fn read_layout(dir: &Path) -> Result<Layout, DatasetError> {
    let info_path = dir.join("meta/info.json");
    let info = read_json(&info_path)?;
    let bad = |why: String| DatasetError::format(&info_path, why);
    let version = info["codebase_version"].as_str().unwrap_or("");
    if version != CODEBASE_VERSION {
        return Err(bad(format!(
            "codebase_version is `{version}`; this reads LeRobot's {CODEBASE_VERSION} (LeRobot's own converter upgrades older datasets)"
        )));
    }
    let fps =
        info["fps"].as_f64().filter(|f| *f > 0.0).ok_or_else(|| bad("field `fps`: not a positive number".into()))?;
    let features = info["features"].as_object().ok_or_else(|| bad("field `features`: not a map".into()))?;
    let mut cameras = Vec::new();
    for (name, f) in features {
        let Some(cam) = name.strip_prefix(IMAGE_PREFIX) else { continue };
        let video = match f["dtype"].as_str() {
            Some("image") => false,
            Some("video") => true,
            other => {
                return Err(bad(format!(
                    "field `features.{name}.dtype`: `{}` is neither an image nor a video",
                    other.unwrap_or("?")
                )))
            }
        };
        let shape: Vec<usize> = f["shape"]
            .as_array()
            .map(|s| s.iter().filter_map(Value::as_u64).map(|v| v as usize).collect())
            .unwrap_or_default();
        let [height, width, _] = shape[..] else {
            return Err(bad(format!("field `features.{name}.shape`: expected [height, width, channels]")));
        };
        cameras.push(Camera { name: cam.to_string(), height, width, video });
    }
    let video_path = info["video_path"].as_str().map(str::to_string);
    if cameras.iter().any(|c| c.video) && video_path.is_none() {
        return Err(bad("field `video_path`: features are videos but there is no path template for them".into()));
    }
    let ours = features.contains_key("aquabot.state");
    let state = features.get("observation.state");
    let state_len = state.and_then(|f| f["shape"][0].as_u64()).unwrap_or(0) as usize;
    let names: Vec<&str> = state
        .and_then(|f| f["names"].as_array())
        .map(|n| n.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let missing: Vec<&str> = STATE_NAMES.iter().copied().filter(|n| !names.contains(n)).collect();
    if !ours && !missing.is_empty() {
        return Err(bad(format!(
            "field `features.observation.state.names` lacks {missing:?}: a dataset here records {STATE_NAMES:?}"
        )));
    }
    let state_at = STATE_NAMES.iter().map(|n| names.iter().position(|m| m == n).unwrap_or(0)).collect();
    let action_len = features.get("action").and_then(|f| f["shape"][0].as_u64()).unwrap_or(0) as usize;
    if action_len != ACTION_NAMES.len() {
        return Err(bad(format!("field `features.action.shape`: [{action_len}], expected [8] ({ACTION_NAMES:?})")));
    }
    Ok(Layout { fps, cameras, video_path, ours, state_len, state_at })
}

/// Whether the folder's info.json declares video features (which need a decoder to import).
/// False where it cannot be read: the import itself then says why.
pub fn has_video_features(dir: &Path) -> bool {
    read_layout(dir).map(|l| l.cameras.iter().any(|c| c.video)).unwrap_or(false)
}

/// What [`read_lerobot`] read.
pub struct Read {
    pub episodes: Vec<NewDemo>,
    /// Came back exactly: our features and our episode columns both there, no video.
    pub exact: bool,
    /// Frames decoded from video features.
    pub from_video: usize,
}

/// The episodes of a LeRobot v3.0 dataset; `videos` decodes its video features, if it has any.
pub fn read_lerobot(dir: &Path, videos: Option<&dyn VideoDecoder>) -> Result<Read, DatasetError> {
    let layout = read_layout(dir)?;
    let decoder = match (layout.cameras.iter().find(|c| c.video), videos) {
        (Some(c), None) => {
            return Err(DatasetError::format(
                &dir.join("meta/info.json"),
                format!(
                    "feature `{IMAGE_PREFIX}{}` is a video: decoding it needs OpenCV's FFmpeg (`aquabot-vision demos import`)",
                    c.name
                ),
            ))
        }
        (_, d) => d,
    };
    let metas = read_episode_meta(dir, &layout)?;
    let mut rebuilt: BTreeMap<i64, Rebuilt> = BTreeMap::new();
    for file in pio::files_under(&dir.join("data"))? {
        let (_, batches) = pio::read(&file)?;
        for b in &batches {
            add_rows(&layout, &file, b, &mut rebuilt)?;
        }
    }
    let episodes_dir = dir.join("meta/episodes");
    for (index, ep) in &rebuilt {
        let meta = metas.get(index).ok_or_else(|| {
            DatasetError::format(&episodes_dir, format!("episode_index {index} has rows in data/ but no entry"))
        })?;
        if meta.length != ep.steps.len() {
            return Err(DatasetError::format(
                &episodes_dir,
                format!("episode {index}: length {} but data/ holds {} rows", meta.length, ep.steps.len()),
            ));
        }
    }
    if rebuilt.len() != metas.len() {
        return Err(DatasetError::format(
            &dir.join("data"),
            format!("holds {} episodes, meta/episodes lists {}", rebuilt.len(), metas.len()),
        ));
    }
    let from_video = match decoder {
        Some(d) => decode_videos(dir, &layout, &metas, &mut rebuilt, d)?,
        None => 0,
    };
    let episodes = rebuilt.into_iter().map(|(index, ep)| assemble(&layout, index, &metas[&index], ep)).collect();
    let exact = layout.ours && from_video == 0 && metas.values().all(|m| m.header.is_some());
    Ok(Read { episodes, exact, from_video })
}

/// Fills the frames of video features: per camera and video file, the episodes in the order
/// they sit in it, each frame the video's at the episode's `from_timestamp` plus its row's
/// `timestamp` (within half a frame period), read in one pass over the file.
fn decode_videos(
    dir: &Path,
    layout: &Layout,
    metas: &BTreeMap<i64, EpisodeMeta>,
    rebuilt: &mut BTreeMap<i64, Rebuilt>,
    decoder: &dyn VideoDecoder,
) -> Result<usize, DatasetError> {
    let template = layout.video_path.as_deref().unwrap_or_default();
    let half = 0.5 / layout.fps;
    let mut decoded = 0;
    for cam in layout.cameras.iter().filter(|c| c.video) {
        let key = format!("{IMAGE_PREFIX}{}", cam.name);
        let mut by_file: BTreeMap<PathBuf, Vec<(f64, i64)>> = BTreeMap::new();
        for index in rebuilt.keys() {
            let span = &metas[index].videos[&cam.name];
            let path = dir.join(video_path(template, &key, span.chunk, span.file));
            by_file.entry(path).or_default().push((span.from_s, *index));
        }
        for (path, mut episodes) in by_file {
            episodes.sort_by(|a, b| a.0.total_cmp(&b.0));
            let frames =
                decoder.open(&path).map_err(|e| DatasetError::format(&path, format!("feature `{key}`: {e}")))?;
            let mut cursor = Cursor { frames, path: &path, key: &key, now: None, next: None, ended: false };
            for (from_s, index) in episodes {
                let ep = rebuilt.get_mut(&index).expect("episodes come from `rebuilt`");
                let at = ep.video_at.remove(&cam.name).unwrap_or_default();
                let frames = ep.frames.entry(cam.name.clone()).or_default();
                for (frame, t) in frames.iter_mut().zip(at) {
                    let found = cursor.at(from_s + t, half, index)?;
                    frame.width = found.width;
                    frame.height = found.height;
                    frame.jpeg = found.jpeg.clone();
                    decoded += 1;
                }
            }
        }
    }
    Ok(decoded)
}

/// info.json's `video_path` for one file: `{video_key}`, `{chunk_index:03d}`, `{file_index:03d}`
/// (Python's format fields, the ones LeRobot's template uses).
fn video_path(template: &str, key: &str, chunk: i64, file: i64) -> String {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else { break };
        let field = &rest[open + 1..open + close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        let width: usize = spec.trim_end_matches('d').trim_start_matches('0').parse().unwrap_or(0);
        match name {
            "video_key" => out.push_str(key),
            "chunk_index" => out.push_str(&format!("{chunk:0width$}")),
            "file_index" => out.push_str(&format!("{file:0width$}")),
            _ => out.push_str(&rest[open..=open + close]),
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    out
}

/// A forward pass over one video's frames: the frame nearest a time, times asked in order.
struct Cursor<'a> {
    frames: Box<dyn VideoFrames>,
    path: &'a Path,
    key: &'a str,
    /// The last frame at or before the time asked last (plus half a period).
    now: Option<VideoFrame>,
    next: Option<VideoFrame>,
    ended: bool,
}

impl Cursor<'_> {
    fn at(&mut self, t: f64, half: f64, episode: i64) -> Result<&VideoFrame, DatasetError> {
        loop {
            if self.next.is_none() && !self.ended {
                self.next = self
                    .frames
                    .next_frame()
                    .map_err(|e| DatasetError::format(self.path, format!("feature `{}`: {e}", self.key)))?;
                self.ended = self.next.is_none();
            }
            match &self.next {
                Some(n) if n.t_s <= t + half => self.now = self.next.take(),
                _ => break,
            }
        }
        let nearest = self.now.as_ref().map(|f| f.t_s);
        match &self.now {
            Some(f) if (f.t_s - t).abs() <= half => Ok(f),
            _ => Err(DatasetError::format(
                self.path,
                format!(
                    "feature `{}`: episode {episode} wants a frame at {t:.4} s, the video has {}",
                    self.key,
                    match nearest {
                        Some(n) => format!("none nearer than {n:.4} s"),
                        None => "no frame before it".into(),
                    }
                ),
            )),
        }
    }
}

/// The header: meta/episodes' `aquabot/*` columns (an export of ours, unedited), else the rows'
/// `aquabot.*` features (edited with LeRobot's tools: the source and the task's hash are gone;
/// labelled steps still say DAgger), else LeRobot's own (a recording of theirs: a demonstration,
/// every row a frame).
fn assemble(layout: &Layout, index: i64, meta: &EpisodeMeta, ep: Rebuilt) -> NewDemo {
    let labelled = ep.steps.iter().any(|s| s.label.is_some());
    let mut d = meta.header.clone().unwrap_or_else(|| {
        let (seed, success, completion_time_s, frame_hz) = ep.header.unwrap_or((index as u64, true, None, layout.fps));
        NewDemo {
            task_name: meta.task.clone(),
            task_sha256: String::new(),
            seed,
            source: if labelled { "dagger:lerobot" } else { "lerobot" }.into(),
            success,
            completion_time_s,
            frame_hz,
            action_hz: layout.fps,
            ..NewDemo::default()
        }
    });
    d.steps = ep.steps;
    // Frames camera by camera, in the order the store numbers them.
    let mut frames = ep.frames;
    for cam in &layout.cameras {
        d.frames.extend(frames.remove(&cam.name).unwrap_or_default());
    }
    d
}

/// One camera's columns of a batch: image bytes (none for a video), and per row which frame it
/// is and its times.
struct CameraColumns {
    camera: String,
    height: usize,
    width: usize,
    video: bool,
    bytes: Vec<Vec<u8>>,
    frame: Vec<i64>,
    t_s: Vec<f64>,
    captured_s: Vec<f64>,
}

/// Adds a batch of rows to the episodes being rebuilt.
fn add_rows(
    layout: &Layout,
    file: &Path,
    b: &RecordBatch,
    rebuilt: &mut BTreeMap<i64, Rebuilt>,
) -> Result<(), DatasetError> {
    let col = |name: &str| Column::of(b, file, name);
    let rows = b.num_rows();
    let episode = col("episode_index")?.i64s()?;
    let frame_index = col("frame_index")?.i64s()?;
    let (state, action, label, t_s, stage, header) = if layout.ours {
        let labelled = col("aquabot.labelled")?.bools()?;
        let label = col("aquabot.label")?.vectors(8)?.into_iter().zip(labelled).map(|(l, y)| y.then_some(l)).collect();
        let seed = col("aquabot.seed")?.i64s()?;
        let success = col("aquabot.success")?.bools()?;
        let completion = col("aquabot.completion_time_s")?.f64s()?;
        let frame_hz = col("aquabot.frame_hz")?.f64s()?;
        let header: Vec<Option<RowHeader>> = (0..rows)
            .map(|i| Some((seed[i] as u64, success[i], Some(completion[i]).filter(|c| !c.is_nan()), frame_hz[i])))
            .collect();
        let state = col("aquabot.state")?.vectors(STATE_NAMES.len())?;
        (
            state,
            col("aquabot.action")?.vectors(8)?,
            label,
            col("aquabot.t_s")?.f64s()?,
            col("aquabot.stage")?.i64s()?,
            header,
        )
    } else {
        let t_s = col("timestamp")?.f64s()?;
        let state = col("observation.state")?.vectors(layout.state_len)?;
        (state, col("action")?.vectors(8)?, vec![None; rows], t_s, vec![0; rows], vec![None; rows])
    };
    // Without our features every row is a frame, taken at the row's time.
    let state_at: Vec<usize> = if layout.ours { (0..STATE_NAMES.len()).collect() } else { layout.state_at.clone() };
    let timestamp = if layout.cameras.iter().any(|c| c.video) { col("timestamp")?.f64s()? } else { Vec::new() };
    let mut cameras = Vec::new();
    for Camera { name: cam, height, width, video } in &layout.cameras {
        let bytes = if *video { Vec::new() } else { col(&format!("{IMAGE_PREFIX}{cam}"))?.image_bytes()? };
        let (frame, ft, fc) = if layout.ours {
            (
                col(&format!("aquabot.frame.{cam}"))?.i64s()?,
                col(&format!("aquabot.frame_t_s.{cam}"))?.f64s()?,
                col(&format!("aquabot.frame_captured_s.{cam}"))?.f64s()?,
            )
        } else {
            (frame_index.clone(), t_s.clone(), t_s.clone())
        };
        cameras.push(CameraColumns {
            camera: cam.clone(),
            height: *height,
            width: *width,
            video: *video,
            bytes,
            frame,
            t_s: ft,
            captured_s: fc,
        });
    }
    let as8 = |v: &[f64]| -> [f64; 8] { std::array::from_fn(|i| v[i]) };
    for r in 0..rows {
        let ep = rebuilt.entry(episode[r]).or_default();
        ep.header = ep.header.or(header[r]);
        if frame_index[r] != ep.steps.len() as i64 {
            return Err(DatasetError::format(
                file,
                format!(
                    "episode {}: row {r} has frame_index {}, expected {} (rows of an episode come in order)",
                    episode[r],
                    frame_index[r],
                    ep.steps.len()
                ),
            ));
        }
        let get = |k: usize| state[r][state_at[k]];
        ep.steps.push(DemoStep {
            t_s: t_s[r],
            stage: stage[r].max(0) as usize,
            action: as8(&action[r]),
            label: label[r].as_deref().map(as8),
            gripper_opening: get(0),
            gripper_rate: get(1),
            rpy_rad: [get(2), get(3), get(4)],
            depth_m: get(5),
            position_m: [get(6), get(7), get(8)],
        });
        for c in &cameras {
            if ep.last.get(&c.camera) == Some(&c.frame[r]) {
                continue;
            }
            ep.last.insert(c.camera.clone(), c.frame[r]);
            if c.video {
                ep.video_at.entry(c.camera.clone()).or_default().push(timestamp[r]);
            }
            ep.frames.entry(c.camera.clone()).or_default().push(DemoFrame {
                camera: c.camera.clone(),
                t_s: c.t_s[r],
                captured_s: c.captured_s[r],
                width: c.width,
                height: c.height,
                // A video's frame is decoded once every row is read (`decode_videos`).
                jpeg: if c.video { Vec::new() } else { c.bytes[r].clone() },
            });
        }
    }
    Ok(())
}

fn read_episode_meta(dir: &Path, layout: &Layout) -> Result<BTreeMap<i64, EpisodeMeta>, DatasetError> {
    let mut out = BTreeMap::new();
    for file in pio::files_under(&dir.join("meta/episodes"))? {
        let (schema, batches) = pio::read(&file)?;
        let ours = schema.field_with_name("aquabot/seed").is_ok();
        for b in &batches {
            let col = |name: &str| Column::of(b, &file, name);
            let index = col("episode_index")?.i64s()?;
            let tasks = col("tasks")?.string_lists()?;
            let length = col("length")?.i64s()?;
            let headers: Vec<Option<NewDemo>> = if ours {
                let sha = col("aquabot/task_sha256")?.strings()?;
                let seed = col("aquabot/seed")?.i64s()?;
                let source = col("aquabot/source")?.strings()?;
                let success = col("aquabot/success")?.bools()?;
                let completion = col("aquabot/completion_time_s")?.optional_f64s()?;
                let frame_hz = col("aquabot/frame_hz")?.f64s()?;
                let action_hz = col("aquabot/action_hz")?.f64s()?;
                (0..b.num_rows())
                    .map(|i| {
                        Some(NewDemo {
                            task_name: tasks[i].first().cloned().unwrap_or_default(),
                            task_sha256: sha[i].clone().unwrap_or_default(),
                            seed: seed[i] as u64,
                            source: source[i].clone().unwrap_or_default(),
                            success: success[i],
                            completion_time_s: completion[i],
                            frame_hz: frame_hz[i],
                            action_hz: action_hz[i],
                            ..NewDemo::default()
                        })
                    })
                    .collect()
            } else {
                vec![None; b.num_rows()]
            };
            // LeRobot's columns for each video feature: videos/<key>/chunk_index, file_index,
            // from_timestamp (and to_timestamp).
            let mut spans: Vec<BTreeMap<String, VideoSpan>> = (0..b.num_rows()).map(|_| BTreeMap::new()).collect();
            for cam in layout.cameras.iter().filter(|c| c.video) {
                let column = |what: &str| col(&format!("videos/{IMAGE_PREFIX}{}/{what}", cam.name));
                let chunk = column("chunk_index")?.i64s()?;
                let file = column("file_index")?.i64s()?;
                let from = column("from_timestamp")?.f64s()?;
                for (i, span) in spans.iter_mut().enumerate() {
                    span.insert(cam.name.clone(), VideoSpan { chunk: chunk[i], file: file[i], from_s: from[i] });
                }
            }
            for ((i, header), videos) in headers.into_iter().enumerate().zip(spans) {
                let task = tasks[i].first().cloned().unwrap_or_else(|| "lerobot".into());
                out.insert(index[i], EpisodeMeta { task, length: length[i].max(0) as usize, header, videos });
            }
        }
    }
    Ok(out)
}
