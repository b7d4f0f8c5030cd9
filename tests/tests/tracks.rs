//! Ship tracks end to end (issue 16): podsim's `ship-track` scenario — the helicopter orbit at
//! 600 m, three ships 2–5 km away (one on a constant course, one turning 90° at 3°/s while
//! speeding up, one far and crossing), a video detector with 1 px noise, 90 % detection, 0.2
//! false alarms a frame, rare id switches and a 5 s silence at 120 s — emitted, replayed by
//! podd into EOs, each detection located on the sea with its covariance and fed to podd's
//! tracker (`podd_core::track`), scored against podsim's ship truth (`podd_rig::tracks`).
//!
//! Pooled over seeds (each 130 s run is about one draw of the POS errors, correlated over
//! 60–100 s), it checks what the issue names:
//! * no false alarm becomes a confirmed track, and every ship is one track over the whole run —
//!   through the detector's 5 s silence and its id switches;
//! * tracking gains over the single frame (position RMSE below the located detections'), and
//!   the gain stops at the common pose error the tracker models as a shared bias;
//! * speed and course errors, and the mean NEES of the 4-dof track state (printed; bounded
//!   to [1, 8]: 4 is honest, below is conservative).

#![allow(clippy::unwrap_used)]

use std::path::Path;

use georef::surface::EllipsoidHeight;
use podd_core::track::TrackConfig;
use podsim::scenario::Scenario;

const SEEDS: [u64; 3] = [16, 17, 18];
const DURATION_S: i64 = 130;

fn scenario(seed: u64) -> Scenario {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-devices/scenarios/ship-track.toml");
    let mut s = Scenario::load(path.to_str().unwrap()).unwrap();
    s.seed = seed;
    s
}

#[test]
fn ships_are_tracked_through_gaps_and_id_switches_and_tracking_beats_the_single_frame() {
    let (mut n, mut single_se, mut track_se, mut speed_se, mut course_se, mut nees) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for seed in SEEDS {
        let s = scenario(seed);
        let dir = tempfile::tempdir().unwrap();
        podsim::emit::emit(
            podsim::world::World::new(s.clone()),
            DURATION_S * 1_000_000_000,
            dir.path(),
        )
        .unwrap();
        let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
        let eos = podd_rig::replay::replay(dir.path(), &cfg).unwrap().eos;
        let sea_h = podd_rig::tracks::truth_sea_height_m(dir.path()).unwrap().unwrap();
        let sea = EllipsoidHeight { height_m: sea_h, sigma_m: 0.5 };
        let f = podd_rig::tracks::evaluate_tracks(
            dir.path(),
            &eos,
            &cfg.camera,
            &sea,
            &TrackConfig::default(),
        )
        .unwrap()
        .expect("the scenario's detector writes detections.jsonl");
        println!("seed {seed}: {}", f.line());
        assert!(
            f.located * 100 >= f.detections * 99,
            "seed {seed}: located {} of {}",
            f.located,
            f.detections
        );
        assert_eq!(f.false_tracks, 0, "seed {seed}: a false alarm became a confirmed track");
        // Ships 1 and 2 are in the image the whole run (ship 3 a fifth of it): one track each,
        // across the 5 s silence at 120 s and the detector's id switches.
        for ship in [1, 2] {
            assert_eq!(
                f.tracks_per_ship.get(&ship),
                Some(&1),
                "seed {seed}: ship {ship} {:?}",
                f.tracks_per_ship
            );
        }
        assert!(
            f.tracks_per_ship.values().all(|&k| k == 1),
            "seed {seed}: {:?}",
            f.tracks_per_ship
        );
        let k = f.scored as f64;
        n += k;
        track_se += f.position_rmse_m.powi(2) * k;
        single_se += f.single_frame_rmse_m.powi(2) * k;
        speed_se += f.speed_rmse_mps.powi(2) * k;
        course_se += f.course_rmse_deg.powi(2) * k;
        nees += f.nees_mean * k;
    }
    let (track, single) = ((track_se / n).sqrt(), (single_se / n).sqrt());
    let (speed, course, nees) = ((speed_se / n).sqrt(), (course_se / n).sqrt(), nees / n);
    println!(
        "pooled over {} seeds: single frame RMSE {single:.2} m, track {track:.2} m ({:.0} % of it), \
         speed RMSE {speed:.3} m/s ({:.3} kn), course RMSE {course:.2}°, mean NEES {nees:.2} (4 dof)",
        SEEDS.len(),
        100.0 * track / single,
        speed * 3600.0 / 1852.0
    );
    assert!(track < single, "tracking did not gain: {track:.2} m vs {single:.2} m single frame");
    // The ships make 6–9 m/s; a filter that lost them would be off by that.
    assert!(speed < 1.0 && course < 10.0, "speed {speed} m/s, course {course}°");
    assert!((1.0..=8.0).contains(&nees), "mean NEES {nees:.2}");
}
