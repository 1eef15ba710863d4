//! Version 2 of the contact events (`package fruitdem.v2`): one batch message per event kind
//! and window of simulated time, with packed columns (see `proto/fruitdem/v2/fruitdem.proto`).
//!
//! - [`Batcher`] turns the simulator's v1 events into batches (used by the log writer thread).
//! - [`Expander`] (or [`expand`] for a whole log) turns batches back into v1 events: ids, times
//!   and bodies exactly, values within float32 rounding, contact points within the octahedral
//!   bound [`OCT_MAX_ANGLE_RAD`]. The fields a batch drops are rebuilt from the begin of the same
//!   contact and from `RunInfo` (apple radii and masses, `dt_s`); `k_n_per_m1_5`,
//!   `c_kg_per_m0_5_s` and `impact_speed_clamped_m_per_s` of a begin are not carried by v2 and
//!   come back as 0.
use crate::v1;
use rustc_hash::FxHashMap;

mod generated {
    #![allow(missing_docs)]
    include!(concat!(env!("OUT_DIR"), "/fruitdem.v2.rs"));
}
pub use generated::{ContactBeginBatch, ContactEndBatch, ContactPeakBatch};

/// Encoded `FileDescriptorSet` holding `fruitdem/v2/fruitdem.proto` (self-contained: no
/// imports), the MCAP schema of the `/v2/contact/*` channels.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/fruitdem_v2.fds.bin"));

/// Protobuf package name; MCAP schema names are `PACKAGE.MessageName`.
pub const PACKAGE: &str = "fruitdem.v2";

/// Default batch window in simulated time (s, ours): the window the size study measured
/// (`scripts/size_study.py`, section 3: 0.05 s gains little, 1 s little more).
pub const DEFAULT_WINDOW_S: f64 = 0.1;

/// Scale of the octahedral contact-point encoding: 16-bit signed normalised values.
pub const OCT_SCALE: f64 = 32767.0;

/// Largest angle between a unit vector and its octahedral encoding decoded again (rad):
/// `sqrt(4.5) / 32767`, ≈ 6.5e-5 rad, 2.6 µm on a 40 mm apple. Each of u, v is rounded by at
/// most 1/(2·32767), z = 1 − |u| − |v| then moves by at most 1/32767, and the point on the
/// octahedron is at least 1/√3 from the centre.
pub const OCT_MAX_ANGLE_RAD: f64 = 2.121_320_343_559_642_5 / OCT_SCALE;

/// Value of `other_body` for apple `id`: `APPLE_OFFSET + id` (walls are 1..6).
pub const APPLE_OFFSET: u32 = 16;

/// Error while building batches (a simulator event that v2 cannot represent losslessly).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BatchError {
    /// A batcher setting is out of range.
    #[error("v2 batcher: {what}")]
    Setting {
        /// What is wrong.
        what: String,
    },
    /// An event time is not a whole number of steps (`step · dt_s`).
    #[error("v2 batcher: event of contact {contact_id} at t = {time_s} s is not on the step grid of dt = {dt_s} s")]
    OffGrid {
        /// The contact.
        contact_id: u64,
        /// Its time.
        time_s: f64,
        /// The step.
        dt_s: f64,
    },
    /// An event without a valid second body or contact point.
    #[error("v2 batcher: contact {contact_id}: {what}")]
    Event {
        /// The contact.
        contact_id: u64,
        /// What is wrong.
        what: String,
    },
}

/// Error while expanding batches back into v1 events (a malformed or inconsistent log).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExpandError {
    /// The RunInfo cannot be used (e.g. no positive `dt_s`).
    #[error("v2 expand: RunInfo: {what}")]
    RunInfo {
        /// What is wrong.
        what: String,
    },
    /// A column has the wrong number of entries.
    #[error("v2 expand: {message}.{column} has {got} entries, expected {want}")]
    Column {
        /// The batch message.
        message: &'static str,
        /// The column.
        column: &'static str,
        /// Entries found.
        got: usize,
        /// Entries expected.
        want: usize,
    },
    /// A value is out of range.
    #[error("v2 expand: {message}.{column}: {what}")]
    Value {
        /// The batch message.
        message: &'static str,
        /// The column.
        column: &'static str,
        /// What is wrong.
        what: String,
    },
    /// A peak or end refers to a contact whose begin was not seen (or that already ended).
    #[error("v2 expand: {message}: contact {contact_id} has no open begin earlier in the log")]
    UnknownContact {
        /// The batch message.
        message: &'static str,
        /// The contact.
        contact_id: u64,
    },
}

// ------------------------------------------------------------------------------------------
// Octahedral unit vectors
// ------------------------------------------------------------------------------------------

#[inline]
fn sign(x: f64) -> f64 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Octahedral encoding of a unit vector (u, v in −32767..=32767). `None` for a zero or
/// non-finite vector.
pub fn oct_encode(p: [f64; 3]) -> Option<[i32; 2]> {
    let l1 = p[0].abs() + p[1].abs() + p[2].abs();
    if !(l1.is_finite() && l1 > 0.0) {
        return None;
    }
    let (mut x, mut y, z) = (p[0] / l1, p[1] / l1, p[2] / l1);
    if z < 0.0 {
        let (ox, oy) = (x, y);
        x = (1.0 - oy.abs()) * sign(ox);
        y = (1.0 - ox.abs()) * sign(oy);
    }
    let q = |a: f64| (a.clamp(-1.0, 1.0) * OCT_SCALE).round() as i32;
    Some([q(x), q(y)])
}

/// Decode an octahedral pair into a unit vector (the formula in the .proto).
#[inline]
pub fn oct_decode(e: [i32; 2]) -> [f64; 3] {
    let mut x = f64::from(e[0].clamp(-32767, 32767)) / OCT_SCALE;
    let mut y = f64::from(e[1].clamp(-32767, 32767)) / OCT_SCALE;
    let z = 1.0 - x.abs() - y.abs();
    if z < 0.0 {
        let (ox, oy) = (x, y);
        x = (1.0 - oy.abs()) * sign(ox);
        y = (1.0 - ox.abs()) * sign(oy);
    }
    let n = (x * x + y * y + z * z).sqrt();
    [x / n, y / n, z / n]
}

// ------------------------------------------------------------------------------------------
// Bodies
// ------------------------------------------------------------------------------------------

/// `other_body` code of a v1 `Other` (`None` when unset or an unspecified wall).
pub fn other_code(o: &Option<v1::Other>) -> Option<u32> {
    match o.as_ref()?.body? {
        v1::other::Body::AppleId(id) => id.checked_add(APPLE_OFFSET),
        v1::other::Body::Wall(w) if (1..=6).contains(&w) => Some(w as u32),
        v1::other::Body::Wall(_) => None,
    }
}

/// The v1 `Other` of an `other_body` code (`None` for 0 and 7..15).
#[inline]
pub fn other_of_code(code: u32) -> Option<v1::Other> {
    let body = if code >= APPLE_OFFSET {
        v1::other::Body::AppleId(code - APPLE_OFFSET)
    } else if (1..=6).contains(&code) {
        v1::other::Body::Wall(code as i32)
    } else {
        return None;
    };
    Some(v1::Other { body: Some(body) })
}

// ------------------------------------------------------------------------------------------
// Batcher
// ------------------------------------------------------------------------------------------

/// The batches of one closed window (a kind without events in the window is `None`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batches {
    /// MCAP log time of the three batches (s): the end of the window, or the latest time seen
    /// when the run ended inside it.
    pub log_time_s: f64,
    /// Begins of the window.
    pub begin: Option<ContactBeginBatch>,
    /// Peaks of the window.
    pub peak: Option<ContactPeakBatch>,
    /// Ends of the window.
    pub end: Option<ContactEndBatch>,
}

/// Running delta state of one column set.
#[derive(Debug, Clone, Copy, Default)]
struct Deltas {
    prev_step: u64,
    prev_id: u64,
}

impl Deltas {
    /// Place one event in the header columns of batch `m` whose window starts at
    /// `window_first_step`: the first event of a batch fixes `first_contact_id` and restarts the
    /// deltas from the window start; every event appends its step and id deltas.
    fn place(&mut self, m: &mut impl BatchHeader, window_first_step: u64, step: u64, id: u64) {
        let h = m.header();
        if h.event_count == 0 {
            *h.first_contact_id = id;
            self.prev_id = id;
            self.prev_step = window_first_step;
        }
        *h.first_step = window_first_step;
        h.step_delta.push(step as i64 - self.prev_step as i64);
        h.contact_id_delta.push(id as i64 - self.prev_id as i64);
        self.prev_step = step;
        self.prev_id = id;
    }
}

/// The header columns every batch kind shares.
struct Header<'a> {
    first_step: &'a mut u64,
    first_contact_id: &'a mut u64,
    event_count: u32,
    step_delta: &'a mut Vec<i64>,
    contact_id_delta: &'a mut Vec<i64>,
}

/// Access to a batch's [`Header`] columns.
trait BatchHeader {
    fn header(&mut self) -> Header<'_>;
    /// Step and contact id of each of the batch's `event_count` events, checked one at a time
    /// (the column lengths up front).
    fn steps_ids(&self, message: &'static str) -> Result<StepsIds<'_>, ExpandError>;
}

macro_rules! batch_header {
    ($($t:ty),*) => {$(
        impl BatchHeader for $t {
            fn header(&mut self) -> Header<'_> {
                Header {
                    first_step: &mut self.first_step,
                    first_contact_id: &mut self.first_contact_id,
                    event_count: self.event_count,
                    step_delta: &mut self.step_delta,
                    contact_id_delta: &mut self.contact_id_delta,
                }
            }
            fn steps_ids(&self, message: &'static str) -> Result<StepsIds<'_>, ExpandError> {
                StepsIds::new(
                    message,
                    self.first_step,
                    self.first_contact_id,
                    &self.step_delta,
                    &self.contact_id_delta,
                    self.event_count as usize,
                )
            }
        }
    )*};
}
batch_header!(ContactBeginBatch, ContactPeakBatch, ContactEndBatch);

/// Collects v1 contact events into window batches (one per kind and window).
///
/// Call [`Batcher::advance`] with the time of every log message (in log order) before handing
/// a contact event to [`Batcher::begin`], [`Batcher::peak`] or [`Batcher::end`]: the window
/// follows the largest time seen, and a window is closed (returned) once a message at or after
/// its end arrives. [`Batcher::finish`] returns the last, partial window. The output depends
/// only on the sequence of calls, so the same events give the same bytes.
#[derive(Debug, Clone)]
pub struct Batcher {
    dt_s: f64,
    window_steps: u64,
    window: Option<u64>,
    max_time_s: f64,
    begin: ContactBeginBatch,
    peak: ContactPeakBatch,
    end: ContactEndBatch,
    begin_d: Deltas,
    peak_d: Deltas,
    end_d: Deltas,
}

impl Batcher {
    /// A batcher for time step `dt_s` and windows of `window_s` (rounded to whole steps, at
    /// least one).
    pub fn new(dt_s: f64, window_s: f64) -> Result<Self, BatchError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(BatchError::Setting {
                what: format!("dt_s = {dt_s}: the time step must be a positive number of seconds"),
            });
        }
        if !(window_s.is_finite() && window_s > 0.0) {
            return Err(BatchError::Setting {
                what: format!(
                    "window_s = {window_s}: the window must be a positive number of seconds"
                ),
            });
        }
        let window_steps = ((window_s / dt_s).round() as u64).max(1);
        Ok(Self {
            dt_s,
            window_steps,
            window: None,
            max_time_s: 0.0,
            begin: ContactBeginBatch::default(),
            peak: ContactPeakBatch::default(),
            end: ContactEndBatch::default(),
            begin_d: Deltas::default(),
            peak_d: Deltas::default(),
            end_d: Deltas::default(),
        })
    }

    /// Steps per window.
    pub fn window_steps(&self) -> u64 {
        self.window_steps
    }

    fn window_of(&self, time_s: f64) -> u64 {
        let step = (time_s / self.dt_s).round();
        if step > 0.0 {
            step as u64 / self.window_steps
        } else {
            0
        }
    }

    /// A log message at `time_s` arrived: close the current window if `time_s` is past it.
    pub fn advance(&mut self, time_s: f64) -> Option<Batches> {
        if time_s.is_finite() && time_s > self.max_time_s {
            self.max_time_s = time_s;
        }
        let w = self.window_of(self.max_time_s);
        match self.window {
            None => {
                self.window = Some(w);
                None
            }
            Some(cur) if w > cur => {
                let out = self.take();
                self.window = Some(w);
                out
            }
            Some(_) => None,
        }
    }

    /// The end of the run: the batches of the open window, if any.
    pub fn finish(&mut self) -> Option<Batches> {
        self.take()
    }

    /// Close the open window's batches now (if any), e.g. before a message that must follow
    /// every earlier event in the file. Later events of the same window go into new batches
    /// with the same `first_step`.
    pub fn flush(&mut self) -> Option<Batches> {
        self.take()
    }

    fn first_step(&self) -> u64 {
        self.window.unwrap_or(0) * self.window_steps
    }

    fn take(&mut self) -> Option<Batches> {
        let first_step = self.first_step();
        let window_end_s = (first_step + self.window_steps) as f64 * self.dt_s;
        let mut out = Batches {
            log_time_s: window_end_s.min(self.max_time_s),
            ..Batches::default()
        };
        if self.begin.event_count > 0 {
            out.begin = Some(std::mem::take(&mut self.begin));
        }
        if self.peak.event_count > 0 {
            out.peak = Some(std::mem::take(&mut self.peak));
        }
        if self.end.event_count > 0 {
            let mut e = std::mem::take(&mut self.end);
            if e.plastic_work_j.iter().all(|w| *w == 0.0) {
                e.plastic_work_j.clear();
            }
            out.end = Some(e);
        }
        if out.begin.is_none() && out.peak.is_none() && out.end.is_none() {
            None
        } else {
            Some(out)
        }
    }

    fn step(&self, contact_id: u64, time_s: f64) -> Result<u64, BatchError> {
        let s = (time_s / self.dt_s).round();
        let off = BatchError::OffGrid {
            contact_id,
            time_s,
            dt_s: self.dt_s,
        };
        if !(0.0..9.0e15).contains(&s) {
            return Err(off);
        }
        let step = s as u64;
        if step as f64 * self.dt_s != time_s {
            return Err(off);
        }
        Ok(step)
    }

    /// Add a begin to the open window.
    pub fn begin(&mut self, b: &v1::ContactBegin) -> Result<(), BatchError> {
        let step = self.step(b.contact_id, b.time_s)?;
        let other = other_code(&b.other).ok_or_else(|| BatchError::Event {
            contact_id: b.contact_id,
            what: "the begin has no valid second body".to_string(),
        })?;
        let window_first_step = self.first_step();
        self.begin_d
            .place(&mut self.begin, window_first_step, step, b.contact_id);
        let m = &mut self.begin;
        if b.settling {
            m.settling_index.push(m.event_count);
        }
        m.apple_id.push(b.apple_id);
        m.other_body.push(other);
        let v = b.impact_speed_m_per_s as f32;
        m.impact_speed_m_per_s.push(v);
        if m.event_count == 0 || v > m.batch_max_impact_speed_m_per_s {
            m.batch_max_impact_speed_m_per_s = v;
        }
        m.event_count += 1;
        Ok(())
    }

    /// Add a peak to the open window.
    pub fn peak(&mut self, p: &v1::ContactPeak) -> Result<(), BatchError> {
        let step = self.step(p.contact_id, p.time_s)?;
        let bad = |what: &str| BatchError::Event {
            contact_id: p.contact_id,
            what: what.to_string(),
        };
        let vec = |v: &Option<v1::Vec3>| v.as_ref().and_then(|v| oct_encode([v.x, v.y, v.z]));
        let point = vec(&p.point_body_unit).ok_or_else(|| bad("the peak has no contact point"))?;
        let code = other_code(&p.other).ok_or_else(|| bad("the peak has no valid second body"))?;
        let other_point = if code >= APPLE_OFFSET {
            Some(
                vec(&p.other_point_body_unit)
                    .ok_or_else(|| bad("an apple–apple peak without the other apple's point"))?,
            )
        } else {
            None
        };
        let window_first_step = self.first_step();
        self.peak_d
            .place(&mut self.peak, window_first_step, step, p.contact_id);
        let m = &mut self.peak;
        if p.settling {
            m.settling_index.push(m.event_count);
        }
        let f = p.force_n as f32;
        m.force_n.push(f);
        m.overlap_m.push(p.overlap_m as f32);
        m.point_body_oct.extend_from_slice(&point);
        if let Some(o) = other_point {
            m.other_point_body_oct.extend_from_slice(&o);
        }
        if m.event_count == 0 || f > m.batch_max_force_n {
            m.batch_max_force_n = f;
        }
        m.event_count += 1;
        Ok(())
    }

    /// Add an end to the open window.
    pub fn end(&mut self, e: &v1::ContactEnd) -> Result<(), BatchError> {
        let step = self.step(e.contact_id, e.time_s)?;
        let window_first_step = self.first_step();
        self.end_d
            .place(&mut self.end, window_first_step, step, e.contact_id);
        let m = &mut self.end;
        if e.open_at_end {
            m.open_at_end_index.push(m.event_count);
        }
        let f = e.max_force_n as f32;
        m.max_force_n.push(f);
        m.normal_impulse_n_s.push(e.normal_impulse_n_s as f32);
        m.max_overlap_m.push(e.max_overlap_m as f32);
        m.dissipated_energy_j.push(e.dissipated_energy_j as f32);
        m.plastic_work_j.push(e.plastic_work_j as f32);
        if m.event_count == 0 || f > m.batch_max_force_n {
            m.batch_max_force_n = f;
        }
        m.event_count += 1;
        Ok(())
    }
}

// ------------------------------------------------------------------------------------------
// Expander
// ------------------------------------------------------------------------------------------

/// One batch of a v2 log, in file order.
#[derive(Debug, Clone, PartialEq)]
pub enum Batch {
    /// `/v2/contact/begin`.
    Begin(ContactBeginBatch),
    /// `/v2/contact/peak`.
    Peak(ContactPeakBatch),
    /// `/v2/contact/end`.
    End(ContactEndBatch),
}

/// One v1 contact event rebuilt from a batch.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A contact opened.
    Begin(v1::ContactBegin),
    /// A force peak.
    Peak(v1::ContactPeak),
    /// A contact closed.
    End(v1::ContactEnd),
}

#[derive(Debug, Clone)]
struct Open {
    apple: u32,
    other: v1::Other,
    begin_time_s: f64,
    settling: bool,
    r_star_m: f64,
    peaks: u32,
}

/// Rebuilds v1 contact events from v2 batches read in file order. Keeps the contacts that are
/// open (begun, not yet ended), so its memory is bounded by the number of open contacts.
#[derive(Debug, Clone)]
pub struct Expander {
    dt_s: f64,
    /// id → (radius, mass).
    apples: FxHashMap<u32, (f64, f64)>,
    /// The open contacts by id. Both maps are only looked up, never iterated, so their hash
    /// order cannot reach the events; Fx hashing because on the bulk bin's v2 log the B-trees'
    /// own functions took a sixth of the decoding thread's samples, besides their searches
    /// inlined into [`Expander::peaks`] and [`Expander::begins`] (Session 32, BENCHMARKS.md (d)).
    open: FxHashMap<u64, Open>,
    /// Per-event flags of the batch at hand (a buffer reused from batch to batch).
    flags: Vec<bool>,
}

#[inline]
fn check_len(
    message: &'static str,
    column: &'static str,
    got: usize,
    want: usize,
) -> Result<(), ExpandError> {
    if got == want {
        Ok(())
    } else {
        Err(ExpandError::Column {
            message,
            column,
            got,
            want,
        })
    }
}

/// The steps and contact ids of a batch's events, decoded from its delta columns one event at
/// a time (no buffer per batch).
struct StepsIds<'a> {
    message: &'static str,
    step: u64,
    id: u64,
    deltas: std::iter::Zip<std::slice::Iter<'a, i64>, std::slice::Iter<'a, i64>>,
}

impl<'a> StepsIds<'a> {
    /// Checks that both delta columns have `n` entries.
    fn new(
        message: &'static str,
        first_step: u64,
        first_id: u64,
        step_delta: &'a [i64],
        id_delta: &'a [i64],
        n: usize,
    ) -> Result<Self, ExpandError> {
        check_len(message, "step_delta", step_delta.len(), n)?;
        check_len(message, "contact_id_delta", id_delta.len(), n)?;
        Ok(Self {
            message,
            step: first_step,
            id: first_id,
            deltas: step_delta.iter().zip(id_delta),
        })
    }
}

impl Iterator for StepsIds<'_> {
    type Item = Result<(u64, u64), ExpandError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        let (&ds, &di) = self.deltas.next()?;
        let (Some(step), Some(id)) = (
            self.step.checked_add_signed(ds),
            self.id.checked_add_signed(di),
        ) else {
            return Some(Err(self.out_of_range(ds, di)));
        };
        self.step = step;
        self.id = id;
        Some(Ok((step, id)))
    }
}

impl StepsIds<'_> {
    /// The error of a step or id that leaves the u64 range (the step's first).
    #[cold]
    fn out_of_range(&self, ds: i64, di: i64) -> ExpandError {
        let step = i128::from(self.step) + i128::from(ds);
        if u64::try_from(step).is_err() {
            return ExpandError::Value {
                message: self.message,
                column: "step_delta",
                what: format!("step {step} out of range"),
            };
        }
        ExpandError::Value {
            message: self.message,
            column: "contact_id_delta",
            what: format!(
                "contact id {} out of range",
                i128::from(self.id) + i128::from(di)
            ),
        }
    }
}

/// Per-event flags from an index list (ascending indices below `n`), into `f` (reused).
#[inline]
fn flags_into(
    f: &mut Vec<bool>,
    message: &'static str,
    column: &'static str,
    index: &[u32],
    n: usize,
) -> Result<(), ExpandError> {
    f.clear();
    f.resize(n, false);
    for &i in index {
        match f.get_mut(i as usize) {
            Some(x) => *x = true,
            None => {
                return Err(ExpandError::Value {
                    message,
                    column,
                    what: format!("index {i} is not below event_count {n}"),
                })
            }
        }
    }
    Ok(())
}

/// Why [`Expander::for_each_begin`], [`Expander::for_each_peak`] or
/// [`Expander::for_each_end`] stopped.
#[derive(Debug, PartialEq)]
pub enum VisitError<E> {
    /// The batch is malformed or inconsistent with the log before it.
    Expand(ExpandError),
    /// The visitor returned this error.
    Visitor(E),
}

impl<E> From<ExpandError> for VisitError<E> {
    fn from(e: ExpandError) -> Self {
        VisitError::Expand(e)
    }
}

impl VisitError<std::convert::Infallible> {
    /// The expansion error (a visitor that cannot fail).
    fn expand(self) -> ExpandError {
        match self {
            VisitError::Expand(e) => e,
            VisitError::Visitor(never) => match never {},
        }
    }
}

#[inline]
fn vec3(p: [f64; 3]) -> v1::Vec3 {
    v1::Vec3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

impl Expander {
    /// An expander for the run described by `info` (its `dt_s` and apple table).
    pub fn new(info: &v1::RunInfo) -> Result<Self, ExpandError> {
        if !(info.dt_s.is_finite() && info.dt_s > 0.0) {
            return Err(ExpandError::RunInfo {
                what: format!("dt_s = {} is not a positive time step", info.dt_s),
            });
        }
        let apples = info
            .apples
            .iter()
            .map(|a| (a.id, (a.radius_m, a.mass_kg)))
            .collect();
        Ok(Self {
            dt_s: info.dt_s,
            apples,
            open: FxHashMap::default(),
            flags: Vec::new(),
        })
    }

    /// Contacts begun and not yet ended.
    pub fn open_contacts(&self) -> usize {
        self.open.len()
    }

    #[inline]
    fn apple(
        &self,
        message: &'static str,
        column: &'static str,
        id: u32,
    ) -> Result<(f64, f64), ExpandError> {
        self.apples
            .get(&id)
            .copied()
            .ok_or_else(|| ExpandError::Value {
                message,
                column,
                what: format!("apple {id} is not in RunInfo.apples"),
            })
    }

    /// Open the contacts of a begin batch, handing each rebuilt begin to `f` in batch order.
    /// Stops at the first malformed event or error of `f`.
    pub fn for_each_begin<E>(
        &mut self,
        b: &ContactBeginBatch,
        mut f: impl FnMut(v1::ContactBegin) -> Result<(), E>,
    ) -> Result<(), VisitError<E>> {
        const M: &str = "ContactBeginBatch";
        let n = b.event_count as usize;
        let si = b.steps_ids(M)?;
        check_len(M, "apple_id", b.apple_id.len(), n)?;
        check_len(M, "other_body", b.other_body.len(), n)?;
        check_len(M, "impact_speed_m_per_s", b.impact_speed_m_per_s.len(), n)?;
        flags_into(&mut self.flags, M, "settling_index", &b.settling_index, n)?;
        for (i, step_id) in si.enumerate() {
            let (step, id) = step_id?;
            let apple = b.apple_id[i];
            let code = b.other_body[i];
            let other = other_of_code(code).ok_or_else(|| ExpandError::Value {
                message: M,
                column: "other_body",
                what: format!("{code} is neither a wall (1..6) nor an apple (16 + id)"),
            })?;
            let (r1, m1) = self.apple(M, "apple_id", apple)?;
            let (r_star, m_star) = if code >= APPLE_OFFSET {
                let (r2, m2) = self.apple(M, "other_body", code - APPLE_OFFSET)?;
                (r1 * r2 / (r1 + r2), m1 * m2 / (m1 + m2))
            } else {
                (r1, m1)
            };
            let time_s = step as f64 * self.dt_s;
            let settling = self.flags[i];
            self.open.insert(
                id,
                Open {
                    apple,
                    other,
                    begin_time_s: time_s,
                    settling,
                    r_star_m: r_star,
                    peaks: 0,
                },
            );
            f(v1::ContactBegin {
                contact_id: id,
                time_s,
                apple_id: apple,
                other: Some(other),
                impact_speed_m_per_s: f64::from(b.impact_speed_m_per_s[i]),
                impact_speed_clamped_m_per_s: 0.0,
                k_n_per_m1_5: 0.0,
                c_kg_per_m0_5_s: 0.0,
                settling,
                effective_radius_m: r_star,
                effective_mass_kg: m_star,
            })
            .map_err(VisitError::Visitor)?;
        }
        Ok(())
    }

    /// The peaks of a batch, each handed to `f` in batch order (their contacts must have begun
    /// earlier in the log). Stops at the first malformed event or error of `f`.
    pub fn for_each_peak<E>(
        &mut self,
        b: &ContactPeakBatch,
        mut f: impl FnMut(v1::ContactPeak) -> Result<(), E>,
    ) -> Result<(), VisitError<E>> {
        const M: &str = "ContactPeakBatch";
        let n = b.event_count as usize;
        let si = b.steps_ids(M)?;
        check_len(M, "force_n", b.force_n.len(), n)?;
        check_len(M, "overlap_m", b.overlap_m.len(), n)?;
        check_len(M, "point_body_oct", b.point_body_oct.len(), 2 * n)?;
        flags_into(&mut self.flags, M, "settling_index", &b.settling_index, n)?;
        let mut others = b.other_point_body_oct.chunks_exact(2);
        let mut used_others = 0usize;
        for (i, step_id) in si.enumerate() {
            let (step, id) = step_id?;
            let c = self.open.get_mut(&id).ok_or(ExpandError::UnknownContact {
                message: M,
                contact_id: id,
            })?;
            let point = oct_decode([b.point_body_oct[2 * i], b.point_body_oct[2 * i + 1]]);
            let other_point = match c.other.body {
                Some(v1::other::Body::AppleId(_)) => {
                    used_others += 1;
                    let o = others.next().ok_or_else(|| ExpandError::Column {
                        message: M,
                        column: "other_point_body_oct",
                        got: b.other_point_body_oct.len(),
                        want: 2 * used_others,
                    })?;
                    Some(vec3(oct_decode([o[0], o[1]])))
                }
                _ => None,
            };
            let index = c.peaks;
            c.peaks += 1;
            f(v1::ContactPeak {
                contact_id: id,
                time_s: step as f64 * self.dt_s,
                apple_id: c.apple,
                other: Some(c.other),
                force_n: f64::from(b.force_n[i]),
                overlap_m: f64::from(b.overlap_m[i]),
                point_body_unit: Some(vec3(point)),
                other_point_body_unit: other_point,
                settling: self.flags[i],
                peak_index: index,
                effective_radius_m: c.r_star_m,
            })
            .map_err(VisitError::Visitor)?;
        }
        check_len(
            M,
            "other_point_body_oct",
            b.other_point_body_oct.len(),
            2 * used_others,
        )?;
        Ok(())
    }

    /// Close the contacts of an end batch (they must have begun earlier in the log), handing
    /// each rebuilt end to `f` in batch order. Stops at the first malformed event or error of
    /// `f`.
    pub fn for_each_end<E>(
        &mut self,
        b: &ContactEndBatch,
        mut f: impl FnMut(v1::ContactEnd) -> Result<(), E>,
    ) -> Result<(), VisitError<E>> {
        const M: &str = "ContactEndBatch";
        let n = b.event_count as usize;
        let si = b.steps_ids(M)?;
        for (column, len) in [
            ("max_force_n", b.max_force_n.len()),
            ("normal_impulse_n_s", b.normal_impulse_n_s.len()),
            ("max_overlap_m", b.max_overlap_m.len()),
            ("dissipated_energy_j", b.dissipated_energy_j.len()),
        ] {
            check_len(M, column, len, n)?;
        }
        if !b.plastic_work_j.is_empty() {
            check_len(M, "plastic_work_j", b.plastic_work_j.len(), n)?;
        }
        flags_into(
            &mut self.flags,
            M,
            "open_at_end_index",
            &b.open_at_end_index,
            n,
        )?;
        for (i, step_id) in si.enumerate() {
            let (step, id) = step_id?;
            let c = self.open.remove(&id).ok_or(ExpandError::UnknownContact {
                message: M,
                contact_id: id,
            })?;
            let time_s = step as f64 * self.dt_s;
            f(v1::ContactEnd {
                contact_id: id,
                time_s,
                apple_id: c.apple,
                other: Some(c.other),
                duration_s: time_s - c.begin_time_s,
                max_force_n: f64::from(b.max_force_n[i]),
                normal_impulse_n_s: f64::from(b.normal_impulse_n_s[i]),
                max_overlap_m: f64::from(b.max_overlap_m[i]),
                dissipated_energy_j: f64::from(b.dissipated_energy_j[i]),
                plastic_work_j: b.plastic_work_j.get(i).map_or(0.0, |w| f64::from(*w)),
                settling: c.settling,
                open_at_end: self.flags[i],
                peak_count: c.peaks,
            })
            .map_err(VisitError::Visitor)?;
        }
        Ok(())
    }

    /// The begins of a batch (their contacts are opened).
    pub fn begins(&mut self, b: &ContactBeginBatch) -> Result<Vec<v1::ContactBegin>, ExpandError> {
        let mut out = Vec::with_capacity(b.event_count as usize);
        self.for_each_begin(b, |e| {
            out.push(e);
            Ok(())
        })
        .map_err(VisitError::expand)?;
        Ok(out)
    }

    /// The peaks of a batch (their contacts must have begun earlier in the log).
    pub fn peaks(&mut self, b: &ContactPeakBatch) -> Result<Vec<v1::ContactPeak>, ExpandError> {
        let mut out = Vec::with_capacity(b.event_count as usize);
        self.for_each_peak(b, |e| {
            out.push(e);
            Ok(())
        })
        .map_err(VisitError::expand)?;
        Ok(out)
    }

    /// The ends of a batch (their contacts must have begun earlier in the log; they are closed).
    pub fn ends(&mut self, b: &ContactEndBatch) -> Result<Vec<v1::ContactEnd>, ExpandError> {
        let mut out = Vec::with_capacity(b.event_count as usize);
        self.for_each_end(b, |e| {
            out.push(e);
            Ok(())
        })
        .map_err(VisitError::expand)?;
        Ok(out)
    }

    /// The events of one batch.
    pub fn batch(&mut self, b: &Batch) -> Result<Vec<Event>, ExpandError> {
        Ok(match b {
            Batch::Begin(m) => self.begins(m)?.into_iter().map(Event::Begin).collect(),
            Batch::Peak(m) => self.peaks(m)?.into_iter().map(Event::Peak).collect(),
            Batch::End(m) => self.ends(m)?.into_iter().map(Event::End).collect(),
        })
    }
}

/// Expand the batches of a whole log (in file order) into v1 events, in batch order.
pub fn expand<'a>(
    info: &v1::RunInfo,
    batches: impl IntoIterator<Item = &'a Batch>,
) -> Result<Vec<Event>, ExpandError> {
    let mut x = Expander::new(info)?;
    let mut out = Vec::new();
    for b in batches {
        out.extend(x.batch(b)?);
    }
    Ok(out)
}
