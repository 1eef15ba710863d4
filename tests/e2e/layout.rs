//! The Foxglove layouts name only what the logs hold: `foxglove/layout.json` for a v1 log and
//! `foxglove/layout_v2.json` for a v2 log (`--log-format v2`).
//!
//! Nobody can open the Foxglove app from a test, so this is the check that can be made without
//! it, against a real log of each format made by the binary:
//! - the layout's tree of panels names panels it configures;
//! - every topic of the 3D panel is a channel of the log, with a schema the 3D panel draws, and
//!   every frame it names (the display frame, the frames it shows) is a frame of `/tf`; so is
//!   the frame of every scene entity and of the point cloud;
//! - every Plot path, in Foxglove's message-path syntax (`/topic{field==value}.field.field`),
//!   resolves in the channel's embedded protobuf schema to one numeric field (not a repeated
//!   one, which a Plot panel cannot draw as a line), every filter to a scalar field, and the
//!   topic has messages;
//! - the example paths `docs/log-format.md` offers resolve in a v1 log.
//!
//! And each layout fails against the other format's log (its Plot topics are not there), so a
//! layout meant for one format cannot pass on the other by accident.
use foxglove::messages::{FrameTransforms, PointCloud, SceneUpdate};
use fruitdem_schemas::topics;
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FileDescriptorSet};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Schemas the Foxglove 3D panel draws (of those our logs write).
const DRAWN_BY_3D: [&str; 3] = [
    "foxglove.SceneUpdate",
    "foxglove.FrameTransforms",
    "foxglove.PointCloud",
];

/// What a log holds, as far as a layout can name it.
struct LogView {
    /// Topic → (schema name, schema data, number of messages).
    channels: BTreeMap<String, (String, Vec<u8>, u64)>,
    /// Frames named by `/tf` (parents and children).
    frames: BTreeSet<String>,
    /// Frames the scene's entities and the point cloud are drawn in.
    drawn_in: BTreeSet<String>,
}

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

fn make_log(dir: &Path, name: &str, format: &str) -> Vec<u8> {
    let args = [
        "--preset",
        "signal1",
        "--duration-s",
        "0.4",
        "--log-format",
        format,
    ];
    crate::run_sim(dir, &[&args[..], &["--out", name, "--quiet"]].concat());
    std::fs::read(dir.join(name)).unwrap()
}

fn view(log: &[u8]) -> LogView {
    let summary = mcap::Summary::read(log)
        .unwrap()
        .expect("the log has a summary");
    let stats = summary.stats.as_ref().expect("the log has statistics");
    let mut channels = BTreeMap::new();
    for (id, ch) in &summary.channels {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "protobuf", "{}", ch.topic);
        let count = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        channels.insert(
            ch.topic.clone(),
            (schema.name.clone(), schema.data.to_vec(), count),
        );
    }
    let (mut frames, mut drawn_in) = (BTreeSet::new(), BTreeSet::new());
    for m in mcap::MessageStream::new(log).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == topics::TF {
            for t in FrameTransforms::decode(&m.data[..]).unwrap().transforms {
                frames.insert(t.parent_frame_id);
                frames.insert(t.child_frame_id);
            }
        } else if m.channel.topic == topics::SCENE {
            for e in SceneUpdate::decode(&m.data[..]).unwrap().entities {
                drawn_in.insert(e.frame_id);
            }
        } else if m.channel.topic == topics::APPLE_POINTS {
            drawn_in.insert(PointCloud::decode(&m.data[..]).unwrap().frame_id);
        }
    }
    LogView {
        channels,
        frames,
        drawn_in,
    }
}

/// The message called `full_name` (`pkg.Msg` or `pkg.Outer.Inner`) in a descriptor set.
fn message<'a>(set: &'a FileDescriptorSet, full_name: &str) -> Option<&'a DescriptorProto> {
    fn nested<'a>(
        prefix: &str,
        ms: &'a [DescriptorProto],
        want: &str,
    ) -> Option<&'a DescriptorProto> {
        ms.iter().find_map(|m| {
            let name = format!("{prefix}.{}", m.name());
            if name == want {
                Some(m)
            } else {
                nested(&name, &m.nested_type, want)
            }
        })
    }
    set.file
        .iter()
        .find_map(|f| nested(f.package(), &f.message_type, full_name))
}

/// Resolves a Foxglove message path against a log; `Err` says what does not resolve.
fn resolve_plot_path(path: &str, log: &LogView) -> Result<(), String> {
    let end = path.find(['.', '{', '[']).unwrap_or(path.len());
    let (topic, mut rest) = path.split_at(end);
    let (schema_name, schema, count) = log
        .channels
        .get(topic)
        .ok_or_else(|| format!("{path}: no channel {topic} in the log"))?;
    if *count == 0 {
        return Err(format!("{path}: {topic} has no messages"));
    }
    let set = FileDescriptorSet::decode(&schema[..]).map_err(|e| format!("{path}: {e}"))?;
    let mut msg = message(&set, schema_name)
        .ok_or_else(|| format!("{path}: schema {schema_name} not in its descriptor set"))?;
    let scalar = |m: &DescriptorProto, name: &str| -> Result<Type, String> {
        let f = m
            .field
            .iter()
            .find(|f| f.name() == name)
            .ok_or_else(|| format!("{path}: {} has no field {name}", m.name()))?;
        if f.label() == Label::Repeated {
            return Err(format!("{path}: {name} is a repeated field"));
        }
        Ok(f.r#type())
    };
    let mut last = None;
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix('{') {
            let close = r
                .find('}')
                .ok_or_else(|| format!("{path}: unclosed filter"))?;
            let field = r[..close]
                .split("==")
                .next()
                .filter(|_| r[..close].contains("=="))
                .ok_or_else(|| format!("{path}: only `field==value` filters are checked"))?;
            if scalar(msg, field)? == Type::Message {
                return Err(format!("{path}: the filter's {field} is a message"));
            }
            rest = &r[close + 1..];
        } else if let Some(r) = rest.strip_prefix('.') {
            let end = r.find(['.', '{', '[']).unwrap_or(r.len());
            let name = &r[..end];
            let ty = scalar(msg, name)?;
            if ty == Type::Message {
                let f = msg.field.iter().find(|f| f.name() == name).unwrap();
                let inner = f.type_name().trim_start_matches('.');
                msg = message(&set, inner)
                    .ok_or_else(|| format!("{path}: type {inner} not in the descriptor set"))?;
            }
            last = Some(ty);
            rest = &r[end..];
        } else {
            return Err(format!("{path}: syntax at `{rest}` is not checked here"));
        }
    }
    match last {
        Some(Type::Message | Type::String | Type::Bytes) | None => {
            Err(format!("{path}: does not end at a numeric field"))
        }
        Some(_) => Ok(()),
    }
}

/// Every problem of a layout against a log (empty when the layout fits the log).
fn layout_problems(layout: &Value, log: &LogView) -> Vec<String> {
    let mut problems = Vec::new();
    let configs = layout["configById"]
        .as_object()
        .expect("the layout has configById");
    // The tree of panels: leaves are panel ids, inner nodes have `first` and `second`.
    let mut stack = vec![&layout["layout"]];
    let mut placed = BTreeSet::new();
    while let Some(node) = stack.pop() {
        match node {
            Value::String(id) => {
                placed.insert(id.as_str());
                if !configs.contains_key(id) {
                    problems.push(format!(
                        "the layout places panel {id}, which it does not configure"
                    ));
                }
            }
            Value::Object(o) => stack.extend(["first", "second"].map(|k| &o[k])),
            other => problems.push(format!("unexpected layout node {other}")),
        }
    }
    for (id, config) in configs {
        if !placed.contains(id.as_str()) {
            problems.push(format!("panel {id} is configured but not placed"));
        }
        if id.starts_with("3D!") {
            let topics = config["topics"].as_object().expect("3D topics");
            for topic in topics.keys() {
                match log.channels.get(topic) {
                    None => problems.push(format!("3D topic {topic} is not in the log")),
                    Some((schema, _, count)) => {
                        if !DRAWN_BY_3D.contains(&schema.as_str()) {
                            problems
                                .push(format!("3D topic {topic} has schema {schema}, not drawn"));
                        }
                        if *count == 0 {
                            problems.push(format!("3D topic {topic} has no messages"));
                        }
                    }
                }
            }
            let mut frames: Vec<&str> = config["transforms"]
                .as_object()
                .expect("3D transforms")
                .keys()
                .map(|k| {
                    k.strip_prefix("frame:")
                        .expect("transform keys are frame:NAME")
                })
                .collect();
            frames.push(config["followTf"].as_str().expect("3D followTf"));
            for f in frames {
                if !log.frames.contains(f) {
                    problems.push(format!("3D frame {f} is not a frame of /tf"));
                }
            }
        } else if id.starts_with("Plot!") {
            for p in config["paths"].as_array().expect("Plot paths") {
                let path = p["value"].as_str().expect("a Plot path's value");
                if let Err(e) = resolve_plot_path(path, log) {
                    problems.push(e);
                }
            }
        } else {
            problems.push(format!("panel {id}: not checked by this test"));
        }
    }
    problems
}

fn read_layout(rel: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(repo_file(rel)).unwrap()).unwrap()
}

#[test]
fn each_foxglove_layout_names_only_what_its_format_holds() {
    let dir = tempfile::tempdir().unwrap();
    let v1 = view(&make_log(dir.path(), "v1.mcap", "v1"));
    let v2 = view(&make_log(dir.path(), "v2.mcap", "v2"));
    // What the viewer draws is drawn in frames that /tf defines.
    for log in [&v1, &v2] {
        assert!(!log.drawn_in.is_empty());
        assert!(
            log.drawn_in.is_subset(&log.frames),
            "drawn in {:?}, /tf has {:?}",
            log.drawn_in,
            log.frames
        );
    }
    let (l1, l2) = (
        read_layout("foxglove/layout.json"),
        read_layout("foxglove/layout_v2.json"),
    );
    assert_eq!(
        layout_problems(&l1, &v1),
        Vec::<String>::new(),
        "layout.json, v1 log"
    );
    assert_eq!(
        layout_problems(&l2, &v2),
        Vec::<String>::new(),
        "layout_v2.json, v2 log"
    );
    // Against the other format's log every Plot path fails, and only those.
    let crossed = layout_problems(&l1, &v2);
    assert_eq!(
        crossed,
        vec!["/contact/peak.force_n: no channel /contact/peak in the log".to_string()]
    );
    let crossed = layout_problems(&l2, &v1);
    assert_eq!(crossed.len(), 2, "{crossed:?}");
    assert!(crossed
        .iter()
        .all(|e| e.contains("no channel /v2/contact/")));
}

#[test]
fn the_documented_plot_paths_resolve_and_wrong_ones_do_not() {
    let dir = tempfile::tempdir().unwrap();
    let v1 = view(&make_log(dir.path(), "v1.mcap", "v1"));
    let doc = std::fs::read_to_string(repo_file("docs/log-format.md")).unwrap();
    for path in [
        "/contact/end.dissipated_energy_j",
        "/apples/state.kinetic_energy_j",
        "/contact/peak{settling==false}.force_n",
    ] {
        assert!(
            doc.contains(path),
            "docs/log-format.md no longer offers {path}"
        );
        assert_eq!(resolve_plot_path(path, &v1), Ok(()), "{path}");
    }
    // Each kind of mistake is caught.
    for (path, why) in [
        ("/contact/peek.force_n", "no channel /contact/peek"),
        ("/contact/peak.force", "has no field force"),
        (
            "/contact/peak{settled==false}.force_n",
            "has no field settled",
        ),
        ("/contact/peak", "does not end at a numeric field"),
        ("/apples/state.positions_m", "is a repeated field"),
        ("/run/info.scenario_toml", "does not end at a numeric field"),
    ] {
        let err = resolve_plot_path(path, &v1).expect_err(path);
        assert!(err.contains(why), "{path}: {err}");
    }
}
