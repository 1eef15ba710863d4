//! Drives a scenario: placement, settling, shaking, into an [`EventSink`].
//!
//! Phases:
//! 1. **Placement.** A random fill (`apples.random`) is placed by [`crate::physics::fill`]; explicit
//!    apples are placed as given.
//! 2. **Settling** (only for a random fill) **(ours)**: the box is at rest; apples fall in and come
//!    to rest. Settling ends at the first step where t ≥ `min_time_s` and the mean kinetic energy
//!    per apple has stayed below `kinetic_energy_per_apple_j` for `still_for_s`, or at
//!    `max_time_s` at the latest (then the run continues and [`RunReport::settling_timed_out`]
//!    says so). Contacts that begin, and peaks that occur, during settling carry `settling = true`.
//!    With explicit apples there is no settling: the shaking phase (or the plain run, when the
//!    drive is `none`) starts at t = 0, so that a drop test is not swallowed by settling.
//! 3. **Shaking**: `ShakingStarted` is sent, the drive starts with t₀ = that time (amplitude ramped
//!    up as described in [`crate::physics::drive`]), and the run lasts `duration_s` more.
//!
//! Messages: `RunInfo` first; contact events as they happen (in a deterministic order; a
//! `ContactPeak` is sent when the hysteresis confirms it, so its `time_s`, the time of the
//! maximum, can be earlier than that of the message sent just before it);
//! `AppleStates` at t = 0, every round(1/(state_rate_hz·dt)) steps and at the last step; at the
//! end every open
//! contact gets its `ContactEnd` with `open_at_end = true`, then `RunSummary`. `RunSummary`
//! carries `wall_time_s = 0` and `channel_blocked_s = 0` so that logs are byte-identical between
//! runs; the real wall time is in [`RunReport::wall_time_s`].
use crate::physics::fill;
use crate::physics::world::{wall_to_proto, World};
use crate::scenario::{DriveConfig, Scenario, SettlingConfig, SideMode};
use crate::sink::{EventSink, LogMessage, SinkError};
use fruitdem_schemas::v1;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Progress of a running simulation, passed to [`RunControl::progress`].
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Current simulated time (s), settling included.
    pub time_s: f64,
    /// Total planned simulated time (s): while settling, the settling's longest allowed time
    /// plus the shaking; after it, the time the settling took plus the shaking.
    pub total_s: f64,
    /// Whether the run is still settling.
    pub settling: bool,
}

/// How the caller steers a run.
#[derive(Default)]
pub struct RunControl {
    /// Set (e.g. from a SIGINT handler) to stop at the next step; the run then ends normally
    /// with `RunSummary.interrupted = true`.
    pub interrupt: Arc<AtomicBool>,
    /// Called every few thousand steps with the progress.
    pub progress: Option<Box<dyn FnMut(Progress) + Send>>,
}

/// Scenario-independent settings of how a run computes (not recorded in the log: they do not
/// change any result).
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    /// Threads of the parallel contact-law pass (`None`: the current rayon pool, by default one
    /// per core). The CLI flag `--threads N` maps here.
    pub threads: Option<usize>,
    /// Apple count from which that pass runs in parallel (see
    /// [`crate::physics::World::parallel_min_apples`]).
    pub parallel_min_apples: usize,
    /// Use the AVX2 clone of the serial step, and the parallel step's contact laws in AVX2
    /// registers, where the CPU has AVX2 (default `true`; see
    /// [`crate::physics::World::set_avx2`]; the same bits either way). The CLI flag
    /// `--no-avx2` sets it to `false`.
    pub avx2: bool,
    /// When the parallel step takes turns with the log writer thread (default
    /// [`WriterTurns::Auto`]). The CLI flag `--writer-turns` maps here.
    pub writer_turns: WriterTurns,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            threads: None,
            parallel_min_apples: crate::physics::world::DEFAULT_PARALLEL_MIN_APPLES,
            avx2: true,
            writer_turns: WriterTurns::Auto,
        }
    }
}

/// When the parallel step and the log writer take turns with the cores **(ours)**.
///
/// The parallel step's threads wait for each other at barriers several times per step, so
/// when the writer thread takes the core of one of them the other one waits too: on two
/// cores each second of writer CPU cost about a second of both cores (BENCHMARKS.md (d)
/// Session 22). With turns, the writer waits while the step runs on all its threads and the
/// messages pile up in the channel; once the channel is three-quarters full (see
/// `crate::log::TURN_HIGH_SLOTS_PER_8`), [`EventSink::wants_core`] says so, and the next
/// steps run on one thread, in slices of [`TURN_SLICE_STEPS`], while the writer works on
/// the freed core, until it has brought the channel down to three-eighths. So both cores
/// stay busy. On the two-core machine, 60 s of the bulk bin with the default v1 log took
/// 53.5 and 54.0 s with turns, 71.2 and 73.7 s without (BENCHMARKS.md (d) Session 26). The
/// messages and the log's bytes are the same either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WriterTurns {
    /// Turns when the step runs in parallel on as many threads as the machine has cores
    /// (`std::thread::available_parallelism`) or more, leaving none to the writer.
    #[default]
    Auto,
    /// Turns whenever the step runs in parallel.
    On,
    /// No turns: the writer takes each batch as it comes, on whatever core the system gives
    /// it.
    Off,
}

impl WriterTurns {
    /// Whether a run whose step runs in parallel (`parallel`) on `threads` threads, on a
    /// machine with `cores` cores, takes turns.
    pub fn applies(self, parallel: bool, threads: usize, cores: usize) -> bool {
        match self {
            WriterTurns::Auto => parallel && threads >= cores,
            WriterTurns::On => parallel,
            WriterTurns::Off => false,
        }
    }
}

/// The machine's cores (as the standard library counts them: affinity and cgroup quotas
/// included), at least 1: what [`WriterTurns::Auto`] and the CLI's default thread counts
/// compare with.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Steps per call of [`World::step_many_serial`] while the writer has its turn **(ours)**:
/// 50 steps of the 2,000-apple bulk bin take about 4 ms on one thread, so the step takes
/// back both cores soon after the writer has caught up (with whole state intervals of 400
/// steps the step stayed on one thread a third longer than the writer worked, BENCHMARKS.md
/// (d) Session 26).
pub const TURN_SLICE_STEPS: u64 = 50;

/// What a finished run reports.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// Steps taken (settling included).
    pub steps: u64,
    /// Contacts that began.
    pub contacts: u64,
    /// Peaks emitted.
    pub peaks: u64,
    /// Simulated end time (s).
    pub end_time_s: f64,
    /// Simulated time at which shaking started, if it did (s).
    pub shaking_start_s: Option<f64>,
    /// Whether the run stopped on interrupt.
    pub interrupted: bool,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Settling reached `max_time_s` without meeting the stillness criterion.
    pub settling_timed_out: bool,
    /// Contacts still open at the end.
    pub open_contacts: u64,
    /// Neighbour-list rebuilds.
    pub neighbour_rebuilds: u64,
    /// Renumberings of the apples among the step's indices that changed their order
    /// ([`crate::scenario::ApplesConfig::reorder_every_s`]).
    pub reorders: u64,
    /// Steps run on one thread while the log writer had its turn ([`WriterTurns`]).
    pub writer_turn_steps: u64,
    /// Wall time of the shaking's steps on the parallel step, by kind: what the writer's
    /// turns cost the run ([`StepTimes::turn_cost_s`]).
    pub shaking_step_times: StepTimes,
}

/// Wall time of the steps of a run's shaking phase that ran on the parallel step, split into
/// the steps run on one thread in the log writer's turns ([`WriterTurns`]) and those run in
/// parallel between them. The host's speed drifts from minute to minute, so the cost of the
/// turns is measured within the run, not against another run: each step in a turn took
/// (time per turn step − time per parallel step) longer than it would have in parallel.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimes {
    /// Steps run in parallel, outside the writer's turns.
    pub parallel_steps: u64,
    /// Their wall time (s).
    pub parallel_s: f64,
    /// Steps run on one thread in the writer's turns.
    pub turn_steps: u64,
    /// Their wall time (s).
    pub turn_s: f64,
}

impl StepTimes {
    /// Wall time per parallel step (s); `None` without parallel steps. Runs of the same
    /// scenario compare by it when the host's speed drifts between them (a `--no-log` run has
    /// no turns, so no [`StepTimes::turn_cost_s`]).
    pub fn parallel_step_s(&self) -> Option<f64> {
        (self.parallel_steps > 0).then(|| self.parallel_s / self.parallel_steps as f64)
    }

    /// Wall time per step (s) of the steps in turns and of the parallel steps; `None`
    /// without steps of both kinds to compare.
    pub fn per_step_s(&self) -> Option<(f64, f64)> {
        let parallel = self.parallel_step_s()?;
        (self.turn_steps > 0).then(|| (self.turn_s / self.turn_steps as f64, parallel))
    }

    /// What the turns cost (s): `turn_steps` × (time per turn step − time per parallel
    /// step). `None` without steps of both kinds to compare.
    pub fn turn_cost_s(&self) -> Option<f64> {
        let (turn, parallel) = self.per_step_s()?;
        Some(self.turn_steps as f64 * (turn - parallel))
    }

    /// [`StepTimes::turn_cost_s`] as a fraction of the time all these steps would have taken
    /// in parallel.
    pub fn turn_cost_fraction(&self) -> Option<f64> {
        let (_, parallel) = self.per_step_s()?;
        let all = (self.turn_steps + self.parallel_steps) as f64 * parallel;
        if all > 0.0 {
            Some(self.turn_cost_s()? / all)
        } else {
            None
        }
    }
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Non-finite values or excessive overlap; the message says what to change.
    #[error("simulation became unstable at t = {time_s:.6} s: {what}. {fix}")]
    Unstable {
        /// Simulated time (s).
        time_s: f64,
        /// What was observed.
        what: String,
        /// What to change.
        fix: String,
    },
    /// The sink (log writer) failed.
    #[error(transparent)]
    Sink(#[from] SinkError),
    /// The scenario cannot be set up (e.g. the box cannot hold one apple); names the key.
    #[error("cannot set up the scenario: {0}")]
    Setup(String),
}

/// Steps between two progress callbacks.
pub const PROGRESS_EVERY_STEPS: u64 = 10_000;

/// The most steps taken in one call of [`World::step_many`] while shaking **(ours)**: the
/// messages of those steps wait in the world until the call returns, so this bounds them
/// (and the time between two looks at the interrupt flag) whatever `time.state_rate_hz` is.
pub const MAX_STEPS_PER_CALL: u64 = 1_000;

/// Place the apples of a scenario (random fill from the seed, or explicit).
pub fn initial_apples(scenario: &Scenario) -> Result<Vec<crate::physics::AppleInit>, SimError> {
    match &scenario.apples.random {
        Some(r) => {
            fill::random_fill(r, &scenario.container, scenario.seed).map_err(SimError::Setup)
        }
        None => Ok(fill::explicit(&scenario.apples.explicit)),
    }
}

/// Reject settings the simulator cannot run (the scenario validator should catch them first;
/// this keeps `run` from looping or panicking on unvalidated input).
fn check_supported(s: &Scenario) -> Result<(), SimError> {
    let t = &s.time;
    if !(t.dt_s.is_finite() && t.dt_s > 0.0) {
        return Err(SimError::Setup(format!(
            "time.dt_s = {} must be a positive number of seconds (default 1e-4)",
            t.dt_s
        )));
    }
    if !(t.duration_s.is_finite() && t.duration_s >= 0.0) {
        return Err(SimError::Setup(format!(
            "time.duration_s = {} must be a non-negative number of seconds",
            t.duration_s
        )));
    }
    if !(t.state_rate_hz.is_finite() && t.state_rate_hz > 0.0) {
        return Err(SimError::Setup(format!(
            "time.state_rate_hz = {} must be positive (default 25)",
            t.state_rate_hz
        )));
    }
    if let Err(e) = crate::physics::materials::resolve(s) {
        return Err(SimError::Setup(e.to_string()));
    }
    if let DriveConfig::Sine { axis, .. } = &s.drive {
        if axis != "z" {
            return Err(SimError::Setup(format!(
                "drive.axis = {axis:?}: only \"z\" is implemented so far; use \"z\""
            )));
        }
    }
    if s.apples.random.is_some() && !s.apples.explicit.is_empty() {
        return Err(SimError::Setup(
            "apples: give either apples.random or apples.explicit, not both".into(),
        ));
    }
    Ok(())
}

/// One-line summary of the physics options in force (RunInfo.physics_summary): the normal law
/// (with the Thornton yield pressure and damping), restitution-derived damping per pair kind,
/// friction, rolling and twisting resistance, and the material of every wall.
pub fn physics_summary(s: &Scenario) -> String {
    use crate::physics::materials::{self, wall_key};
    use crate::scenario::{NormalModel, RestitutionSpec, RollingModel, WallName};
    let c = &s.contact;
    let side = match c.side {
        SideMode::Average => "average",
        SideMode::Red => "red",
        SideMode::Green => "green",
        SideMode::BlushHemisphere => "blush_hemisphere",
    };
    let rolling = if c.rolling_resistance > 0.0 {
        match c.rolling_model {
            RollingModel::ConstantTorque => format!(
                "constant-torque rolling resistance mu_r={}",
                c.rolling_resistance
            ),
            RollingModel::Epsd => format!(
                "EPSD rolling resistance (Ai et al. 2011 type C) mu_r={} eta_r={}",
                c.rolling_resistance, c.rolling_damping_ratio
            ),
        }
    } else {
        "rolling resistance off".to_string()
    };
    let twisting = if c.twisting_resistance > 0.0 {
        format!("twisting mu_t={}", c.twisting_resistance)
    } else {
        "twisting resistance off".to_string()
    };
    let normal = match c.normal_model {
        NormalModel::KuwabaraKono => "Kuwabara-Kono normal".to_string(),
        NormalModel::ThorntonPlastic => format!(
            "Thornton 1997 elastic-plastic normal p_y={} Pa (viscous damping {})",
            c.plastic.yield_pressure_pa,
            if c.plastic.viscous_damping {
                "on"
            } else {
                "off"
            }
        ),
    };
    let e = |r: &Option<RestitutionSpec>| match r {
        Some(r) => format!("e={} at {} m/s", r.coefficient, r.reference_speed_m_per_s),
        None => "regression".to_string(),
    };
    let walls: Vec<String> = WallName::ALL
        .iter()
        .filter(|w| s.container.walls.contains(w))
        .map(|w| {
            let name = materials::wall_material_name(s, *w);
            let extra = match materials::material(c, name) {
                Ok(Some(m)) => {
                    let damping = match &m.restitution {
                        Some(r) => format!(
                            "restitution e={} at {} m/s",
                            r.coefficient, r.reference_speed_m_per_s
                        ),
                        None => format!("A={} s", m.damping_time_s),
                    };
                    format!(
                        "(E={} Pa nu={} mu={} {damping})",
                        m.youngs_modulus_pa, m.poisson_ratio, m.friction
                    )
                }
                _ => String::new(),
            };
            format!("{}={name}{extra}", wall_key(*w))
        })
        .collect();
    format!(
        "{normal} (side {side}, v0 clamp {}-{} m/s, k,c fixed at onset), Hertz \
         apple-apple conversion, damping apple-apple {}, apple-rigid wall {}, Cundall-Strack \
         friction mu_aa={} mu_aw={} nu={}, {rolling}, {twisting}, walls [{}], velocity Verlet \
         with predicted-velocity damping, dt={} s",
        c.impact_speed_clamp_m_per_s[0],
        c.impact_speed_clamp_m_per_s[1],
        e(&c.restitution_apple_apple),
        e(&c.restitution_apple_wall),
        c.friction_apple_apple,
        c.friction_apple_wall,
        c.poisson_ratio,
        walls.join(", "),
        s.time.dt_s
    )
}

fn states(world: &World) -> LogMessage {
    let mut positions = Vec::with_capacity(3 * world.len());
    let mut orientations = Vec::with_capacity(4 * world.len());
    // In the order of the ids, whatever the step's order (World::ids).
    for id in 0..world.len() as u32 {
        let i = world.index_of(id);
        let p = world.pos[i];
        let q = world.quat[i];
        positions.extend_from_slice(&[p.x as f32, p.y as f32, p.z as f32]);
        orientations.extend_from_slice(&[q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
    }
    LogMessage::State(v1::AppleStates {
        time_s: world.time_s,
        positions_m: positions,
        orientations,
        box_z_m: world.box_pose.z_m,
        box_velocity_z_m_per_s: world.box_pose.v_m_per_s,
        kinetic_energy_j: world.kinetic_energy_j(),
    })
}

fn drain(world: &mut World, sink: &mut dyn EventSink) -> Result<(), SinkError> {
    for m in world.events.drain(..) {
        sink.send(m)?;
    }
    Ok(())
}

/// Run `scenario` (already validated) to the end, sending every message to `sink`.
/// `scenario_toml` is the resolved scenario text recorded in RunInfo.
/// On [`SimError::Unstable`] a RunSummary carrying the error is still sent before returning.
pub fn run(
    scenario: &Scenario,
    scenario_toml: &str,
    sink: &mut dyn EventSink,
    control: &mut RunControl,
) -> Result<RunReport, SimError> {
    run_with_options(
        scenario,
        scenario_toml,
        sink,
        control,
        &RunOptions::default(),
    )
}

/// [`run`] with explicit [`RunOptions`] (thread count, parallel threshold); the messages are
/// the same bytes whatever the options.
pub fn run_with_options(
    scenario: &Scenario,
    scenario_toml: &str,
    sink: &mut dyn EventSink,
    control: &mut RunControl,
    options: &RunOptions,
) -> Result<RunReport, SimError> {
    let wall = Instant::now();
    check_supported(scenario)?;
    let apples = initial_apples(scenario)?;
    let mut world = World::new(scenario, &apples);
    world.parallel_min_apples = options.parallel_min_apples;
    world.set_avx2(options.avx2);
    world
        .set_threads(options.threads)
        .map_err(|e| SimError::Setup(format!("cannot start {:?} threads: {e}", options.threads)))?;
    sink.take_turns(options.writer_turns.applies(
        world.steps_in_parallel(),
        world.threads(),
        cores(),
    ));
    let settle = scenario.apples.random.is_some();
    let st = &scenario.time.settling;
    let dt = scenario.time.dt_s;
    let state_every = ((1.0 / (scenario.time.state_rate_hz * dt)).round() as u64).max(1);
    let shaking_steps = (scenario.time.duration_s / dt).round().max(0.0) as u64;

    sink.send(LogMessage::RunInfo(v1::RunInfo {
        schema_version: v1::SCHEMA_VERSION,
        program_name: env!("CARGO_PKG_NAME").to_string(),
        program_version: env!("CARGO_PKG_VERSION").to_string(),
        scenario_toml: scenario_toml.to_string(),
        seed: scenario.seed,
        dt_s: dt,
        shaking_start_s: if settle { -1.0 } else { 0.0 },
        shaking_duration_s: scenario.time.duration_s,
        apples: (0..world.len() as u32)
            .map(|id| {
                let i = world.index_of(id);
                v1::Apple {
                    id,
                    radius_m: world.radius[i],
                    mass_kg: world.mass[i],
                    moment_of_inertia_kg_m2: world.inertia[i],
                }
            })
            .collect(),
        r#box: Some(v1::BoxGeometry {
            length_x_m: scenario.container.length_x_m,
            width_y_m: scenario.container.width_y_m,
            height_z_m: scenario.container.height_z_m,
            walls: crate::scenario::WallName::ALL
                .iter()
                .filter(|w| scenario.container.walls.contains(w))
                .map(|w| wall_to_proto(*w) as i32)
                .collect(),
        }),
        state_rate_hz: scenario.time.state_rate_hz,
        physics_summary: physics_summary(scenario),
        scenario_name: scenario.name.clone(),
    }))?;
    sink.send(states(&world))?;

    let mut report = RunReport::default();
    let total_s = if settle { st.max_time_s } else { 0.0 } + scenario.time.duration_s;
    let interrupt = control.interrupt.clone();
    let mut interrupted = false;
    let mut failure: Option<SimError> = None;

    // Settling.
    world.settling = settle;
    let mut settling = SettleCriterion::new(st, dt, world.len());
    let mut shaking_start: Option<f64> = None;
    let mut phase_steps_left = shaking_steps;
    if !settle {
        shaking_start = Some(0.0);
        start_shaking(&mut world, scenario, sink)?;
    }
    loop {
        if interrupt.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        // While shaking, the steps up to the next state message or progress report (at most
        // `MAX_STEPS_PER_CALL`) go in one call (the same bytes as one step at a time; the
        // parallel step then keeps its threads from step to step); while settling, the
        // criterion looks at every step.
        let mut batch = 1;
        let writer_turn = sink.wants_core();
        if shaking_start.is_some() {
            if phase_steps_left == 0 {
                break;
            }
            let to_state = state_every - world.steps % state_every;
            let to_progress = PROGRESS_EVERY_STEPS - world.steps % PROGRESS_EVERY_STEPS;
            batch = phase_steps_left
                .min(to_state)
                .min(to_progress)
                .min(MAX_STEPS_PER_CALL)
                .min(if writer_turn {
                    TURN_SLICE_STEPS
                } else {
                    u64::MAX
                });
            phase_steps_left -= batch;
        }
        // Only the shaking's steps on the parallel step are timed by kind (two clock readings
        // per call of up to `MAX_STEPS_PER_CALL` steps, or `TURN_SLICE_STEPS` in a turn).
        let timed = (shaking_start.is_some() && world.steps_in_parallel()).then(Instant::now);
        let res = if writer_turn {
            report.writer_turn_steps += batch;
            world.step_many_serial(batch)
        } else {
            world.step_many(batch)
        };
        if let Some(t0) = timed {
            let (s, t) = (t0.elapsed().as_secs_f64(), &mut report.shaking_step_times);
            if writer_turn {
                t.turn_steps += batch;
                t.turn_s += s;
            } else {
                t.parallel_steps += batch;
                t.parallel_s += s;
            }
        }
        drain(&mut world, sink)?;
        if let Err(e) = res {
            failure = Some(SimError::Unstable {
                time_s: world.time_s,
                what: e.what,
                fix: format!(
                    "Use a smaller time step (time.dt_s, now {dt} s; try {}), check that no \
                     apples start overlapping, and keep impact speeds and drive amplitudes \
                     within the calibrated range",
                    dt / 2.0
                ),
            });
            break;
        }
        if world.steps.is_multiple_of(state_every) {
            sink.send(states(&world))?;
        }
        if world.steps.is_multiple_of(PROGRESS_EVERY_STEPS) {
            if let Some(cb) = control.progress.as_mut() {
                cb(Progress {
                    time_s: world.time_s,
                    total_s: shaking_start.map_or(total_s, |t0| t0 + scenario.time.duration_s),
                    settling: shaking_start.is_none(),
                });
            }
        }
        if shaking_start.is_none() {
            if let Some(end) = settling.after_step(&world) {
                report.settling_timed_out = end == SettleEnd::TimedOut;
                shaking_start = Some(world.time_s);
                start_shaking(&mut world, scenario, sink)?;
            }
        }
    }

    if !world.steps.is_multiple_of(state_every) {
        // Final state, so that the log always ends with the state at the last step.
        sink.send(states(&world))?;
    }
    report.open_contacts = world.close_open_contacts();
    drain(&mut world, sink)?;
    report.steps = world.steps;
    report.contacts = world.contacts_begun;
    report.peaks = world.peaks_emitted;
    report.end_time_s = world.time_s;
    report.shaking_start_s = shaking_start;
    report.interrupted = interrupted;
    report.neighbour_rebuilds = world.rebuilds;
    report.reorders = world.reorders;
    sink.send(LogMessage::Summary(v1::RunSummary {
        end_time_s: world.time_s,
        steps: world.steps,
        interrupted,
        error: failure.as_ref().map(|e| e.to_string()).unwrap_or_default(),
        contacts: world.contacts_begun,
        peaks: world.peaks_emitted,
        wall_time_s: 0.0,
        channel_blocked_s: 0.0,
        open_contacts: report.open_contacts,
        shaking_start_s: shaking_start.unwrap_or(-1.0),
    }))?;
    report.wall_time_s = wall.elapsed().as_secs_f64();
    match failure {
        Some(e) => Err(e),
        None => Ok(report),
    }
}

/// How settling ended (see [`SettleCriterion::after_step`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SettleEnd {
    /// The stillness criterion was met.
    Settled,
    /// `max_time_s` was reached without it.
    TimedOut,
}

/// The settling criterion of [`run`] (module docs, phase 2): fed the world after every settling
/// step, it says when settling ends. Public so that benchmarks settle a world exactly as a run
/// does.
#[derive(Debug, Clone)]
pub struct SettleCriterion {
    config: SettlingConfig,
    dt_s: f64,
    threshold_j: f64,
    still_s: f64,
}

impl SettleCriterion {
    /// The criterion of `config` for `apples` apples stepped at `dt_s`.
    pub fn new(config: &SettlingConfig, dt_s: f64, apples: usize) -> Self {
        SettleCriterion {
            config: config.clone(),
            dt_s,
            threshold_j: config.kinetic_energy_per_apple_j * apples.max(1) as f64,
            still_s: 0.0,
        }
    }

    /// Account for the step `world` has just taken; `Some` when settling ends at it.
    pub fn after_step(&mut self, world: &World) -> Option<SettleEnd> {
        let (st, dt) = (&self.config, self.dt_s);
        if world.kinetic_energy_j() < self.threshold_j {
            self.still_s += dt;
        } else {
            self.still_s = 0.0;
        }
        if world.time_s >= st.min_time_s && self.still_s >= st.still_for_s - 0.5 * dt {
            Some(SettleEnd::Settled)
        } else if world.time_s >= st.max_time_s - 0.5 * dt {
            Some(SettleEnd::TimedOut)
        } else {
            None
        }
    }
}

fn start_shaking(
    world: &mut World,
    scenario: &Scenario,
    sink: &mut dyn EventSink,
) -> Result<(), SinkError> {
    world.settling = false;
    if !matches!(scenario.drive, DriveConfig::None) {
        world.drive.start_s = world.time_s;
    }
    sink.send(LogMessage::ShakingStarted(v1::ShakingStarted {
        time_s: world.time_s,
        kinetic_energy_j: world.kinetic_energy_j(),
    }))
}

#[cfg(test)]
mod tests {
    use super::StepTimes;

    #[test]
    fn the_turns_cost_what_their_steps_took_beyond_parallel_ones() {
        // 300 parallel steps at 100 µs, 100 steps in turns at 160 µs: the turns cost
        // 100 × 60 µs = 6 ms, of the 400 × 100 µs = 40 ms the steps would take in parallel.
        let t = StepTimes {
            parallel_steps: 300,
            parallel_s: 0.030,
            turn_steps: 100,
            turn_s: 0.016,
        };
        assert!((t.turn_cost_s().unwrap() - 0.006).abs() < 1e-12);
        assert!((t.turn_cost_fraction().unwrap() - 0.15).abs() < 1e-12);
        // Turns that ran as fast as the parallel steps cost nothing.
        let free = StepTimes { turn_s: 0.010, ..t };
        assert!(free.turn_cost_s().unwrap().abs() < 1e-12);
        // Without one kind of step there is nothing to compare.
        let no_turns = StepTimes {
            turn_steps: 0,
            turn_s: 0.0,
            ..t
        };
        assert_eq!(no_turns.turn_cost_s(), None);
        assert_eq!(no_turns.turn_cost_fraction(), None);
        // ... but the parallel steps still have their time per step: 30 ms / 300.
        assert!((no_turns.parallel_step_s().unwrap() - 100e-6).abs() < 1e-15);
        let all_turns = StepTimes {
            parallel_steps: 0,
            parallel_s: 0.0,
            ..t
        };
        assert_eq!(all_turns.turn_cost_s(), None);
        assert_eq!(all_turns.parallel_step_s(), None);
    }
}
