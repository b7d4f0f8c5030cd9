//! What one exposure's MISB ST 0601 packet costs the daemon: building it from a fused EO
//! (`klv::packet::uas_datalink`: five ray–surface intersections for the frame centre and the
//! corners, the frame centre's covariance and its CE90) and encoding it, against a baseline of
//! encoding the same, already built packet, in the same run. Issue 14 asks that the daemon at
//! 60 fps add < 0.2 % of a core: 0.2 % of a second over 60 packets is 33 µs per packet.
//!
//! EOs from podd's offline fusion of a podsim emit (tower-crane: nadir over flat ground;
//! helicopter-orbit: oblique over the sea, where the corners reach far), cycled.
//!
//! Group `klv_daemon_path`: what the daemon runs per EO with the example configuration's
//! output on — `KlvStream::on_output` (ST 0601 + ST 1107 built and encoded) and
//! `KlvSender::send` (one non-blocking `send_to` on loopback UDP, or the TS writer and its
//! datagrams), against the same `encode_only` baseline; a thread drains the receiving socket so
//! the sends are not dropped.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use podd::klv::packet::{PacketContext, uas_datalink};
use podd::service::config::KlvOutput;
use podd_core::fusion::engine::ExposureEo;
use podd_core::locate::TargetConfig;
use podsim::scenario::Scenario;

/// Two seconds of a scenario's non-degraded EOs, the rig configuration and the surface height.
fn eos(name: &str) -> (Vec<ExposureEo>, podd_core::pipeline::PipelineConfig, f64) {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(name).unwrap();
    podsim::emit::emit(podsim::world::World::new(s.clone()), 2_000_000_000, dir.path()).unwrap();
    let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
    let eos: Vec<ExposureEo> = podd_rig::replay::replay(dir.path(), &cfg)
        .unwrap()
        .eos
        .into_iter()
        .filter(|e| !e.flags.degraded)
        .collect();
    assert!(eos.len() > 20, "{name}: {} EOs", eos.len());
    (eos, cfg, s.site.h_m)
}

fn bench(c: &mut Criterion) {
    let names = KlvOutput::default();
    let mut g = c.benchmark_group("klv_packet");
    for name in ["tower-crane", "helicopter-orbit"] {
        let (eos, cfg, h_m) = eos(name);
        let target = TargetConfig { height_m: h_m, ..TargetConfig::default() };
        let surface = target.ellipsoid();
        let ctx = PacketContext {
            camera: &cfg.camera,
            target: &target,
            surface: &surface,
            names: &names,
            geoid_undulation_m: None,
            geoid: None,
            pixel_pitch_mm: None,
        };
        let built: Vec<_> = eos.iter().map(|e| uas_datalink(e, &ctx)).collect();
        let mut out = Vec::with_capacity(512);
        let mut k = 0;
        // Baseline: encoding a packet already built.
        g.bench_function(format!("{name}/encode_only"), |b| {
            b.iter(|| {
                k = (k + 1) % built.len();
                out.clear();
                black_box(&built[k]).encode(&mut out);
                black_box(out.len())
            })
        });
        // What the daemon does per EO: build (intersections, covariance, CE90) and encode.
        g.bench_function(format!("{name}/build_and_encode"), |b| {
            b.iter(|| {
                k = (k + 1) % eos.len();
                out.clear();
                uas_datalink(black_box(&eos[k]), &ctx).encode(&mut out);
                black_box(out.len())
            })
        });
    }
    g.finish();
}

/// The daemon's per-EO KLV work with the output on, ST 1107 included, through the real sender.
fn daemon_path(c: &mut Criterion) {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    use podd::klv::live::KlvStream;
    use podd::runtime::klv_out::KlvSender;
    use podd::service::config::KlvTransport;
    use podd_core::pipeline::Output;

    let rx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    rx.set_read_timeout(Some(std::time::Duration::from_millis(50))).unwrap();
    let port = rx.local_addr().unwrap().port();
    let stop = Arc::new(AtomicBool::new(false));
    let drain = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !stop.load(Ordering::Relaxed) {
                let _ = rx.recv(&mut buf);
            }
        })
    };
    let mut g = c.benchmark_group("klv_daemon_path");
    for name in ["tower-crane", "helicopter-orbit"] {
        let (eos, cfg, h_m) = eos(name);
        let target = TargetConfig { height_m: h_m, ..TargetConfig::default() };
        let surface: Arc<dyn georef::surface::TargetSurface> = Arc::new(target.ellipsoid());
        let outputs: Vec<Output> = eos.iter().cloned().map(|e| Output::Eo(Box::new(e))).collect();
        for transport in [KlvTransport::Klv, KlvTransport::Ts] {
            let names = KlvOutput {
                st1107: true,
                transport,
                udp: Some(format!("127.0.0.1:{port}")),
                ..KlvOutput::default()
            };
            let mut stream =
                KlvStream::new(cfg.camera, target.clone(), surface.clone(), None, names.clone())
                    .with_pixel_pitch_um(Some(5.5));
            let mut sender = KlvSender::open(&names).unwrap();
            let mut k = 0;
            if transport == KlvTransport::Klv {
                // The same packets, not sent: what the send costs is the difference.
                g.bench_function(format!("{name}/build_0601_1107"), |b| {
                    b.iter(|| {
                        k = (k + 1) % outputs.len();
                        black_box(stream.on_output(black_box(&outputs[k])))
                    })
                });
            }
            g.bench_function(format!("{name}/{transport:?}/build_0601_1107_and_send"), |b| {
                b.iter(|| {
                    k = (k + 1) % outputs.len();
                    if let Some(p) = stream.on_output(black_box(&outputs[k])) {
                        sender.send(&p);
                    }
                })
            });
            let h = sender.health().unwrap();
            eprintln!(
                "{name} {transport:?}: {} packets, {} datagrams sent, {} dropped",
                h.packets, h.sent, h.dropped
            );
        }
    }
    g.finish();
    stop.store(true, Ordering::Relaxed);
    drain.join().unwrap();
}

criterion_group!(benches, bench, daemon_path);
criterion_main!(benches);
