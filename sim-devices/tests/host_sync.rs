//! `run` with `can.sync_from_host`: this test is the host. It joins the datagram CAN bus,
//! stays silent for 0.5 s, sends SYNC at 100 Hz for 1.5 s, then stops; the encoders must answer
//! every SYNC once per node with the true gimbal angle at the SYNC's last bit, after the
//! configured reply delay, and stay silent without SYNC (CiA 301 synchronous PDOs).
//!
//! The host's SYNC stamp (the datagram's send time) stands for the SYNC's last bit on a free
//! bus, as a SocketCAN loopback stamp does. podsim confirms each SYNC to the host with its last
//! bit on the model bus (the datagram bus's transmit confirmation): that is the encoders' true
//! sample instant, also for a SYNC a frame held back. Expected values are computed here from the scenario
//! and CiA 301/406 by hand: the SYNC frame time at 1 Mbit/s (0 data bytes: 47 + ⌊33/4⌋ = 55
//! bits = 55 µs), the TPDO frame time (4 bytes:
//! 47 + 32 + ⌊65/4⌋ = 95 bits = 95 µs), the CiA 406 count → angle (`count / 2^bits · 360° −
//! zero`, times the direction), and the truth gimbal angles from `World::truth`.
#![allow(clippy::unwrap_used)]

mod common;

use std::time::Duration;

use drivers::can::datagram::DatagramEndpoint;
use drivers::can::driver::{SyncCounter, sync_frame};
use drivers::clock::monotonic_ns;
use podsim::host_sync_bus::MODEL_LAG_NS;
use podsim::protocol_encoders::ProtocolEncoders;
use podsim::scenario::{EncoderSpec, Scenario};
use podsim::world::World;
use protocols::canopen::encoder::EncoderAxisConfig;

const SYNC_FRAME_NS: i64 = 55_000;
const TPDO_FRAME_NS: i64 = 95_000;
/// The longest frame on this bus (8 data bytes: 47 + 64 + ⌊97/4⌋ = 135 bits), which a SYNC may
/// have to wait for.
const MAX_FRAME_NS: i64 = 135_000;
/// A SYNC podsim takes within this of its stamp is "prompt": the bus time it exposes to frames
/// started after the SYNC was ready is ≤ 0.25 ms, ~2 % occupied, so few such SYNCs are held.
const PROMPT_NS: i64 = 200_000;

/// CiA 406 position value → axis angle, rad in (−π, π] (hand-written from the scenario's
/// encoder description, not podsim's encoder model).
fn angle_of(spec: &EncoderSpec, count: i64) -> f64 {
    let turns = count as f64 / f64::from(1u32 << spec.resolution_bits);
    let a = (turns * 360.0 - spec.zero_offset_deg) * f64::from(spec.direction);
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    w.to_radians()
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[test]
fn encoders_answer_the_hosts_sync_and_only_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Scenario::load("helicopter-orbit").unwrap();
    s.can.sync_from_host = true;
    s.transports.pos_link = dir.path().join("pos").to_str().unwrap().into();
    s.transports.gnss_link = dir.path().join("gnss").to_str().unwrap().into();
    let (reply_min_ns, reply_max_ns) =
        ((s.can.reply_delay_min_us * 1e3) as i64, (s.can.reply_delay_max_us * 1e3) as i64);
    assert_eq!(s.can.bitrate, 1_000_000, "frame times above are for 1 Mbit/s");
    let specs = [s.mounting.azimuth_encoder.clone(), s.mounting.elevation_encoder.clone()];
    let world = World::new(s.clone());
    let start_gps = world.start_gps_ns;
    let rig_file = dir.path().join("rig.json");
    let truth_dir = dir.path().join("truth");
    let opts = podsim::run::RunOptions {
        duration_ns: Some(3_000_000_000),
        rig_file: rig_file.clone(),
        truth_dir: truth_dir.clone(),
    };
    let bus = dir.path().join("canbus");
    let sink = podsim::can_sink::DatagramSink::join(&bus, "podsim").unwrap();
    let runner = std::thread::spawn({
        let world = world.clone();
        move || {
            let mut enc = ProtocolEncoders::new(&world.scenario);
            podsim::run::run(world, &mut enc, Some(Box::new(sink)), &opts).unwrap()
        }
    });

    // The host: wait for rig.json, then silence, SYNC at 100 Hz, silence.
    podd_testkit::wait_for("rig.json", Duration::from_secs(5), || rig_file.exists());
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig_file).unwrap()).unwrap();
    assert_eq!(rig["sync_from_host"], true);
    let mono0 = rig["start_host_ns"].as_i64().unwrap();
    assert_eq!(rig["start_gps_ns"].as_i64().unwrap(), start_gps);
    let gps = |mono: i64| start_gps + (mono - mono0);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (sent, received, confirmed, ep_line) = rt.block_on(async {
        let ep = DatagramEndpoint::join(&bus, "host").await.unwrap();
        let mut sent: Vec<(i64, u8)> = Vec::new();
        let mut received = Vec::new();
        let mut confirmed = Vec::new();
        let mut ep_line = String::new();
        let sync_from = mono0 + 500_000_000;
        let sync_until = mono0 + 2_000_000_000;
        let listen_until = mono0 + 2_900_000_000;
        let mut counter = SyncCounter::new(Some(240));
        let mut next_sync = sync_from;
        loop {
            let now = monotonic_ns();
            if now >= listen_until {
                break;
            }
            let wake =
                if next_sync < sync_until { next_sync.min(listen_until) } else { listen_until };
            let wait = Duration::from_nanos((wake - now).max(0) as u64);
            tokio::select! {
                r = ep.recv() => {
                    let r = r.unwrap();
                    if r.wire.confirm {
                        confirmed.push((r.wire.frame, r.wire.sender_mono_ns));
                    } else {
                        received.push((r.wire.frame, r.rx_mono_ns));
                    }
                }
                () = tokio::time::sleep(wait) => {
                    if next_sync < sync_until && monotonic_ns() >= next_sync {
                        if ep_line.is_empty() {
                            ep_line = std::fs::read_to_string(bus.join("podsim.ep")).unwrap();
                        }
                        let c = counter.advance().unwrap();
                        let t = ep.send(&sync_frame(Some(c))).await.unwrap();
                        sent.push((t, c));
                        next_sync += 10_000_000;
                    }
                }
            }
        }
        (sent, received, confirmed, ep_line)
    });
    let sum = runner.join().unwrap();
    assert!((140..=151).contains(&sent.len()), "{} SYNCs sent", sent.len());
    assert_eq!(sum.host_sync.host_syncs, sent.len() as u64, "{:?}", sum.host_sync);
    assert_eq!(sum.host_sync.host_frames_ignored, 0);

    // podsim sent no SYNC of its own; heartbeats went on throughout.
    assert!(received.iter().all(|(f, _)| f.id() != 0x080), "podsim produced a SYNC");
    assert!(received.iter().filter(|(f, _)| f.id() == 0x700 + 17).count() >= 2, "heartbeats");

    // The endpoint announced that it confirms SYNCs, and confirmed each one, in order.
    assert!(ep_line.trim_end().ends_with(" confirm-sync"), "{ep_line:?}");
    assert_eq!(confirmed.len(), sent.len(), "one confirmation per SYNC");
    for ((f, _), (_, c)) in confirmed.iter().zip(&sent) {
        assert_eq!(f.data(), [*c], "confirmations in SYNC order");
    }

    // One TPDO per encoder per SYNC, none without a SYNC. A node answers the SYNCs in order
    // (one sender, one queue), so its n-th TPDO answers the n-th SYNC; the angle and truth
    // checks below would fail if that pairing were wrong.
    let first_sync = sent[0].0;
    let last_sync = sent.last().unwrap().0;
    let mut answers: [Vec<(i64, i64)>; 2] = [Vec::new(), Vec::new()];
    for (f, rx) in &received {
        let k = match f.id() {
            0x191 => 0,
            0x192 => 1,
            _ => continue,
        };
        assert!(*rx > first_sync, "a TPDO before any SYNC");
        assert!(
            *rx < last_sync + 20_000_000,
            "a TPDO {} ms after the last SYNC",
            (rx - last_sync) / 1_000_000
        );
        let count = EncoderAxisConfig::for_node(17 + k as u8).position_counts(f.data()).unwrap();
        answers[k].push((*rx, count));
    }
    assert_eq!(answers[0].len(), sent.len(), "azimuth answers");
    assert_eq!(answers[1].len(), sent.len(), "elevation answers");

    // Truth: encoders.csv carries the sample instants of the host's SYNCs; per node its rows
    // are in SYNC order too.
    let enc = common::Csv::read(&truth_dir.join("encoders.csv"));
    assert_eq!(enc.rows.len(), 2 * sent.len());
    let mut samples: [Vec<i64>; 2] = [Vec::new(), Vec::new()];
    let mut model_delays = Vec::new();
    for row in &enc.rows {
        let sample = enc.i64(row, "sample_gps_ns");
        let node = enc.i64(row, "node");
        let tr = world.truth(sample);
        let truth_deg = if node == 17 { tr.gimbal_az_rad } else { tr.gimbal_el_rad }.to_degrees();
        assert!((enc.f64(row, "true_angle_deg") - truth_deg).abs() < 1e-6);
        model_delays.push(enc.i64(row, "delivered_gps_ns") - sample);
        samples[(node - 17) as usize].push(sample);
    }

    // podsim's bus model is stepped by a thread of a shared machine: when it takes a SYNC late,
    // frames it has already put on the wire since the stamp hold the SYNC back. `handled_host_ns`
    // says when it took each one.
    let host_syncs = common::Csv::read(&truth_dir.join("host_sync.csv"));
    assert_eq!(host_syncs.rows.len(), sent.len());
    let handled_late: Vec<i64> = host_syncs
        .rows
        .iter()
        .zip(&sent)
        .map(|(row, (t, _))| host_syncs.i64(row, "handled_host_ns") - t)
        .collect();
    assert!(handled_late.iter().all(|&l| l >= 0), "a SYNC handled before it was sent");

    // Each answer: sampled at the SYNC's last bit on the bus — the host's stamp on a free bus
    // (its last bit, as on SocketCAN), later when frames were on it — with the true angle
    // there within half a count. The bound is the bus's: a frame in progress when the SYNC
    // is ready delays its last bit by at most one longest frame. The model bus runs
    // MODEL_LAG_NS behind real time, so a SYNC taken less than that after its stamp finds the
    // model before its stamp and has that bound; one taken `late` ns after its stamp may queue
    // behind frames started up to then (≤ late + one frame, then the SYNC's own 55 µs).
    let step = std::f64::consts::TAU / f64::from(1u32 << 20);
    let mut max_err_steps: f64 = 0.0;
    let mut delays = Vec::new();
    let (mut prompt, mut on_time, mut within_frame) = (0, 0, 0);
    for (i, (t, _)) in sent.iter().enumerate() {
        let is_prompt = handled_late[i] <= PROMPT_NS;
        for k in 0..2 {
            let (rx, count) = answers[k][i];
            assert!(rx > *t, "answer {i} of node {} before its SYNC", 17 + k);
            delays.push(rx - t);
            let sample = samples[k][i];
            // The confirmation carries the sample instant exactly (the SYNC's last bit).
            assert_eq!(gps(confirmed[i].1), sample, "confirmation {i} against encoders.csv");
            let lag = sample - gps(*t);
            let bound = if handled_late[i] < MODEL_LAG_NS {
                MAX_FRAME_NS
            } else {
                handled_late[i] + MAX_FRAME_NS + SYNC_FRAME_NS
            };
            assert!(
                (0..=bound).contains(&lag),
                "sample {lag} ns after the host's SYNC stamp (taken {} ns late; bound {bound} ns)",
                handled_late[i]
            );
            if is_prompt {
                prompt += 1;
                on_time += usize::from(lag == 0);
                within_frame += usize::from(lag <= MAX_FRAME_NS);
            }
            let tr = world.truth(sample);
            let truth = if k == 0 { tr.gimbal_az_rad } else { tr.gimbal_el_rad };
            let err = wrap(angle_of(&specs[k], count) - truth).abs();
            max_err_steps = max_err_steps.max(err / step);
        }
    }
    // The gimbal sweeps, so the test can tell: a SYNC frame time (55 µs) off is many counts.
    let rate = (world.truth(gps(first_sync) + 1_000_000).gimbal_az_rad
        - world.truth(gps(first_sync)).gimbal_az_rad)
        .abs()
        / 1e-3;
    assert!(
        rate * SYNC_FRAME_NS as f64 * 1e-9 / step > 1.0,
        "gimbal too slow to check timing ({rate} rad/s)"
    );
    assert!(max_err_steps <= 0.5 + 1e-6, "angle error {max_err_steps:.3} counts");
    let n = 2 * sent.len();
    eprintln!(
        "SYNCs taken within {} µs: {prompt} of {n} samples; of those at the host's stamp: \
         {on_time}; within one frame: {within_frame}",
        PROMPT_NS / 1000
    );
    // On a busy machine podsim may take few SYNCs promptly; the bound above still holds for
    // every one. The shares are only meaningful over enough prompt ones.
    if prompt >= 40 {
        // Taken promptly, a SYNC is rarely held by more than a frame already in progress: only
        // when a frame also started on the wire in the ≤ 200 µs it waited to be taken. With the
        // bus ~2 % busy that is a few per cent of prompt SYNCs (measured 96.4–97.2 % within a
        // frame on an idle machine, 2026-12-23): the share is bounded at 94 %; the bound above
        // holds for every one.
        assert!(
            within_frame * 50 >= prompt * 47,
            "{within_frame} of {prompt} prompt samples within a frame of the stamp"
        );
        // Mostly the bus is free and the sample is at the stamp exactly (heartbeats, trigger
        // reports and the TPDOs themselves occupy it ~2 % of the time).
        assert!(on_time * 10 >= prompt * 9, "{on_time} of {prompt} prompt samples at the stamp");
    } else {
        eprintln!("too few prompt SYNCs ({prompt}) for the on-time share: machine too busy");
    }
    // Model reply: U(min, max) after the sample, plus the TPDO's own bit time, plus at most the
    // other encoder's TPDO ahead of it.
    let lo = reply_min_ns + TPDO_FRAME_NS;
    // (the trigger board's TPDO1 0x190 outranks the encoders' 0x191/0x192)
    let hi = reply_max_ns + 2 * TPDO_FRAME_NS + 2 * MAX_FRAME_NS;
    assert!(model_delays.iter().all(|d| (lo..=hi).contains(d)), "model reply delays");
    for (row, (t, c)) in host_syncs.rows.iter().zip(&sent) {
        assert_eq!(host_syncs.i64(row, "sent_host_ns"), *t);
        assert_eq!(host_syncs.i64(row, "stamp_gps_ns"), gps(*t));
        assert_eq!(host_syncs.i64(row, "counter"), i64::from(*c));
    }

    // On the wire: never before the model allows (SYNC + reply + TPDO bit time); podsim
    // delivers MODEL_LAG_NS behind real time and the OS adds latency on a shared machine, so
    // bound the median and the 95th percentile beyond that lag.
    delays.sort_unstable();
    let (med, p95) = (delays[delays.len() / 2], delays[delays.len() * 95 / 100]);
    eprintln!(
        "SYNC → TPDO on the wire: min {} µs, median {} µs, p95 {} µs, max {} µs",
        delays[0] / 1000,
        med / 1000,
        p95 / 1000,
        delays[delays.len() - 1] / 1000
    );
    assert!(delays[0] >= lo, "a TPDO faster than the bus allows");
    assert!(
        med < MODEL_LAG_NS + 2_000_000 && p95 < MODEL_LAG_NS + 20_000_000,
        "median {med} ns, p95 {p95} ns"
    );
}
