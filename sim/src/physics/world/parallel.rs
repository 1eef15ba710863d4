//! The parallel step: the chunks of apples and their contacts, the spin barrier, the
//! rebuild's split work and the phases of [`World::region`] (see the parent module's
//! documentation, "Threads").

use super::*;

/// Contacts of one chunk of apples and the scratch of its thread in the parallel step.
#[derive(Debug, Clone, Default)]
pub(super) struct Chunk {
    /// Contact states; a contact lives in the chunk of its first apple.
    pub(super) slab: Vec<Contact>,
    /// Free slots of `slab`.
    pub(super) free: Vec<u32>,
    /// The previous slab's buffer, reused by [`World::compact_slabs`].
    spare: Vec<Contact>,
    /// This step's open contacts of the chunk's apples, in walk order: `active[..n_active]`
    /// (the buffer has room for every candidate).
    active: Vec<Active>,
    /// See `active`.
    n_active: usize,
    /// Scratch of the detection: the contacts that begin or end this step, in walk order
    /// (each notes the chunk's event count after it, see [`events_before`]).
    changes: Vec<Change>,
    /// This step's messages of the chunk's apples, in walk order (Begin ids not yet set).
    events: Vec<LogMessage>,
    staged: Vec<LogMessage>,
    /// Slots of the contacts begun this step, in walk order.
    begins: Vec<u32>,
    /// Indices into `active` of this step's confirmed peaks.
    peaks: Vec<u32>,
    /// This step's deferred force and torque terms of the chunk's [`World::inbound`] apples,
    /// in walk order.
    out: Vec<Out>,
    /// Index into `active` of the first excessive overlap of this step.
    bad: Option<usize>,
    /// Contacts opened and closed, and Peak messages sent, in this parallel region.
    opened: usize,
    closed: usize,
    peak_msgs: u64,
    /// Sum of the position components of the chunk's apples (finiteness test).
    pos_sum: f64,
    /// Sum of m·v² + I·ω² of the chunk's apples (finiteness test only: the kinetic energy
    /// itself is summed in apple order, [`World::kinetic_energy_j`]).
    ke_sum: f64,
}

impl Chunk {
    /// Make the chunk equal to a new one (`Chunk::default()`) but keep its buffers.
    fn empty(&mut self) {
        // Every field by name, so that a new field cannot be left out.
        let Chunk {
            slab,
            free,
            spare,
            active,
            n_active,
            changes,
            events,
            staged,
            begins,
            peaks,
            out,
            bad,
            opened,
            closed,
            peak_msgs,
            pos_sum,
            ke_sum,
        } = self;
        slab.clear();
        spare.clear();
        events.clear();
        staged.clear();
        free.clear();
        active.clear();
        changes.clear();
        begins.clear();
        peaks.clear();
        out.clear();
        *n_active = 0;
        *bad = None;
        (*opened, *closed, *peak_msgs) = (0, 0, 0);
        (*pos_sum, *ke_sum) = (0.0, 0.0);
    }

    fn alloc(&mut self, c: Contact) -> u32 {
        self.opened += 1;
        self.store(c)
    }

    /// End the contact in slot `sl` (its last peak and its End into `events`, in walk order)
    /// and free the slot.
    #[inline(always)]
    fn close(&mut self, sl: u32, hyst: Hysteresis, time_s: f64) {
        end_messages(
            &self.slab[sl as usize],
            hyst,
            time_s,
            false,
            &mut self.events,
        );
        self.free.push(sl);
        self.closed += 1;
    }

    /// Put `c` into a free slot (or a new one) and return the slot.
    pub(super) fn store(&mut self, c: Contact) -> u32 {
        match self.free.pop() {
            Some(sl) => {
                self.slab[sl as usize] = c;
                sl
            }
            None => {
                self.slab.push(c);
                (self.slab.len() - 1) as u32
            }
        }
    }
}

/// What the other apple of a contact gets when it is in a later chunk (see [`Out`]).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Cross {
    f: V3,
    tj: V3,
    j: u32,
}

/// One force and torque term of an apple whose sums wait for the other threads (an
/// [`World::inbound`] apple), added in the force-sum phase after the terms of earlier chunks.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Out {
    /// The apple, counted from the chunk's first.
    x: u32,
    /// What its force gets added (N): the contact's force, negated for the other apple.
    f: V3,
    /// What its torque gets added (N m), the term of the serial accumulation.
    t: V3,
}

/// An array read through the per-chunk parts it is split into (`starts[c]` is the first index
/// of part c), with one part, that of the reading thread's own chunk, looked up first: nearly
/// every apple a chunk's contacts touch is its own, and a part search per lookup was a fifth
/// of the parallel contact law's instructions.
pub(super) struct Parts<'a, T> {
    starts: &'a [usize],
    parts: Vec<&'a [T]>,
    /// First index of the own part, and the part.
    home_start: usize,
    home: &'a [T],
}

impl<'a, T> Parts<'a, T> {
    /// The parts `parts` of an array split at `starts`, part `home` looked up first.
    fn new(starts: &'a [usize], parts: Vec<&'a [T]>, home: usize) -> Self {
        Parts {
            starts,
            home_start: starts[home],
            home: parts[home],
            parts,
        }
    }

    /// Element `j` from whichever part holds it.
    #[cold]
    #[inline(never)]
    fn search(&self, j: usize) -> &T {
        let mut c = self.parts.len() - 1;
        while self.starts[c] > j {
            c -= 1;
        }
        &self.parts[c][j - self.starts[c]]
    }
}

impl<T> At<T> for Parts<'_, T> {
    #[inline(always)]
    fn at(&self, j: usize) -> &T {
        // An index below the own part wraps around to a large offset and fails `get` too.
        match self.home.get(j.wrapping_sub(self.home_start)) {
            Some(x) => x,
            None => self.search(j),
        }
    }
}

/// Split `v` at the ascending offsets `cuts` (first 0, last `v.len()`) into `cuts.len() − 1`
/// consecutive parts.
pub(super) fn split_parts<'a, T>(mut v: &'a mut [T], cuts: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(cuts.len().saturating_sub(1));
    for w in cuts.windows(2) {
        let (a, b) = std::mem::take(&mut v).split_at_mut(w[1] - w[0]);
        out.push(a);
        v = b;
    }
    out
}

/// A barrier for the threads of one parallel step: spins (the waits are a few microseconds),
/// then yields. If a thread panics inside the step the others panic at the barrier instead of
/// waiting for ever.
struct SpinBarrier {
    threads: usize,
    count: std::sync::atomic::AtomicUsize,
    generation: std::sync::atomic::AtomicUsize,
    poisoned: std::sync::atomic::AtomicBool,
}

impl SpinBarrier {
    fn new(threads: usize) -> Self {
        SpinBarrier {
            threads,
            count: 0.into(),
            generation: 0.into(),
            poisoned: false.into(),
        }
    }

    fn wait(&self) {
        use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed, Release};
        let g = self.generation.load(Acquire);
        if self.count.fetch_add(1, AcqRel) + 1 == self.threads {
            self.count.store(0, Relaxed);
            self.generation.store(g + 1, Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Acquire) == g {
            if self.poisoned.load(Relaxed) {
                panic!("another thread of the parallel step panicked");
            }
            if spins < 1 << 10 {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// Marks the barrier poisoned when its thread unwinds.
struct PoisonOnPanic<'a>(&'a SpinBarrier);

impl Drop for PoisonOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0
                .poisoned
                .store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

/// What one thread of the parallel step owns: the entries of its chunk's apples.
struct Own<'a> {
    force: &'a mut [V3],
    torque: &'a mut [V3],
    vel: &'a mut [V3],
    omega: &'a mut [V3],
    wall_slot: &'a mut [u32],
    ke_of: &'a mut [f64],
    ch: &'a mut Chunk,
}

/// What every thread of the parallel step reads.
pub(super) struct Shared<'a> {
    bounds: &'a [usize],
    /// First neighbour-list index of each chunk (`nlist.start[bounds[c]]`).
    pbase: &'a [usize],
    radius: &'a [f64],
    mass: &'a [f64],
    inertia: &'a [f64],
    inert: &'a [Inert],
    pos_at_build: &'a [V3],
    wall_mask: &'a [u8],
    walls: &'a [WallName],
    start: &'a [u32],
    list: &'a [u32],
    cfg: &'a ContactConfig,
    model: &'a ContactModel,
    hyst: Hysteresis,
    dt: f64,
    settling: bool,
    has_roll: bool,
    need_rebuild: bool,
    /// See [`World::next_reorder_s`]: a step at or after it rebuilds (and renumbers).
    reorder_at: f64,
    /// See [`World::inbound`].
    inbound: &'a [bool],
    /// See [`World::avx2`]: the chunks' plain laws run four contacts at a time.
    avx2: bool,
    /// See [`World::ids`].
    ids: &'a [u32],
}

type Lock<'a, T> = std::sync::RwLock<&'a mut [T]>;

/// A lock per part.
fn locks<T>(parts: Vec<&mut [T]>) -> Vec<Lock<'_, T>> {
    parts.into_iter().map(std::sync::RwLock::new).collect()
}

/// Read guards of every chunk's part of an array.
fn read_all<'g, T>(locks: &'g [Lock<'_, T>]) -> Vec<std::sync::RwLockReadGuard<'g, &'g mut [T]>> {
    locks
        .iter()
        .map(|l| l.read().unwrap_or_else(|e| e.into_inner()))
        .collect()
}

impl World {
    /// The chunk that holds the contacts of apple `i`.
    pub(super) fn chunk_of(&self, i: usize) -> usize {
        let mut c = self.chunks.len() - 1;
        while self.bounds[c] > i {
            c -= 1;
        }
        c
    }

    /// Split the apples into `t` chunks of (nearly) equal size and move every open contact to
    /// the slab of its apple's chunk (slots change; nothing else does).
    pub(super) fn repartition(&mut self, t: usize) {
        let n = self.len();
        let t = t.max(1);
        if self.chunks.len() == t {
            return;
        }
        let bounds: Vec<usize> = (0..=t).map(|c| n * c / t).collect();
        let mut old = std::mem::take(&mut self.chunks);
        let old_bounds = std::mem::replace(&mut self.bounds, bounds);
        let mut new: Vec<CachePadded<Chunk>> = (0..t)
            .map(|_| self.idle_chunks.pop().unwrap_or_default())
            .collect();
        let built = self.nlist.start.len() == n + 1;
        let (mut oc, mut nc) = (0, 0);
        for i in 0..n {
            while old_bounds[oc + 1] <= i {
                oc += 1;
            }
            while self.bounds[nc + 1] <= i {
                nc += 1;
            }
            let mut move_slot = |sl: &mut u32| {
                if *sl != NONE {
                    *sl = new[nc].store(old[oc].slab[*sl as usize]);
                }
            };
            for sl in &mut self.wall_slot[6 * i..6 * i + 6] {
                move_slot(sl);
            }
            if built {
                let (a, b) = (
                    self.nlist.start[i] as usize,
                    self.nlist.start[i + 1] as usize,
                );
                for sl in &mut self.pair_slot[a..b] {
                    move_slot(sl);
                }
            }
        }
        self.chunks = new;
        for c in &mut old {
            c.empty();
        }
        self.idle_chunks.append(&mut old);
        self.mark_inbound();
    }

    /// Renumber the slots of every chunk's open contacts: first its wall contacts (apple by
    /// apple, walls in index order), then its pair contacts (in list order). The contact laws
    /// walk apple by apple, each apple's walls then its pairs, so they then read the wall
    /// states and the pair states as two streams in memory order, instead of at slots
    /// scattered over the slab by the free list. Slots decide only where a state is stored,
    /// never the results.
    pub(super) fn compact_slabs(&mut self) {
        let n = self.len();
        if self.nlist.start.len() != n + 1 {
            return;
        }
        for c in 0..self.chunks.len() {
            let (lo, hi) = (self.bounds[c], self.bounds[c + 1]);
            let (a, b) = (self.nlist.start[lo] as usize, self.nlist.start[hi] as usize);
            compact_chunk(
                &mut self.chunks[c],
                &mut self.wall_slot[6 * lo..6 * hi],
                &mut self.pair_slot[a..b],
            );
        }
    }

    /// Mark the apples that a neighbour-list pair (i, x) with i in an earlier chunk reaches.
    /// Only their force and torque sums have to wait for the other threads (the terms of the
    /// earlier chunks come first in the serial order); the contact laws add every other
    /// apple's terms at once. Called when the chunks or the list change.
    fn mark_inbound(&mut self) {
        let n = self.len();
        self.inbound.clear();
        self.inbound.resize(n, false);
        if self.nlist.start.len() != n + 1 {
            return;
        }
        for c in 0..self.chunks.len() {
            let (lo, hi) = (self.bounds[c], self.bounds[c + 1]);
            let (a, b) = (self.nlist.start[lo] as usize, self.nlist.start[hi] as usize);
            for &j in &self.nlist.list[a..b] {
                if j as usize >= hi {
                    self.inbound[j as usize] = true;
                }
            }
        }
    }

    /// Move the chunk bounds so that the chunks have about equal work ([`WEIGHT_APPLE`] per
    /// apple plus [`WEIGHT_CONTACT`] per open contact it holds). Only the
    /// contacts of apples that change chunk move; nothing is done while the largest chunk is
    /// within 2 % of the ideal.
    fn rebalance(&mut self) {
        let n = self.len();
        let t = self.chunks.len();
        if t < 2 || self.nlist.start.len() != n + 1 {
            return;
        }
        self.weight.clear();
        let mut total = 0u64;
        for i in 0..n {
            let (a, b) = (
                self.nlist.start[i] as usize,
                self.nlist.start[i + 1] as usize,
            );
            let open = self.wall_slot[6 * i..6 * i + 6]
                .iter()
                .chain(&self.pair_slot[a..b])
                .filter(|&&s| s != NONE)
                .count() as u64;
            let w = WEIGHT_APPLE + WEIGHT_CONTACT * open;
            total += w;
            self.weight.push(total);
        }
        // weight[i] is now the cumulative weight of apples 0..=i.
        let chunk_w = |b: &[usize], c: usize| -> u64 {
            let hi = if b[c + 1] == 0 {
                0
            } else {
                self.weight[b[c + 1] - 1]
            };
            let lo = if b[c] == 0 { 0 } else { self.weight[b[c] - 1] };
            hi - lo
        };
        let ideal = total.div_ceil(t as u64);
        let worst = (0..t).map(|c| chunk_w(&self.bounds, c)).max().unwrap_or(0);
        if worst * 100 <= ideal * 102 {
            return;
        }
        let mut bounds = vec![0usize; t + 1];
        bounds[t] = n;
        for (c, b) in bounds.iter_mut().enumerate().take(t).skip(1) {
            let target = total * c as u64 / t as u64;
            *b = self.weight.partition_point(|&w| w <= target);
        }
        for c in 1..=t {
            bounds[c] = bounds[c].max(bounds[c - 1]);
        }
        let old_bounds = std::mem::replace(&mut self.bounds, bounds);
        let (mut oc, mut nc) = (0, 0);
        for i in 0..n {
            while old_bounds[oc + 1] <= i {
                oc += 1;
            }
            while self.bounds[nc + 1] <= i {
                nc += 1;
            }
            if oc == nc {
                continue;
            }
            let (a, b) = (
                self.nlist.start[i] as usize,
                self.nlist.start[i + 1] as usize,
            );
            let slots = self.wall_slot[6 * i..6 * i + 6]
                .iter_mut()
                .chain(self.pair_slot[a..b].iter_mut());
            for sl in slots {
                if *sl != NONE {
                    let c = self.chunks[oc].slab[*sl as usize];
                    self.chunks[oc].free.push(*sl);
                    *sl = self.chunks[nc].store(c);
                }
            }
        }
    }

    /// `k` steps on `t` threads (see the module documentation): one rayon scope from
    /// neighbour-list rebuild to rebuild, each thread working on its chunk of apples with spin
    /// barriers between the phases of each step (see [`World::region`]).
    pub(super) fn steps_parallel(
        &mut self,
        k: u64,
        pool: &rayon::ThreadPool,
        t: usize,
        inside: bool,
    ) -> Result<(), Instability> {
        self.repartition(t);
        let mut par_steps = std::mem::take(&mut self.par_steps);
        par_steps.clear();
        let s0 = self.steps;
        par_steps.extend((0..k).map(|j| {
            let clock = self.clock_after(s0 + j);
            ParStep {
                clock,
                planes: self.wall_planes_at(clock.pose),
            }
        }));
        let mut res = Ok(());
        let (mut s, mut k1) = (0, true);
        while s < par_steps.len() {
            let stop = self.region(&par_steps[s..], k1, pool, inside);
            match stop {
                Stop::Done => {
                    self.set_clock(&par_steps[par_steps.len() - 1].clock);
                    s = par_steps.len();
                }
                Stop::Rebuild(j) => {
                    // Step s + j has had its first half kick and drift.
                    self.set_clock(&par_steps[s + j].clock);
                    self.rebuild_neighbours(Some((pool, t)));
                    self.rebalance();
                    self.mark_inbound();
                    (s, k1) = (s + j, false);
                }
                Stop::Check(j) => {
                    self.set_clock(&par_steps[s + j].clock);
                    if let Err(e) = self.parallel_step_result() {
                        res = Err(e);
                        break;
                    }
                    (s, k1) = (s + j + 1, true);
                }
            }
        }
        // The kinetic energy is summed in apple order only when asked for
        // ([`World::kinetic_energy_j`]); the chunks' own sums serve the finiteness test.
        self.kinetic_energy = None;
        self.par_steps = par_steps;
        res
    }

    /// The outcome of the parallel step just done (the serial step's [`World::finish_step`]):
    /// the first excessive overlap in walk order, else a non-finite apple.
    fn parallel_step_result(&mut self) -> Result<(), Instability> {
        let mut pos_sum = 0.0;
        let mut ke = 0.0;
        let mut bad = None;
        for (c, ch) in self.chunks.iter().enumerate() {
            pos_sum += ch.pos_sum;
            ke += ch.ke_sum;
            if bad.is_none() {
                bad = ch.bad.map(|k| (c, k));
            }
        }
        let res = match bad {
            Some((c, k)) => {
                let a = self.chunks[c].active[k];
                Err(self.overlap_error(&self.chunks[c].slab[a.slot as usize], &a))
            }
            None => Ok(()),
        };
        self.finish_step(ke, pos_sum, res)
    }

    /// One parallel region over the steps of `par_steps`: chunk 0 on this thread and the others
    /// on `pool` (or, `inside` the pool, all on the pool's threads). Unless `k1`, each thread
    /// first compacts its chunk's slab ([`World::compact_slabs`]). Each step: the first
    /// half kick and drift of each chunk (skipped for the first step unless `k1`: it was done
    /// before a rebuild), a barrier, and the region ends if the neighbour list must be rebuilt
    /// ([`Stop::Rebuild`]); detection and contact laws of each chunk, a barrier; contact ids,
    /// each apple's force sum and second half kick, a barrier; then thread 0 moves the step's
    /// messages, chunk after chunk, to [`World::events`], and the region ends if a chunk had an
    /// excessive overlap or non-finite sums ([`Stop::Check`]).
    fn region(
        &mut self,
        par_steps: &[ParStep],
        k1: bool,
        pool: &rayon::ThreadPool,
        inside: bool,
    ) -> Stop {
        use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
        use std::sync::{Mutex, RwLock};
        let n = self.pos.len();
        let t = self.chunks.len();
        let built = self.nlist.start.len() == n + 1;
        let pbase: Vec<usize> = self
            .bounds
            .iter()
            .map(|&b| {
                if built {
                    self.nlist.start[b] as usize
                } else {
                    0
                }
            })
            .collect();
        let wall_cuts: Vec<usize> = self.bounds.iter().map(|&b| 6 * b).collect();
        let base = self.kick_base();
        let hdt = base.hdt();
        let next_id0 = self.next_id;
        self.ke_of.resize(n, 0.0);
        self.crosses.resize_with(t, CachePadded::default);
        for ch in self.chunks.iter_mut() {
            ch.opened = 0;
            ch.closed = 0;
            ch.peak_msgs = 0;
        }
        let World {
            pos,
            quat,
            kin,
            force,
            torque,
            vel,
            omega,
            ke_of,
            wall_slot,
            pair_slot,
            chunks,
            crosses,
            radius,
            mass,
            inertia,
            inert,
            pos_at_build,
            nlist,
            wall_mask,
            walls,
            cfg,
            model,
            hyst,
            settling,
            need_rebuild,
            next_reorder_s,
            bounds,
            inbound,
            events,
            avx2,
            ids,
            ..
        } = self;
        let bounds: &[usize] = bounds;
        let sh = Shared {
            bounds,
            pbase: &pbase,
            radius,
            mass,
            inertia,
            inert,
            pos_at_build,
            wall_mask,
            walls,
            start: &nlist.start,
            list: &nlist.list,
            cfg,
            model,
            hyst: *hyst,
            dt: base.dt,
            settling: *settling,
            has_roll: has_rolling(cfg),
            need_rebuild: *need_rebuild,
            reorder_at: *next_reorder_s,
            inbound,
            avx2: *avx2,
            ids,
        };
        let pos_l: Vec<Lock<V3>> = locks(split_parts(&mut pos[..n], bounds));
        let quat_l: Vec<Lock<Quat>> = locks(split_parts(&mut quat[..n], bounds));
        let kin_l: Vec<Lock<Kin>> = locks(split_parts(&mut kin[..n], bounds));
        let pair_l: Vec<Lock<u32>> = locks(split_parts(&mut pair_slot[..], &pbase));
        let cross_l: Vec<RwLock<&mut Vec<Cross>>> =
            crosses.iter_mut().map(|c| RwLock::new(&mut **c)).collect();
        // Padded like the chunks: each thread locks its own entry.
        let own: Vec<CachePadded<Mutex<Own>>> = split_parts(&mut force[..n], bounds)
            .into_iter()
            .zip(split_parts(&mut torque[..n], bounds))
            .zip(split_parts(&mut vel[..n], bounds))
            .zip(split_parts(&mut omega[..n], bounds))
            .zip(split_parts(&mut wall_slot[..6 * n], &wall_cuts))
            .zip(split_parts(&mut ke_of[..n], bounds))
            .zip(chunks.iter_mut())
            .map(
                |((((((force, torque), vel), omega), wall_slot), ke_of), ch)| {
                    CachePadded::new(Mutex::new(Own {
                        force,
                        torque,
                        vel,
                        omega,
                        wall_slot,
                        ke_of,
                        ch,
                    }))
                },
            )
            .collect();
        // What each chunk tells the others at a barrier: its number of contacts begun (before
        // the second barrier), whether it has an excessive overlap and its two sums (before
        // the third), and the step's messages (before the third, for thread 0).
        let begun: Vec<CachePadded<AtomicUsize>> = (0..t).map(|_| Default::default()).collect();
        let told: Vec<CachePadded<(AtomicBool, AtomicU64, AtomicU64)>> =
            (0..t).map(|_| Default::default()).collect();
        let outbox: Vec<CachePadded<Mutex<Vec<LogMessage>>>> =
            (0..t).map(|_| Default::default()).collect();
        let sink: Mutex<&mut Vec<LogMessage>> = Mutex::new(events);
        let barrier = SpinBarrier::new(t);
        let moved = AtomicBool::new(false);
        let work = |tid: usize| -> (Stop, u64) {
            let _poison = PoisonOnPanic(&barrier);
            let mut me = own[tid].lock().unwrap_or_else(|e| e.into_inner());
            let me = &mut *me;
            let (lo, hi) = (sh.bounds[tid], sh.bounds[tid + 1]);
            let mut next_id = next_id0;
            if !k1 {
                // Right after a rebuild (see [`World::rebuild_neighbours`]).
                let mut ps = pair_l[tid].write().unwrap_or_else(|e| e.into_inner());
                compact_chunk(me.ch, me.wall_slot, &mut ps);
            }
            for (s, st) in par_steps.iter().enumerate() {
                if k1 || s > 0 {
                    let kd = base.at(&st.clock);
                    let mut p = pos_l[tid].write().unwrap_or_else(|e| e.into_inner());
                    let mut q = quat_l[tid].write().unwrap_or_else(|e| e.into_inner());
                    let mut k = kin_l[tid].write().unwrap_or_else(|e| e.into_inner());
                    let arrays = KickArrays {
                        force: &mut *me.force,
                        torque: &mut *me.torque,
                        vel: &mut *me.vel,
                        omega: &mut *me.omega,
                        pos: &mut p,
                        quat: &mut q,
                        kin: &mut k,
                        inert: &sh.inert[lo..hi],
                        pos_at_build: &sh.pos_at_build[lo..hi],
                    };
                    let mv = kick_all(&kd, sh.avx2, arrays);
                    drop((p, q, k));
                    if mv {
                        moved.store(true, Relaxed);
                    }
                    barrier.wait();
                    // Every thread reads the flag before the next barrier, after which thread
                    // 0 clears it.
                    if moved.load(Relaxed) || sh.need_rebuild || st.clock.time_s >= sh.reorder_at {
                        return (Stop::Rebuild(s), next_id);
                    }
                }
                {
                    let pos_g = read_all(&pos_l);
                    let quat_g = read_all(&quat_l);
                    let kin_g = read_all(&kin_l);
                    let starts = &sh.bounds[..t];
                    let pos_p = Parts::new(starts, pos_g.iter().map(|g| &***g).collect(), tid);
                    let quat_p = Parts::new(starts, quat_g.iter().map(|g| &***g).collect(), tid);
                    let kin_p = Parts::new(starts, kin_g.iter().map(|g| &***g).collect(), tid);
                    {
                        let mut ps = pair_l[tid].write().unwrap_or_else(|e| e.into_inner());
                        let mut cross = cross_l[tid].write().unwrap_or_else(|e| e.into_inner());
                        avx2_or_base_fn!(
                            sh.avx2,
                            detect_chunk
                                / detect_chunk_avx2(
                                    &sh,
                                    st,
                                    tid,
                                    &pos_p,
                                    &kin_p,
                                    &quat_p,
                                    me.wall_slot,
                                    &mut ps,
                                    me.ch,
                                )
                        );
                        let sums = (&mut *me.force, &mut *me.torque);
                        if needs_full_law(sh.cfg) {
                            laws_chunk::<true>(
                                &sh, st, tid, &kin_p, &quat_p, me.ch, &mut cross, sums,
                            );
                        } else {
                            laws_chunk::<false>(
                                &sh, st, tid, &kin_p, &quat_p, me.ch, &mut cross, sums,
                            );
                        }
                    }
                    begun[tid].store(me.ch.begins.len(), Relaxed);
                    barrier.wait();
                    if tid == 0 {
                        moved.store(false, Relaxed);
                    }
                    // Contact ids in walk order: chunk after chunk, each in its walk order.
                    let before: usize = begun[..tid].iter().map(|b| b.load(Relaxed)).sum();
                    let all: usize = begun.iter().map(|b| b.load(Relaxed)).sum();
                    let mut id = next_id + before as u64;
                    let ch = &mut *me.ch;
                    let mut b = 0;
                    for m in ch.events.iter_mut() {
                        match m {
                            LogMessage::Begin(x) => {
                                x.contact_id = id;
                                ch.slab[ch.begins[b] as usize].id = id;
                                id += 1;
                                b += 1;
                            }
                            LogMessage::Peak(_) => ch.peak_msgs += 1,
                            _ => {}
                        }
                    }
                    next_id += all as u64;
                    let cross_g: Vec<_> = cross_l[..tid]
                        .iter()
                        .map(|l| l.read().unwrap_or_else(|e| e.into_inner()))
                        .collect();
                    let earlier: Vec<&[Cross]> = cross_g.iter().map(|g| g.as_slice()).collect();
                    avx2_or_base_fn!(
                        sh.avx2,
                        accumulate_chunk
                            / accumulate_chunk_avx2(&sh, hdt, tid, &earlier, &pos_p, me)
                    );
                }
                let ch = &mut *me.ch;
                let tl = &told[tid];
                tl.0.store(ch.bad.is_some(), Relaxed);
                tl.1.store(ch.ke_sum.to_bits(), Relaxed);
                tl.2.store(ch.pos_sum.to_bits(), Relaxed);
                std::mem::swap(
                    &mut ch.events,
                    &mut *outbox[tid].lock().unwrap_or_else(|e| e.into_inner()),
                );
                barrier.wait();
                if tid == 0 {
                    let mut sink = sink.lock().unwrap_or_else(|e| e.into_inner());
                    for ob in &outbox {
                        sink.append(&mut ob.lock().unwrap_or_else(|e| e.into_inner()));
                    }
                }
                // The test of [`World::parallel_step_result`], which then looks closer.
                let (mut bad, mut ke, mut pos_sum) = (false, 0.0, 0.0);
                for tl in &told {
                    bad |= tl.0.load(Relaxed);
                    ke += f64::from_bits(tl.1.load(Relaxed));
                    pos_sum += f64::from_bits(tl.2.load(Relaxed));
                }
                if bad || !(ke.is_finite() && pos_sum.is_finite()) {
                    return (Stop::Check(s), next_id);
                }
            }
            (Stop::Done, next_id)
        };
        let (stop, next_id) = if inside {
            pool.broadcast(|ctx| work(ctx.index()))[0]
        } else {
            // Chunk 0 on this thread, the others on the pool's threads.
            pool.in_place_scope(|s| {
                s.spawn_broadcast(|_, ctx| {
                    work(1 + ctx.index());
                });
                work(0)
            })
        };
        self.contacts_begun += next_id - next_id0;
        self.next_id = next_id;
        for ch in self.chunks.iter() {
            self.open = self.open + ch.opened - ch.closed;
            self.peaks_emitted += ch.peak_msgs;
        }
        stop
    }
}

/// Carries the open pairs' slots of the previous neighbour list `(start, list, slot)` over to
/// the new one `(start, list)` for the apples `rows`, into `slot` (the new list's entries of
/// those rows, all [`NONE`]): row by row, both rows sorted, a merge. Returns the `(apple, slot)`
/// of the open pairs the new list lacks, in row order.
pub(super) fn carry_slots(
    (prev_start, prev_list, prev_slot): (&[u32], &[u32], &[u32]),
    (start, list): (&[u32], &[u32]),
    rows: std::ops::Range<usize>,
    slot: &mut [u32],
) -> Vec<(u32, u32)> {
    let mut lost = Vec::new();
    let base = start[rows.start] as usize;
    for i in rows {
        let (a, b) = (prev_start[i] as usize, prev_start[i + 1] as usize);
        let (mut q, qe) = (start[i] as usize, start[i + 1] as usize);
        for (&sl, &j) in prev_slot[a..b].iter().zip(&prev_list[a..b]) {
            if sl == NONE {
                continue;
            }
            while q < qe && list[q] < j {
                q += 1;
            }
            if q < qe && list[q] == j {
                slot[q - base] = sl;
            } else {
                lost.push((i as u32, sl));
            }
        }
    }
    lost
}

/// Per apple of `apples`, the walls within one skin of it (or in contact) at this rebuild, into
/// `mask` (one entry per apple of `apples`), from `(pos, radius, walls, wall_slot)` and the
/// walls' `planes`. The walls move with the box and the rebuild criterion bounds every apple's
/// displacement relative to the box by half the skin, so a wall farther than one skin now
/// stays at least half a skin away until the next rebuild: its overlap would be negative, and
/// skipping it changes nothing (ours).
pub(super) fn wall_masks(
    apples: std::ops::Range<usize>,
    (pos, radius, walls, wall_slot): (&[V3], &[f64], &[WallName], &[u32]),
    planes: &[(V3, f64); 6],
    skin: f64,
    mask: &mut [u8],
) {
    let lo = apples.start;
    for i in apples {
        let (x, r) = (pos[i], radius[i]);
        let mut m = 0u8;
        for (wi, w) in walls.iter().enumerate() {
            let (n, offset) = planes[wi];
            let gap = (n.dot(&x) - offset) - r;
            let open = wall_slot[6 * i + wall_index(*w) as usize] != NONE;
            // A non-finite gap keeps the wall (the step reports the position).
            if gap < skin || gap.is_nan() || open {
                m |= 1 << wi;
            }
        }
        mask[i - lo] = m;
    }
}

/// [`World::compact_slabs`] of one chunk, whose apples' wall slots are `wall_slot` and whose
/// pair slots are `pair_slot`.
fn compact_chunk(ch: &mut Chunk, wall_slot: &mut [u32], pair_slot: &mut [u32]) {
    let mut new = std::mem::take(&mut ch.spare);
    new.clear();
    let old = &ch.slab;
    let mut move_slot = |sl: &mut u32| {
        if *sl != NONE {
            new.push(old[*sl as usize]);
            *sl = (new.len() - 1) as u32;
        }
    };
    for sl in wall_slot.iter_mut().chain(pair_slot.iter_mut()) {
        move_slot(sl);
    }
    ch.spare = std::mem::replace(&mut ch.slab, new);
    ch.free.clear();
}

/// Where a parallel region ([`World::region`]) ended, as an index into its steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    /// After the last step.
    Done,
    /// After the first half kick and drift of this step: the neighbour list must be rebuilt
    /// before its detection.
    Rebuild(usize),
    /// After this step, which had an excessive overlap or non-finite sums
    /// ([`World::parallel_step_result`] says whether that is an error).
    Check(usize),
}

with_avx2_clone_fn! {
    /// Detection of the open contacts of the apples of chunk `tid`, in walk order, with their
    /// Begin/End messages (ids set later) into the chunk (as [`World::detect`] does for all).
    #[allow(clippy::too_many_arguments)]
    fn detect_chunk / detect_chunk_avx2(
        sh: &Shared,
        st: &ParStep,
        tid: usize,
        pos: &Parts<V3>,
        kin: &Parts<Kin>,
        quat: &Parts<Quat>,
        wall_slot: &mut [u32],
        pair_slot: &mut [u32],
        ch: &mut Chunk,
    ) = detect_chunk_body
}

/// See [`detect_chunk`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn detect_chunk_body(
    sh: &Shared,
    st: &ParStep,
    tid: usize,
    pos: &Parts<V3>,
    kin: &Parts<Kin>,
    quat: &Parts<Quat>,
    wall_slot: &mut [u32],
    pair_slot: &mut [u32],
    ch: &mut Chunk,
) {
    let (lo, hi) = (sh.bounds[tid], sh.bounds[tid + 1]);
    let pb = sh.pbase[tid];
    ch.events.clear();
    ch.begins.clear();
    // Room for every candidate, as in the serial detection.
    make_room(
        &mut ch.active,
        &mut ch.changes,
        6 * (hi - lo) + (sh.start[hi] - sh.start[lo]) as usize,
    );
    let (n_active, n_changes) = detect_overlaps(
        Walk {
            apples: lo..hi,
            pos,
            radius: sh.radius,
            start: sh.start,
            list: sh.list,
            wall_mask: sh.wall_mask,
            walls: sh.walls,
            planes: &st.planes,
            wall_slot,
            pair_slot,
            pair_base: pb,
        },
        &mut ch.active,
        &mut ch.changes,
    );
    ch.n_active = n_active;
    if n_changes == 0 {
        return;
    }
    std::hint::cold_path();
    // The beginning and ending contacts in walk order, as in `World::apply_changes`.
    let (mut active, mut changes) = (
        std::mem::take(&mut ch.active),
        std::mem::take(&mut ch.changes),
    );
    let time_s = st.clock.time_s;
    for c in &mut changes[..n_changes] {
        let at = c.at as usize;
        let i = c.i as usize;
        let ri = sh.radius[i];
        let index = c.index as usize;
        match (c.open, c.wall) {
            (false, true) => {
                ch.close(wall_slot[index], sh.hyst, time_s);
                wall_slot[index] = NONE;
            }
            (false, false) => {
                ch.close(pair_slot[index], sh.hyst, time_s);
                pair_slot[index] = NONE;
            }
            (true, wall) => {
                let (params, v0, vcl, other) = if wall {
                    let w = sh.walls[c.other as usize];
                    let (params, v0, vcl) = wall_onset(
                        sh.cfg,
                        sh.model,
                        w,
                        ri,
                        sh.mass[i],
                        kin.at(i),
                        quat.at(i),
                        c.n,
                        st.clock.pose.wall_velocity(),
                    );
                    (params, v0, vcl, Body::Wall(w))
                } else {
                    let j = c.other as usize;
                    let (params, v0, vcl) = pair_onset(
                        sh.cfg,
                        sh.model,
                        (ri, sh.mass[i], kin.at(i), quat.at(i)),
                        (sh.radius[j], sh.mass[j], kin.at(j), quat.at(j)),
                        c.n,
                    );
                    (params, v0, vcl, Body::Apple(sh.ids[j]))
                };
                let apple = sh.ids[i];
                let key = contact_key(apple, other);
                let contact =
                    fresh_contact(apple, other, key, u64::MAX, params, time_s, sh.settling);
                ch.events.push(begin_message(&contact, v0, vcl));
                let sl = ch.alloc(contact);
                ch.begins.push(sl);
                if wall {
                    wall_slot[index] = sl;
                } else {
                    pair_slot[index] = sl;
                }
                active[at].slot = sl;
            }
        }
        c.events_after = ch.events.len() as u32;
    }
    ch.active = active;
    ch.changes = changes;
}

/// The sums of contact `k` of a chunk's walk (`a`, its law's result `o`) for [`laws_chunk`]:
/// its force and torque added to the chunk's apples' (`lo..hi`), or kept in `out` for an
/// apple with contacts in another chunk (`Shared::inbound`) and in `cross` for an apple of a
/// later chunk; its peak and bad overlap noted.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn add_chunk_law<const FULL: bool>(
    sh: &Shared,
    (lo, hi): (usize, usize),
    kin: &Parts<Kin>,
    k: usize,
    a: &Active,
    o: &LawOut,
    bufs: (&mut Vec<Out>, &mut Vec<Cross>),
    sums: (&mut [V3], &mut [V3]),
    notes: (&mut Vec<u32>, &mut Option<usize>),
) {
    let arm_i = a.n * (-kin.at(a.i as usize).r);
    let terms = if a.j == NONE {
        if FULL && sh.has_roll {
            (arm_i.cross(&o.f) + o.roll, V3::zeros())
        } else {
            (arm_i.cross(&o.f), V3::zeros())
        }
    } else {
        let arm_j = a.n * kin.at(a.j as usize).r;
        if FULL && sh.has_roll {
            (arm_i.cross(&o.f) + o.roll, arm_j.cross(&(-o.f)) - o.roll)
        } else {
            (arm_i.cross(&o.f), arm_j.cross(&o.f))
        }
    };
    add_chunk_terms::<FULL>(sh, (lo, hi), k, a, o, terms, bufs, sums, notes);
}

/// [`add_chunk_law`] with the torque terms (`ti`, `tj`) computed already: `ti` = (−r_i·n) × f
/// (+ the rolling torque) and, for a pair, `tj` = (r_j·n) × f, or (r_j·n) × (−f) − the rolling
/// torque with rolling resistance (the AVX2 plain laws compute the plain ones four contacts
/// at a time).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn add_chunk_terms<const FULL: bool>(
    sh: &Shared,
    (lo, hi): (usize, usize),
    k: usize,
    a: &Active,
    o: &LawOut,
    (ti, tj): (V3, V3),
    (out, cross): (&mut Vec<Out>, &mut Vec<Cross>),
    (force, torque): (&mut [V3], &mut [V3]),
    (peaks, bad): (&mut Vec<u32>, &mut Option<usize>),
) {
    // The sums of the serial pass, term by term: force[i] += f, torque[i] += ti;
    // force[j] −= f, torque[j] += tj with rolling resistance, −= tj without
    // (x − y is x + (−y) bit for bit, so a deferred term stores −f and ∓tj).
    let i = a.i as usize;
    if sh.inbound[i] {
        out.push(Out {
            x: (i - lo) as u32,
            f: o.f,
            t: ti,
        });
    } else {
        force[i - lo] += o.f;
        torque[i - lo] += ti;
    }
    if a.j != NONE {
        let j = a.j as usize;
        if j >= hi {
            cross.push(Cross { f: o.f, tj, j: a.j });
        } else if sh.inbound[j] {
            out.push(Out {
                x: (j - lo) as u32,
                f: -o.f,
                t: if FULL && sh.has_roll { tj } else { -tj },
            });
        } else {
            force[j - lo] -= o.f;
            if FULL && sh.has_roll {
                torque[j - lo] += tj;
            } else {
                torque[j - lo] -= tj;
            }
        }
    }
    note_law(k, o, peaks, bad);
}

/// Contact laws of the chunk's open contacts (spring rotations first, as in the serial pass),
/// in walk order. Each term is added at once to the chunk's own `force` and `torque` (indexed
/// from the chunk's first apple) unless its apple is [`World::inbound`]: such terms go to the
/// chunk's `out`, and the terms for apples of later chunks to `cross`, both in walk order.
/// Peaks are put into the chunk's messages where the walk meets them. `FULL`: as in
/// [`LawCtx::rest`].
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn laws_chunk<const FULL: bool>(
    sh: &Shared,
    st: &ParStep,
    tid: usize,
    kin: &Parts<Kin>,
    quat: &Parts<Quat>,
    ch: &mut Chunk,
    cross: &mut Vec<Cross>,
    (force, torque): (&mut [V3], &mut [V3]),
) {
    let (lo, hi) = (sh.bounds[tid], sh.bounds[tid + 1]);
    let ctx = LawCtx {
        dt: sh.dt,
        time_s: st.clock.time_s,
        settling: sh.settling,
        hyst: sh.hyst,
        cfg: sh.cfg,
        wall_v: st.clock.pose.wall_velocity(),
        kin,
        quat,
        inertia: sh.inertia,
        mass: sh.mass,
    };
    let slab = &mut ch.slab;
    ch.out.clear();
    cross.clear();
    ch.peaks.clear();
    ch.bad = None;
    let active = &ch.active[..ch.n_active];
    let (out, peaks, bad) = (&mut ch.out, &mut ch.peaks, &mut ch.bad);
    if plain_lanes(sh.avx2, FULL) {
        // The plain laws four contacts at a time in AVX2 registers (the same bits).
        // SAFETY: `avx2` is true only on a CPU with AVX2 (`World::set_avx2`).
        #[cfg(target_arch = "x86_64")]
        unsafe {
            avx2::laws::chunk_plain_laws(
                sh,
                &ctx,
                (lo, hi),
                slab,
                active,
                (out, cross),
                (force, torque),
                (peaks, bad),
            )
        };
    } else {
        for a in active {
            law::rotate_spring(&mut slab[a.slot as usize].xi, a.n);
        }
        for (k, a) in active.iter().enumerate() {
            let o = ctx.rest::<FULL>(&mut slab[a.slot as usize], a);
            let sums = (&mut *force, &mut *torque);
            add_chunk_law::<FULL>(
                sh,
                (lo, hi),
                kin,
                k,
                a,
                &o,
                (out, cross),
                sums,
                (peaks, bad),
            );
        }
    }
    if !ch.peaks.is_empty() {
        ch.staged.clear();
        ch.staged.append(&mut ch.events);
        let mut staged_it = ch.staged.drain(..);
        let mut flushed = 0usize;
        for &k in &ch.peaks {
            let a = &ch.active[k as usize];
            let upto = events_before(a, &ch.changes);
            ch.events
                .extend(staged_it.by_ref().take(upto.saturating_sub(flushed)));
            flushed = flushed.max(upto);
            let c = &slab[a.slot as usize];
            if let Some(s) = c.peaks.confirmed() {
                debug_assert!(c.id != u64::MAX, "a peak on the step a contact begins");
                ch.events.push(peak_message(c, s, c.peaks.count - 1));
            }
        }
        ch.events.extend(staged_it);
    }
}

with_avx2_clone_fn! {
    /// See [`accumulate_chunk_body`].
    fn accumulate_chunk / accumulate_chunk_avx2(
        sh: &Shared,
        hdt: f64,
        tid: usize,
        earlier: &[&[Cross]],
        pos: &Parts<V3>,
        me: &mut Own,
    ) = accumulate_chunk_body
}

/// The rest of the force and torque sums of the chunk's apples in the serial walk order, then
/// the second half kick. In that order an apple x gets first the terms of the pairs (i, x),
/// i < x ascending, then those of its own contacts (walls, then pairs (x, j), j ascending).
/// The contact laws ([`laws_chunk`]) already added all terms of the apples that no earlier
/// chunk reaches; an [`World::inbound`] apple gets here first the terms of the pairs (i, x)
/// with i in an earlier chunk, from that chunk's `Cross` list (chunks in order, each in walk
/// order), then its deferred terms of this chunk (`out`, in walk order).
#[inline(always)]
fn accumulate_chunk_body(
    sh: &Shared,
    hdt: f64,
    tid: usize,
    earlier: &[&[Cross]],
    pos: &Parts<V3>,
    me: &mut Own,
) {
    let (lo, hi) = (sh.bounds[tid], sh.bounds[tid + 1]);
    let force = &mut *me.force;
    let torque = &mut *me.torque;
    for cr in earlier {
        for e in cr.iter() {
            let j = e.j as usize;
            if j < lo || j >= hi {
                continue;
            }
            force[j - lo] -= e.f;
            if sh.has_roll {
                torque[j - lo] += e.tj;
            } else {
                torque[j - lo] -= e.tj;
            }
        }
    }
    let ch = &mut *me.ch;
    for d in &ch.out {
        force[d.x as usize] += d.f;
        torque[d.x as usize] += d.t;
    }
    let mut pos_sum = 0.0;
    let mut ke_sum = 0.0;
    for x in lo..hi {
        let xl = x - lo;
        let (ek, ps) = second_kick(
            &mut me.vel[xl],
            &mut me.omega[xl],
            &force[xl],
            &torque[xl],
            &sh.inert[x],
            hdt,
            pos.at(x),
        );
        me.ke_of[xl] = ek;
        ke_sum += ek;
        pos_sum += ps;
    }
    ch.pos_sum = pos_sum;
    ch.ke_sum = ke_sum;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The open pairs' slots move to the same pairs of the new list, a pair the new list lacks
    /// is returned (with its apple), and splitting the rows into ranges, as the parallel
    /// rebuild does, gives the same slots and the same lost pairs in the same order.
    #[test]
    fn carried_slots_follow_their_pairs_in_any_split() {
        const N: u32 = NONE;
        // Previous rows (5 apples): 0: 1 3 | 1: 2 4 | 2: - | 3: 4 | 4: -, open: (0,1) in slot 10,
        // (1,2) in 11, (1,4) in 12, (3,4) in 13; (0,3) closed.
        let prev_start = [0u32, 2, 4, 4, 5, 5];
        let prev_list = [1u32, 3, 2, 4, 4];
        let prev_slot = [10u32, N, 11, 12, 13];
        // New rows: 0: 1 2 3 | 1: 4 | 2: 3 | 3: 4 | 4: - (the pair (1,2) has gone).
        let start = [0u32, 3, 4, 5, 6, 6];
        let list = [1u32, 2, 3, 4, 3, 4];
        let prev = (&prev_start[..], &prev_list[..], &prev_slot[..]);
        let new = (&start[..], &list[..]);
        let mut whole = vec![N; list.len()];
        let lost = carry_slots(prev, new, 0..5, &mut whole);
        assert_eq!(whole, [10, N, N, 12, N, 13]);
        assert_eq!(lost, [(1, 11)]);
        for (cut, &at) in start.iter().enumerate() {
            let mut slots = vec![N; list.len()];
            let (a, b) = slots.split_at_mut(at as usize);
            let mut lost_split = carry_slots(prev, new, 0..cut, a);
            lost_split.extend(carry_slots(prev, new, cut..5, b));
            assert_eq!(slots, whole, "rows split at {cut}");
            assert_eq!(lost_split, lost, "rows split at {cut}");
        }
    }

    /// The slots of the open contacts of chunk `c`: its wall contacts apple by apple, then
    /// its pair contacts in list order (the order [`World::compact_slabs`] gives them).
    fn stored_order_slots(w: &World, c: usize) -> Vec<u32> {
        let (lo, hi) = (w.bounds[c], w.bounds[c + 1]);
        let (a, b) = (w.nlist.start[lo] as usize, w.nlist.start[hi] as usize);
        w.wall_slot[6 * lo..6 * hi]
            .iter()
            .chain(&w.pair_slot[a..b])
            .copied()
            .filter(|&s| s != NONE)
            .collect()
    }

    /// After many contacts have opened and closed (so that the free lists have scattered the
    /// slots), [`World::compact_slabs`] stores every chunk's wall contacts and then its pair
    /// contacts in the order the laws visit them, with no holes, and changes no contact's
    /// state; on one chunk and on two.
    #[test]
    fn compaction_puts_walls_then_pairs_in_visiting_order_and_changes_none() {
        let s = crate::scenario::preset("signal3").unwrap();
        let apples = crate::run::initial_apples(&s).unwrap();
        for threads in [1usize, 2] {
            let mut w = World::new(&s, &apples);
            w.parallel_min_apples = if threads == 1 { usize::MAX } else { 0 };
            w.set_threads(Some(threads)).unwrap();
            // The apples fall from their fill into a bed: contacts open and close throughout.
            for _ in 0..3000 {
                w.step().unwrap();
            }
            assert_eq!(w.chunks.len(), threads);
            let scattered = (0..threads).any(|c| {
                let slots = stored_order_slots(&w, c);
                !w.chunks[c].free.is_empty() || slots.windows(2).any(|p| p[1] != p[0] + 1)
            });
            assert!(
                scattered,
                "{threads} thread(s): the slots were never scattered"
            );
            let before = w.contacts();
            assert!(before.len() > 50, "only {} open contacts", before.len());
            w.compact_slabs();
            let mut total = 0;
            for c in 0..threads {
                let slots = stored_order_slots(&w, c);
                let k = slots.len() as u32;
                assert_eq!(slots, (0..k).collect::<Vec<_>>(), "chunk {c}");
                assert_eq!(w.chunks[c].slab.len(), slots.len(), "chunk {c}");
                assert!(w.chunks[c].free.is_empty(), "chunk {c}");
                total += slots.len();
            }
            assert_eq!(total, before.len());
            assert_eq!(w.contacts(), before);
        }
    }

    /// A repartition keeps the chunks it takes out of use, emptied to what a new chunk is
    /// (`Chunk::default()`: Debug prints every field's contents, not the buffers' capacity),
    /// and the next one takes them up again; the open contacts survive both switches.
    #[test]
    fn chunks_out_of_use_are_emptied_kept_and_taken_up_again() {
        let s = crate::scenario::preset("signal3").unwrap();
        let apples = crate::run::initial_apples(&s).unwrap();
        let mut w = World::new(&s, &apples);
        w.parallel_min_apples = 0;
        w.set_threads(Some(2)).unwrap();
        for _ in 0..3000 {
            w.step().unwrap();
        }
        assert_eq!(w.chunks.len(), 2);
        assert!(w
            .chunks
            .iter()
            .all(|c| !c.slab.is_empty() && !c.active.is_empty()));
        let before = w.contacts();
        let fresh = format!("{:?}", Chunk::default());
        w.repartition(1);
        assert_eq!(w.contacts(), before);
        assert_eq!(w.idle_chunks.len(), 2);
        for c in &w.idle_chunks {
            assert_eq!(format!("{:?}", **c), fresh);
            assert!(c.slab.capacity() > 0 && c.active.capacity() > 0);
        }
        w.repartition(2);
        assert_eq!(w.contacts(), before);
        // Two taken up again, the serial step's one kept.
        assert_eq!(w.idle_chunks.len(), 1);
        assert!(w.chunks.iter().all(|c| c.slab.capacity() > 0));
        assert_eq!(format!("{:?}", *w.idle_chunks[0]), fresh);
    }
}
