//! The first pass of espelho: progressive-refinement radiosity \[CCWG88\] with
//! ray-traced patch-to-vertex form factors \[WEH89\], as docs/method.md states it.
//!
//! Diffuse elements receive at their vertices and shoot in patches (groups of a
//! surface's elements, [`espelho_scene::Patches`]); with adaptive subdivision
//! ([`refine`]) the mesh is cut finer between rounds of shooting. Every
//! quantity is accumulated in f64 per RGB channel. Mirrors never shoot and never
//! receive; with [`MirrorMode::Off`] they only block and absorb, otherwise the
//! [`mirrors`] module carries light from each shooter through them to diffuse
//! receivers.
//!
//! One concept per file: the equations ([`form_factor`]), the settings, the
//! receivers, one shot ([`shoot`]), the gather between shots ([`gather`]), the
//! ambient term, overshooting ([`overshoot`]), the loop ([`Solver`]) and what it
//! returns, refinement between rounds ([`refine`]), a shot's two phases in one parallel
//! region (`region`), a shot shared among the ranks of a job (`dealt`); mirror transport ([`mirrors`]) and
//! mirror subdivision ([`adapt`]).

pub mod adapt;
mod ambient;
pub mod analytic;
mod awake;
mod dealt;
pub mod form_factor;
pub mod gather;
pub mod groups;
mod jacobi;
mod links;
pub mod mirrors;
mod moments;
pub mod overshoot;
mod receivers;
pub mod refine;
mod region;
pub mod sampling;
mod settings;
pub mod shoot;
mod solution;
mod solver;
pub mod visibility;

pub use jacobi::JacobiSolver;
pub use mirrors::{MirrorBalance, MirrorMode};
pub use receivers::LIMIT_OFFSET;
pub use settings::{Accumulation, FirstPassMethod, Importance, SolverSettings};
pub use solution::{
    ImportanceCounts, LightBalance, LinkCounts, MirrorReport, NoiseReport, ShotPhases, Snapshot, Solution, SolverStats,
    StochasticCounts, StopReason,
};
pub use solver::Solver;
pub use visibility::{VisibilityCounts, VisibilityMode};
