//! Pins every field number, type and label of `fruitdem.v1` (schemas/proto/fruitdem/v1/
//! fruitdem.proto). Old logs are decoded by field number: an edit that changes, reuses or
//! removes a number must fail here. Adding a field (with a new number) also changes the list
//! below; extend the table in the same change, never edit an existing row.
//!
//! The table is a transcription of the frozen .proto text (checked line by line against it);
//! the test decodes the FileDescriptorSet the crate embeds in every log.
use fruitdem_schemas::v1;
mod common;

use prost_types::field_descriptor_proto::{Label, Type};

/// (field name, number, type, label, type name for messages and enums, oneof name).
type F = (
    &'static str,
    i32,
    Type,
    Label,
    &'static str,
    Option<&'static str>,
);

const ENUMS: &[(&str, &[(&str, i32)])] = &[(
    "Wall",
    &[
        ("WALL_UNSPECIFIED", 0),
        ("WALL_FLOOR", 1),
        ("WALL_X_MIN", 2),
        ("WALL_X_MAX", 3),
        ("WALL_Y_MIN", 4),
        ("WALL_Y_MAX", 5),
        ("WALL_LID", 6),
    ],
)];

/// (message, [(field, number, type, label, type name, oneof)]).
const MESSAGES: &[(&str, &[F])] = &[
    (
        "Vec3",
        &[
            ("x", 1, Type::Double, Label::Optional, "", None),
            ("y", 2, Type::Double, Label::Optional, "", None),
            ("z", 3, Type::Double, Label::Optional, "", None),
        ],
    ),
    (
        "Other",
        &[
            (
                "apple_id",
                1,
                Type::Uint32,
                Label::Optional,
                "",
                Some("body"),
            ),
            (
                "wall",
                2,
                Type::Enum,
                Label::Optional,
                ".fruitdem.v1.Wall",
                Some("body"),
            ),
        ],
    ),
    (
        "ContactBegin",
        &[
            ("contact_id", 1, Type::Uint64, Label::Optional, "", None),
            ("time_s", 2, Type::Double, Label::Optional, "", None),
            ("apple_id", 3, Type::Uint32, Label::Optional, "", None),
            (
                "other",
                4,
                Type::Message,
                Label::Optional,
                ".fruitdem.v1.Other",
                None,
            ),
            (
                "impact_speed_m_per_s",
                5,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            (
                "impact_speed_clamped_m_per_s",
                6,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            ("k_n_per_m1_5", 7, Type::Double, Label::Optional, "", None),
            (
                "c_kg_per_m0_5_s",
                8,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            ("settling", 9, Type::Bool, Label::Optional, "", None),
            (
                "effective_radius_m",
                10,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            (
                "effective_mass_kg",
                11,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
        ],
    ),
    (
        "ContactPeak",
        &[
            ("contact_id", 1, Type::Uint64, Label::Optional, "", None),
            ("time_s", 2, Type::Double, Label::Optional, "", None),
            ("apple_id", 3, Type::Uint32, Label::Optional, "", None),
            (
                "other",
                4,
                Type::Message,
                Label::Optional,
                ".fruitdem.v1.Other",
                None,
            ),
            ("force_n", 5, Type::Double, Label::Optional, "", None),
            ("overlap_m", 6, Type::Double, Label::Optional, "", None),
            (
                "point_body_unit",
                7,
                Type::Message,
                Label::Optional,
                ".fruitdem.v1.Vec3",
                None,
            ),
            (
                "other_point_body_unit",
                8,
                Type::Message,
                Label::Optional,
                ".fruitdem.v1.Vec3",
                None,
            ),
            ("settling", 9, Type::Bool, Label::Optional, "", None),
            ("peak_index", 10, Type::Uint32, Label::Optional, "", None),
            (
                "effective_radius_m",
                11,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
        ],
    ),
    (
        "ContactEnd",
        &[
            ("contact_id", 1, Type::Uint64, Label::Optional, "", None),
            ("time_s", 2, Type::Double, Label::Optional, "", None),
            ("apple_id", 3, Type::Uint32, Label::Optional, "", None),
            (
                "other",
                4,
                Type::Message,
                Label::Optional,
                ".fruitdem.v1.Other",
                None,
            ),
            ("duration_s", 5, Type::Double, Label::Optional, "", None),
            ("max_force_n", 6, Type::Double, Label::Optional, "", None),
            (
                "normal_impulse_n_s",
                7,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            ("max_overlap_m", 8, Type::Double, Label::Optional, "", None),
            (
                "dissipated_energy_j",
                9,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            (
                "plastic_work_j",
                10,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            ("settling", 11, Type::Bool, Label::Optional, "", None),
            ("open_at_end", 12, Type::Bool, Label::Optional, "", None),
            ("peak_count", 13, Type::Uint32, Label::Optional, "", None),
        ],
    ),
    (
        "AppleStates",
        &[
            ("time_s", 1, Type::Double, Label::Optional, "", None),
            ("positions_m", 2, Type::Float, Label::Repeated, "", None),
            ("orientations", 3, Type::Float, Label::Repeated, "", None),
            ("box_z_m", 4, Type::Double, Label::Optional, "", None),
            (
                "box_velocity_z_m_per_s",
                5,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            (
                "kinetic_energy_j",
                6,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
        ],
    ),
    (
        "Apple",
        &[
            ("id", 1, Type::Uint32, Label::Optional, "", None),
            ("radius_m", 2, Type::Double, Label::Optional, "", None),
            ("mass_kg", 3, Type::Double, Label::Optional, "", None),
            (
                "moment_of_inertia_kg_m2",
                4,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
        ],
    ),
    (
        "BoxGeometry",
        &[
            ("length_x_m", 1, Type::Double, Label::Optional, "", None),
            ("width_y_m", 2, Type::Double, Label::Optional, "", None),
            ("height_z_m", 3, Type::Double, Label::Optional, "", None),
            (
                "walls",
                4,
                Type::Enum,
                Label::Repeated,
                ".fruitdem.v1.Wall",
                None,
            ),
        ],
    ),
    (
        "RunInfo",
        &[
            ("schema_version", 1, Type::Uint32, Label::Optional, "", None),
            ("program_name", 2, Type::String, Label::Optional, "", None),
            (
                "program_version",
                3,
                Type::String,
                Label::Optional,
                "",
                None,
            ),
            ("scenario_toml", 4, Type::String, Label::Optional, "", None),
            ("seed", 5, Type::Uint64, Label::Optional, "", None),
            ("dt_s", 6, Type::Double, Label::Optional, "", None),
            (
                "shaking_start_s",
                7,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            (
                "shaking_duration_s",
                8,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            (
                "apples",
                9,
                Type::Message,
                Label::Repeated,
                ".fruitdem.v1.Apple",
                None,
            ),
            (
                "box",
                10,
                Type::Message,
                Label::Optional,
                ".fruitdem.v1.BoxGeometry",
                None,
            ),
            ("state_rate_hz", 11, Type::Double, Label::Optional, "", None),
            (
                "physics_summary",
                12,
                Type::String,
                Label::Optional,
                "",
                None,
            ),
            ("scenario_name", 13, Type::String, Label::Optional, "", None),
        ],
    ),
    (
        "RunSummary",
        &[
            ("end_time_s", 1, Type::Double, Label::Optional, "", None),
            ("steps", 2, Type::Uint64, Label::Optional, "", None),
            ("interrupted", 3, Type::Bool, Label::Optional, "", None),
            ("error", 4, Type::String, Label::Optional, "", None),
            ("contacts", 5, Type::Uint64, Label::Optional, "", None),
            ("peaks", 6, Type::Uint64, Label::Optional, "", None),
            ("wall_time_s", 7, Type::Double, Label::Optional, "", None),
            (
                "channel_blocked_s",
                8,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
            ("open_contacts", 9, Type::Uint64, Label::Optional, "", None),
            (
                "shaking_start_s",
                10,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
        ],
    ),
    (
        "ShakingStarted",
        &[
            ("time_s", 1, Type::Double, Label::Optional, "", None),
            (
                "kinetic_energy_j",
                2,
                Type::Double,
                Label::Optional,
                "",
                None,
            ),
        ],
    ),
];

fn file() -> prost_types::FileDescriptorProto {
    common::only_file(v1::FILE_DESCRIPTOR_SET)
}

#[test]
fn file_is_fruitdem_v1_proto3() {
    let f = file();
    assert_eq!(f.name(), "fruitdem/v1/fruitdem.proto");
    assert_eq!(f.package(), "fruitdem.v1");
    assert_eq!(f.package(), v1::PACKAGE);
    assert_eq!(f.syntax(), "proto3");
    assert!(
        f.dependency.is_empty(),
        "a log's schema must be self-contained"
    );
}

#[test]
fn enum_values_are_pinned() {
    let f = file();
    let got: Vec<(String, Vec<(String, i32)>)> = f
        .enum_type
        .iter()
        .map(|e| {
            let values = e
                .value
                .iter()
                .map(|v| (v.name().to_string(), v.number()))
                .collect();
            (e.name().to_string(), values)
        })
        .collect();
    let want: Vec<(String, Vec<(String, i32)>)> = ENUMS
        .iter()
        .map(|(n, vs)| {
            let values = vs.iter().map(|(v, k)| (v.to_string(), *k)).collect();
            (n.to_string(), values)
        })
        .collect();
    assert_eq!(got, want);
}

#[test]
fn message_fields_are_pinned() {
    let f = file();
    let names: Vec<&str> = f.message_type.iter().map(|m| m.name()).collect();
    let want_names: Vec<&str> = MESSAGES.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, want_names, "messages added, removed or renamed");
    for (m, (name, fields)) in f.message_type.iter().zip(MESSAGES) {
        let got: Vec<(String, i32, Type, Label, String, Option<String>)> = m
            .field
            .iter()
            .map(|x| {
                let oneof = x
                    .oneof_index
                    .and_then(|i| m.oneof_decl.get(i as usize))
                    .map(|o| o.name().to_string());
                (
                    x.name().to_string(),
                    x.number(),
                    x.r#type(),
                    x.label(),
                    x.type_name().to_string(),
                    oneof,
                )
            })
            .collect();
        let want: Vec<(String, i32, Type, Label, String, Option<String>)> = fields
            .iter()
            .map(|(n, k, t, l, tn, o)| {
                (
                    n.to_string(),
                    *k,
                    *t,
                    *l,
                    tn.to_string(),
                    o.map(str::to_string),
                )
            })
            .collect();
        assert_eq!(got, want, "fields of fruitdem.v1.{name}");
        common::assert_flat_message(m, name);
    }
}

#[test]
fn field_numbers_are_unique_within_each_message() {
    let f = file();
    for m in &f.message_type {
        let mut numbers: Vec<i32> = m.field.iter().map(|x| x.number()).collect();
        numbers.sort_unstable();
        let n = numbers.len();
        numbers.dedup();
        assert_eq!(numbers.len(), n, "{}: duplicate field number", m.name());
    }
}
