//! Tests of the MCAP event-log writer (`fruitdem_sim::log`).
//!
//! The message sequences are built by hand here (no physics), except in
//! `simulator_run_round_trips_through_the_log`, which runs a short real scenario.
//!
//! Environment:
//! - `FRUITDEM_KEEP_LOG=FILE` keeps the synthetic log of `round_trip_messages_read_back_identical`
//!   at FILE (for the external checkers in ../shared/tools).
//! - `FRUITDEM_KEEP_SIM_LOG=FILE` keeps the log of the short simulator run.
//! - `FRUITDEM_LOG_SIZE_MINUTES=N` makes `size_per_message_kind_report` write N simulated
//!   minutes of an 83-apple, 25 Hz synthetic stream and print the sizes (default 0.2 minutes).
use foxglove::messages::{FrameTransforms, PointCloud, SceneUpdate};
use fruitdem_schemas::{topics, v1};
use fruitdem_sim::log::{
    LogError, LogWriter, WriterOptions, WriterStats, SEND_BATCH_MESSAGES, VIEWER_GRID_M,
};
use fruitdem_sim::sink::{EventSink, LogMessage, SinkError};
use prost::Message as _;
use std::collections::BTreeMap;
use std::path::Path;

#[path = "common/records.rs"]
mod records;
use records::{read_all, read_prefix, Rec};

// ---------------------------------------------------------------------------------------------
// Synthetic message sequences

/// A small deterministic generator (SplitMix64), so the tests need no RNG crate.
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

const SCENARIO_TOML: &str = "name = \"synthetic\"\nseed = 7\n\n[time]\ndt_s = 1e-4\n";

fn run_info(n_apples: u32) -> v1::RunInfo {
    v1::RunInfo {
        schema_version: v1::SCHEMA_VERSION,
        program_name: "fruitdem-sim".into(),
        program_version: "0.1.0-test".into(),
        scenario_toml: SCENARIO_TOML.into(),
        seed: 7,
        dt_s: 1e-4,
        shaking_start_s: -1.0,
        shaking_duration_s: 10.0,
        apples: (0..n_apples)
            .map(|i| v1::Apple {
                id: i,
                radius_m: 0.0368 + 0.0020 * f64::from(i % 11) / 10.0,
                mass_kg: 0.18,
                moment_of_inertia_kg_m2: 1.0e-4,
            })
            .collect(),
        r#box: Some(v1::BoxGeometry {
            length_x_m: 0.45,
            width_y_m: 0.45,
            height_z_m: 0.5,
            walls: vec![1, 2, 3, 4, 5],
        }),
        state_rate_hz: 25.0,
        physics_summary: "synthetic".into(),
        scenario_name: "synthetic".into(),
    }
}

fn other_wall(w: v1::Wall) -> Option<v1::Other> {
    Some(v1::Other {
        body: Some(v1::other::Body::Wall(w as i32)),
    })
}

fn other_apple(id: u32) -> Option<v1::Other> {
    Some(v1::Other {
        body: Some(v1::other::Body::AppleId(id)),
    })
}

/// RunInfo, ShakingStarted, `n_states` states at 25 Hz with apples moving a little, a
/// begin/peak/peak/end contact every third state, and a RunSummary.
fn synthetic(n_apples: u32, n_states: u32, seed: u64) -> Vec<LogMessage> {
    let mut rng = Mix(seed);
    let mut out = vec![LogMessage::RunInfo(run_info(n_apples))];
    let n = n_apples as usize;
    let mut pos: Vec<f32> = (0..n)
        .flat_map(|i| {
            let (gx, gy) = ((i % 5) as f32, ((i / 5) % 5) as f32);
            let layer = (i / 25) as f32;
            [-0.18 + 0.09 * gx, -0.18 + 0.09 * gy, 0.038 + 0.076 * layer]
        })
        .collect();
    let mut contact_id = 0u64;
    for k in 0..n_states {
        let t = f64::from(k) / 25.0;
        if k == 3 {
            out.push(LogMessage::ShakingStarted(v1::ShakingStarted {
                time_s: t,
                kinetic_energy_j: 1e-6,
            }));
        }
        for p in pos.iter_mut() {
            *p += (rng.unit() as f32 - 0.5) * 2e-3;
        }
        let orientations: Vec<f32> = (0..n)
            .flat_map(|_| {
                let a = rng.unit() * std::f64::consts::PI;
                [0.0, 0.0, (a / 2.0).sin() as f32, (a / 2.0).cos() as f32]
            })
            .collect();
        let box_z_m = 0.01 * (2.0 * std::f64::consts::PI * 4.0 * t).sin();
        out.push(LogMessage::State(v1::AppleStates {
            time_s: t,
            positions_m: pos.clone(),
            orientations,
            box_z_m,
            box_velocity_z_m_per_s: 0.25 * (2.0 * std::f64::consts::PI * 4.0 * t).cos(),
            kinetic_energy_j: rng.unit(),
        }));
        if k % 3 == 1 {
            contact_id += 1;
            let apple_id = (rng.next() % u64::from(n_apples)) as u32;
            let other = if contact_id.is_multiple_of(2) {
                other_wall(v1::Wall::Floor)
            } else {
                other_apple((apple_id + 1) % n_apples)
            };
            let t0 = t + 0.001;
            out.push(LogMessage::Begin(v1::ContactBegin {
                contact_id,
                time_s: t0,
                apple_id,
                other,
                impact_speed_m_per_s: rng.unit(),
                impact_speed_clamped_m_per_s: 0.5,
                k_n_per_m1_5: 6.0e5,
                c_kg_per_m0_5_s: 700.0,
                settling: k < 3,
                effective_radius_m: 0.0378,
                effective_mass_kg: 0.18,
            }));
            for peak_index in 0..2u32 {
                out.push(LogMessage::Peak(v1::ContactPeak {
                    contact_id,
                    time_s: t0 + 0.002 + 0.004 * f64::from(peak_index),
                    apple_id,
                    other,
                    force_n: 20.0 + 60.0 * rng.unit(),
                    overlap_m: 1e-3 * rng.unit(),
                    point_body_unit: Some(v1::Vec3 {
                        x: 0.0,
                        y: 0.0,
                        z: -1.0,
                    }),
                    other_point_body_unit: None,
                    settling: k < 3,
                    peak_index,
                    effective_radius_m: 0.0378,
                }));
            }
            out.push(LogMessage::End(v1::ContactEnd {
                contact_id,
                time_s: t0 + 0.012,
                apple_id,
                other,
                duration_s: 0.012,
                max_force_n: 80.0,
                normal_impulse_n_s: 0.3,
                max_overlap_m: 1e-3,
                dissipated_energy_j: 0.01,
                plastic_work_j: 0.0,
                settling: k < 3,
                open_at_end: false,
                peak_count: 2,
            }));
        }
    }
    let end = f64::from(n_states) / 25.0;
    out.push(LogMessage::Summary(v1::RunSummary {
        end_time_s: end,
        steps: (end / 1e-4) as u64,
        interrupted: false,
        error: String::new(),
        contacts: contact_id,
        peaks: 2 * contact_id,
        wall_time_s: 0.0,
        channel_blocked_s: 0.0,
        open_contacts: 0,
        shaking_start_s: 3.0 / 25.0,
    }));
    out
}

fn topic_of(m: &LogMessage) -> &'static str {
    match m {
        LogMessage::RunInfo(_) => topics::RUN_INFO,
        LogMessage::ShakingStarted(_) => topics::SHAKING_STARTED,
        LogMessage::Begin(_) => topics::CONTACT_BEGIN,
        LogMessage::Peak(_) => topics::CONTACT_PEAK,
        LogMessage::End(_) => topics::CONTACT_END,
        LogMessage::State(_) => topics::APPLE_STATES,
        LogMessage::Summary(_) => topics::RUN_SUMMARY,
    }
}

/// Decode a message of one of our topics; None for the viewer topics.
fn decode(topic: &str, data: &[u8]) -> Option<LogMessage> {
    let m = match topic {
        topics::RUN_INFO => LogMessage::RunInfo(v1::RunInfo::decode(data).ok()?),
        topics::SHAKING_STARTED => {
            LogMessage::ShakingStarted(v1::ShakingStarted::decode(data).ok()?)
        }
        topics::CONTACT_BEGIN => LogMessage::Begin(v1::ContactBegin::decode(data).ok()?),
        topics::CONTACT_PEAK => LogMessage::Peak(v1::ContactPeak::decode(data).ok()?),
        topics::CONTACT_END => LogMessage::End(v1::ContactEnd::decode(data).ok()?),
        topics::APPLE_STATES => LogMessage::State(v1::AppleStates::decode(data).ok()?),
        topics::RUN_SUMMARY => LogMessage::Summary(v1::RunSummary::decode(data).ok()?),
        _ => return None,
    };
    Some(m)
}

// ---------------------------------------------------------------------------------------------
// Writing and reading

fn write_log(path: &Path, msgs: &[LogMessage], opts: WriterOptions) -> WriterStats {
    let mut w = LogWriter::create(path, true, opts).expect("create log");
    for m in msgs {
        w.sink().send(m.clone()).expect("send");
    }
    w.finish().expect("finish")
}

/// round(t · 1e9), computed here independently of the writer.
fn expected_ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

fn small_chunks() -> WriterOptions {
    WriterOptions {
        chunk_size_bytes: 16 * 1024,
        viewer_rate_hz: 0.0,
        ..WriterOptions::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Tests

#[test]
fn round_trip_messages_read_back_identical() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rt.mcap");
    let msgs = synthetic(12, 120, 1);
    let stats = write_log(&path, &msgs, small_chunks());
    let bytes = std::fs::read(&path).unwrap();
    if let Ok(keep) = std::env::var("FRUITDEM_KEEP_LOG") {
        std::fs::copy(&path, keep).unwrap();
    }
    let recs = read_all(&bytes);

    // Our messages, in order, decoded with prost, identical to what was sent.
    let ours: Vec<&Rec> = recs
        .iter()
        .filter(|r| {
            !r.topic.starts_with("/scene")
                && r.topic != topics::TF
                && r.topic != topics::APPLE_POINTS
        })
        .collect();
    assert_eq!(ours.len(), msgs.len());
    let mut seq_per_topic: BTreeMap<&str, u32> = BTreeMap::new();
    for (r, m) in ours.iter().zip(&msgs) {
        assert_eq!(r.topic, topic_of(m));
        let decoded = decode(&r.topic, &r.data).expect("decodes");
        assert_eq!(&decoded, m);
        assert_eq!(
            r.log_time,
            expected_ns(m.time_s()),
            "log_time of {}",
            r.topic
        );
        assert_eq!(r.publish_time, r.log_time);
        let s = seq_per_topic.entry(topic_of(m)).or_insert(0);
        assert_eq!(r.sequence, *s, "sequence on {}", r.topic);
        *s += 1;
        // Schema name is fruitdem.v1.<Message>.
        let expected_schema = match m {
            LogMessage::RunInfo(_) => "fruitdem.v1.RunInfo",
            LogMessage::ShakingStarted(_) => "fruitdem.v1.ShakingStarted",
            LogMessage::Begin(_) => "fruitdem.v1.ContactBegin",
            LogMessage::Peak(_) => "fruitdem.v1.ContactPeak",
            LogMessage::End(_) => "fruitdem.v1.ContactEnd",
            LogMessage::State(_) => "fruitdem.v1.AppleStates",
            LogMessage::Summary(_) => "fruitdem.v1.RunSummary",
        };
        assert_eq!(r.schema, expected_schema);
    }

    // Counts per topic: as sent, and one message per viewer topic per state (rate 0).
    let mut sent: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &msgs {
        *sent.entry(topic_of(m)).or_default() += 1;
    }
    let n_states = sent[topics::APPLE_STATES];
    sent.insert(topics::SCENE, n_states);
    sent.insert(topics::TF, n_states);
    sent.insert(topics::APPLE_POINTS, n_states);
    let mut got: BTreeMap<&str, u64> = BTreeMap::new();
    for r in &recs {
        *got.entry(
            [
                topics::RUN_INFO,
                topics::SHAKING_STARTED,
                topics::RUN_SUMMARY,
                topics::CONTACT_BEGIN,
                topics::CONTACT_PEAK,
                topics::CONTACT_END,
                topics::APPLE_STATES,
                topics::SCENE,
                topics::TF,
                topics::APPLE_POINTS,
            ]
            .into_iter()
            .find(|t| *t == r.topic)
            .expect("known topic"),
        )
        .or_default() += 1;
    }
    assert_eq!(got, sent);
    assert_eq!(stats.messages, recs.len() as u64);
    assert_eq!(stats.file_bytes, bytes.len() as u64);
    for t in &stats.topics {
        assert_eq!(t.messages, got[t.topic.as_str()], "stats of {}", t.topic);
    }

    // Summary section: statistics, zstd chunk indexes with message indexes, attachment,
    // metadata.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("has a summary");
    let st = summary.stats.as_ref().expect("statistics");
    assert_eq!(st.message_count, recs.len() as u64);
    assert_eq!(st.message_start_time, 0);
    assert_eq!(
        st.message_end_time,
        recs.iter().map(|r| r.log_time).max().unwrap()
    );
    assert_eq!(st.channel_count, 10);
    assert!(
        summary.chunk_indexes.len() > 3,
        "small chunks give several chunks"
    );
    assert_eq!(stats.chunks, summary.chunk_indexes.len() as u64);
    for ci in &summary.chunk_indexes {
        assert_eq!(ci.compression, "zstd");
        assert!(!ci.message_index_offsets.is_empty());
    }
    assert_eq!(summary.attachment_indexes.len(), 1);
    let att = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
    assert_eq!(att.name, "scenario.toml");
    assert_eq!(att.media_type, "application/toml");
    assert_eq!(att.log_time, 0);
    assert_eq!(&*att.data, SCENARIO_TOML.as_bytes());
    assert_eq!(summary.metadata_indexes.len(), 1);
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(meta.name, "fruitdem");
    assert_eq!(meta.metadata["seed"], "7");
    assert_eq!(meta.metadata["program_version"], "0.1.0-test");
    assert_eq!(meta.metadata["scenario_name"], "synthetic");
    // The writer settings that, with the scenario, fix the bytes (small_chunks()).
    assert_eq!(meta.metadata["writer_zstd_level"], "3");
    assert_eq!(
        meta.metadata["writer_chunk_size_bytes"],
        (16 * 1024).to_string()
    );
    assert_eq!(meta.metadata["writer_viewer_channels"], "true");
    assert_eq!(meta.metadata["writer_viewer_rate_hz"], "0");
    // Every channel's schema is embedded; ours carry the fruitdem FileDescriptorSet.
    for ch in summary.channels.values() {
        let s = ch.schema.as_ref().expect("schema");
        assert_eq!(s.encoding, "protobuf");
        assert_eq!(ch.message_encoding, "protobuf");
        if s.name.starts_with("fruitdem.v1.") {
            assert_eq!(&*s.data, v1::FILE_DESCRIPTOR_SET);
        }
    }
}

#[test]
fn viewer_messages_match_the_states() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("viewer.mcap");
    let msgs = synthetic(7, 30, 2);
    let info = match &msgs[0] {
        LogMessage::RunInfo(i) => i.clone(),
        _ => unreachable!(),
    };
    write_log(&path, &msgs, small_chunks());
    let recs = read_all(&std::fs::read(&path).unwrap());
    let states: Vec<&v1::AppleStates> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMessage::State(s) => Some(s),
            _ => None,
        })
        .collect();
    let scenes: Vec<&Rec> = recs.iter().filter(|r| r.topic == topics::SCENE).collect();
    let tfs: Vec<&Rec> = recs.iter().filter(|r| r.topic == topics::TF).collect();
    let clouds: Vec<&Rec> = recs
        .iter()
        .filter(|r| r.topic == topics::APPLE_POINTS)
        .collect();
    assert_eq!(scenes.len(), states.len());
    assert_eq!(scenes[0].schema, "foxglove.SceneUpdate");
    assert_eq!(tfs[0].schema, "foxglove.FrameTransforms");
    assert_eq!(clouds[0].schema, "foxglove.PointCloud");
    for (i, s) in states.iter().enumerate() {
        let t = expected_ns(s.time_s);
        // /tf: world → box, translated by box_z_m.
        assert_eq!(tfs[i].log_time, t);
        let tf = FrameTransforms::decode(&*tfs[i].data).unwrap();
        assert_eq!(tf.transforms.len(), 1);
        let f = &tf.transforms[0];
        assert_eq!(
            (f.parent_frame_id.as_str(), f.child_frame_id.as_str()),
            ("world", "box")
        );
        let tr = f.translation.unwrap();
        assert_eq!((tr.x, tr.y, tr.z), (0.0, 0.0, s.box_z_m));
        // /scene: one sphere per apple of diameter 2r at the state position, in world.
        assert_eq!(scenes[i].log_time, t);
        let sc = SceneUpdate::decode(&*scenes[i].data).unwrap();
        let apples = sc
            .entities
            .iter()
            .find(|e| e.id == "apples")
            .expect("apples entity");
        assert_eq!(apples.frame_id, "world");
        assert_eq!(apples.spheres.len(), info.apples.len());
        for (j, sp) in apples.spheres.iter().enumerate() {
            let d = sp.size.unwrap();
            let r = info.apples[j].radius_m;
            assert_eq!((d.x, d.y, d.z), (2.0 * r, 2.0 * r, 2.0 * r));
            let p = sp.pose.unwrap().position.unwrap();
            // Drawn on the viewer grid: within half a grid step of the state, and on the grid.
            let q = &s.positions_m[3 * j..3 * j + 3];
            for (drawn, state) in [p.x, p.y, p.z].into_iter().zip(q) {
                let err = (drawn - f64::from(*state)).abs();
                assert!(err <= VIEWER_GRID_M / 2.0, "sphere {j}: {drawn} vs {state}");
                let steps = drawn / VIEWER_GRID_M;
                assert_eq!(steps, steps.round(), "sphere {j}: {drawn} not on the grid");
            }
            assert!(sp.color.unwrap().a > 0.0, "visible");
        }
        let container = sc
            .entities
            .iter()
            .find(|e| e.id == "box")
            .expect("box entity");
        assert_eq!(container.frame_id, "box");
        let cube = container.cubes[0].size.unwrap();
        assert_eq!((cube.x, cube.y, cube.z), (0.45, 0.45, 0.5));
        let edges = &container.lines[0].points;
        assert_eq!(edges.len(), 24, "12 edges as a line list");
        for e in edges {
            assert_eq!(e.x.abs(), 0.225);
            assert_eq!(e.y.abs(), 0.225);
            assert!(e.z == 0.0 || e.z == 0.5);
        }
        // /apples/points: x, y, z float32 little-endian, stride 12.
        let pc = PointCloud::decode(&*clouds[i].data).unwrap();
        assert_eq!(pc.frame_id, "world");
        assert_eq!(pc.point_stride, 12);
        let names: Vec<&str> = pc.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y", "z"]);
        let decoded: Vec<f32> = pc
            .data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(decoded.len(), s.positions_m.len());
        for (k, (drawn, state)) in decoded.iter().zip(&s.positions_m).enumerate() {
            let err = (f64::from(*drawn) - f64::from(*state)).abs();
            assert!(
                err <= VIEWER_GRID_M / 2.0,
                "point value {k}: {drawn} vs {state}"
            );
        }
    }
}

#[test]
fn viewer_rate_decimates_in_simulated_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rate.mcap");
    // 100 states at 25 Hz = 4 s; at 5 Hz, every 5th state: 20 viewer messages, at t = 0, 0.2, ...
    let msgs = synthetic(3, 100, 3);
    let opts = WriterOptions {
        viewer_rate_hz: 5.0,
        ..small_chunks()
    };
    write_log(&path, &msgs, opts);
    let recs = read_all(&std::fs::read(&path).unwrap());
    let scene_times: Vec<u64> = recs
        .iter()
        .filter(|r| r.topic == topics::SCENE)
        .map(|r| r.log_time)
        .collect();
    let expected: Vec<u64> = (0..20)
        .map(|k| expected_ns(f64::from(k * 5) / 25.0))
        .collect();
    assert_eq!(scene_times, expected);
    let states = recs
        .iter()
        .filter(|r| r.topic == topics::APPLE_STATES)
        .count();
    assert_eq!(states, 100, "the state channel itself is not decimated");

    // Viewer channels off: none of the three topics exist.
    let path2 = dir.path().join("noviewer.mcap");
    let opts = WriterOptions {
        viewer_channels: false,
        ..small_chunks()
    };
    write_log(&path2, &msgs, opts);
    let bytes = std::fs::read(&path2).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut names: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    names.sort();
    assert_eq!(names.len(), 7);
    assert!(!names.iter().any(|t| t == topics::SCENE || t == topics::TF));
}

#[test]
fn channel_capacity_1_and_4096_give_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let msgs = synthetic(20, 200, 4);
    let mut files = Vec::new();
    // 1: every message on its own; 3: batches of 3; 700: one batch of 256 plus a partial one
    // in flight; 4096: the default (16 batches of 256).
    for cap in [1usize, 3, 700, 4096] {
        let path = dir.path().join(format!("cap{cap}.mcap"));
        let opts = WriterOptions {
            channel_capacity: cap,
            chunk_size_bytes: 32 * 1024,
            ..WriterOptions::default()
        };
        write_log(&path, &msgs, opts);
        files.push(std::fs::read(&path).unwrap());
    }
    assert!(files[0].len() > 10_000);
    for (f, cap) in files.iter().zip([1, 3, 700, 4096]).skip(1) {
        assert!(files[0] == *f, "capacity {cap} changed the bytes");
    }
}

/// This thread's CPU time (s), read here from Linux's `/proc/thread-self/schedstat`
/// independently of the writer's own reading.
#[cfg(target_os = "linux")]
fn own_thread_cpu_s() -> f64 {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap();
    let ns: u64 = text.split_whitespace().next().unwrap().parse().unwrap();
    ns as f64 * 1e-9
}

/// The writer reports its own thread's CPU time: more than nothing, no more than the wall
/// time it lived, and not the sending thread's, which burns 0.4 s of CPU while the writer
/// waits for its first message.
#[cfg(target_os = "linux")]
#[test]
fn the_writer_reports_the_cpu_time_of_its_own_thread() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cpu.mcap");
    let msgs = synthetic(20, 400, 5);
    let started = std::time::Instant::now();
    let mut w = LogWriter::create(&path, true, WriterOptions::default()).expect("create log");
    let burn_until = own_thread_cpu_s() + 0.4;
    let mut x = 1u64;
    while own_thread_cpu_s() < burn_until {
        for _ in 0..10_000 {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        }
    }
    std::hint::black_box(x);
    for m in &msgs {
        w.sink().send(m.clone()).expect("send");
    }
    let stats = w.finish().expect("finish");
    let lived_s = started.elapsed().as_secs_f64();
    let cpu_s = stats.writer_cpu_s.expect("Linux tells a thread's CPU time");
    assert!(cpu_s > 0.0, "writer CPU {cpu_s} s");
    assert!(
        cpu_s <= lived_s,
        "writer CPU {cpu_s} s over its {lived_s} s of life"
    );
    assert!(
        cpu_s < 0.2,
        "writer CPU {cpu_s} s includes the sender's 0.4 s (a process-wide or wrong thread's time)"
    );
    // The same messages at zstd level 19 make the writer thread itself work many times more
    // than at level 1 (zstd's slowest levels against its fastest), and so its CPU time.
    let cpu_at = |level: i32| {
        let opts = WriterOptions {
            zstd_level: level,
            ..WriterOptions::default()
        };
        let s = write_log(&path, &msgs, opts);
        (s.writer_cpu_s.expect("Linux"), s.file_bytes)
    };
    let (fast, fast_bytes) = cpu_at(1);
    let (slow, slow_bytes) = cpu_at(19);
    eprintln!(
        "writer CPU: level 1 {fast:.4} s ({fast_bytes} B), level 19 {slow:.4} s ({slow_bytes} B)"
    );
    assert!(
        slow > 3.0 * fast,
        "writer CPU at zstd 19 {slow} s against {fast} s at zstd 1"
    );
}

/// Sends `msgs` to a writer on a channel of 8 batches with turns on (`take_turns(true)`),
/// never asking `wants_core`, on a thread of its own; the file's bytes, or `None` if that did
/// not end within a minute.
fn write_with_turns_never_asked(path: &Path, msgs: Vec<LogMessage>) -> Option<Vec<u8>> {
    let (done, finished) = std::sync::mpsc::channel();
    let p = path.to_path_buf();
    std::thread::spawn(move || {
        let opts = WriterOptions {
            channel_capacity: 8 * SEND_BATCH_MESSAGES,
            ..small_chunks()
        };
        let mut w = LogWriter::create(&p, true, opts).expect("create log");
        w.sink().take_turns(true);
        for m in msgs {
            w.sink().send(m).expect("send");
        }
        w.finish().expect("finish");
        let _ = done.send(());
    });
    finished
        .recv_timeout(std::time::Duration::from_secs(60))
        .ok()
        .map(|()| std::fs::read(path).unwrap())
}

#[test]
fn turns_never_make_the_sink_and_the_writer_wait_for_each_other() {
    // With turns on the writer takes a batch only in its turn, which only `wants_core` and a
    // full channel give it. Nobody asks here, so the channel (8 batches) fills: the sink must
    // give the writer its turn before it blocks, and for good when it finishes, else this
    // hangs. The bytes are those of a log written without turns.
    let dir = tempfile::tempdir().unwrap();
    let msgs = synthetic(83, 1500, 4);
    assert!(
        msgs.len() > 12 * SEND_BATCH_MESSAGES,
        "{} messages",
        msgs.len()
    );
    let plain = dir.path().join("plain.mcap");
    write_log(
        &plain,
        &msgs,
        WriterOptions {
            channel_capacity: 8 * SEND_BATCH_MESSAGES,
            ..small_chunks()
        },
    );
    let turns = write_with_turns_never_asked(&dir.path().join("turns.mcap"), msgs)
        .expect("the sink and the writer waited for each other for a minute");
    assert!(
        turns == std::fs::read(&plain).unwrap(),
        "turns changed the bytes"
    );
}

#[test]
fn the_writer_gets_its_turn_at_three_quarters_and_gives_it_back_at_three_eighths() {
    // A channel of 8 batches: the writer's turn from 6 batches in flight until it has brought
    // them down to 3; out of its turn it takes none (at most the one it may have been
    // waiting for when the turns began).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("turns.mcap");
    let opts = WriterOptions {
        channel_capacity: 8 * SEND_BATCH_MESSAGES,
        ..small_chunks()
    };
    let msgs: Vec<LogMessage> = synthetic(83, 1500, 4)
        .into_iter()
        .filter(|m| !matches!(m, LogMessage::Summary(_)))
        .take(8 * SEND_BATCH_MESSAGES)
        .collect();
    assert_eq!(msgs.len(), 8 * SEND_BATCH_MESSAGES);
    let mut w = LogWriter::create(&path, true, opts).expect("create log");
    let sink = w.sink();
    assert!(!sink.wants_core(), "no turns before take_turns");
    sink.take_turns(true);
    let pause = || std::thread::sleep(std::time::Duration::from_millis(200));
    let mut it = msgs.iter().cloned();
    let mut send_batches = |sink: &mut dyn EventSink, k: usize| {
        for m in it.by_ref().take(k * SEND_BATCH_MESSAGES) {
            sink.send(m).expect("send");
        }
    };
    send_batches(sink, 5);
    pause();
    assert!(
        !sink.wants_core(),
        "5 (or 4) of 8 batches: still the step's turn"
    );
    send_batches(sink, 2);
    // A writer that took batches out of its turn would have emptied the channel by now.
    pause();
    assert!(
        sink.wants_core(),
        "7 (or 6) of 8 batches held: the writer's turn"
    );
    let start = std::time::Instant::now();
    while sink.wants_core() {
        assert!(
            start.elapsed().as_secs() < 30,
            "the writer did not work off its backlog in its turn"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // Back to the step's turn; one batch more stays in the channel until finishing gives the
    // writer the rest: every message reaches the file.
    send_batches(sink, 1);
    let (done, finished) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = done.send(w.finish().map(|_| ()).map_err(|e| e.to_string()));
    });
    let end = finished.recv_timeout(std::time::Duration::from_secs(60));
    end.expect("finish waited a minute for a writer out of its turn")
        .expect("finish");
    let got: Vec<LogMessage> = read_all(&std::fs::read(&path).unwrap())
        .iter()
        .filter_map(|r| decode(&r.topic, &r.data))
        .collect();
    assert!(got == msgs, "messages lost or changed");
}

#[test]
fn messages_of_a_partial_batch_reach_the_file_without_a_summary() {
    // A run that returns early sends no RunSummary (the message that flushes the sink's
    // batch): `finish` must still hand over the partial batch. 1 + 300 messages is not a
    // multiple of the batch size.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("partial.mcap");
    let msgs: Vec<LogMessage> = synthetic(5, 300, 2)
        .into_iter()
        .filter(|m| !matches!(m, LogMessage::Summary(_)))
        .collect();
    assert!(!msgs
        .len()
        .is_multiple_of(fruitdem_sim::log::SEND_BATCH_MESSAGES));
    write_log(&path, &msgs, WriterOptions::default());
    let got = read_all(&std::fs::read(&path).unwrap());
    let ours: Vec<_> = got
        .iter()
        .filter_map(|r| decode(&r.topic, &r.data))
        .collect();
    assert_eq!(ours.len(), msgs.len(), "messages lost");
    assert!(ours == msgs, "messages changed");
}

#[test]
fn writer_failure_surfaces_the_real_error() {
    // /dev/full accepts open() and fails every write with ENOSPC.
    let path = Path::new("/dev/full");
    assert!(path.exists(), "this test needs /dev/full (Linux)");
    // Capacity 1: the sender cannot run far ahead of the failed writer.
    let opts = WriterOptions {
        chunk_size_bytes: 4 * 1024,
        channel_capacity: 1,
        ..WriterOptions::default()
    };
    let mut w = LogWriter::create(path, true, opts).expect("open /dev/full");
    let mut send_error = None;
    for m in synthetic(30, 400, 5) {
        if let Err(e) = w.sink().send(m) {
            send_error = Some(e);
            break;
        }
    }
    let send_text = send_error.map(|SinkError::Writer(t)| t);
    let finish = w.finish();
    let finish_text = match &finish {
        Ok(_) => None,
        Err(e) => Some(e.to_string()),
    };
    // The sink must have stopped the simulation (a full device cannot take megabytes) ...
    let text = send_text.expect("send reports the writer failure");
    // ... with the OS error, naming the file, not "channel closed".
    assert!(
        text.contains("No space left on device"),
        "send error: {text}"
    );
    assert!(text.contains("/dev/full"), "send error: {text}");
    assert!(
        !text.to_lowercase().contains("closed"),
        "send error: {text}"
    );
    let ft = finish_text.expect("finish also reports the failure");
    assert!(ft.contains("No space left on device"), "finish error: {ft}");
}

#[test]
fn refuses_to_overwrite_an_existing_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("exists.mcap");
    std::fs::write(&path, b"precious").unwrap();
    let err = match LogWriter::create(&path, false, WriterOptions::default()) {
        Ok(_) => panic!("an existing file must not be overwritten"),
        Err(e) => e,
    };
    assert!(matches!(err, LogError::Exists { .. }), "{err:?}");
    let text = err.to_string();
    assert!(text.contains(&path.display().to_string()), "{text}");
    assert!(text.contains("--force"), "{text}");
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");

    // With overwrite the file is replaced by a valid log.
    let msgs = synthetic(2, 5, 6);
    let mut w = LogWriter::create(&path, true, WriterOptions::default()).unwrap();
    for m in &msgs {
        w.sink().send(m.clone()).unwrap();
    }
    w.finish().unwrap();
    let recs = read_all(&std::fs::read(&path).unwrap());
    assert_eq!(
        recs.iter().filter(|r| r.topic == topics::RUN_INFO).count(),
        1
    );

    // A directory that does not exist: a clear error naming the file.
    let bad = dir.path().join("no/such/dir/x.mcap");
    let err = LogWriter::create(&bad, false, WriterOptions::default())
        .err()
        .unwrap();
    assert!(matches!(err, LogError::Create { .. }), "{err:?}");
    assert!(err.to_string().contains("x.mcap"), "{err}");
}

#[test]
fn first_message_must_be_run_info() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("norunninfo.mcap");
    let msgs = synthetic(2, 5, 7);
    let mut w = LogWriter::create(&path, true, WriterOptions::default()).unwrap();
    // Skip the RunInfo: the writer must stop with a clear error, not panic.
    let mut send_err = None;
    for m in msgs.into_iter().skip(1) {
        if let Err(SinkError::Writer(t)) = w.sink().send(m) {
            send_err = Some(t);
            break;
        }
    }
    let err = w.finish().expect_err("finish reports the error");
    assert!(
        err.to_string()
            .contains("first message must be the RunInfo"),
        "{err}"
    );
    if let Some(t) = send_err {
        assert!(t.contains("RunInfo"), "{t}");
    }
}

#[test]
fn invalid_options_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("opt.mcap");
    let opts = WriterOptions {
        zstd_level: 0,
        ..WriterOptions::default()
    };
    let err = LogWriter::create(&path, false, opts)
        .err()
        .expect("zstd level 0 rejected");
    assert!(err.to_string().contains("zstd_level"), "{err}");
    assert!(!path.exists(), "no file left behind for a bad option");
}

#[test]
fn file_cut_at_random_points_yields_every_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.mcap");
    let msgs = synthetic(10, 200, 8);
    let opts = WriterOptions {
        chunk_size_bytes: 8 * 1024,
        ..WriterOptions::default()
    };
    write_log(&path, &msgs, opts);
    let bytes = std::fs::read(&path).unwrap();
    let full = read_all(&bytes);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // End offset and message count of each chunk (from the intact file's index).
    let mut chunks: Vec<(u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|ci| {
            let n = summary.stream_chunk(&bytes, ci).unwrap().count();
            (ci.chunk_start_offset + ci.chunk_length, n)
        })
        .collect();
    chunks.sort();
    assert!(chunks.len() >= 10, "{} chunks", chunks.len());
    let mut rng = Mix(99);
    let mut cuts: Vec<usize> = (0..20)
        .map(|_| (rng.next() % bytes.len() as u64) as usize)
        .collect();
    // Also a cut just after a chunk end and just before it.
    cuts.push(chunks[2].0 as usize);
    cuts.push(chunks[2].0 as usize - 1);
    for cut in cuts {
        let got = read_prefix(&bytes[..cut]);
        assert!(got.len() <= full.len());
        assert_eq!(&got[..], &full[..got.len()], "cut at {cut}: not a prefix");
        let complete: usize = chunks
            .iter()
            .filter(|(end, _)| *end as usize <= cut)
            .map(|(_, n)| n)
            .sum();
        assert!(
            got.len() >= complete,
            "cut at {cut} of {}: {} messages recovered, {complete} in complete chunks",
            bytes.len(),
            got.len()
        );
    }
}

#[test]
fn finished_chunks_reach_the_file_before_finish() {
    // What a killed process leaves: read the file while the writer is still open.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("open.mcap");
    let msgs = synthetic(20, 300, 9);
    let opts = WriterOptions {
        chunk_size_bytes: 16 * 1024,
        ..WriterOptions::default()
    };
    let mut w = LogWriter::create(&path, true, opts).unwrap();
    let n_sent = msgs.len() - 1;
    for m in msgs.iter().take(n_sent) {
        w.sink().send(m.clone()).unwrap();
    }
    // The sink batches messages (SEND_BATCH_MESSAGES); hand over the last partial batch, as
    // the simulation's next messages would.
    w.sink().flush().unwrap();
    // The writer drains the channel on its own; wait (bounded) until it has written most.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let mut recovered = 0;
    while std::time::Instant::now() < deadline {
        let bytes = std::fs::read(&path).unwrap();
        recovered = read_prefix(&bytes)
            .iter()
            .filter(|r| r.topic == topics::APPLE_STATES)
            .count();
        if recovered >= 250 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(
        recovered >= 250,
        "only {recovered} of 300 states readable before finish"
    );
    w.sink().send(msgs[n_sent].clone()).unwrap();
    w.finish().unwrap();
}

#[test]
fn size_per_message_kind_report() {
    // Prints the size of each message kind, compressed separately. With
    // FRUITDEM_LOG_SIZE_MINUTES=10 this is the 10-minute signal3-sized stream (83 apples, 25 Hz).
    let minutes: f64 = std::env::var("FRUITDEM_LOG_SIZE_MINUTES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.2);
    let n_states = (minutes * 60.0 * 25.0).round() as u32;
    let msgs = synthetic(83, n_states, 10);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("size.mcap");
    let stats = write_log(&path, &msgs, WriterOptions::default());
    assert_eq!(stats.file_bytes, std::fs::metadata(&path).unwrap().len());
    let payload: u64 = stats.topics.iter().map(|t| t.payload_bytes).sum();
    assert!(payload < 10 * stats.file_bytes + 1_000_000);
    println!(
        "synthetic {minutes} min, 83 apples, 25 Hz states: {} messages, {} chunks, file {} bytes",
        stats.messages, stats.chunks, stats.file_bytes
    );
    // Each kind alone: only that channel's messages (the RunInfo first, as required).
    type Kind = (&'static str, fn(&LogMessage) -> bool, bool);
    let kinds: [Kind; 3] = [
        (
            "states only (/apples/state)",
            |m| matches!(m, LogMessage::State(_)),
            false,
        ),
        (
            "contacts only (begin/peak/end)",
            |m| {
                matches!(
                    m,
                    LogMessage::Begin(_) | LogMessage::Peak(_) | LogMessage::End(_)
                )
            },
            false,
        ),
        (
            "states + viewer channels",
            |m| matches!(m, LogMessage::State(_)),
            true,
        ),
    ];
    for (name, keep, viewer) in kinds {
        let sub: Vec<LogMessage> = msgs
            .iter()
            .enumerate()
            .filter(|(i, m)| *i == 0 || keep(m))
            .map(|(_, m)| m.clone())
            .collect();
        let p = dir.path().join("kind.mcap");
        let s = write_log(
            &p,
            &sub,
            WriterOptions {
                viewer_channels: viewer,
                ..WriterOptions::default()
            },
        );
        println!("  {name}: file {} bytes", s.file_bytes);
    }
    for t in &stats.topics {
        println!(
            "  {:<22} {:>8} msgs {:>12} payload bytes ({:.0} B/msg)",
            t.topic,
            t.messages,
            t.payload_bytes,
            t.payload_bytes as f64 / t.messages.max(1) as f64
        );
    }
}

#[test]
fn simulator_run_round_trips_through_the_log() {
    use fruitdem_sim::run::{run, RunControl};
    use fruitdem_sim::scenario::{preset, to_toml, validate};
    use fruitdem_sim::sink::VecSink;
    // signal1 (25 apples) cut short: at most 1 s of settling, 0.3 s of shaking.
    let mut s = preset("signal1").expect("signal1 preset");
    s.time.duration_s = 0.3;
    s.time.settling.min_time_s = 0.2;
    s.time.settling.max_time_s = 1.0;
    validate(&s).expect("valid short scenario");
    let toml_text = to_toml(&s);

    let mut reference = VecSink::default();
    run(&s, &toml_text, &mut reference, &mut RunControl::default()).expect("run to memory");

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim.mcap");
    let mut w = LogWriter::create(&path, false, WriterOptions::default()).unwrap();
    run(&s, &toml_text, w.sink(), &mut RunControl::default()).expect("run to the log");
    let stats = w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    if let Ok(keep) = std::env::var("FRUITDEM_KEEP_SIM_LOG") {
        std::fs::copy(&path, keep).unwrap();
    }
    let recs = read_all(&bytes);
    let ours: Vec<LogMessage> = recs
        .iter()
        .filter_map(|r| decode(&r.topic, &r.data))
        .collect();
    assert!(
        reference.0.len() > 10,
        "the run emitted {} messages",
        reference.0.len()
    );
    assert_eq!(ours.len(), reference.0.len());
    for (i, (a, b)) in ours.iter().zip(&reference.0).enumerate() {
        assert_eq!(a, b, "message {i} differs");
    }
    // The scenario text is attached and re-parses to the same scenario.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let att = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
    assert_eq!(&*att.data, toml_text.as_bytes());
    let again = fruitdem_sim::scenario::parse_str(&toml_text, None).expect("re-parses");
    assert_eq!(again, s);
    let n_states = reference
        .0
        .iter()
        .filter(|m| matches!(m, LogMessage::State(_)))
        .count();
    let scenes = recs.iter().filter(|r| r.topic == topics::SCENE).count();
    assert!(scenes >= 1 && scenes <= n_states);
    assert_eq!(stats.file_bytes, bytes.len() as u64);
}
