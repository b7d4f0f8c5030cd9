//! The podd configuration an integrator would write for the pod a podsim scenario describes.
//!
//! Only what a real installation knows goes in: the nominal calibration (mounting, boresight,
//! interior orientation, encoder conventions), the device rates and the sensors' specified σ.
//! Nothing of podsim's error realisation or truth is used.
//!
//! Pixel convention: podd's, the documented one (pixel centres at integers, (0, 0) the centre of
//! the top-left pixel: `cx = (width − 1)/2 + offset`). podsim puts the origin at the outer
//! top-left corner (pixel (i, j) centred at (i + ½, j + ½)); its principal offset is relative to
//! its own image centre, so the offset carries over unchanged, and podsim's pixels are converted
//! at the boundary with [`podd_pixel`].

use georef::camera::{BrownConrady, CameraError, CameraModel, InteriorSigmas};
use georef::chain::{ChainConfig, GimbalConfig, PosPlacement};
use podsim::scenario::Scenario;
use protocols::canopen::encoder::{Direction, EncoderAxisConfig};
use protocols::canopen::profile::GimbalCanProfile;

use podd_core::clock::envelope::EnvelopeConfig;
use podd_core::clock::host::ExposureReportConfig;
use podd_core::clock::pps::PpsConfig;
use podd_core::clock::sync_grid::SyncGridConfig;
use podd_core::fusion::engine::{EngineConfig, FusionOptions, StrobeSource};
use podd_core::fusion::exposure::{ExposureConfig, StrobeEdge};
use podd_core::pipeline::PipelineConfig;

/// podsim's pixel (origin at the outer top-left corner) in podd's convention (origin at the
/// centre of the top-left pixel): the one place the rig converts.
pub fn podd_pixel(u_podsim_px: f64, v_podsim_px: f64) -> (f64, f64) {
    (u_podsim_px - 0.5, v_podsim_px - 0.5)
}

fn encoder(spec: &podsim::scenario::EncoderSpec) -> EncoderAxisConfig {
    let steps = 1u64 << spec.resolution_bits.min(31);
    let dir = if spec.direction < 0 { Direction::Reverse } else { Direction::Forward };
    // podsim's encoder reads `dir·angle + zero`; protocols maps counts → `dir·counts·step − z`,
    // so z = dir·zero.
    EncoderAxisConfig {
        node: spec.node_id,
        steps_per_turn: steps as u32,
        direction: dir,
        zero_offset_rad: f64::from(spec.direction.signum()) * spec.zero_offset_deg.to_radians(),
        ..EncoderAxisConfig::default()
    }
}

/// Bits on the wire of a standard data frame with `data_bytes` bytes, as podsim's bus model
/// counts them: 47 of frame and 8 per byte, plus the worst-case stuff bits.
fn frame_bits(data_bytes: u32) -> u32 {
    47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) / 4
}

/// Time of `bits` at the scenario's bit rate, ns, rounded up.
fn bits_ns(s: &Scenario, bits: u32) -> f64 {
    (f64::from(bits) * 1e9 / f64::from(s.can.bitrate)).ceil()
}

/// The host clock from the trigger board's PPS reports, as an integrator who knows the board
/// and the bus would configure it. The report leaves `report_delay_us` after the edge; its last
/// bit is on the wire one frame later (6 data bytes, podsim's frame length: 47 + 8·6 bits and
/// the worst-case stuff bits) — unless frames of higher priority were queued when it became
/// ready: a SYNC (with its counter byte), both encoders' TPDOs and the board's own exposure
/// report can go first. The bus schedule decides which (with the SYNC phase-locked to the GPS
/// second, podsim's report waits behind one TPDO every time), so the latency is taken as
/// uniform over that window: its middle, σ = window/√12.
fn pps_report_envelope(s: &Scenario) -> Option<EnvelopeConfig> {
    let frame_ns = |data_bytes: u32| bits_ns(s, frame_bits(data_bytes));
    let floor_ns = s.can.trigger.report_delay_us * 1e3 + frame_ns(6);
    let window_ns = frame_ns(1) + 2.0 * frame_ns(4) + frame_ns(8);
    Some(EnvelopeConfig {
        bucket_ns: 2_000_000_000,
        window_buckets: 30,
        latency_min_ns: (floor_ns + window_ns / 2.0).round() as i64,
        latency_sigma_ns: window_ns / 12f64.sqrt(),
        ..EnvelopeConfig::default()
    })
}

/// The host clock from the trigger board's exposure reports, configured the same way: the
/// report leaves `report_delay_us` after the strobe's falling edge and its last bit is on the
/// wire one 8-data-byte frame later (podsim's frame length, worst-case stuffing) when nothing
/// held it; a report within one such frame (+ the 3-bit interframe space) of the previous
/// frame's stamp may have waited behind it and is left out. σ 2 µs: the board's µs counter
/// and the reported µs strobe length, and the board clock's own σ, which must be within it for
/// a report to be used. Buckets of 500 ms hold 10–30 reports at podsim's frame rates.
fn exposure_report_config(s: &Scenario) -> Option<ExposureReportConfig> {
    let frame_bits = frame_bits(8);
    Some(ExposureReportConfig {
        frame_ns: bits_ns(s, frame_bits + 3) as i64,
        envelope: EnvelopeConfig {
            latency_min_ns: (s.can.trigger.report_delay_us * 1e3 + bits_ns(s, frame_bits)).round()
                as i64,
            latency_sigma_ns: 2_000.0,
            bucket_ns: 500_000_000,
            window_buckets: 40,
            stale_after_ns: 2_000_000_000,
            single_message_sigma_ns: 10_000.0,
            ..EnvelopeConfig::default()
        },
    })
}

/// Most the host's own receive path adds to a POS frame's delay beyond the device's latency
/// (ns), on the live rig's ptys: podsim's writer thread wakes up to 50 µs late (Linux's default
/// timer slack), the pty hands the bytes to its reader through a kernel work queue, and podd's
/// reader task wakes — three wake-ups of tens of µs each when idle, more under load. Measured
/// (`rig::alignment` `pos_frame_start`, tower-crane, 4 live runs, machine idle): 185–219 µs
/// mean. Offline replay stamps frames exactly: there is no host path to allow for.
pub const HOST_PATH_MAX_NS: f64 = 500_000.0;

/// The POS envelope of [`from_scenario`] (the device's latency, ±100 µs) widened for a host
/// receive path: a delay that is always positive, taken as uniform over 0…`host_path_max_ns`
/// — its middle added to the floor, σ = max/√12 added in quadrature. Without it the live rig's
/// envelope floor was 0.2 ms late with a σ of 0.1 ms, and the encoder sample times timed through
/// it were 1.5× less certain than their σ said (issue 12).
pub fn with_host_path(device: EnvelopeConfig, host_path_max_ns: f64) -> EnvelopeConfig {
    EnvelopeConfig {
        latency_min_ns: device.latency_min_ns + (host_path_max_ns / 2.0).round() as i64,
        latency_sigma_ns: device.latency_sigma_ns.hypot(host_path_max_ns / 12f64.sqrt()),
        ..device
    }
}

/// The host clock from podsim's SYNCs, when podsim is the gimbal bus's SYNC producer: its SYNC
/// timer runs on GPS time from the scenario's start, so each SYNC is ready at `start + k·period`
/// and, on an idle bus, its last bit (the stamp) follows one SYNC frame later (no counter byte:
/// 55 bits). A frame already on the bus can hold it; the envelope's minima are the SYNCs that
/// were not held. podsim's timer is exact: σ 1 µs stands for a real producer's resolution. The
/// first SYNC's hold is unknown but at most one longest frame (8 data bytes: 135 bits): that
/// is its single-message σ. Buckets of 250 ms close four times a second, so the line rests on
/// unheld SYNCs from the first quarter second on.
/// None when podd produces SYNC (`can.sync_from_host`): those follow the host's timer.
fn sync_grid(s: &Scenario) -> Option<SyncGridConfig> {
    if s.can.sync_from_host || s.can.sync_rate_hz <= 0.0 {
        return None;
    }
    let period_ns = (1e9 / s.can.sync_rate_hz).round() as i64;
    let bit_ns = 1e9 / f64::from(s.can.bitrate);
    let sync_frame_ns = bits_ns(s, frame_bits(0)) as i64;
    Some(SyncGridConfig {
        period_ns,
        phase_ns: s.start_gps_ns().rem_euclid(period_ns),
        envelope: EnvelopeConfig {
            latency_min_ns: sync_frame_ns,
            latency_sigma_ns: 1_000.0,
            bucket_ns: 250_000_000,
            window_buckets: 40,
            stale_after_ns: 1_000_000_000,
            single_message_sigma_ns: f64::from(frame_bits(8)) * bit_ns,
            ..EnvelopeConfig::default()
        },
    })
}

/// The σ a scenario's `[nominal]` states for the integrator's beliefs.
struct NominalTolerances {
    lever_arm_m: [f64; 3],
    boresight_deg: [f64; 3],
    zero_offset_deg: [f64; 2],
    interior: InteriorSigmas,
    /// A nominal value is given without its tolerance: its error cannot be bounded.
    unstated: bool,
}

/// The tolerances of `[nominal]`: a believed value with its `*_sigma*` key gets that σ; a
/// value the table leaves out is the truth (σ 0); a believed value *without* a stated σ sets
/// `unstated` (podd then flags every EO `uncalibrated` rather than guess a tolerance).
fn nominal_tolerances(n: &podsim::scenario::Nominal, pixel_pitch_um: f64) -> NominalTolerances {
    let mut unstated = false;
    let mut take = |given: bool, sigma: Option<&[f64]>, out: &mut [f64]| match sigma {
        Some(v) if given => out.copy_from_slice(v),
        _ => unstated |= given,
    };
    let mut t = NominalTolerances {
        lever_arm_m: [0.0; 3],
        boresight_deg: [0.0; 3],
        zero_offset_deg: [0.0; 2],
        interior: InteriorSigmas::default(),
        unstated: false,
    };
    take(n.lever_arm_m.is_some(), n.lever_arm_sigma_m.as_ref().map(|v| &v[..]), &mut t.lever_arm_m);
    take(
        n.boresight_deg.is_some(),
        n.boresight_sigma_deg.as_ref().map(|v| &v[..]),
        &mut t.boresight_deg,
    );
    take(
        n.azimuth_zero_offset_deg.is_some() || n.elevation_zero_offset_deg.is_some(),
        n.zero_offset_sigma_deg.as_ref().map(|v| &v[..]),
        &mut t.zero_offset_deg,
    );
    let mut f_mm = [0.0];
    take(
        n.focal_length_mm.is_some(),
        n.focal_length_sigma_mm.as_ref().map(std::slice::from_ref),
        &mut f_mm,
    );
    t.interior.focal_length_px = f_mm[0] / (pixel_pitch_um * 1e-3);
    take(
        n.principal_offset_px.is_some(),
        n.principal_offset_sigma_px.as_ref().map(|v| &v[..]),
        &mut t.interior.principal_point_px,
    );
    take(
        n.distortion.is_some(),
        n.distortion_sigma.as_ref().map(|v| &v[..]),
        &mut t.interior.distortion,
    );
    t.unstated = unstated;
    t
}

/// The configuration for a scenario's pod. `perfect`: the scenario runs with all sensor noise
/// off, so podd is told its sensors are (nearly) perfect too.
pub fn from_scenario(s: &Scenario, perfect: bool) -> Result<PipelineConfig, CameraError> {
    let m = &s.mounting;
    let e = &s.pos.errors;
    let c = &s.camera;
    // The integrator's beliefs: `[nominal]` where given, else the true value.
    let n = s.nominal.clone().unwrap_or_default();
    let focal_mm = n.focal_length_mm.unwrap_or(c.focal_length_mm);
    let offset_px = n.principal_offset_px.unwrap_or(c.principal_offset_px);
    let [k1, k2, k3, p1, p2] = n.distortion.unwrap_or([c.k1, c.k2, c.k3, c.p1, c.p2]);
    let tol = nominal_tolerances(&n, c.pixel_pitch_um);
    let camera = CameraModel::new(
        focal_mm / (c.pixel_pitch_um * 1e-3),
        (f64::from(c.width_px) - 1.0) / 2.0 + offset_px[0],
        (f64::from(c.height_px) - 1.0) / 2.0 + offset_px[1],
        c.width_px,
        c.height_px,
        BrownConrady { k1, k2, k3, p1, p2 },
    )?
    .with_interior_sigma(tol.interior)?;
    let mut az_spec = m.azimuth_encoder.clone();
    let mut el_spec = m.elevation_encoder.clone();
    az_spec.zero_offset_deg = n.azimuth_zero_offset_deg.unwrap_or(az_spec.zero_offset_deg);
    el_spec.zero_offset_deg = n.elevation_zero_offset_deg.unwrap_or(el_spec.zero_offset_deg);
    let az = encoder(&az_spec);
    let el = encoder(&el_spec);
    let step =
        |a: &EncoderAxisConfig| std::f64::consts::TAU / f64::from(a.steps_per_turn) / 12f64.sqrt();
    let tiny = 1e-9;
    let engine = EngineConfig {
        chain: ChainConfig {
            pos_placement: PosPlacement::Base,
            mount_rpy_deg: m.mount_rotation_deg,
            lever_arm_m: n.lever_arm_m.unwrap_or(m.lever_arm_m),
            camera_offset_m: m.camera_offset_m,
            gimbal: GimbalConfig::default(),
            boresight_rpy_deg: n.boresight_deg.unwrap_or(m.boresight_deg),
        },
        host_pps: PpsConfig::default(),
        envelope: EnvelopeConfig {
            latency_min_ns: (s.pos.latency_min_ms * 1e6).round() as i64,
            latency_sigma_ns: 100_000.0,
            ..EnvelopeConfig::default()
        },
        trigger_pps: PpsConfig { edge_sigma_ns: 1_000.0, ..PpsConfig::default() },
        trigger_pps_reports: pps_report_envelope(s),
        trigger_exposure_reports: exposure_report_config(s),
        sync_grid: sync_grid(s),
        options: FusionOptions {
            exposure: ExposureConfig {
                frame_period_ns: (1e9 / c.fps).round() as i64,
                exposure_ns: (c.exposure_us * 1e3).round() as i64,
                strobe_edge: StrobeEdge::Start,
                mark_sigma_ns: 20.0,
            },
            strobe_source: if s.pos.event_marks {
                StrobeSource::Mark
            } else {
                StrobeSource::TriggerBoard
            },
            mark_input: 1,
            gimbal_present: true,
            max_extrapolation_ns: 20_000_000,
            max_wait_ns: 300_000_000,
            pos_sigma_max_age_ns: 3_000_000_000,
            default_position_sigma_m: if perfect {
                [tiny; 3]
            } else {
                [e.north_m.sigma, e.east_m.sigma, e.down_m.sigma]
            },
            default_attitude_sigma_deg: if perfect {
                [tiny; 3]
            } else {
                [e.roll_deg.sigma, e.pitch_deg.sigma, e.heading_deg.sigma]
            },
            encoder_sigma_rad: [step(&az), step(&el)],
            boresight_sigma_deg: tol.boresight_deg,
            lever_arm_sigma_m: tol.lever_arm_m,
            zero_offset_sigma_deg: tol.zero_offset_deg,
            mounting_correlation: None,
            uncalibrated: tol.unstated,
            gimbal_accel_sigma_rps2: 1.0,
            buffer_samples: 8192,
            pos_time_tolerance_ns: podd_core::fusion::engine::DEFAULT_POS_TIME_TOLERANCE_NS,
            pos_time_hold_ns: podd_core::fusion::engine::DEFAULT_POS_TIME_HOLD_NS,
            mark_tolerance_m: podd_core::fusion::engine::DEFAULT_MARK_TOLERANCE_M,
            mark_tolerance_rad: podd_core::fusion::engine::DEFAULT_MARK_TOLERANCE_RAD,
            max_gimbal_rate_rad_s: podd_core::fusion::engine::DEFAULT_MAX_GIMBAL_RATE_RAD_S,
        },
    };
    let can = GimbalCanProfile {
        azimuth: az,
        elevation: el,
        trigger_board: true,
        trigger_node: s.can.trigger.node_id,
    };
    Ok(PipelineConfig {
        engine,
        camera,
        zoom: zoom_config(s),
        can,
        pos_line: protocols::line::LineTiming::new(
            s.pos.baud,
            protocols::line::Framing::EIGHT_N_ONE,
        ),
        // podsim's POS is a NovAtel SPAN.
        pos_dialect: podd_core::pipeline::PosDialect::NovatelOem7,
        pixel_sigma_px: if perfect { tiny } else { c.observation_sigma_px },
        ground_height_sigma_m: 0.0,
        pos_error_correlation_time_ns: {
            let tau_s =
                [&e.north_m, &e.east_m, &e.down_m, &e.roll_deg, &e.pitch_deg, &e.heading_deg]
                    .iter()
                    .map(|g| g.tau_s)
                    .filter(|t| t.is_finite() && *t > 0.0)
                    .fold(f64::INFINITY, f64::min);
            tau_s.is_finite().then(|| (tau_s * 1e9).round() as i64)
        },
    })
}

/// Zoom encoder spacing of the lens table the rig gives podd for a zoom camera, counts.
///
/// The table is sampled from podsim's true lens (a calibrated pod), a node every 8 counts
/// (2049 nodes over 0x0000–0x4000). The interpolation error then scales from the 9-node
/// figures of `georef::zoom` (h = 2048 counts): h² mid-range, h^1.8 on the first interval, so
/// ≤ 4.9e-3·(8/2048)^1.8 ≈ 2.3e-7 of f at the wide end and ≈ 5e-10 from mid-range on — at the
/// 17 mm end 960 px off-axis that is 2e-4 px, 0.2 mm on the ground at 3 km: far below the
/// millimetre of the perfect-sensor proof and the pixel noise of the paper's errors. Zoom steps
/// to positions on the 8-count grid are exact.
pub const LENS_NODE_SPACING: u16 = 8;

/// The focus positions of the lens table's columns when the scenario's host polls the focus
/// (`host_poll_focus`): the ends of the focus range, far and near. podsim's breathing is linear
/// in focus, so two nodes per zoom position reproduce it exactly.
pub const LENS_NODE_FOCUS: [u16; 2] = [0x1000, 0xC000];

/// The zoom camera of a scenario with `[camera.zoom]`: a lens table sampled from podsim's true
/// lens every [`LENS_NODE_SPACING`] counts (node σ 0: the truth), and the VISCA link with the
/// camera's documented processing time (`reply_latency_us`, `reply_jitter_us`). When the host
/// polls the focus (`host_poll_focus`) the table has focus as its second index: a node at
/// each of [`LENS_NODE_FOCUS`] per zoom position (a pod calibrated across focus); otherwise it
/// is indexed by zoom only, at the auto focus (as [`zoom_config_without_focus`]).
pub fn zoom_config(s: &Scenario) -> Option<podd_core::pipeline::ZoomConfig> {
    let focus = s.camera.zoom.as_ref()?.host_poll_focus;
    zoom_config_with(s, focus)
}

/// [`zoom_config`] with a lens table indexed by zoom only (the auto-focus lens), whatever the
/// host polls: what podd would use if it ignored the focus.
pub fn zoom_config_without_focus(s: &Scenario) -> Option<podd_core::pipeline::ZoomConfig> {
    zoom_config_with(s, false)
}

fn zoom_config_with(s: &Scenario, with_focus: bool) -> Option<podd_core::pipeline::ZoomConfig> {
    let c = &s.camera;
    let z = c.zoom.as_ref()?;
    let pitch_mm = c.pixel_pitch_um * 1e-3;
    let node = |position: u16, focus: Option<u16>| {
        let l = match focus {
            Some(f) => z.lens_at_focus(f64::from(position), f64::from(f)),
            None => z.lens_at(f64::from(position)),
        };
        georef::zoom::LensNode {
            position,
            focus,
            focal_length_px: l.f_mm / pitch_mm,
            // podsim's principal point is image centre + offset + wander in corner-origin
            // pixels; podd's offset is from its own centre ((w − 1)/2, pixel-centre origin):
            // the same offset.
            principal_point_offset_px: [
                c.principal_offset_px[0] + l.principal_wander_px[0],
                c.principal_offset_px[1] + l.principal_wander_px[1],
            ],
            distortion: BrownConrady { k1: l.k1, k2: l.k2, k3: c.k3, p1: c.p1, p2: c.p2 },
            sigma: InteriorSigmas::default(),
        }
    };
    let nodes = (0..=podsim::zoom::TELE_POSITION)
        .step_by(usize::from(LENS_NODE_SPACING))
        .flat_map(|position| {
            let focus: Vec<Option<u16>> =
                if with_focus { LENS_NODE_FOCUS.map(Some).to_vec() } else { vec![None] };
            focus.into_iter().map(move |f| node(position, f))
        })
        .collect();
    let lens = georef::zoom::ZoomLens::new(c.width_px, c.height_px, nodes).ok()?;
    Some(podd_core::pipeline::ZoomConfig {
        lens,
        link: podd_core::ingest::visca::ViscaLink {
            baud: z.baud,
            reply_latency_ns: (z.reply_latency_us * 1e3).round() as i64,
            reply_jitter_ns: Some((z.reply_jitter_us * 1e3).round() as i64),
            ..Default::default()
        },
        options: Default::default(),
    })
}

/// A configuration for the live rig: the same pod, but podd is given no bound on the emulated
/// camera's reply jitter (`reply_jitter_ns: None`; the documented latency, a true minimum,
/// stays).
///
/// podsim's camera shares the host with podd: it receives an inquiry when its thread is
/// scheduled, and a loaded host (`stress-ng --cpu 2` on 2 cores: whole CFS timeslices of
/// 3–4 ms) delays that by milliseconds beyond the jitter the scenario states — something a
/// real camera's own processor does not do. The jitter bound would then end the sample window
/// before the sample; the read bound holds whatever the scheduler does (the emulator writes a
/// reply only once its last byte has crossed the line).
pub fn for_live_rig(mut cfg: PipelineConfig) -> PipelineConfig {
    if let Some(z) = &mut cfg.zoom {
        z.link.reply_jitter_ns = None;
    }
    cfg
}

/// Whether a scenario already has every POS and image noise off (e.g. a perfect-sensor emit
/// being replayed): podd is then told its sensors are perfect, as with `--perfect-sensors`.
pub fn is_perfect(s: &Scenario) -> bool {
    let e = &s.pos.errors;
    [
        e.north_m.sigma,
        e.east_m.sigma,
        e.down_m.sigma,
        e.roll_deg.sigma,
        e.pitch_deg.sigma,
        e.heading_deg.sigma,
    ]
    .iter()
    .all(|&x| x == 0.0)
        && s.camera.observation_sigma_px == 0.0
}

/// Turn every sensor noise of a scenario off (the `--perfect-sensors` run): POS error
/// processes, velocity noise, image measurement noise, PPS and trigger jitter. Deterministic
/// timing (latencies, clock drift, byte times) and encoder quantisation stay: they are not noise
/// but properties podd must model.
pub fn make_perfect(s: &mut Scenario) {
    let e = &mut s.pos.errors;
    for g in [
        &mut e.north_m,
        &mut e.east_m,
        &mut e.down_m,
        &mut e.roll_deg,
        &mut e.pitch_deg,
        &mut e.heading_deg,
    ] {
        g.sigma = 0.0;
    }
    e.velocity_sigma_mps = 0.0;
    s.camera.observation_sigma_px = 0.0;
    s.gnss.pps_jitter_ns = 0.0;
    s.gnss.horizontal_error.sigma = 0.0;
    s.gnss.vertical_error.sigma = 0.0;
    s.can.trigger.jitter_ns = 0.0;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn make_perfect_gives_a_perfect_scenario() {
        let mut s = Scenario::load("tower-crane").unwrap();
        assert!(!is_perfect(&s));
        make_perfect(&mut s);
        assert!(is_perfect(&s));
        s.camera.observation_sigma_px = 0.1;
        assert!(!is_perfect(&s));
    }
}
