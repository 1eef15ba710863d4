//! Contact laws over one shared contact geometry (physics.md §2–3): Kuwabara–Kono normal force,
//! Cundall–Strack tangential spring with Coulomb cap, optional constant-torque rolling resistance.
//! Each part is a separate function so that other laws (issue 6) can be swapped in: the
//! Thornton elastic–plastic normal law ([`normal_force_plastic`], see [`super::plastic`]),
//! elastic wall materials ([`apple_elastic_wall_params`], see [`super::materials`]), damping
//! from restitution ([`with_damping_time`], see [`super::restitution`]), EPSD rolling and
//! twisting resistance (see [`super::rolling`]).
use super::materials::ElasticWall;
use super::plastic::{PlasticState, ThorntonParams};
use super::vec::V3;
use crate::scenario::{ContactConfig, NormalModel, SideMode};

/// Which regression side an apple uses at one contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Mean of red and green.
    Average,
    /// Blush side.
    Red,
    /// Shaded side.
    Green,
}

impl Side {
    /// The side for `mode`, given the contact point's body-frame z component (blush = +z).
    pub fn pick(mode: SideMode, point_body_z: f64) -> Side {
        match mode {
            SideMode::Average => Side::Average,
            SideMode::Red => Side::Red,
            SideMode::Green => Side::Green,
            SideMode::BlushHemisphere => {
                if point_body_z > 0.0 {
                    Side::Red
                } else {
                    Side::Green
                }
            }
        }
    }
}

/// Kuwabara–Kono coefficients of one contact, fixed at its first step.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct NormalParams {
    /// Stiffness k (N m^-3/2).
    pub k: f64,
    /// Damping c (kg m^-1/2 s^-1).
    pub c: f64,
}

/// Parameters of the whole contact, fixed at onset. `repr(C)`, in this order: the AVX2 plain
/// laws of the world load k, c, `kt_coeff` and `mu` as one row of four.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct ContactParams {
    /// Normal law.
    pub normal: NormalParams,
    /// 8·G*·√R* (N m^-3/2), so that k_t = `kt_coeff`·√δ per step.
    pub kt_coeff: f64,
    /// Coulomb friction coefficient.
    pub mu: f64,
    /// Effective shear modulus G* (Pa): k_t = 8·G*·√(R*·δ).
    pub g_star_pa: f64,
    /// Effective radius R* (m).
    pub r_star_m: f64,
    /// Effective mass m* (kg).
    pub m_star_kg: f64,
    /// Torsion modulus G_t (Pa), 1/G_t = 1/G₁ + 1/G₂, for the twisting spring.
    pub g_twist_pa: f64,
    /// Thornton constants when `normal_model = "thornton_plastic"`, else `None`.
    pub plastic: Option<ThorntonParams>,
    /// Part of the overlap δ taken by the apple itself (the rest deforms the other body):
    /// 1 against a rigid wall and between apples; E*/E_apple (Hertz: deformations split in
    /// proportion to the compliances) against an elastic wall. The overlap safety limit
    /// `contact.max_overlap_fraction` applies to the apple's part, so a soft liner that is
    /// pressed in deeply does not count as an unstable apple **(ours)**.
    pub apple_overlap_share: f64,
}

impl ContactParams {
    /// Replace the damping by c = (3/2)·A·k for the damping time `a_s` (s).
    pub fn with_damping_time(mut self, a_s: f64) -> Self {
        self.normal.c = 1.5 * a_s * self.normal.k;
        self
    }
}

/// Same as [`ContactParams::with_damping_time`].
pub fn with_damping_time(p: ContactParams, a_s: f64) -> ContactParams {
    p.with_damping_time(a_s)
}

/// Thornton constants for stiffness `k` and radius `r_star` when the scenario asks for them.
fn plastic_params(cfg: &ContactConfig, k: f64, r_star: f64) -> Option<ThorntonParams> {
    match cfg.normal_model {
        NormalModel::KuwabaraKono => None,
        NormalModel::ThorntonPlastic => Some(ThorntonParams::new(
            k,
            r_star,
            cfg.plastic.yield_pressure_pa,
        )),
    }
}

/// Clamp the approach speed into the calibration range.
#[inline]
pub fn clamp_speed(cfg: &ContactConfig, v0: f64) -> f64 {
    let [lo, hi] = cfg.impact_speed_clamp_m_per_s;
    v0.max(lo).min(hi)
}

/// Apple-against-rigid-wall coefficients from the paper's regressions at clamped speed `v` (m/s)
/// for an apple of radius `radius_m` (the regressions take r in mm).
pub fn wall_coefficients(cfg: &ContactConfig, side: Side, v: f64, radius_m: f64) -> NormalParams {
    let r_mm = radius_m * 1e3;
    let k = match side {
        Side::Red => cfg.stiffness_red_k.eval(v, r_mm),
        Side::Green => cfg.stiffness_green_k.eval(v, r_mm),
        Side::Average => {
            0.5 * (cfg.stiffness_red_k.eval(v, r_mm) + cfg.stiffness_green_k.eval(v, r_mm))
        }
    };
    let c = cfg.damping_c.eval(v, r_mm);
    NormalParams { k, c }
}

/// Effective Young's modulus implied by a wall stiffness: E = 3·k/(4·√r).
#[inline]
pub fn modulus_from_wall_k(k_wall: f64, radius_m: f64) -> f64 {
    3.0 * k_wall / (4.0 * radius_m.sqrt())
}

/// Shear modulus G = E/(2(1+ν)).
#[inline]
pub fn shear_modulus(e: f64, nu: f64) -> f64 {
    e / (2.0 * (1.0 + nu))
}

/// Apple–rigid-wall contact parameters. For the tangential stiffness the rigid wall is given
/// the apple's own modulus E = 3k/(4√r) on both sides of 1/G* = (2−ν)/G + (2−ν)/G **(ours)**.
pub fn apple_wall_params(
    cfg: &ContactConfig,
    side: Side,
    v_clamped: f64,
    radius_m: f64,
    mass_kg: f64,
) -> ContactParams {
    let normal = wall_coefficients(cfg, side, v_clamped, radius_m);
    let g = shear_modulus(modulus_from_wall_k(normal.k, radius_m), cfg.poisson_ratio);
    let nu = cfg.poisson_ratio;
    let g_star = 1.0 / (2.0 * (2.0 - nu) / g);
    ContactParams {
        normal,
        g_star_pa: g_star,
        kt_coeff: 8.0 * g_star * radius_m.sqrt(),
        mu: cfg.friction_apple_wall,
        r_star_m: radius_m,
        m_star_kg: mass_kg,
        g_twist_pa: 0.5 * g,
        plastic: plastic_params(cfg, normal.k, radius_m),
        apple_overlap_share: 1.0,
    }
}

/// Apple against an elastic wall material by the Hertz conversion (physics.md §2, see
/// [`super::materials`]): 1/E* = 1/E_a + (1 − ν_w²)/E_w, k = (4/3)·E*·√r; damping time combined
/// by compliance (or the restitution-derived one); 1/G* = (2−ν)/G_a + (2−ν_w)/G_w.
pub fn apple_elastic_wall_params(
    cfg: &ContactConfig,
    side: Side,
    v_clamped: f64,
    radius_m: f64,
    mass_kg: f64,
    wall: &ElasticWall,
) -> ContactParams {
    let a = wall_coefficients(cfg, side, v_clamped, radius_m);
    let e_a = modulus_from_wall_k(a.k, radius_m);
    let e_w = wall.plane_strain_modulus_pa();
    let e_star = 1.0 / (1.0 / e_a + 1.0 / e_w);
    let k = 4.0 / 3.0 * e_star * radius_m.sqrt();
    let a_apple = 2.0 / 3.0 * a.c / a.k;
    let a_mix = match wall.restitution_damping_time_s {
        Some(t) => t,
        None => (a_apple / e_a + wall.damping_time_s / e_w) / (1.0 / e_a + 1.0 / e_w),
    };
    let nu = cfg.poisson_ratio;
    let g_a = shear_modulus(e_a, nu);
    let g_w = shear_modulus(wall.youngs_modulus_pa, wall.poisson_ratio);
    let g_star = 1.0 / ((2.0 - nu) / g_a + (2.0 - wall.poisson_ratio) / g_w);
    ContactParams {
        normal: NormalParams {
            k,
            c: 1.5 * a_mix * k,
        },
        g_star_pa: g_star,
        kt_coeff: 8.0 * g_star * radius_m.sqrt(),
        mu: wall.friction,
        r_star_m: radius_m,
        m_star_kg: mass_kg,
        g_twist_pa: 1.0 / (1.0 / g_a + 1.0 / g_w),
        plastic: plastic_params(cfg, k, radius_m),
        apple_overlap_share: e_star / e_a,
    }
}

/// Apple–apple parameters by the Hertz conversion of physics.md §2 (steps 1–3):
/// E_i = 3k_i/(4√r_i), 1/E* = 1/E₁ + 1/E₂, k₁₂ = (4/3)E*√R*, A_i = (2/3)c_i/k_i,
/// A₁₂ = (A₁/E₁ + A₂/E₂)/(1/E₁ + 1/E₂), c₁₂ = (3/2)A₁₂k₁₂.
#[allow(clippy::too_many_arguments)]
pub fn apple_apple_params(
    cfg: &ContactConfig,
    side1: Side,
    side2: Side,
    v_clamped: f64,
    r1_m: f64,
    m1_kg: f64,
    r2_m: f64,
    m2_kg: f64,
) -> ContactParams {
    let w1 = wall_coefficients(cfg, side1, v_clamped, r1_m);
    let w2 = wall_coefficients(cfg, side2, v_clamped, r2_m);
    let e1 = modulus_from_wall_k(w1.k, r1_m);
    let e2 = modulus_from_wall_k(w2.k, r2_m);
    let e_star = 1.0 / (1.0 / e1 + 1.0 / e2);
    let r_star = r1_m * r2_m / (r1_m + r2_m);
    let k12 = 4.0 / 3.0 * e_star * r_star.sqrt();
    let a1 = 2.0 / 3.0 * w1.c / w1.k;
    let a2 = 2.0 / 3.0 * w2.c / w2.k;
    let a12 = (a1 / e1 + a2 / e2) / (1.0 / e1 + 1.0 / e2);
    let c12 = 1.5 * a12 * k12;
    let nu = cfg.poisson_ratio;
    let g1 = shear_modulus(e1, nu);
    let g2 = shear_modulus(e2, nu);
    let g_star = 1.0 / ((2.0 - nu) / g1 + (2.0 - nu) / g2);
    ContactParams {
        normal: NormalParams { k: k12, c: c12 },
        g_star_pa: g_star,
        kt_coeff: 8.0 * g_star * r_star.sqrt(),
        mu: cfg.friction_apple_apple,
        r_star_m: r_star,
        m_star_kg: m1_kg * m2_kg / (m1_kg + m2_kg),
        g_twist_pa: 1.0 / (1.0 / g1 + 1.0 / g2),
        plastic: plastic_params(cfg, k12, r_star),
        apple_overlap_share: 1.0,
    }
}

/// Kuwabara–Kono normal force at overlap `delta` (> 0) and rate `delta_dot` (> 0 approaching).
/// Returns (clipped force F ≥ 0, its damping part as actually applied, √δ).
#[inline(always)]
pub fn normal_force(p: NormalParams, delta: f64, delta_dot: f64) -> (f64, f64, f64) {
    let sd = delta.sqrt();
    let elastic = p.k * delta * sd;
    let damp = p.c * sd * delta_dot;
    let f = elastic + damp;
    if f > 0.0 {
        (f, damp, sd)
    } else {
        // Clipped: the force that acts is zero, so is the damping work it does.
        (0.0, -elastic, sd)
    }
}

/// Thornton elastic–plastic normal force (see [`super::plastic`]) at overlap `delta` and rate
/// `delta_dot`, updating the contact's history `st`; with `damped` the Kuwabara–Kono term
/// c·δ^{1/2}·δ̇ is added while the elastic–plastic force is positive (inside the dent, where
/// that force is zero, the surfaces do not touch and nothing acts) **(ours)**. Returns
/// (clipped force F ≥ 0, its damping part as actually applied, √δ).
#[inline]
pub fn normal_force_plastic(
    p: NormalParams,
    tp: &ThorntonParams,
    st: &mut PlasticState,
    damped: bool,
    delta: f64,
    delta_dot: f64,
) -> (f64, f64, f64) {
    let sd = delta.sqrt();
    let ep = st.force(tp, delta);
    if ep <= 0.0 || !damped {
        return (ep.max(0.0), 0.0, sd);
    }
    let damp = p.c * sd * delta_dot;
    let f = ep + damp;
    if f > 0.0 {
        (f, damp, sd)
    } else {
        (0.0, -ep, sd)
    }
}

/// Cundall–Strack tangential spring. `xi` is the stored spring displacement (m); it is rotated
/// into the plane normal to `n` (keeping its length), incremented by `v_t·dt`, and rescaled
/// so that |F_t| ≤ μ·F_n (sliding). Returns the tangential force on the first body.
#[inline(always)]
pub fn tangential_force(xi: &mut V3, n: V3, v_t: V3, dt: f64, k_t: f64, mu: f64, f_n: f64) -> V3 {
    rotate_spring(xi, n);
    tangential_force_rotated(xi, v_t, dt, k_t, mu, f_n)
}

/// The first part of [`tangential_force`]: rotate the stored spring `xi` into the plane normal
/// to `n`, preserving its magnitude (zero if it is parallel to `n`). It depends on nothing
/// else, so the world can do it for all contacts in a loop of its own (the divide–sqrt
/// chains of different contacts then overlap).
#[inline(always)]
pub fn rotate_spring(xi: &mut V3, n: V3) {
    let old2 = xi.norm_squared();
    if old2 > 0.0 {
        let proj = *xi - n * xi.dot(&n);
        let p2 = proj.norm_squared();
        *xi = if p2 > 0.0 {
            proj * (old2 / p2).sqrt()
        } else {
            V3::zeros()
        };
    }
}

/// The rest of [`tangential_force`] for a spring `xi` already rotated by [`rotate_spring`]:
/// increment by `v_t·dt`, Coulomb cap. Returns the tangential force on the first body.
#[inline(always)]
pub fn tangential_force_rotated(xi: &mut V3, v_t: V3, dt: f64, k_t: f64, mu: f64, f_n: f64) -> V3 {
    let f = tangential_trial(xi, v_t, dt, k_t);
    coulomb_cap(xi, f, k_t, mu, f_n)
}

/// The spring part of [`tangential_force_rotated`]: increment the (rotated) spring `xi` by
/// `v_t·dt` and return the trial force −k_t·ξ, before the Coulomb cap.
#[inline(always)]
pub fn tangential_trial(xi: &mut V3, v_t: V3, dt: f64, k_t: f64) -> V3 {
    *xi += v_t * dt;
    *xi * (-k_t)
}

/// The Coulomb cap of [`tangential_force_rotated`]: if the trial force `f` (= −k_t·ξ) exceeds
/// μ·F_n it is scaled back onto the cap and the spring `xi` set to match (sliding). Returns the
/// tangential force on the first body. It needs F_n, so the world runs it for all contacts in
/// a loop of its own after the normal forces (the sqrt–divide chains of different contacts
/// then overlap).
#[inline(always)]
pub fn coulomb_cap(xi: &mut V3, mut f: V3, k_t: f64, mu: f64, f_n: f64) -> V3 {
    let cap = mu * f_n;
    let f2 = f.norm_squared();
    if f2 > cap * cap {
        if f2 > 0.0 && k_t > 0.0 {
            let s = cap / f2.sqrt();
            f *= s;
            *xi = f * (-1.0 / k_t);
        } else {
            f = V3::zeros();
            *xi = V3::zeros();
        }
    }
    f
}

/// Constant-torque rolling resistance **(ours, simple model; off when μ_r = 0)**: a torque of
/// magnitude μ_r·F_n·R* opposing the relative rolling angular velocity `w_roll` (its part
/// tangent to the contact), capped at `max_torque` so that within one step it cannot reverse
/// the relative spin. Returns the torque on the first body.
#[inline]
pub fn rolling_torque(mu_r: f64, f_n: f64, r_star: f64, w_roll: V3, max_torque: f64) -> V3 {
    let w = w_roll.norm();
    if mu_r <= 0.0 || w <= 0.0 {
        return V3::zeros();
    }
    let m = (mu_r * f_n * r_star).min(max_torque);
    w_roll * (-m / w)
}
