//! Pins every field number, type and label of `fruitdem.v2` (schemas/proto/fruitdem/v2/
//! fruitdem.proto). Logs are decoded by field number: an edit that changes, reuses or removes a
//! number must fail here. Adding a field (with a new number) also changes the table below;
//! extend it in the same change, never edit an existing row.
//!
//! The table is a transcription of the .proto text; the test decodes the FileDescriptorSet
//! the crate embeds in every v2 log.
use fruitdem_schemas::v2;
mod common;

use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::FileDescriptorSet;

/// (field name, number, type, label).
type F = (&'static str, i32, Type, Label);

const O: Label = Label::Optional;
const R: Label = Label::Repeated;

const MESSAGES: &[(&str, &[F])] = &[
    (
        "ContactBeginBatch",
        &[
            ("first_step", 1, Type::Uint64, O),
            ("first_contact_id", 2, Type::Uint64, O),
            ("contact_id_delta", 3, Type::Sint64, R),
            ("step_delta", 4, Type::Sint64, R),
            ("apple_id", 5, Type::Uint32, R),
            ("other_body", 6, Type::Uint32, R),
            ("impact_speed_m_per_s", 7, Type::Float, R),
            ("settling_index", 8, Type::Uint32, R),
            ("event_count", 9, Type::Uint32, O),
            ("batch_max_impact_speed_m_per_s", 10, Type::Float, O),
        ],
    ),
    (
        "ContactPeakBatch",
        &[
            ("first_step", 1, Type::Uint64, O),
            ("first_contact_id", 2, Type::Uint64, O),
            ("contact_id_delta", 3, Type::Sint64, R),
            ("step_delta", 4, Type::Sint64, R),
            ("force_n", 5, Type::Float, R),
            ("overlap_m", 6, Type::Float, R),
            ("point_body_oct", 7, Type::Sint32, R),
            ("other_point_body_oct", 8, Type::Sint32, R),
            ("settling_index", 9, Type::Uint32, R),
            ("event_count", 10, Type::Uint32, O),
            ("batch_max_force_n", 11, Type::Float, O),
        ],
    ),
    (
        "ContactEndBatch",
        &[
            ("first_step", 1, Type::Uint64, O),
            ("first_contact_id", 2, Type::Uint64, O),
            ("contact_id_delta", 3, Type::Sint64, R),
            ("step_delta", 4, Type::Sint64, R),
            ("max_force_n", 5, Type::Float, R),
            ("normal_impulse_n_s", 6, Type::Float, R),
            ("max_overlap_m", 7, Type::Float, R),
            ("dissipated_energy_j", 8, Type::Float, R),
            ("plastic_work_j", 9, Type::Float, R),
            ("open_at_end_index", 10, Type::Uint32, R),
            ("event_count", 11, Type::Uint32, O),
            ("batch_max_force_n", 12, Type::Float, O),
        ],
    ),
];

fn file() -> prost_types::FileDescriptorProto {
    common::only_file(v2::FILE_DESCRIPTOR_SET)
}

#[test]
fn file_is_fruitdem_v2_proto3() {
    let f = file();
    assert_eq!(f.name(), "fruitdem/v2/fruitdem.proto");
    assert_eq!(f.package(), "fruitdem.v2");
    assert_eq!(f.package(), v2::PACKAGE);
    assert_eq!(f.syntax(), "proto3");
    assert!(
        f.dependency.is_empty(),
        "a log's schema must be self-contained"
    );
    assert!(f.enum_type.is_empty());
}

#[test]
fn v2_message_fields_are_pinned() {
    let f = file();
    let names: Vec<&str> = f.message_type.iter().map(|m| m.name()).collect();
    let want_names: Vec<&str> = MESSAGES.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, want_names, "messages added, removed or renamed");
    for (m, (name, fields)) in f.message_type.iter().zip(MESSAGES) {
        let got: Vec<(String, i32, Type, Label)> = m
            .field
            .iter()
            .map(|x| (x.name().to_string(), x.number(), x.r#type(), x.label()))
            .collect();
        let want: Vec<(String, i32, Type, Label)> = fields
            .iter()
            .map(|(n, k, t, l)| (n.to_string(), *k, *t, *l))
            .collect();
        assert_eq!(got, want, "fields of fruitdem.v2.{name}");
        assert!(m.oneof_decl.is_empty(), "{name}: oneofs");
        common::assert_flat_message(m, name);
        // proto3 packs repeated scalars by default; an explicit `packed = false` would make
        // every column entry a separate tag.
        assert!(
            m.field
                .iter()
                .filter(|x| x.label() == Label::Repeated)
                .all(|x| x.options.as_ref().and_then(|o| o.packed).unwrap_or(true)),
            "{name}: unpacked column"
        );
    }
}

#[test]
fn v1_and_v2_sets_are_distinct_files() {
    let v1 = FileDescriptorSet::decode(fruitdem_schemas::v1::FILE_DESCRIPTOR_SET).unwrap();
    assert_eq!(v1.file[0].package(), "fruitdem.v1");
    assert_ne!(v1.file[0].name(), file().name());
}
