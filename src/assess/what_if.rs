//! What-if limits: the largest payload and the highest mean wind speed for which a route stays
//! `go`, by a bracketed secant search on the decision's margin, aimed by cheap scouts.
//!
//! Every evaluation flies the route's Monte Carlo with the same seed, so run `i` draws the same
//! random numbers at every payload or wind speed (common random numbers): the verdict changes
//! with the value searched, not with the noise of a fresh sample, and the search is
//! reproducible. A verdict of `uncertain` counts as not `go`.
//!
//! The margin (how far the deciding statistic is on the `go` side of its limit) is smooth in the
//! value searched. Scouts (a [`Fidelity::Scout`] evaluation flies only a prefix of the runs, the
//! same random numbers) sketch it: one at the top of the range, then [`SCOUT_STEPS`] where the
//! sketch crosses zero, their margins shifted by the difference between the full and the scout
//! margin at the request's own value (both known without a new Monte Carlo). Full evaluations
//! look half a tolerance past the sketch's crossing until one comes out not `go`, then a secant
//! through the full bracket's ends aims the next look; a margin linear in the value closes in
//! two. Without scouts the first full look is at the top of the range. Both ends of the
//! answer's bracket are always full verdicts, as with bisection, and bisection takes over
//! whenever the aimed looks could otherwise exceed [`Search::max_evaluations`].

/// Secant steps a search may spend beyond what bisection alone needs (a step that does not halve
/// the bracket); the budget is bisection's plus these.
pub const EXTRA_EVALUATIONS: usize = 2;

/// Scout evaluations after the one at the top of the range.
pub const SCOUT_STEPS: usize = 1;

/// How much of the route an evaluation flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fidelity {
    /// A prefix of the runs: aims the search, decides nothing.
    Scout,
    /// All of the route's runs: a verdict the answer may rest on.
    Full,
}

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

    /// Most scout evaluations the search flies (none for a range within the tolerance).
    pub fn max_scouts(&self) -> usize {
        match halvings(self.to - self.from, self.tolerance) {
            0 => 0,
            _ => 1 + SCOUT_STEPS,
        }
    }

    /// Full evaluations the search takes where the margin is about linear in the value, as it
    /// is for payload and wind speed (energy is smooth in both): with scouts, one look past
    /// their crossing and one secant step; without, the top of the range first
    /// (`scouts_aim_the_full_looks`). What a request's expected cost counts; its budget counts
    /// [`Self::max_evaluations`].
    pub fn typical_evaluations(&self, scouted: bool) -> usize {
        match halvings(self.to - self.from, self.tolerance) {
            0 => 1,
            _ if scouted => 2,
            _ => 3,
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

impl WhatIfPlan {
    /// Full evaluations all the searches typically fly ([`Search::typical_evaluations`]).
    pub fn typical_evaluations(&self, scouted: bool) -> usize {
        [self.payload_kg, self.wind_speed_mps]
            .iter()
            .flatten()
            .map(|s| s.typical_evaluations(scouted))
            .sum()
    }

    /// Most scout evaluations all the searches fly.
    pub fn max_scouts(&self) -> usize {
        [self.payload_kg, self.wind_speed_mps]
            .iter()
            .flatten()
            .map(Search::max_scouts)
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
    /// Full evaluations.
    pub evaluations: usize,
    /// Scout evaluations.
    pub scouts: usize,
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
/// (no Monte Carlo is flown again for it) and `scout_at_from` its scout, the same evaluation on
/// the scouts' prefix of its runs (`None`: the search flies no scouts). Assumes one change from
/// `go` to not `go` over the range (more payload or wind only costs energy); where the verdict
/// flips more than once, the answer is one of its changes, bracketed as stated.
pub fn find_limit<E>(
    search: &Search,
    at_from: Probe,
    scout_at_from: Option<Probe>,
    mut probe: impl FnMut(f64, Fidelity) -> Result<Probe, E>,
) -> Result<SearchResult, E> {
    if !at_from.go {
        return Ok(SearchResult {
            value: None,
            bracket: (search.from, search.from),
            evaluations: 0,
            scouts: 0,
            end: SearchEnd::NotGoAsRequested,
        });
    }
    let tol = search.tolerance;
    let mut lo = (search.from, at_from.signed_margin());
    let model = match scout_at_from {
        Some(s) if halvings(search.to - search.from, tol) > 0 => {
            scout_model(search, lo, at_from.margin - s.margin, |x| {
                probe(x, Fidelity::Scout)
            })?
        }
        _ => Vec::new(),
    };
    let half = 0.5 * tol * (1.0 - 1e-9);
    let budget = search.max_evaluations();
    let mut hi: Option<(f64, f64)> = None;
    // The full `go` evaluation before `lo`.
    let mut below: Option<(f64, f64)> = None;
    let mut evaluations = 0;
    loop {
        let x = match hi {
            Some(hi) if hi.0 - lo.0 <= tol => break,
            Some(hi) => {
                // A secant step only while bisection could still finish within the budget.
                let mid = 0.5 * (lo.0 + hi.0);
                let x = Some(secant_look(lo, hi, tol))
                    .filter(|_| budget.saturating_sub(evaluations) > halvings(hi.0 - lo.0, tol))
                    .filter(|x| lo.0 < *x && *x < hi.0)
                    .unwrap_or(mid);
                if !(lo.0 < x && x < hi.0) {
                    break; // no float between them: as narrow as it gets
                }
                x
            }
            // Half a tolerance past the estimate, to find a not-`go` end, while the top of the
            // range and a bisection from here would still fit in the budget. The estimate is the
            // scouts', or, once a look came out `go` short of it, the farther of theirs and the
            // line through the last two full `go` evaluations (a margin that bends down, which
            // pulls the scouts' secant short, pushes that line long).
            None => crossing(lo, &model)
                .into_iter()
                .chain(below.and_then(|b| extrapolate(b, lo)))
                .reduce(f64::max)
                .map(|e| e + half)
                .filter(|x| lo.0 < *x && *x < search.to)
                .filter(|_| {
                    budget.saturating_sub(evaluations) > 1 + halvings(search.to - lo.0, tol)
                })
                .unwrap_or(search.to),
        };
        evaluations += 1;
        let p = probe(x, Fidelity::Full)?;
        if p.go && x == search.to {
            return Ok(SearchResult {
                value: Some(search.to),
                bracket: (search.to, search.to),
                evaluations,
                scouts: model.len(),
                end: SearchEnd::GoAtSearchMax,
            });
        }
        if p.go {
            below = Some(lo);
            lo = (x, p.signed_margin());
        } else {
            hi = Some((x, p.signed_margin()));
        }
    }
    let hi = hi.expect("the loop ends only with a not-go end");
    Ok(SearchResult {
        value: Some(lo.0),
        bracket: (lo.0, hi.0),
        evaluations,
        scouts: model.len(),
        end: SearchEnd::Found,
    })
}

/// The scouts' view of the margin, `(value, margin)` by value: the top of the range, then
/// [`SCOUT_STEPS`] looks where the margin through `from` (the full evaluation's) and the
/// scouts so far crosses zero. A scout's margin is shifted by `offset`, what the full
/// evaluation adds at the request's own value (a prefix of the runs has a wider interval and
/// its own tail). Scouts stop at the first that is still on the `go` side at the top.
fn scout_model<E>(
    search: &Search,
    from: (f64, f64),
    offset: f64,
    mut scout: impl FnMut(f64) -> Result<Probe, E>,
) -> Result<Vec<(f64, f64)>, E> {
    let mut model = vec![(search.to, scout(search.to)?.margin + offset)];
    for _ in 0..SCOUT_STEPS {
        let Some(x) = crossing(from, &model).filter(|x| from.0 < *x && *x < search.to) else {
            break;
        };
        let m = scout(x)?.margin + offset;
        let at = model.partition_point(|p| p.0 < x);
        model.insert(at, (x, m));
    }
    Ok(model)
}

/// Where the margin crosses zero above `lo` (a full `go` evaluation), by the secant through the
/// nearest model points on either side of the crossing: the last `go`-side point above `lo`
/// before the first point above `lo` on the other side, and that point. `None` when the model
/// has no point on the other side above `lo`.
fn crossing(lo: (f64, f64), model: &[(f64, f64)]) -> Option<f64> {
    let above = model.iter().filter(|p| p.0 > lo.0);
    let first_short = above.clone().position(|p| p.1 < 0.0)?;
    let hi = above.clone().nth(first_short)?;
    let near = above.take(first_short).last().copied().unwrap_or(lo);
    let near = (near.0, near.1.max(0.0));
    Some(near.0 + near.1 * (hi.0 - near.0) / (near.1 - hi.1))
}

/// Where the line through two full `go` evaluations `(value, margin)`, `a` below `b`, reaches
/// zero margin; `None` unless the margin falls from `a` to `b`.
fn extrapolate(a: (f64, f64), b: (f64, f64)) -> Option<f64> {
    (a.1 > b.1).then(|| b.0 + b.1 * (b.0 - a.0) / (a.1 - b.1))
}

/// Where to look next in the bracket `(value, margin)` `lo` (`go`) to `hi` (not `go`), more than
/// `tol` wide: half a tolerance past the secant's estimate of the change, towards the end that
/// is farther from it, so that a good estimate closes the bracket with one look on each side;
/// or, where the estimate lies within a tolerance of the nearer end, a tolerance from that end,
/// which closes the bracket at once if the estimate is right. Inside the bracket but for
/// rounding: the farther end is more than half the bracket, so more than half a tolerance, away.
fn secant_look(lo: (f64, f64), hi: (f64, f64), tol: f64) -> f64 {
    let estimate = lo.0 + lo.1 * (hi.0 - lo.0) / (lo.1 - hi.1);
    // A hair under half, so that two looks around a good estimate are within the tolerance
    // after rounding.
    let tol = tol * (1.0 - 1e-9);
    let half = 0.5 * tol;
    if estimate - lo.0 > hi.0 - estimate {
        if hi.0 - estimate < tol {
            hi.0 - tol
        } else {
            estimate - half
        }
    } else if estimate - lo.0 < tol {
        lo.0 + tol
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

    /// A probe that only flies full evaluations.
    fn full(
        mut m: impl FnMut(f64) -> Result<Probe, Infallible>,
    ) -> impl FnMut(f64, Fidelity) -> Result<Probe, Infallible> {
        move |x, f| {
            assert_eq!(f, Fidelity::Full);
            m(x)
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
            let r = find_limit(s, at_from, None, |x, f| {
                assert_eq!(f, Fidelity::Full);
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

    /// Searches every threshold of `shape` (with scouts if `scouted`) with scouts whose margins are the full ones shifted
    /// by `bias` (a prefix of the runs has a wider interval) plus a deterministic wiggle of
    /// amplitude `noise` (its own tail): each found within the tolerance and the budget, its
    /// bracket's ends full verdicts. Returns the most and the mean full evaluations.
    fn search_with_scouts(
        s: &Search,
        shape: fn(f64) -> f64,
        bias: f64,
        noise: f64,
        scouted: bool,
    ) -> (usize, f64) {
        let (mut most, mut total, mut searches) = (0, 0, 0);
        for k in 1..200 {
            let t = s.from + (s.to - s.from) * k as f64 / 200.0 - 1e-6;
            let full_margin = |x: f64| shape(t) - shape(x);
            let scout_margin = |x: f64| full_margin(x) - bias + noise * (37.0 * x).sin();
            let probe_at = |x: f64, f: Fidelity| {
                let margin = match f {
                    Fidelity::Full => full_margin(x),
                    Fidelity::Scout => scout_margin(x),
                };
                Probe {
                    go: margin >= 0.0,
                    margin,
                }
            };
            let mut full_verdicts = Vec::new();
            let r = find_limit(
                s,
                probe_at(s.from, Fidelity::Full),
                Some(probe_at(s.from, Fidelity::Scout)).filter(|_| scouted),
                |x, f| {
                    let p = probe_at(x, f);
                    if f == Fidelity::Full {
                        full_verdicts.push((x, p.go));
                    }
                    Ok::<_, Infallible>(p)
                },
            )
            .unwrap();
            assert_eq!(r.end, SearchEnd::Found, "{t}: {r:?}");
            let (lo, hi) = r.bracket;
            assert!(lo <= t && t < hi && hi - lo <= s.tolerance, "{t}: {r:?}");
            assert!(
                lo == s.from || full_verdicts.contains(&(lo, true)),
                "{t}: {r:?}"
            );
            assert!(full_verdicts.contains(&(hi, false)), "{t}: {r:?}");
            assert_eq!(r.evaluations, full_verdicts.len());
            assert!(r.evaluations <= s.max_evaluations(), "{t}: {r:?}");
            assert!(r.scouts <= s.max_scouts(), "{t}: {r:?}");
            most = most.max(r.evaluations);
            total += r.evaluations;
            searches += 1;
        }
        (most, total as f64 / searches as f64)
    }

    /// Scouts aim the full looks: for a linear margin two full evaluations close every bracket
    /// (three without scouts, and seven by bisection), with a wiggle in the scouts' margins too;
    /// a margin that bends takes fewer full evaluations than without scouts on average, and
    /// scouts that aim badly still end within the tolerance and the budget.
    #[test]
    fn scouts_aim_the_full_looks() {
        let s = Search {
            from: 0.5,
            to: 2.5,
            tolerance: 0.05,
        };
        let linear: fn(f64) -> f64 = |x| 3.0 * x;
        assert_eq!(search_with_scouts(&s, linear, 0.4, 0.0, true).0, 2);
        assert_eq!(search_with_scouts(&s, linear, 0.4, 0.02, true).0, 2);
        assert_eq!(search_with_scouts(&s, linear, 0.4, 0.0, false).0, 3);
        assert_eq!(s.typical_evaluations(true), 2);
        assert_eq!(s.typical_evaluations(false), 3);
        let bends: [fn(f64) -> f64; 2] = [|x| 3.0 * (x - 0.5).powi(2) + x, |x| 4.0 * x.sqrt()];
        for shape in bends {
            let (_, scouted) = search_with_scouts(&s, shape, 0.4, 0.02, true);
            let (_, unscouted) = search_with_scouts(&s, shape, 0.4, 0.02, false);
            eprintln!(
                "full evaluations on average: {scouted:.2} with scouts, {unscouted:.2} without"
            );
            assert!(
                scouted < unscouted,
                "{scouted} with scouts, {unscouted} without"
            );
        }
        // A wiggle of three tolerances' worth: the aim is off, the answer is not.
        search_with_scouts(&s, linear, 0.4, 0.5, true);
        search_with_scouts(&s, |x| (x * 2.0).exp(), -0.3, 0.1, true);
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
        let beyond = find_limit(&s, go, None, full(margin_of(11.0, |x| x))).unwrap();
        assert_eq!(beyond.end, SearchEnd::GoAtSearchMax);
        assert_eq!((beyond.value, beyond.evaluations), (Some(10.0), 1));
        let not_go = Probe {
            go: false,
            margin: -1.0,
        };
        let none = find_limit(&s, not_go, None, |_, _| -> Result<Probe, Infallible> {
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
        let r = find_limit(&narrow, go, None, full(margin_of(1.05, |x| x))).unwrap();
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
