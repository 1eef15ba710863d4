//! The site index (a uniform grid of the cube around the unit sphere, used once an apple has
//! many sites) assigns every impact to the same site as a brute-force search written here from
//! the rule in sites.rs.
use fruitdem_analyse::model::Bruise;
use fruitdem_analyse::sites::{SiteRule, SiteSet};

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

#[test]
fn grid_matches_brute_force_nearest_site() {
    let r = 0.0378;
    let mut rng = Lcg(99);
    // Small sites; a fixed radius; and sites up to 60 mm across (a wide search, near the
    // grid's limit of a full scan).
    for (fixed, d_max_mm) in [(None, 14.0), (Some(0.004), 14.0), (None, 60.0)] {
        let mut set = SiteSet::default();
        // Reference: centres and the largest bruise radius seen at each site (m).
        let mut centres: Vec<[f64; 3]> = Vec::new();
        let mut radius: Vec<f64> = Vec::new();
        for k in 0..3000 {
            // Clustered near the poles half of the time (many sites in few cells, and points near
            // the cells' borders at ±z).
            let z: f64 = if k % 2 == 0 {
                1.0 - 0.02 * rng.next()
            } else {
                2.0 * rng.next() - 1.0
            };
            let z = if k % 4 == 0 { -z } else { z };
            let phi = 2.0 * std::f64::consts::PI * rng.next();
            let s = (1.0 - z * z).max(0.0).sqrt();
            let p = [s * phi.cos(), s * phi.sin(), z];
            // The wide sites come once the grid is in use.
            let d_top = if k < 1500 { 14.0 } else { d_max_mm };
            let d_mm = 1.0 + (d_top - 1.0) * rng.next() * rng.next();
            let bruise = Bruise {
                depth_mm: Some(1.0),
                diameter_mm: Some(d_mm),
                surface_mm2: None,
                volume_mm3: None,
            };
            let r_imp = fixed.unwrap_or((d_mm * 1e-3 / 2.0).max(0.002));
            // Brute force: nearest by great-circle distance among sites within
            // max(r_imp, r_site); ties to the earlier site.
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
                    assert_eq!(got, i, "impact {k}");
                    radius[i] = radius[i].max(r_imp);
                }
                None => {
                    assert_eq!(got, centres.len(), "impact {k} opens a new site");
                    centres.push(p);
                    radius.push(r_imp);
                }
            }
        }
        assert!(
            centres.len() > 60,
            "the grid is in use: {} sites",
            centres.len()
        );
    }
}
