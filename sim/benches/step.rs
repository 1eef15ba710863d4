//! Step-loop benchmark (harness = false): prints particle-steps per second.
//!
//! `cargo bench -p fruitdem-sim --bench step` — scaling over 25, 83, 250, 1000 (and 2000) apples
//! in signal3-like boxes (floor area scaled with the count, 1.28 g at 4 Hz, dt = 1e-4 s), timed
//! over the shaking phase after settling, on one thread and (from 250 apples) on two threads
//! with the parallel contact-law pass forced on, from the same settled state (the two final
//! states are checked to be bit-identical); then the `bulk_bin` preset (2,000 apples, 1.2 m ×
//! 1.0 m × 0.8 m, 4 Hz) on one and two threads with the extrapolated wall time of 10 simulated
//! minutes at the rate just after the ramp, which underestimates a whole run (`--skip-bulk` to
//! skip); then a full signal3-like run through `run::run` with a
//! `NullSink` (10 simulated minutes; `--minutes X` to change, `--skip-full` to skip it).
//! `--only N` restricts the scaling table to N apples. `--numbering` adds the bulk bin with
//! its apples numbered by layer against by column, on two threads (see [`numbering_ab`]).
//! `--windows` times the bulk bin over three windows of its run, interleaved (see
//! [`windows_ab`]). `--avx2` times the serial step's AVX2 clone against its baseline code on the
//! 83-apple box, interleaved (see [`avx2_ab`]). `--batch` times the parallel step on the bulk
//! bin one step per call against many steps per call, interleaved (see [`batch_ab`]).
//! `--speedup` times one thread against two on the bulk bin at several times of its shaking,
//! interleaved (see [`speedup_ab`]). `--switch` times the switches between two threads and one
//! that the log writer's turns make (see [`switch_cost`]). `--nlist` times the neighbour-list
//! build on the bulk bin's positions, on one thread and on two (see [`nlist_cost`]).
use fruitdem_sim::physics::World;
use fruitdem_sim::run::{initial_apples, run, RunControl, SettleCriterion};
use fruitdem_sim::scenario::preset;
use fruitdem_sim::scenario::*;
use fruitdem_sim::sink::NullSink;
use std::time::Instant;

/// CPU time on Linux (s), 0 elsewhere: of the calling thread, or with `all_threads` the sum
/// over the process's live threads (use it only while the threads measured stay alive).
fn cpu_s(all_threads: bool) -> f64 {
    if all_threads {
        fruitdem_sim::cpu::live_threads_cpu_s()
    } else {
        fruitdem_sim::cpu::thread_cpu_s()
    }
    .unwrap_or(0.0)
}

fn scenario(count: u32, duration_s: f64) -> Scenario {
    let side = 0.45 * (count as f64 / 83.0).sqrt().max(1.0);
    Scenario {
        name: format!("bench{count}"),
        seed: 42,
        gravity_m_per_s2: 9.81,
        time: TimeConfig {
            dt_s: 1e-4,
            duration_s,
            state_rate_hz: 25.0,
            settling: SettlingConfig::default(),
        },
        container: BoxConfig {
            length_x_m: side,
            width_y_m: side,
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
                count,
                radius_min_m: 0.0368,
                radius_max_m: 0.0388,
                numbering: Numbering::Auto,
            }),
            explicit: vec![],
            reorder_every_s: None,
        },
        contact: ContactConfig::default(),
    }
}

/// Settle `settle_steps` with the box at rest, start the drive and step through its 1 s ramp.
fn settled(mut w: World, settle_steps: u64) -> World {
    advance(&mut w, settle_steps);
    w.drive.start_s = w.time_s;
    advance(&mut w, 10_000);
    w
}

/// Time `timed` steps at full amplitude and print a row (cpu_s: CPU time of all threads);
/// returns steps per second: from CPU time on one thread (wall time on the shared machine
/// includes waiting for a core), from wall time on two threads (conservative).
fn time_steps(w: &mut World, n: u32, threads: usize, timed: u64) -> f64 {
    let r0 = w.rebuilds;
    let t = Instant::now();
    let c0 = cpu_s(true);
    // Stepped from this thread, outside the world's pool, as `run` does: this thread works on
    // the first chunk of apples (2026-12-14: with the pool broadcasting to all step threads,
    // stepping from outside took 0.61–0.67 s wall for the bulk bin's 4000 steps against
    // 0.71–0.72 s from inside the pool).
    advance(w, timed);
    let wall = t.elapsed().as_secs_f64();
    let cpu = cpu_s(true) - c0;
    let steps_per_s = timed as f64 / if threads == 1 { cpu } else { wall }.max(1e-12);
    let rt = if threads > 1 {
        format!("{:.0}", core_round_trip_ns())
    } else {
        "-".into()
    };
    println!(
        "{n:6}  {threads:7}  {timed:11}  {wall:6.3}  {cpu:5.3}  {:12.0}  {:15.3e}  {:14.3e}  {:13}  {:8}  {rt:>13}",
        timed as f64 / cpu,
        timed as f64 * n as f64 / wall,
        timed as f64 * n as f64 / cpu,
        w.open_contact_count(),
        w.rebuilds - r0
    );
    steps_per_s
}

/// Round trip of one cache line between this thread and another one (ns, median of 5 rounds of
/// 100,000 hand-overs each way). The parallel step's threads share cache lines every step (the
/// barriers, and the apples that neighbour pairs read across the threads' ranges), so its
/// speed follows this figure; on a virtual machine it changes when the host moves the vCPUs:
/// about 100 ns and about 500 ns on the machine of Session 22, from one second to the next.
/// NaN on a machine with one core (where the spinning hand-overs would take a time slice each).
fn core_round_trip_ns() -> f64 {
    use crossbeam_utils::CachePadded;
    use std::sync::atomic::{AtomicU64, Ordering::*};
    const N: u64 = 100_000;
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        return f64::NAN;
    }
    let flag = CachePadded::new(AtomicU64::new(0));
    let mut rounds: Vec<f64> = (0..5)
        .map(|_| {
            flag.store(0, SeqCst);
            std::thread::scope(|sc| {
                sc.spawn(|| {
                    for i in 0..N {
                        while flag.load(Acquire) != 2 * i + 1 {
                            std::hint::spin_loop();
                        }
                        flag.store(2 * i + 2, Release);
                    }
                });
                let t = Instant::now();
                for i in 0..N {
                    flag.store(2 * i + 1, Release);
                    while flag.load(Acquire) != 2 * i + 2 {
                        std::hint::spin_loop();
                    }
                }
                t.elapsed().as_secs_f64() * 1e9 / N as f64
            })
        })
        .collect();
    rounds.sort_by(f64::total_cmp);
    rounds[2]
}

/// The value after `name` on the command line, if it is there and parses.
fn arg_value<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let skip_full = args.iter().any(|a| a == "--skip-full");
    let minutes: f64 = arg_value(&args, "--minutes").unwrap_or(10.0);
    let only: Option<u32> = arg_value(&args, "--only");
    println!(
        "load average at start: {}",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    println!(
        "size of one open contact's state: {} bytes",
        std::mem::size_of::<fruitdem_sim::physics::Contact>()
    );
    println!(
        "core-to-core round trip at start: {:.0} ns (one cache line between two threads; the \
         two-thread figures follow it, see `core_round_trip_ns`)",
        core_round_trip_ns()
    );
    println!(
        "apples  threads  timed_steps  wall_s  cpu_s  steps/s(cpu)  p-steps/s(wall)  p-steps/s(cpu)  open_contacts  rebuilds  round_trip_ns"
    );
    for &n in &[25u32, 83, 250, 1000, 2000] {
        if only.is_some_and(|o| o != n) {
            continue;
        }
        let s = scenario(n, 0.0);
        let apples = initial_apples(&s).expect("fill");
        let w = settled(World::new(&s, &apples), 20_000);
        let timed = (4_000_000 / n as u64).clamp(2_000, 100_000);
        let mut finals = Vec::new();
        for threads in [1usize, 2] {
            if threads == 2 && n < 250 {
                continue;
            }
            let mut w = w.clone();
            w.set_threads(Some(threads)).expect("pool");
            w.parallel_min_apples = if threads == 1 { usize::MAX } else { 0 };
            time_steps(&mut w, n, threads, timed);
            finals.push((w.pos.clone(), w.vel.clone()));
        }
        if finals.len() == 2 {
            assert!(
                finals[0] == finals[1],
                "1 and 2 threads differ at {n} apples"
            );
        }
    }
    if !args.iter().any(|a| a == "--skip-bulk") {
        let s = preset("bulk_bin").expect("bulk_bin preset");
        let apples = initial_apples(&s).expect("fill");
        let n = apples.len() as u32;
        // 2 s of settling (the preset allows up to 30 s; the rate while shaking is what counts).
        let w = settled(World::new(&s, &apples), 20_000);
        for threads in [1usize, 2] {
            let mut w = w.clone();
            w.set_threads(Some(threads)).expect("pool");
            w.parallel_min_apples = if threads == 1 { usize::MAX } else { 0 };
            let steps_per_s = time_steps(&mut w, n, threads, 4_000);
            println!(
                "bulk_bin ({n} apples), {threads} thread(s): {steps_per_s:.0} steps/s \
                 ({}), 10 simulated minutes = 6.0e6 steps -> {:.0} s at this rate",
                if threads == 1 { "cpu" } else { "wall" },
                6.0e6 / steps_per_s
            );
        }
        println!(
            "bulk_bin: these rates are of 4,000 steps just after the ramp; later in a run the \
             bed begins more contacts per second, so a whole 10-minute run takes longer than \
             this (BENCHMARKS.md (d) Session 9: 1.65x without a log)"
        );
    }
    if args.iter().any(|a| a == "--numbering") {
        numbering_ab(&args);
    }
    if args.iter().any(|a| a == "--windows") {
        windows_ab(&args);
    }
    if args.iter().any(|a| a == "--avx2") {
        avx2_ab(&args);
    }
    if args.iter().any(|a| a == "--batch") {
        batch_ab(&args);
    }
    if args.iter().any(|a| a == "--speedup") {
        speedup_ab(&args);
    }
    if args.iter().any(|a| a == "--switch") {
        switch_cost(&args);
    }
    if args.iter().any(|a| a == "--nlist") {
        nlist_cost(&args);
    }
    // Where the time goes: the same 83-apple settled state stepped with contacts (as above)
    // against a contact-free copy (walls removed, apples spread apart, no gravity): the
    // difference is the contact part (neighbour checks + contact laws + events).
    {
        let mut s = scenario(83, 0.0);
        s.container.walls = vec![];
        s.gravity_m_per_s2 = 0.0;
        let mut apples = initial_apples(&s).expect("fill");
        for (k, a) in apples.iter_mut().enumerate() {
            a.position_m = fruitdem_sim::physics::V3::new(k as f64, 0.0, 0.0);
            a.velocity_m_per_s = fruitdem_sim::physics::V3::new(0.0, 0.01, 0.0);
            a.angular_velocity_rad_per_s = fruitdem_sim::physics::V3::new(1.0, 2.0, 3.0);
        }
        let mut w = World::new(&s, &apples);
        let timed = 50_000u64;
        let c0 = cpu_s(false);
        for _ in 0..timed {
            w.step().expect("stable");
        }
        let cpu = cpu_s(false) - c0;
        println!(
            "83 apples without contacts (integration + Verlet check only): {:.3e} particle-steps/s (cpu), {:.1} ns per apple-step",
            timed as f64 * 83.0 / cpu,
            cpu * 1e9 / (timed as f64 * 83.0)
        );
    }
    if !skip_full {
        let s = scenario(83, minutes * 60.0);
        let t = Instant::now();
        let c0 = cpu_s(false);
        let rep = run(&s, "", &mut NullSink, &mut RunControl::default()).expect("run");
        let wall = t.elapsed().as_secs_f64();
        let cpu = cpu_s(false) - c0;
        println!(
            "signal3-like full run (83 apples, {minutes} min shaking, NullSink): steps {} \
             (shaking starts at {:.3} s), wall {wall:.2} s, cpu {cpu:.2} s, {:.3e} \
             particle-steps/s (cpu), contacts {}, peaks {}, rebuilds {}",
            rep.steps,
            rep.shaking_start_s.unwrap_or(-1.0),
            rep.steps as f64 * 83.0 / cpu,
            rep.contacts,
            rep.peaks,
            rep.neighbour_rebuilds
        );
    }
}

/// The bulk bin on two threads with its apples numbered by layer (the order of placement)
/// against by column (the preset's [`Numbering::Columns`]): both worlds are settled, then
/// stepped in alternating blocks of 250 steps, so that a change in the machine's speed during
/// the measurement (a shared machine) falls on both alike. `--numbering-steps N` sets the
/// timed steps of each (default 10,000).
fn numbering_ab(args: &[String]) {
    let timed: u64 = arg_value(args, "--numbering-steps").unwrap_or(10_000);
    let numberings = [Numbering::Layers, Numbering::Columns];
    let mut worlds = numberings.map(|numbering| {
        let mut s = preset("bulk_bin").expect("bulk_bin preset");
        s.apples.random.as_mut().expect("random fill").numbering = numbering;
        let apples = initial_apples(&s).expect("fill");
        let mut w = World::new(&s, &apples);
        w.set_threads(Some(2)).expect("pool");
        w.parallel_min_apples = 0;
        settled(w, 20_000)
    });
    let r0 = worlds.each_ref().map(|w| w.rebuilds);
    let walls = interleave(&mut worlds, 250, timed, wall_clock(), |_, _| {});
    for (k, w) in worlds.iter().enumerate() {
        println!(
            "bulk_bin numbered by {:?}, 2 threads: {timed} steps in {:.2} s wall, {:.0} steps/s \
             -> {:.0} s per 10 simulated minutes; {} open contacts, {} rebuilds",
            numberings[k],
            walls[k],
            timed as f64 / walls[k],
            6.0e6 * walls[k] / timed as f64,
            w.open_contact_count(),
            w.rebuilds - r0[k]
        );
    }
    println!("columns / layers wall time: {:.3}", walls[1] / walls[0]);
}

/// Step `worlds` in alternating blocks of `block` steps (the last block shorter) until each
/// has taken `total`, so that a change in the machine's speed during the measurement (a shared
/// machine) falls on all alike; `after_block(k, world)` is called after each block of world
/// `k`. Returns the time of each world's blocks on `clock` (s).
fn interleave(
    worlds: &mut [World],
    block: u64,
    total: u64,
    clock: impl Fn() -> f64,
    mut after_block: impl FnMut(usize, &World),
) -> Vec<f64> {
    let mut times = vec![0.0; worlds.len()];
    let mut done = 0;
    while done < total {
        let steps = block.min(total - done);
        for (k, w) in worlds.iter_mut().enumerate() {
            let t0 = clock();
            advance(w, steps);
            times[k] += clock() - t0;
            after_block(k, w);
        }
        done += steps;
    }
    times
}

/// A wall clock for [`interleave`]: seconds since its creation.
fn wall_clock() -> impl Fn() -> f64 {
    let t0 = Instant::now();
    move || t0.elapsed().as_secs_f64()
}

/// Settle as `run::run` does ([`SettleCriterion`]), then start the drive. Returns the world at
/// the drive's start.
fn settled_like_run(mut w: World, s: &Scenario) -> World {
    let mut criterion = SettleCriterion::new(&s.time.settling, s.time.dt_s, w.len());
    loop {
        advance(&mut w, 1);
        if criterion.after_step(&w).is_some() {
            break;
        }
    }
    w.settling = false;
    w.drive.start_s = w.time_s;
    w
}

/// Step `w` `steps` times, discarding events: in calls of [`World::step_many`] of up to 400
/// steps (a state message's worth at 25 Hz and dt = 1e-4 s), as a run does while shaking.
fn advance(w: &mut World, steps: u64) {
    let mut left = steps;
    while left > 0 {
        let k = left.min(400);
        w.step_many(k).expect("stable");
        w.events.clear();
        left -= k;
    }
}

/// The bulk bin on two threads over three windows of its run, stepped in alternating blocks of
/// one drive period (2,500 steps) so that the machine's changes of speed fall on all alike:
/// (a) the step bench's window (2 s of settling, then from the end of the 1 s ramp), (b) the
/// same settling but from 3 s after the drive's start, and (c) settled as `run::run` settles,
/// from 3 s after the drive's start: the window of the CLI measurements (`--duration-s 6`
/// minus `--duration-s 3`). Each window starts at the same drive phase. `--windows-periods P`
/// sets the periods timed in each (default 12, i.e. 3 simulated seconds).
fn windows_ab(args: &[String]) {
    let periods: u64 = arg_value(args, "--windows-periods").unwrap_or(12);
    let s = preset("bulk_bin").expect("bulk_bin preset");
    let apples = initial_apples(&s).expect("fill");
    let period = (1.0 / (4.0 * s.time.dt_s)).round() as u64;
    let fresh = || {
        let mut w = World::new(&s, &apples);
        w.set_threads(Some(2)).expect("pool");
        w.parallel_min_apples = 0;
        w
    };
    let bench = settled(fresh(), 20_000);
    let mut later = bench.clone();
    advance(&mut later, 20_000);
    let mut cli = settled_like_run(fresh(), &s);
    let cli_settled_s = cli.drive.start_s;
    advance(&mut cli, 30_000);
    let whats = [
        "(a) bench: 2 s settling, from 1 s after the drive start",
        "(b) 2 s settling, from 3 s after the drive start",
        "(c) settled as run() does, from 3 s after the drive start",
    ];
    let mut worlds = [bench, later, cli];
    let r0 = worlds.each_ref().map(|w| w.rebuilds);
    let mut contacts = [0u64; 3];
    let walls = interleave(
        &mut worlds,
        period,
        periods * period,
        wall_clock(),
        |k, w| contacts[k] += w.open_contact_count() as u64,
    );
    println!(
        "run() settled the bin in {cli_settled_s:.3} s; {periods} periods of {period} steps each:"
    );
    for (k, w) in worlds.iter().enumerate() {
        println!(
            "{}: {:.2} s wall ({:.3} of (a)), {:.0} s per 10 simulated minutes, \
             {} rebuilds, {:.0} open contacts at the period ends on average",
            whats[k],
            walls[k],
            walls[k] / walls[0],
            6.0e6 * walls[k] / (periods * period) as f64,
            w.rebuilds - r0[k],
            contacts[k] as f64 / periods as f64
        );
    }
}

/// The `bulk_bin` preset, its drive period in steps, and a world of it on two threads (the
/// parallel step forced on), settled as `run::run` settles, at the drive's start.
fn settled_bulk_bin() -> (Scenario, u64, World) {
    let s = preset("bulk_bin").expect("bulk_bin preset");
    let apples = initial_apples(&s).expect("fill");
    let period = (1.0 / (4.0 * s.time.dt_s)).round() as u64;
    let mut w = World::new(&s, &apples);
    w.set_threads(Some(2)).expect("pool");
    w.parallel_min_apples = 0;
    let w = settled_like_run(w, &s);
    (s, period, w)
}

/// The parallel step one step per call ([`World::step`]: a rayon scope per step) against up to
/// 400 steps per call ([`World::step_many`], as a run steps: a scope from neighbour-list
/// rebuild to rebuild) on the bulk bin on two threads, settled as `run::run` settles and shaken
/// for 3 s: one world, cloned, the two clones stepped in alternating blocks of one drive period
/// (so that the machine's changes of speed fall on both alike), their wall times compared and
/// their final states checked bit for bit. `--batch-periods P` sets the periods timed (default
/// 12, i.e. 3 simulated seconds).
fn batch_ab(args: &[String]) {
    let periods: u64 = arg_value(args, "--batch-periods").unwrap_or(12);
    let (_, period, mut w) = settled_bulk_bin();
    advance(&mut w, 30_000);
    let mut worlds = [w.clone(), w];
    let clock = wall_clock();
    let mut walls = [0.0; 2];
    let total = periods * period;
    let mut done = 0;
    while done < total {
        let k = period.min(total - done);
        let t0 = clock();
        for _ in 0..k {
            worlds[0].step().expect("stable");
            worlds[0].events.clear();
        }
        walls[0] += clock() - t0;
        let t0 = clock();
        advance(&mut worlds[1], k);
        walls[1] += clock() - t0;
        done += k;
    }
    let [a, b] = &worlds;
    assert!(
        a.pos == b.pos && a.vel == b.vel && a.omega == b.omega && a.quat == b.quat,
        "batching the steps changed the trajectory"
    );
    for (wall, name) in walls
        .iter()
        .zip(["one step per call", "up to 400 steps per call"])
    {
        println!(
            "bulk bin, 2 threads, {name}: {total} steps in {wall:.2} s wall, {:.1} us per step",
            wall * 1e6 / total as f64
        );
    }
    println!(
        "bulk bin, 2 threads: many / one step per call, wall time {:.3} (final states \
         bit-identical; {} rebuilds in each)",
        walls[1] / walls[0],
        a.rebuilds
    );
}

/// What a switch between the parallel step and the serial one costs, as the log writer's turns
/// switch (`fruitdem_sim::run::WriterTurns`): on the bulk bin on two threads, settled as
/// `run::run` settles and shaken for 3 s, `--switch-cycles C` cycles (default 200) of 350
/// parallel steps ([`World::step_many`]) and two slices of 50 serial steps
/// ([`World::step_many_serial`], a turn's slice). Each cycle times the first 50 parallel steps
/// after the serial slices against the other 300, and the first serial slice against the
/// second: the first of each kind pays the switch (the contacts moved between one chunk and
/// two, buffers and caches). Prints µs per step of the four and the switch's extra time per
/// cycle, i.e. per turn of the writer.
fn switch_cost(args: &[String]) {
    let cycles: u64 = arg_value(args, "--switch-cycles").unwrap_or(200);
    let (_, _, mut w) = settled_bulk_bin();
    advance(&mut w, 30_000);
    let clock = wall_clock();
    // Seconds in: the first 50 parallel steps, the other 300, the first serial slice, the second.
    let mut t = [0.0f64; 4];
    let mut timed = |w: &mut World, i: usize, serial: bool, k: u64| {
        let t0 = clock();
        if serial {
            w.step_many_serial(k).expect("stable");
        } else {
            w.step_many(k).expect("stable");
        }
        t[i] += clock() - t0;
        w.events.clear();
    };
    for _ in 0..cycles {
        timed(&mut w, 0, false, 50);
        for _ in 0..6 {
            timed(&mut w, 1, false, 50);
        }
        timed(&mut w, 2, true, 50);
        timed(&mut w, 3, true, 50);
    }
    let per_step = |i: usize, steps: u64| 1e6 * t[i] / (cycles * steps) as f64;
    let (p1, p2, s1, s2) = (
        per_step(0, 50),
        per_step(1, 300),
        per_step(2, 50),
        per_step(3, 50),
    );
    println!(
        "bulk bin, switches between two threads and one ({cycles} cycles of 350 parallel and \
         100 serial steps): parallel {p1:.1} us per step in the 50 after a switch, {p2:.1} in \
         the other 300; serial {s1:.1} us per step in the 50 after a switch, {s2:.1} in the next 50"
    );
    println!(
        "bulk bin: a turn's two switches cost {:.3} ms ({:.3} ms back to two threads, {:.3} ms \
         to one)",
        50e-3 * ((p1 - p2) + (s1 - s2)),
        50e-3 * (p1 - p2),
        50e-3 * (s1 - s2)
    );
}

/// The neighbour-list build ([`NeighbourList::build_on`], what a rebuild of the step spends
/// most of its time in) on the bulk bin's positions, settled as `run::run` settles and shaken
/// for 3 s, then at `--nlist-states K` states (default 8) a quarter drive period apart: at each
/// state `--nlist-builds B` builds (default 200) on one thread and as many on two, alternated
/// in blocks of 10. Prints µs per build of each and the list's length. Every list is checked
/// against the first one built at its state.
///
/// [`NeighbourList::build_on`]: fruitdem_sim::physics::grid::NeighbourList::build_on
fn nlist_cost(args: &[String]) {
    use fruitdem_sim::physics::grid::NeighbourList;
    let states: u64 = arg_value(args, "--nlist-states").unwrap_or(8);
    let builds: u64 = arg_value(args, "--nlist-builds").unwrap_or(200);
    let (_, period, mut w) = settled_bulk_bin();
    advance(&mut w, 30_000);
    let pool = w.thread_pool().expect("a pool of two threads");
    let skin = w.settings().skin_m;
    let clock = wall_clock();
    // Each build's wall time, of one thread and of two.
    let (mut t1, mut t2, mut pairs) = (Vec::new(), Vec::new(), 0usize);
    for _ in 0..states {
        advance(&mut w, period / 4);
        let mut reference = NeighbourList::default();
        reference.build(&w.pos, &w.radius, skin);
        pairs += reference.list.len();
        let mut nl = NeighbourList::default();
        for _ in 0..builds / 10 {
            for two in [false, true] {
                let p = two.then_some((&*pool, 2));
                for _ in 0..10 {
                    let t0 = clock();
                    nl.build_on(&w.pos, &w.radius, skin, p);
                    let dt = clock() - t0;
                    if two { &mut t2 } else { &mut t1 }.push(1e6 * dt);
                }
                assert!(
                    nl.start == reference.start && nl.list == reference.list,
                    "a build differs from the first at this state"
                );
            }
        }
    }
    let stats = |t: &mut Vec<f64>| {
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        t.sort_by(f64::total_cmp);
        (mean, t[t.len() / 2])
    };
    let ((m1, q1), (m2, q2)) = (stats(&mut t1), stats(&mut t2));
    println!(
        "bulk bin ({} apples), neighbour-list build over {states} states ({:.0} pairs on \
         average, skin {:.2} mm): one thread {m1:.1} us per build (median {q1:.1}), two \
         threads {m2:.1} us (median {q2:.1})",
        w.len(),
        pairs as f64 / states as f64,
        skin * 1e3,
    );
}

/// One thread (the serial step) against two (the parallel step) on the bulk bin, settled as
/// `run::run` settles, at several times after the drive's start (`--speedup-at S1,S2,...`,
/// default 3,30,60 s): the world is shaken on two threads up to each time, cloned into a
/// one-thread and a two-thread world, and the two stepped in alternating blocks of one drive
/// period (so that the machine's changes of speed fall on both alike), `--speedup-periods P`
/// periods in all (default 8); their wall times are compared and their final states checked bit
/// for bit. The gain of the second thread shrinks as the bed mixes and more neighbour pairs
/// cross between the two threads' ranges of apples (BENCHMARKS.md (d) Session 13).
fn speedup_ab(args: &[String]) {
    let periods: u64 = arg_value(args, "--speedup-periods").unwrap_or(8);
    let at: Vec<f64> = arg_value::<String>(args, "--speedup-at")
        .map(|t| {
            t.split(',')
                .map(|x| {
                    x.trim()
                        .parse()
                        .expect("--speedup-at: seconds, comma-separated")
                })
                .collect()
        })
        .unwrap_or_else(|| vec![3.0, 30.0, 60.0]);
    let (s, period, mut w) = settled_bulk_bin();
    let start_s = w.drive.start_s;
    for t in at {
        let target = start_s + t;
        let steps = ((target - w.time_s) / s.time.dt_s).round().max(0.0) as u64;
        advance(&mut w, steps);
        let mut worlds = [w.clone(), w.clone()];
        worlds[0].set_threads(Some(1)).expect("pool");
        let walls = interleave(
            &mut worlds,
            period,
            periods * period,
            wall_clock(),
            |_, _| {},
        );
        let [a, b] = &worlds;
        assert!(
            a.pos == b.pos && a.vel == b.vel && a.omega == b.omega,
            "one and two threads differ"
        );
        println!(
            "bulk bin {t:.0} s after the drive's start, {periods} periods: 1 thread {:.2} s, \
             2 threads {:.2} s wall; speed-up {:.3} (final states bit-identical; {} open \
             contacts; core-to-core round trip after it {:.0} ns)",
            walls[0],
            walls[1],
            walls[0] / walls[1],
            b.open_contact_count(),
            core_round_trip_ns()
        );
    }
}

/// The serial step's AVX2 clone against its baseline x86-64 code ([`World::set_avx2`]) on the
/// 83-apple box: one settled world, cloned, the two clones stepped in alternating blocks of
/// 1,000 steps (so that the machine's changes of speed fall on both alike), their CPU times
/// compared and their final states checked bit for bit. `--avx2-steps N` sets the timed steps
/// of each (default 200,000).
fn avx2_ab(args: &[String]) {
    if !fruitdem_sim::physics::world::cpu_has_avx2() {
        println!(
            "avx2: this CPU lacks {}, nothing to compare",
            fruitdem_sim::physics::world::AVX2_FEATURES
        );
        return;
    }
    let timed: u64 = arg_value(args, "--avx2-steps").unwrap_or(200_000);
    let s = scenario(83, 0.0);
    let w = settled(World::new(&s, &initial_apples(&s).expect("fill")), 20_000);
    let mut worlds = [false, true].map(|on| {
        let mut w = w.clone();
        w.parallel_min_apples = usize::MAX;
        assert_eq!(w.set_avx2(on), on);
        w
    });
    let cpus = interleave(&mut worlds, 1_000, timed, || cpu_s(false), |_, _| {});
    let [a, b] = &worlds;
    assert!(
        a.pos == b.pos && a.vel == b.vel && a.omega == b.omega,
        "the AVX2 clone changed the trajectory"
    );
    for ((w, cpu), name) in worlds
        .iter()
        .zip(cpus.iter())
        .zip(["baseline x86-64", "AVX2 clone"])
    {
        println!(
            "83 apples, serial step, {name}: {timed} steps in {cpu:.3} s cpu, {:.3} us per \
             step, {} open contacts",
            cpu * 1e6 / timed as f64,
            w.open_contact_count()
        );
    }
    println!(
        "83 apples, serial step: AVX2 / baseline cpu time {:.3} (final states bit-identical)",
        cpus[1] / cpus[0]
    );
}
