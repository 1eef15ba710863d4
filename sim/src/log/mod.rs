//! The MCAP event-log writer: a thread that owns the `mcap::Writer`, fed through a bounded
//! crossbeam channel.
//!
//! - [`LogWriter::create`] opens the output file (refusing an existing one unless told to
//!   overwrite), writes the MCAP header, registers every schema and channel in a fixed order
//!   (so ids and bytes never depend on timing) and starts the writer thread.
//! - [`ChannelSink`] is the [`EventSink`] handed to the simulation. A full channel blocks the
//!   simulation (nothing is dropped); the time blocked is measured.
//! - Turns (when the run asks for them, [`EventSink::take_turns`]): the writer thread takes a
//!   batch only while it is the writer's turn. The sink gives the writer its turn when the
//!   channel holds [`TURN_HIGH_SLOTS_PER_8`]/8 of its batches, takes it back once the writer
//!   has brought them down to [`TURN_LOW_SLOTS_PER_8`]/8, and tells the simulation through
//!   [`EventSink::wants_core`], whose steps then run on one thread; and it gives the writer
//!   its turn before it would block on a full channel, and for good when it is dropped, so
//!   the two never wait for each other. The file does not depend on the turns.
//! - The writer thread turns each [`LogMessage`] into an MCAP message with
//!   `log_time = publish_time = round(time_s · 1e9)` ns and a per-channel sequence number, and
//!   derives the viewer channels (`/scene`, `/tf`, `/apples/points`) from `AppleStates`.
//!   The first message must be the RunInfo: its scenario text is also stored as the attachment
//!   `scenario.toml` and a metadata record `fruitdem` is written.
//! - Chunks are zstd-compressed; the writer closes a chunk once its uncompressed size exceeds
//!   [`WriterOptions::chunk_size_bytes`] and flushes it to the file at once, so a killed process
//!   leaves every finished chunk readable at the final path (no temp file).
//! - [`LogWriter::finish`] closes the channel, joins the thread, which calls
//!   `mcap::Writer::finish` explicitly (summary: schemas, channels, statistics, chunk and
//!   message indexes, attachment and metadata indexes, summary offsets, CRCs).
//!
//! - With [`WriterOptions::format`] = [`LogFormat::V2`] the writer thread (not the simulation)
//!   collects the contact begins, peaks and ends into `fruitdem.v2` batches, one per kind and
//!   window of simulated time ([`WriterOptions::v2_window_s`]), and writes them on
//!   `/v2/contact/{begin,peak,end}` when a window closes, before the `ShakingStarted` message
//!   and at the end of the run; every other channel is unchanged. The simulation thread sends the same messages in both formats.
//!
//! Topics, messages and frames are documented in `docs/log-format.md`.
mod viewer;

use crate::sink::{EventSink, LogMessage, SinkError};
use crossbeam_channel::{Receiver, Sender, TrySendError};
use foxglove::Encode;
use fruitdem_schemas::{topics, v1, v2};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use viewer::{snap_to_viewer_grid, StateMismatch, BOX_FRAME, VIEWER_GRID_M, WORLD_FRAME};

/// Name of the scenario attachment.
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";
/// Media type of the scenario attachment.
pub const SCENARIO_MEDIA_TYPE: &str = "application/toml";
/// Name of the metadata record (program version, seed, scenario name).
pub const METADATA_NAME: &str = "fruitdem";
/// MCAP header profile (ours: empty, i.e. no ROS profile; the schemas are self-describing).
pub const PROFILE: &str = "";

/// Size of the file write buffer (bytes, ours). Finished chunks are flushed regardless.
const FILE_BUFFER_BYTES: usize = 1 << 20;
/// Bytes of an MCAP Message record besides its data: opcode 1, length 8, channel id 2,
/// sequence 4, log time 8, publish time 8.
const MESSAGE_RECORD_OVERHEAD_BYTES: u64 = 31;

/// Writer settings.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Capacity of the bounded channel (messages). Messages travel in batches of up to
    /// [`SEND_BATCH_MESSAGES`]; the channel holds `capacity / batch` (at least 1) of them, so
    /// capacity 1 sends every message on its own. The file does not depend on it.
    pub channel_capacity: usize,
    /// Uncompressed chunk size target (bytes): a chunk is closed (and flushed to the file) once
    /// it holds more than this. Default 1 MiB.
    pub chunk_size_bytes: u64,
    /// zstd level, 1–22 (default 3).
    pub zstd_level: i32,
    /// Write the viewer channels (`/scene`, `/tf`, `/apples/points`).
    pub viewer_channels: bool,
    /// Maximum rate of the viewer channels in simulated time (Hz, ours): a state gets viewer
    /// messages when at least 1/`viewer_rate_hz` has passed since the last one that did.
    /// 0 writes them for every `AppleStates` message. Lowers the file size: the viewer
    /// messages are several times larger than the packed state they are derived from.
    pub viewer_rate_hz: f64,
    /// Encoding of the contact events (default [`LogFormat::V1`]).
    pub format: LogFormat,
    /// Window of the v2 batches in simulated time (s; default
    /// [`v2::DEFAULT_WINDOW_S`], ours), rounded to whole steps. Unused in v1.
    pub v2_window_s: f64,
}

/// Encoding of the contact events in a log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFormat {
    /// One `fruitdem.v1` message per event on `/contact/{begin,peak,end}` (the default).
    #[default]
    V1,
    /// `fruitdem.v2` batches (packed columns, one message per event kind and window) on
    /// `/v2/contact/{begin,peak,end}`; `fruitdem_schemas::v2::Expander` gives the v1 events
    /// back. About 4× smaller contact channels (scripts/size_study.py, section 3).
    V2,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            channel_capacity: DEFAULT_CHANNEL_CAPACITY,
            chunk_size_bytes: 1 << 20,
            zstd_level: 3,
            viewer_channels: true,
            viewer_rate_hz: DEFAULT_VIEWER_RATE_HZ,
            format: LogFormat::V1,
            v2_window_s: v2::DEFAULT_WINDOW_S,
        }
    }
}

/// Default of [`WriterOptions::channel_capacity`] (messages, ours): 256 batches of
/// [`SEND_BATCH_MESSAGES`]. Room for the backlog that builds up while the parallel step has
/// both cores and the writer waits for its turn ([`EventSink::take_turns`]): the bulk bin's
/// v1 log produces about 12,000 messages (47 batches) per 400 steps, one state interval. A
/// full channel holds about 20 MB of messages (with turns the peak RSS of 6 s of the bulk bin
/// went from 27 to 52 MB, of a whole one from 39 to 64 MB, BENCHMARKS.md (d) Session 26); one
/// with the writer on a core of its own (signal3) stays nearly empty. It was 4,096 before
/// Session 26.
pub const DEFAULT_CHANNEL_CAPACITY: usize = 65_536;

/// With turns on: the writer gets its turn once the channel holds this many eighths of its
/// batches (at least one batch), ours: 6/8 (192 of 256 by default), so that the backlog
/// covers a few state intervals of the parallel step (BENCHMARKS.md (d) Session 26).
pub const TURN_HIGH_SLOTS_PER_8: usize = 6;

/// With turns on: the step gets both cores back once the writer has brought the channel down
/// to this many eighths of its batches, ours: 3/8 (96 of 256 by default), so that it still
/// has work while the simulation's next steps run in parallel and it waits.
pub const TURN_LOW_SLOTS_PER_8: usize = 3;

/// Default of [`WriterOptions::viewer_rate_hz`] (Hz, ours): 25 Hz, the default state rate, so
/// that the apples move at the state rate in the viewers (issue 3), and at most 25 Hz when a
/// scenario asks for a faster state (the `drop` preset: 200 Hz), a smooth display rate that
/// keeps the viewer channels from growing with it. With positions on the viewer grid
/// ([`viewer::VIEWER_GRID_M`]) the three viewer channels cost about 1.1 kB per frame after zstd
/// on signal3 (≈ 17 MB per 10 minutes at 25 Hz). 0 = every state.
pub const DEFAULT_VIEWER_RATE_HZ: f64 = 25.0;

/// Messages and payload bytes written on one topic.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicStats {
    /// The topic.
    pub topic: String,
    /// Messages written.
    pub messages: u64,
    /// Sum of the encoded message sizes, before compression (bytes).
    pub payload_bytes: u64,
}

/// Figures of a finished log.
#[derive(Debug, Clone, Default)]
pub struct WriterStats {
    /// Messages written (all channels).
    pub messages: u64,
    /// File size (bytes).
    pub file_bytes: u64,
    /// Time the sending side spent blocked on a full channel (s).
    pub blocked_s: f64,
    /// Chunks written.
    pub chunks: u64,
    /// Per topic, in channel id order.
    pub topics: Vec<TopicStats>,
    /// CPU time the writer thread used, from its start to the end of the file (s): what the
    /// log costs in CPU, besides the simulation thread's sends. `None` where the system does
    /// not tell a thread's CPU time (it is read from Linux's `/proc/thread-self/schedstat`).
    pub writer_cpu_s: Option<f64>,
}

/// Error of the log writer, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// I/O or MCAP error on the output file. The message carries the whole cause chain
    /// (e.g. the OS error under an MCAP error), so `cause` is deliberately not exposed as
    /// `Error::source` (printing the chain again would repeat it).
    #[error("cannot write log {path}: {}{}", chain(cause.as_ref()), fix(cause.as_ref()))]
    Io {
        /// The output file.
        path: String,
        /// The cause.
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The output exists and overwriting was not requested.
    #[error(
        "log file {path} already exists; use --force to overwrite it, or choose another output path"
    )]
    Exists {
        /// The output file.
        path: String,
    },
    /// The output file cannot be created.
    #[error("cannot create log file {path}: {cause}{}", fix(cause))]
    Create {
        /// The output file.
        path: String,
        /// The OS error (in the message; not repeated as `Error::source`).
        cause: std::io::Error,
    },
    /// A writer option is out of range.
    #[error("invalid log writer option {field} = {value}: {fix}")]
    Option {
        /// The option.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        fix: &'static str,
    },
    /// The message sequence broke the log's rules (a program error, reported, not a panic).
    #[error("log {path}: {what}")]
    Sequence {
        /// The output file.
        path: String,
        /// What was wrong.
        what: String,
    },
    /// The writer thread panicked.
    #[error("log {path}: the writer thread panicked")]
    Panicked {
        /// The output file.
        path: String,
    },
}

/// An error and its causes, joined by ": " (causes already in the text are not repeated).
fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !text.contains(&t) {
            text.push_str(": ");
            text.push_str(&t);
        }
        cause = c.source();
    }
    text
}

/// What to do about an error whose cause chain holds an [`std::io::Error`] of a kind the user
/// can act on (a full disk, a quota, a file size limit), for [`LogError::Io`] and
/// [`LogError::Create`]; empty otherwise.
fn fix(e: &(dyn std::error::Error + 'static)) -> &'static str {
    use std::io::ErrorKind::{FileTooLarge, QuotaExceeded, StorageFull};
    let mut cause = Some(e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            if matches!(io.kind(), StorageFull | QuotaExceeded | FileTooLarge) {
                return ". Fix: free space on the log's file system or write it elsewhere \
                        (--out; --out-dir for a sweep), or write a smaller log (--log-format \
                        v2, --no-viewer, --viewer-rate-hz); the log written so far stays \
                        readable up to its last complete chunk";
            }
        }
        cause = c.source();
    }
    ""
}

/// The first error of the writer thread, as text, for the sending side.
type SharedError = Arc<Mutex<Option<String>>>;

fn read_shared(e: &SharedError) -> Option<String> {
    match e.lock() {
        Ok(g) => g.clone(),
        Err(p) => p.into_inner().clone(),
    }
}

fn set_shared(e: &SharedError, text: String) {
    match e.lock() {
        Ok(mut g) => *g = Some(text),
        Err(p) => *p.into_inner() = Some(text),
    }
}

/// A running log writer thread.
pub struct LogWriter {
    path: String,
    sink: Option<ChannelSink>,
    thread: Option<JoinHandle<Result<ThreadOutcome, LogError>>>,
}

/// Messages per channel item (ours). The simulation hands the writer batches of this many
/// messages instead of single ones: one channel operation (and at most one wake-up of the
/// writer thread) per batch instead of per message. Measured on signal3 (BENCHMARKS.md (b)):
/// per-message sends were most of the logging cost on the simulation thread. The bytes of the
/// file do not depend on it.
pub const SEND_BATCH_MESSAGES: usize = 256;

/// The sending half handed to the simulation.
///
/// Messages are collected into a batch of up to [`SEND_BATCH_MESSAGES`] (fewer when the channel
/// capacity is smaller) and the batch goes over the channel when it is full, when the
/// `RunSummary` (the last message of every run) is sent, on [`EventSink::flush`], and when the
/// sink is dropped. Empty batch buffers come back from the writer thread for reuse, so a run
/// allocates no new buffers once the channel is primed.
pub struct ChannelSink {
    tx: Sender<Vec<LogMessage>>,
    recycled: Receiver<Vec<LogMessage>>,
    pending: Vec<LogMessage>,
    batch: usize,
    blocked: Duration,
    error: SharedError,
    gate: Arc<Gate>,
    turns: bool,
    writer_turn: bool,
}

/// Whether it is the writer thread's turn to take batches from the channel (see the module
/// documentation): open by default and for good once the sink is gone.
#[derive(Debug)]
struct Gate {
    open: Mutex<bool>,
    opened: Condvar,
}

impl Gate {
    fn new() -> Self {
        Gate {
            open: Mutex::new(true),
            opened: Condvar::new(),
        }
    }

    fn set(&self, open: bool) {
        // A poisoned lock only means a thread panicked while holding it; the flag is still
        // a plain bool.
        let mut g = self.open.lock().unwrap_or_else(|e| e.into_inner());
        if *g != open {
            *g = open;
            if open {
                self.opened.notify_all();
            }
        }
    }

    fn wait_open(&self) {
        let mut g = self.open.lock().unwrap_or_else(|e| e.into_inner());
        while !*g {
            g = self.opened.wait(g).unwrap_or_else(|e| e.into_inner());
        }
    }
}

impl ChannelSink {
    /// Time spent blocked on a full channel so far (s).
    pub fn blocked_s(&self) -> f64 {
        self.blocked.as_secs_f64()
    }

    fn writer_error(&self) -> SinkError {
        SinkError::Writer(
            read_shared(&self.error)
                .unwrap_or_else(|| "the log writer thread stopped unexpectedly".to_string()),
        )
    }
}

impl ChannelSink {
    fn new(
        tx: Sender<Vec<LogMessage>>,
        recycled: Receiver<Vec<LogMessage>>,
        batch: usize,
        error: SharedError,
        gate: Arc<Gate>,
    ) -> Self {
        Self {
            tx,
            recycled,
            pending: Vec::with_capacity(batch),
            batch,
            blocked: Duration::ZERO,
            error,
            gate,
            turns: false,
            writer_turn: false,
        }
    }

    /// Give the writer thread its turn (`true`) or take it back.
    fn set_writer_turn(&mut self, on: bool) {
        self.writer_turn = on;
        self.gate.set(on);
    }

    /// Send the pending batch (if any); blocks while the channel is full.
    fn send_pending(&mut self) -> Result<(), SinkError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let next = self
            .recycled
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(self.batch));
        let batch = std::mem::replace(&mut self.pending, next);
        match self.tx.try_send(batch) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(batch)) => {
                // Only the writer can make room.
                self.set_writer_turn(true);
                let start = Instant::now();
                let sent = self.tx.send(batch);
                self.blocked += start.elapsed();
                sent.map_err(|_| self.writer_error())
            }
            Err(TrySendError::Disconnected(_)) => Err(self.writer_error()),
        }
    }
}

impl EventSink for ChannelSink {
    fn send(&mut self, msg: LogMessage) -> Result<(), SinkError> {
        let last = matches!(msg, LogMessage::Summary(_));
        self.pending.push(msg);
        if last || self.pending.len() >= self.batch {
            self.send_pending()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        self.send_pending()
    }

    fn take_turns(&mut self, on: bool) {
        self.turns = on;
        // Off: the writer takes every batch as it comes. On: the step's turn first.
        self.set_writer_turn(!on);
    }

    fn wants_core(&mut self) -> bool {
        if !self.turns {
            return false;
        }
        let slots = self.tx.capacity().unwrap_or(1);
        let in_flight = self.tx.len();
        if self.writer_turn {
            if in_flight <= slots * TURN_LOW_SLOTS_PER_8 / 8 {
                self.set_writer_turn(false);
            }
        } else if in_flight >= (slots * TURN_HIGH_SLOTS_PER_8 / 8).max(1) {
            self.set_writer_turn(true);
        }
        self.writer_turn
    }
}

impl Drop for ChannelSink {
    /// Hand over what is still pending, so that a sink dropped without a final `RunSummary`
    /// (an early return) loses nothing the simulation produced. Errors are reported by
    /// [`LogWriter::finish`] (the writer's own error).
    fn drop(&mut self) {
        let _ = self.send_pending();
        // The writer must drain the channel and see it closed.
        self.gate.set(true);
    }
}

impl LogWriter {
    /// Create `path` (which must not exist unless `overwrite`) and start the writer thread.
    pub fn create(path: &Path, overwrite: bool, options: WriterOptions) -> Result<Self, LogError> {
        let name = path.display().to_string();
        check_options(&options)?;
        let mut open = OpenOptions::new();
        open.write(true);
        if overwrite {
            open.create(true).truncate(true);
        } else {
            open.create_new(true);
        }
        let file = open.open(path).map_err(|cause| {
            if cause.kind() == std::io::ErrorKind::AlreadyExists {
                LogError::Exists { path: name.clone() }
            } else {
                LogError::Create {
                    path: name.clone(),
                    cause,
                }
            }
        })?;
        let path_buf = path.to_path_buf();
        // The capacity counts messages: batches of `batch` messages, `slots` of them in flight.
        let batch = SEND_BATCH_MESSAGES.min(options.channel_capacity).max(1);
        let slots = (options.channel_capacity / batch).max(1);
        let (tx, rx) = crossbeam_channel::bounded(slots);
        // Room for every buffer that can exist, so returning one never blocks the writer.
        let (recycle_tx, recycled) = crossbeam_channel::bounded(slots + 2);
        let error: SharedError = Arc::default();
        let thread_error = Arc::clone(&error);
        let gate = Arc::new(Gate::new());
        let thread_gate = Arc::clone(&gate);
        let thread = std::thread::Builder::new()
            .name("fruitdem-log".to_string())
            .spawn(move || {
                let r = WriterState::new(path_buf, file, &options)
                    .and_then(|w| w.run(&rx, &recycle_tx, &thread_gate));
                if let Err(e) = &r {
                    // Set before the receiver is dropped, so a sender that sees the channel
                    // closed finds the writer's own error text.
                    set_shared(&thread_error, e.to_string());
                }
                drop(rx);
                r
            })
            .map_err(|e| LogError::Io {
                path: name.clone(),
                cause: Box::new(e),
            })?;
        Ok(Self {
            path: name,
            sink: Some(ChannelSink::new(tx, recycled, batch, error, gate)),
            thread: Some(thread),
        })
    }

    /// The sink to give to [`crate::run::run`].
    pub fn sink(&mut self) -> &mut ChannelSink {
        self.sink
            .get_or_insert_with(|| unreachable_sink(&self.path))
    }

    /// Close the channel, let the thread write the summary section, and report.
    pub fn finish(mut self) -> Result<WriterStats, LogError> {
        // Hand over what is pending first (dropping the sink would too, but the blocked time
        // must include it).
        let blocked_s = match self.sink.as_mut() {
            Some(sink) => {
                let _ = sink.flush();
                sink.blocked_s()
            }
            None => 0.0,
        };
        drop(self.sink.take());
        let thread = self.thread.take();
        let outcome = match thread {
            Some(t) => t.join().map_err(|_| LogError::Panicked {
                path: self.path.clone(),
            })??,
            None => {
                return Err(LogError::Panicked {
                    path: self.path.clone(),
                })
            }
        };
        Ok(WriterStats {
            messages: outcome.messages,
            file_bytes: outcome.file_bytes,
            blocked_s,
            chunks: outcome.chunks,
            topics: outcome.topics,
            writer_cpu_s: outcome.cpu_s,
        })
    }
}

impl Drop for LogWriter {
    /// Without [`LogWriter::finish`] (e.g. an early return on error), still close the channel
    /// and let the thread finish a valid file.
    fn drop(&mut self) {
        drop(self.sink.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A sink whose channel is already closed: only reachable if `sink()` is called after the
/// sink was taken, which `finish(self)` makes impossible; kept to avoid a panic path.
fn unreachable_sink(path: &str) -> ChannelSink {
    let (tx, _) = crossbeam_channel::bounded(1);
    let (_, recycled) = crossbeam_channel::bounded(1);
    ChannelSink::new(
        tx,
        recycled,
        1,
        Arc::new(Mutex::new(Some(format!(
            "log {path}: writer already finished"
        )))),
        Arc::new(Gate::new()),
    )
}

fn check_options(o: &WriterOptions) -> Result<(), LogError> {
    if !(1..=22).contains(&o.zstd_level) {
        return Err(LogError::Option {
            field: "zstd_level",
            value: o.zstd_level.to_string(),
            fix: "use a zstd level from 1 to 22 (default 3)",
        });
    }
    if !(o.viewer_rate_hz >= 0.0 && o.viewer_rate_hz.is_finite()) {
        return Err(LogError::Option {
            field: "viewer_rate_hz",
            value: o.viewer_rate_hz.to_string(),
            fix: "use a rate ≥ 0 Hz (0 = every state message)",
        });
    }
    if !(o.v2_window_s > 0.0 && o.v2_window_s.is_finite()) {
        return Err(LogError::Option {
            field: "v2_window_s",
            value: o.v2_window_s.to_string(),
            fix: "use a window > 0 s (default 0.1)",
        });
    }
    Ok(())
}

/// Channels in registration (= id) order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ch {
    RunInfo,
    ShakingStarted,
    Summary,
    Begin,
    Peak,
    End,
    State,
    Scene,
    Tf,
    Points,
}

const OUR_CHANNELS: [(Ch, &str, &str); 7] = [
    (Ch::RunInfo, topics::RUN_INFO, "RunInfo"),
    (
        Ch::ShakingStarted,
        topics::SHAKING_STARTED,
        "ShakingStarted",
    ),
    (Ch::Summary, topics::RUN_SUMMARY, "RunSummary"),
    (Ch::Begin, topics::CONTACT_BEGIN, "ContactBegin"),
    (Ch::Peak, topics::CONTACT_PEAK, "ContactPeak"),
    (Ch::End, topics::CONTACT_END, "ContactEnd"),
    (Ch::State, topics::APPLE_STATES, "AppleStates"),
];
/// The contact channels of a v2 log (same ids as their v1 counterparts).
const V2_CHANNELS: [(Ch, &str, &str); 3] = [
    (Ch::Begin, topics::V2_CONTACT_BEGIN, "ContactBeginBatch"),
    (Ch::Peak, topics::V2_CONTACT_PEAK, "ContactPeakBatch"),
    (Ch::End, topics::V2_CONTACT_END, "ContactEndBatch"),
];
const N_CHANNELS: usize = 10;

struct ThreadOutcome {
    messages: u64,
    file_bytes: u64,
    chunks: u64,
    topics: Vec<TopicStats>,
    cpu_s: Option<f64>,
}

/// Everything the writer thread owns.
struct WriterState {
    path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    /// MCAP channel id per [`Ch`] (0 = not registered).
    ids: [u16; N_CHANNELS],
    seq: [u32; N_CHANNELS],
    topics: Vec<TopicStats>,
    /// Uncompressed bytes in the open chunk.
    chunk_bytes: u64,
    chunk_target_bytes: u64,
    viewer_channels: bool,
    viewer_rate_hz: f64,
    viewer: Option<viewer::Viewer>,
    seen_run_info: bool,
    zstd_level: i32,
    format: LogFormat,
    v2_window_s: f64,
    /// The v2 window batches (created with the RunInfo, which gives dt).
    batcher: Option<v2::Batcher>,
    buf: Vec<u8>,
}

impl WriterState {
    fn new(path: PathBuf, file: File, o: &WriterOptions) -> Result<Self, LogError> {
        let name = path.display().to_string();
        let io = |e: mcap::McapError| LogError::Io {
            path: name.clone(),
            cause: Box::new(e),
        };
        let level = u32::try_from(o.zstd_level).unwrap_or(3);
        let mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(level)
            // Single-threaded zstd: the same bytes on every machine (ours).
            .compression_threads(0)
            .profile(PROFILE)
            .library(format!(
                "fruitdem-sim/{} mcap-rs/0.26",
                env!("CARGO_PKG_VERSION")
            ))
            // We close chunks ourselves (see `write`) so that each is flushed at once.
            .chunk_size(None)
            .use_chunks(true)
            .emit_statistics(true)
            .emit_summary_offsets(true)
            .emit_message_indexes(true)
            .emit_chunk_indexes(true)
            .emit_attachment_indexes(true)
            .emit_metadata_indexes(true)
            .repeat_channels(true)
            .repeat_schemas(true)
            .calculate_chunk_crcs(true)
            .calculate_data_section_crc(true)
            .calculate_summary_section_crc(true)
            .calculate_attachment_crcs(true)
            .create(BufWriter::with_capacity(FILE_BUFFER_BYTES, file))
            .map_err(io)?;
        Ok(Self {
            path,
            mcap,
            ids: [0; N_CHANNELS],
            seq: [0; N_CHANNELS],
            topics: Vec::new(),
            chunk_bytes: 0,
            chunk_target_bytes: o.chunk_size_bytes,
            viewer_channels: o.viewer_channels,
            viewer_rate_hz: o.viewer_rate_hz,
            viewer: None,
            seen_run_info: false,
            zstd_level: o.zstd_level,
            format: o.format,
            v2_window_s: o.v2_window_s,
            batcher: None,
            buf: Vec::with_capacity(64 * 1024),
        })
    }

    /// Every schema and channel, in a fixed order (ids 1, 2, ...), at the start of the first
    /// chunk, before any message: ids and bytes never depend on timing.
    fn register_channels(&mut self) -> Result<(), LogError> {
        let name = self.name();
        let io = |e: mcap::McapError| LogError::Io {
            path: name.clone(),
            cause: Box::new(e),
        };
        let no_meta = BTreeMap::new();
        for (ch, topic, message) in OUR_CHANNELS {
            let v2_channel = match self.format {
                LogFormat::V1 => None,
                LogFormat::V2 => V2_CHANNELS.iter().find(|c| c.0 == ch),
            };
            let (topic, package, message, fds) = match v2_channel {
                Some(&(_, topic, message)) => {
                    (topic, v2::PACKAGE, message, v2::FILE_DESCRIPTOR_SET)
                }
                None => (topic, v1::PACKAGE, message, v1::FILE_DESCRIPTOR_SET),
            };
            let schema = self
                .mcap
                .add_schema(&format!("{package}.{message}"), "protobuf", fds)
                .map_err(io)?;
            self.ids[ch as usize] = self
                .mcap
                .add_channel(schema, topic, "protobuf", &no_meta)
                .map_err(io)?;
            self.topics.push(TopicStats {
                topic: topic.to_string(),
                ..Default::default()
            });
        }
        if self.viewer_channels {
            let fox = [
                (
                    Ch::Scene,
                    topics::SCENE,
                    foxglove::messages::SceneUpdate::get_schema(),
                ),
                (
                    Ch::Tf,
                    topics::TF,
                    foxglove::messages::FrameTransforms::get_schema(),
                ),
                (
                    Ch::Points,
                    topics::APPLE_POINTS,
                    foxglove::messages::PointCloud::get_schema(),
                ),
            ];
            for (ch, topic, schema) in fox {
                let Some(s) = schema else {
                    return Err(LogError::Sequence {
                        path: self.name(),
                        what: format!("the foxglove crate gives no schema for {topic}"),
                    });
                };
                let schema = self
                    .mcap
                    .add_schema(&s.name, &s.encoding, &s.data)
                    .map_err(io)?;
                self.ids[ch as usize] = self
                    .mcap
                    .add_channel(schema, topic, "protobuf", &no_meta)
                    .map_err(io)?;
                self.topics.push(TopicStats {
                    topic: topic.to_string(),
                    ..Default::default()
                });
            }
        }
        Ok(())
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }

    fn io_err(&self, e: impl std::error::Error + Send + Sync + 'static) -> LogError {
        LogError::Io {
            path: self.name(),
            cause: Box::new(e),
        }
    }

    fn seq_err(&self, what: String) -> LogError {
        LogError::Sequence {
            path: self.name(),
            what,
        }
    }

    /// The thread body: write every message until the channel closes, then finish the file;
    /// each batch is taken only while `gate` is open (the writer's turn).
    fn run(
        mut self,
        rx: &Receiver<Vec<LogMessage>>,
        recycle: &Sender<Vec<LogMessage>>,
        gate: &Gate,
    ) -> Result<ThreadOutcome, LogError> {
        loop {
            gate.wait_open();
            let Ok(mut batch) = rx.recv() else {
                break;
            };
            for msg in batch.drain(..) {
                self.handle(msg)?;
            }
            // Full only if the sender stopped taking buffers back; then let this one go.
            let _ = recycle.try_send(batch);
        }
        self.finish()
    }

    fn handle(&mut self, msg: LogMessage) -> Result<(), LogError> {
        let first = !self.seen_run_info;
        match (&msg, first) {
            (LogMessage::RunInfo(info), true) => {
                self.seen_run_info = true;
                self.write_run_records(info)?;
            }
            (LogMessage::RunInfo(_), false) => {
                return Err(self.seq_err("a second RunInfo message was sent".to_string()))
            }
            (other, true) => {
                return Err(self.seq_err(format!(
                    "the first message must be the RunInfo, got {} at t = {} s",
                    variant_name(other),
                    other.time_s()
                )))
            }
            _ => {}
        }
        let t = msg.time_s();
        if self.batcher.is_some() {
            // v2: a message past the open window closes it; the summary closes the last one.
            let closed = self.batcher.as_mut().and_then(|b| b.advance(t));
            self.write_batches(closed)?;
            if matches!(msg, LogMessage::Summary(_)) {
                let rest = self.batcher.as_mut().and_then(v2::Batcher::finish);
                self.write_batches(rest)?;
            } else if matches!(msg, LogMessage::ShakingStarted(_)) {
                // The events emitted before the shaking started stay before its message in the
                // file, as in v1 (a reader that takes the shaking start from the message sees
                // them in the same order).
                let before = self.batcher.as_mut().and_then(v2::Batcher::flush);
                self.write_batches(before)?;
            }
        }
        let batched = match (&msg, self.batcher.as_mut()) {
            (LogMessage::Begin(m), Some(b)) => Some(b.begin(m)),
            (LogMessage::Peak(m), Some(b)) => Some(b.peak(m)),
            (LogMessage::End(m), Some(b)) => Some(b.end(m)),
            _ => None,
        };
        if let Some(r) = batched {
            return r.map_err(|e| self.seq_err(e.to_string()));
        }
        match &msg {
            LogMessage::RunInfo(m) => self.write_proto(Ch::RunInfo, t, m),
            LogMessage::ShakingStarted(m) => self.write_proto(Ch::ShakingStarted, t, m),
            LogMessage::Begin(m) => self.write_proto(Ch::Begin, t, m),
            LogMessage::Peak(m) => self.write_proto(Ch::Peak, t, m),
            LogMessage::End(m) => self.write_proto(Ch::End, t, m),
            LogMessage::Summary(m) => self.write_proto(Ch::Summary, t, m),
            LogMessage::State(m) => {
                self.write_proto(Ch::State, t, m)?;
                self.write_viewer(m)
            }
        }
    }

    /// Attachment `scenario.toml` and metadata `fruitdem` (before the first chunk), then the
    /// schemas and channels.
    fn write_run_records(&mut self, info: &v1::RunInfo) -> Result<(), LogError> {
        let attachment = mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: SCENARIO_ATTACHMENT.to_string(),
            media_type: SCENARIO_MEDIA_TYPE.to_string(),
            data: std::borrow::Cow::Borrowed(info.scenario_toml.as_bytes()),
        };
        self.mcap.attach(&attachment).map_err(|e| self.io_err(e))?;
        let metadata = BTreeMap::from([
            ("program_name".to_string(), info.program_name.clone()),
            ("program_version".to_string(), info.program_version.clone()),
            ("scenario_name".to_string(), info.scenario_name.clone()),
            (
                "schema_version".to_string(),
                info.schema_version.to_string(),
            ),
            ("seed".to_string(), info.seed.to_string()),
            // The writer settings: with the scenario they fix the bytes of the file.
            ("writer_zstd_level".to_string(), self.zstd_level.to_string()),
            (
                "writer_chunk_size_bytes".to_string(),
                self.chunk_target_bytes.to_string(),
            ),
            (
                "writer_viewer_channels".to_string(),
                self.viewer_channels.to_string(),
            ),
            (
                "writer_viewer_rate_hz".to_string(),
                self.viewer_rate_hz.to_string(),
            ),
        ]);
        let mut metadata = metadata;
        if self.format == LogFormat::V2 {
            // Only in v2 logs, so that v1 logs keep their bytes.
            metadata.insert("log_format".to_string(), "v2".to_string());
            metadata.insert(
                "writer_v2_window_s".to_string(),
                self.v2_window_s.to_string(),
            );
            let batcher = v2::Batcher::new(info.dt_s, self.v2_window_s)
                .map_err(|e| self.seq_err(e.to_string()))?;
            self.batcher = Some(batcher);
        }
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_string(),
                metadata,
            })
            .map_err(|e| self.io_err(e))?;
        if self.viewer_channels {
            self.viewer = Some(viewer::Viewer::new(info, self.viewer_rate_hz));
        }
        self.register_channels()
    }

    /// Write the v2 batches of a closed window: begin, peak, end (in that order, so that a
    /// reader in file order meets every contact's begin before its peaks and end).
    fn write_batches(&mut self, closed: Option<v2::Batches>) -> Result<(), LogError> {
        let Some(b) = closed else {
            return Ok(());
        };
        if let Some(m) = &b.begin {
            self.write_proto(Ch::Begin, b.log_time_s, m)?;
        }
        if let Some(m) = &b.peak {
            self.write_proto(Ch::Peak, b.log_time_s, m)?;
        }
        if let Some(m) = &b.end {
            self.write_proto(Ch::End, b.log_time_s, m)?;
        }
        Ok(())
    }

    fn write_viewer(&mut self, s: &v1::AppleStates) -> Result<(), LogError> {
        let t_ns = time_ns(s.time_s);
        let Some(v) = self.viewer.as_mut() else {
            return Ok(());
        };
        if !v.due(t_ns) {
            return Ok(());
        }
        let tf = v.transforms(s, t_ns);
        let scene = v.scene(s, t_ns);
        let points = v.points(s, t_ns);
        let (scene, points) = match (scene, points) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(e), _) | (_, Err(e)) => return Err(self.seq_err(e.to_string())),
        };
        self.write_proto(Ch::Tf, s.time_s, &tf)?;
        self.write_proto(Ch::Scene, s.time_s, &scene)?;
        self.write_proto(Ch::Points, s.time_s, &points)
    }

    fn write_proto(
        &mut self,
        ch: Ch,
        time_s: f64,
        m: &impl prost::Message,
    ) -> Result<(), LogError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        let r = match m.encode(&mut buf) {
            Ok(()) => self.write(ch, time_s, &buf),
            Err(e) => Err(self.io_err(e)),
        };
        self.buf = buf;
        r
    }

    /// Write one message; close (and flush) the open chunk first when it is over target.
    fn write(&mut self, ch: Ch, time_s: f64, data: &[u8]) -> Result<(), LogError> {
        if self.chunk_bytes > 0 && self.chunk_bytes > self.chunk_target_bytes {
            self.mcap.flush().map_err(|e| self.io_err(e))?;
            self.chunk_bytes = 0;
        }
        let i = ch as usize;
        let t = time_ns(time_s);
        let header = MessageHeader {
            channel_id: self.ids[i],
            sequence: self.seq[i],
            log_time: t,
            publish_time: t,
        };
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| self.io_err(e))?;
        self.seq[i] = self.seq[i].wrapping_add(1);
        self.chunk_bytes += MESSAGE_RECORD_OVERHEAD_BYTES + data.len() as u64;
        let ts = &mut self.topics[i];
        ts.messages += 1;
        ts.payload_bytes += data.len() as u64;
        Ok(())
    }

    fn finish(mut self) -> Result<ThreadOutcome, LogError> {
        // v2 without a RunSummary (the sink was dropped early): the open window still goes in.
        let rest = self.batcher.as_mut().and_then(v2::Batcher::finish);
        self.write_batches(rest)?;
        let summary = self.mcap.finish().map_err(|e| self.io_err(e))?;
        let chunks = summary.chunk_indexes.len() as u64;
        let messages = summary.stats.as_ref().map_or(0, |s| s.message_count);
        let name = self.name();
        let topics = std::mem::take(&mut self.topics);
        let buffered = self.mcap.into_inner();
        let mut file = buffered.into_inner().map_err(|e| LogError::Io {
            path: name.clone(),
            cause: Box::new(e.into_error()),
        })?;
        file.flush().map_err(|e| LogError::Io {
            path: name.clone(),
            cause: Box::new(e),
        })?;
        let file_bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
        Ok(ThreadOutcome {
            messages,
            file_bytes,
            chunks,
            topics,
            cpu_s: crate::cpu::thread_cpu_s(),
        })
    }
}

fn variant_name(m: &LogMessage) -> &'static str {
    match m {
        LogMessage::RunInfo(_) => "RunInfo",
        LogMessage::ShakingStarted(_) => "ShakingStarted",
        LogMessage::Begin(_) => "ContactBegin",
        LogMessage::Peak(_) => "ContactPeak",
        LogMessage::End(_) => "ContactEnd",
        LogMessage::State(_) => "AppleStates",
        LogMessage::Summary(_) => "RunSummary",
    }
}

/// MCAP log time of a simulated time: round(time_s · 1e9) ns (negative or NaN → 0).
pub fn time_ns(time_s: f64) -> u64 {
    let ns = (time_s * 1e9).round();
    if ns > 0.0 {
        ns as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A full disk or quota when the log file is created names the same fix as when it is
    /// written; other OS errors add nothing.
    #[test]
    fn creating_on_a_full_disk_names_the_fix() {
        let create = |kind| LogError::Create {
            path: "x.mcap".into(),
            cause: std::io::Error::from(kind),
        };
        let full = create(std::io::ErrorKind::QuotaExceeded).to_string();
        assert!(
            full.starts_with("cannot create log file x.mcap: ")
                && full.contains(". Fix: free space"),
            "{full}"
        );
        let denied = create(std::io::ErrorKind::PermissionDenied).to_string();
        assert!(!denied.contains("Fix"), "{denied}");
    }
}
