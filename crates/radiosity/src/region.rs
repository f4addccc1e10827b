//! The phases of a shot in one parallel region, each worker keeping its own end of
//! the work.
//!
//! A shot on a small mesh is about a millisecond: its receivers' unoccluded factors,
//! a sum over all of them (the share scale), then the shot itself. Run as two rayon
//! regions, every shot pays two forks and joins, and which worker takes which
//! receivers changes from region to region and shot to shot, so that their data
//! moves between the cores' caches every time. [`three_phases`] runs both phases in
//! one region with a barrier between them, and each worker takes work from its own
//! end of the range: the leading thread from the front, the others from the back.
//! The same receivers then stay on the same core in both phases and from shot to
//! shot, but for those near where the two ends meet. A third phase after a second
//! barrier takes the gather of the shot's gains into the elements' unshot radiosity
//! (`shoot::FusedGather`), which alone would be a region of its own.
//! docs/performance.md has the measurements.

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock, PoisonError};
use std::time::Instant;

thread_local! {
    /// The region this thread is working in (the address of its state), zero when
    /// none: a task that enters rayon may make its thread pick up another worker's
    /// share of the same region while it waits, which must then do nothing.
    static CURRENT: Cell<usize> = const { Cell::new(0) };
}

/// Runs `first` on every index of `0..count`, then, once every `first` has returned,
/// `between` on what they returned (in index order) and `second` on every index
/// with what `between` returned, then, once every `second` has returned, `third.1`
/// on every index of `0..third.0`, on every worker of the current rayon pool in one
/// parallel region. Returns what `between` returned, the results of `second` folded
/// by `fold` from `identity()`, and the results of `third.1` in index order. With
/// no third index there is no second barrier.
///
/// Every worker runs `between` itself, on the same parts, instead of one worker
/// running it while the others wait: it must be a pure function of the parts. A
/// wait there would be a sleep on a lock and a wake-up, on every shot (the
/// measurements are in docs/performance.md, 2026-12-24, late).
///
/// Also returns how long the region took and how long its workers worked in it
/// ([`RegionTime`]), for reading its scaling.
///
/// Which worker runs which index is not fixed, and the workers' folds are folded
/// together in no fixed order: `fold` must be commutative and associative exactly
/// (counts, not floating-point sums), and each phase must compute the same for an
/// index whichever thread runs it. No phase may wait on another index's work of the
/// same phase (a `second` may read what any `first` left, a third what any `second`
/// left): the workers wait for each other only at the barriers. A panic in any
/// phase reaches the caller once the region ends.
pub(crate) fn three_phases<P: Copy + Send + Sync, S: Send, R: Send, T: Send + Sync>(
    count: usize,
    first: impl Fn(usize) -> P + Sync,
    between: impl Fn(&[P]) -> S + Sync,
    second: impl Fn(usize, &S) -> R + Sync,
    identity: impl Fn() -> R + Sync,
    fold: impl Fn(R, R) -> R + Sync,
    third: (usize, impl Fn(usize) -> T + Sync),
) -> (S, R, Vec<T>, RegionTime) {
    let started = Instant::now();
    let (then_count, third) = third;
    let firsts = Ends::new(count);
    let seconds = Ends::new(count);
    let thirds = Ends::new(then_count);
    let finished = AtomicUsize::new(0);
    let finished_seconds = AtomicUsize::new(0);
    let parts: Vec<OnceLock<P>> = (0..count).map(|_| OnceLock::new()).collect();
    let results: Vec<OnceLock<T>> = (0..then_count).map(|_| OnceLock::new()).collect();
    // The workers' folded results, and the seconds they worked.
    let total: Mutex<(Option<R>, f64)> = Mutex::new((None, 0.0));
    let work = |front: bool| -> Option<S> {
        let id = &firsts as *const Ends as usize;
        if CURRENT.get() == id {
            return None;
        }
        let entered = Instant::now();
        let _inside = Inside(CURRENT.replace(id));
        while let Some(i) = firsts.take(front) {
            let _finished = Finished(&finished);
            // Each index is taken once: its part is set once.
            let _ = parts[i].set(first(i));
        }
        let mut waited = wait_for(&finished, count);
        // Past the barrier every part is set, unless a `first` panicked: then the
        // region ends with that panic, and this worker takes no second index.
        let parts = parts.iter().map(|p| p.get().copied()).collect::<Option<Vec<P>>>()?;
        let shared = between(&parts);
        let mut mine = identity();
        while let Some(i) = seconds.take(front) {
            // Counted only where a third phase waits for them.
            let _finished = (then_count > 0).then(|| Finished(&finished_seconds));
            mine = fold(mine, second(i, &shared));
        }
        if then_count > 0 {
            waited += wait_for(&finished_seconds, count);
            while let Some(i) = thirds.take(front) {
                let _ = results[i].set(third(i));
            }
        }
        let worked = (entered.elapsed() - waited).as_secs_f64();
        let mut total = total.lock().unwrap_or_else(PoisonError::into_inner);
        total.0 = Some(match total.0.take() {
            Some(theirs) => fold(theirs, mine),
            None => mine,
        });
        total.1 += worked;
        Some(shared)
    };
    let work = &work;
    let shared = rayon::scope(|s| {
        for _ in 1..rayon::current_num_threads() {
            s.spawn(move |_| {
                work(false);
            });
        }
        work(true)
    });
    // The leading thread always passes the barriers and folds its results; a panic
    // in any phase has ended the scope above with it.
    let shared = shared.expect("the leading thread ran `between`");
    let (total, busy_seconds) = total.into_inner().unwrap_or_else(PoisonError::into_inner);
    let total = total.expect("the leading thread folded");
    let results = results.into_iter().map(|r| r.into_inner().expect("every third index ran")).collect();
    let time = RegionTime { wall_seconds: started.elapsed().as_secs_f64(), busy_seconds };
    (shared, total, results, time)
}

/// A barrier: waits until `finished` reaches `count`, and returns how long that took.
/// Its waits are short (the other workers' last index), so it spins a while before
/// yielding the CPU.
fn wait_for(finished: &AtomicUsize, count: usize) -> std::time::Duration {
    let barrier = Instant::now();
    let mut spins = 0u32;
    while finished.load(Ordering::Acquire) < count {
        if spins < 1 << 10 {
            spins += 1;
            std::hint::spin_loop();
        } else {
            std::thread::yield_now();
        }
    }
    barrier.elapsed()
}

/// How long one region of [`three_phases`] took, and how long its workers worked in
/// it: from entering the region to folding their results after their last index,
/// less their waits at the barriers. What the workers did not work of the pool's
/// threads times `wall_seconds` is idle: starting late, waiting at the barriers,
/// and waiting at the end for the last worker to finish.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct RegionTime {
    pub(crate) wall_seconds: f64,
    /// Summed over the workers.
    pub(crate) busy_seconds: f64,
}

/// Restores the thread's [`CURRENT`] region when dropped.
struct Inside(usize);

impl Drop for Inside {
    fn drop(&mut self) {
        CURRENT.set(self.0);
    }
}

/// Counts an index finished when dropped, even by a panic, so that no worker waits
/// at the barrier for an index that will never finish.
struct Finished<'a>(&'a AtomicUsize);

impl Drop for Finished<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, Ordering::Release);
    }
}

/// The indices of `0..count` not yet taken, taken from the front or from the back:
/// the front in the low 32 bits of one word, the back in the high.
struct Ends(AtomicU64);

impl Ends {
    /// Every index of `0..count`. Precondition: `count` < 2³².
    fn new(count: usize) -> Ends {
        let count = u32::try_from(count).expect("fewer than 2^32 chunks");
        Ends(AtomicU64::new(u64::from(count) << 32))
    }

    /// The first index not yet taken (or the last, when not `front`), if any is left.
    fn take(&self, front: bool) -> Option<usize> {
        let mut state = self.0.load(Ordering::Relaxed);
        loop {
            let (f, b) = (state & 0xffff_ffff, state >> 32);
            if f >= b {
                return None;
            }
            let (next, taken) = if front { (b << 32 | (f + 1), f) } else { ((b - 1) << 32 | f, b - 1) };
            match self.0.compare_exchange_weak(state, next, Ordering::Relaxed, Ordering::Relaxed) {
                Ok(_) => return Some(taken as usize),
                Err(now) => state = now,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every index runs once in each phase, every first before any second, over
    /// pools of one to four threads, and every worker's `between` sees every first's
    /// part in index order. Each first takes a while, so that both workers are in the
    /// first phase at once and a missing barrier would let one run ahead.
    #[test]
    fn every_index_runs_once_in_each_phase_and_the_phases_do_not_overlap() {
        for threads in 1..=4 {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            for count in [0, 1, 2, 7, 300] {
                let firsts: Vec<AtomicUsize> = (0..count).map(|_| AtomicUsize::new(0)).collect();
                let seconds: Vec<AtomicUsize> = (0..count).map(|_| AtomicUsize::new(0)).collect();
                let betweens = AtomicUsize::new(0);
                let (shared, total, _, time) = pool.install(|| {
                    three_phases(
                        count,
                        |i| {
                            std::thread::sleep(std::time::Duration::from_micros(50));
                            assert!(seconds.iter().all(|s| s.load(Ordering::SeqCst) == 0), "a second ran early");
                            firsts[i].fetch_add(1, Ordering::SeqCst);
                            3 * i as u64
                        },
                        |parts| {
                            betweens.fetch_add(1, Ordering::SeqCst);
                            let in_order = parts.iter().enumerate().all(|(i, &p)| p == 3 * i as u64);
                            (in_order, firsts.iter().map(|f| f.load(Ordering::SeqCst)).sum::<usize>())
                        },
                        |i, &(in_order, done)| {
                            assert!(in_order && done == count, "a worker's `between` saw every part, in order");
                            seconds[i].fetch_add(1, Ordering::SeqCst);
                            i as u64 + 1
                        },
                        || 0u64,
                        |a, b| a + b,
                        (0, |_| ()),
                    )
                });
                assert_eq!(shared, (true, count), "`between` saw every first done ({threads} threads)");
                assert_eq!(total, (count as u64) * (count as u64 + 1) / 2);
                assert!(firsts.iter().chain(&seconds).all(|n| n.load(Ordering::SeqCst) == 1));
                // Each worker that joined the region ran `between` once: at least the leader.
                let ran = betweens.load(Ordering::SeqCst);
                assert!((1..=threads).contains(&ran), "{ran} betweens on {threads} threads");
                // Every first slept 50 µs inside some worker's working time, which
                // fits within the region's time on every worker.
                assert!(time.busy_seconds >= count as f64 * 50e-6, "{time:?} for {count} sleeps of 50 µs");
                assert!(time.busy_seconds <= threads as f64 * time.wall_seconds, "{time:?}");
            }
        }
    }

    /// A worker's waits at the barriers are not work: with one long index in each of
    /// the first two phases on two workers, the region's work is the two long ones,
    /// not twice them (each worker waits at one barrier while the other sleeps).
    #[test]
    fn a_wait_at_a_barrier_is_not_counted_as_work() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let long = std::time::Duration::from_millis(50);
        let sleep_at = |i: usize, at: usize| {
            if i == at {
                std::thread::sleep(long)
            }
        };
        let (_, _, thirds, time) = pool.install(|| {
            three_phases(2, |i| sleep_at(i, 0), |_| (), |i, _| sleep_at(i, 1), || (), |_, _| (), (1, |j| j + 7))
        });
        assert_eq!(thirds, [7]);
        let twice = 2.0 * long.as_secs_f64();
        assert!(time.wall_seconds >= twice && time.busy_seconds >= twice, "{time:?}");
        // Counting the waits would make it about four times the long index.
        assert!(time.busy_seconds < 1.6 * twice, "{time:?}");
    }

    /// The third phase runs every index once, after every second, and sees what the
    /// seconds left; its results come back in index order, over pools of one to four.
    #[test]
    fn the_third_phase_runs_once_per_index_after_every_second() {
        for threads in 1..=4 {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let seconds: Vec<AtomicUsize> = (0..40).map(|_| AtomicUsize::new(0)).collect();
            let thirds: Vec<AtomicUsize> = (0..25).map(|_| AtomicUsize::new(0)).collect();
            let (_, total, results, _) = pool.install(|| {
                three_phases(
                    seconds.len(),
                    |_| (),
                    |_| (),
                    |i, _| {
                        std::thread::sleep(std::time::Duration::from_micros(20));
                        seconds[i].store(i + 1, Ordering::Relaxed);
                        1u64
                    },
                    || 0,
                    |a, b| a + b,
                    (thirds.len(), |j: usize| {
                        thirds[j].fetch_add(1, Ordering::Relaxed);
                        // Every second's store is visible here.
                        seconds.iter().enumerate().all(|(i, s)| s.load(Ordering::Relaxed) == i + 1).then_some(j)
                    }),
                )
            });
            assert_eq!(total, 40);
            assert_eq!(results, (0..25).map(Some).collect::<Vec<_>>(), "{threads} threads");
            assert!(thirds.iter().all(|n| n.load(Ordering::Relaxed) == 1));
        }
    }

    /// The two ends never hand out the same index.
    #[test]
    fn the_ends_meet_without_sharing_an_index() {
        let ends = Ends::new(5);
        let taken = [true, false, false, true, true, false].map(|front| ends.take(front));
        assert_eq!(taken, [Some(0), Some(4), Some(3), Some(1), Some(2), None]);
    }

    /// A panic in a first phase reaches the caller instead of leaving the other
    /// workers at the barrier. The region runs on a thread of its own, so that a
    /// region stuck at its barrier fails the test instead of hanging it.
    #[test]
    fn a_panic_in_the_first_phase_ends_the_region() {
        let (send, receive) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| {
                    three_phases(64, |i| assert!(i != 40, "index 40"), |_| (), |_, _| (), || (), |_, _| (), (0, |_| ()))
                })
            }));
            // The pool still works, and so does a region after the panic on its threads.
            let (_, n, _, _) =
                pool.install(|| three_phases(8, |_| (), |_| (), |_, _| 1u32, || 0, |a, b| a + b, (0, |_| ())));
            send.send((result.is_err(), n)).unwrap();
        });
        let outcome = receive.recv_timeout(std::time::Duration::from_secs(60)).expect("the region ended");
        assert_eq!(outcome, (true, 8));
    }
}
