//! `recording.keep_files`: which recording files to delete so that at most `keep` remain.
//!
//! A later file of a rotated recording is reproducible only with every file before it (see
//! [`super::replay::chain_for`]): fusion state carries across rotations. So files are deleted a
//! whole recording (one recorder run) at a time, oldest run first, and never the run being
//! written. A single run longer than `keep` files is therefore kept whole — bounded by the
//! recorder's rotation settings and the run's length, not by `keep` — and [`Plan::over_by`]
//! says by how much, so the daemon can warn.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::replay::run_and_index;

/// What [`plan`] decided.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Plan {
    /// Files to delete (whole runs, oldest first).
    pub delete: Vec<PathBuf>,
    /// Files that remain beyond `keep` because deleting them would cut a run.
    pub over_by: usize,
}

/// Plans the deletion among `files` (the recorder files of one folder, any order) so that at
/// most `keep` remain, deleting whole runs only, oldest first (run names carry their start
/// time), never the run of `current` (the file being written). `keep` 0 keeps everything.
pub fn plan(files: &[PathBuf], keep: usize, current: Option<&Path>) -> Plan {
    if keep == 0 {
        return Plan::default();
    }
    // run → its files; names that are not `<run>-<N>.mcap` are runs of their own.
    let mut runs: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for f in files {
        let run = run_and_index(f).map_or_else(|| f.display().to_string(), |(r, _)| r);
        runs.entry(run).or_default().push(f.clone());
    }
    let current_run = current.and_then(run_and_index).map(|(r, _)| r);
    let mut remaining = files.len();
    let mut delete = Vec::new();
    for (run, mut run_files) in runs {
        if remaining <= keep {
            break;
        }
        if current_run.as_deref() == Some(run.as_str()) {
            continue;
        }
        remaining -= run_files.len();
        run_files.sort_by_key(|f| run_and_index(f).map_or(0, |(_, i)| i));
        delete.extend(run_files);
    }
    Plan { delete, over_by: remaining.saturating_sub(keep) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> PathBuf {
        PathBuf::from(format!("/rec/{s}.mcap"))
    }

    #[test]
    fn whole_old_runs_go_first_and_the_current_run_stays_whole() {
        let files: Vec<PathBuf> = [
            "podd-20261220T100000-0",
            "podd-20261220T100000-1",
            "podd-20261221T090000-0",
            "podd-20261221T090000-1",
            "podd-20261221T090000-2",
            "podd-20261221T090000-10",
        ]
        .map(p)
        .to_vec();
        let current = p("podd-20261221T090000-10");
        // Keep 4: the old run (2 files) goes; the current run (4 files) stays.
        let got = plan(&files, 4, Some(&current));
        assert_eq!(got.delete, vec![p("podd-20261220T100000-0"), p("podd-20261220T100000-1")]);
        assert_eq!(got.over_by, 0);
        // Keep 2: the current run is never cut, even beyond the limit.
        let got = plan(&files, 2, Some(&current));
        assert_eq!(got.delete.len(), 2);
        assert_eq!(got.over_by, 2);
        // A finished run is not cut either: deleting it whole or not at all.
        let got = plan(&files, 5, None);
        assert_eq!(got.delete, vec![p("podd-20261220T100000-0"), p("podd-20261220T100000-1")]);
        assert_eq!(plan(&files, 6, None), Plan::default());
        assert_eq!(plan(&files, 0, None), Plan::default());
    }
}
