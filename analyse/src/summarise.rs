//! Summaries over many logs (sweeps, studies): per condition, the mean and spread over logs of
//! the run's average per-apple maximum bruise depth.
//!
//! Conditions come from `--group-by`: `scenario` (RunInfo.scenario_name, default), `dir` (the
//! log's parent directory) or `regex:PATTERN` (first capture group of the PATTERN match on the
//! file name, or the whole match when it has no group) or `manifest` (the `condition` of the
//! log's entry in the `manifest.json` or `study.json` that `fruitdem-sim sweep`/`study` wrote
//! into the log's directory; conditions then keep the manifest's order, and a study's table
//! and chart are laid out per parameter with the baseline marked, see [`Study`]). The spread is
//! the sample standard deviation (n − 1 in the denominator; absent for a single log).
//! Incomplete logs, and logs of runs that stopped on an error (RunSummary.error), are left out
//! and listed.
use crate::analysis::{analyse_path, LogAnalysis, Options};
use crate::error::AnalyseError;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How logs are grouped into conditions.
#[derive(Debug, Clone)]
pub enum GroupBy {
    /// RunInfo.scenario_name.
    Scenario,
    /// The log's parent directory.
    Dir,
    /// First capture group (or whole match) of a regex on the file name.
    Regex(regex::Regex),
    /// The run's `condition` in the sweep manifest of the log's directory.
    Manifest,
}

/// One parameter of a study, from `study.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct StudyParameter {
    /// Dotted scenario key.
    pub key: String,
    /// Values as given on the command line.
    pub values: Vec<String>,
    /// Per base: the base scenario's own value (`None`: the key is absent, an option off).
    pub baseline: Vec<Option<String>>,
}

/// One run of a manifest.
#[derive(Debug, Clone, serde::Deserialize)]
struct ManifestRun {
    file: String,
    condition: String,
}

/// `manifest.json` / `study.json` as written by `fruitdem-sim sweep|study`.
#[derive(Debug, Clone, serde::Deserialize)]
struct ManifestFile {
    format: String,
    kind: String,
    bases: Vec<String>,
    parameters: Vec<StudyParameter>,
    runs: Vec<ManifestRun>,
}

/// Layout of a study (or sweep) summary taken from its manifest.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Study {
    /// `sweep` or `study`.
    pub kind: String,
    /// Base scenario labels.
    pub bases: Vec<String>,
    /// Parameters, in order.
    pub parameters: Vec<StudyParameter>,
}

/// Manifest format tag this reader understands.
pub const MANIFEST_FORMAT: &str = "fruitdem-sweep-manifest-1";

fn read_manifest(dir: &Path) -> Result<ManifestFile, AnalyseError> {
    let candidates = [dir.join("study.json"), dir.join("manifest.json")];
    let path = candidates
        .iter()
        .find(|p| p.is_file())
        .ok_or_else(|| AnalyseError::Options {
            option: "--group-by manifest",
            problem: format!(
                "no study.json or manifest.json in {}; group by scenario, dir or regex:PATTERN, \
                 or summarise the directory written by `fruitdem-sim sweep|study`",
                dir.display()
            ),
        })?;
    let text = std::fs::read_to_string(path).map_err(|cause| AnalyseError::Io {
        path: path.display().to_string(),
        cause,
    })?;
    let m: ManifestFile = serde_json::from_str(&text).map_err(|e| AnalyseError::Options {
        option: "--group-by manifest",
        problem: format!("{}: not a sweep manifest: {e}", path.display()),
    })?;
    if m.format != MANIFEST_FORMAT {
        return Err(AnalyseError::Options {
            option: "--group-by manifest",
            problem: format!(
                "{}: format {:?}, this analyser reads {MANIFEST_FORMAT:?}",
                path.display(),
                m.format
            ),
        });
    }
    Ok(m)
}

/// Manifests by directory, read once each.
#[derive(Default)]
struct Manifests {
    by_dir: BTreeMap<PathBuf, ManifestFile>,
}

impl Manifests {
    fn get(&mut self, dir: &Path) -> Result<&ManifestFile, AnalyseError> {
        if !self.by_dir.contains_key(dir) {
            let m = read_manifest(dir)?;
            self.by_dir.insert(dir.to_path_buf(), m);
        }
        self.by_dir.get(dir).ok_or_else(|| AnalyseError::Options {
            option: "--group-by manifest",
            problem: "manifest cache".into(),
        })
    }

    /// (condition, its position in the manifest) of the log `path`.
    fn condition(&mut self, path: &str) -> Result<(String, usize), AnalyseError> {
        let p = Path::new(path);
        let dir = p.parent().unwrap_or(Path::new("")).to_path_buf();
        let dir = if dir.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            dir
        };
        let file = p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let m = self.get(&dir)?;
        let run = m
            .runs
            .iter()
            .find(|r| r.file == file)
            .ok_or_else(|| AnalyseError::Options {
                option: "--group-by manifest",
                problem: format!(
                    "{path} is not listed in the manifest of {}; summarise only the logs of \
                     one sweep or study per directory",
                    dir.display()
                ),
            })?;
        let cond = run.condition.clone();
        let order = m
            .runs
            .iter()
            .position(|r| r.condition == cond)
            .unwrap_or(usize::MAX);
        Ok((cond, order))
    }
}

impl GroupBy {
    /// Parse `scenario`, `dir` or `regex:PATTERN`.
    pub fn parse(s: &str) -> Result<Self, AnalyseError> {
        match s {
            "scenario" => Ok(GroupBy::Scenario),
            "dir" => Ok(GroupBy::Dir),
            "manifest" => Ok(GroupBy::Manifest),
            _ => {
                match s.strip_prefix("regex:") {
                    Some(p) => regex::Regex::new(p).map(GroupBy::Regex).map_err(|e| {
                        AnalyseError::Options {
                            option: "--group-by",
                            problem: format!("bad regex {p:?}: {e}"),
                        }
                    }),
                    None => Err(AnalyseError::Options {
                        option: "--group-by",
                        problem: format!(
                            "`{s}`: use scenario, dir, manifest or regex:PATTERN (e.g. regex:amp([0-9.]+))"
                        ),
                    }),
                }
            }
        }
    }

    fn key(&self, path: &str, a: &LogAnalysis) -> Result<String, AnalyseError> {
        match self {
            GroupBy::Manifest => Err(AnalyseError::Options {
                option: "--group-by",
                problem: "manifest grouping is resolved by summarise".into(),
            }),
            GroupBy::Scenario => Ok(a.log.scenario_name.clone()),
            GroupBy::Dir => Ok(Path::new(path)
                .parent()
                .map(|p| p.display().to_string())
                .unwrap_or_default()),
            GroupBy::Regex(re) => {
                let file = Path::new(path)
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_else(|| path.to_string());
                let caps = re.captures(&file).ok_or_else(|| AnalyseError::Options {
                    option: "--group-by",
                    problem: format!(
                        "the regex {:?} does not match the file name {file:?} of {path}",
                        re.as_str()
                    ),
                })?;
                Ok(caps
                    .get(1)
                    .or_else(|| caps.get(0))
                    .map(|m| m.as_str().to_string())
                    .unwrap_or_default())
            }
        }
    }
}

/// Statistics of one condition under one model.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GroupStat {
    /// Condition name.
    pub group: String,
    /// Model name.
    pub model: String,
    /// Logs in the condition.
    pub logs: usize,
    /// Mean over logs of the run's average per-apple maximum depth (mm).
    pub mean_avg_max_depth_mm: Option<f64>,
    /// Sample standard deviation of the same (mm); `None` for fewer than two logs.
    pub sd_avg_max_depth_mm: Option<f64>,
    /// Smallest run average (mm).
    pub min_avg_max_depth_mm: Option<f64>,
    /// Largest run average (mm).
    pub max_avg_max_depth_mm: Option<f64>,
    /// Mean over logs of the run's average per-apple total volume (mm³).
    pub mean_avg_total_volume_mm3: Option<f64>,
    /// Sample standard deviation of the same (mm³).
    pub sd_avg_total_volume_mm3: Option<f64>,
    /// The logs, in the order read.
    pub inputs: Vec<String>,
    /// Each log's average per-apple maximum depth (mm), same order.
    pub avg_max_depth_mm: Vec<f64>,
    /// With `--group-by manifest` for a study: mean minus the mean of the same base's
    /// baseline under the same model (mm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub change_vs_baseline_mm: Option<f64>,
}

/// A summary over many logs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// [`crate::report::JSON_FORMAT`].
    pub format: &'static str,
    /// One entry per (condition, model), conditions sorted by name.
    pub groups: Vec<GroupStat>,
    /// Logs left out because they are incomplete or their run stopped on an error, with the
    /// reason.
    pub incomplete: Vec<(String, String)>,
    /// With `--group-by manifest`: the sweep's or study's layout.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub study: Option<Study>,
}

/// Mean and sample standard deviation.
pub fn mean_sd(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.len() > 1)
        .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), sd)
}

/// Expand directories into their `*.mcap` files (sorted by name); files are kept as given.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<String>, AnalyseError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let rd = std::fs::read_dir(p).map_err(|cause| AnalyseError::Io {
                path: p.display().to_string(),
                cause,
            })?;
            let mut files: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "mcap") && f.is_file())
                .collect();
            files.sort();
            out.extend(files.into_iter().map(|f| f.display().to_string()));
        } else {
            out.push(p.display().to_string());
        }
    }
    if out.is_empty() {
        return Err(AnalyseError::Options {
            option: "INPUTS",
            problem: "no .mcap logs found; give log files or directories holding them".into(),
        });
    }
    Ok(out)
}

/// Analyse every log and summarise per condition.
pub fn summarise(
    paths: &[String],
    group_by: &GroupBy,
    opts: &Options,
) -> Result<Summary, AnalyseError> {
    summarise_with(paths, group_by, opts, &mut |_, _| {})
}

/// [`summarise`], calling `on_log(k, path)` after the k-th log (1-based, in `paths` order) has
/// been read (for progress).
pub fn summarise_with(
    paths: &[String],
    group_by: &GroupBy,
    opts: &Options,
    on_log: &mut dyn FnMut(usize, &str),
) -> Result<Summary, AnalyseError> {
    // (group, model index) → (inputs, depths, volumes)
    type Acc = (Vec<String>, Vec<f64>, Vec<f64>);
    let mut acc: BTreeMap<(usize, String, usize), Acc> = BTreeMap::new();
    let mut incomplete = Vec::new();
    let mut manifests = Manifests::default();
    // Resolve every manifest condition first, so a log missing from the manifest fails fast.
    let mut conds: Vec<(String, usize)> = Vec::new();
    if matches!(group_by, GroupBy::Manifest) {
        for p in paths {
            conds.push(manifests.condition(p)?);
        }
    }
    for (pi, p) in paths.iter().enumerate() {
        let a = analyse_path(p, opts)?;
        on_log(pi + 1, p);
        if !a.log.complete {
            incomplete.push((
                p.clone(),
                format!(
                    "log is incomplete: data up to t = {:.3} s ({})",
                    a.log.data_up_to_s,
                    a.log.incomplete_reason.clone().unwrap_or_default()
                ),
            ));
            continue;
        }
        if let Some(e) = &a.log.run_error {
            // A run that stopped on an error (e.g. instability) covers a shorter, different run.
            incomplete.push((p.clone(), format!("the run stopped on an error: {e}")));
            continue;
        }
        let (key, order) = match conds.get(pi) {
            Some((c, o)) => (c.clone(), *o),
            None => (group_by.key(p, &a)?, 0),
        };
        for (mi, m) in a.models.iter().enumerate() {
            let e = acc.entry((order, key.clone(), mi)).or_default();
            e.0.push(p.clone());
            if let Some(d) = m.summary.mean_max_depth_mm {
                e.1.push(d);
            }
            if let Some(v) = m.summary.mean_total_volume_mm3 {
                e.2.push(v);
            } else if m.summary.impacts_above_threshold == 0 && !m.defines_depth {
                e.2.push(0.0);
            }
        }
    }
    let mut groups: Vec<GroupStat> = acc
        .into_iter()
        .map(|((_, group, mi), (inputs, depths, vols))| {
            let (md, sd) = mean_sd(&depths);
            let (mv, sv) = mean_sd(&vols);
            GroupStat {
                group,
                model: opts.models[mi].name().to_string(),
                logs: inputs.len(),
                mean_avg_max_depth_mm: md,
                sd_avg_max_depth_mm: sd,
                min_avg_max_depth_mm: depths.iter().copied().reduce(f64::min),
                max_avg_max_depth_mm: depths.iter().copied().reduce(f64::max),
                mean_avg_total_volume_mm3: mv,
                sd_avg_total_volume_mm3: sv,
                inputs,
                avg_max_depth_mm: depths,
                change_vs_baseline_mm: None,
            }
        })
        .collect();
    let mut study = None;
    if matches!(group_by, GroupBy::Manifest) {
        // One layout for the summary: that of the first directory.
        if let Some(m) = manifests.by_dir.values().next() {
            study = Some(Study {
                kind: m.kind.clone(),
                bases: m.bases.clone(),
                parameters: m.parameters.clone(),
            });
            if m.kind == "study" {
                let base_of: BTreeMap<String, String> = m
                    .bases
                    .iter()
                    .map(|b| (format!("{b}: baseline"), b.clone()))
                    .collect();
                let baselines: Vec<(String, String, Option<f64>)> = groups
                    .iter()
                    .filter_map(|g| {
                        base_of
                            .get(&g.group)
                            .map(|b| (b.clone(), g.model.clone(), g.mean_avg_max_depth_mm))
                    })
                    .collect();
                for g in &mut groups {
                    let base = g.group.split(": ").next().unwrap_or("");
                    let bl = baselines
                        .iter()
                        .find(|(b, m, _)| b == base && *m == g.model)
                        .and_then(|(_, _, v)| *v);
                    g.change_vs_baseline_mm = match (g.mean_avg_max_depth_mm, bl) {
                        (Some(x), Some(b)) => Some(x - b),
                        _ => None,
                    };
                }
            }
        }
    }
    Ok(Summary {
        format: crate::report::JSON_FORMAT,
        groups,
        incomplete,
        study,
    })
}

fn o(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3}")).unwrap_or_else(|| "-".into())
}

impl Summary {
    /// The summary as a readable table.
    pub fn to_table(&self) -> String {
        let width = self
            .groups
            .iter()
            .map(|g| g.group.chars().count())
            .max()
            .unwrap_or(0)
            .max(30);
        let study = self.study.as_ref().is_some_and(|s| s.kind == "study");
        let mut s = format!(
            "{:<width$} {:<14} {:>5} {:>10} {:>10} {:>10} {:>10} {:>12}{}\n",
            "group",
            "model",
            "logs",
            "mean_mm",
            "sd_mm",
            "min_mm",
            "max_mm",
            "mean_vol_mm3",
            if study { "  vs_baseline_mm" } else { "" }
        );
        for g in &self.groups {
            let change = if study {
                format!("  {:>14}", o(g.change_vs_baseline_mm))
            } else {
                String::new()
            };
            s.push_str(&format!(
                "{:<width$} {:<14} {:>5} {:>10} {:>10} {:>10} {:>10} {:>12}{change}\n",
                g.group,
                g.model,
                g.logs,
                o(g.mean_avg_max_depth_mm),
                o(g.sd_avg_max_depth_mm),
                o(g.min_avg_max_depth_mm),
                o(g.max_avg_max_depth_mm),
                o(g.mean_avg_total_volume_mm3)
            ));
        }
        s.push_str("(values: average over all apples of the per-apple maximum bruise depth; mean and sample sd over logs)\n");
        for (p, why) in &self.incomplete {
            s.push_str(&format!("left out {p}: {why}\n"));
        }
        s
    }

    /// The summary as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// An SVG bar chart of the group means with ±1 sd error bars, one series per model; for a
    /// study (`--group-by manifest`), one panel per parameter (see [`Summary::study_svg`]).
    pub fn to_svg(&self) -> String {
        if let Some(st) = self.study.as_ref().filter(|s| s.kind == "study") {
            return self.study_svg(st);
        }
        let mut cats: Vec<String> = self.groups.iter().map(|g| g.group.clone()).collect();
        cats.dedup();
        let mut models: Vec<String> = Vec::new();
        for g in &self.groups {
            if !models.contains(&g.model) {
                models.push(g.model.clone());
            }
        }
        let series: Vec<crate::report::svg::Series> = models
            .iter()
            .map(|m| {
                let find = |c: &String| self.groups.iter().find(|g| &g.group == c && &g.model == m);
                crate::report::svg::Series {
                    label: m.clone(),
                    values: cats
                        .iter()
                        .map(|c| find(c).and_then(|g| g.mean_avg_max_depth_mm).unwrap_or(0.0))
                        .collect(),
                    errors: Some(
                        cats.iter()
                            .map(|c| find(c).and_then(|g| g.sd_avg_max_depth_mm).unwrap_or(0.0))
                            .collect(),
                    ),
                }
            })
            .collect();
        crate::report::svg::grouped_bars(
            "Average per-apple maximum bruise depth per condition (mean ± sd over logs)",
            "condition",
            "average maximum bruise depth (mm)",
            &cats,
            &series,
        )
    }
}

impl Summary {
    /// A study chart: one panel per (parameter, model); in each, the baseline (marked, shaded)
    /// and each value of the parameter along x, one bar per base scenario, mean ± sd over
    /// seeds of the average per-apple maximum bruise depth.
    pub fn study_svg(&self, st: &Study) -> String {
        let mut models: Vec<String> = Vec::new();
        for g in &self.groups {
            if !models.contains(&g.model) {
                models.push(g.model.clone());
            }
        }
        let find = |cond: &str, model: &str| {
            self.groups
                .iter()
                .find(|g| g.group == cond && g.model == model)
        };
        let mut panels = Vec::new();
        for model in &models {
            for p in &st.parameters {
                let mut cats = vec![format!("baseline{}", baseline_note(&st.bases, &p.baseline))];
                cats.extend(p.values.iter().cloned());
                let series: Vec<crate::report::svg::Series> = st
                    .bases
                    .iter()
                    .map(|b| {
                        let conds: Vec<String> = std::iter::once(format!("{b}: baseline"))
                            .chain(p.values.iter().map(|v| format!("{b}: {}={v}", p.key)))
                            .collect();
                        crate::report::svg::Series {
                            label: b.clone(),
                            values: conds
                                .iter()
                                .map(|c| {
                                    find(c, model)
                                        .and_then(|g| g.mean_avg_max_depth_mm)
                                        .unwrap_or(0.0)
                                })
                                .collect(),
                            errors: Some(
                                conds
                                    .iter()
                                    .map(|c| {
                                        find(c, model)
                                            .and_then(|g| g.sd_avg_max_depth_mm)
                                            .unwrap_or(0.0)
                                    })
                                    .collect(),
                            ),
                        }
                    })
                    .collect();
                panels.push(crate::report::svg::grouped_bars_marked(
                    &format!("{} (model {model})", p.key),
                    &p.key,
                    "avg. max. bruise depth (mm)",
                    &cats,
                    &series,
                    Some(0),
                ));
            }
        }
        crate::report::svg::stack(
            "Study: average per-apple maximum bruise depth, mean ± sd over seeds (shaded: baseline)",
            &panels,
        )
    }
}

/// `" (0.27)"` when every base has the same baseline value, `" (signal1 0.27, ...)"` when
/// they differ, `" (off)"` when the key is absent.
fn baseline_note(bases: &[String], values: &[Option<String>]) -> String {
    let shown: Vec<String> = values
        .iter()
        .map(|v| v.clone().unwrap_or_else(|| "off".into()))
        .collect();
    match shown.first() {
        None => String::new(),
        Some(first) if shown.iter().all(|v| v == first) => format!(" ({first})"),
        Some(_) => {
            let parts: Vec<String> = bases
                .iter()
                .zip(&shown)
                .map(|(b, v)| format!("{b} {v}"))
                .collect();
            format!(" ({})", parts.join(", "))
        }
    }
}
