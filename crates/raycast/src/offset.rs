//! Robust ray spawning: offsets from floating-point error bounds, not fixed epsilons.
//!
//! The mesh is exact in f64 but Embree stores it and intersects it in f32. A
//! point on an element, as Embree sees the element, is therefore uncertain by
//! the rounding of the element's corners to f32 plus the rounding in Embree's
//! own triangle test. Following pbrt-v4 (§6.8), the bound is `γ_n · s` where
//! `s` is the largest coordinate magnitude of the element's corners and
//! `γ_n = nε/(1 − nε)` with ε = 2⁻²⁴ the f32 unit roundoff. n = 16 covers the
//! corner rounding (1), the ray origin's rounding (1), Embree's watertight test
//! (pbrt bounds its own at 7) and leaves a margin of two.

use glam::DVec3;

use crate::caster::Ray;

/// γ_n = nε/(1 − nε) for the f32 unit roundoff ε = 2⁻²⁴ (pbrt-v4, Eq. 6.31).
pub const fn gamma_f32(n: u32) -> f64 {
    let eps = 1.0 / (1u64 << 24) as f64;
    (n as f64 * eps) / (1.0 - n as f64 * eps)
}

/// Relative error bound on a point of an element as Embree sees it.
pub const RELATIVE_POINT_ERROR: f64 = gamma_f32(16);

/// The error bound of a point on an element whose corners' largest coordinate magnitude is `scale`.
pub fn point_error(scale: f64) -> f64 {
    RELATIVE_POINT_ERROR * scale.max(f64::MIN_POSITIVE)
}

pub use espelho_scene::polygon::coordinate_scale;

/// A point on a surface from which a ray leaves (or at which it arrives).
#[derive(Debug, Clone, Copy)]
pub struct SurfacePoint {
    pub position: DVec3,
    /// Unit normal on the side the ray is on.
    pub normal: DVec3,
    /// Largest coordinate magnitude of the element the point lies on.
    pub scale: f64,
}

impl SurfacePoint {
    /// The point pushed off its surface, along its normal, by twice its error bound.
    pub fn offset(&self) -> DVec3 {
        self.position + self.normal * (2.0 * point_error(self.scale))
    }
}

/// One end of a segment, ready for many segments: the point pushed off its
/// surface, and how far from it (in distance) intersections are ignored.
#[derive(Debug, Clone, Copy)]
pub struct Endpoint {
    pub point: DVec3,
    pub guard: f64,
}

impl SurfacePoint {
    /// This point as a segment end (see [`segment_between`]).
    pub fn endpoint(&self) -> Endpoint {
        Endpoint { point: self.offset(), guard: 4.0 * point_error(self.scale) }
    }
}

/// A segment between two surface points that cannot hit either end's own surface.
///
/// Both ends are pushed off their surfaces by their error bounds, and the
/// segment stops short of each end by four times its bound: intersections
/// that close to an end (a neighbouring surface meeting at a corner) are within
/// rounding of the end itself and cannot be told apart from touching it.
pub fn segment_between(from: &SurfacePoint, to: &SurfacePoint) -> Ray {
    let (a, b) = (from.endpoint(), to.endpoint());
    let d = b.point - a.point;
    segment(&a, &b, d, 1.0 / d.length())
}

/// [`segment_between`] for ends prepared once, given `d = to.point − from.point`
/// and `inverse_length = 1/|d|` (which callers usually have already).
#[inline]
pub fn segment(from: &Endpoint, to: &Endpoint, d: DVec3, inverse_length: f64) -> Ray {
    let t_min = (from.guard * inverse_length) as f32;
    let t_max = (1.0 - to.guard * inverse_length) as f32;
    // An empty segment when the guards overlap (ends closer than their error bounds).
    let t_max = if t_max < t_min { t_min } else { t_max };
    Ray { origin: from.point.as_vec3(), direction: d.as_vec3(), t_min, t_max }
}

/// [`segment`] between two prepared ends, its direction and length computed here.
pub fn segment_between_endpoints(from: &Endpoint, to: &Endpoint) -> Ray {
    let d = to.point - from.point;
    segment(from, to, d, 1.0 / d.length())
}

/// A ray leaving a surface point in `direction` (which must point to the normal's side).
pub fn ray_from(from: &SurfacePoint, direction: DVec3) -> Ray {
    let d = direction.normalize();
    Ray {
        origin: from.offset().as_vec3(),
        direction: d.as_vec3(),
        t_min: (4.0 * point_error(from.scale)) as f32,
        t_max: f32::INFINITY,
    }
}
