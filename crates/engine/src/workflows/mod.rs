//! What users run, built on the core and the policies: campaigns with their ask/tell store
//! ([`campaign`]), demonstrations and DAgger ([`demos`]), comparisons of optimisers
//! ([`compare`]), the classifier's training frames ([`classify`]) and the jaw gauge a task
//! needs ([`gauge`]). Each takes its robots from an `aquabot_robot::RobotFactory`.

pub mod campaign;
pub mod classify;
pub mod compare;
pub mod demos;
pub mod focus;
pub mod gauge;
