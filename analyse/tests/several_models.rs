//! Several models in one pass give, for each model, exactly the result of that model alone
//! (the models run on a thread of their own, a batch of
//! `fruitdem_analyse::analysis::MODEL_BATCH_IMPACTS` impacts behind the decoding).
use fruitdem_analyse::analysis::MODEL_BATCH_IMPACTS;
use fruitdem_analyse::model::builtin;
use fruitdem_analyse::{analyse_path, Options};
use fruitdem_sim::log::{LogWriter, WriterOptions};
use fruitdem_sim::run::{run, RunControl};
use fruitdem_sim::scenario::{preset, to_toml};

#[test]
fn each_model_of_a_multi_model_pass_equals_the_model_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s3.mcap");
    let mut s = preset("signal3").unwrap();
    s.time.duration_s = 2.5;
    s.time.settling.min_time_s = 0.3;
    s.time.settling.max_time_s = 0.6;
    let mut w = LogWriter::create(&path, false, WriterOptions::default()).unwrap();
    run(&s, &to_toml(&s), w.sink(), &mut RunControl::default()).unwrap();
    w.finish().unwrap();
    let path = path.to_str().unwrap();

    let models = [builtin::paper(), builtin::energy(), builtin::hertz_stress()];
    let alone: Vec<_> = models
        .iter()
        .map(|m| {
            let opts = Options {
                models: vec![m.clone()],
                ..Options::default()
            };
            analyse_path(path, &opts).unwrap()
        })
        .collect();
    let log = &alone[0].log;
    // Enough impacts for several batches (peak-based and contact-based interleaved).
    assert!(
        log.peaks_read > 2 * MODEL_BATCH_IMPACTS as u64,
        "{} peaks",
        log.peaks_read
    );
    assert!(alone[2].models[0]
        .apples
        .iter()
        .any(|a| a.impacts_above_threshold > 0));
    let opts = Options {
        models: models.to_vec(),
        ..Options::default()
    };
    let together = analyse_path(path, &opts).unwrap();
    // (The energy model alone decodes the contact ends too, as the pass with it does.)
    assert_eq!(together.log, alone[1].log);
    assert_eq!(together.models.len(), 3);
    for (i, one) in alone.iter().enumerate() {
        assert!(
            together.models[i] == one.models[0],
            "model {} differs",
            one.models[0].model
        );
    }
}
