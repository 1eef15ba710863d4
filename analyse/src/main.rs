//! `fruitdem-analyse`: bruise analysis of fruitdem MCAP logs. Parses arguments and calls the
//! library. Exit codes: 0 success (also for an interrupted run whose file is complete: a
//! warning is printed), 1 error (unreadable, corrupt, not MCAP, unknown schema version),
//! 2 usage error (bad arguments, bad model file), 3 incomplete log (results cover every complete
//! chunk; the report says up to what time).
use anyhow::Context;
use clap::{Args, Parser, Subcommand, ValueEnum};
use fruitdem_analyse::model::{builtin, toml_file};
use fruitdem_analyse::reader::human_duration;
use fruitdem_analyse::report::{self, text, Report};
use fruitdem_analyse::sites::SiteRule;
use fruitdem_analyse::summarise::{expand_inputs, summarise_with, GroupBy};
use fruitdem_analyse::{analyse_path, AnalyseError, Options};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "fruitdem-analyse",
    version,
    about = "Bruise damage from fruitdem MCAP logs, with models chosen at analysis time",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args, Debug)]
struct ModelArgs {
    /// Bruise model: paper (default), energy, hertz-stress, regression, or a model .toml file.
    /// Repeat to compute several models side by side in one pass.
    #[arg(long = "model", value_name = "NAME|FILE.toml")]
    models: Vec<String>,
    /// Start of the time window, in seconds of shaking time (since shaking started), inclusive.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    from_s: Option<f64>,
    /// End of the time window, in seconds of shaking time, exclusive.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    to_s: Option<f64>,
    /// Also count impacts of the settling phase (before shaking starts).
    #[arg(long)]
    include_settling: bool,
    /// Group impacts into a site when closer than this on the apple surface (m); default: the
    /// bruise radius of the larger impact.
    #[arg(long, value_name = "M")]
    site_radius_m: Option<f64>,
    /// How repeated impacts at one site combine.
    #[arg(long, value_enum, default_value_t = SiteRuleArg::Max)]
    site_rule: SiteRuleArg,
    /// Threads that apply the models, each to every n-th apple (1 to 64; the results are the
    /// same for any number); default: 2 on a machine with two cores or more when apples ×
    /// models is at least 1,000, else 1.
    #[arg(long, value_name = "N")]
    model_threads: Option<usize>,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Log files (`-` for stdin); two or more are compared in one report.
    #[arg(value_name = "LOG.mcap")]
    inputs: Vec<String>,
    #[command(flatten)]
    model: ModelArgs,
    /// Print JSON (stable field names with units) on stdout instead of the text report.
    #[arg(long)]
    json: bool,
    /// Write summary.csv, apples.csv, sites.csv and histogram.csv into DIR.
    #[arg(long, value_name = "DIR")]
    csv: Option<PathBuf>,
    /// Write the damage histogram as SVG (series side by side).
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,
    /// List every bruise site in the text report.
    #[arg(long)]
    sites: bool,
    /// Where stderr is not a terminal, print a progress line at most every S seconds of wall
    /// time (0: at every read of the input); on a terminal one line is updated in place.
    #[arg(long, value_name = "S", default_value_t = 30.0, allow_negative_numbers = true,
          value_parser = parse_progress_every)]
    progress_every_s: f64,
    /// No progress on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(Copy, Clone, Debug, ValueEnum)]
enum SiteRuleArg {
    /// Site depth, diameter, surface and volume are the maxima over its impacts.
    Max,
    /// Depth and diameter are maxima; surface and volume are summed (upper bound).
    Cumulative,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Built-in bruise models.
    Model {
        #[command(subcommand)]
        action: ModelCommand,
    },
    /// Mean and spread of the average per-apple maximum bruise depth over many logs, per
    /// condition.
    Summarise(SummariseArgs),
}

#[derive(Subcommand, Debug)]
enum ModelCommand {
    /// Write a built-in model as a commented TOML file on stdout.
    Write {
        /// paper, energy, hertz-stress or regression.
        name: String,
    },
    /// List the built-in models.
    List,
    /// Check a model file.
    Check {
        /// The model file.
        file: PathBuf,
    },
}

#[derive(Args, Debug)]
struct SummariseArgs {
    /// Log files or directories of *.mcap logs.
    #[arg(required = true, value_name = "DIR|LOG.mcap")]
    inputs: Vec<PathBuf>,
    /// Condition of each log: scenario (RunInfo.scenario_name), dir, regex:PATTERN on the
    /// file name (first capture group), or manifest (the run's condition in the study.json or
    /// manifest.json written by `fruitdem-sim sweep|study` next to the logs; a study is then
    /// shown per parameter with its baseline and the change against it).
    #[arg(long, default_value = "scenario")]
    group_by: String,
    #[command(flatten)]
    model: ModelArgs,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Write an SVG chart of the group means with ±1 sd.
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,
    /// Print a line with the logs read so far and the time left at most every S seconds of
    /// wall time (0: after every log).
    #[arg(long, value_name = "S", default_value_t = 30.0, allow_negative_numbers = true,
          value_parser = parse_progress_every)]
    progress_every_s: f64,
    /// No progress lines on stderr.
    #[arg(long)]
    quiet: bool,
}

/// `--progress-every-s`: a finite number of seconds ≥ 0.
fn parse_progress_every(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!(
            "`{text}` is not a number of seconds ≥ 0; give e.g. --progress-every-s 30 \
             (0 = at every report)"
        )),
    }
}

fn options(m: &ModelArgs, progress: bool) -> Result<Options, AnalyseError> {
    let specs = if m.models.is_empty() {
        vec!["paper".to_string()]
    } else {
        m.models.clone()
    };
    let models = specs
        .iter()
        .map(|s| toml_file::resolve(s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut opts = Options {
        models,
        from_s: m.from_s,
        to_s: m.to_s,
        include_settling: m.include_settling,
        site_radius_m: m.site_radius_m,
        site_rule: match m.site_rule {
            SiteRuleArg::Max => SiteRule::Max,
            SiteRuleArg::Cumulative => SiteRule::Cumulative,
        },
        ..Options::default()
    };
    opts.model_threads = m.model_threads;
    opts.read.progress = progress;
    opts.validate()?;
    Ok(opts)
}

fn fail(e: &anyhow::Error) -> ExitCode {
    eprintln!("error: {e:#}");
    let code = e
        .downcast_ref::<AnalyseError>()
        .map(|a| a.exit_code())
        .or_else(|| e.downcast_ref::<toml_file::ModelError>().map(|_| 2))
        .unwrap_or(1);
    ExitCode::from(code as u8)
}

/// Write `text` to standard output. A reader that has gone away (`... | head`) is not an
/// error: the rest of the output is dropped, as other command-line tools do.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("cannot write to standard output"),
    }
}

fn run(args: RunArgs) -> anyhow::Result<u8> {
    if args.inputs.is_empty() {
        eprintln!("error: give at least one log file (or `-` for stdin); see --help");
        return Ok(2);
    }
    let mut opts = options(&args.model, !args.quiet)?;
    opts.read.progress_lines_every_s = args.progress_every_s;
    let mut analyses = Vec::new();
    for input in &args.inputs {
        analyses.push(analyse_path(input, &opts)?);
    }
    if args.json {
        emit(&format!("{}\n", Report::new(&opts, &analyses).to_json()))?;
    } else {
        emit(&text::render(&analyses, args.sites))?;
    }
    if let Some(dir) = &args.csv {
        report::csv::write_dir(dir, &analyses)
            .with_context(|| format!("cannot write CSV files into {}", dir.display()))?;
    }
    if let Some(p) = &args.plot {
        std::fs::write(p, report::svg::histogram(&analyses))
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    let mut code = 0;
    for a in &analyses {
        for line in text::status_lines(a) {
            eprintln!("{}: {line}", a.input);
        }
        if !a.log.complete {
            code = 3;
        }
    }
    Ok(code)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<u8> = match cli.command {
        None => run(cli.run),
        Some(Command::Model { action }) => match action {
            ModelCommand::List => {
                emit(&builtin::NAMES.map(|n| format!("{n}\n")).concat()).map(|()| 0)
            }
            ModelCommand::Write { name } => match builtin::toml_text(&name) {
                Some(t) => emit(t).map(|()| 0),
                None => {
                    eprintln!(
                        "error: no built-in model `{name}`; use one of {}",
                        builtin::NAMES.join(", ")
                    );
                    Ok(2)
                }
            },
            ModelCommand::Check { file } => toml_file::load_model_file(&file)
                .map(|m| {
                    println!(
                        "{}: model {} ({}) is valid",
                        file.display(),
                        m.name(),
                        m.kind()
                    );
                    0
                })
                .map_err(anyhow::Error::from),
        },
        Some(Command::Summarise(a)) => (|| {
            let opts = options(&a.model, false)?;
            let group = GroupBy::parse(&a.group_by)?;
            let paths = expand_inputs(&a.inputs)?;
            let started = std::time::Instant::now();
            let every = std::time::Duration::from_secs_f64(a.progress_every_s);
            let mut last = started;
            let total = paths.len();
            let mut on_log = |k: usize, p: &str| {
                let now = std::time::Instant::now();
                if a.quiet || k == total || now.duration_since(last) < every {
                    return;
                }
                last = now;
                let el = now.duration_since(started).as_secs_f64();
                eprintln!(
                    "summarise: {k} of {total} logs read, {} elapsed, about {} left (last: {p})",
                    human_duration(el),
                    human_duration(el * (total - k) as f64 / k as f64)
                );
            };
            let s = summarise_with(&paths, &group, &opts, &mut on_log)?;
            if a.json {
                emit(&format!("{}\n", s.to_json()))?;
            } else {
                emit(&s.to_table())?;
            }
            if let Some(p) = &a.plot {
                std::fs::write(p, s.to_svg())
                    .with_context(|| format!("cannot write {}", p.display()))?;
            }
            for (p, why) in &s.incomplete {
                eprintln!("warning: left out {p}: {why}");
            }
            Ok(if s.incomplete.is_empty() { 0 } else { 3 })
        })(),
    };
    match result {
        Ok(c) => ExitCode::from(c),
        Err(e) => fail(&e),
    }
}
