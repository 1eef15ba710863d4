//! Typed errors of the analyser. Every variant names the input file.
use crate::model::toml_file::ModelError;

/// An analysis that could not be done (exit code 1, or 2 for bad options and model files).
#[derive(Debug, thiserror::Error)]
pub enum AnalyseError {
    /// The input could not be opened or read.
    #[error("cannot read {path}: {cause}")]
    Io {
        /// The input.
        path: String,
        /// The OS error (in the message; not repeated as `Error::source`, which would print it
        /// twice in an error chain).
        cause: std::io::Error,
    },
    /// The input does not start with the MCAP magic.
    #[error("{path} is not an MCAP file (no MCAP magic at its start); give a fruitdem-sim log")]
    NotMcap {
        /// The input.
        path: String,
    },
    /// The MCAP container is damaged before any analysable data.
    #[error("{path} is corrupt: {detail}")]
    Corrupt {
        /// The input.
        path: String,
        /// What the MCAP reader found.
        detail: String,
    },
    /// A channel uses a fruitdem schema of a package this analyser does not know.
    #[error("{path}: channel {topic} has schema {schema}, but this analyser reads only fruitdem.v1; use an analyser that supports that version")]
    UnknownSchemaPackage {
        /// The input.
        path: String,
        /// The channel's topic.
        topic: String,
        /// The schema name.
        schema: String,
    },
    /// A fruitdem channel is not protobuf-encoded.
    #[error("{path}: channel {topic} has message encoding `{encoding}`, expected `protobuf`")]
    BadEncoding {
        /// The input.
        path: String,
        /// The channel's topic.
        topic: String,
        /// The encoding found.
        encoding: String,
    },
    /// RunInfo.schema_version is not the one this analyser reads.
    #[error("{path}: RunInfo.schema_version is {found}, this analyser reads version {supported}; use an analyser that supports version {found}")]
    UnknownSchemaVersion {
        /// The input.
        path: String,
        /// Version in the log.
        found: u32,
        /// Version supported.
        supported: u32,
    },
    /// No RunInfo message before the data (or no data at all).
    #[error("{path}: no fruitdem.v1.RunInfo message {detail}; is this a fruitdem-sim log?")]
    NoRunInfo {
        /// The input.
        path: String,
        /// Where the reader stopped.
        detail: String,
    },
    /// A message of a fruitdem channel could not be decoded.
    #[error("{path}: cannot decode {schema} message at log time {time_s} s: {detail}")]
    Decode {
        /// The input.
        path: String,
        /// Schema name.
        schema: String,
        /// Log time of the message (s).
        time_s: f64,
        /// The decoder's message.
        detail: String,
    },
    /// A decoded event makes no sense (unknown apple, non-finite value).
    #[error("{path}: bad event at t = {time_s} s: {detail}")]
    BadEvent {
        /// The input.
        path: String,
        /// Simulated time of the event (s).
        time_s: f64,
        /// What is wrong.
        detail: String,
    },
    /// A model could not be resolved or is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// An analysis option is invalid.
    #[error("invalid option {option}: {problem}")]
    Options {
        /// The option.
        option: &'static str,
        /// What is wrong and how to fix it.
        problem: String,
    },
}

impl AnalyseError {
    /// Process exit code for this error: 2 for bad options or model files, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            AnalyseError::Model(_) | AnalyseError::Options { .. } => 2,
            _ => 1,
        }
    }
}
