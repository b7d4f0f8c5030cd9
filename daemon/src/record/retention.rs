//! `recording.keep_bytes` / `recording.keep_age_s`: which recording files to delete.
//!
//! Retention counts bytes on disk and time, never files: every reload that changes the engine
//! starts a new recording, so a file count would let a burst of reloads prune real data away.
//!
//! A later file of a rotated recording is reproducible only with every file before it (see
//! [`super::replay::chain_for`]): fusion state carries across rotations. So files are deleted a
//! whole recording (one recorder run) at a time, oldest run first, and never the run being
//! written. A single run larger than `keep_bytes` is therefore kept whole — bounded by its
//! length, not by `keep_bytes` — and [`Plan::over_by_bytes`] says by how much, so the daemon
//! can warn.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::replay::run_and_index;

/// One recorder file as found in the folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileInfo {
    /// Its path.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Its last modification, Unix seconds.
    pub modified_unix_s: i64,
}

/// What to keep (0 = no limit).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Limits {
    /// Keep at most this many bytes of recordings.
    pub keep_bytes: u64,
    /// Delete recordings whose last file was last written longer ago than this, s.
    pub keep_age_s: u64,
}

/// What [`plan`] decided.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Plan {
    /// Files to delete (whole runs, oldest first).
    pub delete: Vec<PathBuf>,
    /// Bytes that remain beyond `keep_bytes` because deleting them would cut a run or delete
    /// the one being written.
    pub over_by_bytes: u64,
}

/// Plans the deletion among `files` (the recorder files of one folder, any order) at Unix time
/// `now_unix_s`: whole runs only, oldest first (run names carry their start time), never the
/// run of `current` (the file being written). A run goes when the folder holds more than
/// `keep_bytes`, or when its newest file is older than `keep_age_s`.
pub fn plan(files: &[FileInfo], limits: Limits, now_unix_s: i64, current: Option<&Path>) -> Plan {
    // run → its files; names that are not `<run>-<N>.mcap` are runs of their own.
    let mut runs: BTreeMap<String, Vec<&FileInfo>> = BTreeMap::new();
    for f in files {
        let run = run_and_index(&f.path).map_or_else(|| f.path.display().to_string(), |(r, _)| r);
        runs.entry(run).or_default().push(f);
    }
    let current_run = current.and_then(run_and_index).map(|(r, _)| r);
    let mut total: u64 = files.iter().map(|f| f.bytes).sum();
    let mut delete = Vec::new();
    for (run, mut run_files) in runs {
        if current_run.as_deref() == Some(run.as_str()) {
            continue;
        }
        let over_bytes = limits.keep_bytes > 0 && total > limits.keep_bytes;
        let newest = run_files.iter().map(|f| f.modified_unix_s).max().unwrap_or(now_unix_s);
        let too_old = limits.keep_age_s > 0
            && now_unix_s.saturating_sub(newest)
                > i64::try_from(limits.keep_age_s).unwrap_or(i64::MAX);
        if !(over_bytes || too_old) {
            continue;
        }
        total -= run_files.iter().map(|f| f.bytes).sum::<u64>();
        run_files.sort_by_key(|f| run_and_index(&f.path).map_or(0, |(_, i)| i));
        delete.extend(run_files.into_iter().map(|f| f.path.clone()));
    }
    let over_by_bytes =
        if limits.keep_bytes > 0 { total.saturating_sub(limits.keep_bytes) } else { 0 };
    Plan { delete, over_by_bytes }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(s: &str, bytes: u64, modified_unix_s: i64) -> FileInfo {
        FileInfo { path: PathBuf::from(format!("/rec/{s}.mcap")), bytes, modified_unix_s }
    }

    fn p(s: &str) -> PathBuf {
        PathBuf::from(format!("/rec/{s}.mcap"))
    }

    #[test]
    fn whole_old_runs_go_first_and_the_current_run_stays_whole() {
        let files = vec![
            f("podd-20261220T100000-0", 100, 1000),
            f("podd-20261220T100000-1", 100, 1100),
            f("podd-20261221T090000-0", 100, 2000),
            f("podd-20261221T090000-1", 100, 2100),
            f("podd-20261221T090000-2", 100, 2200),
            f("podd-20261221T090000-10", 100, 2300),
        ];
        let current = p("podd-20261221T090000-10");
        let bytes = |keep_bytes| Limits { keep_bytes, keep_age_s: 0 };
        // Keep 400 bytes: the old run (200) goes; the current run (400) stays.
        let got = plan(&files, bytes(400), 2300, Some(&current));
        assert_eq!(got.delete, vec![p("podd-20261220T100000-0"), p("podd-20261220T100000-1")]);
        assert_eq!(got.over_by_bytes, 0);
        // Keep 200: the current run is never cut, even beyond the limit.
        let got = plan(&files, bytes(200), 2300, Some(&current));
        assert_eq!(got.delete.len(), 2);
        assert_eq!(got.over_by_bytes, 200);
        // A finished run is not cut either: deleted whole or not at all.
        let got = plan(&files, bytes(500), 2300, None);
        assert_eq!(got.delete, vec![p("podd-20261220T100000-0"), p("podd-20261220T100000-1")]);
        assert_eq!(plan(&files, bytes(600), 2300, None), Plan::default());
        assert_eq!(plan(&files, Limits::default(), 2300, None), Plan::default());
    }

    #[test]
    fn many_small_recordings_do_not_push_out_a_large_one() {
        // One real recording of 1000 bytes, then 20 tiny ones (reloads): a byte limit that
        // holds them all deletes nothing, whatever their number.
        let mut files = vec![f("podd-20261220T100000-0", 1000, 1000)];
        for k in 0..20 {
            files.push(f(&format!("podd-20261220T1001{k:02}-0"), 10, 1100 + k));
        }
        let limits = Limits { keep_bytes: 1200, keep_age_s: 0 };
        assert_eq!(
            plan(&files, limits, 1200, files.last().map(|x| x.path.as_path())).delete,
            Vec::<PathBuf>::new()
        );
    }

    #[test]
    fn runs_older_than_the_age_limit_go() {
        let files = vec![
            f("podd-20261220T100000-0", 100, 1000),
            f("podd-20261220T100000-1", 100, 6000), // the run's newest file is recent
            f("podd-20261221T090000-0", 100, 2000),
            f("podd-20261222T090000-0", 100, 9000),
        ];
        let limits = Limits { keep_bytes: 0, keep_age_s: 3600 };
        let got = plan(&files, limits, 9000, None);
        assert_eq!(got.delete, vec![p("podd-20261221T090000-0")]);
        // The current run is kept at any age.
        let cur = p("podd-20261221T090000-0");
        assert_eq!(plan(&files, limits, 9000, Some(&cur)).delete, Vec::<PathBuf>::new());
    }
}
