//! Telemetry out of the control loop: the loop pushes rows into a bounded channel without ever
//! waiting, and a writer task stores them in batches. A full channel drops the row and counts it.

use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use aquabot_store::{StoreError, TelemetryRow, TrialRef, TrialStore};

/// Where an episode's telemetry goes.
pub trait TelemetryOut: Send {
    fn push(&mut self, row: TelemetryRow);
    /// Rows that could not be taken (a full channel).
    fn dropped(&self) -> u64 {
        0
    }
}

/// Keeps rows in memory (`aquabot episode`, tests).
impl TelemetryOut for Vec<TelemetryRow> {
    fn push(&mut self, row: TelemetryRow) {
        Vec::push(self, row);
    }
}

/// The sending end of the batched writer.
pub struct TelemetrySink {
    tx: mpsc::Sender<TelemetryRow>,
    dropped: u64,
}

impl TelemetryOut for TelemetrySink {
    fn push(&mut self, row: TelemetryRow) {
        if self.tx.try_send(row).is_err() {
            self.dropped += 1;
        }
    }
    fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Starts a writer for one trial. Drop the sink (or let the episode end) and await the handle to
/// flush: it returns the number of rows written.
pub fn spawn_writer<S>(
    store: S,
    trial: TrialRef,
    capacity: usize,
    batch: usize,
) -> (TelemetrySink, JoinHandle<Result<u64, StoreError>>)
where
    S: TrialStore + Clone + 'static,
{
    let (tx, mut rx) = mpsc::channel::<TelemetryRow>(capacity);
    let handle = tokio::spawn(async move {
        let mut written = 0u64;
        let mut buf = Vec::with_capacity(batch);
        loop {
            let n = rx.recv_many(&mut buf, batch).await;
            if n == 0 {
                break;
            }
            store.append_telemetry(trial, &buf).await?;
            written += n as u64;
            buf.clear();
        }
        Ok(written)
    });
    (TelemetrySink { tx, dropped: 0 }, handle)
}
