//! The first half kick and drift ([`KickDrift::apply`]) four apples at a time, for the serial
//! step and for each chunk of the parallel one.
//!
//! Four consecutive apples' `V3` values (12 consecutive f64 in each array) are loaded as three
//! rows and shuffled into one register per component; quaternions, [`Inert`] and [`Kin`]
//! records are loaded as rows of four and transposed. Every lane then does the same IEEE
//! operations in the same order as [`KickDrift::apply`] (no fused multiply–add; the small-turn
//! series of [`rotated_by`](crate::physics::vec::rotated_by) and nalgebra's quaternion
//! product written out term by term), so the same bits. A group with a large turn (|ω·dt| ≥
//! 0.02 rad, which needs `sin_cos`) or a non-finite one is done by the scalar code instead,
//! before anything is stored; so are the last apples that do not fill a group.
use super::super::{Inert, KickArrays, KickDrift, Kin};
use super::{add_scaled, dot, load3, load_rows, scaled, store3, store_rows};
use crate::physics::vec::{Quat, V3};
use std::arch::x86_64::*;
use std::mem::{offset_of, size_of};

const _: () = {
    assert!(size_of::<V3>() == 24);
    assert!(size_of::<Quat>() == 32);
    assert!(size_of::<Inert>() == 32);
    assert!(offset_of!(Inert, inv_inertia) == offset_of!(Inert, inv_mass) + 8);
    assert!(offset_of!(Inert, mass) == offset_of!(Inert, inv_mass) + 16);
    assert!(offset_of!(Inert, inertia) == offset_of!(Inert, inv_mass) + 24);
    assert!(size_of::<Kin>() == 64);
    assert!(offset_of!(Kin, v) == 0 && offset_of!(Kin, w) == 24);
    assert!(offset_of!(Kin, r) == 48 && offset_of!(Kin, inv_i) == 56);
};

/// [`KickDrift::apply`] for every apple, in lanes of four where it can. Returns whether an apple
/// moved more than half the skin since the last rebuild.
#[target_feature(enable = "avx2")]
#[inline]
pub(in crate::physics::world) fn kick_drift(kd: &KickDrift, mut a: KickArrays) -> bool {
    let n = a.force.len();
    assert!(
        a.torque.len() == n
            && a.vel.len() == n
            && a.omega.len() == n
            && a.pos.len() == n
            && a.quat.len() == n
            && a.kin.len() == n
            && a.inert.len() == n
            && a.pos_at_build.len() == n,
        "kick arrays of different lengths"
    );
    let mut moved = false;
    let mut g = 0;
    while g + 4 <= n {
        // SAFETY: apples g..g+4 exist in every array (lengths checked above).
        match unsafe { group(kd, &mut a, g) } {
            Some(m) => moved |= m,
            None => {
                for i in g..g + 4 {
                    moved |= scalar(kd, &mut a, i);
                }
            }
        }
        g += 4;
    }
    for i in g..n {
        moved |= scalar(kd, &mut a, i);
    }
    moved
}

/// The scalar half kick of apple `i`.
#[inline(always)]
fn scalar(kd: &KickDrift, a: &mut KickArrays, i: usize) -> bool {
    kd.apply(
        &mut a.force[i],
        &mut a.torque[i],
        &mut a.vel[i],
        &mut a.omega[i],
        &mut a.pos[i],
        &mut a.quat[i],
        &mut a.kin[i],
        &a.inert[i],
        &a.pos_at_build[i],
    )
}

/// [`KickDrift::apply`] for apples `g..g + 4` in lanes. Returns whether one of them moved more
/// than half the skin, or `None`, with nothing stored, if one of them turns too far for the
/// series of `rotated_by` (or its turn is not finite): the scalar code then does the group.
///
/// # Safety
/// Apples `g..g + 4` must exist in every array of `a`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn group(kd: &KickDrift, a: &mut KickArrays, g: usize) -> Option<bool> {
    let set = _mm256_set1_pd;
    let (dt, hdt) = (set(kd.dt), set(kd.hdt));
    // SAFETY (every load): 12 consecutive f64 of apples g..g+4 of a slice of `V3` (24 bytes
    // each), or rows of four f64 inside records of apples g..g+4 (layouts checked above).
    let (force, torque, vel, omega, pos, pos_at_build) = unsafe {
        (
            load3(a.force.as_ptr().add(g).cast()),
            load3(a.torque.as_ptr().add(g).cast()),
            load3(a.vel.as_ptr().add(g).cast()),
            load3(a.omega.as_ptr().add(g).cast()),
            load3(a.pos.as_ptr().add(g).cast()),
            load3(a.pos_at_build.as_ptr().add(g).cast()),
        )
    };
    let [inv_mass, inv_inertia, mass, _] =
        unsafe { load_rows(std::array::from_fn(|l| a.inert.as_ptr().add(g + l).cast())) };
    let [qi, qj, qk, qw] =
        unsafe { load_rows(std::array::from_fn(|l| a.quat.as_ptr().add(g + l).cast())) };
    // The second row of each `Kin`: w.y, w.z, r, 1/I (r and 1/I are stored back unchanged).
    let [_, _, r, inv_i] = unsafe {
        load_rows(std::array::from_fn(|l| {
            a.kin.as_ptr().add(g + l).cast::<f64>().add(4)
        }))
    };
    let acc = scaled(force, inv_mass);
    let alpha = scaled(torque, inv_inertia);
    let vh = add_scaled(vel, acc, hdt);
    let wh = add_scaled(omega, alpha, hdt);
    let p = add_scaled(pos, vh, dt);
    // rotated_by(q, wh·dt) with the small-turn series.
    let phi = scaled(wh, dt);
    let a2 = dot(phi, phi);
    let small = _mm256_cmp_pd::<_CMP_LT_OQ>(a2, set(4e-4));
    if _mm256_movemask_pd(small) != 0b1111 {
        return None;
    }
    let a4 = _mm256_mul_pd(a2, a2);
    let c = _mm256_add_pd(
        _mm256_sub_pd(set(1.0), _mm256_mul_pd(a2, set(1.0 / 8.0))),
        _mm256_mul_pd(a4, set(1.0 / 384.0)),
    );
    let k = _mm256_add_pd(
        _mm256_sub_pd(set(0.5), _mm256_mul_pd(a2, set(1.0 / 48.0))),
        _mm256_mul_pd(a4, set(1.0 / 3840.0)),
    );
    let [di, dj, dk] = scaled(phi, k);
    let dw = c;
    let m = _mm256_mul_pd;
    let (add, sub) = (_mm256_add_pd, _mm256_sub_pd);
    // nalgebra's product dq ⊗ q, term by term.
    let mut w = sub(sub(sub(m(dw, qw), m(di, qi)), m(dj, qj)), m(dk, qk));
    let mut i = sub(add(add(m(dw, qi), m(di, qw)), m(dj, qk)), m(dk, qj));
    let mut j = add(add(sub(m(dw, qj), m(di, qk)), m(dj, qw)), m(dk, qi));
    let mut kq = add(sub(add(m(dw, qk), m(di, qj)), m(dj, qi)), m(dk, qw));
    if kd.renorm {
        // vec::normalized(w, i, j, k)
        let nn = _mm256_sqrt_pd(add(add(add(m(w, w), m(i, i)), m(j, j)), m(kq, kq)));
        let s = _mm256_div_pd(set(1.0), nn);
        (w, i, j, kq) = (m(w, s), m(i, s), m(j, s), m(kq, s));
    }
    let kv = add_scaled(vh, acc, hdt);
    let kw = add_scaled(wh, alpha, hdt);
    let ga = [set(kd.ga.x), set(kd.ga.y), set(kd.ga.z)];
    let f_reset: [__m256d; 3] = std::array::from_fn(|q| m(ga[q], mass));
    let shift = [set(kd.shift.x), set(kd.shift.y), set(kd.shift.z)];
    let d: [__m256d; 3] = std::array::from_fn(|q| sub(sub(p[q], pos_at_build[q]), shift[q]));
    let far = _mm256_cmp_pd::<_CMP_GT_OQ>(dot(d, d), set(kd.half_skin2));
    let moved = _mm256_movemask_pd(far) != 0;
    // SAFETY (every store): as for the loads; `a` holds the only borrows of these arrays.
    unsafe {
        store3(a.vel.as_mut_ptr().add(g).cast(), vh);
        store3(a.omega.as_mut_ptr().add(g).cast(), wh);
        store3(a.pos.as_mut_ptr().add(g).cast(), p);
        store3(a.force.as_mut_ptr().add(g).cast(), f_reset);
        store3(
            a.torque.as_mut_ptr().add(g).cast(),
            [_mm256_setzero_pd(); 3],
        );
        store_rows(
            std::array::from_fn(|l| a.quat.as_mut_ptr().add(g + l).cast()),
            [i, j, kq, w],
        );
        let kin = a.kin.as_mut_ptr();
        store_rows(
            std::array::from_fn(|l| kin.add(g + l).cast()),
            [kv[0], kv[1], kv[2], kw[0]],
        );
        store_rows(
            std::array::from_fn(|l| kin.add(g + l).cast::<f64>().add(4)),
            [kw[1], kw[2], r, inv_i],
        );
    }
    Some(moved)
}
