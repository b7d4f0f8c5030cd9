//! `podctl export --format odm|pix4d|metashape|applanix|geojson|kml|parquet|klv|ts|ts-sync REC.mcap|DIR [--out FILE]`:
//! the per-exposure camera positions and orientations of a recording's `/eo` channel in a
//! photogrammetry tool's layout (see `podd::export::formats` for each layout and its source),
//! or a map of exposures, footprints and located targets (`podd::export::map`), or MISB KLV
//! (`podd::export::klv`), bare or in an MPEG-TS.
//!
//! The file goes to `--out` (or standard output); a one-line summary goes to standard error, or
//! with `--json` as an object (`"class":"EXPORT"`) to standard output when `--out` is given.

use std::path::{Path, PathBuf};

use anyhow::Context;
use podd::export::{self, ExportOptions, Format};
use podd::record::reader::recording_files;

use crate::progress;

/// The export layouts (command-line names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// OpenDroneMap `geo.txt`.
    Odm,
    /// Pix4D image geolocation and orientation CSV.
    Pix4d,
    /// Agisoft Metashape reference CSV.
    Metashape,
    /// Applanix (POSPac) EO text, UTM.
    Applanix,
    /// RFC 7946 GeoJSON: exposure centres, image footprints, located targets, 95 % ellipses.
    Geojson,
    /// KML 2.2 (Google Earth): the same as GeoJSON.
    Kml,
    /// (Geo)Parquet: `eos.parquet` and `targets.parquet` in the folder given by `--out`.
    Parquet,
    /// MISB ST 0601 KLV, one packet per exposure, back to back.
    Klv,
    /// MPEG-TS with the KLV as one asynchronous metadata stream (PTS = exposure mid-time).
    Ts,
    /// MPEG-TS with the KLV as one synchronous metadata stream (what FFmpeg re-muxes with its PTS).
    TsSync,
}

impl From<ExportFormat> for Format {
    fn from(f: ExportFormat) -> Format {
        match f {
            ExportFormat::Odm => Format::Odm,
            ExportFormat::Pix4d => Format::Pix4d,
            ExportFormat::Metashape => Format::Metashape,
            ExportFormat::Applanix => Format::Applanix,
            ExportFormat::Geojson => Format::Geojson,
            ExportFormat::Kml => Format::Kml,
            ExportFormat::Parquet => Format::Parquet,
            ExportFormat::Klv => Format::Klv,
            ExportFormat::Ts => Format::Ts,
            ExportFormat::TsSync => Format::TsSync,
        }
    }
}

/// What to export.
pub(crate) struct ExportArgs {
    /// Layout.
    pub format: ExportFormat,
    /// Recording file or folder.
    pub recording: PathBuf,
    /// Output file (`None` or `-`: standard output).
    pub out: Option<PathBuf>,
    /// Image name pattern (`{frame}`, `{frame:06}`).
    pub image_name: String,
    /// Also export degraded EOs.
    pub include_degraded: bool,
    /// Machine-readable summary.
    pub json: bool,
}

/// Runs `export`.
pub(crate) fn run(a: &ExportArgs) -> anyhow::Result<()> {
    let files = recording_files(&a.recording)
        .with_context(|| format!("reading {}", a.recording.display()))?;
    anyhow::ensure!(!files.is_empty(), "{}: no .mcap files", a.recording.display());
    let total: u64 = files.iter().map(|f| std::fs::metadata(f).map_or(0, |m| m.len())).sum();
    let format = Format::from(a.format);
    if matches!(format, Format::Klv | Format::Ts | Format::TsSync) {
        return run_klv(a, format, files.len());
    }
    let bar = progress::bytes(total, "reading /eo");
    let mut data = export::map::MapData::default();
    if matches!(format, Format::Geojson | Format::Kml | Format::Parquet) {
        // Targets and the recorded configuration too (one pass over all files).
        data = export::map_data_from_recording(&a.recording)
            .with_context(|| format!("reading {}", a.recording.display()))?;
        bar.inc(total);
    } else {
        for f in &files {
            // One file at a time, so the bar moves.
            data.eos.extend(
                export::eos_from_recording(f)
                    .with_context(|| format!("reading {}", f.display()))?,
            );
            bar.inc(std::fs::metadata(f).map_or(0, |m| m.len()));
        }
    }
    bar.finish_and_clear();
    let eos = &data.eos;
    let degraded = eos.iter().filter(|e| e.degraded).count();
    let opts =
        ExportOptions { image_name: a.image_name.clone(), include_degraded: a.include_degraded };
    let exported = if a.include_degraded { eos.len() } else { eos.len() - degraded };
    let to_file = a.out.as_deref().filter(|p| p.as_os_str() != "-");
    if format == Format::Parquet {
        let dir = to_file.context("--format parquet needs --out DIR")?;
        export::columnar::write_parquet(&data, &opts, dir)
            .with_context(|| format!("writing Parquet to {}", dir.display()))?;
    } else {
        let text = export::export_map(format, &data, &opts)
            .with_context(|| format!("exporting {}", a.recording.display()))?;
        match to_file {
            Some(p) => {
                std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?
            }
            // A closed stdout ends podctl quietly with 141 (podd::stdio).
            None => podd::stdio::write_out(text.as_bytes())?,
        }
    }
    let dest = to_file.map_or_else(|| "standard output".to_string(), |p| p.display().to_string());
    if a.json {
        let summary = serde_json::json!({
            "class": "EXPORT",
            "format": format!("{format:?}").to_lowercase(),
            "recording": a.recording.display().to_string(),
            "files": files.len(),
            "exposures": eos.len(),
            "exported": exported,
            "skipped_degraded": eos.len() - exported,
            "out": to_file.map(Path::display).map(|d| d.to_string()),
            "targets": data.targets.len(),
            "surface": data.surface.is_some(),
        });
        if to_file.is_some() {
            podd::outln!("{summary}")?;
        } else {
            podd::errln!("{summary}");
        }
    } else {
        podd::errln!(
            "podctl export: {exported} of {} exposures ({} degraded {}) from {} file(s) as {format:?} to {dest}",
            eos.len(),
            degraded,
            if a.include_degraded { "included" } else { "skipped" },
            files.len()
        );
    }
    Ok(())
}

/// `--format klv|ts`: the ST 0601 packets rebuilt from the recording's EOs and configuration.
fn run_klv(a: &ExportArgs, format: Format, files: usize) -> anyhow::Result<()> {
    let src = export::klv::KlvSource::from_recording(&a.recording)
        .with_context(|| format!("reading {}", a.recording.display()))?;
    let packets = src.packets(a.include_degraded);
    anyhow::ensure!(!packets.is_empty(), "no exposures to export");
    use podd::klv::ts::Carriage;
    let bytes = match format {
        Format::Ts => export::klv::ts_bytes(&packets, Carriage::Async),
        Format::TsSync => export::klv::ts_bytes(&packets, Carriage::Sync),
        _ => export::klv::klv_bytes(&packets),
    };
    let to_file = a.out.as_deref().filter(|p| p.as_os_str() != "-");
    match to_file {
        Some(p) => std::fs::write(p, &bytes).with_context(|| format!("writing {}", p.display()))?,
        None => podd::stdio::write_out(&bytes)?,
    }
    let degraded = src.eos.iter().filter(|e| e.flags.degraded).count();
    if a.json && to_file.is_some() {
        let summary = serde_json::json!({
            "class": "EXPORT",
            "format": format!("{format:?}").to_lowercase(),
            "recording": a.recording.display().to_string(),
            "files": files,
            "exposures": src.eos.len(),
            "exported": packets.len(),
            "skipped_degraded": src.eos.len() - packets.len(),
            "bytes": bytes.len(),
            "out": to_file.map(Path::display).map(|d| d.to_string()),
        });
        podd::outln!("{summary}")?;
    } else {
        let dest =
            to_file.map_or_else(|| "standard output".to_string(), |p| p.display().to_string());
        podd::errln!(
            "podctl export: {} of {} exposures ({degraded} degraded {}) from {files} file(s) as {format:?} ({} bytes) to {dest}",
            packets.len(),
            src.eos.len(),
            if a.include_degraded { "included" } else { "skipped" },
            bytes.len()
        );
    }
    Ok(())
}
