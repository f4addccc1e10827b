//! The pure-Rust backend (`--backend obvhs`): a compressed 8-wide BVH from the
//! `obvhs` crate (PLOC with reinsertion), traversed with its SIMD node test, and
//! triangles tested by the watertight algorithm of Woop, Benthin & Wald
//! (`Watertight::intersect`), so that a ray through a shared edge or vertex finds one
//! of its triangles, as Embree's robust mode does. Private: nothing outside this
//! crate sees an `obvhs` type.

use espelho_scene::Mesh;
use glam::Vec3;
use glam_obvhs::Vec3A;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;

use crate::caster::{Coherence, Hit, Query, Ray, RayCaster, StagedBatch};

/// The BVH over the mesh's elements and each element's corners in f32.
pub(crate) struct ObvhsCaster {
    bvh: CwBvh,
    /// Each element's corners, in the order of `Mesh::elements`.
    corners: Vec<[Vec3; 3]>,
}

impl std::fmt::Debug for ObvhsCaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObvhsCaster").field("triangles", &self.corners.len()).finish_non_exhaustive()
    }
}

fn to_obvhs(p: Vec3) -> Vec3A {
    Vec3A::new(p.x, p.y, p.z)
}

impl ObvhsCaster {
    /// Builds the BVH over every element (single-threaded: `obvhs`'s parallel build
    /// is a feature left off, so the tree is the same every time). Precondition: the
    /// mesh has at least one element.
    pub(crate) fn new(mesh: &Mesh) -> ObvhsCaster {
        let corners: Vec<[Vec3; 3]> = mesh.elements.iter().map(|e| mesh.corners(e).map(|p| p.as_vec3())).collect();
        let triangles: Vec<Triangle> =
            corners.iter().map(|[a, b, c]| Triangle { v0: to_obvhs(*a), v1: to_obvhs(*b), v2: to_obvhs(*c) }).collect();
        // The slowest preset, spatial pre-splits included (a triangle may then sit in
        // several leaves): on the built-in scene its tree traces visibility rays 2.6
        // times as fast as the medium preset's, for a build of 3.7 s against 0.5 s on
        // the Conference Room's 365 374 triangles (`espelho bench`, ARCHITECTURE.md).
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(
            &triangles,
            BvhBuildParams::very_slow_build(),
            &mut std::time::Duration::default(),
        );
        ObvhsCaster { bvh, corners }
    }

    /// The closest hit of `ray`, if any.
    #[inline]
    fn closest(&self, ray: &Ray) -> Option<Hit> {
        let precomputed = Watertight::new(ray);
        let mut best: Option<Hit> = None;
        let mut hit = RayHit::none();
        self.bvh.ray_traverse(obvhs_ray(ray), &mut hit, |r, id| {
            let element = self.bvh.primitive_indices[id];
            // The traversal's ray is the shifted one: its bound is the nearest hit so far, shifted.
            let bound = if best.is_some() { r.tmax - NODE_SHIFT } else { ray.t_max };
            match precomputed.intersect(&self.corners[element as usize], ray.t_min, bound) {
                Some((t, u, v)) => {
                    if best.is_none_or(|b| t < b.t) {
                        best = Some(Hit { t, element, u, v });
                    }
                    t + NODE_SHIFT
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    /// Whether anything lies on `ray`'s segment.
    #[inline]
    fn any(&self, ray: &Ray) -> bool {
        let precomputed = Watertight::new(ray);
        !self.bvh.ray_traverse_miss(obvhs_ray(ray), |_, id| {
            let element = self.bvh.primitive_indices[id] as usize;
            // Any hit in [t_min, t_max] (the traversal stops at a value below its bound).
            match precomputed.intersect(&self.corners[element], ray.t_min, ray.t_max) {
                Some(_) => f32::MIN,
                None => f32::INFINITY,
            }
        })
    }
}

/// How far back along its direction, in its own parameter, a ray starts for the
/// node tests. `obvhs` skips every box a ray meets before t = 1e-4 of its direction
/// (its node `EPSILON`), whatever the ray's own t_min: a segment between surface
/// points, whose direction is the whole segment, would miss an occluder within a
/// ten-thousandth of its length from its origin (measured: 123 of 200 000 random
/// visibility segments on the built-in scene). Started this far back, every box
/// from t = 0 on is tested; the triangles are tested on the ray as given.
const NODE_SHIFT: f32 = 2e-4;

/// `ray` for the node tests: started [`NODE_SHIFT`] back, its interval shifted alike,
/// and its direction's negative zeros made positive. `obvhs` takes a zero component's
/// inverse from its sign (−0 gives −1/ε) but picks the slab's near side by `< 0`
/// (false for −0), so a ray straight down (0, −1, −0) met every box from the wrong
/// side and hit nothing.
fn obvhs_ray(ray: &Ray) -> obvhs::ray::Ray {
    // x + 0 is +0 for x = ±0 and x otherwise.
    let direction = ray.direction + Vec3::ZERO;
    obvhs::ray::Ray::new(
        to_obvhs(ray.origin - NODE_SHIFT * direction),
        to_obvhs(direction),
        ray.t_min + NODE_SHIFT,
        ray.t_max + NODE_SHIFT,
    )
}

/// What the watertight test precomputes per ray: the axis the direction is largest
/// along (z after the permutation), the other two chosen to keep the winding, and the
/// shear that maps the direction to that axis.
#[derive(Debug, Clone, Copy)]
struct Watertight {
    origin: Vec3,
    k: [usize; 3],
    shear: Vec3,
}

impl Watertight {
    fn new(ray: &Ray) -> Watertight {
        let d = ray.direction;
        let a = d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z {
                0
            } else {
                2
            }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Watertight { origin: ray.origin, k: [kx, ky, kz], shear: Vec3::new(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]) }
    }

    /// The ray–triangle test of Woop, Benthin & Wald, "Watertight Ray/Triangle
    /// Intersection", JCGT 2(1), 2013: the triangle sheared into the ray's frame, its
    /// 2D edge functions evaluated again in f64 where one is exactly zero (the ray
    /// through an edge or vertex), so that of two triangles sharing an edge exactly
    /// one, or both, is hit and never neither. Returns the hit's t in
    /// `[t_min, t_max]` and the barycentric weights of the second and third corners.
    #[inline]
    fn intersect(&self, [p0, p1, p2]: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
        let [kx, ky, kz] = self.k;
        let s = self.shear;
        let (a, b, c) = (*p0 - self.origin, *p1 - self.origin, *p2 - self.origin);
        let (ax, ay) = (a[kx] - s.x * a[kz], a[ky] - s.y * a[kz]);
        let (bx, by) = (b[kx] - s.x * b[kz], b[ky] - s.y * b[kz]);
        let (cx, cy) = (c[kx] - s.x * c[kz], c[ky] - s.y * c[kz]);
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let f = |p: f32, q: f32, r: f32, t: f32| (p as f64 * q as f64 - r as f64 * t as f64) as f32;
            u = f(cx, by, cy, bx);
            v = f(ax, cy, ay, cx);
            w = f(bx, ay, by, ax);
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let (az, bz, cz) = (s.z * a[kz], s.z * b[kz], s.z * c[kz]);
        let t_scaled = u * az + v * bz + w * cz;
        // t = t_scaled / det within [t_min, t_max], compared without dividing.
        let inside = if det > 0.0 {
            t_scaled >= t_min * det && t_scaled <= t_max * det
        } else {
            t_scaled <= t_min * det && t_scaled >= t_max * det
        };
        if !inside {
            return None;
        }
        let inv = 1.0 / det;
        // u weighs the first corner, v the second, w the third.
        Some((t_scaled * inv, v * inv, w * inv))
    }
}

/// Closest hits over a batch: the one loop of the renderer and of the bare baseline.
#[inline(never)]
fn intersect_all(caster: &ObvhsCaster, rays: &[Ray], hits: &mut [Option<Hit>]) {
    for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
        *hit = caster.closest(ray);
    }
}

/// Occlusion over a batch: the one loop of the renderer and of the bare baseline.
#[inline(never)]
fn occlude_all(caster: &ObvhsCaster, rays: &[Ray], occluded: &mut [bool]) {
    for (ray, answer) in rays.iter().zip(occluded.iter_mut()) {
        *answer = caster.any(ray);
    }
}

/// A batch staged for the bare loop. The backend reads [`Ray`] as it is, so staging
/// is a copy and the bare loop is the renderer's.
struct Staged<'a> {
    caster: &'a ObvhsCaster,
    query: Query,
    rays: Vec<Ray>,
    hits: Vec<Option<Hit>>,
    occluded: Vec<bool>,
}

impl StagedBatch for Staged<'_> {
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

impl RayCaster for ObvhsCaster {
    fn name(&self) -> &'static str {
        "obvhs"
    }

    fn closest_hits(&self, rays: &[Ray], _coherence: Coherence, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        intersect_all(self, rays, hits);
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        occlude_all(self, rays, occluded);
    }

    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_> {
        Box::new(Staged {
            caster: self,
            query,
            rays: rays.to_vec(),
            hits: vec![None; rays.len()],
            occluded: vec![false; rays.len()],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(origin: Vec3, direction: Vec3) -> Ray {
        Ray { origin, t_min: 0.0, direction, t_max: f32::INFINITY }
    }

    #[test]
    fn the_watertight_test_finds_a_shared_edge_and_weights_the_corners() {
        let quad = [[Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)], [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]];
        // Down through points of the shared diagonal (and its ends): never a miss.
        for k in 0..=64 {
            let p = Vec3::splat(k as f32 / 64.0).with_z(1.0);
            let r = ray(p, Vec3::NEG_Z);
            let w = Watertight::new(&r);
            let hits = quad.iter().filter(|t| w.intersect(t, 0.0, f32::INFINITY).is_some()).count();
            assert!(hits >= 1, "a ray through the shared edge at {p} slipped through");
        }
        // The weights of a hit reproduce the point, and t its distance.
        let r = ray(Vec3::new(0.7, 0.2, 2.0), Vec3::NEG_Z);
        let (t, u, v) = Watertight::new(&r).intersect(&quad[0], 0.0, f32::INFINITY).unwrap();
        let [a, b, c] = quad[0];
        let p = (1.0 - u - v) * a + u * b + v * c;
        assert!((p - Vec3::new(0.7, 0.2, 0.0)).length() < 1e-6 && (t - 2.0).abs() < 1e-6);
        // The segment's ends bound the hit.
        assert!(Watertight::new(&r).intersect(&quad[0], 0.0, 1.9).is_none());
        assert!(Watertight::new(&r).intersect(&quad[0], 2.1, 3.0).is_none());
        // From below, the same (both faces are hit).
        let up = ray(Vec3::new(0.7, 0.2, -1.0), Vec3::Z);
        assert!(Watertight::new(&up).intersect(&quad[0], 0.0, f32::INFINITY).is_some());
    }
}
