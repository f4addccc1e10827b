//! Ray casting for espelho: a batch interface ([`RayCaster`]) with Embree 3
//! behind it, robust ray spawning, the pinhole camera, and the view pass.

pub mod camera;
pub mod caster;
pub mod embree;
pub mod offset;
pub mod path;
pub mod record;
pub mod sampling;
pub mod view;

pub use caster::{Coherence, Hit, Ray, RayCaster};

use espelho_scene::Mesh;

/// The traversal backends that can be chosen at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Embree,
}

impl Backend {
    /// All backends, for `--backend` and reports.
    pub const ALL: &'static [Backend] = &[Backend::Embree];

    pub fn name(self) -> &'static str {
        match self {
            Backend::Embree => "embree",
        }
    }

    /// Parses a backend name as given on the command line.
    pub fn from_name(name: &str) -> Option<Backend> {
        Backend::ALL.iter().copied().find(|b| b.name() == name)
    }

    /// Builds this backend's acceleration structure over the mesh.
    pub fn build(self, mesh: &Mesh) -> Result<Box<dyn RayCaster>, String> {
        match self {
            Backend::Embree => {
                embree::EmbreeCaster::new(mesh).map(|c| Box::new(c) as Box<dyn RayCaster>).map_err(|e| e.to_string())
            }
        }
    }
}
