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
//! Not met today (see issue 12's note): the study is `#[ignore]`d and prints the table; run it
//! with `cargo test -p podd-tests --test covariance -- --ignored --nocapture`.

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

#[test]
#[ignore = "issue 12: NEES per decile is not 2 ± 20 % in every regime yet; a study, minutes"]
fn nees_is_two_in_every_decile_of_predicted_sigma_in_every_regime() {
    let mut failures = Vec::new();
    for (name, s) in regimes() {
        let runs = run_seeds(&s, 30.0, &SEEDS, false).unwrap();
        let mut nees = [0.0f64; 10];
        let mut ratio = [0.0f64; 10];
        let mut sigma = [(f64::INFINITY, 0.0f64); 10];
        for (r, _) in &runs {
            assert_eq!(r.nees_deciles.len(), 10, "{name}: {} observations", r.observations);
            for (k, d) in r.nees_deciles.iter().enumerate() {
                nees[k] += d.nees_mean / runs.len() as f64;
                ratio[k] += d.rmse_over_predicted.powi(2) / runs.len() as f64;
                sigma[k] = (sigma[k].0.min(d.sigma_from_m), sigma[k].1.max(d.sigma_to_m));
            }
        }
        eprintln!("{name}: decile, predicted σ m, NEES (pooled over {} seeds), RMSE/σ", runs.len());
        for k in 0..10 {
            eprintln!(
                "  {:>2}  {:.4}–{:.4}  {:5.2}  {:5.2}",
                k + 1,
                sigma[k].0,
                sigma[k].1,
                nees[k],
                ratio[k].sqrt()
            );
            if !(1.6..=2.4).contains(&nees[k]) {
                failures.push(format!("{name} decile {}: NEES {:.2}", k + 1, nees[k]));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
