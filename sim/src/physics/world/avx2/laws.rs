//! The plain contact laws (Kuwabara–Kono normal force, tangential spring with the Coulomb cap;
//! [`needs_full_law`](super::super::needs_full_law) false) four contacts at a time.
//!
//! Each group of four consecutive contacts of the walk loads its values as rows of four
//! doubles and transposes them into one register per quantity: `delta` and `n` from
//! [`Active`], k, c, `kt_coeff` and μ, the spring `xi` and the statistics from the
//! [`Contact`] records (at scattered slab slots), the predicted velocities and radii from
//! [`Kin`]. The spring rotation, the normal force, the tangential trial force, the Coulomb cap,
//! the statistics, the contact's force and the overlap check are computed lane by lane as in
//! [`LawCtx::rest`], and so are the torque terms of the sums, (−r_i·n) × f and (r_j·n) × f; the
//! spring and the statistics are transposed back and stored as rows. The peak tracker and the
//! additions of the force and torque sums stay scalar and run contact by contact in walk
//! order, as in the scalar laws. The last contacts that do not fill a group run the scalar
//! law.
use super::super::{
    add_chunk_law, add_chunk_terms, add_law, add_plain_terms, note_bad, Active, At, Contact, Cross,
    Kin, LawCtx, LawOut, Out, Parts, Shared, NONE,
};
use super::{cross, dot, lanes, larger, load_rows, store_rows};
use crate::physics::law;
use crate::physics::vec::{Quat, V3};
use std::arch::x86_64::*;
use std::mem::{offset_of, size_of};

// The rows this module loads and stores: four consecutive f64 in one record each.
const _: () = {
    assert!(size_of::<V3>() == 24);
    assert!(offset_of!(Active, n) == offset_of!(Active, delta) + 8);
    assert!(offset_of!(Kin, w) == offset_of!(Kin, v) + 24);
    assert!(offset_of!(Kin, r) == offset_of!(Kin, w) + 24);
    assert!(offset_of!(Kin, inv_i) == offset_of!(Kin, r) + 8);
    let k = offset_of!(Contact, params.normal.k);
    assert!(offset_of!(Contact, params.normal.c) == k + 8);
    assert!(offset_of!(Contact, params.kt_coeff) == k + 16);
    assert!(offset_of!(Contact, params.mu) == k + 24);
    assert!(offset_of!(Contact, begin_s) == offset_of!(Contact, xi) + 24);
    let st = offset_of!(Contact, stats.max_force_n);
    assert!(offset_of!(Contact, stats.impulse_n_s) == st + 8);
    assert!(offset_of!(Contact, stats.max_overlap_m) == st + 16);
    assert!(offset_of!(Contact, stats.dissipated_j) == st + 24);
};

/// The serial pass's plain laws of `active` (springs not yet rotated) with their sums in walk
/// order ([`add_law`]); see [`each_plain`]. The same bits as [`super::super::serial_laws`].
#[target_feature(enable = "avx2")]
#[inline]
pub(in crate::physics::world) fn plain_laws(
    ctx: &LawCtx,
    slab: &mut [Contact],
    active: &[Active],
    (force, torque): (&mut [V3], &mut [V3]),
    peaks: &mut Vec<u32>,
    bad: &mut Option<usize>,
) {
    let mut sums = SerialSums {
        kin: ctx.kin,
        force,
        torque,
        peaks,
        bad,
    };
    each_plain(ctx, slab, active, &mut sums);
}

/// A chunk's plain laws of `active` (springs not yet rotated) with their sums in walk order
/// ([`add_chunk_law`]); see [`each_plain`]. The same bits as the scalar loop of
/// `laws_chunk` (in `world::parallel`).
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments)]
pub(in crate::physics::world) fn chunk_plain_laws(
    sh: &Shared,
    ctx: &LawCtx<Parts<Kin>, Parts<Quat>>,
    chunk: (usize, usize),
    slab: &mut [Contact],
    active: &[Active],
    (out, cross): (&mut Vec<Out>, &mut Vec<Cross>),
    (force, torque): (&mut [V3], &mut [V3]),
    (peaks, bad): (&mut Vec<u32>, &mut Option<usize>),
) {
    let mut sums = ChunkSums {
        sh,
        chunk,
        kin: ctx.kin,
        out,
        cross,
        force,
        torque,
        peaks,
        bad,
    };
    each_plain(ctx, slab, active, &mut sums);
}

/// Where [`each_plain`] puts each contact's result, in walk order: the serial pass's sums
/// ([`add_law`]) or a chunk's ([`add_chunk_law`]). A trait method marked `inline(always)`
/// rather than a closure, so that it is inlined at both of its calls (a closure this large was
/// not, and its call cost the chunks' laws 13 % of the bulk bin's samples).
trait Sums {
    /// Add contact `k` of the walk (`a`, its law's result `o`).
    fn add(&mut self, k: usize, a: &Active, o: LawOut);
    /// [`Sums::add`] with the torque terms computed already (see [`add_plain_terms`]).
    fn add_terms(&mut self, k: usize, a: &Active, o: LawOut, terms: (V3, V3));
    /// Note contact `k`'s overlap as bad, if it is the first (as [`Sums::add`] does for a law
    /// whose `bad` is set).
    fn bad(&mut self, k: usize);
}

/// The serial pass's sums (see [`add_law`]).
struct SerialSums<'a, 'b> {
    kin: &'a [Kin],
    force: &'b mut [V3],
    torque: &'b mut [V3],
    peaks: &'b mut Vec<u32>,
    bad: &'b mut Option<usize>,
}

impl Sums for SerialSums<'_, '_> {
    #[inline(always)]
    fn add(&mut self, k: usize, a: &Active, o: LawOut) {
        let sums = (&mut *self.force, &mut *self.torque);
        add_law::<false>(k, a, &o, self.kin, sums, false, self.peaks, self.bad);
    }

    #[inline(always)]
    fn add_terms(&mut self, k: usize, a: &Active, o: LawOut, terms: (V3, V3)) {
        let sums = (&mut *self.force, &mut *self.torque);
        add_plain_terms(k, a, &o, terms, sums, self.peaks, self.bad);
    }

    #[inline(always)]
    fn bad(&mut self, k: usize) {
        note_bad(self.bad, k);
    }
}

/// A chunk's sums (see [`add_chunk_law`]).
struct ChunkSums<'a, 'b> {
    sh: &'a Shared<'a>,
    chunk: (usize, usize),
    kin: &'a Parts<'a, Kin>,
    out: &'b mut Vec<Out>,
    cross: &'b mut Vec<Cross>,
    force: &'b mut [V3],
    torque: &'b mut [V3],
    peaks: &'b mut Vec<u32>,
    bad: &'b mut Option<usize>,
}

impl Sums for ChunkSums<'_, '_> {
    #[inline(always)]
    fn add(&mut self, k: usize, a: &Active, o: LawOut) {
        add_chunk_law::<false>(
            self.sh,
            self.chunk,
            self.kin,
            k,
            a,
            &o,
            (&mut *self.out, &mut *self.cross),
            (&mut *self.force, &mut *self.torque),
            (&mut *self.peaks, &mut *self.bad),
        );
    }

    #[inline(always)]
    fn add_terms(&mut self, k: usize, a: &Active, o: LawOut, terms: (V3, V3)) {
        add_chunk_terms::<false>(
            self.sh,
            self.chunk,
            k,
            a,
            &o,
            terms,
            (&mut *self.out, &mut *self.cross),
            (&mut *self.force, &mut *self.torque),
            (&mut *self.peaks, &mut *self.bad),
        );
    }

    #[inline(always)]
    fn bad(&mut self, k: usize) {
        note_bad(self.bad, k);
    }
}

/// The plain laws of `active` (springs not yet rotated) in walk order: each contact's state is
/// updated as by [`law::rotate_spring`] and [`LawCtx::rest`] with `FULL = false`, and its
/// result added to `sums`, in walk order. The last contacts that do not fill a group of four
/// run the scalar law.
#[target_feature(enable = "avx2")]
#[inline]
fn each_plain<K: At<Kin> + ?Sized, Q: At<Quat> + ?Sized>(
    ctx: &LawCtx<K, Q>,
    slab: &mut [Contact],
    active: &[Active],
    sums: &mut impl Sums,
) {
    let groups = active.chunks_exact(4);
    let tail = groups.remainder();
    let mut k = 0;
    for grp in groups {
        let grp: &[Active; 4] = grp.try_into().expect("chunks of four");
        let (cp, fnv, [fv, tiv, tjv], bad_lanes) = group(ctx, slab, grp);
        if bad_lanes != 0 {
            // Rare: the first bad overlap of the group, in walk order (the sums note only the
            // first of the step).
            std::hint::cold_path();
            sums.bad(k + bad_lanes.trailing_zeros() as usize);
        }
        for (l, a) in grp.iter().enumerate() {
            // SAFETY: `cp[l]` points to the slab record of `a.slot`, in bounds (checked in
            // `group`); the four are distinct, and neither `slab` nor another pointer into it
            // is used while this reference lives.
            let c = unsafe { &mut *cp[l] };
            let peak = ctx.peak(c, a, fnv[l]);
            let bad = false; // noted for the group above
            let f = V3::new(fv[0][l], fv[1][l], fv[2][l]);
            let ti = V3::new(tiv[0][l], tiv[1][l], tiv[2][l]);
            let tj = V3::new(tjv[0][l], tjv[1][l], tjv[2][l]);
            let roll = V3::zeros();
            sums.add_terms(k, a, LawOut { f, roll, peak, bad }, (ti, tj));
            k += 1;
        }
    }
    for a in tail {
        let c = &mut slab[a.slot as usize];
        law::rotate_spring(&mut c.xi, a.n);
        sums.add(k, a, ctx.rest::<false>(c, a));
        k += 1;
    }
}

/// What [`group`] returns: the four contacts' records in the slab; their normal forces; their
/// forces f and torque terms (−r_i·n) × f and (r_j·n) × f, x, y and z of each, one lane per
/// contact; and their overlap checks, one bit per lane.
type GroupOut = ([*mut Contact; 4], [f64; 4], [[[f64; 4]; 3]; 3], i32);

/// The lane part of the plain laws of one group of four contacts: updates their springs and
/// statistics in the slab and returns ([`GroupOut`]) their records, their normal forces, their
/// forces f on the apple (normal and capped tangential) with the torque terms (−r_i·n) × f and
/// (r_j·n) × f of the sums ([`add_plain_terms`]; a wall's second term is not used), one lane
/// per contact, and the overlap check of each (bit l set: lane l's overlap is beyond the limit
/// or not finite).
#[target_feature(enable = "avx2")]
#[inline]
fn group<K: At<Kin> + ?Sized, Q: At<Quat> + ?Sized>(
    ctx: &LawCtx<K, Q>,
    slab: &mut [Contact],
    grp: &[Active; 4],
) -> GroupOut {
    let zero = _mm256_setzero_pd();
    let sign = _mm256_set1_pd(-0.0);
    let neg = |x| _mm256_xor_pd(x, sign);
    let dt = _mm256_set1_pd(ctx.dt);
    let len = slab.len();
    let base = slab.as_mut_ptr();
    let cp: [*mut Contact; 4] = std::array::from_fn(|l| {
        let s = grp[l].slot as usize;
        assert!(s < len, "contact slot out of the slab");
        // SAFETY: in bounds (checked above).
        unsafe { base.add(s) }
    });
    // Each apple's record through a bounds-checked reference; a wall's lane reads the apple
    // twice and takes the wall's velocity instead (blend below).
    let ki: [*const Kin; 4] = std::array::from_fn(|l| ctx.kin.at(grp[l].i as usize) as *const Kin);
    let kj: [*const Kin; 4] = std::array::from_fn(|l| {
        let j = if grp[l].j == NONE { grp[l].i } else { grp[l].j };
        ctx.kin.at(j as usize) as *const Kin
    });
    let wall = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_cmpeq_epi32(
        _mm_setr_epi32(
            grp[0].j as i32,
            grp[1].j as i32,
            grp[2].j as i32,
            grp[3].j as i32,
        ),
        _mm_set1_epi32(NONE as i32),
    )));
    // SAFETY: every row below is four consecutive f64 of one record (the layout checks at the
    // top of this module), of an `Active` of `grp`, a `Kin` of `ctx.kin` or a slab contact at
    // an index checked above; the four slots of a group are distinct (one per open contact),
    // and nothing else borrows the slab until the stores are done.
    let (geo, params, spring, stats, kin_i, kin_j) = unsafe {
        (
            load_rows(std::array::from_fn(|l| &raw const grp[l].delta)),
            load_rows(std::array::from_fn(|l| &raw const (*cp[l]).params.normal.k)),
            load_rows(std::array::from_fn(|l| {
                (&raw const (*cp[l]).xi).cast::<f64>()
            })),
            load_rows(std::array::from_fn(|l| {
                &raw const (*cp[l]).stats.max_force_n
            })),
            [
                load_rows(std::array::from_fn(|l| {
                    (&raw const (*ki[l]).v).cast::<f64>()
                })),
                load_rows(std::array::from_fn(|l| {
                    (&raw const (*ki[l]).w).cast::<f64>().add(1)
                })),
            ],
            [
                load_rows(std::array::from_fn(|l| {
                    (&raw const (*kj[l]).v).cast::<f64>()
                })),
                load_rows(std::array::from_fn(|l| {
                    (&raw const (*kj[l]).w).cast::<f64>().add(1)
                })),
            ],
        )
    };
    let [delta, nx, ny, nz] = geo;
    let n = [nx, ny, nz];
    let [k, c, kt_coeff, mu] = params;
    let [x0, x1, x2, begin] = spring;
    let mut xi = [x0, x1, x2];
    // law::rotate_spring
    let old2 = dot(xi, xi);
    let xn = dot(xi, n);
    let proj: [__m256d; 3] = std::array::from_fn(|q| _mm256_sub_pd(xi[q], _mm256_mul_pd(n[q], xn)));
    let p2 = dot(proj, proj);
    let fac = _mm256_sqrt_pd(_mm256_div_pd(old2, p2));
    let has_old = _mm256_cmp_pd::<_CMP_GT_OQ>(old2, zero);
    let has_proj = _mm256_cmp_pd::<_CMP_GT_OQ>(p2, zero);
    for q in 0..3 {
        let rotated = _mm256_and_pd(_mm256_mul_pd(proj[q], fac), has_proj);
        xi[q] = _mm256_blendv_pd(xi[q], rotated, has_old);
    }
    // LawCtx::contact_velocity
    let [[vi0, vi1, vi2, wi0], [wi1, wi2, ri, _]] = kin_i;
    let [[vj0, vj1, vj2, wj0], [wj1, wj2, rj, _]] = kin_j;
    let nri = neg(ri);
    let arm_i = [
        _mm256_mul_pd(nx, nri),
        _mm256_mul_pd(ny, nri),
        _mm256_mul_pd(nz, nri),
    ];
    let arm_j = [
        _mm256_mul_pd(nx, rj),
        _mm256_mul_pd(ny, rj),
        _mm256_mul_pd(nz, rj),
    ];
    let ci = cross([wi0, wi1, wi2], arm_i);
    let cj = cross([wj0, wj1, wj2], arm_j);
    let (vi, vj) = ([vi0, vi1, vi2], [vj0, vj1, vj2]);
    let wall_v = [ctx.wall_v.x, ctx.wall_v.y, ctx.wall_v.z];
    let vc: [__m256d; 3] = std::array::from_fn(|q| {
        let other = _mm256_blendv_pd(_mm256_add_pd(vj[q], cj[q]), _mm256_set1_pd(wall_v[q]), wall);
        _mm256_sub_pd(_mm256_add_pd(vi[q], ci[q]), other)
    });
    let vn = dot(vc, n);
    let delta_dot = neg(vn);
    // law::normal_force
    let sd = _mm256_sqrt_pd(delta);
    let elastic = _mm256_mul_pd(_mm256_mul_pd(k, delta), sd);
    let damp = _mm256_mul_pd(_mm256_mul_pd(c, sd), delta_dot);
    let f0 = _mm256_add_pd(elastic, damp);
    let pushes = _mm256_cmp_pd::<_CMP_GT_OQ>(f0, zero);
    let fn_ = _mm256_and_pd(f0, pushes);
    let damp = _mm256_blendv_pd(neg(elastic), damp, pushes);
    // law::tangential_trial
    let kt = _mm256_mul_pd(kt_coeff, sd);
    let nkt = neg(kt);
    let mut ft = [zero; 3];
    for q in 0..3 {
        let vt = _mm256_sub_pd(vc[q], _mm256_mul_pd(n[q], vn));
        xi[q] = _mm256_add_pd(xi[q], _mm256_mul_pd(vt, dt));
        ft[q] = _mm256_mul_pd(xi[q], nkt);
    }
    // law::coulomb_cap
    let cap = _mm256_mul_pd(mu, fn_);
    let f2 = dot(ft, ft);
    let over = _mm256_cmp_pd::<_CMP_GT_OQ>(f2, _mm256_mul_pd(cap, cap));
    if _mm256_movemask_pd(over) != 0 {
        let scalable = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GT_OQ>(f2, zero),
            _mm256_cmp_pd::<_CMP_GT_OQ>(kt, zero),
        );
        let s = _mm256_div_pd(cap, _mm256_sqrt_pd(f2));
        let inv = _mm256_div_pd(_mm256_set1_pd(-1.0), kt);
        for q in 0..3 {
            let f = _mm256_mul_pd(ft[q], s);
            let x = _mm256_mul_pd(f, inv);
            xi[q] = _mm256_blendv_pd(xi[q], _mm256_and_pd(x, scalable), over);
            ft[q] = _mm256_blendv_pd(ft[q], _mm256_and_pd(f, scalable), over);
        }
    }
    // The statistics of LawCtx::back: max force, impulse, max overlap, dissipated energy.
    let [max_f, impulse, max_d, dissipated] = stats;
    let stats = [
        larger(max_f, fn_),
        _mm256_add_pd(impulse, _mm256_mul_pd(fn_, dt)),
        larger(max_d, delta),
        _mm256_add_pd(
            dissipated,
            _mm256_mul_pd(_mm256_mul_pd(damp, delta_dot), dt),
        ),
    ];
    // SAFETY: as for the loads (the same rows of the same four distinct contacts).
    unsafe {
        store_rows(
            std::array::from_fn(|l| (&raw mut (*cp[l]).xi).cast::<f64>()),
            [xi[0], xi[1], xi[2], begin],
        );
        store_rows(
            std::array::from_fn(|l| &raw mut (*cp[l]).stats.max_force_n),
            stats,
        );
    }
    // The contact's force on the apple, n·F_n + F_t (as `LawCtx::back` returns it).
    let f: [__m256d; 3] = std::array::from_fn(|q| _mm256_add_pd(_mm256_mul_pd(n[q], fn_), ft[q]));
    // The overlap check of `LawCtx::peak_and_check`: !(δ·share ≤ fraction·min(r_i, r_j)), also
    // true for a NaN overlap (a wall's lane has r_j = r_i).
    // SAFETY: reads of a field of the four contacts (checked indices, as above).
    let share = unsafe {
        _mm256_setr_pd(
            (*cp[0]).params.apple_overlap_share,
            (*cp[1]).params.apple_overlap_share,
            (*cp[2]).params.apple_overlap_share,
            (*cp[3]).params.apple_overlap_share,
        )
    };
    let r_min = _mm256_blendv_pd(ri, rj, _mm256_cmp_pd::<_CMP_LT_OQ>(rj, ri));
    let limit = _mm256_mul_pd(_mm256_set1_pd(ctx.cfg.max_overlap_fraction), r_min);
    let bad = _mm256_cmp_pd::<_CMP_NLE_UQ>(_mm256_mul_pd(delta, share), limit);
    // The torque terms of the sums, as `add_law` computes them: (n·(−r_i)) × f and (n·r_j) × f.
    let ti = cross(arm_i, f);
    let tj = cross(arm_j, f);
    let rows = |v: [__m256d; 3]| [lanes(v[0]), lanes(v[1]), lanes(v[2])];
    (
        cp,
        lanes(fn_),
        [rows(f), rows(ti), rows(tj)],
        _mm256_movemask_pd(bad),
    )
}
