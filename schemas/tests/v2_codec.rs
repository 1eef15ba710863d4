//! fruitdem.v2 batches: octahedral points against an independently derived bound and the
//! decode formula written in the .proto, and a synthetic Batcher → Expander round trip with
//! hand-made events (bodies, steps, ids, derived fields computed here by hand).
use fruitdem_schemas::v1;
use fruitdem_schemas::v2::{self, Batch, Batcher, Expander};
use prost::Message;

/// Deterministic pseudo-random unit vectors (LCG, no dependency).
fn unit_vectors(n: usize) -> Vec<[f64; 3]> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut out = vec![
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [0.6, 0.0, -0.8],
    ];
    while out.len() < n {
        let v = [next(), next(), next()];
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if l > 1e-3 && l <= 1.0 {
            out.push([v[0] / l, v[1] / l, v[2] / l]);
        }
    }
    out
}

fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let cross = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    cross.atan2(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
}

/// The decode formula as written in fruitdem.proto (ContactPeakBatch.point_body_oct).
fn proto_decode(u: i32, v: i32) -> [f64; 3] {
    let (mut x, mut y) = (f64::from(u) / 32767.0, f64::from(v) / 32767.0);
    let z = 1.0 - x.abs() - y.abs();
    if z < 0.0 {
        let sx = if x >= 0.0 { 1.0 } else { -1.0 };
        let sy = if y >= 0.0 { 1.0 } else { -1.0 };
        (x, y) = ((1.0 - y.abs()) * sx, (1.0 - x.abs()) * sy);
    }
    let n = (x * x + y * y + z * z).sqrt();
    [x / n, y / n, z / n]
}

#[test]
fn octahedral_error_is_within_the_quantisation_bound() {
    // u, v rounded by ≤ h/2 each, z = 1 − |u| − |v| moves by ≤ h, and a point of the
    // octahedron |x|+|y|+|z| = 1 is ≥ 1/√3 from the centre: angle ≤ h·√1.5·√3.
    let h = 1.0 / 32767.0;
    let bound = h * (1.5f64).sqrt() * 3f64.sqrt();
    assert!((bound - v2::OCT_MAX_ANGLE_RAD).abs() < 1e-15);
    let mut worst = 0.0f64;
    for p in unit_vectors(200_000) {
        let e = v2::oct_encode(p).expect("unit vector encodes");
        assert!(e[0].abs() <= 32767 && e[1].abs() <= 32767);
        let d = proto_decode(e[0], e[1]);
        assert_eq!(d, v2::oct_decode(e), "crate decode = the .proto formula");
        let a = angle(p, d);
        assert!(a <= bound, "angle {a} > bound {bound} for {p:?}");
        worst = worst.max(a);
    }
    // The bound is not absurdly loose: the worst case found reaches a good part of it.
    assert!(worst > 0.25 * bound, "worst {worst}, bound {bound}");
    assert_eq!(v2::oct_encode([0.0, 0.0, 0.0]), None);
    assert_eq!(v2::oct_encode([f64::NAN, 0.0, 1.0]), None);
}

fn other_apple(id: u32) -> Option<v1::Other> {
    Some(v1::Other {
        body: Some(v1::other::Body::AppleId(id)),
    })
}

fn floor() -> Option<v1::Other> {
    Some(v1::Other {
        body: Some(v1::other::Body::Wall(v1::Wall::Floor as i32)),
    })
}

fn info() -> v1::RunInfo {
    v1::RunInfo {
        dt_s: 1e-4,
        apples: vec![
            v1::Apple {
                id: 0,
                radius_m: 0.04,
                mass_kg: 0.2,
                ..Default::default()
            },
            v1::Apple {
                id: 1,
                radius_m: 0.035,
                mass_kg: 0.15,
                ..Default::default()
            },
        ],
        ..Default::default()
    }
}

fn begin(id: u64, step: u64, other: Option<v1::Other>, settling: bool) -> v1::ContactBegin {
    v1::ContactBegin {
        contact_id: id,
        time_s: step as f64 * 1e-4,
        apple_id: 0,
        other,
        impact_speed_m_per_s: 0.1 + id as f64 * 0.01,
        settling,
        ..Default::default()
    }
}

fn peak(id: u64, step: u64, other: Option<v1::Other>, settling: bool) -> v1::ContactPeak {
    let apple = matches!(
        other.as_ref().and_then(|o| o.body),
        Some(v1::other::Body::AppleId(_))
    );
    v1::ContactPeak {
        contact_id: id,
        time_s: step as f64 * 1e-4,
        apple_id: 0,
        other,
        force_n: 12.345_678_9 + id as f64,
        overlap_m: 1.234e-4,
        point_body_unit: Some(v1::Vec3 {
            x: 0.6,
            y: 0.0,
            z: -0.8,
        }),
        other_point_body_unit: apple.then_some(v1::Vec3 {
            x: 0.0,
            y: 1.0,
            z: 0.0,
        }),
        settling,
        ..Default::default()
    }
}

fn end(id: u64, step: u64, open: bool) -> v1::ContactEnd {
    v1::ContactEnd {
        contact_id: id,
        time_s: step as f64 * 1e-4,
        max_force_n: 20.0 + id as f64,
        normal_impulse_n_s: 0.01,
        max_overlap_m: 2e-4,
        dissipated_energy_j: 1e-3,
        open_at_end: open,
        ..Default::default()
    }
}

/// Feed the batcher as the writer thread does and collect the batches in file order,
/// re-decoded from their protobuf bytes.
fn run(events: &[(f64, Ev)]) -> Vec<(f64, Batch)> {
    let mut b = Batcher::new(1e-4, 0.1).unwrap();
    let mut out = Vec::new();
    let emit = |bs: v2::Batches, out: &mut Vec<(f64, Batch)>| {
        if let Some(m) = bs.begin {
            let m = v2::ContactBeginBatch::decode(m.encode_to_vec().as_slice()).unwrap();
            out.push((bs.log_time_s, Batch::Begin(m)));
        }
        if let Some(m) = bs.peak {
            let m = v2::ContactPeakBatch::decode(m.encode_to_vec().as_slice()).unwrap();
            out.push((bs.log_time_s, Batch::Peak(m)));
        }
        if let Some(m) = bs.end {
            let m = v2::ContactEndBatch::decode(m.encode_to_vec().as_slice()).unwrap();
            out.push((bs.log_time_s, Batch::End(m)));
        }
    };
    for (t, e) in events {
        if let Some(bs) = b.advance(*t) {
            emit(bs, &mut out);
        }
        match e {
            Ev::B(m) => b.begin(m).unwrap(),
            Ev::P(m) => b.peak(m).unwrap(),
            Ev::E(m) => b.end(m).unwrap(),
            Ev::Other => {}
        }
    }
    if let Some(bs) = b.finish() {
        emit(bs, &mut out);
    }
    out
}

#[derive(Clone)]
enum Ev {
    B(v1::ContactBegin),
    P(v1::ContactPeak),
    E(v1::ContactEnd),
    /// A non-contact message (state) that only moves time.
    Other,
}

/// Contact 7: apple 0 – apple 1, begins while settling at step 990, peak at 1005 (shaking by
/// then: settling false) emitted late at step 1012 (next window), ends at 1013.
/// Contact 8: apple 0 – floor, begins at 1001, two peaks, open at the end (step 1250).
fn two_contacts() -> Vec<(f64, Ev)> {
    vec![
        (0.0990, Ev::B(begin(7, 990, other_apple(1), true))),
        (0.1001, Ev::B(begin(8, 1001, floor(), false))),
        (0.1003, Ev::P(peak(8, 1003, floor(), false))),
        (0.1012, Ev::P(peak(7, 1005, other_apple(1), false))),
        (0.1013, Ev::E(end(7, 1013, false))),
        (0.1100, Ev::P(peak(8, 1100, floor(), false))),
        (0.2500, Ev::Other),
        (0.2500, Ev::E(end(8, 2500, true))),
    ]
}

#[test]
fn batches_expand_to_the_events_with_derived_fields() {
    let events = two_contacts();
    let batches = run(&events);
    // Windows: [0, 0.1) begin 7; [0.1, 0.2) begin 8, 3 peaks, end 7; [0.2, 0.3) end 8.
    let kinds: Vec<(f64, &str)> = batches
        .iter()
        .map(|(t, b)| {
            (
                *t,
                match b {
                    Batch::Begin(_) => "begin",
                    Batch::Peak(_) => "peak",
                    Batch::End(_) => "end",
                },
            )
        })
        .collect();
    let w = |k: f64| (k * 1000.0_f64).round() * 1e-4;
    assert_eq!(kinds.len(), 5, "{kinds:?}");
    assert_eq!(
        kinds.iter().map(|k| k.1).collect::<Vec<_>>(),
        ["begin", "begin", "peak", "end", "end"]
    );
    assert!((kinds[0].0 - w(1.0)).abs() < 1e-12 && (kinds[1].0 - w(2.0)).abs() < 1e-12);
    // The last window ends at 0.3 s but the run at 0.25 s.
    assert!((kinds[4].0 - 0.25).abs() < 1e-12);
    let Batch::Peak(p) = &batches[2].1 else {
        unreachable!()
    };
    assert_eq!(p.first_step, 1000);
    assert_eq!(p.step_delta, vec![3, 2, 95]);
    assert_eq!(p.contact_id_delta, vec![0, -1, 1]);
    assert_eq!(p.other_point_body_oct.len(), 2, "one apple–apple peak");
    assert!((p.batch_max_force_n - (12.345_678_9 + 8.0) as f32).abs() < 1e-5);
    let Batch::End(e) = &batches[4].1 else {
        unreachable!()
    };
    assert!(
        e.plastic_work_j.is_empty(),
        "all-zero plastic work column left empty"
    );
    assert_eq!(e.open_at_end_index, vec![0]);

    let got = v2::expand(&info(), batches.iter().map(|(_, b)| b)).unwrap();
    assert_eq!(got.len(), 7);
    let v2::Event::Begin(b7) = &got[0] else {
        panic!("{:?}", got[0])
    };
    assert_eq!((b7.contact_id, b7.apple_id), (7, 0));
    assert_eq!(b7.other, other_apple(1));
    assert_eq!(b7.time_s, 990.0 * 1e-4);
    assert!(b7.settling);
    // R* and m* by hand: 0.04·0.035/0.075, 0.2·0.15/0.35.
    assert!((b7.effective_radius_m - 0.018_666_666_666_666_667).abs() < 1e-15);
    assert!((b7.effective_mass_kg - 0.085_714_285_714_285_71).abs() < 1e-15);
    assert!((b7.impact_speed_m_per_s - 0.17).abs() < 1e-7);
    let v2::Event::Begin(b8) = &got[1] else {
        panic!()
    };
    assert_eq!((b8.effective_radius_m, b8.effective_mass_kg), (0.04, 0.2));
    let peaks: Vec<&v1::ContactPeak> = got
        .iter()
        .filter_map(|e| match e {
            v2::Event::Peak(p) => Some(p),
            _ => None,
        })
        .collect();
    assert_eq!(
        peaks
            .iter()
            .map(|p| (p.contact_id, p.peak_index, p.settling))
            .collect::<Vec<_>>(),
        [(8, 0, false), (7, 0, false), (8, 1, false)]
    );
    assert_eq!(peaks[1].time_s, 1005.0 * 1e-4);
    assert!(peaks[0].other_point_body_unit.is_none());
    let o = peaks[1].other_point_body_unit.unwrap();
    assert!(o.x.abs() < 1e-4 && (o.y - 1.0).abs() < 1e-8 && o.z.abs() < 1e-4);
    let pt = peaks[0].point_body_unit.unwrap();
    assert!(angle([pt.x, pt.y, pt.z], [0.6, 0.0, -0.8]) <= v2::OCT_MAX_ANGLE_RAD);
    assert_eq!(peaks[1].effective_radius_m, b7.effective_radius_m);
    let v2::Event::End(e7) = &got[5] else {
        panic!("{:?}", got[5])
    };
    assert_eq!(e7.contact_id, 7);
    assert_eq!(e7.duration_s, 1013.0 * 1e-4 - 990.0 * 1e-4);
    assert!(e7.settling, "an end carries its begin's settling flag");
    assert_eq!(e7.peak_count, 1);
    assert!(!e7.open_at_end);
    let v2::Event::End(e8) = &got[6] else {
        panic!()
    };
    assert_eq!((e8.contact_id, e8.peak_count, e8.open_at_end), (8, 2, true));
}

#[test]
fn malformed_batches_are_errors_not_panics() {
    let mut x = Expander::new(&info()).unwrap();
    let bad_len = v2::ContactBeginBatch {
        event_count: 2,
        step_delta: vec![0],
        contact_id_delta: vec![0, 1],
        ..Default::default()
    };
    assert!(matches!(
        x.begins(&bad_len),
        Err(v2::ExpandError::Column {
            column: "step_delta",
            ..
        })
    ));
    let unknown = v2::ContactEndBatch {
        event_count: 1,
        first_contact_id: 99,
        step_delta: vec![5],
        contact_id_delta: vec![0],
        max_force_n: vec![1.0],
        normal_impulse_n_s: vec![1.0],
        max_overlap_m: vec![1.0],
        dissipated_energy_j: vec![1.0],
        ..Default::default()
    };
    assert_eq!(
        x.ends(&unknown),
        Err(v2::ExpandError::UnknownContact {
            message: "ContactEndBatch",
            contact_id: 99
        })
    );
    let bad_other = v2::ContactBeginBatch {
        event_count: 1,
        step_delta: vec![0],
        contact_id_delta: vec![0],
        apple_id: vec![0],
        other_body: vec![9],
        impact_speed_m_per_s: vec![0.1],
        ..Default::default()
    };
    assert!(matches!(
        x.begins(&bad_other),
        Err(v2::ExpandError::Value {
            column: "other_body",
            ..
        })
    ));
    let negative = v2::ContactBeginBatch {
        event_count: 1,
        step_delta: vec![-1],
        contact_id_delta: vec![0],
        apple_id: vec![0],
        other_body: vec![1],
        impact_speed_m_per_s: vec![0.1],
        ..Default::default()
    };
    assert_eq!(
        x.begins(&negative),
        Err(v2::ExpandError::Value {
            message: "ContactBeginBatch",
            column: "step_delta",
            what: "step -1 out of range".into(),
        })
    );
    // An id beyond u64 (the step is fine): the id's column is named, with its value.
    let id_overflow = v2::ContactBeginBatch {
        event_count: 2,
        first_step: 10,
        first_contact_id: u64::MAX - 1,
        step_delta: vec![0, 0],
        contact_id_delta: vec![1, 1],
        apple_id: vec![0, 0],
        other_body: vec![1, 1],
        impact_speed_m_per_s: vec![0.1, 0.1],
        ..Default::default()
    };
    assert_eq!(
        x.begins(&id_overflow),
        Err(v2::ExpandError::Value {
            message: "ContactBeginBatch",
            column: "contact_id_delta",
            what: format!("contact id {} out of range", u128::from(u64::MAX) + 1),
        })
    );
    let mut b = Batcher::new(1e-4, 0.1).unwrap();
    b.advance(0.0);
    let off_grid = v1::ContactBegin {
        time_s: 1.234_567_89e-4,
        other: floor(),
        ..Default::default()
    };
    assert!(matches!(
        b.begin(&off_grid),
        Err(v2::BatchError::OffGrid { .. })
    ));
    assert!(Batcher::new(0.0, 0.1).is_err());
}

/// The visitors hand over the events the `Vec` functions return, in the same order, and stop
/// at the visitor's first error (the batch's later events are not visited).
#[test]
fn the_visitors_give_the_events_and_stop_at_the_first_error() {
    let events = two_contacts();
    let batches = run(&events);
    let want = v2::expand(&info(), batches.iter().map(|(_, b)| b)).unwrap();
    assert_eq!(want.len(), 7);

    let mut x = Expander::new(&info()).unwrap();
    let mut got = Vec::new();
    for (_, b) in &batches {
        let r: Result<(), v2::VisitError<()>> = match b {
            Batch::Begin(m) => x.for_each_begin(m, |e| {
                got.push(v2::Event::Begin(e));
                Ok(())
            }),
            Batch::Peak(m) => x.for_each_peak(m, |e| {
                got.push(v2::Event::Peak(e));
                Ok(())
            }),
            Batch::End(m) => x.for_each_end(m, |e| {
                got.push(v2::Event::End(e));
                Ok(())
            }),
        };
        r.unwrap();
    }
    assert_eq!(got, want);
    assert_eq!(x.open_contacts(), 0, "both contacts ended");

    // A visitor that fails at the second peak of the three: two visits, its error back.
    let mut x = Expander::new(&info()).unwrap();
    for (_, b) in &batches[..2] {
        let Batch::Begin(m) = b else { unreachable!() };
        x.for_each_begin(m, |_| Ok::<(), ()>(())).unwrap();
    }
    let Batch::Peak(m) = &batches[2].1 else {
        unreachable!()
    };
    let mut visits = 0;
    let r = x.for_each_peak(m, |p| {
        visits += 1;
        if visits == 2 {
            Err(p.contact_id)
        } else {
            Ok(())
        }
    });
    assert_eq!(r, Err(v2::VisitError::Visitor(7)));
    assert_eq!(visits, 2);
    // A malformed batch is the expander's error, before any visit.
    let mut short = m.clone();
    short.force_n.pop();
    let mut visits = 0;
    let r = x.for_each_peak(&short, |_| {
        visits += 1;
        Ok::<(), ()>(())
    });
    assert!(matches!(
        r,
        Err(v2::VisitError::Expand(v2::ExpandError::Column {
            column: "force_n",
            ..
        }))
    ));
    assert_eq!(visits, 0);
}
