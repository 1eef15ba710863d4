//! Several models in one pass give, for each model, exactly the result of that model alone
//! (the models run on threads of their own, a batch of
//! `fruitdem_analyse::analysis::model_batch_impacts` impacts behind the decoding), and any
//! number of model threads gives the same results.
use fruitdem_analyse::analysis::{
    auto_model_threads, model_batch_impacts, MAX_MODEL_BATCH_IMPACTS, MODEL_BATCH_IMPACTS,
};
use fruitdem_analyse::model::builtin;
use fruitdem_analyse::{analyse_path, Options};
use fruitdem_sim::log::{LogWriter, WriterOptions};
use fruitdem_sim::run::{run, RunControl};
use fruitdem_sim::scenario::{preset, to_toml};

/// 2.5 s of signal3 (83 apples), logged in `dir`.
fn signal3_log(dir: &tempfile::TempDir) -> String {
    let path = dir.path().join("s3.mcap");
    let mut s = preset("signal3").unwrap();
    s.time.duration_s = 2.5;
    s.time.settling.min_time_s = 0.3;
    s.time.settling.max_time_s = 0.6;
    let mut w = LogWriter::create(&path, false, WriterOptions::default()).unwrap();
    run(&s, &to_toml(&s), w.sink(), &mut RunControl::default()).unwrap();
    w.finish().unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn each_model_of_a_multi_model_pass_equals_the_model_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = &signal3_log(&dir);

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
        log.peaks_read > 2 * model_batch_impacts(log.apples) as u64,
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

#[test]
fn any_number_of_model_threads_gives_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let path = &signal3_log(&dir);
    let with = |threads: Option<usize>| {
        let opts = Options {
            models: vec![builtin::paper(), builtin::energy(), builtin::hertz_stress()],
            model_threads: threads,
            ..Options::default()
        };
        analyse_path(path, &opts).unwrap()
    };
    let one = with(Some(1));
    assert!(one.log.peaks_read > 2 * model_batch_impacts(one.log.apples) as u64);
    // Impacts on apples of every thread, in every model (no thread's apples left out).
    for m in &one.models {
        for k in 0..3 {
            assert!(
                m.apples
                    .iter()
                    .enumerate()
                    .any(|(i, a)| i % 3 == k && a.impacts_above_threshold > 0),
                "model {}: no impacts on the apples of thread {k} of 3",
                m.model
            );
        }
    }
    for threads in [Some(2), Some(3), Some(7), None] {
        assert!(
            with(threads) == one,
            "{threads:?} model threads differ from one"
        );
    }
}

#[test]
fn the_automatic_model_threads_follow_the_documented_rule() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let two = if cores >= 2 { 2 } else { 1 };
    // signal3 with three models: one thread; the bulk bin with one model: two (if the
    // machine has two cores).
    assert_eq!(auto_model_threads(83, 3), 1);
    assert_eq!(auto_model_threads(333, 3), 1);
    assert_eq!(auto_model_threads(334, 3), two);
    assert_eq!(auto_model_threads(2000, 1), two);
    assert_eq!(auto_model_threads(usize::MAX, 3), two);
}

/// The batch size follows the documented rule: 32 impacts per apple, within 4,096 and 65,536.
#[test]
fn the_batch_size_follows_the_documented_rule() {
    assert_eq!(MODEL_BATCH_IMPACTS, 4096);
    assert_eq!(MAX_MODEL_BATCH_IMPACTS, 65536);
    for (apples, want) in [
        (0, 4096),
        (83, 4096),
        (128, 4096),
        (129, 4128),
        (1000, 32_000),
        (2000, 64_000),
        (2048, 65536),
        (100_000, 65536),
        (usize::MAX, 65536),
    ] {
        assert_eq!(model_batch_impacts(apples), want, "{apples} apples");
    }
}
