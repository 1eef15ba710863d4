//! The messages of an MCAP file as plain records, read with the `mcap` crate's linear reader
//! (shared by the log test targets `log` and `log_v2`).
#![allow(dead_code)]

/// One message of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Rec {
    /// Channel topic.
    pub topic: String,
    /// Schema name of the channel ("" when it has none).
    pub schema: String,
    /// Sequence number.
    pub sequence: u32,
    /// Log time (ns).
    pub log_time: u64,
    /// Publish time (ns).
    pub publish_time: u64,
    /// The serialised message.
    pub data: Vec<u8>,
}

impl Rec {
    fn of(m: mcap::Message) -> Rec {
        Rec {
            topic: m.channel.topic.clone(),
            schema: m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: m.data.into_owned(),
        }
    }
}

/// Every message of a complete file, in file order (the linear reader).
pub fn read_all(bytes: &[u8]) -> Vec<Rec> {
    mcap::MessageStream::new(bytes)
        .expect("open mcap")
        .map(|m| Rec::of(m.expect("read message")))
        .collect()
}

/// The messages a lenient reader recovers from a damaged file: everything up to the first
/// error.
pub fn read_prefix(bytes: &[u8]) -> Vec<Rec> {
    let Ok(stream) = mcap::MessageStream::new(bytes) else {
        return Vec::new();
    };
    stream.map_while(|m| m.ok().map(Rec::of)).collect()
}
