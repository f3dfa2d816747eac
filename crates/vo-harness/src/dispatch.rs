//! The order a sweep's workers take its jobs in. A VO job that runs frames an earlier job
//! extracts alike (the same images, detector and parameters: a trial of a window, a window of
//! a whole run) is a *follower*: it can read those frames' extractions from the cache instead
//! of computing them. Run beside its leader it would wait for each frame while other work
//! waits; long after it, it would find the leader's entries evicted. So a follower becomes
//! ready when its leader has finished, and ready followers go before jobs not yet started.
//!
//! The other jobs go unit by unit (a window of a sequence, a rendering: what a comparison
//! pairs over), every detector, setting and degradation of a unit before the next unit's: a
//! machine whose speed changes during a sweep (a cloud VM's CPU credit running out, a
//! neighbour starting) then slows every method of a unit alike, and the paired differences the
//! comparisons test stay fair; in plan order, a parameter grid run after the clean runs would
//! be timed on another machine. Uses nothing else of the crate.

use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;

/// Hands out job indices: followers whose leader has finished first, then the other jobs unit
/// by unit (plan order within a unit), then followers whose leader is still running (nothing
/// else is left to do).
#[derive(Debug)]
pub struct Dispatch {
    state: Mutex<State>,
}

#[derive(Debug)]
struct State {
    /// Jobs that follow none, unit by unit.
    leaders: VecDeque<usize>,
    /// Followers not handed out yet, in plan order, with their leader.
    followers: Vec<(usize, usize)>,
    finished: Vec<bool>,
}

/// What a dispatch needs to know of a job: the key of its extraction and the frames it runs
/// (`[start, end)`); `None` for a job that extracts nothing to share.
pub type Extraction = Option<(String, usize, usize)>;

impl Dispatch {
    /// The dispatch of jobs `0..jobs.len()` in plan order. A job's leader is the first earlier
    /// job with the same key whose frames overlap its own.
    pub fn new(jobs: &[Extraction]) -> Self {
        Self::by_unit::<()>(jobs, &[])
    }

    /// As [`Dispatch::new`], the jobs not following another taken unit by unit: `units[i]` is
    /// job `i`'s unit (any id; `None`, or past the slice's end, for a job of no unit), and a
    /// unit's jobs go, in plan order, where the unit's first job stands in the plan.
    pub fn by_unit<U: Eq + std::hash::Hash>(jobs: &[Extraction], units: &[Option<U>]) -> Self {
        let leader = leaders(jobs);
        let mut first_of_unit: HashMap<&U, usize> = HashMap::new();
        let rank: Vec<usize> = (0..jobs.len())
            .map(|i| match units.get(i).and_then(Option::as_ref) {
                Some(u) => *first_of_unit.entry(u).or_insert(i),
                None => i,
            })
            .collect();
        let mut followers = Vec::new();
        let mut fresh = Vec::new();
        for (i, l) in leader.iter().enumerate() {
            match l {
                Some(l) => followers.push((i, *l)),
                None => fresh.push(i),
            }
        }
        // Stable: plan order within a unit.
        fresh.sort_by_key(|&i| rank[i]);
        let leaders = VecDeque::from(fresh);
        Self {
            state: Mutex::new(State {
                leaders,
                followers,
                finished: vec![false; jobs.len()],
            }),
        }
    }

    /// Whether some job follows another: only then is an extraction cache worth keeping.
    pub fn shares(&self) -> bool {
        !self.lock().followers.is_empty()
    }

    /// The next job to start, `None` when every job has been handed out.
    pub fn next_job(&self) -> Option<usize> {
        let mut s = self.lock();
        let ready = s.followers.iter().position(|&(_, l)| s.finished[l]);
        if let Some(k) = ready {
            return Some(s.followers.remove(k).0);
        }
        if let Some(i) = s.leaders.pop_front() {
            return Some(i);
        }
        (!s.followers.is_empty()).then(|| s.followers.remove(0).0)
    }

    /// Job `i` has finished (or failed: its followers compute what they need themselves).
    pub fn finished(&self, i: usize) {
        if let Some(f) = self.lock().finished.get_mut(i) {
            *f = true;
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Per job, its leader: the first earlier job with the same key and overlapping frames.
pub fn leaders(jobs: &[Extraction]) -> Vec<Option<usize>> {
    let mut earlier: HashMap<&str, Vec<(usize, usize, usize)>> = HashMap::new();
    jobs.iter()
        .enumerate()
        .map(|(i, job)| {
            let (key, start, end) = job.as_ref()?;
            let ranges = earlier.entry(key.as_str()).or_default();
            let leader = ranges
                .iter()
                .find(|&&(_, s, e)| s < *end && *start < e)
                .map(|&(j, _, _)| j);
            ranges.push((i, *start, *end));
            leader
        })
        .collect()
}

/// Per job, its group (dense from 0, in order of first appearance): a job and every job that
/// follows it, directly or through another follower. A group's jobs share extractions, so a
/// split run keeps each group in one shard.
pub fn groups(leaders: &[Option<usize>]) -> Vec<usize> {
    let mut group: Vec<usize> = Vec::with_capacity(leaders.len());
    let mut count = 0;
    for l in leaders {
        // A leader comes before its followers, so its group is already known.
        match l.and_then(|l| group.get(l).copied()) {
            Some(g) => group.push(g),
            None => {
                group.push(count);
                count += 1;
            }
        }
    }
    group
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(key: &str, start: usize, end: usize) -> Extraction {
        Some((key.to_string(), start, end))
    }

    #[test]
    fn a_follower_of_a_follower_joins_the_first_ones_group() {
        let jobs = [
            job("a", 0, 10),
            job("b", 0, 10),
            job("a", 0, 5),
            None,
            job("a", 3, 8),
            job("b", 20, 30),
        ];
        let l = leaders(&jobs);
        assert_eq!(l, [None, None, Some(0), None, Some(0), None]);
        assert_eq!(groups(&l), [0, 1, 0, 2, 0, 3]);
        // A chain through a follower: the third follows the second, which follows the first.
        assert_eq!(groups(&[None, Some(0), Some(1), None]), [0, 0, 0, 1]);
    }

    #[test]
    fn followers_wait_for_their_leader_then_go_first() {
        // 0: FAST's whole run; 1, 2: two FAST windows inside it; 3: KAZE's whole run; 4: a
        // per-image job; 5: a KAZE window; 6: a FAST run of other frames (no overlap).
        let jobs = [
            job("fast", 0, 20),
            job("fast", 0, 10),
            job("fast", 10, 20),
            job("kaze", 0, 20),
            None,
            job("kaze", 0, 10),
            job("fast", 30, 40),
        ];
        assert_eq!(
            leaders(&jobs),
            [None, Some(0), Some(0), None, None, Some(3), None]
        );
        let d = Dispatch::new(&jobs);
        assert!(d.shares());
        assert_eq!(d.next_job(), Some(0));
        assert_eq!(
            d.next_job(),
            Some(3),
            "FAST's windows wait for its whole run"
        );
        d.finished(0);
        assert_eq!(d.next_job(), Some(1), "a ready follower before a fresh job");
        assert_eq!(d.next_job(), Some(2));
        assert_eq!(d.next_job(), Some(4));
        assert_eq!(d.next_job(), Some(6));
        // Nothing else left: KAZE's window starts beside its leader.
        assert_eq!(d.next_job(), Some(5));
        assert_eq!(d.next_job(), None);
    }

    #[test]
    fn jobs_go_unit_by_unit_in_plan_order_within_a_unit() {
        // The plan: the clean runs of two units (A and B, two detectors), a per-image job,
        // then a grid setting on each unit; unit A's second trial follows its first.
        let jobs = [
            job("fast A", 0, 10),
            job("orb A", 0, 10),
            job("fast B", 10, 20),
            job("orb B", 10, 20),
            None,
            job("fast A t=40", 0, 10),
            job("fast B t=40", 10, 20),
            job("fast A", 0, 10),
        ];
        let units = [
            Some("A"),
            Some("A"),
            Some("B"),
            Some("B"),
            None,
            Some("A"),
            Some("B"),
            Some("A"),
        ];
        let d = Dispatch::by_unit(&jobs, &units);
        let mut order = Vec::new();
        while let Some(i) = d.next_job() {
            d.finished(i);
            order.push(i);
        }
        // Unit A's jobs (the follower once its leader is done) before B's; the per-image job,
        // of no unit, keeps its place in the plan, after both units.
        assert_eq!(order, [0, 7, 1, 5, 2, 3, 6, 4]);
        // Without units, plan order.
        let d = Dispatch::new(&jobs);
        let mut order = Vec::new();
        while let Some(i) = d.next_job() {
            d.finished(i);
            order.push(i);
        }
        assert_eq!(order, [0, 7, 1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn jobs_that_share_no_frame_share_nothing() {
        let d = Dispatch::new(&[job("a", 0, 10), job("a", 10, 20), job("b", 0, 10), None]);
        assert!(!d.shares());
        let order: Vec<usize> = std::iter::from_fn(|| d.next_job()).collect();
        assert_eq!(order, [0, 1, 2, 3]);
    }
}
