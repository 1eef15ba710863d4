//! The simulated system and its time step.
//!
//! State is kept as flat arrays (one `Vec` per field). Integration is velocity Verlet:
//! half kick, drift (orientation advanced by the exact rotation of the half-step angular
//! velocity, then renormalised), forces at the new positions, half kick. The contact forces use
//! the *predicted* velocity v_pred = v_n + a_n·dt (and ω likewise), i.e. the velocity at the same
//! time level as the position (physics.md §2/§4), not the lagged half-step velocity.
//!
//! Frame: world z up, gravity −z. The box frame has its origin at the centre of the floor and
//! moves only along world z by the [`Drive`]; at t = 0 it coincides with the world frame. Side
//! walls are infinite planes x = ±L/2, y = ±W/2 (so apples placed above the rim during a random
//! fill are contained while they fall in) **(ours)**; the floor is z = z_box, the lid (if
//! present) z = z_box + H.
//!
//! Contacts: a contact exists while the overlap δ > 0. Its Begin time is the time of the first
//! step with δ > 0, its End time the time of the first step with δ ≤ 0 **(ours)**. The state of
//! each open contact lives in a slab; apple–wall contacts are found through a per-(apple, wall)
//! slot and apple–apple contacts through a slot parallel to the Verlet neighbour list (carried
//! over by a sorted merge when the list is rebuilt), so no lookup or copy happens per step. Each
//! step walks apples in index order, for each apple its walls (floor, x−, x+, y−, y+, lid) and
//! then its neighbours j > i in ascending order, so all events come out in a deterministic order.
//!
//! Threads: with at least [`World::parallel_min_apples`] apples and more than one thread, steps
//! run on the calling thread and the world's own rayon pool, in one rayon scope from
//! neighbour-list rebuild to rebuild when the caller asks for several steps at once
//! ([`World::step_many`]; one per step with [`World::step`]), each thread working on a
//! contiguous chunk of apples with a spin barrier between the phases of each step: (1) half
//! kick and drift of its apples; barrier (if any apple moved more than half the skin, or a
//! renumbering is due ([`World::ids`]), the scope ends, the list is rebuilt (its rows in
//! parallel) and a new scope goes on from the detection); (2) detection of its apples'
//! contacts in walk order, with their Begin/End messages into a chunk buffer, and their
//! contact laws (each contact's state lives in the slab of its first apple's chunk, so a
//! thread touches only its own); barrier; (3) contact ids for
//! the contacts begun (chunk after chunk, each in walk order), the force and torque sums of its
//! apples in exactly the serial walk order (for apple x: the pairs (i, x), i < x ascending —
//! those with i in an earlier chunk from that chunk's list of cross-chunk pairs — then its own
//! walls and pairs), then the second half kick; barrier; thread 0 appends the chunk buffers to
//! the world's messages in chunk order, and a chunk's excessive overlap or non-finite sums end
//! the scope for the serial step's error test. The kinetic energy is summed in apple order when
//! asked for, so the messages and the trajectory are the same bytes for any number of threads,
//! any chunk bounds and any batching of the steps (see [`World::set_threads`]). The chunk
//! bounds follow the work (apples and open contacts) at each rebuild. Arrays that one phase
//! writes per chunk and the next reads whole are split per chunk behind uncontended `RwLock`s,
//! so there is no `unsafe` in them. The parallel step's code is the child module `parallel`
//! (`world/parallel.rs`); the serial step, the contact laws and the rebuild are here.
//!
//! CPU features: the four parts of the serial step (kick and drift, detection, contact laws,
//! second kick) exist twice, as baseline x86-64 code and as clones compiled for
//! [`AVX2_FEATURES`] (faster on the 83-apple box; BENCHMARKS.md (d) Session 7); the world uses
//! the clones when the CPU has the features ([`World::set_avx2`]). Both round every operation
//! alike, so they give the same bits. In the clones, the plain contact laws and the first half
//! kick run four contacts or four apples at a time in AVX2 registers (module `avx2`, the same
//! operations in the same order, so the same bits). The parallel step's chunks do the same
//! when the world uses the clones: their half kick and plain contact laws in AVX2 registers,
//! their detection and force sums as clones (`with_avx2_clone_fn!`). The calls into the clones
//! (in `avx2_or_base!` and `avx2_or_base_fn!`) and into `avx2` are `unsafe` because of the CPU
//! check; `avx2` itself reads and writes rows of four `f64` through raw pointers, inside
//! records whose layout it checks when it compiles.
#[cfg(target_arch = "x86_64")]
mod avx2;

use super::drive::{BoxPose, Drive};
use super::events::{ContactStats, Hysteresis, PeakSample, PeakTracker};
use super::grid::NeighbourList;
use super::law::{self, ContactParams, Side};
use super::materials::{self, ContactModel, WallModel};
use super::plastic::PlasticState;
use super::rolling::{self, EpsdStep, RollingState};
use super::vec::{inverse_rotate, is_finite, larger, renormalized, rotated_by, smaller, Quat, V3};
use crate::scenario::{ContactConfig, NormalModel, RollingModel, Scenario, WallName};
use crate::sink::LogMessage;
use crossbeam_utils::CachePadded;
use fruitdem_schemas::v1;

/// Steps between renormalisations of the orientation quaternions.
pub const RENORMALISE_EVERY: u64 = 16;

/// Empty slot marker.
const NONE: u32 = u32::MAX;

/// The x86-64 features of the AVX2 clones of the serial step's four parts (kick and drift,
/// detection, contact laws, second kick; [`World::set_avx2`]): AVX2 (which
/// implies AVX and SSE4.2 and below: three-operand instructions, 256-bit registers), BMI1/2,
/// LZCNT and POPCNT, i.e. x86-64-v3 without FMA. FMA is left out on purpose: Rust never fuses a
/// multiply and an add on its own, and leaving the feature out rules it out altogether, so both
/// versions round every operation alike and give the same bits (`sim/tests/parallel.rs`
/// compares them). The `target_feature` attribute of the clones repeats this list.
pub const AVX2_FEATURES: &str = "avx2,bmi1,bmi2,lzcnt,popcnt";

/// Whether this CPU has every feature of [`AVX2_FEATURES`].
pub fn cpu_has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("bmi1")
            && std::is_x86_feature_detected!("bmi2")
            && std::is_x86_feature_detected!("lzcnt")
            && std::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `fn base / clone(&mut self, args) -> R = body`: the method `base`, the baseline code of
/// `body` kept out of line, and on x86-64 `clone`, the same body compiled for
/// [`AVX2_FEATURES`] (to be called only where the CPU has them).
macro_rules! with_avx2_clone {
    ($(#[$m:meta])* fn $base:ident / $clone:ident(&mut self, $($a:ident: $t:ty),* $(,)?)
        $(-> $r:ty)? = $body:ident) => {
        $(#[$m])*
        #[inline(never)]
        fn $base(&mut self, $($a: $t),*) $(-> $r)? {
            self.$body($($a),*)
        }

        #[doc = concat!("[`World::", stringify!($base), "`] compiled for [`AVX2_FEATURES`] \
            (same bits).")]
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
        #[inline(never)]
        fn $clone(&mut self, $($a: $t),*) $(-> $r)? {
            self.$body($($a),*)
        }
    };
}

/// `avx2_or_base!(self.base / clone(args))`: the AVX2 clone if [`World::avx2`] is set, else the
/// baseline code (see [`with_avx2_clone`]).
macro_rules! avx2_or_base {
    ($w:ident . $base:ident / $clone:ident ($($arg:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if $w.avx2 {
                // SAFETY: `avx2` is true only on a CPU with every feature of the clone
                // (`World::new` and `World::set_avx2` set it from `cpu_has_avx2`).
                unsafe { $w.$clone($($arg),*) }
            } else {
                $w.$base($($arg),*)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $w.$base($($arg),*)
        }
    }};
}

/// `fn base / clone(args) -> R = body`: [`with_avx2_clone`] for a free function (the parallel
/// step's per-thread phases).
macro_rules! with_avx2_clone_fn {
    ($(#[$m:meta])* fn $base:ident / $clone:ident($($a:ident: $t:ty),* $(,)?)
        $(-> $r:ty)? = $body:ident) => {
        $(#[$m])*
        #[inline(never)]
        fn $base($($a: $t),*) $(-> $r)? {
            $body($($a),*)
        }

        #[doc = concat!("[`", stringify!($base), "`] compiled for [`AVX2_FEATURES`] (same bits).")]
        // The arguments of `base`, whatever their number.
        #[allow(clippy::too_many_arguments)]
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
        #[inline(never)]
        fn $clone($($a: $t),*) $(-> $r)? {
            $body($($a),*)
        }
    };
}

/// `avx2_or_base_fn!(flag, base / clone(args))`: the AVX2 clone of a free function made by
/// [`with_avx2_clone_fn`] if `flag` ([`World::avx2`]) is set, else its baseline code.
macro_rules! avx2_or_base_fn {
    ($flag:expr, $base:ident / $clone:ident ($($arg:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if $flag {
                // SAFETY: the flag is `World::avx2`, true only on a CPU with every feature of
                // the clone (`World::new` and `World::set_avx2` set it from `cpu_has_avx2`).
                unsafe { $clone($($arg),*) }
            } else {
                $base($($arg),*)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $base($($arg),*)
        }
    }};
}

mod parallel;
use parallel::*;

/// Default of [`World::parallel_min_apples`]: boxes with fewer apples step on the calling
/// thread **(ours, from the step bench on the idle 2-core development machine, 2026-12-14,
/// parallel step of commit ed789c6, 2 threads against 1: 250 apples 0.367 vs 0.260 s (slower),
/// 1000 apples 0.254–0.259 vs 0.284 s, 2000 apples 0.234–0.237 vs 0.328 s, the 2000-apple bulk
/// bin 0.491–0.495 vs 0.780–0.788 s; BENCHMARKS.md (d) Session 3)**. By default a random fill
/// of this many apples or more is numbered by column, so that the threads' ranges of ids are
/// vertical slabs ([`crate::scenario::AUTO_COLUMNS_FROM_APPLES`], kept equal by a test).
pub const DEFAULT_PARALLEL_MIN_APPLES: usize = 1_000;

/// Chunk-balance weight of one apple (integration, detection, force sum) and of one open
/// contact (contact law) **(ours, from the per-phase times of the parallel bulk bin: a contact
/// law costs about three apples' other work)**.
const WEIGHT_APPLE: u64 = 1;
/// See [`WEIGHT_APPLE`].
const WEIGHT_CONTACT: u64 = 3;

/// One open contact of the current step, in walk order: where its state is and its geometry.
/// `repr(C)`: the AVX2 plain laws load `delta` and `n` as one row of four ([`avx2::laws`]).
#[derive(Debug, Clone, Copy)]
#[repr(C)]
struct Active {
    /// Slab slot of the contact state.
    slot: u32,
    /// The apple.
    i: u32,
    /// The other apple, or `NONE` for a wall.
    j: u32,
    /// Number of this step's beginning and ending contacts met before this contact in walk
    /// order, itself included if it begins (see [`events_before`]).
    ev: u32,
    /// Overlap (m).
    delta: f64,
    /// Unit normal from the other body into the apple.
    n: V3,
}

impl Active {
    /// A placeholder (buffers are sized before they are filled).
    const EMPTY: Active = Active {
        slot: NONE,
        i: 0,
        j: NONE,
        ev: 0,
        delta: 0.0,
        n: V3::new(0.0, 0.0, 0.0),
    };
}

/// Result of one contact law evaluation (56 bytes: the confirmed peak itself stays in the
/// contact's tracker, [`PeakTracker::confirmed`]).
#[derive(Debug, Clone, Copy, Default)]
struct LawOut {
    /// Force on the apple (N).
    f: V3,
    /// Rolling torque on the apple (N m).
    roll: V3,
    /// A peak is confirmed at this step.
    peak: bool,
    /// Overlap beyond the allowed fraction of the radius, or non-finite.
    bad: bool,
}

/// Per-apple values the contact laws read, packed so that one bounds check covers them.
/// `repr(C)`: the AVX2 plain laws load it as two rows of four ([`avx2::laws`]).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct Kin {
    /// Predicted velocity v_n + a_n·dt (m/s).
    v: V3,
    /// Predicted angular velocity (rad/s).
    w: V3,
    /// Radius (m).
    r: f64,
    /// Inverse moment of inertia (1/(kg m²)).
    inv_i: f64,
}

/// Read-only view of what the contact laws need, shared by the serial pass and the rayon
/// workers (built once per contact pass).
struct LawCtx<'a, K: At<Kin> + ?Sized = [Kin], Q: At<Quat> + ?Sized = [Quat]> {
    dt: f64,
    time_s: f64,
    settling: bool,
    hyst: Hysteresis,
    cfg: &'a ContactConfig,
    wall_v: V3,
    kin: &'a K,
    quat: &'a Q,
    inertia: &'a [f64],
    mass: &'a [f64],
}

/// First phase of one contact law ([`LawCtx::front`]): what the Coulomb cap and the rest of
/// the law need (48 bytes).
#[derive(Debug, Clone, Copy, Default)]
struct Front {
    /// Normal force (N), clipped at 0.
    fn_: f64,
    /// √δ (m^1/2).
    sd: f64,
    /// Energy dissipated by the damping part of the normal force during this step (J).
    dissipated_j: f64,
    /// Tangential force on the apple (N): the trial force −k_t·ξ, then after the cap.
    ft: V3,
}

/// The other body of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// Another apple: its id in a [`Contact`] (the step's own index where the step builds one).
    Apple(u32),
    /// A wall.
    Wall(WallName),
}

impl Body {
    fn to_msg(self) -> v1::Other {
        v1::Other {
            body: Some(match self {
                Body::Apple(j) => v1::other::Body::AppleId(j),
                Body::Wall(w) => v1::other::Body::Wall(wall_to_proto(w) as i32),
            }),
        }
    }
}

/// The protobuf wall enum of a wall.
pub fn wall_to_proto(w: WallName) -> v1::Wall {
    match w {
        WallName::Floor => v1::Wall::Floor,
        WallName::XMin => v1::Wall::XMin,
        WallName::XMax => v1::Wall::XMax,
        WallName::YMin => v1::Wall::YMin,
        WallName::YMax => v1::Wall::YMax,
        WallName::Lid => v1::Wall::Lid,
    }
}

fn wall_index(w: WallName) -> u64 {
    match w {
        WallName::Floor => 0,
        WallName::XMin => 1,
        WallName::XMax => 2,
        WallName::YMin => 3,
        WallName::YMax => 4,
        WallName::Lid => 5,
    }
}

/// State of one open contact. `repr(C)`, in this order: the AVX2 plain laws (module
/// `world::avx2::laws`) load the spring `xi` with `begin_s` after it as one row of four, and
/// write the row back.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Contact {
    /// Sort key: the apple's id in the high 32 bits, the other body's (wall 0..5, apple 8+id)
    /// in the low bits.
    pub key: u64,
    /// Unique id within the run.
    pub id: u64,
    /// Parameters fixed at onset.
    pub params: ContactParams,
    /// Tangential spring displacement (m).
    pub xi: V3,
    /// Begin time (s).
    pub begin_s: f64,
    /// Running integrals.
    pub stats: ContactStats,
    /// Peak detector.
    pub peaks: PeakTracker,
    /// Thornton history (largest overlap, dent), used with the plastic normal law.
    pub plastic: PlasticState,
    /// EPSD rolling and twisting spring torques.
    pub rolling: RollingState,
    /// The apple's id (the first body at onset; its messages name it first).
    pub apple: u32,
    /// The other body (an apple by its id).
    pub other: Body,
    /// Whether it began during settling.
    pub settling: bool,
    /// Whether the step now takes `other` as the first body: a renumbering ([`World::ids`])
    /// gave `other` the lower index. The spring `xi` and the rolling torque are then those of
    /// `other` against `apple` (both negated at the renumbering), and peak samples are turned
    /// back to `apple`'s side when taken, so that the messages never change side.
    pub flipped: bool,
}

impl Contact {
    /// Make the other apple the first body (see [`Contact::flipped`]): the spring and the
    /// rolling spring torque change sign; the twisting torque about the normal, which changes
    /// sign too, keeps its value (negation is exact).
    fn flip(&mut self) {
        self.xi = -self.xi;
        self.rolling.spring_torque = -self.rolling.spring_torque;
        self.flipped = !self.flipped;
    }
}

/// Fixed settings of the step (ours where marked).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSettings {
    /// Verlet skin (m) of the neighbour list **(ours: 0.3 × largest radius; it only decides
    /// which candidate pairs are tested, not the results: 0.1 gave the same bytes, and 0.3 is
    /// 2–3 % faster in the serial bulk bin and ~8 % with two threads, where the rebuild is
    /// the largest serial part; neutral in signal3, BENCHMARKS.md (d) Session 3)**; the list is
    /// rebuilt when an apple has moved more than half of it.
    pub skin_m: f64,
}

/// An apple to place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppleInit {
    /// Centre (m), world = box frame at t = 0.
    pub position_m: V3,
    /// Velocity (m/s).
    pub velocity_m_per_s: V3,
    /// Angular velocity (rad/s).
    pub angular_velocity_rad_per_s: V3,
    /// Orientation body → world.
    pub orientation: Quat,
    /// Radius (m).
    pub radius_m: f64,
}

/// Why a step failed.
#[derive(Debug, Clone, PartialEq)]
pub struct Instability {
    /// What was observed.
    pub what: String,
}

/// The simulated system.
#[derive(Debug, Clone)]
pub struct World {
    /// Time step (s).
    pub dt_s: f64,
    /// Current simulated time (s).
    pub time_s: f64,
    /// Steps taken.
    pub steps: u64,
    /// Gravity along −z (m/s²).
    pub gravity_m_per_s2: f64,
    /// Uniform body acceleration added to gravity (m/s²), zero from the scenario; tests use it
    /// to tilt gravity (a sphere on a slope).
    pub body_acceleration_m_per_s2: V3,
    /// Materials per wall and restitution-derived damping, resolved once at construction.
    model: ContactModel,
    /// Centres (m, world frame). This and the other per-apple arrays are in the step's order:
    /// entry k is the apple with id [`World::ids`]`()[k]`.
    pub pos: Vec<V3>,
    /// Velocities at the current time level (m/s).
    pub vel: Vec<V3>,
    /// Angular velocities (rad/s, world frame).
    pub omega: Vec<V3>,
    /// Orientations body → world.
    pub quat: Vec<Quat>,
    /// Total force of the last evaluation (N).
    pub force: Vec<V3>,
    /// Total torque of the last evaluation (N m).
    pub torque: Vec<V3>,
    /// Radii (m).
    pub radius: Vec<f64>,
    /// Masses (kg). Fixed by [`World::new`]: the half kicks use copies made there, so
    /// changing these afterwards does not change the motion.
    pub mass: Vec<f64>,
    /// Moments of inertia 2/5·m·R² (kg m²); fixed like [`World::mass`].
    pub inertia: Vec<f64>,
    /// 1/m, 1/I, m and I of each apple side by side, for the half kicks ([`Inert`]).
    inert: Vec<Inert>,
    /// Predicted velocities, radius and inverse inertia per apple, packed for the contact laws.
    kin: Vec<Kin>,
    pos_at_build: Vec<V3>,
    box_z_at_build: f64,
    /// Box drive (its start time is set when shaking starts).
    pub drive: Drive,
    /// Box pose at the current time.
    pub box_pose: BoxPose,
    walls: Vec<WallName>,
    half_l: f64,
    half_w: f64,
    height: f64,
    cfg: ContactConfig,
    hyst: Hysteresis,
    settings: StepSettings,
    /// Storage of open contacts, one slab per chunk of apples (`bounds`): the contact of apple
    /// i (its first body) lives in the chunk of i; slots are reused through the chunk's `free`
    /// and renumbered in the laws' visiting order at every neighbour-list rebuild
    /// ([`World::compact_slabs`]).
    /// One chunk on the serial path, one per thread on the parallel one.
    /// Each chunk on cache lines of its own ([`CachePadded`]): every thread writes its chunk's
    /// `Vec` lengths and counters at every contact, and with two chunks on one cache line the
    /// bulk bin ran 35 % slower whenever the allocator happened to put them so (false sharing;
    /// BENCHMARKS.md (d) Session 4).
    chunks: Vec<CachePadded<Chunk>>,
    /// Chunks out of use since the last [`World::repartition`], emptied but with their
    /// buffers, for the next one: the log writer's turns switch between one chunk and one per
    /// thread thousands of times per run, and chunks made afresh grew every buffer again
    /// (allocation and page faults) in the first steps after each switch.
    idle_chunks: Vec<CachePadded<Chunk>>,
    /// Apple ranges of the chunks: chunk c holds apples `bounds[c]..bounds[c + 1]`.
    bounds: Vec<usize>,
    /// Per chunk, this step's contacts (in walk order) whose other apple is in a later chunk,
    /// with what that apple gets (parallel path).
    crosses: Vec<CachePadded<Vec<Cross>>>,
    /// Per-apple weights of the chunk balance (parallel path).
    weight: Vec<u64>,
    /// Per apple, whether a neighbour-list pair reaches it from an earlier chunk (parallel
    /// path; see [`World::mark_inbound`]).
    inbound: Vec<bool>,
    /// Slot of the contact of apple i with wall w at `i * 6 + wall_index(w)`, or `NONE`.
    wall_slot: Vec<u32>,
    /// Per apple, bit `k` set if wall `walls[k]` is tested in the detection (see
    /// [`wall_masks`]).
    wall_mask: Vec<u8>,
    /// Slot of the contact of each neighbour-list pair (parallel to `nlist.list`), or `NONE`.
    pair_slot: Vec<u32>,
    prev_start: Vec<u32>,
    prev_list: Vec<u32>,
    prev_slot: Vec<u32>,
    open: usize,
    nlist: NeighbourList,
    need_rebuild: bool,
    next_id: u64,
    /// Whether the run is settling (marks new contacts and peaks).
    pub settling: bool,
    /// Messages produced by the last steps, in order; the caller drains them.
    pub events: Vec<LogMessage>,
    /// Contacts begun so far.
    pub contacts_begun: u64,
    /// Peaks emitted so far.
    pub peaks_emitted: u64,
    /// Neighbour-list rebuilds so far.
    pub rebuilds: u64,
    /// Kinetic energy (translation + rotation) at the current time level (J) when the last
    /// step was serial; `None` after a parallel step, whose per-apple terms stay in `ke_of`
    /// until [`World::kinetic_energy_j`] sums them. That sum is in apple order, as the serial
    /// step adds them, but it runs on one thread: the caller asks for it when it needs it
    /// (settling, state messages), not at every step.
    kinetic_energy: Option<f64>,
    /// Apple count from which a step runs in parallel on the world's pool (when
    /// [`World::threads`] is more than one); results are bit-identical either way
    /// (default [`DEFAULT_PARALLEL_MIN_APPLES`], ours).
    pub parallel_min_apples: usize,
    /// Thread count asked for by [`World::set_threads`] (`None`: that of the current pool).
    pool_threads: Option<usize>,
    /// Whether the serial step runs its AVX2 clone, and the parallel step's chunks their AVX2
    /// code (see [`World::set_avx2`]); only ever true on a CPU that has [`AVX2_FEATURES`].
    avx2: bool,
    /// Thread pool of the parallel pass, the world's own.
    pool: PoolCell,
    active: Vec<Active>,
    staged: Vec<LogMessage>,
    /// Per-apple m·v² + I·ω² of the parallel second half kick, summed in apple order.
    ke_of: Vec<f64>,
    /// Indices into `active` of this step's confirmed peaks.
    peak_at: Vec<u32>,
    /// Scratch of the serial detection: this step's contacts that begin or end, in walk order.
    changes: Vec<Change>,
    /// The steps of [`World::step_many`] (parallel path).
    par_steps: Vec<ParStep>,
    /// The id (the scenario's and the log's) of the apple at each of the step's indices: the
    /// per-apple arrays of the world ([`World::pos`] and the others) are in the step's order,
    /// which [`World::reorder`] changes. The identity until the first renumbering.
    ids: Vec<u32>,
    /// The step's index of each id (the inverse of `ids`).
    index: Vec<u32>,
    /// Renumbering period (simulated s), `None` for never
    /// ([`crate::scenario::ApplesConfig::reorder_period_s`]).
    reorder_every_s: Option<f64>,
    /// The first step at or after this time rebuilds the neighbour list and renumbers
    /// (infinite when `reorder_every_s` is `None`).
    next_reorder_s: f64,
    /// Width of the renumbering's columns (m): the largest diameter.
    reorder_cell_m: f64,
    /// Renumberings that changed the order so far.
    pub reorders: u64,
}

/// The per-apple constants of the two half kicks, packed so that their loops read one array for
/// them instead of three or four (fewer pointers to keep in registers: signal3, the first
/// half kick 332 M -> 316 M and the second 127 M -> 115 M instructions; BENCHMARKS.md (d)
/// Session 8).
#[derive(Debug, Clone, Copy)]
struct Inert {
    /// 1/m (1/kg).
    inv_mass: f64,
    /// 1/I (1/(kg m²)).
    inv_inertia: f64,
    /// m (kg).
    mass: f64,
    /// I (kg m²).
    inertia: f64,
}

/// Constants of the first half kick and drift of one step.
#[derive(Clone, Copy)]
struct KickDrift {
    dt: f64,
    hdt: f64,
    half_skin2: f64,
    shift: V3,
    ga: V3,
    renorm: bool,
}

/// The constants of [`KickDrift`] that stay the same from step to step until the next
/// neighbour-list rebuild.
#[derive(Clone, Copy)]
struct KickBase {
    dt: f64,
    half_skin2: f64,
    ga: V3,
    /// Box height at the last rebuild (m).
    z_at_build: f64,
}

impl KickBase {
    /// Half the time step (s).
    fn hdt(&self) -> f64 {
        0.5 * self.dt
    }

    /// The constants of the step of clock `c`.
    #[inline]
    fn at(&self, c: &Clock) -> KickDrift {
        // Verlet criterion on displacements relative to the box: a displacement common to all
        // apples changes no pair distance, and wall contacts are tested every step.
        KickDrift {
            dt: self.dt,
            hdt: self.hdt(),
            half_skin2: self.half_skin2,
            shift: V3::new(0.0, 0.0, c.pose.z_m - self.z_at_build),
            ga: self.ga,
            renorm: c.renorm,
        }
    }
}

/// The clock of one step: its number, time and box pose, and whether it renormalises the
/// orientations.
#[derive(Debug, Clone, Copy)]
struct Clock {
    steps: u64,
    time_s: f64,
    pose: BoxPose,
    renorm: bool,
}

/// One step of the parallel path: its clock and the wall planes of its box pose (the walls'
/// velocity is [`BoxPose::wall_velocity`] of `clock.pose`).
#[derive(Debug, Clone, Copy)]
struct ParStep {
    clock: Clock,
    /// See [`World::wall_planes`].
    planes: [(V3, f64); 6],
}

impl KickDrift {
    /// Half kick + drift of one apple; predicted velocities; force reset. Returns whether the
    /// apple moved more than half the skin (relative to the box) since the last rebuild.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &self,
        force: &mut V3,
        torque: &mut V3,
        vel: &mut V3,
        omega: &mut V3,
        pos: &mut V3,
        quat: &mut Quat,
        kin: &mut Kin,
        inert: &Inert,
        pos_at_build: &V3,
    ) -> bool {
        let (dt, hdt) = (self.dt, self.hdt);
        let a = *force * inert.inv_mass;
        let alpha = *torque * inert.inv_inertia;
        let vh = *vel + a * hdt;
        let wh = *omega + alpha * hdt;
        *vel = vh;
        *omega = wh;
        let p = *pos + vh * dt;
        *pos = p;
        let q = rotated_by(*quat, wh * dt);
        *quat = if self.renorm { renormalized(q) } else { q };
        kin.v = vh + a * hdt;
        kin.w = wh + alpha * hdt;
        *force = self.ga * inert.mass;
        *torque = V3::zeros();
        (p - pos_at_build - self.shift).norm_squared() > self.half_skin2
    }
}

/// Second half kick of one apple (its constants `inert`, half step `hdt`). Returns its
/// m·v² + I·ω² and the sum of its position's components: both are finite when the velocity,
/// angular velocity and position are (m, I > 0), so the step tests only the two sums and
/// looks at each apple only when one is not (it may also be an overflow of finite values).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn second_kick(
    vel: &mut V3,
    omega: &mut V3,
    force: &V3,
    torque: &V3,
    inert: &Inert,
    hdt: f64,
    pos: &V3,
) -> (f64, f64) {
    let (mass, inertia) = (inert.mass, inert.inertia);
    let v = *vel + force * (inert.inv_mass * hdt);
    let w = *omega + torque * (inert.inv_inertia * hdt);
    *vel = v;
    *omega = w;
    (
        mass * v.norm_squared() + inertia * w.norm_squared(),
        pos.x + pos.y + pos.z,
    )
}

impl<K: At<Kin> + ?Sized, Q: At<Quat> + ?Sized> LawCtx<'_, K, Q> {
    /// The contact law of one open contact at the geometry of `a`, its spring already rotated
    /// into this step's tangent plane ([`law::rotate_spring`], run in a loop of its own over
    /// all contacts first): updates the contact's own state (spring, statistics, peak tracker)
    /// and returns its force. Reads only shared state, so that contacts can be evaluated in
    /// any order or in parallel.
    ///
    /// `FULL = false` compiles the law without the Thornton normal law and without rolling
    /// and twisting resistance (see [`needs_full_law`]): the same operations as `FULL = true`
    /// for such a configuration, so the same bits, but a loop with no library calls in it, in
    /// which the compiler keeps more values in registers.
    #[inline(always)]
    fn rest<const FULL: bool>(&self, c: &mut Contact, a: &Active) -> LawOut {
        // Each apple's values are looked up once (one bounds check each) for the whole law.
        let ki = self.kin.at(a.i as usize);
        let kj = if a.j == NONE {
            None
        } else {
            Some(self.kin.at(a.j as usize))
        };
        let mut fr = self.front::<FULL>(c, a, ki, kj);
        let kt = c.params.kt_coeff * fr.sd;
        fr.ft = law::coulomb_cap(&mut c.xi, fr.ft, kt, c.params.mu, fr.fn_);
        self.back::<FULL>(c, a, ki, kj, &fr)
    }

    /// Relative velocity of the contact point of `a` (apple `ki` minus the other body: apple
    /// `kj`, or the wall when `None`).
    #[inline(always)]
    fn contact_velocity(&self, a: &Active, ki: &Kin, kj: Option<&Kin>) -> V3 {
        let arm_i = a.n * (-ki.r);
        match kj {
            None => ki.v + ki.w.cross(&arm_i) - self.wall_v,
            Some(kj) => {
                let arm_j = a.n * kj.r;
                (ki.v + ki.w.cross(&arm_i)) - (kj.v + kj.w.cross(&arm_j))
            }
        }
    }

    /// First phase of the law (spring already rotated): normal force and the tangential
    /// trial force −k_t·ξ with ξ incremented by v_t·dt (the Coulomb cap comes next).
    #[inline(always)]
    fn front<const FULL: bool>(
        &self,
        c: &mut Contact,
        a: &Active,
        ki: &Kin,
        kj: Option<&Kin>,
    ) -> Front {
        let dt = self.dt;
        let n = a.n;
        let delta = a.delta;
        let vc = self.contact_velocity(a, ki, kj);
        let delta_dot = -vc.dot(&n);
        debug_assert!(
            FULL || c.params.plastic.is_none(),
            "a Thornton contact in the plain law"
        );
        let (fn_, damp, sd) = match c.params.plastic {
            Some(tp) if FULL => law::normal_force_plastic(
                c.params.normal,
                &tp,
                &mut c.plastic,
                self.cfg.plastic.viscous_damping,
                delta,
                delta_dot,
            ),
            _ => law::normal_force(c.params.normal, delta, delta_dot),
        };
        let vt = vc - n * vc.dot(&n);
        let kt = c.params.kt_coeff * sd;
        let ft = law::tangential_trial(&mut c.xi, vt, dt, kt);
        Front {
            fn_,
            sd,
            dissipated_j: damp * delta_dot * dt,
            ft,
        }
    }

    /// Last phase of the law (after the Coulomb cap): rolling and twisting resistance,
    /// statistics, peak tracker, overlap check. Returns the contact's force.
    #[inline(always)]
    fn back<const FULL: bool>(
        &self,
        c: &mut Contact,
        a: &Active,
        ki: &Kin,
        kj: Option<&Kin>,
        fr: &Front,
    ) -> LawOut {
        let dt = self.dt;
        let i = a.i as usize;
        let ri = ki.r;
        let n = a.n;
        let delta = a.delta;
        let fn_ = fr.fn_;
        let mut roll = V3::zeros();
        let mu_r = self.cfg.rolling_resistance;
        let mu_t = self.cfg.twisting_resistance;
        debug_assert!(
            FULL || !has_rolling(self.cfg),
            "rolling resistance in the plain law"
        );
        if FULL && has_rolling(self.cfg) {
            let w_roll = match kj {
                None => ki.w,
                Some(kj) => ki.w - kj.w,
            };
            if mu_r > 0.0 {
                match self.cfg.rolling_model {
                    RollingModel::ConstantTorque => {
                        let inv_i_sum = match kj {
                            None => ki.inv_i,
                            Some(kj) => ki.inv_i + kj.inv_i,
                        };
                        let wr = w_roll - n * w_roll.dot(&n);
                        let max_t = wr.norm() / (inv_i_sum * dt);
                        roll = law::rolling_torque(mu_r, fn_, c.params.r_star_m, wr, max_t);
                    }
                    RollingModel::Epsd => {
                        // Rolling inertia of Ai et al. (2011),
                        // I_r = [1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²)]⁻¹.
                        let ii = self.inertia[i] + self.mass[i] * ri * ri;
                        let i_r = match kj {
                            None => ii,
                            Some(kj) => {
                                let j = a.j as usize;
                                let rj = kj.r;
                                rolling::rolling_inertia(
                                    ii,
                                    self.inertia[j] + self.mass[j] * rj * rj,
                                )
                            }
                        };
                        // Tangent stiffness of the Hertz spring, dF/dδ = (3/2)·k·δ^{1/2} (ours).
                        let p = EpsdStep::new(
                            1.5 * c.params.normal.k * fr.sd,
                            mu_r,
                            c.params.r_star_m,
                            i_r,
                            self.cfg.rolling_damping_ratio,
                            fn_,
                        );
                        roll = rolling::epsd_torque(&mut c.rolling, n, w_roll, dt, p);
                    }
                }
            }
            if mu_t > 0.0 {
                let ca = (c.params.r_star_m * delta).sqrt();
                roll += rolling::twisting_torque(
                    &mut c.rolling,
                    n,
                    w_roll,
                    dt,
                    c.params.g_twist_pa,
                    ca,
                    mu_t,
                    fn_,
                );
            }
        }
        // Statistics.
        let st = &mut c.stats;
        st.max_force_n = larger(st.max_force_n, fn_);
        st.max_overlap_m = larger(st.max_overlap_m, delta);
        st.impulse_n_s += fn_ * dt;
        st.dissipated_j += fr.dissipated_j;
        let (peak, bad) = self.peak_and_check(c, a, ki, kj, fn_);
        LawOut {
            f: n * fn_ + fr.ft,
            roll,
            peak,
            bad,
        }
    }

    /// The end of [`LawCtx::back`], after the statistics: the peak tracker and the overlap
    /// check of contact `c` at `a` with normal force `fn_`. Returns (a peak is confirmed, the
    /// overlap is beyond the limit or non-finite). Also used by the AVX2 plain laws
    /// ([`avx2::laws`]), which do the rest of the law four contacts at a time.
    #[inline(always)]
    fn peak_and_check(
        &self,
        c: &mut Contact,
        a: &Active,
        ki: &Kin,
        kj: Option<&Kin>,
        fn_: f64,
    ) -> (bool, bool) {
        let peak = self.peak(c, a, fn_);
        let r_min = match kj {
            None => ki.r,
            Some(kj) => smaller(ki.r, kj.r),
        };
        // Written as "not within the limit", this is also true for a NaN or infinite overlap
        // (the share is positive and finite), with one comparison.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let bad =
            !(a.delta * c.params.apple_overlap_share <= self.cfg.max_overlap_fraction * r_min);
        (peak, bad)
    }

    /// The peak tracker of [`LawCtx::peak_and_check`]: whether a peak of contact `c` at `a` is
    /// confirmed at this step, with normal force `fn_`.
    #[inline(always)]
    fn peak(&self, c: &mut Contact, a: &Active, fn_: f64) -> bool {
        let now = self.time_s;
        let settling = self.settling;
        let flipped = c.flipped;
        c.peaks.update(self.hyst, fn_, || {
            let (qi, qj) = (
                *self.quat.at(a.i as usize),
                if a.j == NONE {
                    Quat::identity()
                } else {
                    *self.quat.at(a.j as usize)
                },
            );
            // Seen from the contact's `apple` (see [`Contact::flipped`]).
            let (normal, q_apple, q_other) = if flipped {
                (-a.n, qj, qi)
            } else {
                (a.n, qi, qj)
            };
            PeakSample {
                force_n: fn_,
                time_s: now,
                overlap_m: a.delta,
                normal,
                q_apple,
                q_other,
                settling,
            }
        })
    }
}

/// Whether the contact laws need the Thornton normal law or rolling/twisting resistance
/// ([`LawCtx::rest`] with `FULL = true`); otherwise the plain law runs.
fn needs_full_law(cfg: &ContactConfig) -> bool {
    cfg.normal_model != NormalModel::KuwabaraKono || has_rolling(cfg)
}

/// Whether the contact laws run four at a time in AVX2 registers (`avx2::laws`), on the serial
/// and the parallel path alike: the world uses its AVX2 clones (`avx2`) and the plain law
/// suffices (`full` false, see [`needs_full_law`]).
fn plain_lanes(avx2: bool, full: bool) -> bool {
    cfg!(target_arch = "x86_64") && avx2 && !full
}

/// Whether rolling or twisting resistance is on (their torque is then added to the sums).
fn has_rolling(cfg: &ContactConfig) -> bool {
    cfg.rolling_resistance > 0.0 || cfg.twisting_resistance > 0.0
}

/// The serial pass's contact laws with their force and torque sums in walk order (the loop of
/// [`World::laws`]); confirmed peaks go to `peaks` and the first bad overlap to `bad`, both
/// as indices into `active`.
#[inline(always)]
fn serial_laws<const FULL: bool>(
    ctx: &LawCtx,
    slab: &mut [Contact],
    active: &[Active],
    (force, torque): (&mut [V3], &mut [V3]),
    has_roll: bool,
    peaks: &mut Vec<u32>,
    bad: &mut Option<usize>,
) {
    for (k, a) in active.iter().enumerate() {
        let o = ctx.rest::<FULL>(&mut slab[a.slot as usize], a);
        add_law::<FULL>(k, a, &o, ctx.kin, (force, torque), has_roll, peaks, bad);
    }
}

/// The serial pass's sums of contact `k` of the walk (`a`, its law's result `o`): its force
/// and torque added to its apples', its peak and bad overlap noted (see [`serial_laws`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn add_law<const FULL: bool>(
    k: usize,
    a: &Active,
    o: &LawOut,
    kin: &[Kin],
    (force, torque): (&mut [V3], &mut [V3]),
    has_roll: bool,
    peaks: &mut Vec<u32>,
    bad: &mut Option<usize>,
) {
    let i = a.i as usize;
    let arm_i = a.n * (-kin[i].r);
    force[i] += o.f;
    // Without rolling or twisting resistance the rolling torque is +0 and is not
    // added: a torque sum starts at +0 and never becomes −0, so t + (x + 0) = t + x
    // bit for bit; likewise t + r × (−f) = t − r × f (negation is exact).
    if FULL && has_roll {
        torque[i] += arm_i.cross(&o.f) + o.roll;
    } else {
        torque[i] += arm_i.cross(&o.f);
    }
    if a.j != NONE {
        let j = a.j as usize;
        let arm_j = a.n * kin[j].r;
        force[j] -= o.f;
        if FULL && has_roll {
            torque[j] += arm_j.cross(&(-o.f)) - o.roll;
        } else {
            torque[j] -= arm_j.cross(&o.f);
        }
    }
    note_law(k, o, peaks, bad);
}

/// [`add_law`] of a plain law (no rolling torque) whose torque terms are computed already:
/// `ti` = (−r_i·n) × f and, for a pair, `tj` = (r_j·n) × f (the AVX2 plain laws compute them
/// four contacts at a time). The same bits as [`add_law`].
#[inline(always)]
fn add_plain_terms(
    k: usize,
    a: &Active,
    o: &LawOut,
    (ti, tj): (V3, V3),
    (force, torque): (&mut [V3], &mut [V3]),
    peaks: &mut Vec<u32>,
    bad: &mut Option<usize>,
) {
    let i = a.i as usize;
    force[i] += o.f;
    torque[i] += ti;
    if a.j != NONE {
        let j = a.j as usize;
        force[j] -= o.f;
        torque[j] -= tj;
    }
    note_law(k, o, peaks, bad);
}

/// The apples' arrays the first half kick and drift reads and writes (all apples', or one
/// chunk's), each of the same length.
struct KickArrays<'a> {
    force: &'a mut [V3],
    torque: &'a mut [V3],
    vel: &'a mut [V3],
    omega: &'a mut [V3],
    pos: &'a mut [V3],
    quat: &'a mut [Quat],
    kin: &'a mut [Kin],
    inert: &'a [Inert],
    pos_at_build: &'a [V3],
}

/// [`KickDrift::apply`] for every apple of `a`: four at a time in AVX2 registers if `lanes`
/// ([`World::avx2`], only ever true on a CPU with AVX2), else one by one. Returns whether an
/// apple moved more than half the skin since the last rebuild.
#[inline(always)]
fn kick_all(kd: &KickDrift, lanes: bool, a: KickArrays) -> bool {
    #[cfg(target_arch = "x86_64")]
    if lanes {
        // SAFETY: `lanes` is `World::avx2`, true only on a CPU with AVX2 (`World::set_avx2`).
        return unsafe { avx2::kick::kick_drift(kd, a) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = lanes;
    // Every array sliced to one length first lets the compiler drop the loop's bounds checks.
    let n = a.force.len();
    let (force, torque, vel, omega) = (
        a.force,
        &mut a.torque[..n],
        &mut a.vel[..n],
        &mut a.omega[..n],
    );
    let (pos, quat, kin) = (&mut a.pos[..n], &mut a.quat[..n], &mut a.kin[..n]);
    let (inert, pos_at_build) = (&a.inert[..n], &a.pos_at_build[..n]);
    let mut moved = false;
    for i in 0..n {
        moved |= kd.apply(
            &mut force[i],
            &mut torque[i],
            &mut vel[i],
            &mut omega[i],
            &mut pos[i],
            &mut quat[i],
            &mut kin[i],
            &inert[i],
            &pos_at_build[i],
        );
    }
    moved
}

/// Notes contact `k` as the step's (or chunk's) first bad overlap, unless one is noted already.
#[inline(always)]
fn note_bad(bad: &mut Option<usize>, k: usize) {
    bad.get_or_insert(k);
}

/// Notes contact `k`'s confirmed peak in `peaks` and, if it is the first, its bad overlap in
/// `bad` (the end of [`add_law`] and of the chunks' sums).
#[inline(always)]
fn note_law(k: usize, o: &LawOut, peaks: &mut Vec<u32>, bad: &mut Option<usize>) {
    if o.bad {
        // Rare: a branch, not a select on `bad` at every contact.
        std::hint::cold_path();
        note_bad(bad, k);
    }
    if o.peak {
        peaks.push(k as u32);
    }
}

impl World {
    /// Build a world from the apples and the scenario's box, drive and contact settings.
    pub fn new(scenario: &Scenario, apples: &[AppleInit]) -> World {
        let n = apples.len();
        let rho = scenario.apples.density_kg_per_m3;
        let radius: Vec<f64> = apples.iter().map(|a| a.radius_m).collect();
        let mass: Vec<f64> = radius
            .iter()
            .map(|r| rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .collect();
        let inertia: Vec<f64> = mass
            .iter()
            .zip(&radius)
            .map(|(m, r)| 0.4 * m * r * r)
            .collect();
        let r_max = radius.iter().cloned().fold(0.0_f64, f64::max);
        let mut walls: Vec<WallName> = WallName::ALL
            .iter()
            .copied()
            .filter(|w| scenario.container.walls.contains(w))
            .collect();
        walls.dedup();
        let all_walls = (1u8 << walls.len()) - 1;
        let g = scenario.gravity_m_per_s2;
        // `run` checks this first (a Setup error naming the key); a World built directly from
        // an unchecked scenario falls back to the paper's rigid walls.
        let model = materials::resolve(scenario).unwrap_or_else(|_| ContactModel::paper(scenario));
        let mut w = World {
            dt_s: scenario.time.dt_s,
            time_s: 0.0,
            steps: 0,
            gravity_m_per_s2: g,
            body_acceleration_m_per_s2: V3::zeros(),
            model,
            pos: apples.iter().map(|a| a.position_m).collect(),
            vel: apples.iter().map(|a| a.velocity_m_per_s).collect(),
            omega: apples
                .iter()
                .map(|a| a.angular_velocity_rad_per_s)
                .collect(),
            quat: apples.iter().map(|a| renormalized(a.orientation)).collect(),
            force: mass.iter().map(|m| V3::new(0.0, 0.0, -g * m)).collect(),
            torque: vec![V3::zeros(); n],
            inert: mass
                .iter()
                .zip(&inertia)
                .map(|(&mass, &inertia)| Inert {
                    inv_mass: 1.0 / mass,
                    inv_inertia: 1.0 / inertia,
                    mass,
                    inertia,
                })
                .collect(),
            radius,
            mass,
            inertia,
            kin: Vec::new(),
            pos_at_build: vec![V3::zeros(); n],
            box_z_at_build: 0.0,
            drive: Drive::from_config(&scenario.drive),
            box_pose: BoxPose::default(),
            walls,
            half_l: 0.5 * scenario.container.length_x_m,
            half_w: 0.5 * scenario.container.width_y_m,
            height: scenario.container.height_z_m,
            cfg: scenario.contact.clone(),
            hyst: Hysteresis {
                abs_n: scenario.contact.peak_hysteresis_n,
                frac: scenario.contact.peak_hysteresis_fraction,
            },
            settings: StepSettings {
                skin_m: 0.3 * r_max,
            },
            chunks: vec![CachePadded::default()],
            idle_chunks: Vec::new(),
            bounds: vec![0, n],
            crosses: Vec::new(),
            weight: Vec::new(),
            inbound: Vec::new(),
            wall_slot: vec![NONE; 6 * n],
            wall_mask: vec![all_walls; n],
            pair_slot: Vec::new(),
            prev_start: Vec::new(),
            prev_list: Vec::new(),
            prev_slot: Vec::new(),
            open: 0,
            nlist: NeighbourList::default(),
            need_rebuild: true,
            next_id: 0,
            settling: false,
            events: Vec::new(),
            contacts_begun: 0,
            peaks_emitted: 0,
            rebuilds: 0,
            kinetic_energy: None,
            parallel_min_apples: DEFAULT_PARALLEL_MIN_APPLES,
            pool_threads: None,
            pool: PoolCell(None),
            avx2: cpu_has_avx2(),
            active: Vec::new(),
            staged: Vec::new(),
            ke_of: Vec::new(),
            peak_at: Vec::new(),
            changes: Vec::new(),
            par_steps: Vec::new(),
            ids: (0..n as u32).collect(),
            index: (0..n as u32).collect(),
            reorder_every_s: scenario.apples.reorder_period_s(),
            // The first renumbering after one period: a fill is numbered by column already
            // from the count where the default starts.
            next_reorder_s: scenario.apples.reorder_period_s().unwrap_or(f64::INFINITY),
            reorder_cell_m: 2.0 * r_max,
            reorders: 0,
        };
        w.kin = (0..n)
            .map(|i| Kin {
                v: V3::zeros(),
                w: V3::zeros(),
                r: w.radius[i],
                inv_i: w.inert[i].inv_inertia,
            })
            .collect();
        w.kinetic_energy = Some(w.compute_kinetic_energy());
        w
    }

    /// Number of apples.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// The id of the apple at each of the step's indices (the index of [`World::pos`] and the
    /// other per-apple arrays): `ids()[k]` is the id of the apple whose position is `pos[k]`.
    /// The identity until the step first renumbers the apples (see
    /// [`crate::scenario::ApplesConfig::reorder_period_s`]).
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The step's index of the apple with id `id` (see [`World::ids`]).
    pub fn index_of(&self, id: u32) -> usize {
        self.index[id as usize] as usize
    }

    /// Whether there are no apples.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Number of open contacts.
    pub fn open_contact_count(&self) -> usize {
        self.open
    }

    /// Copies of the open contacts, in the step's order: by the index of the first apple, then
    /// its walls, then its other apples by index (the ids' key order until the step first
    /// renumbers the apples, [`World::ids`]).
    pub fn contacts(&self) -> Vec<Contact> {
        let mut out = Vec::with_capacity(self.open);
        for i in 0..self.len() {
            let slab = &self.chunks[self.chunk_of(i)].slab;
            for w in 0..6 {
                let sl = self.wall_slot[6 * i + w];
                if sl != NONE {
                    out.push(slab[sl as usize]);
                }
            }
            if self.nlist.start.len() != self.len() + 1 {
                continue; // no neighbour list built yet
            }
            let (a, b) = (
                self.nlist.start[i] as usize,
                self.nlist.start[i + 1] as usize,
            );
            for &sl in &self.pair_slot[a..b] {
                if sl != NONE {
                    out.push(slab[sl as usize]);
                }
            }
        }
        out
    }

    /// Run the parallel step on a pool of its own with `threads` threads (`None`: as many as
    /// the current rayon pool has, by default one per core; that pool is built on the first
    /// parallel step). Results do not depend on it.
    pub fn set_threads(
        &mut self,
        threads: Option<usize>,
    ) -> Result<(), rayon::ThreadPoolBuildError> {
        self.pool_threads = threads;
        self.pool = PoolCell(match threads {
            Some(n) => Some(std::sync::Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n.saturating_sub(1).max(1))
                    .build()?,
            )),
            None => None,
        });
        Ok(())
    }

    /// The world's pool (set by [`World::set_threads`] or built on the first parallel step),
    /// if any: [`World::threads`] − 1 threads, the thread that calls [`World::step`] being the
    /// other one. Stepping from inside it also works (the step is then split over the pool's
    /// threads only). Do not use it to step another world at the same time.
    pub fn thread_pool(&self) -> Option<std::sync::Arc<rayon::ThreadPool>> {
        self.pool.0.clone()
    }

    /// Threads the parallel step uses (the caller and the pool's threads).
    pub fn threads(&self) -> usize {
        self.pool_threads.unwrap_or_else(rayon::current_num_threads)
    }

    /// Run the serial step's four parts (kick and drift, detection, contact laws, second kick)
    /// compiled for [`AVX2_FEATURES`] (`true`, the default on a CPU that has them) or for the
    /// baseline x86-64 of the build (`false`). Results are the same bits either way. The clones
    /// are faster: 0.91–0.94 of the baseline's CPU time on the 83-apple box in interleaved
    /// runs, −17 % instructions (BENCHMARKS.md (d) Session 7). Returns whether the clones are
    /// now used: never on a CPU without the features or off x86-64. In the clones, the plain
    /// contact laws and the first half kick run four contacts or apples at a time in AVX2
    /// registers (module `avx2`; signal3's whole 10-minute run −26 % of wall time, BENCHMARKS.md
    /// (d) Session 19). With this setting on, the parallel step's chunks run AVX2 code too: the
    /// first half kick and the plain contact laws in AVX2 registers, and clones of the
    /// detection and of the force sums with the second half kick (−15 % instructions for the
    /// two-thread bulk bin, BENCHMARKS.md (d) Session 21; clones of the chunk functions alone
    /// had shown no gain on the Intel machine of Session 7).
    pub fn set_avx2(&mut self, on: bool) -> bool {
        self.avx2 = on && cpu_has_avx2();
        self.avx2
    }

    /// Whether the serial step uses its AVX2 clone ([`World::set_avx2`]).
    pub fn avx2(&self) -> bool {
        self.avx2
    }

    /// The world's pool, built with [`World::threads`] − 1 threads if there is none yet (a
    /// clone of a world has none). `None` if it cannot be built (the step then runs serially).
    fn ensure_pool(&mut self) -> Option<std::sync::Arc<rayon::ThreadPool>> {
        if self.pool.0.is_none() {
            let t = self.threads();
            self.pool_threads = Some(t);
            self.pool.0 = rayon::ThreadPoolBuilder::new()
                .num_threads(t.saturating_sub(1).max(1))
                .build()
                .ok()
                .map(std::sync::Arc::new);
        }
        self.pool.0.clone()
    }

    /// Step settings in force.
    pub fn settings(&self) -> StepSettings {
        self.settings
    }

    /// Kinetic energy (translation + rotation) at the current time level (J): the value the
    /// last step computed, or after a parallel step the sum of its per-apple terms, in apple
    /// order (the same bits either way).
    pub fn kinetic_energy_j(&self) -> f64 {
        match self.kinetic_energy {
            Some(e) => e,
            None => {
                let mut ke = 0.0;
                for &e in &self.ke_of[..self.len()] {
                    ke += e;
                }
                0.5 * ke
            }
        }
    }

    /// Translational + rotational kinetic energy (J).
    pub fn compute_kinetic_energy(&self) -> f64 {
        let mut ke = 0.0;
        for i in 0..self.len() {
            ke += 0.5 * self.mass[i] * self.vel[i].norm_squared()
                + 0.5 * self.inertia[i] * self.omega[i].norm_squared();
        }
        ke
    }

    /// Advance one time step. Events go to [`World::events`].
    pub fn step(&mut self) -> Result<(), Instability> {
        self.step_many(1)
    }

    /// Advance `k` time steps: the same state and events, bit for bit, as `k` calls of
    /// [`World::step`], stopping at the first step that fails. The parallel step runs them in
    /// as few parallel regions as the neighbour-list rebuilds allow (one from rebuild to
    /// rebuild), so that its threads wait for each other at spin barriers between the steps
    /// instead of going back to the pool and being woken again at every step.
    pub fn step_many(&mut self, k: u64) -> Result<(), Instability> {
        if k > 0 && self.steps_in_parallel() {
            if let Some(pool) = self.ensure_pool() {
                // The calling thread works on chunk 0 next to the pool's threads; if it is one
                // of them (stepping inside the pool), the step is a broadcast to them.
                let inside = pool.current_thread_index().is_some();
                let t = pool.current_num_threads() + usize::from(!inside);
                if t > 1 {
                    return self.steps_parallel(k, &pool, t, inside);
                }
            }
        }
        self.step_many_serial(k)
    }

    /// [`World::step_many`] on the calling thread alone, whatever [`World::threads`] says: the
    /// same state and events, bit for bit (they do not depend on the thread count), for a
    /// caller that leaves the other cores to other work for a while (the log writer's turn,
    /// `crate::run::WriterTurns`). The pool's threads stay idle meanwhile (rayon's workers go to
    /// sleep); the next parallel step takes them up again where this one left off.
    pub fn step_many_serial(&mut self, k: u64) -> Result<(), Instability> {
        for _ in 0..k {
            self.step_serial()?;
        }
        Ok(())
    }

    /// Whether [`World::step_many`] runs the parallel step: at least
    /// [`World::parallel_min_apples`] apples and more than one thread.
    pub fn steps_in_parallel(&self) -> bool {
        self.len() >= self.parallel_min_apples && self.threads() > 1
    }

    /// The clock of the step that follows step number `steps`.
    fn clock_after(&self, steps: u64) -> Clock {
        let next = steps + 1;
        let time_s = next as f64 * self.dt_s;
        let pose = self.drive.pose(time_s);
        Clock {
            steps: next,
            time_s,
            pose,
            // Orientations are renormalised every `RENORMALISE_EVERY` steps (rounding drift of
            // a product of unit quaternions is ~1e-16 per step).
            renorm: steps.is_multiple_of(RENORMALISE_EVERY),
        }
    }

    /// Set the world's step number, time and box pose to those of `c`.
    fn set_clock(&mut self, c: &Clock) {
        self.steps = c.steps;
        self.time_s = c.time_s;
        self.box_pose = c.pose;
    }

    /// The parts of the first half kick's constants that stay the same until the next rebuild.
    fn kick_base(&self) -> KickBase {
        let h = 0.5 * self.settings.skin_m;
        KickBase {
            dt: self.dt_s,
            half_skin2: h * h,
            ga: V3::new(0.0, 0.0, -self.gravity_m_per_s2) + self.body_acceleration_m_per_s2,
            z_at_build: self.box_z_at_build,
        }
    }

    /// One serial step.
    fn step_serial(&mut self) -> Result<(), Instability> {
        let c = self.clock_after(self.steps);
        self.set_clock(&c);
        let kd = self.kick_base().at(&c);
        let hdt = kd.hdt;
        if self.chunks.len() != 1 {
            self.repartition(1);
        }
        // Each of the four parts runs as baseline code or as its AVX2 clone; all are called
        // from here, out of line, so that the clones cannot be inlined into each other.
        let moved = avx2_or_base!(self.kick_drift / kick_drift_avx2(&kd));
        if moved || self.need_rebuild || self.time_s >= self.next_reorder_s {
            self.rebuild_neighbours(None);
        }
        let res = self.contact_pass();
        let (ke, pos_sum) = avx2_or_base!(self.second_kick / second_kick_avx2(hdt));
        self.kinetic_energy = Some(0.5 * ke);
        self.finish_step(ke, pos_sum, res)
    }

    with_avx2_clone! {
        /// Half kick + drift of every apple; predicted velocities; force reset. Returns whether
        /// an apple moved more than half the skin since the last rebuild.
        fn kick_drift / kick_drift_avx2(&mut self, kd: &KickDrift) -> bool = kick_drift_body
    }

    #[inline(always)]
    fn kick_drift_body(&mut self, kd: &KickDrift) -> bool {
        let n = self.pos.len();
        // Half kick + drift; predicted velocities; force reset (one pass over the apples).
        let arrays = KickArrays {
            force: &mut self.force[..n],
            torque: &mut self.torque[..n],
            vel: &mut self.vel[..n],
            omega: &mut self.omega[..n],
            pos: &mut self.pos[..n],
            quat: &mut self.quat[..n],
            kin: &mut self.kin[..n],
            inert: &self.inert[..n],
            pos_at_build: &self.pos_at_build[..n],
        };
        kick_all(kd, self.avx2, arrays)
    }

    with_avx2_clone! {
        /// Second half kick of every apple. Returns the sum of m·v² + I·ω² (in apple order) and
        /// of the position components, for the finiteness test.
        fn second_kick / second_kick_avx2(&mut self, hdt: f64) -> (f64, f64) = second_kick_body
    }

    #[inline(always)]
    fn second_kick_body(&mut self, hdt: f64) -> (f64, f64) {
        let n = self.pos.len();
        let mut ke = 0.0;
        let mut pos_sum = 0.0;
        {
            let (force, torque) = (&self.force[..n], &self.torque[..n]);
            let (vel, omega) = (&mut self.vel[..n], &mut self.omega[..n]);
            let (inert, pos) = (&self.inert[..n], &self.pos[..n]);
            {
                for i in 0..n {
                    let (ek, ps) = second_kick(
                        &mut vel[i],
                        &mut omega[i],
                        &force[i],
                        &torque[i],
                        &inert[i],
                        hdt,
                        &pos[i],
                    );
                    ke += ek;
                    pos_sum += ps;
                }
            }
        }
        (ke, pos_sum)
    }

    /// End of a step: the contact pass's error, finiteness (`ke` is any sum of the apples'
    /// m·v² + I·ω², `pos_sum` any sum of their position components).
    fn finish_step(
        &mut self,
        ke: f64,
        pos_sum: f64,
        res: Result<(), Instability>,
    ) -> Result<(), Instability> {
        res?;
        if !(ke.is_finite() && pos_sum.is_finite()) {
            let bad = (0..self.len()).find(|&i| {
                !(is_finite(&self.vel[i]) && is_finite(&self.omega[i]) && is_finite(&self.pos[i]))
            });
            if let Some(bad) = bad {
                let bad = self.ids[bad];
                return Err(Instability {
                    what: format!("apple {bad} has a non-finite position or velocity"),
                });
            }
        }
        Ok(())
    }

    /// Rebuild the neighbour list and the wall masks and carry the open pair contacts over to
    /// the new list (all of it but the binning on `pool` too, if given).
    fn rebuild_neighbours(&mut self, pool: Option<(&rayon::ThreadPool, usize)>) {
        if self.time_s >= self.next_reorder_s {
            self.next_reorder_s = self.time_s + self.reorder_every_s.unwrap_or(f64::INFINITY);
            self.reorder();
        }
        std::mem::swap(&mut self.prev_start, &mut self.nlist.start);
        std::mem::swap(&mut self.prev_list, &mut self.nlist.list);
        std::mem::swap(&mut self.prev_slot, &mut self.pair_slot);
        self.nlist
            .build_on(&self.pos, &self.radius, self.settings.skin_m, pool);
        self.pair_slot.clear();
        self.pair_slot.resize(self.nlist.list.len(), NONE);
        let n = self.len();
        // The wall masks and the carry-over of the open pairs, by ranges of apples, on the
        // pool's threads too; then any pair the new list lacks is closed, in apple order.
        let t = super::grid::parts(pool, n);
        let rows: Vec<usize> = (0..=t).map(|c| n * c / t).collect();
        let slot_cuts: Vec<usize> = rows.iter().map(|&r| self.nlist.start[r] as usize).collect();
        let carry = self.prev_start.len() == n + 1;
        let planes = self.wall_planes();
        self.wall_mask.clear();
        self.wall_mask.resize(n, 0);
        let World {
            pos,
            radius,
            walls,
            wall_slot,
            wall_mask,
            pair_slot,
            prev_start,
            prev_list,
            prev_slot,
            nlist,
            settings,
            ..
        } = &mut *self;
        let parts: Vec<std::sync::Mutex<(&mut [u32], &mut [u8])>> =
            split_parts(pair_slot, &slot_cuts)
                .into_iter()
                .zip(split_parts(wall_mask, &rows))
                .map(std::sync::Mutex::new)
                .collect();
        let part = |c: usize| {
            let mut g = parts[c].lock().unwrap_or_else(|e| e.into_inner());
            let (slot, mask) = &mut *g;
            let apples = rows[c]..rows[c + 1];
            let w = (&pos[..], &radius[..], &walls[..], &wall_slot[..]);
            wall_masks(apples.clone(), w, &planes, settings.skin_m, mask);
            if carry {
                let prev = (&prev_start[..], &prev_list[..], &prev_slot[..]);
                carry_slots(prev, (&nlist.start, &nlist.list), apples, slot)
            } else {
                Vec::new()
            }
        };
        let lost = match pool {
            Some((p, _)) if t > 1 => super::grid::on_parts(p, t, part),
            _ => vec![part(0)],
        };
        drop(parts);
        for (i, sl) in lost.into_iter().flatten() {
            // Cannot happen for sane steps (an open contact is within the cutoff); close it
            // rather than lose it.
            let ch = self.chunk_of(i as usize);
            let c = self.chunks[ch].slab[sl as usize];
            self.end_contact(&c, false);
            self.chunks[ch].free.push(sl);
            self.open -= 1;
        }
        // The parallel step compacts each chunk on its own thread instead, after the chunk
        // bounds have followed the work (at the start of [`World::region`]).
        if pool.is_none() {
            self.compact_slabs();
        }
        self.pos_at_build.copy_from_slice(&self.pos);
        self.box_z_at_build = self.box_pose.z_m;
        self.need_rebuild = false;
        self.rebuilds += 1;
    }

    /// Renumber the apples among the step's indices by column across the box's longer
    /// horizontal side: by the column of width [`World::reorder_cell_m`] along that side, then
    /// across it, then by height (ties by the old index), as the column numbering of a random
    /// fill does with its lattice. Run by the neighbour-list rebuild that the first step at or
    /// after [`World::next_reorder_s`] forces, before the new list is built: every per-apple
    /// array is permuted, every open contact moves to the chunk of its new first apple, a pair
    /// whose apples change order is flipped ([`Contact::flip`]), and the open pairs are left as
    /// a neighbour list in the new numbering (sorted rows), which the rebuild then carries
    /// over to the new list as usual. The ids ([`World::ids`]), the
    /// contacts' ids and their messages do not change.
    ///
    /// The order depends only on the positions, so every thread count renumbers alike.
    fn reorder(&mut self) {
        let n = self.len();
        let cell = self.reorder_cell_m;
        if n < 2 || cell.is_nan() || cell <= 0.0 {
            return;
        }
        let (along, across, h_along, h_across) = if self.half_l >= self.half_w {
            (0, 1, self.half_l, self.half_w)
        } else {
            (1, 0, self.half_w, self.half_l)
        };
        // A non-finite position gets column 0 (`as` saturates; NaN gives 0); the step reports
        // it at the end of this step.
        let column = |v: f64, h: f64| ((v + h) / cell).floor() as i64;
        let mut keys: Vec<(i64, i64, f64, u32)> = (0..n)
            .map(|k| {
                let p = self.pos[k];
                (
                    column(p[along], h_along),
                    column(p[across], h_across),
                    p.z,
                    k as u32,
                )
            })
            .collect();
        keys.sort_unstable_by(|a, b| {
            (a.0, a.1)
                .cmp(&(b.0, b.1))
                .then(a.2.total_cmp(&b.2))
                .then(a.3.cmp(&b.3))
        });
        if keys.iter().enumerate().all(|(k, key)| key.3 as usize == k) {
            return;
        }
        let order: Vec<u32> = keys.iter().map(|key| key.3).collect();
        let mut new_of = vec![0u32; n];
        for (k, &old) in order.iter().enumerate() {
            new_of[old as usize] = k as u32;
        }
        // The open contacts, by their new first apple.
        let built = self.nlist.start.len() == n + 1;
        let mut walls: Vec<(u32, usize, Contact)> = Vec::new();
        let mut pairs: Vec<(u32, u32, Contact)> = Vec::new();
        let mut ch = 0;
        for i in 0..n {
            while self.bounds[ch + 1] <= i {
                ch += 1;
            }
            let slab = &self.chunks[ch].slab;
            for w in 0..6 {
                let sl = self.wall_slot[6 * i + w];
                if sl != NONE {
                    walls.push((new_of[i], w, slab[sl as usize]));
                }
            }
            if built {
                let (a, b) = (
                    self.nlist.start[i] as usize,
                    self.nlist.start[i + 1] as usize,
                );
                for k in a..b {
                    let sl = self.pair_slot[k];
                    if sl == NONE {
                        continue;
                    }
                    let mut c = slab[sl as usize];
                    let (ni, nj) = (new_of[i], new_of[self.nlist.list[k] as usize]);
                    if ni < nj {
                        pairs.push((ni, nj, c));
                    } else {
                        c.flip();
                        pairs.push((nj, ni, c));
                    }
                }
            }
        }
        fn permute<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
            if v.len() == order.len() {
                *v = order.iter().map(|&o| v[o as usize]).collect();
            }
        }
        permute(&mut self.pos, &order);
        permute(&mut self.vel, &order);
        permute(&mut self.omega, &order);
        permute(&mut self.quat, &order);
        permute(&mut self.force, &order);
        permute(&mut self.torque, &order);
        permute(&mut self.radius, &order);
        permute(&mut self.mass, &order);
        permute(&mut self.inertia, &order);
        permute(&mut self.inert, &order);
        permute(&mut self.kin, &order);
        permute(&mut self.ke_of, &order);
        permute(&mut self.ids, &order);
        // `pos_at_build` and `wall_mask` are not permuted: the rebuild that called this sets
        // both anew from the permuted positions and wall slots.
        for (k, &id) in self.ids.iter().enumerate() {
            self.index[id as usize] = k as u32;
        }
        // The contacts, stored again chunk by chunk in the new order (walls then pairs of
        // each apple; the rebuild's compaction puts them in the laws' visiting order).
        for c in self.chunks.iter_mut() {
            c.slab.clear();
            c.free.clear();
        }
        walls.sort_unstable_by_key(|&(i, w, _)| (i, w));
        pairs.sort_unstable_by_key(|&(i, j, _)| (i, j));
        self.wall_slot.fill(NONE);
        for &(i, w, c) in &walls {
            let ch = self.chunk_of(i as usize);
            self.wall_slot[6 * i as usize + w] = self.chunks[ch].store(c);
        }
        self.nlist.start.clear();
        self.nlist.list.clear();
        self.pair_slot.clear();
        if built {
            let mut next = pairs.iter().peekable();
            self.nlist.start.push(0);
            for i in 0..n as u32 {
                let ch = self.chunk_of(i as usize);
                while let Some(&(_, j, c)) = next.next_if(|p| p.0 == i) {
                    self.nlist.list.push(j);
                    let sl = self.chunks[ch].store(c);
                    self.pair_slot.push(sl);
                }
                self.nlist.start.push(self.nlist.list.len() as u32);
            }
        }
        self.reorders += 1;
    }

    /// The planes n·x = offset of the walls (n into the box) at the current box pose, indexed
    /// like `walls`.
    fn wall_planes(&self) -> [(V3, f64); 6] {
        self.wall_planes_at(self.box_pose)
    }

    /// [`World::wall_planes`] at box pose `pose`.
    fn wall_planes_at(&self, pose: BoxPose) -> [(V3, f64); 6] {
        let mut planes = [(V3::zeros(), 0.0); 6];
        for (wi, w) in self.walls.iter().enumerate() {
            planes[wi] = match w {
                WallName::Floor => (V3::new(0.0, 0.0, 1.0), pose.z_m),
                WallName::Lid => (V3::new(0.0, 0.0, -1.0), -(pose.z_m + self.height)),
                WallName::XMin => (V3::new(1.0, 0.0, 0.0), -self.half_l),
                WallName::XMax => (V3::new(-1.0, 0.0, 0.0), -self.half_l),
                WallName::YMin => (V3::new(0.0, 1.0, 0.0), -self.half_w),
                WallName::YMax => (V3::new(0.0, -1.0, 0.0), -self.half_w),
            };
        }
        planes
    }

    fn alloc(&mut self, slab: &mut Vec<Contact>, c: Contact) -> u32 {
        self.open += 1;
        match self.chunks[0].free.pop() {
            Some(sl) => {
                slab[sl as usize] = c;
                sl
            }
            None => {
                slab.push(c);
                (slab.len() - 1) as u32
            }
        }
    }

    /// Contact pass, in three parts that keep results and event order independent of the
    /// number of threads:
    /// 1. detection (serial, walk order): overlap and normal of every candidate; contacts that
    ///    open get their Begin (and parameters), contacts that close their End; each open contact
    ///    becomes an [`Active`] entry;
    /// 2. contact laws: each entry updates only its own contact state and returns its force
    ///    ([`LawOut`]); serial, or with rayon over the slab when there are at least
    ///    [`World::parallel_min_apples`] apples and more than one thread;
    /// 3. accumulation (serial, walk order): forces and torques are added to the apples in the
    ///    same order whatever the thread count, and peak events are slotted in where the serial
    ///    walk would have emitted them.
    fn contact_pass(&mut self) -> Result<(), Instability> {
        let mut slab = std::mem::take(&mut self.chunks[0].slab);
        let mut active = std::mem::take(&mut self.active);
        let e0 = self.events.len();
        let n_active = avx2_or_base!(self.detect / detect_avx2(&mut slab, &mut active));
        let res = avx2_or_base!(self.laws / laws_avx2(&mut slab, &active[..n_active], e0));
        self.active = active;
        self.chunks[0].slab = slab;
        res
    }

    with_avx2_clone! {
        /// Part 1 of [`World::contact_pass`]: detection in walk order into `active`.
        /// Kept out of line like [`World::laws`]: fewer register spills in each loop (−4 %
        /// instructions) and a profile that shows the parts apart.
        /// Returns the number of open contacts, `active[..n]` (the buffer is kept longer).
        fn detect / detect_avx2(&mut self, slab: &mut Vec<Contact>, active: &mut Vec<Active>)
            -> usize = detect_body
    }

    #[inline(always)]
    fn detect_body(&mut self, slab: &mut Vec<Contact>, active: &mut Vec<Active>) -> usize {
        let mut changes = std::mem::take(&mut self.changes);
        let planes = self.wall_planes();
        // Room for every candidate (six walls per apple and the neighbour list), so that the
        // walk writes into slices and calls nothing: a call, even a cold one, would make the
        // loop keep its floating-point values on the stack (no vector register survives one).
        make_room(
            active,
            &mut changes,
            6 * self.pos.len() + self.nlist.list.len(),
        );
        // 1. Overlaps and normals of every candidate, with no call that could change the arrays
        // it reads (so that their pointers and lengths stay in registers): the open contacts go
        // to `active`, the contacts that begin or end to `changes`.
        let (n_active, n_changes) = detect_overlaps(
            Walk {
                apples: 0..self.pos.len(),
                pos: &self.pos[..],
                radius: &self.radius,
                start: &self.nlist.start,
                list: &self.nlist.list,
                wall_mask: &self.wall_mask,
                walls: &self.walls,
                planes: &planes,
                wall_slot: &self.wall_slot,
                pair_slot: &self.pair_slot,
                pair_base: 0,
            },
            active,
            &mut changes,
        );
        // 2. The beginning and ending contacts, in walk order (19 % of the steps of signal3's
        // first seconds have any, 57 % of the bulk bin's), with their events (each change
        // notes the step's event count after it, see `events_before`).
        if n_changes > 0 {
            std::hint::cold_path();
            self.apply_changes(slab, &mut active[..n_active], &mut changes[..n_changes]);
        }
        self.changes = changes;
        n_active
    }

    /// Part 2 of [`World::detect_body`]: begin and end the contacts of `changes` in walk order,
    /// emitting their events, set the slots of the contacts that begin, and note in each
    /// change the number of events emitted up to it (see [`events_before`]).
    #[cold]
    #[inline(never)]
    fn apply_changes(
        &mut self,
        slab: &mut Vec<Contact>,
        active: &mut [Active],
        changes: &mut [Change],
    ) {
        let e0 = self.events.len();
        let wall_v = self.box_pose.wall_velocity();
        for ch in changes {
            let i = ch.i as usize;
            let ri = self.radius[i];
            let index = ch.index as usize;
            match (ch.open, ch.wall) {
                (false, true) => {
                    let sl = self.wall_slot[index];
                    self.close_slot(slab, sl);
                    self.wall_slot[index] = NONE;
                }
                (false, false) => {
                    let sl = self.pair_slot[index];
                    self.close_slot(slab, sl);
                    self.pair_slot[index] = NONE;
                }
                (true, true) => {
                    let w = self.walls[ch.other as usize];
                    let sl = self.open_wall(slab, (i, ri), w, ch.n, wall_v);
                    self.wall_slot[index] = sl;
                    active[ch.at as usize].slot = sl;
                }
                (true, false) => {
                    let j = ch.other as usize;
                    let rj = self.radius[j];
                    let sl = self.open_pair(slab, (i, ri), (j, rj), ch.n);
                    self.pair_slot[index] = sl;
                    active[ch.at as usize].slot = sl;
                }
            }
            ch.events_after = (self.events.len() - e0) as u32;
        }
    }

    with_avx2_clone! {
        /// Parts 2 and 3 of [`World::contact_pass`] over this step's `active` contacts (`e0`: the
        /// number of events before this step's Begin/End events).
        fn laws / laws_avx2(&mut self, slab: &mut [Contact], active: &[Active], e0: usize)
            -> Result<(), Instability> = laws_body
    }

    #[inline(always)]
    fn laws_body(
        &mut self,
        slab: &mut [Contact],
        active: &[Active],
        e0: usize,
    ) -> Result<(), Instability> {
        let n = self.pos.len();
        let wall_v = self.box_pose.wall_velocity();
        let ctx = LawCtx {
            dt: self.dt_s,
            time_s: self.time_s,
            settling: self.settling,
            hyst: self.hyst,
            cfg: &self.cfg,
            wall_v,
            kin: &self.kin[..n],
            quat: &self.quat[..n],
            inertia: &self.inertia[..n],
            mass: &self.mass[..n],
        };
        // Peaks and the first bad overlap are noted in the laws' loop and emitted after it
        // (which then needs no `&mut self`).
        let mut peaks = std::mem::take(&mut self.peak_at);
        peaks.clear();
        let mut bad: Option<usize> = None;
        let has_roll = has_rolling(&self.cfg);
        let sums = (&mut self.force[..n], &mut self.torque[..n]);
        let full = needs_full_law(&self.cfg);
        if plain_lanes(self.avx2, full) {
            // The plain laws four contacts at a time, with their accumulation in walk order
            // (the same bits as the loops below).
            // SAFETY: `avx2` is true only on a CPU with AVX2 (`World::set_avx2`).
            #[cfg(target_arch = "x86_64")]
            unsafe {
                avx2::laws::plain_laws(&ctx, slab, active, sums, &mut peaks, &mut bad)
            };
        } else {
            // First the spring rotations of all contacts (a short loop, so that their
            // divide–sqrt chains overlap), then the rest of each law with its accumulation,
            // in walk order.
            for a in active.iter() {
                law::rotate_spring(&mut slab[a.slot as usize].xi, a.n);
            }
            if full {
                serial_laws::<true>(&ctx, slab, active, sums, has_roll, &mut peaks, &mut bad);
            } else {
                serial_laws::<false>(&ctx, slab, active, sums, false, &mut peaks, &mut bad);
            }
        }
        // Begin/End events of this step go out in walk order with the peaks slotted in where
        // the serial walk meets them.
        if !peaks.is_empty() {
            let mut staged = std::mem::take(&mut self.staged);
            staged.clear();
            staged.extend(self.events.drain(e0..));
            let mut staged_it = staged.drain(..);
            let mut flushed = 0usize;
            for &k in &peaks {
                let a = &active[k as usize];
                let upto = events_before(a, &self.changes);
                self.events
                    .extend(staged_it.by_ref().take(upto.saturating_sub(flushed)));
                flushed = flushed.max(upto);
                let c = &slab[a.slot as usize];
                if let Some(s) = c.peaks.confirmed() {
                    self.peaks_emitted += 1;
                    self.events.push(peak_message(c, s, c.peaks.count - 1));
                }
            }
            self.events.extend(staged_it);
            self.staged = staged;
        }
        let err = bad.map(|k| {
            let a = &active[k];
            self.overlap_error(&slab[a.slot as usize], a)
        });
        self.peak_at = peaks;
        match err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// A new contact of the apple at index `i` with `other` (an apple by its index).
    fn new_contact(&mut self, i: usize, other: Body, params: ContactParams) -> Contact {
        let id = self.next_id;
        self.next_id += 1;
        self.contacts_begun += 1;
        let (apple, other) = (self.ids[i], self.id_body(other));
        fresh_contact(
            apple,
            other,
            contact_key(apple, other),
            id,
            params,
            self.time_s,
            self.settling,
        )
    }

    /// `b` with an apple's index turned into its id.
    fn id_body(&self, b: Body) -> Body {
        match b {
            Body::Apple(j) => Body::Apple(self.ids[j as usize]),
            w => w,
        }
    }

    /// End the serial pass's contact in slot `sl` (its End event emitted, the slot freed).
    /// Out of line and cold, like [`World::open_wall`] and [`World::open_pair`]: the walk of
    /// [`World::detect`] then keeps more of its values in registers (signal3: 20.6 k → 19.3 k
    /// instructions per step there).
    #[cold]
    #[inline(never)]
    fn close_slot(&mut self, slab: &[Contact], sl: u32) {
        self.end_contact(&slab[sl as usize], false);
        self.chunks[0].free.push(sl);
        self.open -= 1;
    }

    /// Begin the serial pass's contact of apple `i` (radius `ri`) with wall `w`; returns its
    /// slot.
    #[cold]
    #[inline(never)]
    fn open_wall(
        &mut self,
        slab: &mut Vec<Contact>,
        (i, ri): (usize, f64),
        w: WallName,
        n: V3,
        wall_v: V3,
    ) -> u32 {
        let c = self.begin_wall(i, ri, w, n, wall_v);
        self.alloc(slab, c)
    }

    /// Begin the serial pass's contact of apples `i` and `j` (with their radii); returns its
    /// slot.
    #[cold]
    #[inline(never)]
    fn open_pair(
        &mut self,
        slab: &mut Vec<Contact>,
        i: (usize, f64),
        j: (usize, f64),
        n: V3,
    ) -> u32 {
        let c = self.begin_pair(i, j, n);
        self.alloc(slab, c)
    }

    /// The contact of apple `i` (radius `ri`) with wall `w` that begins now, its Begin event
    /// emitted.
    fn begin_wall(&mut self, i: usize, ri: f64, w: WallName, n: V3, wall_v: V3) -> Contact {
        let (params, v0, vcl) = wall_onset(
            &self.cfg,
            &self.model,
            w,
            ri,
            self.mass[i],
            &self.kin[i],
            &self.quat[i],
            n,
            wall_v,
        );
        let c = self.new_contact(i, Body::Wall(w), params);
        self.events.push(begin_message(&c, v0, vcl));
        c
    }

    /// The contact of apples `i` and `j` (with their radii) that begins now, its Begin event
    /// emitted.
    fn begin_pair(&mut self, (i, ri): (usize, f64), (j, rj): (usize, f64), n: V3) -> Contact {
        let (params, v0, vcl) = pair_onset(
            &self.cfg,
            &self.model,
            (ri, self.mass[i], &self.kin[i], &self.quat[i]),
            (rj, self.mass[j], &self.kin[j], &self.quat[j]),
            n,
        );
        let c = self.new_contact(i, Body::Apple(j as u32), params);
        self.events.push(begin_message(&c, v0, vcl));
        c
    }

    /// The instability of an excessive (or non-finite) overlap of contact `c` at `a`.
    fn overlap_error(&self, c: &Contact, a: &Active) -> Instability {
        let i = self.ids[a.i as usize];
        let what = if a.j == NONE {
            let other = c.other;
            format!("apple {i} and wall {other:?}")
        } else {
            let j = self.ids[a.j as usize];
            format!("apples {i} and {j}")
        };
        Instability {
            what: format!(
                "{} overlaps by {:.3} mm (the apple's own part {:.3} mm), more than {} of the \
                 smaller radius",
                what,
                a.delta * 1e3,
                a.delta * c.params.apple_overlap_share * 1e3,
                self.cfg.max_overlap_fraction
            ),
        }
    }

    fn end_contact(&mut self, c: &Contact, open_at_end: bool) {
        self.peaks_emitted +=
            end_messages(c, self.hyst, self.time_s, open_at_end, &mut self.events);
    }

    /// End every open contact with `open_at_end = true` (end of the run), in the order of
    /// [`World::contacts`]. Returns how many.
    pub fn close_open_contacts(&mut self) -> u64 {
        let open = self.contacts();
        for c in &open {
            self.end_contact(c, true);
        }
        for ch in &mut self.chunks {
            ch.slab.clear();
            ch.free.clear();
        }
        self.wall_slot.iter_mut().for_each(|s| *s = NONE);
        self.pair_slot.iter_mut().for_each(|s| *s = NONE);
        self.open = 0;
        open.len() as u64
    }
}

/// The number of this step's Begin/End events before `a` in walk order (its own Begin
/// included), from this step's `changes` (carried out: each notes the events up to it).
#[inline]
fn events_before(a: &Active, changes: &[Change]) -> usize {
    match a.ev {
        0 => 0,
        k => changes[k as usize - 1].events_after as usize,
    }
}

/// Size the detection's buffers for `room` candidates (they only grow).
fn make_room(active: &mut Vec<Active>, changes: &mut Vec<Change>, room: usize) {
    if active.len() < room {
        active.resize(room, Active::EMPTY);
    }
    if changes.len() < room {
        changes.resize(room, Change::EMPTY);
    }
}

/// A contact of a detection that begins or ends at this step (see
/// [`World::detect_body`]).
#[derive(Debug, Clone, Copy)]
struct Change {
    /// Number of open contacts in `active` before it (a contact that begins is `active[at]`).
    at: u32,
    /// The contact begins (else it ends).
    open: bool,
    /// With a wall (else with an apple).
    wall: bool,
    /// Its index in `wall_slot` or `pair_slot`.
    index: u32,
    /// The apple.
    i: u32,
    /// The wall's index in `World::walls`, or the other apple.
    other: u32,
    /// Unit normal from the other body into the apple (a contact that begins).
    n: V3,
    /// Once carried out: the number of this step's events up to and including its own.
    events_after: u32,
}

impl Change {
    /// A contact of apple `i` with wall number `w` (in `World::walls`) that begins (`open`)
    /// or ends, met after `at` open contacts; `index` into `wall_slot`.
    #[inline(always)]
    fn wall(at: usize, open: bool, index: usize, i: usize, w: usize, n: V3) -> Self {
        Change {
            at: at as u32,
            open,
            wall: true,
            index: index as u32,
            i: i as u32,
            other: w as u32,
            n,
            events_after: 0,
        }
    }

    /// A contact of apples `i` and `j` that begins (`open`) or ends, met after `at` open
    /// contacts; `index` into `pair_slot`.
    #[inline(always)]
    fn pair(at: usize, open: bool, index: usize, i: usize, j: usize, n: V3) -> Self {
        Change {
            at: at as u32,
            open,
            wall: false,
            index: index as u32,
            i: i as u32,
            other: j as u32,
            n,
            events_after: 0,
        }
    }

    /// A placeholder (buffers are sized before they are filled).
    const EMPTY: Change = Change {
        at: 0,
        open: false,
        wall: false,
        index: 0,
        i: 0,
        other: 0,
        n: V3::new(0.0, 0.0, 0.0),
        events_after: 0,
    };
}

/// What the first part of a detection reads (see [`detect_overlaps`]): the apples `apples`
/// (all of them, or one chunk's), with `wall_slot` indexed from the first of them
/// (6 · (i − `apples.start`) + wall) and `pair_slot` from the neighbour-list index `pair_base`.
struct Walk<'a, P: At<V3> + ?Sized> {
    apples: std::ops::Range<usize>,
    pos: &'a P,
    radius: &'a [f64],
    start: &'a [u32],
    list: &'a [u32],
    wall_mask: &'a [u8],
    walls: &'a [WallName],
    planes: &'a [(V3, f64); 6],
    wall_slot: &'a [u32],
    pair_slot: &'a [u32],
    pair_base: usize,
}

/// The first part of a detection (serial, or of one chunk), in walk order: every open contact
/// goes to `active` (a contact that begins with no slot yet), every contact that
/// begins or ends to `changes`; returns how many of each (both slices must have room for every
/// candidate). It calls nothing that could change what it reads, so the pointers and lengths
/// stay in registers, and nothing at all (even in its cold branches): no vector register
/// survives a call, so a call in the loop would keep its floating-point values on the stack.
#[inline(always)]
fn detect_overlaps<P: At<V3> + ?Sized>(
    w: Walk<P>,
    active: &mut [Active],
    changes: &mut [Change],
) -> (usize, usize) {
    let (mut na, mut nc) = (0usize, 0usize);
    let lo = w.apples.start;
    for i in w.apples {
        let xi = *w.pos.at(i);
        let ri = w.radius[i];
        // Only the walls the apple can reach before the next rebuild (see `wall_mask`), in
        // ascending wall order.
        let mut mask = w.wall_mask[i];
        while mask != 0 {
            let wi = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            // Plane n·x = offset, n pointing into the box.
            let (n, offset) = w.planes[wi];
            let delta = ri - (n.dot(&xi) - offset);
            let si = 6 * (i - lo) + wall_index(w.walls[wi]) as usize;
            let sl = w.wall_slot[si];
            if delta <= 0.0 {
                if sl != NONE {
                    std::hint::cold_path();
                    changes[nc] = Change::wall(na, false, si, i, wi, n);
                    nc += 1;
                }
                continue;
            }
            if sl == NONE {
                std::hint::cold_path();
                changes[nc] = Change::wall(na, true, si, i, wi, n);
                nc += 1;
            }
            active[na] = Active {
                slot: sl,
                i: i as u32,
                j: NONE,
                ev: nc as u32,
                delta,
                n,
            };
            na += 1;
        }
        let (s, e) = (w.start[i] as usize, w.start[i + 1] as usize);
        let pb = w.pair_base;
        // One index over the apple's part of the list and of the slots (equal lengths,
        // asserted, so one bound check): 5 % fewer instructions in the detection than the
        // zipped and enumerated iterators, which kept three counters.
        let (list, slots) = (&w.list[s..e], &w.pair_slot[s - pb..e - pb]);
        assert!(slots.len() == list.len());
        #[allow(clippy::needless_range_loop)]
        for k in 0..list.len() {
            let (j, slot) = (list[k] as usize, slots[k]);
            let d = xi - w.pos.at(j);
            let sum = ri + w.radius[j];
            let d2 = d.norm_squared();
            if d2 >= sum * sum {
                if slot != NONE {
                    std::hint::cold_path();
                    changes[nc] = Change::pair(na, false, s - pb + k, i, j, V3::zeros());
                    nc += 1;
                }
                continue;
            }
            let dist = d2.sqrt();
            let delta = sum - dist;
            let n = d * (1.0 / dist);
            if slot == NONE {
                std::hint::cold_path();
                changes[nc] = Change::pair(na, true, s - pb + k, i, j, n);
                nc += 1;
            }
            active[na] = Active {
                slot,
                i: i as u32,
                j: j as u32,
                ev: nc as u32,
                delta,
                n,
            };
            na += 1;
        }
    }
    (na, nc)
}

/// [`Contact::key`] of a contact of apple `apple` (an id) with `other` (an apple by its id).
fn contact_key(apple: u32, other: Body) -> u64 {
    let low = match other {
        Body::Wall(w) => wall_index(w),
        Body::Apple(j) => 8 + j as u64,
    };
    ((apple as u64) << 32) | low
}

/// A new contact's state (nothing accumulated yet).
fn fresh_contact(
    apple: u32,
    other: Body,
    key: u64,
    id: u64,
    params: ContactParams,
    time_s: f64,
    settling: bool,
) -> Contact {
    Contact {
        key,
        apple,
        other,
        id,
        params,
        xi: V3::zeros(),
        begin_s: time_s,
        settling,
        flipped: false,
        stats: ContactStats::default(),
        peaks: PeakTracker::default(),
        plastic: PlasticState::default(),
        rolling: RollingState::default(),
    }
}

/// Parameters, impact speed v₀ and clamped speed of a new contact of apple (radius `ri`, mass
/// `mi`, predicted velocities `k`, orientation `q`) with wall `w` along normal `n`.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn wall_onset(
    cfg: &ContactConfig,
    model: &ContactModel,
    w: WallName,
    ri: f64,
    mi: f64,
    k: &Kin,
    q: &Quat,
    n: V3,
    wall_v: V3,
) -> (ContactParams, f64, f64) {
    let vc = k.v + k.w.cross(&(n * (-ri))) - wall_v;
    let v0 = -vc.dot(&n);
    let vcl = law::clamp_speed(cfg, v0);
    let side = Side::pick(cfg.side, inverse_rotate(q, -n).z);
    let params = match model.walls[wall_index(w) as usize] {
        WallModel::Rigid {
            restitution_damping_time_s,
        } => {
            let p = law::apple_wall_params(cfg, side, vcl, ri, mi);
            match restitution_damping_time_s {
                Some(a) => p.with_damping_time(a),
                None => p,
            }
        }
        WallModel::Elastic(ew) => law::apple_elastic_wall_params(cfg, side, vcl, ri, mi, &ew),
    };
    (params, v0, vcl)
}

/// [`wall_onset`] for a new contact of apples i and j, each given as (radius, mass, predicted
/// velocities, orientation); `n` points from j into i.
#[inline(never)]
fn pair_onset(
    cfg: &ContactConfig,
    model: &ContactModel,
    (ri, mi, ki, qi): (f64, f64, &Kin, &Quat),
    (rj, mj, kj, qj): (f64, f64, &Kin, &Quat),
    n: V3,
) -> (ContactParams, f64, f64) {
    let vc = (ki.v + ki.w.cross(&(n * (-ri)))) - (kj.v + kj.w.cross(&(n * rj)));
    let v0 = -vc.dot(&n);
    let vcl = law::clamp_speed(cfg, v0);
    let s1 = Side::pick(cfg.side, inverse_rotate(qi, -n).z);
    let s2 = Side::pick(cfg.side, inverse_rotate(qj, n).z);
    let mut params = law::apple_apple_params(cfg, s1, s2, vcl, ri, mi, rj, mj);
    if let Some(a) = model.apple_apple_damping_time_s {
        params = params.with_damping_time(a);
    }
    (params, v0, vcl)
}

/// The ContactBegin message of `c`.
fn begin_message(c: &Contact, v0: f64, v_clamped: f64) -> LogMessage {
    LogMessage::Begin(v1::ContactBegin {
        contact_id: c.id,
        time_s: c.begin_s,
        apple_id: c.apple,
        other: Some(c.other.to_msg()),
        impact_speed_m_per_s: v0,
        impact_speed_clamped_m_per_s: v_clamped,
        k_n_per_m1_5: c.params.normal.k,
        c_kg_per_m0_5_s: c.params.normal.c,
        settling: c.settling,
        effective_radius_m: c.params.r_star_m,
        effective_mass_kg: c.params.m_star_kg,
    })
}

/// The ContactPeak message of peak `index` of `c` at sample `s`.
fn peak_message(c: &Contact, s: &PeakSample, index: u32) -> LogMessage {
    let p = inverse_rotate(&s.q_apple, -s.normal);
    let other_point = match c.other {
        Body::Apple(_) => {
            let q = inverse_rotate(&s.q_other, s.normal);
            Some(v1::Vec3 {
                x: q.x,
                y: q.y,
                z: q.z,
            })
        }
        Body::Wall(_) => None,
    };
    LogMessage::Peak(v1::ContactPeak {
        contact_id: c.id,
        time_s: s.time_s,
        apple_id: c.apple,
        other: Some(c.other.to_msg()),
        force_n: s.force_n,
        overlap_m: s.overlap_m,
        point_body_unit: Some(v1::Vec3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }),
        other_point_body_unit: other_point,
        settling: s.settling,
        peak_index: index,
        effective_radius_m: c.params.r_star_m,
    })
}

/// The messages of the end of `c` at `time_s` (its last peak, if the tracker still holds one,
/// then the ContactEnd) pushed to `out`; returns the number of peaks (0 or 1).
fn end_messages(
    c: &Contact,
    hyst: Hysteresis,
    time_s: f64,
    open_at_end: bool,
    out: &mut Vec<LogMessage>,
) -> u64 {
    let mut c = *c;
    let mut peaks = 0;
    if let Some(s) = c.peaks.finish(hyst) {
        out.push(peak_message(&c, &s, c.peaks.count - 1));
        peaks = 1;
    }
    out.push(LogMessage::End(v1::ContactEnd {
        contact_id: c.id,
        time_s,
        apple_id: c.apple,
        other: Some(c.other.to_msg()),
        duration_s: time_s - c.begin_s,
        max_force_n: c.stats.max_force_n,
        normal_impulse_n_s: c.stats.impulse_n_s,
        max_overlap_m: c.stats.max_overlap_m,
        dissipated_energy_j: c.stats.dissipated_j,
        plastic_work_j: match c.params.plastic {
            Some(tp) => c.plastic.plastic_work(&tp),
            None => 0.0,
        },
        settling: c.settling,
        open_at_end,
        peak_count: c.peaks.count,
    }));
    peaks
}

/// The world's own thread pool. A clone of the world gets none and builds its own on its first
/// parallel step, so that two worlds never share the threads that wait for each other at the
/// step's barriers.
#[derive(Debug, Default)]
struct PoolCell(Option<std::sync::Arc<rayon::ThreadPool>>);

impl Clone for PoolCell {
    fn clone(&self) -> Self {
        PoolCell(None)
    }
}

/// Indexed read access to per-apple values: one slice (serial) or the per-thread parts of the
/// parallel step.
trait At<T> {
    fn at(&self, j: usize) -> &T;
}

impl<T> At<T> for [T] {
    #[inline(always)]
    fn at(&self, j: usize) -> &T {
        &self[j]
    }
}
