//! A log can be re-run: the scenario text recorded in RunInfo (and in the `scenario.toml`
//! attachment) is the resolved scenario with the command-line overrides, it loads back to the
//! same scenario, and running that file again gives a byte-identical log.
use crate::run_sim;
use fruitdem_schemas::{topics, v1};
use fruitdem_sim::scenario::{parse_str, preset};
use prost::Message as _;

fn run_info(buf: &[u8]) -> v1::RunInfo {
    for m in mcap::MessageStream::new(buf).expect("valid MCAP") {
        let m = m.expect("message decodes");
        if m.channel.topic == topics::RUN_INFO {
            return v1::RunInfo::decode(&m.data[..]).unwrap();
        }
    }
    panic!("no RunInfo");
}

#[test]
fn recorded_scenario_has_the_overrides_and_reruns_identically() {
    let dir = tempfile::tempdir().unwrap();
    run_sim(
        dir.path(),
        &[
            "--preset",
            "drop",
            "--seed",
            "42",
            "--duration-s",
            "0.3",
            "--dt-s",
            "5e-5",
            "--out",
            "a.mcap",
            "--quiet",
        ],
    );
    let a = std::fs::read(dir.path().join("a.mcap")).unwrap();
    let info = run_info(&a);
    let mut expected = preset("drop").unwrap();
    expected.seed = 42;
    expected.time.duration_s = 0.3;
    expected.time.dt_s = 5e-5;
    assert_eq!(parse_str(&info.scenario_toml, None).unwrap(), expected);
    assert_eq!(
        (info.seed, info.dt_s, info.shaking_duration_s),
        (42, 5e-5, 0.3)
    );

    // The attachment carries the same text.
    let summary = mcap::Summary::read(&a).unwrap().unwrap();
    let texts: Vec<String> = summary
        .attachment_indexes
        .iter()
        .map(|ix| mcap::read::attachment(&a, ix).unwrap())
        .filter(|att| att.name == "scenario.toml")
        .map(|att| String::from_utf8(att.data.into_owned()).unwrap())
        .collect();
    assert_eq!(texts, vec![info.scenario_toml.clone()]);

    // Re-running the recorded text reproduces the log byte for byte.
    std::fs::write(dir.path().join("again.toml"), &info.scenario_toml).unwrap();
    run_sim(
        dir.path(),
        &["--scenario", "again.toml", "--out", "b.mcap", "--quiet"],
    );
    assert_eq!(std::fs::read(dir.path().join("b.mcap")).unwrap(), a);
}
