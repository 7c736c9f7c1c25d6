//! The injected clock. Episodes never read the time themselves: the simulator runs on simulated
//! time as fast as the CPU allows (optionally paced), real vehicles on the wall clock.

use std::future::Future;
use std::time::{Duration, Instant};

/// Engine time in seconds since the clock started, advanced one control tick at a time.
pub trait Clock: Send {
    fn now_s(&self) -> f64;
    /// Waits until the next tick, `dt_s` after the previous one.
    fn tick(&mut self, dt_s: f64) -> impl Future<Output = ()> + Send;
    /// Ticks that came late (wall clock only): the control loop could not keep up.
    fn missed_ticks(&self) -> u64;
}

/// Simulated time. With `pace` set, it runs at most `pace` times faster than real time (to watch
/// a campaign, or to test what happens when a process dies mid-trial).
#[derive(Debug)]
pub struct SimClock {
    t_s: f64,
    ticks: u64,
    pace: Option<(f64, Instant)>,
}

impl SimClock {
    pub fn new() -> Self {
        SimClock { t_s: 0.0, ticks: 0, pace: None }
    }
    pub fn paced(realtime_factor: f64) -> Self {
        SimClock { t_s: 0.0, ticks: 0, pace: Some((realtime_factor, Instant::now())) }
    }
}

impl Default for SimClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SimClock {
    fn now_s(&self) -> f64 {
        self.t_s
    }
    async fn tick(&mut self, dt_s: f64) {
        self.t_s += dt_s;
        self.ticks += 1;
        if let Some((factor, start)) = self.pace {
            let due = Duration::from_secs_f64(self.t_s / factor);
            let elapsed = start.elapsed();
            if due > elapsed {
                tokio::time::sleep(due - elapsed).await;
            }
        } else if self.ticks.is_multiple_of(100) {
            // Let the telemetry writer and signal handlers run.
            tokio::task::yield_now().await;
        }
    }
    fn missed_ticks(&self) -> u64 {
        0
    }
}

/// The wall clock, ticking with tokio intervals; a tick that comes late is counted.
#[derive(Debug)]
pub struct WallClock {
    start: Instant,
    next: Instant,
    missed: u64,
}

impl WallClock {
    pub fn new() -> Self {
        let now = Instant::now();
        WallClock { start: now, next: now, missed: 0 }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
    async fn tick(&mut self, dt_s: f64) {
        self.next += Duration::from_secs_f64(dt_s);
        let now = Instant::now();
        if now > self.next {
            // Late: count it and re-anchor so the loop does not burst to catch up.
            self.missed += 1;
            self.next = now;
        } else {
            tokio::time::sleep_until(tokio::time::Instant::from_std(self.next)).await;
        }
    }
    fn missed_ticks(&self) -> u64 {
        self.missed
    }
}

/// The clock a robot needs, from how its time passes: simulated time for a stepped robot
/// (optionally paced), the wall clock for one that moves in real time (a vehicle over MAVLink).
#[derive(Debug)]
pub enum RobotClock {
    Sim(SimClock),
    Wall(WallClock),
}

impl RobotClock {
    /// For robots whose time passes as `time`, with `pace` (simulated-time factor) where stepped.
    pub fn for_robots(time: aquabot_types::TimeBase, pace: Option<f64>) -> Self {
        match (time, pace) {
            (aquabot_types::TimeBase::Stepped, Some(f)) => RobotClock::Sim(SimClock::paced(f)),
            (aquabot_types::TimeBase::Stepped, None) => RobotClock::Sim(SimClock::new()),
            (aquabot_types::TimeBase::RealTime, _) => RobotClock::Wall(WallClock::new()),
        }
    }
}

impl Clock for RobotClock {
    fn now_s(&self) -> f64 {
        match self {
            RobotClock::Sim(c) => c.now_s(),
            RobotClock::Wall(c) => c.now_s(),
        }
    }
    async fn tick(&mut self, dt_s: f64) {
        match self {
            RobotClock::Sim(c) => c.tick(dt_s).await,
            RobotClock::Wall(c) => c.tick(dt_s).await,
        }
    }
    fn missed_ticks(&self) -> u64 {
        match self {
            RobotClock::Sim(c) => c.missed_ticks(),
            RobotClock::Wall(c) => c.missed_ticks(),
        }
    }
}
