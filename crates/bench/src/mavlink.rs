//! The MAVLink link over loopback: the simulator served as an ArduSub vehicle in one thread, a
//! `MavlinkRobot` driving it from this one, as the engine's 100 Hz loop does with a policy that
//! changes its action at 10 Hz. Both ends are in this process, so one clock times a command from
//! `Robot::send` to the tick at which the served vehicle applies it (the command stream's period
//! and the vehicle's 10 ms tick included).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aquabot_mavlink::vehicle::{ServeHooks, ServeOptions};
use aquabot_mavlink::MavlinkRobot;
use aquabot_robot::Robot;
use aquabot_spec::rig::MavlinkSpec;
use aquabot_types::{action, Command};
use serde::Serialize;

use crate::BenchError;

#[derive(Clone, Debug, Serialize)]
pub struct MavlinkBench {
    /// From our `send` of a new command to the served vehicle applying it, ms.
    pub command_latency_ms_p50: f64,
    pub command_latency_ms_p99: f64,
    pub command_latency_ms_max: f64,
    /// Commands timed (distinct actions sent).
    pub commands: usize,
    /// Commands the vehicle never applied (lost on the way; 0 on loopback).
    pub commands_lost: usize,
    /// ATTITUDE messages received per second (the vehicle serves them at 50 Hz).
    pub telemetry_hz: f64,
    pub seconds: f64,
}

/// Records when each distinct surge value reached the served robot.
struct Applied(Arc<Mutex<Vec<(Instant, f64)>>>);

impl ServeHooks for Applied {
    fn applied(&mut self, at: Instant, a: &[f64; action::DIM]) {
        if let Ok(mut v) = self.0.lock() {
            v.push((at, a[action::SURGE]));
        }
    }
}

/// Stops the served vehicle however the bench ends.
struct StopOnDrop(Arc<AtomicBool>);
impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

fn free_port() -> Result<u16, BenchError> {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").map_err(|e| BenchError::Setup(format!("udp port: {e}")))?;
    s.local_addr().map(|a| a.port()).map_err(|e| BenchError::Setup(format!("udp port: {e}")))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Drives the served simulator (`scene`) for `seconds` over loopback.
pub fn measure(scene: &aquabot_spec::task::Scene, seconds: f64) -> Result<MavlinkBench, BenchError> {
    let port = free_port()?;
    let applied = Arc::new(Mutex::new(Vec::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let vehicle = {
        let (scene, applied, stop) = (scene.clone(), applied.clone(), stop.clone());
        let opts = ServeOptions { url: format!("udpout:127.0.0.1:{port}"), ..ServeOptions::default() };
        std::thread::spawn(move || {
            let placed = aquabot_backends::ServeScene::default();
            aquabot_backends::serve_sim(&scene, &placed, opts, &stop, None, &mut Applied(applied))
        })
    };
    let _stop_vehicle = StopOnDrop(stop.clone());
    let spec: MavlinkSpec = serde_json::from_value(serde_json::json!({"url": format!("udpin:127.0.0.1:{port}")}))
        .map_err(|e| BenchError::Setup(e.to_string()))?;
    let robot = MavlinkRobot::connect(&spec, None).map_err(|e| BenchError::Setup(e.to_string()));
    let mut robot = match robot {
        Ok(r) => r,
        Err(e) => {
            stop.store(true, Ordering::Relaxed);
            let _ = vehicle.join();
            return Err(e);
        }
    };
    let attitudes0 = robot.telemetry().attitudes;
    let start = Instant::now();
    let mut sent: Vec<(Instant, f64)> = Vec::new();
    let mut cmd = Command::IDLE;
    let mut tick = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        // A new action every 10 ticks (a 10 Hz policy), distinct from every earlier one.
        if tick.is_multiple_of(10) {
            let k = sent.len() as f64;
            cmd.action[action::SURGE] = 0.1 + 0.8 * ((k * 0.618_033_988_7) % 1.0);
            sent.push((Instant::now(), cmd.action[action::SURGE]));
        }
        robot.send(&cmd)?;
        robot.advance(aquabot_types::TICK_S)?;
        tick += 1;
        let due = start + Duration::from_secs_f64(tick as f64 * aquabot_types::TICK_S);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let telemetry_hz = (robot.telemetry().attitudes - attitudes0) as f64 / elapsed;
    robot.hold();
    drop(robot);
    stop.store(true, Ordering::Relaxed);
    vehicle.join().map_err(|_| BenchError::Setup("the served vehicle panicked".into()))??;

    let applied = applied.lock().map(|v| v.clone()).unwrap_or_default();
    // The stick quantises the surge to 1/1000: match within half a step.
    // A command sent in the last 100 ms may not have been applied before the link closed.
    let cutoff = start + Duration::from_secs_f64((elapsed - 0.1).max(0.0));
    let mut latencies: Vec<f64> = sent
        .iter()
        .filter(|(at, _)| *at < cutoff)
        .filter_map(|(at, v)| {
            applied.iter().find(|(t, a)| t >= at && (a - v).abs() < 6e-4).map(|(t, _)| 1e3 * (*t - *at).as_secs_f64())
        })
        .collect();
    let timed = sent.iter().filter(|(at, _)| *at < cutoff).count();
    let lost = timed - latencies.len();
    latencies.sort_by(f64::total_cmp);
    Ok(MavlinkBench {
        command_latency_ms_p50: percentile(&latencies, 0.5),
        command_latency_ms_p99: percentile(&latencies, 0.99),
        command_latency_ms_max: latencies.last().copied().unwrap_or(f64::NAN),
        commands: timed,
        commands_lost: lost,
        telemetry_hz,
        seconds: elapsed,
    })
}
