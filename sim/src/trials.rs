//! Monte-Carlo trials: one program and scenario run with the seeds `S0 … S0+N−1` in parallel
//! (rayon), and their aggregate (`secmpc run --trials N`).
//!
//! *Success rate.* `k` successes of `n` trials, with the 95 % Wilson score interval
//! `(p̂ + z²/2n ± z·√(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)`, `p̂ = k/n`, `z = 1.959964`: unlike
//! the normal approximation it stays inside `[0, 1]` and is not empty at `k = 0` or `k = n`.
//!
//! *Percentiles.* Nearest rank on the sorted values: the `p`-quantile of `v₀ ≤ … ≤ v_{m−1}` is
//! `v_i` with `i = round((m − 1)·p)` (so the median of an even count is the upper middle
//! value); the same rule as a run's cycle-time statistics.
//!
//! Each trial is independent and deterministic given its seed (the plant's noise and the
//! scenario's random values both come from it), so the aggregate does not depend on the
//! number of jobs — only the wall-clock cycle times do.

use rayon::prelude::*;
use secmpc_runtime::program::Program;

use crate::sim::{CycleTimes, FailureReason, RunConfig, RunError, Simulation, Summary};

/// `z` of the two-sided 95 % normal interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval `[lo, hi]` of a success probability after `successes` of
/// `trials` (`[0, 1]` for no trials). `z` is the normal quantile ([`Z95`] for 95 %).
pub fn wilson(successes: usize, trials: usize, z: f64) -> [f64; 2] {
    if trials == 0 {
        return [0.0, 1.0];
    }
    let n = trials as f64;
    let p = successes.min(trials) as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// The nearest-rank `p`-quantile (`0 ≤ p ≤ 1`) of ascending values; 0 for none.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = (sorted.len().saturating_sub(1) as f64 * p.clamp(0.0, 1.0)).round() as usize;
    sorted.get(i).copied().unwrap_or(0.0)
}

/// Median, 90th percentile and maximum of the successful trials' times [s].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct TimeSpread {
    pub median: f64,
    pub p90: f64,
    pub max: f64,
}

/// Median and maximum of the backtracks per trial.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Counts {
    pub median: f64,
    pub max: f64,
}

/// A trial that did not succeed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Failure {
    pub seed: u64,
    pub reason: Option<FailureReason>,
    /// The phase it ended in.
    pub phase: String,
    /// The simulated time at its end [s].
    pub time_s: f64,
}

/// The aggregate of a set of trials.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    pub trials: usize,
    pub successes: usize,
    /// `successes / trials`.
    pub rate: f64,
    /// The 95 % Wilson score interval of the success rate.
    pub ci95: [f64; 2],
    /// Over the successful trials (`None` if none succeeded).
    pub time_s: Option<TimeSpread>,
    pub backtracks: Counts,
    /// Over all cycles of all trials [µs].
    pub cycle_us: CycleTimes,
    /// In seed order.
    pub failures: Vec<Failure>,
}

/// One finished trial.
#[derive(Debug, Clone)]
pub struct Trial {
    pub seed: u64,
    pub summary: Summary,
    /// The controller's time of every cycle [µs].
    pub cycle_us: Vec<f64>,
}

impl Report {
    /// Aggregates finished trials (in any order; failures are listed by seed).
    pub fn new(trials: &[Trial]) -> Self {
        let sorted = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v
        };
        let successes = trials.iter().filter(|t| t.summary.success).count();
        let times = sorted(trials.iter().filter(|t| t.summary.success).map(|t| t.summary.time_s).collect());
        let backtracks = sorted(trials.iter().map(|t| t.summary.backtracks as f64).collect());
        let cycles = sorted(trials.iter().flat_map(|t| t.cycle_us.iter().copied()).collect());
        let mut failures: Vec<Failure> = trials
            .iter()
            .filter(|t| !t.summary.success)
            .map(|t| Failure {
                seed: t.seed,
                reason: t.summary.reason.clone(),
                phase: t.summary.phase.clone(),
                time_s: t.summary.time_s,
            })
            .collect();
        failures.sort_by_key(|f| f.seed);
        Report {
            trials: trials.len(),
            successes,
            rate: if trials.is_empty() { 0.0 } else { successes as f64 / trials.len() as f64 },
            ci95: wilson(successes, trials.len(), Z95),
            time_s: (!times.is_empty()).then(|| TimeSpread {
                median: percentile(&times, 0.5),
                p90: percentile(&times, 0.9),
                max: percentile(&times, 1.0),
            }),
            backtracks: Counts { median: percentile(&backtracks, 0.5), max: percentile(&backtracks, 1.0) },
            cycle_us: CycleTimes {
                median: percentile(&cycles, 0.5),
                p99: percentile(&cycles, 0.99),
                max: percentile(&cycles, 1.0),
            },
            failures,
        }
    }
}

/// Trials that could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrialsError {
    #[error("no trials to run")]
    NoTrials,
    #[error("the seeds {first} + {count} overflow 64 bits")]
    SeedOverflow { first: u64, count: usize },
    #[error("cannot start {jobs} worker threads: {error}")]
    Pool { jobs: usize, error: rayon::ThreadPoolBuildError },
    #[error("seed {seed}: {error}")]
    Run { seed: u64, error: RunError },
}

/// Runs `trials` runs of `config` (its `seed` is the first seed, `seed + i` the i-th) on
/// `jobs` worker threads (0: one per core) and aggregates them; `done` is called after each
/// trial, from the worker that ran it.
///
/// # Errors
/// No trials, a seed range past `u64::MAX`, a thread pool that cannot start, or a run that
/// cannot start or continue (the lowest such seed).
pub fn run_trials(
    program: &Program,
    config: &RunConfig,
    trials: usize,
    jobs: usize,
    done: impl Fn(&Summary) + Sync,
) -> Result<Report, TrialsError> {
    if trials == 0 {
        return Err(TrialsError::NoTrials);
    }
    let first = config.seed;
    if first.checked_add(trials as u64 - 1).is_none() {
        return Err(TrialsError::SeedOverflow { first, count: trials });
    }
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(|error| TrialsError::Pool { jobs, error })?;
    let results: Vec<Result<Trial, TrialsError>> = pool.install(|| {
        (0..trials as u64)
            .into_par_iter()
            .map(|i| {
                let seed = first + i;
                let trial = run_one(program, &RunConfig { seed, ..config.clone() })
                    .map_err(|error| TrialsError::Run { seed, error })?;
                done(&trial.summary);
                Ok(trial)
            })
            .collect()
    });
    let trials = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(Report::new(&trials))
}

/// One run to its end.
fn run_one(program: &Program, config: &RunConfig) -> Result<Trial, RunError> {
    let mut sim = Simulation::new(program, config.clone())?;
    while sim.step()?.is_some() {}
    Ok(Trial { seed: config.seed, summary: sim.summary(), cycle_us: sim.cycle_times().to_vec() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 5e-5
    }

    #[test]
    fn wilson_matches_published_values() {
        // Reference values (z = 1.96): Newcombe (1998), Table I, and direct evaluation.
        let cases = [
            (81, 263, [0.2553, 0.3662]),
            (15, 148, [0.0624, 0.1605]),
            (0, 20, [0.0, 0.1611]),
            (1, 29, [0.0061, 0.1718]),
            (29, 29, [0.8830, 1.0]),
            (5, 10, [0.2366, 0.7634]),
        ];
        for (k, n, want) in cases {
            let got = wilson(k, n, Z95);
            assert!(close(got[0], want[0]) && close(got[1], want[1]), "{k}/{n}: {got:?} vs {want:?}");
        }
        assert_eq!(wilson(0, 0, Z95), [0.0, 1.0]);
    }

    #[test]
    fn wilson_narrows_with_more_trials_and_contains_the_rate() {
        let mut last = 1.0;
        for n in [10, 100, 1000, 10000] {
            let [lo, hi] = wilson(n * 9 / 10, n, Z95);
            assert!(lo < 0.9 && 0.9 < hi && hi - lo < last, "n = {n}: [{lo}, {hi}]");
            last = hi - lo;
        }
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.9), 5.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 1.0), 5.0);
        assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 0.5), 3.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
    }

    fn trial(seed: u64, success: bool, time_s: f64, backtracks: usize) -> Trial {
        let summary = Summary {
            success,
            time_s,
            backtracks,
            phase: "p".into(),
            reason: (!success).then_some(FailureReason::TimeLimit),
            ..Summary::default()
        };
        Trial { seed, summary, cycle_us: vec![seed as f64, 10.0 * seed as f64] }
    }

    #[test]
    fn a_report_aggregates_successes_times_and_failures() {
        let trials =
            [trial(3, false, 60.0, 4), trial(1, true, 2.0, 0), trial(2, true, 4.0, 1), trial(0, false, 60.0, 2)];
        let r = Report::new(&trials);
        assert_eq!((r.trials, r.successes, r.rate), (4, 2, 0.5));
        assert_eq!(r.ci95, wilson(2, 4, Z95));
        // Times of the successes only.
        assert_eq!(r.time_s, Some(TimeSpread { median: 4.0, p90: 4.0, max: 4.0 }));
        assert_eq!(r.backtracks, Counts { median: 2.0, max: 4.0 });
        assert_eq!(r.cycle_us.max, 30.0);
        let seeds: Vec<u64> = r.failures.iter().map(|f| f.seed).collect();
        assert_eq!(seeds, [0, 3]);
        let json = serde_json::to_value(&r).expect("serialisable");
        assert_eq!(json["failures"][0]["reason"]["kind"], "time_limit");
        let none = Report::new(&[trial(0, false, 60.0, 0)]);
        assert_eq!(none.time_s, None);
    }
}
