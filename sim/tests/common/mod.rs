//! Reference values shared by the physics test targets (`physics`, `events`, `options`),
//! written out from physics.md independently of the simulator's code; and a reader of the
//! sizes the binary prints (`cli`, `sweep`).
#![allow(dead_code)]
use fruitdem_sim::scenario::{
    ApplesConfig, BoxConfig, ContactConfig, DriveConfig, ExplicitApple, Scenario, SettlingConfig,
    TimeConfig,
};
use std::f64::consts::PI;

/// Gravity (m/s²), physics.md §1.
pub const G: f64 = 9.81;
/// Apple density (kg/m³), physics.md §1.
pub const RHO: f64 = 800.0;
/// A mid-range Jonagold radius (m), physics.md §2's check value.
pub const R: f64 = 0.0378;

/// One classical fourth-order Runge–Kutta step of ẋ = v, v̇ = acc(x, v) over `dt`: the
/// independent reference integrator of the physics tests (never the simulator's own scheme).
/// Returns (x, v) at the end of the step.
pub fn rk4_step(x: f64, v: f64, dt: f64, acc: impl Fn(f64, f64) -> f64) -> (f64, f64) {
    let (k1x, k1v) = (v, acc(x, v));
    let (k2x, k2v) = (
        v + 0.5 * dt * k1v,
        acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v),
    );
    let (k3x, k3v) = (
        v + 0.5 * dt * k2v,
        acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v),
    );
    let (k4x, k4v) = (v + dt * k3v, acc(x + dt * k3x, v + dt * k3v));
    (
        x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
        v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
    )
}

/// Mass of a sphere of radius `r` (m) at the apple density (kg).
pub fn mass(r: f64) -> f64 {
    RHO * 4.0 / 3.0 * PI * r.powi(3)
}

/// Wall regressions of physics.md §2 (average side, v₀ clamped to 0.2–1.2 m/s):
/// returns (k in N m^-3/2, c in kg m^-1/2 s^-1) for impact speed `v` (m/s) and radius `r_m` (m).
pub fn wall_k_c(v: f64, r_m: f64) -> (f64, f64) {
    let r = r_m * 1e3;
    let v = v.clamp(0.2, 1.2);
    let k_red = 336712.0 - 434707.0 * v + 38732.0 * r;
    let k_green = 1117131.0 - 434707.0 * v + 11664.0 * r;
    let c = 914.0 - 465.0 * v + 8.7 * r;
    (0.5 * (k_red + k_green), c)
}

/// Relative difference |a − b| / |b|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Assert `got` is within relative tolerance `tol` of `want`.
pub fn assert_close(what: &str, got: f64, want: f64, tol: f64) {
    let e = rel(got, want);
    assert!(
        e <= tol,
        "{what}: got {got:.6e}, want {want:.6e}, rel. error {e:.3e} > {tol:.1e}"
    );
}

/// An explicit apple at `pos` (m) with velocity `vel` (m/s), no spin, radius `r` (m).
pub fn apple(pos: [f64; 3], vel: [f64; 3], r: f64) -> ExplicitApple {
    ExplicitApple {
        position_m: pos,
        velocity_m_per_s: vel,
        angular_velocity_rad_per_s: [0.0; 3],
        radius_m: r,
    }
}

/// A scenario of explicit apples in the default box, no drive, gravity `g` (m/s²).
pub fn scenario(apples: Vec<ExplicitApple>, dt: f64, duration: f64, g: f64) -> Scenario {
    Scenario {
        name: "test".into(),
        seed: 1,
        gravity_m_per_s2: g,
        time: TimeConfig {
            dt_s: dt,
            duration_s: duration,
            state_rate_hz: 25.0,
            settling: SettlingConfig::default(),
        },
        container: BoxConfig::default(),
        drive: DriveConfig::None,
        apples: ApplesConfig {
            density_kg_per_m3: RHO,
            random: None,
            explicit: apples,
            reorder_every_s: None,
        },
        contact: ContactConfig::default(),
    }
}

/// A size as the progress lines print it ("950 B", "12.3 kB", "31.2 MB", "1.20 GB"), in bytes.
pub fn printed_bytes(text: &str) -> f64 {
    let (x, unit) = text.trim().split_once(' ').unwrap();
    let scale = match unit {
        "B" => 1.0,
        "kB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        _ => panic!("unit of {text:?}"),
    };
    x.parse::<f64>().unwrap() * scale
}
