//! The `fruitdem.v2` log format (`WriterOptions::format = LogFormat::V2`) on real simulator
//! runs: determinism (same scenario → same bytes; channel capacity 1 = 4096), and a round trip
//! against the v1 log of the same run (the v2 batches expanded with
//! `fruitdem_schemas::v2::Expander` give the v1 events: ids, times and bodies exactly, values
//! within float32 rounding, contact points within the octahedral bound computed here).
use fruitdem_schemas::{topics, v1, v2};
use fruitdem_sim::log::{LogFormat, LogWriter, WriterOptions};
use fruitdem_sim::run::{run, RunControl};
use fruitdem_sim::scenario::{preset, to_toml, validate, Scenario};
use prost::Message as _;
use std::path::Path;

#[path = "common/records.rs"]
mod records;
use records::{read_all, Rec};

/// signal3 (83 apples, two layers: apple–apple and wall contacts) cut short: settling ends by
/// 0.6 s at the latest, then 0.4 s of shaking. Contacts that open while settling and are still
/// loaded when shaking starts give peaks whose settling flag differs from their begin's.
fn scenario() -> Scenario {
    let mut s = preset("signal3").expect("signal3 preset");
    s.time.duration_s = 0.4;
    s.time.settling.min_time_s = 0.3;
    s.time.settling.max_time_s = 0.6;
    validate(&s).expect("valid short scenario");
    s
}

fn write(path: &Path, s: &Scenario, opts: WriterOptions) -> Vec<u8> {
    let mut w = LogWriter::create(path, true, opts).expect("create log");
    run(s, &to_toml(s), w.sink(), &mut RunControl::default()).expect("run");
    w.finish().expect("finish");
    std::fs::read(path).expect("read log")
}

fn v2_opts(capacity: usize) -> WriterOptions {
    WriterOptions {
        format: LogFormat::V2,
        channel_capacity: capacity,
        ..WriterOptions::default()
    }
}

/// |a − b| within the rounding of b to float32 (relative 2⁻²⁴, round to nearest).
fn f32_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= b.abs() * 2f64.powi(-24) + f64::from(f32::from_bits(1))
}

fn angle(a: &v1::Vec3, b: &v1::Vec3) -> f64 {
    let c = [
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    ];
    let cross = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    cross.atan2(a.x * b.x + a.y * b.y + a.z * b.z)
}

#[test]
fn v2_logs_are_deterministic_and_expand_to_the_v1_events() {
    let s = scenario();
    let dir = tempfile::tempdir().unwrap();
    let v1_bytes = write(&dir.path().join("v1.mcap"), &s, WriterOptions::default());
    let a = write(&dir.path().join("a.mcap"), &s, v2_opts(4096));
    let b = write(&dir.path().join("b.mcap"), &s, v2_opts(1));
    assert!(
        a == b,
        "v2: channel capacity 1 and 4096 (two runs) give different bytes"
    );
    let again = write(&dir.path().join("c.mcap"), &s, v2_opts(4096));
    assert!(a == again, "v2: the same scenario gave different bytes");
    if let Ok(keep) = std::env::var("FRUITDEM_KEEP_V2_LOG") {
        std::fs::write(keep, &a).unwrap();
    }

    let r1 = read_all(&v1_bytes);
    let r2 = read_all(&a);
    // Every non-contact message is the same in both files.
    let contact_v1 = [
        topics::CONTACT_BEGIN,
        topics::CONTACT_PEAK,
        topics::CONTACT_END,
    ];
    let contact_v2 = [
        topics::V2_CONTACT_BEGIN,
        topics::V2_CONTACT_PEAK,
        topics::V2_CONTACT_END,
    ];
    let rest = |r: &[Rec], skip: &[&str]| -> Vec<(String, u64, Vec<u8>)> {
        r.iter()
            .filter(|m| !skip.contains(&m.topic.as_str()))
            .map(|m| (m.topic.clone(), m.log_time, m.data.clone()))
            .collect()
    };
    assert!(
        rest(&r1, &contact_v1) == rest(&r2, &contact_v2),
        "non-contact channels differ"
    );
    assert!(r2.iter().all(|m| !contact_v1.contains(&m.topic.as_str())));

    // The events emitted before the shaking started are before its message in both files.
    let before_shaking_v1 = r1
        .iter()
        .take_while(|m| m.topic != topics::SHAKING_STARTED)
        .filter(|m| contact_v1.contains(&m.topic.as_str()))
        .count();
    let before_shaking_v2: u32 = r2
        .iter()
        .take_while(|m| m.topic != topics::SHAKING_STARTED)
        .map(|m| match m.topic.as_str() {
            topics::V2_CONTACT_BEGIN => {
                v2::ContactBeginBatch::decode(&m.data[..])
                    .unwrap()
                    .event_count
            }
            topics::V2_CONTACT_PEAK => {
                v2::ContactPeakBatch::decode(&m.data[..])
                    .unwrap()
                    .event_count
            }
            topics::V2_CONTACT_END => {
                v2::ContactEndBatch::decode(&m.data[..])
                    .unwrap()
                    .event_count
            }
            _ => 0,
        })
        .sum();
    assert!(r1.iter().any(|m| m.topic == topics::SHAKING_STARTED));
    assert!(before_shaking_v1 > 0);
    assert_eq!(before_shaking_v2 as usize, before_shaking_v1);

    // v1 events, per kind, in log order.
    let mut b1 = Vec::new();
    let mut p1 = Vec::new();
    let mut e1 = Vec::new();
    for m in &r1 {
        match m.topic.as_str() {
            topics::CONTACT_BEGIN => b1.push(v1::ContactBegin::decode(&m.data[..]).unwrap()),
            topics::CONTACT_PEAK => p1.push(v1::ContactPeak::decode(&m.data[..]).unwrap()),
            topics::CONTACT_END => e1.push(v1::ContactEnd::decode(&m.data[..]).unwrap()),
            _ => {}
        }
    }
    // v2 batches in file order, decoded with the schema names of the file.
    let info = r2
        .iter()
        .find(|m| m.topic == topics::RUN_INFO)
        .map(|m| v1::RunInfo::decode(&m.data[..]).unwrap())
        .expect("run info");
    let mut batches = Vec::new();
    for m in &r2 {
        let batch = match m.schema.as_str() {
            "fruitdem.v2.ContactBeginBatch" => {
                assert_eq!(m.topic, topics::V2_CONTACT_BEGIN);
                v2::Batch::Begin(v2::ContactBeginBatch::decode(&m.data[..]).unwrap())
            }
            "fruitdem.v2.ContactPeakBatch" => {
                assert_eq!(m.topic, topics::V2_CONTACT_PEAK);
                v2::Batch::Peak(v2::ContactPeakBatch::decode(&m.data[..]).unwrap())
            }
            "fruitdem.v2.ContactEndBatch" => {
                assert_eq!(m.topic, topics::V2_CONTACT_END);
                v2::Batch::End(v2::ContactEndBatch::decode(&m.data[..]).unwrap())
            }
            _ => continue,
        };
        batches.push(batch);
    }
    let events = v2::expand(&info, &batches).expect("expand");
    let mut b2 = Vec::new();
    let mut p2 = Vec::new();
    let mut e2 = Vec::new();
    for e in events {
        match e {
            v2::Event::Begin(m) => b2.push(m),
            v2::Event::Peak(m) => p2.push(m),
            v2::Event::End(m) => e2.push(m),
        }
    }
    assert!(
        b1.len() > 100 && p1.len() > 100,
        "{} begins, {} peaks",
        b1.len(),
        p1.len()
    );
    assert_eq!(
        (b2.len(), p2.len(), e2.len()),
        (b1.len(), p1.len(), e1.len())
    );

    for (x, y) in b2.iter().zip(&b1) {
        let id = y.contact_id;
        assert_eq!(
            (x.contact_id, x.time_s, x.apple_id, x.other, x.settling),
            (id, y.time_s, y.apple_id, y.other, y.settling),
            "begin {id}"
        );
        assert_eq!(x.effective_radius_m, y.effective_radius_m, "begin {id} R*");
        assert_eq!(x.effective_mass_kg, y.effective_mass_kg, "begin {id} m*");
        assert!(
            f32_close(x.impact_speed_m_per_s, y.impact_speed_m_per_s),
            "begin {id}"
        );
    }

    // Octahedral bound, derived here: u, v rounded by ≤ 1/(2·32767), z = 1 − |u| − |v| by
    // ≤ 1/32767, octahedron points ≥ 1/√3 from the centre; + a little for the float32-free
    // f64 arithmetic.
    let h: f64 = 1.0 / 32767.0;
    let bound = (h * h / 4.0 + h * h / 4.0 + h * h).sqrt() * 3f64.sqrt() * (1.0 + 1e-9);
    let mut apple_apple = 0;
    let mut settling_differs = 0;
    let settling_of_begin: std::collections::BTreeMap<u64, bool> =
        b1.iter().map(|b| (b.contact_id, b.settling)).collect();
    for (x, y) in p2.iter().zip(&p1) {
        let id = y.contact_id;
        assert_eq!(
            (x.contact_id, x.time_s, x.apple_id, x.other, x.settling),
            (id, y.time_s, y.apple_id, y.other, y.settling),
            "peak of {id}"
        );
        assert_eq!(x.peak_index, y.peak_index, "peak of {id}");
        assert_eq!(x.effective_radius_m, y.effective_radius_m, "peak of {id}");
        assert!(f32_close(x.force_n, y.force_n) && f32_close(x.overlap_m, y.overlap_m));
        let (px, py) = (x.point_body_unit.unwrap(), y.point_body_unit.unwrap());
        assert!(
            angle(&px, &py) <= bound,
            "peak of {id}: point off by {}",
            angle(&px, &py)
        );
        assert_eq!(
            x.other_point_body_unit.is_some(),
            y.other_point_body_unit.is_some()
        );
        if let (Some(a), Some(b)) = (x.other_point_body_unit, y.other_point_body_unit) {
            apple_apple += 1;
            assert!(angle(&a, &b) <= bound, "peak of {id}: other point");
        }
        if settling_of_begin[&id] != y.settling {
            settling_differs += 1;
        }
    }
    assert!(apple_apple > 10, "{apple_apple} apple–apple peaks");
    eprintln!("{settling_differs} peaks whose settling flag differs from their begin's");

    let mut open = 0;
    for (x, y) in e2.iter().zip(&e1) {
        let id = y.contact_id;
        assert_eq!(
            (x.contact_id, x.time_s, x.apple_id, x.other, x.settling),
            (id, y.time_s, y.apple_id, y.other, y.settling),
            "end {id}"
        );
        assert_eq!(
            (x.duration_s, x.open_at_end, x.peak_count),
            (y.duration_s, y.open_at_end, y.peak_count),
            "end {id}"
        );
        for (u, v) in [
            (x.max_force_n, y.max_force_n),
            (x.normal_impulse_n_s, y.normal_impulse_n_s),
            (x.max_overlap_m, y.max_overlap_m),
            (x.dissipated_energy_j, y.dissipated_energy_j),
            (x.plastic_work_j, y.plastic_work_j),
        ] {
            assert!(f32_close(u, v), "end {id}: {u} vs {v}");
        }
        open += usize::from(y.open_at_end);
    }
    assert!(open > 0, "the run ends with contacts open (apples at rest)");

    // The per-batch envelope: batch_max_force_n is the largest force of the batch's peaks.
    for b in &batches {
        if let v2::Batch::Peak(p) = b {
            let m = p.force_n.iter().copied().fold(f32::MIN, f32::max);
            assert_eq!(p.batch_max_force_n, m);
            assert_eq!(p.event_count as usize, p.force_n.len());
        }
    }
    // The v2 file is smaller.
    assert!(
        a.len() < v1_bytes.len(),
        "{} vs {}",
        a.len(),
        v1_bytes.len()
    );
}

#[test]
fn v2_open_window_reaches_the_file_without_a_summary() {
    use fruitdem_sim::sink::{EventSink, LogMessage};
    // A run that stops without its RunSummary (e.g. an early return): the events of the open
    // window are still written when the writer finishes.
    let info = v1::RunInfo {
        schema_version: v1::SCHEMA_VERSION,
        dt_s: 1e-4,
        apples: vec![v1::Apple {
            id: 0,
            radius_m: 0.04,
            mass_kg: 0.2,
            ..Default::default()
        }],
        ..Default::default()
    };
    let floor = Some(v1::Other {
        body: Some(v1::other::Body::Wall(v1::Wall::Floor as i32)),
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.mcap");
    let mut w = LogWriter::create(&path, false, v2_opts(4096)).unwrap();
    let sink = w.sink();
    sink.send(LogMessage::RunInfo(info.clone())).unwrap();
    sink.send(LogMessage::Begin(v1::ContactBegin {
        contact_id: 0,
        time_s: 5.0 * 1e-4,
        apple_id: 0,
        other: floor,
        impact_speed_m_per_s: 0.5,
        ..Default::default()
    }))
    .unwrap();
    sink.send(LogMessage::Peak(v1::ContactPeak {
        contact_id: 0,
        time_s: 9.0 * 1e-4,
        apple_id: 0,
        other: floor,
        force_n: 30.0,
        point_body_unit: Some(v1::Vec3 {
            x: 0.0,
            y: 0.0,
            z: -1.0,
        }),
        ..Default::default()
    }))
    .unwrap();
    w.finish().unwrap();
    let recs = read_all(&std::fs::read(&path).unwrap());
    let topics_written: Vec<&str> = recs.iter().map(|r| r.topic.as_str()).collect();
    assert_eq!(
        topics_written,
        [
            topics::RUN_INFO,
            topics::V2_CONTACT_BEGIN,
            topics::V2_CONTACT_PEAK
        ]
    );
    let mut x = v2::Expander::new(&info).unwrap();
    let b = x
        .begins(&v2::ContactBeginBatch::decode(&recs[1].data[..]).unwrap())
        .unwrap();
    let p = x
        .peaks(&v2::ContactPeakBatch::decode(&recs[2].data[..]).unwrap())
        .unwrap();
    assert_eq!((b.len(), p.len()), (1, 1));
    assert_eq!(b[0].time_s, 5.0 * 1e-4);
    assert_eq!((p[0].time_s, p[0].force_n), (9.0 * 1e-4, 30.0));
    // No summary: the batches' log time is the latest time seen (the window would end at 0.1 s).
    assert_eq!(recs[2].log_time, 900_000);
}
