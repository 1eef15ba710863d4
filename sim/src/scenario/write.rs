//! Writing scenarios as TOML: the resolved form recorded in the log, and a commented form to
//! start a custom scenario from.
use super::error::ScenarioError;
use super::model::{
    DriveConfig, NormalModel, Numbering, Regression, RestitutionSpec, RollingModel, Scenario,
    SideMode, WallName, AUTO_COLUMNS_FROM_APPLES, AUTO_REORDER_FROM_APPLES,
    DEFAULT_REORDER_EVERY_S,
};
use std::fmt::Write as _;

/// The scenario as TOML, or an error if it cannot be written (a seed above `i64::MAX`).
/// Loading the text back gives the same [`Scenario`].
pub fn try_to_toml(s: &Scenario) -> Result<String, ScenarioError> {
    toml::to_string(s).map_err(|e| {
        ScenarioError::new(
            "",
            format!("cannot write the scenario as TOML: {e}"),
            "use a seed between 0 and 9223372036854775807",
        )
    })
}

/// The scenario as TOML (the text recorded in the log's RunInfo). For a scenario that passed
/// [`super::validate`](fn@super::validate) this never fails; otherwise the text is a TOML comment carrying the
/// error (use [`try_to_toml`] to get it as an error).
pub fn to_toml(s: &Scenario) -> String {
    try_to_toml(s).unwrap_or_else(|e| format!("# {e}\n"))
}

fn f(v: f64) -> String {
    toml::Value::Float(v).to_string()
}

fn string(v: &str) -> String {
    toml::Value::String(v.to_string()).to_string()
}

fn arr(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| f(*x)).collect();
    format!("[{}]", parts.join(", "))
}

fn wall(w: WallName) -> &'static str {
    match w {
        WallName::Floor => "floor",
        WallName::XMin => "x_min",
        WallName::XMax => "x_max",
        WallName::YMin => "y_min",
        WallName::YMax => "y_max",
        WallName::Lid => "lid",
    }
}

fn side(s: SideMode) -> &'static str {
    match s {
        SideMode::Average => "average",
        SideMode::Red => "red",
        SideMode::Green => "green",
        SideMode::BlushHemisphere => "blush_hemisphere",
    }
}

fn regression(out: &mut String, table: &str, doc: &str, r: &Regression) {
    let _ = writeln!(out, "\n# {doc}");
    let _ = writeln!(
        out,
        "# value = constant + per_speed·v[m/s] + per_radius_mm·r[mm]"
    );
    let _ = writeln!(out, "[contact.{table}]");
    let _ = writeln!(out, "constant = {}", f(r.constant));
    let _ = writeln!(out, "per_speed = {}", f(r.per_speed));
    let _ = writeln!(out, "per_radius_mm = {}", f(r.per_radius_mm));
}

/// Every key of the scenario with a comment giving its meaning, unit and source (the paper,
/// physics.md, or ours). Valid TOML that loads back to the same scenario; written by
/// `fruitdem-sim preset write`.
pub fn commented_toml(s: &Scenario) -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(w, "# fruitdem scenario \"{}\".", s.name);
    let _ = writeln!(
        w,
        "# Every key carries its unit. Sources: Van Zeebroeck et al. (2006), Postharvest Biol. \
         Technol. 41:85-91,\n# doi 10.1016/j.postharvbio.2006.02.007 (\"paper\"); values marked \
         (ours) are this project's choices.\n# Check a file with `fruitdem-sim validate FILE`."
    );
    let _ = writeln!(w, "\n# Short name, recorded in the log.");
    let _ = writeln!(w, "name = {}", string(&s.name));
    let _ = writeln!(
        w,
        "# Seed of the random placement (integer 0 ... 2^63-1). Same scenario and seed give the same log."
    );
    let _ = writeln!(w, "seed = {}", s.seed);
    let _ = writeln!(
        w,
        "# Gravitational acceleration along -z (m/s²). Paper: 9.81."
    );
    let _ = writeln!(w, "gravity_m_per_s2 = {}", f(s.gravity_m_per_s2));

    let t = &s.time;
    let _ = writeln!(w, "\n[time]");
    let _ = writeln!(
        w,
        "# Integration time step (s). physics.md §4: 1e-4 (paper's own setting 5e-4). `validate` \
         warns above 1/20\n# and rejects above 1/10 of the shortest expected Hertz contact time."
    );
    let _ = writeln!(w, "dt_s = {}", f(t.dt_s));
    let _ = writeln!(
        w,
        "# Shaking time (s), not counting settling. Paper: 600 (10 min). CLI: --duration-s."
    );
    let _ = writeln!(w, "duration_s = {}", f(t.duration_s));
    let _ = writeln!(
        w,
        "# Rate of the decimated apple state output and viewer channels (1/s) (ours)."
    );
    let _ = writeln!(w, "state_rate_hz = {}", f(t.state_rate_hz));
    let st = &t.settling;
    let _ = writeln!(
        w,
        "\n# Settling (ours): the box is at rest and the apples come to rest under gravity before \
         the shaking.\n# It ends when the mean kinetic energy per apple stays below the threshold \
         for still_for_s,\n# not before min_time_s; at max_time_s shaking starts anyway. Set both \
         times to 0 for no settling."
    );
    let _ = writeln!(w, "[time.settling]");
    let _ = writeln!(w, "# Earliest end of settling (s) (ours).");
    let _ = writeln!(w, "min_time_s = {}", f(st.min_time_s));
    let _ = writeln!(w, "# Latest end of settling (s) (ours).");
    let _ = writeln!(w, "max_time_s = {}", f(st.max_time_s));
    let _ = writeln!(
        w,
        "# Stillness threshold: mean kinetic energy per apple (J) (ours)."
    );
    let _ = writeln!(
        w,
        "kinetic_energy_per_apple_j = {}",
        f(st.kinetic_energy_per_apple_j)
    );
    let _ = writeln!(
        w,
        "# How long the fill must stay below the threshold (s) (ours)."
    );
    let _ = writeln!(w, "still_for_s = {}", f(st.still_for_s));

    let b = &s.container;
    let _ = writeln!(
        w,
        "\n# The box, in its own frame: origin at the centre of the floor, z up.\n# Paper: 0.45 \
         x 0.45 m floor, 0.50 m high, rigid Plexiglas, open top."
    );
    let _ = writeln!(w, "[box]");
    let _ = writeln!(w, "# Inner floor length along x (m).");
    let _ = writeln!(w, "length_x_m = {}", f(b.length_x_m));
    let _ = writeln!(w, "# Inner floor width along y (m).");
    let _ = writeln!(w, "width_y_m = {}", f(b.width_y_m));
    let _ = writeln!(w, "# Inner height (m).");
    let _ = writeln!(w, "height_z_m = {}", f(b.height_z_m));
    let _ = writeln!(
        w,
        "# Walls that exist, each once: \"floor\", \"x_min\", \"x_max\", \"y_min\", \"y_max\", \
         \"lid\" (closed top).\n# Paper: all but the lid (open top)."
    );
    let walls: Vec<String> = b
        .walls
        .iter()
        .map(|x| format!("\"{}\"", wall(*x)))
        .collect();
    let _ = writeln!(w, "walls = [{}]", walls.join(", "));
    let _ = writeln!(
        w,
        "# Material of every wall not listed in [box.wall_materials]: \"rigid\" (Plexiglas as in \
         the paper: the apple's\n# own wall regressions, the default), a built-in \"wood\", \
         \"plastic_crate\" (HDPE), \"cardboard\" (corrugated),\n# \"foam\" (PE foam liner) \
         (rough literature values, see the docs of physics::materials; \"cardboard\" and \"foam\"\n# \
         have no sourced damping and need a measured restitution in [contact.materials.NAME]), \
         or a name defined in\n# [contact.materials.NAME]. Elastic materials combine with the apple by the Hertz \
         conversion (physics.md §2)."
    );
    let _ = writeln!(w, "material = {}", string(&b.material));
    let _ = writeln!(
        w,
        "\n# Material per wall, overriding `material`, e.g. floor = \"foam\" for a padded floor \
         (keys: floor,\n# x_min, x_max, y_min, y_max, lid)."
    );
    let _ = writeln!(w, "[box.wall_materials]");
    if b.wall_materials.is_empty() {
        let _ = writeln!(w, "# floor = \"foam\"");
    }
    for (wl, m) in &b.wall_materials {
        let _ = writeln!(w, "{} = {}", wall(*wl), string(m));
    }

    let _ = writeln!(w, "\n# How the box moves.");
    let _ = writeln!(w, "[drive]");
    match &s.drive {
        DriveConfig::None => {
            let _ = writeln!(
                w,
                "# \"none\": the box stays at rest. For shaking use kind = \"sine\" with axis, \
                 frequency_hz, ramp_up_s and\n# one of acceleration_amplitude_m_per_s2 / \
                 displacement_amplitude_m."
            );
            let _ = writeln!(w, "kind = \"none\"");
        }
        DriveConfig::Sine {
            axis,
            acceleration_amplitude_m_per_s2,
            displacement_amplitude_m,
            frequency_hz,
            ramp_up_s,
        } => {
            let _ = writeln!(
                w,
                "# \"sine\": z(t) = A·s(t)·sin(2πf(t−t₀)) from the end of settling t₀, with the \
                 amplitude ramped up by s(t).\n# (\"none\" keeps the box at rest.)"
            );
            let _ = writeln!(w, "kind = \"sine\"");
            let _ = writeln!(
                w,
                "# Axis of motion; only \"z\" (vertical, as in the paper) for now."
            );
            let _ = writeln!(w, "axis = {}", string(axis));
            let _ = writeln!(
                w,
                "# Give exactly ONE amplitude: acceleration a (m/s²) or displacement A (m), A = \
                 a/(2πf)².\n# Paper: 1.45 g = 14.22 m/s² (signals 1, 2) and 1.28 g = 12.56 m/s² \
                 (signal 3)."
            );
            match acceleration_amplitude_m_per_s2 {
                Some(a) => {
                    let _ = writeln!(w, "acceleration_amplitude_m_per_s2 = {}", f(*a));
                }
                None => {
                    let _ = writeln!(w, "# acceleration_amplitude_m_per_s2 = 12.56");
                }
            }
            match displacement_amplitude_m {
                Some(d) => {
                    let _ = writeln!(w, "displacement_amplitude_m = {}", f(*d));
                }
                None => {
                    let _ = writeln!(w, "# displacement_amplitude_m = 0.0199");
                }
            }
            let _ = writeln!(w, "# Frequency (Hz). Paper: 4.");
            let _ = writeln!(w, "frequency_hz = {}", f(*frequency_hz));
            let _ = writeln!(
                w,
                "# Ramp-up time of the amplitude (s) so the box velocity does not jump (ours, \
                 default 1)."
            );
            let _ = writeln!(w, "ramp_up_s = {}", f(*ramp_up_s));
        }
    }

    let a = &s.apples;
    let _ = writeln!(
        w,
        "\n# The apples: EITHER a random fill [apples.random] OR a list of [[apples.explicit]]."
    );
    let _ = writeln!(w, "[apples]");
    let _ = writeln!(
        w,
        "# Flesh density (kg/m³). Paper (Jonagold): 800. Moment of inertia 2/5·m·R²."
    );
    let _ = writeln!(w, "density_kg_per_m3 = {}", f(a.density_kg_per_m3));
    let _ = writeln!(
        w,
        "# How often (simulated s) the step renumbers the apples among its own indices, by\n\
         # column across the box's longer side, to keep the parallel step's ranges compact as\n\
         # the apples move; ids never change (ours). Absent: every {} s from {} apples on,\n\
         # never below; 0: never.",
        DEFAULT_REORDER_EVERY_S, AUTO_REORDER_FROM_APPLES
    );
    let _ = match a.reorder_every_s {
        Some(v) => writeln!(w, "reorder_every_s = {}", f(v)),
        None => writeln!(w, "# reorder_every_s = {}", f(DEFAULT_REORDER_EVERY_S)),
    };
    if let Some(r) = &a.random {
        let _ = writeln!(
            w,
            "\n# Random fill placed without overlap from the seed, falling in during settling."
        );
        let _ = writeln!(w, "[apples.random]");
        let _ = writeln!(
            w,
            "# Number of apples. Paper: 25, 57, 83 (signals 1, 2, 3)."
        );
        let _ = writeln!(w, "count = {}", r.count);
        let _ = writeln!(
            w,
            "# Radii are uniform in [radius_min_m, radius_max_m] (m). Paper: [0.0368, 0.0388]."
        );
        let _ = writeln!(w, "radius_min_m = {}", f(r.radius_min_m));
        let _ = writeln!(w, "radius_max_m = {}", f(r.radius_max_m));
        let _ = writeln!(
            w,
            "# Apple ids: \"layers\" (layer by layer, the order of placement), \"columns\" (by\n\
             # lattice column across the box's longer side, then height: equal work for the\n\
             # threads of the parallel step) or \"auto\" (the default: columns from {} apples on).",
            AUTO_COLUMNS_FROM_APPLES
        );
        let _ = match r.numbering {
            Numbering::Auto => writeln!(w, "# numbering = \"auto\""),
            Numbering::Layers => writeln!(w, "numbering = \"layers\""),
            Numbering::Columns => writeln!(w, "numbering = \"columns\""),
        };
    }
    for (i, e) in a.explicit.iter().enumerate() {
        let _ = writeln!(w, "\n# Explicit apple {i}.");
        let _ = writeln!(w, "[[apples.explicit]]");
        let _ = writeln!(w, "# Centre in the box frame (m).");
        let _ = writeln!(w, "position_m = {}", arr(&e.position_m));
        let _ = writeln!(w, "# Initial velocity (m/s).");
        let _ = writeln!(w, "velocity_m_per_s = {}", arr(&e.velocity_m_per_s));
        let _ = writeln!(w, "# Initial angular velocity (rad/s).");
        let _ = writeln!(
            w,
            "angular_velocity_rad_per_s = {}",
            arr(&e.angular_velocity_rad_per_s)
        );
        let _ = writeln!(w, "# Radius (m).");
        let _ = writeln!(w, "radius_m = {}", f(e.radius_m));
    }

    let c = &s.contact;
    let _ = writeln!(
        w,
        "\n# Contact law (physics.md §2-3): Kuwabara-Kono F_n = k·δ^(3/2) + c·δ^(1/2)·δ̇, k and c \
         from the paper's\n# regressions at the clamped impact speed v₀, fixed per contact; \
         apple-apple by Hertz conversion (ours)."
    );
    let _ = writeln!(w, "[contact]");
    let _ = writeln!(
        w,
        "# Stiffness regression in use: \"average\" of red and green (paper's simulations), \
         \"red\", \"green\",\n# or \"blush_hemisphere\" (red where the contact point is in the \
         body's +z hemisphere) (ours)."
    );
    let _ = writeln!(w, "side = \"{}\"", side(c.side));
    let _ = writeln!(
        w,
        "# Calibration range the impact speed is clamped to before the regressions (m/s) (ours, \
         default [0.2, 1.2])."
    );
    let _ = writeln!(
        w,
        "impact_speed_clamp_m_per_s = {}",
        arr(&c.impact_speed_clamp_m_per_s)
    );
    let _ = writeln!(
        w,
        "# Coulomb friction coefficient apple-apple. Paper: 0.27."
    );
    let _ = writeln!(w, "friction_apple_apple = {}", f(c.friction_apple_apple));
    let _ = writeln!(w, "# Coulomb friction coefficient apple-wall. Paper: 0.27.");
    let _ = writeln!(w, "friction_apple_wall = {}", f(c.friction_apple_wall));
    let _ = writeln!(
        w,
        "# Poisson ratio of apple flesh, in (-1, 0.5); used by the tangential spring (ours, 0.3)."
    );
    let _ = writeln!(w, "poisson_ratio = {}", f(c.poisson_ratio));
    let _ = writeln!(
        w,
        "# Rolling resistance coefficient μ_r (dimensionless); 0 = off as in the paper, about \
         0.03 measured for apples."
    );
    let _ = writeln!(w, "rolling_resistance = {}", f(c.rolling_resistance));
    let _ = writeln!(
        w,
        "# Peak detection hysteresis: a local maximum of F_n is a peak once the force falls \
         below it by\n# max(peak_hysteresis_n [N], peak_hysteresis_fraction·peak) (ours)."
    );
    let _ = writeln!(w, "peak_hysteresis_n = {}", f(c.peak_hysteresis_n));
    let _ = writeln!(
        w,
        "peak_hysteresis_fraction = {}",
        f(c.peak_hysteresis_fraction)
    );
    let _ = writeln!(
        w,
        "# A run stops as unstable when the apple's own part of an overlap exceeds this fraction \
         of the smaller radius (ours, 0.25; against an elastic wall the apple's part is \
         E*/E_apple of the overlap)."
    );
    let _ = writeln!(w, "max_overlap_fraction = {}", f(c.max_overlap_fraction));
    let _ = writeln!(
        w,
        "# Normal force law: \"kuwabara_kono\" (the paper, default) or \"thornton_plastic\" \
         (Thornton 1997\n# elastic-perfectly-plastic Hertz with a limiting contact pressure, \
         see [contact.plastic])."
    );
    let nm = match c.normal_model {
        NormalModel::KuwabaraKono => "kuwabara_kono",
        NormalModel::ThorntonPlastic => "thornton_plastic",
    };
    let _ = writeln!(w, "normal_model = \"{nm}\"");
    let _ = writeln!(
        w,
        "# Rolling resistance model when rolling_resistance > 0: \"constant_torque\" \
         (μ_r·F_n·R* against the\n# rolling velocity, ours) or \"epsd\" (elastic-plastic \
         spring-dashpot, Ai et al. 2011, model type C)."
    );
    let rm = match c.rolling_model {
        RollingModel::ConstantTorque => "constant_torque",
        RollingModel::Epsd => "epsd",
    };
    let _ = writeln!(w, "rolling_model = \"{rm}\"");
    let _ = writeln!(
        w,
        "# Viscous damping ratio η_r of the EPSD rolling dashpot (dimensionless) (ours, default 0.3)."
    );
    let _ = writeln!(w, "rolling_damping_ratio = {}", f(c.rolling_damping_ratio));
    let _ = writeln!(
        w,
        "# Twisting resistance μ_t: Coulomb-capped torsional spring, cap μ_t·F_n·a with a the \
         contact radius\n# (dimensionless; 0 = off, the default; (3π/16)·μ ≈ 0.16 mimics \
         sliding friction for μ = 0.27)."
    );
    let _ = writeln!(w, "twisting_resistance = {}", f(c.twisting_resistance));
    let _ = writeln!(
        w,
        "\n# Thornton (1997) elastic-perfectly-plastic law, used with normal_model = \
         \"thornton_plastic\"."
    );
    let _ = writeln!(w, "[contact.plastic]");
    let _ = writeln!(
        w,
        "# Limiting contact pressure p_y (Pa) (ours, illustrative 0.29e6: the order of the \
         static failure stress\n# of apple flesh; measure it for your fruit)."
    );
    let _ = writeln!(w, "yield_pressure_pa = {}", f(c.plastic.yield_pressure_pa));
    let _ = writeln!(
        w,
        "# Add the Kuwabara-Kono damping c·δ^(1/2)·δ̇ on top of the elastic-plastic force \
         (ours, default false)."
    );
    let _ = writeln!(w, "viscous_damping = {}", c.plastic.viscous_damping);
    let restitution = |w: &mut String, table: &str, doc: &str, r: &Option<RestitutionSpec>| {
        let _ = writeln!(w, "\n# {doc}");
        match r {
            Some(r) => {
                let _ = writeln!(w, "[{table}]");
                let _ = writeln!(w, "# Measured coefficient of restitution e, in (0, 1].");
                let _ = writeln!(w, "coefficient = {}", f(r.coefficient));
                let _ = writeln!(w, "# Impact speed of the measurement (m/s).");
                let _ = writeln!(
                    w,
                    "reference_speed_m_per_s = {}",
                    f(r.reference_speed_m_per_s)
                );
            }
            None => {
                let _ = writeln!(w, "# [{table}]");
                let _ = writeln!(w, "# coefficient = 0.6");
                let _ = writeln!(w, "# reference_speed_m_per_s = 0.5");
            }
        }
    };
    restitution(
        w,
        "contact.restitution_apple_apple",
        "Apple-apple damping from a measured restitution (off when absent): the damping time \
         A = (2/3)c/k\n# is solved once so that e is reproduced at the reference speed, then \
         kept fixed (e varies with speed).",
        &c.restitution_apple_apple,
    );
    restitution(
        w,
        "contact.restitution_apple_wall",
        "Damping against rigid walls from a measured restitution (off when absent); other \
         materials carry their own.",
        &c.restitution_apple_wall,
    );
    for (name, m) in &c.materials {
        let _ = writeln!(w, "\n# Wall material \"{name}\" (user-defined).");
        let _ = writeln!(w, "[contact.materials.{name}]");
        let _ = writeln!(w, "# Young's modulus E (Pa).");
        let _ = writeln!(w, "youngs_modulus_pa = {}", f(m.youngs_modulus_pa));
        let _ = writeln!(w, "# Poisson ratio, in (-1, 0.5).");
        let _ = writeln!(w, "poisson_ratio = {}", f(m.poisson_ratio));
        let _ = writeln!(w, "# Coulomb friction coefficient apple-material.");
        let _ = writeln!(w, "friction = {}", f(m.friction));
        let _ = writeln!(
            w,
            "# The material's own damping time A = (2/3)c/k (s), combined with the apple's by \
             compliance; 0 = elastic."
        );
        let _ = writeln!(w, "damping_time_s = {}", f(m.damping_time_s));
        if let Some(r) = &m.restitution {
            let _ = writeln!(
                w,
                "# Measured apple-on-material restitution (replaces damping_time_s)."
            );
            let _ = writeln!(
                w,
                "restitution = {{ coefficient = {}, reference_speed_m_per_s = {} }}",
                f(r.coefficient),
                f(r.reference_speed_m_per_s)
            );
        }
    }
    regression(
        w,
        "damping_c",
        "Damping c (kg m^-1/2 s^-1), both sides. Paper: 914 - 465·v + 8.7·r.",
        &c.damping_c,
    );
    regression(
        w,
        "stiffness_red_k",
        "Stiffness k, blush (red) side (N m^-3/2). Paper: 336712 - 434707·v + 38732·r.",
        &c.stiffness_red_k,
    );
    regression(
        w,
        "stiffness_green_k",
        "Stiffness k, shaded (green) side (N m^-3/2). Paper: 1117131 - 434707·v + 11664·r.",
        &c.stiffness_green_k,
    );
    o
}
