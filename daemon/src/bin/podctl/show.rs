//! One readable line per daemon message (what `watch` prints without `--json`), and small
//! number formatting helpers shared by `status` and `locate`.

use podd::service::gpsd_json::{
    Att, Clock, ClockSource, Eo, Health, Message, Target, Tpv, TrackReport,
};
use podd_core::clock::SyncState;
use podd_core::track::TrackState;

use crate::client::Incoming;

/// `x` with `prec` decimals, or `-` when absent.
pub(crate) fn opt(x: Option<f64>, prec: usize) -> String {
    x.map_or_else(|| "-".to_string(), |v| format!("{v:.prec$}"))
}

/// The state's name as on the wire (`locked`, `holdover`…).
pub(crate) fn state(s: SyncState) -> &'static str {
    match s {
        SyncState::Unsynced => "unsynced",
        SyncState::Coarse => "coarse",
        SyncState::Holdover => "holdover",
        SyncState::Locked => "locked",
    }
}

/// A clock source's offset for people, ns: `-` when unknown — none sent, the source
/// unsynced, or the `host` source, whose offset is CLOCK_MONOTONIC − GPS time (the boot
/// instant on the GPS scale, a conversion constant rather than a sync error).
pub(crate) fn offset(s: &ClockSource) -> String {
    match s.offset_ns {
        Some(o) if s.state != SyncState::Unsynced && s.name != "host" => format!("{o:+}"),
        _ => "-".into(),
    }
}

fn eo(e: &Eo) -> String {
    let t = e.time.clone().unwrap_or_else(|| format!("gps_ns {}", e.gps_ns));
    let [r, p, h] = e.pos_rph_deg;
    let [az, el] = e.gimbal_deg;
    let [sn, se, sd] = e.sigma_ned_m;
    let [sr, sp, sy] = e.sigma_att_deg;
    format!(
        "EO     frame {} {t} lat {:.7} lon {:.7} h {:.2} m  rph {r:.3} {p:.3} {h:.3}°  \
         gimbal {az:.3} {el:.3}°  σ {sn:.3} {se:.3} {sd:.3} m {sr:.4} {sp:.4} {sy:.4}°  \
         time {} ±{:.0} ns{}",
        e.frame,
        e.lat,
        e.lon,
        e.alt_hae,
        state(e.time_state),
        e.time_sigma_ns,
        if e.degraded { "  DEGRADED" } else { "" }
    )
}

/// TARGET as one line.
pub(crate) fn target(t: &Target) -> String {
    let [n, e, u] = t.sigma_neu_m;
    format!(
        "TARGET frame {} px {:.1},{:.1} lat {:.7} lon {:.7} h {:.2} m  σ N {n:.3} E {e:.3} U {u:.3} m  \
         range {:.1} m  on {} σ {:.3} m{}",
        t.frame,
        t.u,
        t.v,
        t.lat,
        t.lon,
        t.alt_hae,
        t.range_m,
        t.surface.name(),
        t.surface_sigma_m,
        if t.degraded { "  DEGRADED" } else { "" }
    )
}

/// TRACK as one line: position with its 1σ ellipse axes' RMS, course and speed with their σ.
pub(crate) fn track(t: &TrackReport) -> String {
    let [nn, _, ee] = t.cov_pos_ne_m2;
    format!(
        "TRACK  {} {} lat {:.7} lon {:.7}  σ N {:.1} E {:.1} m  cog {:.1}° ±{:.1}  sog {:.2} m/s \
         ({:.1} kn) ±{:.2}  age {:.1} s  {} det  frame {}{}{}",
        t.id,
        match t.state {
            TrackState::Tentative => "tentative",
            TrackState::Confirmed => "confirmed",
            TrackState::Coasting => "coasting ",
        },
        t.lat,
        t.lon,
        nn.max(0.0).sqrt(),
        ee.max(0.0).sqrt(),
        t.course_deg,
        t.course_sigma_deg,
        t.speed_mps,
        t.speed_mps * 3600.0 / 1852.0,
        t.speed_sigma_mps,
        t.age_s,
        t.detections,
        t.frame,
        t.det_id.map(|i| format!("  det id {i}")).unwrap_or_default(),
        if t.degraded { "  DEGRADED" } else { "" }
    )
}

fn tpv(t: &Tpv) -> String {
    format!(
        "TPV    {} mode {} {} lat {} lon {} h {} m  speed {} m/s track {}°  eph {} m",
        t.device,
        t.mode,
        t.time.as_deref().unwrap_or("-"),
        opt(t.lat, 7),
        opt(t.lon, 7),
        opt(t.alt_hae, 2),
        opt(t.speed, 2),
        opt(t.track, 1),
        opt(t.eph, 3)
    )
}

fn att(a: &Att) -> String {
    format!(
        "ATT    {} {} heading {}° pitch {}° roll {}°",
        a.device,
        a.time.as_deref().unwrap_or("-"),
        opt(a.heading, 3),
        opt(a.pitch, 3),
        opt(a.roll, 3)
    )
}

fn clock(c: &Clock) -> String {
    let sources: Vec<String> = c
        .sources
        .iter()
        .map(|s| {
            format!(
                "{} {} offset {} ns σ {} ns",
                s.name,
                state(s.state),
                offset(s),
                opt(s.sigma_ns, 0)
            )
        })
        .collect();
    format!("CLOCK  {}; {}", c.time.as_deref().unwrap_or("-"), sources.join("; "))
}

fn health(h: &Health) -> String {
    let devs: Vec<String> = h
        .devices
        .iter()
        .map(|d| {
            let state = match (&d.reason, d.ok) {
                (_, true) => "ok".to_string(),
                (Some(r), false) => format!("DOWN ({r})"),
                (None, false) => "DOWN".to_string(),
            };
            format!("{} {state} {:.1} Hz {} err", d.name, d.rate_hz, d.errors)
        })
        .collect();
    format!(
        "HEALTH {}; {}; EOs {} ({} degraded), clients {}, dropped {}",
        h.status,
        devs.join(", "),
        h.eos,
        h.degraded,
        h.clients,
        h.dropped
    )
}

/// One readable line for a message (the raw JSON for classes without a layout).
pub(crate) fn line(m: &Incoming) -> String {
    match &m.msg {
        Some(Message::Eo(e)) => eo(e),
        Some(Message::Target(t)) => target(t),
        Some(Message::Track(t)) => track(t),
        Some(Message::Tpv(t)) => tpv(t),
        Some(Message::Att(a)) => att(a),
        Some(Message::Clock(c)) => clock(c),
        Some(Message::Health(h)) => health(h),
        Some(Message::Error(e)) => format!("ERROR  {}", e.message),
        _ => m.raw.clone(),
    }
}
