//! What-if limits: the largest payload and the highest mean wind speed for which a route stays
//! `go`, by a bracketed secant search on the decision's margin.
//!
//! Every evaluation flies the route's Monte Carlo with the same seed, so run `i` draws the same
//! random numbers at every payload or wind speed (common random numbers): the verdict changes
//! with the value searched, not with the noise of a fresh sample, and the search is
//! reproducible. A verdict of `uncertain` counts as not `go`.
//!
//! The margin (how far the deciding statistic is on the `go` side of its limit) is smooth in the
//! value searched, so a secant through the bracket's ends lands near the change of verdict; the
//! search looks half a tolerance to either side of it and usually closes the bracket in two or
//! three Monte Carlos where bisection needs one per halving. Both ends of the answer's bracket
//! are evaluated verdicts, as with bisection, and bisection takes over whenever the secant
//! steps could otherwise exceed [`Search::max_evaluations`].

/// Secant steps a search may spend beyond what bisection alone needs (a step that does not halve
/// the bracket); the budget is bisection's plus these.
pub const EXTRA_EVALUATIONS: usize = 2;

/// One limit's search: from the request's own value (known `go`) up to `to`, until the bracket
/// is at most `tolerance` wide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Search {
    pub from: f64,
    pub to: f64,
    pub tolerance: f64,
}

/// Halvings that take a bracket of `width` to at most `tolerance`.
fn halvings(width: f64, tolerance: f64) -> usize {
    if width <= tolerance {
        0
    } else {
        (width / tolerance).log2().ceil() as usize
    }
}

impl Search {
    /// Most Monte Carlos the search flies: `to` first, then what bisection of `to - from` down to
    /// the tolerance needs, plus [`EXTRA_EVALUATIONS`]. What the request's budget is checked
    /// against.
    pub fn max_evaluations(&self) -> usize {
        match halvings(self.to - self.from, self.tolerance) {
            0 => 1,
            n => 1 + n + EXTRA_EVALUATIONS,
        }
    }

    /// What plain bisection flies when it finds the limit inside the range (the baseline the
    /// benches compare with).
    pub fn bisection_evaluations(&self) -> usize {
        1 + halvings(self.to - self.from, self.tolerance)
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

/// One evaluation of the route at a value: its verdict, and the margin that decided it, in any
/// unit about linear in the value (positive or zero on the `go` side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    pub go: bool,
    pub margin: f64,
}

impl Probe {
    /// The margin, on the side of zero the verdict says (a rounding at the limit cannot send
    /// the secant the wrong way).
    fn signed_margin(&self) -> f64 {
        if self.go {
            self.margin.max(0.0)
        } else {
            self.margin.min(-f64::MIN_POSITIVE)
        }
    }
}

/// Searches the largest `go` value of `search`, `at_from` being the request's own evaluation
/// (no Monte Carlo is flown again for it). Assumes one change from `go` to not `go` over the
/// range (more payload or wind only costs energy); where the verdict flips more than once, the
/// answer is one of its changes, bracketed as stated.
pub fn find_limit<E>(
    search: &Search,
    at_from: Probe,
    mut probe: impl FnMut(f64) -> Result<Probe, E>,
) -> Result<SearchResult, E> {
    if !at_from.go {
        return Ok(SearchResult {
            value: None,
            bracket: (search.from, search.from),
            evaluations: 0,
            end: SearchEnd::NotGoAsRequested,
        });
    }
    let top = probe(search.to)?;
    if top.go {
        return Ok(SearchResult {
            value: Some(search.to),
            bracket: (search.to, search.to),
            evaluations: 1,
            end: SearchEnd::GoAtSearchMax,
        });
    }
    let tol = search.tolerance;
    let budget = search.max_evaluations();
    let (mut lo, mut hi) = (
        (search.from, at_from.signed_margin()),
        (search.to, top.signed_margin()),
    );
    let mut evaluations = 1;
    while hi.0 - lo.0 > tol {
        // A secant step only while bisection could still finish within the budget after it.
        let mid = 0.5 * (lo.0 + hi.0);
        let x = Some(secant_look(lo, hi, tol))
            .filter(|_| budget.saturating_sub(evaluations) > halvings(hi.0 - lo.0, tol))
            .filter(|x| lo.0 < *x && *x < hi.0)
            .unwrap_or(mid);
        if !(lo.0 < x && x < hi.0) {
            break; // no float between them: as narrow as it gets
        }
        evaluations += 1;
        let p = probe(x)?;
        if p.go {
            lo = (x, p.signed_margin());
        } else {
            hi = (x, p.signed_margin());
        }
    }
    Ok(SearchResult {
        value: Some(lo.0),
        bracket: (lo.0, hi.0),
        evaluations,
        end: SearchEnd::Found,
    })
}

/// Where to look next in the bracket `(value, margin)` `lo` (`go`) to `hi` (not `go`), more than
/// `tol` wide: half a tolerance past the secant's estimate of the change, towards the end that
/// is farther from it, so that a good estimate closes the bracket with one look on each side.
/// Inside the bracket but for rounding: the farther end is more than half the bracket, so more
/// than half a tolerance, away.
fn secant_look(lo: (f64, f64), hi: (f64, f64), tol: f64) -> f64 {
    let estimate = lo.0 + lo.1 * (hi.0 - lo.0) / (lo.1 - hi.1);
    // A hair under half, so that two looks around a good estimate are within the tolerance
    // after rounding.
    let half = 0.5 * tol * (1.0 - 1e-9);
    if estimate - lo.0 > hi.0 - estimate {
        estimate - half
    } else {
        estimate + half
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::convert::Infallible;

    /// A margin `shape(t) - shape(x)`: `go` up to `t`.
    fn margin_of(
        t: f64,
        shape: impl Fn(f64) -> f64,
    ) -> impl FnMut(f64) -> Result<Probe, Infallible> {
        move |x| {
            Ok(Probe {
                go: x <= t,
                margin: shape(t) - shape(x),
            })
        }
    }

    /// Runs a search over margins of `shape` for thresholds anywhere in the range: each found
    /// within the tolerance, within the budget; returns the most evaluations one took.
    fn search_every_threshold(s: &Search, shape: impl Fn(f64) -> f64 + Copy) -> usize {
        let mut most = 0;
        for k in 1..200 {
            let t = s.from + (s.to - s.from) * k as f64 / 200.0 - 1e-6;
            let mut calls = 0;
            let mut m = margin_of(t, shape);
            let at_from = m(s.from).unwrap();
            let r = find_limit(s, at_from, |x| {
                calls += 1;
                m(x)
            })
            .unwrap();
            assert_eq!(r.end, SearchEnd::Found);
            let (lo, hi) = r.bracket;
            assert!(lo <= t && t < hi && hi - lo <= s.tolerance, "{t}: {r:?}");
            assert_eq!(r.value, Some(lo));
            assert_eq!(r.evaluations, calls);
            assert!(calls <= s.max_evaluations(), "{t}: {calls} calls");
            most = most.max(calls);
        }
        most
    }

    /// A margin linear in the value: the secant's first estimate is exact, and two looks past it
    /// close the bracket (three Monte Carlos with the one at the top; bisection needs seven).
    #[test]
    fn a_linear_margin_is_bracketed_in_three_evaluations() {
        let s = Search {
            from: 0.5,
            to: 2.5,
            tolerance: 0.05,
        };
        assert_eq!(s.bisection_evaluations(), 1 + 6); // 2.0 / 0.05 = 40 -> 6 halvings
        assert_eq!(s.max_evaluations(), 1 + 6 + EXTRA_EVALUATIONS);
        assert_eq!(search_every_threshold(&s, |x| 3.0 * x), 3);
    }

    /// Margins the secant models badly (steep, flat, a step, no slope information at all)
    /// still end within the tolerance and the budget: bisection takes over.
    #[test]
    fn awkward_margins_still_end_within_the_tolerance_and_the_budget() {
        let s = Search {
            from: 5.0,
            to: 20.0,
            tolerance: 0.25,
        };
        let shapes: [fn(f64) -> f64; 4] = [
            |x| (x - 5.0).powi(4),
            |x| (x / 4.0).exp(),
            |x| if x < 12.0 { 0.0 } else { 100.0 + x },
            |x| x.sqrt(),
        ];
        for shape in shapes {
            search_every_threshold(&s, shape);
        }
    }

    #[test]
    fn the_ends_of_the_range_are_reported_as_such() {
        let s = Search {
            from: 0.0,
            to: 10.0,
            tolerance: 0.25,
        };
        let go = Probe {
            go: true,
            margin: 1.0,
        };
        let beyond = find_limit(&s, go, margin_of(11.0, |x| x)).unwrap();
        assert_eq!(beyond.end, SearchEnd::GoAtSearchMax);
        assert_eq!((beyond.value, beyond.evaluations), (Some(10.0), 1));
        let not_go = Probe {
            go: false,
            margin: -1.0,
        };
        let none = find_limit(&s, not_go, |_| -> Result<Probe, Infallible> {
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
        let r = find_limit(&narrow, go, margin_of(1.05, |x| x)).unwrap();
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
