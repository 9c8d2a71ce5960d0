//! What-if limits: the largest payload and the highest mean wind speed for which a route stays
//! `go`, by bisection.
//!
//! Every evaluation flies the route's Monte Carlo with the same seed, so run `i` draws the same
//! random numbers at every payload or wind speed (common random numbers): the verdict changes
//! with the value searched, not with the noise of a fresh sample, and the search is
//! reproducible. A verdict of `uncertain` counts as not `go`.

/// One limit's search: from the request's own value (known `go`) up to `to`, until the bracket
/// is at most `tolerance` wide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Search {
    pub from: f64,
    pub to: f64,
    pub tolerance: f64,
}

impl Search {
    /// Most Monte Carlos the search flies: `to` first, then halvings of `to - from` down to the
    /// tolerance. What the request's budget is checked against.
    pub fn max_evaluations(&self) -> usize {
        let width = self.to - self.from;
        if width <= self.tolerance {
            1
        } else {
            1 + (width / self.tolerance).log2().ceil() as usize
        }
    }
}

/// The searches a route asked for.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WhatIfPlan {
    /// Payload, kg.
    pub payload_kg: Option<Search>,
    /// Mean inlet wind speed, m/s.
    pub wind_speed_mps: Option<Search>,
}

impl WhatIfPlan {
    /// Most Monte Carlos all the searches fly.
    pub fn max_evaluations(&self) -> usize {
        [self.payload_kg, self.wind_speed_mps]
            .iter()
            .flatten()
            .map(Search::max_evaluations)
            .sum()
    }
}

/// How a search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchEnd {
    /// The last `go` value and the first value that is not lie within the tolerance.
    Found,
    /// Still `go` at the top of the search range: the limit lies beyond it.
    GoAtSearchMax,
    /// Not `go` as requested: there is no margin to search.
    NotGoAsRequested,
}

/// A search's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchResult {
    /// Largest value found `go`; `None` when the request itself is not `go`.
    pub value: Option<f64>,
    /// Last `go` and first not-`go` value (equal at the top of the range).
    pub bracket: (f64, f64),
    pub evaluations: usize,
    pub end: SearchEnd,
}

/// Bisects `go` over `search`, `go(search.from)` being `go_at_from` (the request's own
/// verdict). Assumes one change from `go` to not `go` over the range (more payload or wind
/// only costs energy); where the verdict flips more than once, the answer is one of its
/// changes, bracketed as stated.
pub fn bisect<E>(
    search: &Search,
    go_at_from: bool,
    mut go: impl FnMut(f64) -> Result<bool, E>,
) -> Result<SearchResult, E> {
    if !go_at_from {
        return Ok(SearchResult {
            value: None,
            bracket: (search.from, search.from),
            evaluations: 0,
            end: SearchEnd::NotGoAsRequested,
        });
    }
    if go(search.to)? {
        return Ok(SearchResult {
            value: Some(search.to),
            bracket: (search.to, search.to),
            evaluations: 1,
            end: SearchEnd::GoAtSearchMax,
        });
    }
    let (mut lo, mut hi, mut evaluations) = (search.from, search.to, 1);
    while hi - lo > search.tolerance {
        let mid = 0.5 * (lo + hi);
        if !(lo < mid && mid < hi) {
            break; // no float between them: as narrow as it gets
        }
        evaluations += 1;
        if go(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(SearchResult {
        value: Some(lo),
        bracket: (lo, hi),
        evaluations,
        end: SearchEnd::Found,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::convert::Infallible;

    fn threshold(t: f64) -> impl FnMut(f64) -> Result<bool, Infallible> {
        move |x| Ok(x <= t)
    }

    /// A step at a known value: found within the tolerance, in at most the stated evaluations,
    /// for thresholds anywhere in the range.
    #[test]
    fn bisection_brackets_a_known_threshold_within_the_tolerance() {
        let s = Search {
            from: 0.5,
            to: 2.5,
            tolerance: 0.05,
        };
        assert_eq!(s.max_evaluations(), 1 + 6); // 2.0 / 0.05 = 40 -> 6 halvings
        for k in 1..200 {
            let t = 0.5 + 2.0 * k as f64 / 200.0 - 1e-6;
            let mut calls = 0;
            let r = bisect(&s, true, |x| {
                calls += 1;
                threshold(t)(x)
            })
            .unwrap();
            assert_eq!(r.end, SearchEnd::Found);
            let (lo, hi) = r.bracket;
            assert!(lo <= t && t < hi && hi - lo <= s.tolerance, "{t}: {r:?}");
            assert_eq!(r.value, Some(lo));
            assert_eq!(r.evaluations, calls);
            assert!(calls <= s.max_evaluations());
        }
    }

    #[test]
    fn the_ends_of_the_range_are_reported_as_such() {
        let s = Search {
            from: 0.0,
            to: 10.0,
            tolerance: 0.25,
        };
        let beyond = bisect(&s, true, threshold(11.0)).unwrap();
        assert_eq!(beyond.end, SearchEnd::GoAtSearchMax);
        assert_eq!((beyond.value, beyond.evaluations), (Some(10.0), 1));
        let none = bisect(&s, false, |_| -> Result<bool, Infallible> {
            panic!("not evaluated")
        })
        .unwrap();
        assert_eq!(none.end, SearchEnd::NotGoAsRequested);
        assert_eq!((none.value, none.evaluations), (None, 0));
        // A range narrower than the tolerance: one look at its top.
        let narrow = Search {
            from: 1.0,
            to: 1.1,
            tolerance: 0.25,
        };
        assert_eq!(narrow.max_evaluations(), 1);
        let r = bisect(&narrow, true, threshold(1.05)).unwrap();
        assert_eq!((r.bracket, r.evaluations), ((1.0, 1.1), 1));
    }

    /// The payload the thrust check allows is the largest the vehicle validates.
    #[test]
    fn the_heaviest_payload_is_the_one_validation_allows() {
        let v = crate::vehicle::VehicleParams::default();
        let max = v.max_payload_kg();
        assert!((2.4..2.5).contains(&max), "{max} kg");
        assert!(v.validate(max - 1e-9).is_ok());
        assert!(v.validate(max + 1e-6).is_err());
    }
}
