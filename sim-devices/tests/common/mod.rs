//! Shared test helpers: scenario tweaks and a minimal CSV reader for podsim's outputs.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;

use podsim::scenario::Scenario;

/// A parsed CSV: header → column index, rows of strings.
pub(crate) struct Csv {
    pub(crate) cols: HashMap<String, usize>,
    pub(crate) rows: Vec<Vec<String>>,
}

impl Csv {
    pub(crate) fn read(path: &Path) -> Csv {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let cols = lines
            .next()
            .expect("header")
            .split(',')
            .enumerate()
            .map(|(i, c)| (c.to_string(), i))
            .collect();
        let rows = lines.map(|l| l.split(',').map(String::from).collect()).collect();
        Csv { cols, rows }
    }
    pub(crate) fn f64(&self, row: &[String], col: &str) -> f64 {
        row[self.cols[col]].parse().unwrap_or_else(|_| panic!("{col}: {:?}", row[self.cols[col]]))
    }
    pub(crate) fn i64(&self, row: &[String], col: &str) -> i64 {
        row[self.cols[col]].parse().unwrap_or_else(|_| panic!("{col}: {:?}", row[self.cols[col]]))
    }
    pub(crate) fn str<'a>(&self, row: &'a [String], col: &str) -> &'a str {
        &row[self.cols[col]]
    }
}

pub(crate) fn builtin(name: &str) -> Scenario {
    Scenario::load(name).expect("built-in scenario loads")
}

/// Sample mean and standard deviation, and the lag-1 autocorrelation.
pub(crate) fn stats(x: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / n;
    let c1 = x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt(), c1 / v)
}
