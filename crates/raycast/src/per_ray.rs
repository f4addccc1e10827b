//! The batch interface over a backend that answers one ray at a time: the two
//! pure-Rust backends share it, so their batch loops, staging and bare baseline are
//! one piece of code.

use crate::caster::{Coherence, Hit, Query, Ray, RayCaster, StagedBatch};

/// A traversal that answers one ray at a time.
pub(crate) trait SingleRay: Send + Sync {
    /// Short name for reports.
    const NAME: &'static str;

    /// Scratch space a traversal reuses from ray to ray of a batch (its stack).
    type Scratch: Default;

    /// Bytes held for the mesh (tree and triangles).
    fn memory_bytes(&self) -> u64;

    /// The closest hit of `ray` in `[t_min, t_max]`, if any.
    fn closest(&self, ray: &Ray, scratch: &mut Self::Scratch) -> Option<Hit>;

    /// Whether anything lies on `ray`'s segment `[t_min, t_max]`.
    fn any(&self, ray: &Ray, scratch: &mut Self::Scratch) -> bool;
}

/// A [`SingleRay`] traversal behind the batch interface.
pub(crate) struct PerRay<T>(pub(crate) T);

impl<T: std::fmt::Debug> std::fmt::Debug for PerRay<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// Closest hits over a batch: the one loop of the renderer and of the bare baseline
/// (never inlined, so that both run the same machine code).
#[inline(never)]
fn intersect_all<T: SingleRay>(caster: &T, rays: &[Ray], hits: &mut [Option<Hit>]) {
    let mut scratch = T::Scratch::default();
    for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
        *hit = caster.closest(ray, &mut scratch);
    }
}

/// Occlusion over a batch: the one loop of the renderer and of the bare baseline.
#[inline(never)]
fn occlude_all<T: SingleRay>(caster: &T, rays: &[Ray], occluded: &mut [bool]) {
    let mut scratch = T::Scratch::default();
    for (ray, answer) in rays.iter().zip(occluded.iter_mut()) {
        *answer = caster.any(ray, &mut scratch);
    }
}

/// A batch staged for the bare loop. These backends read [`Ray`] as it is, so
/// staging is a copy and the bare loop is the renderer's.
struct Staged<'a, T> {
    caster: &'a T,
    query: Query,
    rays: Vec<Ray>,
    hits: Vec<Option<Hit>>,
    occluded: Vec<bool>,
}

impl<T: SingleRay> StagedBatch for Staged<'_, T> {
    fn trace(&mut self) -> usize {
        match self.query {
            Query::Occluded => {
                occlude_all(self.caster, &self.rays, &mut self.occluded);
                self.occluded.iter().filter(|&&o| o).count()
            }
            Query::ClosestHit(_) => {
                intersect_all(self.caster, &self.rays, &mut self.hits);
                self.hits.iter().filter(|h| h.is_some()).count()
            }
        }
    }
}

impl<T: SingleRay> RayCaster for PerRay<T> {
    fn name(&self) -> &'static str {
        T::NAME
    }

    fn memory_bytes(&self) -> u64 {
        self.0.memory_bytes()
    }

    fn closest_hits(&self, rays: &[Ray], _coherence: Coherence, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        intersect_all(&self.0, rays, hits);
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        occlude_all(&self.0, rays, occluded);
    }

    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_> {
        Box::new(Staged {
            caster: &self.0,
            query,
            rays: rays.to_vec(),
            hits: vec![None; rays.len()],
            occluded: vec![false; rays.len()],
        })
    }
}
