//! `podsim emit`: run a scenario as fast as possible and write every device's output and the
//! truth to a folder. Deterministic given the scenario and seed.
//!
//! Layout of the output folder (formats in `TRUTH.md`):
//! `truth/` (pose, exposures, observations, control points, POS errors, encoder samples),
//! `pos.bin` + `pos.times.csv`, `gnss.nmea` + `gnss.times.csv`, `can.log` (candump `-l`),
//! `pps.csv`, `faults.csv`, `gnss.fixes.csv`, `can.values.csv`, `scenario.toml`; with
//! `[camera.zoom]` also `camera.visca.csv` (the VISCA conversation: the host's zoom position
//! inquiries at `host_poll_hz` and the camera's replies, one packet a row: `direction` `tx`
//! (host → camera, `host_ns` when the host wrote it) or `rx` (camera → host, `host_ns` when the
//! host's read of its last byte returned: the line's end plus the transports' `rx_latency_us`
//! and jitter, as the serial streams), `bytes` in hex) and `truth/zoom.csv` (a row per reply and
//! per exposure, `zoom_pty`'s format; `written_host_ns` is empty). The pixel observations of a
//! zoom camera are made with the true lens at each exposure's mid-time.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use protocols::candump;

use crate::detector::ShipsWriter;
use crate::devices::can_bus::{BusFrame, CanMessage};
use crate::devices::pos::PosMessage;
use crate::devices::rng_for;
use crate::error::SimError;
use crate::faults::FaultSchedule;
use crate::gps_time::NS_PER_S;
use crate::protocol_encoders::ProtocolEncoders;
use crate::rig::{Rig, streams};
use crate::truth::TruthWriter;
use crate::wire::{Encoders, SerialPipeline};
use crate::world::World;
use crate::zoom::ViscaCamera;
use crate::zoom_pty::{Image, ReplyCols, ZOOM_HEADER};

/// The header of `camera.visca.csv`.
pub const VISCA_HEADER: &str = "direction,host_ns,bytes";

/// The VISCA camera of an emit run and its outputs.
struct ZoomEmit {
    cam: ViscaCamera,
    img: Image,
    poll_ns: i64,
    next_poll_ns: i64,
    inquiry: Vec<u8>,
    visca: BufWriter<File>,
    truth: BufWriter<File>,
    replies: u64,
    rx_rng: rand::rngs::StdRng,
}

/// The scenario's fixed camera `base` (its sensor, k3 and tangential terms) with the true
/// zoom lens `l` (at an instant: `ViscaCamera::lens_at_time`): the true interior orientation
/// then. `principal_base_px` is the image centre + `[camera] principal_offset_px`
/// (corner-origin pixels).
pub(crate) fn lens_camera(
    l: crate::zoom::LensState,
    base: &crate::camera::CameraModel,
    pixel_pitch_um: f64,
    principal_base_px: [f64; 2],
) -> crate::camera::CameraModel {
    base.zoomed(
        l.f_mm / (pixel_pitch_um * 1e-3),
        principal_base_px[0] + l.principal_wander_px[0],
        principal_base_px[1] + l.principal_wander_px[1],
        l.k1,
        l.k2,
    )
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

/// What an emit run produced.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct EmitSummary {
    /// Output folder.
    pub out_dir: PathBuf,
    /// POS solutions.
    pub pos_solutions: u64,
    /// POS event marks.
    pub pos_marks: u64,
    /// GNSS fixes.
    pub gnss_fixes: u64,
    /// PPS edges.
    pub pps_edges: u64,
    /// CAN frames delivered.
    pub can_frames: u64,
    /// Exposures (incl. missed).
    pub exposures: u64,
    /// Control-point observations.
    pub observations: u64,
    /// Detections the detector output (`[detector]`; left out of the JSON summary when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub detections: u64,
    /// What the byte faults did on the POS link.
    pub pos_link_faults: crate::faults::ByteFaultCounts,
    /// What the byte faults did on the GNSS link.
    pub gnss_link_faults: crate::faults::ByteFaultCounts,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Header of `pos.times.csv` / `gnss.times.csv`.
pub const TIMES_HEADER: &str = "frame,byte_offset,byte_len,message,gps_time_ns,ready_gps_ns,start_host_ns,last_byte_host_ns,rx_host_ns,fault";

/// One `can.log` line as `candump -l` writes it: the time in whole µs (candump prints the
/// kernel stamp's `tv_usec`, truncated; 9 digits would read as a different time to canplayer).
pub fn can_log_line(time_ns: i64, frame: &protocols::can::CanFrame) -> Result<String, SimError> {
    let mut line = String::new();
    candump::write_log_line(&mut line, Some(time_ns.div_euclid(1000) * 1000), "can0", 0, frame)
        .map_err(SimError::CandumpLine)?;
    Ok(line)
}

/// Header of `truth/encoders.csv`.
pub const ENCODERS_HEADER: &str = "sample_gps_ns,delivered_gps_ns,node,count,true_angle_deg";

/// Append the `encoders.csv` row of `f` if it is an encoder TPDO.
pub fn write_encoder_row(w: &mut impl Write, f: &BusFrame) -> std::io::Result<()> {
    if let CanMessage::EncoderPosition { node, count, true_angle_rad, sample_gps_ns } = f.msg {
        writeln!(
            w,
            "{sample_gps_ns},{},{node},{count},{:.9}",
            f.delivered_gps_ns,
            true_angle_rad.to_degrees()
        )?;
    }
    Ok(())
}

/// Host clock of the emit run: `host_start + (gps − start)·(1 + ppm·10⁻⁶)`, ns.
#[derive(Debug, Clone, Copy)]
pub struct HostClock {
    start_gps_ns: i64,
    host_start_ns: i64,
    rate: f64,
}

impl HostClock {
    /// From the scenario's transports table.
    pub fn new(world: &World) -> Self {
        let t = &world.scenario.transports;
        Self {
            start_gps_ns: world.start_gps_ns,
            host_start_ns: t.host_start_ns,
            rate: 1.0 + t.host_clock_ppm * 1e-6,
        }
    }

    /// Host time of a GPS instant.
    pub fn host_ns(&self, gps_ns: i64) -> i64 {
        self.host_start_ns + ((gps_ns - self.start_gps_ns) as f64 * self.rate).round() as i64
    }
}

fn csv(dir: &Path, name: &str, header: &str) -> std::io::Result<BufWriter<File>> {
    let mut w = BufWriter::new(File::create(dir.join(name))?);
    writeln!(w, "{header}")?;
    Ok(w)
}

/// Write `faults.csv` (every scheduled fault with its GPS window).
pub fn write_faults(dir: &Path, sched: &FaultSchedule) -> std::io::Result<()> {
    let mut w = csv(
        dir,
        "faults.csv",
        "start_gps_ns,end_gps_ns,kind,device,ber,probability,jump_s,rate_hz,node_id",
    )?;
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for f in sched.specs() {
        let (a, b) = sched.window_ns(f);
        writeln!(
            w,
            "{a},{b},{},{},{},{},{},{},{}",
            serde_json::to_value(f.kind)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default(),
            f.device
                .and_then(|d| serde_json::to_value(d).ok())
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default(),
            opt(f.ber),
            opt(f.probability),
            opt(f.jump_s),
            opt(f.rate_hz),
            f.node_id.map(|n| n.to_string()).unwrap_or_default()
        )?;
    }
    w.flush()
}

/// Run the scenario for `duration_ns` and write everything into `out_dir`.
pub fn emit(world: World, duration_ns: i64, out_dir: &Path) -> Result<EmitSummary, SimError> {
    emit_with_progress(world, duration_ns, out_dir, &mut |_, _| {})
}

/// [`emit`], calling `progress(done_ns, total_ns)` after each simulated second (scenario time
/// since the start, increasing; for a positive duration the last call has `done_ns ==
/// total_ns == duration_ns`), for a progress bar.
pub fn emit_with_progress(
    world: World,
    duration_ns: i64,
    out_dir: &Path,
    progress: &mut dyn FnMut(i64, i64),
) -> Result<EmitSummary, SimError> {
    let truth_dir = out_dir.join("truth");
    std::fs::create_dir_all(&truth_dir)?;
    std::fs::write(out_dir.join("scenario.toml"), toml::to_string(&world.scenario)?)?;
    let seed = world.scenario.seed;
    let host = HostClock::new(&world);
    let start = world.start_gps_ns;
    let end = start + duration_ns;
    let pose_period_ns = (1e9 / world.scenario.truth.pose_rate_hz).round() as i64;
    let mut truth = TruthWriter::new(&truth_dir, &world, rng_for(seed, streams::OBSERVATIONS))?;
    let mut ships_w =
        ShipsWriter::new(&world, &truth_dir, out_dir, rng_for(seed, streams::DETECTOR))?;
    let mut rig = Rig::new(world, true);
    write_faults(&truth_dir, &rig.faults)?;
    std::fs::copy(truth_dir.join("faults.csv"), out_dir.join("faults.csv"))?;

    let mut pos_err = csv(
        &truth_dir,
        "pos_solutions.csv",
        "epoch_gps_ns,reported_gps_ns,ready_gps_ns,lat_deg,lon_deg,h_m,vel_n_mps,vel_e_mps,vel_u_mps,\
         roll_deg,pitch_deg,azimuth_deg,err_north_m,err_east_m,err_down_m,err_roll_deg,err_pitch_deg,err_heading_deg",
    )?;
    let mut marks = csv(&truth_dir, "pos_marks.csv", "exposure,mark_gps_ns,ready_gps_ns")?;
    let mut enc_w = csv(&truth_dir, "encoders.csv", ENCODERS_HEADER)?;
    let mut pps_w = csv(out_dir, "pps.csv", "second_gps_ns,edge_gps_ns,edge_host_ns")?;
    let mut fixes = csv(
        out_dir,
        "gnss.fixes.csv",
        "epoch_gps_ns,ready_gps_ns,valid,lat_deg,lon_deg,h_m,quality,satellites",
    )?;
    let mut canv =
        csv(out_dir, "can.values.csv", "delivered_gps_ns,delivered_host_ns,cob_id,message")?;
    let mut enc = ProtocolEncoders::new(&rig.world.scenario);
    let mut pipe = SerialPipeline::new(&rig.world.scenario);
    let mut streams_out = [
        (
            BufWriter::new(File::create(out_dir.join("pos.bin"))?),
            csv(out_dir, "pos.times.csv", TIMES_HEADER)?,
            0u64,
            0u64,
        ),
        (
            BufWriter::new(File::create(out_dir.join("gnss.nmea"))?),
            csv(out_dir, "gnss.times.csv", TIMES_HEADER)?,
            0,
            0,
        ),
    ];
    let mut can_log = BufWriter::new(File::create(out_dir.join("can.log"))?);
    let rx_latency_ns = (rig.world.scenario.transports.rx_latency_us * 1e3).round() as i64;
    let rx_jitter_ns = rig.world.scenario.transports.rx_jitter_us * 1e3;
    let mut rx_rng = rng_for(seed, streams::HOST_RX);
    let mut sum = EmitSummary { out_dir: out_dir.to_path_buf(), ..Default::default() };
    let cam_spec = rig.world.scenario.camera.clone();
    let mut zoom = match &cam_spec.zoom {
        None => None,
        Some(z) => {
            let mut truth_w = BufWriter::new(File::create(truth_dir.join("zoom.csv"))?);
            writeln!(truth_w, "{ZOOM_HEADER}")?;
            let ask = |q| {
                protocols::visca::Request::inquiry(protocols::visca::Address::ONE, q)
                    .encode()
                    .as_bytes()
                    .to_vec()
            };
            let mut inquiry = ask(protocols::visca::Inquiry::ZoomPosition);
            if z.host_poll_focus {
                inquiry.extend(ask(protocols::visca::Inquiry::FocusPosition));
            }
            Some(ZoomEmit {
                cam: ViscaCamera::new(z, start, rng_for(seed, streams::ZOOM)),
                img: Image {
                    principal_base_px: [
                        f64::from(cam_spec.width_px) / 2.0 + cam_spec.principal_offset_px[0],
                        f64::from(cam_spec.height_px) / 2.0 + cam_spec.principal_offset_px[1],
                    ],
                },
                poll_ns: (1e9 / z.host_poll_hz).round().max(1.0) as i64,
                next_poll_ns: start,
                inquiry,
                visca: csv(out_dir, "camera.visca.csv", VISCA_HEADER)?,
                truth: truth_w,
                replies: 0,
                // Its own stream: the other streams' draws do not change with a zoom camera.
                rx_rng: rng_for(seed, streams::ZOOM ^ (streams::HOST_RX << 8)),
            })
        }
    };

    let mut next_pose = start;
    let mut t = start;
    while t < end {
        let until = (t + NS_PER_S).min(end);
        let w = rig.step(until);
        while next_pose < until {
            truth.pose(next_pose, &rig.world.truth(next_pose))?;
            next_pose += pose_period_ns;
        }
        if let Some(z) = &mut zoom {
            while z.next_poll_ns < until {
                let tp = z.next_poll_ns;
                let mut replies = z.cam.poll_due(tp);
                writeln!(z.visca, "tx,{},{}", host.host_ns(tp), hex(&z.inquiry))?;
                replies.extend(z.cam.receive(tp, &z.inquiry));
                for o in replies {
                    let jitter: f64 = if rx_jitter_ns > 0.0 {
                        rand::Rng::sample(
                            &mut z.rx_rng,
                            rand_distr::Exp::new(1.0 / rx_jitter_ns).expect("rate > 0"),
                        )
                    } else {
                        0.0
                    };
                    let read_ns = host.host_ns(o.end_ns) + rx_latency_ns + jitter.round() as i64;
                    writeln!(z.visca, "rx,{read_ns},{}", hex(o.packet.as_bytes()))?;
                    let tail = ReplyCols {
                        request_ns: o.request_ns,
                        end_ns: Some(o.end_ns),
                        written_host_ns: None,
                        packet: Some(o.packet.as_bytes()),
                    };
                    crate::zoom_pty::row(
                        &mut z.truth,
                        &z.cam,
                        z.img,
                        "reply",
                        z.replies,
                        o.sample_ns,
                        tail,
                    )?;
                    z.replies += 1;
                }
                z.next_poll_ns += z.poll_ns;
            }
            // Every program step up to here is on the motor: its position at any earlier
            // instant is exact.
            z.cam.advance(until);
        }
        for e in &w.exposures {
            sum.exposures += 1;
            let lens = match &zoom {
                Some(z) => lens_camera(
                    z.cam.lens_at_time(e.mid_gps_ns),
                    &rig.world.camera,
                    cam_spec.pixel_pitch_um,
                    z.img.principal_base_px,
                ),
                None => rig.world.camera,
            };
            sum.observations += truth.exposure_with_lens(&rig.world, e, &lens)? as u64;
            if let Some(f) =
                ships_w.exposure(&rig.world, e, &lens, &rig.faults, &|g| host.host_ns(g))?
            {
                sum.detections += f.detections.len() as u64;
            }
        }
        for m in &w.pos {
            match &m.value {
                PosMessage::Solution(s) => {
                    sum.pos_solutions += 1;
                    writeln!(
                        pos_err,
                        "{},{},{},{:.11},{:.11},{:.6},{:.6},{:.6},{:.6},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
                        s.epoch_gps_ns,
                        s.reported_gps_ns,
                        m.ready_gps_ns,
                        s.geodetic.lat_rad.to_degrees(),
                        s.geodetic.lon_rad.to_degrees(),
                        s.geodetic.h_m,
                        s.vel_neu_mps[0],
                        s.vel_neu_mps[1],
                        s.vel_neu_mps[2],
                        s.angles.roll_deg,
                        s.angles.pitch_deg,
                        s.angles.azimuth_deg,
                        s.errors[0],
                        s.errors[1],
                        s.errors[2],
                        s.errors[3],
                        s.errors[4],
                        s.errors[5]
                    )?;
                }
                PosMessage::Mark { exposure, mark_gps_ns, .. } => {
                    sum.pos_marks += 1;
                    writeln!(marks, "{exposure},{mark_gps_ns},{}", m.ready_gps_ns)?;
                }
                PosMessage::Stdev(_) | PosMessage::MarkTime { .. } | PosMessage::Time { .. } => {}
            }
        }
        for f in &w.gnss {
            sum.gnss_fixes += 1;
            let v = &f.value;
            writeln!(
                fixes,
                "{},{},{},{:.11},{:.11},{:.4},{},{}",
                v.epoch_gps_ns,
                f.ready_gps_ns,
                v.valid as u8,
                v.geodetic.lat_rad.to_degrees(),
                v.geodetic.lon_rad.to_degrees(),
                v.geodetic.h_m,
                v.quality,
                v.satellites
            )?;
        }
        for p in &w.pps {
            sum.pps_edges += 1;
            writeln!(
                pps_w,
                "{},{},{}",
                p.second_gps_ns,
                p.edge_gps_ns,
                host.host_ns(p.edge_gps_ns)
            )?;
        }
        for f in pipe.frames(&w, &mut enc, &rig.faults)? {
            let (bin, times, n, off) = &mut streams_out[f.link as usize];
            bin.write_all(&f.bytes)?;
            let jitter: f64 = if rx_jitter_ns > 0.0 {
                rand::Rng::sample(
                    &mut rx_rng,
                    rand_distr::Exp::new(1.0 / rx_jitter_ns).expect("rate > 0"),
                )
            } else {
                0.0
            };
            let last = host.host_ns(f.end_gps_ns);
            writeln!(
                times,
                "{},{},{},{},{},{},{},{},{},{}",
                n,
                off,
                f.bytes.len(),
                f.message,
                f.gps_time_ns,
                f.ready_gps_ns,
                host.host_ns(f.start_gps_ns),
                last,
                last + rx_latency_ns + jitter.round() as i64,
                f.fault
            )?;
            *n += 1;
            *off += f.bytes.len() as u64;
        }
        for f in &w.can {
            sum.can_frames += 1;
            let frame = enc.can(&f.msg)?;
            writeln!(can_log, "{}", can_log_line(host.host_ns(f.delivered_gps_ns), &frame)?)?;
            write_encoder_row(&mut enc_w, f)?;
            writeln!(
                canv,
                "{},{},{:#05x},{:?}",
                f.delivered_gps_ns,
                host.host_ns(f.delivered_gps_ns),
                f.msg.cob_id(),
                f.msg
            )?;
        }
        t = until;
        progress(t - start, duration_ns.max(0));
    }
    truth.flush()?;
    ships_w.flush()?;
    if let Some(z) = &mut zoom {
        z.visca.flush()?;
        z.truth.flush()?;
        crate::zoom_pty::write_exposure_rows(&truth_dir, &z.cam, z.img)?;
    }
    for w in [&mut pos_err, &mut marks, &mut enc_w, &mut pps_w, &mut fixes, &mut canv, &mut can_log]
    {
        w.flush()?;
    }
    for (bin, times, _, _) in &mut streams_out {
        bin.flush()?;
        times.flush()?;
    }
    let (p, g) = pipe.fault_counts();
    sum.pos_link_faults = p;
    sum.gnss_link_faults = g;
    Ok(sum)
}

#[cfg(test)]
mod progress_tests {
    use crate::scenario::Scenario;
    use crate::world::World;

    #[test]
    fn progress_rises_each_simulated_second_up_to_the_duration() {
        let dir = tempfile::tempdir().unwrap();
        let world = World::new(Scenario::load("tower-crane").unwrap());
        let mut calls = Vec::new();
        super::emit_with_progress(world, 2_500_000_000, dir.path(), &mut |done, total| {
            calls.push((done, total))
        })
        .unwrap();
        assert_eq!(
            calls,
            [
                (1_000_000_000, 2_500_000_000),
                (2_000_000_000, 2_500_000_000),
                (2_500_000_000, 2_500_000_000)
            ]
        );
    }
}
