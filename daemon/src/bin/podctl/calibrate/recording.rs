//! `podctl calibrate --data REC.mcap|DIR`: the adjustment's exposures from a podd daemon
//! recording (a file, or a folder of them — a daemon run that rotated files, or several runs).
//!
//! Everything comes from the recording: the configuration the daemon ran with (the effective,
//! self-contained TOML in the `podd.config` metadata, key `config.toml`) gives the nominal
//! system (its `[geometry]` and `[camera]`, in the daemon's own pixel convention) and the
//! pipeline; the raw channels and `/tick`s are replayed through that pipeline exactly as
//! `podctl replay` does (`podd::record::replay`), so the EOs are the ones the daemon produced
//! (compared with the recorded `/eo`, said on stderr: they differ only if the configuration
//! changed during the recording, e.g. a SIGHUP reload — the stored one is the one at its start).
//! Several recordings in a folder (a restarted daemon) are fused one by one, each with its own
//! configuration, and pooled: they must share `[geometry]` and `[camera]`, their exposure ids
//! must not collide, and they form one drift group (the POS ran on between them).
//!
//! Exposure ids. Observation files refer to the camera's frame numbers. podd numbers the
//! exposures of a mark or host-strobe source from the first pulse *it* saw, so a daemon started
//! after the camera (or restarted) numbers from 0 where the camera is at some k. When the pod
//! has a CAN trigger board (`devices.can.profile.trigger_board`), its reports — exposures since
//! power-up, the camera's frame counter — are in the recording: the recording is fused a second
//! time with the trigger board as strobe source, each of the daemon's EOs is matched to the
//! board exposure with the same strobe edge GPS time (within 1 ms; synchronised, the two agree
//! to µs), and since podd's frame numbers count every frame period from its first strobe, the
//! board's counter is podd's frame + one offset: the offset that ≥ 90 % (and ≥ 10) of the
//! matches agree on is applied to every EO. When no offset is that clear — the board's clock
//! was not put right on GPS time, so its reports land on the wrong strobes — calibrate stops
//! and says so rather than guess. With the trigger board as strobe source the frame numbers
//! are its counter already. Without a trigger board the ids are podd's frame numbers (said on
//! stderr); `--frame-offset N` makes them `frame + N`, overriding all of this.
//! The board's counter is 16 bits wide and taken as is at the first report podd read, so ids
//! are the camera's numbers only for a daemon started within 65 536 frames of the board's power
//! up (43 min at 25 fps), and after that modulo 65 536.
//!
//! A recording holds no POS error model: without `--pos-correlation-time` the POS errors are
//! taken as white, said so on stderr. `--pixel-origin auto` is the daemon's convention (`centre`,
//! as for `?LOCATE` requests).

use std::collections::{BTreeMap, HashSet};
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail, ensure};
use calib::io::PixelOrigin;
use georef::camera::CameraConfig;
use georef::chain::ChainConfig;
use podd::record::channels::EO;
use podd::record::reader::RecordedMessage;
use podd::record::replay::{
    CONFIG_TOML_KEY, ReplayStep, pipeline_outputs, read_recording, recordings, replay_steps,
};
use podd_core::fusion::engine::{ExposureEo, StrobeSource};
use podd_core::fusion::exposure::{Exposure, StrobeEdge};
use podd_core::pipeline::Output;
use podd_core::pipeline::PipelineConfig;

use super::fused::{FusedData, pos_correlation_times};
use crate::progress;

/// Whether `--data` names a recording: anything but a folder with a `scenario.toml` (a podsim
/// emit folder) — an `.mcap` file, a folder of them, or a file to be reported as not one.
pub(super) fn is_recording(path: &Path) -> bool {
    !(path.is_dir() && path.join("scenario.toml").is_file())
}

/// One recording's EOs and nominal system.
struct Fused {
    chain: ChainConfig,
    camera: CameraConfig,
    eos: Vec<(u64, ExposureEo)>,
    /// `devices.pos.error_correlation_time_s` of the recorded configuration.
    pos_tau_s: Option<Vec<f64>>,
    /// The recorded configuration's stated tolerances (prior σ of the fixed parameters).
    prior_sigma: calib::PriorSigmas,
}

/// The EOs in podd's outputs.
fn eos_of(out: Vec<Output>) -> Vec<ExposureEo> {
    out.into_iter().filter_map(Output::into_eo).collect()
}

/// Reads and fuses every recording at `path`; see the module doc. `pos_correlation_time`: the
/// command line's values (1 or 6), if given.
pub(super) fn load(
    path: &Path,
    frame_offset: Option<i64>,
    pos_correlation_time: Option<&[f64]>,
) -> anyhow::Result<FusedData> {
    let groups = recordings(path).with_context(|| format!("reading {}", path.display()))?;
    ensure!(
        !groups.is_empty(),
        "{}: neither a podd recording (no .mcap file) nor a podsim emit folder (no scenario.toml)",
        path.display()
    );
    ensure!(
        frame_offset.is_none() || groups.len() == 1,
        "{} holds {} recordings: --frame-offset applies to one; calibrate them one by one",
        path.display(),
        groups.len()
    );
    let mut all: Option<(Fused, PathBuf)> = None;
    for files in &groups {
        let one = fuse_recording(files, frame_offset)?;
        match &mut all {
            None => all = Some((one, files[0].clone())),
            Some((acc, first)) => {
                ensure!(
                    acc.chain == one.chain && acc.camera == one.camera,
                    "{} and {} were recorded with different [geometry] or [camera]: calibrate \
                     them one by one",
                    first.display(),
                    files[0].display()
                );
                acc.eos.extend(one.eos);
            }
        }
    }
    let (fused, _) = all.ok_or_else(|| anyhow!("{}: no recording", path.display()))?;
    let mut seen = HashSet::new();
    if let Some((id, _)) = fused.eos.iter().find(|(id, _)| !seen.insert(*id)) {
        bail!(
            "{}: exposure id {id} occurs twice (daemon runs numbered from their own first strobe, \
             with no trigger board to map them onto the camera's counter): calibrate the \
             recordings one by one",
            path.display()
        );
    }
    let recorded = fused.pos_tau_s.as_deref();
    let pos_correlation_time_s = pos_correlation_times(pos_correlation_time.or(recorded), None)?;
    if pos_correlation_time.is_none() {
        match recorded {
            Some(t) => podd::errln!(
                "podctl calibrate: POS error correlation time {t:?} s from the recorded \
                 configuration (devices.pos.error_correlation_time_s)"
            ),
            None => podd::errln!(
                "podctl calibrate: POS errors taken as white (the recorded configuration has no \
                 devices.pos.error_correlation_time_s; give --pos-correlation-time with the POS \
                 spec sheet's τ, one value or six)"
            ),
        }
    }
    Ok(FusedData {
        chain: fused.chain,
        camera: fused.camera,
        eos: fused.eos,
        pos_correlation_time_s,
        auto_origin: PixelOrigin::Centre,
        prior_sigma: fused.prior_sigma,
        // A recording's lens table is not read here: `--zoom` takes it from `--initial`.
        lens: None,
    })
}

/// One recording (its files in order): configuration, replay, exposure ids.
fn fuse_recording(files: &[PathBuf], frame_offset: Option<i64>) -> anyhow::Result<Fused> {
    let name = files[0].display();
    let bar = progress::spinner(&format!("reading {name}"));
    let rec = read_recording(files).map_err(anyhow::Error::from);
    bar.finish_and_clear();
    let rec = rec?;
    for (f, why) in &rec.truncated {
        podd::errln!("podctl calibrate: {} is cut off ({why}); using what it holds", f.display());
    }
    let config = rec.config.ok_or_else(|| {
        anyhow!(
            "{name}: no `{CONFIG_TOML_KEY}` in a podd.config metadata record — not a recording \
             of the podd daemon (`podd --config`), which stores its configuration there"
        )
    })?;
    let cfg = podd::service::pipeline_config::from_config(&config)
        .with_context(|| format!("{name}: the recorded configuration"))?;
    let steps = replay_steps(&rec.messages).with_context(|| format!("replaying {name}"))?;
    let bar = progress::spinner(&format!("fusing {name}"));
    let out = pipeline_outputs(&steps, &cfg, rec.frames_after).map_err(|e| anyhow!("{name}: {e}"));
    bar.finish_and_clear();
    let eos = eos_of(out?);
    ensure!(!eos.is_empty(), "{name}: podd fused no exposure from the recording");
    check_against_recorded(&rec.messages, &eos, !rec.truncated.is_empty(), &name.to_string())?;
    let ids = exposure_ids(&eos, &steps, &cfg, frame_offset, &name.to_string())?;
    let eos = ids.into_iter().zip(eos).collect();
    let pos_tau_s = config.devices.pos.error_correlation_time_s.clone();
    let prior_sigma = podd::calibration::prior_sigmas(&cfg);
    Ok(Fused { chain: config.geometry, camera: config.camera, eos, pos_tau_s, prior_sigma })
}

/// Says on stderr whether the replayed EOs are the recorded `/eo` byte for byte (they are unless
/// the daemon's configuration changed during the recording, e.g. a SIGHUP reload: the one
/// stored is the one it started with).
fn check_against_recorded(
    messages: &[RecordedMessage],
    eos: &[ExposureEo],
    truncated: bool,
    name: &str,
) -> anyhow::Result<()> {
    let recorded: Vec<&[u8]> =
        messages.iter().filter(|m| m.topic == EO).map(|m| m.data.as_slice()).collect();
    let mut equal = 0;
    for (r, eo) in recorded.iter().zip(eos) {
        if *r != serde_json::to_vec(eo)?.as_slice() {
            break;
        }
        equal += 1;
    }
    if equal == recorded.len() && (equal == eos.len() || truncated) {
        podd::errln!(
            "podctl calibrate: {name}: the replayed EOs are the recorded /eo ({equal} identical{})",
            if equal < eos.len() { ", and more past the cut-off end" } else { "" }
        );
    } else {
        podd::errln!(
            "podctl calibrate: {name}: WARNING: the replayed EOs differ from the recorded /eo \
             from message {equal} on ({} recorded, {} replayed): the daemon's configuration \
             changed during the recording?",
            recorded.len(),
            eos.len()
        );
    }
    Ok(())
}

/// The exposure id of each EO (see the module doc).
fn exposure_ids(
    eos: &[ExposureEo],
    steps: &[ReplayStep],
    cfg: &PipelineConfig,
    frame_offset: Option<i64>,
    name: &str,
) -> anyhow::Result<Vec<u64>> {
    let frames = |offset: i64| -> anyhow::Result<Vec<u64>> {
        eos.iter()
            .map(|eo| {
                let id = i64::try_from(eo.exposure.frame).ok().and_then(|f| f.checked_add(offset));
                match id.and_then(|i| u64::try_from(i).ok()) {
                    Some(i) => Ok(i),
                    None => {
                        bail!("--frame-offset {offset}: frame {} gives no id", eo.exposure.frame)
                    }
                }
            })
            .collect()
    };
    if let Some(offset) = frame_offset {
        podd::errln!(
            "podctl calibrate: {name}: exposure id = podd frame {offset:+} (--frame-offset)"
        );
        return frames(offset);
    }
    let source = cfg.engine.options.strobe_source;
    if source == StrobeSource::TriggerBoard {
        podd::errln!(
            "podctl calibrate: {name}: exposure id = podd frame = the trigger board's frame \
             counter (strobe source)"
        );
        return frames(0);
    }
    let no_board = |why: &str| {
        podd::errln!(
            "podctl calibrate: {name}: {why}: exposure ids are podd's frame numbers, counted from \
             the first strobe the daemon saw; if the camera numbered from earlier, give \
             --frame-offset N"
        );
        frames(0)
    };
    if !cfg.can.trigger_board {
        return no_board("no trigger board configured");
    }
    let mut board_cfg = cfg.clone();
    board_cfg.engine.options.strobe_source = StrobeSource::TriggerBoard;
    let bar = progress::spinner(&format!("{name}: trigger board frame counter"));
    let board = pipeline_outputs(steps, &board_cfg, None).map_err(|e| anyhow!("{name}: {e}"));
    bar.finish_and_clear();
    let edge = |e: &Exposure| match cfg.engine.options.exposure.strobe_edge {
        StrobeEdge::Start => e.mid_gps_ns.ns() - e.exposure_ns / 2,
        StrobeEdge::Middle => e.mid_gps_ns.ns(),
        StrobeEdge::End => e.mid_gps_ns.ns() + e.exposure_ns / 2,
    };
    let board: Vec<(i64, u64)> =
        eos_of(board?).iter().map(|e| (edge(&e.exposure), e.exposure.frame)).collect();
    let strobes: Vec<(i64, u64)> =
        eos.iter().map(|eo| (edge(&eo.exposure), eo.exposure.frame)).collect();
    let tolerance_ns = MATCH_TOLERANCE_NS.min(cfg.engine.options.exposure.frame_period_ns / 4);
    let matched = match_strobes(&strobes, board, tolerance_ns);
    if matched.is_empty() {
        return no_board("none of the trigger board's exposures has the strobe time of a fused EO");
    }
    let head = format!("trigger board (node {}): ", cfg.can.trigger_node);
    match common_offset(&matched, eos.len(), tolerance_ns) {
        Ok((offset, summary)) => {
            podd::errln!(
                "podctl calibrate: {name}: exposure id = the frame counter of the {head}{summary}"
            );
            frames(offset)
        }
        Err(summary) => bail!(
            "{name}: cannot map podd's frames onto the camera's frame counter: {head}{summary} — \
             the board's clock does not line up with the strobe times; give --frame-offset N \
             (exposure id = podd frame + N)"
        ),
    }
}

/// For each of podd's strobes (edge GPS time, podd frame) the trigger board exposure (edge GPS
/// time, board counter) nearest in time, if within `tolerance_ns`: (counter − frame, |Δt|).
fn match_strobes(
    strobes: &[(i64, u64)],
    mut board: Vec<(i64, u64)>,
    tolerance_ns: i64,
) -> Vec<(i128, i64)> {
    board.sort_unstable();
    strobes
        .iter()
        .filter_map(|&(t, frame)| {
            let i = board.partition_point(|b| b.0 < t);
            [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|k| board.get(k))
                .map(|&(bt, counter)| (counter, (bt - t).abs()))
                .filter(|(_, dt)| *dt <= tolerance_ns)
                .min_by_key(|(_, dt)| *dt)
                .map(|(c, dt)| (i128::from(c) - i128::from(frame), dt))
        })
        .collect()
}

/// The counter − frame offset the matches agree on, with a summary line; `Err(summary)` when
/// fewer than [`MIN_AGREEING`] or fewer than 90 % of them agree. podd's frame numbers count
/// every frame period from its first strobe, so the board's counter is one offset from them;
/// matches that disagree are a board clock not (yet, or any longer) right on GPS time — or a
/// board that restarted its counter — and too many of them leave no offset to trust.
fn common_offset(
    matched: &[(i128, i64)],
    n_eos: usize,
    tolerance_ns: i64,
) -> Result<(i64, String), String> {
    let mut counts: BTreeMap<i128, usize> = BTreeMap::new();
    for (o, _) in matched {
        *counts.entry(*o).or_default() += 1;
    }
    let (offset, agree) =
        counts.iter().max_by_key(|(_, n)| **n).map(|(o, n)| (*o, *n)).unwrap_or_default();
    let max_dt_us = matched.iter().map(|m| m.1).max().unwrap_or(0) as f64 / 1e3;
    let mut listed: Vec<(i128, usize)> = counts.into_iter().collect();
    listed.sort_by_key(|(_, n)| std::cmp::Reverse(*n));
    let more = listed.len().saturating_sub(8);
    let summary = format!(
        "{} of {n_eos} EOs have a board exposure at their strobe time (±{} µs, max |Δt| \
         {max_dt_us:.1} µs); board counter − podd frame: {}{}",
        matched.len(),
        tolerance_ns / 1000,
        listed.iter().take(8).map(|(o, n)| format!("{o:+} ×{n}")).collect::<Vec<_>>().join(", "),
        if more > 0 { format!(" and {more} more") } else { String::new() }
    );
    if agree < MIN_AGREEING || agree * 10 < matched.len() * 9 {
        return Err(summary);
    }
    i64::try_from(offset).map(|o| (o, summary)).map_err(|_| format!("offset {offset} too large"))
}

/// Largest |Δt| between a podd strobe and a trigger board report of the same exposure: far
/// above the µs two synchronised clocks agree to, far below a frame period.
const MATCH_TOLERANCE_NS: i64 = 1_000_000;
/// Fewest matches that agree on the frame → counter offset for it to be trusted.
const MIN_AGREEING: usize = 10;

/// Writes `exposures.csv` into the report folder: every EO's exposure id, podd frame number,
/// mid-exposure GPS time, whether podd flagged it degraded and whether the adjustment got it
/// (`used`: in `ids`).
pub(super) fn write_exposure_ids(
    dir: &Path,
    eos: &[(u64, ExposureEo)],
    used: &HashSet<u64>,
) -> anyhow::Result<PathBuf> {
    let path = dir.join("exposures.csv");
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("writing {}", path.display()))?,
    );
    writeln!(w, "exposure,podd_frame,mid_gps_ns,degraded,used")?;
    for (id, eo) in eos {
        writeln!(
            w,
            "{id},{},{},{},{}",
            eo.exposure.frame,
            eo.exposure.mid_gps_ns.ns(),
            u8::from(eo.flags.degraded),
            u8::from(used.contains(id))
        )?;
    }
    w.flush().with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (edge GPS time ns, frame number or board counter).
    type Strobe = (i64, u64);

    const PERIOD: i64 = 40_000_000;
    const T0: i64 = 1_462_415_418_000_000_000;

    /// podd's strobes for frames `frames` (frame k at T0 + k·period), and the board's reports
    /// of the same exposures, counter = frame + `offset`, with the board clock's error at
    /// report k given by `err(k)`.
    fn series(
        frames: std::ops::Range<u64>,
        offset: u64,
        err: impl Fn(u64) -> i64,
    ) -> (Vec<Strobe>, Vec<Strobe>) {
        let strobes = frames.clone().map(|k| (T0 + k as i64 * PERIOD, k)).collect();
        let board = frames.map(|k| (T0 + k as i64 * PERIOD + err(k), k + offset)).collect();
        (strobes, board)
    }

    #[test]
    fn a_settled_board_gives_one_offset_even_with_its_first_reports_missing() {
        // Board reports only from frame 50 on (its clock needed two PPS), 1.5 µs of jitter.
        let (strobes, mut board) = series(0..400, 270, |k| if k % 2 == 0 { 1_500 } else { -700 });
        board.retain(|b| b.1 >= 320);
        let m = match_strobes(&strobes, board, MATCH_TOLERANCE_NS);
        assert_eq!(m.len(), 350);
        let (offset, summary) = common_offset(&m, strobes.len(), MATCH_TOLERANCE_NS).unwrap();
        assert_eq!(offset, 270, "{summary}");
        assert!(summary.contains("350 of 400") && summary.contains("+270 ×350"), "{summary}");
    }

    #[test]
    fn a_board_clock_off_by_frames_is_refused() {
        // The board clock's error grows 0 → 280 ms over the run (a bad PPS label in its fit):
        // its reports land on strobes up to 7 frames away, each within 1 ms of the wrong one.
        let (strobes, board) = series(0..470, 220, |k| k as i64 * 600_000);
        let m = match_strobes(&strobes, board, MATCH_TOLERANCE_NS);
        assert!(!m.is_empty());
        let offsets: std::collections::BTreeSet<i128> = m.iter().map(|x| x.0).collect();
        assert!(offsets.len() > 3, "{offsets:?}");
        let e = common_offset(&m, strobes.len(), MATCH_TOLERANCE_NS).unwrap_err();
        assert!(e.contains("board counter − podd frame"), "{e}");
    }

    #[test]
    fn a_board_that_restarted_its_counter_is_refused() {
        // Counter reset after frame 300 (boot-up): two offsets, 300 and 100 matches.
        let (strobes, board) = series(0..400, 500, |_| 0);
        let board =
            board.into_iter().map(|(t, c)| (t, if c < 800 { c } else { c - 800 })).collect();
        let m = match_strobes(&strobes, board, MATCH_TOLERANCE_NS);
        assert_eq!(m.len(), 400);
        assert!(common_offset(&m, 400, MATCH_TOLERANCE_NS).is_err());
    }

    #[test]
    fn too_few_matches_are_not_trusted() {
        let (strobes, board) = series(0..400, 75, |_| 0);
        let board: Vec<_> = board.into_iter().take(MIN_AGREEING - 1).collect();
        let m = match_strobes(&strobes, board, MATCH_TOLERANCE_NS);
        assert_eq!(m.len(), MIN_AGREEING - 1);
        assert!(common_offset(&m, 400, MATCH_TOLERANCE_NS).is_err());
    }

    #[test]
    fn reports_more_than_the_tolerance_away_do_not_match() {
        let (strobes, board) = series(0..20, 3, |_| MATCH_TOLERANCE_NS + 1);
        assert!(match_strobes(&strobes, board, MATCH_TOLERANCE_NS).is_empty());
        let (strobes, board) = series(0..20, 3, |_| -MATCH_TOLERANCE_NS);
        assert_eq!(match_strobes(&strobes, board, MATCH_TOLERANCE_NS).len(), 20);
    }
}
