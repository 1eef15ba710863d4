//! Shared by the field-number pins of v1 (`field_numbers`) and v2 (`field_numbers_v2`).
use prost::Message;
use prost_types::{DescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// The one .proto file of an embedded FileDescriptorSet (a log's schema has no imports).
pub fn only_file(set: &[u8]) -> FileDescriptorProto {
    let fds = FileDescriptorSet::decode(set).expect("embedded set decodes");
    assert_eq!(fds.file.len(), 1, "one .proto file, no imports");
    fds.file.into_iter().next().unwrap_or_default()
}

/// No proto3 `optional` (synthetic oneofs would change presence semantics) and no nested
/// types in message `name`.
pub fn assert_flat_message(m: &DescriptorProto, name: &str) {
    assert!(
        m.field.iter().all(|x| !x.proto3_optional()),
        "{name}: proto3 optional added"
    );
    assert!(
        m.nested_type.is_empty() && m.enum_type.is_empty(),
        "{name}: nested types"
    );
}
