//! Keeping a rayon pool's other workers awake through a progressive solve.
//!
//! A shot is a fraction of a millisecond of parallel work between short serial
//! steps, so each shot opens (and closes) its own parallel region. Between
//! regions rayon parks idle workers after a few microseconds, and waking a parked
//! worker is a futex wake of a halted CPU: on a virtual machine that does not
//! poll before halting (Firecracker's guests boot with
//! `haltpoll.guest_halt_poll_ns=0`) that is tens of microseconds at the start and
//! end of every shot (the measurements are in ARCHITECTURE.md, "Threads").
//!
//! [`KeepAwake`] does in user space what halt polling does in the kernel: while it
//! lives, every other worker of the pool runs a loop that takes pending rayon work
//! as soon as it appears ([`rayon::yield_now`]) and otherwise yields its CPU to
//! any other thread that wants it, so that it never parks. Results do not depend
//! on it: which worker runs a task never changes what the task computes.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

thread_local! {
    /// How many [`KeepAwake`]s this thread holds (solves it is leading).
    static LEADING: Cell<u32> = const { Cell::new(0) };
}

/// While alive, keeps the current rayon pool's other workers from parking.
///
/// Create it on the thread that leads the solve and drop it when the solve ends
/// (dropping also happens on unwinding, so a panic does not leave workers
/// spinning). In a pool of one thread it does nothing.
#[derive(Debug)]
pub(crate) struct KeepAwake {
    shared: Option<Arc<Shared>>,
}

/// What the leader and the waiting workers share.
#[derive(Debug, Default)]
struct Shared {
    /// Set when the solve ends: the workers leave their loops.
    done: AtomicBool,
    /// How many workers are in their loops now.
    waiting: AtomicUsize,
}

impl KeepAwake {
    /// Starts the other workers of the current pool (the global pool when called
    /// from outside any) on their wait loops.
    pub(crate) fn start() -> KeepAwake {
        LEADING.set(LEADING.get() + 1);
        if rayon::current_num_threads() < 2 {
            return KeepAwake { shared: None };
        }
        let shared = Arc::new(Shared::default());
        let theirs = shared.clone();
        rayon::spawn_broadcast(move |_| {
            // A thread leading a solve of its own must not wait here: its solve would
            // be stuck beneath this loop (it may pick this job up while it waits for
            // a task of its own), and the two solves could wait on each other.
            if LEADING.get() > 0 {
                return;
            }
            theirs.waiting.fetch_add(1, Ordering::AcqRel);
            while !theirs.done.load(Ordering::Acquire) {
                if rayon::yield_now() != Some(rayon::Yield::Executed) {
                    std::thread::yield_now();
                }
            }
            theirs.waiting.fetch_sub(1, Ordering::AcqRel);
        });
        KeepAwake { shared: Some(shared) }
    }

    /// How many workers are in their wait loops now (zero in a pool of one).
    #[cfg(test)]
    fn waiting(&self) -> usize {
        self.shared.as_ref().map_or(0, |s| s.waiting.load(Ordering::Acquire))
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        if let Some(shared) = &self.shared {
            shared.done.store(true, Ordering::Release);
        }
        LEADING.set(LEADING.get() - 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Work enough that the other worker steals some of it (and its leader waits).
    fn task(shot: u64, i: u64, k: u64) -> u64 {
        (0..200u64).fold(i * shot + k, |h, j| h.rotate_left(5) ^ j.wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    /// Solves leading at once on both workers of a pool, each with many short
    /// parallel loops inside, all finish: no solve waits beneath another's loop.
    #[test]
    fn concurrent_leaders_do_not_deadlock() {
        use rayon::prelude::*;
        // On its own thread, so that a deadlock fails the test rather than hanging it.
        let (send, receive) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
            let sums: Vec<u64> = pool.install(|| {
                (0..16u32)
                    .into_par_iter()
                    .with_max_len(1)
                    .map(|k| {
                        let k = u64::from(k);
                        let _awake = KeepAwake::start();
                        (0..64u64)
                            .map(|shot| {
                                (0..256u32)
                                    .into_par_iter()
                                    .with_max_len(8)
                                    .map(|i| task(shot, u64::from(i), k))
                                    .reduce(|| 0, u64::wrapping_add)
                            })
                            .fold(0, u64::wrapping_add)
                    })
                    .collect()
            });
            send.send(sums).ok();
        });
        let sums = receive.recv_timeout(std::time::Duration::from_secs(60)).expect("deadlocked: no result in 60 s");
        let expected: Vec<u64> = (0..16u64)
            .map(|k| {
                (0..64u64)
                    .map(|shot| (0..256u64).map(|i| task(shot, i, k)).fold(0, u64::wrapping_add))
                    .fold(0, u64::wrapping_add)
            })
            .collect();
        assert_eq!(sums, expected);
    }

    /// Waits up to 10 s for `condition`; whether it came true.
    fn eventually(condition: impl Fn() -> bool) -> bool {
        let start = std::time::Instant::now();
        while start.elapsed().as_secs() < 10 {
            if condition() {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        false
    }

    /// The other worker enters its loop while the guard lives and leaves it when the
    /// guard is dropped; the leader never waits in one.
    #[test]
    fn workers_wait_while_it_lives_and_leave_when_dropped() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
        let (entered, shared) = pool.install(|| {
            let awake = KeepAwake::start();
            let entered = eventually(|| awake.waiting() == 1);
            (entered, awake.shared.clone().expect("two threads"))
        });
        assert!(entered, "the other worker never entered its wait loop");
        assert!(eventually(|| shared.waiting.load(Ordering::Acquire) == 0), "a worker stayed in its loop");
        assert_eq!(pool.broadcast(|ctx| ctx.index()), vec![0, 1]);
    }

    /// In a pool of one thread nothing waits.
    #[test]
    fn one_thread_starts_nothing() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
        assert!(pool.install(|| KeepAwake::start().shared.is_none()));
    }
}
