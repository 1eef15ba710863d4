//! The `fruitdem-sim` binary: exit codes, messages, no output on invalid input, overwrite
//! refusal, `validate`, `preset list/write`, and short runs that produce a log.
use std::path::Path;

mod common;
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fruitdem-sim"))
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    bin()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the binary starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

#[test]
fn unknown_key_exits_2_names_file_and_key_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.toml"),
        "[apples.random]\ncount = 3\nradius_min_m = 0.037\nradius_max_m = 0.038\n[time]\ndt = 1e-4\n",
    )
    .unwrap();
    let o = run_in(dir.path(), &["--scenario", "bad.toml", "--out", "x.mcap"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.starts_with("error: bad.toml:6:1: key `time.dt`"), "{e}");
    assert!(e.contains("did you mean `dt_s`?"), "{e}");
    assert_eq!(files_in(dir.path()), vec!["bad.toml"]);
}

#[test]
fn invalid_physics_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.toml"),
        "[apples.random]\ncount = 3\nradius_min_m = 0.039\nradius_max_m = 0.038\n",
    )
    .unwrap();
    let o = run_in(dir.path(), &["--scenario", "bad.toml", "--out", "x.mcap"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("bad.toml: key `apples.random.radius_min_m`") && e.contains("Fix:"),
        "{e}"
    );
    let o = run_in(dir.path(), &["validate", "bad.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("apples.random.radius_min_m"));
    assert_eq!(files_in(dir.path()), vec!["bad.toml"]);
}

#[test]
fn bad_overrides_exit_2_naming_the_option() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--preset", "drop", "--dt-s", "-1"], "--dt-s"),
        (
            vec!["--preset", "drop", "--dt-s", "0.002"],
            "1/10 of the shortest",
        ),
        (
            vec!["--preset", "drop", "--duration-s", "0"],
            "--duration-s",
        ),
        (vec!["--preset", "nope"], "unknown preset `nope`"),
        (vec!["--scenario", "missing.toml"], "missing.toml"),
        (vec!["--frobnicate"], "--frobnicate"),
        (
            vec!["--preset", "drop", "--scenario", "x.toml"],
            "cannot be used with",
        ),
    ] {
        let o = run_in(dir.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
    assert!(
        files_in(dir.path()).is_empty(),
        "{:?}",
        files_in(dir.path())
    );
}

/// A full disk (Linux's /dev/full fails every write with ENOSPC) is a runtime error that says
/// what to do, not a panic or a silent truncation.
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_is_an_error_with_a_fix() {
    assert!(
        std::path::Path::new("/dev/full").exists(),
        "this test needs Linux's /dev/full"
    );
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(
        dir.path(),
        &[
            "--preset",
            "drop",
            "--out",
            "/dev/full",
            "--force",
            "--quiet",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("cannot write log /dev/full")
            && e.contains("No space left on device")
            && e.contains("Fix: free space")
            && e.contains("--log-format v2"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn refuses_to_overwrite_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    std::fs::write(&out, b"precious").unwrap();
    let o = run_in(dir.path(), &["--preset", "drop", "--out", "run.mcap"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("run.mcap already exists") && e.contains("--force"),
        "{e}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), b"precious");
    // A directory is never a log file, not even with --force.
    std::fs::create_dir(dir.path().join("d")).unwrap();
    let o = run_in(dir.path(), &["--preset", "drop", "--out", "d", "--force"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("d is a directory"), "{}", stderr(&o));
    // With --force the run replaces it by a log.
    let o = run_in(
        dir.path(),
        &[
            "--preset", "drop", "--out", "run.mcap", "--force", "--quiet",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(std::fs::read(&out).unwrap().starts_with(MCAP_MAGIC));
    assert!(stderr(&o).is_empty(), "--quiet: {}", stderr(&o));
}

#[test]
fn preset_list_names_every_preset() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &["preset", "list"]);
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8(o.stdout).unwrap();
    for name in ["signal1", "signal2", "signal3", "bulk_bin", "drop"] {
        assert!(text.lines().any(|l| l.starts_with(name)), "{name}: {text}");
    }
}

#[test]
fn preset_write_then_validate_every_preset() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["signal1", "signal2", "signal3", "bulk_bin", "drop"] {
        let file = format!("{name}.toml");
        let o = run_in(dir.path(), &["preset", "write", name, &file]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let o = run_in(dir.path(), &["validate", &file]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        let out = String::from_utf8(o.stdout).unwrap();
        assert!(out.starts_with(&format!("OK: {file}")), "{out}");
    }
    // -o form, stdout form, and refusal to overwrite.
    let o = run_in(dir.path(), &["preset", "write", "drop", "-o", "d.toml"]);
    assert_eq!(o.status.code(), Some(0));
    let stdout = run_in(dir.path(), &["preset", "write", "drop"]).stdout;
    assert_eq!(std::fs::read(dir.path().join("d.toml")).unwrap(), stdout);
    // `-` is standard output too, in both forms, and writes no file named `-`.
    for args in [
        &["preset", "write", "drop", "-"][..],
        &["preset", "write", "drop", "-o", "-"],
    ] {
        let o = run_in(dir.path(), args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert_eq!(o.stdout, stdout, "{args:?}");
        assert!(
            !dir.path().join("-").exists(),
            "{args:?} wrote a file named -"
        );
    }
    let o = run_in(dir.path(), &["preset", "write", "signal3", "d.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("d.toml already exists"));
    let o = run_in(dir.path(), &["preset", "write", "signal9"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn validate_prints_warnings() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &["preset", "write", "signal3", "s.toml"]);
    assert_eq!(o.status.code(), Some(0));
    let text = std::fs::read_to_string(dir.path().join("s.toml")).unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        text.replace("dt_s = 0.0001", "dt_s = 0.0005"),
    )
    .unwrap();
    let o = run_in(dir.path(), &["validate", "s.toml"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains("warning: s.toml: key `time.dt_s`"),
        "{}",
        stderr(&o)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("1 warning"));
}

#[test]
fn drop_run_writes_a_log_under_the_default_name() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &["--preset", "drop"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let log = std::fs::read(dir.path().join("drop.mcap")).unwrap();
    assert!(log.starts_with(MCAP_MAGIC) && log.ends_with(MCAP_MAGIC));
    let e = stderr(&o);
    for needle in [
        "steps",
        "contacts",
        "wall time",
        "real time",
        "bytes",
        "blocked",
    ] {
        assert!(e.contains(needle), "summary lacks {needle}: {e}");
    }
    if cfg!(target_os = "linux") {
        // The writer thread's CPU time, which Linux tells: a number of seconds and its share.
        let line = e
            .lines()
            .find(|l| l.starts_with("writer        "))
            .unwrap_or_else(|| panic!("no writer CPU line: {e}"));
        let cpu_s: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(
            cpu_s >= 0.0 && line.contains("s of CPU on its thread"),
            "{line}"
        );
    }
    // The default name now exists: a second run is refused.
    let o = run_in(dir.path(), &["--preset", "drop"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn short_shaking_run_and_no_log() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(
        dir.path(),
        &[
            "run",
            "--preset",
            "signal1",
            "--duration-s",
            "0.2",
            "--seed",
            "7",
            "--out",
            "s1.mcap",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let log = std::fs::read(dir.path().join("s1.mcap")).unwrap();
    assert!(log.starts_with(MCAP_MAGIC) && log.ends_with(MCAP_MAGIC));
    // Byte-identical on a rerun with the same seed, at another channel capacity.
    let o = run_in(
        dir.path(),
        &[
            "--preset",
            "signal1",
            "--duration-s",
            "0.2",
            "--seed",
            "7",
            "--out",
            "again.mcap",
            "--channel-capacity",
            "1",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.path().join("again.mcap")).unwrap(), log);
    let o = run_in(dir.path(), &["--preset", "drop", "--no-log"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("--no-log"));
    assert!(
        !stderr(&o).contains("of CPU on its thread"),
        "{}",
        stderr(&o)
    );
    assert_eq!(files_in(dir.path()), vec!["again.mcap", "s1.mcap"]);
}

#[test]
fn instability_exits_1_and_keeps_the_log_readable() {
    // The drop apple (0.5 m/s onto the floor) overlaps the floor by about 1 mm, some 3 % of its
    // radius (undamped Hertz δ_max = (5mv²/(4k))^{2/5}); a limit of 1 % must stop the run.
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &["preset", "write", "drop", "d.toml"]);
    assert_eq!(o.status.code(), Some(0));
    let text = std::fs::read_to_string(dir.path().join("d.toml")).unwrap();
    assert!(text.contains("max_overlap_fraction = 0.25"));
    std::fs::write(
        dir.path().join("d.toml"),
        text.replace("max_overlap_fraction = 0.25", "max_overlap_fraction = 0.01"),
    )
    .unwrap();
    let o = run_in(dir.path(), &["--scenario", "d.toml", "--out", "u.mcap"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.starts_with("error: ") && e.contains("unstable"), "{e}");
    assert!(e.contains("u.mcap holds the run up to the failure"), "{e}");
    let log = std::fs::read(dir.path().join("u.mcap")).unwrap();
    assert!(log.starts_with(MCAP_MAGIC) && log.ends_with(MCAP_MAGIC));
}

#[test]
fn writer_errors_exit_1_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(
        dir.path(),
        &["--preset", "drop", "--out", "no/such/dir/x.mcap"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no/such/dir/x.mcap"), "{}", stderr(&o));
    if Path::new("/dev/full").exists() {
        let o = run_in(
            dir.path(),
            &[
                "--preset",
                "signal1",
                "--duration-s",
                "1",
                "--out",
                "/dev/full",
                "--force",
            ],
        );
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("/dev/full"), "{e}");
        assert!(!e.contains("channel closed"), "{e}");
    }
}

/// Messages per topic of a log.
fn topic_counts(log: &[u8]) -> std::collections::BTreeMap<String, usize> {
    let mut n = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(log).expect("an MCAP file") {
        *n.entry(m.expect("a message").channel.topic.clone())
            .or_insert(0) += 1;
    }
    n
}

#[test]
fn writer_flags_set_the_viewer_channels_and_zstd_level() {
    let dir = tempfile::tempdir().unwrap();
    let base = [
        "--preset",
        "signal1",
        "--duration-s",
        "0.4",
        "--seed",
        "3",
        "--quiet",
    ];
    let run = |name: &str, extra: &[&str]| -> Vec<u8> {
        let mut args: Vec<&str> = base.to_vec();
        args.extend_from_slice(&["--out", name]);
        args.extend_from_slice(extra);
        let o = run_in(dir.path(), &args);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        std::fs::read(dir.path().join(name)).unwrap()
    };
    let default_log = run("default.mcap", &[]);
    let default = topic_counts(&default_log);
    let states = default["/apples/state"];
    assert!(states > 10, "{default:?}");
    // The viewer draws a state once at least 1/rate (less 0.1 % for rounding) has passed since
    // the last drawn one: count that from the state times in the log.
    let state_ns: Vec<u64> = mcap::MessageStream::new(&default_log)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/apples/state")
        .map(|m| m.log_time)
        .collect();
    let drawn = |rate_hz: f64| {
        let period = (1e9 / rate_hz).round() as u64;
        let mut last: Option<u64> = None;
        state_ns
            .iter()
            .filter(|&&t| {
                let due = last.is_none_or(|l| t >= l + period - period / 1000);
                if due {
                    last = Some(t);
                }
                due
            })
            .count()
    };
    // Default: the viewer at the state rate (25 Hz both): every state on the 40 ms grid, i.e.
    // all but the extra state of the last step.
    assert_eq!(default["/scene"], drawn(25.0), "{default:?}");
    assert!(default["/scene"] >= states - 1);
    assert_eq!(default["/apples/points"], default["/scene"]);
    // 5 Hz: every 5th state of the 25 Hz stream.
    let slow = topic_counts(&run("slow.mcap", &["--viewer-rate-hz", "5"]));
    assert_eq!(slow["/scene"], drawn(5.0), "{slow:?}");
    assert!(slow["/scene"] <= states.div_ceil(5));
    assert_eq!(slow["/apples/state"], states);
    // No viewer: the three viewer topics are gone, everything else is the same.
    let none = topic_counts(&run("none.mcap", &["--no-viewer"]));
    for t in ["/scene", "/tf", "/apples/points"] {
        assert!(!none.contains_key(t), "{t} written with --no-viewer");
    }
    let ours = |c: &std::collections::BTreeMap<String, usize>| {
        c.iter()
            .filter(|(t, _)| !matches!(t.as_str(), "/scene" | "/tf" | "/apples/points"))
            .map(|(t, n)| (t.clone(), *n))
            .collect::<Vec<_>>()
    };
    assert_eq!(ours(&none), ours(&default));
    // zstd level: other bytes, same messages.
    let l1 = run("l1.mcap", &["--zstd-level", "1"]);
    assert_eq!(topic_counts(&l1), default);
    assert_ne!(l1, std::fs::read(dir.path().join("default.mcap")).unwrap());
    // Bad values: exit 2, naming the option, no file.
    for (bad, flag) in [
        (vec!["--zstd-level", "0"], "--zstd-level"),
        (vec!["--zstd-level", "23"], "--zstd-level"),
        (vec!["--viewer-rate-hz", "-1"], "--viewer-rate-hz"),
        (vec!["--viewer-rate-hz", "inf"], "--viewer-rate-hz"),
        (vec!["--viewer-rate-hz", "5", "--no-viewer"], "--no-viewer"),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend_from_slice(&["--out", "bad.mcap"]);
        args.extend_from_slice(&bad);
        let o = run_in(dir.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(flag), "{bad:?}: {}", stderr(&o));
        assert!(!dir.path().join("bad.mcap").exists());
    }
}

#[test]
fn forced_parallel_pass_gives_the_same_log() {
    // `--parallel-min-apples 0` runs every step loop on the rayon pool even for 25 apples;
    // the bytes must not change (tests/parallel.rs checks the library at 300 apples).
    let dir = tempfile::tempdir().unwrap();
    let base = ["--preset", "signal1", "--duration-s", "0.3", "--quiet"];
    let mut logs = Vec::new();
    for (name, extra) in [
        ("serial.mcap", vec![]),
        (
            "parallel.mcap",
            vec!["--threads", "2", "--parallel-min-apples", "0"],
        ),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend_from_slice(&["--out", name]);
        args.extend_from_slice(&extra);
        let o = run_in(dir.path(), &args);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        logs.push(std::fs::read(dir.path().join(name)).unwrap());
    }
    assert!(logs[0].len() > 10_000);
    assert!(logs[0] == logs[1], "the parallel pass changed the log");
    // The same with the writer taking turns, on a channel of one message so that it falls
    // behind at once: the summary counts the steps run on one thread meanwhile.
    let o = run_in(
        dir.path(),
        &[
            "--preset",
            "signal1",
            "--duration-s",
            "0.3",
            "--out",
            "turns.mcap",
            "--threads",
            "2",
            "--parallel-min-apples",
            "0",
            "--writer-turns",
            "on",
            "--channel-capacity",
            "1",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let e = stderr(&o);
    let line = e
        .lines()
        .find(|l| l.starts_with("writer turns"))
        .unwrap_or_else(|| panic!("no `writer turns` line:\n{e}"));
    assert!(
        line.ends_with("steps on one thread while the log's writer caught up"),
        "{line}"
    );
    assert!(
        std::fs::read(dir.path().join("turns.mcap")).unwrap() == logs[0],
        "turns changed the log"
    );
    let o = run_in(
        dir.path(),
        &[
            "--preset",
            "signal1",
            "--duration-s",
            "0.1",
            "--no-log",
            "--writer-turns",
            "sometimes",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("--writer-turns") && e.contains("auto, on, off"),
        "{e}"
    );
}

#[test]
fn a_reader_that_goes_away_is_not_a_crash() {
    // `fruitdem-sim preset write signal3 | head -3`: the reader closes the pipe early. The
    // command must exit normally (no panic, code 0).
    for args in [&["preset", "write", "signal3"][..], &["preset", "list"]] {
        let mut child = bin()
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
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

/// The `progress:` lines of a run's standard error: (simulated time, planned total, share in %).
fn progress_lines(e: &str) -> Vec<(f64, f64, f64)> {
    e.lines()
        .filter_map(|l| l.strip_prefix("progress: "))
        .map(|l| {
            let num = |s: &str| s.trim().parse::<f64>().unwrap();
            let (t, rest) = l.split_once(" of ").unwrap();
            let (total, rest) = rest.split_once(" s simulated").unwrap();
            let share = rest.split_once('(').unwrap().1.split_once(" %").unwrap().0;
            (num(t), num(total), num(share))
        })
        .collect()
}

/// A standard error that is not a terminal (here a pipe) gets plain progress lines: at every
/// progress report (every 10,000 steps) with `--progress-every-s 0`, none in a short run at the
/// default interval (30 s) or with `--quiet`; a negative interval is a usage error.
#[test]
fn progress_lines_where_standard_error_is_not_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = ["--preset", "signal3", "--duration-s", "2", "--no-log"];
    let o = run_in(d, &[&args[..], &["--progress-every-s", "0"]].concat());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let e = stderr(&o);
    let lines = progress_lines(&e);
    // The summary says how far it went: its steps over 10,000 are the reports.
    let steps: u64 = e
        .lines()
        .find_map(|l| l.strip_prefix("simulated"))
        .and_then(|l| l.split_once('(')?.1.split_once(" steps")?.0.parse().ok())
        .unwrap_or_else(|| panic!("no step count in {e}"));
    assert_eq!(lines.len() as u64, steps / 10_000, "{e}");
    assert!(lines.len() >= 3, "{e}");
    // Every 10,000 steps of dt = 1e-4 s is 1 s simulated.
    for (k, &(t, total, share)) in lines.iter().enumerate() {
        assert!((t - (k + 1) as f64).abs() < 1e-9, "line {k}: {e}");
        // The total is printed to 0.05 s, the share to 0.05 %.
        let slack = 0.05 + 100.0 * t * 0.05 / (total * (total - 0.05));
        assert!((share - 100.0 * t / total).abs() <= slack, "line {k}: {e}");
    }
    // While settling, the total counts the settling's longest time (10 s) plus the 2 s of
    // shaking; once shaking, its actual start plus the 2 s.
    let shaking_from: f64 = e
        .lines()
        .find_map(|l| {
            l.split_once("shaking from ")?
                .1
                .strip_suffix(" s")?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no shaking start in {e}"));
    let (first, last) = (lines[0], lines[lines.len() - 1]);
    assert!(e.contains("simulated, settling ("), "{e}");
    assert!((first.1 - 12.0).abs() < 1e-9, "{e}");
    assert!((last.1 - (shaking_from + 2.0)).abs() < 0.051, "{e}");
    // The default interval, 30 s, is longer than this run; --quiet prints nothing at all.
    let o = run_in(d, &args);
    assert_eq!(o.status.code(), Some(0));
    assert!(progress_lines(&stderr(&o)).is_empty(), "{}", stderr(&o));
    let o = run_in(
        d,
        &[&args[..], &["--progress-every-s", "0", "--quiet"]].concat(),
    );
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(stderr(&o), "");
    let o = run_in(d, &[&args[..], &["--progress-every-s", "-1"]].concat());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--progress-every-s"), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not a number of seconds ≥ 0"),
        "{}",
        stderr(&o)
    );
}

/// With a log, each progress line ends with the log's size so far, and from 5 s of shaking on
/// with a forecast of its size at the end; the sizes grow, the last one is at most the final
/// file's size, and the last forecast is within 10 % of it (the file lags the writer by up to
/// a chunk, 1 MiB before compression, about 4 % of this 20-s log).
#[test]
fn progress_lines_give_the_log_size_and_its_forecast() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--preset",
        "signal3",
        "--duration-s",
        "20",
        "--out",
        "s3.mcap",
        "--progress-every-s",
        "0",
    ];
    let o = run_in(dir.path(), &args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let e = stderr(&o);
    let file = std::fs::metadata(dir.path().join("s3.mcap")).unwrap().len() as f64;
    // Per line: simulated time, settling or not, the log's size and its forecast.
    let logs: Vec<(f64, bool, f64, Option<f64>)> = e
        .lines()
        .filter_map(|l| l.strip_prefix("progress: "))
        .map(|l| {
            let t = l.split_once(" of ").unwrap().0.parse().unwrap();
            let log = l.split_once("; log ").unwrap_or_else(|| panic!("{l}")).1;
            let (now, end) = match log.split_once(", about ") {
                Some((now, end)) => (
                    now,
                    end.strip_suffix(" at the end").map(common::printed_bytes),
                ),
                None => (log, None),
            };
            (
                t,
                l.contains(", settling ("),
                common::printed_bytes(now),
                end,
            )
        })
        .collect();
    assert!(logs.len() >= 20, "{e}");
    assert!(logs.windows(2).all(|w| w[0].2 <= w[1].2), "{e}");
    // A forecast from 5 s after the first report of the shaking on, none before.
    let shaking = logs.iter().find(|l| !l.1).unwrap().0;
    for &(t, settling, _, forecast) in &logs {
        assert_eq!(
            forecast.is_some(),
            !settling && t - shaking >= 5.0,
            "t = {t}: {e}"
        );
    }
    let &(_, _, last, forecast) = logs.last().unwrap();
    assert!(last <= file, "{last} > {file}: {e}");
    let forecast = forecast.unwrap();
    assert!(
        (forecast - file).abs() <= 0.1 * file,
        "{forecast} against {file}: {e}"
    );
    assert!(!e.contains("warning: at its rate"), "{e}");
}

/// More threads of the parallel step than cores is a warning (the step's threads would wait
/// for each other; see BENCHMARKS.md (d) Session 24), for `run --threads` and for a sweep's
/// `--jobs × --threads-per-run`, and not when the threads fit the cores or `--quiet` is given.
#[test]
fn more_step_threads_than_cores_is_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let over = (cores + 1).to_string();
    let fits = cores.to_string();
    let run = |threads: &str, quiet: bool| {
        let mut args = vec![
            "--preset",
            "signal1",
            "--duration-s",
            "0.05",
            "--no-log",
            "--parallel-min-apples",
            "0",
            "--threads",
            threads,
        ];
        if quiet {
            args.push("--quiet");
        }
        let o = run_in(dir.path(), &args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        stderr(&o)
    };
    let e = run(&over, false);
    let s = if cores == 1 { "" } else { "s" };
    let expected =
        format!("warning: --threads {over}: {over} threads of parallel steps on {cores} core{s}.");
    assert!(e.contains(&expected), "{e}");
    assert!(!run(&over, true).contains("warning"));
    if cores > 1 {
        assert!(!run(&fits, false).contains("threads of parallel steps"));
    }
    // A sweep of the bulk bin (2,000 apples, so its runs' steps are parallel), settled for
    // 10 ms and shaken for 10 ms.
    let sweep = |threads: &str| {
        let out = dir.path().join(format!("runs{threads}"));
        let o = run_in(
            dir.path(),
            &[
                "sweep",
                "--preset",
                "bulk_bin",
                "--seeds",
                "1",
                "--duration-s",
                "0.01",
                "--set",
                "time.settling.min_time_s=0.005",
                "--set",
                "time.settling.max_time_s=0.01",
                "--jobs",
                "1",
                "--threads-per-run",
                threads,
                "--out-dir",
                out.to_str().unwrap(),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        stderr(&o)
    };
    let e = sweep(&over);
    let expected = format!(
        "warning: --jobs 1 × --threads-per-run {over}: {over} threads of parallel steps on \
         {cores} core{s}."
    );
    assert!(e.contains(&expected), "{e}");
    if cores > 1 {
        assert!(!sweep(&fits).contains("threads of parallel steps"));
    }
}
