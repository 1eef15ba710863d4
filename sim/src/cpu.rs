//! CPU time of threads, read from Linux's `schedstat` files (the first field: the nanoseconds
//! a task ran on a CPU). Reported next to wall time because the machine may be shared and wall
//! time includes waiting for a core. `None` where the system does not tell (other systems, or a
//! file that does not parse).
use std::path::Path;

/// The first field of a `schedstat` file, in seconds.
fn schedstat_s(path: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// CPU time the calling thread has used so far (s), from `/proc/thread-self/schedstat`.
pub fn thread_cpu_s() -> Option<f64> {
    schedstat_s(Path::new("/proc/thread-self/schedstat"))
}

/// CPU time of the process's live threads so far (s): the sum over
/// `/proc/self/task/*/schedstat`. Threads that have exited are not counted, so use it only
/// while the threads measured stay alive.
pub fn live_threads_cpu_s() -> Option<f64> {
    let dir = std::fs::read_dir("/proc/self/task").ok()?;
    Some(
        dir.filter_map(|e| e.ok())
            .filter_map(|e| schedstat_s(&e.path().join("schedstat")))
            .sum(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schedstat_file_gives_its_first_field_in_seconds_or_none() {
        let dir = std::env::temp_dir().join(format!("fruitdem-cpu-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good");
        std::fs::write(&good, "2500000000 123 45\n").unwrap();
        assert_eq!(schedstat_s(&good), Some(2.5));
        let bad = dir.join("bad");
        std::fs::write(&bad, "not-a-number 1 2\n").unwrap();
        assert_eq!(schedstat_s(&bad), None);
        assert_eq!(schedstat_s(&dir.join("missing")), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_thread_time_grows_with_work_never_past_the_wall_time() {
        let t0 = thread_cpu_s().unwrap();
        let start = std::time::Instant::now();
        let mut x = 1u64;
        // Spin until this thread has had 0.1 s of CPU (a 20-s cap keeps a broken reading from
        // hanging the test; it then fails below).
        let mut t1 = t0;
        while t1 - t0 < 0.1 && start.elapsed().as_secs_f64() < 20.0 {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            t1 = thread_cpu_s().unwrap();
        }
        let wall = start.elapsed().as_secs_f64();
        assert!(t1 - t0 >= 0.1, "only {} s of CPU in {wall} s", t1 - t0);
        assert!(
            t1 - t0 <= wall + 0.005,
            "{} s of CPU in {wall} s of wall time",
            t1 - t0
        );
        let all = live_threads_cpu_s().unwrap();
        assert!(all >= t1 - 1e-6, "all threads {all} s < this thread {t1} s");
    }
}
