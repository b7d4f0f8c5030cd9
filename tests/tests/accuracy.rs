//! podd's accuracy on the emulated rig, end to end: podsim generates the real byte streams
//! (NovAtel binary, candump CAN, PPS) from a known truth with the paper's sensor errors, podd
//! decodes and fuses them and locates every control-point observation, and the figures are
//! computed against podsim's independent truth.

#![allow(clippy::unwrap_used)]

use podd_tests::run_seeds;
use podsim::scenario::Scenario;

#[test]
fn perfect_sensors_locate_every_point_within_a_millimetre() {
    let s = Scenario::load("tower-crane").unwrap();
    let runs = run_seeds(&s, 20.0, &[1, 2], true).unwrap();
    for (r, c) in &runs {
        assert!(r.observations > 1000, "{r:?}");
        assert_eq!(r.degraded_exposures, 0);
        assert!(r.max_plane_m < 1e-3, "largest plane residual {} m", r.max_plane_m);
        let h = r.max_h_m.expect("multi-ray heights");
        assert!(h.abs() < 1e-3, "largest height residual {h} m");
        assert!(r.alignment_max_ns < 1_000, "alignment {} ns", r.alignment_max_ns);
        assert!(c.eo_position_rms_m < 1e-4 && c.eo_attitude_rms_urad < 10.0, "{c:?}");
    }
}

/// With the paper's sensor errors, the realised plane RMSE must match what podd's own
/// covariances predict (±10 %), and the normalised errors must average 2 (2-D NEES) within the
/// 95 % band of the run-to-run spread. POS errors are Gauss–Markov with τ = 60–100 s, so one run
/// is one realisation: the test pools many seeds (batch means).
#[test]
fn default_noise_matches_the_predicted_accuracy() {
    let s = Scenario::load("tower-crane").unwrap();
    let seeds: Vec<u64> = (100..148).collect();
    let runs = run_seeds(&s, 60.0, &seeds, false).unwrap();
    let n = runs.len() as f64;
    let ms: f64 = runs.iter().map(|(r, _)| r.rmse_plane_m.powi(2)).sum::<f64>() / n;
    let mp: f64 = runs.iter().map(|(r, _)| r.predicted_rmse_plane_m.powi(2)).sum::<f64>() / n;
    let ratio = (ms / mp).sqrt();
    let nees: Vec<f64> = runs.iter().map(|(r, _)| r.nees_mean).collect();
    let mean = nees.iter().sum::<f64>() / n;
    let sd = (nees.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let half = 1.96 * sd / n.sqrt();
    eprintln!(
        "pooled RMSE {:.4} m, predicted {:.4} m, ratio {ratio:.3}; NEES mean {mean:.3} ± {half:.3} (95 %)",
        ms.sqrt(),
        mp.sqrt()
    );
    assert!((0.9..=1.1).contains(&ratio), "RMSE/predicted = {ratio}");
    assert!(half < 0.4, "band too wide to test anything: ±{half}");
    assert!((mean - 2.0).abs() <= half, "NEES mean {mean} outside 2 ± {half}");
    // The physics floor of DESIGN §9 for these sensors: 3.21 cm radial.
    assert!((0.028..0.036).contains(&ms.sqrt()), "pooled RMSE {}", ms.sqrt());
    // Heights from every ray of a point (multi-ray, pose errors correlated over the POS's τ):
    // the pooled height RMSE must match the pooled prediction. Before the multi-ray
    // intersection, the widest-baseline two-ray height with independent rays predicted 2.1×
    // its error (0.135 m vs 0.063 m, 30 s seed 2015).
    let hs: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|(r, _)| Some((r.rmse_h_m?.powi(2), r.predicted_rmse_h_m?.powi(2))))
        .collect();
    assert_eq!(hs.len(), runs.len(), "every run has multi-ray heights");
    let h_ratio =
        (hs.iter().map(|h| h.0).sum::<f64>() / hs.iter().map(|h| h.1).sum::<f64>()).sqrt();
    eprintln!("pooled height RMSE / predicted {h_ratio:.3}");
    assert!((0.8..=1.2).contains(&h_ratio), "height RMSE/predicted = {h_ratio:.3}");
    for (r, _) in &runs {
        assert!(r.alignment_max_ns < 1_000, "alignment {} ns", r.alignment_max_ns);
        assert_eq!(r.degraded_exposures, 0);
    }
}

/// Every stream's sample times against podsim's truth, offline, pooled over seeds of the
/// helicopter-orbit rig (trigger board, host PPS, encoders at 200 Hz, 10°/s scan). The goal of
/// issue 12 is < 20 µs RMS for every stream; a gimbal sweeping at 10°/s turns 20 µs into
/// 3.5 µrad. During the start-up (first 2.5 s) the host clock rests on the POS envelope alone
/// (σ ≈ ms), so the RMS bound is on the samples after it, while the 3σ check covers all: a time
/// podd was sure of and had wrong is never allowed.
#[test]
fn every_stream_is_timed_within_20_us_offline() {
    let s = Scenario::load("helicopter-orbit").unwrap();
    let runs = run_seeds(&s, 20.0, &[11, 12, 13, 14], false).unwrap();
    for (r, _) in &runs {
        let streams: Vec<&str> = r.sample_alignment.iter().map(|a| a.stream).collect();
        for want in ["pos_frame_start", "pos_epoch", "mark", "host_pps", "trigger_pps"] {
            assert!(streams.contains(&want), "no {want} figure: {streams:?}");
        }
        for a in &r.sample_alignment {
            eprintln!(
                "{}: {} samples, RMS {:.3} µs (after start-up {:.3}), max {:.3} µs, {:?} beyond 3σ",
                a.stream,
                a.samples,
                a.rms_ns * 1e-3,
                a.rms_after_start_up_ns * 1e-3,
                a.max_abs_ns as f64 * 1e-3,
                a.beyond_3_sigma
            );
            assert!(a.samples > 10, "{}: {} samples", a.stream, a.samples);
            assert!(a.unmatched * 100 <= a.samples, "{}: {} unmatched", a.stream, a.unmatched);
            assert!(a.rms_after_start_up_ns < 20_000.0, "{}: {:?}", a.stream, a);
            assert_eq!(a.beyond_3_sigma.unwrap_or(0), 0, "{}: {:?}", a.stream, a);
        }
    }
}

/// A user-written oblique scenario (300 m, 60° depression, slewing gimbal) runs with no code
/// change: only a TOML file.
#[test]
fn custom_oblique_scenario_file_runs() {
    let base = podsim::scenario::BUILTIN.iter().find(|(n, _)| *n == "helicopter-orbit").unwrap().1;
    // 300 m above the sea, 173 m from the stare point: 60° depression; the sweep slews the gimbal.
    let text = base
        .replace("name = \"helicopter-orbit\"", "name = \"oblique-300m\"")
        .replace("radius_m = 800.0", "radius_m = 173.2")
        .replace("height_m = 600.0", "height_m = 300.0")
        .replace("speed_mps = 40.0", "speed_mps = 25.0")
        .replace("sweep_amplitude_deg = 3.0", "sweep_amplitude_deg = 5.0")
        .replace("sweep_rate_dps = 10.0", "sweep_rate_dps = 30.0")
        .replace("focal_length_mm = 100.0", "focal_length_mm = 50.0")
        .replace("radius_m = 60.0", "radius_m = 40.0");
    assert!(
        text.contains("oblique-300m")
            && text.contains("173.2")
            && text.contains("sweep_rate_dps = 30.0")
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("oblique.toml");
    std::fs::write(&path, &text).unwrap();
    let s = Scenario::load(path.to_str().unwrap()).unwrap();
    assert_eq!(s.name, "oblique-300m");
    let runs = run_seeds(&s, 60.0, &[11, 12], false).unwrap();
    for (r, c) in &runs {
        eprintln!("{}", r.table());
        assert!(r.observations > 500, "{r:?}");
        assert!(r.exposures > 1000);
        assert!(r.alignment_max_ns < 1_000);
        let ratio = r.rmse_plane_m / r.predicted_rmse_plane_m;
        assert!((0.3..3.0).contains(&ratio), "single-run RMSE/predicted {ratio}");
        // podsim's sweep is a triangle wave (instant reversals at 30°/s): linear interpolation
        // of 200 Hz encoder samples errs by up to ~1.3 mrad at each reversal, ~250 µrad RMS over
        // the run. A 1 ms timing error would add ~520 µrad RMS on top.
        assert!(c.gimbal_az_rms_urad < 400.0, "{c:?}");
    }
}
