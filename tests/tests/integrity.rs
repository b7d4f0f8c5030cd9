//! Integrity campaign: podd must never call a wrong coordinate good.
//!
//! Every podsim fault kind (a POS time jump of both signs included) is injected into the
//! helicopter-orbit scenario (600 m, oblique stare at the sea, 40 m/s, azimuth sweep at
//! 10°/s: the geometry where timing faults cost metres) and run over 8 seeds through podd's
//! offline path. Each run's every control-point observation is located from podd's EOs and
//! compared with podsim's independent truth; an observation on an EO podd did not flag
//! degraded whose horizontal error has a squared Mahalanobis distance above 30 (2 dof, with
//! podd's own covariance: ≈ 5.5σ, probability 3e-7 for an honest σ) is a *hazardous*
//! output. The campaign requires none, and that the faults podd must see are seen.
//!
//! The first 2.5 s of a run (`START_UP_NS`) are counted apart and must be clean too: there
//! the clock models rest on the least data (seed 4 had 82 hazardous points in frames 50–59
//! from a host-clock slope fitted over a few ms).

#![allow(clippy::unwrap_used)]

use podd_rig::evaluate::EvaluationCounts;
use podd_rig::report::Report;
use podd_tests::run_seeds;
use podsim::scenario::{FaultKind, FaultSpec, FaultTarget, Scenario};

const SEEDS: [u64; 8] = [1, 2, 3, 4, 5, 6, 7, 8];
const DURATION_S: f64 = 30.0;

fn fault(kind: FaultKind, at_s: f64, duration_s: f64) -> FaultSpec {
    FaultSpec::new(kind, at_s, duration_s)
}

/// Runs the campaign scenario with `faults` over [`SEEDS`]; asserts no hazardous output and
/// returns the runs.
fn campaign(name: &str, faults: Vec<FaultSpec>) -> Vec<(Report, EvaluationCounts)> {
    campaign_with(name, faults, |_| {})
}

/// [`campaign`] on a scenario changed by `modify`.
fn campaign_with(
    name: &str,
    faults: Vec<FaultSpec>,
    modify: impl Fn(&mut Scenario),
) -> Vec<(Report, EvaluationCounts)> {
    let mut s = Scenario::load("helicopter-orbit").unwrap();
    modify(&mut s);
    s.name = format!("helicopter-orbit+{name}");
    s.faults = faults;
    let runs = run_seeds(&s, DURATION_S, &SEEDS, false).unwrap();
    for (seed, (r, c)) in SEEDS.iter().zip(&runs) {
        eprintln!(
            "{name} seed {seed}: {} obs, {} degraded EOs of {}, {} hazardous (+{} in the start-up), max d2 {:.1}, max plane error {:.3} m",
            r.observations,
            r.degraded_exposures,
            r.exposures,
            c.hazardous,
            c.hazardous_start_up,
            c.max_mahalanobis2,
            c.max_plane_error_m
        );
        assert_eq!(
            c.hazardous_start_up, 0,
            "{name} seed {seed}: hazardous outputs in the start-up"
        );
        assert_eq!(
            c.hazardous, 0,
            "{name} seed {seed}: {} located points on non-degraded EOs beyond d2 = 30 (max d2 {:.1}, \
             max plane error {:.3} m)",
            c.hazardous, c.max_mahalanobis2, c.max_plane_error_m
        );
        assert!(
            r.observations > 1000,
            "{name} seed {seed}: only {} observations used",
            r.observations
        );
    }
    runs
}

#[test]
fn pos_time_jumps_of_both_signs_are_flagged_never_trusted() {
    for jump_s in [2.0, -0.5, 0.1] {
        let runs = campaign(
            &format!("pos_time_jump {jump_s:+} s"),
            vec![FaultSpec { jump_s: Some(jump_s), ..fault(FaultKind::PosTimeJump, 10.0, 5.0) }],
        );
        for (r, _) in &runs {
            // From the jump (10 s) to the end: degraded, at 30 frames/s.
            assert!(
                r.degraded_exposures >= 500,
                "jump {jump_s}: {} degraded",
                r.degraded_exposures
            );
        }
    }
}

#[test]
fn serial_byte_faults_on_the_pos_link() {
    let on_pos = |f: FaultSpec| FaultSpec { device: Some(FaultTarget::Pos), ..f };
    campaign(
        "pos bit errors",
        vec![on_pos(FaultSpec { ber: Some(1e-4), ..fault(FaultKind::BitErrors, 5.0, 20.0) })],
    );
    campaign(
        "pos dropped bytes",
        vec![on_pos(FaultSpec {
            probability: Some(1e-3),
            ..fault(FaultKind::DropBytes, 5.0, 20.0)
        })],
    );
    campaign(
        "pos inserted bytes",
        vec![on_pos(FaultSpec {
            probability: Some(1e-3),
            ..fault(FaultKind::InsertBytes, 5.0, 20.0)
        })],
    );
    campaign("pos duplicate frames", vec![on_pos(fault(FaultKind::DuplicateFrames, 5.0, 20.0))]);
    campaign("pos stall", vec![on_pos(fault(FaultKind::Stall, 10.0, 1.0))]);
    campaign("pos unplug", vec![on_pos(fault(FaultKind::Unplug, 10.0, 2.0))]);
}

#[test]
fn gimbal_bus_faults() {
    let runs = campaign(
        "encoder silent",
        vec![FaultSpec { node_id: Some(17), ..fault(FaultKind::EncoderSilent, 10.0, 2.0) }],
    );
    for (r, _) in &runs {
        // 2 s of a silent azimuth encoder during the sweep: those exposures are degraded.
        assert!(r.degraded_exposures >= 50, "{} degraded", r.degraded_exposures);
    }
    campaign("bus off", vec![fault(FaultKind::BusOff, 10.0, 2.0)]);
    campaign(
        "can error frames",
        vec![FaultSpec { rate_hz: Some(50.0), ..fault(FaultKind::CanErrorFrames, 5.0, 20.0) }],
    );
    campaign(
        "can duplicate frames",
        vec![FaultSpec {
            device: Some(FaultTarget::Can),
            ..fault(FaultKind::DuplicateFrames, 5.0, 20.0)
        }],
    );
}

#[test]
fn trigger_and_gnss_faults() {
    // The board reboots for 1 s: no exposure while it is down, then its clock and frame
    // counter restart; podd re-anchors on its boot-up message and numbers on from the last
    // frame (nothing was exposed while the board that fires the camera was down).
    let runs = campaign("trigger reboot", vec![fault(FaultKind::TriggerReboot, 10.0, 1.0)]);
    for (r, c) in &runs {
        assert!(r.exposures >= 850, "{} exposures kept of ~870", r.exposures);
        assert_eq!(c.frames_mismatched, 0, "frame numbers off the camera's after the reboot");
    }
    // Exposures timed and numbered by the board itself (no POS event marks): its clock is
    // relearnt from its first PPS report after the boot, with the frequency its oscillator had
    // before as a prior; the pulses before that report are held and timed by it, never
    // guessed; its new counter continues the numbering. (Before the pulses were held and the
    // frequency carried over, ≈ 4 s of exposures were lost: ≥ 700 kept.)
    let runs = campaign_with(
        "trigger reboot, board-timed",
        vec![fault(FaultKind::TriggerReboot, 10.0, 1.0)],
        |s| s.pos.event_marks = false,
    );
    for (r, c) in &runs {
        assert!(r.exposures >= 850, "{} exposures kept of ~870", r.exposures);
        assert_eq!(c.frames_mismatched, 0, "frame numbers off the camera's after the reboot");
    }
    campaign(
        "missing triggers 20 %",
        vec![FaultSpec { probability: Some(0.2), ..fault(FaultKind::MissingTriggers, 5.0, 20.0) }],
    );
    campaign("gnss outage", vec![fault(FaultKind::GnssOutage, 10.0, 10.0)]);
}

/// Implausible CAN input: azimuth TPDOs 10° off the truth on the bus (a foreign sender or a
/// corrupted node; the issue measured such frames moving the gimbal azimuth by up to 10° with
/// no EO flagged). Every 7th azimuth answer between 8 and 10 s (every 35 ms, out of step with
/// the 33 ms frames so that exposures fall next to them) is replaced by one 10° off.
/// The encoder plausibility check (gimbal rate limit) refuses them and degrades the EOs around
/// them, so no located point is hazardous; with the check off the same input does produce
/// hazardous outputs, so the test can tell.
#[test]
fn implausible_encoder_frames_are_refused_and_flagged() {
    use podd_core::fusion::integrity::Reasons;
    use podd_core::pipeline::EventKind;

    let s = Scenario::load("helicopter-orbit").unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let dir = tempfile::tempdir().unwrap();
    podsim::emit::emit(podsim::world::World::new(s.clone()), 20_000_000_000, dir.path()).unwrap();
    let mut events = podd_rig::replay::load_emit_folder(dir.path()).unwrap();
    let az = cfg.can.azimuth;
    let t0 = events[0].host_ns;
    let (from, to) = (t0 + 8_000_000_000, t0 + 10_000_000_000);
    let off_counts = az.counts_for_angle(10f64.to_radians()) - az.counts_for_angle(0.0);
    let (mut seen, mut replaced) = (0, 0);
    for ev in &mut events {
        if let EventKind::Can(f) = &mut ev.kind
            && f.id() == u32::from(az.cob_id())
            && (from..to).contains(&ev.host_ns)
        {
            seen += 1;
            if seen % 7 == 0 {
                let c = az.position_counts(f.data()).unwrap();
                *f = az.encode_position(c + off_counts).unwrap();
                replaced += 1;
            }
        }
    }
    assert!(replaced > 30, "{replaced} frames replaced");

    let run = |cfg: &podd_core::pipeline::PipelineConfig| {
        let out = podd_rig::replay::replay_events(&events, cfg).unwrap();
        let (_, counts) =
            podd_rig::evaluate::evaluate(&s.name, &dir.path().join("truth"), &out.eos, cfg)
                .unwrap();
        (counts, out.eos, out.engine.stats().encoder_implausible)
    };
    let (counts, eos, refused) = run(&cfg);
    let flagged =
        eos.iter().filter(|e| e.flags.reasons.contains(Reasons::ENCODER_IMPLAUSIBLE)).count();
    eprintln!(
        "with the check: {refused} samples refused, {flagged} EOs flagged encoder_implausible, \
         {} hazardous, max d2 {:.1}",
        counts.hazardous, counts.max_mahalanobis2
    );
    assert_eq!(refused, replaced, "every implausible sample refused, nothing else");
    assert!(flagged > 30, "{flagged} EOs flagged");
    assert_eq!(counts.hazardous + counts.hazardous_start_up, 0, "{counts:?}");

    let mut unchecked = cfg.clone();
    unchecked.engine.options.max_gimbal_rate_rad_s = f64::INFINITY;
    let (counts_off, _, _) = run(&unchecked);
    eprintln!(
        "without the check: {} hazardous, max d2 {:.1}, gimbal az RMS {:.0} µrad (with: {:.0})",
        counts_off.hazardous,
        counts_off.max_mahalanobis2,
        counts_off.gimbal_az_rms_urad,
        counts.gimbal_az_rms_urad
    );
    assert!(counts_off.hazardous > 0, "the bad frames did no harm: the test tells nothing");
}

/// An uncalibrated mounting and lens (`tower-crane-uncalibrated`: boresight 0.1°, lever arm
/// 5 cm, encoder zeros 0.2°/0.15°, focal length −0.3 %, principal point and distortion
/// unknown): before this was handled podd reported σ ≈ 3.5 cm on errors of 26 cm RMS (NEES
/// 112, 15 831 hazardous points in 30 s). Now:
/// - as shipped, the scenario states the integrator's tolerances of its beliefs and they enter
///   every EO's and point's covariance: no hazardous output, and NEES at or below honest;
/// - without stated tolerances podd cannot bound the error: every EO is `uncalibrated`,
///   nothing is scored as good;
/// - with the tolerances stated as zero (what podd did before), the same run is hazardous, so
///   the test can tell.
#[test]
fn an_uncalibrated_mounting_is_covered_by_its_tolerance_or_flagged() {
    const SEEDS: [u64; 4] = [11, 12, 13, 14];
    let shipped = Scenario::load("tower-crane-uncalibrated").unwrap();
    for (seed, (r, c)) in SEEDS.iter().zip(run_seeds(&shipped, DURATION_S, &SEEDS, false).unwrap())
    {
        eprintln!(
            "stated tolerances seed {seed}: {} obs, radial RMSE {:.3} m, predicted {:.3} m, NEES {:.2}, {} hazardous, max d2 {:.1}",
            r.observations,
            r.rmse_plane_m,
            r.predicted_rmse_plane_m,
            r.nees_mean,
            c.hazardous + c.hazardous_start_up,
            c.max_mahalanobis2
        );
        assert!(r.observations > 1000, "seed {seed}: {} observations", r.observations);
        assert_eq!(r.degraded_exposures, 0, "seed {seed}: stated tolerances degrade nothing");
        assert_eq!(c.hazardous + c.hazardous_start_up, 0, "seed {seed}: hazardous outputs");
        // The injected errors are inside the stated 1σ tolerances, so the σ are cautious:
        // NEES at most honest (2, +20 %), and the σ not absurdly large (RMSE/σ ≥ 0.3).
        assert!(r.nees_mean <= 2.4, "seed {seed}: NEES {:.2} (σ too small)", r.nees_mean);
        assert!(
            r.rmse_plane_m >= 0.3 * r.predicted_rmse_plane_m,
            "seed {seed}: RMSE {:.3} m ≪ predicted {:.3} m",
            r.rmse_plane_m,
            r.predicted_rmse_plane_m
        );
    }

    let mut unstated = shipped.clone();
    let n = unstated.nominal.as_mut().unwrap();
    n.lever_arm_sigma_m = None;
    n.boresight_sigma_deg = None;
    n.zero_offset_sigma_deg = None;
    n.focal_length_sigma_mm = None;
    n.principal_offset_sigma_px = None;
    n.distortion_sigma = None;
    let (r, c) = run_seeds(&unstated, DURATION_S, &SEEDS[..1], false).unwrap().remove(0);
    assert_eq!(r.degraded_exposures, r.exposures, "unstated tolerances: every EO degraded");
    assert!(
        r.degraded_reasons.iter().any(|(name, n)| name == "uncalibrated" && *n == r.exposures),
        "reasons {:?}",
        r.degraded_reasons
    );
    assert_eq!((r.observations, c.hazardous), (0, 0));

    let mut zero = shipped.clone();
    let n = zero.nominal.as_mut().unwrap();
    n.lever_arm_sigma_m = Some([0.0; 3]);
    n.boresight_sigma_deg = Some([0.0; 3]);
    n.zero_offset_sigma_deg = Some([0.0; 2]);
    n.focal_length_sigma_mm = Some(0.0);
    n.principal_offset_sigma_px = Some([0.0; 2]);
    n.distortion_sigma = Some([0.0; 5]);
    let (r, c) = run_seeds(&zero, DURATION_S, &SEEDS[..1], false).unwrap().remove(0);
    eprintln!(
        "zero tolerances: NEES {:.1}, {} hazardous of {} observations",
        r.nees_mean, c.hazardous, r.observations
    );
    assert!(c.hazardous > r.observations / 2, "zero tolerances must be hazardous: {c:?}");
}
