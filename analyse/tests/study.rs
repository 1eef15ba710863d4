//! A study over a tiny scenario (3 apples, 0.3 s of shaking): one log per setting and seed, and
//! `summarise --group-by manifest` gives, per setting, the mean and sd over seeds of each log's
//! average per-apple maximum bruise depth exactly as analysing each log alone does (mean and
//! sd recomputed here).
use fruitdem_analyse::{analyse_path, Options};
use fruitdem_sim::scenario;
use fruitdem_sim::sweep;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn tiny_base() -> sweep::Base {
    let mut s = scenario::preset("signal1").unwrap();
    s.apples.random.as_mut().unwrap().count = 3;
    s.time.duration_s = 0.3;
    if let scenario::DriveConfig::Sine { ramp_up_s, .. } = &mut s.drive {
        *ramp_up_s = 0.05;
    }
    sweep::Base {
        label: "tiny".into(),
        scenario: s,
        source: None,
    }
}

#[test]
fn study_summary_equals_per_log_analysis() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    let params = vec![
        sweep::parse_parameter("--vary", "contact.friction_apple_apple=0.1,0.5").unwrap(),
        sweep::parse_parameter("--vary", "drive.acceleration_amplitude_m_per_s2=20").unwrap(),
    ];
    let seeds = [1u64, 2, 3];
    let plan = sweep::plan(
        sweep::Kind::Study,
        &[tiny_base()],
        &sweep::Design::OneAtATime(params),
        Some(&seeds),
        &[],
    )
    .unwrap();
    sweep::write_manifest(&plan, &out).unwrap();
    let all: Vec<usize> = (0..plan.runs.len()).collect();
    let opts = sweep::ExecOptions {
        jobs: 2,
        force: false,
        interrupt: Arc::new(AtomicBool::new(false)),
        threads_per_run: 1,
        progress: None,
        writer: fruitdem_sim::log::WriterOptions::default(),
    };
    let outcomes = sweep::execute(&plan, &all, &out, &opts, &|_| {});
    for o in &outcomes {
        assert!(o.result.is_ok(), "{:?}", o.result);
    }
    // One log per setting and seed: (baseline + 2 + 1) × 3.
    let mut logs: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".mcap"))
        .collect();
    logs.sort();
    assert_eq!(logs.len(), 4 * 3);

    // Summary through the binary.
    let res = Command::new(env!("CARGO_BIN_EXE_fruitdem-analyse"))
        .args(["summarise", out.to_str().unwrap(), "--group-by", "manifest"])
        .arg("--json")
        .arg("--plot")
        .arg(out.join("study.svg"))
        .output()
        .unwrap();
    assert_eq!(
        res.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    let groups = v["groups"].as_array().unwrap();
    // Conditions in the manifest's order, baseline first.
    let names: Vec<&str> = groups
        .iter()
        .map(|g| g["group"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        vec![
            "tiny: baseline",
            "tiny: contact.friction_apple_apple=0.1",
            "tiny: contact.friction_apple_apple=0.5",
            "tiny: drive.acceleration_amplitude_m_per_s2=20",
        ]
    );

    // Independent: analyse each log alone, group by the setting in the file name.
    let per_log = |setting: &str| -> Vec<f64> {
        seeds
            .iter()
            .map(|seed| {
                let p = out.join(format!("tiny__{setting}__seed{seed}.mcap"));
                let a = analyse_path(p.to_str().unwrap(), &Options::default()).unwrap();
                assert!(a.log.complete);
                a.models[0].summary.mean_max_depth_mm.unwrap()
            })
            .collect()
    };
    let mut baseline_mean = None;
    let mut any_damage = false;
    for (g, setting) in groups.iter().zip([
        "baseline",
        "contact.friction_apple_apple=0.1",
        "contact.friction_apple_apple=0.5",
        "drive.acceleration_amplitude_m_per_s2=20",
    ]) {
        let x = per_log(setting);
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let min = x.iter().copied().fold(f64::INFINITY, f64::min);
        let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        any_damage |= mean > 0.0;
        assert_eq!(g["logs"], 3);
        let close = |key: &str, want: f64| {
            let got = g[key].as_f64().unwrap();
            assert!(
                (got - want).abs() < 1e-12,
                "{setting} {key}: {got} vs {want}"
            );
        };
        close("mean_avg_max_depth_mm", mean);
        close("sd_avg_max_depth_mm", sd);
        close("min_avg_max_depth_mm", min);
        close("max_avg_max_depth_mm", max);
        match baseline_mean {
            None => baseline_mean = Some(mean),
            Some(b) => close("change_vs_baseline_mm", mean - b),
        }
    }
    assert!(any_damage, "the tiny study should bruise something");
    // The study layout and the chart: one panel per parameter, baseline marked.
    assert_eq!(v["study"]["parameters"][0]["baseline"][0], "0.27");
    let svg = std::fs::read_to_string(out.join("study.svg")).unwrap();
    assert_eq!(svg.matches("<title>baseline</title>").count(), 2);
    assert!(svg.contains("baseline (0.27)"));

    // The table names the change against the baseline.
    let res = Command::new(env!("CARGO_BIN_EXE_fruitdem-analyse"))
        .args(["summarise", out.to_str().unwrap(), "--group-by", "manifest"])
        .output()
        .unwrap();
    let table = String::from_utf8(res.stdout).unwrap();
    assert!(table.contains("vs_baseline_mm"), "{table}");

    // A log that is not in the manifest is an error naming it.
    std::fs::copy(out.join(&logs[0]), dir.path().join("stray.mcap")).unwrap();
    std::fs::copy(out.join("study.json"), dir.path().join("study.json")).unwrap();
    let res = Command::new(env!("CARGO_BIN_EXE_fruitdem-analyse"))
        .args(["summarise", "--group-by", "manifest"])
        .arg(dir.path().join("stray.mcap"))
        .output()
        .unwrap();
    assert_eq!(res.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&res.stderr).contains("stray.mcap"));
}

#[test]
fn sweep_summary_by_manifest_equals_per_log_analysis() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let params =
        vec![
            sweep::parse_parameter("--set", "drive.acceleration_amplitude_m_per_s2=12,20").unwrap(),
        ];
    let seeds = [5u64, 6];
    let plan = sweep::plan(
        sweep::Kind::Sweep,
        &[tiny_base()],
        &sweep::Design::Factorial(params),
        Some(&seeds),
        &[],
    )
    .unwrap();
    sweep::write_manifest(&plan, &out).unwrap();
    let all: Vec<usize> = (0..plan.runs.len()).collect();
    let opts = sweep::ExecOptions {
        jobs: 2,
        force: false,
        interrupt: Arc::new(AtomicBool::new(false)),
        threads_per_run: 1,
        progress: None,
        // The sweep writes fruitdem.v2 logs: the summary reads them like v1 logs.
        writer: fruitdem_sim::log::WriterOptions {
            format: fruitdem_sim::log::LogFormat::V2,
            ..Default::default()
        },
    };
    for o in sweep::execute(&plan, &all, &out, &opts, &|_| {}) {
        assert!(o.result.is_ok(), "{:?}", o.result);
    }
    let log = std::fs::read(out.join(&plan.runs[0].file)).unwrap();
    assert!(log.windows(16).any(|w| w == b"/v2/contact/peak"));
    let res = Command::new(env!("CARGO_BIN_EXE_fruitdem-analyse"))
        .args(["summarise", out.to_str().unwrap(), "--group-by", "manifest"])
        .args(["--json", "--model", "paper", "--model", "hertz-stress"])
        .output()
        .unwrap();
    assert_eq!(
        res.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    let groups = v["groups"].as_array().unwrap();
    // Two conditions × two models; no baseline change for a sweep.
    assert_eq!(groups.len(), 4);
    assert!(groups
        .iter()
        .all(|g| g.get("change_vs_baseline_mm").is_none()));
    let models = [
        fruitdem_analyse::model::builtin::paper(),
        fruitdem_analyse::model::toml_file::resolve("hertz-stress").unwrap(),
    ];
    for amp in ["12", "20"] {
        let cond = format!("tiny: drive.acceleration_amplitude_m_per_s2={amp}");
        for (mi, model) in models.iter().enumerate() {
            let x: Vec<f64> = seeds
                .iter()
                .map(|seed| {
                    let p = out.join(format!(
                        "tiny__drive.acceleration_amplitude_m_per_s2={amp}__seed{seed}.mcap"
                    ));
                    let o = Options {
                        models: vec![model.clone()],
                        ..Options::default()
                    };
                    let a = analyse_path(p.to_str().unwrap(), &o).unwrap();
                    a.models[0].summary.mean_max_depth_mm.unwrap_or(0.0)
                })
                .collect();
            let mean = (x[0] + x[1]) / 2.0;
            let g = groups
                .iter()
                .find(|g| g["group"] == cond.as_str() && g["model"] == model.name())
                .unwrap_or_else(|| panic!("no group {cond} / model {mi}"));
            let got = g["mean_avg_max_depth_mm"].as_f64().unwrap_or(0.0);
            assert!(
                (got - mean).abs() < 1e-12,
                "{cond} {}: {got} vs {mean}",
                model.name()
            );
        }
    }
}

#[test]
fn runs_that_stopped_on_an_error_are_left_out_and_listed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    // An overlap limit of 0.1 % of the radius stops the run at the first real contact.
    let params =
        vec![sweep::parse_parameter("--vary", "contact.max_overlap_fraction=0.001").unwrap()];
    let plan = sweep::plan(
        sweep::Kind::Study,
        &[tiny_base()],
        &sweep::Design::OneAtATime(params),
        Some(&[1u64, 2]),
        &[],
    )
    .unwrap();
    sweep::write_manifest(&plan, &out).unwrap();
    let all: Vec<usize> = (0..plan.runs.len()).collect();
    let opts = sweep::ExecOptions {
        jobs: 2,
        force: false,
        interrupt: Arc::new(AtomicBool::new(false)),
        threads_per_run: 1,
        progress: None,
        writer: fruitdem_sim::log::WriterOptions::default(),
    };
    let outcomes = sweep::execute(&plan, &all, &out, &opts, &|_| {});
    let failed: Vec<usize> = outcomes
        .iter()
        .filter(|o| o.result.is_err())
        .map(|o| o.index)
        .collect();
    assert_eq!(failed, vec![2, 3], "the two runs of the tiny limit fail");
    let res = Command::new(env!("CARGO_BIN_EXE_fruitdem-analyse"))
        .args(["summarise", out.to_str().unwrap(), "--group-by", "manifest"])
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(res.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    let groups = v["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 1);
    assert_eq!(groups[0]["group"], "tiny: baseline");
    assert_eq!(groups[0]["logs"], 2);
    let left_out = v["incomplete"].as_array().unwrap();
    assert_eq!(left_out.len(), 2);
    assert!(left_out[0][1]
        .as_str()
        .unwrap()
        .contains("stopped on an error"));
}
