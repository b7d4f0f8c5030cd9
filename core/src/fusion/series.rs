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

    /// Replace the sample at exactly `old_gps_ns` by `new` (a sample re-timed with a better
    /// clock), keeping the series in time order. Returns false when no sample is at that time
    /// (it fell off the front) or when `new` would land on another sample's exact time
    /// (the old one is then kept).
    pub fn retime(&mut self, old_gps_ns: i64, new: T) -> bool {
        let idx = self.items.partition_point(|x| x.gps_ns() < old_gps_ns);
        if self.items.get(idx).is_none_or(|x| x.gps_ns() != old_gps_ns) {
            return false;
        }
        let t = new.gps_ns();
        let prev_ok = idx == 0 || self.items[idx - 1].gps_ns() < t;
        let next_ok = self.items.get(idx + 1).is_none_or(|x| x.gps_ns() > t);
        if prev_ok && next_ok {
            self.items[idx] = new;
            return true;
        }
        // It moves past a neighbour: take it out and insert it where it now belongs.
        let Some(old) = self.items.remove(idx) else { return false };
        let to = self.items.partition_point(|x| x.gps_ns() < t);
        if self.items.get(to).is_some_and(|x| x.gps_ns() == t) {
            self.items.insert(idx, old);
            return false;
        }
        self.items.insert(to, new);
        true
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

    #[test]
    fn retime_keeps_the_order() {
        let mut ts = TimeSeries::new(10);
        for t in [10, 20, 30, 40] {
            ts.push(S(t));
        }
        assert!(ts.retime(20, S(22))); // stays between its neighbours
        assert!(ts.retime(30, S(5))); // moves to the front
        assert!(!ts.retime(30, S(50))); // no sample at 30 any more
        assert!(!ts.retime(22, S(40))); // would land on 40: kept
        let all: Vec<_> = ts.window(0, 10).copied().collect();
        assert_eq!(all, vec![S(5), S(10), S(22), S(40)]);
    }
}
