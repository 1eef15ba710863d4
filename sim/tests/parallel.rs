//! The parallel step (each thread integrates, detects and evaluates the contacts of its own
//! chunk of apples, then sums the forces of its apples in the serial walk order) gives the same
//! message bytes for any number of threads, and the same as the serial step (issue 5:
//! identical results whatever the thread count); switching the thread count in the middle of a
//! run, with contacts open, changes nothing either. Mutation checks (2026-12-14): scaling 1/m
//! by (1 + 1e-15) in the parallel second half kick only, or adding the cross-chunk pair terms
//! after the apple's own ones instead of before, makes both tests fail.
use fruitdem_sim::log::{LogWriter, WriterOptions, SEND_BATCH_MESSAGES};
use fruitdem_sim::physics::{AppleInit, World};
use fruitdem_sim::run::{
    initial_apples, run_with_options, RunControl, RunOptions, RunReport, StepTimes, WriterTurns,
};
use fruitdem_sim::scenario::*;
use fruitdem_sim::sink::{LogMessage, VecSink};
use prost::Message;

/// 300 apples falling into a 0.9 m × 0.9 m box, 0.3 s of settling, then 0.3 s of the signal3
/// drive (with its 1 s ramp, so the box already moves): many contacts open, close and peak.
fn scenario() -> Scenario {
    scenario_numbered(Numbering::Layers)
}

fn scenario_numbered(numbering: Numbering) -> Scenario {
    Scenario {
        name: "parallel300".into(),
        seed: 11,
        gravity_m_per_s2: 9.81,
        time: TimeConfig {
            dt_s: 1e-4,
            duration_s: 0.3,
            state_rate_hz: 25.0,
            settling: SettlingConfig {
                min_time_s: 0.3,
                max_time_s: 0.3,
                ..SettlingConfig::default()
            },
        },
        container: BoxConfig {
            length_x_m: 0.9,
            width_y_m: 0.9,
            ..BoxConfig::default()
        },
        drive: DriveConfig::Sine {
            axis: "z".into(),
            acceleration_amplitude_m_per_s2: Some(12.56),
            displacement_amplitude_m: None,
            frequency_hz: 4.0,
            ramp_up_s: 1.0,
        },
        apples: ApplesConfig {
            density_kg_per_m3: 800.0,
            random: Some(RandomFill {
                count: 300,
                radius_min_m: 0.0368,
                radius_max_m: 0.0388,
                numbering,
            }),
            explicit: vec![],
            reorder_every_s: None,
        },
        contact: ContactConfig::default(),
    }
}

/// Every message encoded (variant tag + protobuf bytes), in order.
fn encode(msgs: &[LogMessage]) -> Vec<Vec<u8>> {
    msgs.iter()
        .map(|m| {
            let (tag, body) = match m {
                LogMessage::RunInfo(x) => (0u8, x.encode_to_vec()),
                LogMessage::ShakingStarted(x) => (1, x.encode_to_vec()),
                LogMessage::Begin(x) => (2, x.encode_to_vec()),
                LogMessage::Peak(x) => (3, x.encode_to_vec()),
                LogMessage::End(x) => (4, x.encode_to_vec()),
                LogMessage::State(x) => (5, x.encode_to_vec()),
                LogMessage::Summary(x) => (6, x.encode_to_vec()),
            };
            let mut v = vec![tag];
            v.extend(body);
            v
        })
        .collect()
}

fn run_bytes(s: &Scenario, options: RunOptions) -> Vec<Vec<u8>> {
    let mut sink = VecSink::default();
    run_with_options(
        s,
        "parallel",
        &mut sink,
        &mut RunControl::default(),
        &options,
    )
    .unwrap();
    encode(&sink.0)
}

/// A run on the serial step: one thread, the parallel pass off.
fn serial_options() -> RunOptions {
    RunOptions {
        threads: Some(1),
        parallel_min_apples: usize::MAX,
        ..RunOptions::default()
    }
}

/// A run with the parallel pass forced on (threshold 0) on a pool of its own of `threads`.
fn parallel_options(threads: usize) -> RunOptions {
    RunOptions {
        threads: Some(threads),
        parallel_min_apples: 0,
        ..RunOptions::default()
    }
}

/// Parallel pass forced on (threshold 0), thread count from the installed rayon pool.
fn run_in_pool(s: &Scenario, threads: usize) -> Vec<Vec<u8>> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            run_bytes(
                s,
                RunOptions {
                    threads: None,
                    parallel_min_apples: 0,
                    ..RunOptions::default()
                },
            )
        })
}

fn first_difference(a: &[Vec<u8>], b: &[Vec<u8>]) -> Option<usize> {
    (0..a.len().max(b.len())).find(|&k| a.get(k) != b.get(k))
}

/// Both numberings of the fill: with `columns` the chunks are vertical slabs, whose
/// cross-chunk pairs and inbound apples differ from those of the horizontal slabs of `layers`;
/// and `layers` renumbered by the step every 50 ms (`apples.reorder_every_s`), which moves the
/// open contacts between the chunks and flips pairs at its renumberings.
#[test]
fn same_bytes_for_one_two_and_three_threads_and_the_serial_pass() {
    for (numbering, reorder) in [
        (Numbering::Layers, None),
        (Numbering::Columns, None),
        (Numbering::Layers, Some(0.05)),
    ] {
        let mut s = scenario_numbered(numbering);
        s.apples.reorder_every_s = reorder;
        let serial = run_bytes(&s, serial_options());
        // The run must exercise contacts, or the comparison proves nothing.
        let (begins, peaks, ends) = serial.iter().fold((0, 0, 0), |(b, p, e), m| match m[0] {
            2 => (b + 1, p, e),
            3 => (b, p + 1, e),
            4 => (b, p, e + 1),
            _ => (b, p, e),
        });
        assert!(
            begins > 300 && peaks > 300 && ends > 100,
            "{numbering:?}: too few events: {begins} begins, {peaks} peaks, {ends} ends"
        );
        for threads in [1usize, 2, 3] {
            let par = run_in_pool(&s, threads);
            assert_eq!(
                first_difference(&serial, &par),
                None,
                "{numbering:?}: {threads} threads (pool installed) differ from the serial pass"
            );
        }
        // A pool owned by the run (RunOptions::threads) gives the same bytes too.
        let own = run_bytes(&s, parallel_options(2));
        assert_eq!(first_difference(&serial, &own), None, "{numbering:?}");
        // The renumbered run must have been renumbered (and differ from the plain one).
        if reorder.is_some() {
            let plain = run_bytes(&scenario_numbered(numbering), serial_options());
            assert_ne!(first_difference(&serial, &plain), None, "never renumbered");
        }
    }
}

/// The same with every optional part of the contact law on (the Thornton plastic normal law,
/// EPSD rolling and twisting resistance), which the step compiles as a law of its own
/// (`FULL = true` in `physics::world`): the parallel chunks must give the serial bytes with it
/// too. Mutation check (2026-12-16): dropping the rolling torque from the parallel laws' wall
/// terms makes it fail.
/// With the step's renumbering too, which flips the rolling springs of pairs.
#[test]
fn same_bytes_for_threads_with_the_full_contact_law() {
    for reorder in [None, Some(0.05)] {
        let mut s = scenario();
        s.contact.normal_model = NormalModel::ThorntonPlastic;
        s.contact.rolling_resistance = 0.05;
        s.contact.rolling_model = RollingModel::Epsd;
        s.contact.twisting_resistance = 0.05;
        s.apples.reorder_every_s = reorder;
        let serial = run_bytes(&s, serial_options());
        let ends = serial.iter().filter(|m| m[0] == 4).count();
        assert!(ends > 100, "too few contacts ended: {ends}");
        for threads in [2usize, 3] {
            let par = run_bytes(&s, parallel_options(threads));
            assert_eq!(
                first_difference(&serial, &par),
                None,
                "{threads} threads differ from the serial pass with the full contact law \
                 (renumbering {reorder:?})"
            );
        }
    }
}

/// The serial step's AVX2 clone (the default where the CPU has AVX2) gives the same bytes as
/// its baseline x86-64 code: neither may fuse or reorder a floating-point operation. Mutation
/// checks (2026-12-16): a fused `mul_add` in the clone's second half kick only, or a one-ulp
/// change of one velocity after it when the clone runs, makes it fail. The clone's contact
/// laws run four contacts at a time in AVX2 registers (`world::avx2::laws`); mutation checks
/// (2026-12-22), each making this test fail: another order of the sums in a dot product, the
/// wall's velocity not blended in, no Coulomb cap, the statistics not stored, the normal force
/// not clipped at 0, no spring rotation (in the lanes, or for the last contacts that do not
/// fill a group of four), and c·(√δ·δ̇) instead of (c·√δ)·δ̇. The same for the parallel
/// path's chunks, with and without AVX2.
#[test]
fn avx2_clone_gives_the_bytes_of_the_baseline_code() {
    let s = scenario();
    let options = |avx2| RunOptions {
        avx2,
        ..serial_options()
    };
    let baseline = run_bytes(&s, options(false));
    let mut w = World::new(&s, &initial_apples(&s).unwrap());
    let has = fruitdem_sim::physics::world::cpu_has_avx2();
    assert_eq!(w.set_avx2(true), has, "set_avx2 follows the CPU");
    assert!(!w.set_avx2(false) && !w.avx2());
    if !has {
        // Not silent: on such a CPU the clone never runs, so there is nothing to compare.
        eprintln!(
            "NOTE: this CPU lacks {}: the AVX2 clone is not exercised",
            fruitdem_sim::physics::world::AVX2_FEATURES
        );
        return;
    }
    let avx2 = run_bytes(&s, options(true));
    assert!(baseline.len() > 1000, "{} messages", baseline.len());
    assert_eq!(
        first_difference(&baseline, &avx2),
        None,
        "AVX2 clone differs"
    );
    // The parallel path's chunks run the plain laws in lanes too, unless AVX2 is off: both
    // must give the serial baseline's bytes.
    for avx2 in [false, true] {
        let par = run_bytes(
            &s,
            RunOptions {
                avx2,
                ..parallel_options(2)
            },
        );
        assert_eq!(
            first_difference(&baseline, &par),
            None,
            "two threads, avx2 {avx2}, differ from the serial baseline"
        );
    }
}

/// Two worlds of `apples`: one on the baseline code, one on the AVX2 clones; `None`, with a
/// note, on a CPU without AVX2 (where the clones never run, so there is nothing to compare).
fn baseline_and_clone(s: &Scenario, apples: &[AppleInit]) -> Option<(World, World)> {
    let mut base = World::new(s, apples);
    base.set_avx2(false);
    let mut clone = World::new(s, apples);
    if !clone.set_avx2(true) {
        eprintln!(
            "NOTE: this CPU lacks {}: the AVX2 clone is not exercised",
            fruitdem_sim::physics::world::AVX2_FEATURES
        );
        return None;
    }
    Some((base, clone))
}

/// The AVX2 clone's contact laws check the overlaps four at a time (the apple's part of δ
/// against the allowed fraction of the smaller radius). With the allowed overlap made small, so
/// that the falling apples exceed it, the clone fails at the same step with the same message as
/// the baseline code, for three limits (two different first offenders) and for a NaN overlap
/// (a position made NaN); on a foam floor, where the apples' part of a floor overlap is smaller
/// than the overlap, neither fails. Mutation checks (2026-12-22), each making it fail: the
/// larger radius instead of the smaller, the apple's part left out, an ordered comparison
/// (false for a NaN overlap) in place of the unordered one, the lanes' results read in the
/// wrong order. The parallel path's chunks (two threads, AVX2) must fail alike; mutation
/// checks (2026-12-23), each making it fail: a group's first bad lane taken as its first
/// contact, a bad group not noted, every lane reading the first lane's record, and a chunk
/// keeping its last bad overlap instead of its first.
#[test]
fn avx2_overlap_check_fails_where_the_baseline_does() {
    for (limit, nan, foam) in [
        (0.05, false, false),
        (0.06, false, false),
        (0.065, false, false),
        (0.5, true, false),
        (0.08, false, true),
    ] {
        let mut s = scenario();
        s.contact.max_overlap_fraction = limit;
        if foam {
            // A soft floor (E = 1 MPa): the apple takes only part of each floor overlap
            // (`apple_overlap_share` < 1), and the check applies to that part.
            s.container
                .wall_materials
                .insert(WallName::Floor, "liner".into());
            s.contact.materials.insert(
                "liner".into(),
                MaterialConfig {
                    youngs_modulus_pa: 1.0e6,
                    poisson_ratio: 0.33,
                    friction: 0.5,
                    restitution: Some(RestitutionSpec {
                        coefficient: 0.5,
                        reference_speed_m_per_s: 1.0,
                    }),
                    damping_time_s: 0.0,
                },
            );
        }
        let apples = initial_apples(&s).unwrap();
        let Some((mut base, mut clone)) = baseline_and_clone(&s, &apples) else {
            return;
        };
        // The parallel path's chunks run the same lanes, and must name the same contact.
        let mut par = World::new(&s, &apples);
        assert!(par.set_avx2(true));
        par.parallel_min_apples = 0;
        par.set_threads(Some(2)).unwrap();
        if nan {
            // A non-finite position: its contacts' overlaps are NaN, which the check reports
            // (before the second half kick finds the apple).
            for w in [&mut base, &mut clone, &mut par] {
                for _ in 0..1500 {
                    w.step().unwrap();
                }
                w.pos[77].z = f64::NAN;
            }
        }
        let fb = (0..6000).find_map(|_| base.step().err()).map(|e| e.what);
        let fc = (0..6000).find_map(|_| clone.step().err()).map(|e| e.what);
        let fp = (0..6000).find_map(|_| par.step().err()).map(|e| e.what);
        // On the foam floor the apples' own part of the floor overlaps stays within 0.08 of
        // their radius (and the pairs' overlaps too): no failure, unless the share is lost.
        assert_eq!(fb.is_some(), !foam, "limit {limit}: {fb:?}");
        assert_eq!(fb, fc, "limit {limit}");
        assert_eq!(base.steps, clone.steps, "limit {limit}");
        assert_eq!(fb, fp, "limit {limit}, two threads");
        assert_eq!(base.steps, par.steps, "limit {limit}, two threads");
    }
}

/// The AVX2 clone's half kick runs four apples at a time with the small-turn series of
/// `rotated_by`; a group with a turn |ω·dt| ≥ 0.02 rad (which needs `sin_cos`) goes to the
/// scalar code, and so do the last apples that do not fill a group. With 298 apples (74 groups
/// and two left over) and four of them spun at 250 rad/s (0.025 rad per step), in a group with
/// one of them, in a group with two, and among the two left over, the clone gives the
/// baseline's bits. Mutation checks (2026-12-22), each making it fail: the series used for
/// every group; a group with a large turn left to the scalar code for three of its apples only;
/// no kick for the apples left over.
#[test]
fn avx2_kick_of_fast_spinning_apples_gives_the_bits_of_the_baseline() {
    let s = scenario();
    let mut apples = initial_apples(&s).unwrap();
    apples.truncate(298);
    let fast = [1usize, 2, 9, 297];
    for &i in &fast {
        apples[i].angular_velocity_rad_per_s = fruitdem_sim::physics::V3::new(250.0, -30.0, 40.0);
    }
    let Some((mut base, mut clone)) = baseline_and_clone(&s, &apples) else {
        return;
    };
    for _ in 0..300 {
        base.step().unwrap();
        clone.step().unwrap();
    }
    for &i in &fast {
        let turn = clone.omega[i].norm() * s.time.dt_s;
        assert!(turn >= 0.02, "apple {i} slowed down to {turn} rad per step");
    }
    assert_same_world(&base, &clone, "fast spin");
    assert_eq!(encode(&base.events), encode(&clone.events));
}

/// The same world stepped serially all along and with the thread count switched every 1000
/// steps (2, 3, 1, 2, 3 (stepped inside the world's pool), 1 threads; the parallel step forced
/// on), while the apples fall, settle and are shaken: at every switch the open contacts move
/// between the per-thread stores. The
/// messages, the apples' state and the open contacts must stay bit-identical.
#[test]
fn switching_the_thread_count_mid_run_changes_nothing() {
    let mut s = scenario();
    // Renumbered by the step every 50 ms, across the switches too.
    s.apples.reorder_every_s = Some(0.05);
    let apples = initial_apples(&s).unwrap();
    let mut serial = World::new(&s, &apples);
    serial.parallel_min_apples = usize::MAX;
    let mut switched = World::new(&s, &apples);
    switched.parallel_min_apples = 0;
    let (mut ev_serial, mut ev_switched) = (Vec::new(), Vec::new());
    let mut open_at_switch = Vec::new();
    for (phase, threads) in [2usize, 3, 1, 2, 3, 1].into_iter().enumerate() {
        switched.set_threads(Some(threads)).unwrap();
        open_at_switch.push(switched.open_contact_count());
        if phase == 3 {
            // Shaking starts (moving walls) in both.
            serial.drive.start_s = serial.time_s;
            switched.drive.start_s = switched.time_s;
        }
        if phase == 4 {
            // Stepped from inside the world's own pool (the step is then a broadcast to its
            // threads instead of running chunk 0 on the caller).
            let pool = switched.thread_pool().expect("pool of 3 threads");
            pool.install(|| {
                for _ in 0..1000 {
                    switched.step().unwrap();
                }
            });
            for _ in 0..1000 {
                serial.step().unwrap();
            }
        } else {
            for _ in 0..1000 {
                serial.step().unwrap();
                switched.step().unwrap();
            }
        }
        ev_serial.append(&mut serial.events);
        ev_switched.append(&mut switched.events);
    }
    assert!(
        open_at_switch[1..].iter().all(|&n| n > 100),
        "too few open contacts at the switches: {open_at_switch:?}"
    );
    let (a, b) = (encode(&ev_serial), encode(&ev_switched));
    assert!(a.len() > 1000, "too few messages: {}", a.len());
    assert_eq!(first_difference(&a, &b), None);
    assert_eq!(serial.pos, switched.pos);
    assert_eq!(serial.vel, switched.vel);
    assert_eq!(serial.omega, switched.omega);
    assert_eq!(serial.quat, switched.quat);
    assert_eq!(serial.force, switched.force);
    assert_eq!(serial.torque, switched.torque);
    assert_eq!(serial.kinetic_energy_j(), switched.kinetic_energy_j());
    assert_eq!(serial.contacts(), switched.contacts());
    assert_eq!(serial.ids(), switched.ids());
    assert!(serial.reorders >= 3, "renumbered {} times", serial.reorders);
    assert_eq!(serial.reorders, switched.reorders);
}

/// Everything two worlds must agree on after the same steps.
fn assert_same_world(a: &World, b: &World, what: &str) {
    assert_eq!((a.steps, a.time_s), (b.steps, b.time_s), "{what}: clock");
    assert_eq!(a.box_pose, b.box_pose, "{what}: box pose");
    assert_eq!(a.pos, b.pos, "{what}: positions");
    assert_eq!(a.vel, b.vel, "{what}: velocities");
    assert_eq!(a.omega, b.omega, "{what}: angular velocities");
    assert_eq!(a.quat, b.quat, "{what}: orientations");
    assert_eq!(a.force, b.force, "{what}: forces");
    assert_eq!(a.torque, b.torque, "{what}: torques");
    assert_eq!(a.kinetic_energy_j(), b.kinetic_energy_j(), "{what}");
    assert_eq!(a.contacts(), b.contacts(), "{what}: open contacts");
    assert_eq!(a.open_contact_count(), b.open_contact_count(), "{what}");
    assert_eq!(
        (a.contacts_begun, a.peaks_emitted, a.rebuilds),
        (b.contacts_begun, b.peaks_emitted, b.rebuilds),
        "{what}: contacts begun, peaks, rebuilds"
    );
}

/// `World::step_many` runs its steps in parallel regions from neighbour-list rebuild to
/// rebuild, with the contact ids, the messages and the finiteness test inside them: batches of
/// uneven length on 2 and 3 threads (the box shaken from the start, so that every step has
/// its own walls) give the messages and state of one serial step at a time. Mutation check
/// (2026-12-21): taking the wall planes of a region's first step for all its steps makes it
/// fail.
#[test]
fn many_steps_at_once_are_the_steps_one_at_a_time() {
    let s = scenario();
    let apples = initial_apples(&s).unwrap();
    let steps = 4000u64;
    let mut serial = World::new(&s, &apples);
    serial.parallel_min_apples = usize::MAX;
    serial.drive.start_s = 0.0;
    for _ in 0..steps {
        serial.step().unwrap();
    }
    let ev_serial = encode(&std::mem::take(&mut serial.events));
    assert!(
        serial.rebuilds > 20,
        "too few rebuilds: {}",
        serial.rebuilds
    );
    for threads in [2usize, 3] {
        let mut w = World::new(&s, &apples);
        w.parallel_min_apples = 0;
        w.drive.start_s = 0.0;
        w.set_threads(Some(threads)).unwrap();
        let (mut done, mut batch) = (0u64, 1u64);
        while done < steps {
            let b = batch.min(steps - done);
            w.step_many(b).unwrap();
            done += b;
            batch = batch * 7 % 503 + 1;
        }
        let ev = encode(&std::mem::take(&mut w.events));
        assert!(ev.len() > 1000, "too few messages: {}", ev.len());
        assert_eq!(first_difference(&ev_serial, &ev), None, "{threads} threads");
        assert_same_world(&serial, &w, &format!("{threads} threads"));
    }
}

/// A step that fails in the middle of `World::step_many` ends it there, with the error, the
/// messages and the state of the serial step: an excessive overlap (the allowed overlap made
/// small, so that the falling apples exceed it), and a non-finite angular velocity given to
/// one apple (the second half kick's sums are then not finite, and the step looks for the
/// apple).
#[test]
fn a_failing_step_ends_many_steps_where_one_step_at_a_time_would() {
    for case in ["overlap", "non-finite"] {
        let mut s = scenario();
        if case == "overlap" {
            s.contact.max_overlap_fraction = 0.06;
        }
        let apples = initial_apples(&s).unwrap();
        let mut serial = World::new(&s, &apples);
        serial.parallel_min_apples = usize::MAX;
        let mut par = World::new(&s, &apples);
        par.parallel_min_apples = 0;
        par.set_threads(Some(2)).unwrap();
        if case == "non-finite" {
            for _ in 0..1500 {
                serial.step().unwrap();
            }
            par.step_many(1500).unwrap();
            // An apple of the second chunk.
            serial.omega[250].x = f64::NAN;
            par.omega[250].x = f64::NAN;
        }
        let failed = (0..6000).find_map(|_| serial.step().err());
        let failed = failed.unwrap_or_else(|| panic!("{case}: the serial step never failed"));
        let err = par.step_many(6000).expect_err(case);
        assert_eq!(err.what, failed.what, "{case}");
        let want = if case == "overlap" {
            "overlap"
        } else {
            "apple 250 has a non-finite"
        };
        assert!(failed.what.contains(want), "{case}: {}", failed.what);
        let (a, b) = (encode(&serial.events), encode(&par.events));
        // Some parallel regions must have ended at a rebuild before the failing one.
        assert!(serial.rebuilds >= 3, "{case}: {} rebuilds", serial.rebuilds);
        assert!(a.len() > 100, "{case}: too few messages: {}", a.len());
        assert_eq!(first_difference(&a, &b), None, "{case}");
        assert_eq!(
            (serial.steps, serial.time_s),
            (par.steps, par.time_s),
            "{case}"
        );
        assert_eq!(serial.pos, par.pos, "{case}");
        assert_eq!(serial.contacts(), par.contacts(), "{case}");
    }
}

/// The log file and report of a run of `s` with `options` through the real writer thread, on
/// a channel of 8 batches (so that the writer falls behind and gets turns in a short run).
fn log_file(s: &Scenario, options: RunOptions, path: &std::path::Path) -> (Vec<u8>, RunReport) {
    let opts = WriterOptions {
        channel_capacity: 8 * SEND_BATCH_MESSAGES,
        ..WriterOptions::default()
    };
    let mut w = LogWriter::create(path, true, opts).unwrap();
    let report = run_with_options(
        s,
        "parallel",
        w.sink(),
        &mut RunControl::default(),
        &options,
    )
    .unwrap();
    w.finish().unwrap();
    (std::fs::read(path).unwrap(), report)
}

#[test]
fn taking_turns_with_the_writer_changes_no_byte() {
    // With turns the parallel step runs slices of steps on one thread while the writer
    // catches up, switching between one and two chunks of apples many times with contacts
    // open: the log must be the same bytes as without turns and as the serial step's.
    let s = scenario();
    let dir = tempfile::tempdir().unwrap();
    let file = |name: &str, options: RunOptions| log_file(&s, options, &dir.path().join(name));
    let turns = |t: WriterTurns, o: RunOptions| RunOptions {
        writer_turns: t,
        ..o
    };
    let (off, r_off) = file("off.mcap", turns(WriterTurns::Off, parallel_options(2)));
    let (on, r_on) = file("on.mcap", turns(WriterTurns::On, parallel_options(2)));
    let (serial, r_serial) = file("serial.mcap", turns(WriterTurns::On, serial_options()));
    assert!(off.len() > 100_000, "{} B", off.len());
    assert_eq!(r_off.writer_turn_steps, 0, "turns off");
    assert_eq!(
        r_serial.writer_turn_steps, 0,
        "a serial step leaves a core anyway"
    );
    assert!(
        r_on.writer_turn_steps > 0 && r_on.writer_turn_steps < r_on.steps,
        "{} of {} steps in the writer's turns",
        r_on.writer_turn_steps,
        r_on.steps
    );
    assert!(on == off, "turns changed the log");
    assert!(serial == off, "the serial step's log differs");

    // The shaking's steps on the parallel step are timed by kind: every one of them once.
    let shaking = |r: &RunReport| r.steps - (r.shaking_start_s.unwrap() / 1e-4).round() as u64;
    let t_on = r_on.shaking_step_times;
    assert!(t_on.turn_steps > 0 && t_on.parallel_steps > 0, "{t_on:?}");
    assert_eq!(
        t_on.turn_steps + t_on.parallel_steps,
        shaking(&r_on),
        "{t_on:?}"
    );
    assert!(t_on.turn_steps <= r_on.writer_turn_steps, "{t_on:?}");
    assert!(t_on.turn_s > 0.0 && t_on.parallel_s > 0.0, "{t_on:?}");
    assert!(
        t_on.turn_s + t_on.parallel_s <= r_on.wall_time_s,
        "{t_on:?}"
    );
    assert!(t_on.turn_cost_s().is_some(), "{t_on:?}");
    let t_off = r_off.shaking_step_times;
    assert_eq!(
        (t_off.turn_steps, t_off.parallel_steps),
        (0, shaking(&r_off))
    );
    assert_eq!(t_off.turn_cost_s(), None, "no turns, no cost");
    assert_eq!(
        r_serial.shaking_step_times,
        StepTimes::default(),
        "the serial step is not the parallel step's to time"
    );
}

#[test]
fn turns_by_default_only_where_the_step_leaves_the_writer_no_core() {
    use WriterTurns::*;
    assert_eq!(RunOptions::default().writer_turns, Auto);
    // (parallel, threads, cores)
    for (case, auto) in [
        ((true, 2, 2), true),
        ((true, 3, 2), true),
        ((true, 2, 3), false),
        ((true, 7, 8), false),
        ((true, 8, 8), true),
        ((false, 2, 2), false),
        ((false, 1, 2), false),
    ] {
        let (parallel, threads, cores) = case;
        assert_eq!(
            Auto.applies(parallel, threads, cores),
            auto,
            "auto {case:?}"
        );
        assert_eq!(
            On.applies(parallel, threads, cores),
            parallel,
            "on {case:?}"
        );
        assert!(!Off.applies(parallel, threads, cores), "off {case:?}");
    }
}
