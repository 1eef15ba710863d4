//! Physics checks of the DEM core against closed-form results and independent integrations
//! written here (never against numbers produced by the simulator itself).
use fruitdem_sim::physics::grid::{brute_force_pairs, NeighbourList};
use fruitdem_sim::physics::{Drive, World, V3};
use fruitdem_sim::run::{initial_apples, run, RunControl};
use fruitdem_sim::scenario::*;
use fruitdem_sim::sink::{LogMessage, VecSink};
use proptest::prelude::*;
use std::f64::consts::PI;

mod common;
use common::{apple, assert_close, mass, rk4_step, scenario, wall_k_c, G, R};

fn base_scenario(apples: Vec<ExplicitApple>, dt: f64, duration: f64) -> Scenario {
    scenario(apples, dt, duration, G)
}

/// Result of one impact.
#[derive(Debug, Clone, Copy)]
struct Impact {
    peak_force_n: f64,
    time_to_peak_s: f64,
    duration_s: f64,
    restitution: f64,
    max_overlap_m: f64,
    /// Time from first touch until the (clipped) force first returns to zero after the peak.
    force_duration_s: f64,
}

/// Independent reference: RK4 of m·δ̈ = −max(0, k δ^1.5 + c δ^0.5 δ̇) + m·g_toward (δ the
/// overlap, positive into the wall; `g_toward` the body force pushing into contact), from δ = 0
/// with δ̇ = v until δ returns to 0.
fn rk4_impact(m: f64, k: f64, c: f64, v: f64, g_toward: f64, dt: f64) -> Impact {
    let force = |d: f64, dd: f64| {
        if d <= 0.0 {
            0.0
        } else {
            (k * d.powf(1.5) + c * d.sqrt() * dd).max(0.0)
        }
    };
    let acc = |d: f64, dd: f64| -force(d, dd) / m + g_toward;
    let (mut d, mut dd, mut t) = (0.0_f64, v, 0.0_f64);
    let (mut fmax, mut tpeak, mut dmax) = (0.0_f64, 0.0, 0.0_f64);
    let mut t_force_zero = None;
    loop {
        let (nd, ndd) = rk4_step(d, dd, dt, acc);
        t += dt;
        if nd <= 0.0 {
            // Linear interpolation of the crossing.
            let frac = d / (d - nd);
            let vcross = dd + frac * (ndd - dd);
            return Impact {
                peak_force_n: fmax,
                time_to_peak_s: tpeak,
                duration_s: t - dt + frac * dt,
                restitution: -vcross / v,
                max_overlap_m: dmax,
                force_duration_s: t_force_zero.unwrap_or(t - dt + frac * dt),
            };
        }
        d = nd;
        dd = ndd;
        let f = force(d, dd);
        if f == 0.0 && fmax > 0.0 && t_force_zero.is_none() {
            t_force_zero = Some(t);
        }
        if f > fmax {
            fmax = f;
            tpeak = t;
        }
        dmax = dmax.max(d);
    }
}

/// Simulated impact via the World API: apple 0 against the floor (wall = true) or against
/// apple 1 (head-on along x). Returns the impact as measured from the events and velocities.
fn sim_impact(s: &Scenario, head_on: bool) -> Impact {
    let apples = initial_apples(s).unwrap();
    let mut w = World::new(s, &apples);
    let (mut begin_t, mut peak_t, mut peak_f) = (None, 0.0, 0.0);
    let mut t_force_zero = None;
    let weight = w.mass[0] * s.gravity_m_per_s2;
    let v_in = if head_on {
        (w.vel[0] - w.vel[1]).norm()
    } else {
        -w.vel[0].z
    };
    for _ in 0..1_000_000 {
        w.step().unwrap();
        // Contact force on apple 0 = total force minus its weight (exactly zero when clipped).
        let contact_force = (w.force[0] + V3::new(0.0, 0.0, weight)).norm();
        if peak_f > 0.0 && contact_force == 0.0 && t_force_zero.is_none() {
            t_force_zero = Some(w.time_s);
        }
        for m in w.events.drain(..) {
            match m {
                LogMessage::Begin(b) => begin_t = Some(b.time_s),
                LogMessage::Peak(p) => {
                    peak_t = p.time_s;
                    peak_f = p.force_n;
                }
                LogMessage::End(e) => {
                    let v_out = if head_on {
                        (w.vel[1] - w.vel[0]).x
                    } else {
                        w.vel[0].z
                    };
                    let b = begin_t.expect("begin before end");
                    return Impact {
                        peak_force_n: peak_f,
                        time_to_peak_s: peak_t - b,
                        duration_s: e.duration_s,
                        restitution: v_out / v_in,
                        max_overlap_m: e.max_overlap_m,
                        force_duration_s: t_force_zero.unwrap_or(e.time_s) - b,
                    };
                }
                _ => {}
            }
        }
    }
    panic!("contact did not end");
}

fn drop_scenario(v: f64, dt: f64) -> Scenario {
    // Bottom exactly at the floor: the first step has δ > 0 at speed v (plus g·dt).
    base_scenario(vec![apple([0.0, 0.0, R], [0.0, 0.0, -v], R)], dt, 0.05)
}

#[test]
fn drop_on_floor_matches_fine_rk4() {
    let m = mass(R);
    for v in [0.3, 0.5, 0.8, 1.0] {
        let (k, c) = wall_k_c(v, R);
        let reference = rk4_impact(m, k, c, v, G, 1e-7);
        let sim = sim_impact(&drop_scenario(v, 1e-6), false);
        assert_close("peak force", sim.peak_force_n, reference.peak_force_n, 5e-3);
        assert_close(
            "time to peak",
            sim.time_to_peak_s,
            reference.time_to_peak_s,
            5e-3,
        );
        assert_close("duration", sim.duration_s, reference.duration_s, 5e-3);
        assert_close(
            "force duration",
            sim.force_duration_s,
            reference.force_duration_s,
            5e-3,
        );
        assert_close("restitution", sim.restitution, reference.restitution, 5e-3);
        // At the default dt = 1e-4 s the peak force is still within 0.5 % (physics.md §4).
        let coarse = sim_impact(&drop_scenario(v, 1e-4), false);
        assert_close(
            "peak force dt=1e-4",
            coarse.peak_force_n,
            reference.peak_force_n,
            5e-3,
        );
    }
}

#[test]
fn drop_at_half_metre_per_second_matches_physics_md_checks() {
    // physics.md §2: ~44 N, ~2.6 ms to peak, ~6 ms contact, e ≈ 0.69 ("about": 5 %).
    // "Contact" there is the time the (clipped) force acts; the overlap itself closes ~0.7 ms
    // later (the surface is free while the force is clipped), which is our End time.
    let sim = sim_impact(&drop_scenario(0.5, 1e-6), false);
    assert_close("peak force", sim.peak_force_n, 44.0, 0.05);
    assert_close("time to peak", sim.time_to_peak_s, 2.6e-3, 0.05);
    assert_close("force duration", sim.force_duration_s, 6.0e-3, 0.05);
    assert!(sim.duration_s > sim.force_duration_s);
    assert_close("restitution", sim.restitution, 0.69, 0.05);
}

#[test]
fn undamped_drop_matches_hertz_closed_form() {
    for v in [0.3, 0.5, 1.0] {
        let mut s = drop_scenario(v, 1e-6);
        s.gravity_m_per_s2 = 0.0;
        s.contact.damping_c = Regression {
            constant: 0.0,
            per_speed: 0.0,
            per_radius_mm: 0.0,
        };
        let (k, _) = wall_k_c(v, R);
        let m = mass(R);
        let sim = sim_impact(&s, false);
        let dmax = (5.0 * m * v * v / (4.0 * k)).powf(0.4);
        // 3.22 is the rounded coefficient of the closed form (exact 3.2180...): 0.2 %.
        let tc = 3.22 * (m / k).powf(0.4) * v.powf(-0.2);
        assert_close("max overlap", sim.max_overlap_m, dmax, 1e-3);
        assert_close("contact time", sim.duration_s, tc, 2e-3);
        assert_close("restitution", sim.restitution, 1.0, 1e-3);
    }
}

/// First-order coefficient of the viscoelastic restitution series, computed here from the
/// undamped Hertz collision: 1 − e ≈ C₁·β·v^{1/5} with β = (3/2)·A·(k/m)^{2/5}, A = 2c/(3k),
/// C₁ = (5/4)^{3/5}·∫₀¹ 2u^{1/2}(1 − u^{5/2})^{1/2} du (Ramírez et al. 1999 quote 1.15344).
fn restitution_c1() -> f64 {
    let n = 200_000;
    let mut s = 0.0;
    for i in 0..n {
        // midpoint rule in s = u^{5/2}: ∫ (2/5)s^{-2/5}(1−s)^{1/2} ds, singular endpoint handled
        // by substituting s = x^{5/3}: ds = (5/3)x^{2/3}dx, s^{-2/5} = x^{-2/3}.
        let x = (i as f64 + 0.5) / n as f64;
        let sv = x.powf(5.0 / 3.0);
        s += (2.0 / 5.0) * (5.0 / 3.0) * (1.0 - sv).sqrt() / n as f64;
    }
    2.0 * s * 1.25_f64.powf(0.6)
}

#[test]
fn restitution_follows_viscoelastic_series() {
    let c1 = restitution_c1();
    assert!((c1 - 1.15344).abs() < 2e-4, "C1 = {c1}");
    let m = mass(R);
    // Weak damping (c scaled by 1/100): the series is accurate to O(β²) ≈ 1e-5; 0.05 %.
    for v in [0.3, 0.8] {
        let mut s = drop_scenario(v, 1e-6);
        s.gravity_m_per_s2 = 0.0;
        let d = &mut s.contact.damping_c;
        d.constant *= 0.01;
        d.per_speed *= 0.01;
        d.per_radius_mm *= 0.01;
        let (k, c) = wall_k_c(v, R);
        let beta = 1.5 * (2.0 * 0.01 * c / (3.0 * k)) * (k / m).powf(0.4);
        let e_series = 1.0 - c1 * beta * v.powf(0.2);
        let sim = sim_impact(&s, false);
        assert_close(
            "restitution (weak damping)",
            sim.restitution,
            e_series,
            5e-4,
        );
    }
    // The paper's damping: β·v^{1/5} ≈ 0.35, far outside the small-parameter regime; the
    // two-term series (C₂ = 0.79826, Ramírez et al. 1999) is only an approximation: 3 %.
    for v in [0.5, 1.0] {
        let mut s = drop_scenario(v, 1e-6);
        s.gravity_m_per_s2 = 0.0; // the series is for a free two-body collision
        let (k, c) = wall_k_c(v, R);
        let x = 1.5 * (2.0 * c / (3.0 * k)) * (k / m).powf(0.4) * v.powf(0.2);
        let e2 = 1.0 - c1 * x + 0.79826 * x * x;
        let sim = sim_impact(&s, false);
        assert_close("restitution (paper damping)", sim.restitution, e2, 0.03);
    }
}

#[test]
fn head_on_apple_apple_matches_hertz_conversion() {
    for v in [0.3, 0.5, 1.0] {
        let r1 = R;
        let r2 = 0.0370;
        let mut s = base_scenario(
            vec![
                apple([-r1, 0.0, 0.2], [0.5 * v, 0.0, 0.0], r1),
                apple([r2, 0.0, 0.2], [-0.5 * v, 0.0, 0.0], r2),
            ],
            1e-6,
            0.05,
        );
        s.gravity_m_per_s2 = 0.0;
        // Hertz conversion, physics.md §2 steps 1–3, written out here.
        let (k1, c1) = wall_k_c(v, r1);
        let (k2, c2) = wall_k_c(v, r2);
        let e1 = 3.0 * k1 / (4.0 * r1.sqrt());
        let e2 = 3.0 * k2 / (4.0 * r2.sqrt());
        let es = 1.0 / (1.0 / e1 + 1.0 / e2);
        let rs = r1 * r2 / (r1 + r2);
        let k12 = 4.0 / 3.0 * es * rs.sqrt();
        let a1 = 2.0 / 3.0 * c1 / k1;
        let a2 = 2.0 / 3.0 * c2 / k2;
        let a12 = (a1 / e1 + a2 / e2) / (1.0 / e1 + 1.0 / e2);
        let c12 = 1.5 * a12 * k12;
        let (m1, m2) = (mass(r1), mass(r2));
        let ms = m1 * m2 / (m1 + m2);
        let reference = rk4_impact(ms, k12, c12, v, 0.0, 1e-7);
        let sim = sim_impact(&s, true);
        assert_close("peak force", sim.peak_force_n, reference.peak_force_n, 5e-3);
        assert_close(
            "time to peak",
            sim.time_to_peak_s,
            reference.time_to_peak_s,
            5e-3,
        );
        assert_close("duration", sim.duration_s, reference.duration_s, 5e-3);
        assert_close("restitution", sim.restitution, reference.restitution, 5e-3);
        // Undamped Hertz δ_max for the pair as a closed-form cross-check (damping lowers it).
        let dmax_el = (5.0 * ms * v * v / (4.0 * k12)).powf(0.4);
        assert!(sim.max_overlap_m < dmax_el && sim.max_overlap_m > 0.8 * dmax_el);
    }
}

#[test]
fn equal_apples_get_0354_of_wall_parameters() {
    let v = 0.5;
    let s = base_scenario(
        vec![
            apple([-R, 0.0, 0.2], [0.5 * v, 0.0, 0.0], R),
            apple([R, 0.0, 0.2], [-0.5 * v, 0.0, 0.0], R),
        ],
        1e-5,
        0.01,
    );
    let mut s = s;
    s.gravity_m_per_s2 = 0.0;
    let apples = initial_apples(&s).unwrap();
    let mut w = World::new(&s, &apples);
    w.step().unwrap();
    let b = w
        .events
        .iter()
        .find_map(|m| match m {
            LogMessage::Begin(b) => Some(*b),
            _ => None,
        })
        .expect("contact on first step");
    let (kw, cw) = wall_k_c(b.impact_speed_clamped_m_per_s, R);
    let f = 1.0 / (2.0 * 2.0_f64.sqrt()); // 0.35355
    assert_close("k ratio", b.k_n_per_m1_5 / kw, f, 1e-9);
    assert_close("c ratio", b.c_kg_per_m0_5_s / cw, f, 1e-9);
    assert_close("R*", b.effective_radius_m, R / 2.0, 1e-12);
    assert_close("m*", b.effective_mass_kg, mass(R) / 2.0, 1e-12);
}

#[test]
fn energy_is_conserved_without_damping_and_friction() {
    // 1,000 bounces of a frictionless, undamped apple from 1 mm; velocity Verlet at 1e-4 s.
    // Bound (stated before running): total energy within 0.1 % of the initial energy at every
    // flight phase step, over the whole run.
    let h = 1e-3;
    let mut s = base_scenario(vec![apple([0.0, 0.0, R + h], [0.0; 3], R)], 1e-4, 100.0);
    s.contact.damping_c = Regression {
        constant: 0.0,
        per_speed: 0.0,
        per_radius_mm: 0.0,
    };
    s.contact.friction_apple_wall = 0.0;
    let apples = initial_apples(&s).unwrap();
    let mut w = World::new(&s, &apples);
    let m = w.mass[0];
    let e0 = m * G * (R + h);
    let mut bounces = 0;
    let mut worst: f64 = 0.0;
    while bounces < 1000 {
        w.step().unwrap();
        for msg in w.events.drain(..) {
            if let LogMessage::End(_) = msg {
                bounces += 1;
            }
        }
        assert!(w.time_s < 60.0, "too few bounces: {bounces}");
        if w.open_contact_count() == 0 {
            let e = 0.5 * m * w.vel[0].norm_squared() + m * G * w.pos[0].z;
            worst = worst.max(((e - e0) / e0).abs());
        }
    }
    assert!(worst < 1e-3, "energy drift {worst:.3e}");
}

#[test]
fn sliding_sphere_rolls_at_five_sevenths() {
    let v0 = 1.0;
    // Start at the static overlap δ = (mg/k)^{2/3}, k at the clamped v₀ = 0.2 m/s.
    let (k, _) = wall_k_c(0.2, R);
    let m = mass(R);
    let d_eq = (m * G / k).powf(2.0 / 3.0);
    let mut s = base_scenario(
        vec![apple([0.0, 0.0, R - d_eq], [v0, 0.0, 0.0], R)],
        1e-4,
        1.0,
    );
    s.container.walls = vec![WallName::Floor];
    let apples = initial_apples(&s).unwrap();
    let mut w = World::new(&s, &apples);
    // Rigid-body theory: sliding ends at t = 2v₀/(7μg) ≈ 0.108 s; run 0.5 s.
    while w.time_s < 0.5 {
        w.step().unwrap();
    }
    assert_close("rolling speed", w.vel[0].x, 5.0 / 7.0 * v0, 5e-3);
    // Rolling without slipping: ω_y·R = v_x.
    assert_close("spin", w.omega[0].y * R, w.vel[0].x, 5e-3);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn neighbour_grid_equals_brute_force(
        pts in proptest::collection::vec(
            ((-0.3f64..0.3), (-0.3f64..0.3), (0.0f64..0.6), (0.01f64..0.04)), 0..300),
        skin in 0.0f64..0.01,
    ) {
        let pos: Vec<V3> = pts.iter().map(|p| V3::new(p.0, p.1, p.2)).collect();
        let radius: Vec<f64> = pts.iter().map(|p| p.3).collect();
        let mut nl = NeighbourList::default();
        nl.build(&pos, &radius, skin);
        prop_assert_eq!(nl.pairs(), brute_force_pairs(&pos, &radius, skin));
    }
}

fn random_fill_scenario(count: u32, seed: u64) -> Scenario {
    let mut s = base_scenario(vec![], 1e-4, 0.0);
    s.seed = seed;
    s.apples.random = Some(RandomFill {
        count,
        radius_min_m: 0.0368,
        radius_max_m: 0.0388,
        numbering: Numbering::Layers,
    });
    s
}

fn check_settled(count: u32) {
    let s = random_fill_scenario(count, 7);
    let mut sink = VecSink::default();
    let report = run(&s, "", &mut sink, &mut RunControl::default()).unwrap();
    assert!(!report.settling_timed_out, "did not settle in time");
    let radii: Vec<f64> = sink
        .0
        .iter()
        .find_map(|m| match m {
            LogMessage::RunInfo(i) => Some(i.apples.iter().map(|a| a.radius_m).collect()),
            _ => None,
        })
        .unwrap();
    let last = sink
        .0
        .iter()
        .rev()
        .find_map(|m| match m {
            LogMessage::State(st) => Some(st.clone()),
            _ => None,
        })
        .unwrap();
    let n = radii.len();
    assert_eq!(n, count as usize);
    assert!(last.kinetic_energy_j / (n as f64) < s.time.settling.kinetic_energy_per_apple_j);
    let p = |i: usize| {
        V3::new(
            last.positions_m[3 * i] as f64,
            last.positions_m[3 * i + 1] as f64,
            last.positions_m[3 * i + 2] as f64,
        )
    };
    let (hl, hw) = (0.5 * s.container.length_x_m, 0.5 * s.container.width_y_m);
    for i in 0..n {
        let (q, r) = (p(i), radii[i]);
        let tol = 0.02 * r;
        assert!(
            q.x - r > -hl - tol && q.x + r < hl + tol,
            "apple {i} outside in x"
        );
        assert!(
            q.y - r > -hw - tol && q.y + r < hw + tol,
            "apple {i} outside in y"
        );
        assert!(q.z - r > -tol, "apple {i} below the floor");
        assert!(q.z + r < s.container.height_z_m, "apple {i} above the rim");
        for j in i + 1..n {
            let overlap = radii[i] + radii[j] - (p(j) - q).norm();
            assert!(
                overlap < 0.02 * radii[i].min(radii[j]),
                "apples {i},{j} overlap by {overlap}"
            );
        }
    }
}

#[test]
fn random_fill_of_25_settles_inside_the_box() {
    check_settled(25);
}

#[test]
fn dense_random_fill_of_83_settles_inside_the_box() {
    check_settled(83);
}

#[test]
fn box_motion_has_requested_amplitude_and_frequency() {
    let (a, f, ramp) = (14.22, 4.0, 1.0);
    let mut s = base_scenario(vec![apple([0.0, 0.0, 0.2], [0.0; 3], R)], 1e-4, 2.5);
    s.container.walls = vec![];
    s.gravity_m_per_s2 = 0.0;
    s.time.state_rate_hz = 2000.0;
    s.drive = DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: Some(a),
        displacement_amplitude_m: None,
        frequency_hz: f,
        ramp_up_s: ramp,
    };
    let mut sink = VecSink::default();
    run(&s, "", &mut sink, &mut RunControl::default()).unwrap();
    let samples: Vec<(f64, f64, f64)> = sink
        .0
        .iter()
        .filter_map(|m| match m {
            LogMessage::State(st) => Some((st.time_s, st.box_z_m, st.box_velocity_z_m_per_s)),
            _ => None,
        })
        .collect();
    let amp = a / (2.0 * PI * f).powi(2);
    let h = 1.0 / 2000.0;
    let (mut zmax, mut amax): (f64, f64) = (0.0, 0.0);
    let mut crossings = vec![];
    for w in samples.windows(3) {
        let (t, z, vz) = w[1];
        // The reported velocity is the derivative of the position, ramp included.
        let v_fd = (w[2].1 - w[0].1) / (2.0 * h);
        assert!(
            (vz - v_fd).abs() < 1e-3 * amp * 2.0 * PI * f,
            "velocity at t={t}"
        );
        if t > ramp {
            zmax = zmax.max(z.abs());
            amax = amax.max(((w[2].1 - 2.0 * z + w[0].1) / (h * h)).abs());
            if w[0].1 < 0.0 && z >= 0.0 {
                crossings.push(t);
            }
        }
    }
    assert_close("displacement amplitude", zmax, amp, 1e-3);
    assert_close("acceleration amplitude", amax, a, 5e-3);
    let periods: Vec<f64> = crossings.windows(2).map(|c| c[1] - c[0]).collect();
    assert!(periods.len() >= 4);
    for p in periods {
        assert!((p - 1.0 / f).abs() <= 1.5 * h, "period {p}");
    }
    // Before the drive starts... here it starts at t = 0 and the ramp starts from rest.
    assert_eq!(samples[0].1, 0.0);
    // The drive function on its own: at the end of the ramp the amplitude is full.
    let mut d = Drive::from_config(&s.drive);
    d.start_s = 0.0;
    let quarter = ramp + 0.25 / f; // sin = 1 a quarter period after a whole number of periods
    assert_close("pose at crest", d.pose(quarter).z_m, amp, 1e-12);
}

#[test]
fn same_seed_gives_identical_bytes() {
    use prost::Message;
    let encode = |s: &Scenario| {
        let mut sink = VecSink::default();
        run(s, "x", &mut sink, &mut RunControl::default()).unwrap();
        let mut out: Vec<u8> = vec![];
        for m in &sink.0 {
            let b = match m {
                LogMessage::RunInfo(x) => x.encode_to_vec(),
                LogMessage::ShakingStarted(x) => x.encode_to_vec(),
                LogMessage::Begin(x) => x.encode_to_vec(),
                LogMessage::Peak(x) => x.encode_to_vec(),
                LogMessage::End(x) => x.encode_to_vec(),
                LogMessage::State(x) => x.encode_to_vec(),
                LogMessage::Summary(x) => x.encode_to_vec(),
            };
            out.extend_from_slice(&(b.len() as u32).to_le_bytes());
            out.extend(b);
        }
        (out, sink.0.len())
    };
    let mut s = random_fill_scenario(25, 3);
    s.time.duration_s = 0.5;
    s.time.settling.max_time_s = 1.0;
    s.drive = DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: Some(14.22),
        displacement_amplitude_m: None,
        frequency_hz: 4.0,
        ramp_up_s: 0.2,
    };
    let (a, na) = encode(&s);
    let (b, _) = encode(&s);
    assert!(na > 100, "too few messages to be a meaningful check: {na}");
    assert!(a == b, "two runs differ");
    s.seed = 4;
    let (c, _) = encode(&s);
    assert!(a != c, "a different seed should give a different run");
}

#[test]
fn rolling_resistance_decelerates_as_closed_form_and_stops() {
    // Constant-torque model M = μ_r·F_n·R on a sphere rolling without slipping: from
    // m·a = F_f and I·α = −M − R·F_f with α = a/R, I = 2/5·m·R²: a = −5·μ_r·g/7.
    let (mu_r, v0) = (0.03, 0.5);
    let (k, _) = wall_k_c(0.2, R);
    let m = mass(R);
    let d_eq = (m * G / k).powf(2.0 / 3.0);
    let mut a0 = apple([0.0, 0.0, R - d_eq], [v0, 0.0, 0.0], R);
    a0.angular_velocity_rad_per_s = [0.0, v0 / R, 0.0];
    let mut s = base_scenario(vec![a0], 1e-4, 4.0);
    s.container.walls = vec![WallName::Floor];
    s.contact.rolling_resistance = mu_r;
    let apples = initial_apples(&s).unwrap();
    let mut w = World::new(&s, &apples);
    while w.time_s < 0.2 {
        w.step().unwrap();
    }
    let (t1, v1) = (w.time_s, w.vel[0].x);
    while w.time_s < 1.2 {
        w.step().unwrap();
    }
    let decel = (v1 - w.vel[0].x) / (w.time_s - t1);
    assert_close("rolling deceleration", decel, 5.0 * mu_r * G / 7.0, 1e-2);
    // Stops at t = v0/(5μ_r g/7) ≈ 2.4 s and does not roll back.
    while w.time_s < 3.5 {
        w.step().unwrap();
    }
    assert!(w.vel[0].x.abs() < 1e-3, "still moving: {}", w.vel[0].x);
    assert!(
        w.omega[0].y.abs() * R < 1e-3,
        "still spinning: {}",
        w.omega[0].y
    );
    assert!(w.pos[0].x > 0.0);
}

#[test]
fn blush_hemisphere_picks_red_above_and_green_below() {
    // Two unrotated apples stacked along z: the upper one (index 0) is touched on its −z
    // (shaded, green) side, the lower one (index 1) on its +z (blush, red) side.
    let v = 0.5;
    let mut s = base_scenario(
        vec![
            apple([0.0, 0.0, 0.3 + 2.0 * R], [0.0, 0.0, -0.5 * v], R),
            apple([0.0, 0.0, 0.3], [0.0, 0.0, 0.5 * v], R),
        ],
        1e-5,
        0.01,
    );
    s.gravity_m_per_s2 = 0.0;
    s.contact.side = SideMode::BlushHemisphere;
    let apples = initial_apples(&s).unwrap();
    let mut w = World::new(&s, &apples);
    w.step().unwrap();
    let b = w
        .events
        .iter()
        .find_map(|m| match m {
            LogMessage::Begin(b) => Some(*b),
            _ => None,
        })
        .expect("contact on first step");
    let vc = b.impact_speed_clamped_m_per_s;
    let r = R * 1e3;
    let k_red = 336712.0 - 434707.0 * vc + 38732.0 * r;
    let k_green = 1117131.0 - 434707.0 * vc + 11664.0 * r;
    let e_red = 3.0 * k_red / (4.0 * R.sqrt());
    let e_green = 3.0 * k_green / (4.0 * R.sqrt());
    let es = 1.0 / (1.0 / e_red + 1.0 / e_green);
    let k12 = 4.0 / 3.0 * es * (R / 2.0).sqrt();
    assert_close("k (red + green)", b.k_n_per_m1_5, k12, 1e-9);
}
