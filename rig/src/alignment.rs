//! Per-stream sample-time alignment: the time podd gave every input sample against podsim's
//! truth of when it happened.
//!
//! The exposure alignment ([`crate::report::Report::alignment_rms_ns`]) covers exposure times;
//! the figures here cover every other stream fusion times:
//!
//! | stream | podd's time | truth |
//! |---|---|---|
//! | `pos_frame_start` | start-of-frame host time of each decoded NovAtel log (line framing, [`podd_core::pipeline`]) | `pos.times.csv` `start_host_ns`, matched by log name and header time (host clock, not GPS) |
//! | `pos_epoch` | the solution's own time tag | `truth/pos_solutions.csv` `epoch_gps_ns` (differs only in a POS time jump) |
//! | `mark` | MARKxTIME edge | `truth/pos_marks.csv` `mark_gps_ns` |
//! | `host_pps` | the host clock's prediction of each PPS edge before the edge updates it | `pps.csv` `edge_gps_ns` (a live rig on ptys has no host PPS) |
//! | `trigger_pps` | the board clock's prediction of each PPS report before it updates it | `pps.csv` `edge_gps_ns`; without one, the GPS second it marks |
//! | `encoder_azimuth`, `encoder_elevation` | SYNC instant through the host clock | `truth/encoders.csv` `sample_gps_ns` |
//!
//! A sample is matched with the nearest truth instant of its stream within half the stream's
//! period; samples with no truth within that are counted as `unmatched`. Error = podd − truth.

use std::collections::HashMap;
use std::path::Path;

use podd_core::fusion::sample_log::{SampleTime, Stream};
use podd_core::pipeline::PipelineConfig;

use crate::replay::{Csv, PosFrameTime, ReplayError};
use crate::report::StreamAlignment;

impl StreamAlignment {
    /// `matched`: (truth instant, error, podd's σ) per matched sample; `podd_states_sigma`
    /// false for a stream podd gives no σ (then no 3σ count).
    fn from_errors(
        stream: &'static str,
        matched: &[(i64, i64, f64)],
        unmatched: usize,
        steady_from_ns: i64,
        podd_states_sigma: bool,
    ) -> Self {
        let errs: Vec<(i64, f64)> = matched.iter().map(|m| (m.1, m.2)).collect();
        let steady: Vec<f64> =
            matched.iter().filter(|m| m.0 >= steady_from_ns).map(|m| m.1 as f64).collect();
        let n = errs.len();
        let nf = n.max(1) as f64;
        StreamAlignment {
            stream,
            samples: n,
            unmatched,
            mean_ns: errs.iter().map(|e| e.0 as f64).sum::<f64>() / nf,
            rms_ns: (errs.iter().map(|e| (e.0 as f64).powi(2)).sum::<f64>() / nf).sqrt(),
            max_abs_ns: errs.iter().map(|e| e.0.abs()).max().unwrap_or(0),
            rms_after_start_up_ns: (steady.iter().map(|e| e * e).sum::<f64>()
                / steady.len().max(1) as f64)
                .sqrt(),
            median_abs_ns: median(errs.iter().map(|e| e.0.abs() as f64)) as i64,
            median_sigma_ns: median(errs.iter().map(|e| e.1)),
            beyond_3_sigma: podd_states_sigma
                .then(|| errs.iter().filter(|(e, sd)| e.abs() as f64 > 3.0 * sd + 1_000.0).count()),
        }
    }
}

fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Sorted truth instants; [`Instants::nearest`] within a window.
struct Instants(Vec<i64>);

impl Instants {
    fn new(mut v: Vec<i64>) -> Self {
        v.sort_unstable();
        Instants(v)
    }

    fn nearest(&self, t: i64, within_ns: i64) -> Option<i64> {
        let k = self.0.partition_point(|&x| x < t);
        [k.checked_sub(1), Some(k)]
            .into_iter()
            .flatten()
            .filter_map(|i| self.0.get(i).copied())
            .min_by_key(|x| (x - t).abs())
            .filter(|x| (x - t).abs() <= within_ns)
    }
}

/// A truth file's column as instants, if the file exists.
fn column(path: &Path, name: &str) -> Result<Option<Vec<i64>>, ReplayError> {
    if !path.exists() {
        return Ok(None);
    }
    let csv = Csv::load(path)?;
    let c = csv.col(name)?;
    let mut v = Vec::with_capacity(csv.rows.len());
    for r in &csv.rows {
        v.push(csv.get(r, c)?);
    }
    Ok(Some(v))
}

/// Every stream's alignment for a run: `files` holds `pos.times.csv` and `pps.csv` (an emit
/// folder, or the live rig's truth folder), `truth` the truth folder; `samples` from
/// [`podd_core::fusion::engine::Engine::take_sample_times`], `pos_frames` from [`crate::replay::Collected`].
pub fn sample_alignment(
    files: &Path,
    truth: &Path,
    cfg: &PipelineConfig,
    samples: &[SampleTime],
    pos_frames: &[PosFrameTime],
) -> Result<Vec<StreamAlignment>, ReplayError> {
    let mut out = Vec::new();
    let epochs = column(&truth.join("pos_solutions.csv"), "epoch_gps_ns")?;
    // Without a solutions truth (the live rig writes none), the first POS epoch podd timed.
    let first_epoch = epochs
        .as_ref()
        .and_then(|v| v.iter().min().copied())
        .or_else(|| samples.iter().filter(|s| s.stream == Stream::PosEpoch).map(|s| s.gps_ns).min())
        .unwrap_or(i64::MIN);
    let steady_from = first_epoch.saturating_add(crate::evaluate::START_UP_NS);

    // POS frame start (host clock). Truth rows keyed by (log, header time in ms); a key that
    // occurs twice (a duplicated frame) is ambiguous and left out.
    let p = files.join("pos.times.csv");
    if p.exists() {
        let csv = Csv::load(&p)?;
        let (cm, cg, cs) =
            (csv.col("message")?, csv.col("gps_time_ns")?, csv.col("start_host_ns")?);
        let mut by_key: HashMap<(String, i64), Option<(i64, i64)>> = HashMap::new();
        for r in &csv.rows {
            let m: String = csv.get(r, cm)?;
            let g: i64 = csv.get(r, cg)?;
            let s: i64 = csv.get(r, cs)?;
            by_key
                .entry((m, g.div_euclid(1_000_000)))
                .and_modify(|v| *v = None)
                .or_insert(Some((g, s)));
        }
        let (mut errs, mut unmatched) = (Vec::new(), 0);
        for f in pos_frames {
            match by_key.get(&(f.message.clone(), f.header_gps_ns.div_euclid(1_000_000))) {
                Some(Some((g, s))) => errs.push((*g, f.start_host_ns - s, 0.0)),
                _ => unmatched += 1,
            }
        }
        out.push(StreamAlignment::from_errors(
            "pos_frame_start",
            &errs,
            unmatched,
            steady_from,
            false,
        ));
    }

    let pps_edges = column(&files.join("pps.csv"), "edge_gps_ns")?;
    let enc = Csv::load(&truth.join("encoders.csv"))?;
    let (cs, cn) = (enc.col("sample_gps_ns")?, enc.col("node")?);
    let (mut az, mut el) = (Vec::new(), Vec::new());
    let az_node = i64::from(cfg.can.azimuth.node);
    let el_node = i64::from(cfg.can.elevation.node);
    for r in &enc.rows {
        let node: i64 = enc.get(r, cn)?;
        let t: i64 = enc.get(r, cs)?;
        if node == az_node {
            az.push(t);
        } else if node == el_node {
            el.push(t);
        }
    }
    let period_ns = cfg.engine.options.exposure.frame_period_ns;
    for stream in Stream::ALL {
        // Truth instants and the matching window of the stream.
        let (truth_instants, within_ns) = match stream {
            Stream::PosEpoch => (epochs.clone(), 2_500_000),
            Stream::Mark => (column(&truth.join("pos_marks.csv"), "mark_gps_ns")?, period_ns / 2),
            Stream::HostPps => (pps_edges.clone(), 500_000_000),
            Stream::TriggerPps => (pps_edges.clone(), 500_000_000),
            Stream::EncoderAzimuth => (Some(az.clone()), 2_500_000),
            Stream::EncoderElevation => (Some(el.clone()), 2_500_000),
        };
        let mine: Vec<&SampleTime> = samples.iter().filter(|s| s.stream == stream).collect();
        if mine.is_empty() {
            continue;
        }
        let (mut errs, mut unmatched) = (Vec::new(), 0);
        match truth_instants {
            Some(v) => {
                let truth = Instants::new(v);
                for s in &mine {
                    match truth.nearest(s.gps_ns, within_ns) {
                        Some(t) => errs.push((t, s.gps_ns - t, s.sigma_ns)),
                        None => unmatched += 1,
                    }
                }
            }
            // Trigger PPS without pps.csv (live): the GPS second the report marks.
            None if stream == Stream::TriggerPps => {
                for s in &mine {
                    let second = (s.gps_ns + 500_000_000).div_euclid(1_000_000_000) * 1_000_000_000;
                    errs.push((second, s.gps_ns - second, s.sigma_ns));
                }
            }
            None => continue,
        }
        out.push(StreamAlignment::from_errors(stream.name(), &errs, unmatched, steady_from, true));
    }
    Ok(out)
}
