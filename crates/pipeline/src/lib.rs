//! The pipeline that `render`, `compare`, `mirrors-study` and `bench` call:
//! settings resolved (flag over scene file over default, [`settings`]), the scene
//! loaded, meshed and checked against memory, the backend built ([`mod@prepare`]),
//! then the first pass and the view pass, or the path tracer, and the outputs
//! with their report ([`render`], [`report`]). Progress goes to the terminal
//! ([`progress`]); Ctrl-C sets [`INTERRUPTED`].

pub mod prepare;
pub mod progress;
pub mod render;
pub mod report;
pub mod settings;

use std::sync::atomic::AtomicBool;

pub use prepare::{prepare, Phase, Prepared, Request, SceneArgs};
pub use progress::Progress;
pub use settings::{Flags, RunSettings};

/// Set by the first Ctrl-C: long work stops at its next check and writes what it has,
/// marked partial. A second Ctrl-C exits at once (outputs are written atomically, so
/// no file is left half-written either way).
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Set on the ranks of an MPI job other than rank 0: they print no progress, no
/// stage lines and no warnings (rank 0 prints them once for the job).
pub static QUIET: AtomicBool = AtomicBool::new(false);

/// Whether this process prints progress and warnings (see [`QUIET`]).
pub fn speaks() -> bool {
    !QUIET.load(std::sync::atomic::Ordering::Relaxed)
}

/// The process's peak resident set size in bytes, from `/proc/self/status`
/// (`VmHWM`, Linux); `None` where the system does not tell.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
