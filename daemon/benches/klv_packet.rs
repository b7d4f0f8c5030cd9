//! What one exposure's MISB ST 0601 packet costs the daemon: building it from a fused EO
//! (`klv::packet::uas_datalink`: five ray–surface intersections for the frame centre and the
//! corners, the frame centre's covariance and its CE90) and encoding it, against a baseline of
//! encoding the same, already built packet, in the same run. Issue 14 asks that the daemon at
//! 60 fps add < 0.2 % of a core: 0.2 % of a second over 60 packets is 33 µs per packet.
//!
//! EOs from podd's offline fusion of a podsim emit (tower-crane: nadir over flat ground;
//! helicopter-orbit: oblique over the sea, where the corners reach far), cycled.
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

criterion_group!(benches, bench);
criterion_main!(benches);
