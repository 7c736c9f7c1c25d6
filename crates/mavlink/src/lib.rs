//! MAVLink for AquaBot: ArduSub's protocol ([`ardusub`]), one UDP endpoint ([`link`]), a
//! `Robot` over it with a link watchdog ([`robot::MavlinkRobot`]), and any `Robot` served as an
//! ArduSub vehicle ([`vehicle::serve`], what `aquabot sim serve` runs).
//!
//! Uses the `mavlink` crate's ardupilotmega dialect over MAVLink 2 with message extensions on,
//! so MANUAL_CONTROL carries pitch and roll (`s`, `t`).

pub mod ardusub;
pub mod link;
pub mod robot;
pub mod vehicle;

pub use robot::MavlinkRobot;

/// Errors of the link (as opposed to faults of a trial, which the watchdog latches).
#[derive(Debug, thiserror::Error)]
pub enum MavlinkError {
    #[error("mavlink `{url}`: {source}")]
    Open { url: String, source: std::io::Error },
    #[error("mavlink send: {0}")]
    Send(String),
    #[error("mavlink `{url}`: no {what} within {after_s} s (is the vehicle on, and sending to this address?)")]
    Timeout { what: &'static str, url: String, after_s: f64 },
    #[error("the vehicle refused {command}: {result}")]
    Refused { command: String, result: String },
    #[error("served robot: {0}")]
    Vehicle(String),
    #[error("signing key `{path}`: {message}")]
    Key { path: String, message: String },
}
