//! Multi-impact bruise sites on one apple.
//!
//! Each apple's impacts are grouped, in time order, into sites by the great-circle distance on
//! the apple's surface (radius R) between body-frame contact points (ours):
//! - an impact joins the nearest existing site whose centre lies within the site radius, else it
//!   opens a new site; a site's centre is the point of its first impact and never moves (so sites
//!   cannot chain across the apple);
//! - the site radius is `--site-radius-m` when given, otherwise the bruise radius of the larger
//!   of the two (max(D_impact, D_site)/2, at least [`MIN_SITE_RADIUS_M`]), or
//!   [`FALLBACK_SITE_RADIUS_M`] when the model defines no diameter.
//!
//! Repeated impacts at one site are combined by a [`SiteRule`].
use crate::model::Bruise;
use serde::Serialize;

/// Site radius used when the model gives no bruise diameter and no `--site-radius-m` is set
/// (ours: 10 mm, about the contact diameter of a 30–45 N impact on a Jonagold).
pub const FALLBACK_SITE_RADIUS_M: f64 = 0.010;

/// Smallest reach of the default rule (ours: 2 mm): impacts closer than this are one spot,
/// and it bounds the number of sites per apple (about 4R²/r² ≈ 1,400 for R = 38 mm) even for
/// models whose bruise diameter tends to zero near their threshold.
pub const MIN_SITE_RADIUS_M: f64 = 0.002;

/// How repeated impacts at one site combine (ours; chosen on the command line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SiteRule {
    /// Depth, diameter, surface and volume of the site are the maxima over its impacts
    /// (the worst single impact; repeated impacts at one spot add nothing).
    #[default]
    Max,
    /// Depth and diameter are the maxima; surface and volume are the sums over the impacts
    /// (an upper bound: it assumes the bruised regions do not overlap).
    Cumulative,
}

/// A site being accumulated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Site {
    /// Site centre: unit vector in the apple's body frame (the first impact's point).
    pub centre_body_unit: [f64; 3],
    /// Impacts above threshold grouped here.
    pub impacts: u32,
    /// Simulated time of the first impact (s).
    pub first_time_s: f64,
    /// Simulated time of the worst impact (s).
    pub worst_time_s: f64,
    /// Site bruise depth (mm).
    pub depth_mm: Option<f64>,
    /// Site bruise diameter (mm).
    pub diameter_mm: Option<f64>,
    /// Site bruise surface (mm²).
    pub surface_mm2: Option<f64>,
    /// Site bruise volume (mm³).
    pub volume_mm3: Option<f64>,
}

fn max_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn sum_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x + y),
        (x, None) => x,
        (None, y) => y,
    }
}

/// Great-circle angle between two unit vectors (rad), robust near 0 and π.
pub fn angle_rad(a: [f64; 3], b: [f64; 3]) -> f64 {
    let cross = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let sin = (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
    let cos = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    sin.atan2(cos)
}

/// Normalise a vector; `None` when it has no direction.
pub fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n.is_finite() && n > 0.0).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

/// The sites of one apple, with a cache for a fast nearest-site search (dot products only).
#[derive(Debug, Clone, Default)]
pub struct SiteSet {
    /// The sites, in order of their first impact.
    pub sites: Vec<Site>,
    /// Per site: cos of the angle its own bruise radius spans on the apple (copied into the
    /// site's index entry, see [`Entry`]).
    cos_own: Vec<f64>,
    /// Largest chord (on the unit sphere) any site's own radius spans.
    max_own_chord: f64,
    /// Index of the site centres on a cube map of the unit sphere, built once there are many
    /// sites.
    grid: Option<CubeMap>,
    /// A row of the index overflowed ([`ROW_MAX_ENTRIES`]): the sites are searched one by one.
    scan_only: bool,
}

/// One site in the index: its number, its centre, and the cos of its own reach (a copy of
/// `SiteSet::cos_own`, so that the search reads nothing beyond the entries).
#[derive(Debug, Clone, Copy)]
struct Entry {
    site: u32,
    centre: [f64; 3],
    cos_own: f64,
}

/// The site centres by cell of a cube map: each direction belongs to the face of the cube
/// [−1, 1]³ its largest component points to, and within that face to one of
/// [`FACE_N`]² cells of its gnomonic coordinates (u, v) = (x_b, x_c)/|x_a| ∈ [−1, 1]².
/// Each u-row of a face keeps its entries cell after cell, so the cells of one row that a
/// search visits are one contiguous slice, and a new entry moves only the entries of its row.
#[derive(Debug, Clone)]
struct CubeMap {
    /// The rows, face after face ([`FACE_N`] per face).
    rows: Vec<Row>,
}

/// One u-row of a face of the [`CubeMap`], in one cache line.
#[derive(Debug, Clone, Default)]
#[repr(align(64))]
struct Row {
    /// Per cell v of the row, the index in `entries` of the first entry after the cell (the
    /// first cell starts at 0). u16 keeps the row in one cache line: a row holds at most
    /// [`ROW_MAX_ENTRIES`].
    end: [u16; FACE_N],
    /// The entries, cell after cell, in the order they were added within a cell.
    entries: Vec<Entry>,
}

/// Most entries a [`Row`] holds. Beyond, the apple's sites are searched one by one: with the
/// default site rule an apple has at most about 4R²/r² sites (1,400 for R = 38 mm, r = 2 mm),
/// a few hundredths of them in one row, so only a tiny fixed `--site-radius-m` gets there.
const ROW_MAX_ENTRIES: usize = u16::MAX as usize;
const _: () = assert!(
    std::mem::size_of::<Row>() == 64,
    "a row fills one cache line"
);

impl Row {
    /// Where the entries of cells `vl..=vh` are in `entries`.
    #[inline(always)]
    fn span(&self, vl: usize, vh: usize) -> std::ops::Range<usize> {
        let s = if vl == 0 {
            0
        } else {
            self.end[vl - 1] as usize
        };
        s..self.end[vh] as usize
    }
}

/// Sites per apple beyond which the index is used (ours; a speed choice only).
const GRID_FROM_SITES: usize = 48;
/// Cells per face edge of the cube map (ours; a speed choice only): cells of 0.125 in the
/// gnomonic coordinates, 7.2° at a face's centre and 3.6° at the middle of its edges.
const FACE_N: usize = 16;
/// Chord beyond which the search scans every site (the index would visit most cells anyway).
const GRID_MAX_CHORD: f64 = 0.9;
/// Lower bound of a direction's largest component |x_a| (1/√3 for a unit vector), less a
/// margin for rounding.
const FACE_T_MIN: f64 = 0.577_350_269_189_625_7 - 1e-9;
/// Slack added to every bound of a search (chords, sines, gnomonic coordinates): far above
/// their rounding errors, far below a cell.
const SEARCH_SLACK: f64 = 1e-9;

/// Cell of one gnomonic coordinate u ∈ [−1, 1] (outside values fall into the border cells).
fn face_coord(u: f64) -> usize {
    // Clamped first (a NaN stays NaN and casts to 0), so that the cast needs no saturation.
    ((u + 1.0) * (FACE_N as f64 / 2.0)).clamp(0.0, (FACE_N - 1) as f64) as i32 as usize
}

/// The two axes of a face of major axis `a`, in cyclic order.
fn face_axes(a: usize) -> (usize, usize) {
    [(1, 2), (2, 0), (0, 1)][a]
}

/// Cube-map cell of a direction `p` (any length but zero): the row (face 2·a, +1 when p_a < 0,
/// of its largest component a, ties to the lower axis; then u) and the cell v in that row.
fn cell_of(p: [f64; 3]) -> (usize, usize) {
    let (x, y, z) = (p[0].abs(), p[1].abs(), p[2].abs());
    let a = if x >= y && x >= z {
        0
    } else if y >= z {
        1
    } else {
        2
    };
    let (b, c) = face_axes(a);
    let t = p[a].abs();
    let face = 2 * a + usize::from(p[a] < 0.0);
    (face * FACE_N + face_coord(p[b] / t), face_coord(p[c] / t))
}

impl CubeMap {
    /// The index of `entries`, added in their order (`None` if a row would overflow).
    fn build(entries: impl Iterator<Item = Entry>) -> Option<Self> {
        let mut map = CubeMap {
            rows: vec![Row::default(); 6 * FACE_N],
        };
        for e in entries {
            map.insert(e).then_some(())?;
        }
        Some(map)
    }

    /// Add an entry at the end of its cell; `false` (and nothing added) when its row is full.
    fn insert(&mut self, e: Entry) -> bool {
        let (r, v) = cell_of(e.centre);
        let row = &mut self.rows[r];
        if row.entries.len() >= ROW_MAX_ENTRIES {
            return false;
        }
        row.entries.insert(row.end[v] as usize, e);
        for s in &mut row.end[v..] {
            *s += 1;
        }
        true
    }

    /// The entry of site `site` (whose centre is `centre`).
    fn entry_mut(&mut self, site: u32, centre: [f64; 3]) -> Option<&mut Entry> {
        let (r, v) = cell_of(centre);
        let row = &mut self.rows[r];
        let span = row.span(v, v);
        row.entries[span].iter_mut().find(|e| e.site == site)
    }

    /// Call `visit` for every entry whose centre may lie within the chord `chord` (on the unit
    /// sphere) of the unit vector `p`, and for some others.
    ///
    /// The directions within the angle θ of `p` (chord = 2·sin(θ/2)) form a cap. On a face of
    /// major axis a, the lines of constant u = x_b/x_a are the great circles through ±e_c;
    /// the cap meets the one of coordinate u when its distance from p is at most θ, i.e.
    /// (p_b − u·p_a)² ≤ sin²θ·(1 + u²), so the cap's u lie between the two roots of that
    /// quadratic when |p_a| > sin θ (the cap then lies on p_a's side of x_a = 0). The search
    /// visits, on each face the cap can reach, the cells of the (u, v) rectangle around it.
    fn for_each_near(&self, p: [f64; 3], chord: f64, mut visit: impl FnMut(&Entry)) {
        let reach = chord + SEARCH_SLACK;
        let sin = reach * (1.0 - 0.25 * reach * reach).max(0.0).sqrt() + SEARCH_SLACK;
        let sin2 = sin * sin;
        for a in 0..3 {
            let (b, c) = face_axes(a);
            let t = p[a].abs();
            // Every direction on a face of axis a has |x_a| ≥ 1/√3, and |x_a − p_a| ≤ chord:
            // the axis's two faces are out of reach when |p_a| + chord < 1/√3.
            if t + reach < FACE_T_MIN {
                continue;
            }
            let den = t * t - sin2;
            // Far from crossing x_a = 0 the cap lies on p_a's side of it and its u-range is
            // well conditioned; otherwise both faces of the axis are searched whole.
            if den > 1e-3 {
                let inv = 1.0 / den;
                // On the face, u = x_b/|x_a|: the roots for p_a > 0, mirrored for p_a < 0.
                let range = |k: usize| {
                    let (m, r) = (t * p[k], sin * (t * t + p[k] * p[k] - sin2).max(0.0).sqrt());
                    let (lo, hi) = ((m - r) * inv, (m + r) * inv);
                    let slack = SEARCH_SLACK * (1.0 + lo.abs().max(hi.abs()));
                    (face_coord(lo - slack), face_coord(hi + slack))
                };
                let face = 2 * a + usize::from(p[a] < 0.0);
                self.visit_rect(face, range(b), range(c), &mut visit);
            } else {
                let whole = (0, FACE_N - 1);
                for face in [2 * a, 2 * a + 1] {
                    self.visit_rect(face, whole, whole, &mut visit);
                }
            }
        }
    }

    /// Call `visit` for every entry of the cells u ∈ `ul..=uh`, v ∈ `vl..=vh` of `face`.
    #[inline(always)]
    fn visit_rect(
        &self,
        face: usize,
        (ul, uh): (usize, usize),
        (vl, vh): (usize, usize),
        visit: &mut impl FnMut(&Entry),
    ) {
        for row in &self.rows[face * FACE_N + ul..=face * FACE_N + uh] {
            for entry in &row.entries[row.span(vl, vh)] {
                visit(entry);
            }
        }
    }
}

/// Chord on the unit sphere of an angle whose cosine is `cos` (2·sin(α/2) = √(2 − 2·cos α)).
fn chord_of_cos(cos: f64) -> f64 {
    (2.0 - 2.0 * cos).max(0.0).sqrt()
}

/// cos of the angle a surface distance `d_m` spans on a sphere of radius `r_m` (−1 beyond π).
fn cos_of_distance(d_m: f64, r_m: f64) -> f64 {
    (d_m / r_m).min(std::f64::consts::PI).cos()
}

impl SiteSet {
    /// The site nearest to `point` among those within reach (angle ≤ the larger of the
    /// impact's and the site's radius), ties to the earlier site; `search_chord` (a chord of
    /// the unit sphere) bounds the reach.
    fn nearest(&self, point: [f64; 3], cos_imp: f64, search_chord: f64) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        let mut consider = |i: usize, c: [f64; 3], cos_own: f64| {
            let dot = c[0] * point[0] + c[1] * point[1] + c[2] * point[2];
            // Within the larger of the two radii: the smaller cosine.
            if dot >= cos_imp.min(cos_own)
                && best.is_none_or(|(bi, bd)| dot > bd || (dot == bd && i < bi))
            {
                best = Some((i, dot));
            }
        };
        match &self.grid {
            Some(grid) if search_chord < GRID_MAX_CHORD => {
                grid.for_each_near(point, search_chord, |e| {
                    consider(e.site as usize, e.centre, e.cos_own)
                });
            }
            _ => {
                for (i, s) in self.sites.iter().enumerate() {
                    consider(i, s.centre_body_unit, self.cos_own[i]);
                }
            }
        }
        best
    }

    /// Add one impact at `point` (unit, body frame); returns the site index.
    ///
    /// The impact joins the site with the smallest great-circle distance among those within
    /// the limit (fixed radius, else the bruise radius of the larger of the two); ties go to
    /// the earlier site.
    pub fn add_impact(
        &mut self,
        apple_radius_m: f64,
        point: [f64; 3],
        bruise: &Bruise,
        time_s: f64,
        fixed_radius_m: Option<f64>,
        rule: SiteRule,
    ) -> usize {
        let radius_of = |d_mm: Option<f64>| match fixed_radius_m {
            Some(r) => r,
            None => d_mm.map_or(FALLBACK_SITE_RADIUS_M, |d| {
                (d * 1e-3 / 2.0).max(MIN_SITE_RADIUS_M)
            }),
        };
        let cos_imp = cos_of_distance(radius_of(bruise.diameter_mm), apple_radius_m);
        let chord_imp = chord_of_cos(cos_imp);
        let best = self.nearest(point, cos_imp, chord_imp.max(self.max_own_chord));
        match best {
            None => {
                self.sites.push(Site {
                    centre_body_unit: point,
                    impacts: 1,
                    first_time_s: time_s,
                    worst_time_s: time_s,
                    depth_mm: bruise.depth_mm,
                    diameter_mm: bruise.diameter_mm,
                    surface_mm2: bruise.surface_mm2,
                    volume_mm3: bruise.volume_mm3,
                });
                self.cos_own.push(cos_imp);
                self.max_own_chord = self.max_own_chord.max(chord_imp);
                let idx = self.sites.len() - 1;
                let entry = Entry {
                    site: idx as u32,
                    centre: point,
                    cos_own: cos_imp,
                };
                if let Some(g) = &mut self.grid {
                    if !g.insert(entry) {
                        self.grid = None;
                        self.scan_only = true;
                    }
                } else if self.sites.len() > GRID_FROM_SITES && !self.scan_only {
                    let (sites, cos_own) = (&self.sites, &self.cos_own);
                    self.grid = CubeMap::build(sites.iter().zip(cos_own).enumerate().map(
                        |(i, (s, &c))| Entry {
                            site: i as u32,
                            centre: s.centre_body_unit,
                            cos_own: c,
                        },
                    ));
                    self.scan_only = self.grid.is_none();
                }
                idx
            }
            Some((i, _)) => {
                let s = &mut self.sites[i];
                s.impacts += 1;
                let worse = match (bruise.depth_mm, s.depth_mm) {
                    (Some(a), Some(b)) => a > b,
                    _ => bruise.volume_mm3.unwrap_or(0.0) > s.volume_mm3.unwrap_or(0.0),
                };
                if worse {
                    s.worst_time_s = time_s;
                }
                s.depth_mm = max_opt(s.depth_mm, bruise.depth_mm);
                s.diameter_mm = max_opt(s.diameter_mm, bruise.diameter_mm);
                match rule {
                    SiteRule::Max => {
                        s.surface_mm2 = max_opt(s.surface_mm2, bruise.surface_mm2);
                        s.volume_mm3 = max_opt(s.volume_mm3, bruise.volume_mm3);
                    }
                    SiteRule::Cumulative => {
                        s.surface_mm2 = sum_opt(s.surface_mm2, bruise.surface_mm2);
                        s.volume_mm3 = sum_opt(s.volume_mm3, bruise.volume_mm3);
                    }
                }
                if cos_imp < self.cos_own[i] {
                    self.cos_own[i] = cos_imp;
                    // The site's one grid entry holds a copy.
                    if let Some(g) = &mut self.grid {
                        if let Some(e) = g.entry_mut(i as u32, self.sites[i].centre_body_unit) {
                            e.cos_own = cos_imp;
                        }
                    }
                }
                self.max_own_chord = self.max_own_chord.max(chord_imp);
                i
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A direction near one of the cube's face centres, edges or corners half of the time
    /// (where caps span several faces), else anywhere.
    fn direction(rng: &mut ChaCha8Rng) -> [f64; 3] {
        let mut p = [0.0; 3];
        let near_edges = rng.random::<f64>() < 0.5;
        for x in &mut p {
            let u = 2.0 * rng.random::<f64>() - 1.0;
            *x = if near_edges {
                (if rng.random::<f64>() < 0.5 {
                    0.0
                } else {
                    u.signum()
                }) + 0.1 * u
            } else {
                u
            };
        }
        unit(p).unwrap_or([0.0, 0.0, 1.0])
    }

    #[test]
    fn cube_map_search_visits_every_centre_within_the_chord() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let centres: Vec<[f64; 3]> = (0..4000).map(|_| direction(&mut rng)).collect();
        let map = CubeMap::build(centres.iter().enumerate().map(|(i, &c)| Entry {
            site: i as u32,
            centre: c,
            cos_own: 1.0,
        }))
        .expect("no row overflows");
        let mut visited = vec![false; centres.len()];
        let (mut within, mut seen) = (0usize, 0usize);
        for q in 0..4000 {
            let p = direction(&mut rng);
            // Chords from 0.001 to the index's limit, most of them small.
            let chord = 0.001 + (GRID_MAX_CHORD - 0.001) * rng.random::<f64>().powi(3);
            visited.iter_mut().for_each(|v| *v = false);
            map.for_each_near(p, chord, |e| {
                assert!(!visited[e.site as usize], "entry {} visited twice", e.site);
                visited[e.site as usize] = true;
                seen += 1;
            });
            for (i, c) in centres.iter().enumerate() {
                let d = [c[0] - p[0], c[1] - p[1], c[2] - p[2]];
                if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() <= chord {
                    within += 1;
                    assert!(
                        visited[i],
                        "query {q}: centre {i} within {chord} of {p:?} missed"
                    );
                }
            }
        }
        // The search is much narrower than a full scan, and wider than the caps.
        assert!(
            seen < 4000 * centres.len() / 4,
            "{seen} visits for {within} within"
        );
        assert!(seen > within);
    }

    #[test]
    fn a_full_row_refuses_entries_and_keeps_the_ones_it_has() {
        let mut map = CubeMap::build(std::iter::empty()).expect("empty");
        let entry = |i: usize| Entry {
            site: i as u32,
            centre: unit([1.0, 1e-3 * (i % 7) as f64, 0.0]).expect("direction"),
            cos_own: 1.0,
        };
        for i in 0..ROW_MAX_ENTRIES {
            assert!(map.insert(entry(i)), "entry {i} fits");
        }
        assert!(!map.insert(entry(ROW_MAX_ENTRIES)), "the row is full");
        let mut n = 0;
        map.for_each_near([1.0, 0.0, 0.0], 0.1, |_| n += 1);
        assert_eq!(n, ROW_MAX_ENTRIES);
        // And a set whose index overflows searches its sites one by one.
        let mut set = SiteSet {
            scan_only: true,
            ..SiteSet::default()
        };
        let bruise = Bruise {
            depth_mm: Some(1.0),
            diameter_mm: Some(1.0),
            surface_mm2: None,
            volume_mm3: None,
        };
        for k in 0..100 {
            let angle = 0.01 * k as f64;
            let p = [angle.cos(), angle.sin(), 0.0];
            set.add_impact(0.04, p, &bruise, 0.0, Some(1e-4), SiteRule::Max);
        }
        assert_eq!(set.sites.len(), 100);
        assert!(set.grid.is_none());
    }
}
