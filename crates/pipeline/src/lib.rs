//! The pipeline that `render`, `compare`, `mirrors-study` and `bench` call:
//! settings resolved (flag over scene file over default, [`settings`]), the scene
//! loaded, meshed and checked against memory, the backend built ([`prepare`]),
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
