//! fruitdem simulator library: a discrete-element model of apples shaken in a box
//! (Van Zeebroeck et al. 2006) that emits contact events and decimated state to an event log.
//!
//! Architecture:
//! - [`scenario`]: the TOML scenario format, presets and validation;
//! - [`physics`]: state, contact laws, neighbour grid, integrator, contact event detection;
//! - [`sink`]: the messages the simulation emits and the trait that receives them;
//! - [`log`]: the MCAP writer thread behind a bounded channel;
//! - [`run`]: drives a scenario from placement through settling and shaking into a sink;
//! - [`sweep`]: many runs side by side, each to its own log, with a manifest;
//! - [`progress`]: the text of progress lines for runs and sweeps;
//! - [`cpu`]: CPU time of threads (Linux), for run summaries and benchmarks.
#![warn(missing_docs)]

pub mod cpu;
pub mod log;
pub mod physics;
pub mod progress;
pub mod run;
pub mod scenario;
pub mod sink;
pub mod sweep;
