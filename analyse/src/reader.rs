//! Streaming decode of a fruitdem MCAP log in bounded memory.
//!
//! The file is fed in fixed-size buffers to the mcap crate's sans-io [`LinearReader`] on the
//! calling thread, which also decompresses each chunk and checks its CRC *before* any of its
//! messages are used (so a chunk cut short yields nothing); a second thread decodes and
//! analyses the records. At most [`CHUNKS_IN_FLIGHT`] + 2 decompressed chunks are in memory
//! (one being decompressed, up to [`CHUNKS_IN_FLIGHT`] in the bounded hand-over channel, one
//! being decoded). Channels are dispatched by schema name; only
//! `fruitdem.v1.*` messages the analysis needs are decoded. A v2 log's `fruitdem.v2.*` contact
//! batches are expanded into the same v1 events with [`fruitdem_schemas::v2::Expander`] (which
//! keeps only the open contacts, so memory stays bounded). Reading stops at the DataEnd record:
//! the summary section is not needed.
//!
//! Error rules: an MCAP error before the RunInfo message is an [`AnalyseError`]; after it, the
//! read stops and the [`ReadOutcome`] says where and why (the log is incomplete).
use crate::error::AnalyseError;
use fruitdem_schemas::{v1, v2};
use mcap::records::{op, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use prost::Message;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Read, Write};
use std::time::{Duration, Instant};

/// A decoded event the analysis uses.
#[derive(Debug, Clone)]
pub enum LogEvent {
    /// First message of the log.
    RunInfo(v1::RunInfo),
    /// Settling ended.
    ShakingStarted(v1::ShakingStarted),
    /// A peak of a contact's normal force.
    Peak(v1::ContactPeak),
    /// A contact ended (decoded only when [`ReadOptions::decode_ends`]).
    End(v1::ContactEnd),
    /// Last message of a complete log.
    Summary(v1::RunSummary),
}

/// Reader settings.
#[derive(Debug, Clone)]
pub struct ReadOptions {
    /// Size of each read from the input (bytes).
    pub buffer_bytes: usize,
    /// Largest record or chunk accepted (bytes): bounds memory on corrupt length fields.
    pub record_length_limit: usize,
    /// Decode ContactEnd messages (needed by contact-based models only).
    pub decode_ends: bool,
    /// Print progress on stderr: a line updated in place on a terminal, otherwise a line at
    /// most every [`ReadOptions::progress_lines_every_s`].
    pub progress: bool,
    /// Wall seconds between two progress lines where stderr is not a terminal (0: at every
    /// read of the input).
    pub progress_lines_every_s: f64,
    /// Size of the input, when known (for progress).
    pub total_bytes: Option<u64>,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            buffer_bytes: 256 * 1024,
            record_length_limit: 64 << 20,
            decode_ends: true,
            progress: false,
            progress_lines_every_s: 30.0,
            total_bytes: None,
        }
    }
}

/// How a read ended.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOutcome {
    /// The data section was read to its end (DataEnd record or a clean end of the stream).
    pub reached_end: bool,
    /// The MCAP error that stopped the read after the RunInfo message, if any.
    pub stop_error: Option<String>,
    /// Largest log time of any message read (s).
    pub last_log_time_s: f64,
    /// Bytes taken from the input.
    pub bytes_read: u64,
    /// Bytes of records yielded by the reader (≈ decompressed data), for MB/s figures.
    pub record_bytes: u64,
    /// Messages read (all channels).
    pub messages: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Ignore,
    RunInfo,
    ShakingStarted,
    Begin,
    Peak,
    End,
    States,
    Summary,
    BeginBatch,
    PeakBatch,
    EndBatch,
}

fn kind_of_v2(message: &str) -> Option<Kind> {
    match message {
        "ContactBeginBatch" => Some(Kind::BeginBatch),
        "ContactPeakBatch" => Some(Kind::PeakBatch),
        "ContactEndBatch" => Some(Kind::EndBatch),
        _ => None,
    }
}

fn kind_of(message: &str) -> Kind {
    match message {
        "RunInfo" => Kind::RunInfo,
        "ShakingStarted" => Kind::ShakingStarted,
        "ContactBegin" => Kind::Begin,
        "ContactPeak" => Kind::Peak,
        "ContactEnd" => Kind::End,
        "AppleStates" => Kind::States,
        "RunSummary" => Kind::Summary,
        // A message type added to v1 later: not needed here.
        _ => Kind::Ignore,
    }
}

/// A wall-clock duration as "42 s", "7 min 05 s" or "2 h 03 min" (progress lines).
pub fn human_duration(s: f64) -> String {
    let t = s.max(0.0).round() as u64;
    match t {
        0..=59 => format!("{t} s"),
        60..=3599 => format!("{} min {:02} s", t / 60, t % 60),
        _ => format!("{} h {:02} min", t / 3600, (t % 3600) / 60),
    }
}

struct Progress {
    enabled: bool,
    /// Stderr is a terminal: one line updated in place; otherwise whole lines.
    terminal: bool,
    /// Least time between two updates.
    every: Duration,
    total: Option<u64>,
    start: Instant,
    last: Instant,
}

impl Progress {
    fn new(opts: &ReadOptions) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let now = Instant::now();
        Progress {
            enabled: opts.progress,
            terminal,
            every: if terminal {
                Duration::from_millis(250)
            } else {
                Duration::from_secs_f64(opts.progress_lines_every_s.max(0.0))
            },
            total: opts.total_bytes,
            start: now,
            last: now,
        }
    }

    fn tick(&mut self, name: &str, bytes: u64) {
        if !self.enabled || self.last.elapsed() < self.every {
            return;
        }
        self.last = Instant::now();
        let mb = bytes as f64 / 1e6;
        let mut err = std::io::stderr().lock();
        if self.terminal {
            let _ = match self.total {
                Some(t) if t > 0 => write!(
                    err,
                    "\r{name}: {mb:.1} / {:.1} MB ({:.0} %)   ",
                    t as f64 / 1e6,
                    100.0 * bytes as f64 / t as f64
                ),
                _ => write!(err, "\r{name}: {mb:.1} MB   "),
            };
            return;
        }
        let el = self.start.elapsed().as_secs_f64();
        let _ = match self.total {
            Some(t) if t > 0 && bytes > 0 => writeln!(
                err,
                "progress: {name}: {mb:.1} of {:.1} MB read ({:.0} %), {} elapsed, about {} left",
                t as f64 / 1e6,
                100.0 * bytes as f64 / t as f64,
                human_duration(el),
                human_duration(el * (t.saturating_sub(bytes)) as f64 / bytes as f64)
            ),
            _ => writeln!(
                err,
                "progress: {name}: {mb:.1} MB read, {} elapsed",
                human_duration(el)
            ),
        };
    }

    fn done(&self) {
        if self.enabled && self.terminal {
            let _ = writeln!(std::io::stderr().lock());
        }
    }
}

/// What the reading thread hands to the decoding thread.
enum Batch {
    /// Records, each `[opcode u8][length u64 LE][body]`, from one chunk or from the top level.
    Records(Vec<u8>),
    /// The MCAP reader stopped on an error (`magic`: the start magic was wrong).
    Error { message: String, magic: bool },
    /// The input could not be read.
    Io(std::io::Error),
    /// The input ended cleanly.
    End,
}

fn push_record(buf: &mut Vec<u8>, opcode: u8, data: &[u8]) {
    buf.push(opcode);
    buf.extend_from_slice(&(data.len() as u64).to_le_bytes());
    buf.extend_from_slice(data);
}

/// Decompress and check one chunk record.
fn open_chunk(
    data: &[u8],
    limit: usize,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
    mut out: Vec<u8>,
) -> Result<Vec<u8>, String> {
    let (header, compressed) = match mcap::parse_record(op::CHUNK, data) {
        Ok(Record::Chunk { header, data }) => (header, data),
        Ok(_) => return Err("chunk record expected".into()),
        Err(e) => return Err(e.to_string()),
    };
    let size = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
    if size > limit {
        return Err(format!(
            "chunk of {size} bytes uncompressed exceeds the limit of {limit} bytes"
        ));
    }
    let out = match header.compression.as_str() {
        "" => {
            out.clear();
            out.extend_from_slice(&compressed);
            out
        }
        "zstd" => {
            if zstd.is_none() {
                *zstd = Some(zstd::bulk::Decompressor::new().map_err(|e| e.to_string())?);
            }
            let dec = zstd.as_mut().ok_or("no zstd decoder")?;
            out.clear();
            out.reserve(size);
            let n = dec
                .decompress_to_buffer(&compressed[..], &mut out)
                .map_err(|e| format!("zstd: {e}"))?;
            if n != size {
                return Err(format!(
                    "chunk decompressed to {n} bytes, its header says {size}"
                ));
            }
            out
        }
        other => return Err(format!("unsupported chunk compression `{other}`")),
    };
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&out);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC mismatch: saved {:#010x}, computed {crc:#010x}",
                header.uncompressed_crc
            ));
        }
    }
    Ok(out)
}

/// The reading side: file → records, chunk by chunk. Returns the bytes read.
fn produce<R: Read>(
    mut src: R,
    name: &str,
    opts: &ReadOptions,
    tx: std::sync::mpsc::SyncSender<Batch>,
    back: std::sync::mpsc::Receiver<Vec<u8>>,
) -> u64 {
    let limit = opts.record_length_limit;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(limit),
    );
    let mut progress = Progress::new(opts);
    let buf_len = opts.buffer_bytes.max(1);
    let mut bytes_read = 0u64;
    let mut zstd = None;
    let mut top: Vec<u8> = Vec::new();
    let send = |b: Batch| tx.send(b).is_ok();
    loop {
        let event = match reader.next_event() {
            None => {
                if !top.is_empty() {
                    send(Batch::Records(std::mem::take(&mut top)));
                }
                send(Batch::End);
                break;
            }
            Some(Err(e)) => {
                if !top.is_empty() {
                    send(Batch::Records(std::mem::take(&mut top)));
                }
                let magic = matches!(e, mcap::McapError::BadMagic);
                send(Batch::Error {
                    message: e.to_string(),
                    magic,
                });
                break;
            }
            Some(Ok(ev)) => ev,
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let slot = reader.insert(need.clamp(1, buf_len));
                let n = loop {
                    match src.read(slot) {
                        Ok(n) => break Ok(n),
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => break Err(e),
                    }
                };
                match n {
                    Ok(n) => {
                        reader.notify_read(n);
                        bytes_read += n as u64;
                        progress.tick(name, bytes_read);
                    }
                    Err(e) => {
                        send(Batch::Io(e));
                        break;
                    }
                }
            }
            LinearReadEvent::Record { data, opcode } => {
                if opcode == op::CHUNK {
                    if !top.is_empty() && !send(Batch::Records(std::mem::take(&mut top))) {
                        break;
                    }
                    let reuse = back.try_recv().unwrap_or_default();
                    match open_chunk(data, limit, &mut zstd, reuse) {
                        Ok(records) => {
                            if !send(Batch::Records(records)) {
                                break;
                            }
                        }
                        Err(message) => {
                            send(Batch::Error {
                                message,
                                magic: false,
                            });
                            break;
                        }
                    }
                } else if matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                    push_record(&mut top, opcode, data);
                } else if opcode == op::DATA_END || opcode == op::FOOTER {
                    push_record(&mut top, opcode, &[]);
                    send(Batch::Records(std::mem::take(&mut top)));
                    send(Batch::End);
                    break;
                }
            }
        }
    }
    progress.done();
    bytes_read
}

/// Decompressed chunks in the hand-over channel between the reading and the decoding thread
/// (ours; a speed choice only, about 1 MB each for the default chunk size). Eight instead of
/// two (with [`crate::analysis`]'s batches likewise) made a pass 18–20 % faster in alternated
/// runs on the 2-core development machine while its host was contended, where a deeper queue
/// rides out the moments when a thread waits for a core; on the idle host, three models gained
/// about 5 % and one model nothing (Session 17, BENCHMARKS.md (d)).
pub const CHUNKS_IN_FLIGHT: usize = 8;

/// Stream the log from `src` (called `name` in errors), handing each event to `on_event`.
pub fn read_log<R: Read>(
    src: R,
    name: &str,
    opts: &ReadOptions,
    on_event: impl FnMut(LogEvent) -> Result<(), AnalyseError> + Send,
) -> Result<ReadOutcome, AnalyseError> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(CHUNKS_IN_FLIGHT);
    // Chunk buffers go back to the reading side for reuse (no allocation per chunk).
    let (back_tx, back_rx) = std::sync::mpsc::channel::<Vec<u8>>();
    std::thread::scope(|scope| {
        let consumer = scope.spawn(move || consume(rx, back_tx, name, opts, on_event));
        let bytes_read = produce(src, name, opts, tx, back_rx);
        let result = match consumer.join() {
            Ok(r) => r,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        let (mut outcome, pending) = result?;
        outcome.bytes_read = bytes_read;
        if let Some((message, magic)) = pending {
            // An error before any RunInfo: classify it with the byte count known.
            return Err(if magic || bytes_read < 8 {
                AnalyseError::NotMcap { path: name.into() }
            } else {
                AnalyseError::Corrupt {
                    path: name.into(),
                    detail: format!("{message} (before any RunInfo message)"),
                }
            });
        }
        Ok(outcome)
    })
}

type Consumed = (ReadOutcome, Option<(String, bool)>);

/// The decoding side: records → events.
fn consume(
    rx: std::sync::mpsc::Receiver<Batch>,
    back: std::sync::mpsc::Sender<Vec<u8>>,
    name: &str,
    opts: &ReadOptions,
    mut on_event: impl FnMut(LogEvent) -> Result<(), AnalyseError>,
) -> Result<Consumed, AnalyseError> {
    let mut outcome = ReadOutcome::default();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // Channel id → kind; ids absent here have not been announced.
    let mut channels: Vec<Option<(Kind, u16)>> = Vec::new();
    let mut seen_run_info = false;
    let mut expander: Option<v2::Expander> = None;
    // The v2 batches, decoded into the same messages each time.
    let mut begins = v2::ContactBeginBatch::default();
    let mut peaks = v2::ContactPeakBatch::default();
    let mut ends = v2::ContactEndBatch::default();
    let mut pending: Option<(String, bool)> = None;
    'batches: while let Ok(batch) = rx.recv() {
        let buf = match batch {
            Batch::Records(buf) => buf,
            Batch::End => {
                outcome.reached_end = true;
                break;
            }
            Batch::Io(cause) => {
                return Err(AnalyseError::Io {
                    path: name.into(),
                    cause,
                })
            }
            Batch::Error { message, magic } => {
                if seen_run_info {
                    outcome.stop_error = Some(message);
                } else {
                    pending = Some((message, magic));
                }
                break;
            }
        };
        let mut rest: &[u8] = &buf;
        while let Some((&opcode, r)) = rest.split_first() {
            let Some((len, r)) = r.split_first_chunk::<8>() else {
                break;
            };
            let len = u64::from_le_bytes(*len);
            let Some(len) = usize::try_from(len).ok().filter(|l| *l <= r.len()) else {
                let message = format!("record of {len} bytes runs past the end of its chunk");
                if seen_run_info {
                    outcome.stop_error = Some(message);
                } else {
                    pending = Some((message, false));
                }
                break 'batches;
            };
            let (data, r) = r.split_at(len);
            rest = r;
            outcome.record_bytes += len as u64 + 9;
            if opcode == op::DATA_END || opcode == op::FOOTER {
                outcome.reached_end = true;
                break 'batches;
            }
            if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                continue;
            }
            // Messages: read the fixed 22-byte header directly (channel u16, sequence u32,
            // log_time u64, publish_time u64, little endian), the bulk of every log.
            let record = if opcode == op::MESSAGE {
                match data.split_first_chunk::<22>() {
                    Some((h, body)) => Record::Message {
                        header: mcap::records::MessageHeader {
                            channel_id: u16::from_le_bytes([h[0], h[1]]),
                            sequence: u32::from_le_bytes([h[2], h[3], h[4], h[5]]),
                            log_time: u64::from_le_bytes([
                                h[6], h[7], h[8], h[9], h[10], h[11], h[12], h[13],
                            ]),
                            publish_time: 0,
                        },
                        data: std::borrow::Cow::Borrowed(body),
                    },
                    None => {
                        let m = "message record shorter than its header".to_string();
                        if seen_run_info {
                            outcome.stop_error = Some(m);
                        } else {
                            pending = Some((m, false));
                        }
                        break 'batches;
                    }
                }
            } else {
                match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        if seen_run_info {
                            outcome.stop_error = Some(e.to_string());
                        } else {
                            pending = Some((e.to_string(), false));
                        }
                        break 'batches;
                    }
                }
            };
            match record {
                Record::DataEnd(_) => break 'batches,
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(ch) => {
                    let schema = schemas.get(&ch.schema_id).map(String::as_str).unwrap_or("");
                    let kind = if let Some(msg) = schema
                        .strip_prefix(v1::PACKAGE)
                        .and_then(|s| s.strip_prefix('.'))
                    {
                        if ch.message_encoding != "protobuf" {
                            return Err(AnalyseError::BadEncoding {
                                path: name.into(),
                                topic: ch.topic,
                                encoding: ch.message_encoding,
                            });
                        }
                        kind_of(msg)
                    } else if let Some(kind) = schema
                        .strip_prefix(v2::PACKAGE)
                        .and_then(|s| s.strip_prefix('.'))
                        .and_then(kind_of_v2)
                    {
                        if ch.message_encoding != "protobuf" {
                            return Err(AnalyseError::BadEncoding {
                                path: name.into(),
                                topic: ch.topic,
                                encoding: ch.message_encoding,
                            });
                        }
                        kind
                    } else if schema.starts_with("fruitdem.") {
                        return Err(AnalyseError::UnknownSchemaPackage {
                            path: name.into(),
                            topic: ch.topic,
                            schema: schema.into(),
                        });
                    } else {
                        Kind::Ignore
                    };
                    let idx = usize::from(ch.id);
                    if channels.len() <= idx {
                        channels.resize(idx + 1, None);
                    }
                    channels[idx] = Some((kind, ch.schema_id));
                }
                Record::Message { header, data } => {
                    outcome.messages += 1;
                    let t_s = header.log_time as f64 * 1e-9;
                    if t_s > outcome.last_log_time_s {
                        outcome.last_log_time_s = t_s;
                    }
                    let Some(Some((kind, schema_id))) =
                        channels.get(usize::from(header.channel_id)).copied()
                    else {
                        // A message on an unannounced channel: a damaged file.
                        let m = format!("message on unknown channel {}", header.channel_id);
                        if seen_run_info {
                            outcome.stop_error = Some(m);
                        } else {
                            pending = Some((m, false));
                        }
                        break 'batches;
                    };
                    let decode_err = |detail: prost::DecodeError| AnalyseError::Decode {
                        path: name.into(),
                        schema: schemas.get(&schema_id).cloned().unwrap_or_default(),
                        time_s: t_s,
                        detail: detail.to_string(),
                    };
                    let ev = match kind {
                        Kind::Ignore | Kind::Begin | Kind::States => continue,
                        Kind::End if !opts.decode_ends => continue,
                        Kind::RunInfo => {
                            let info = v1::RunInfo::decode(data.as_ref()).map_err(decode_err)?;
                            if info.schema_version != v1::SCHEMA_VERSION {
                                return Err(AnalyseError::UnknownSchemaVersion {
                                    path: name.into(),
                                    found: info.schema_version,
                                    supported: v1::SCHEMA_VERSION,
                                });
                            }
                            if seen_run_info {
                                return Err(AnalyseError::BadEvent {
                                    path: name.into(),
                                    time_s: t_s,
                                    detail: "a second RunInfo message".into(),
                                });
                            }
                            seen_run_info = true;
                            expander = Some(v2::Expander::new(&info).map_err(|e| {
                                AnalyseError::BadEvent {
                                    path: name.into(),
                                    time_s: t_s,
                                    detail: e.to_string(),
                                }
                            })?);
                            LogEvent::RunInfo(info)
                        }
                        _ if !seen_run_info => {
                            return Err(AnalyseError::NoRunInfo {
                                path: name.into(),
                                detail: format!(
                                    "before the first event (a {} message at {t_s} s)",
                                    schemas.get(&schema_id).cloned().unwrap_or_default()
                                ),
                            })
                        }
                        Kind::BeginBatch | Kind::PeakBatch | Kind::EndBatch => {
                            let Some(x) = expander.as_mut() else {
                                continue;
                            };
                            let bad = |e: v2::ExpandError| AnalyseError::BadEvent {
                                path: name.into(),
                                time_s: t_s,
                                detail: e.to_string(),
                            };
                            // Each batch is decoded into the same message (its columns keep
                            // their buffers) and its events go straight to `on_event`.
                            let visit = |e: v2::VisitError<AnalyseError>| match e {
                                v2::VisitError::Expand(e) => bad(e),
                                v2::VisitError::Visitor(e) => e,
                            };
                            match kind {
                                Kind::BeginBatch => {
                                    begins.clear();
                                    begins.merge(data.as_ref()).map_err(decode_err)?;
                                    // Opens the contacts; the begins themselves are not used.
                                    x.for_each_begin(&begins, |_| Ok(())).map_err(visit)?;
                                }
                                Kind::PeakBatch => {
                                    peaks.clear();
                                    peaks.merge(data.as_ref()).map_err(decode_err)?;
                                    x.for_each_peak(&peaks, |p| on_event(LogEvent::Peak(p)))
                                        .map_err(visit)?;
                                }
                                _ => {
                                    // Always expanded (it closes the contacts), emitted only
                                    // when asked for.
                                    ends.clear();
                                    ends.merge(data.as_ref()).map_err(decode_err)?;
                                    x.for_each_end(&ends, |e| {
                                        if opts.decode_ends {
                                            on_event(LogEvent::End(e))
                                        } else {
                                            Ok(())
                                        }
                                    })
                                    .map_err(visit)?;
                                }
                            }
                            continue;
                        }
                        Kind::ShakingStarted => LogEvent::ShakingStarted(
                            v1::ShakingStarted::decode(data.as_ref()).map_err(decode_err)?,
                        ),
                        Kind::Peak => LogEvent::Peak(
                            v1::ContactPeak::decode(data.as_ref()).map_err(decode_err)?,
                        ),
                        Kind::End => LogEvent::End(
                            v1::ContactEnd::decode(data.as_ref()).map_err(decode_err)?,
                        ),
                        Kind::Summary => LogEvent::Summary(
                            v1::RunSummary::decode(data.as_ref()).map_err(decode_err)?,
                        ),
                    };
                    on_event(ev)?;
                }
                _ => {}
            }
        }
        let _ = back.send(buf);
    }
    if pending.is_some() {
        return Ok((outcome, pending));
    }
    if !seen_run_info {
        return Err(AnalyseError::NoRunInfo {
            path: name.into(),
            detail: if outcome.reached_end {
                "in the whole file".into()
            } else {
                "in any complete chunk".into()
            },
        });
    }
    Ok((outcome, None))
}
