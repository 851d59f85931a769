//! Keeps one other thread of the pool looking for work while a step runs.
//!
//! A step is some thirty parallel loops with short serial stretches
//! between them. A rayon worker that finds no work yields to the OS a few
//! dozen times and then sleeps; waking it again costs more than a small
//! loop gains from it. Measured on this project's 2-vCPU machine (a 10 us
//! loop over 10,000 elements after a serial stretch of 40 us): 18 us on two
//! threads against 10 us on one, and 5.5 us with the other thread kept
//! awake. So for the length of a step one job takes the pool's work as it
//! appears ([`rayon::yield_now`]) and spins in between: the active wait of
//! OpenMP's `OMP_WAIT_POLICY`. Any further threads sleep and wake as rayon
//! has them.
//!
//! Why only one, and why it cannot deadlock: a job that spins until the
//! step ends must not run on a thread in the middle of one of the step's
//! own jobs (that job would not end under it). The spinner is the first job
//! the caller queues, and other threads steal the oldest job first, so it
//! is taken before any of the step's jobs leaves the caller: the thread
//! that takes it is not inside one of them. The caller itself (and a
//! spinner) may pick it up while waiting for work it handed out: marked
//! in [`AWAKE`], they let it go at once. A spinner may also take a job
//! that runs a whole step of its own (several simulations stepped from one
//! parallel loop): that step runs alone, as inside any other
//! `with_pool_awake`, and the first step's end waits until that job is done.
//!
//! The same holds for a thread that waits inside a step for work it handed
//! out: rayon's own wait (at the end of a `join` or a `scope`) sleeps after
//! a few dozen yields, and the wake-up (a futex, and on a virtual machine
//! a halted vCPU the host must start again) took 20-50 us here. At 10,000
//! particles a step had 1.7 such sleeps (`perf record -e
//! sched:sched_switch`: at the fluid pass's end, in the cell sort's two
//! halves and in the reordering's join), against 2.4 ms steps. So the
//! step's own joins are [`join`] and the fluid pass waits for its bands
//! through [`wait_awake`]: within a step the waiting thread keeps running
//! the pool's work as it appears and spins in between, as the spinner does.
//!
//! Which thread runs which piece of work changes nothing in the results
//! (the solver's sums do not depend on it, [`crate::reduce`]); only the
//! time does.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

thread_local! {
    /// This thread runs a step under [`with_pool_awake`] or spins for one.
    static AWAKE: Cell<bool> = const { Cell::new(false) };
}

/// Runs `work` on the calling thread with one other thread of the pool
/// awake until it returns. Outside a pool of two or more threads, or
/// inside another `with_pool_awake`, runs `work` alone.
pub(crate) fn with_pool_awake<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    let in_pool = rayon::current_thread_index().is_some();
    if !in_pool || rayon::current_num_threads() < 2 || AWAKE.get() {
        return work();
    }
    let done = AtomicBool::new(false);
    rayon::scope(|scope| {
        scope.spawn(|_| {
            if !AWAKE.get() {
                let _mark = Mark::set();
                look_for_work(&done);
            }
        });
        let _mark = Mark::set();
        // Ends the spinner however `work` ends (a panic too: the scope
        // waits for its jobs before passing the panic on).
        let _done = SetOnDrop(&done);
        work()
    })
}

/// Runs the pool's work as it appears until `done`.
fn look_for_work(done: &AtomicBool) {
    run_work_until(|| done.load(Ordering::Acquire));
}

/// Within a step ([`with_pool_awake`]), runs the pool's work as it appears
/// until `done()`; elsewhere returns at once (the caller's own wait, a
/// rayon scope's, then waits as rayon does).
pub(crate) fn wait_awake(done: impl Fn() -> bool) {
    if AWAKE.get() {
        run_work_until(done);
    }
}

/// [`rayon::join`], but within a step the thread that finishes `a` waits
/// for `b` awake ([`wait_awake`]) rather than asleep.
pub(crate) fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if !AWAKE.get() {
        return rayon::join(a, b);
    }
    let b_done = AtomicBool::new(false);
    rayon::join(
        || {
            let ra = a();
            // `b` still queued here is run by this loop (it is the newest
            // job this thread has); stolen, it is waited for.
            run_work_until(|| b_done.load(Ordering::Acquire));
            ra
        },
        || {
            // Set however `b` ends: a panic too, which the join then
            // passes on.
            let _done = SetOnDrop(&b_done);
            b()
        },
    )
}

fn run_work_until(done: impl Fn() -> bool) {
    while !done() {
        if rayon::yield_now() != Some(rayon::Yield::Executed) {
            // A pause between looks, so the queues' cache lines are not
            // hammered while the caller works alone.
            for _ in 0..16 {
                std::hint::spin_loop();
            }
        }
    }
}

/// [`AWAKE`] for as long as it lives.
struct Mark;

impl Mark {
    fn set() -> Self {
        AWAKE.set(true);
        Mark
    }
}

impl Drop for Mark {
    fn drop(&mut self) {
        AWAKE.set(false);
    }
}

/// Sets its flag when dropped, however the scope it lives in ends.
pub(crate) struct SetOnDrop<'a>(pub(crate) &'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    /// Steps with parallel loops inside, on pools of two and four threads,
    /// and several "simulations" stepping at once from a parallel loop:
    /// every step returns its result to its caller, and none hangs.
    #[test]
    fn steps_return_to_their_callers_and_the_spinner_stops() {
        let step = || {
            let caller = rayon::current_thread_index();
            // A step may run inside a spinner (it took this job from the
            // outer loop below): the mark is then set before and after.
            let awake_before = AWAKE.get();
            let squares: u64 = with_pool_awake(|| {
                (0..20_000u32)
                    .into_par_iter()
                    .with_max_len(64)
                    .map(|i| u64::from(i) * u64::from(i))
                    .sum()
            });
            assert_eq!(squares, (0..20_000u64).map(|i| i * i).sum::<u64>());
            assert_eq!(rayon::current_thread_index(), caller);
            assert_eq!(AWAKE.get(), awake_before);
        };
        for threads in [2, 4] {
            pool(threads).install(|| {
                for _ in 0..50 {
                    step();
                }
                (0..16).into_par_iter().for_each(|_| {
                    for _ in 0..5 {
                        step();
                    }
                });
            });
        }
    }

    /// Within a step, `join` gives both sides' results whether the other
    /// side was stolen or not (a few thousand joins, nested and beside
    /// parallel loops, and in steps run from a parallel loop), and a panic
    /// on either side reaches the caller without leaving it waiting.
    #[test]
    fn joins_within_a_step_return_both_sides_and_pass_panics_on() {
        let squares = |n: u64| (0..n).into_par_iter().map(|i| i * i).sum::<u64>();
        let expected = |n: u64| (0..n).map(|i| i * i).sum::<u64>();
        for threads in [1, 2, 4] {
            pool(threads).install(|| {
                with_pool_awake(|| {
                    for n in 0..2_000u64 {
                        let (a, (b, c)) = join(|| squares(n), || join(|| n + 1, || squares(2 * n)));
                        assert_eq!((a, b, c), (expected(n), n + 1, expected(2 * n)));
                    }
                });
                for side in [0, 1] {
                    let caught = std::panic::catch_unwind(|| {
                        with_pool_awake(|| {
                            join(
                                || assert_ne!(side, 0, "a fails"),
                                || assert_ne!(side, 1, "b fails"),
                            )
                        })
                    });
                    assert!(caught.is_err());
                    assert!(!AWAKE.get());
                }
                assert_eq!(with_pool_awake(|| join(|| 6, || 7)), (6, 7));
                // Steps with joins run from a parallel loop (a spinner may
                // take one and run it whole): each ends with its own sums.
                (0..16u64).into_par_iter().for_each(|k| {
                    with_pool_awake(|| {
                        for n in 0..200 {
                            let (a, b) = join(|| squares(n + k), || squares(n));
                            assert_eq!((a, b), (expected(n + k), expected(n)));
                        }
                    })
                });
            });
        }
        // Outside a step, a plain join.
        assert_eq!(join(|| 1, || 2), (1, 2));
    }

    #[test]
    fn a_panic_in_the_step_reaches_the_caller() {
        pool(2).install(|| {
            let caught = std::panic::catch_unwind(|| with_pool_awake(|| panic!("unstable")));
            assert!(caught.is_err());
            assert!(!AWAKE.get());
            // The pool still works.
            assert_eq!(with_pool_awake(|| 7 * 6), 42);
        });
    }

    #[test]
    fn outside_a_pool_the_work_runs_alone() {
        let outside = std::thread::spawn(|| with_pool_awake(|| 7 * 6))
            .join()
            .unwrap();
        assert_eq!(outside, 42);
    }
}
