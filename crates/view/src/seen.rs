//! What the camera sees of each vertex: the share of the image that each vertex's
//! radiance makes up, directly or by way of mirrors. It is the view pass's
//! sensitivity to the first pass (a pixel is `Σ_v w_pv L_v` with `w_pv` the
//! barycentric weights of its samples' hits times the mirrors' reflectance on the
//! way), summed over the pixels: the *direct importance* of importance-driven
//! radiosity (Smits, Arvo & Salesin 1992; Bekaert & Willems 1995), which the first
//! pass uses to send its rays where the image needs them and to judge its noise by
//! what the image shows.
//!
//! It is measured with one ray through the centre of each cell of a grid over the
//! image ([`SEEN_RAYS`] at most, the image's aspect kept), not the view pass's
//! jittered samples: a sampling aid, whose coarseness moves no estimate (the first
//! pass stays unbiased whatever weights it is given), only where its noise goes.
//! Textures are not read.

use espelho_raycast::caster::{Coherence, Hit, Ray, RayCaster};
use espelho_scene::{Camera, Mesh};

use crate::camera::PinholeCamera;
use crate::view::mirror_reflection;

/// The most eye rays [`seen_by_camera`] casts (a 320 × 200 grid).
pub const SEEN_RAYS: u32 = 64_000;

/// Each vertex's share of the image (module doc): the sum over a grid of eye rays
/// of the barycentric weight of the vertex at the ray's diffuse hit, times the mean
/// reflectance of the mirrors it met on the way (up to `max_depth` of them), over
/// the number of rays. The shares sum to the fraction of the image that shows a
/// diffuse surface, less what mirrors absorb.
pub fn seen_by_camera(
    mesh: &Mesh,
    caster: &dyn RayCaster,
    camera: &Camera,
    (width, height): (u32, u32),
    max_depth: u32,
) -> Vec<f64> {
    let scale = (SEEN_RAYS as f64 / (width as f64 * height as f64)).sqrt().min(1.0);
    let (w, h) = (((width as f64 * scale) as u32).max(1), ((height as f64 * scale) as u32).max(1));
    let pinhole = PinholeCamera::new(camera, w, h);
    let origin = pinhole.eye().as_vec3();
    let mut rays: Vec<Ray> = (0..w * h)
        .map(|i| Ray {
            origin,
            direction: pinhole.ray_direction((i % w) as f64 + 0.5, (i / w) as f64 + 0.5).as_vec3(),
            t_min: 0.0,
            t_max: f32::INFINITY,
        })
        .collect();
    let mut throughput = vec![1.0f64; rays.len()];
    let mut seen = vec![0.0f64; mesh.positions.len()];
    let per_ray = 1.0 / rays.len() as f64;
    let mut hits = Vec::new();
    for depth in 0..=max_depth {
        hits.clear();
        hits.resize(rays.len(), None);
        caster.closest_hits(&rays, if depth == 0 { Coherence::Coherent } else { Coherence::Incoherent }, &mut hits);
        let (mut next_rays, mut next_throughput) = (Vec::new(), Vec::new());
        for ((ray, &t), hit) in rays.iter().zip(&throughput).zip(&hits) {
            let Some(hit) = hit else { continue };
            match reflect(mesh, hit, ray.direction.as_dvec3()) {
                Seen::Diffuse => {
                    let (u, v) = (hit.u as f64, hit.v as f64);
                    let vertices = mesh.elements[hit.element as usize].vertices;
                    for (vertex, weight) in vertices.into_iter().zip([1.0 - u - v, u, v]) {
                        seen[vertex as usize] += t * weight * per_ray;
                    }
                }
                Seen::Mirror(ray, rho) if depth < max_depth => {
                    next_rays.push(ray);
                    next_throughput.push(t * rho);
                }
                Seen::Mirror(..) | Seen::Nothing => {}
            }
        }
        if next_rays.is_empty() {
            break;
        }
        (rays, throughput) = (next_rays, next_throughput);
    }
    seen
}

/// What an eye ray finds at a hit.
enum Seen {
    Diffuse,
    /// A mirror's front face: the reflected ray and the mirror's mean reflectance.
    Mirror(Ray, f64),
    /// A back face, or a reflection below the mirror's face.
    Nothing,
}

/// As the view pass treats a hit along direction `incoming`: one-sided faces,
/// mirrors reflected about the shading normal ([`crate::view::mirror_reflection`]).
fn reflect(mesh: &Mesh, hit: &Hit, incoming: glam::DVec3) -> Seen {
    let e = hit.element as usize;
    if incoming.dot(mesh.attributes.normal[e]) >= 0.0 {
        return Seen::Nothing;
    }
    let Some(rho) = mesh.attributes.mirror_reflectance(e) else { return Seen::Diffuse };
    match mirror_reflection(mesh, hit, incoming) {
        Some(ray) => Seen::Mirror(ray, (rho[0] + rho[1] + rho[2]) / 3.0),
        None => Seen::Nothing,
    }
}
