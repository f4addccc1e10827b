//! The ranks of an MPI job (`--features mpi`): [`espelho_cluster::Ranks`] over
//! rsmpi's world communicator, and what the program does differently under
//! `mpirun` (only rank 0 speaks; a panic anywhere aborts the job).

#![allow(unsafe_code)]

use std::sync::Mutex;

use espelho_cluster::Ranks;
use mpi::collective::{CommunicatorCollectives, Root};
use mpi::datatype::PartitionMut;
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::Count;

/// The world communicator of an MPI job initialised with `MPI_THREAD_SERIALIZED`.
/// Every call goes through the lock, so at most one thread is in MPI at a time.
pub struct MpiRanks {
    world: Mutex<SimpleCommunicator>,
    rank: usize,
    size: usize,
    sent: std::sync::atomic::AtomicU64,
}

// SAFETY: the communicator is a handle to MPI's world communicator, valid from
// initialisation until `MPI_Finalize`, which runs when the `Universe` that `main`
// holds is dropped, after every `MpiRanks` (it is created after the universe and
// dropped before it). MPI was initialised with `MPI_THREAD_SERIALIZED`, which lets
// any thread call it so long as no two do at once, and the mutex makes that so.
unsafe impl Send for MpiRanks {}
// SAFETY: as above; `&MpiRanks` reaches MPI only through the mutex.
unsafe impl Sync for MpiRanks {}

impl std::fmt::Debug for MpiRanks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpiRanks").field("rank", &self.rank).field("size", &self.size).finish_non_exhaustive()
    }
}

impl MpiRanks {
    /// The world of `universe`.
    pub fn new(universe: &mpi::environment::Universe) -> MpiRanks {
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        MpiRanks { world: Mutex::new(world), rank, size, sent: Default::default() }
    }

    fn world(&self) -> std::sync::MutexGuard<'_, SimpleCommunicator> {
        self.world.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn count(&self, bytes: usize) {
        self.sent.fetch_add(bytes as u64, std::sync::atomic::Ordering::Relaxed);
    }

    /// Every rank's `local` (of varying lengths) concatenated in rank order.
    fn all_gather<T: mpi::datatype::Equivalence + Copy + Default>(&self, local: &[T]) -> Vec<T> {
        let world = self.world();
        let mut counts = vec![0 as Count; self.size];
        world.all_gather_into(&(local.len() as Count), &mut counts[..]);
        let displs: Vec<Count> = counts.iter().scan(0, |at, &c| Some(std::mem::replace(at, *at + c))).collect();
        let mut all = vec![T::default(); counts.iter().map(|&c| c as usize).sum()];
        let mut partition = PartitionMut::new(&mut all[..], counts, displs);
        world.all_gather_varcount_into(local, &mut partition);
        self.count(std::mem::size_of_val(local) * (self.size - 1));
        all
    }
}

impl Ranks for MpiRanks {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
        self.all_gather(local)
    }
    fn all_gather_u64(&self, local: &[u64]) -> Vec<u64> {
        self.all_gather(local)
    }
    fn gather_f64(&self, local: &[f64]) -> Option<Vec<f64>> {
        let world = self.world();
        let root = world.process_at_rank(0);
        let n = local.len() as Count;
        if self.rank != 0 {
            root.gather_into(&n);
            root.gather_varcount_into(local);
            self.count(std::mem::size_of_val(local));
            return None;
        }
        let mut counts = vec![0 as Count; self.size];
        root.gather_into_root(&n, &mut counts[..]);
        let displs: Vec<Count> = counts.iter().scan(0, |at, &c| Some(std::mem::replace(at, *at + c))).collect();
        let mut all = vec![0.0f64; counts.iter().map(|&c| c as usize).sum()];
        let mut partition = PartitionMut::new(&mut all[..], counts, displs);
        root.gather_varcount_into_root(local, &mut partition);
        Some(all)
    }
    fn broadcast_u64(&self, value: u64) -> u64 {
        let world = self.world();
        let mut value = value;
        world.process_at_rank(0).broadcast_into(&mut value);
        if self.rank == 0 {
            self.count(8 * (self.size - 1));
        }
        value
    }
    fn bytes_sent(&self) -> u64 {
        self.sent.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// On rank 0: when mpirun stops the job (it sends SIGTERM to the ranks still
/// running once one has died or failed), says so and exits, rather than vanishing
/// without a word. Nothing is half-written: outputs are renamed into place whole.
pub fn explain_termination() {
    let Ok(mut signals) = signal_hook::iterator::Signals::new([signal_hook::consts::SIGTERM]) else {
        return;
    };
    std::thread::spawn(move || {
        if signals.forever().next().is_some() {
            eprintln!(
                "espelho: error: the job was stopped (SIGTERM, which mpirun sends when another rank has ended; its account is mpirun's message); no output file is left half-written"
            );
            std::process::exit(143);
        }
    });
}

/// Ends the whole job when any rank panics: the panic is printed with the rank's
/// number and `MPI_Abort` stops every rank (mpirun then exits non-zero), rather
/// than leaving the others waiting in a collective for ever.
pub fn abort_on_panic(rank: usize) {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        eprintln!("espelho: rank {rank}: fatal error, stopping every rank of the job");
        default(info);
        SimpleCommunicator::world().abort(101);
    }));
}
