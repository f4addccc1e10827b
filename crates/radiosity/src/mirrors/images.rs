//! `images`: the exact method of images for planar mirrors (\[WCG87\]; Radiance's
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
use espelho_scene::mirror::{Apertures, ImageChain};
use espelho_scene::{Mesh, Scene};
use glam::DVec3;
use rayon::prelude::*;

use super::paths::{CentreRays, MirrorState};
use super::{MirrorContext, MirrorMode, MirrorShot, MirrorTransport};
use crate::form_factor::{vertex_gain, Triangle};
use crate::receivers::Receipts;
use crate::shoot::{kernel, ShotSamples, ShotTask};
use crate::visibility::{self, Batch, Pair, SampleLegs, VisibilityCounts};

/// A chain of apertures as seen from one shooter, with the shooter's samples through it.
#[derive(Debug, Clone)]
struct ShooterImage {
    chain: ImageChain,
    /// The shooter's image, ready for its form factors.
    triangle: Triangle,
    /// The shooter's samples reflected through the chain.
    points: Vec<DVec3>,
}

#[derive(Debug, Default)]
struct Buffers {
    pairs: Vec<Pair>,
    batch: Batch,
    crossings: Vec<(usize, DVec3)>,
}

/// Most chains one shot follows. The chains multiply with the apertures (K (K − 1)^(d − 1)
/// at depth d: a box of four mirror walls at depth 8 gives 8 748; a tessellated curved
/// mirror, whose every facet is an aperture, far more), and each costs a form factor
/// and a visibility test per receiver. Past this many the shot's depth gives way
/// (shallow chains carry the most light), and the report counts such shots.
pub const MAX_CHAINS_PER_SHOT: usize = 4096;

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

    /// Every chain of apertures light from the shooter can follow, with its samples,
    /// at most [`MAX_CHAINS_PER_SHOT`] of them: past that the depth gives way (the
    /// shot is counted in `state`).
    fn shooter_images(&self, samples: &ShotSamples, max_depth: u32, state: &mut MirrorState) -> Vec<ShooterImage> {
        let bounded = self.apertures.bounded_chains(
            samples.triangle().corners,
            samples.triangle().normal,
            max_depth,
            MAX_CHAINS_PER_SHOT,
        );
        if bounded.depth < max_depth {
            state.depth_limited_shots += 1;
            state.least_depth = state.least_depth.min(bounded.depth);
        }
        bounded
            .chains
            .into_iter()
            .map(|chain| {
                let points =
                    samples.rays().points.iter().map(|&p| self.apertures.image_of(&chain.apertures, p)).collect();
                ShooterImage { triangle: Triangle::new(chain.corners, chain.normal), chain, points }
            })
            .collect()
    }

    /// One shot's light by way of mirrors, by the method of images: for each chain,
    /// the exact unoccluded form factor to the shooter's image, times the visible
    /// fraction its samples find (a sample counts as clear when its unfolded path
    /// crosses every aperture inside it and every real leg is clear). Returns the rays cast.
    fn images_shot(
        &self,
        ctx: &MirrorContext,
        task: &ShotTask,
        state: &mut MirrorState,
        receipts: &mut Receipts,
    ) -> u64 {
        let samples = task.samples;
        let images = self.shooter_images(samples, ctx.max_depth, state);
        if images.is_empty() {
            return 0;
        }
        let apertures = &self.apertures.0;
        let Receipts { gains, radiosity, .. } = receipts;
        let results: Vec<(u64, [f64; 3])> = ctx
            .receivers
            .list
            .par_chunks(CHUNK)
            .zip(gains.par_chunks_mut(CHUNK))
            .zip(radiosity.par_chunks_mut(CHUNK))
            .map_init(Buffers::default, |buffers, ((chunk, chunk_gains), chunk_radiosity)| {
                let Buffers { pairs, batch, crossings } = buffers;
                pairs.clear();
                for (slot, r) in chunk.iter().enumerate() {
                    let p = r.point.position;
                    for (ci, image) in images.iter().enumerate() {
                        let chain = &image.chain;
                        let last = &apertures[*chain.apertures.last().unwrap_or(&0)];
                        if (p - last.point).dot(last.normal) <= 0.0 {
                            continue;
                        }
                        let f = image.triangle.form_factor_from(p, r.point.normal);
                        if f > 0.0 {
                            let share = f * r.area * task.share_scale;
                            let plan = visibility::plan(task.visibility, share);
                            let single = samples.single_sample(r.vertex, 1 + ci as u64);
                            pairs.push(Pair::new(slot as u32, ci as u32, f, plan, single));
                        }
                    }
                }
                let sample_rays = samples.rays();
                let mut counts = VisibilityCounts::default();
                let cast = visibility::estimate(
                    task.caster,
                    batch,
                    pairs,
                    sample_rays.points.len(),
                    &mut counts,
                    |pair, i, rays| {
                        let r = &chunk[pair.slot as usize];
                        let image = &images[pair.target as usize];
                        let y_virtual = image.points[i];
                        let weight = kernel(r.point.position, r.point.normal, y_virtual, image.chain.normal);
                        if weight <= 0.0 {
                            return SampleLegs::Ignore;
                        }
                        // Unfold: cross each aperture, last to first, inside its boundary.
                        crossings.clear();
                        if !self.apertures.unfold(&image.chain.apertures, r.point.position, y_virtual, crossings) {
                            return SampleLegs::Blocked(weight);
                        }
                        let mut leg_start = r.origin;
                        for &(ai, x) in crossings.iter() {
                            let a = &apertures[ai];
                            let end = SurfacePoint { position: x, normal: a.normal, scale: a.scale }.endpoint();
                            rays.push(segment_between_endpoints(&leg_start, &end));
                            leg_start = end;
                        }
                        rays.push(segment_between_endpoints(&leg_start, &sample_rays.ends[i]));
                        SampleLegs::Cast(weight)
                    },
                );
                let mut form_factors = vec![[0.0f64; 3]; chunk.len()];
                for pair in pairs.iter() {
                    let throughput = images[pair.target as usize].chain.throughput;
                    let f = pair.visible_form_factor_or(0.0);
                    for c in 0..3 {
                        form_factors[pair.slot as usize][c] += f * throughput[c];
                    }
                }
                let mut deposited = [0.0; 3];
                for (((r, f), gain), b) in
                    chunk.iter().zip(&form_factors).zip(chunk_gains.iter_mut()).zip(chunk_radiosity.iter_mut())
                {
                    let extra = [0, 1, 2].map(|c| vertex_gain(r.reflectance, task.shot, f[c])[c]);
                    for c in 0..3 {
                        gain[c] += extra[c];
                        b[c] = ctx.accumulation.store(b[c] + extra[c]);
                        deposited[c] += extra[c] * r.area;
                    }
                }
                (cast, deposited)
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
        rays + self.images_shot(ctx, &shot.task, state, receipts)
    }
}
