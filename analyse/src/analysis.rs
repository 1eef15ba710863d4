//! One pass over a log, all models at once: impacts → bruises → sites → per-apple results.
//!
//! Rules (documented choices, ours where the paper is silent):
//! - Peak-based models (`paper`, `hertz-stress`, regressions of force): every ContactPeak is an
//!   impact. Contact-based models (`energy`, regressions of energy): every ContactEnd is one
//!   impact, located, timed and classed (settling or not) by the contact's largest peak;
//!   contacts without any peak, and contacts still open when a log was cut short, are not
//!   counted.
//! - For apple–apple contacts both apples get the impact, each at its own body-frame point and
//!   with the same force (energy models give each apple a configurable share of the energy).
//! - Settling impacts (flag `settling`) are excluded unless `include_settling`.
//! - The window `[from_s, to_s)` is on shaking time: simulated time minus the shaking start
//!   (RunInfo.shaking_start_s, or the ShakingStarted message); when the start is not known yet,
//!   on simulated time since t = 0.
//! - Per apple: the maximum bruise depth over its impacts (when, against what), the count of
//!   impacts above the model's threshold, its sites. The run average is over **all** apples in
//!   RunInfo, undamaged ones counting 0 (the paper's average of per-apple maxima); the histogram
//!   counts apples per 1 mm class [0,1), [1,2), … of their maximum depth.
use crate::error::AnalyseError;
use crate::model::{Basis, Bruise, ImpactInput, Model};
use crate::reader::{read_log, LogEvent, ReadOptions, ReadOutcome};
use crate::sites::{unit, Site, SiteRule, SiteSet};
use fruitdem_schemas::v1;
use rustc_hash::FxHashMap;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Read;
use std::sync::Arc;

/// What to compute.
#[derive(Debug, Clone)]
pub struct Options {
    /// Bruise models, all computed in one pass.
    pub models: Vec<Model>,
    /// Start of the window on shaking time (s), inclusive.
    pub from_s: Option<f64>,
    /// End of the window on shaking time (s), exclusive.
    pub to_s: Option<f64>,
    /// Count settling-phase impacts too.
    pub include_settling: bool,
    /// Fixed site radius (m) instead of the bruise-radius rule.
    pub site_radius_m: Option<f64>,
    /// How repeated impacts at one site combine.
    pub site_rule: SiteRule,
    /// Threads that apply the models (1 to [`MAX_MODEL_THREADS`]); `None`: chosen by
    /// [`auto_model_threads`] once the log's apples are known. Each thread keeps the
    /// accumulators of every n-th apple and sees that apple's impacts in log order, so the
    /// results are the same for any number.
    pub model_threads: Option<usize>,
    /// Reader settings.
    pub read: ReadOptions,
}

/// Most model threads accepted (ours: far beyond any gain, and a bound on memory).
pub const MAX_MODEL_THREADS: usize = 64;

/// Apples × models from which [`auto_model_threads`] takes two threads (ours; a speed choice
/// only, between the measured cases on the 2-core development machine: signal3's 83 apples
/// with three models, 249, were 8 % slower with two threads, the decoding being the slower
/// side; the bulk bin's 2,000 apples with three models, 6,000, a quarter faster, and with one
/// model, 2,000, the same; BENCHMARKS.md Session 33).
pub const TWO_MODEL_THREADS_FROM: usize = 1000;

/// The most threads [`auto_model_threads`] takes.
const AUTO_MAX_MODEL_THREADS: usize = 2;

/// The number of model threads for a log of `apples` apples and `models` models when none is
/// given: 2 on a machine with two cores or more when apples × models is at least
/// [`TWO_MODEL_THREADS_FROM`], else 1. The models share the cores with the reading and the
/// decoding threads; a second model thread pays only where the models outweigh the decoding.
pub fn auto_model_threads(apples: usize, models: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores >= AUTO_MAX_MODEL_THREADS && apples.saturating_mul(models) >= TWO_MODEL_THREADS_FROM {
        AUTO_MAX_MODEL_THREADS
    } else {
        1
    }
}

impl Default for Options {
    fn default() -> Self {
        Self {
            models: vec![crate::model::builtin::paper()],
            from_s: None,
            to_s: None,
            include_settling: false,
            site_radius_m: None,
            site_rule: SiteRule::Max,
            model_threads: None,
            read: ReadOptions::default(),
        }
    }
}

impl Options {
    /// Check the options (window order, positive radius, at least one model).
    pub fn validate(&self) -> Result<(), AnalyseError> {
        if self.models.is_empty() {
            return Err(AnalyseError::Options {
                option: "--model",
                problem: "no model given; use --model paper".into(),
            });
        }
        if let Some(n) = self
            .model_threads
            .filter(|n| !(1..=MAX_MODEL_THREADS).contains(n))
        {
            return Err(AnalyseError::Options {
                option: "--model-threads",
                problem: format!(
                    "{n} threads; give 1 to {MAX_MODEL_THREADS} (the results are the same for any)"
                ),
            });
        }
        for (opt, v) in [("--from-s", self.from_s), ("--to-s", self.to_s)] {
            if let Some(x) = v {
                if !x.is_finite() {
                    return Err(AnalyseError::Options {
                        option: opt,
                        problem: format!("{x} is not a finite time in seconds"),
                    });
                }
            }
        }
        if let (Some(a), Some(b)) = (self.from_s, self.to_s) {
            if a >= b {
                return Err(AnalyseError::Options {
                    option: "--to-s",
                    problem: format!(
                        "the window [{a}, {b}) is empty; give --to-s larger than --from-s"
                    ),
                });
            }
        }
        if let Some(r) = self.site_radius_m {
            if !(r.is_finite() && r > 0.0) {
                return Err(AnalyseError::Options {
                    option: "--site-radius-m",
                    problem: format!("{r} must be a positive distance in metres, e.g. 0.01"),
                });
            }
        }
        Ok(())
    }
}

/// Facts about the log itself.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LogInfo {
    /// RunInfo.scenario_name.
    pub scenario_name: String,
    /// RunInfo.program_name and program_version.
    pub program: String,
    /// RunInfo.seed.
    pub seed: u64,
    /// RunInfo.schema_version.
    pub schema_version: u32,
    /// RunInfo.dt_s.
    pub dt_s: f64,
    /// RunInfo.physics_summary.
    pub physics_summary: String,
    /// Number of apples in RunInfo.
    pub apples: usize,
    /// Simulated time at which shaking started, when known (s).
    pub shaking_start_s: Option<f64>,
    /// The log has its RunSummary and was read to the end.
    pub complete: bool,
    /// Largest simulated time of any message read (s).
    pub data_up_to_s: f64,
    /// Why the log is incomplete.
    pub incomplete_reason: Option<String>,
    /// RunSummary.interrupted (Ctrl-C / SIGTERM): the file is valid but the run is shorter.
    pub interrupted: bool,
    /// RunSummary.error, when the run stopped on an error.
    pub run_error: Option<String>,
    /// RunSummary.end_time_s.
    pub end_time_s: Option<f64>,
    /// ContactPeak messages read.
    pub peaks_read: u64,
    /// ContactEnd messages read (0 when no contact-based model needed them).
    pub contact_ends_read: u64,
    /// Bytes read from the input.
    pub bytes_read: u64,
    /// Bytes of records decoded by the MCAP reader (≈ decompressed size).
    pub record_bytes: u64,
}

/// One bruise site in the results.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SiteResult {
    /// Site number within the apple (0, 1, … in order of first impact).
    pub site: usize,
    /// The site's data.
    #[serde(flatten)]
    pub data: Site,
}

/// Results of one apple under one model.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AppleResult {
    /// Apple id.
    pub apple_id: u32,
    /// Radius (m).
    pub radius_m: f64,
    /// Maximum bruise depth over its impacts (mm); 0 for an undamaged apple; `None` when the
    /// model has no depth.
    pub max_depth_mm: Option<f64>,
    /// Simulated time of the worst impact (s).
    pub worst_time_s: Option<f64>,
    /// Shaking time of the worst impact (s).
    pub worst_shaking_time_s: Option<f64>,
    /// The other body of the worst impact: `apple N` or a wall (`floor`, `wall x_min`, …).
    pub worst_against: Option<String>,
    /// Peak force of the worst impact (N).
    pub worst_force_n: Option<f64>,
    /// Impacts above the model's threshold.
    pub impacts_above_threshold: u32,
    /// Largest single-site volume (mm³).
    pub max_site_volume_mm3: Option<f64>,
    /// Sum of its sites' volumes (mm³).
    pub total_volume_mm3: Option<f64>,
    /// Sum of its sites' surfaces (mm²).
    pub total_surface_mm2: Option<f64>,
    /// Its bruise sites.
    pub sites: Vec<SiteResult>,
}

/// One histogram class of per-apple maximum depth.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HistogramClass {
    /// Lower bound, inclusive (mm).
    pub from_mm: f64,
    /// Upper bound, exclusive (mm).
    pub to_mm: f64,
    /// Apples whose maximum depth falls in the class.
    pub apples: usize,
}

/// The run summary under one model.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DamageSummary {
    /// Apples in RunInfo (all count in the average).
    pub apples: usize,
    /// Apples with at least one impact above threshold.
    pub damaged_apples: usize,
    /// Average over all apples of their maximum bruise depth (mm).
    pub mean_max_depth_mm: Option<f64>,
    /// Average over all apples of their total bruise volume (mm³).
    pub mean_total_volume_mm3: Option<f64>,
    /// Impacts above threshold, all apples.
    pub impacts_above_threshold: u64,
    /// Bruise sites, all apples.
    pub sites: usize,
    /// Apples per 1 mm class of maximum depth (empty when the model has no depth).
    pub histogram: Vec<HistogramClass>,
}

/// Results under one model.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ModelResult {
    /// Model name.
    pub model: String,
    /// Model kind.
    pub kind: String,
    /// Whether the model defines a bruise depth.
    pub defines_depth: bool,
    /// Per-apple results, in RunInfo order.
    pub apples: Vec<AppleResult>,
    /// Run summary.
    pub summary: DamageSummary,
}

/// The analysis of one log.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LogAnalysis {
    /// The input as named on the command line.
    pub input: String,
    /// Facts about the log.
    pub log: LogInfo,
    /// One result per model, in the order given.
    pub models: Vec<ModelResult>,
}

#[derive(Debug, Clone, Copy)]
enum OtherBody {
    Apple(u32),
    Wall(i32),
}

fn wall_name(w: i32) -> &'static str {
    match v1::Wall::try_from(w) {
        Ok(v1::Wall::Floor) => "floor",
        Ok(v1::Wall::XMin) => "wall x_min",
        Ok(v1::Wall::XMax) => "wall x_max",
        Ok(v1::Wall::YMin) => "wall y_min",
        Ok(v1::Wall::YMax) => "wall y_max",
        Ok(v1::Wall::Lid) => "lid",
        _ => "unknown wall",
    }
}

impl OtherBody {
    fn describe(&self) -> String {
        match self {
            OtherBody::Apple(id) => format!("apple {id}"),
            OtherBody::Wall(w) => wall_name(*w).to_string(),
        }
    }
}

#[derive(Debug, Clone, Default)]
struct AppleAcc {
    worst: Option<(f64, f64, OtherBody, f64)>, // rank, time, other, force
    worst_depth_mm: Option<f64>,
    impacts: u32,
    sites: SiteSet,
}

#[derive(Debug, Clone, Copy)]
struct PeakSide {
    apple: usize,
    other: OtherBody,
    point: [f64; 3],
}

/// The largest peak of an open contact (for contact-based models).
#[derive(Debug, Clone, Copy)]
struct OpenContact {
    force_n: f64,
    overlap_m: f64,
    effective_radius_m: f64,
    time_s: f64,
    settling: bool,
    sides: [Option<PeakSide>; 2],
}

/// Fewest impacts handed to the models at a time ([`model_batch_impacts`]). The models run
/// on threads of their own ([`Options::model_threads`], each keeping every n-th apple), one
/// batch behind the decoding (a pipeline: reading and decompressing, decoding, the models);
/// each model sees every impact of an apple in the log's order, so the results are those of a
/// single pass.
pub const MODEL_BATCH_IMPACTS: usize = 4096;

/// Impacts per apple in a batch of the models ([`model_batch_impacts`]; ours, a speed choice
/// only).
pub const MODEL_BATCH_IMPACTS_PER_APPLE: usize = 32;

/// Most impacts in a batch of the models ([`model_batch_impacts`]; ours: it bounds the memory
/// of the batches in flight, about 11.5 MB each at 176 bytes an impact).
pub const MAX_MODEL_BATCH_IMPACTS: usize = 65536;

/// Impacts handed to the models at a time for a log of `apples` apples (ours; a speed choice
/// only): [`MODEL_BATCH_IMPACTS_PER_APPLE`] per apple, within [`MODEL_BATCH_IMPACTS`] and
/// [`MAX_MODEL_BATCH_IMPACTS`]. A model thread applies a batch apple after apple, so an
/// apple's sites are read once per batch instead of once per impact: on the bulk bin's
/// 10-minute log (2,000 apples, 228 sites each at the end) batches of 65,536 taken apple after
/// apple made `paper` 21–30 % faster than batches of 4,096 taken in log order, three models
/// 29 % (Session 34, BENCHMARKS.md (d)).
/// Small boxes keep 4,096 (signal3's 83 apples get 49 impacts each per batch already).
pub fn model_batch_impacts(apples: usize) -> usize {
    apples
        .saturating_mul(MODEL_BATCH_IMPACTS_PER_APPLE)
        .clamp(MODEL_BATCH_IMPACTS, MAX_MODEL_BATCH_IMPACTS)
}

/// Batches in flight between the decoding and each model thread (ours; a speed choice only:
/// eight instead of two, together with [`crate::reader::CHUNKS_IN_FLIGHT`], made a pass 18–20 %
/// faster in alternated runs on the 2-core development machine while its host was contended,
/// and three models about 5 % faster on the idle host; Session 17, BENCHMARKS.md (d)).
const MODEL_BATCHES_IN_FLIGHT: usize = 8;

/// What the decoding sends to each model thread.
enum Job {
    /// The apple radii from RunInfo, in RunInfo order, and the number of model threads at
    /// work: (re)start the accumulators.
    Start(Arc<Vec<f64>>, usize),
    /// Impacts in log order, shared by all model threads.
    Batch(Arc<Vec<Work>>),
}

/// The model thread (of `shards` at work) that keeps apple `apple`: the one rule both the
/// threads and the merge of their results follow.
fn shard_of(apple: usize, shards: usize) -> usize {
    apple % shards
}

/// Model thread `shard`: applies every batch to every model for the apples i with
/// [`shard_of`]`(i, shards) == shard` (`shards` from [`Job::Start`]), returns the accumulators per model and
/// apple (the other apples' stay empty); the last thread done with a batch sends its emptied
/// buffer back through `spare` for reuse.
fn model_worker(
    opts: &Options,
    shard: usize,
    jobs: std::sync::mpsc::Receiver<Job>,
    spare: std::sync::mpsc::SyncSender<Vec<Work>>,
) -> Vec<Vec<AppleAcc>> {
    let mut accs: Vec<Vec<AppleAcc>> = Vec::new();
    let mut radii = Arc::new(Vec::new());
    // Per apple: whether this thread keeps it (a table, not a division per impact).
    let mut mine: Vec<bool> = Vec::new();
    let mut grouped = Grouped::default();
    for job in jobs {
        match job {
            Job::Start(r, shards) => {
                accs = vec![vec![AppleAcc::default(); r.len()]; opts.models.len()];
                mine = (0..r.len()).map(|i| shard_of(i, shards) == shard).collect();
                radii = r;
            }
            Job::Batch(work) => {
                for (model, accs) in opts.models.iter().zip(accs.iter_mut()) {
                    apply_model(model, accs, &radii, opts, &work, &mine, &mut grouped);
                }
                // Only the last thread to let go of the batch gets it.
                if let Some(mut work) = Arc::into_inner(work) {
                    work.clear();
                    // The decoding may have enough buffers already.
                    let _ = spare.try_send(work);
                }
            }
        }
    }
    accs
}

/// The accumulators of all apples, each taken from the model thread that kept it (`shards`:
/// the results of the threads at work, in their order).
fn merge_shards(mut shards: Vec<Vec<Vec<AppleAcc>>>) -> Vec<Vec<AppleAcc>> {
    let n = shards.len();
    let Some(first) = shards.first() else {
        return Vec::new();
    };
    let (models, apples) = (first.len(), first.first().map_or(0, Vec::len));
    (0..models)
        .map(|m| {
            (0..apples)
                .map(|i| {
                    // Every thread at work holds every apple (the others' empty).
                    shards
                        .get_mut(shard_of(i, n))
                        .and_then(|shard| shard.get_mut(m))
                        .and_then(|accs| accs.get_mut(i))
                        .map(std::mem::take)
                        .unwrap_or_default()
                })
                .collect()
        })
        .collect()
}

/// One impact waiting for the models of its basis.
#[derive(Debug, Clone, Copy)]
struct Work {
    basis: Basis,
    imp: ImpactInput,
    time_s: f64,
    force_n: f64,
    sides: [Option<PeakSide>; 2],
}
const _: () = assert!(
    std::mem::size_of::<Work>() == 176,
    "the size MAX_MODEL_BATCH_IMPACTS's memory bound is written for"
);

/// One apple's side of an impact, its bruise evaluated, waiting in [`Grouped`].
#[derive(Debug, Clone, Copy)]
struct SideBruise {
    time_s: f64,
    force_n: f64,
    other: OtherBody,
    point: [f64; 3],
    bruise: Bruise,
}

/// A model thread's buffers for one batch, its sides grouped by apple (reused).
#[derive(Debug, Default)]
struct Grouped {
    /// Per apple, where its sides start in `sides` (then, while filling, where the next goes).
    start: Vec<u32>,
    /// The sides, apple after apple, each apple's in log order.
    sides: Vec<SideBruise>,
}

/// Feed `work` to one model for the apples i with `mine[i]`: each apple's impacts in log
/// order, apple after apple (ours, a speed choice only: an apple's sites are then read once per
/// batch instead of once per impact; the apples' results do not depend on one another).
fn apply_model(
    model: &Model,
    accs: &mut [AppleAcc],
    radii: &[f64],
    opts: &Options,
    work: &[Work],
    mine: &[bool],
    g: &mut Grouped,
) {
    let basis = model.basis();
    // This thread's sides with a bruise (most are below the threshold), in log order. The
    // model is evaluated in both passes below: cheaper than keeping the sides without one.
    let ours = || {
        work.iter()
            .filter(move |w| w.basis == basis)
            .flat_map(|w| w.sides.iter().flatten().map(move |side| (w, side)))
            .filter(|(_, side)| mine[side.apple])
            .filter_map(|(w, side)| {
                let mut input = w.imp;
                input.apple_radius_m = radii[side.apple];
                model.evaluate(&input).map(|bruise| (w, side, bruise))
            })
    };
    // Count the sides per apple, then place each at its apple's next slot.
    g.start.clear();
    g.start.resize(accs.len() + 1, 0);
    for (_, side, _) in ours() {
        g.start[side.apple + 1] += 1;
    }
    for i in 1..g.start.len() {
        g.start[i] += g.start[i - 1];
    }
    let total = g.start[accs.len()] as usize;
    let empty = SideBruise {
        time_s: 0.0,
        force_n: 0.0,
        other: OtherBody::Wall(0),
        point: [0.0; 3],
        bruise: Bruise::default(),
    };
    g.sides.clear();
    g.sides.resize(total, empty);
    for (w, side, bruise) in ours() {
        let at = &mut g.start[side.apple];
        g.sides[*at as usize] = SideBruise {
            time_s: w.time_s,
            force_n: w.force_n,
            other: side.other,
            point: side.point,
            bruise,
        };
        *at += 1;
    }
    // `start[i]` is now where apple i's sides end (and apple i + 1's begin).
    let mut from = 0;
    for (i, acc) in accs.iter_mut().enumerate() {
        let to = g.start[i] as usize;
        for s in &g.sides[from..to] {
            let bruise = s.bruise;
            acc.impacts += 1;
            let rank = bruise.depth_mm.or(bruise.volume_mm3).unwrap_or(0.0);
            if acc.worst.is_none_or(|(r, ..)| rank > r) {
                acc.worst = Some((rank, s.time_s, s.other, s.force_n));
                acc.worst_depth_mm = bruise.depth_mm;
            }
            acc.sites.add_impact(
                radii[i],
                s.point,
                &bruise,
                s.time_s,
                opts.site_radius_m,
                opts.site_rule,
            );
        }
        from = to;
    }
}

struct Engine<'a> {
    name: &'a str,
    opts: &'a Options,
    info: Option<v1::RunInfo>,
    index: BTreeMap<u32, usize>,
    /// Dense id → index table when ids are small (the usual 0..n), for speed.
    dense: Vec<u32>,
    shaking_start_s: Option<f64>,
    summary: Option<v1::RunSummary>,
    /// Open contacts by id. Only looked up, never iterated, so the hash order cannot reach the
    /// results; Fx hashing because the B-tree took a sixth of the decoding thread's
    /// instructions when a model is contact-based (Session 16).
    open: FxHashMap<u64, OpenContact>,
    peaks: u64,
    ends: u64,
    need_contacts: bool,
    /// Impacts not yet given to the models (at most `batch_impacts`).
    pending: Vec<Work>,
    /// Impacts per batch ([`model_batch_impacts`] of the log's apples, from RunInfo).
    batch_impacts: usize,
    /// To each model thread (emptied once the decoding is over: that ends the threads).
    jobs: Vec<std::sync::mpsc::SyncSender<Job>>,
    /// Model threads at work (the first ones of `jobs`), chosen at RunInfo.
    shards: usize,
    /// Emptied batch buffers from the model threads.
    spare: std::sync::mpsc::Receiver<Vec<Work>>,
}

#[inline]
fn finite(name: &str, t: f64, field: &str, v: f64) -> Result<f64, AnalyseError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(bad_event(name, t, format!("field {field} is {v}")))
    }
}

/// The error of an event that makes no sense (out of the per-event path: built only on bad
/// input).
#[cold]
#[inline(never)]
fn bad_event(name: &str, time_s: f64, detail: String) -> AnalyseError {
    AnalyseError::BadEvent {
        path: name.into(),
        time_s,
        detail,
    }
}

impl Engine<'_> {
    #[inline]
    fn apple_index(&self, id: u32, t: f64) -> Result<usize, AnalyseError> {
        if let Some(&i) = self.dense.get(id as usize) {
            if i != u32::MAX {
                return Ok(i as usize);
            }
        }
        self.index.get(&id).copied().ok_or_else(|| {
            bad_event(
                self.name,
                t,
                format!("apple {id} is not in RunInfo's apple table"),
            )
        })
    }

    /// The other body of a contact event (an apple's id checked against RunInfo's table).
    #[inline]
    fn other_of(&self, o: &Option<v1::Other>, t: f64) -> Result<OtherBody, AnalyseError> {
        match o.as_ref().and_then(|o| o.body) {
            Some(v1::other::Body::AppleId(id)) => {
                self.apple_index(id, t)?;
                Ok(OtherBody::Apple(id))
            }
            Some(v1::other::Body::Wall(w)) => Ok(OtherBody::Wall(w)),
            None => Err(bad_event(
                self.name,
                t,
                "contact event without its other body".into(),
            )),
        }
    }

    fn selected(&self, t: f64, settling: bool) -> bool {
        if settling && !self.opts.include_settling {
            return false;
        }
        let rel = t - self.shaking_start_s.unwrap_or(0.0);
        self.opts.from_s.is_none_or(|a| rel >= a) && self.opts.to_s.is_none_or(|b| rel < b)
    }

    /// The apple(s) a peak touches, each with its body-frame contact point (normalised).
    #[inline]
    fn sides(
        &self,
        p: &v1::ContactPeak,
        other: OtherBody,
    ) -> Result<[Option<PeakSide>; 2], AnalyseError> {
        let t = p.time_s;
        let direction = |v: &Option<v1::Vec3>, field: &str| -> Result<[f64; 3], AnalyseError> {
            let v = v.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
            match unit(v) {
                Some(u) => Ok(u),
                None => Err(bad_event(
                    self.name,
                    t,
                    format!("{field} is not a direction: {v:?}"),
                )),
            }
        };
        let first = PeakSide {
            apple: self.apple_index(p.apple_id, t)?,
            other,
            point: direction(&p.point_body_unit, "point_body_unit")?,
        };
        let second = match other {
            OtherBody::Apple(id) => Some(PeakSide {
                apple: self.apple_index(id, t)?,
                other: OtherBody::Apple(p.apple_id),
                point: direction(&p.other_point_body_unit, "other_point_body_unit")?,
            }),
            OtherBody::Wall(_) => None,
        };
        Ok([Some(first), second])
    }

    fn apply(
        &mut self,
        basis: Basis,
        imp: ImpactInput,
        time_s: f64,
        force_n: f64,
        sides: &[Option<PeakSide>; 2],
    ) {
        self.pending.push(Work {
            basis,
            imp,
            time_s,
            force_n,
            sides: *sides,
        });
        if self.pending.len() >= self.batch_impacts {
            self.run_models();
        }
    }

    /// Hand the pending impacts to the model threads.
    fn run_models(&mut self) {
        if self.pending.is_empty() {
            return;
        }
        let next = self
            .spare
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(self.batch_impacts));
        let batch = Arc::new(std::mem::replace(&mut self.pending, next));
        // A model thread ends only when its sender is dropped, or by a panic, which
        // `analyse_reader` re-raises when it joins the thread.
        for jobs in &self.jobs[..self.shards] {
            let _ = jobs.send(Job::Batch(Arc::clone(&batch)));
        }
    }

    fn on_event(&mut self, ev: LogEvent) -> Result<(), AnalyseError> {
        match ev {
            LogEvent::RunInfo(info) => {
                let mut radii = Vec::with_capacity(info.apples.len());
                for (i, a) in info.apples.iter().enumerate() {
                    let r = finite(self.name, 0.0, "RunInfo.apples.radius_m", a.radius_m)?;
                    if r <= 0.0 || self.index.insert(a.id, i).is_some() {
                        return Err(bad_event(
                            self.name,
                            0.0,
                            format!("RunInfo apple {} has radius {r} m or a repeated id", a.id),
                        ));
                    }
                    radii.push(r);
                }
                let max_id = info.apples.iter().map(|a| a.id).max().unwrap_or(0) as usize;
                if max_id < 4 * info.apples.len() + 1024 {
                    self.dense = vec![u32::MAX; max_id + 1];
                    for (&id, &i) in &self.index {
                        self.dense[id as usize] = i as u32;
                    }
                }
                if info.shaking_start_s >= 0.0 {
                    self.shaking_start_s = Some(info.shaking_start_s);
                }
                self.run_models();
                self.batch_impacts = model_batch_impacts(radii.len());
                let radii = Arc::new(radii);
                self.shards = self
                    .opts
                    .model_threads
                    .unwrap_or_else(|| auto_model_threads(radii.len(), self.opts.models.len()))
                    .min(self.jobs.len());
                for jobs in &self.jobs[..self.shards] {
                    let _ = jobs.send(Job::Start(Arc::clone(&radii), self.shards));
                }
                self.info = Some(info);
            }
            LogEvent::ShakingStarted(s) => {
                self.shaking_start_s = Some(finite(
                    self.name,
                    s.time_s,
                    "ShakingStarted.time_s",
                    s.time_s,
                )?);
            }
            LogEvent::Peak(p) => {
                self.peaks += 1;
                let t = finite(self.name, p.time_s, "ContactPeak.time_s", p.time_s)?;
                let force_n = finite(self.name, t, "force_n", p.force_n)?;
                let overlap_m = finite(self.name, t, "overlap_m", p.overlap_m)?;
                let r_eff = finite(self.name, t, "effective_radius_m", p.effective_radius_m)?;
                let other = self.other_of(&p.other, t)?;
                let sides = self.sides(&p, other)?;
                if self.selected(t, p.settling) {
                    let imp = ImpactInput {
                        peak_force_n: force_n,
                        overlap_m,
                        effective_radius_m: r_eff,
                        apple_radius_m: 0.0,
                        dissipated_energy_j: None,
                        plastic_work_j: None,
                        apple_apple: matches!(other, OtherBody::Apple(_)),
                    };
                    self.apply(Basis::Peak, imp, t, force_n, &sides);
                }
                if self.need_contacts {
                    let entry = self.open.entry(p.contact_id).or_insert(OpenContact {
                        force_n: f64::NEG_INFINITY,
                        overlap_m,
                        effective_radius_m: r_eff,
                        time_s: t,
                        settling: p.settling,
                        sides,
                    });
                    if force_n > entry.force_n {
                        *entry = OpenContact {
                            force_n,
                            overlap_m,
                            effective_radius_m: r_eff,
                            time_s: t,
                            settling: p.settling,
                            sides,
                        };
                    }
                }
            }
            LogEvent::End(e) => {
                self.ends += 1;
                let t = finite(self.name, e.time_s, "ContactEnd.time_s", e.time_s)?;
                let dissipated =
                    finite(self.name, t, "dissipated_energy_j", e.dissipated_energy_j)?;
                let plastic = finite(self.name, t, "plastic_work_j", e.plastic_work_j)?;
                if let Some(c) = self.open.remove(&e.contact_id) {
                    if self.selected(c.time_s, c.settling) {
                        let imp = ImpactInput {
                            peak_force_n: c.force_n,
                            overlap_m: c.overlap_m,
                            effective_radius_m: c.effective_radius_m,
                            apple_radius_m: 0.0,
                            dissipated_energy_j: Some(dissipated),
                            plastic_work_j: Some(plastic),
                            apple_apple: c.sides[1].is_some(),
                        };
                        self.apply(Basis::Contact, imp, c.time_s, c.force_n, &c.sides);
                    }
                }
            }
            LogEvent::Summary(s) => self.summary = Some(s),
        }
        Ok(())
    }

    /// The results, from the accumulators the model threads returned.
    fn finish(self, input: &str, outcome: ReadOutcome, accs: Vec<Vec<AppleAcc>>) -> LogAnalysis {
        let info = self.info.unwrap_or_default();
        let complete =
            outcome.reached_end && outcome.stop_error.is_none() && self.summary.is_some();
        let incomplete_reason = if complete {
            None
        } else if let Some(e) = &outcome.stop_error {
            Some(format!("the read stopped at an error: {e}"))
        } else {
            Some("the log has no RunSummary (the run was cut short)".into())
        };
        let shaking_start_s = self.shaking_start_s.or_else(|| {
            self.summary
                .as_ref()
                .map(|s| s.shaking_start_s)
                .filter(|t| *t >= 0.0)
        });
        let log = LogInfo {
            scenario_name: info.scenario_name.clone(),
            program: format!("{} {}", info.program_name, info.program_version)
                .trim()
                .to_string(),
            seed: info.seed,
            schema_version: info.schema_version,
            dt_s: info.dt_s,
            physics_summary: info.physics_summary.clone(),
            apples: info.apples.len(),
            shaking_start_s,
            complete,
            data_up_to_s: outcome.last_log_time_s,
            incomplete_reason,
            interrupted: self.summary.as_ref().is_some_and(|s| s.interrupted),
            run_error: self
                .summary
                .as_ref()
                .map(|s| s.error.clone())
                .filter(|e| !e.is_empty()),
            end_time_s: self.summary.as_ref().map(|s| s.end_time_s),
            peaks_read: self.peaks,
            contact_ends_read: self.ends,
            bytes_read: outcome.bytes_read,
            record_bytes: outcome.record_bytes,
        };
        let shake0 = shaking_start_s.unwrap_or(0.0);
        let models = self
            .opts
            .models
            .iter()
            .zip(accs)
            .map(|(model, accs)| {
                let depth = model.defines_depth();
                let apples: Vec<AppleResult> = info
                    .apples
                    .iter()
                    .zip(accs)
                    .map(|(a, acc)| {
                        let vol: Vec<f64> = acc
                            .sites
                            .sites
                            .iter()
                            .filter_map(|s| s.volume_mm3)
                            .collect();
                        let surf: Vec<f64> = acc
                            .sites
                            .sites
                            .iter()
                            .filter_map(|s| s.surface_mm2)
                            .collect();
                        AppleResult {
                            apple_id: a.id,
                            radius_m: a.radius_m,
                            max_depth_mm: depth.then(|| acc.worst_depth_mm.unwrap_or(0.0)),
                            worst_time_s: acc.worst.map(|w| w.1),
                            worst_shaking_time_s: acc.worst.map(|w| w.1 - shake0),
                            worst_against: acc.worst.map(|w| w.2.describe()),
                            worst_force_n: acc.worst.map(|w| w.3),
                            impacts_above_threshold: acc.impacts,
                            max_site_volume_mm3: vol.iter().copied().reduce(f64::max),
                            total_volume_mm3: (!vol.is_empty()).then(|| vol.iter().sum()),
                            total_surface_mm2: (!surf.is_empty()).then(|| surf.iter().sum()),
                            sites: acc
                                .sites
                                .sites
                                .into_iter()
                                .enumerate()
                                .map(|(site, data)| SiteResult { site, data })
                                .collect(),
                        }
                    })
                    .collect();
                let summary = summarise_apples(&apples, depth);
                ModelResult {
                    model: model.name().to_string(),
                    kind: model.kind().to_string(),
                    defines_depth: depth,
                    apples,
                    summary,
                }
            })
            .collect();
        LogAnalysis {
            input: input.to_string(),
            log,
            models,
        }
    }
}

/// Histogram of values (mm) per 1 mm class [0,1), [1,2), …, up to the class of the largest.
pub fn histogram_1mm(depths_mm: &[f64]) -> Vec<HistogramClass> {
    let top = depths_mm.iter().copied().fold(0.0_f64, f64::max);
    let classes = top.floor() as usize + 1;
    let mut h: Vec<HistogramClass> = (0..classes)
        .map(|i| HistogramClass {
            from_mm: i as f64,
            to_mm: i as f64 + 1.0,
            apples: 0,
        })
        .collect();
    for d in depths_mm {
        let i = (d.max(0.0).floor() as usize).min(classes - 1);
        h[i].apples += 1;
    }
    h
}

fn summarise_apples(apples: &[AppleResult], depth: bool) -> DamageSummary {
    let n = apples.len();
    let depths: Vec<f64> = apples.iter().filter_map(|a| a.max_depth_mm).collect();
    let any_volume = apples.iter().any(|a| a.total_volume_mm3.is_some());
    DamageSummary {
        apples: n,
        damaged_apples: apples
            .iter()
            .filter(|a| a.impacts_above_threshold > 0)
            .count(),
        mean_max_depth_mm: (depth && n > 0).then(|| depths.iter().sum::<f64>() / n as f64),
        mean_total_volume_mm3: (any_volume && n > 0).then(|| {
            apples
                .iter()
                .filter_map(|a| a.total_volume_mm3)
                .sum::<f64>()
                / n as f64
        }),
        impacts_above_threshold: apples
            .iter()
            .map(|a| u64::from(a.impacts_above_threshold))
            .sum(),
        sites: apples.iter().map(|a| a.sites.len()).sum(),
        histogram: if depth && n > 0 {
            histogram_1mm(&depths)
        } else {
            Vec::new()
        },
    }
}

/// Analyse a log read from `src`; `input` names it in results and errors.
pub fn analyse_reader<R: Read>(
    src: R,
    input: &str,
    opts: &Options,
) -> Result<LogAnalysis, AnalyseError> {
    opts.validate()?;
    let need_contacts = opts.models.iter().any(|m| m.basis() == Basis::Contact);
    // Threads for the most the log may need (the apples are known only at RunInfo); those not
    // at work get no job, wait without CPU, and return nothing.
    let spawned = opts.model_threads.unwrap_or(AUTO_MAX_MODEL_THREADS);
    let (jobs, job_rxs): (Vec<_>, Vec<_>) = (0..spawned)
        .map(|_| std::sync::mpsc::sync_channel(MODEL_BATCHES_IN_FLIGHT))
        .unzip();
    let (spare_tx, spare) = std::sync::mpsc::sync_channel(MODEL_BATCHES_IN_FLIGHT + 1);
    let mut engine = Engine {
        name: input,
        opts,
        info: None,
        index: BTreeMap::new(),
        dense: Vec::new(),
        shaking_start_s: None,
        summary: None,
        open: FxHashMap::default(),
        peaks: 0,
        ends: 0,
        need_contacts,
        pending: Vec::with_capacity(MODEL_BATCH_IMPACTS),
        batch_impacts: MODEL_BATCH_IMPACTS,
        jobs,
        shards: 1,
        spare,
    };
    let mut read = opts.read.clone();
    read.decode_ends = need_contacts;
    std::thread::scope(|scope| {
        let workers: Vec<_> = job_rxs
            .into_iter()
            .enumerate()
            .map(|(shard, rx)| {
                let spare = spare_tx.clone();
                scope.spawn(move || model_worker(opts, shard, rx, spare))
            })
            .collect();
        drop(spare_tx);
        let result = read_log(src, input, &read, |ev| engine.on_event(ev));
        // Hand over the last impacts and end the model threads, on success and on error alike.
        engine.run_models();
        engine.jobs.clear();
        let mut results: Vec<_> = workers
            .into_iter()
            .map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect();
        results.truncate(engine.shards);
        let accs = merge_shards(results);
        let outcome = result?;
        Ok(engine.finish(input, outcome, accs))
    })
}

/// Analyse a log file, or stdin when `path` is `-`.
pub fn analyse_path(path: &str, opts: &Options) -> Result<LogAnalysis, AnalyseError> {
    if path == "-" {
        let stdin = std::io::stdin();
        return analyse_reader(stdin.lock(), "<stdin>", opts);
    }
    let file = std::fs::File::open(path).map_err(|cause| AnalyseError::Io {
        path: path.into(),
        cause,
    })?;
    let mut o = opts.clone();
    o.read.total_bytes = file.metadata().ok().map(|m| m.len());
    analyse_reader(file, path, &o)
}

/// Analyse a log held in memory (fuzzing, tests). Never panics.
pub fn analyse_bytes(
    bytes: &[u8],
    input: &str,
    opts: &Options,
) -> Result<LogAnalysis, AnalyseError> {
    analyse_reader(bytes, input, opts)
}
