//! Sweeps and one-at-a-time studies: many scenarios or seeds, each run to its own log, in
//! parallel on one machine (issues 5 and 6).
//!
//! - Overrides `key.path=value` are applied to the scenario's TOML value tree (the resolved
//!   scenario from [`crate::scenario::try_to_toml`]), and the result is parsed again with the
//!   normal loader ([`crate::scenario::parse_str`]) and validated, so that any scenario key,
//!   present or future, can be swept, and a wrong key gets the loader's clear error.
//! - A [`Plan`] is the deterministic, indexed list of runs: a full factorial over the `--set`
//!   parameters ([`Design::Factorial`], the sweep) or the baseline plus one parameter changed
//!   at a time ([`Design::OneAtATime`], the study), for each base scenario and each seed.
//! - Each run is written to `<base>__<setting>__seed<N>.mcap` (see [`file_name`]); the plan is
//!   written as `manifest.json` / `manifest.csv` (and `study.json` for a study) by
//!   [`write_manifest`]. The manifest depends only on the plan, so every task of a cluster job
//!   array writes the same bytes.
//! - [`execute`] runs the selected runs on `jobs` worker threads; each run is single-threaded
//!   (plus its log writer thread) and its log is byte-identical to running the same scenario
//!   alone with `fruitdem-sim`. A failing run is reported and the others continue.
use crate::log::{LogWriter, WriterOptions, WriterStats};
use crate::run::{run_with_options, Progress, RunControl, RunOptions, RunReport};
use crate::scenario::{self, Scenario, ScenarioError, Warning};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Format tag of `manifest.json` / `study.json`.
pub const MANIFEST_FORMAT: &str = "fruitdem-sweep-manifest-1";
/// File name of the manifest.
pub const MANIFEST_JSON: &str = "manifest.json";
/// File name of the manifest as CSV.
pub const MANIFEST_CSV: &str = "manifest.csv";
/// File name of the study description (studies only; same content as the manifest).
pub const STUDY_JSON: &str = "study.json";
/// Condition label of a study's baseline runs.
pub const BASELINE: &str = "baseline";

/// Errors of planning or running a sweep.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A bad command-line specification (option, problem including the fix).
    #[error("{option}: {problem}")]
    Spec {
        /// The option, e.g. `--set`.
        option: String,
        /// What is wrong and how to fix it.
        problem: String,
    },
    /// An override produced an invalid scenario.
    #[error("{context}: {cause}")]
    Scenario {
        /// Which base and overrides.
        context: String,
        /// The loader's or validator's error (names the key and the fix).
        cause: Box<ScenarioError>,
    },
    /// An output file exists.
    #[error("{path} already exists; use --force to overwrite, or choose another --out-dir")]
    Exists {
        /// The file.
        path: String,
    },
    /// File system error.
    #[error("{path}: {cause}")]
    Io {
        /// The file or directory.
        path: String,
        /// The cause.
        cause: std::io::Error,
    },
}

fn spec(option: &str, problem: impl Into<String>) -> SweepError {
    SweepError::Spec {
        option: option.to_string(),
        problem: problem.into(),
    }
}

/// A base scenario of a sweep (a preset or a scenario file).
#[derive(Debug, Clone)]
pub struct Base {
    /// Label used in file names and conditions: the preset name or the file stem.
    pub label: String,
    /// The scenario (before overrides).
    pub scenario: Scenario,
    /// The file it came from, if any (named in errors).
    pub source: Option<PathBuf>,
}

/// One override `key = value`; `value` is TOML value text (a bare word counts as a string).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Override {
    /// Dotted key path, e.g. `contact.friction_apple_apple` or `apples.explicit[0].radius_m`.
    pub key: String,
    /// The value as given.
    pub value: String,
}

/// A parameter and the values it takes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Parameter {
    /// Dotted key path.
    pub key: String,
    /// Values as given (TOML value text).
    pub values: Vec<String>,
}

/// Split `s` at commas that are not inside brackets, braces or quotes.
fn split_top_level(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut cur = String::new();
    for ch in s.chars() {
        match (quote, ch) {
            (Some(q), c) if c == q => {
                quote = None;
                cur.push(c);
            }
            (Some(_), c) => cur.push(c),
            (None, '"' | '\'') => {
                quote = Some(ch);
                cur.push(ch);
            }
            (None, '[' | '{') => {
                depth += 1;
                cur.push(ch);
            }
            (None, ']' | '}') => {
                depth -= 1;
                cur.push(ch);
            }
            (None, ',') if depth == 0 => out.push(std::mem::take(&mut cur)),
            (None, c) => cur.push(c),
        }
    }
    out.push(cur);
    out.into_iter().map(|v| v.trim().to_string()).collect()
}

/// Parse `key=v1,v2,...` (option name for errors, e.g. `--set`).
pub fn parse_parameter(option: &str, s: &str) -> Result<Parameter, SweepError> {
    let (key, values) = s.split_once('=').ok_or_else(|| {
        spec(
            option,
            format!("`{s}` is not KEY=VALUES; write e.g. {option} contact.friction_apple_apple=0.2,0.27"),
        )
    })?;
    let key = key.trim().to_string();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(spec(
            option,
            format!("`{s}`: the key must be a dotted scenario key such as drive.ramp_up_s"),
        ));
    }
    let values = split_top_level(values);
    if values.iter().any(|v| v.is_empty()) {
        return Err(spec(
            option,
            format!("`{s}`: an empty value; give comma-separated values, e.g. {key}=1,2"),
        ));
    }
    Ok(Parameter { key, values })
}

/// Parse `--seeds`: `A..B` (inclusive on both ends), `A-B` (same), a comma list `1,4,9`,
/// or a single number N meaning N seeds `1..N`.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, SweepError> {
    let bad = |why: &str| {
        spec(
            "--seeds",
            format!("`{s}`: {why}; write a count N (seeds 1..N), a range A..B or a list 1,2,5"),
        )
    };
    let num = |t: &str| {
        t.trim()
            .parse::<u64>()
            .map_err(|_| bad("not a whole number"))
    };
    let s = s.trim();
    let seeds: Vec<u64> = if let Some((a, b)) = s.split_once("..").or_else(|| s.split_once('-')) {
        let (a, b) = (num(a)?, num(b.trim_start_matches('='))?);
        if b < a {
            return Err(bad("the range ends before it starts"));
        }
        (a..=b).collect()
    } else if s.contains(',') {
        s.split(',').map(num).collect::<Result<_, _>>()?
    } else {
        let n = num(s)?;
        if n == 0 {
            return Err(bad("zero seeds"));
        }
        (1..=n).collect()
    };
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != seeds.len() {
        return Err(bad("a seed is repeated"));
    }
    Ok(seeds)
}

/// The TOML value of an override's text: a TOML value if it parses as one, else a string.
fn value_of(text: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(text.into())),
        Err(_) => toml::Value::String(text.to_string()),
    }
}

/// One step of a key path: a table key with an optional array index.
fn path_steps(key: &str) -> Result<Vec<(String, Option<usize>)>, String> {
    key.split('.')
        .map(|part| {
            let part = part.trim();
            match part.split_once('[') {
                None => Ok((part.to_string(), None)),
                Some((name, rest)) => {
                    let idx = rest
                        .strip_suffix(']')
                        .and_then(|i| i.parse::<usize>().ok())
                        .ok_or_else(|| {
                            format!("`{part}`: write an array element as name[INDEX]")
                        })?;
                    Ok((name.to_string(), Some(idx)))
                }
            }
        })
        .collect()
}

/// Set `key` to `value` in the TOML tree, creating missing tables on the way (so optional
/// tables such as `contact.restitution_apple_wall` can be switched on).
fn set_path(root: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let steps = path_steps(key)?;
    let mut table = root;
    for (i, (name, idx)) in steps.iter().enumerate() {
        let last = i + 1 == steps.len();
        let here = steps[..=i]
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>()
            .join(".");
        match idx {
            None if last => {
                // Integers given for float keys stay valid: serde accepts them for f64.
                let v = match (table.get(name), value) {
                    (Some(toml::Value::Float(_)), toml::Value::Integer(n)) => {
                        toml::Value::Float(n as f64)
                    }
                    (_, v) => v,
                };
                table.insert(name.clone(), v);
                return Ok(());
            }
            None => {
                let entry = table
                    .entry(name.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                table = match entry {
                    toml::Value::Table(t) => t,
                    _ => return Err(format!("`{here}` is a value, not a table")),
                };
            }
            Some(n) => {
                let arr = match table.get_mut(name) {
                    Some(toml::Value::Array(a)) => a,
                    _ => return Err(format!("`{here}` is not an array in this scenario")),
                };
                let len = arr.len();
                let elem = arr
                    .get_mut(*n)
                    .ok_or_else(|| format!("`{here}[{n}]`: the array has {len} elements"))?;
                if last {
                    *elem = value;
                    return Ok(());
                }
                table = match elem {
                    toml::Value::Table(t) => t,
                    _ => return Err(format!("`{here}[{n}]` is a value, not a table")),
                };
            }
        }
    }
    Ok(())
}

/// Apply `overrides` in order to `base` through its TOML value tree, then parse the result
/// with the normal loader. `context` names the run in errors. Not yet validated.
pub fn apply_overrides(
    base: &Scenario,
    overrides: &[Override],
    context: &str,
) -> Result<Scenario, SweepError> {
    if overrides.is_empty() {
        return Ok(base.clone());
    }
    let wrap = |cause: ScenarioError| SweepError::Scenario {
        context: context.to_string(),
        cause: Box::new(cause),
    };
    let text = scenario::try_to_toml(base).map_err(wrap)?;
    let mut table: toml::Table = toml::from_str(&text).map_err(|e| {
        wrap(ScenarioError::new(
            "",
            format!("cannot read the resolved scenario back: {e}"),
            "report this as a bug",
        ))
    })?;
    for o in overrides {
        set_path(&mut table, &o.key, value_of(&o.value)).map_err(|problem| {
            wrap(ScenarioError::new(
                o.key.clone(),
                problem,
                "give the dotted path of a key as in `fruitdem-sim preset write signal3`",
            ))
        })?;
    }
    let text = toml::to_string(&table).map_err(|e| {
        wrap(ScenarioError::new(
            "",
            format!("cannot write the overridden scenario: {e}"),
            "check the override values",
        ))
    })?;
    scenario::parse_str(&text, None).map_err(wrap)
}

/// How runs are formed from the parameters.
#[derive(Debug, Clone)]
pub enum Design {
    /// Every combination of the parameters' values (the sweep); no parameter: one run per
    /// base and seed.
    Factorial(Vec<Parameter>),
    /// The baseline plus each parameter value on its own, the others at the base's values
    /// (the study).
    OneAtATime(Vec<Parameter>),
}

/// What kind of plan this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `fruitdem-sim sweep`.
    Sweep,
    /// `fruitdem-sim study`.
    Study,
}

/// One planned run.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// Position in the plan (0-based; the Slurm array index).
    pub index: usize,
    /// Base label.
    pub base: String,
    /// The overrides of this run's setting (not the common ones, not the seed).
    pub setting: Vec<Override>,
    /// Seed.
    pub seed: u64,
    /// Log file name inside the output directory.
    pub file: String,
    /// Condition label: `<base>: <k=v, ...>` (or `<base>: baseline`), the seed left out.
    pub condition: String,
    /// The resolved, validated scenario.
    pub scenario: Scenario,
}

/// A parameter of a study with its value in each base scenario.
#[derive(Debug, Clone)]
pub struct PlanParameter {
    /// The parameter and its values.
    pub parameter: Parameter,
    /// Per base (same order as [`Plan::bases`]): the base's own value as TOML text, or
    /// `None` when the key is absent (an option that is off).
    pub baseline: Vec<Option<String>>,
}

/// The expanded, indexed list of runs.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Sweep or study.
    pub kind: Kind,
    /// Base labels, in order.
    pub bases: Vec<String>,
    /// Overrides applied to every run (e.g. `time.duration_s` from `--duration-s`).
    pub common: Vec<Override>,
    /// The parameters.
    pub parameters: Vec<PlanParameter>,
    /// Seeds per setting.
    pub seeds: Vec<u64>,
    /// The runs.
    pub runs: Vec<PlannedRun>,
    /// Distinct validation warnings (key: message), in order of first appearance.
    pub warnings: Vec<String>,
}

/// File-name-safe form of `s`: ASCII letters, digits, `.`, `-`, `=` and `_` are kept; every
/// other character becomes `_`.
pub fn safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '=' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The log file name of a run: `<base>__<key=value>[__<key=value>...]__seed<N>.mcap`, or
/// `<base>__baseline__seed<N>.mcap` without a setting (characters made safe by [`safe`]).
pub fn file_name(base: &str, setting: &[Override], seed: u64) -> String {
    let mut s = safe(base);
    if setting.is_empty() {
        s.push_str("__");
        s.push_str(BASELINE);
    }
    for o in setting {
        s.push_str("__");
        s.push_str(&safe(&format!("{}={}", o.key, o.value)));
    }
    let _ = write!(s, "__seed{seed}.mcap");
    s
}

fn condition(base: &str, setting: &[Override]) -> String {
    if setting.is_empty() {
        format!("{base}: {BASELINE}")
    } else {
        let parts: Vec<String> = setting
            .iter()
            .map(|o| format!("{}={}", o.key, o.value))
            .collect();
        format!("{base}: {}", parts.join(", "))
    }
}

/// The value at `key` in the scenario's TOML tree, as TOML text.
fn lookup(s: &Scenario, key: &str) -> Option<String> {
    let text = scenario::try_to_toml(s).ok()?;
    let table: toml::Table = toml::from_str(&text).ok()?;
    let steps = path_steps(key).ok()?;
    let mut v: &toml::Value = table.get(&steps[0].0)?;
    if let Some(i) = steps[0].1 {
        v = v.as_array()?.get(i)?;
    }
    for (name, idx) in &steps[1..] {
        v = v.as_table()?.get(name)?;
        if let Some(i) = idx {
            v = v.as_array()?.get(*i)?;
        }
    }
    Some(match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    })
}

/// Expand bases × settings × seeds into the indexed run list, applying and validating every
/// scenario. `seeds = None` keeps each base's own seed (one run per setting).
pub fn plan(
    kind: Kind,
    bases: &[Base],
    design: &Design,
    seeds: Option<&[u64]>,
    common: &[Override],
) -> Result<Plan, SweepError> {
    if bases.is_empty() {
        return Err(spec(
            "--preset/--scenario",
            "no base scenario; give --preset NAME or --scenario FILE.toml (repeatable)",
        ));
    }
    let mut labels: Vec<String> = Vec::new();
    for b in bases {
        if labels.contains(&b.label) {
            return Err(spec(
                "--preset/--scenario",
                format!(
                    "two base scenarios are both called `{}`; rename one file",
                    b.label
                ),
            ));
        }
        labels.push(b.label.clone());
    }
    let params: &[Parameter] = match design {
        Design::Factorial(p) | Design::OneAtATime(p) => p,
    };
    for (i, p) in params.iter().enumerate() {
        if params[..i].iter().any(|q| q.key == p.key) {
            return Err(spec(
                "--set/--vary",
                format!(
                    "`{}` is given twice; list all its values in one option",
                    p.key
                ),
            ));
        }
        if p.key == "seed" {
            return Err(spec("--set/--vary", "use --seeds to vary the seed"));
        }
    }
    let settings: Vec<Vec<Override>> = match design {
        Design::Factorial(p) => {
            let mut out: Vec<Vec<Override>> = vec![Vec::new()];
            for param in p {
                let mut next = Vec::new();
                for prefix in &out {
                    for v in &param.values {
                        let mut s = prefix.clone();
                        s.push(Override {
                            key: param.key.clone(),
                            value: v.clone(),
                        });
                        next.push(s);
                    }
                }
                out = next;
            }
            out
        }
        Design::OneAtATime(p) => {
            let mut out: Vec<Vec<Override>> = vec![Vec::new()];
            for param in p {
                for v in &param.values {
                    out.push(vec![Override {
                        key: param.key.clone(),
                        value: v.clone(),
                    }]);
                }
            }
            out
        }
    };
    let mut runs = Vec::new();
    let mut warnings: Vec<String> = Vec::new();
    for b in bases {
        for setting in &settings {
            let mut all: Vec<Override> = common.to_vec();
            all.extend(setting.iter().cloned());
            let ctx = format!(
                "base `{}`{}{}",
                b.label,
                b.source
                    .as_ref()
                    .map(|p| format!(" ({})", p.display()))
                    .unwrap_or_default(),
                if all.is_empty() {
                    String::new()
                } else {
                    let parts: Vec<String> = all
                        .iter()
                        .map(|o| format!("{}={}", o.key, o.value))
                        .collect();
                    format!(" with {}", parts.join(", "))
                }
            );
            let resolved = apply_overrides(&b.scenario, &all, &ctx)?;
            let seed_list: Vec<u64> = match seeds {
                Some(s) => s.to_vec(),
                None => vec![resolved.seed],
            };
            for &seed in &seed_list {
                let mut s = resolved.clone();
                s.seed = seed;
                let w: Vec<Warning> =
                    scenario::validate(&s).map_err(|cause| SweepError::Scenario {
                        context: ctx.clone(),
                        cause: Box::new(cause),
                    })?;
                for w in w {
                    let text = format!("{}: {w}", b.label);
                    if !warnings.contains(&text) {
                        warnings.push(text);
                    }
                }
                runs.push(PlannedRun {
                    index: runs.len(),
                    base: b.label.clone(),
                    setting: setting.clone(),
                    seed,
                    file: file_name(&b.label, setting, seed),
                    condition: condition(&b.label, setting),
                    scenario: s,
                });
            }
        }
    }
    for (i, r) in runs.iter().enumerate() {
        if let Some(o) = runs[..i].iter().find(|o| o.file == r.file) {
            return Err(spec(
                "--set/--vary",
                format!(
                    "runs {} ({}) and {} ({}) would both write {}; use values that differ in \
                     letters or digits",
                    o.index, o.condition, r.index, r.condition, r.file
                ),
            ));
        }
    }
    let parameters = params
        .iter()
        .map(|p| PlanParameter {
            parameter: p.clone(),
            baseline: bases
                .iter()
                .map(|b| {
                    apply_overrides(&b.scenario, common, "")
                        .ok()
                        .and_then(|s| lookup(&s, &p.key))
                })
                .collect(),
        })
        .collect();
    Ok(Plan {
        kind,
        bases: labels,
        common: common.to_vec(),
        parameters,
        seeds: runs.iter().map(|r| r.seed).fold(Vec::new(), |mut v, s| {
            if !v.contains(&s) {
                v.push(s);
            }
            v
        }),
        runs,
        warnings,
    })
}

fn json_str(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\n' => o.push_str("\\n"),
            '\r' => o.push_str("\\r"),
            '\t' => o.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(o, "\\u{:04x}", c as u32);
            }
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn json_overrides(v: &[Override]) -> String {
    let parts: Vec<String> = v
        .iter()
        .map(|o| {
            format!(
                "{{\"key\": {}, \"value\": {}}}",
                json_str(&o.key),
                json_str(&o.value)
            )
        })
        .collect();
    format!("[{}]", parts.join(", "))
}

impl Plan {
    /// The plan as JSON (`manifest.json`; also `study.json` for a study). Fields:
    /// `format`, `kind` (`sweep`|`study`), `bases`, `common` overrides, `seeds`,
    /// `parameters` (key, values, per-base `baseline` value or null), `runs` (index, file,
    /// base, condition, parameter or null, value or null, setting, seed).
    pub fn to_json(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(o, "{{");
        let _ = writeln!(o, "  \"format\": {},", json_str(MANIFEST_FORMAT));
        let kind = match self.kind {
            Kind::Sweep => "sweep",
            Kind::Study => "study",
        };
        let _ = writeln!(o, "  \"kind\": {},", json_str(kind));
        let bases: Vec<String> = self.bases.iter().map(|b| json_str(b)).collect();
        let _ = writeln!(o, "  \"bases\": [{}],", bases.join(", "));
        let _ = writeln!(o, "  \"common\": {},", json_overrides(&self.common));
        let seeds: Vec<String> = self.seeds.iter().map(|s| s.to_string()).collect();
        let _ = writeln!(o, "  \"seeds\": [{}],", seeds.join(", "));
        let _ = writeln!(o, "  \"parameters\": [");
        for (i, p) in self.parameters.iter().enumerate() {
            let values: Vec<String> = p.parameter.values.iter().map(|v| json_str(v)).collect();
            let baseline: Vec<String> = p
                .baseline
                .iter()
                .map(|b| b.as_deref().map_or("null".to_string(), json_str))
                .collect();
            let _ = writeln!(
                o,
                "    {{\"key\": {}, \"values\": [{}], \"baseline\": [{}]}}{}",
                json_str(&p.parameter.key),
                values.join(", "),
                baseline.join(", "),
                if i + 1 < self.parameters.len() {
                    ","
                } else {
                    ""
                }
            );
        }
        let _ = writeln!(o, "  ],");
        let _ = writeln!(o, "  \"runs\": [");
        for (i, r) in self.runs.iter().enumerate() {
            let (param, value) = match r.setting.as_slice() {
                [one] => (json_str(&one.key), json_str(&one.value)),
                _ => ("null".to_string(), "null".to_string()),
            };
            let _ = writeln!(
                o,
                "    {{\"index\": {}, \"file\": {}, \"base\": {}, \"condition\": {}, \
                 \"parameter\": {param}, \"value\": {value}, \"setting\": {}, \"seed\": {}}}{}",
                r.index,
                json_str(&r.file),
                json_str(&r.base),
                json_str(&r.condition),
                json_overrides(&r.setting),
                r.seed,
                if i + 1 < self.runs.len() { "," } else { "" }
            );
        }
        let _ = writeln!(o, "  ]");
        let _ = writeln!(o, "}}");
        o
    }

    /// The plan as CSV: `index,file,base,condition,seed,setting` (setting as `k=v;k=v`).
    pub fn to_csv(&self) -> String {
        fn q(s: &str) -> String {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        }
        let mut o = String::from("index,file,base,condition,seed,setting\n");
        for r in &self.runs {
            let setting: Vec<String> = r
                .setting
                .iter()
                .map(|s| format!("{}={}", s.key, s.value))
                .collect();
            let _ = writeln!(
                o,
                "{},{},{},{},{},{}",
                r.index,
                q(&r.file),
                q(&r.base),
                q(&r.condition),
                r.seed,
                q(&setting.join(";"))
            );
        }
        o
    }

    /// The plan as a readable list (`--list`): index, file, condition, seed.
    pub fn to_list(&self) -> String {
        let mut o = String::new();
        for r in &self.runs {
            let _ = writeln!(
                o,
                "{:>5}  {}  [{} | seed {}]",
                r.index, r.file, r.condition, r.seed
            );
        }
        o
    }
}

fn write_atomic(path: &Path, text: &str) -> Result<(), SweepError> {
    let io = |cause| SweepError::Io {
        path: path.display().to_string(),
        cause,
    };
    // A per-process temporary name, so concurrent array tasks never write into one file.
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Create `dir` and write `manifest.json`, `manifest.csv` (and `study.json` for a study).
pub fn write_manifest(plan: &Plan, dir: &Path) -> Result<(), SweepError> {
    std::fs::create_dir_all(dir).map_err(|cause| SweepError::Io {
        path: dir.display().to_string(),
        cause,
    })?;
    let json = plan.to_json();
    write_atomic(&dir.join(MANIFEST_JSON), &json)?;
    write_atomic(&dir.join(MANIFEST_CSV), &plan.to_csv())?;
    if plan.kind == Kind::Study {
        write_atomic(&dir.join(STUDY_JSON), &json)?;
    }
    Ok(())
}

/// How to execute a plan.
#[derive(Debug, Clone)]
pub struct ExecOptions {
    /// Worker threads (runs at the same time); at least 1.
    pub jobs: usize,
    /// Overwrite existing logs.
    pub force: bool,
    /// Set to stop every run at its next step (each log is finished as a valid file).
    pub interrupt: Arc<AtomicBool>,
    /// Threads of each run's parallel contact pass (only used from
    /// `physics::world::DEFAULT_PARALLEL_MIN_APPLES` apples on; results do not depend on it).
    /// Default 1: the runs themselves are the parallelism.
    pub threads_per_run: usize,
    /// How each log is written (format, zstd level, viewer channels), the same for every run.
    pub writer: WriterOptions,
    /// Called from a run's thread with the run's plan index at each of its progress reports
    /// (every [`crate::run::PROGRESS_EVERY_STEPS`] steps).
    pub progress: Option<ProgressHook>,
}

/// A progress callback shared by the runs of a sweep (see [`ExecOptions::progress`]).
#[derive(Clone)]
pub struct ProgressHook(pub Arc<dyn Fn(usize, Progress) + Send + Sync>);

impl std::fmt::Debug for ProgressHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressHook")
    }
}

/// The result of one run.
#[derive(Debug)]
pub struct RunOutcome {
    /// Index in the plan.
    pub index: usize,
    /// The log file.
    pub path: PathBuf,
    /// The run's report and the writer's figures, or the error text.
    pub result: Result<(RunReport, WriterStats), String>,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

/// Run one scenario to `path` exactly as `fruitdem-sim --scenario ... --out path` with the
/// same writer flags does (same recorded TOML, same writer options), so the bytes are
/// identical; the contact pass uses `threads` threads (no effect on the results), and
/// `progress` gets the run's progress reports.
pub fn run_to_file(
    s: &Scenario,
    path: &Path,
    force: bool,
    interrupt: Arc<AtomicBool>,
    threads: usize,
    writer: &WriterOptions,
    progress: Option<Box<dyn FnMut(Progress) + Send>>,
) -> Result<(RunReport, WriterStats), String> {
    let toml_text = scenario::try_to_toml(s).map_err(|e| e.to_string())?;
    let mut writer = LogWriter::create(path, force, writer.clone()).map_err(|e| e.to_string())?;
    let mut control = RunControl {
        interrupt,
        progress,
    };
    let options = RunOptions {
        threads: Some(threads.max(1)),
        ..RunOptions::default()
    };
    let result = run_with_options(s, &toml_text, writer.sink(), &mut control, &options);
    let stats = writer
        .finish()
        .map_err(|e| format!("writing the event log: {e}"))?;
    match result {
        Ok(r) => Ok((r, stats)),
        Err(e) => Err(format!("{e}; the log holds the run up to the failure")),
    }
}

/// Check that none of the selected runs' logs exists (unless `force`).
pub fn check_outputs(
    plan: &Plan,
    indices: &[usize],
    dir: &Path,
    force: bool,
) -> Result<(), SweepError> {
    if force {
        return Ok(());
    }
    for &i in indices {
        let p = dir.join(&plan.runs[i].file);
        if p.exists() {
            return Err(SweepError::Exists {
                path: p.display().to_string(),
            });
        }
    }
    Ok(())
}

/// Run the runs `indices` of `plan` into `dir` on `opts.jobs` threads. `on_done` is called
/// (from the worker threads, one at a time) as each run finishes. Returns the outcomes in
/// plan order. A failing run does not stop the others.
pub fn execute(
    plan: &Plan,
    indices: &[usize],
    dir: &Path,
    opts: &ExecOptions,
    on_done: &(dyn Fn(&RunOutcome) + Sync),
) -> Vec<RunOutcome> {
    let next = AtomicUsize::new(0);
    let outcomes: Mutex<Vec<RunOutcome>> = Mutex::new(Vec::new());
    let report_lock = Mutex::new(());
    let jobs = opts.jobs.clamp(1, indices.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&i) = indices.get(k) else { break };
                if opts.interrupt.load(Ordering::Relaxed) {
                    break;
                }
                let r = &plan.runs[i];
                let path = dir.join(&r.file);
                let t0 = Instant::now();
                let progress = opts.progress.clone().map(|h| {
                    Box::new(move |p: Progress| (h.0)(i, p)) as Box<dyn FnMut(Progress) + Send>
                });
                let result = run_to_file(
                    &r.scenario,
                    &path,
                    opts.force,
                    opts.interrupt.clone(),
                    opts.threads_per_run,
                    &opts.writer,
                    progress,
                );
                let outcome = RunOutcome {
                    index: i,
                    path,
                    result,
                    wall_s: t0.elapsed().as_secs_f64(),
                };
                {
                    let _g = report_lock.lock().unwrap_or_else(|p| p.into_inner());
                    on_done(&outcome);
                }
                outcomes
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push(outcome);
            });
        }
    });
    let mut v = outcomes.into_inner().unwrap_or_else(|p| p.into_inner());
    v.sort_by_key(|o| o.index);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_forms() {
        assert_eq!(parse_seeds("1..4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_seeds("3").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_seeds("5,2,9").unwrap(), vec![5, 2, 9]);
        assert_eq!(parse_seeds("0-2").unwrap(), vec![0, 1, 2]);
        assert!(parse_seeds("4..2").is_err());
        assert!(parse_seeds("1,1").is_err());
        assert!(parse_seeds("x").is_err());
        assert!(parse_seeds("0").is_err());
    }

    #[test]
    fn parameter_split_respects_brackets() {
        let p = parse_parameter("--set", "a.b=[0.2, 1.2],[0.1,1.0],3").unwrap();
        assert_eq!(p.key, "a.b");
        assert_eq!(p.values, vec!["[0.2, 1.2]", "[0.1,1.0]", "3"]);
        assert!(parse_parameter("--set", "nokey").is_err());
        assert!(parse_parameter("--set", "a=1,,2").is_err());
    }

    #[test]
    fn file_names_are_safe() {
        let n = file_name(
            "my scenario",
            &[Override {
                key: "box.material".into(),
                value: "\"foam/x\"".into(),
            }],
            7,
        );
        assert_eq!(n, "my_scenario__box.material=_foam_x___seed7.mcap");
        assert_eq!(file_name("s", &[], 1), "s__baseline__seed1.mcap");
    }
}
