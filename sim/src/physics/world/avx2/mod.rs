//! Parts of the AVX2 code (the serial step's clone and the parallel step's chunks) written with
//! explicit AVX2 instructions, four apples or four contacts at a time: the plain contact laws
//! ([`laws`]) and the first half kick and drift ([`kick`]). Each lane does the same IEEE operations in the same order as the scalar
//! code (no fused multiply–add; square root and division are correctly rounded either way), so
//! the results are the same bits (`sim/tests/parallel.rs`,
//! `avx2_clone_gives_the_bytes_of_the_baseline_code`, compares whole runs).
//!
//! Why `unsafe` (measured: BENCHMARKS.md (d) Session 19): the records are read and written as
//! rows of four `f64` through raw pointers (`_mm256_loadu_pd` / `_mm256_storeu_pd`). Each row
//! lies inside one record, as the layout checks in each module prove when it compiles, or inside
//! a slice whose length is checked first. The helpers below are the only places that touch
//! memory.
use std::arch::x86_64::*;

pub(super) mod kick;
pub(super) mod laws;

/// 4 × 4 transpose: lane l of output q is lane q of input l.
#[target_feature(enable = "avx2")]
#[inline]
fn transpose(r: [__m256d; 4]) -> [__m256d; 4] {
    let t0 = _mm256_unpacklo_pd(r[0], r[1]);
    let t1 = _mm256_unpackhi_pd(r[0], r[1]);
    let t2 = _mm256_unpacklo_pd(r[2], r[3]);
    let t3 = _mm256_unpackhi_pd(r[2], r[3]);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// Four rows of four f64, one at each pointer, transposed (lane l of output q is element q of
/// row l).
///
/// # Safety
/// Each pointer must point to four consecutive readable `f64`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load_rows(p: [*const f64; 4]) -> [__m256d; 4] {
    // SAFETY: the caller's contract.
    transpose(unsafe {
        [
            _mm256_loadu_pd(p[0]),
            _mm256_loadu_pd(p[1]),
            _mm256_loadu_pd(p[2]),
            _mm256_loadu_pd(p[3]),
        ]
    })
}

/// The inverse of [`load_rows`]: lanes `q` transposed, one row stored at each pointer.
///
/// # Safety
/// Each pointer must point to four consecutive writable `f64` that nothing else borrows.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store_rows(p: [*mut f64; 4], q: [__m256d; 4]) {
    let r = transpose(q);
    // SAFETY: the caller's contract.
    unsafe {
        for (p, r) in p.into_iter().zip(r) {
            _mm256_storeu_pd(p, r);
        }
    }
}

/// The x, y and z components of four consecutive 3-vectors (12 consecutive f64 at `p`), one
/// register each.
///
/// # Safety
/// `p` must point to 12 consecutive readable `f64`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load3(p: *const f64) -> [__m256d; 3] {
    // r0 = x0 y0 z0 x1, r1 = y1 z1 x2 y2, r2 = z2 x3 y3 z3.
    // SAFETY: the caller's contract.
    let (r0, r1, r2) = unsafe {
        (
            _mm256_loadu_pd(p),
            _mm256_loadu_pd(p.add(4)),
            _mm256_loadu_pd(p.add(8)),
        )
    };
    // x: r0[0] r0[3] r1[2] r2[1], gathered as [r0[0], r2[1], r1[2], r0[3]] then lanes 1 and 3
    // swapped; y and z likewise (each permutation is its own inverse, see `store3`).
    let a = _mm256_blend_pd::<0b0010>(_mm256_blend_pd::<0b0100>(r0, r1), r2);
    let b = _mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b1001>(r0, r1), r2);
    let c = _mm256_blend_pd::<0b1001>(_mm256_blend_pd::<0b0010>(r0, r1), r2);
    [
        _mm256_permute4x64_pd::<0x6C>(a),
        _mm256_permute4x64_pd::<0xB1>(b),
        _mm256_permute4x64_pd::<0xC6>(c),
    ]
}

/// The inverse of [`load3`]: four 3-vectors stored as 12 consecutive f64 at `p`.
///
/// # Safety
/// `p` must point to 12 consecutive writable `f64` that nothing else borrows.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store3(p: *mut f64, v: [__m256d; 3]) {
    let a = _mm256_permute4x64_pd::<0x6C>(v[0]); // r0[0] r2[1] r1[2] r0[3]
    let b = _mm256_permute4x64_pd::<0xB1>(v[1]); // r1[0] r0[1] r2[2] r1[3]
    let c = _mm256_permute4x64_pd::<0xC6>(v[2]); // r2[0] r1[1] r0[2] r2[3]
    let r0 = _mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b0010>(a, b), c);
    let r1 = _mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b0010>(b, c), a);
    let r2 = _mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b0010>(c, a), b);
    // SAFETY: the caller's contract.
    unsafe {
        _mm256_storeu_pd(p, r0);
        _mm256_storeu_pd(p.add(4), r1);
        _mm256_storeu_pd(p.add(8), r2);
    }
}

/// Four f64 lanes as an array.
#[target_feature(enable = "avx2")]
#[inline]
fn lanes(x: __m256d) -> [f64; 4] {
    let mut out = [0.0; 4];
    // SAFETY: a store into a local array of four f64.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), x) };
    out
}

/// `vec::larger` lane by lane: b where b > a, else a.
#[target_feature(enable = "avx2")]
#[inline]
fn larger(a: __m256d, b: __m256d) -> __m256d {
    _mm256_blendv_pd(a, b, _mm256_cmp_pd::<_CMP_GT_OQ>(b, a))
}

/// Sums of products in nalgebra's order, (a0·b0 + a1·b1) + a2·b2.
#[target_feature(enable = "avx2")]
#[inline]
fn dot(a: [__m256d; 3], b: [__m256d; 3]) -> __m256d {
    _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(a[0], b[0]), _mm256_mul_pd(a[1], b[1])),
        _mm256_mul_pd(a[2], b[2]),
    )
}

/// a × b in nalgebra's order of operations.
#[target_feature(enable = "avx2")]
#[inline]
fn cross(a: [__m256d; 3], b: [__m256d; 3]) -> [__m256d; 3] {
    [
        _mm256_sub_pd(_mm256_mul_pd(a[1], b[2]), _mm256_mul_pd(a[2], b[1])),
        _mm256_sub_pd(_mm256_mul_pd(a[2], b[0]), _mm256_mul_pd(a[0], b[2])),
        _mm256_sub_pd(_mm256_mul_pd(a[0], b[1]), _mm256_mul_pd(a[1], b[0])),
    ]
}

/// Lane-wise a + s·b for 3-vectors (s one register): the scalar code's `a + b * s`.
#[target_feature(enable = "avx2")]
#[inline]
fn add_scaled(a: [__m256d; 3], b: [__m256d; 3], s: __m256d) -> [__m256d; 3] {
    std::array::from_fn(|q| _mm256_add_pd(a[q], _mm256_mul_pd(b[q], s)))
}

/// Lane-wise b·s for 3-vectors (s one register): the scalar code's `b * s`.
#[target_feature(enable = "avx2")]
#[inline]
fn scaled(b: [__m256d; 3], s: __m256d) -> [__m256d; 3] {
    std::array::from_fn(|q| _mm256_mul_pd(b[q], s))
}
