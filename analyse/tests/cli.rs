//! The built binary: exit codes 0/1/2/3, JSON field names, CSV, SVG, stdin, model files,
//! summarise.
mod support;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use support::*;

const R: f64 = 0.0378;
const BIN: &str = env!("CARGO_BIN_EXE_fruitdem-analyse");

fn bde(pf: f64) -> f64 {
    5.67 * pf.ln() - 18.99
}

/// One apple per force, each hit once on the floor; scenario name `name`.
fn log_with(forces: &[f64], name: &str, summary: bool) -> Vec<u8> {
    let mut info = run_info(&vec![R; forces.len()], 0.0);
    info.scenario_name = name.into();
    let mut b = LogBuilder::with_chunk_size(512);
    b.run_info(&info);
    for (i, f) in forces.iter().enumerate() {
        b.peak(&wall_peak(
            i as u64,
            1.0 + i as f64,
            i as u32,
            *f,
            0.001,
            R,
            dir_deg(180.0),
            false,
        ));
    }
    if summary {
        b.summary(10.0, false);
    }
    b.finish()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run binary")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The OS error of a missing input is in the message exactly once (not repeated by the error
/// chain).
fn assert_os_error_once(err: &str) {
    let n = err.matches("(os error 2)").count();
    assert_eq!(n, 1, "the OS error should appear once: {err}");
}

#[test]
fn missing_model_file_and_summarise_input_name_the_path_and_the_os_error_once() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "run.mcap", &log_with(&[40.0], "box", true));
    let model = dir.path().join("no-such-model.toml");
    let out = run(&[s(&log), "--model", s(&model)]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-model.toml"), "{err}");
    assert_os_error_once(&err);
    let out = run(&["summarise", s(&dir.path().join("no-such-dir"))]);
    assert_ne!(out.status.code(), Some(0));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-dir"), "{err}");
    assert_os_error_once(&err);
}

#[test]
fn exit_0_and_json_field_names() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(
        dir.path(),
        "run.mcap",
        &log_with(&[40.0, 20.0], "box", true),
    );
    let out = run(&[s(&log), "--json", "--quiet"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format"], "fruitdem-analyse/1");
    let a = &v["analyses"][0];
    assert_eq!(a["log"]["complete"], true);
    assert_eq!(a["log"]["scenario_name"], "box");
    let m = &a["models"][0];
    assert_eq!(m["model"], "paper");
    let ap = &m["apples"][0];
    for key in [
        "apple_id",
        "radius_m",
        "max_depth_mm",
        "worst_time_s",
        "worst_shaking_time_s",
        "worst_against",
        "worst_force_n",
        "impacts_above_threshold",
        "total_volume_mm3",
        "sites",
    ] {
        assert!(ap.get(key).is_some(), "apple field {key} missing: {ap}");
    }
    assert!((ap["max_depth_mm"].as_f64().unwrap() - bde(40.0)).abs() < 1e-9);
    assert_eq!(ap["worst_against"], "floor");
    let site = &ap["sites"][0];
    for key in [
        "site",
        "centre_body_unit",
        "impacts",
        "depth_mm",
        "diameter_mm",
        "surface_mm2",
        "volume_mm3",
    ] {
        assert!(site.get(key).is_some(), "site field {key} missing");
    }
    let sm = &m["summary"];
    assert!((sm["mean_max_depth_mm"].as_f64().unwrap() - bde(40.0) / 2.0).abs() < 1e-9);
    assert_eq!(sm["histogram"][0]["apples"], 1);
    assert_eq!(sm["histogram"][1]["apples"], 1);
    assert_eq!(sm["histogram"][1]["from_mm"], 1.0);
    // Text report.
    let out = run(&[s(&log), "--quiet"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("average of per-apple maximum depth"),
        "{text}"
    );
}

#[test]
fn exit_3_on_truncated_log_with_time() {
    let dir = tempfile::tempdir().unwrap();
    let full = log_with(&[40.0; 40], "box", true);
    let log = write(dir.path(), "cut.mcap", &full[..full.len() / 3]);
    let out = run(&[s(&log), "--quiet"]);
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("log is incomplete: data up to t = "), "{err}");
    let out = run(&[s(&log), "--json"]);
    assert_eq!(out.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["analyses"][0]["log"]["complete"], false);
    assert!(v["analyses"][0]["log"]["data_up_to_s"].as_f64().unwrap() > 1.0);
    // No RunSummary at all.
    let log = write(dir.path(), "nosum.mcap", &log_with(&[40.0], "box", false));
    assert_eq!(run(&[s(&log)]).status.code(), Some(3));
}

#[test]
fn exit_1_on_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let txt = write(dir.path(), "notes.mcap", b"hello, not mcap");
    let out = run(&[s(&txt)]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("notes.mcap") && err.contains("not an MCAP file"),
        "{err}"
    );
    let out = run(&[s(&dir.path().join("missing.mcap"))]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("missing.mcap"), "{err}");
    assert_os_error_once(&err);
    let mut info = run_info(&[R], 0.0);
    info.schema_version = 9;
    let mut b = LogBuilder::new();
    b.run_info(&info);
    b.summary(1.0, false);
    let v9 = write(dir.path(), "v9.mcap", &b.finish());
    let out = run(&[s(&v9)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("schema_version is 9"));
}

#[test]
fn exit_2_on_usage_and_bad_model_files() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "run.mcap", &log_with(&[40.0], "box", true));
    assert_eq!(run(&[s(&log), "--no-such-flag"]).status.code(), Some(2));
    assert_eq!(
        run(&[s(&log), "--model", "nonsense"]).status.code(),
        Some(2)
    );
    assert_eq!(
        run(&[s(&log), "--from-s", "5", "--to-s", "1"])
            .status
            .code(),
        Some(2)
    );
    for n in ["0", "65"] {
        let out = run(&[s(&log), "--model-threads", n]);
        assert_eq!(out.status.code(), Some(2), "--model-threads {n}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--model-threads") && err.contains("give 1 to 64"),
            "{err}"
        );
    }
    let bad = write(
        dir.path(),
        "bad.toml",
        b"kind = \"hertz-stress\"\nname = \"h\"\nfailure_stress_mpa = 0.3\n",
    );
    let out = run(&[s(&log), "--model", s(&bad)]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("failure_stress_mpa"),
        "{err}"
    );
    let neg = write(
        dir.path(),
        "neg.toml",
        b"kind = \"hertz-stress\"\nname = \"h\"\nfailure_stress_pa = -1.0\n",
    );
    let out = run(&[s(&log), "--model", s(&neg)]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("neg.toml") && err.contains("failure_stress_pa") && err.contains("fix"),
        "{err}"
    );
}

#[test]
fn model_write_round_trips_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(
        dir.path(),
        "run.mcap",
        &log_with(&[40.0, 60.0], "box", true),
    );
    let out = run(&["model", "write", "hertz-stress"]);
    assert_eq!(out.status.code(), Some(0));
    let model = write(dir.path(), "h.toml", &out.stdout);
    let a = run(&[s(&log), "--json", "--model", s(&model)]);
    let b = run(&[s(&log), "--json", "--model", "hertz-stress"]);
    assert_eq!(a.status.code(), Some(0));
    let va: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    let vb: serde_json::Value = serde_json::from_slice(&b.stdout).unwrap();
    assert_eq!(va["analyses"][0]["models"], vb["analyses"][0]["models"]);
    assert_eq!(run(&["model", "write", "nope"]).status.code(), Some(2));
}

#[test]
fn two_inputs_csv_plot_and_stdin() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.mcap", &log_with(&[40.0, 60.0], "box", true));
    let b = write(
        dir.path(),
        "b.mcap",
        &log_with(&[30.0, 35.0, 90.0], "box", true),
    );
    let csv = dir.path().join("csv");
    let svg = dir.path().join("h.svg");
    let out = run(&[s(&a), s(&b), "--csv", s(&csv), "--plot", s(&svg), "--quiet"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("== comparison =="), "{text}");
    let apples = std::fs::read_to_string(csv.join("apples.csv")).unwrap();
    assert!(apples.starts_with("input,model,apple_id,radius_m,max_depth_mm,"));
    assert_eq!(apples.lines().count(), 1 + 2 + 3);
    let summary = std::fs::read_to_string(csv.join("summary.csv")).unwrap();
    let row_b = summary.lines().nth(2).unwrap();
    let mean_b: f64 = row_b.split(',').nth(4).unwrap().parse().unwrap();
    assert!((mean_b - (bde(30.0) + bde(35.0) + bde(90.0)) / 3.0).abs() < 1e-9);
    for f in ["sites.csv", "histogram.csv"] {
        assert!(csv.join(f).exists());
    }
    let svg = std::fs::read_to_string(svg).unwrap();
    assert!(svg.starts_with("<svg"));
    assert!(
        svg.contains("a.mcap") && svg.contains("b.mcap"),
        "legend names both inputs"
    );
    // stdin.
    let mut child = Command::new(BIN)
        .args(["-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(&std::fs::read(&a).unwrap())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        (v["analyses"][0]["models"][0]["summary"]["mean_max_depth_mm"]
            .as_f64()
            .unwrap()
            - (bde(40.0) + bde(60.0)) / 2.0)
            .abs()
            < 1e-9
    );
}

/// The lines of the standard error of a successful run with `args` that start with `prefix`.
fn stderr_lines(args: &[&str], prefix: &str) -> Vec<String> {
    let out = run(args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter(|l| l.starts_with(prefix))
        .map(str::to_string)
        .collect()
}

/// Reading a log with a standard error that is not a terminal (here a pipe) prints whole
/// progress lines: at every read with `--progress-every-s 0`, none at the default interval
/// (30 s) in a short job or with `--quiet`; a negative interval is a usage error.
#[test]
fn progress_lines_where_standard_error_is_not_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "one.mcap", &log_with(&[40.0, 60.0], "x", true));
    let size = std::fs::metadata(&log).unwrap().len() as f64 / 1e6;
    let lines = |args: &[&str]| stderr_lines(args, "progress: ");
    let every = lines(&[s(&log), "--progress-every-s", "0"]);
    assert!(!every.is_empty());
    let whole = format!("of {size:.1} MB read (");
    assert!(
        every
            .iter()
            .all(|l| l.starts_with("progress: ") && l.contains("one.mcap: ") && l.contains(&whole)),
        "{every:?}"
    );
    // The share read grows from line to line (up to the data section's end: the reader stops
    // there, the summary section after it is not needed).
    let pct: Vec<f64> = every
        .iter()
        .map(|l| {
            l.split_once("read (")
                .unwrap()
                .1
                .split_once(" %")
                .unwrap()
                .0
                .parse()
                .unwrap()
        })
        .collect();
    assert!(pct.windows(2).all(|w| w[0] <= w[1]), "{every:?}");
    assert!(pct[pct.len() - 1] > 0.0, "{every:?}");
    assert!(lines(&[s(&log)]).is_empty());
    assert!(lines(&[s(&log), "--progress-every-s", "0", "--quiet"]).is_empty());
    let out = run(&[s(&log), "--progress-every-s", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--progress-every-s"));
}

/// `summarise` tells how far it is: a line after each log but the last with
/// `--progress-every-s 0`, none at the default interval (30 s) in a short job or with `--quiet`;
/// a negative interval is a usage error.
#[test]
fn summarise_reports_the_logs_read() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "lo_s1.mcap", &log_with(&[40.0], "lo", true));
    write(dir.path(), "lo_s2.mcap", &log_with(&[50.0], "lo", true));
    write(dir.path(), "hi_s1.mcap", &log_with(&[80.0], "hi", true));
    let d = s(dir.path());
    let lines = |args: &[&str]| stderr_lines(args, "summarise: ");
    let every = lines(&["summarise", d, "--progress-every-s", "0"]);
    assert_eq!(every.len(), 2, "{every:?}");
    assert!(
        every[0].starts_with("summarise: 1 of 3 logs read, "),
        "{every:?}"
    );
    assert!(
        every[1].starts_with("summarise: 2 of 3 logs read, "),
        "{every:?}"
    );
    assert!(
        every.iter().all(|l| l.contains(" left (last: ")),
        "{every:?}"
    );
    assert!(lines(&["summarise", d]).is_empty());
    assert!(lines(&["summarise", d, "--progress-every-s", "0", "--quiet"]).is_empty());
    let out = run(&["summarise", d, "--progress-every-s", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("--progress-every-s") && e.contains("≥ 0"), "{e}");
}

#[test]
fn summarise_groups_mean_and_sd() {
    let dir = tempfile::tempdir().unwrap();
    // Condition "lo": run averages (bde(40)) and (bde(50)); condition "hi": bde(80).
    write(dir.path(), "lo_s1.mcap", &log_with(&[40.0], "lo", true));
    write(dir.path(), "lo_s2.mcap", &log_with(&[50.0], "lo", true));
    write(dir.path(), "hi_s1.mcap", &log_with(&[80.0], "hi", true));
    std::fs::write(dir.path().join("ignored.txt"), "x").unwrap();
    let svg = dir.path().join("sum.svg");
    let out = run(&["summarise", s(dir.path()), "--json", "--plot", s(&svg)]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let g = v["groups"].as_array().unwrap();
    assert_eq!(g.len(), 2);
    assert_eq!(g[0]["group"], "hi");
    assert_eq!(g[1]["group"], "lo");
    assert_eq!(g[1]["logs"], 2);
    let (x1, x2) = (bde(40.0), bde(50.0));
    let mean = (x1 + x2) / 2.0;
    let sd = (((x1 - mean).powi(2) + (x2 - mean).powi(2)) / (2.0 - 1.0)).sqrt();
    assert!((g[1]["mean_avg_max_depth_mm"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert!((g[1]["sd_avg_max_depth_mm"].as_f64().unwrap() - sd).abs() < 1e-9);
    assert!(g[0]["sd_avg_max_depth_mm"].is_null());
    assert!(std::fs::read_to_string(svg).unwrap().contains("<svg"));
    // Group by a regex of the file name gives the same grouping.
    let out = run(&[
        "summarise",
        s(dir.path()),
        "--group-by",
        "regex:^([a-z]+)_",
        "--json",
    ]);
    let v2: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        v2["groups"][1]["mean_avg_max_depth_mm"],
        v["groups"][1]["mean_avg_max_depth_mm"]
    );
    // An incomplete log is left out, exit 3.
    write(dir.path(), "lo_s3.mcap", &log_with(&[99.0], "lo", false));
    let out = run(&["summarise", s(dir.path()), "--json"]);
    assert_eq!(out.status.code(), Some(3));
    let v3: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v3["groups"][1]["logs"], 2);
    assert_eq!(v3["incomplete"].as_array().unwrap().len(), 1);
}

#[test]
fn a_reader_that_goes_away_is_not_a_crash() {
    // `fruitdem-analyse run.mcap | head -1`: the reader closes the pipe before the report is
    // written. The analyser must exit normally (no panic, code 0).
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "ok.mcap",
        &log_with(&[30.0, 45.0, 60.0], "ok", true),
    );
    for args in [
        vec![s(&p), "--json"],
        vec![s(&p)],
        vec!["model", "write", "paper"],
    ] {
        let mut child = Command::new(BIN)
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Close the only read end of stdout at once: every write then fails with EPIPE.
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    }
}
