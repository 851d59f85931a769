//! Jobs that share what they write, run side by side in a fixed order.
//!
//! The fluid pass ([`crate::fluid_rates`]) is cut into bands of cells that
//! add into the sums of the particles around them, so two bands that write
//! into the same particle may not run at once, and, for every sum to be the
//! same whatever the threads do, must add into it in one fixed order. A
//! [`Schedule`] holds that order as a graph: each job waits for the jobs
//! before it (in job number) that write where it writes, and for no other;
//! a job starts on rayon's pool as soon as the last of those is done.
//!
//! So every particle's sum gets its terms in job-number order, exactly as if
//! the jobs ran one after another, while a thread never waits at a barrier
//! for work that does not touch its own. (The pass ran its bands in six
//! sweeps with a barrier after each: at 10,000 particles a sweep is nine
//! bands, and a thread was left idle at the end of every sweep.)
//!
//! [`Shared`] hands the jobs their disjoint parts of one output array;
//! the schedule is what makes them disjoint.

use crate::awake_pool::{SetOnDrop, wait_awake};
use rayon::Scope;
use std::marker::PhantomData;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};

/// Which jobs wait for which (see the module's text).
pub(crate) struct Schedule {
    /// Per job, the later jobs that wait for it.
    successors: Vec<Vec<u32>>,
    /// Per job, how many earlier jobs it waits for.
    waits: Vec<u32>,
}

impl Schedule {
    /// A schedule of `jobs` jobs where job `i` waits for the earlier jobs
    /// `earlier(i, &mut list)` pushes into `list` (each below `i`: a job
    /// can wait only for one before it, so there is no cycle).
    pub(crate) fn new(jobs: usize, mut earlier: impl FnMut(usize, &mut Vec<usize>)) -> Self {
        let mut successors = vec![Vec::new(); jobs];
        let mut waits = vec![0; jobs];
        let mut list = Vec::new();
        for (i, waits) in waits.iter_mut().enumerate() {
            list.clear();
            earlier(i, &mut list);
            list.sort_unstable();
            list.dedup();
            for &j in &list {
                assert!(j < i, "job {i} waits for job {j}, not an earlier one");
                successors[j].push(i as u32);
            }
            *waits = list.len() as u32;
        }
        Self { successors, waits }
    }

    /// Whether job `later` waits for job `earlier` directly.
    #[cfg(test)]
    pub(crate) fn waits_for(&self, later: usize, earlier: usize) -> bool {
        self.successors[earlier].contains(&(later as u32))
    }

    /// Runs `job(i)` for every job, each after the jobs it waits for have
    /// returned, on rayon's pool; returns when all have.
    pub(crate) fn run(&self, job: impl Fn(usize) + Sync) {
        let left: Vec<AtomicU32> = self.waits.iter().map(|&n| AtomicU32::new(n)).collect();
        let (finished, failed) = (AtomicUsize::new(0), AtomicBool::new(false));
        let run = Run {
            schedule: self,
            left: &left,
            finished: &finished,
            failed: &failed,
            job: &job,
        };
        let jobs = self.waits.len();
        rayon::scope(|s| {
            // Pushed last to first, so that the calling thread, which pops
            // its newest job first, starts with job 0.
            for i in (0..jobs).rev().filter(|&i| self.waits[i] == 0) {
                let run = &run;
                s.spawn(move |s| run.from(i, s));
            }
            // Within a step, the jobs are waited for awake (the scope's
            // own wait sleeps: `crate::awake_pool`).
            wait_awake(|| {
                finished.load(Ordering::Acquire) == jobs || failed.load(Ordering::Relaxed)
            });
        });
    }
}

/// One [`Schedule::run`]: the jobs each still waits for.
struct Run<'a, F> {
    schedule: &'a Schedule,
    left: &'a [AtomicU32],
    /// How many jobs have returned.
    finished: &'a AtomicUsize,
    /// A job panicked (the jobs after it never run: the scope passes the
    /// panic on once those running are done).
    failed: &'a AtomicBool,
    job: &'a F,
}

impl<'a, F: Fn(usize) + Sync> Run<'a, F> {
    /// Runs job `i`, then the jobs it was the last wait of: the first on
    /// this thread at once (no hand-over), the others spawned for any.
    fn from(&'a self, mut i: usize, s: &Scope<'a>) {
        loop {
            // Dropped (the flag set) only if the job unwinds.
            let unwinding = SetOnDrop(self.failed);
            (self.job)(i);
            std::mem::forget(unwinding);
            self.finished.fetch_add(1, Ordering::Release);
            let mut next = None;
            for &k in &self.schedule.successors[i] {
                // AcqRel: job i's writes are seen by job k, and so are those
                // of the jobs that counted k down before (the release
                // sequence of `left[k]`).
                if self.left[k as usize].fetch_sub(1, Ordering::AcqRel) == 1 {
                    match next {
                        None => next = Some(k as usize),
                        Some(_) => s.spawn(move |s| self.from(k as usize, s)),
                    }
                }
            }
            match next {
                Some(k) => i = k,
                None => return,
            }
        }
    }
}

/// An array that jobs of a [`Schedule`] write into, each into its own
/// ranges.
pub(crate) struct Shared<'a, T> {
    start: *mut T,
    len: usize,
    _array: PhantomData<&'a mut [T]>,
}

// SAFETY: `Shared` gives out parts of the array only through `part`, whose
// callers promise that no two parts in use at once overlap; so sharing it
// between threads shares no element, and sends only `T`s.
unsafe impl<T: Send> Send for Shared<'_, T> {}
unsafe impl<T: Send> Sync for Shared<'_, T> {}

impl<'a, T> Shared<'a, T> {
    /// The whole of `array`, to be handed out in parts.
    pub(crate) fn new(array: &'a mut [T]) -> Self {
        Self {
            start: array.as_mut_ptr(),
            len: array.len(),
            _array: PhantomData,
        }
    }

    /// Elements `range` of the array.
    ///
    /// # Safety
    /// No other part that overlaps `range` may be in use while this one is:
    /// the caller's schedule orders every two jobs whose parts overlap.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn part(&self, range: Range<usize>) -> &'a mut [T] {
        assert!(
            range.start <= range.end && range.end <= self.len,
            "part {range:?} of {} elements",
            self.len
        );
        // SAFETY: inside the array (checked above), which `'a` keeps
        // borrowed; not aliased, by the caller's promise.
        unsafe { std::slice::from_raw_parts_mut(self.start.add(range.start), range.len()) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::awake_pool::with_pool_awake;
    use std::sync::Mutex;

    /// Jobs that append to shared lists run in an order that keeps every
    /// list in job-number order, however the threads take them, and every
    /// job runs once.
    #[test]
    fn jobs_that_share_a_list_append_in_job_order() {
        // Job i appends to lists i % 7 and (i * 3) % 11 + 7.
        let jobs = 400;
        let lists_of = |i: usize| [i % 7, (i * 3) % 11 + 7];
        let schedule = Schedule::new(jobs, |i, earlier| {
            for j in 0..i {
                if lists_of(j).iter().any(|l| lists_of(i).contains(l)) {
                    earlier.push(j);
                }
            }
        });
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        // Half the runs within a step, where the caller waits for the jobs
        // awake (`crate::awake_pool`).
        for run in 0..20 {
            let mut lists = vec![Vec::new(); 18];
            let shared = Shared::new(&mut lists);
            let ran = Mutex::new(vec![0; jobs]);
            let all = || {
                schedule.run(|i| {
                    ran.lock().unwrap()[i] += 1;
                    for l in lists_of(i) {
                        // SAFETY: the jobs that write list l are ordered.
                        let list = unsafe { &mut shared.part(l..l + 1)[0] };
                        list.push(i);
                    }
                })
            };
            pool.install(|| match run % 2 {
                0 => all(),
                _ => with_pool_awake(all),
            });
            assert!(ran.into_inner().unwrap().iter().all(|&n| n == 1));
            for list in &lists {
                assert!(list.windows(2).all(|w| w[0] < w[1]), "{list:?}");
            }
            assert_eq!(lists.iter().map(Vec::len).sum::<usize>(), 2 * jobs);
        }
    }

    /// A job that panics, within a step or not, passes its panic on to the
    /// caller of `run` (which does not wait for the jobs after it, which
    /// never start), and the pool goes on working.
    #[test]
    fn a_panicking_job_reaches_the_caller() {
        let schedule = Schedule::new(50, |i, earlier| earlier.extend(i.checked_sub(2)));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        for awake in [false, true] {
            let ran = AtomicUsize::new(0);
            let all = || {
                schedule.run(|i| {
                    ran.fetch_add(1, Ordering::Relaxed);
                    assert_ne!(i, 20, "job 20 fails");
                })
            };
            let caught = pool.install(|| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match awake {
                    false => all(),
                    true => with_pool_awake(all),
                }))
            });
            assert!(caught.is_err());
            // Jobs 22, 24, ... wait for 20.
            assert!(ran.load(Ordering::Relaxed) < 50);
            pool.install(|| schedule.run(|_| ()));
        }
    }

    /// A job that names a later one as its wait is refused: the graph
    /// could then have a cycle.
    #[test]
    #[should_panic(expected = "not an earlier one")]
    fn a_job_cannot_wait_for_a_later_one() {
        Schedule::new(3, |i, earlier| {
            if i == 1 {
                earlier.push(2)
            }
        });
    }
}
