//! Is podd's covariance honest in every regime, not only on average? Issue 12 asks for a mean
//! NEES (2 dof) of 2 ± 20 % in every decile of predicted σ, per regime: nadir (tower-crane,
//! 40 m), oblique over the sea (helicopter-orbit, 600 m), long range (1000 m), fast scan
//! (30°/s) and bad clocks (±50 ppm board, 50 ppm host, slow POS latency).
//!
//! Per regime: 8 seeds of 30 s offline; each run's observations on good EOs are sorted by
//! predicted σ (√trace C) and cut into ten equal-count deciles; decile k's NEES is averaged over
//! the seeds (POS errors are Gauss–Markov over 60–100 s: one run is one draw, so a per-run
//! figure scatters far more than the pooled one).
//!
//! The table is printed with `cargo test -p podd-tests --test covariance -- --nocapture`; the
//! runs are offline and seeded, so the figures are the same on every machine and the test is as
//! deterministic as the code. Each decile's mean carries a standard error of about 0.26 at 24
//! seeds: the band is met, but only to that precision (`PODD_COVARIANCE_SEEDS` for more).
//!
//! What it found: the top decile of every oblique regime was the first second of each run,
//! where the host clock rests on the first second of POS messages and its σ was the whole
//! spread of their delays (3–10× the realised error: NEES 1.46, RMSE/σ 0.19 at 30°/s); see
//! `EnvelopeClock::to_gps`.

#![allow(clippy::unwrap_used)]

use podd_tests::run_seeds;
use podsim::scenario::{GimbalProgram, Scenario, Trajectory};

const SEEDS: [u64; 8] = [21, 22, 23, 24, 25, 26, 27, 28];

fn regimes() -> Vec<(&'static str, Scenario)> {
    let nadir = Scenario::load("tower-crane").unwrap();
    let oblique = Scenario::load("helicopter-orbit").unwrap();
    let mut long = oblique.clone();
    if let Trajectory::Orbit { radius_m, height_m, .. } = &mut long.trajectory {
        *radius_m = 1500.0;
        *height_m = 1000.0;
    }
    let mut fast = oblique.clone();
    if let GimbalProgram::Stare { sweep_rate_dps, .. } = &mut fast.gimbal {
        *sweep_rate_dps = 30.0;
    }
    let mut clocks = oblique.clone();
    clocks.can.trigger.clock_ppm = -50.0;
    clocks.transports.host_clock_ppm = 50.0;
    clocks.pos.latency_min_ms *= 4.0;
    vec![
        ("nadir 40 m", nadir),
        ("oblique 600 m", oblique),
        ("long range 1000 m", long),
        ("fast scan 30°/s", fast),
        ("bad clocks", clocks),
    ]
}

/// Seeds per regime: `PODD_COVARIANCE_SEEDS` (default 24). Each 30 s run is about one draw of
/// the POS's correlated error, so a decile's mean NEES over N seeds scatters by about
/// 2/√N when that error dominates: ±0.4 (the 20 % band) needs N ≳ 25 for the band to
/// test the covariance and not the luck of the draw.
fn seeds() -> Vec<u64> {
    let n: u64 =
        std::env::var("PODD_COVARIANCE_SEEDS").ok().and_then(|v| v.parse().ok()).unwrap_or(24);
    (0..n).map(|k| SEEDS[0] + k).collect()
}

#[test]
fn nees_is_two_in_every_decile_of_predicted_sigma_in_every_regime() {
    let seeds = seeds();
    let mut failures = Vec::new();
    for (name, s) in regimes() {
        let runs = run_seeds(&s, 30.0, &seeds, false).unwrap();
        let n = runs.len() as f64;
        let mut per_seed = vec![[0.0f64; 10]; runs.len()];
        let mut ratio = [0.0f64; 10];
        let mut sigma = [(f64::INFINITY, 0.0f64); 10];
        for (i, (r, _)) in runs.iter().enumerate() {
            assert_eq!(r.nees_deciles.len(), 10, "{name}: {} observations", r.observations);
            for (k, d) in r.nees_deciles.iter().enumerate() {
                per_seed[i][k] = d.nees_mean;
                ratio[k] += d.rmse_over_predicted.powi(2) / n;
                sigma[k] = (sigma[k].0.min(d.sigma_from_m), sigma[k].1.max(d.sigma_to_m));
            }
        }
        eprintln!(
            "{name}: decile, predicted σ m, NEES (mean over {} seeds ± its standard error), RMSE/σ",
            runs.len()
        );
        for k in 0..10 {
            let mean = per_seed.iter().map(|x| x[k]).sum::<f64>() / n;
            let var = per_seed.iter().map(|x| (x[k] - mean).powi(2)).sum::<f64>() / (n - 1.0);
            let se = (var / n).sqrt();
            let outside = !(1.6..=2.4).contains(&mean);
            // Outside the band by more than twice its standard error: the covariance, not the
            // draw.
            let significant = outside && (mean - 2.0).abs() - 0.4 > 2.0 * se;
            eprintln!(
                "  {:>2}  {:.4}–{:.4}  {:5.2} ± {:4.2}  {:5.2}{}",
                k + 1,
                sigma[k].0,
                sigma[k].1,
                mean,
                se,
                ratio[k].sqrt(),
                if significant {
                    "  outside (significant)"
                } else if outside {
                    "  outside (within 2 SE)"
                } else {
                    ""
                }
            );
            if outside {
                failures.push(format!("{name} decile {}: NEES {mean:.2} ± {se:.2}", k + 1));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
