//! The first pure-Rust backend (`--backend obvhs`; `bvh4.rs` is the other): a
//! compressed 8-wide BVH from the `obvhs` crate (PLOC with reinsertion), traversed
//! with its SIMD node test, and triangles tested by the watertight algorithm of
//! Woop, Benthin & Wald (`Watertight::intersect`), so that a ray through a shared
//! edge or vertex finds one of its triangles, as Embree's robust mode does. Private:
//! nothing outside this crate sees an `obvhs` type.

use espelho_scene::Mesh;
use glam::Vec3;
use glam_obvhs::Vec3A;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;

use crate::caster::{Hit, Ray};
use crate::per_ray::SingleRay;
use crate::watertight::Watertight;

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
}

impl SingleRay for ObvhsCaster {
    const NAME: &'static str = "obvhs";
    type Scratch = ();

    fn memory_bytes(&self) -> u64 {
        (std::mem::size_of_val(self.bvh.nodes.as_slice())
            + std::mem::size_of_val(self.bvh.primitive_indices.as_slice())
            + std::mem::size_of_val(self.corners.as_slice())) as u64
    }

    #[inline]
    fn closest(&self, ray: &Ray, _: &mut ()) -> Option<Hit> {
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

    #[inline]
    fn any(&self, ray: &Ray, _: &mut ()) -> bool {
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
