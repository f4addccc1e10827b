//! The exact method of images for planar mirrors ([WCG87]; Radiance's virtual
//! light sources), the yardstick for the seed's approximation.
//!
//! For a chain of mirror apertures a₁ … aₙ (light going shooter → a₁ → … → aₙ →
//! vertex), every sample point y of the shooter is reflected through the planes of
//! a₁ … aₙ in order, giving the virtual point y′ = Rₙ(… R₁(y)). From the receiver
//! vertex the segment towards y′ must cross aₙ inside its boundary; from there the
//! segment towards Rₙ(y′) must cross aₙ₋₁ inside its boundary, and so on down to
//! a₁ and the real y. Every real leg must be unoccluded. Then Eq. 2 holds on the
//! unfolded geometry: r = |v − y′|, cos θ₁ at the vertex towards y′, cos θ₂ at y′
//! against the reflected shooter normal; and the term is scaled by Π ρ_S.
//!
//! An aperture is a set of coplanar mirror surfaces of one material that touch
//! (share a corner): adjacent facets of one flat mirror act as one window.

use espelho_raytrace::offset::{coordinate_scale, segment, Endpoint, SurfacePoint};
use espelho_raytrace::{Ray, RayCaster};
use espelho_scene::{MaterialKind, Scene};
use glam::DVec3;
use rayon::prelude::*;

use crate::form_factor::{disk_term, vertex_gain};
use crate::mirrors::MirrorState;
use crate::{Receipts, ShotSamples, Solver};

/// One planar mirror window.
#[derive(Debug, Clone)]
pub(crate) struct Aperture {
    point: DVec3,
    /// Unit normal of the reflecting (front) side.
    normal: DVec3,
    triangles: Vec<[DVec3; 3]>,
    corners: Vec<DVec3>,
    reflectance: [f64; 3],
    scale: f64,
}

impl Aperture {
    /// Reflection of a point through the aperture's plane.
    fn reflect_point(&self, p: DVec3) -> DVec3 {
        p - 2.0 * (p - self.point).dot(self.normal) * self.normal
    }

    fn reflect_vector(&self, v: DVec3) -> DVec3 {
        v - 2.0 * v.dot(self.normal) * self.normal
    }

    /// Whether any corner of `points` lies strictly on the front side of the plane.
    fn faces_any(&self, points: &[DVec3]) -> bool {
        points.iter().any(|p| (*p - self.point).dot(self.normal) > 0.0)
    }

    /// Whether `x` (on the plane) lies inside the aperture, boundary included.
    fn contains(&self, x: DVec3) -> bool {
        self.triangles.iter().any(|[a, b, c]| {
            let twice_area = (*b - *a).cross(*c - *a).dot(self.normal);
            let tolerance = -1e-9 * twice_area;
            (*b - *a).cross(x - *a).dot(self.normal) >= tolerance
                && (*c - *b).cross(x - *b).dot(self.normal) >= tolerance
                && (*a - *c).cross(x - *c).dot(self.normal) >= tolerance
        })
    }
}

/// The scene's mirror apertures.
#[derive(Debug, Clone, Default)]
pub(crate) struct Apertures(Vec<Aperture>);

impl Apertures {
    /// Groups the scene's mirror surfaces into apertures.
    pub(crate) fn from_scene(scene: &Scene) -> Apertures {
        let mirrors: Vec<usize> = (0..scene.surfaces.len())
            .filter(|&s| scene.material_of(&scene.surfaces[s]).kind == MaterialKind::Mirror)
            .collect();
        // Union-find over mirror surfaces: coplanar, same material, touching.
        let mut parent: Vec<usize> = (0..mirrors.len()).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for i in 0..mirrors.len() {
            for j in i + 1..mirrors.len() {
                let (a, b) = (&scene.surfaces[mirrors[i]], &scene.surfaces[mirrors[j]]);
                let size =
                    espelho_scene::polygon::diameter(&a.corners).max(espelho_scene::polygon::diameter(&b.corners));
                let tolerance = espelho_scene::polygon::PLANARITY_TOLERANCE * size;
                let coplanar = a.normal.dot(b.normal) > 1.0 - 1e-9
                    && b.corners.iter().all(|c| (*c - a.corners[0]).dot(a.normal).abs() <= tolerance);
                let touching = a.corners.iter().any(|p| b.corners.iter().any(|q| p.distance(*q) <= tolerance));
                if coplanar && touching && a.material == b.material {
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    parent[ri] = rj;
                }
            }
        }
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        for (i, &s) in mirrors.iter().enumerate() {
            let r = root(&mut parent, i);
            match groups.iter_mut().find(|g| g.0 == r) {
                Some(g) => g.1.push(s),
                None => groups.push((r, vec![s])),
            }
        }
        Apertures(
            groups
                .into_iter()
                .map(|(_, surfaces)| {
                    let first = &scene.surfaces[surfaces[0]];
                    let corners: Vec<DVec3> =
                        surfaces.iter().flat_map(|&s| scene.surfaces[s].corners.clone()).collect();
                    let triangles = surfaces
                        .iter()
                        .flat_map(|&s| {
                            let surface = &scene.surfaces[s];
                            surface.triangles.iter().map(|t| t.map(|i| surface.corners[i])).collect::<Vec<_>>()
                        })
                        .collect();
                    Aperture {
                        point: first.corners[0],
                        normal: first.normal,
                        triangles,
                        scale: coordinate_scale(&corners),
                        corners,
                        reflectance: scene.material_of(first).reflectance,
                    }
                })
                .collect(),
        )
    }
}

/// A chain of apertures as seen from one shooter, with the shooter's image through it.
#[derive(Debug, Clone)]
struct ImageChain {
    /// Aperture indices, in the order light meets them.
    apertures: Vec<usize>,
    throughput: [f64; 3],
    /// The shooter's samples and normal reflected through the chain.
    far: Vec<DVec3>,
    near: Vec<DVec3>,
    normal: DVec3,
    centroid: DVec3,
    corners: [DVec3; 3],
}

/// One Eq. 2 term waiting for its legs' visibility.
#[derive(Debug, Clone, Copy)]
struct Pending {
    receiver: u32,
    term: f64,
    chain: u32,
    first_ray: u32,
    rays: u32,
}

#[derive(Debug, Default)]
struct Buffers {
    rays: Vec<Ray>,
    pending: Vec<Pending>,
    blocked: Vec<bool>,
}

impl Solver<'_> {
    /// Every chain of apertures light from the shooter can follow, up to the depth cap.
    fn image_chains(&self, apertures: &Apertures, samples: &ShotSamples, max_depth: u32) -> Vec<ImageChain> {
        let mut chains = Vec::new();
        let start = ImageChain {
            apertures: Vec::new(),
            throughput: [1.0; 3],
            far: samples.far_points.clone(),
            near: samples.near_points.clone(),
            normal: samples.normal,
            centroid: samples.centroid,
            corners: samples.corners,
        };
        let mut stack = vec![start];
        while let Some(chain) = stack.pop() {
            if chain.apertures.len() as u32 >= max_depth {
                continue;
            }
            for (i, a) in apertures.0.iter().enumerate() {
                if chain.apertures.last() == Some(&i) {
                    continue;
                }
                // The (virtual) shooter must face the aperture, and the aperture it.
                let source_faces = a.corners.iter().any(|c| (*c - chain.corners[0]).dot(chain.normal) > 0.0);
                if !source_faces || !a.faces_any(&chain.corners) {
                    continue;
                }
                // After a previous mirror, the aperture must lie in front of it.
                if let Some(&last) = chain.apertures.last() {
                    if !apertures.0[last].faces_any(&a.corners) {
                        continue;
                    }
                }
                let next = ImageChain {
                    apertures: chain.apertures.iter().copied().chain([i]).collect(),
                    throughput: [0, 1, 2].map(|c| chain.throughput[c] * a.reflectance[c]),
                    far: chain.far.iter().map(|p| a.reflect_point(*p)).collect(),
                    near: chain.near.iter().map(|p| a.reflect_point(*p)).collect(),
                    normal: a.reflect_vector(chain.normal),
                    centroid: a.reflect_point(chain.centroid),
                    corners: chain.corners.map(|p| a.reflect_point(p)),
                };
                chains.push(next.clone());
                stack.push(next);
            }
        }
        chains
    }

    /// One shot's light by way of mirrors, by the method of images. Returns the rays cast.
    pub(crate) fn images_shot(
        &self,
        caster: &dyn RayCaster,
        shot: [f64; 3],
        samples: &ShotSamples,
        state: &mut MirrorState,
        receipts: &mut Receipts,
    ) -> u64 {
        let Some(transport) = &self.mirrors else { return 0 };
        let Some(apertures) = &transport.images else { return 0 };
        let chains = self.image_chains(apertures, samples, transport.max_depth);
        if chains.is_empty() {
            return 0;
        }
        let shooter_end =
            |p: DVec3| SurfacePoint { position: p, normal: samples.normal, scale: samples.scale }.endpoint();
        const CHUNK: usize = 32;
        let Receipts { gains, radiosity } = receipts;
        let results: Vec<(u64, [f64; 3])> = self
            .receivers
            .par_chunks(CHUNK)
            .zip(gains.par_chunks_mut(CHUNK))
            .zip(radiosity.par_chunks_mut(CHUNK))
            .map_init(Buffers::default, |buffers, ((chunk, chunk_gains), chunk_radiosity)| {
                let Buffers { rays, pending, blocked } = buffers;
                rays.clear();
                pending.clear();
                for (i, r) in chunk.iter().enumerate() {
                    let p = r.point.position;
                    let from = r.point.endpoint();
                    for (ci, chain) in chains.iter().enumerate() {
                        let last = &apertures.0[*chain.apertures.last().unwrap_or(&0)];
                        if (p - last.point).dot(last.normal) <= 0.0 || (p - chain.corners[0]).dot(chain.normal) <= 0.0 {
                            continue;
                        }
                        let near = (p - chain.centroid).length_squared() < samples.near_distance_squared;
                        let (virtual_points, real_points, delta_area) = if near {
                            (&chain.near, &samples.near_points, samples.near_area)
                        } else {
                            (&chain.far, &samples.far_points, samples.far_area)
                        };
                        'samples: for (y_virtual, y_real) in virtual_points.iter().zip(real_points) {
                            let d = *y_virtual - p;
                            let r2 = d.length_squared();
                            let inverse_length = 1.0 / r2.sqrt();
                            let term = disk_term(
                                d.dot(r.point.normal) * inverse_length,
                                -d.dot(chain.normal) * inverse_length,
                                r2,
                                delta_area,
                            );
                            if term <= 0.0 {
                                continue;
                            }
                            // Unfold: cross each aperture, last to first, inside its boundary.
                            let first_ray = rays.len();
                            let mut leg_start = from;
                            let mut origin = p;
                            let mut target = *y_virtual;
                            for &ai in chain.apertures.iter().rev() {
                                let a = &apertures.0[ai];
                                let direction = target - origin;
                                let denominator = direction.dot(a.normal);
                                let t = (a.point - origin).dot(a.normal) / denominator;
                                if denominator >= 0.0 || !(t > 0.0 && t < 1.0) {
                                    rays.truncate(first_ray);
                                    continue 'samples;
                                }
                                let x = origin + t * direction;
                                if !a.contains(x) {
                                    rays.truncate(first_ray);
                                    continue 'samples;
                                }
                                let end = SurfacePoint { position: x, normal: a.normal, scale: a.scale }.endpoint();
                                rays.push(leg(&leg_start, &end));
                                leg_start = end;
                                origin = x;
                                target = a.reflect_point(target);
                            }
                            rays.push(leg(&leg_start, &shooter_end(*y_real)));
                            pending.push(Pending {
                                receiver: i as u32,
                                term,
                                chain: ci as u32,
                                first_ray: first_ray as u32,
                                rays: (rays.len() - first_ray) as u32,
                            });
                        }
                    }
                }
                blocked.clear();
                blocked.resize(rays.len(), false);
                caster.occluded(rays, blocked);
                let mut form_factors = vec![[0.0f64; 3]; chunk.len()];
                for t in pending.iter() {
                    let legs = &blocked[t.first_ray as usize..(t.first_ray + t.rays) as usize];
                    if legs.iter().all(|b| !b) {
                        let throughput = chains[t.chain as usize].throughput;
                        for c in 0..3 {
                            form_factors[t.receiver as usize][c] += t.term * throughput[c];
                        }
                    }
                }
                let mut deposited = [0.0; 3];
                for (((r, f), gain), b) in
                    chunk.iter().zip(&form_factors).zip(chunk_gains.iter_mut()).zip(chunk_radiosity.iter_mut())
                {
                    let extra = [0, 1, 2].map(|c| vertex_gain(r.reflectance, shot, f[c])[c]);
                    let share = transport.vertex_area_sum[r.vertex as usize] / 3.0;
                    for c in 0..3 {
                        gain[c] += extra[c];
                        b[c] += extra[c];
                        deposited[c] += extra[c] * share;
                    }
                }
                (rays.len() as u64, deposited)
            })
            .collect();
        let mut cast = 0;
        for (rays, deposited) in results {
            cast += rays;
            for (total, d) in state.balance.deposited.iter_mut().zip(deposited) {
                *total += d;
            }
        }
        state.balance.rays += cast;
        cast
    }
}

/// A real leg of an unfolded path between two prepared ends.
fn leg(from: &Endpoint, to: &Endpoint) -> Ray {
    let d = to.point - from.point;
    segment(from, to, d, 1.0 / d.length())
}
