//! Logs built in the test with known events; expected values are computed here by hand from
//! the formulas of physics.md §7 (not by calling the model code).
mod support;
use fruitdem_analyse::model::builtin;
use fruitdem_analyse::sites::SiteRule;
use fruitdem_analyse::{analyse_bytes, LogAnalysis, Options};
use std::f64::consts::PI;
use support::*;

const R0: f64 = 0.0378;
const R2: f64 = 0.0370;

/// Paper's depth, written out: BDE = 5.67 ln(PF) − 18.99, 0 below 28.5 N.
fn bde_mm(pf: f64) -> f64 {
    if pf < 28.5 {
        0.0
    } else {
        5.67 * pf.ln() - 18.99
    }
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * b.abs().max(1.0),
        "{what}: got {a}, expected {b}"
    );
}

/// Three apples; apple 0 hits the floor (40 N) then apple 1 (60 N); apple 2 hits the floor at
/// 20 N (below threshold) and, during settling, at 100 N.
fn three_apple_log() -> Vec<u8> {
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0, R0, R2], 1.0));
    b.peak(&v1peak_settling());
    b.shaking_started(1.0);
    b.peak(&wall_peak(
        1,
        2.0,
        0,
        40.0,
        0.0011,
        R0,
        dir_deg(180.0),
        false,
    ));
    b.peak(&pair_peak(
        2,
        3.0,
        0,
        1,
        60.0,
        0.0012,
        R0 / 2.0,
        dir_deg(90.0),
        dir_deg(-90.0),
    ));
    b.peak(&wall_peak(
        3,
        4.0,
        2,
        20.0,
        0.0007,
        R2,
        dir_deg(180.0),
        false,
    ));
    b.summary(5.0, false);
    b.finish()
}

fn v1peak_settling() -> fruitdem_schemas::v1::ContactPeak {
    wall_peak(0, 0.5, 2, 100.0, 0.002, R2, dir_deg(180.0), true)
}

fn analyse(bytes: &[u8], opts: &Options) -> LogAnalysis {
    analyse_bytes(bytes, "test.mcap", opts).expect("analysis")
}

#[test]
fn paper_model_max_depth_mean_and_histogram() {
    let a = analyse(&three_apple_log(), &Options::default());
    assert!(a.log.complete);
    let m = &a.models[0];
    let d60 = bde_mm(60.0); // 5.67·ln 60 − 18.99 ≈ 4.2248 mm
    let ap = &m.apples;
    close(ap[0].max_depth_mm.unwrap(), d60, "apple 0 max depth");
    assert_eq!(ap[0].worst_against.as_deref(), Some("apple 1"));
    close(ap[0].worst_time_s.unwrap(), 3.0, "apple 0 worst time");
    close(
        ap[0].worst_shaking_time_s.unwrap(),
        2.0,
        "apple 0 worst shaking time",
    );
    assert_eq!(ap[0].impacts_above_threshold, 2);
    close(ap[1].max_depth_mm.unwrap(), d60, "apple 1 max depth");
    assert_eq!(ap[1].worst_against.as_deref(), Some("apple 0"));
    assert_eq!(ap[1].impacts_above_threshold, 1);
    assert_eq!(
        ap[2].max_depth_mm,
        Some(0.0),
        "20 N is below 28.5 N; settling excluded"
    );
    assert_eq!(ap[2].impacts_above_threshold, 0);
    // Average over all three apples, the undamaged one counting 0.
    close(
        m.summary.mean_max_depth_mm.unwrap(),
        (d60 + d60 + 0.0) / 3.0,
        "mean",
    );
    assert_eq!(m.summary.damaged_apples, 2);
    // 4.22 mm → class [4,5): classes [0,1) .. [4,5).
    let h: Vec<usize> = m.summary.histogram.iter().map(|c| c.apples).collect();
    assert_eq!(h, vec![1, 0, 0, 0, 2]);
    assert_eq!(m.summary.histogram[4].from_mm, 4.0);
}

#[test]
fn paper_model_diameter_volume_surface() {
    let a = analyse(&three_apple_log(), &Options::default());
    let ap = &a.models[0].apples[0];
    assert_eq!(
        ap.sites.len(),
        2,
        "floor (bottom) and apple 1 (side) are 90° apart"
    );
    // Site 0: the floor impact, 40 N, δ = 1.1 mm, R* = 37.8 mm.
    let d = 5.67 * 40.0_f64.ln() - 18.99;
    let dia = 2.0 * (0.0378_f64 * 0.0011).sqrt() * 1000.0;
    let s0 = &ap.sites[0].data;
    close(s0.depth_mm.unwrap(), d, "site 0 depth");
    close(s0.diameter_mm.unwrap(), dia, "site 0 diameter");
    close(
        s0.volume_mm3.unwrap(),
        PI / 6.0 * d * dia * dia,
        "site 0 volume",
    );
    close(
        s0.surface_mm2.unwrap(),
        PI * (dia / 2.0) * d,
        "site 0 surface",
    );
    // Site 1: the apple impact, 60 N, δ = 1.2 mm, R* = 18.9 mm.
    let d1 = 5.67 * 60.0_f64.ln() - 18.99;
    let dia1 = 2.0 * (0.0189_f64 * 0.0012).sqrt() * 1000.0;
    let v1 = PI / 6.0 * d1 * dia1 * dia1;
    close(ap.sites[1].data.volume_mm3.unwrap(), v1, "site 1 volume");
    close(
        ap.total_volume_mm3.unwrap(),
        PI / 6.0 * d * dia * dia + v1,
        "apple total volume",
    );
    // Apple 1 gets the same impact at its own point (−90°).
    let s = &a.models[0].apples[1].sites[0].data;
    let c = dir_deg(-90.0);
    for (got, want) in s.centre_body_unit.iter().zip(c) {
        close(*got, want, "apple 1 site centre");
    }
}

#[test]
fn include_settling_counts_settling_impacts() {
    let opts = Options {
        include_settling: true,
        ..Options::default()
    };
    let a = analyse(&three_apple_log(), &opts);
    close(
        a.models[0].apples[2].max_depth_mm.unwrap(),
        5.67 * 100.0_f64.ln() - 18.99,
        "settling impact",
    );
}

#[test]
fn window_is_on_shaking_time() {
    // Shaking starts at 1 s; window [1.5, 2.5) s of shaking time = [2.5, 3.5) s simulated:
    // only the 60 N apple–apple impact at t = 3 s.
    let opts = Options {
        from_s: Some(1.5),
        to_s: Some(2.5),
        ..Options::default()
    };
    let a = analyse(&three_apple_log(), &opts);
    let ap = &a.models[0].apples[0];
    assert_eq!(ap.impacts_above_threshold, 1);
    close(
        ap.max_depth_mm.unwrap(),
        5.67 * 60.0_f64.ln() - 18.99,
        "window",
    );
    let opts = Options {
        from_s: Some(0.0),
        to_s: Some(1.5),
        ..Options::default()
    };
    let a = analyse(&three_apple_log(), &opts);
    let ap = &a.models[0].apples[0];
    assert_eq!(ap.impacts_above_threshold, 1);
    close(
        ap.max_depth_mm.unwrap(),
        5.67 * 40.0_f64.ln() - 18.99,
        "early window",
    );
    assert_eq!(a.models[0].apples[1].impacts_above_threshold, 0);
}

#[test]
fn two_models_differ_as_the_formulas_predict() {
    // One impact: 40 N on the floor, δ = 1.1 mm, R* = R = 37.8 mm.
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0], 0.0));
    b.peak(&wall_peak(
        1,
        2.0,
        0,
        40.0,
        0.0011,
        R0,
        dir_deg(180.0),
        false,
    ));
    b.summary(3.0, false);
    let bytes = b.finish();
    let opts = Options {
        models: vec![builtin::paper(), builtin::hertz_stress()],
        ..Options::default()
    };
    let a = analyse(&bytes, &opts);
    // Paper.
    let paper = 5.67 * 40.0_f64.ln() - 18.99;
    // Hertz: a = √(R*δ), p0 = 3F/(2πa²), D = 2a√(1 − (σf/p0)²), d = R − √(R² − (D/2)²).
    let a_m = (0.0378_f64 * 0.0011).sqrt();
    let p0 = 3.0 * 40.0 / (2.0 * PI * a_m * a_m);
    assert!(p0 > 0.29e6);
    let dia_m = 2.0 * a_m * (1.0 - (0.29e6 / p0).powi(2)).sqrt();
    let hertz = (0.0378 - (0.0378_f64.powi(2) - (dia_m / 2.0).powi(2)).sqrt()) * 1000.0;
    let got_p = a.models[0].apples[0].max_depth_mm.unwrap();
    let got_h = a.models[1].apples[0].max_depth_mm.unwrap();
    close(got_p - got_h, paper - hertz, "paper − hertz depth");
    close(
        a.models[1].apples[0].sites[0].data.diameter_mm.unwrap(),
        dia_m * 1000.0,
        "hertz D",
    );
    // Below the failure stress: 40 N spread over a much larger overlap gives no bruise.
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0], 0.0));
    b.peak(&wall_peak(
        1,
        2.0,
        0,
        40.0,
        0.004,
        R0,
        dir_deg(180.0),
        false,
    ));
    b.summary(3.0, false);
    let a = analyse(&b.finish(), &opts);
    // p0 = 3·40/(2π·0.0378·0.004) ≈ 126 kPa < 290 kPa.
    let p0_low = 3.0 * 40.0 / (2.0 * PI * 0.0378 * 0.004);
    assert!(p0_low < 0.29e6, "{p0_low}");
    assert_eq!(a.models[1].apples[0].impacts_above_threshold, 0);
    assert_eq!(a.models[0].apples[0].impacts_above_threshold, 1);
}

#[test]
fn energy_model_per_contact_with_apple_apple_share() {
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0, R0], 0.0));
    // Floor contact of apple 0: two peaks, the largest (50 N) locates it.
    b.peak(&wall_peak(
        1,
        1.0,
        0,
        30.0,
        0.0009,
        R0,
        dir_deg(170.0),
        false,
    ));
    b.peak(&wall_peak(
        1,
        1.002,
        0,
        50.0,
        0.0011,
        R0,
        dir_deg(180.0),
        false,
    ));
    b.end(&end(1, 1.006, 0, floor(), 0.05, 0.01));
    // Apple–apple contact: 0.1 J dissipated, shared half and half.
    b.peak(&pair_peak(
        2,
        2.0,
        0,
        1,
        40.0,
        0.001,
        R0 / 2.0,
        dir_deg(90.0),
        dir_deg(-90.0),
    ));
    b.end(&end(2, 2.006, 0, apple(1), 0.1, 0.0));
    // A contact below the threshold, and one without any peak (not located: not counted).
    b.peak(&wall_peak(
        3,
        3.0,
        1,
        5.0,
        0.0002,
        R0,
        dir_deg(180.0),
        false,
    ));
    b.end(&end(3, 3.004, 1, floor(), 0.005, 0.0));
    b.end(&end(4, 3.5, 1, floor(), 1.0, 0.0));
    b.summary(4.0, false);
    let opts = Options {
        models: vec![builtin::energy()],
        ..Options::default()
    };
    let a = analyse(&b.finish(), &opts);
    let m = &a.models[0];
    assert!(!m.defines_depth);
    assert_eq!(m.apples[0].max_depth_mm, None);
    // BV = S_E·(E − E_th) with S_E = 1e-6 m³/J, E_th = 0.01 J; 1 m³ = 1e9 mm³.
    let v_floor = 1e-6 * (0.05 + 0.01 - 0.01) * 1e9;
    let v_pair = 1e-6 * (0.1 * 0.5 - 0.01) * 1e9;
    let ap0 = &m.apples[0];
    assert_eq!(ap0.impacts_above_threshold, 2);
    assert_eq!(ap0.sites.len(), 2);
    close(
        ap0.sites[0].data.volume_mm3.unwrap(),
        v_floor,
        "floor contact volume",
    );
    close(
        ap0.sites[1].data.volume_mm3.unwrap(),
        v_pair,
        "pair contact volume",
    );
    close(
        ap0.total_volume_mm3.unwrap(),
        v_floor + v_pair,
        "apple 0 total",
    );
    close(
        ap0.worst_force_n.unwrap(),
        50.0,
        "located at the largest peak",
    );
    let ap1 = &m.apples[1];
    assert_eq!(
        ap1.impacts_above_threshold, 1,
        "0.005 J is below E_th; a contact without peaks is not located"
    );
    close(
        ap1.total_volume_mm3.unwrap(),
        v_pair,
        "apple 1 gets its share",
    );
    close(
        m.summary.mean_total_volume_mm3.unwrap(),
        (v_floor + 2.0 * v_pair) / 2.0,
        "mean volume",
    );
}

fn sites_log() -> Vec<u8> {
    // Apple 0: 50 N at 0°, 60 N at 5°, 45 N at 40° (all δ = 1 mm, R* = R).
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0], 0.0));
    b.peak(&wall_peak(1, 1.0, 0, 50.0, 0.001, R0, dir_deg(0.0), false));
    b.peak(&wall_peak(2, 2.0, 0, 60.0, 0.001, R0, dir_deg(5.0), false));
    b.peak(&wall_peak(3, 3.0, 0, 45.0, 0.001, R0, dir_deg(40.0), false));
    b.summary(4.0, false);
    b.finish()
}

#[test]
fn sites_group_by_surface_distance_max_and_cumulative_rules() {
    // Surface distances: 5° → 0.0378·0.0873 = 3.3 mm; 40° → 26.4 mm. The bruise radius rule
    // gives D/2 = √(0.0378·0.001) = 6.1 mm, so 0° and 5° share a site.
    let dia = 2.0 * (0.0378_f64 * 0.001).sqrt() * 1000.0;
    let vol = |pf: f64| PI / 6.0 * (5.67 * pf.ln() - 18.99) * dia * dia;
    let surf = |pf: f64| PI * (dia / 2.0) * (5.67 * pf.ln() - 18.99);
    for (rule, radius) in [(SiteRule::Max, None), (SiteRule::Cumulative, Some(0.005))] {
        let opts = Options {
            site_rule: rule,
            site_radius_m: radius,
            ..Options::default()
        };
        let a = analyse(&sites_log(), &opts);
        let ap = &a.models[0].apples[0];
        assert_eq!(ap.sites.len(), 2, "{rule:?}");
        let s0 = &ap.sites[0].data;
        assert_eq!(s0.impacts, 2);
        close(
            s0.depth_mm.unwrap(),
            5.67 * 60.0_f64.ln() - 18.99,
            "site depth = max",
        );
        close(s0.worst_time_s, 2.0, "worst impact time");
        match rule {
            SiteRule::Max => {
                close(s0.volume_mm3.unwrap(), vol(60.0), "max rule volume");
                close(s0.surface_mm2.unwrap(), surf(60.0), "max rule surface");
            }
            SiteRule::Cumulative => {
                close(
                    s0.volume_mm3.unwrap(),
                    vol(50.0) + vol(60.0),
                    "cumulative volume",
                );
                close(
                    s0.surface_mm2.unwrap(),
                    surf(50.0) + surf(60.0),
                    "cumulative surface",
                );
            }
        }
        assert_eq!(ap.sites[1].data.impacts, 1);
        close(
            ap.sites[1].data.volume_mm3.unwrap(),
            vol(45.0),
            "second site",
        );
    }
    // A fixed radius of 3 mm separates the 0° and 5° impacts (3.3 mm apart).
    let opts = Options {
        site_radius_m: Some(0.003),
        ..Options::default()
    };
    assert_eq!(
        analyse(&sites_log(), &opts).models[0].apples[0].sites.len(),
        3
    );
}

#[test]
fn generic_regressions_power_and_linear() {
    use fruitdem_analyse::model::toml_file::parse_model;
    let power = parse_model(
        "kind = \"regression\"\nname = \"pow\"\ninput = \"peak_force_n\"\nform = \"power\"\ncoefficient_a = 0.02\ncoefficient_b = 1.5\noutput = \"depth_mm\"\nthreshold_n = 10.0\n",
        "pow.toml",
    )
    .unwrap();
    let linear = parse_model(
        "kind = \"regression\"\nname = \"lin\"\ninput = \"absorbed_energy_j\"\nform = \"linear\"\ncoefficient_a = 2000.0\ncoefficient_b = -5.0\noutput = \"volume_mm3\"\nthreshold_j = 0.005\n",
        "lin.toml",
    )
    .unwrap();
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0], 0.0));
    b.peak(&wall_peak(
        1,
        1.0,
        0,
        40.0,
        0.001,
        R0,
        dir_deg(180.0),
        false,
    ));
    b.end(&end(1, 1.006, 0, floor(), 0.03, 0.002));
    b.summary(2.0, false);
    let opts = Options {
        models: vec![power, linear],
        ..Options::default()
    };
    let a = analyse(&b.finish(), &opts);
    close(
        a.models[0].apples[0].max_depth_mm.unwrap(),
        0.02 * 40.0_f64.powf(1.5),
        "power",
    );
    close(
        a.models[1].apples[0].total_volume_mm3.unwrap(),
        2000.0 * 0.032 - 5.0,
        "linear",
    );
}

/// Three apples whose impacts interleave in the log, with pair impacts that reach two apples
/// at once and one impact below the threshold: each apple must see its own impacts in log order (the first impact fixes a site's
/// centre and first time; of two equally bad impacts the earlier stays the worst), whatever
/// order the models take the apples in. Site radius √(R·δ) = 6.1 mm, 9.3° on R = 37.8 mm.
#[test]
fn interleaved_apples_each_see_their_impacts_in_log_order() {
    let mut b = LogBuilder::new();
    b.run_info(&run_info(&[R0, R0, R0], 0.0));
    let d = 0.001;
    b.peak(&pair_peak(
        1,
        1.0,
        0,
        1,
        50.0,
        d,
        R0,
        dir_deg(0.0),
        dir_deg(90.0),
    ));
    // Below the threshold (28.5 N): no impact, no site, where apple 1's second site comes later.
    b.peak(&wall_peak(7, 1.05, 1, 20.0, d, R0, dir_deg(170.0), false));
    b.peak(&wall_peak(2, 1.1, 1, 60.0, d, R0, dir_deg(94.0), false));
    b.peak(&wall_peak(3, 1.2, 0, 45.0, d, R0, dir_deg(40.0), false));
    b.peak(&pair_peak(
        4,
        1.3,
        2,
        0,
        55.0,
        d,
        R0,
        dir_deg(120.0),
        dir_deg(3.0),
    ));
    b.peak(&wall_peak(5, 1.4, 2, 55.0, d, R0, dir_deg(60.0), false));
    b.peak(&wall_peak(6, 1.5, 1, 40.0, d, R0, dir_deg(170.0), false));
    b.summary(2.0, false);
    let log = b.finish();
    // Per apple: (first time, impacts, worst time, worst force) of each site, then the apple's
    // worst (time, against, force) and its impacts above threshold.
    type SiteWant = (f64, u32, f64, f64);
    type AppleWant<'a> = (&'a [SiteWant], (f64, &'a str, f64), u32);
    let want: [AppleWant; 3] = [
        (
            &[(1.0, 2, 1.3, 55.0), (1.2, 1, 1.2, 45.0)],
            (1.3, "apple 2", 55.0),
            3,
        ),
        (
            &[(1.0, 2, 1.1, 60.0), (1.5, 1, 1.5, 40.0)],
            (1.1, "floor", 60.0),
            3,
        ),
        (
            &[(1.3, 1, 1.3, 55.0), (1.4, 1, 1.4, 55.0)],
            (1.3, "apple 0", 55.0),
            2,
        ),
    ];
    for threads in [1, 2, 3] {
        let opts = Options {
            model_threads: Some(threads),
            ..Options::default()
        };
        let a = analyse(&log, &opts);
        for (i, (sites, (t, against, f), impacts)) in want.iter().enumerate() {
            let ap = &a.models[0].apples[i];
            let what = format!("apple {i}, {threads} model threads");
            assert_eq!(ap.sites.len(), sites.len(), "{what}");
            for (s, &(first, n, worst_t, worst_f)) in ap.sites.iter().zip(sites.iter()) {
                close(s.data.first_time_s, first, &format!("{what}: first time"));
                assert_eq!(
                    s.data.impacts, n,
                    "{what}: impacts of the site at {first} s"
                );
                close(s.data.worst_time_s, worst_t, &format!("{what}: worst time"));
                close(
                    s.data.depth_mm.unwrap(),
                    bde_mm(worst_f),
                    &format!("{what}: depth"),
                );
            }
            close(
                ap.worst_time_s.unwrap(),
                *t,
                &format!("{what}: worst impact"),
            );
            assert_eq!(ap.worst_against.as_deref(), Some(*against), "{what}");
            close(
                ap.worst_force_n.unwrap(),
                *f,
                &format!("{what}: worst force"),
            );
            close(
                ap.max_depth_mm.unwrap(),
                bde_mm(*f),
                &format!("{what}: max depth"),
            );
            assert_eq!(ap.impacts_above_threshold, *impacts, "{what}");
        }
    }
}
