//! Elements buried under what stands on them: the parts of a floor under a pillar's
//! foot, of a wall behind a partition's end (contact lines cut them apart,
//! [`espelho_scene::contact`]). No light reaches them, and a ray a walk sent from
//! one would start inside the other object and be lost at its back face; yet their
//! vertices on the contact line share hat functions with the visible elements
//! beside them, so without care a walk gives them light it then loses, and the
//! room comes out darker (measured on the colonnade of tests/interiors.rs: 1.8%
//! of the dark room's light).
//!
//! An element is taken as buried when every one of [`PROBES`] rays from its
//! centroid, along its normal and tilted 45° about it, first meets a back face (the
//! inside of a closed object); the rays start just off the element, so a face that
//! lies in its plane (the object's foot) is not met. A walk neither sends
//! from a buried element nor leaves light on it, and the vertices it shares with
//! visible elements stand for the visible elements' area alone, so power is kept.
//! The test can miss a buried element under an object that is open at the bottom
//! (then it is treated as visible, as before), and cannot take a visible one for
//! buried unless five directions of its hemisphere all end on back faces.

use espelho_raycast::offset::{ray_from, SurfacePoint};
use espelho_raycast::{Coherence, Hit, RayCaster};
use espelho_scene::Mesh;
use glam::DVec3;
use rayon::prelude::*;

use crate::receivers::Receivers;

/// Rays per element: along the normal, and four at 45° about it.
pub(crate) const PROBES: usize = 5;

/// Which elements of `mesh` are buried (module doc), by rays cast with `caster`.
pub(crate) fn buried_elements(mesh: &Mesh, caster: &dyn RayCaster) -> Vec<bool> {
    (0..mesh.elements.len())
        .into_par_iter()
        .chunks(512)
        .flat_map_iter(|elements| {
            let rays: Vec<_> = elements
                .iter()
                .flat_map(|&e| {
                    let normal = mesh.attributes.normal[e];
                    let point = SurfacePoint { position: mesh.centroid(e), normal, scale: mesh.attributes.scale[e] };
                    let (t, b) = normal.any_orthonormal_pair();
                    let tilted = |d: DVec3| (normal + d).normalize();
                    [normal, tilted(t), tilted(-t), tilted(b), tilted(-b)].map(|d| ray_from(&point, d))
                })
                .collect();
            let mut hits: Vec<Option<Hit>> = vec![None; rays.len()];
            caster.closest_hits(&rays, Coherence::Incoherent, &mut hits);
            let back = |(ray, hit): (&espelho_raycast::Ray, &Option<Hit>)| {
                hit.is_some_and(|h| ray.direction.as_dvec3().dot(mesh.attributes.normal[h.element as usize]) > 0.0)
            };
            let all_back: Vec<bool> =
                rays.chunks(PROBES).zip(hits.chunks(PROBES)).map(|(r, h)| r.iter().zip(h).all(back)).collect();
            all_back.into_iter()
        })
        .collect()
}

/// `receivers` with `buried` elements taken out: they receive nothing, and each
/// vertex stands for a third of its visible elements' area (its own where all are buried).
pub(crate) fn without_buried(mesh: &Mesh, mut receivers: Receivers, buried: &[bool]) -> Receivers {
    let mut visible_area = vec![0.0f64; receivers.list.len()];
    for (e, at) in receivers.of_element.iter_mut().enumerate() {
        let Some(ids) = *at else { continue };
        if buried[e] {
            *at = None;
            continue;
        }
        for r in ids {
            visible_area[r as usize] += mesh.elements[e].area / 3.0;
        }
    }
    for (r, area) in receivers.list.iter_mut().zip(visible_area) {
        if area > 0.0 {
            r.area = area;
        }
    }
    receivers
}
