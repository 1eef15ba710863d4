//! The scenario file format: serde types with units in every key.
//!
//! Every struct rejects unknown keys. Defaults are those of `../shared/physics.md` (the 2006
//! Van Zeebroeck et al. experiment); where the paper is silent the default is ours and says so.
//! Validation (physical sense, fits in the box, time step) lives in `validate.rs`.
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A complete simulation scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, recorded in the log.
    #[serde(default = "default_name")]
    pub name: String,
    /// Seed of the random placement (and of anything else random).
    #[serde(default)]
    pub seed: u64,
    /// Gravitational acceleration along −z (m/s²).
    #[serde(default = "default_gravity")]
    pub gravity_m_per_s2: f64,
    /// Time stepping and output rates.
    #[serde(default)]
    pub time: TimeConfig,
    /// The box (container).
    #[serde(rename = "box", default)]
    pub container: BoxConfig,
    /// How the box is moved.
    #[serde(default)]
    pub drive: DriveConfig,
    /// The apples.
    pub apples: ApplesConfig,
    /// Contact law parameters.
    #[serde(default)]
    pub contact: ContactConfig,
}

fn default_name() -> String {
    "custom".into()
}
fn default_gravity() -> f64 {
    9.81
}

/// Time stepping, settling and output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeConfig {
    /// Integration time step (s). physics.md §4: 1e-4 s.
    pub dt_s: f64,
    /// Shaking time (s), not counting settling.
    pub duration_s: f64,
    /// Decimated state output rate (s⁻¹) for `/apples/state` and the viewer channels.
    pub state_rate_hz: f64,
    /// Settling before the shaking starts.
    pub settling: SettlingConfig,
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self {
            dt_s: 1e-4,
            duration_s: 600.0,
            state_rate_hz: 25.0,
            settling: SettlingConfig::default(),
        }
    }
}

/// Settling: the box is at rest and apples fall in and come to rest under gravity.
/// Settling ends when the mean kinetic energy per apple stays below the threshold for
/// `still_for_s`, but not before `min_time_s`; a run that has not settled by `max_time_s`
/// starts shaking anyway (a warning says so). **(ours)**
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SettlingConfig {
    /// Earliest end of settling (s).
    pub min_time_s: f64,
    /// Latest end of settling (s).
    pub max_time_s: f64,
    /// Mean kinetic energy per apple below which the fill counts as still (J).
    pub kinetic_energy_per_apple_j: f64,
    /// How long it must stay below the threshold (s).
    pub still_for_s: f64,
}

impl Default for SettlingConfig {
    fn default() -> Self {
        Self {
            min_time_s: 0.5,
            max_time_s: 10.0,
            kinetic_energy_per_apple_j: 1e-5,
            still_for_s: 0.2,
        }
    }
}

/// A wall of the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallName {
    /// z = 0 plane of the box frame.
    Floor,
    /// x = −length/2.
    XMin,
    /// x = +length/2.
    XMax,
    /// y = −width/2.
    YMin,
    /// y = +width/2.
    YMax,
    /// z = height (closed top).
    Lid,
}

impl WallName {
    /// All six walls, in the order of `fruitdem.v1.Wall` (floor first).
    pub const ALL: [WallName; 6] = [
        WallName::Floor,
        WallName::XMin,
        WallName::XMax,
        WallName::YMin,
        WallName::YMax,
        WallName::Lid,
    ];
}

/// The box, in its own frame: origin at the centre of the floor, z up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxConfig {
    /// Inner floor length along x (m).
    pub length_x_m: f64,
    /// Inner floor width along y (m).
    pub width_y_m: f64,
    /// Inner height (m).
    pub height_z_m: f64,
    /// Walls that exist. Default: all but the lid (open top).
    pub walls: Vec<WallName>,
    /// Wall material of every wall not listed in `wall_materials`: `"rigid"` (Plexiglas as in
    /// the paper: the apple's own wall regressions, the default), a built-in material (`"wood"`,
    /// `"plastic_crate"`, `"cardboard"`, `"foam"`, see `physics::materials`) or a material
    /// defined in `[contact.materials.NAME]`. The soft built-ins `"cardboard"` and `"foam"`
    /// have no sourced damping and are refused unless `[contact.materials.NAME]` redefines
    /// them with a measured `restitution` (or a `damping_time_s`); see [`MaterialConfig`].
    pub material: String,
    /// Material per wall, overriding `material` (e.g. `floor = "foam"` for a padded floor;
    /// the same rule about soft materials applies).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub wall_materials: BTreeMap<WallName, String>,
}

impl Default for BoxConfig {
    fn default() -> Self {
        Self {
            length_x_m: 0.45,
            width_y_m: 0.45,
            height_z_m: 0.50,
            walls: vec![
                WallName::Floor,
                WallName::XMin,
                WallName::XMax,
                WallName::YMin,
                WallName::YMax,
            ],
            material: "rigid".into(),
            wall_materials: BTreeMap::new(),
        }
    }
}

/// Motion of the box.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DriveConfig {
    /// The box stays at rest (drop tests). The default.
    #[default]
    None,
    /// Vertical sine z(t) = A·s(t)·sin(2πf(t−t₀)), with the amplitude ramped up smoothly.
    /// Give exactly one of the acceleration or the displacement amplitude.
    Sine {
        /// Axis of motion; only `"z"` for now (room for `"x"`, `"y"`).
        #[serde(default = "default_axis")]
        axis: String,
        /// Peak acceleration a (m/s²); A = a/(2πf)².
        #[serde(default, skip_serializing_if = "Option::is_none")]
        acceleration_amplitude_m_per_s2: Option<f64>,
        /// Peak displacement A (m).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        displacement_amplitude_m: Option<f64>,
        /// Frequency f (Hz).
        frequency_hz: f64,
        /// Ramp-up time of the amplitude (s) **(ours, default 1 s)**.
        #[serde(default = "default_ramp")]
        ramp_up_s: f64,
    },
}

fn default_axis() -> String {
    "z".into()
}
fn default_ramp() -> f64 {
    1.0
}

/// The apples: a random fill or an explicit list (exactly one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApplesConfig {
    /// Flesh density (kg/m³). physics.md §1: 800.
    #[serde(default = "default_density")]
    pub density_kg_per_m3: f64,
    /// Random fill placed from the seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random: Option<RandomFill>,
    /// Explicit apples.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub explicit: Vec<ExplicitApple>,
    /// How often (simulated s) the step renumbers the apples among its own indices, by column
    /// across the box's longer side (**ours**; see [`ApplesConfig::reorder_period_s`]): absent
    /// for the default (every [`DEFAULT_REORDER_EVERY_S`] from [`AUTO_REORDER_FROM_APPLES`]
    /// apples on, never below), 0 for never. The apples' ids, in the log and everywhere else,
    /// never change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reorder_every_s: Option<f64>,
}

/// The step's default renumbering period **(ours)**, in simulated seconds. A shaken 2,000-apple
/// bin mixes slowly: the share of its open contacts between the two halves of a column
/// numbering grew from 4.6 % after 20 s to 9 % after 200 s and 10 % after 460 s (BENCHMARKS.md
/// (d) Session 25), so 5 s keeps it within a fraction of a percent of a fresh numbering. A
/// renumbering costs one sort of the apples, one copy of their states and one neighbour-list
/// rebuild (the bulk bin rebuilds about 220 times per simulated second anyway): 20 s of the
/// bulk bin renumbered every 0.1 s took 13.36 s, never renumbered 13.79 s.
pub const DEFAULT_REORDER_EVERY_S: f64 = 5.0;

/// Apple count from which the step renumbers by default ([`ApplesConfig::reorder_every_s`]
/// absent) **(ours)**: that of the column numbering, [`AUTO_COLUMNS_FROM_APPLES`], where the
/// step runs in parallel by default. A number of apples, not a run setting, so that a
/// scenario's results never depend on how it is run.
pub const AUTO_REORDER_FROM_APPLES: u32 = AUTO_COLUMNS_FROM_APPLES;

impl ApplesConfig {
    /// The number of apples: the random fill's count, or the explicit list's length.
    pub fn count(&self) -> usize {
        self.random
            .as_ref()
            .map_or(self.explicit.len(), |r| r.count as usize)
    }

    /// The step's renumbering period in simulated seconds, `None` for never:
    /// [`ApplesConfig::reorder_every_s`], or by default [`DEFAULT_REORDER_EVERY_S`] from
    /// [`AUTO_REORDER_FROM_APPLES`] apples on.
    ///
    /// The parallel step gives each thread a contiguous range of the step's indices, and a
    /// contact between two ranges costs more than one inside a range (its other apple's force
    /// sum waits for the other thread). As the apples move, a numbering that was compact in
    /// space spreads; renumbering by column keeps each range a vertical slab (a whole bulk bin
    /// on two threads took 10 % less time and CPU, BENCHMARKS.md (d) Session 25). The step's
    /// indices also fix the order in which the contact forces are summed, so a run renumbered
    /// and one not are equally valid but not identical; the renumbering happens at the same
    /// simulated moments on any number of threads, so results stay the same for any thread
    /// count.
    pub fn reorder_period_s(&self) -> Option<f64> {
        match self.reorder_every_s {
            Some(s) if s > 0.0 => Some(s),
            Some(_) => None,
            None if self.count() >= AUTO_REORDER_FROM_APPLES as usize => {
                Some(DEFAULT_REORDER_EVERY_S)
            }
            None => None,
        }
    }
}

fn default_density() -> f64 {
    800.0
}

/// Apples placed at random without overlap, then dropped in under gravity during settling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomFill {
    /// Number of apples.
    pub count: u32,
    /// Radii are uniform in [min, max] (m). physics.md §1: [0.0368, 0.0388].
    pub radius_min_m: f64,
    /// Upper end of the radius range (m).
    pub radius_max_m: f64,
    /// How the apples are numbered (their ids); the placement is the same either way.
    #[serde(default, skip_serializing_if = "Numbering::is_auto")]
    pub numbering: Numbering,
}

/// How a random fill numbers its apples **(ours)**. The same apples are placed at the same
/// sites with the same radii and orientations; only their ids differ. The ids fix the order
/// in which the contact forces are summed (until the step first renumbers the apples among
/// its own indices, [`ApplesConfig::reorder_every_s`]), so the numberings give equally valid
/// but not identical runs.
///
/// The parallel step gives each thread a contiguous range of the step's indices (the ids
/// until the first renumbering). With `layers`, the ranges are horizontal slabs of the fill:
/// in a shallow bed nearly every apple then touches an apple of the other thread's range, and
/// in a deep one the bottom slab has fewer apples and more contacts per apple than the top
/// one. With `columns`, the ranges are vertical slabs across the box's longer side, each with
/// the same mix of bottom and top apples, and only the apples at the planes between slabs
/// touch another thread's. The default, `auto`, is `columns` from
/// [`AUTO_COLUMNS_FROM_APPLES`] apples on, where the step runs in parallel by default, and
/// `layers` below (BENCHMARKS.md (d) Session 23: a 2,000-apple bed on two threads took 6.9–9.1 s
/// numbered by layer, 3.4–3.8 s by column, 5.8–6.3 s on one thread either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Numbering {
    /// `columns` from [`AUTO_COLUMNS_FROM_APPLES`] apples on, `layers` below (the default; not
    /// written to scenario files, and part of the scenario format: a scenario without the key
    /// is numbered by this rule).
    #[default]
    Auto,
    /// Layer by layer from the floor upward, x fastest, then y (the order of placement).
    Layers,
    /// Column by column across the box's longer horizontal side: by lattice x first, then y,
    /// then height (from the floor up) when `length_x_m >= width_y_m`; by y first, then x,
    /// then height otherwise.
    Columns,
}

/// Apple count from which [`Numbering::Auto`] numbers by column **(ours)**: the parallel
/// step's default threshold (`physics::world::DEFAULT_PARALLEL_MIN_APPLES`, which a test
/// keeps equal to it), so that every box the step splits between threads by default is split
/// into vertical slabs. A number of apples, not a run setting, so that a scenario's results
/// never depend on how it is run.
pub const AUTO_COLUMNS_FROM_APPLES: u32 = 1_000;

impl Numbering {
    /// The default numbering (not written to scenario files).
    pub fn is_auto(&self) -> bool {
        *self == Numbering::Auto
    }

    /// The numbering a fill of `count` apples gets: [`Numbering::Layers`] or
    /// [`Numbering::Columns`] ([`Numbering::Auto`] decided by the count).
    pub fn resolve(self, count: u32) -> Numbering {
        match self {
            Numbering::Auto if count >= AUTO_COLUMNS_FROM_APPLES => Numbering::Columns,
            Numbering::Auto => Numbering::Layers,
            n => n,
        }
    }
}

/// One apple given explicitly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplicitApple {
    /// Centre in the box frame (m).
    pub position_m: [f64; 3],
    /// Initial velocity (m/s).
    #[serde(default)]
    pub velocity_m_per_s: [f64; 3],
    /// Initial angular velocity (rad/s).
    #[serde(default)]
    pub angular_velocity_rad_per_s: [f64; 3],
    /// Radius (m).
    pub radius_m: f64,
}

/// Which Kuwabara–Kono stiffness regression applies (physics.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SideMode {
    /// Mean of red and green side coefficients (the paper's simulations).
    Average,
    /// Blush (red) side everywhere.
    Red,
    /// Shaded (green) side everywhere.
    Green,
    /// Red or green per contact from a body-fixed blush direction (+z of the body frame):
    /// red when the contact point lies in the blush hemisphere. **(ours)**
    BlushHemisphere,
}

/// A linear regression y = constant + per_speed·v + per_radius_mm·r (v in m/s, r in mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Regression {
    /// Constant term.
    pub constant: f64,
    /// Coefficient of the impact speed v (m/s).
    pub per_speed: f64,
    /// Coefficient of the apple radius of curvature r (mm).
    pub per_radius_mm: f64,
}

impl Regression {
    /// Evaluate at speed `v_m_per_s` and radius `r_mm`.
    pub fn eval(&self, v_m_per_s: f64, r_mm: f64) -> f64 {
        self.constant + self.per_speed * v_m_per_s + self.per_radius_mm * r_mm
    }
}

/// Contact law parameters (physics.md §2–3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// Damping c (kg m^-1/2 s^-1), both sides.
    pub damping_c: Regression,
    /// Stiffness k, blush side (N m^-3/2).
    pub stiffness_red_k: Regression,
    /// Stiffness k, shaded side (N m^-3/2).
    pub stiffness_green_k: Regression,
    /// Which side's stiffness to use.
    pub side: SideMode,
    /// Calibration range of the impact speed v₀ (m/s) **(ours, default 0.2–1.2)**.
    pub impact_speed_clamp_m_per_s: [f64; 2],
    /// Coulomb friction coefficient apple–apple (physics.md §3: 0.27).
    pub friction_apple_apple: f64,
    /// Coulomb friction coefficient apple–wall (physics.md §3: 0.27).
    pub friction_apple_wall: f64,
    /// Poisson ratio of apple flesh **(ours, 0.3)**.
    pub poisson_ratio: f64,
    /// Rolling resistance coefficient μ_r; 0 disables it (the default, as in the paper).
    pub rolling_resistance: f64,
    /// Peak detection hysteresis: a local maximum of F_n counts as a peak once the force has
    /// fallen below it by max(`peak_hysteresis_n`, `peak_hysteresis_fraction`·peak) **(ours)**.
    pub peak_hysteresis_n: f64,
    /// Relative part of the hysteresis (see `peak_hysteresis_n`).
    pub peak_hysteresis_fraction: f64,
    /// A run stops as unstable when the apple's own part of any overlap exceeds this fraction of
    /// the smaller radius **(ours, 0.25)**. Against a rigid wall and between apples the part is
    /// the whole overlap; against an elastic wall material it is E*/E_apple of it (the rest is
    /// the wall's deformation).
    pub max_overlap_fraction: f64,
    /// Normal force law (issue 6). Default: the paper's Kuwabara–Kono law.
    pub normal_model: NormalModel,
    /// Parameters of the Thornton elastic–perfectly-plastic law (used when
    /// `normal_model = "thornton_plastic"`).
    pub plastic: PlasticConfig,
    /// Apple–apple damping from a measured coefficient of restitution instead of the damping
    /// regression (off when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution_apple_apple: Option<RestitutionSpec>,
    /// Damping against **rigid** walls from a measured coefficient of restitution instead of
    /// the damping regression (off when absent). Other wall materials carry their own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution_apple_wall: Option<RestitutionSpec>,
    /// Rolling resistance model used when `rolling_resistance > 0`.
    pub rolling_model: RollingModel,
    /// Viscous damping ratio η_r of the EPSD rolling model (Ai et al. 2011)
    /// **(ours, default 0.3)**.
    pub rolling_damping_ratio: f64,
    /// Twisting (torsional) resistance coefficient μ_t; 0 disables it (the default).
    pub twisting_resistance: f64,
    /// User-defined wall materials by name (`[contact.materials.NAME]`). A name of a built-in
    /// material (other than `"rigid"`) replaces it.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub materials: BTreeMap<String, MaterialConfig>,
}

/// The normal force law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NormalModel {
    /// Kuwabara–Kono F = k·δ^{3/2} + c·δ^{1/2}·δ̇ (physics.md §2; the paper).
    #[default]
    KuwabaraKono,
    /// Thornton (1997) elastic–perfectly-plastic Hertz with a limiting contact pressure,
    /// optionally with the Kuwabara–Kono damping term on top.
    ThorntonPlastic,
}

/// Thornton (1997) elastic–perfectly-plastic normal law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlasticConfig {
    /// Limiting (yield) contact pressure p_y (Pa) **(ours: 0.29 MPa, the static failure
    /// stress of apple flesh quoted in physics.md §7; it comes from pressure-sensitive-film
    /// measurements of apples under compression: Food & Machinery (食品与机械) 31(5), 2015,
    /// reports 0.29 MPa as the flesh failure stress, and Wang, Wang & Wu 2024, Processes
    /// 12(3):543, doi 10.3390/pr12030543, find mean contact pressures of 0.26–0.31 MPa with
    /// 72 % of the pressed area at 0.20–0.40 MPa. Taking a static failure stress as Thornton's
    /// limiting pressure under impact is our approximation; measure it for your fruit)**.
    pub yield_pressure_pa: f64,
    /// Add the Kuwabara–Kono damping term c·δ^{1/2}·δ̇ on top of the elastic–plastic force
    /// **(ours, default false: the paper's damping regression was fitted to impacts that
    /// already include plastic losses)**.
    pub viscous_damping: bool,
}

impl Default for PlasticConfig {
    fn default() -> Self {
        Self {
            yield_pressure_pa: 0.29e6,
            viscous_damping: false,
        }
    }
}

/// A measured coefficient of restitution at a reference impact speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestitutionSpec {
    /// Coefficient of normal restitution e (rebound over impact speed), in (0, 1].
    pub coefficient: f64,
    /// Normal impact speed at which e was measured (m/s).
    pub reference_speed_m_per_s: f64,
}

/// Rolling resistance model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingModel {
    /// Constant torque μ_r·F_n·R* opposing the rolling velocity (ours, the simple model).
    #[default]
    ConstantTorque,
    /// Elastic–plastic spring–dashpot, Ai, Chen, Rotter & Ooi (2011) model type C.
    Epsd,
}

/// A wall material: elastic constants, friction against apples and damping.
///
/// **Soft materials need a measured damping.** A material that has neither `restitution` nor
/// a positive `damping_time_s` and is softer than apple flesh (plane-strain modulus
/// E/(1 − ν²) below the apple's, about 6 MPa: the compliance combination would keep less than
/// half of the apple's damping and the contact would be nearly undamped) is refused at scenario
/// load with an error naming the key that chose it. This covers the built-ins `cardboard` and
/// `foam`, for which no published apple-on-liner restitution was found: redefine them here
/// with the restitution of your own drop test, e.g.
///
/// ```toml
/// [contact.materials.foam]
/// youngs_modulus_pa = 1e6
/// poisson_ratio = 0.33
/// friction = 0.5
/// restitution = { coefficient = 0.5, reference_speed_m_per_s = 0.5 } # example values: measure
/// ```
///
/// Stiff materials (`wood`, `plastic_crate`, E ≫ the apple's) keep the apple's damping and need
/// nothing (see `physics::materials`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialConfig {
    /// Young's modulus E (Pa).
    pub youngs_modulus_pa: f64,
    /// Poisson ratio ν, in (−1, 0.5).
    pub poisson_ratio: f64,
    /// Coulomb friction coefficient apple–material.
    pub friction: f64,
    /// Damping from a measured apple-on-material restitution (takes precedence over
    /// `damping_time_s`). Required for a soft material unless `damping_time_s` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<RestitutionSpec>,
    /// Kuwabara–Kono damping time A = (2/3)·c/k of the material itself (s), combined with the
    /// apple's by compliance (physics.md §2 step 3); 0 = purely elastic material (refused for a soft
    /// material without `restitution`).
    #[serde(default)]
    pub damping_time_s: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            damping_c: Regression {
                constant: 914.0,
                per_speed: -465.0,
                per_radius_mm: 8.7,
            },
            stiffness_red_k: Regression {
                constant: 336_712.0,
                per_speed: -434_707.0,
                per_radius_mm: 38_732.0,
            },
            stiffness_green_k: Regression {
                constant: 1_117_131.0,
                per_speed: -434_707.0,
                per_radius_mm: 11_664.0,
            },
            side: SideMode::Average,
            impact_speed_clamp_m_per_s: [0.2, 1.2],
            friction_apple_apple: 0.27,
            friction_apple_wall: 0.27,
            poisson_ratio: 0.3,
            rolling_resistance: 0.0,
            peak_hysteresis_n: 1.0,
            peak_hysteresis_fraction: 0.05,
            max_overlap_fraction: 0.25,
            normal_model: NormalModel::KuwabaraKono,
            plastic: PlasticConfig::default(),
            restitution_apple_apple: None,
            restitution_apple_wall: None,
            rolling_model: RollingModel::ConstantTorque,
            rolling_damping_ratio: 0.3,
            twisting_resistance: 0.0,
            materials: BTreeMap::new(),
        }
    }
}
