//! Physics: state arrays, contact laws, neighbour grid, integrator, contact events.
//!
//! - [`vec`](mod@vec): the nalgebra vector/quaternion aliases and the quaternion helpers of the hot loop;
//! - [`drive`]: the closed-form box motion;
//! - [`law`]: Kuwabara–Kono normal, Cundall–Strack tangential and rolling parts of the contact law;
//! - [`plastic`]: Thornton (1997) elastic–perfectly-plastic normal law;
//! - [`restitution`]: damping derived from a measured coefficient of restitution;
//! - [`rolling`]: EPSD rolling resistance (Ai et al. 2011) and twisting resistance;
//! - [`materials`]: wall materials and the contact model resolved at load;
//! - [`grid`]: cell-grid neighbour search with a Verlet skin;
//! - [`events`]: peak detector and per-contact integrals;
//! - [`fill`]: initial placement;
//! - [`world`]: the state and the time step.
pub mod drive;
pub mod events;
pub mod fill;
pub mod grid;
pub mod law;
pub mod materials;
pub mod plastic;
pub mod restitution;
pub mod rolling;
pub mod vec;
pub mod world;

pub use drive::{BoxPose, Drive};
pub use vec::{Quat, V3};
pub use world::{AppleInit, Contact, World};
