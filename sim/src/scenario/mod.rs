//! Scenario files (TOML), built-in presets and their validation.
//!
//! - [`preset`] / [`preset_names`]: the built-in scenarios (physics.md §1);
//! - [`load_file`] / [`parse_str`]: read TOML with errors naming file, line, key and fix;
//! - [`validate`](fn@validate): physical sense, fill of the box, time step against contact time;
//! - [`to_toml`] / [`commented_toml`]: write a scenario back out.
mod error;
mod load;
mod model;
mod presets;
mod validate;
mod write;

pub use error::{ScenarioError, Warning};
pub use load::{load_file, parse_str};
pub use model::*;
pub use presets::{
    preset, preset_description, preset_names, DEFAULT_PRESET, DROP_IMPACT_SPEED_M_PER_S,
    DROP_RADIUS_M, JONAGOLD_RADIUS_MAX_M, JONAGOLD_RADIUS_MIN_M,
};
pub use validate::{
    shortest_contact_time_s, validate, DT_ERROR_FRACTION, DT_WARNING_FRACTION,
    LOOSE_PACKING_FRACTION,
};
pub use write::{commented_toml, to_toml, try_to_toml};
