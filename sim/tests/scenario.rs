//! Scenario presets, loading errors, validation and TOML round trips.
use fruitdem_sim::scenario::{
    commented_toml, parse_str, preset, preset_names, shortest_contact_time_s, to_toml, validate,
    DriveConfig, ExplicitApple, Numbering, RandomFill, Scenario, WallName,
};
use std::path::Path;

const G: f64 = 9.81;

fn signal3() -> Scenario {
    preset("signal3").expect("signal3 exists")
}

fn sine_of(s: &Scenario) -> (Option<f64>, Option<f64>, f64, f64, String) {
    match &s.drive {
        DriveConfig::Sine {
            axis,
            acceleration_amplitude_m_per_s2,
            displacement_amplitude_m,
            frequency_hz,
            ramp_up_s,
        } => (
            *acceleration_amplitude_m_per_s2,
            *displacement_amplitude_m,
            *frequency_hz,
            *ramp_up_s,
            axis.clone(),
        ),
        DriveConfig::None => panic!("{} has no sine drive", s.name),
    }
}

#[test]
fn paper_presets_match_physics_md_section_1() {
    // (name, apples, amplitude in g, amplitude in m/s² as printed in physics.md)
    for (name, count, g_mult, printed) in [
        ("signal1", 25, 1.45, 14.22),
        ("signal2", 57, 1.45, 14.22),
        ("signal3", 83, 1.28, 12.56),
    ] {
        let s = preset(name).unwrap();
        let r = s.apples.random.as_ref().unwrap();
        assert_eq!(r.count, count, "{name}");
        assert_eq!((r.radius_min_m, r.radius_max_m), (0.0368, 0.0388), "{name}");
        assert_eq!(s.apples.density_kg_per_m3, 800.0);
        let (a, d, f, ramp, axis) = sine_of(&s);
        let a = a.unwrap();
        assert!((a - g_mult * G).abs() < 1e-12, "{name}: {a}");
        assert!((a - printed).abs() < 0.01, "{name}: {a} vs {printed}");
        assert_eq!(d, None);
        assert_eq!((f, ramp, axis.as_str()), (4.0, 1.0, "z"));
        assert_eq!(
            (
                s.container.length_x_m,
                s.container.width_y_m,
                s.container.height_z_m
            ),
            (0.45, 0.45, 0.50)
        );
        assert!(!s.container.walls.contains(&WallName::Lid), "open top");
        assert_eq!(s.container.walls.len(), 5);
        assert_eq!(s.container.material, "rigid");
        assert_eq!(s.time.duration_s, 600.0);
        assert_eq!(s.time.dt_s, 1e-4);
        assert_eq!(s.gravity_m_per_s2, G);
    }
}

#[test]
fn bulk_bin_and_drop_presets() {
    let b = preset("bulk_bin").unwrap();
    assert_eq!(b.apples.random.as_ref().unwrap().count, 2000);
    assert_eq!(
        (
            b.container.length_x_m,
            b.container.width_y_m,
            b.container.height_z_m
        ),
        (1.2, 1.0, 0.8)
    );
    assert_eq!(sine_of(&b).0, sine_of(&signal3()).0);
    assert_eq!(sine_of(&b).2, 4.0);
    // The bulk bin numbers its apples by column (for the parallel step), and says so; the
    // paper's boxes have the default, which numbers their few apples in the order of
    // placement, as their earlier logs were made, and is not written to the log.
    assert_eq!(
        b.apples.random.as_ref().unwrap().numbering,
        Numbering::Columns
    );
    assert!(to_toml(&b).contains("numbering = \"columns\""));
    for name in ["signal1", "signal2", "signal3"] {
        let r = preset(name).unwrap().apples.random.unwrap();
        assert_eq!(r.numbering, Numbering::Auto);
        assert_eq!(r.numbering.resolve(r.count), Numbering::Layers);
        assert!(!to_toml(&preset(name).unwrap()).contains("numbering"));
    }

    let d = preset("drop").unwrap();
    assert_eq!(d.drive, DriveConfig::None);
    assert_eq!(d.apples.explicit.len(), 1);
    let a = &d.apples.explicit[0];
    assert_eq!(a.radius_m, 0.0378);
    // Free fall from the gap h to the floor: v = sqrt(2 g h) must be the 0.5 m/s of physics.md §2.
    let h = a.position_m[2] - a.radius_m;
    let v = (2.0 * G * h).sqrt();
    assert!((v - 0.5).abs() < 1e-9, "impact speed {v}");
    assert_eq!(d.time.duration_s, 0.5);
}

#[test]
fn every_preset_validates_without_warnings() {
    assert_eq!(preset_names().len(), 5);
    for name in preset_names() {
        let s = preset(name).unwrap();
        assert_eq!(s.name, *name);
        let w = validate(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(w.is_empty(), "{name}: {w:?}");
    }
    assert!(preset("signal4").is_none());
}

#[test]
fn to_toml_round_trips_every_preset() {
    for name in preset_names() {
        let s = preset(name).unwrap();
        let text = to_toml(&s);
        let back = parse_str(&text, None).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        assert_eq!(back, s, "{name}");
        // Deterministic text.
        assert_eq!(to_toml(&back), text);
    }
}

#[test]
fn commented_toml_round_trips_and_comments_every_key() {
    for name in preset_names() {
        let s = preset(name).unwrap();
        let text = commented_toml(&s);
        let back = parse_str(&text, None).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        assert_eq!(back, s, "{name}");
        // Each key line is preceded by a comment line (or by another key of the same group).
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if l.contains(" = ") && !l.starts_with('#') {
                let prev = lines[..i]
                    .iter()
                    .rev()
                    .find(|p| !p.contains(" = ") || p.starts_with('#'))
                    .unwrap();
                assert!(
                    prev.starts_with('#') || prev.starts_with('['),
                    "{name}: key line {l:?} has no comment"
                );
            }
        }
        assert!(text.contains("doi 10.1016/j.postharvbio.2006.02.007"));
        assert!(text.contains("(ours"));
    }
    // A displacement-amplitude drive is written and read back too.
    let mut s = signal3();
    s.drive = DriveConfig::Sine {
        axis: "z".into(),
        acceleration_amplitude_m_per_s2: None,
        displacement_amplitude_m: Some(0.02),
        frequency_hz: 4.0,
        ramp_up_s: 0.5,
    };
    assert_eq!(parse_str(&commented_toml(&s), None).unwrap(), s);
    // So is a renumbering period of one's own, or none (0), in both forms.
    for period in [2.5, 0.0] {
        let mut s = signal3();
        s.apples.reorder_every_s = Some(period);
        assert_eq!(parse_str(&commented_toml(&s), None).unwrap(), s);
        assert_eq!(parse_str(&to_toml(&s), None).unwrap(), s);
    }
}

/// The step's renumbering period: by default 5 s from 1,000 apples on and never below; 0 is
/// never; a negative or non-finite period is an error naming the key.
#[test]
fn the_renumbering_period_defaults_by_count_and_bad_ones_are_named() {
    let count = |n: u32| with(|s| fill(s).count = n).apples.reorder_period_s();
    assert_eq!(count(999), None);
    assert_eq!(count(1000), Some(5.0));
    assert_eq!(
        preset("bulk_bin").unwrap().apples.reorder_period_s(),
        Some(5.0)
    );
    assert_eq!(signal3().apples.reorder_period_s(), None);
    let own = |v: f64| with(|s| s.apples.reorder_every_s = Some(v));
    assert_eq!(own(0.5).apples.reorder_period_s(), Some(0.5));
    assert_eq!(own(0.0).apples.reorder_period_s(), None);
    assert!(validate(&own(0.5)).is_ok());
    assert!(validate(&own(0.0)).is_ok());
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        expect_invalid(&own(bad), "apples.reorder_every_s", "0 to never renumber");
    }
    // From a file: the key under [apples].
    let text = format!("[apples]\nreorder_every_s = -2.0\n{MINIMAL}");
    let s = parse_str(&text, None).unwrap();
    expect_invalid(&s, "apples.reorder_every_s", "got -2");
}

/// Expect `validate` to fail on `key` with a message containing `needle`.
fn expect_invalid(s: &Scenario, key: &str, needle: &str) {
    match validate(s) {
        Ok(w) => panic!("expected an error on {key}, got Ok({w:?})"),
        Err(e) => {
            assert_eq!(e.key, key, "{e}");
            let text = e.to_string();
            assert!(text.contains(needle), "{text:?} lacks {needle:?}");
            assert!(!e.fix.is_empty(), "no fix in {text}");
            assert!(text.contains(&format!("key `{key}`")), "{text}");
        }
    }
}

fn with(f: impl FnOnce(&mut Scenario)) -> Scenario {
    let mut s = signal3();
    f(&mut s);
    s
}

fn fill(s: &mut Scenario) -> &mut RandomFill {
    s.apples.random.as_mut().unwrap()
}

fn two_apples(p2: [f64; 3]) -> Scenario {
    let mut s = preset("drop").unwrap();
    s.apples.explicit.push(ExplicitApple {
        position_m: p2,
        velocity_m_per_s: [0.0; 3],
        angular_velocity_rad_per_s: [0.0; 3],
        radius_m: 0.0378,
    });
    s
}

#[test]
fn each_invalid_kind_names_its_key() {
    let r = "apples.random";
    expect_invalid(
        &with(|s| fill(s).radius_min_m = -0.01),
        &format!("{r}.radius_min_m"),
        "greater than zero",
    );
    expect_invalid(
        &with(|s| fill(s).radius_max_m = 0.0),
        &format!("{r}.radius_max_m"),
        "greater than zero",
    );
    expect_invalid(
        &with(|s| fill(s).radius_min_m = 0.05),
        &format!("{r}.radius_min_m"),
        "larger than radius_max_m",
    );
    expect_invalid(
        &with(|s| s.apples.density_kg_per_m3 = 0.0),
        "apples.density_kg_per_m3",
        "greater than zero",
    );
    expect_invalid(
        &with(|s| fill(s).count = 0),
        &format!("{r}.count"),
        "at least 1",
    );
    expect_invalid(
        &with(|s| fill(s).count = 1000),
        &format!("{r}.count"),
        "do not fit",
    );
    expect_invalid(&with(|s| s.apples.random = None), "apples", "no apples");
    expect_invalid(
        &with(|s| s.apples.explicit = preset("drop").unwrap().apples.explicit),
        "apples",
        "both",
    );
    expect_invalid(
        &with(|s| s.time.dt_s = 0.0),
        "time.dt_s",
        "greater than zero",
    );
    expect_invalid(
        &with(|s| s.time.dt_s = 1e-3),
        "time.dt_s",
        "1/10 of the shortest",
    );
    expect_invalid(
        &with(|s| s.time.duration_s = -1.0),
        "time.duration_s",
        "greater than zero",
    );
    expect_invalid(
        &with(|s| s.time.state_rate_hz = 0.0),
        "time.state_rate_hz",
        "greater than zero",
    );
    expect_invalid(
        &with(|s| s.time.state_rate_hz = 20_000.0),
        "time.state_rate_hz",
        "more than one state per step",
    );
    expect_invalid(
        &with(|s| s.time.settling.max_time_s = 0.1),
        "time.settling.max_time_s",
        "before min_time_s",
    );
    let drive = |a: Option<f64>, d: Option<f64>, f: f64, axis: &str| DriveConfig::Sine {
        axis: axis.into(),
        acceleration_amplitude_m_per_s2: a,
        displacement_amplitude_m: d,
        frequency_hz: f,
        ramp_up_s: 1.0,
    };
    expect_invalid(
        &with(|s| s.drive = drive(Some(12.0), Some(0.02), 4.0, "z")),
        "drive.acceleration_amplitude_m_per_s2",
        "both",
    );
    expect_invalid(
        &with(|s| s.drive = drive(None, None, 4.0, "z")),
        "drive.acceleration_amplitude_m_per_s2",
        "needs an amplitude",
    );
    expect_invalid(
        &with(|s| s.drive = drive(Some(12.0), None, 0.0, "z")),
        "drive.frequency_hz",
        "greater than zero",
    );
    expect_invalid(
        &with(|s| s.drive = drive(Some(12.0), None, 4.0, "x")),
        "drive.axis",
        "only vertical",
    );
    expect_invalid(
        &with(|s| s.drive = drive(None, Some(-0.01), 4.0, "z")),
        "drive.displacement_amplitude_m",
        "greater than zero",
    );
    expect_invalid(
        &with(|s| s.contact.impact_speed_clamp_m_per_s = [1.2, 0.2]),
        "contact.impact_speed_clamp_m_per_s",
        "inverted",
    );
    expect_invalid(
        &with(|s| s.contact.friction_apple_apple = -0.1),
        "contact.friction_apple_apple",
        "negative",
    );
    expect_invalid(
        &with(|s| s.contact.friction_apple_wall = -0.1),
        "contact.friction_apple_wall",
        "negative",
    );
    expect_invalid(
        &with(|s| s.contact.poisson_ratio = 0.5),
        "contact.poisson_ratio",
        "outside (−1, 0.5)",
    );
    expect_invalid(
        &with(|s| s.contact.poisson_ratio = -1.0),
        "contact.poisson_ratio",
        "outside (−1, 0.5)",
    );
    expect_invalid(
        &with(|s| s.container.material = "granite".into()),
        "box.material",
        "unknown material",
    );
    expect_invalid(
        &with(|s| s.container.walls.push(WallName::Floor)),
        "box.walls[5]",
        "listed twice",
    );
    expect_invalid(
        &with(|s| s.container.height_z_m = 0.05),
        "box.height_z_m",
        "smaller than the largest apple",
    );
    expect_invalid(
        &with(|s| s.gravity_m_per_s2 = f64::NAN),
        "gravity_m_per_s2",
        "not a finite number",
    );
    expect_invalid(
        &with(|s| s.contact.damping_c.per_speed = f64::INFINITY),
        "contact.damping_c.per_speed",
        "not a finite number",
    );
    expect_invalid(&with(|s| s.seed = u64::MAX), "seed", "TOML integer");
    // Explicit apples.
    let mut out = preset("drop").unwrap();
    out.apples.explicit[0].position_m = [0.22, 0.0, 0.1];
    expect_invalid(&out, "apples.explicit[0].position_m", "not inside the box");
    let mut below = preset("drop").unwrap();
    below.apples.explicit[0].position_m[2] = 0.01;
    expect_invalid(
        &below,
        "apples.explicit[0].position_m",
        "not inside the box",
    );
    let mut nan = preset("drop").unwrap();
    nan.apples.explicit[0].velocity_m_per_s[1] = f64::NAN;
    expect_invalid(
        &nan,
        "apples.explicit[0].velocity_m_per_s[1]",
        "not a finite number",
    );
    let mut zero = preset("drop").unwrap();
    zero.apples.explicit[0].radius_m = 0.0;
    expect_invalid(&zero, "apples.explicit[0].radius_m", "greater than zero");
    // Two apples 0.07 m apart with radii summing to 0.0756 m overlap by 0.0056 m.
    let d = preset("drop").unwrap().apples.explicit[0].position_m;
    expect_invalid(
        &two_apples([d[0] + 0.07, d[1], d[2]]),
        "apples.explicit[1].position_m",
        "apples 0 and 1 overlap by 0.005600 m",
    );
    assert!(validate(&two_apples([d[0] + 0.08, d[1], d[2]])).is_ok());
}

#[test]
fn shortest_contact_time_is_the_hertz_closed_form() {
    // Equal apples r = 0.0378 m, average side, at the upper clamp speed 1.2 m/s.
    let r = 0.0378_f64;
    let v = 1.2_f64;
    let r_mm = 37.8;
    let k_red = 336_712.0 - 434_707.0 * v + 38_732.0 * r_mm;
    let k_green = 1_117_131.0 - 434_707.0 * v + 11_664.0 * r_mm;
    let k_wall = 0.5 * (k_red + k_green);
    let m = 800.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    // Apple-apple, equal apples: k12 = k/(2√2) (physics.md: 0.354 of the wall value), m* = m/2.
    let k_pair = k_wall / (2.0 * 2f64.sqrt());
    let t = |m_star: f64, k: f64| 3.22 * (m_star / k).powf(0.4) * v.powf(-0.2);
    let expected = t(m, k_wall).min(t(m / 2.0, k_pair));
    let d = preset("drop").unwrap().apples.explicit[0].position_m;
    let mut s = two_apples([d[0] + 0.1, d[1], d[2]]);
    let got = shortest_contact_time_s(&s).unwrap();
    assert!(
        ((got - expected) / expected).abs() < 1e-12,
        "{got} vs {expected}"
    );
    // Roughly the 6 ms of physics.md §2 (shorter at 1.2 m/s than at 0.5 m/s).
    assert!(got > 4e-3 && got < 7e-3, "{got}");

    s.time.dt_s = 0.04 * expected;
    assert!(validate(&s).unwrap().is_empty());
    s.time.dt_s = 0.07 * expected;
    let w = validate(&s).unwrap();
    assert_eq!(w.len(), 1);
    assert_eq!(w[0].key, "time.dt_s");
    s.time.dt_s = 0.11 * expected;
    expect_invalid(&s, "time.dt_s", "1/10 of the shortest");
}

#[test]
fn paper_time_step_warns_but_runs() {
    let mut s = signal3();
    s.time.dt_s = 5e-4;
    let w = validate(&s).unwrap();
    assert!(w.iter().any(|w| w.key == "time.dt_s"), "{w:?}");
}

fn parse_err(text: &str) -> String {
    parse_str(text, Some(Path::new("my.toml")))
        .map(|_| ())
        .unwrap_err()
        .to_string()
}

const MINIMAL: &str = "[apples.random]\ncount = 3\nradius_min_m = 0.037\nradius_max_m = 0.038\n";

#[test]
fn minimal_file_gets_the_paper_defaults() {
    let s = parse_str(MINIMAL, None).unwrap();
    assert_eq!(s.time.dt_s, 1e-4);
    assert_eq!(s.container, signal3().container);
    assert_eq!(s.contact, signal3().contact);
    assert_eq!(s.drive, DriveConfig::None);
}

#[test]
fn unknown_key_without_unit_suggests_the_unit() {
    let e = parse_err(&format!("{MINIMAL}[time]\ndt = 1e-4\n"));
    assert!(e.starts_with("my.toml:6:1: key `time.dt`"), "{e}");
    assert!(
        e.contains("unknown key `dt`; did you mean `dt_s`?") || e.contains("did you mean `dt_s`?"),
        "{e}"
    );
    assert!(
        e.contains("valid keys of [time]: dt_s, duration_s, state_rate_hz, settling"),
        "{e}"
    );
}

#[test]
fn typo_in_key_gets_did_you_mean() {
    let e = parse_err(&format!("[box]\nlenght_x_m = 0.5\n{MINIMAL}"));
    assert!(e.contains("my.toml:2:1"), "{e}");
    assert!(e.contains("key `box.lenght_x_m`"), "{e}");
    assert!(e.contains("did you mean `length_x_m`?"), "{e}");
    let e = parse_err(&format!("sead = 3\n{MINIMAL}"));
    assert!(
        e.contains("key `sead`") && e.contains("did you mean `seed`?"),
        "{e}"
    );
    assert!(e.contains("valid keys of the top level:"), "{e}");
}

#[test]
fn explicit_apple_errors_carry_the_index() {
    let text = "[[apples.explicit]]\nposition_m = [0.0, 0.0, 0.1]\nradius_m = 0.0378\n\
                [[apples.explicit]]\nposition_m = [0.1, 0.0, 0.1]\nradius = 0.0378\n";
    let e = parse_err(text);
    assert!(e.contains("key `apples.explicit[1].radius`"), "{e}");
    assert!(e.contains("did you mean `radius_m`?"), "{e}");
}

#[test]
fn bad_values_and_missing_keys_are_named() {
    let e = parse_err(&format!("{MINIMAL}[contact]\nside = \"blue\"\n"));
    assert!(
        e.contains("key `contact.side`") && e.contains("\"blush_hemisphere\""),
        "{e}"
    );
    let e = parse_err(&format!("{MINIMAL}[time]\ndt_s = \"fast\"\n"));
    assert!(
        e.contains("my.toml:6:") && e.contains("key `time.dt_s`"),
        "{e}"
    );
    let e = parse_err("[apples.random]\ncount = 3\nradius_min_m = 0.037\n");
    assert!(e.contains("`radius_max_m` is missing"), "{e}");
    let e = parse_err("name = \"x\"\n");
    assert!(e.contains("`apples` is missing"), "{e}");
    let e = parse_err(&format!("{MINIMAL}numbering = \"diagonal\"\n"));
    assert!(
        e.contains("my.toml:5:") && e.contains("key `apples.random.numbering`"),
        "{e}"
    );
    assert!(e.contains("\"auto\", \"layers\", \"columns\""), "{e}");
    // An explicit numbering is kept, and written back; the default is not written.
    for (text, want) in [
        ("layers", Numbering::Layers),
        ("columns", Numbering::Columns),
        ("auto", Numbering::Auto),
    ] {
        let s = parse_str(&format!("{MINIMAL}numbering = \"{text}\"\n"), None).unwrap();
        assert_eq!(s.apples.random.as_ref().unwrap().numbering, want);
        let back = to_toml(&s);
        assert_eq!(
            back.contains("numbering"),
            want != Numbering::Auto,
            "{back}"
        );
        assert_eq!(parse_str(&back, None).unwrap(), s);
    }
    let e = parse_err(&format!("{MINIMAL}[drive]\nkind = \"sin\"\n"));
    assert!(e.contains("did you mean \"sine\"?"), "{e}");
    let e = parse_err("[apples.random\n");
    assert!(e.starts_with("my.toml:1:"), "{e}");
}

#[test]
fn nearly_full_box_warns_and_overfull_box_errors() {
    // 250 apples of mean volume ≈ 2.26e-4 m³ at packing 0.58 need ≈ 0.0975 m³: a fill about
    // 0.48 m high in the 0.45 × 0.45 × 0.50 m box (0.101 m³), less than a diameter of headroom.
    let s = with(|s| fill(s).count = 250);
    let w = validate(&s).unwrap();
    assert!(w.iter().any(|w| w.key == "apples.random.count"), "{w:?}");
    // 270 apples need ≈ 0.105 m³ > 0.101 m³.
    expect_invalid(
        &with(|s| fill(s).count = 270),
        "apples.random.count",
        "do not fit",
    );
    // The paper's densest fill (142 apples) fits without a warning.
    assert!(validate(&with(|s| fill(s).count = 142)).unwrap().is_empty());
}

#[test]
fn example_scenario_files_load_and_validate() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut n = 0;
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.extension().is_some_and(|e| e == "toml") {
            let s = fruitdem_sim::scenario::load_file(&p).unwrap_or_else(|e| panic!("{e}"));
            let w = validate(&s).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(w.is_empty(), "{}: {w:?}", p.display());
            n += 1;
        }
    }
    assert!(n >= 5, "{n} example scenarios");
    // The committed preset files are the presets.
    for name in ["signal3", "drop"] {
        let p = dir.join(format!("{name}.toml"));
        assert_eq!(
            fruitdem_sim::scenario::load_file(&p).unwrap(),
            preset(name).unwrap()
        );
    }
}

/// The command line refuses a scenario with the undamped soft built-in `foam`: exit 2, the
/// message names the file, the key and the table to add, no log is written; adding the table
/// the message asks for makes the same file valid.
#[test]
fn cli_refuses_undamped_foam_with_exit_2_and_no_log() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("padded.toml");
    let text = "[box]\nmaterial = \"foam\"\n\n[apples.random]\ncount = 3\nradius_min_m = 0.0368\n\
                radius_max_m = 0.0388\n";
    std::fs::write(&file, text).unwrap();
    let bin = env!("CARGO_BIN_EXE_fruitdem-sim");
    let out = dir.path().join("x.mcap");
    for args in [
        vec!["validate".to_string(), file.display().to_string()],
        vec![
            "--scenario".to_string(),
            file.display().to_string(),
            "--out".to_string(),
            out.display().to_string(),
        ],
    ] {
        let o = std::process::Command::new(bin)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("padded.toml")
                && e.contains("key `box.material`")
                && e.contains("[contact.materials.foam]")
                && e.contains("Fix:"),
            "{e}"
        );
        assert!(!out.exists(), "no log for a refused scenario");
    }
    let fixed = format!(
        "{text}\n[contact.materials.foam]\nyoungs_modulus_pa = 1e6\npoisson_ratio = 0.33\n\
         friction = 0.5\nrestitution = {{ coefficient = 0.5, reference_speed_m_per_s = 0.5 }}\n"
    );
    std::fs::write(&file, fixed).unwrap();
    let o = std::process::Command::new(bin)
        .args(["validate", &file.display().to_string()])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The `drop` preset with its one apple replaced by a lattice of `n[0] × n[1] × n[2]` apples
/// (x, y, z) of radius 0.0378 m, 0.08 m apart (so only the six axis neighbours are within
/// 1.25 × the diameter, 0.0945 m; the diagonal ones are 0.113 m apart), in a box 0.08 m per
/// apple along x and y, listed in the order of `key` (the apple's lattice indices → a sort
/// key; ties keep the layer order, x fastest, then y, then z).
fn lattice(n: [usize; 3], key: impl Fn([usize; 3]) -> usize) -> Scenario {
    let mut s = preset("drop").unwrap();
    let h = 0.08;
    s.container.length_x_m = n[0] as f64 * h;
    s.container.width_y_m = n[1] as f64 * h;
    s.container.height_z_m = n[2] as f64 * h + 0.5;
    let mut sites = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                sites.push([i, j, k]);
            }
        }
    }
    sites.sort_by_key(|&c| key(c));
    let at = |i: usize, len: f64| -len / 2.0 + h / 2.0 + i as f64 * h;
    s.apples.explicit = sites
        .iter()
        .map(|&[i, j, k]| ExplicitApple {
            position_m: [
                at(i, s.container.length_x_m),
                at(j, s.container.width_y_m),
                h / 2.0 + k as f64 * h,
            ],
            velocity_m_per_s: [0.0; 3],
            angular_velocity_rad_per_s: [0.0; 3],
            radius_m: 0.0378,
        })
        .collect();
    // The step's renumbering off: with it (the default from 1,000 apples), the list's order
    // lasts only until its first renumbering, and there is nothing to warn about.
    s.apples.reorder_every_s = Some(0.0);
    s
}

fn order_warnings(s: &Scenario) -> Vec<String> {
    validate(s)
        .expect("a valid scenario")
        .into_iter()
        .filter(|w| w.key == "apples.explicit")
        .map(|w| w.message)
        .collect()
}

/// The one order warning of `s`, which must contain each of `needles`.
fn order_warning(s: &Scenario, needles: &[&str]) {
    let w = order_warnings(s);
    assert_eq!(w.len(), 1, "{w:?}");
    for n in needles {
        assert!(w[0].contains(n), "{:?} lacks {n:?}", w[0]);
    }
}

/// An explicit list of 1,000 apples or more whose halves part many neighbour pairs (a bed four
/// apples deep listed layer by layer) is warned about when the step does not renumber it, with
/// the shares worked out by hand; the same apples sorted along the longer side, a deep bin in
/// layer order, a list below 1,000 apples and a list the step renumbers are not.
#[test]
fn explicit_lists_in_an_order_that_splits_badly_between_threads_are_warned_about() {
    let none = Vec::<String>::new();
    // 25 × 12 × 4 = 1,200 apples. Neighbour pairs: per layer 24·12 + 25·11 = 563 along x and
    // y, four layers 2,252, and 300·3 = 900 vertical: 3,152. Layer order: the halves are
    // layers 0–1 and 2–3, parted by the 300 vertical pairs between layers 1 and 2: 9.5 %.
    // Sorted by x (48 apples per x column, ties in layer order): the first half is columns
    // 0–11 and layers 0–1 of column 12, so the halves are parted by 24 pairs on each side of
    // column 12 and its 12 vertical pairs between layers 1 and 2: 60, 1.9 %.
    let layers = |[i, j, k]: [usize; 3]| (k * 12 + j) * 25 + i;
    let needles = [
        "1200 apples are listed in an order",
        ": 9.5 % of the neighbouring pairs",
        "against 1.9 % for the same apples sorted by x",
    ];
    order_warning(&lattice([25, 12, 4], layers), &needles);
    // With the step's renumbering (the default here, or a period of one's own): none.
    for reorder in [None, Some(5.0)] {
        let mut s = lattice([25, 12, 4], layers);
        s.apples.reorder_every_s = reorder;
        assert_eq!(order_warnings(&s), none, "renumbering {reorder:?}");
    }
    let by_x = |[i, j, k]: [usize; 3]| i * 10_000 + layers([i, j, k]);
    assert_eq!(order_warnings(&lattice([25, 12, 4], by_x)), none);
    // The same bed turned by 90°: the longer side is y, and the advice follows it.
    let layers_y = |[i, j, k]: [usize; 3]| (k * 25 + j) * 12 + i;
    order_warning(
        &lattice([12, 25, 4], layers_y),
        &["sorted by y, the box's longer side"],
    );
    // A deep bin, 10 × 10 × 12 = 1,200 in layer order: 3,260 pairs, 100 parted (3.1 %, and
    // sorted by x 120 are): no warning.
    let deep = |[i, j, k]: [usize; 3]| (k * 10 + j) * 10 + i;
    assert_eq!(order_warnings(&lattice([10, 10, 12], deep)), none);
    // A long narrow bin, 40 × 5 × 12 = 2,400 in layer order: 4,260 pairs in the layers and
    // 2,200 vertical; 200 parted (3.1 %), three times the 60 of the list sorted by x (columns
    // 0–19), but under the 5 % of a split worth a warning.
    let narrow = |[i, j, k]: [usize; 3]| (k * 5 + j) * 40 + i;
    assert_eq!(order_warnings(&lattice([40, 5, 12], narrow)), none);
    // 24 × 10 × 4 = 960 apples in layer order (9.6 % parted, 1.6 % sorted by x), below the
    // parallel step's threshold: no warning.
    let small = |[i, j, k]: [usize; 3]| (k * 10 + j) * 24 + i;
    assert_eq!(order_warnings(&lattice([24, 10, 4], small)), none);
}
