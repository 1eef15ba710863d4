//! The project's quaternion helpers (`physics::vec`: series exponential, rotation summed in
//! the order of the replaced hand-written type) against nalgebra's own equivalents
//! (`UnitQuaternion::from_scaled_axis`, `inverse_transform_vector`) on the hot-loop operations
//! (harness = false; `cargo bench -p fruitdem-sim --bench vec_ops`).
//!
//! The same kernel — one contact-law step as in `physics::law` (Kuwabara–Kono normal force,
//! Cundall–Strack spring rotated into the tangent plane, Coulomb cap, torque arm) followed by
//! the orientation update q ← exp(φ/2)⊗q and a body-frame rotation — is written once with the
//! helpers and once with nalgebra's methods, run over the same random contacts, and timed (CPU
//! time of the thread, `fruitdem_sim::cpu::thread_cpu_s`). The two results are compared: the
//! kernel sums must agree to rounding.
use fruitdem_sim::physics::vec::{inverse_rotate, rotated_by};
use fruitdem_sim::physics::{Quat, V3};
use nalgebra::{Quaternion, Unit};
use std::hint::black_box;

/// This thread's CPU time (s), 0 where the system does not tell.
fn cpu_s() -> f64 {
    fruitdem_sim::cpu::thread_cpu_s().unwrap_or(0.0)
}

/// A small deterministic generator (xorshift64*), values in [-1, 1).
struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

struct Case {
    n: [f64; 3],
    vc: [f64; 3],
    xi: [f64; 3],
    w: [f64; 3],
    q: [f64; 4],
    delta: f64,
}

const K: f64 = 2.0e5;
const C: f64 = 600.0;
const KT: f64 = 3.0e5;
const MU: f64 = 0.27;
const DT: f64 = 1e-4;
const R: f64 = 0.0378;

/// The contact-law part, shared by both kernels (plain nalgebra vector arithmetic).
#[inline(always)]
fn law_part(c: &Case) -> (V3, V3) {
    let n = V3::from(c.n);
    let vc = V3::from(c.vc);
    let mut xi = V3::from(c.xi);
    let delta_dot = -vc.dot(&n);
    let sd = c.delta.sqrt();
    let fn_ = (K * c.delta * sd + C * sd * delta_dot).max(0.0);
    let vt = vc - n * vc.dot(&n);
    let old2 = xi.norm_squared();
    let proj = xi - n * xi.dot(&n);
    let p2 = proj.norm_squared();
    xi = proj * (old2 / p2).sqrt();
    xi += vt * DT;
    let kt = KT * sd;
    let mut f = xi * (-kt);
    let cap = MU * fn_;
    let f2 = f.norm_squared();
    if f2 > cap * cap {
        f *= cap / f2.sqrt();
    }
    let ftot = n * fn_ + f;
    ((n * (-R)).cross(&ftot), n)
}

fn quat_of(c: &Case) -> Quat {
    Unit::new_unchecked(Quaternion::new(c.q[0], c.q[1], c.q[2], c.q[3]))
}

fn kernel_helpers(c: &Case) -> f64 {
    let (torque, n) = law_part(c);
    let q = rotated_by(quat_of(c), V3::from(c.w) * DT);
    let p = inverse_rotate(&q, -n);
    torque.x + torque.y + torque.z + p.x + p.y + p.z + q.w
}

fn kernel_native(c: &Case) -> f64 {
    let (torque, n) = law_part(c);
    let q = Quat::from_scaled_axis(V3::from(c.w) * DT) * quat_of(c);
    let p = q.inverse_transform_vector(&(-n));
    torque.x + torque.y + torque.z + p.x + p.y + p.z + q.w
}

fn main() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let cases: Vec<Case> = (0..4096)
        .map(|_| {
            let mut n = [rng.f(), rng.f(), rng.f()];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            n.iter_mut().for_each(|x| *x /= l);
            let mut q = [rng.f(), rng.f(), rng.f(), rng.f()];
            let lq = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            q.iter_mut().for_each(|x| *x /= lq);
            Case {
                n,
                vc: [rng.f(), rng.f(), rng.f()],
                xi: [1e-4 * rng.f(), 1e-4 * rng.f(), 1e-4 * rng.f()],
                w: [10.0 * rng.f(), 10.0 * rng.f(), 10.0 * rng.f()],
                q,
                delta: 1e-3 * (1.0 + rng.f()),
            }
        })
        .collect();
    let reps = 2_000;
    let mut results = Vec::new();
    for (name, kernel) in [
        ("physics::vec helpers", kernel_helpers as fn(&Case) -> f64),
        (
            "nalgebra from_scaled_axis etc.",
            kernel_native as fn(&Case) -> f64,
        ),
        (
            "physics::vec helpers (again)",
            kernel_helpers as fn(&Case) -> f64,
        ),
        (
            "nalgebra from_scaled_axis etc. (again)",
            kernel_native as fn(&Case) -> f64,
        ),
    ] {
        let c0 = cpu_s();
        let mut sum = 0.0;
        for _ in 0..reps {
            for c in black_box(&cases) {
                sum += kernel(black_box(c));
            }
        }
        let cpu = cpu_s() - c0;
        let per = cpu * 1e9 / (reps * cases.len()) as f64;
        println!("{name:36} {per:6.2} ns per kernel call (cpu), checksum {sum:.12e}");
        results.push(sum);
    }
    let rel = (results[0] - results[1]).abs() / results[0].abs();
    println!("relative checksum difference nalgebra methods vs helpers: {rel:.3e}");
    assert!(rel < 1e-9, "kernels disagree: {rel}");
}
