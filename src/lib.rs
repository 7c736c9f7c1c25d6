//! AquaBot: a declarative task-and-experiment orchestrator for self-improving underwater
//! manipulation. See ARCHITECTURE.md for the module map and the data path.

pub mod cli;
pub mod engine;
pub mod learn;
pub mod perception;
pub mod report;
pub mod robot;
pub mod sim;
pub mod spec;
pub mod store;
