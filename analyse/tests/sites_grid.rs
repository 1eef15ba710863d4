//! The site index (a cube map of the unit sphere, used once an apple has many sites) assigns
//! every impact to the same site as a brute-force search written here from the rule in
//! sites.rs.
use fruitdem_analyse::model::Bruise;
use fruitdem_analyse::sites::{unit, SiteRule, SiteSet};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Feed 3,000 impacts at the points `point` draws to a [`SiteSet`] and check each against a
/// brute-force search: nearest by great-circle distance among the sites within
/// max(r_impact, r_site) (or the fixed radius), ties to the earlier site. Impacts from the
/// 1,500th on may be up to `d_max_mm` across (a wide search once the index is in use).
fn check_against_brute_force(
    seed: u64,
    fixed: Option<f64>,
    d_max_mm: f64,
    mut point: impl FnMut(&mut Lcg, usize) -> [f64; 3],
) {
    let r = 0.0378;
    let mut rng = Lcg(seed);
    let mut set = SiteSet::default();
    // Reference: centres and the largest bruise radius seen at each site (m).
    let mut centres: Vec<[f64; 3]> = Vec::new();
    let mut radius: Vec<f64> = Vec::new();
    for k in 0..3000 {
        let p = point(&mut rng, k);
        let d_top = if k < 1500 { 14.0 } else { d_max_mm };
        let d_mm = 1.0 + (d_top - 1.0) * rng.next() * rng.next();
        let bruise = Bruise {
            depth_mm: Some(1.0),
            diameter_mm: Some(d_mm),
            surface_mm2: None,
            volume_mm3: None,
        };
        let r_imp = fixed.unwrap_or((d_mm * 1e-3 / 2.0).max(0.002));
        let mut want: Option<(usize, f64)> = None;
        for (i, c) in centres.iter().enumerate() {
            let cos = (c[0] * p[0] + c[1] * p[1] + c[2] * p[2]).clamp(-1.0, 1.0);
            let dist = r * cos.acos();
            let lim = fixed.unwrap_or(r_imp.max(radius[i]));
            if dist <= lim * (1.0 + 1e-12) && want.is_none_or(|(_, d)| dist < d) {
                want = Some((i, dist));
            }
        }
        let got = set.add_impact(r, p, &bruise, k as f64, fixed, SiteRule::Max);
        match want {
            Some((i, _)) => {
                assert_eq!(got, i, "impact {k} at {p:?}");
                radius[i] = radius[i].max(r_imp);
            }
            None => {
                assert_eq!(got, centres.len(), "impact {k} at {p:?} opens a new site");
                centres.push(p);
                radius.push(r_imp);
            }
        }
    }
    assert!(
        centres.len() > 60,
        "the index is in use: {} sites",
        centres.len()
    );
}

#[test]
fn grid_matches_brute_force_nearest_site() {
    // Small sites; a fixed radius; and sites up to 60 mm across (a wide search, near the
    // index's limit of a full scan).
    for (fixed, d_max_mm) in [(None, 14.0), (Some(0.004), 14.0), (None, 60.0)] {
        check_against_brute_force(99, fixed, d_max_mm, |rng, k| {
            // Clustered near the poles half of the time (many sites in few cells, and points
            // near the cells' borders at ±z).
            let z: f64 = if k % 2 == 0 {
                1.0 - 0.02 * rng.next()
            } else {
                2.0 * rng.next() - 1.0
            };
            let z = if k % 4 == 0 { -z } else { z };
            let phi = 2.0 * std::f64::consts::PI * rng.next();
            let s = (1.0 - z * z).max(0.0).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        });
    }
}

#[test]
fn grid_matches_brute_force_at_cube_edges_and_corners() {
    // Points near the corners and edge midpoints of the cube [−1, 1]³, where a cap spans two
    // or three faces of the cube map, with some exactly on them (ties of the largest
    // component, and coordinates on cell borders).
    let anchors: Vec<[f64; 3]> = {
        let mut v = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                v.push([sx, sy, 0.0]);
                v.push([sx, 0.0, sy]);
                v.push([0.0, sx, sy]);
                for sz in [-1.0, 1.0] {
                    v.push([sx, sy, sz]);
                }
            }
        }
        v
    };
    for (fixed, d_max_mm) in [(None, 14.0), (Some(0.004), 14.0), (None, 60.0)] {
        check_against_brute_force(7, fixed, d_max_mm, |rng, k| {
            let a = anchors[(rng.next() * anchors.len() as f64) as usize % anchors.len()];
            let spread = if k % 5 == 0 { 0.0 } else { 0.4 };
            unit([
                a[0] + spread * (2.0 * rng.next() - 1.0),
                a[1] + spread * (2.0 * rng.next() - 1.0),
                a[2] + spread * (2.0 * rng.next() - 1.0),
            ])
            .expect("anchors are ±1 or 0 per axis, moved by at most 0.4: never the origin")
        });
    }
}
