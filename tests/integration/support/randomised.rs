//! Seeds for the randomised tests.
//!
//! By default every randomised test runs a fixed, recorded set of cases, so a commit passes or
//! fails the same way on every machine and every run. To explore with fresh random cases:
//!
//! ```sh
//! FORCEFUSE_FRESH_CASES=1 cargo test --release --test integration riccati_reference
//! ```
//!
//! A property test that fails in that mode writes its case to
//! `tests/integration/<module>.proptest-regressions`; commit that line, and from then on the case
//! runs first on every run. `PROPTEST_RNG_SEED=N` replays one particular fresh run,
//! `PROPTEST_CASES=N` changes the number of cases; the seeded (non-proptest) randomised tests
//! print the seed they used.

use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};

/// The recorded seed of the default (deterministic) runs.
pub const RECORDED_SEED: u64 = 2026;

/// Set (to anything but `0`) to draw fresh random cases instead of the recorded ones.
pub const FRESH_VAR: &str = "FORCEFUSE_FRESH_CASES";

/// True when the run asks for fresh random cases.
pub fn fresh() -> bool {
    std::env::var(FRESH_VAR).is_ok_and(|v| v != "0" && !v.is_empty())
}

/// A proptest configuration with `cases` cases drawn from the recorded seed (or from
/// `PROPTEST_RNG_SEED` / fresh entropy, see the module doc). Failures are persisted beside the
/// test module's source file (`<module>.proptest-regressions`), and persisted cases always run
/// first. `WithSource`, not `SourceParallel`: the latter, finding `main.rs` beside the module,
/// would write to `tests/proptest-regressions/<module>.txt` instead.
pub fn proptest_config(cases: u32) -> Config {
    // `Config::default()` already reads the PROPTEST_* variables.
    let mut config = Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..Config::default()
    };
    if let Ok(cases) = std::env::var("PROPTEST_CASES") {
        config.cases = cases.parse().expect("PROPTEST_CASES is a whole number");
    }
    if config.rng_seed == RngSeed::Random && !fresh() {
        config.rng_seed = RngSeed::Fixed(RECORDED_SEED);
    }
    config
}

/// Seed for a test that draws its own random scenarios: `recorded` by default, a fresh one
/// (printed, so that a failure can be replayed with `FORCEFUSE_TEST_SEED`) when asked for.
pub fn test_seed(recorded: u64) -> u64 {
    if let Ok(seed) = std::env::var("FORCEFUSE_TEST_SEED") {
        return seed.parse().expect("FORCEFUSE_TEST_SEED is a whole number");
    }
    if !fresh() {
        return recorded;
    }
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let seed = (nanos as u64) ^ (u64::from(std::process::id()) << 32);
    eprintln!("fresh random cases: FORCEFUSE_TEST_SEED={seed}");
    seed
}

/// `check` on every case, the cases split over two threads (the machine's cores), in order:
/// every violation `check` returns, in the order of the cases.
pub fn violations_on_two_threads<T: Sync>(
    cases: &[T],
    check: impl Fn(&T) -> Vec<String> + Sync,
) -> Vec<String> {
    let check = &check;
    std::thread::scope(|scope| {
        let workers: Vec<_> = cases
            .chunks(cases.len().div_ceil(2).max(1))
            .map(|chunk| scope.spawn(move || chunk.iter().flat_map(check).collect::<Vec<_>>()))
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("worker"))
            .collect()
    })
}
