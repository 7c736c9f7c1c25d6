//! `aquabot bench workers`: episodes per second of a campaign on the simulator (by default the
//! expert's grasping baseline with the pool-camera localisation a pool runs, rendered and
//! localised per frame) with one worker and with N, each on a new SQLite store, in one run (so
//! the two figures come from the same hour of a shared host; their ratio is the figure to quote).

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use aquabot_engine::workflows::campaign::{run_campaign, LogProgress, RunOptions};
use aquabot_robot::RobotRequest;
use aquabot_spec::LoadedExperiment;
use aquabot_store::SqliteStore;

use crate::BenchError;

#[derive(Clone, Debug, serde::Serialize)]
pub struct WorkersBench {
    pub episodes_per_s_1: f64,
    pub episodes_per_s_n: f64,
    pub n: u32,
    /// `episodes_per_s_n / episodes_per_s_1`.
    pub speedup: f64,
    /// COMPLETE trials of each campaign (its budget).
    pub episodes: u32,
    /// Where the robot's pose came from (`cameras`: rendered and localised every frame).
    pub localisation: String,
    /// The last 20 COMPLETE trials' mean value, with one worker and with N (the same study run
    /// two ways should learn alike).
    pub last20_mean_1: f64,
    pub last20_mean_n: f64,
}

/// Runs `episodes` trials of `exp` with one worker, then with `n`, each in a fresh store under
/// `dir`, with no confirmation.
pub async fn measure(
    exp: &LoadedExperiment,
    episodes: u32,
    n: u32,
    localisation: aquabot_spec::rig::LocalisationMode,
    dir: &std::path::Path,
) -> Result<WorkersBench, BenchError> {
    let request = RobotRequest { localisation: Some(localisation), ..RobotRequest::default() };
    let robots = aquabot_backends::for_rig(exp.rig.as_ref(), &request)?;
    let mut rates = Vec::new();
    for (k, workers) in [1, n].into_iter().enumerate() {
        let db = dir.join(format!("workers-{k}-{workers}.db"));
        let store = SqliteStore::open(&db).await.map_err(aquabot_engine::EngineError::from)?;
        let opts = RunOptions { episodes: Some(episodes), confirm: Some(0), workers, ..RunOptions::default() };
        let start = Instant::now();
        let summary =
            run_campaign(exp, &store, robots.as_ref(), &opts, &mut LogProgress, Arc::new(AtomicBool::new(false)))
                .await?;
        let wall = start.elapsed().as_secs_f64();
        let id = aquabot_store::TrialStore::find_study(&store, &summary.study)
            .await
            .map_err(aquabot_engine::EngineError::from)?
            .ok_or_else(|| BenchError::Setup("the campaign's study is missing".into()))?;
        let trials = aquabot_store::TrialStore::trials(&store, id).await.map_err(aquabot_engine::EngineError::from)?;
        let values: Vec<f64> =
            trials.iter().filter(|t| t.state == aquabot_store::TrialState::Complete).filter_map(|t| t.value).collect();
        let last = &values[values.len().saturating_sub(20)..];
        let mean = last.iter().sum::<f64>() / last.len().max(1) as f64;
        store.close().await;
        rates.push((summary.complete as f64 / wall, mean));
    }
    Ok(WorkersBench {
        episodes_per_s_1: rates[0].0,
        episodes_per_s_n: rates[1].0,
        n,
        speedup: rates[1].0 / rates[0].0,
        episodes,
        localisation: robots.localisation().name().to_string(),
        last20_mean_1: rates[0].1,
        last20_mean_n: rates[1].1,
    })
}
