//! Faint shots by rays from the shooter: a patch's unshot power carried by a number
//! of rays in proportion to it, each left where it lands (docs/method.md,
//! "Stochastic tail"; [Shi91, NFKP94]).
//!
//! A made shot visits every receiver: an exact factor and a few rays each, whatever
//! the shot carries. Late in a solve most patches shoot once, little: on the
//! Conference Room, to residual 1e-2, the made shots of less than 1e-3 of the
//! emitted power carried 12% of what was shot and took 113 of the 130 seconds spent
//! in shots. A *stochastic* shot instead sends about N rays from the patch, N in
//! proportion to its power: each element its share of them (at least one), each ray
//! from a uniform point of the element in a cosine-distributed direction, carrying
//! an equal part of the element's ΔB·A. Where it first hits a diffuse element from
//! the front, the element's three receivers take its power by the hit's barycentric
//! weights, each as radiosity over the area it stands for (a third of its
//! elements'), times its reflectance:
//!
//! ```text
//! ΔB_v = ρ_v Σ_rays Φ_ray w_v / A_v.
//! ```
//!
//! It costs what the shot carries, not what the room holds. The rays carry the
//! patch's power exactly and each lands whole (nothing is lost but what leaves an
//! open scene or meets a mirror or a back face), so a closed box's power balance
//! holds to rounding at every shot; each receiver's gain is unbiased, with noise,
//! for its hat function's mean of the irradiance, not for its value at the vertex.
//!
//! Every ray's stream is keyed by the seed, the shot and the ray's index, and the
//! gains are added in the rays' order: the same whatever the thread count. Every
//! rank casts every ray and keeps every receiver's gain, so the ranks agree without
//! a message.

use espelho_raycast::sampling::{cosine_ray_from_element, Sampler};
use espelho_raycast::{Coherence, Hit, RayCaster};
use espelho_scene::Mesh;
use rayon::prelude::*;

use crate::receivers::{Receipts, Receivers};
use crate::settings::Accumulation;

/// Rays per task of a stochastic shot.
const CHUNK: usize = 1024;

/// Most rays of a stochastic shot in flight at once (a ray and what it found are
/// about 60 bytes).
pub(crate) const BATCH: usize = 1 << 20;

/// The stream purpose of a stochastic shot's rays (beside the shooters' samples').
const STREAM: u64 = 0x5354_4f43_4841_5354;

/// How many of `rays` rays each element of weight `weights[k]` (its |ΔB|·A) sends:
/// its share of them rounded, and at least one for every element that holds
/// anything, so that the rays of each element carry exactly what it holds.
fn rays_per_element(weights: &[f64], rays: u64) -> Vec<u64> {
    let total: f64 = weights.iter().sum();
    weights.iter().map(|&w| if w > 0.0 { ((w / total * rays as f64).round() as u64).max(1) } else { 0 }).collect()
}

/// Shoots patch `p`'s unshot radiosity (`unshot`, per element of the mesh) by about
/// `rays` rays from its elements (docs/method.md, "Stochastic tail"), at most
/// `batch` in flight at once ([`BATCH`]; the gains are the same whatever it is):
/// every receiver's gain into `receipts.gains` (zero where no ray lands) and added to
/// its radiosity. Each element sends its share of the rays (at least one), each
/// carrying an equal part of its ΔB·A, so that the rays carry the patch's power
/// exactly. Returns the rays cast.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shoot(
    mesh: &Mesh,
    receivers: &Receivers,
    caster: &dyn RayCaster,
    p: usize,
    unshot: &[[f64; 3]],
    (rays, batch): (u64, usize),
    (seed, shot): (u64, u64),
    receipts: &mut Receipts,
    accumulation: Accumulation,
) -> u64 {
    let elements = mesh.patches.elements_of(p);
    let weights: Vec<f64> = elements
        .iter()
        .map(|&e| unshot[e as usize].iter().map(|b| b.abs()).sum::<f64>() * mesh.elements[e as usize].area)
        .collect();
    let counts = rays_per_element(&weights, rays);
    // The first ray of each element, and the total.
    let mut first = Vec::with_capacity(counts.len());
    let mut n = 0u64;
    for &count in &counts {
        first.push(n);
        n += count;
    }
    receipts.gains.fill([0.0; 3]);
    // In batches of at most `batch` rays, so that a shot of many holds few at once;
    // each batch's gains are added in ray order, as one batch's would be.
    for start in (0..n).step_by(batch) {
        let end = (start + batch as u64).min(n);
        let landed: Vec<Option<(Hit, [f64; 3])>> = (start as usize..end as usize)
            .into_par_iter()
            .chunks(CHUNK)
            .flat_map_iter(|indices| {
                let mut carried = Vec::with_capacity(indices.len());
                let mut segments = Vec::with_capacity(indices.len());
                for &i in &indices {
                    let i = i as u64;
                    let k = first.partition_point(|&f| f <= i) - 1;
                    let e = elements[k] as usize;
                    let mut rng = Sampler::new(seed ^ STREAM, shot, i);
                    segments.push(cosine_ray_from_element(mesh, e, &mut rng));
                    let area = mesh.elements[e].area;
                    carried.push(unshot[e].map(|b| b * area / counts[k] as f64));
                }
                let mut hits: Vec<Option<Hit>> = vec![None; segments.len()];
                caster.closest_hits(&segments, Coherence::Incoherent, &mut hits);
                hits.into_iter().zip(segments).zip(carried).map(|((hit, ray), power)| {
                    let hit = hit?;
                    // From the front of an element only: a back face takes nothing.
                    let normal = mesh.attributes.normal[hit.element as usize];
                    (ray.direction.as_dvec3().dot(normal) < 0.0).then_some((hit, power))
                })
            })
            .collect();
        for (hit, power) in landed.into_iter().flatten() {
            // A mirror (or anything not diffuse) takes nothing.
            let Some(at) = receivers.of_element[hit.element as usize] else { continue };
            let (u, v) = (hit.u as f64, hit.v as f64);
            for (r, w) in at.into_iter().zip([1.0 - u - v, u, v]) {
                let receiver = &receivers.list[r as usize];
                let gain = &mut receipts.gains[r as usize];
                for c in 0..3 {
                    gain[c] += receiver.reflectance[c] * power[c] * w / receiver.area;
                }
            }
        }
    }
    for (b, gain) in receipts.radiosity.iter_mut().zip(&receipts.gains) {
        for c in 0..3 {
            b[c] = accumulation.store(b[c] + gain[c]);
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use espelho_raycast::each_backend;
    use espelho_scene::builder::{unit_cube_faces, ObjBuilder};
    use espelho_scene::MeshSettings;

    #[test]
    fn every_element_that_holds_anything_sends_a_ray() {
        assert_eq!(rays_per_element(&[1.0, 0.0, 1e-9, 3.0], 100), vec![25, 0, 1, 75]);
    }

    /// Inside a closed box every ray lands on a front face: the receivers' gains, each
    /// over its reflectance and times the area it stands for, sum to the power shot,
    /// per channel, to rounding, however unevenly the patch's elements hold it.
    #[test]
    fn a_shot_inside_a_closed_box_lands_whole() {
        each_backend(|backend| {
            let mut obj = ObjBuilder::default();
            for face in unit_cube_faces() {
                obj.polygon("w", &face);
            }
            let scene = obj.scene("newmtl w\nKd 0.5 0.6 0.7\nKe 1 1 1\n");
            let mesh = Mesh::build(&scene, &MeshSettings { patch_edge: 0.5, ..MeshSettings::elements(0.125, 0.125) });
            let caster = backend.build(&mesh).unwrap_or_else(|e| panic!("{} builds: {e}", backend.name()));
            let receivers = Receivers::new(&scene, &mesh);
            let patch = mesh.patches.elements_of(0);
            assert!(patch.len() >= 4, "a patch of several elements");
            let mut unshot = vec![[0.0; 3]; mesh.elements.len()];
            for (k, &e) in patch.iter().enumerate() {
                unshot[e as usize] = [1.0 + k as f64, 2.0, 0.25 * k as f64];
            }
            let power = [0, 1, 2]
                .map(|c| patch.iter().map(|&e| unshot[e as usize][c] * mesh.elements[e as usize].area).sum::<f64>());
            let n = receivers.list.len();
            let mut receipts = Receipts { gains: vec![[0.0; 3]; n], radiosity: vec![[0.0; 3]; n], direct: Vec::new() };
            let (caster, accumulation) = (caster.as_ref(), Accumulation::F64);
            let cast =
                shoot(&mesh, &receivers, caster, 0, &unshot, (5_000, BATCH), (7, 3), &mut receipts, accumulation);
            // Each element's share is rounded: within one ray of it each.
            assert!(cast.abs_diff(5_000) <= patch.len() as u64, "{cast} rays");
            for c in 0..3 {
                let landed: f64 =
                    (receivers.list.iter().zip(&receipts.gains)).map(|(r, g)| g[c] / r.reflectance[c] * r.area).sum();
                assert!(
                    (landed / power[c] - 1.0).abs() < 1e-12,
                    "{}: channel {c}: {landed} of {}",
                    backend.name(),
                    power[c]
                );
            }
            assert_eq!(receipts.gains, receipts.radiosity, "the gains are added to the radiosity");
            // In batches of 777 rays: the same bits.
            let mut batched = Receipts { gains: vec![[0.0; 3]; n], radiosity: vec![[0.0; 3]; n], direct: Vec::new() };
            shoot(&mesh, &receivers, caster, 0, &unshot, (5_000, 777), (7, 3), &mut batched, accumulation);
            assert_eq!(batched.gains, receipts.gains, "batches change no gain");
        });
    }
}
