//! Initial placement of the apples.
//!
//! Random fill **(ours)**: a loose cubic lattice of spacing d = 2.2·R_max inside the box
//! footprint, layer above layer from the floor upward as high as needed (above the rim if
//! necessary: the side walls are infinite planes, so apples placed above the box fall into it
//! during settling). Each apple sits at its lattice site plus a uniform jitter that keeps it
//! inside its own cell of edge d, so no two apples overlap and none touches a wall. Full layers
//! are filled bottom-up; the sites of the top layer are drawn at random. Radii are uniform in
//! [radius_min_m, radius_max_m]; orientations are uniformly random unit quaternions; apples
//! start at rest. The apples are numbered in the order of placement, or by lattice column
//! across the box's longer side ([`Numbering`]; by default the apple count decides). All random
//! numbers come from `ChaCha8Rng::seed_from_u64(seed)`, in a fixed order, so a fill is
//! identical on every machine.
//!
//! Explicit apples are placed as given, with their velocities and the identity orientation.
use super::vec::{normalized, Quat, V3};
use super::world::AppleInit;
use crate::scenario::{BoxConfig, ExplicitApple, Numbering, RandomFill};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Lattice spacing as a multiple of the largest diameter **(ours)**.
pub const LATTICE_SPACING_PER_DIAMETER: f64 = 1.1;

/// Place a random fill; an error text if the footprint cannot hold a single apple.
pub fn random_fill(
    fill: &RandomFill,
    container: &BoxConfig,
    seed: u64,
) -> Result<Vec<AppleInit>, String> {
    let r_min = fill.radius_min_m;
    let r_max = fill.radius_max_m.max(r_min);
    let d = 2.0 * r_max * LATTICE_SPACING_PER_DIAMETER;
    let nx = (container.length_x_m / d).floor() as usize;
    let ny = (container.width_y_m / d).floor() as usize;
    if nx == 0 || ny == 0 || r_min.is_nan() || r_min <= 0.0 {
        return Err(format!(
            "apples.random: a box floor of {} m × {} m cannot hold apples of radius up to {} m \
             (needs at least {:.4} m each way); enlarge the box or reduce radius_max_m",
            container.length_x_m, container.width_y_m, r_max, d
        ));
    }
    let per_layer = nx * ny;
    let count = fill.count as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x0 = -(nx as f64) * d / 2.0 + d / 2.0;
    let y0 = -(ny as f64) * d / 2.0 + d / 2.0;
    let mut sites: Vec<(usize, usize, usize)> = Vec::with_capacity(count);
    let full = count / per_layer;
    for l in 0..full {
        for iy in 0..ny {
            for ix in 0..nx {
                sites.push((ix, iy, l));
            }
        }
    }
    let rest = count - full * per_layer;
    if rest > 0 {
        let mut top: Vec<(usize, usize, usize)> = (0..ny)
            .flat_map(|iy| (0..nx).map(move |ix| (ix, iy, full)))
            .collect();
        // Partial Fisher–Yates: the first `rest` entries are a uniform random subset.
        for k in 0..rest {
            let m = k + rng.random_range(0..(top.len() - k));
            top.swap(k, m);
        }
        let mut chosen = top[..rest].to_vec();
        chosen.sort_unstable_by_key(|&(ix, iy, _)| (iy, ix));
        sites.extend(chosen);
    }
    let mut out = Vec::with_capacity(count);
    for &(ix, iy, l) in &sites {
        let r = if r_max > r_min {
            r_min + (r_max - r_min) * rng.random::<f64>()
        } else {
            r_min
        };
        let slack = (0.5 * d - r) * 0.999;
        let mut jit = || slack * (2.0 * rng.random::<f64>() - 1.0);
        let (jx, jy, jz) = (jit(), jit(), jit());
        let pos = V3::new(
            x0 + ix as f64 * d + jx,
            y0 + iy as f64 * d + jy,
            0.5 * d + l as f64 * d + jz,
        );
        // Uniform random rotation (Shoemake 1992).
        let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
        let tau = std::f64::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        let q = normalized(
            b * (tau * u3).cos(),
            a * (tau * u2).sin(),
            a * (tau * u2).cos(),
            b * (tau * u3).sin(),
        );
        out.push(AppleInit {
            position_m: pos,
            velocity_m_per_s: V3::zeros(),
            angular_velocity_rad_per_s: V3::zeros(),
            orientation: q,
            radius_m: r,
        });
    }
    if fill.numbering.resolve(fill.count) == Numbering::Columns {
        // The same apples, renumbered by site: column along the longer horizontal side, then
        // across it, then layer (a sort of distinct keys, so the order is fully determined).
        let along_x = container.length_x_m >= container.width_y_m;
        let mut order: Vec<usize> = (0..count).collect();
        order.sort_unstable_by_key(|&k| {
            let (ix, iy, l) = sites[k];
            if along_x {
                (ix, iy, l)
            } else {
                (iy, ix, l)
            }
        });
        out = order.into_iter().map(|k| out[k]).collect();
    }
    Ok(out)
}

/// Explicit apples as given (identity orientation).
pub fn explicit(apples: &[ExplicitApple]) -> Vec<AppleInit> {
    apples
        .iter()
        .map(|a| AppleInit {
            position_m: V3::from(a.position_m),
            velocity_m_per_s: V3::from(a.velocity_m_per_s),
            angular_velocity_rad_per_s: V3::from(a.angular_velocity_rad_per_s),
            orientation: Quat::identity(),
            radius_m: a.radius_m,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::preset;

    /// Lattice column (x, y) and layer of an apple, recovered from its position alone (the
    /// jitter keeps it within half a spacing of its site).
    fn site_of(a: &AppleInit, d: f64, x0: f64, y0: f64) -> (i64, i64, i64) {
        let p = a.position_m;
        (
            ((p.x - x0) / d).round() as i64,
            ((p.y - y0) / d).round() as i64,
            ((p.z - 0.5 * d) / d).round() as i64,
        )
    }

    /// The lattice site of each apple of a fill of spacing `d` in a `length_x_m` × `width_y_m`
    /// floor (the origin of [`random_fill`]'s lattice, from the box alone).
    fn sites(
        apples: &[AppleInit],
        d: f64,
        length_x_m: f64,
        width_y_m: f64,
    ) -> Vec<(i64, i64, i64)> {
        let (nx, ny) = ((length_x_m / d).floor(), (width_y_m / d).floor());
        let (x0, y0) = (-nx * d / 2.0 + d / 2.0, -ny * d / 2.0 + d / 2.0);
        apples.iter().map(|a| site_of(a, d, x0, y0)).collect()
    }

    /// Whether two fills hold the same apples (positions, radii, orientations), in any order.
    fn same_apples(a: &[AppleInit], b: &[AppleInit]) -> bool {
        let mut ka: Vec<[u64; 8]> = a.iter().map(key).collect();
        let mut kb: Vec<[u64; 8]> = b.iter().map(key).collect();
        ka.sort_unstable();
        kb.sort_unstable();
        ka == kb
    }

    /// Bit pattern of everything an apple starts with, to compare fills as sets.
    fn key(a: &AppleInit) -> [u64; 8] {
        let (p, q) = (a.position_m, a.orientation);
        [
            p.x.to_bits(),
            p.y.to_bits(),
            p.z.to_bits(),
            a.radius_m.to_bits(),
            q.i.to_bits(),
            q.j.to_bits(),
            q.k.to_bits(),
            q.w.to_bits(),
        ]
    }

    #[test]
    fn columns_numbering_is_the_layer_fill_renumbered_column_by_column() {
        // The bulk bin: 14 × 11 sites per layer, 12 full layers and a partial 13th.
        let s = preset("bulk_bin").unwrap();
        let mut fill = s.apples.random.clone().unwrap();
        assert_eq!(fill.numbering, Numbering::Columns);
        let cols = random_fill(&fill, &s.container, 7).unwrap();
        fill.numbering = Numbering::Layers;
        let layers = random_fill(&fill, &s.container, 7).unwrap();
        assert_eq!(cols.len(), 2000);
        assert_eq!(layers.len(), 2000);

        // The same apples (positions, radii, orientations), only renumbered.
        assert!(same_apples(&cols, &layers));

        // 14 × 11 sites per layer.
        let d = 2.0 * fill.radius_max_m * LATTICE_SPACING_PER_DIAMETER;
        let (lx, wy) = (s.container.length_x_m, s.container.width_y_m);
        let (sc, sl) = (sites(&cols, d, lx, wy), sites(&layers, d, lx, wy));
        // Columns: x, then y, then height, strictly increasing (one apple per site).
        assert!(sc.windows(2).all(|w| w[0] < w[1]), "columns order broken");
        assert_eq!((sc[0].0, sc[1999].0), (0, 13));
        // Layers: height, then y, then x.
        let by_layer = |s: &(i64, i64, i64)| (s.2, s.1, s.0);
        assert!(
            sl.windows(2).all(|w| by_layer(&w[0]) < by_layer(&w[1])),
            "layers order broken"
        );
        assert_eq!((sl[0].2, sl[1999].2), (0, 12));
        // The first half of the column numbering spans the full height, and has (nearly)
        // half of the bottom layer: what makes the two threads' shares alike.
        let half = &sc[..1000];
        assert_eq!(half.iter().map(|s| s.2).max(), Some(12));
        let bottom = half.iter().filter(|s| s.2 == 0).count();
        assert!((70..=84).contains(&bottom), "{bottom} of 154 bottom sites");
    }

    /// A fill of `count` apples in a `length_x_m` × `width_y_m` box, numbered `numbering`.
    fn fill_of(
        count: u32,
        length_x_m: f64,
        width_y_m: f64,
        numbering: Numbering,
    ) -> Vec<AppleInit> {
        let s = preset("signal3").unwrap();
        let mut fill = s.apples.random.clone().unwrap();
        fill.count = count;
        fill.numbering = numbering;
        let mut container = s.container.clone();
        container.length_x_m = length_x_m;
        container.width_y_m = width_y_m;
        random_fill(&fill, &container, 3).unwrap()
    }

    #[test]
    fn auto_numbering_is_layers_below_the_threshold_and_columns_from_it() {
        use crate::scenario::AUTO_COLUMNS_FROM_APPLES as N;
        for (count, expected) in [(N - 1, Numbering::Layers), (N, Numbering::Columns)] {
            let auto: Vec<_> = fill_of(count, 2.0, 1.5, Numbering::Auto)
                .iter()
                .map(key)
                .collect();
            let want: Vec<_> = fill_of(count, 2.0, 1.5, expected).iter().map(key).collect();
            let other = if expected == Numbering::Layers {
                Numbering::Columns
            } else {
                Numbering::Layers
            };
            let not: Vec<_> = fill_of(count, 2.0, 1.5, other).iter().map(key).collect();
            assert_eq!(auto, want, "{count} apples: auto is not {expected:?}");
            assert_ne!(auto, not, "{count} apples: the two numberings coincide");
        }
        // The parallel step's default threshold is the same count, so that every box it
        // splits by default is split into vertical slabs.
        assert_eq!(
            N as usize,
            crate::physics::world::DEFAULT_PARALLEL_MIN_APPLES
        );
    }

    #[test]
    fn columns_cut_across_the_longer_side() {
        // 0.6 m × 1.2 m: the columns run along y, so the first half of the ids is the half of
        // the box with the smaller y (a plane across the longer side between the halves).
        let s = preset("signal3").unwrap();
        let r_max = s.apples.random.as_ref().unwrap().radius_max_m;
        let d = 2.0 * r_max * LATTICE_SPACING_PER_DIAMETER;
        let cols = fill_of(600, 0.6, 1.2, Numbering::Columns);
        let sc = sites(&cols, d, 0.6, 1.2);
        let by_y = |s: &(i64, i64, i64)| (s.1, s.0, s.2);
        assert!(
            sc.windows(2).all(|w| by_y(&w[0]) < by_y(&w[1])),
            "y-first order broken"
        );
        let (a, b) = sc.split_at(300);
        let a_max = a.iter().map(|s| s.1).max().unwrap();
        let b_min = b.iter().map(|s| s.1).min().unwrap();
        assert!(a_max <= b_min, "halves overlap in y: {a_max} > {b_min}");
        // The same apples as the layer numbering, and the x-first order when x is longer.
        assert!(same_apples(
            &cols,
            &fill_of(600, 0.6, 1.2, Numbering::Layers)
        ));
        let sw = sites(&fill_of(600, 1.2, 0.6, Numbering::Columns), d, 1.2, 0.6);
        assert!(sw.windows(2).all(|w| w[0] < w[1]), "x-first order broken");
    }
}
