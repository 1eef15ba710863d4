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
    /// site's grid entry, see [`Cell`]).
    cos_own: Vec<f64>,
    /// Largest chord (on the unit sphere) any site's own radius spans.
    max_own_chord: f64,
    /// Uniform grid of the cube [−1, 1]³ holding the site centres (unit vectors), built once
    /// there are many sites.
    grid: Option<Vec<Cell>>,
}

/// One grid cell: (site index, site centre, cos of the site's own reach), the last a copy of
/// `SiteSet::cos_own` so that the search reads nothing beyond the cell.
type Cell = Vec<(u32, [f64; 3], f64)>;

/// Sites per apple beyond which the grid index is used (ours; a speed choice only).
const GRID_FROM_SITES: usize = 48;
/// Grid cells per axis of the cube [−1, 1]³ (ours; a speed choice only): cells of 0.25,
/// about 7° on the unit sphere.
const GRID_N: usize = 8;
/// Chord beyond which the search scans every site (the grid would visit most cells anyway).
const GRID_MAX_CHORD: f64 = 0.9;

/// Grid coordinate of one component of a unit vector.
fn grid_coord(x: f64) -> usize {
    (((x + 1.0) * (GRID_N as f64 / 2.0)) as usize).min(GRID_N - 1)
}

fn cell_of(p: [f64; 3]) -> usize {
    (grid_coord(p[0]) * GRID_N + grid_coord(p[1])) * GRID_N + grid_coord(p[2])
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
                // Every centre within the chord lies in the box point ± chord (a small margin
                // absorbs rounding at cell borders).
                let reach = search_chord + 1e-9;
                let range = |x: f64| grid_coord(x - reach)..=grid_coord(x + reach);
                for a in range(point[0]) {
                    for b in range(point[1]) {
                        let row = (a * GRID_N + b) * GRID_N;
                        for c in range(point[2]) {
                            for &(i, centre, cos_own) in &grid[row + c] {
                                consider(i as usize, centre, cos_own);
                            }
                        }
                    }
                }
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
                if let Some(g) = &mut self.grid {
                    g[cell_of(point)].push((idx as u32, point, cos_imp));
                } else if self.sites.len() > GRID_FROM_SITES {
                    let mut g = vec![Vec::new(); GRID_N * GRID_N * GRID_N];
                    for (i, s) in self.sites.iter().enumerate() {
                        let c = s.centre_body_unit;
                        g[cell_of(c)].push((i as u32, c, self.cos_own[i]));
                    }
                    self.grid = Some(g);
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
                        let cell = &mut g[cell_of(self.sites[i].centre_body_unit)];
                        if let Some(e) = cell.iter_mut().find(|e| e.0 == i as u32) {
                            e.2 = cos_imp;
                        }
                    }
                }
                self.max_own_chord = self.max_own_chord.max(chord_imp);
                i
            }
        }
    }
}
