//! Event semantics of the contact log (physics.md §6, issue 3).
use fruitdem_schemas::v1;
use fruitdem_sim::run::{run, RunControl};
use fruitdem_sim::scenario::*;
use fruitdem_sim::sink::{LogMessage, VecSink};
use std::collections::BTreeMap;
use std::f64::consts::PI;

mod common;
use common::{mass, rk4_step, wall_k_c, G, R};

/// Independent reference of a drop: RK4 at 1e-7 s of m δ̈ = m g − max(0, kδ^1.5 + cδ^0.5δ̇).
/// Returns (peak force, ∫F dt, ½m(v_in² − v_out²) = energy lost over the contact).
fn rk4_drop(m: f64, k: f64, c: f64, v: f64) -> (f64, f64, f64) {
    let f = |d: f64, dd: f64| {
        if d <= 0.0 {
            0.0
        } else {
            (k * d.powf(1.5) + c * d.sqrt() * dd).max(0.0)
        }
    };
    let a = |d: f64, dd: f64| G - f(d, dd) / m;
    let (mut d, mut dd, dt) = (0.0_f64, v, 1e-7);
    let mut fmax: f64 = 0.0;
    let mut impulse = 0.0;
    loop {
        (d, dd) = rk4_step(d, dd, dt, a);
        if d <= 0.0 {
            return (fmax, impulse, 0.5 * m * (v * v - dd * dd));
        }
        let fd = f(d, dd);
        impulse += fd * dt;
        fmax = fmax.max(fd);
    }
}

fn scenario(apples: Vec<ExplicitApple>, dt: f64, duration: f64) -> Scenario {
    Scenario {
        name: "events".into(),
        seed: 5,
        gravity_m_per_s2: G,
        time: TimeConfig {
            dt_s: dt,
            duration_s: duration,
            state_rate_hz: 25.0,
            settling: SettlingConfig::default(),
        },
        container: BoxConfig::default(),
        drive: DriveConfig::None,
        apples: ApplesConfig {
            density_kg_per_m3: 800.0,
            random: None,
            explicit: apples,
            reorder_every_s: None,
        },
        contact: ContactConfig::default(),
    }
}

fn apple(pos: [f64; 3], vel: [f64; 3]) -> ExplicitApple {
    ExplicitApple {
        position_m: pos,
        velocity_m_per_s: vel,
        angular_velocity_rad_per_s: [0.0; 3],
        radius_m: R,
    }
}

fn run_to_vec(s: &Scenario) -> Vec<LogMessage> {
    let mut sink = VecSink::default();
    run(s, "test", &mut sink, &mut RunControl::default()).unwrap();
    sink.0
}

fn is_floor(o: &Option<v1::Other>) -> bool {
    matches!(
        o,
        Some(v1::Other {
            body: Some(v1::other::Body::Wall(w))
        }) if *w == v1::Wall::Floor as i32
    )
}

#[test]
fn drop_test_gives_one_begin_one_peak_one_end() {
    let v = 0.5;
    // Touching the floor at t = 0, moving down at v; 0.03 s is before the second landing.
    let s = scenario(vec![apple([0.0, 0.0, R], [0.0, 0.0, -v])], 1e-5, 0.03);
    let msgs = run_to_vec(&s);
    let begins: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMessage::Begin(b) => Some(b),
            _ => None,
        })
        .collect();
    let peaks: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMessage::Peak(p) => Some(p),
            _ => None,
        })
        .collect();
    let ends: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMessage::End(e) => Some(e),
            _ => None,
        })
        .collect();
    assert_eq!((begins.len(), peaks.len(), ends.len()), (1, 1, 1));
    let (b, p, e) = (begins[0], peaks[0], ends[0]);
    assert!(is_floor(&b.other) && is_floor(&p.other) && is_floor(&e.other));
    assert_eq!((b.contact_id, p.contact_id, e.contact_id), (0, 0, 0));
    assert!(!b.settling && !e.open_at_end && e.peak_count == 1);
    // Begin: the first step (t = dt) at v + g·dt, with the regression values for it.
    assert!((b.time_s - 1e-5).abs() < 1e-12);
    assert!((b.impact_speed_m_per_s - v).abs() < 1e-3);
    let (k, c) = wall_k_c(b.impact_speed_clamped_m_per_s, R);
    assert!((b.k_n_per_m1_5 - k).abs() < 1e-6 * k && (b.c_kg_per_m0_5_s - c).abs() < 1e-9 * c);
    let m = mass(R);
    assert!((b.effective_radius_m - R).abs() < 1e-15 && (b.effective_mass_kg - m).abs() < 1e-12);
    // Peak force agrees with the independent integration (0.5 %).
    let (k0, c0) = wall_k_c(v, R);
    let (f_ref, impulse_ref, lost_ref) = rk4_drop(m, k0, c0, v);
    assert!(
        (p.force_n - f_ref).abs() < 5e-3 * f_ref,
        "peak {} vs {}",
        p.force_n,
        f_ref
    );
    assert!((e.max_force_n - p.force_n).abs() < 1e-12);
    // Contact point at the bottom of the (unrotated) apple.
    let pt = p.point_body_unit.unwrap();
    assert!((pt.z + 1.0).abs() < 1e-12 && pt.x.abs() < 1e-12 && pt.y.abs() < 1e-12);
    assert!(p.other_point_body_unit.is_none());
    // Impulse and dissipated energy against the same reference (0.5 % and 1 %).
    let e_imp = (e.normal_impulse_n_s - impulse_ref).abs() / impulse_ref;
    assert!(
        e_imp < 5e-3,
        "impulse {} vs {}",
        e.normal_impulse_n_s,
        impulse_ref
    );
    let e_dis = (e.dissipated_energy_j - lost_ref).abs() / lost_ref;
    assert!(
        e_dis < 1e-2,
        "dissipated {} vs {}",
        e.dissipated_energy_j,
        lost_ref
    );
    assert_eq!(e.plastic_work_j, 0.0);
    assert_eq!(p.peak_index, 0);
    assert!(p.time_s > b.time_s && p.time_s < e.time_s);
    assert!((e.duration_s - (e.time_s - b.time_s)).abs() < 1e-15);
}

#[test]
fn resting_apple_on_shaken_floor_gets_one_peak_per_cycle() {
    let (f, a, ramp) = (4.0, 0.7 * G, 0.5);
    // Resting at the static overlap for k at the clamped v₀ (0.2 m/s).
    let (k, _) = wall_k_c(0.2, R);
    let m = mass(R);
    let d_eq = (m * G / k).powf(2.0 / 3.0);
    let mut s = scenario(vec![apple([0.0, 0.0, R - d_eq], [0.0; 3])], 1e-4, 3.0);
    s.drive = DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: Some(a),
        displacement_amplitude_m: None,
        frequency_hz: f,
        ramp_up_s: ramp,
    };
    let msgs = run_to_vec(&s);
    let begins = msgs
        .iter()
        .filter(|m| matches!(m, LogMessage::Begin(_)))
        .count();
    assert_eq!(begins, 1, "the apple must stay in contact");
    let peaks: Vec<&v1::ContactPeak> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMessage::Peak(p) if p.time_s > ramp + 0.25 => Some(p),
            _ => None,
        })
        .collect();
    // Full-amplitude cycles after ramp + one period: (3.0 − 0.75)·4 = 9.
    assert!((peaks.len() as i64 - 9).abs() <= 1, "{} peaks", peaks.len());
    for w in peaks.windows(2) {
        let dtp = w[1].time_s - w[0].time_s;
        assert!((dtp - 1.0 / f).abs() < 0.01, "peak spacing {dtp}");
    }
    for p in &peaks {
        // Quasi-static: the floor pushes m(g + a) at the top of the upward acceleration,
        // which for z = A sin(ωt) is at ωt = 3π/2 (mod 2π).
        let want = m * (G + a);
        assert!(
            (p.force_n - want).abs() < 0.02 * want,
            "peak {} vs {}",
            p.force_n,
            want
        );
        let phase = (2.0 * PI * f * p.time_s).rem_euclid(2.0 * PI);
        assert!((phase - 1.5 * PI).abs() < 0.2, "phase {phase}");
    }
    let ends: Vec<&v1::ContactEnd> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMessage::End(e) => Some(e),
            _ => None,
        })
        .collect();
    assert_eq!(ends.len(), 1);
    assert!(ends[0].open_at_end);
}

#[test]
fn every_begin_has_its_end_in_a_shaken_fill() {
    let mut s = scenario(vec![], 1e-4, 1.0);
    s.apples.random = Some(RandomFill {
        count: 25,
        radius_min_m: 0.0368,
        radius_max_m: 0.0388,
        numbering: Numbering::Layers,
    });
    s.time.settling.max_time_s = 1.5;
    s.drive = DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: Some(14.22),
        displacement_amplitude_m: None,
        frequency_hz: 4.0,
        ramp_up_s: 0.2,
    };
    let msgs = run_to_vec(&s);
    assert!(matches!(msgs[0], LogMessage::RunInfo(_)));
    assert!(matches!(msgs.last(), Some(LogMessage::Summary(_))));
    let mut open: BTreeMap<u64, (f64, u32, f64)> = BTreeMap::new();
    let (mut n_begin, mut n_end, mut n_peak, mut settling_seen, mut shaking_seen) =
        (0, 0, 0, false, false);
    let mut last_t = 0.0;
    let mut shaking_t = None;
    for m in &msgs {
        // Peaks are emitted once confirmed (after the force has dropped), so their time is that
        // of the maximum, possibly before the message that precedes them (checked against
        // their contact's begin and end below); all other messages are in time order.
        match m {
            LogMessage::Summary(_) | LogMessage::RunInfo(_) | LogMessage::Peak(_) => {}
            _ => {
                assert!(m.time_s() >= last_t, "messages out of time order");
                last_t = m.time_s();
            }
        }
        match m {
            LogMessage::ShakingStarted(x) => shaking_t = Some(x.time_s),
            LogMessage::Begin(b) => {
                n_begin += 1;
                assert!(
                    open.insert(b.contact_id, (b.time_s, 0, b.time_s)).is_none(),
                    "duplicate id"
                );
                assert_eq!(b.settling, shaking_t.is_none());
                settling_seen |= b.settling;
                shaking_seen |= !b.settling;
            }
            LogMessage::Peak(p) => {
                n_peak += 1;
                let entry = open
                    .get_mut(&p.contact_id)
                    .expect("peak of an open contact");
                assert_eq!(p.peak_index, entry.1);
                assert!(p.time_s >= entry.2, "peaks of one contact in time order");
                entry.1 += 1;
                entry.2 = p.time_s;
                let u = p.point_body_unit.unwrap();
                assert!(((u.x * u.x + u.y * u.y + u.z * u.z).sqrt() - 1.0).abs() < 1e-9);
                assert_eq!(p.settling, shaking_t.is_none());
            }
            LogMessage::End(e) => {
                n_end += 1;
                let (t0, np, tp) = open.remove(&e.contact_id).expect("end of an open contact");
                assert_eq!(e.peak_count, np);
                assert!(tp <= e.time_s);
                assert!(e.time_s > t0 || e.open_at_end);
            }
            LogMessage::Summary(x) => {
                assert_eq!(x.contacts, n_begin);
                assert_eq!(x.peaks, n_peak);
                assert!(x.error.is_empty());
                assert_eq!(x.wall_time_s, 0.0);
            }
            _ => {}
        }
    }
    assert!(open.is_empty(), "contacts without an end");
    assert_eq!(n_begin, n_end);
    assert!(settling_seen && shaking_seen && n_peak > 0);
}

#[test]
fn unstable_run_reports_error_and_summary() {
    // dt far too large for the contact: overlap explodes; the run must stop with a clear error.
    let s = scenario(vec![apple([0.0, 0.0, R], [0.0, 0.0, -5.0])], 2e-3, 0.1);
    let mut sink = VecSink::default();
    let err = run(&s, "", &mut sink, &mut RunControl::default()).unwrap_err();
    let text = err.to_string();
    assert!(text.contains("dt_s"), "{text}");
    match sink.0.last() {
        Some(LogMessage::Summary(x)) => assert!(!x.error.is_empty()),
        other => panic!("last message {other:?}"),
    }
}

#[test]
fn interrupt_stops_the_run_with_a_summary() {
    use std::sync::atomic::Ordering;
    let s = scenario(vec![apple([0.0, 0.0, 0.1], [0.0; 3])], 1e-4, 10.0);
    let mut control = RunControl::default();
    control.interrupt.store(true, Ordering::Relaxed);
    let mut sink = VecSink::default();
    let rep = run(&s, "", &mut sink, &mut control).unwrap();
    assert!(rep.interrupted && rep.steps == 0);
    match sink.0.last() {
        Some(LogMessage::Summary(x)) => assert!(x.interrupted),
        other => panic!("last message {other:?}"),
    }
}
