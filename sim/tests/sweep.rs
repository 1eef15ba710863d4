//! `fruitdem-sim sweep` and `study`: overrides through the TOML tree, the expanded run list,
//! byte-identical logs against single runs, manifests, array indices and failing runs.
use fruitdem_sim::scenario;
use fruitdem_sim::sweep::{self, Override};
use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::printed_bytes;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fruitdem-sim"))
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    bin()
        .current_dir(dir)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .args(args)
        .output()
        .expect("the binary starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn mcaps(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".mcap"))
        .collect();
    v.sort();
    v
}

/// A tiny scenario file: signal1 with 3 apples and a short ramp, written by `preset write`
/// and edited as text (so the test does not go through the sweep code).
fn tiny_scenario(dir: &Path, friction: &str, name: &str) -> std::path::PathBuf {
    let out = run_in(dir, &["preset", "write", "signal1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let edited = text
        .replace("count = 25", "count = 3")
        .replace("ramp_up_s = 1.0", "ramp_up_s = 0.1")
        .replace(
            "friction_apple_apple = 0.27",
            &format!("friction_apple_apple = {friction}"),
        );
    assert_ne!(edited, text);
    assert!(edited.contains(&format!("friction_apple_apple = {friction}")));
    let p = dir.join(name);
    std::fs::write(&p, edited).unwrap();
    p
}

#[test]
fn override_applies_any_key_and_rejects_a_wrong_one() {
    let base = scenario::preset("signal1").unwrap();
    let o = |k: &str, v: &str| Override {
        key: k.into(),
        value: v.into(),
    };
    // A float key given an integer, a nested table, an optional table switched on, a string.
    let s = sweep::apply_overrides(
        &base,
        &[
            o("drive.acceleration_amplitude_m_per_s2", "10"),
            o("time.settling.max_time_s", "3.5"),
            o("apples.random.count", "7"),
            o("contact.side", "red"),
        ],
        "test",
    )
    .unwrap();
    match &s.drive {
        scenario::DriveConfig::Sine {
            acceleration_amplitude_m_per_s2,
            ..
        } => assert_eq!(*acceleration_amplitude_m_per_s2, Some(10.0)),
        other => panic!("drive changed kind: {other:?}"),
    }
    assert_eq!(s.time.settling.max_time_s, 3.5);
    assert_eq!(s.apples.random.as_ref().unwrap().count, 7);
    assert_eq!(s.contact.side, scenario::SideMode::Red);
    // Everything else unchanged.
    let mut back = s.clone();
    back.drive = base.drive.clone();
    back.time.settling.max_time_s = base.time.settling.max_time_s;
    back.apples = base.apples.clone();
    back.contact.side = base.contact.side;
    assert_eq!(back, base);

    // A misspelt key gets the loader's error naming the key.
    let e = sweep::apply_overrides(&base, &[o("contact.frictoin_apple_apple", "0.2")], "ctx")
        .unwrap_err()
        .to_string();
    assert!(e.contains("contact.frictoin_apple_apple"), "{e}");
    assert!(e.contains("friction_apple_apple"), "{e}");
    // A value of the wrong type too.
    let e = sweep::apply_overrides(&base, &[o("apples.random.count", "many")], "ctx")
        .unwrap_err()
        .to_string();
    assert!(e.contains("count"), "{e}");
    // A path through a value.
    let e = sweep::apply_overrides(&base, &[o("seed.x", "1")], "ctx")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`seed` is a value"), "{e}");
}

#[test]
fn plans_expand_factorial_and_one_at_a_time() {
    let base = sweep::Base {
        label: "signal1".into(),
        scenario: scenario::preset("signal1").unwrap(),
        source: None,
    };
    let p = |k: &str, v: &[&str]| sweep::Parameter {
        key: k.into(),
        values: v.iter().map(|s| s.to_string()).collect(),
    };
    let params = vec![
        p("contact.friction_apple_apple", &["0.2", "0.35"]),
        p("drive.ramp_up_s", &["0.5", "1", "2"]),
    ];
    let seeds = [4u64, 5];
    let f = sweep::plan(
        sweep::Kind::Sweep,
        std::slice::from_ref(&base),
        &sweep::Design::Factorial(params.clone()),
        Some(&seeds),
        &[],
    )
    .unwrap();
    assert_eq!(f.runs.len(), 2 * 3 * 2);
    let s = sweep::plan(
        sweep::Kind::Study,
        std::slice::from_ref(&base),
        &sweep::Design::OneAtATime(params),
        Some(&seeds),
        &[],
    )
    .unwrap();
    // Baseline + 2 + 3 settings, two seeds each.
    assert_eq!(s.runs.len(), (1 + 2 + 3) * 2);
    assert_eq!(s.runs[0].file, "signal1__baseline__seed4.mcap");
    assert_eq!(s.runs[1].seed, 5);
    assert_eq!(
        s.runs[2].file,
        "signal1__contact.friction_apple_apple=0.2__seed4.mcap"
    );
    assert_eq!(s.runs[2].scenario.contact.friction_apple_apple, 0.2);
    assert_eq!(s.runs[0].scenario.contact.friction_apple_apple, 0.27);
    // The baseline values recorded per parameter are the preset's.
    assert_eq!(s.parameters[0].baseline, vec![Some("0.27".to_string())]);
    assert_eq!(s.parameters[1].baseline, vec![Some("1.0".to_string())]);
    // Indices are positions; file names are unique.
    for (i, r) in s.runs.iter().enumerate() {
        assert_eq!(r.index, i);
    }
    let mut files: Vec<&String> = s.runs.iter().map(|r| &r.file).collect();
    files.sort();
    files.dedup();
    assert_eq!(files.len(), s.runs.len());
}

#[test]
fn sweep_log_is_byte_identical_to_the_same_run_alone() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = tiny_scenario(d, "0.27", "tiny.toml");
    let out = run_in(
        d,
        &[
            "sweep",
            "--scenario",
            base.to_str().unwrap(),
            "--set",
            "contact.friction_apple_apple=0.2,0.35",
            "--seeds",
            "1..2",
            "--duration-s",
            "0.2",
            "--jobs",
            "2",
            "--out-dir",
            "runs",
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let runs = d.join("runs");
    assert_eq!(
        mcaps(&runs),
        vec![
            "tiny__contact.friction_apple_apple=0.2__seed1.mcap",
            "tiny__contact.friction_apple_apple=0.2__seed2.mcap",
            "tiny__contact.friction_apple_apple=0.35__seed1.mcap",
            "tiny__contact.friction_apple_apple=0.35__seed2.mcap",
        ]
    );
    // One progress line per finished run.
    assert_eq!(stderr(&out).matches("] ok ").count(), 4, "{}", stderr(&out));
    // The same setting run alone from an edited file.
    let single = tiny_scenario(d, "0.35", "tiny_035.toml");
    let out = run_in(
        d,
        &[
            "--scenario",
            single.to_str().unwrap(),
            "--seed",
            "2",
            "--duration-s",
            "0.2",
            "--out",
            "alone.mcap",
            "--quiet",
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let a = std::fs::read(d.join("alone.mcap")).unwrap();
    let b =
        std::fs::read(runs.join("tiny__contact.friction_apple_apple=0.35__seed2.mcap")).unwrap();
    assert!(a.len() > 1000);
    assert!(
        a == b,
        "sweep log differs from the single run ({} vs {} bytes)",
        b.len(),
        a.len()
    );
    // A different seed gives a different log (the comparison can fail).
    let c =
        std::fs::read(runs.join("tiny__contact.friction_apple_apple=0.35__seed1.mcap")).unwrap();
    assert!(a != c);
    // The manifest lists each run's file, setting and seed.
    let m = std::fs::read_to_string(runs.join("manifest.json")).unwrap();
    assert!(m.contains("\"file\": \"tiny__contact.friction_apple_apple=0.2__seed2.mcap\""));
    assert!(m.contains("\"seed\": 2"));
    let csv = std::fs::read_to_string(runs.join("manifest.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    // Running again refuses to overwrite (exit 2, nothing run).
    let out = run_in(
        d,
        &[
            "sweep",
            "--scenario",
            base.to_str().unwrap(),
            "--set",
            "contact.friction_apple_apple=0.2,0.35",
            "--seeds",
            "1..2",
            "--duration-s",
            "0.2",
            "--out-dir",
            "runs",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("already exists"), "{}", stderr(&out));
}

#[test]
fn writer_flags_of_a_sweep_give_the_bytes_of_the_run_alone_with_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = tiny_scenario(d, "0.27", "tiny.toml");
    let writer = ["--log-format", "v2", "--zstd-level", "7", "--no-viewer"];
    let mut args = vec![
        "sweep",
        "--scenario",
        base.to_str().unwrap(),
        "--seeds",
        "3..3",
        "--duration-s",
        "0.2",
        "--out-dir",
        "runs",
        "--quiet",
    ];
    args.extend(writer);
    let out = run_in(d, &args);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(mcaps(&d.join("runs")), vec!["tiny__baseline__seed3.mcap"]);
    let swept = std::fs::read(d.join("runs/tiny__baseline__seed3.mcap")).unwrap();
    let mut args = vec![
        "--scenario",
        base.to_str().unwrap(),
        "--seed",
        "3",
        "--duration-s",
        "0.2",
        "--out",
        "alone.mcap",
        "--quiet",
    ];
    args.extend(writer);
    let out = run_in(d, &args);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let alone = std::fs::read(d.join("alone.mcap")).unwrap();
    assert!(swept == alone, "{} vs {} bytes", swept.len(), alone.len());
    // The flags took effect: v2 contact topics, no v1 contact or viewer channels.
    let topics: std::collections::BTreeSet<String> = mcap::MessageStream::new(&swept)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert!(topics.contains("/v2/contact/peak"), "{topics:?}");
    assert!(topics.contains("/apples/state"), "{topics:?}");
    for absent in ["/contact/peak", "/apples/points", "/scene"] {
        assert!(!topics.contains(absent), "{absent} in {topics:?}");
    }
}

#[test]
fn wrong_key_in_set_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_in(
        dir.path(),
        &[
            "sweep",
            "--preset",
            "signal1",
            "--set",
            "drive.acceleration_amplitude=10,12",
            "--out-dir",
            "runs",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    assert!(e.contains("drive.acceleration_amplitude"), "{e}");
    assert!(e.contains("acceleration_amplitude_m_per_s2"), "{e}");
    assert!(!dir.path().join("runs").exists());
}

#[test]
fn list_and_array_index_run_exactly_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = tiny_scenario(d, "0.27", "tiny.toml");
    let args = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "study",
            "--scenario",
            base.to_str().unwrap(),
            "--vary",
            "drive.ramp_up_s=0.05,0.2",
            "--seeds",
            "2",
            "--duration-s",
            "0.1",
            "--out-dir",
            "runs",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let a = args(&["--list"]);
    let out = run_in(d, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let list = String::from_utf8(out.stdout).unwrap();
    // (baseline + 2 values) × 2 seeds.
    assert_eq!(list.lines().count(), 6, "{list}");
    let line3 = list.lines().nth(3).unwrap();
    assert!(line3.trim_start().starts_with("3  "), "{line3}");
    let file3 = line3.split_whitespace().nth(1).unwrap().to_string();
    assert!(!d.join("runs").exists(), "--list runs nothing");

    let a = args(&["--array-index", "3"]);
    let out = run_in(d, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(mcaps(&d.join("runs")), vec![file3.clone()]);
    let manifest1 = std::fs::read(d.join("runs/study.json")).unwrap();

    // The same through SLURM_ARRAY_TASK_ID; the manifest is the same bytes.
    let a = args(&[]);
    let out = bin()
        .current_dir(d)
        .env("SLURM_ARRAY_TASK_ID", "0")
        .args(&a)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let files = mcaps(&d.join("runs"));
    assert_eq!(files.len(), 2);
    assert!(files.contains(
        &list
            .lines()
            .next()
            .unwrap()
            .split_whitespace()
            .nth(1)
            .unwrap()
            .to_string()
    ));
    assert_eq!(std::fs::read(d.join("runs/study.json")).unwrap(), manifest1);
    assert_eq!(
        std::fs::read(d.join("runs/manifest.json")).unwrap(),
        manifest1
    );

    // Out of range: exit 2 with the range.
    let a = args(&["--array-index", "6"]);
    let out = run_in(d, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("0-5"), "{}", stderr(&out));
}

#[test]
fn a_failing_run_is_reported_and_the_others_finish() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = tiny_scenario(d, "0.27", "tiny.toml");
    // The log of seed 2 cannot be created: a directory holds its name.
    std::fs::create_dir_all(d.join("runs/tiny__baseline__seed2.mcap")).unwrap();
    let out = run_in(
        d,
        &[
            "sweep",
            "--scenario",
            base.to_str().unwrap(),
            "--seeds",
            "1..3",
            "--duration-s",
            "0.1",
            "--jobs",
            "1",
            "--force",
            "--out-dir",
            "runs",
        ],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let e = stderr(&out);
    assert!(e.contains("FAILED #1"), "{e}");
    assert!(e.contains("1 run(s) failed"), "{e}");
    assert_eq!(
        mcaps(&d.join("runs"))
            .into_iter()
            .filter(|f| d.join("runs").join(f).is_file())
            .collect::<Vec<_>>(),
        vec!["tiny__baseline__seed1.mcap", "tiny__baseline__seed3.mcap"]
    );
}

#[test]
fn sigint_finishes_the_running_log_and_starts_no_more_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two signal3 runs of 120 s shaking (far longer than the test waits), one at a time.
    let child = bin()
        .current_dir(d)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .args([
            "sweep",
            "--preset",
            "signal3",
            "--seeds",
            "1..2",
            "--duration-s",
            "120",
            "--jobs",
            "1",
            "--out-dir",
            "runs",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the first log exists and has data, then interrupt.
    let first = d.join("runs/signal3__baseline__seed1.mcap");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&first).map_or(0, |m| m.len()) < 100_000 {
        assert!(
            t0.elapsed().as_secs() < 60,
            "the first run did not start writing"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    assert_eq!(
        mcaps(&d.join("runs")),
        vec!["signal3__baseline__seed1.mcap"]
    );
    let bytes = std::fs::read(&first).unwrap();
    assert!(bytes.ends_with(b"\x89MCAP0\r\n"), "log not finished");
    assert!(stderr(&out).contains("(interrupted)"), "{}", stderr(&out));
}

/// A sweep prints its progress (runs done, runs going on, the share of all runs' simulated
/// time) at every run's every progress report with `--progress-every-s 0`, and nothing with
/// `--quiet`.
#[test]
fn a_sweep_reports_its_progress() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = tiny_scenario(d, "0.27", "tiny.toml");
    let args = [
        "sweep",
        "--scenario",
        base.to_str().unwrap(),
        "--seeds",
        "2",
        "--duration-s",
        "2",
        "--jobs",
        "1",
        "--no-viewer",
        "--progress-every-s",
        "0",
        "--out-dir",
    ];
    let out = run_in(d, &[&args[..], &["runs"]].concat());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let e = stderr(&out);
    let lines: Vec<&str> = e
        .lines()
        .filter(|l| l.starts_with("sweep: ") || l.contains("] ok "))
        .collect();
    let first_ok = lines.iter().position(|l| l.contains("] ok ")).unwrap();
    let (before, after) = lines.split_at(first_ok);
    let after: Vec<&&str> = after[1..]
        .iter()
        .filter(|l| l.starts_with("sweep: "))
        .collect();
    // Each run of 2 s of shaking after its settling passes ≥ 2 reports (10,000 steps each).
    assert!(before.len() >= 2 && after.len() >= 2, "{e}");
    assert!(
        before
            .iter()
            .all(|l| l.starts_with("sweep: 0 of 2 runs done, 1 running (")),
        "{e}"
    );
    assert!(
        after
            .iter()
            .all(|l| l.starts_with("sweep: 1 of 2 runs done, 1 running (")),
        "{e}"
    );
    let share = |l: &str| -> f64 {
        let s = l.split_once("); ").unwrap().1.split_once(" %").unwrap().0;
        s.parse().unwrap()
    };
    let shares: Vec<f64> = before
        .iter()
        .map(|l| share(l))
        .chain(after.iter().map(|l| share(l)))
        .collect();
    assert!(shares.windows(2).all(|w| w[0] <= w[1]), "{e}");
    // The second run's reports come after the first run is done: more than half of the whole.
    assert!(
        shares[..before.len()].iter().all(|&s| s > 0.0 && s <= 50.0),
        "{e}"
    );
    assert!(
        shares[before.len()..]
            .iter()
            .all(|&s| s > 50.0 && s <= 100.0),
        "{e}"
    );
    // Each line ends with the logs' size so far; once the first run has ended, with a
    // forecast of their size at the end, at least the size so far, and the last one within
    // 25 % of the two logs' sizes (the runs differ only by their seed).
    let sizes = |l: &str| -> (f64, Option<f64>) {
        let part = l.split_once("; logs ").unwrap_or_else(|| panic!("{l}")).1;
        match part.split_once(", about ") {
            Some((now, end)) => (
                printed_bytes(now),
                Some(printed_bytes(end.strip_suffix(" at the end").unwrap())),
            ),
            None => (printed_bytes(part), None),
        }
    };
    let total: f64 = ["tiny__baseline__seed1.mcap", "tiny__baseline__seed2.mcap"]
        .iter()
        .map(|f| std::fs::metadata(d.join("runs").join(f)).unwrap().len() as f64)
        .sum();
    for l in &after {
        let (now, end) = sizes(l);
        let end = end.unwrap_or_else(|| panic!("no forecast after a run ended: {e}"));
        assert!(end >= now && now <= total, "{l}");
    }
    let last = sizes(after.last().unwrap()).1.unwrap();
    assert!(
        (last - total).abs() <= 0.25 * total,
        "{last} against {total}: {e}"
    );
    let out = run_in(d, &[&args[..], &["quiet", "--quiet"]].concat());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(stderr(&out), "");
}
