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
//!
//! Under a memory budget a job starts only while the running jobs' predicted memory and its
//! own fit in it ([`Schedule`]). Units go longest first (their predicted seconds summed), and a
//! unit's jobs longest first, so that large jobs do not wait until the end; when the first job
//! in that order does not fit, a later one that fits may start in its place only if it ends
//! before the first could start or leaves it room (backfilling that never delays the first). A
//! job predicted above the whole budget runs alone.

use std::collections::HashMap;
use std::sync::{Condvar, Mutex};
use std::time::Instant;

/// What a dispatch needs to know of a job: the key of its extraction and the frames it runs
/// (`[start, end)`); `None` for a job that extracts nothing to share.
pub type Extraction = Option<(String, usize, usize)>;

/// A job's predicted seconds and peak memory (MB).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Needs {
    /// Predicted seconds.
    pub seconds: f64,
    /// Predicted peak memory (MB).
    pub memory_mb: f64,
}

/// What [`Schedule::next`] says a free worker should do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Start this job.
    Start(usize),
    /// Wait until a running job finishes: nothing that is left fits beside the running ones.
    Wait,
    /// Every job has been handed out.
    Done,
}

/// The scheduling state, without a clock or threads: the caller says what time it is (seconds
/// from any origin). [`Dispatch`] drives it from worker threads; a test from a simulation.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// Jobs that follow none, in the order they go.
    leaders: Vec<usize>,
    /// Followers not handed out yet, in plan order, with their leader.
    followers: Vec<(usize, usize)>,
    finished: Vec<bool>,
    needs: Vec<Needs>,
    budget_mb: Option<f64>,
    /// Running jobs and when they are predicted to end.
    running: Vec<(usize, f64)>,
    used_mb: f64,
    largest_concurrent_mb: f64,
}

/// Where a candidate job waits: the position in `followers` or in `leaders`.
#[derive(Debug, Clone, Copy)]
enum Slot {
    Follower(usize),
    Leader(usize),
}

impl Schedule {
    /// The schedule of jobs `0..jobs.len()` in plan order. A job's leader is the first earlier
    /// job with the same key whose frames overlap its own. `units[i]` is job `i`'s unit (any id;
    /// `None`, or past the slice's end, for a job of no unit, which is a unit of its own);
    /// `needs[i]` its predicted seconds and memory (all zero past the slice's end: plan order,
    /// unit by unit); `budget_mb` the memory the running jobs may hold together.
    pub fn new<U: Eq + std::hash::Hash>(
        jobs: &[Extraction],
        units: &[Option<U>],
        needs: &[Needs],
        budget_mb: Option<f64>,
    ) -> Self {
        let leader = leaders(jobs);
        let need = |i: usize| needs.get(i).copied().unwrap_or_default();
        // A unit is named by its first job; it weighs the seconds of its jobs that extract.
        let mut first_of_unit: HashMap<&U, usize> = HashMap::new();
        let unit: Vec<usize> = (0..jobs.len())
            .map(|i| match units.get(i).and_then(Option::as_ref) {
                Some(u) => *first_of_unit.entry(u).or_insert(i),
                None => i,
            })
            .collect();
        let mut unit_seconds: HashMap<usize, f64> = HashMap::new();
        let mut followers = Vec::new();
        let mut fresh = Vec::new();
        for (i, l) in leader.iter().enumerate() {
            *unit_seconds.entry(unit[i]).or_default() += need(i).seconds;
            match l {
                Some(l) => followers.push((i, *l)),
                None => fresh.push(i),
            }
        }
        // Longest unit first, a unit's longest job first; plan order among equals.
        fresh.sort_by(|&a, &b| {
            let (ua, ub) = (unit[a], unit[b]);
            unit_seconds[&ub]
                .total_cmp(&unit_seconds[&ua])
                .then(ua.cmp(&ub))
                .then(need(b).seconds.total_cmp(&need(a).seconds))
                .then(a.cmp(&b))
        });
        Self {
            leaders: fresh,
            followers,
            finished: vec![false; jobs.len()],
            needs: (0..jobs.len()).map(need).collect(),
            budget_mb,
            running: Vec::new(),
            used_mb: 0.0,
            largest_concurrent_mb: 0.0,
        }
    }

    /// The next thing a free worker does at time `now_s`.
    pub fn next(&mut self, now_s: f64) -> Next {
        let candidates = self.candidates();
        let Some(&head) = candidates.first() else {
            return Next::Done;
        };
        let job = |slot: Slot| match slot {
            Slot::Follower(k) => self.followers[k].0,
            Slot::Leader(k) => self.leaders[k],
        };
        let chosen = match self.budget_mb {
            None => Some(head),
            Some(budget) => {
                let fits = |i: usize| self.used_mb + self.needs[i].memory_mb <= budget;
                if self.running.is_empty() || fits(job(head)) {
                    Some(head)
                } else {
                    let (shadow_s, mut spare_mb) = self.reservation(job(head), budget);
                    candidates[1..].iter().copied().find(|&slot| {
                        let n = self.needs[job(slot)];
                        let ends_in_time = now_s + n.seconds <= shadow_s;
                        let ok = fits(job(slot)) && (ends_in_time || n.memory_mb <= spare_mb);
                        if ok && !ends_in_time {
                            spare_mb -= n.memory_mb;
                        }
                        ok
                    })
                }
            }
        };
        let Some(slot) = chosen else {
            return Next::Wait;
        };
        let i = match slot {
            Slot::Follower(k) => self.followers.remove(k).0,
            Slot::Leader(k) => self.leaders.remove(k),
        };
        self.running.push((i, now_s + self.needs[i].seconds));
        self.used_mb += self.needs[i].memory_mb;
        self.largest_concurrent_mb = self.largest_concurrent_mb.max(self.used_mb);
        Next::Start(i)
    }

    /// Job `i` has finished (or failed: its followers compute what they need themselves).
    pub fn finished(&mut self, i: usize) {
        if let Some(f) = self.finished.get_mut(i) {
            *f = true;
        }
        if let Some(k) = self.running.iter().position(|&(j, _)| j == i) {
            self.running.swap_remove(k);
            self.used_mb -= self.needs[i].memory_mb;
            if self.running.is_empty() {
                // No drift from summing and subtracting floats.
                self.used_mb = 0.0;
            }
        }
    }

    /// The largest predicted memory the running jobs held together so far (MB).
    pub fn largest_concurrent_mb(&self) -> f64 {
        self.largest_concurrent_mb
    }

    /// The jobs that may start, in the order they should: followers whose leader has finished,
    /// then the other jobs, then (when nothing else is left) followers whose leader still runs.
    fn candidates(&self) -> Vec<Slot> {
        let ready = |&(_, l): &(usize, usize)| self.finished[l];
        let mut out: Vec<Slot> = (0..self.followers.len())
            .filter(|&k| ready(&self.followers[k]))
            .map(Slot::Follower)
            .collect();
        out.extend((0..self.leaders.len()).map(Slot::Leader));
        if self.leaders.is_empty() {
            out.extend(
                (0..self.followers.len())
                    .filter(|&k| !ready(&self.followers[k]))
                    .map(Slot::Follower),
            );
        }
        out
    }

    /// When job `head` can start at the earliest, if running jobs end as predicted, and the
    /// memory then left beside it: jobs started meanwhile must end by then or fit in that.
    fn reservation(&self, head: usize, budget: f64) -> (f64, f64) {
        let mut ends: Vec<(f64, f64)> = self
            .running
            .iter()
            .map(|&(j, end)| (end, self.needs[j].memory_mb))
            .collect();
        ends.sort_by(|a, b| a.0.total_cmp(&b.0));
        let need = self.needs[head].memory_mb;
        let mut free = budget - self.used_mb;
        for &(end, mb) in &ends {
            free += mb;
            if free >= need {
                return (end, free - need);
            }
        }
        // Above the whole budget: it runs alone, once every running job has ended.
        (ends.last().map_or(0.0, |e| e.0), f64::NEG_INFINITY)
    }
}

/// Hands out job indices to worker threads by a [`Schedule`], the clock started at creation: a
/// worker that asks while nothing fits waits until a running job finishes.
#[derive(Debug)]
pub struct Dispatch {
    state: Mutex<Schedule>,
    changed: Condvar,
    started: Instant,
}

impl Dispatch {
    /// The dispatch of jobs `0..jobs.len()` in plan order (followers after their leader), with
    /// no budget.
    pub fn new(jobs: &[Extraction]) -> Self {
        Self::by_unit::<()>(jobs, &[])
    }

    /// As [`Dispatch::new`], the jobs not following another taken unit by unit: a unit's jobs
    /// go, in plan order, where the unit's first job stands in the plan.
    pub fn by_unit<U: Eq + std::hash::Hash>(jobs: &[Extraction], units: &[Option<U>]) -> Self {
        Self::scheduled(Schedule::new(jobs, units, &[], None))
    }

    /// The dispatch of a schedule.
    pub fn scheduled(schedule: Schedule) -> Self {
        Self {
            state: Mutex::new(schedule),
            changed: Condvar::new(),
            started: Instant::now(),
        }
    }

    /// Whether some job follows another: only then is an extraction cache worth keeping.
    pub fn shares(&self) -> bool {
        !self.lock().followers.is_empty()
    }

    /// The next job to start, `None` when every job has been handed out; waits while nothing
    /// left fits the memory budget beside the running jobs.
    pub fn next_job(&self) -> Option<usize> {
        let mut s = self.lock();
        loop {
            match s.next(self.started.elapsed().as_secs_f64()) {
                Next::Start(i) => return Some(i),
                Next::Done => return None,
                Next::Wait => {
                    s = self.changed.wait(s).unwrap_or_else(|p| p.into_inner());
                }
            }
        }
    }

    /// Job `i` has finished (or failed): its memory is free, its followers are ready.
    pub fn finished(&self, i: usize) {
        self.lock().finished(i);
        self.changed.notify_all();
    }

    /// The largest predicted memory the running jobs held together so far (MB).
    pub fn largest_concurrent_mb(&self) -> f64 {
        self.lock().largest_concurrent_mb()
    }

    /// Runs `job` for every job on `workers` threads, each taking the next job when it is
    /// free; a job's end, its return or a panic, frees its memory and readies its followers.
    /// A worker the system cannot start leaves the jobs to the others; none starting is the
    /// error.
    pub fn run_on(&self, workers: usize, job: impl Fn(usize) + Sync) -> std::io::Result<()> {
        let job = &job;
        std::thread::scope(|scope| {
            let mut started = 0;
            let mut first_error = None;
            for k in 0..workers.max(1) {
                let worker = std::thread::Builder::new()
                    .name(format!("worker-{k}"))
                    .spawn_scoped(scope, move || {
                        while let Some(i) = self.next_job() {
                            let _finished = Finished(self, i);
                            job(i);
                        }
                    });
                match worker {
                    Ok(_) => started += 1,
                    Err(e) => {
                        first_error.get_or_insert(e);
                    }
                }
            }
            match (started, first_error) {
                (0, Some(e)) => Err(e),
                _ => Ok(()),
            }
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Schedule> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Tells a dispatch a job is over when dropped, however the job ends.
struct Finished<'a>(&'a Dispatch, usize);

impl Drop for Finished<'_> {
    fn drop(&mut self) {
        self.0.finished(self.1);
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

    /// Runs `schedule` on `workers` simulated workers, each job taking its predicted seconds
    /// times `overrun(i)`; returns (job, start, end) in start order and checks, at every
    /// start, that the running jobs' memory fits the budget unless the job runs alone.
    fn simulate(
        mut schedule: Schedule,
        needs: &[Needs],
        workers: usize,
        budget: f64,
        overrun: impl Fn(usize) -> f64,
    ) -> Vec<(usize, f64, f64)> {
        let mut now = 0.0;
        let mut running: Vec<(usize, f64)> = Vec::new();
        let mut out = Vec::new();
        loop {
            // Fill the free workers.
            while running.len() < workers {
                match schedule.next(now) {
                    Next::Start(i) => {
                        let end = now + needs[i].seconds * overrun(i);
                        running.push((i, end));
                        let held: f64 = running.iter().map(|&(j, _)| needs[j].memory_mb).sum();
                        assert!(
                            held <= budget + 1e-9 || running.len() == 1,
                            "at {now} s job {i} makes {held} MB of {budget} beside others"
                        );
                        out.push((i, now, end));
                    }
                    Next::Wait => {
                        assert!(!running.is_empty(), "waiting with nothing running");
                        break;
                    }
                    Next::Done => break,
                }
            }
            if running.is_empty() {
                return out;
            }
            // The earliest end (the lowest job among equals) frees its worker.
            running.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            let (i, end) = running.remove(0);
            now = end;
            schedule.finished(i);
        }
    }

    #[test]
    fn under_a_budget_the_running_memory_fits_a_large_job_runs_alone_and_the_order_repeats() {
        // A deterministic mix like `reproduce`'s: many small jobs, a few large ones (KAZE at
        // 4K), one above the whole budget.
        let mut x: u64 = 11;
        let mut needs: Vec<Needs> = (0..200)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                Needs {
                    seconds: 0.1 + 5.0 * u,
                    memory_mb: 50.0 + 2500.0 * u * u * u * u,
                }
            })
            .collect();
        needs[150] = Needs {
            seconds: 30.0,
            memory_mb: 7000.0,
        };
        let jobs: Vec<Extraction> = vec![None; needs.len()];
        let budget = 6000.0;
        let schedule = || Schedule::new::<()>(&jobs, &[], &needs, Some(budget));
        let exact = simulate(schedule(), &needs, 6, budget, |_| 1.0);
        assert_eq!(exact.len(), needs.len(), "every job ran once");
        let mut seen: Vec<usize> = exact.iter().map(|e| e.0).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..needs.len()).collect::<Vec<_>>());
        // The same needs give the same order.
        assert_eq!(exact, simulate(schedule(), &needs, 6, budget, |_| 1.0));
        // Jobs overrunning their prediction (1.0–2.9×) keep the budget too.
        let late = simulate(schedule(), &needs, 6, budget, |i| {
            1.0 + (i % 20) as f64 / 10.0
        });
        assert_eq!(late.len(), needs.len());
        // The job above the budget ran with nothing beside it.
        let (_, s, e) = exact.iter().copied().find(|j| j.0 == 150).unwrap();
        assert!(
            exact
                .iter()
                .all(|&(j, js, je)| j == 150 || je <= s + 1e-9 || js >= e - 1e-9),
            "another job overlapped the one above the budget"
        );
        // Longest first: it starts first, and the large jobs are not left to the end.
        assert_eq!(exact[0].0, 150);
        let makespan = exact.iter().map(|e| e.2).fold(0.0, f64::max);
        let large_last_start = exact
            .iter()
            .filter(|e| needs[e.0].memory_mb > 1500.0)
            .map(|e| e.1)
            .fold(0.0, f64::max);
        assert!(
            large_last_start < 0.6 * makespan,
            "a large job started at {large_last_start} s of {makespan} s"
        );
        // Without the job above the budget (which must run alone), the budget costs little
        // time against none: the large jobs start early and the small ones fill beside them.
        let mut fitting = needs.clone();
        fitting[150].memory_mb = 3000.0;
        let makespan_of = |budget: Option<f64>| {
            let s = Schedule::new::<()>(&jobs, &[], &fitting, budget);
            simulate(s, &fitting, 6, budget.unwrap_or(f64::INFINITY), |_| 1.0)
                .iter()
                .map(|e| e.2)
                .fold(0.0, f64::max)
        };
        let (held, free) = (makespan_of(Some(budget)), makespan_of(None));
        assert!(
            held < 1.10 * free,
            "{held} s under the budget, {free} s without"
        );
    }

    #[test]
    fn a_job_that_does_not_fit_is_not_delayed_by_later_ones() {
        let need = |seconds, memory_mb| Needs { seconds, memory_mb };
        // Longest first: 0, 1, 2, 3, 4. Job 1 (5 GB) cannot start beside job 0 (3 GB) in 7 GB;
        // it can when job 0 ends at 10 s, with 2 GB to spare.
        let needs = [
            need(10.0, 3000.0),
            need(9.0, 5000.0),
            need(8.0, 1000.0),
            need(4.0, 2500.0),
            need(1.0, 2500.0),
        ];
        let jobs: Vec<Extraction> = vec![None; needs.len()];
        let mut s = Schedule::new::<()>(&jobs, &[], &needs, Some(7000.0));
        assert_eq!(s.next(0.0), Next::Start(0));
        // Job 2 ends (8 s) before job 1 could start: it goes in its place.
        assert_eq!(s.next(0.0), Next::Start(2));
        // At 7 s, job 3 would still hold 2.5 GB when job 1 could start, more than the 2 GB
        // beside it: it waits. Job 4 ends at 8 s, in time.
        assert_eq!(s.next(7.0), Next::Start(4));
        assert_eq!(s.next(7.0), Next::Wait);
        s.finished(4);
        s.finished(2);
        assert_eq!(s.next(8.0), Next::Wait, "job 3 would delay job 1");
        s.finished(0);
        assert_eq!(s.next(10.0), Next::Start(1));
        assert_eq!(s.next(10.0), Next::Wait, "job 3 does not fit beside job 1");
        s.finished(1);
        assert_eq!(s.next(19.0), Next::Start(3));
        assert_eq!(s.next(19.0), Next::Done);
        assert_eq!(s.largest_concurrent_mb(), 6500.0);
    }

    #[test]
    fn worker_threads_run_every_job_once_within_the_budget() {
        let needs: Vec<Needs> = (0..40)
            .map(|i| Needs {
                seconds: 1.0,
                memory_mb: if i % 4 == 0 { 600.0 } else { 100.0 },
            })
            .collect();
        let jobs: Vec<Extraction> = vec![None; needs.len()];
        let d = Dispatch::scheduled(Schedule::new::<()>(&jobs, &[], &needs, Some(1000.0)));
        let held = std::sync::Mutex::new((0.0f64, 0.0f64));
        let ran = std::sync::Mutex::new(Vec::new());
        d.run_on(4, |i| {
            {
                let mut h = held.lock().unwrap();
                h.0 += needs[i].memory_mb;
                h.1 = h.1.max(h.0);
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
            held.lock().unwrap().0 -= needs[i].memory_mb;
            ran.lock().unwrap().push(i);
        })
        .unwrap();
        let mut ran = ran.into_inner().unwrap();
        ran.sort_unstable();
        assert_eq!(ran, (0..40).collect::<Vec<_>>());
        let largest = held.into_inner().unwrap().1;
        assert!(largest <= 1000.0, "{largest} MB held at once");
        assert!(d.largest_concurrent_mb() <= 1000.0);
    }
}
