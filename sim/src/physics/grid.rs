//! Cell-grid neighbour search with a Verlet skin (physics.md §5).
//!
//! Apples are binned into a uniform grid of cubic cells of edge ≥ 2·R_max + skin over the
//! bounding box of their current positions (counting sort, no per-step allocation once the
//! buffers have grown); the apples of each cell are tested against those of its own cell and
//! of the 13 of its 26 neighbour cells that come after it in the grid's order, so that each
//! pair is tested once and the cost is linear in the number of apples. The pairs found are
//! then sorted into a list, per apple `i`, of the apples `j > i` whose gap is below `skin`,
//! sorted by `j` (a counting sort by `i`, then each row). The list stays valid while no apple
//! has moved more than half the skin since it was built.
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
    /// `(x, y, z, R)` of `sorted[k]` at `k`: each cell's candidates side by side in memory.
    packed: Vec<[f64; 4]>,
    /// The pairs found by a build on one thread, each as `i << 32 | j` (i < j), in the order
    /// the cells were visited.
    keys: Vec<u64>,
    fill: Vec<u32>,
}

impl NeighbourList {
    /// Rebuild for `pos`/`radius` with the given skin (m).
    pub fn build(&mut self, pos: &[V3], radius: &[f64], skin_m: f64) {
        self.build_on(pos, radius, skin_m, None);
    }

    /// [`NeighbourList::build`], split into `t` parts if `pool` is given, the first on the
    /// calling thread and the others on `pool`: the search by contiguous ranges of cells, then
    /// the rows by contiguous ranges of apples (the same list).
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
        self.packed.clear();
        self.packed.extend(self.sorted.iter().map(|&j| {
            let (p, r) = (pos[j as usize], radius[j as usize]);
            [p.x, p.y, p.z, r]
        }));
        let g = Cells {
            nx,
            ny,
            nz,
            cell_start: &self.cell_start,
            sorted: &self.sorted,
            packed: &self.packed,
            skin_m,
        };
        let t = parts(pool, n);
        match pool {
            Some((p, _)) if t > 1 => {
                // The pairs of contiguous ranges of cells with about equal numbers of apples,
                // then the rows of contiguous ranges of apples from all of them, concatenated
                // in apple order: the same list as the serial build.
                let cut = |c: usize| match c {
                    0 => 0,
                    c if c == t => ncell,
                    c => self.cell_of[self.sorted[n * c / t] as usize] as usize,
                };
                let cells: Vec<usize> = (0..=t).map(cut).collect();
                let keys = on_parts(p, t, |c| {
                    let mut keys = Vec::new();
                    g.pairs(cells[c]..cells[c + 1], &mut keys);
                    keys
                });
                let all: Vec<&[u64]> = keys.iter().map(|k| k.as_slice()).collect();
                let rows = on_parts(p, t, |c| {
                    let (mut start, mut list, mut fill) = (Vec::new(), Vec::new(), Vec::new());
                    let apples = n * c / t..n * (c + 1) / t;
                    rows_of(&all, apples, &mut start, &mut list, &mut fill);
                    (start, list)
                });
                for (start, list) in &rows {
                    let base = self.list.len() as u32;
                    self.list.extend_from_slice(list);
                    self.start.extend(start[1..].iter().map(|e| base + e));
                }
            }
            _ => {
                self.keys.clear();
                g.pairs(0..ncell, &mut self.keys);
                let (start, list, fill) = (&mut self.start, &mut self.list, &mut self.fill);
                rows_of(&[&self.keys], 0..n, start, list, fill);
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

/// Into how many parts work over `n` apples splits on `pool` (its thread count, given with
/// it): 1 without a pool, with one thread or with fewer than two apples per part.
pub(crate) fn parts(pool: Option<(&rayon::ThreadPool, usize)>, n: usize) -> usize {
    match pool {
        Some((_, t)) if t > 1 && n >= 2 * t => t,
        _ => 1,
    }
}

/// `part(c)` for c in 0..t: part 0 on the calling thread, the others on `pool`; their results
/// in part order.
pub(crate) fn on_parts<T: Send + Default + Clone>(
    pool: &rayon::ThreadPool,
    t: usize,
    part: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let mut out = vec![T::default(); t];
    let done = std::sync::atomic::AtomicUsize::new(0);
    pool.in_place_scope(|s| {
        let (first, rest) = out.split_at_mut(1);
        for (k, slot) in rest.iter_mut().enumerate() {
            let (part, done) = (&part, &done);
            s.spawn(move |_| {
                // Counted even if the part panics (the scope then re-raises it).
                let _done = Done(done);
                *slot = part(k + 1);
            });
        }
        first[0] = part(0);
        // Wait for the others here (briefly spinning, then yielding) rather than asleep at
        // the end of the scope: a wake-up costs more than the wait.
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
    out
}

/// The rows of apples `rows` from the pairs `keys` (`i << 32 | j`, any order): `start` gets
/// `rows.len() + 1` offsets from 0, `list` each row's `j`s in ascending order (a counting sort
/// by `i` with the cursors in `fill`, then each row sorted).
fn rows_of(
    keys: &[&[u64]],
    rows: std::ops::Range<usize>,
    start: &mut Vec<u32>,
    list: &mut Vec<u32>,
    fill: &mut Vec<u32>,
) {
    let (lo, m) = (rows.start as u64, rows.len());
    // Each key of these rows with its row's index among them.
    let in_rows = || {
        keys.iter().flat_map(|k| k.iter()).filter_map(move |&k| {
            let r = (k >> 32).wrapping_sub(lo);
            (r < m as u64).then_some((r as usize, k as u32))
        })
    };
    start.clear();
    start.resize(m + 1, 0);
    for (r, _) in in_rows() {
        start[r + 1] += 1;
    }
    for r in 0..m {
        start[r + 1] += start[r];
    }
    list.clear();
    list.resize(start[m] as usize, 0);
    fill.clear();
    fill.extend_from_slice(&start[..m]);
    for (r, j) in in_rows() {
        let slot = &mut fill[r];
        list[*slot as usize] = j;
        *slot += 1;
    }
    for r in 0..m {
        list[start[r] as usize..start[r + 1] as usize].sort_unstable();
    }
}

/// The binned apples of one build.
struct Cells<'a> {
    nx: usize,
    ny: usize,
    nz: usize,
    cell_start: &'a [u32],
    sorted: &'a [u32],
    packed: &'a [[f64; 4]],
    skin_m: f64,
}

impl Cells<'_> {
    /// The pairs within R_i + R_j + skin of the apples in `cells` with those of their cell
    /// and of the 13 neighbour cells after theirs in the grid's order (so that each pair of
    /// the whole grid is tested once), appended to `keys` as `min << 32 | max` of the two
    /// apples. Each candidate is tested without a branch: its key is written, and kept if
    /// it passes.
    fn pairs(&self, cells: std::ops::Range<usize>, keys: &mut Vec<u64>) {
        let (nx, ny, nz) = (self.nx, self.ny, self.nz);
        let cs = self.cell_start;
        for c in cells {
            let (a, b) = (cs[c] as usize, cs[c + 1] as usize);
            if a == b {
                continue;
            }
            let (cx, cy, cz) = (c % nx, (c / nx) % ny, c / (nx * ny));
            let (x0, x1) = (cx.saturating_sub(1), (cx + 1).min(nx - 1));
            // The runs of cells after this one: its x neighbour (right after its own apples,
            // so one run with them), the row of y + 1, and the three rows of z + 1.
            let mut runs = [(0usize, 0usize); 4];
            let mut nr = 0;
            let own_end = if cx + 1 < nx { cs[c + 2] } else { cs[c + 1] } as usize;
            if cy + 1 < ny {
                let r = (cz * ny + cy + 1) * nx;
                runs[nr] = (cs[r + x0] as usize, cs[r + x1 + 1] as usize);
                nr += 1;
            }
            if cz + 1 < nz {
                for y in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                    let r = ((cz + 1) * ny + y) * nx;
                    runs[nr] = (cs[r + x0] as usize, cs[r + x1 + 1] as usize);
                    nr += 1;
                }
            }
            let most_after: usize = runs[..nr].iter().map(|&(a, b)| b - a).sum();
            for k in a..b {
                let (i, q) = (self.sorted[k], self.packed[k]);
                let p = V3::new(q[0], q[1], q[2]);
                let base = keys.len();
                keys.resize(base + most_after + (own_end - k - 1), 0);
                let out = &mut keys[base..];
                let mut len = 0;
                let mut test = |(a, b): (usize, usize)| {
                    for (&j, o) in self.sorted[a..b].iter().zip(&self.packed[a..b]) {
                        let cut = q[3] + o[3] + self.skin_m;
                        let near = (V3::new(o[0], o[1], o[2]) - p).norm_squared() < cut * cut;
                        let (lo, hi) = (i.min(j), i.max(j));
                        out[len] = (lo as u64) << 32 | hi as u64;
                        len += usize::from(near);
                    }
                };
                test((k + 1, own_end));
                for &r in &runs[..nr] {
                    test(r);
                }
                keys.truncate(base + len);
            }
        }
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

    /// The brute-force pairs as compressed rows (what a build must give).
    fn brute_rows(pos: &[V3], radius: &[f64], skin: f64) -> (Vec<u32>, Vec<u32>) {
        let mut start = vec![0u32];
        let mut list = Vec::new();
        let pairs = brute_force_pairs(pos, radius, skin);
        for i in 0..pos.len() as u32 {
            list.extend(pairs.iter().filter(|p| p.0 == i).map(|p| p.1));
            start.push(list.len() as u32);
        }
        (start, list)
    }

    /// Clouds of every shape the grid meets at its edges give exactly the brute-force rows,
    /// on one thread and in two and three parts: none or one apple, a few, a dense jittered
    /// block, a flat layer (one cell high), lines along x and along z (one cell wide), a sparse
    /// cloud (cells enlarged to keep their count down), two far clusters, all apples on one
    /// point, and apples exactly on the cell borders. Each build reuses the buffers of the one
    /// before, as the step's rebuilds do.
    #[test]
    fn every_cloud_gives_the_brute_force_rows() {
        let mut h = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move || {
            h ^= h << 13;
            h ^= h >> 7;
            h ^= h << 17;
            (h % 1_000_000) as f64 / 1e6
        };
        type Shape = fn(usize, f64, f64, f64) -> V3;
        let shapes: [(&str, Shape); 9] = [
            ("block", |k, a, b, c| {
                let m = 7;
                V3::new(
                    0.078 * (k % m) as f64 + 0.01 * a,
                    0.078 * ((k / m) % m) as f64 + 0.01 * b,
                    0.078 * (k / (m * m)) as f64 + 0.01 * c,
                )
            }),
            ("layer", |k, a, b, _| {
                V3::new(
                    0.07 * (k % 20) as f64 + 0.02 * a,
                    0.07 * (k / 20) as f64 + 0.02 * b,
                    0.3,
                )
            }),
            ("line x", |k, a, _, _| {
                V3::new(0.06 * k as f64 + 0.03 * a, 0.0, 0.0)
            }),
            ("line z", |k, _, _, c| {
                V3::new(0.1, -0.2, 0.06 * k as f64 + 0.03 * c)
            }),
            ("sparse", |_, a, b, c| V3::new(40.0 * a, 30.0 * b, 20.0 * c)),
            ("clusters", |k, a, b, c| {
                let far = if k % 2 == 0 { 0.0 } else { 25.0 };
                V3::new(far + 0.3 * a, 0.3 * b, far + 0.3 * c)
            }),
            ("one point", |_, _, _, _| V3::new(1.0, 2.0, 3.0)),
            ("borders", |k, _, _, _| {
                // Multiples of the cell edge from the first apple (2 R_max + skin).
                let e = 2.0 * 0.045 + 0.3 * 0.045;
                V3::new(
                    e * (k % 6) as f64,
                    e * ((k / 6) % 6) as f64,
                    e * (k / 36) as f64,
                )
            }),
            ("heap", |_, a, b, c| V3::new(0.5 * a, 0.5 * b, 0.5 * c * c)),
        ];
        let pools: Vec<(usize, rayon::ThreadPool)> = [2usize, 3]
            .into_iter()
            .map(|t| {
                let p = rayon::ThreadPoolBuilder::new()
                    .num_threads(t - 1)
                    .build()
                    .unwrap();
                (t, p)
            })
            .collect();
        let mut nl = NeighbourList::default();
        let mut pairs_seen = 0;
        for (name, shape) in shapes {
            for n in [0usize, 1, 2, 3, 4, 7, 50, 300] {
                let pos: Vec<V3> = (0..n).map(|k| shape(k, rnd(), rnd(), rnd())).collect();
                // Radii 30–45 mm; on the borders all 45 mm, so that the cell edge is the one
                // "borders" assumes and the gaps along the axes are exactly the skin (not a
                // pair: the test is `<`).
                let radius: Vec<f64> = (0..n)
                    .map(|_| {
                        if name == "borders" {
                            0.045
                        } else {
                            0.030 + 0.015 * rnd()
                        }
                    })
                    .collect();
                let skin = 0.3 * 0.045;
                let want = brute_rows(&pos, &radius, skin);
                pairs_seen += want.1.len();
                nl.build(&pos, &radius, skin);
                assert_eq!(
                    (&nl.start, &nl.list),
                    (&want.0, &want.1),
                    "{name}, {n}, serial"
                );
                for (t, p) in &pools {
                    nl.build_on(&pos, &radius, skin, Some((p, *t)));
                    assert_eq!(
                        (&nl.start, &nl.list),
                        (&want.0, &want.1),
                        "{name}, {n}, {t}"
                    );
                }
            }
        }
        // The shapes are close enough to have pairs (one point alone: 300 · 299 / 2 + ...).
        assert!(pairs_seen > 50_000, "{pairs_seen} pairs");
    }
}
