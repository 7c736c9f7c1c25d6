//! The engine's core: the episode loop ([`episode`]) and the contracts it drives: the
//! [`policy::Policy`], [`detect::Detector`] and [`reset::ResetAction`] traits, the injected
//! [`clock::Clock`], the telemetry sink, the person it may ask for help ([`operator`]), and the
//! pure pose controller ([`control`]).
//!
//! The core names no policy kind (those are `crate::policies`, handed in as a
//! [`policy::PolicySource`]) and no workflow; it talks to the vehicle only through
//! `aquabot_robot::Robot`.

pub mod clock;
pub mod control;
pub mod detect;
pub mod episode;
pub mod operator;
pub mod policy;
pub mod reset;
pub mod telemetry;
