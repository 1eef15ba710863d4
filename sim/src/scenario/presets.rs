//! Built-in scenarios: the three shaking-box experiments of Van Zeebroeck et al. (2006)
//! (physics.md §1), a bulk bin (issue 5) and a single-apple drop test.
use super::model::{
    ApplesConfig, BoxConfig, ContactConfig, DriveConfig, ExplicitApple, Numbering, RandomFill,
    Scenario, SettlingConfig, TimeConfig,
};

/// Name of the preset used when neither a preset nor a scenario file is given.
pub const DEFAULT_PRESET: &str = "signal3";

/// Standard gravity used to convert the paper's amplitudes in g (m/s²).
const G_M_PER_S2: f64 = 9.81;

/// Lower end of the Jonagold radius range (m), physics.md §1.
pub const JONAGOLD_RADIUS_MIN_M: f64 = 0.0368;
/// Upper end of the Jonagold radius range (m), physics.md §1.
pub const JONAGOLD_RADIUS_MAX_M: f64 = 0.0388;
/// Radius of the drop-test apple (m): the mid-range apple of physics.md §2's check.
pub const DROP_RADIUS_M: f64 = 0.0378;
/// Impact speed of the drop test (m/s): the physics.md §2 check (peak near 44 N, e ≈ 0.69).
pub const DROP_IMPACT_SPEED_M_PER_S: f64 = 0.5;

/// Names of all presets, in the order `preset list` shows them.
pub fn preset_names() -> &'static [&'static str] {
    &["signal1", "signal2", "signal3", "bulk_bin", "drop"]
}

/// One-line description of a preset (for `preset list`), or `None` for an unknown name.
pub fn preset_description(name: &str) -> Option<&'static str> {
    Some(match name {
        "signal1" => "paper's signal 1: 25 apples, 1.45 g (14.22 m/s²) at 4 Hz, 10 min",
        "signal2" => "paper's signal 2: 57 apples, 1.45 g (14.22 m/s²) at 4 Hz, 10 min",
        "signal3" => "paper's signal 3: 83 apples, 1.28 g (12.56 m/s²) at 4 Hz, 10 min (default)",
        "bulk_bin" => {
            "bulk bin: 2,000 apples in a 1.2 x 1.0 x 0.8 m bin, 12.56 m/s² at 4 Hz, 10 min"
        }
        "drop" => "one apple (r = 37.8 mm) dropped onto the floor at 0.5 m/s, no drive, 0.5 s",
        _ => return None,
    })
}

/// The built-in scenario called `name`, or `None` if there is none.
pub fn preset(name: &str) -> Option<Scenario> {
    match name {
        "signal1" => Some(shaking_box("signal1", 25, 1.45 * G_M_PER_S2)),
        "signal2" => Some(shaking_box("signal2", 57, 1.45 * G_M_PER_S2)),
        "signal3" => Some(shaking_box("signal3", 83, 1.28 * G_M_PER_S2)),
        "bulk_bin" => Some(bulk_bin()),
        "drop" => Some(drop_test()),
        _ => None,
    }
}

/// The paper's box (0.45 × 0.45 × 0.50 m, open top, rigid) shaken vertically at 4 Hz.
fn shaking_box(name: &str, count: u32, acceleration_m_per_s2: f64) -> Scenario {
    Scenario {
        name: name.into(),
        seed: 0,
        gravity_m_per_s2: G_M_PER_S2,
        time: TimeConfig::default(),
        container: BoxConfig::default(),
        drive: sine_4hz(acceleration_m_per_s2),
        apples: jonagold_fill(count),
        contact: ContactConfig::default(),
    }
}

fn sine_4hz(acceleration_m_per_s2: f64) -> DriveConfig {
    DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: Some(acceleration_m_per_s2),
        displacement_amplitude_m: None,
        frequency_hz: 4.0,
        ramp_up_s: 1.0,
    }
}

fn jonagold_fill(count: u32) -> ApplesConfig {
    ApplesConfig {
        density_kg_per_m3: 800.0,
        random: Some(RandomFill {
            count,
            radius_min_m: JONAGOLD_RADIUS_MIN_M,
            radius_max_m: JONAGOLD_RADIUS_MAX_M,
            numbering: Numbering::Auto,
        }),
        explicit: Vec::new(),
        reorder_every_s: None,
    }
}

/// Issue 5's bulk bin. The bin size and drive are from the issue; a longer settling limit
/// (30 s) for 2,000 apples falling in, and the apples numbered by column so that the threads
/// of the parallel step get equal shares of every phase ([`Numbering::Columns`]), are
/// **(ours)**.
fn bulk_bin() -> Scenario {
    let mut s = shaking_box("bulk_bin", 2000, 1.28 * G_M_PER_S2);
    s.container.length_x_m = 1.2;
    s.container.width_y_m = 1.0;
    s.container.height_z_m = 0.8;
    s.time.settling.max_time_s = 30.0;
    if let Some(r) = s.apples.random.as_mut() {
        r.numbering = Numbering::Columns;
    }
    s
}

/// One apple whose lowest point is h = v²/(2g) above the floor, so that it touches the floor
/// at 0.5 m/s (physics.md §2 check). No settling, no drive.
fn drop_test() -> Scenario {
    let h_m = DROP_IMPACT_SPEED_M_PER_S * DROP_IMPACT_SPEED_M_PER_S / (2.0 * G_M_PER_S2);
    Scenario {
        name: "drop".into(),
        seed: 0,
        gravity_m_per_s2: G_M_PER_S2,
        time: TimeConfig {
            dt_s: 1e-4,
            duration_s: 0.5,
            state_rate_hz: 200.0,
            settling: SettlingConfig {
                min_time_s: 0.0,
                max_time_s: 0.0,
                ..SettlingConfig::default()
            },
        },
        container: BoxConfig::default(),
        drive: DriveConfig::None,
        apples: ApplesConfig {
            density_kg_per_m3: 800.0,
            random: None,
            explicit: vec![ExplicitApple {
                position_m: [0.0, 0.0, DROP_RADIUS_M + h_m],
                velocity_m_per_s: [0.0; 3],
                angular_velocity_rad_per_s: [0.0; 3],
                radius_m: DROP_RADIUS_M,
            }],
            reorder_every_s: None,
        },
        contact: ContactConfig::default(),
    }
}
