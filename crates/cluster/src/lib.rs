//! The ranks of one job and the few collective operations the distributed passes
//! use ([`Ranks`]): every rank runs the same program over the same scene, does its
//! share of the work ([`share`]) and exchanges what it found.
//!
//! Three implementations: [`Single`] (one process, every collective a copy),
//! [`ThreadRanks`] (ranks simulated by threads of one process, for tests without
//! MPI) and, in the `espelho` program built with the `mpi` feature, MPI itself
//! (`src/mpi.rs`, over rsmpi). The passes are written once against the trait.

use std::fmt::Debug;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Barrier, Mutex};

/// The ranks of a job, as one rank sees them. Every rank must make the same
/// collective calls in the same order (as with MPI).
pub trait Ranks: Debug + Send + Sync {
    /// This rank's number, `0..size()`; rank 0 writes the outputs.
    fn rank(&self) -> usize;
    /// How many ranks the job has (at least one).
    fn size(&self) -> usize;
    /// Every rank's `local`, concatenated in rank order, on every rank (MPI_Allgatherv).
    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64>;
    /// [`Ranks::all_gather_f64`] of integers.
    fn all_gather_u64(&self, local: &[u64]) -> Vec<u64>;
    /// Every rank's `local` concatenated in rank order on rank 0, `None` elsewhere (MPI_Gatherv).
    fn gather_f64(&self, local: &[f64]) -> Option<Vec<f64>>;
    /// Rank 0's `value` on every rank (MPI_Bcast).
    fn broadcast_u64(&self, value: u64) -> u64;
    /// Bytes this rank has sent in collectives so far (what a network would carry).
    fn bytes_sent(&self) -> u64;

    /// Whether this rank writes the outputs and speaks on the terminal.
    fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// The sum over ranks of each of `local`'s integers, on every rank (exact, so the
    /// order of the sum does not matter).
    fn all_sum_u64(&self, local: &[u64]) -> Vec<u64> {
        let all = self.all_gather_u64(local);
        let mut sum = vec![0u64; local.len()];
        for part in all.chunks_exact(local.len().max(1)) {
            for (s, &x) in sum.iter_mut().zip(part) {
                *s += x;
            }
        }
        sum
    }

    /// Rank 0's flag on every rank: what a decision taken on one clock (a time
    /// budget, an interrupt) must be, so that every rank stops at the same step.
    fn agree(&self, flag: bool) -> bool {
        self.broadcast_u64(flag as u64) != 0
    }
}

/// This rank's share of `count` items split into runs of `block` (the last may be
/// shorter): contiguous, in rank order, sizes differing by at most one block. Block
/// boundaries are kept so that work done in fixed blocks is the same work whatever
/// the rank count.
pub fn share(count: usize, block: usize, rank: usize, size: usize) -> Range<usize> {
    let block = block.max(1);
    let blocks = count.div_ceil(block);
    let (per, extra) = (blocks / size, blocks % size);
    let first = rank * per + rank.min(extra);
    let last = first + per + usize::from(rank < extra);
    (first * block).min(count)..(last * block).min(count)
}

/// `count` items in blocks of `block` dealt to the ranks in turn (block `b` to rank
/// `b mod size`): a share in which every rank gets some of every part of a list,
/// so that work that grows along it (furniture after walls) is spread evenly.
#[derive(Debug, Clone, Copy)]
pub struct Dealt {
    pub count: usize,
    pub block: usize,
    pub rank: usize,
    pub size: usize,
}

impl Dealt {
    /// `count` items in blocks of `block` (at least one), as `ranks` deal them.
    pub fn new(count: usize, block: usize, ranks: &dyn Ranks) -> Dealt {
        Dealt { count, block: block.max(1), rank: ranks.rank(), size: ranks.size() }
    }

    /// Whether block `b` is this rank's.
    pub fn owns(&self, b: usize) -> bool {
        b % self.size == self.rank
    }

    /// The items of block `b`.
    pub fn block_range(&self, b: usize) -> Range<usize> {
        (b * self.block).min(self.count)..((b + 1) * self.block).min(self.count)
    }

    /// This rank's items of `values` (`width` values an item), block after block.
    pub fn own<T: Copy>(&self, values: &[T], width: usize) -> Vec<T> {
        let blocks = self.count.div_ceil(self.block);
        (0..blocks)
            .filter(|&b| self.owns(b))
            .flat_map(|b| {
                let r = self.block_range(b);
                values[r.start * width..r.end * width].iter().copied()
            })
            .collect()
    }

    /// Every rank's [`Dealt::own`], concatenated in rank order (an all-gather of
    /// them), put back in item order.
    pub fn reassemble<T: Copy + Default>(&self, all: &[T], width: usize) -> Vec<T> {
        let blocks = self.count.div_ceil(self.block);
        let mut out = vec![T::default(); self.count * width];
        let mut at = 0;
        for rank in 0..self.size {
            for b in (rank..blocks).step_by(self.size) {
                let r = self.block_range(b);
                let n = r.len() * width;
                out[r.start * width..r.end * width].copy_from_slice(&all[at..at + n]);
                at += n;
            }
        }
        out
    }
}

/// One process, one rank: every collective is a copy.
#[derive(Debug, Clone, Copy, Default)]
pub struct Single;

impl Ranks for Single {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
        local.to_vec()
    }
    fn all_gather_u64(&self, local: &[u64]) -> Vec<u64> {
        local.to_vec()
    }
    fn gather_f64(&self, local: &[f64]) -> Option<Vec<f64>> {
        Some(local.to_vec())
    }
    fn broadcast_u64(&self, value: u64) -> u64 {
        value
    }
    fn bytes_sent(&self) -> u64 {
        0
    }
}

/// What the threads of a [`ThreadRanks`] job share: one slot per rank, and a barrier.
#[derive(Debug)]
struct Exchange {
    slots: Mutex<Vec<Vec<u64>>>,
    barrier: Barrier,
}

/// Ranks simulated by the threads of one process ([`ThreadRanks::run`]): the same
/// collectives as MPI, through shared memory, so that the distributed code paths
/// are tested without MPI.
#[derive(Debug)]
pub struct ThreadRanks {
    rank: usize,
    size: usize,
    exchange: Arc<Exchange>,
    sent: AtomicU64,
}

impl ThreadRanks {
    /// Runs `job` on `size` ranks, one thread each, and returns each rank's result in
    /// rank order. Precondition: `size ≥ 1`. A panic on any rank is raised here.
    ///
    /// Each rank runs in a rayon pool of its own of one thread, as each process of
    /// an MPI job has its own pool: ranks sharing one pool could wait on each
    /// other, one blocked in a collective while holding workers the other needs.
    pub fn run<T: Send>(size: usize, job: impl Fn(&ThreadRanks) -> T + Sync) -> Vec<T> {
        let exchange = Arc::new(Exchange { slots: Mutex::new(vec![Vec::new(); size]), barrier: Barrier::new(size) });
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..size)
                .map(|rank| {
                    let ranks = ThreadRanks { rank, size, exchange: exchange.clone(), sent: AtomicU64::new(0) };
                    let job = &job;
                    scope.spawn(move || {
                        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a rayon pool");
                        pool.install(|| job(&ranks))
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
        })
    }

    /// Puts `local` in this rank's slot, waits for every rank, and returns every
    /// slot, in rank order (to `reader` ranks only: `None` elsewhere).
    fn exchange(&self, local: Vec<u64>, reader: Option<usize>) -> Option<Vec<Vec<u64>>> {
        self.sent.fetch_add(8 * local.len() as u64, Ordering::Relaxed);
        self.exchange.slots.lock().unwrap_or_else(|e| e.into_inner())[self.rank] = local;
        self.exchange.barrier.wait();
        let all = (reader.is_none() || reader == Some(self.rank))
            .then(|| self.exchange.slots.lock().unwrap_or_else(|e| e.into_inner()).clone());
        // Nobody writes the next exchange's slots before everyone has read these.
        self.exchange.barrier.wait();
        all
    }
}

impl Ranks for ThreadRanks {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
        let all = self.exchange(local.iter().map(|x| x.to_bits()).collect(), None).unwrap_or_default();
        all.concat().into_iter().map(f64::from_bits).collect()
    }
    fn all_gather_u64(&self, local: &[u64]) -> Vec<u64> {
        self.exchange(local.to_vec(), None).unwrap_or_default().concat()
    }
    fn gather_f64(&self, local: &[f64]) -> Option<Vec<f64>> {
        let all = self.exchange(local.iter().map(|x| x.to_bits()).collect(), Some(0))?;
        Some(all.concat().into_iter().map(f64::from_bits).collect())
    }
    fn broadcast_u64(&self, value: u64) -> u64 {
        let local = if self.rank == 0 { vec![value] } else { Vec::new() };
        self.exchange(local, None).unwrap_or_default()[0][0]
    }
    fn bytes_sent(&self) -> u64 {
        self.sent.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_cover_the_items_once_in_order_on_block_boundaries() {
        for count in [0, 1, 15, 16, 17, 1000, 1023] {
            for size in 1..6 {
                let mut next = 0;
                for rank in 0..size {
                    let r = share(count, 16, rank, size);
                    assert_eq!(r.start, next, "count {count}, size {size}, rank {rank}");
                    assert!(r.start % 16 == 0 || r.start == count);
                    next = r.end;
                }
                assert_eq!(next, count);
                let lens: Vec<usize> = (0..size).map(|k| share(count, 16, k, size).len().div_ceil(16)).collect();
                let (lo, hi) = (lens.iter().min().unwrap(), lens.iter().max().unwrap());
                assert!(hi - lo <= 1, "blocks per rank {lens:?}");
            }
        }
    }

    #[test]
    fn dealt_blocks_reassemble_in_item_order() {
        for (count, size) in [(0, 2), (5, 3), (1000, 2), (1000, 3), (1023, 4)] {
            let values: Vec<u64> = (0..2 * count as u64).collect();
            let results = ThreadRanks::run(size, |ranks| {
                let dealt = Dealt::new(count, 16, ranks);
                let all = ranks.all_gather_u64(&dealt.own(&values, 2));
                dealt.reassemble(&all, 2)
            });
            assert!(results.iter().all(|r| *r == values), "{count} items on {size} ranks");
        }
    }

    #[test]
    fn thread_ranks_gather_in_rank_order_and_agree_on_rank_zero() {
        let results = ThreadRanks::run(3, |ranks| {
            let r = ranks.rank() as f64;
            let all = ranks.all_gather_f64(&vec![r; ranks.rank() + 1]);
            let root = ranks.gather_f64(&[r * 10.0]);
            let sum = ranks.all_sum_u64(&[1, ranks.rank() as u64]);
            let flag = ranks.agree(ranks.rank() == 0);
            (all, root, sum, flag)
        });
        for (rank, (all, root, sum, flag)) in results.into_iter().enumerate() {
            assert_eq!(all, vec![0.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
            assert_eq!(root, (rank == 0).then(|| vec![0.0, 10.0, 20.0]));
            assert_eq!(sum, vec![3, 3]);
            assert!(flag, "rank 0's flag everywhere");
        }
    }
}
