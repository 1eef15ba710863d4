//! Physical validation of a scenario: every check names the key and the fix.
use super::error::{ScenarioError, Warning};
use super::model::{
    ContactConfig, DriveConfig, RestitutionSpec, Scenario, SideMode, WallName,
    DEFAULT_REORDER_EVERY_S,
};
use crate::physics::materials;

/// Random loose packing fraction of equal spheres used to estimate the volume a random fill
/// occupies **(ours: 0.58, inside the 0.55–0.60 range of random loose packing)**.
pub const LOOSE_PACKING_FRACTION: f64 = 0.58;

/// Explicit lists of this many apples or more are checked for an order that splits badly
/// between the threads of the parallel step: the step's default threshold, from which it runs
/// in parallel.
pub const ORDER_CHECK_FROM_APPLES: usize = crate::physics::world::DEFAULT_PARALLEL_MIN_APPLES;
/// Neighbours, for the order check: centres closer than this times the sum of the two radii
/// **(ours: a quarter diameter of gap, as in a lattice written with some room)**.
pub const ORDER_NEIGHBOUR_REACH: f64 = 1.25;
/// The order check warns when the two halves of the list (each thread of a two-thread step
/// takes a contiguous range of apple ids) part more than this share of the neighbour pairs
/// **(ours)**...
pub const POOR_SPLIT_SHARE: f64 = 0.05;
/// ...and more than this many times the share parted by the same apples sorted along the box's
/// longer horizontal side **(ours)**. A deep bin in layer order parts about as many pairs as one
/// in column order and is not warned about; a bed a few apples deep in layer order is.
pub const POOR_SPLIT_RATIO: f64 = 2.0;

/// Error when dt exceeds this fraction of the shortest expected contact time (physics.md §4).
pub const DT_ERROR_FRACTION: f64 = 1.0 / 10.0;
/// Warning when dt exceeds this fraction of the shortest expected contact time (physics.md §4).
pub const DT_WARNING_FRACTION: f64 = 1.0 / 20.0;

/// Check `s` for physical sense. Returns warnings for legal but doubtful settings, or the
/// first error found.
pub fn validate(s: &Scenario) -> Result<Vec<Warning>, ScenarioError> {
    let mut w = Vec::new();
    check_finite_all(s)?;
    if s.seed > i64::MAX as u64 {
        return Err(ScenarioError::new(
            "seed",
            format!("{} does not fit a TOML integer", s.seed),
            format!("use a seed between 0 and {}", i64::MAX),
        ));
    }
    if s.gravity_m_per_s2 < 0.0 {
        return Err(ScenarioError::new(
            "gravity_m_per_s2",
            format!("must not be negative (got {})", s.gravity_m_per_s2),
            "give the magnitude, e.g. 9.81; gravity points along −z",
        ));
    }
    check_time(s, &mut w)?;
    check_box(s, &mut w)?;
    check_drive(s)?;
    check_contact(&s.contact)?;
    check_apples(s, &mut w)?;
    check_dt_against_contact_time(s, &mut w)?;
    check_options(s, &mut w)?;
    Ok(w)
}

fn positive(key: &str, v: f64, fix: &str) -> Result<(), ScenarioError> {
    if v > 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must be greater than zero (got {v})"),
            fix,
        ))
    }
}

fn non_negative(key: &str, v: f64, fix: &str) -> Result<(), ScenarioError> {
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must not be negative (got {v})"),
            fix,
        ))
    }
}

fn check_time(s: &Scenario, w: &mut Vec<Warning>) -> Result<(), ScenarioError> {
    let t = &s.time;
    positive(
        "time.dt_s",
        t.dt_s,
        "use a positive time step, e.g. dt_s = 1e-4",
    )?;
    positive(
        "time.duration_s",
        t.duration_s,
        "give the shaking time in seconds, e.g. duration_s = 600 (or --duration-s)",
    )?;
    positive(
        "time.state_rate_hz",
        t.state_rate_hz,
        "give a positive output rate, e.g. state_rate_hz = 25",
    )?;
    if t.state_rate_hz > 1.0 / t.dt_s {
        return Err(ScenarioError::new(
            "time.state_rate_hz",
            format!(
                "{} Hz is more than one state per step (1/dt = {} Hz)",
                t.state_rate_hz,
                1.0 / t.dt_s
            ),
            format!("use at most {} Hz", 1.0 / t.dt_s),
        ));
    }
    let st = &t.settling;
    non_negative("time.settling.min_time_s", st.min_time_s, "use 0 or more")?;
    non_negative(
        "time.settling.max_time_s",
        st.max_time_s,
        "use 0 (no settling) or more",
    )?;
    if st.max_time_s < st.min_time_s {
        return Err(ScenarioError::new(
            "time.settling.max_time_s",
            format!(
                "{} s is before min_time_s = {} s",
                st.max_time_s, st.min_time_s
            ),
            "make max_time_s at least min_time_s",
        ));
    }
    positive(
        "time.settling.kinetic_energy_per_apple_j",
        st.kinetic_energy_per_apple_j,
        "give a positive threshold, e.g. 1e-5",
    )?;
    non_negative("time.settling.still_for_s", st.still_for_s, "use 0 or more")?;
    if s.apples.random.is_some() && st.max_time_s == 0.0 {
        w.push(Warning {
            key: "time.settling.max_time_s".into(),
            message: "a random fill with no settling time starts shaking while the apples are \
                      still falling in; give e.g. max_time_s = 10"
                .into(),
        });
    }
    Ok(())
}

fn check_box(s: &Scenario, w: &mut Vec<Warning>) -> Result<(), ScenarioError> {
    let b = &s.container;
    positive(
        "box.length_x_m",
        b.length_x_m,
        "give the inner floor length in m, e.g. 0.45",
    )?;
    positive(
        "box.width_y_m",
        b.width_y_m,
        "give the inner floor width in m, e.g. 0.45",
    )?;
    positive(
        "box.height_z_m",
        b.height_z_m,
        "give the inner height in m, e.g. 0.50",
    )?;
    let mut seen: Vec<WallName> = Vec::new();
    for (i, wall) in b.walls.iter().enumerate() {
        if seen.contains(wall) {
            return Err(ScenarioError::new(
                format!("box.walls[{i}]"),
                format!("wall `{}` is listed twice", wall_str(*wall)),
                "list each wall once",
            ));
        }
        seen.push(*wall);
    }
    if !b.walls.contains(&WallName::Floor) {
        w.push(Warning {
            key: "box.walls".into(),
            message: "the box has no floor: the apples will fall out; add \"floor\"".into(),
        });
    }
    if let Err(m) = materials::material(&s.contact, &b.material) {
        return Err(ScenarioError::new(
            "box.material",
            m,
            "use \"rigid\" (Plexiglas, the paper's box), a built-in material or one defined in \
             [contact.materials]",
        ));
    }
    for (wall, name) in &b.wall_materials {
        let key = format!("box.wall_materials.{}", wall_str(*wall));
        if let Err(m) = materials::material(&s.contact, name) {
            return Err(ScenarioError::new(
                key,
                m,
                "use \"rigid\", a built-in material or one defined in [contact.materials]",
            ));
        }
        if !b.walls.contains(wall) {
            w.push(Warning {
                key,
                message: format!(
                    "wall `{}` is not in box.walls, so its material has no effect",
                    wall_str(*wall)
                ),
            });
        }
    }
    Ok(())
}

fn wall_str(w: WallName) -> &'static str {
    match w {
        WallName::Floor => "floor",
        WallName::XMin => "x_min",
        WallName::XMax => "x_max",
        WallName::YMin => "y_min",
        WallName::YMax => "y_max",
        WallName::Lid => "lid",
    }
}

fn check_drive(s: &Scenario) -> Result<(), ScenarioError> {
    if let DriveConfig::Sine {
        axis,
        acceleration_amplitude_m_per_s2,
        displacement_amplitude_m,
        frequency_hz,
        ramp_up_s,
    } = &s.drive
    {
        if axis != "z" {
            return Err(ScenarioError::new(
                "drive.axis",
                format!("axis \"{axis}\" is not supported yet: only vertical shaking is"),
                "use axis = \"z\"",
            ));
        }
        positive(
            "drive.frequency_hz",
            *frequency_hz,
            "give the drive frequency in Hz, e.g. 4",
        )?;
        non_negative(
            "drive.ramp_up_s",
            *ramp_up_s,
            "use 0 (no ramp) or more, e.g. 1",
        )?;
        match (acceleration_amplitude_m_per_s2, displacement_amplitude_m) {
            (Some(_), Some(_)) => {
                return Err(ScenarioError::new(
                    "drive.acceleration_amplitude_m_per_s2",
                    "both acceleration_amplitude_m_per_s2 and displacement_amplitude_m are given",
                    "keep exactly one of them (A = a/(2πf)²)",
                ))
            }
            (None, None) => {
                return Err(ScenarioError::new(
                    "drive.acceleration_amplitude_m_per_s2",
                    "a sine drive needs an amplitude",
                    "give acceleration_amplitude_m_per_s2 (e.g. 12.56) or displacement_amplitude_m",
                ))
            }
            (Some(a), None) => positive(
                "drive.acceleration_amplitude_m_per_s2",
                *a,
                "give a positive amplitude, or use kind = \"none\" for no drive",
            )?,
            (None, Some(d)) => positive(
                "drive.displacement_amplitude_m",
                *d,
                "give a positive amplitude, or use kind = \"none\" for no drive",
            )?,
        }
    }
    Ok(())
}

fn check_contact(c: &ContactConfig) -> Result<(), ScenarioError> {
    let [lo, hi] = c.impact_speed_clamp_m_per_s;
    non_negative(
        "contact.impact_speed_clamp_m_per_s",
        lo,
        "give [low, high] in m/s, e.g. [0.2, 1.2]",
    )?;
    if lo >= hi {
        return Err(ScenarioError::new(
            "contact.impact_speed_clamp_m_per_s",
            format!("range [{lo}, {hi}] is inverted or empty"),
            "give [low, high] with low < high, e.g. [0.2, 1.2]",
        ));
    }
    non_negative(
        "contact.friction_apple_apple",
        c.friction_apple_apple,
        "use 0 (frictionless) or more; the paper's value is 0.27",
    )?;
    non_negative(
        "contact.friction_apple_wall",
        c.friction_apple_wall,
        "use 0 (frictionless) or more; the paper's value is 0.27",
    )?;
    if !(c.poisson_ratio > -1.0 && c.poisson_ratio < 0.5) {
        return Err(ScenarioError::new(
            "contact.poisson_ratio",
            format!("{} is outside (−1, 0.5)", c.poisson_ratio),
            "use a Poisson ratio strictly between −1 and 0.5, e.g. 0.3",
        ));
    }
    non_negative(
        "contact.rolling_resistance",
        c.rolling_resistance,
        "use 0 (off) or a small coefficient such as 0.03",
    )?;
    non_negative(
        "contact.peak_hysteresis_n",
        c.peak_hysteresis_n,
        "use 0 or more, e.g. 1",
    )?;
    if !(0.0..1.0).contains(&c.peak_hysteresis_fraction) {
        return Err(ScenarioError::new(
            "contact.peak_hysteresis_fraction",
            format!("{} is outside [0, 1)", c.peak_hysteresis_fraction),
            "use a fraction such as 0.05",
        ));
    }
    if !(c.max_overlap_fraction > 0.0 && c.max_overlap_fraction <= 1.0) {
        return Err(ScenarioError::new(
            "contact.max_overlap_fraction",
            format!("{} is outside (0, 1]", c.max_overlap_fraction),
            "use a fraction of the radius such as 0.25",
        ));
    }
    Ok(())
}

fn check_restitution(key: &str, r: &RestitutionSpec) -> Result<(), ScenarioError> {
    if !(r.coefficient > 0.0 && r.coefficient <= 1.0) {
        return Err(ScenarioError::new(
            format!("{key}.coefficient"),
            format!("{} is outside (0, 1]", r.coefficient),
            "give the measured rebound/impact speed ratio, e.g. coefficient = 0.6",
        ));
    }
    positive(
        &format!("{key}.reference_speed_m_per_s"),
        r.reference_speed_m_per_s,
        "give the impact speed of the measurement in m/s, e.g. 0.5",
    )
}

/// Issue-6 options: plastic law, restitution, rolling/twisting, materials; then resolve the
/// contact model once (the restitution solves) so that an unreachable e is reported here.
fn check_options(s: &Scenario, _w: &mut [Warning]) -> Result<(), ScenarioError> {
    let c = &s.contact;
    positive(
        "contact.plastic.yield_pressure_pa",
        c.plastic.yield_pressure_pa,
        "give the limiting contact pressure in Pa, e.g. 0.29e6",
    )?;
    non_negative(
        "contact.rolling_damping_ratio",
        c.rolling_damping_ratio,
        "use 0 (no rolling dashpot) or a ratio such as 0.3",
    )?;
    non_negative(
        "contact.twisting_resistance",
        c.twisting_resistance,
        "use 0 (off) or a coefficient such as 0.1",
    )?;
    if let Some(r) = &c.restitution_apple_apple {
        check_restitution("contact.restitution_apple_apple", r)?;
    }
    if let Some(r) = &c.restitution_apple_wall {
        check_restitution("contact.restitution_apple_wall", r)?;
    }
    for (name, m) in &c.materials {
        let key = |f: &str| format!("contact.materials.{name}.{f}");
        if name == materials::RIGID {
            return Err(ScenarioError::new(
                format!("contact.materials.{name}"),
                "\"rigid\" is reserved for the paper's rigid walls",
                "give the material another name",
            ));
        }
        positive(
            &key("youngs_modulus_pa"),
            m.youngs_modulus_pa,
            "give Young's modulus in Pa, e.g. 1e6 for a foam liner",
        )?;
        if !(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
            return Err(ScenarioError::new(
                key("poisson_ratio"),
                format!("{} is outside (−1, 0.5)", m.poisson_ratio),
                "use a Poisson ratio strictly between −1 and 0.5, e.g. 0.3",
            ));
        }
        non_negative(
            &key("friction"),
            m.friction,
            "use 0 (frictionless) or more, e.g. 0.4",
        )?;
        non_negative(
            &key("damping_time_s"),
            m.damping_time_s,
            "use 0 (elastic material) or a damping time A = (2/3)c/k in s",
        )?;
        if let Some(r) = &m.restitution {
            check_restitution(&key("restitution"), r)?;
        }
    }
    materials::resolve(s).map_err(|e| ScenarioError::new(e.key, e.message, e.fix))?;
    Ok(())
}

/// Radii of the apples of `s`: (smallest, largest), or `None` without apples.
fn radius_range(s: &Scenario) -> Option<(f64, f64)> {
    if let Some(r) = &s.apples.random {
        return Some((r.radius_min_m, r.radius_max_m));
    }
    let mut it = s.apples.explicit.iter().map(|a| a.radius_m);
    let first = it.next()?;
    Some(it.fold((first, first), |(lo, hi), r| (lo.min(r), hi.max(r))))
}

fn check_apples(s: &Scenario, w: &mut Vec<Warning>) -> Result<(), ScenarioError> {
    let a = &s.apples;
    positive(
        "apples.density_kg_per_m3",
        a.density_kg_per_m3,
        "give the flesh density, e.g. 800",
    )?;
    if let Some(v) = a.reorder_every_s {
        if !(v.is_finite() && v >= 0.0) {
            return Err(ScenarioError::new(
                "apples.reorder_every_s",
                format!("must be a finite number of seconds, 0 or more (got {v})"),
                format!(
                    "give a period in simulated seconds, e.g. {DEFAULT_REORDER_EVERY_S}, 0 to \
                     never renumber, or remove the key for the default"
                ),
            ));
        }
    }
    let b = &s.container;
    match (&a.random, a.explicit.is_empty()) {
        (Some(_), false) => {
            return Err(ScenarioError::new(
                "apples",
                "both [apples.random] and [[apples.explicit]] are given",
                "keep one of them",
            ))
        }
        (None, true) => {
            return Err(ScenarioError::new(
                "apples",
                "no apples: neither [apples.random] nor [[apples.explicit]] is given",
                "add [apples.random] with count, radius_min_m, radius_max_m, or a list of \
                 [[apples.explicit]]",
            ))
        }
        (Some(r), true) => {
            if r.count == 0 {
                return Err(ScenarioError::new(
                    "apples.random.count",
                    "must be at least 1 (got 0)",
                    "give the number of apples, e.g. count = 83",
                ));
            }
            positive(
                "apples.random.radius_min_m",
                r.radius_min_m,
                "give a radius in m, e.g. 0.0368",
            )?;
            positive(
                "apples.random.radius_max_m",
                r.radius_max_m,
                "give a radius in m, e.g. 0.0388",
            )?;
            if r.radius_min_m > r.radius_max_m {
                return Err(ScenarioError::new(
                    "apples.random.radius_min_m",
                    format!(
                        "radius_min_m = {} is larger than radius_max_m = {}",
                        r.radius_min_m, r.radius_max_m
                    ),
                    "swap them or make radius_min_m ≤ radius_max_m",
                ));
            }
            let d = 2.0 * r.radius_max_m;
            for (key, len) in [
                ("box.length_x_m", b.length_x_m),
                ("box.width_y_m", b.width_y_m),
                ("box.height_z_m", b.height_z_m),
            ] {
                if len < d {
                    return Err(ScenarioError::new(
                        key,
                        format!("{len} m is smaller than the largest apple diameter {d} m"),
                        "make the box larger or the apples smaller",
                    ));
                }
            }
            // Mean sphere volume for radii uniform in [a, b]: (4/3)π(a+b)(a²+b²)/4.
            let (ra, rb) = (r.radius_min_m, r.radius_max_m);
            let mean_v = 4.0 / 3.0 * std::f64::consts::PI * (ra + rb) * (ra * ra + rb * rb) / 4.0;
            let solid = mean_v * f64::from(r.count);
            let needed = solid / LOOSE_PACKING_FRACTION;
            let box_v = b.length_x_m * b.width_y_m * b.height_z_m;
            let fill_height = needed / (b.length_x_m * b.width_y_m);
            if needed > box_v {
                return Err(ScenarioError::new(
                    "apples.random.count",
                    format!(
                        "{} apples do not fit: at a loose packing fraction of {} they need \
                         {:.4} m³ (a fill {:.3} m high) but the box holds {:.4} m³ ({} m high)",
                        r.count, LOOSE_PACKING_FRACTION, needed, fill_height, box_v, b.height_z_m
                    ),
                    format!(
                        "use at most {} apples or a larger box",
                        (box_v * LOOSE_PACKING_FRACTION / mean_v).floor()
                    ),
                ));
            }
            // (ours) Warn when less than one apple diameter of headroom is left above the fill.
            if fill_height > b.height_z_m - d {
                w.push(Warning {
                    key: "apples.random.count".into(),
                    message: format!(
                        "the fill is estimated {fill_height:.3} m high in a box {} m high, \
                         less than one apple diameter ({d} m) of headroom: apples may spill \
                         over the top when shaken",
                        b.height_z_m
                    ),
                });
            }
        }
        (None, false) => check_explicit(s, w)?,
    }
    Ok(())
}

fn check_explicit(s: &Scenario, w: &mut Vec<Warning>) -> Result<(), ScenarioError> {
    let b = &s.container;
    let has = |w: WallName| b.walls.contains(&w);
    for (i, a) in s.apples.explicit.iter().enumerate() {
        let key = |f: &str| format!("apples.explicit[{i}].{f}");
        positive(
            &key("radius_m"),
            a.radius_m,
            "give a radius in m, e.g. 0.0378",
        )?;
        let [x, y, z] = a.position_m;
        let r = a.radius_m;
        let (hx, hy) = (b.length_x_m / 2.0, b.width_y_m / 2.0);
        let outside = (has(WallName::XMin) && x - r < -hx)
            || (has(WallName::XMax) && x + r > hx)
            || (has(WallName::YMin) && y - r < -hy)
            || (has(WallName::YMax) && y + r > hy)
            || (has(WallName::Floor) && z - r < 0.0)
            || (has(WallName::Lid) && z + r > b.height_z_m);
        if outside {
            return Err(ScenarioError::new(
                key("position_m"),
                format!(
                    "apple {i} at [{x}, {y}, {z}] m with radius {r} m is not inside the box \
                     (x in ±{hx}, y in ±{hy}, z from 0{})",
                    if has(WallName::Lid) {
                        format!(" to {}", b.height_z_m)
                    } else {
                        String::new()
                    }
                ),
                "move the apple so that the whole sphere is inside the walls",
            ));
        }
    }
    let apples = &s.apples.explicit;
    let n = apples.len();
    // The order check: which half of the list each apple is in, and which half of the same
    // apples sorted along the longer horizontal side (ties by position in the list).
    let along = usize::from(b.width_y_m > b.length_x_m);
    let mut sorted: Vec<usize> = (0..n).collect();
    sorted.sort_by(|&i, &j| apples[i].position_m[along].total_cmp(&apples[j].position_m[along]));
    let mut first_sorted = vec![false; n];
    for &i in &sorted[..n / 2] {
        first_sorted[i] = true;
    }
    let (mut near, mut parted, mut parted_sorted) = (0usize, 0usize, 0usize);
    for i in 0..n {
        for j in i + 1..n {
            let (p, q) = (apples[i].position_m, apples[j].position_m);
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            let sum = apples[i].radius_m + apples[j].radius_m;
            if d < ORDER_NEIGHBOUR_REACH * sum {
                near += 1;
                parted += usize::from((i < n / 2) != (j < n / 2));
                parted_sorted += usize::from(first_sorted[i] != first_sorted[j]);
            }
            if d < sum {
                return Err(ScenarioError::new(
                    format!("apples.explicit[{j}].position_m"),
                    format!(
                        "apples {i} and {j} overlap by {:.6} m (centres {d:.6} m apart, radii sum \
                         {sum:.6} m)",
                        sum - d
                    ),
                    format!("move apple {i} or {j} apart"),
                ));
            }
        }
    }
    // With the step's renumbering on, the list's order lasts only until the first
    // renumbering, one period into the run.
    if s.apples.reorder_period_s().is_none() {
        if let Some(warning) = order_warning(n, near, parted, parted_sorted, along) {
            w.push(warning);
        }
    }
    Ok(())
}

/// The warning for an explicit list of `n` apples whose two halves part `parted` of its `near`
/// neighbour pairs, against `parted_sorted` for the list sorted along axis `along` (0 = x,
/// 1 = y); see [`POOR_SPLIT_SHARE`] and [`POOR_SPLIT_RATIO`].
fn order_warning(
    n: usize,
    near: usize,
    parted: usize,
    parted_sorted: usize,
    along: usize,
) -> Option<Warning> {
    let share = |k: usize| k as f64 / near as f64;
    let poor = n >= ORDER_CHECK_FROM_APPLES
        && near > 0
        && share(parted) > POOR_SPLIT_SHARE
        && parted as f64 > POOR_SPLIT_RATIO * parted_sorted as f64;
    let axis = ["x", "y"][along];
    poor.then(|| Warning {
        key: "apples.explicit".into(),
        message: format!(
            "{n} apples are listed in an order that splits badly between the threads of the \
             parallel step (used from {ORDER_CHECK_FROM_APPLES} apples; each thread takes a \
             range of the list): {:.1} % of the neighbouring pairs have one apple in each half \
             of the list, against {:.1} % for the same apples sorted by {axis}, the box's \
             longer side. The results do not depend on the number of threads, but two \
             threads may be no faster than one; for speed, list the apples sorted by {axis}, \
             or let the step renumber them (remove `apples.reorder_every_s = 0`)",
            100.0 * share(parted),
            100.0 * share(parted_sorted)
        ),
    })
}

/// Shortest expected contact time (s) of the scenario: undamped Hertz,
/// t = 3.22·(m*/k)^{2/5}·v^{-1/5} (physics.md §2), at the upper clamp speed, with the stiffest
/// side in use, over apple–wall and apple–apple pairs of the smallest and largest apples.
/// `None` when the scenario has no apples or a stiffness regression gives k ≤ 0 there.
pub fn shortest_contact_time_s(s: &Scenario) -> Option<f64> {
    let (r_lo, r_hi) = radius_range(s)?;
    let c = &s.contact;
    let v = c.impact_speed_clamp_m_per_s[1];
    let k_wall = |r_m: f64| -> f64 {
        let r_mm = r_m * 1e3;
        let red = c.stiffness_red_k.eval(v, r_mm);
        let green = c.stiffness_green_k.eval(v, r_mm);
        match c.side {
            SideMode::Average => 0.5 * (red + green),
            SideMode::Red => red,
            SideMode::Green => green,
            SideMode::BlushHemisphere => red.max(green),
        }
    };
    let mass =
        |r_m: f64| s.apples.density_kg_per_m3 * 4.0 / 3.0 * std::f64::consts::PI * r_m.powi(3);
    let hertz_t = |m_star: f64, k: f64| 3.22 * (m_star / k).powf(0.4) * v.powf(-0.2);
    let radii = [r_lo, r_hi];
    let mut best = f64::INFINITY;
    for &r in &radii {
        let k = k_wall(r);
        if k <= 0.0 {
            return None;
        }
        best = best.min(hertz_t(mass(r), k));
    }
    for &r1 in &radii {
        for &r2 in &radii {
            // Hertz conversion (physics.md §2): E_i = 3k_i/(4√r_i), 1/E* = 1/E₁ + 1/E₂.
            let e1 = 3.0 * k_wall(r1) / (4.0 * r1.sqrt());
            let e2 = 3.0 * k_wall(r2) / (4.0 * r2.sqrt());
            let e_star = 1.0 / (1.0 / e1 + 1.0 / e2);
            let r_star = r1 * r2 / (r1 + r2);
            let k12 = 4.0 / 3.0 * e_star * r_star.sqrt();
            let (m1, m2) = (mass(r1), mass(r2));
            best = best.min(hertz_t(m1 * m2 / (m1 + m2), k12));
        }
    }
    Some(best)
}

fn check_dt_against_contact_time(s: &Scenario, w: &mut Vec<Warning>) -> Result<(), ScenarioError> {
    let Some(tc) = shortest_contact_time_s(s) else {
        return Err(ScenarioError::new(
            "contact.stiffness_red_k",
            "the stiffness regressions give k ≤ 0 for these apples at the upper clamp speed",
            "check the regression coefficients and contact.impact_speed_clamp_m_per_s",
        ));
    };
    let dt = s.time.dt_s;
    if dt > DT_ERROR_FRACTION * tc {
        return Err(ScenarioError::new(
            "time.dt_s",
            format!("{dt} s is more than 1/10 of the shortest expected contact time {tc:.3e} s"),
            format!(
                "use dt_s ≤ {:.2e} (1/20 of the contact time; default 1e-4)",
                DT_WARNING_FRACTION * tc
            ),
        ));
    }
    if dt > DT_WARNING_FRACTION * tc {
        w.push(Warning {
            key: "time.dt_s".into(),
            message: format!(
                "{dt} s is more than 1/20 of the shortest expected contact time {tc:.3e} s; \
                 peak forces lose accuracy (about 0.4 % per 1e-4 s); consider dt_s ≤ {:.2e}",
                DT_WARNING_FRACTION * tc
            ),
        });
    }
    Ok(())
}

/// Every floating-point value of the scenario must be finite.
fn check_finite_all(s: &Scenario) -> Result<(), ScenarioError> {
    let mut vals: Vec<(String, f64)> = vec![
        ("gravity_m_per_s2".into(), s.gravity_m_per_s2),
        ("time.dt_s".into(), s.time.dt_s),
        ("time.duration_s".into(), s.time.duration_s),
        ("time.state_rate_hz".into(), s.time.state_rate_hz),
        (
            "time.settling.min_time_s".into(),
            s.time.settling.min_time_s,
        ),
        (
            "time.settling.max_time_s".into(),
            s.time.settling.max_time_s,
        ),
        (
            "time.settling.kinetic_energy_per_apple_j".into(),
            s.time.settling.kinetic_energy_per_apple_j,
        ),
        (
            "time.settling.still_for_s".into(),
            s.time.settling.still_for_s,
        ),
        ("box.length_x_m".into(), s.container.length_x_m),
        ("box.width_y_m".into(), s.container.width_y_m),
        ("box.height_z_m".into(), s.container.height_z_m),
        (
            "apples.density_kg_per_m3".into(),
            s.apples.density_kg_per_m3,
        ),
    ];
    if let DriveConfig::Sine {
        acceleration_amplitude_m_per_s2,
        displacement_amplitude_m,
        frequency_hz,
        ramp_up_s,
        ..
    } = &s.drive
    {
        if let Some(a) = acceleration_amplitude_m_per_s2 {
            vals.push(("drive.acceleration_amplitude_m_per_s2".into(), *a));
        }
        if let Some(d) = displacement_amplitude_m {
            vals.push(("drive.displacement_amplitude_m".into(), *d));
        }
        vals.push(("drive.frequency_hz".into(), *frequency_hz));
        vals.push(("drive.ramp_up_s".into(), *ramp_up_s));
    }
    if let Some(r) = &s.apples.random {
        vals.push(("apples.random.radius_min_m".into(), r.radius_min_m));
        vals.push(("apples.random.radius_max_m".into(), r.radius_max_m));
    }
    for (i, a) in s.apples.explicit.iter().enumerate() {
        for (f, arr) in [
            ("position_m", a.position_m),
            ("velocity_m_per_s", a.velocity_m_per_s),
            ("angular_velocity_rad_per_s", a.angular_velocity_rad_per_s),
        ] {
            for (j, v) in arr.iter().enumerate() {
                vals.push((format!("apples.explicit[{i}].{f}[{j}]"), *v));
            }
        }
        vals.push((format!("apples.explicit[{i}].radius_m"), a.radius_m));
    }
    let c = &s.contact;
    for (name, r) in [
        ("damping_c", c.damping_c),
        ("stiffness_red_k", c.stiffness_red_k),
        ("stiffness_green_k", c.stiffness_green_k),
    ] {
        vals.push((format!("contact.{name}.constant"), r.constant));
        vals.push((format!("contact.{name}.per_speed"), r.per_speed));
        vals.push((format!("contact.{name}.per_radius_mm"), r.per_radius_mm));
    }
    for (j, v) in c.impact_speed_clamp_m_per_s.iter().enumerate() {
        vals.push((format!("contact.impact_speed_clamp_m_per_s[{j}]"), *v));
    }
    for (name, v) in [
        ("friction_apple_apple", c.friction_apple_apple),
        ("friction_apple_wall", c.friction_apple_wall),
        ("poisson_ratio", c.poisson_ratio),
        ("rolling_resistance", c.rolling_resistance),
        ("peak_hysteresis_n", c.peak_hysteresis_n),
        ("peak_hysteresis_fraction", c.peak_hysteresis_fraction),
        ("max_overlap_fraction", c.max_overlap_fraction),
        ("rolling_damping_ratio", c.rolling_damping_ratio),
        ("twisting_resistance", c.twisting_resistance),
        ("plastic.yield_pressure_pa", c.plastic.yield_pressure_pa),
    ] {
        vals.push((format!("contact.{name}"), v));
    }
    for (name, r) in [
        ("restitution_apple_apple", &c.restitution_apple_apple),
        ("restitution_apple_wall", &c.restitution_apple_wall),
    ] {
        if let Some(r) = r {
            vals.push((format!("contact.{name}.coefficient"), r.coefficient));
            vals.push((
                format!("contact.{name}.reference_speed_m_per_s"),
                r.reference_speed_m_per_s,
            ));
        }
    }
    for (name, m) in &c.materials {
        let k = |f: &str| format!("contact.materials.{name}.{f}");
        vals.push((k("youngs_modulus_pa"), m.youngs_modulus_pa));
        vals.push((k("poisson_ratio"), m.poisson_ratio));
        vals.push((k("friction"), m.friction));
        vals.push((k("damping_time_s"), m.damping_time_s));
        if let Some(r) = &m.restitution {
            vals.push((k("restitution.coefficient"), r.coefficient));
            vals.push((
                k("restitution.reference_speed_m_per_s"),
                r.reference_speed_m_per_s,
            ));
        }
    }
    for (key, v) in vals {
        if !v.is_finite() {
            return Err(ScenarioError::new(
                key,
                format!("{v} is not a finite number"),
                "give a finite value (nan and inf are not allowed)",
            ));
        }
    }
    Ok(())
}
