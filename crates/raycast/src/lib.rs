//! Ray casting for espelho, the crate every pass stands on: a batch interface
//! ([`RayCaster`]) with three traversals behind it (Embree 3, in each of its ways of
//! taking rays; the `obvhs` crate's BVH; and `bvh4`, `obvhs`'s tree in 4-wide nodes
//! with our own SIMD traversal, both in Rust with a watertight triangle test),
//! robust ray spawning from floating-point error bounds ([`offset`]),
//! deterministic random streams ([`sampling`]), recording and timing casters for
//! benchmarks ([`record`]), and the bare traversal loops the benchmarks compare
//! against ([`StagedBatch`]).
//!
//! The backends' own types stay in this crate: callers see only [`Ray`], [`Hit`],
//! [`RayCaster`] and [`Backend`].

mod bvh;
mod bvh4;
pub mod caster;
mod embree;
pub mod offset;
mod per_ray;
pub mod record;
pub mod sampling;
mod watertight;

pub use caster::{Coherence, Hit, Query, Ray, RayCaster, StagedBatch};

pub use embree::EmbreeQuery;
use espelho_scene::Mesh;
use per_ray::PerRay;

/// A backend could not build its acceleration structure over a mesh.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The mesh has no elements to build over.
    #[error("the mesh has no elements")]
    EmptyMesh,
    /// Embree refused a step of the build.
    #[error("Embree: {step}: {detail}")]
    Embree {
        /// What was being done (`"creating the device"`, …).
        step: &'static str,
        detail: String,
    },
}

/// The traversal backends that can be chosen at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// Embree 3, its rays handed over in the given form.
    Embree(EmbreeQuery),
    /// The `obvhs` crate's compressed 8-wide BVH and its traversal, in Rust.
    Obvhs,
    /// `obvhs`'s binary tree collapsed into 4-wide uncompressed nodes, with
    /// espelho's own SIMD traversal, in Rust.
    Bvh4,
}

impl Backend {
    /// Embree, one ray per call: the default.
    pub const EMBREE: Backend = Backend::Embree(EmbreeQuery::Single);

    /// Every traversal, each once (Embree one ray per call): what the known-answer
    /// tests run over.
    pub const ALL: &'static [Backend] = &[Backend::EMBREE, Backend::Obvhs, Backend::Bvh4];

    /// Every backend `--backend` takes: the traversals, and Embree with each of its
    /// other ways of taking rays.
    pub const EVERY: &'static [Backend] = &[
        Backend::EMBREE,
        Backend::Embree(EmbreeQuery::Packet4),
        Backend::Embree(EmbreeQuery::Packet8),
        Backend::Embree(EmbreeQuery::Packet16),
        Backend::Embree(EmbreeQuery::Stream),
        Backend::Obvhs,
        Backend::Bvh4,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Embree(EmbreeQuery::Single) => "embree",
            Backend::Embree(EmbreeQuery::Packet4) => "embree-packet4",
            Backend::Embree(EmbreeQuery::Packet8) => "embree-packet8",
            Backend::Embree(EmbreeQuery::Packet16) => "embree-packet16",
            Backend::Embree(EmbreeQuery::Stream) => "embree-stream",
            Backend::Obvhs => "obvhs",
            Backend::Bvh4 => "bvh4",
        }
    }

    /// Whether this backend answers every ray as exactly as Embree's one-ray calls:
    /// watertight, no occluder missed away from a segment's ends. Embree's stream
    /// form is not (`crates/raycast/tests/backends.rs` measures its misses).
    pub fn exact(self) -> bool {
        self != Backend::Embree(EmbreeQuery::Stream)
    }

    /// Parses a backend name as given on the command line, or says which there are.
    pub fn parse(name: &str) -> Result<Backend, String> {
        Backend::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = Backend::EVERY.iter().map(|b| b.name()).collect();
            format!("unknown backend `{name}` (expected one of: {})", names.join(", "))
        })
    }

    /// Parses a backend name as given on the command line.
    pub fn from_name(name: &str) -> Option<Backend> {
        Backend::EVERY.iter().copied().find(|b| b.name() == name)
    }

    /// Builds this backend's acceleration structure over the mesh.
    pub fn build(self, mesh: &Mesh) -> Result<Box<dyn RayCaster>, BuildError> {
        if mesh.elements.is_empty() {
            return Err(BuildError::EmptyMesh);
        }
        match self {
            Backend::Embree(query) => Ok(Box::new(embree::EmbreeCaster::new(mesh, query)?)),
            Backend::Obvhs => Ok(Box::new(PerRay(bvh::ObvhsCaster::new(mesh)))),
            Backend::Bvh4 => Ok(Box::new(PerRay(bvh4::Bvh4Caster::new(mesh)))),
        }
    }
}

/// A way to build a caster over a mesh, for work that meshes more than once
/// (adaptive subdivision rebuilds the caster after each refinement).
pub trait BuildCaster: Sync {
    /// Builds a caster over `mesh`.
    fn build_caster(&self, mesh: &Mesh) -> Result<Box<dyn RayCaster>, BuildError>;
}

impl BuildCaster for Backend {
    fn build_caster(&self, mesh: &Mesh) -> Result<Box<dyn RayCaster>, BuildError> {
        self.build(mesh)
    }
}

/// Runs `test` once for every backend: the one helper that known-answer tests use,
/// so each runs over every traversal there is (and a new backend is tested by adding
/// it to [`Backend::ALL`]).
pub fn each_backend(mut test: impl FnMut(Backend)) {
    for &backend in Backend::ALL {
        test(backend);
    }
}
