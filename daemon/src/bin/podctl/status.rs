//! `podctl status`: what the daemon is doing — its version, devices with their rates and error
//! counters, the clock sources' sync state and offsets, the latest fix.
//!
//! Reads `VERSION` (sent on connect), asks `?DEVICES;` and `?POLL;`, then watches until the next
//! `HEALTH` and `CLOCK` arrive (the daemon publishes them periodically) or the timeout passes.
//! With `--json` it prints one object holding the daemon's own objects:
//! `{"class":"STATUS","address":…,"version":{…},"devices":{…},"poll":{…},"health":{…},"clock":{…}}`.
//!
//! Exit status (after printing the report): 0 when every device in HEALTH is up and the host
//! clock is synchronised; [`EXIT_DEGRADED`] (3) when some device is DOWN or the host clock is
//! unsynced; [`EXIT_NO_DEVICE`] (4) when no device is up (or none is reported); 1 when the
//! daemon cannot be reached or sends no HEALTH/CLOCK.
//!
//! `OFFSET_NS` is `-` when unknown: none sent, or the source unsynced (an offset then means
//! nothing), and for `host`, whose offset is CLOCK_MONOTONIC − GPS time — the boot instant
//! on the GPS time scale, a conversion constant rather than a sync error (`--json` has it).

use std::fmt::Write as _;
use std::time::Duration;

use podd::service::gpsd_json::{Clock, Devices, Health, Message, Poll, Version};
use podd_core::clock::SyncState;
use serde_json::Value;

use crate::client::{Address, Client, runtime};
use crate::show::{offset, opt, state};

/// Exit status: the daemon runs degraded (a device DOWN, or the host clock unsynced).
pub(crate) const EXIT_DEGRADED: u8 = 3;
/// Exit status: no device is up.
pub(crate) const EXIT_NO_DEVICE: u8 = 4;

/// The daemon answered but is not healthy; `main` exits with `code`.
#[derive(Debug)]
pub(crate) struct Unhealthy {
    /// [`EXIT_DEGRADED`] or [`EXIT_NO_DEVICE`].
    pub code: u8,
    /// What is wrong.
    pub why: String,
}

impl std::fmt::Display for Unhealthy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.why)
    }
}

impl std::error::Error for Unhealthy {}

/// Judges HEALTH and CLOCK (see the module doc for the codes).
fn judge(addr: &Address, health: &Health, clock: &Clock) -> Option<Unhealthy> {
    let down: Vec<&str> =
        health.devices.iter().filter(|d| !d.ok).map(|d| d.name.as_str()).collect();
    if health.devices.is_empty() || down.len() == health.devices.len() {
        return Some(Unhealthy {
            code: EXIT_NO_DEVICE,
            why: if health.devices.is_empty() {
                format!("podd at {addr} reports no device")
            } else {
                format!("podd at {addr}: no device is up ({} DOWN)", down.join(", "))
            },
        });
    }
    let host_unsynced =
        clock.sources.iter().any(|s| s.name == "host" && s.state == SyncState::Unsynced);
    if !down.is_empty() || host_unsynced {
        let mut why = Vec::new();
        if !down.is_empty() {
            why.push(format!("{} DOWN", down.join(", ")));
        }
        if host_unsynced {
            why.push("host clock unsynced".to_string());
        }
        return Some(Unhealthy {
            code: EXIT_DEGRADED,
            why: format!("podd at {addr} is degraded: {}", why.join("; ")),
        });
    }
    None
}

/// What was gathered.
#[derive(Default)]
struct Gathered {
    version: Option<(Version, Value)>,
    devices: Option<(Devices, Value)>,
    poll: Option<(Poll, Value)>,
    health: Option<(Health, Value)>,
    clock: Option<(Clock, Value)>,
}

/// Runs `status`, waiting at most `timeout` for HEALTH and CLOCK.
pub(crate) fn run(addr: &Address, timeout: Duration, json: bool) -> anyhow::Result<()> {
    let g = runtime()?.block_on(gather(addr, timeout))?;
    if json {
        let obj = serde_json::json!({
            "class": "STATUS",
            "address": addr.to_string(),
            "version": raw(&g.version),
            "devices": raw(&g.devices),
            "poll": raw(&g.poll),
            "health": raw(&g.health),
            "clock": raw(&g.clock),
        });
        podd::outln!("{obj}")?;
    } else {
        podd::out!("{}", table(addr, &g))?;
    }
    let missing: Vec<&str> = [("HEALTH", g.health.is_none()), ("CLOCK", g.clock.is_none())]
        .iter()
        .filter(|(_, m)| *m)
        .map(|(n, _)| *n)
        .collect();
    if !missing.is_empty() {
        anyhow::bail!(
            "podd at {addr} sent no {} within {:.1} s",
            missing.join(" or "),
            timeout.as_secs_f64()
        );
    }
    if let (Some((h, _)), Some((c, _))) = (&g.health, &g.clock)
        && let Some(u) = judge(addr, h, c)
    {
        return Err(u.into());
    }
    Ok(())
}

async fn gather(addr: &Address, timeout: Duration) -> anyhow::Result<Gathered> {
    let mut client = Client::connect(addr).await?;
    client.send("?DEVICES;?POLL;").await?;
    client.send(r#"?WATCH={"enable":true,"json":true};"#).await?;
    let deadline = tokio::time::Instant::now() + timeout;
    let mut g = Gathered::default();
    while g.health.is_none() || g.clock.is_none() {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        if left.is_zero() {
            break;
        }
        let Some(m) = client.next_within(left).await? else { break };
        let Some(msg) = m.msg else { continue };
        let raw: Value = serde_json::from_str(&m.raw)?;
        match msg {
            Message::Version(v) => {
                g.version.get_or_insert((v, raw));
            }
            Message::Devices(d) => {
                g.devices.get_or_insert((d, raw));
            }
            Message::Poll(p) => {
                g.poll.get_or_insert((p, raw));
            }
            Message::Health(h) => {
                g.health.get_or_insert((h, raw));
            }
            Message::Clock(c) => {
                g.clock.get_or_insert((c, raw));
            }
            _ => {}
        }
    }
    if g.version.is_none() {
        anyhow::bail!("podd at {addr} accepted the connection but sent no VERSION");
    }
    Ok(g)
}

/// Left-aligned columns.
fn columns(rows: &[Vec<String>]) -> String {
    let n = rows.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..n)
        .map(|i| rows.iter().filter_map(|r| r.get(i)).map(|c| c.chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for r in rows {
        let mut line = String::new();
        for (i, c) in r.iter().enumerate() {
            let _ = write!(line, "{c:<w$}  ", w = widths[i]);
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

/// The daemon's own object of a gathered message, or null.
fn raw<T>(x: &Option<(T, Value)>) -> Value {
    x.as_ref().map_or(Value::Null, |(_, v)| v.clone())
}

fn table(addr: &Address, g: &Gathered) -> String {
    let mut out = String::new();
    if let Some((v, _)) = &g.version {
        let _ = writeln!(
            out,
            "podd {} ({}) at {addr}, protocol {}.{}",
            v.release, v.rev, v.proto_major, v.proto_minor
        );
    }
    if let Some((h, _)) = &g.health {
        let _ = writeln!(out, "status: {}", h.status);
        let _ = writeln!(
            out,
            "EOs {} ({} degraded), clients {}, messages dropped to slow clients {}",
            h.eos, h.degraded, h.clients, h.dropped
        );
        if !h.degraded_reasons.is_empty() {
            let why: Vec<String> =
                h.degraded_reasons.iter().map(|(r, n)| format!("{r} {n}")).collect();
            let _ = writeln!(out, "degraded EOs by reason: {}", why.join(", "));
        }
    }
    // Devices: DEVICES (driver, speed) joined with HEALTH (state, rate, errors) by path.
    let mut rows = vec![vec![
        "DEVICE".to_string(),
        "DRIVER".into(),
        "BPS".into(),
        "STATE".into(),
        "RATE_HZ".into(),
        "ERRORS".into(),
        "WHY".into(),
    ]];
    let listed: Vec<_> = g.devices.as_ref().map(|(d, _)| d.devices.clone()).unwrap_or_default();
    let health = g.health.as_ref().map(|(h, _)| h.devices.clone()).unwrap_or_default();
    for d in &listed {
        let d = &d.inner;
        let h = health.iter().find(|h| h.name == d.path || h.path.as_deref() == Some(&d.path));
        rows.push(vec![
            d.path.clone(),
            d.driver.clone().unwrap_or_else(|| "-".into()),
            d.bps.map_or_else(|| "-".into(), |b| b.to_string()),
            h.map_or("-", |h| if h.ok { "ok" } else { "DOWN" }).into(),
            opt(h.map(|h| h.rate_hz), 1),
            h.map_or_else(|| "-".into(), |h| h.errors.to_string()),
            h.and_then(|h| h.reason.clone()).unwrap_or_default(),
        ]);
    }
    let shown = |h: &&podd::service::gpsd_json::DeviceHealth| {
        listed.iter().any(|d| d.inner.path == h.name || h.path.as_deref() == Some(&d.inner.path))
    };
    for h in health.iter().filter(|h| !shown(h)) {
        rows.push(vec![
            h.name.clone(),
            "-".into(),
            "-".into(),
            if h.ok { "ok" } else { "DOWN" }.into(),
            format!("{:.1}", h.rate_hz),
            h.errors.to_string(),
            h.reason.clone().unwrap_or_default(),
        ]);
    }
    out.push('\n');
    if rows.len() > 1 {
        out.push_str(&columns(&rows));
    } else {
        out.push_str("no devices reported\n");
    }
    for h in &health {
        let mut parts = Vec::new();
        if let Some(l) = h.latency {
            parts.push(format!(
                "handled {:.2} ms after its own time (p50), p99 {:.2} ms, max {:.2} ms",
                l.p50_us / 1e3,
                l.p99_us / 1e3,
                l.max_us / 1e3
            ));
        }
        if let Some(s) = h.sync {
            parts.push(format!(
                "SYNC {} at {:.3} ms, {} missed ({} since start), jitter p99 {:.1} µs",
                s.syncs,
                s.period_us / 1e3,
                s.missed,
                s.missed_total,
                s.jitter_p99_us
            ));
        }
        if !parts.is_empty() {
            let _ = writeln!(out, "timing {}: {}", h.name, parts.join("; "));
        }
        if let Some(c) = h.camera {
            let zoom = match (c.zoom_position, c.focal_length_mm, c.focal_length_px) {
                (Some(z), Some(mm), _) => format!("zoom {z:#06x} (f {mm:.2} mm)"),
                (Some(z), None, Some(px)) => format!("zoom {z:#06x} (f {px:.1} px)"),
                (Some(z), None, None) => format!("zoom {z:#06x} (outside the lens table)"),
                (None, ..) => "no zoom reading yet".to_string(),
            };
            let age = c.sample_age_ms.map_or_else(String::new, |a| format!(" {a:.0} ms ago"));
            let focus = c.focus_position.map_or_else(String::new, |f| {
                format!(", focus {f:#06x} ({} focus replies)", c.focus_replies)
            });
            let _ = writeln!(
                out,
                "camera {}: {zoom}{age}{focus}; {} inquiries, {} replies, {} errors, {} timeouts, {} polls skipped",
                h.name, c.inquiries, c.replies, c.errors, c.timeouts, c.polls_skipped
            );
        }
    }
    out.push('\n');
    match &g.clock {
        Some((c, _)) => {
            let _ = writeln!(
                out,
                "clock at {}, GPS − UTC {}",
                c.time.as_deref().unwrap_or("-"),
                c.leapseconds.map_or_else(|| "unknown".into(), |l| format!("{l} s"))
            );
            let mut rows = vec![vec![
                "SOURCE".to_string(),
                "STATE".into(),
                "OFFSET_NS".into(),
                "FREQ_PPB".into(),
                "SIGMA_NS".into(),
            ]];
            for s in &c.sources {
                rows.push(vec![
                    s.name.clone(),
                    state(s.state).into(),
                    offset(s),
                    opt(s.freq_ppb, 3),
                    opt(s.sigma_ns, 1),
                ]);
            }
            out.push_str(&columns(&rows));
        }
        None => out.push_str("clock: no CLOCK report\n"),
    }
    if let Some((p, _)) = &g.poll {
        out.push('\n');
        for t in &p.tpv {
            let t = &t.inner;
            let _ = writeln!(
                out,
                "fix {}: mode {} {} lat {} lon {} h {} m",
                t.device,
                t.mode,
                t.time.as_deref().unwrap_or("-"),
                opt(t.lat, 7),
                opt(t.lon, 7),
                opt(t.alt_hae, 2)
            );
        }
        if p.tpv.is_empty() {
            out.push_str("fix: none yet\n");
        }
    }
    out
}
