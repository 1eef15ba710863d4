//! The `fruitdem-sim` command line: run a preset or scenario file, validate a scenario, list and
//! write presets.
//!
//! Exit codes: 0 success; 1 runtime error (instability, log writer); 2 usage error or invalid
//! scenario (no output file is created); 130 the run was interrupted (SIGINT or SIGTERM) and the
//! log was finished as a valid file whose RunSummary says `interrupted = true`.
use anyhow::{anyhow, Context as _};
use clap::{Args, Parser, Subcommand};
use fruitdem_sim::log::{LogFormat, LogWriter, WriterOptions, DEFAULT_CHANNEL_CAPACITY};
use fruitdem_sim::physics::world::DEFAULT_PARALLEL_MIN_APPLES;
use fruitdem_sim::progress;
use fruitdem_sim::run::{
    cores, run_with_options, Progress, RunControl, RunOptions, RunReport, SimError, StepTimes,
    WriterTurns,
};
use fruitdem_sim::scenario::{self, Scenario};
use fruitdem_sim::sink::NullSink;
use fruitdem_sim::sweep;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write as _};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Exit code of a usage error or an invalid scenario.
pub const EXIT_USAGE: u8 = 2;
/// Exit code of a runtime error.
pub const EXIT_RUNTIME: u8 = 1;
/// Exit code of an interrupted run (the log is complete and valid).
pub const EXIT_INTERRUPTED: u8 = 130;

#[derive(Parser, Debug)]
#[command(
    name = "fruitdem-sim",
    version,
    about = "Discrete-element simulation of apples shaken in a box (Van Zeebroeck et al. 2006), \
             writing a compact MCAP event log",
    args_conflicts_with_subcommands = true,
    after_help = "Exit codes: 0 ok, 1 runtime error, 2 usage error or invalid scenario, \
                  130 interrupted (log finished and valid)."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a preset or scenario file (the default command).
    Run(RunArgs),
    /// Check a scenario file without running it (exit 2 when invalid).
    Validate {
        /// The scenario file.
        file: PathBuf,
    },
    /// List the built-in presets or write one out as a commented TOML file.
    Preset {
        #[command(subcommand)]
        command: PresetCommand,
    },
    /// Run many scenarios, settings and seeds in parallel, each to its own log in --out-dir
    /// (full factorial over the --set parameters), with manifest.json/.csv listing the runs.
    Sweep(SweepArgs),
    /// One-at-a-time sensitivity study: the baseline plus each --vary value on its own, for
    /// every seed, each to its own log; writes study.json. Summarise with
    /// `fruitdem-analyse summarise DIR --group-by manifest`.
    Study(StudyArgs),
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// Parameter and values, KEY=V1,V2,...: any scenario key as a dotted path (e.g.
    /// drive.acceleration_amplitude_m_per_s2=10,12.56). Repeat for a full factorial.
    #[arg(long = "set", value_name = "KEY=VALUES")]
    set: Vec<String>,
    #[command(flatten)]
    common: BatchArgs,
}

#[derive(Args, Debug)]
struct StudyArgs {
    /// Parameter and values, KEY=V1,V2,...; each value is run on its own with every other key
    /// at the base scenario's value. Repeat for more parameters.
    #[arg(long = "vary", value_name = "KEY=VALUES")]
    vary: Vec<String>,
    #[command(flatten)]
    common: BatchArgs,
}

#[derive(Args, Debug)]
struct BatchArgs {
    /// Base preset (repeatable). Default: signal3 when no --scenario is given.
    #[arg(long = "preset", value_name = "NAME")]
    presets: Vec<String>,
    /// Base scenario file (repeatable).
    #[arg(long = "scenario", value_name = "FILE.toml")]
    scenarios: Vec<PathBuf>,
    /// Seeds of every setting: a count N (seeds 1..N), a range A..B (inclusive) or a list
    /// 1,4,9. Default: the scenario's own seed.
    #[arg(long, value_name = "SEEDS")]
    seeds: Option<String>,
    /// Shaking time (s) of every run, overriding `time.duration_s`.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Time step (s) of every run, overriding `time.dt_s`.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    dt_s: Option<f64>,
    /// Output directory (created if needed).
    #[arg(long, value_name = "DIR", default_value = "runs")]
    out_dir: PathBuf,
    /// Runs at the same time (each run is single-threaded). Default: the number of cores.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    jobs: Option<u64>,
    /// Run only the run with this index of the expanded list (see --list); default: the
    /// environment variable SLURM_ARRAY_TASK_ID when set, else every run.
    #[arg(long, value_name = "N")]
    array_index: Option<usize>,
    /// Print the expanded list of runs with their indices and exit.
    #[arg(long)]
    list: bool,
    /// Threads of each run's parallel step (used from 1,000 apples on, see `run
    /// --parallel-min-apples`; the results are the same for any number). Default 1: the runs
    /// in parallel use the cores. More threads in all (--jobs × N) than cores make the steps
    /// several times slower (a warning says so).
    #[arg(long, value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u64).range(1..))]
    threads_per_run: u64,
    /// Overwrite existing logs.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    writer: WriterArgs,
    /// Print a line with the sweep's progress (runs done, the share of the simulated time,
    /// the time left, the logs' size and its forecast at the end) at most every S seconds of
    /// wall time; 0 = at every run's every progress report (10,000 steps).
    #[arg(long, value_name = "S", default_value_t = DEFAULT_PROGRESS_EVERY_S,
          allow_negative_numbers = true, value_parser = parse_progress_every)]
    progress_every_s: f64,
    /// Print nothing but errors.
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand, Debug)]
enum PresetCommand {
    /// List the presets.
    List,
    /// Write preset NAME as commented TOML to FILE (or standard output).
    Write {
        /// Preset name (see `preset list`).
        name: String,
        /// Output file; standard output when omitted or `-`.
        file: Option<PathBuf>,
        /// Output file (same as the positional FILE; `-` is standard output too).
        #[arg(short = 'o', long = "out", conflicts_with = "file")]
        out: Option<PathBuf>,
        /// Overwrite an existing file.
        #[arg(long)]
        force: bool,
    },
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Built-in scenario to run (default: signal3). See `fruitdem-sim preset list`.
    #[arg(long, value_name = "NAME", conflicts_with = "scenario")]
    preset: Option<String>,
    /// Scenario file (TOML) to run.
    #[arg(long, value_name = "FILE.toml")]
    scenario: Option<PathBuf>,
    /// Output log (default: `<scenario name>.mcap` in the current directory).
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "no_log")]
    out: Option<PathBuf>,
    /// Shaking time (s), overriding the scenario's `time.duration_s`; settling comes first and
    /// is not counted.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Seed, overriding the scenario's `seed`.
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Time step (s), overriding the scenario's `time.dt_s`.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    dt_s: Option<f64>,
    /// Overwrite an existing output file.
    #[arg(long)]
    force: bool,
    /// Capacity of the channel between the simulation and the log writer (messages). With
    /// --writer-turns it holds the backlog while the writer waits for its turn.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_CHANNEL_CAPACITY as u64,
          value_parser = clap::value_parser!(u64).range(1..))]
    channel_capacity: u64,
    /// Do not write a log (for timing the simulation alone).
    #[arg(long)]
    no_log: bool,
    #[command(flatten)]
    writer: WriterArgs,
    /// Threads of the parallel step, the calling thread included, used from
    /// `--parallel-min-apples` apples on (default: when a log is written, one per core but one,
    /// so that the log's writer thread has a core of its own, but at least two on a machine
    /// with two cores or more; one per core with `--no-log`). The results are the same for any
    /// number; more threads than cores make the step several times slower (a warning says so).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    threads: Option<u64>,
    /// Apple count from which the step runs in parallel (default 1000: on the 2-core
    /// development machine two threads were faster than one from about 1,000 apples on and
    /// slower below, see BENCHMARKS.md (d)). 0 = always. The results are the same either way.
    #[arg(long, value_name = "N")]
    parallel_min_apples: Option<u64>,
    /// Run the step with the baseline x86-64 code even where the CPU has AVX2 (by default the
    /// serial step's AVX2 clones are used there, with the contact laws and the first half kick
    /// four at a time in AVX2 registers, and the parallel step's chunks likewise: about 26 %
    /// less wall time on a whole signal3 run). The results are the same bits either way.
    #[arg(long)]
    no_avx2: bool,
    /// When the parallel step leaves a core to the log's writer thread for a while: auto (when
    /// its threads are as many as the cores or more, e.g. the default two on two cores), on
    /// (whenever it runs in parallel) or off. With turns the writer waits while the step has
    /// all its threads, and the step runs on one thread while the writer catches up, instead
    /// of both fighting over the cores (60 s of the bulk bin with the default log: 54 s
    /// instead of 72 s). The log's bytes are the same either way.
    #[arg(long, value_name = "WHEN", value_enum, default_value_t = WriterTurnsArg::Auto)]
    writer_turns: WriterTurnsArg,
    /// Where standard error is not a terminal (a file, a pipe, a batch job's output), print a
    /// progress line (simulated time, speed, time left, the log's size and its forecast at the
    /// end) at most every S seconds of wall time; 0 = at every progress report (10,000 steps).
    /// On a terminal a progress bar is drawn instead.
    #[arg(long, value_name = "S", default_value_t = DEFAULT_PROGRESS_EVERY_S,
          allow_negative_numbers = true, value_parser = parse_progress_every)]
    progress_every_s: f64,
    /// Print nothing but errors.
    #[arg(long)]
    quiet: bool,
}

/// Default of `--progress-every-s` **(ours: often enough to see that a 10-minute bulk bin,
/// about half an hour of wall time, is moving, rare enough for a batch job's output file)**.
const DEFAULT_PROGRESS_EVERY_S: f64 = 30.0;

/// `--progress-every-s`: a finite number of seconds ≥ 0.
fn parse_progress_every(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!(
            "`{text}` is not a number of seconds ≥ 0; give e.g. --progress-every-s 30 \
             (0 = at every progress report)"
        )),
    }
}

/// How the log is written (shared by `run`, `sweep` and `study`). Together with the scenario and
/// seed these settings fix the log's bytes; they are recorded in its `fruitdem` metadata.
#[derive(Args, Debug)]
struct WriterArgs {
    /// Rate of the viewer channels (/scene, /tf, /apples/points) in simulated time (Hz);
    /// 0 = every state message. Default 25, the default state rate.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true, value_parser = parse_viewer_rate)]
    viewer_rate_hz: Option<f64>,
    /// Leave the viewer channels out: a smaller log, but Foxglove and Rerun then draw no apples
    /// (the analysis does not need them).
    #[arg(long, conflicts_with = "viewer_rate_hz")]
    no_viewer: bool,
    /// zstd level of the log's chunks, 1–22: higher is smaller and slower to write
    /// (reading speed hardly changes).
    #[arg(long, value_name = "N", default_value_t = 3,
          value_parser = clap::value_parser!(i32).range(1..=22))]
    zstd_level: i32,
    /// Encoding of the contact events: v1 (one message per event, the default) or v2
    /// (fruitdem.v2 batches per 0.1 s of simulated time on /v2/contact/*, 3.5× smaller for
    /// signal3; see docs/v2-status.md).
    #[arg(long, value_name = "FORMAT", value_enum, default_value_t = LogFormatArg::V1)]
    log_format: LogFormatArg,
}

impl WriterArgs {
    /// The writer settings for a channel of `channel_capacity` messages.
    fn options(&self, channel_capacity: usize) -> WriterOptions {
        let defaults = WriterOptions::default();
        WriterOptions {
            channel_capacity,
            zstd_level: self.zstd_level,
            viewer_channels: !self.no_viewer,
            viewer_rate_hz: self.viewer_rate_hz.unwrap_or(defaults.viewer_rate_hz),
            format: match self.log_format {
                LogFormatArg::V1 => LogFormat::V1,
                LogFormatArg::V2 => LogFormat::V2,
            },
            ..defaults
        }
    }
}

/// The default thread count of the parallel step when a log is written (see
/// [`log_threads`]).
fn threads_beside_writer() -> usize {
    log_threads(cores())
}

/// The parallel step's default thread count with a log on `cores` cores **(ours)**: one per
/// core but one, so that the log's writer thread has a core of its own, but at least two
/// where there are two cores. On two cores, since the chunks run AVX2 code (Session 21), the
/// whole 10-minute bulk bin with `--log-format v2 --zstd-level 1` took 1,110 s on two threads
/// and 1,350 s on one, and 30 s of shaking with the default v1 log 77–82 s against 86–90 s,
/// although the writer then shares the two cores with the step's threads (Session 13's code
/// was 4 % slower on two: BENCHMARKS.md (d) Sessions 13 and 21); since Session 26 it takes
/// turns with them (`--writer-turns`, [`WriterTurns`]). With more cores one is left to the
/// writer, as before: that was not measured (no such machine).
fn log_threads(cores: usize) -> usize {
    cores.saturating_sub(1).max(2).min(cores.max(1))
}

/// The warning for `runs` runs at once whose parallel steps each use `threads` threads, when
/// together they are more than the machine's `cores` (`what` names the options that set them).
/// The step's threads wait for each other at barriers several times per step; a thread that is
/// not running holds them all up, so threads beyond the cores make the step several times
/// slower (BENCHMARKS.md (d) Session 24: on two cores, `--preset bulk_bin --no-log
/// --duration-s 2` took 2.6–4.4 s on two threads, 4.5–5.0 s on one and 7.4–8.6 s on three or
/// four). The results are the same for any count.
fn oversubscription(what: &str, threads: usize, runs: usize, cores: usize) -> Option<String> {
    let total = threads.saturating_mul(runs);
    (threads > 1 && total > cores).then(|| {
        format!(
            "{what}: {total} threads of parallel steps on {cores} core{}. The step's threads \
             wait for each other at every step, so threads beyond the cores make it several \
             times slower (the results are the same); use at most {cores} in all",
            if cores == 1 { "" } else { "s" }
        )
    })
}

impl RunArgs {
    /// [`oversubscription`] for this run of `apples` apples on `cores` cores: only when
    /// `--threads` is given and the step runs in parallel (from `--parallel-min-apples` apples).
    fn threads_warning(&self, apples: usize, cores: usize) -> Option<String> {
        let t = usize::try_from(self.threads?).unwrap_or(usize::MAX);
        let min = self.run_options().parallel_min_apples;
        if apples < min {
            return None;
        }
        oversubscription(&format!("--threads {t}"), t, 1, cores)
    }

    fn run_options(&self) -> RunOptions {
        let defaults = RunOptions::default();
        RunOptions {
            threads: match self.threads {
                Some(t) => Some(usize::try_from(t).unwrap_or(usize::MAX)),
                None if self.no_log => None,
                None => Some(threads_beside_writer()),
            },
            parallel_min_apples: self
                .parallel_min_apples
                .map_or(defaults.parallel_min_apples, |n| {
                    usize::try_from(n).unwrap_or(usize::MAX)
                }),
            avx2: !self.no_avx2,
            writer_turns: match self.writer_turns {
                WriterTurnsArg::Auto => WriterTurns::Auto,
                WriterTurnsArg::On => WriterTurns::On,
                WriterTurnsArg::Off => WriterTurns::Off,
            },
        }
    }
}

/// An error with the exit code it maps to.
struct Failure {
    code: u8,
    error: anyhow::Error,
}

/// `--log-format` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
enum LogFormatArg {
    /// fruitdem.v1: one message per contact event.
    #[default]
    V1,
    /// fruitdem.v2: batched columnar contact events.
    V2,
}

/// `--writer-turns` values (see [`WriterTurns`]).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
enum WriterTurnsArg {
    /// When the parallel step's threads leave no core to the writer.
    #[default]
    Auto,
    /// Whenever the step runs in parallel.
    On,
    /// Never.
    Off,
}

/// `--viewer-rate-hz`: a finite rate ≥ 0.
fn parse_viewer_rate(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!(
            "`{text}` is not a rate ≥ 0 in Hz; give e.g. --viewer-rate-hz 25 (0 = every state)"
        )),
    }
}

fn usage(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: EXIT_USAGE,
        error: error.into(),
    }
}

fn runtime(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: EXIT_RUNTIME,
        error: error.into(),
    }
}

/// Parse the command line, run it, and return the process exit code.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = e.exit_code();
            let _ = e.print();
            return ExitCode::from(u8::try_from(code).unwrap_or(EXIT_USAGE));
        }
    };
    let result = match cli.command {
        None => cmd_run(cli.run),
        Some(Command::Run(args)) => cmd_run(args),
        Some(Command::Validate { file }) => cmd_validate(&file),
        Some(Command::Preset { command }) => cmd_preset(command),
        Some(Command::Sweep(a)) => cmd_batch(sweep::Kind::Sweep, &a.set, "--set", a.common),
        Some(Command::Study(a)) => cmd_batch(sweep::Kind::Study, &a.vary, "--vary", a.common),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}

fn cmd_validate(file: &Path) -> Result<u8, Failure> {
    let s = scenario::load_file(file).map_err(usage)?;
    let warnings = scenario::validate(&s).map_err(|e| usage(e.in_file(file)))?;
    for w in &warnings {
        eprintln!("warning: {}: {w}", file.display());
    }
    println!(
        "OK: {} is a valid scenario ({}, {} warning{})",
        file.display(),
        s.name,
        warnings.len(),
        if warnings.len() == 1 { "" } else { "s" }
    );
    Ok(0)
}

/// Write `text` to standard output. A reader that has gone away (`... | head`) is not an
/// error: the rest of the output is dropped, as other command-line tools do.
fn emit(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r
            .context("cannot write to standard output")
            .map_err(runtime),
    }
}

fn unknown_preset(name: &str) -> Failure {
    usage(anyhow!(
        "unknown preset `{name}`; valid presets: {}",
        scenario::preset_names().join(", ")
    ))
}

fn cmd_preset(command: PresetCommand) -> Result<u8, Failure> {
    match command {
        PresetCommand::List => {
            let list: String = scenario::preset_names()
                .iter()
                .map(|name| {
                    let about = scenario::preset_description(name).unwrap_or("");
                    format!("{name:<10} {about}\n")
                })
                .collect();
            emit(&list).map(|()| 0)
        }
        PresetCommand::Write {
            name,
            file,
            out,
            force,
        } => {
            let s = scenario::preset(&name).ok_or_else(|| unknown_preset(&name))?;
            let text = scenario::commented_toml(&s);
            // `-` is standard output, as for most Unix tools (it used to write a file named `-`).
            match file.or(out).filter(|p| p.as_os_str() != "-") {
                None => emit(&text).map(|()| 0),
                Some(path) => {
                    if path.exists() && !force {
                        return Err(usage(anyhow!(
                            "{} already exists; use --force to overwrite it, or choose another file",
                            path.display()
                        )));
                    }
                    std::fs::write(&path, text)
                        .with_context(|| format!("cannot write {}", path.display()))
                        .map_err(runtime)?;
                    eprintln!("wrote preset {name} to {}", path.display());
                    Ok(0)
                }
            }
        }
    }
}

/// The scenario of `args`: preset or file, with the overrides applied (not yet validated).
fn resolve(args: &RunArgs) -> Result<Scenario, Failure> {
    let mut s = match (&args.preset, &args.scenario) {
        (_, Some(path)) => scenario::load_file(path).map_err(usage)?,
        (Some(name), None) => scenario::preset(name).ok_or_else(|| unknown_preset(name))?,
        (None, None) => scenario::preset(scenario::DEFAULT_PRESET)
            .ok_or_else(|| unknown_preset(scenario::DEFAULT_PRESET))?,
    };
    if let Some(d) = args.duration_s {
        s.time.duration_s = d;
    }
    if let Some(seed) = args.seed {
        s.seed = seed;
    }
    if let Some(dt) = args.dt_s {
        s.time.dt_s = dt;
    }
    Ok(s)
}

/// Name the key of a validation error by its command-line option when an override set it.
fn with_source(e: scenario::ScenarioError, args: &RunArgs) -> anyhow::Error {
    let option = match e.key.as_str() {
        "time.duration_s" if args.duration_s.is_some() => Some("--duration-s"),
        "time.dt_s" if args.dt_s.is_some() => Some("--dt-s"),
        "seed" if args.seed.is_some() => Some("--seed"),
        _ => None,
    };
    let e = match &args.scenario {
        Some(p) if option.is_none() => e.in_file(p),
        _ => e,
    };
    match option {
        Some(o) => anyhow!("{e} (set by {o})"),
        None => anyhow!("{e}"),
    }
}

fn cmd_run(args: RunArgs) -> Result<u8, Failure> {
    let s = resolve(&args)?;
    let warnings = scenario::validate(&s).map_err(|e| usage(with_source(e, &args)))?;
    if !args.quiet {
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        if let Some(w) = args.threads_warning(s.apples.count(), cores()) {
            eprintln!("warning: {w}");
        }
    }
    let toml_text = scenario::try_to_toml(&s).map_err(usage)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}.mcap", s.name)));
    if !args.no_log && out.is_dir() {
        return Err(usage(anyhow!(
            "output {} is a directory; give a file name, e.g. --out {}",
            out.display(),
            out.join(format!("{}.mcap", s.name)).display()
        )));
    }
    if !args.no_log && out.exists() && !args.force {
        return Err(usage(anyhow!(
            "output {} already exists; use --force to overwrite it, or choose another --out",
            out.display()
        )));
    }

    let interrupt = Arc::new(AtomicBool::new(false));
    register_signals(&interrupt).map_err(runtime)?;

    let bar = progress_bar(&args);
    // The log is looked at once a second at most, and at each line when lines are asked for
    // more often (`--progress-every-s 0`: at every report).
    let watch = |every: Duration| (!args.no_log).then(|| LogWatch::new(&out, every));
    let progress = match &bar {
        Some(b) => Some(progress_callback(b.clone(), watch(LOG_WATCH_EVERY))),
        None if !args.quiet => {
            let every = Duration::from_secs_f64(args.progress_every_s).min(LOG_WATCH_EVERY);
            Some(progress_lines(args.progress_every_s, watch(every)))
        }
        None => None,
    };
    let mut control = RunControl {
        interrupt: interrupt.clone(),
        progress,
    };

    let started = Instant::now();
    let (result, stats) = if args.no_log {
        (
            run_with_options(
                &s,
                &toml_text,
                &mut NullSink,
                &mut control,
                &args.run_options(),
            ),
            None,
        )
    } else {
        let options = args
            .writer
            .options(usize::try_from(args.channel_capacity).unwrap_or(usize::MAX));
        let mut writer = LogWriter::create(&out, args.force, options).map_err(runtime)?;
        let result = run_with_options(
            &s,
            &toml_text,
            writer.sink(),
            &mut control,
            &args.run_options(),
        );
        let finished = writer.finish();
        match (&result, finished) {
            // The writer's own error explains a failed send better than the sink error.
            (_, Err(e)) => {
                if let Some(b) = &bar {
                    b.abandon();
                }
                return Err(runtime(
                    anyhow::Error::new(e).context("writing the event log"),
                ));
            }
            (_, Ok(stats)) => (result, Some(stats)),
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    match result {
        Ok(report) => {
            if !args.quiet {
                print_summary(
                    &s,
                    &report,
                    stats.as_ref(),
                    (!args.no_log).then_some(&*out),
                    wall_s,
                );
            }
            if report.interrupted {
                if !args.quiet {
                    eprintln!(
                        "interrupted at t = {:.3} s: the log {}is complete and valid up to there \
                         (RunSummary.interrupted = true)",
                        report.end_time_s,
                        if args.no_log {
                            String::new()
                        } else {
                            format!("{} ", out.display())
                        }
                    );
                }
                Ok(EXIT_INTERRUPTED)
            } else {
                Ok(0)
            }
        }
        Err(e @ SimError::Unstable { .. }) => {
            let note = if args.no_log {
                String::new()
            } else {
                format!(
                    "; the log {} holds the run up to the failure",
                    out.display()
                )
            };
            Err(runtime(anyhow!("{e}{note}")))
        }
        Err(e) => Err(runtime(e)),
    }
}

/// SIGINT and SIGTERM set `interrupt` (the run stops at the next step and the log is
/// finished); a second SIGINT/SIGTERM while the first is pending ends the process at once.
fn register_signals(interrupt: &Arc<AtomicBool>) -> anyhow::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(interrupt))
            .context("cannot install the signal handler")?;
        signal_hook::flag::register(sig, Arc::clone(interrupt))
            .context("cannot install the signal handler")?;
    }
    Ok(())
}

fn progress_bar(args: &RunArgs) -> Option<ProgressBar> {
    if args.quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = ProgressBar::new(1000);
    let style = ProgressStyle::with_template("{spinner} [{bar:40}] {msg} ETA {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    Some(bar)
}

/// Bytes free for an unprivileged user on the file system of `path` (`None` where that cannot
/// be known).
fn free_bytes(path: &Path) -> Option<u64> {
    #[cfg(unix)]
    {
        let s = rustix::fs::statvfs(path).ok()?;
        Some(s.f_bavail.saturating_mul(s.f_frsize))
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

/// How often the progress output looks at the log's size and its disk's free space, at most
/// (ours): two system calls from the simulation thread, which may be slow on a network file
/// system, while the progress reports come every 10,000 steps (31 ms of wall time on signal3).
const LOG_WATCH_EVERY: Duration = Duration::from_secs(1);

/// The log being written, as the progress output reports it: its size, the forecast of its
/// size at the end, and a warning when its disk will not hold the rest
/// ([`progress::LogForecast`]). It looks at the file at most once per `every` of wall time.
struct LogWatch {
    path: PathBuf,
    every: Duration,
    forecast: progress::LogForecast,
    /// When it last looked, and the log's part of the line then.
    last: Option<(Instant, Option<String>)>,
}

impl LogWatch {
    fn new(path: &Path, every: Duration) -> Self {
        LogWatch {
            path: path.to_path_buf(),
            every,
            forecast: progress::LogForecast::new(),
            last: None,
        }
    }

    /// At report `p`: the log's part of the progress line ([`progress::log_part`]; `None` when
    /// the log is not a regular file, e.g. a pipe), and the disk warning, once. Within `every`
    /// of the last look, the part of then and no warning.
    fn report(&mut self, p: &Progress) -> (Option<String>, Option<String>) {
        if let Some((at, part)) = &self.last {
            if at.elapsed() < self.every {
                return (part.clone(), None);
            }
        }
        let (part, warning) = self.look(p);
        self.last = Some((Instant::now(), part.clone()));
        (part, warning)
    }

    fn look(&mut self, p: &Progress) -> (Option<String>, Option<String>) {
        let Some(written) = std::fs::metadata(&self.path)
            .ok()
            .filter(|m| m.is_file())
            .map(|m| m.len())
        else {
            return (None, None);
        };
        let expected = self.forecast.update(p, written);
        let warning = expected
            .zip(free_bytes(&self.path))
            .and_then(|(e, free)| self.forecast.disk_warning(e, written, free));
        (Some(progress::log_part(written, expected)), warning)
    }
}

/// A sweep's logs, as its progress lines report them: their size in all, the forecast of it
/// at the end ([`progress::sweep_log_forecast`]), and a warning, once, when their disk will
/// not hold the rest. Looked at only when a line is printed (one `stat` per run).
struct SweepLogs {
    dir: PathBuf,
    /// Plan index and log path of each run of the sweep.
    files: std::collections::BTreeMap<usize, PathBuf>,
    warned: AtomicBool,
}

impl SweepLogs {
    fn new(plan: &sweep::Plan, indices: &[usize], dir: &Path) -> Self {
        SweepLogs {
            dir: dir.to_path_buf(),
            files: indices
                .iter()
                .map(|&i| (i, dir.join(&plan.runs[i].file)))
                .collect(),
            warned: AtomicBool::new(false),
        }
    }

    /// The logs' part of the line ([`progress::logs_part`]) and the disk warning, once.
    fn report(&self, runs: &progress::SweepProgress) -> (String, Option<String>) {
        let states: Vec<(progress::RunState, u64)> = runs
            .states()
            .into_iter()
            .map(|(i, state)| {
                let bytes = self
                    .files
                    .get(&i)
                    .and_then(|f| std::fs::metadata(f).ok())
                    .map_or(0, |m| m.len());
                (state, bytes)
            })
            .collect();
        let written = states.iter().map(|s| s.1).sum();
        let expected = progress::sweep_log_forecast(&states);
        let warning = expected
            .zip(free_bytes(&self.dir))
            .and_then(|(e, free)| progress::sweep_disk_warning(e, written, free))
            .filter(|_| !self.warned.swap(true, std::sync::atomic::Ordering::Relaxed));
        (progress::logs_part(written, expected), warning)
    }
}

fn progress_callback(
    bar: ProgressBar,
    mut watch: Option<LogWatch>,
) -> Box<dyn FnMut(Progress) + Send> {
    let start = Instant::now();
    Box::new(move |p: Progress| {
        let total = p.total_s.max(1e-12);
        bar.set_position(((p.time_s / total) * 1000.0).clamp(0.0, 1000.0) as u64);
        let wall = start.elapsed().as_secs_f64().max(1e-9);
        let (log, warning) = watch.as_mut().map_or((None, None), |w| w.report(&p));
        if let Some(w) = warning {
            bar.println(format!("warning: {w}"));
        }
        bar.set_message(format!(
            "{:.1}/{:.1} s simulated{} · {:.1}× real time{}",
            p.time_s,
            p.total_s,
            if p.settling { " (settling)" } else { "" },
            p.time_s / wall,
            log.map_or_else(String::new, |l| format!(" · {l}"))
        ));
    })
}

/// Progress as plain lines on standard error, at most one per `every_s` seconds of wall time
/// (for a standard error that is not a terminal), with the log's size and forecast; the disk
/// warning goes out when it arises.
fn progress_lines(every_s: f64, mut watch: Option<LogWatch>) -> Box<dyn FnMut(Progress) + Send> {
    let start = Instant::now();
    let throttle = progress::Throttle::new(Duration::from_secs_f64(every_s));
    Box::new(move |p: Progress| {
        let (log, warning) = watch.as_mut().map_or((None, None), |w| w.report(&p));
        if let Some(w) = warning {
            eprintln!("warning: {w}");
        }
        if throttle.ready() {
            let line = progress::run_line(&p, start.elapsed().as_secs_f64());
            match log {
                Some(l) => eprintln!("{line}; {l}"),
                None => eprintln!("{line}"),
            }
        }
    })
}

fn print_summary(
    s: &Scenario,
    r: &RunReport,
    stats: Option<&fruitdem_sim::log::WriterStats>,
    out: Option<&Path>,
    wall_s: f64,
) {
    let mut e = std::io::stderr().lock();
    let rtf = if wall_s > 0.0 {
        r.end_time_s / wall_s
    } else {
        0.0
    };
    let _ = writeln!(e, "scenario      {} (seed {})", s.name, s.seed);
    let _ = writeln!(
        e,
        "simulated     {:.3} s ({} steps), shaking from {}",
        r.end_time_s,
        r.steps,
        r.shaking_start_s
            .map_or("(not reached)".to_string(), |t| format!("{t:.3} s"))
    );
    if r.settling_timed_out {
        let _ = writeln!(
            e,
            "warning: settling reached time.settling.max_time_s before the fill was still"
        );
    }
    let _ = writeln!(
        e,
        "contacts      {} begun, {} peaks; {} neighbour-list rebuilds, {} renumberings",
        r.contacts, r.peaks, r.neighbour_rebuilds, r.reorders
    );
    if r.writer_turn_steps > 0 {
        let _ = writeln!(
            e,
            "writer turns  {} of {} steps on one thread while the log's writer caught up",
            r.writer_turn_steps, r.steps
        );
    }
    if let Some(line) = step_time_line(&r.shaking_step_times) {
        let _ = writeln!(e, "{line}");
    }
    let _ = writeln!(
        e,
        "wall time     {:.2} s ({:.1}× real time, run loop {:.2} s)",
        wall_s, rtf, r.wall_time_s
    );
    match (stats, out) {
        (Some(st), Some(path)) => {
            let _ = writeln!(
                e,
                "log           {} : {} bytes ({:.2} MB), {} messages, {} chunks",
                path.display(),
                st.file_bytes,
                st.file_bytes as f64 / 1e6,
                st.messages,
                st.chunks
            );
            let _ = writeln!(e, "channel       blocked {:.3} s", st.blocked_s);
            if let Some(cpu_s) = st.writer_cpu_s {
                let share = if wall_s > 0.0 { cpu_s / wall_s } else { 0.0 };
                let _ = writeln!(
                    e,
                    "writer        {cpu_s:.2} s of CPU on its thread, {:.0} % of one core",
                    100.0 * share
                );
            }
        }
        _ => {
            let _ = writeln!(e, "log           off (--no-log)");
        }
    }
}

/// The summary's line on the shaking's parallel steps ([`StepTimes`]): with writer turns,
/// what they cost, measured within the run; without them, the time per parallel step (by
/// which runs made at different speeds of the host compare). `None` without parallel steps.
fn step_time_line(t: &StepTimes) -> Option<String> {
    let Some((turn, parallel)) = t.per_step_s() else {
        return t.parallel_step_s().map(|p| {
            format!(
                "step time     {} steps of the shaking in parallel at {:.1} µs (no writer turns)",
                t.parallel_steps,
                1e6 * p
            )
        });
    };
    let (cost, frac) = (t.turn_cost_s()?, t.turn_cost_fraction()?);
    Some(format!(
        "turn cost     {cost:.2} s ({:.1} % of the shaking's steps): {} steps in turns at {:.1} \
         µs, {} in parallel at {:.1} µs",
        100.0 * frac,
        t.turn_steps,
        1e6 * turn,
        t.parallel_steps,
        1e6 * parallel
    ))
}

/// The base scenarios of a sweep or study.
fn batch_bases(a: &BatchArgs) -> Result<Vec<sweep::Base>, Failure> {
    let mut bases = Vec::new();
    let presets: Vec<String> = if a.presets.is_empty() && a.scenarios.is_empty() {
        vec![scenario::DEFAULT_PRESET.to_string()]
    } else {
        a.presets.clone()
    };
    for name in &presets {
        let s = scenario::preset(name).ok_or_else(|| unknown_preset(name))?;
        bases.push(sweep::Base {
            label: name.clone(),
            scenario: s,
            source: None,
        });
    }
    for path in &a.scenarios {
        let s = scenario::load_file(path).map_err(usage)?;
        let label = path
            .file_stem()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_else(|| s.name.clone());
        bases.push(sweep::Base {
            label,
            scenario: s,
            source: Some(path.clone()),
        });
    }
    Ok(bases)
}

/// The run index selected by --array-index or SLURM_ARRAY_TASK_ID.
fn array_index(a: &BatchArgs) -> Result<Option<usize>, Failure> {
    if let Some(i) = a.array_index {
        return Ok(Some(i));
    }
    match std::env::var("SLURM_ARRAY_TASK_ID") {
        Ok(v) => v.trim().parse::<usize>().map(Some).map_err(|_| {
            usage(anyhow!(
                "SLURM_ARRAY_TASK_ID = {v:?} is not a run index; unset it or pass --array-index N"
            ))
        }),
        Err(_) => Ok(None),
    }
}

fn cmd_batch(
    kind: sweep::Kind,
    params: &[String],
    option: &str,
    a: BatchArgs,
) -> Result<u8, Failure> {
    let bases = batch_bases(&a)?;
    let params = params
        .iter()
        .map(|p| sweep::parse_parameter(option, p))
        .collect::<Result<Vec<_>, _>>()
        .map_err(usage)?;
    let design = match kind {
        sweep::Kind::Sweep => sweep::Design::Factorial(params),
        sweep::Kind::Study => sweep::Design::OneAtATime(params),
    };
    let seeds = a
        .seeds
        .as_deref()
        .map(sweep::parse_seeds)
        .transpose()
        .map_err(usage)?;
    let mut common = Vec::new();
    if let Some(d) = a.duration_s {
        common.push(sweep::Override {
            key: "time.duration_s".into(),
            value: toml::Value::Float(d).to_string(),
        });
    }
    if let Some(dt) = a.dt_s {
        common.push(sweep::Override {
            key: "time.dt_s".into(),
            value: toml::Value::Float(dt).to_string(),
        });
    }
    let plan = sweep::plan(kind, &bases, &design, seeds.as_deref(), &common).map_err(usage)?;
    if a.list {
        print!("{}", plan.to_list());
        return Ok(0);
    }
    let indices: Vec<usize> = match array_index(&a)? {
        Some(i) if i < plan.runs.len() => vec![i],
        Some(i) => {
            return Err(usage(anyhow!(
                "array index {i} is out of range: the plan has {} runs (0-{}); use \
                 #SBATCH --array=0-{}",
                plan.runs.len(),
                plan.runs.len().saturating_sub(1),
                plan.runs.len().saturating_sub(1)
            )))
        }
        None => (0..plan.runs.len()).collect(),
    };
    if !a.quiet {
        for w in &plan.warnings {
            eprintln!("warning: {w}");
        }
    }
    sweep::check_outputs(&plan, &indices, &a.out_dir, a.force).map_err(usage)?;
    sweep::write_manifest(&plan, &a.out_dir).map_err(runtime)?;

    let interrupt = Arc::new(AtomicBool::new(false));
    register_signals(&interrupt).map_err(runtime)?;
    let jobs = a
        .jobs
        .map_or_else(cores, |j| usize::try_from(j).unwrap_or(1));
    let total = indices.len();
    let parallel = indices
        .iter()
        .any(|&i| plan.runs[i].scenario.apples.count() >= DEFAULT_PARALLEL_MIN_APPLES);
    if !a.quiet && parallel {
        let tpr = usize::try_from(a.threads_per_run).unwrap_or(usize::MAX);
        let at_once = jobs.min(total);
        let what = format!("--jobs {at_once} × --threads-per-run {tpr}");
        if let Some(w) = oversubscription(&what, tpr, at_once, cores()) {
            eprintln!("warning: {w}");
        }
    }
    let done = std::sync::atomic::AtomicUsize::new(0);
    let quiet = a.quiet;
    let started = Instant::now();
    let runs = Arc::new(progress::SweepProgress::new(&indices));
    let hook = (!quiet).then(|| {
        let runs = runs.clone();
        let throttle = progress::Throttle::new(Duration::from_secs_f64(a.progress_every_s));
        let logs = SweepLogs::new(&plan, &indices, &a.out_dir);
        sweep::ProgressHook(Arc::new(move |i: usize, p: Progress| {
            runs.update(i, &p);
            if throttle.ready() {
                let line = runs.line(started.elapsed().as_secs_f64());
                let (part, warning) = logs.report(&runs);
                if let Some(w) = warning {
                    eprintln!("warning: {w}");
                }
                eprintln!("{line}; {part}");
            }
        }))
    });
    let on_done = |o: &sweep::RunOutcome| {
        runs.end(o.index);
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let r = &plan.runs[o.index];
        match &o.result {
            Ok((rep, st)) if !quiet => eprintln!(
                "[{n}/{total}] ok     #{} {} : {:.1} s simulated in {:.1} s, {} contacts, {:.2} MB{}",
                o.index,
                o.path.display(),
                rep.end_time_s,
                o.wall_s,
                rep.contacts,
                st.file_bytes as f64 / 1e6,
                if rep.interrupted { " (interrupted)" } else { "" }
            ),
            Ok(_) => {}
            Err(e) => eprintln!(
                "[{n}/{total}] FAILED #{} {} ({}, seed {}): {e}",
                o.index,
                o.path.display(),
                r.condition,
                r.seed
            ),
        }
    };
    let opts = sweep::ExecOptions {
        jobs,
        force: a.force,
        interrupt: interrupt.clone(),
        threads_per_run: usize::try_from(a.threads_per_run).unwrap_or(1),
        writer: a.writer.options(WriterOptions::default().channel_capacity),
        progress: hook,
    };
    let outcomes = sweep::execute(&plan, &indices, &a.out_dir, &opts, &on_done);
    let failed: Vec<&sweep::RunOutcome> = outcomes.iter().filter(|o| o.result.is_err()).collect();
    let interrupted = interrupt.load(std::sync::atomic::Ordering::Relaxed)
        || outcomes
            .iter()
            .any(|o| matches!(&o.result, Ok((r, _)) if r.interrupted));
    if !quiet {
        eprintln!(
            "{} of {} runs finished in {:.1} s wall ({} jobs), {} failed; logs and {} in {}",
            outcomes.len() - failed.len(),
            total,
            started.elapsed().as_secs_f64(),
            jobs.min(total.max(1)),
            failed.len(),
            if kind == sweep::Kind::Study {
                "study.json, manifest.json/.csv"
            } else {
                "manifest.json/.csv"
            },
            a.out_dir.display()
        );
    }
    if !failed.is_empty() {
        let list: Vec<String> = failed
            .iter()
            .map(|o| format!("#{} {}", o.index, o.path.display()))
            .collect();
        return Err(runtime(anyhow!(
            "{} run(s) failed: {}",
            failed.len(),
            list.join(", ")
        )));
    }
    if interrupted || outcomes.len() < total {
        eprintln!("interrupted: finished logs are complete and valid; rerun the missing runs");
        return Ok(EXIT_INTERRUPTED);
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_time_line_gives_the_extra_time_of_the_turn_steps() {
        // 300 parallel steps at 100 µs, 100 in turns at 160 µs: 6 ms, 15 % of 40 ms.
        let t = StepTimes {
            parallel_steps: 300,
            parallel_s: 0.030,
            turn_steps: 100,
            turn_s: 0.016,
        };
        assert_eq!(
            step_time_line(&t).unwrap(),
            "turn cost     0.01 s (15.0 % of the shaking's steps): 100 steps in turns at 160.0 \
             µs, 300 in parallel at 100.0 µs"
        );
        // Without turns (--no-log, or turns off): the time per parallel step, 30 ms / 300.
        let no_turns = StepTimes {
            turn_steps: 0,
            turn_s: 0.0,
            ..t
        };
        assert_eq!(
            step_time_line(&no_turns).unwrap(),
            "step time     300 steps of the shaking in parallel at 100.0 µs (no writer turns)"
        );
        let no_parallel = StepTimes {
            parallel_steps: 0,
            parallel_s: 0.0,
            ..t
        };
        assert_eq!(step_time_line(&no_parallel), None);
        assert_eq!(step_time_line(&StepTimes::default()), None);
    }

    fn options(args: &[&str]) -> RunOptions {
        let cli = Cli::try_parse_from(std::iter::once("fruitdem-sim").chain(args.iter().copied()))
            .expect("valid arguments");
        cli.run.run_options()
    }

    /// With a log the parallel step leaves the writer thread a core (one thread per core but
    /// one), but takes two on two cores; without a log it takes every core (the current rayon
    /// pool); a `--threads` given is taken as it is, log or not.
    #[test]
    fn default_threads_leave_the_writer_a_core_from_three_cores_on() {
        for (cores, threads) in [(0, 1), (1, 1), (2, 2), (3, 2), (4, 3), (8, 7), (64, 63)] {
            assert_eq!(log_threads(cores), threads, "{cores} cores");
        }
        let cores = cores();
        let expected = if cores == 2 { 2 } else { (cores - 1).max(1) };
        assert_eq!(options(&[]).threads, Some(expected));
        assert_eq!(options(&["--out", "x.mcap"]).threads, Some(expected));
        assert_eq!(options(&["--no-log"]).threads, None);
        assert_eq!(options(&["--threads", "3"]).threads, Some(3));
        assert_eq!(options(&["--threads", "3", "--no-log"]).threads, Some(3));
    }

    /// `--writer-turns` maps to the run's option, `auto` by default.
    #[test]
    fn writer_turns_are_auto_unless_told() {
        assert_eq!(options(&[]).writer_turns, WriterTurns::Auto);
        assert_eq!(
            options(&["--writer-turns", "auto"]).writer_turns,
            WriterTurns::Auto
        );
        assert_eq!(
            options(&["--writer-turns", "on"]).writer_turns,
            WriterTurns::On
        );
        assert_eq!(
            options(&["--writer-turns", "off"]).writer_turns,
            WriterTurns::Off
        );
    }

    /// The log watch reports the log's size (nothing before the file exists), its forecast
    /// from 5 s of shaking on, and the disk warning once when the forecast is more than the
    /// real free space of the disk (here, a shaking planned for 10^15 s).
    #[cfg(unix)]
    #[test]
    fn the_log_watch_gives_the_size_the_forecast_and_the_disk_warning_once() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mcap");
        let mut w = LogWatch::new(&path, Duration::ZERO);
        let at = |time_s, total_s, settling| Progress {
            time_s,
            total_s,
            settling,
        };
        assert_eq!(w.report(&at(1.0, 12.0, true)), (None, None));
        std::fs::write(&path, vec![0u8; 1_000]).unwrap();
        assert_eq!(
            w.report(&at(2.0, 1e15, false)),
            (Some("log 1.0 kB".into()), None)
        );
        std::fs::write(&path, vec![0u8; 2_000]).unwrap();
        // 1,000 B in 5 s of shaking, 200 B/s for 10^15 s more: 2·10^17 B.
        let (line, warning) = w.report(&at(7.0, 1e15, false));
        assert_eq!(
            line.as_deref(),
            Some("log 2.0 kB, about 200000000.00 GB at the end")
        );
        let warning = warning.expect("no disk holds 2·10^17 B");
        assert!(warning.contains("but its disk has"), "{warning}");
        assert_eq!(w.report(&at(8.0, 1e15, false)).1, None, "once only");
        assert!(free_bytes(dir.path()).is_some_and(|b| b > 0));
        // Within its interval it gives the part of its last look, without looking.
        let mut slow = LogWatch::new(&path, Duration::from_secs(3600));
        let first = slow.report(&at(1.0, 12.0, true));
        assert_eq!(first, (Some("log 2.0 kB".into()), None));
        std::fs::write(&path, vec![0u8; 3_000]).unwrap();
        assert_eq!(slow.report(&at(2.0, 12.0, true)), first);
    }

    /// More threads of parallel steps than cores is a warning naming the options, the
    /// total and the cores; one thread per run, or no more threads in all than cores, is not.
    #[test]
    fn more_step_threads_than_cores_is_a_warning() {
        let w = oversubscription("--threads 3", 3, 1, 2).expect("3 threads on 2 cores");
        assert!(
            w.starts_with("--threads 3: 3 threads of parallel steps on 2 cores."),
            "{w}"
        );
        assert!(w.ends_with("use at most 2 in all"), "{w}");
        let w = oversubscription("two runs", 2, 2, 3).expect("2 × 2 threads on 3 cores");
        assert!(
            w.starts_with("two runs: 4 threads of parallel steps on 3 cores."),
            "{w}"
        );
        assert!(oversubscription("x", 3, 1, 1)
            .unwrap()
            .contains(" on 1 core."));
        assert!(oversubscription("x", usize::MAX, 2, 8).is_some());
        for (threads, runs, cores) in [(2, 1, 2), (2, 2, 4), (1, 64, 2), (1, 1, 1), (4, 1, 64)] {
            assert_eq!(oversubscription("x", threads, runs, cores), None);
        }
    }

    /// `run` warns only for a `--threads` given, and only when the step runs in parallel
    /// (from `--parallel-min-apples` apples on).
    #[test]
    fn the_run_warns_only_for_a_parallel_step() {
        let run = |args: &[&str]| {
            let cli =
                Cli::try_parse_from(std::iter::once("fruitdem-sim").chain(args.iter().copied()))
                    .expect("valid arguments");
            cli.run
        };
        let three = run(&["--threads", "3"]);
        assert!(three
            .threads_warning(DEFAULT_PARALLEL_MIN_APPLES, 2)
            .is_some());
        assert_eq!(
            three.threads_warning(DEFAULT_PARALLEL_MIN_APPLES - 1, 2),
            None
        );
        assert_eq!(three.threads_warning(5_000, 3), None);
        let always = run(&["--threads", "3", "--parallel-min-apples", "0"]);
        assert!(always.threads_warning(25, 2).is_some());
        assert_eq!(run(&[]).threads_warning(5_000, 1), None);
    }
}
