//! What the simulation emits, and where it goes.
//!
//! The simulation thread builds owned [`LogMessage`]s and hands them to an [`EventSink`]. The
//! production sink is the MCAP writer thread behind a bounded channel (`crate::log`); tests use
//! [`VecSink`], and a run with the log off uses [`NullSink`]. Sinks never drop a message: a send
//! either succeeds or returns the error that stopped the sink.
use fruitdem_schemas::v1;

/// One message of the event log.
#[derive(Debug, Clone, PartialEq)]
pub enum LogMessage {
    /// First message of every run.
    RunInfo(v1::RunInfo),
    /// Settling ended, shaking starts.
    ShakingStarted(v1::ShakingStarted),
    /// A contact opened.
    Begin(v1::ContactBegin),
    /// A significant local maximum of a contact's normal force.
    Peak(v1::ContactPeak),
    /// A contact closed (or the run ended with it open).
    End(v1::ContactEnd),
    /// Decimated state of all apples.
    State(v1::AppleStates),
    /// Last message of a run that ended normally, on interrupt or on error.
    Summary(v1::RunSummary),
}

impl LogMessage {
    /// Simulated time of the message (s).
    pub fn time_s(&self) -> f64 {
        match self {
            LogMessage::RunInfo(_) => 0.0,
            LogMessage::ShakingStarted(m) => m.time_s,
            LogMessage::Begin(m) => m.time_s,
            LogMessage::Peak(m) => m.time_s,
            LogMessage::End(m) => m.time_s,
            LogMessage::State(m) => m.time_s,
            LogMessage::Summary(m) => m.end_time_s,
        }
    }
}

/// Error of a sink: the reason it can take no more messages.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// The log writer failed; carries its error text.
    #[error("event log writer failed: {0}")]
    Writer(String),
}

/// Receives the simulation's messages in order.
pub trait EventSink {
    /// Hand over one message. Blocks while the sink is full; never drops.
    fn send(&mut self, msg: LogMessage) -> Result<(), SinkError>;

    /// Hand over everything sent so far to the final consumer (a sink may batch messages).
    /// The last message of a run, the `RunSummary`, flushes by itself.
    fn flush(&mut self) -> Result<(), SinkError> {
        Ok(())
    }

    /// Take turns with the simulation's steps (`true`) or not (`false`, the default state):
    /// the simulation asks for turns when its parallel step's threads would leave the sink's
    /// consumer (the log writer thread) no core of its own (`crate::run::WriterTurns`). The
    /// consumer then works only while [`EventSink::wants_core`] says so or a send would
    /// block. The default does nothing: a sink with no consumer thread needs no turns.
    fn take_turns(&mut self, _on: bool) {}

    /// With turns on, asked before each group of steps: `true` if the sink's consumer has
    /// fallen behind and should have a core while those steps run on one thread. Always
    /// `false` without turns (and by default). The messages do not depend on the answer.
    fn wants_core(&mut self) -> bool {
        false
    }
}

/// Discards everything (a run with the log off).
#[derive(Debug, Default)]
pub struct NullSink;

impl EventSink for NullSink {
    fn send(&mut self, _msg: LogMessage) -> Result<(), SinkError> {
        Ok(())
    }
}

/// Keeps every message in memory (tests).
#[derive(Debug, Default)]
pub struct VecSink(pub Vec<LogMessage>);

impl EventSink for VecSink {
    fn send(&mut self, msg: LogMessage) -> Result<(), SinkError> {
        self.0.push(msg);
        Ok(())
    }
}
