//! The batch ray-casting interface every traversal backend implements.

use glam::Vec3;

/// A ray segment `origin + t·direction` for `t` in `[t_min, t_max]`.
/// `direction` need not be unit length; `t` is in units of it.
///
/// Laid out as the origin and `t_min`, then the direction and `t_max`, 16 bytes
/// each: the order of Embree's `RTCRay` and of most SIMD traversals, so that a
/// backend stages a batch in its own layout with whole 16-byte moves.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Ray {
    pub origin: Vec3,
    pub t_min: f32,
    pub direction: Vec3,
    pub t_max: f32,
}

/// The closest intersection of a ray with the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// Index of the element (triangle) hit, as in `Mesh::elements`.
    pub element: u32,
    /// Barycentric weights of the element's second and third vertex; the first gets `1 − u − v`.
    pub u: f32,
    pub v: f32,
}

/// What a batch of rays looks like, so a backend can pick its traversal mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coherence {
    /// Neighbouring rays have nearby origins and directions (camera rays).
    Coherent,
    /// No such structure (visibility rays, bounces).
    Incoherent,
}

/// What kind of query a batch of rays is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Query {
    /// Whether anything lies on each segment.
    Occluded,
    /// The closest hit of each ray.
    ClosestHit(Coherence),
}

/// A batch of rays already in a backend's own layout, for the bare-loop baseline
/// of the benchmarks: tracing it runs the backend's plainest loop and nothing else.
pub trait StagedBatch: Send {
    /// Traces every ray once; returns how many were occluded (or hit something).
    /// Tracing may consume the staged rays (Embree shortens them): stage afresh to trace again.
    fn trace(&mut self) -> usize;
}

/// A traversal backend: closest hit and occlusion over batches of rays.
///
/// Implementations must be deterministic (the same ray gives the same answer
/// whatever the batch or thread) and safe to call from many threads at once.
pub trait RayCaster: Send + Sync {
    /// Short name for reports (`"embree"`).
    fn name(&self) -> &'static str;

    /// Bytes the backend holds for the mesh: its acceleration structure and its own
    /// copy of the triangles (0 where it cannot tell).
    fn memory_bytes(&self) -> u64 {
        0
    }

    /// Finds the closest hit of each ray. Precondition: `hits.len() == rays.len()`.
    fn closest_hits(&self, rays: &[Ray], coherence: Coherence, hits: &mut [Option<Hit>]);

    /// Whether each ray meets anything in `[t_min, t_max]`. Precondition: `occluded.len() == rays.len()`.
    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]);

    /// Converts `rays` into this backend's own layout for `query`, untimed, so that
    /// [`StagedBatch::trace`] times the bare traversal: the baseline that "renderer /
    /// bare" in the benchmarks is measured against.
    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_>;
}
