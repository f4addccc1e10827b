//! `images`: the exact method of images for planar mirrors ([WCG87]; Radiance's
//! virtual light sources), the yardstick for the seed's approximation.
//!
//! For a chain of mirror apertures a₁ … aₙ (light going shooter → a₁ → … → aₙ →
//! vertex), every sample point y of the shooter is reflected through the planes of
//! a₁ … aₙ in order, giving the virtual point y′ = Rₙ(… R₁(y)). The path from the
//! receiver vertex towards y′ is unfolded through the chain
//! ([`espelho_scene::mirror::Apertures::unfold`]), and every real leg must be
//! unoccluded. Then Eq. 2 holds on the unfolded geometry: r = |v − y′|, cos θ₁ at the
//! vertex towards y′, cos θ₂ at y′ against the reflected shooter normal; and the
//! term is scaled by Π ρ_S.

use espelho_raycast::offset::{segment_between_endpoints, SurfacePoint};
use espelho_raycast::{Ray, RayCaster};
use espelho_scene::mirror::{Apertures, ImageChain};
use espelho_scene::{Mesh, Scene};
use glam::DVec3;
use rayon::prelude::*;

use super::paths::{CentreRays, MirrorState};
use super::{MirrorContext, MirrorMode, MirrorShot, MirrorTransport};
use crate::form_factor::{disk_term, vertex_gain};
use crate::receivers::Receipts;
use crate::shoot::ShotSamples;

/// A chain of apertures as seen from one shooter, with the shooter's samples through it.
#[derive(Debug, Clone)]
struct ShooterImage {
    chain: ImageChain,
    /// The shooter's samples and centroid reflected through the chain.
    far: Vec<DVec3>,
    near: Vec<DVec3>,
    centroid: DVec3,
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
    crossings: Vec<(usize, DVec3)>,
}

/// Receivers per task of [`Images::images_shot`].
const CHUNK: usize = 32;

/// The `images` transport: the scene's apertures, and the centre rays for the power account.
#[derive(Debug)]
pub(crate) struct Images {
    rays: CentreRays,
    apertures: Apertures,
}

impl Images {
    /// Precondition: `mesh` was built from `scene`.
    pub(crate) fn new(scene: &Scene, mesh: &Mesh) -> Images {
        Images { rays: CentreRays::new(scene, mesh), apertures: Apertures::from_scene(scene) }
    }

    /// Every chain of apertures light from the shooter can follow, with its samples.
    fn shooter_images(&self, samples: &ShotSamples, max_depth: u32) -> Vec<ShooterImage> {
        self.apertures
            .chains(samples.corners, samples.normal, max_depth)
            .into_iter()
            .map(|chain| {
                let image = |p: DVec3| self.apertures.image_of(&chain.apertures, p);
                ShooterImage {
                    far: samples.far_points.iter().map(|&p| image(p)).collect(),
                    near: samples.near_points.iter().map(|&p| image(p)).collect(),
                    centroid: image(samples.centroid),
                    chain,
                }
            })
            .collect()
    }

    /// One shot's light by way of mirrors, by the method of images. Returns the rays cast.
    fn images_shot(
        &self,
        ctx: &MirrorContext,
        caster: &dyn RayCaster,
        shot: [f64; 3],
        samples: &ShotSamples,
        state: &mut MirrorState,
        receipts: &mut Receipts,
    ) -> u64 {
        let images = self.shooter_images(samples, ctx.max_depth);
        if images.is_empty() {
            return 0;
        }
        let apertures = &self.apertures.0;
        let shooter_end =
            |p: DVec3| SurfacePoint { position: p, normal: samples.normal, scale: samples.scale }.endpoint();
        let Receipts { gains, radiosity, .. } = receipts;
        let results: Vec<(u64, [f64; 3])> = ctx
            .receivers
            .list
            .par_chunks(CHUNK)
            .zip(gains.par_chunks_mut(CHUNK))
            .zip(radiosity.par_chunks_mut(CHUNK))
            .map_init(Buffers::default, |buffers, ((chunk, chunk_gains), chunk_radiosity)| {
                let Buffers { rays, pending, blocked, crossings } = buffers;
                rays.clear();
                pending.clear();
                for (i, r) in chunk.iter().enumerate() {
                    let p = r.point.position;
                    let from = r.point.endpoint();
                    for (ci, image) in images.iter().enumerate() {
                        let chain = &image.chain;
                        let last = &apertures[*chain.apertures.last().unwrap_or(&0)];
                        if (p - last.point).dot(last.normal) <= 0.0 || (p - chain.corners[0]).dot(chain.normal) <= 0.0 {
                            continue;
                        }
                        let near = (p - image.centroid).length_squared() < samples.near_distance_squared;
                        let (virtual_points, real_points, delta_area) = if near {
                            (&image.near, &samples.near_points, samples.near_area)
                        } else {
                            (&image.far, &samples.far_points, samples.far_area)
                        };
                        for (y_virtual, y_real) in virtual_points.iter().zip(real_points) {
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
                            crossings.clear();
                            if !self.apertures.unfold(&chain.apertures, p, *y_virtual, crossings) {
                                continue;
                            }
                            let first_ray = rays.len();
                            let mut leg_start = from;
                            for &(ai, x) in crossings.iter() {
                                let a = &apertures[ai];
                                let end = SurfacePoint { position: x, normal: a.normal, scale: a.scale }.endpoint();
                                rays.push(segment_between_endpoints(&leg_start, &end));
                                leg_start = end;
                            }
                            rays.push(segment_between_endpoints(&leg_start, &shooter_end(*y_real)));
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
                        let throughput = images[t.chain as usize].chain.throughput;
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
                    let share = self.rays.vertex_area_sum[r.vertex as usize] / 3.0;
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

impl MirrorTransport for Images {
    fn mode(&self) -> MirrorMode {
        MirrorMode::Images
    }

    fn centre_rays(&self) -> &CentreRays {
        &self.rays
    }

    fn shoot(&self, ctx: &MirrorContext, state: &mut MirrorState, shot: &MirrorShot, receipts: &mut Receipts) -> u64 {
        // The one-ray paths keep the power account; the deposits are this estimator's own.
        let rays = self.rays.shoot(ctx, state, shot, None, None);
        rays + self.images_shot(ctx, shot.caster, shot.radiosity, shot.samples, state, receipts)
    }
}
