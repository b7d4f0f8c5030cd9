//! End-to-end tests live in `tests/tests/`; this library holds their shared helpers: running a
//! podsim scenario through podd's replay path and evaluating it against the truth.

use std::path::Path;

use podd_rig::alignment::sample_alignment;
use podd_rig::config::make_perfect;
use podd_rig::evaluate::{EvaluationCounts, evaluate};
use podd_rig::replay::replay;
use podd_rig::report::Report;
use podsim::scenario::Scenario;

/// Why an emulated run could not be made or evaluated.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The scenario's camera does not make a camera model.
    #[error("scenario camera: {0}")]
    Camera(#[from] georef::camera::CameraError),
    /// podsim could not emit the scenario.
    #[error("podsim emit: {0}")]
    Emit(#[from] podsim::error::SimError),
    /// The replay, the evaluation or the alignment failed.
    #[error(transparent)]
    Replay(#[from] podd_rig::replay::ReplayError),
    /// The temporary folder of a run could not be made.
    #[error("temporary folder: {0}")]
    TempDir(#[from] std::io::Error),
    /// A worker thread panicked.
    #[error("worker panicked")]
    WorkerPanicked,
}

/// One emulated run: podsim emits the byte streams and truth, podd replays and evaluates them
/// (the report with every stream's sample-time alignment).
pub fn run_scenario(
    mut s: Scenario,
    duration_s: f64,
    seed: u64,
    perfect: bool,
    dir: &Path,
) -> Result<(Report, EvaluationCounts), RunError> {
    s.seed = seed;
    if perfect {
        make_perfect(&mut s);
    }
    let name = s.name.clone();
    let cfg = podd_rig::config::from_scenario(&s, perfect)?;
    podsim::emit::emit(podsim::world::World::new(s), (duration_s * 1e9).round() as i64, dir)?;
    let out = replay(dir, &cfg)?;
    let truth = dir.join("truth");
    let (report, counts) = evaluate(&name, &truth, &out.eos, &cfg)?;
    let alignment = sample_alignment(dir, &truth, &cfg, &out.sample_times, &out.pos_frames)?;
    Ok((report.with_alignment(alignment), counts))
}

/// One seed's run: the seed, its report and counts.
type SeedResult = (u64, (Report, EvaluationCounts));

/// Run `seeds` in parallel on the machine's cores; results in seed order.
pub fn run_seeds(
    s: &Scenario,
    duration_s: f64,
    seeds: &[u64],
    perfect: bool,
) -> Result<Vec<(Report, EvaluationCounts)>, RunError> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).max(1);
    let chunks: Vec<Vec<u64>> =
        (0..threads).map(|t| seeds.iter().copied().skip(t).step_by(threads).collect()).collect();
    let mut results: Vec<SeedResult> = Vec::new();
    std::thread::scope(|scope| -> Result<(), RunError> {
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| {
                let s = s.clone();
                scope.spawn(move || -> Result<Vec<SeedResult>, RunError> {
                    let mut v = Vec::new();
                    for seed in chunk {
                        let dir = tempfile::tempdir()?;
                        v.push((
                            seed,
                            run_scenario(s.clone(), duration_s, seed, perfect, dir.path())?,
                        ));
                    }
                    Ok(v)
                })
            })
            .collect();
        for h in handles {
            results.extend(h.join().map_err(|_| RunError::WorkerPanicked)??);
        }
        Ok(())
    })?;
    results.sort_by_key(|(seed, _)| *seed);
    Ok(results.into_iter().map(|(_, r)| r).collect())
}
