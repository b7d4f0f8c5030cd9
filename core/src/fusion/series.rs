//! Time-indexed buffers of samples, one per input stream, and the bracket query fusion needs.
//!
//! Samples are kept in GPS-time order (late arrivals are inserted in place, exact duplicates
//! dropped) up to a capacity; old ones fall off the front. [`TimeSeries::bracket`] answers "what
//! surrounds time t": two samples either side (interpolation), or the nearest one and how far t
//! lies beyond it (extrapolation, which the caller accepts only up to its configured limit), or
//! that the series cannot answer yet because t is newer than everything received (wait).

use std::collections::VecDeque;

/// A sample with its GPS time.
pub trait Timed {
    /// GPS time of the sample, ns.
    fn gps_ns(&self) -> i64;
}

/// Where `t` falls relative to a series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bracket<'a, T> {
    /// `before.gps_ns() <= t <= after.gps_ns()`.
    Between {
        /// Newest sample at or before t.
        before: &'a T,
        /// Oldest sample at or after t.
        after: &'a T,
    },
    /// t is outside the covered span by `gap_ns` (> 0) from `nearest` (older side or newer side).
    Outside {
        /// The sample closest to t.
        nearest: &'a T,
        /// Distance from that sample to t, ns.
        gap_ns: i64,
        /// Whether t is newer than every sample (more data may still come).
        newer: bool,
    },
    /// The series is empty.
    Empty,
}

/// An ordered, bounded buffer of samples.
#[derive(Debug, Clone)]
pub struct TimeSeries<T> {
    items: VecDeque<T>,
    capacity: usize,
    out_of_order: u64,
    duplicates: u64,
}

impl<T: Timed> TimeSeries<T> {
    /// An empty series keeping at most `capacity` samples.
    pub fn new(capacity: usize) -> Self {
        Self {
            items: VecDeque::with_capacity(capacity),
            capacity: capacity.max(2),
            out_of_order: 0,
            duplicates: 0,
        }
    }

    /// Insert a sample in time order. Returns false for an exact-time duplicate (dropped).
    pub fn push(&mut self, s: T) -> bool {
        let t = s.gps_ns();
        match self.items.back() {
            Some(b) if b.gps_ns() == t => {
                self.duplicates += 1;
                return false;
            }
            Some(b) if b.gps_ns() > t => {
                self.out_of_order += 1;
                let idx = self.items.partition_point(|x| x.gps_ns() < t);
                if self.items.get(idx).is_some_and(|x| x.gps_ns() == t) {
                    self.duplicates += 1;
                    return false;
                }
                self.items.insert(idx, s);
            }
            _ => self.items.push_back(s),
        }
        while self.items.len() > self.capacity {
            self.items.pop_front();
        }
        true
    }

    /// Samples that arrived out of time order (inserted in place).
    pub fn out_of_order(&self) -> u64 {
        self.out_of_order
    }

    /// Exact-time duplicates dropped.
    pub fn duplicates(&self) -> u64 {
        self.duplicates
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether the series is empty.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Newest sample.
    pub fn newest(&self) -> Option<&T> {
        self.items.back()
    }

    /// Oldest sample.
    pub fn oldest(&self) -> Option<&T> {
        self.items.front()
    }

    /// Where `t_ns` falls.
    pub fn bracket(&self, t_ns: i64) -> Bracket<'_, T> {
        let (Some(first), Some(last)) = (self.items.front(), self.items.back()) else {
            return Bracket::Empty;
        };
        if t_ns > last.gps_ns() {
            return Bracket::Outside { nearest: last, gap_ns: t_ns - last.gps_ns(), newer: true };
        }
        if t_ns < first.gps_ns() {
            return Bracket::Outside {
                nearest: first,
                gap_ns: first.gps_ns() - t_ns,
                newer: false,
            };
        }
        let idx = self.items.partition_point(|x| x.gps_ns() < t_ns);
        let after = &self.items[idx];
        if after.gps_ns() == t_ns {
            return Bracket::Between { before: after, after };
        }
        Bracket::Between { before: &self.items[idx - 1], after }
    }

    /// Up to `n` samples either side of `t_ns` (for higher-order interpolation), oldest first.
    pub fn window(&self, t_ns: i64, n: usize) -> impl Iterator<Item = &T> {
        let idx = self.items.partition_point(|x| x.gps_ns() < t_ns);
        let lo = idx.saturating_sub(n);
        let hi = (idx + n).min(self.items.len());
        self.items.range(lo..hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq)]
    struct S(i64);
    impl Timed for S {
        fn gps_ns(&self) -> i64 {
            self.0
        }
    }

    #[test]
    fn brackets() {
        let mut ts = TimeSeries::new(10);
        assert_eq!(ts.bracket(5), Bracket::Empty);
        for t in [10, 20, 30] {
            ts.push(S(t));
        }
        assert_eq!(ts.bracket(15), Bracket::Between { before: &S(10), after: &S(20) });
        assert_eq!(ts.bracket(20), Bracket::Between { before: &S(20), after: &S(20) });
        assert_eq!(ts.bracket(35), Bracket::Outside { nearest: &S(30), gap_ns: 5, newer: true });
        assert_eq!(ts.bracket(4), Bracket::Outside { nearest: &S(10), gap_ns: 6, newer: false });
    }

    #[test]
    fn order_duplicates_capacity() {
        let mut ts = TimeSeries::new(3);
        assert!(ts.push(S(10)));
        assert!(ts.push(S(30)));
        assert!(ts.push(S(20))); // late arrival, inserted in place
        assert!(!ts.push(S(20))); // duplicate
        assert!(!ts.push(S(30))); // duplicate at the back
        assert_eq!(ts.out_of_order(), 2);
        assert_eq!(ts.duplicates(), 2);
        ts.push(S(40));
        assert_eq!(ts.len(), 3);
        assert_eq!(ts.oldest(), Some(&S(20)));
        let w: Vec<_> = ts.window(35, 1).copied().collect();
        assert_eq!(w, vec![S(30), S(40)]);
    }
}
