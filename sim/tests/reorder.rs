//! The step's renumbering of the apples (`apples.reorder_every_s`) changes where each apple's
//! state is stored and the order in which the contact forces are summed, never the physics or
//! the ids: a run renumbered every 20 ms follows the same trajectories, contacts and peaks, by
//! id, as the same run never renumbered, to within the rounding of a different summation
//! order. The row of apples below is listed against the renumbering's order (ids run towards
//! −x), so the first renumbering reverses the row while its contacts are open: every pair
//! contact then changes its first body (its tangential spring and rolling torque change sign,
//! and its peak samples must still be taken on the message's apple).
use fruitdem_schemas::v1;
use fruitdem_sim::physics::World;
use fruitdem_sim::run::{initial_apples, run_with_options, RunControl, RunOptions, RunReport};
use fruitdem_sim::scenario::*;
use fruitdem_sim::sink::{LogMessage, VecSink};
use std::collections::BTreeMap;

mod common;
use common::{apple, R};

const DT: f64 = 1e-4;

/// Five apples in a row on the floor, each pressed 0.2 mm into the next, ids towards −x, and
/// two more on top in the grooves (ids 0 and 1); rolling and twisting resistance on (the full
/// contact law, whose rolling springs the renumbering must turn), the box shaken vertically
/// at 1.28 g and 4 Hz from the start, for 0.3 s.
fn scenario(reorder_every_s: f64) -> Scenario {
    let step = 2.0 * R - 2e-4;
    let top_z = R + 3f64.sqrt() * R;
    let mut apples = vec![
        apple([0.5 * step, 0.0, top_z], [0.0; 3], R),
        apple([-0.5 * step, 0.0, top_z], [0.0; 3], R),
    ];
    for k in 0..5 {
        apples.push(apple([(2.0 - k as f64) * step, 0.0, R], [0.0; 3], R));
    }
    let mut s = common::scenario(apples, DT, 0.3, common::G);
    s.drive = DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: Some(12.56),
        displacement_amplitude_m: None,
        frequency_hz: 4.0,
        ramp_up_s: 0.05,
    };
    s.contact.rolling_resistance = 0.05;
    s.contact.rolling_model = RollingModel::Epsd;
    s.contact.twisting_resistance = 0.05;
    s.apples.reorder_every_s = Some(reorder_every_s);
    s
}

fn run(s: &Scenario, options: &RunOptions) -> (RunReport, Vec<LogMessage>) {
    let mut sink = VecSink::default();
    let report =
        run_with_options(s, "reorder", &mut sink, &mut RunControl::default(), options).unwrap();
    (report, sink.0)
}

/// The bodies of a contact message as ids, the same whichever apple the message names first:
/// (smaller id, larger id) for two apples, (apple, 1000 + wall) for a wall.
fn bodies(apple_id: u32, other: &Option<v1::Other>) -> (u32, u32) {
    match other.as_ref().and_then(|o| o.body) {
        Some(v1::other::Body::AppleId(j)) => (apple_id.min(j), apple_id.max(j)),
        Some(v1::other::Body::Wall(w)) => (apple_id, 1000 + w as u32),
        None => panic!("a contact message without its other body"),
    }
}

fn step_of(t: f64) -> u64 {
    (t / DT).round() as u64
}

/// What one contact message says, by kind, bodies and step: (kind, bodies, step) → values;
/// a peak's contact points keyed by the id of the apple they are on.
type Said = BTreeMap<(u8, (u32, u32), u64), (Vec<f64>, BTreeMap<u32, [f64; 3]>)>;

fn said(msgs: &[LogMessage]) -> Said {
    let mut out = Said::new();
    let p3 = |p: &Option<v1::Vec3>| {
        let p = p.as_ref().unwrap();
        [p.x, p.y, p.z]
    };
    for m in msgs {
        let (key, value) = match m {
            LogMessage::Begin(b) => (
                (0, bodies(b.apple_id, &b.other), step_of(b.time_s)),
                (
                    vec![b.impact_speed_m_per_s, b.k_n_per_m1_5],
                    BTreeMap::new(),
                ),
            ),
            LogMessage::Peak(p) => {
                let mut points = BTreeMap::from([(p.apple_id, p3(&p.point_body_unit))]);
                if let Some(v1::other::Body::AppleId(j)) = p.other.as_ref().and_then(|o| o.body) {
                    points.insert(j, p3(&p.other_point_body_unit));
                }
                (
                    (1, bodies(p.apple_id, &p.other), step_of(p.time_s)),
                    (vec![p.force_n, p.overlap_m], points),
                )
            }
            LogMessage::End(e) => (
                (2, bodies(e.apple_id, &e.other), step_of(e.time_s)),
                (
                    vec![e.max_force_n, e.normal_impulse_n_s, e.dissipated_energy_j],
                    BTreeMap::new(),
                ),
            ),
            _ => continue,
        };
        assert!(out.insert(key, value).is_none(), "two messages for {key:?}");
    }
    out
}

/// The last state message's positions (m), by id.
fn last_positions(msgs: &[LogMessage]) -> Vec<f32> {
    msgs.iter()
        .rev()
        .find_map(|m| match m {
            LogMessage::State(s) => Some(s.positions_m.clone()),
            _ => None,
        })
        .unwrap()
}

#[test]
fn renumbering_changes_neither_the_physics_nor_the_ids() {
    let options = RunOptions::default();
    let (plain_report, plain) = run(&scenario(0.0), &options);
    let (report, renumbered) = run(&scenario(0.02), &options);
    assert_eq!(plain_report.reorders, 0);
    // 0.3 s at 20 ms: the first renumbering reverses the row, and the apples' jumps change
    // the order again now and then.
    assert!(
        report.reorders >= 1,
        "the run was not renumbered: {}",
        report.reorders
    );
    let (a, b) = (said(&plain), said(&renumbered));
    let kinds = |s: &Said, k: u8| s.keys().filter(|key| key.0 == k).count();
    assert!(
        kinds(&a, 0) >= 10 && kinds(&a, 1) >= 20,
        "too few contacts to compare: {} begins, {} peaks",
        kinds(&a, 0),
        kinds(&a, 1)
    );
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the same contacts must begin, peak and end at the same steps between the same apples"
    );
    for (key, (va, pa)) in &a {
        let (vb, pb) = &b[key];
        for (x, y) in va.iter().zip(vb) {
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1e-12),
                "{key:?}: {x:e} against {y:e} renumbered"
            );
        }
        assert_eq!(pa.keys().collect::<Vec<_>>(), pb.keys().collect::<Vec<_>>());
        for (id, p) in pa {
            let q = pb[id];
            let d = (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f64::max);
            assert!(d <= 1e-9, "{key:?}: the point on apple {id} moved by {d:e}");
        }
    }
    // The states, by id (float32 in the log).
    let (pa, pb) = (last_positions(&plain), last_positions(&renumbered));
    assert_eq!(pa.len(), pb.len());
    for (k, (x, y)) in pa.iter().zip(&pb).enumerate() {
        assert!(
            (x - y).abs() <= 1e-6,
            "apple {} coordinate {}: {x} against {y} renumbered",
            k / 3,
            k % 3
        );
    }
    // The run's apples, by id.
    let info = |m: &[LogMessage]| match &m[0] {
        LogMessage::RunInfo(i) => i.apples.clone(),
        _ => panic!("no RunInfo first"),
    };
    assert_eq!(info(&plain), info(&renumbered));
}

#[test]
fn the_first_renumbering_reverses_the_row_and_flips_its_open_pairs() {
    let s = scenario(0.02);
    let apples = initial_apples(&s).unwrap();
    let mut w = World::new(&s, &apples);
    w.drive.start_s = 0.0;
    while w.time_s < 0.019 {
        w.step().unwrap();
    }
    assert_eq!(w.reorders, 0);
    assert_eq!(w.ids(), &[0, 1, 2, 3, 4, 5, 6][..]);
    let open_pairs = |w: &World| {
        w.contacts()
            .into_iter()
            .filter(|c| matches!(c.other, fruitdem_sim::physics::world::Body::Apple(_)))
            .collect::<Vec<_>>()
    };
    let pos_of = |w: &World, id: u32| w.pos[w.index_of(id)];
    // Up to the first neighbour-list rebuild from 20 ms on, noting the state before each step.
    let (mut before, mut p_before) = (Vec::new(), Vec::new());
    while w.reorders == 0 && w.time_s < 0.3 {
        before = open_pairs(&w);
        p_before = (0..7).map(|id| pos_of(&w, id)).collect();
        w.step().unwrap();
    }
    assert_eq!(w.reorders, 1);
    assert!(
        before.len() >= 4 && before.iter().all(|c| !c.flipped),
        "{} open pair contacts before the renumbering",
        before.len()
    );
    // By column along x (a diameter wide), then height: the row's ids run towards −x, and
    // each top apple sits over the gap between two row apples.
    let ids = w.ids().to_vec();
    let mut sorted = ids.clone();
    sorted.sort();
    assert_eq!(sorted, vec![0, 1, 2, 3, 4, 5, 6], "not a permutation");
    for id in 0..7u32 {
        assert_eq!(ids[w.index_of(id)], id);
    }
    let xs: Vec<f64> = ids.iter().map(|&id| pos_of(&w, id).x).collect();
    assert!(
        xs.windows(2).all(|p| p[0] <= p[1] + 2.0 * R),
        "not in columns along x: {xs:?}"
    );
    assert!(ids.iter().position(|&id| id == 6) < ids.iter().position(|&id| id == 2));
    // The apples are where they were one step before, by id.
    for id in 0..7u32 {
        let moved = (pos_of(&w, id) - p_before[id as usize]).norm();
        assert!(moved < 1e-4, "apple {id} moved {moved} m in one step");
    }
    // Every pair contact open across the renumbering kept its id and ids, and those whose
    // apples changed order are flipped.
    let after = open_pairs(&w);
    let mut flipped = 0;
    for c in &before {
        let Some(d) = after.iter().find(|d| d.id == c.id) else {
            continue;
        };
        assert_eq!((d.apple, d.other), (c.apple, c.other));
        let j = match c.other {
            fruitdem_sim::physics::world::Body::Apple(j) => j,
            _ => unreachable!(),
        };
        let reversed = w.index_of(c.apple) > w.index_of(j);
        assert_eq!(
            d.flipped, reversed,
            "contact {} of {} and {j}",
            c.id, c.apple
        );
        flipped += usize::from(d.flipped);
    }
    assert!(
        flipped >= 3,
        "only {flipped} open pair contacts were flipped"
    );
}

/// The renumbering happens at the same moments on any number of threads: the same bytes.
#[test]
fn a_renumbered_run_gives_the_same_messages_on_one_and_two_threads() {
    let s = scenario(0.02);
    let (r1, one) = run(
        &s,
        &RunOptions {
            threads: Some(1),
            parallel_min_apples: usize::MAX,
            ..RunOptions::default()
        },
    );
    let (r2, two) = run(
        &s,
        &RunOptions {
            threads: Some(2),
            parallel_min_apples: 0,
            ..RunOptions::default()
        },
    );
    assert!(r1.reorders >= 1);
    assert_eq!(r1.reorders, r2.reorders);
    assert_eq!(one, two);
}
