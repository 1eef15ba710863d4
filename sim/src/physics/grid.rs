//! Cell-grid neighbour search with a Verlet skin (physics.md §5).
//!
//! Apples are binned into a uniform grid of cubic cells of edge ≥ 2·R_max + skin over the
//! bounding box of their current positions (counting sort, no per-step allocation once the
//! buffers have grown); each apple is tested against the 27 surrounding cells, so the cost is
//! linear in the number of apples. The result is a list, per apple `i`, of the apples `j > i`
//! whose gap is below `skin`, sorted by `j`. The list stays valid while no apple has moved more
//! than half the skin since it was built.
use super::vec::V3;

/// Neighbour pairs (i < j) within `R_i + R_j + skin`, in compressed-row form.
#[derive(Debug, Default, Clone)]
pub struct NeighbourList {
    /// `start[i]..start[i+1]` indexes `list` for apple i (len n+1).
    pub start: Vec<u32>,
    /// Neighbour indices j > i, ascending within each row.
    pub list: Vec<u32>,
    cell_of: Vec<u32>,
    cell_start: Vec<u32>,
    sorted: Vec<u32>,
    row: Vec<u32>,
    fill: Vec<u32>,
}

impl NeighbourList {
    /// Rebuild for `pos`/`radius` with the given skin (m).
    pub fn build(&mut self, pos: &[V3], radius: &[f64], skin_m: f64) {
        self.build_on(pos, radius, skin_m, None);
    }

    /// [`NeighbourList::build`], with the rows of the apples split into `parts` contiguous
    /// ranges, the first built on the calling thread and the others on `pool`, if given (same
    /// list).
    pub fn build_on(
        &mut self,
        pos: &[V3],
        radius: &[f64],
        skin_m: f64,
        pool: Option<(&rayon::ThreadPool, usize)>,
    ) {
        let n = pos.len();
        self.start.clear();
        self.list.clear();
        self.start.push(0);
        if n == 0 {
            return;
        }
        let r_max = radius.iter().cloned().fold(0.0_f64, f64::max);
        let mut lo = pos[0];
        let mut hi = pos[0];
        for p in pos {
            lo = V3::new(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z));
            hi = V3::new(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z));
        }
        let mut cell = (2.0 * r_max + skin_m).max(1e-9);
        // Keep the cell count within a few per apple even if the cloud is sparse.
        let dims = |c: f64| {
            let f = |e: f64| ((e / c).floor() as usize).saturating_add(1);
            (f(hi.x - lo.x), f(hi.y - lo.y), f(hi.z - lo.z))
        };
        let mut d = dims(cell);
        let limit = 8 * n + 64;
        while d.0.saturating_mul(d.1).saturating_mul(d.2) > limit {
            cell *= 1.5;
            d = dims(cell);
        }
        let (nx, ny, nz) = d;
        let ncell = nx * ny * nz;
        let inv = 1.0 / cell;
        let coord = |p: V3| {
            let cx = (((p.x - lo.x) * inv) as usize).min(nx - 1);
            let cy = (((p.y - lo.y) * inv) as usize).min(ny - 1);
            let cz = (((p.z - lo.z) * inv) as usize).min(nz - 1);
            (cx, cy, cz)
        };
        self.cell_of.clear();
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for p in pos {
            let (cx, cy, cz) = coord(*p);
            let c = (cz * ny + cy) * nx + cx;
            self.cell_of.push(c as u32);
            self.cell_start[c + 1] += 1;
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.sorted.clear();
        self.sorted.resize(n, 0);
        {
            // Fill cells in ascending apple order (stable: deterministic); the cursor buffer
            // is kept between builds (no allocation once grown).
            self.fill.clear();
            self.fill.extend_from_slice(&self.cell_start[..ncell]);
            for (i, &c) in self.cell_of.iter().enumerate() {
                let slot = &mut self.fill[c as usize];
                self.sorted[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        let g = Cells {
            lo,
            inv,
            nx,
            ny,
            nz,
            cell_start: &self.cell_start,
            sorted: &self.sorted,
        };
        match pool {
            Some((p, t)) if t > 1 && n >= 2 * t => {
                // Rows of contiguous apple ranges, then concatenated in apple order: the same
                // list as the serial loop.
                let build = |c: usize| {
                    let (mut row, mut list, mut ends) = (Vec::new(), Vec::new(), Vec::new());
                    for i in n * c / t..n * (c + 1) / t {
                        g.row(i, pos, radius, skin_m, &mut row);
                        list.extend_from_slice(&row);
                        ends.push(list.len() as u32);
                    }
                    (list, ends)
                };
                let mut parts: Vec<(Vec<u32>, Vec<u32>)> = vec![(Vec::new(), Vec::new()); t];
                let done = std::sync::atomic::AtomicUsize::new(0);
                p.in_place_scope(|s| {
                    let (first, rest) = parts.split_at_mut(1);
                    for (k, slot) in rest.iter_mut().enumerate() {
                        let (build, done) = (&build, &done);
                        s.spawn(move |_| {
                            // Counted even if the build panics (the scope then re-raises it).
                            let _done = Done(done);
                            *slot = build(k + 1);
                        });
                    }
                    first[0] = build(0);
                    // Wait for the others here (briefly spinning, then yielding) rather than
                    // asleep at the end of the scope: a wake-up costs more than the wait.
                    let mut spins = 0u32;
                    while done.load(std::sync::atomic::Ordering::Acquire) < t - 1 {
                        if spins < 1 << 10 {
                            spins += 1;
                            std::hint::spin_loop();
                        } else {
                            std::thread::yield_now();
                        }
                    }
                });
                for (list, ends) in &parts {
                    let base = self.list.len() as u32;
                    self.list.extend_from_slice(list);
                    self.start.extend(ends.iter().map(|e| base + e));
                }
            }
            _ => {
                for i in 0..n {
                    g.row(i, pos, radius, skin_m, &mut self.row);
                    self.list.extend_from_slice(&self.row);
                    self.start.push(self.list.len() as u32);
                }
            }
        }
    }

    /// All pairs (i, j), i < j, in ascending order.
    pub fn pairs(&self) -> Vec<(u32, u32)> {
        let mut out = Vec::with_capacity(self.list.len());
        for i in 0..self.start.len().saturating_sub(1) {
            for &j in &self.list[self.start[i] as usize..self.start[i + 1] as usize] {
                out.push((i as u32, j));
            }
        }
        out
    }
}

/// Reference O(N²) search: all pairs (i < j) with |x_i − x_j| < R_i + R_j + skin, ascending.
pub fn brute_force_pairs(pos: &[V3], radius: &[f64], skin_m: f64) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            let cut = radius[i] + radius[j] + skin_m;
            if (pos[j] - pos[i]).norm_squared() < cut * cut {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

/// Counts a finished part of a parallel build when dropped.
struct Done<'a>(&'a std::sync::atomic::AtomicUsize);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, std::sync::atomic::Ordering::Release);
    }
}

/// The binned apples of one build.
struct Cells<'a> {
    lo: V3,
    inv: f64,
    nx: usize,
    ny: usize,
    nz: usize,
    cell_start: &'a [u32],
    sorted: &'a [u32],
}

impl Cells<'_> {
    /// Neighbours j > i of apple i within R_i + R_j + skin, ascending, into `row`.
    #[inline]
    fn row(&self, i: usize, pos: &[V3], radius: &[f64], skin_m: f64, row: &mut Vec<u32>) {
        let (nx, ny, nz) = (self.nx, self.ny, self.nz);
        let p = pos[i];
        let cx = (((p.x - self.lo.x) * self.inv) as usize).min(nx - 1);
        let cy = (((p.y - self.lo.y) * self.inv) as usize).min(ny - 1);
        let cz = (((p.z - self.lo.z) * self.inv) as usize).min(nz - 1);
        row.clear();
        let pi = p;
        let ri = radius[i];
        for z in cz.saturating_sub(1)..=(cz + 1).min(nz - 1) {
            for y in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                let x0 = cx.saturating_sub(1);
                let x1 = (cx + 1).min(nx - 1);
                let c0 = (z * ny + y) * nx + x0;
                let c1 = (z * ny + y) * nx + x1;
                let a = self.cell_start[c0] as usize;
                let b = self.cell_start[c1 + 1] as usize;
                for &j in &self.sorted[a..b] {
                    if (j as usize) <= i {
                        continue;
                    }
                    let cut = ri + radius[j as usize] + skin_m;
                    if (pos[j as usize] - pi).norm_squared() < cut * cut {
                        row.push(j);
                    }
                }
            }
        }
        row.sort_unstable();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rows built on a pool are the serial list, and both are the brute-force pairs.
    #[test]
    fn rows_on_a_pool_are_the_serial_list() {
        // 500 apples on a jittered lattice (deterministic), radii 36.8–38.8 mm, skin 11.6 mm.
        let mut pos = Vec::new();
        let mut radius = Vec::new();
        let mut h = 12345u64;
        let mut rnd = || {
            h ^= h << 13;
            h ^= h >> 7;
            h ^= h << 17;
            (h % 1_000_000) as f64 / 1e6
        };
        for k in 0..500 {
            let (x, y, z) = ((k % 10) as f64, ((k / 10) % 10) as f64, (k / 100) as f64);
            pos.push(V3::new(
                0.078 * x + 0.01 * rnd(),
                0.078 * y + 0.01 * rnd(),
                0.078 * z + 0.01 * rnd(),
            ));
            radius.push(0.0368 + 0.002 * rnd());
        }
        let skin = 0.3 * 0.0388;
        let mut serial = NeighbourList::default();
        serial.build(&pos, &radius, skin);
        assert_eq!(serial.pairs(), brute_force_pairs(&pos, &radius, skin));
        assert!(serial.list.len() > 1000, "{} pairs", serial.list.len());
        for threads in [2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads - 1)
                .build()
                .unwrap();
            let mut par = NeighbourList::default();
            par.build_on(&pos, &radius, skin, Some((&pool, threads)));
            assert_eq!(par.start, serial.start, "{threads} threads");
            assert_eq!(par.list, serial.list, "{threads} threads");
        }
    }
}
