//! Demonstration datasets: one SQLite file each (schema in migrations/demos/), written one whole
//! episode per transaction, so a dataset never holds half an episode.

use std::path::Path;

use sqlx::sqlite::SqlitePool;
use sqlx::Row;

use super::sqlite::now_text;
use super::StoreError;

/// One recorded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoFrame {
    pub camera: String,
    pub t_s: f64,
    pub captured_s: f64,
    pub width: usize,
    pub height: usize,
    pub jpeg: Vec<u8>,
}

/// One recorded step: the action and what the robot reported.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoStep {
    pub t_s: f64,
    pub stage: usize,
    pub action: [f64; 8],
    /// The demonstrator's action when another one was executed (DAgger: the policy drove, the
    /// expert labelled); `None`: the executed action is the label.
    pub label: Option<[f64; 8]>,
    pub gripper_opening: f64,
    pub gripper_rate: f64,
    pub rpy_rad: [f64; 3],
    pub depth_m: f64,
    pub position_m: [f64; 3],
}

/// An episode's header.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoEpisode {
    pub episode_id: i64,
    pub task_name: String,
    pub task_sha256: String,
    pub seed: u64,
    pub source: String,
    pub success: bool,
    pub completion_time_s: Option<f64>,
    pub frame_hz: f64,
    pub action_hz: f64,
    pub frames: i64,
    pub steps: i64,
}

/// A whole recorded episode, to be saved.
#[derive(Clone, Debug, Default)]
pub struct NewDemo {
    pub task_name: String,
    pub task_sha256: String,
    pub seed: u64,
    pub source: String,
    pub success: bool,
    pub completion_time_s: Option<f64>,
    pub frame_hz: f64,
    pub action_hz: f64,
    pub frames: Vec<DemoFrame>,
    pub steps: Vec<DemoStep>,
}

#[derive(Clone, Debug)]
pub struct DemoStore {
    pool: SqlitePool,
}

impl DemoStore {
    /// The newest schema migration this build knows.
    pub fn known_migration() -> i64 {
        super::migrators::newest(&super::migrators::DATASET)
    }

    pub async fn open(path: &Path, create: bool) -> Result<Self, StoreError> {
        if create {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .map_err(|e| StoreError::Open { path: path.display().to_string(), source: sqlx::Error::Io(e) })?;
            }
        } else if !path.is_file() {
            return Err(StoreError::Open {
                path: path.display().to_string(),
                source: sqlx::Error::Configuration("no such dataset file".into()),
            });
        }
        super::file_kind::expect(path, super::Holds::Dataset).await?;
        let pool = super::sqlite::writer_pool(path, create).await?;
        super::migrators::DATASET
            .run(&pool)
            .await
            .map_err(|source| StoreError::Migrate { path: path.display().to_string(), source })?;
        Ok(DemoStore { pool })
    }

    pub async fn close(self) {
        self.pool.close().await;
    }

    /// Saves a whole episode in one transaction; returns its id.
    pub async fn save(&self, d: &NewDemo) -> Result<i64, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO demo_episodes (task_name, task_sha256, seed, source, success, completion_time_s, frame_hz, action_hz, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING episode_id",
        )
        .bind(&d.task_name)
        .bind(&d.task_sha256)
        .bind(d.seed as i64)
        .bind(&d.source)
        .bind(d.success)
        .bind(d.completion_time_s)
        .bind(d.frame_hz)
        .bind(d.action_hz)
        .bind(now_text())
        .fetch_one(&mut *tx)
        .await?;
        let mut per_camera: std::collections::HashMap<&str, i64> = Default::default();
        for f in &d.frames {
            let idx = per_camera.entry(f.camera.as_str()).or_insert(0);
            sqlx::query("INSERT INTO demo_frames (episode_id, camera, idx, t_s, captured_s, width, height, jpeg) VALUES (?, ?, ?, ?, ?, ?, ?, ?)")
                .bind(id)
                .bind(&f.camera)
                .bind(*idx)
                .bind(f.t_s)
                .bind(f.captured_s)
                .bind(f.width as i64)
                .bind(f.height as i64)
                .bind(&f.jpeg)
                .execute(&mut *tx)
                .await?;
            *idx += 1;
        }
        for (k, s) in d.steps.iter().enumerate() {
            sqlx::query(
                "INSERT INTO demo_steps (episode_id, idx, t_s, stage, action, label, gripper_opening, gripper_rate, roll_rad, pitch_rad, yaw_rad, depth_m, x_m, y_m, z_m) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(id)
            .bind(k as i64)
            .bind(s.t_s)
            .bind(s.stage as i64)
            .bind(serde_json::to_string(&s.action).unwrap_or_default())
            .bind(s.label.map(|l| serde_json::to_string(&l).unwrap_or_default()))
            .bind(s.gripper_opening)
            .bind(s.gripper_rate)
            .bind(s.rpy_rad[0])
            .bind(s.rpy_rad[1])
            .bind(s.rpy_rad[2])
            .bind(s.depth_m)
            .bind(s.position_m[0])
            .bind(s.position_m[1])
            .bind(s.position_m[2])
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(id)
    }

    /// Every episode's header, in id order.
    pub async fn episodes(&self) -> Result<Vec<DemoEpisode>, StoreError> {
        let rows = sqlx::query(
            "SELECT e.episode_id, e.task_name, e.task_sha256, e.seed, e.source, e.success, e.completion_time_s, e.frame_hz, e.action_hz,
                    (SELECT COUNT(*) FROM demo_frames f WHERE f.episode_id = e.episode_id),
                    (SELECT COUNT(*) FROM demo_steps s WHERE s.episode_id = e.episode_id)
             FROM demo_episodes e ORDER BY e.episode_id",
        )
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| DemoEpisode {
                episode_id: r.get(0),
                task_name: r.get(1),
                task_sha256: r.get(2),
                seed: r.get::<i64, _>(3) as u64,
                source: r.get(4),
                success: r.get(5),
                completion_time_s: r.get(6),
                frame_hz: r.get(7),
                action_hz: r.get(8),
                frames: r.get(9),
                steps: r.get(10),
            })
            .collect())
    }

    /// The steps of one episode, in order.
    pub async fn steps(&self, episode_id: i64) -> Result<Vec<DemoStep>, StoreError> {
        let rows = sqlx::query(
            "SELECT t_s, stage, action, gripper_opening, gripper_rate, roll_rad, pitch_rad, yaw_rad, depth_m, x_m, y_m, z_m, label FROM demo_steps WHERE episode_id = ? ORDER BY idx",
        )
        .bind(episode_id)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| DemoStep {
                t_s: r.get(0),
                stage: r.get::<i64, _>(1) as usize,
                action: serde_json::from_str(r.get::<&str, _>(2)).unwrap_or([0.0; 8]),
                label: r.get::<Option<&str>, _>(12).and_then(|l| serde_json::from_str(l).ok()),
                gripper_opening: r.get(3),
                gripper_rate: r.get(4),
                rpy_rad: [r.get(5), r.get(6), r.get(7)],
                depth_m: r.get(8),
                position_m: [r.get(9), r.get(10), r.get(11)],
            })
            .collect())
    }

    /// The frames of one episode and camera, in order.
    pub async fn frames(&self, episode_id: i64, camera: &str) -> Result<Vec<DemoFrame>, StoreError> {
        let rows = sqlx::query(
            "SELECT camera, t_s, captured_s, width, height, jpeg FROM demo_frames WHERE episode_id = ? AND camera = ? ORDER BY idx",
        )
        .bind(episode_id)
        .bind(camera)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| DemoFrame {
                camera: r.get(0),
                t_s: r.get(1),
                captured_s: r.get(2),
                width: r.get::<i64, _>(3) as usize,
                height: r.get::<i64, _>(4) as usize,
                jpeg: r.get(5),
            })
            .collect())
    }
}
