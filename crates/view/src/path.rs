//! The reference path tracer (`--mode path`): unbiased for the scenes espelho
//! renders (Lambertian surfaces, pure mirrors, one-sided area emitters).
//!
//! At every diffuse vertex: next-event estimation (an emitter element chosen in
//! proportion to its power, a uniform point on it, one shadow ray) combined by
//! multiple importance sampling (power heuristic) with a cosine-sampled bounce
//! that may itself hit an emitter. Light that reaches a diffuse vertex by way of
//! one or more mirrors cannot be found by next-event estimation, so a bounce that
//! meets an emitter after a mirror takes full weight: every path is counted once,
//! by exactly one technique or by both with weights that sum to one. Mirrors
//! reflect ρ_s; back faces are black (surfaces are one-sided, as in the first pass).
//! Russian roulette from the fourth vertex on, with survival probability the
//! throughput's largest channel (at most 0.95), divides by that probability, so it
//! adds variance but no bias. The one bias is a safety cap of `max_bounces`
//! vertices (default 1024), which only a closed room of perfect mirrors reaches;
//! capped paths are counted.
//!
//! Each (pixel, sample) has its own random stream, so images are the same for a
//! given seed whatever the thread count, and a render of 2k samples extends one of
//! k (progressive snapshots at powers of two).

use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use espelho_cluster::{Ranks, Single};
use espelho_scene::{MaterialKind, Mesh};
use glam::DVec3;
use rayon::prelude::*;

use crate::camera::PinholeCamera;
use crate::emitters::Emitters;
use crate::view::Image;
use espelho_raycast::caster::{Coherence, Ray, RayCaster};
use espelho_raycast::offset::{ray_from, segment_between, SurfacePoint};
use espelho_raycast::sampling::Sampler;

/// Settings of the path tracer.
#[derive(Debug, Clone, Copy)]
pub struct PathSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    pub seed: u64,
    /// Safety cap on path vertices.
    pub max_bounces: u32,
    /// Stop after the first pass (of 1, 1, 2, 4 … samples) that ends past this many seconds.
    pub max_seconds: f64,
    /// Stop after the pass in progress once this is set (Ctrl-C); the image so far is returned.
    pub interrupt: Option<&'static AtomicBool>,
}

/// The mean radiance per pixel and the variance of that mean (per channel).
#[derive(Debug, Clone, PartialEq)]
pub struct PathImage {
    pub mean: Image,
    /// Sample variance over spp, divided by spp: the variance of each pixel's mean.
    pub variance: Image,
    pub spp: u32,
    /// Rays cast to produce it (camera, bounce and shadow rays).
    pub rays: u64,
}

/// Counts of the path tracer.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PathStats {
    pub camera_rays: u64,
    pub bounce_rays: u64,
    pub shadow_rays: u64,
    pub capped_paths: u64,
    pub seconds: f64,
}

/// The mesh (with its element table) and the emitter distribution, built once.
#[derive(Debug)]
pub struct PathScene<'a> {
    mesh: &'a Mesh,
    emitters: Emitters,
}

impl<'a> PathScene<'a> {
    /// Precondition: the mesh has an emitter.
    pub fn new(mesh: &'a Mesh) -> PathScene<'a> {
        PathScene { mesh, emitters: Emitters::new(mesh) }
    }

    /// Probability density, per unit area, of next-event estimation picking a point on element `e`.
    fn area_pdf(&self, e: usize) -> f64 {
        self.emitters.area_pdf(self.mesh, e)
    }

    /// A point on an emitter, chosen in proportion to power: (element, point, pdf per unit area).
    fn sample_emitter(&self, rng: &mut Sampler) -> (usize, DVec3, f64) {
        let (k, _) = self.emitters.choose(rng.uniform());
        let (s, t) = (rng.uniform(), rng.uniform());
        let sample = self.emitters.sample(self.mesh, k, s, t);
        (sample.element, sample.point, sample.area_pdf)
    }
}

/// The power heuristic of two techniques' densities.
fn power_heuristic(chosen: f64, other: f64) -> f64 {
    let (a, b) = (chosen * chosen, other * other);
    if a + b == 0.0 {
        0.0
    } else {
        a / (a + b)
    }
}

/// A cosine-distributed direction about the unit normal `n`.
fn cosine_direction(n: DVec3, rng: &mut Sampler) -> DVec3 {
    let (u1, u2) = (rng.uniform(), rng.uniform());
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = n.any_orthonormal_pair();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

fn closest(caster: &dyn RayCaster, ray: Ray, coherence: Coherence) -> Option<espelho_raycast::Hit> {
    let mut hit = [None];
    caster.closest_hits(&[ray], coherence, &mut hit);
    hit[0]
}

fn occluded(caster: &dyn RayCaster, ray: Ray) -> bool {
    let mut blocked = [false];
    caster.occluded(&[ray], &mut blocked);
    blocked[0]
}

#[derive(Default)]
struct Counters {
    camera: u64,
    bounce: u64,
    shadow: u64,
    capped: u64,
}

/// The radiance of one camera sample.
fn radiance(
    scene: &PathScene,
    caster: &dyn RayCaster,
    first: Ray,
    rng: &mut Sampler,
    max_bounces: u32,
    counters: &mut Counters,
) -> [f64; 3] {
    let mut l = [0.0; 3];
    let mut throughput = [1.0f64; 3];
    let mut ray = first;
    let mut coherence = Coherence::Coherent;
    // Density of the cosine bounce that produced `ray`, if it left a diffuse vertex
    // and has met no mirror since: emitters it meets then are weighted by MIS.
    let mut bounce_pdf: Option<f64> = None;
    let mut origin = ray.origin.as_dvec3();
    let mut travelled = 0.0;
    counters.camera += 1;
    for vertex in 0.. {
        if vertex >= max_bounces {
            counters.capped += 1;
            break;
        }
        let Some(hit) = closest(caster, ray, coherence) else { break };
        coherence = Coherence::Incoherent;
        let e = hit.element as usize;
        let attributes = &scene.mesh.attributes;
        let n = attributes.normal[e];
        let d = ray.direction.as_dvec3().normalize();
        let cos_in = -d.dot(n);
        if cos_in <= 0.0 {
            break; // the back of a face is black
        }
        let p = scene.mesh.point_at(e, hit.u, hit.v);
        travelled += origin.distance(p);
        // Offsets and sidedness on the true face `n`; reflection and cosines about the
        // shading normal `shading` (the same vector where the surface is flat). A
        // direction the shading normal sends below the true face is lost.
        let here = SurfacePoint { position: p, normal: n, scale: attributes.scale[e] };
        let shading = scene.mesh.shading_normal(e, hit.u as f64, hit.v as f64);
        // A textured surface's reflectance here: its mean times texel over mean.
        let modulation = scene.mesh.texture_modulation(e, hit.u as f64, hit.v as f64);
        let reflectance = [0, 1, 2].map(|c| attributes.reflectance[e][c] * modulation[c]);
        match attributes.kind[e] {
            MaterialKind::Mirror => {
                for (t, r) in throughput.iter_mut().zip(reflectance) {
                    *t *= r;
                }
                let reflected = d.reflect(shading);
                if reflected.dot(n) <= 0.0 {
                    break;
                }
                ray = ray_from(&here, reflected);
                counters.bounce += 1;
                // A bounce that met a mirror is no longer one NEE could have produced.
                bounce_pdf = None;
                origin = p;
                continue;
            }
            MaterialKind::Diffuse => {
                let emitted = attributes.emitted_radiance[e];
                if emitted.iter().any(|&x| x > 0.0) {
                    let weight = match bounce_pdf {
                        // Reached straight from a diffuse vertex: MIS against NEE.
                        Some(pdf) => {
                            let light_pdf = scene.area_pdf(e) * travelled * travelled / cos_in;
                            power_heuristic(pdf, light_pdf)
                        }
                        // From the camera, or by way of mirrors: only this technique finds it.
                        None => 1.0,
                    };
                    for ch in 0..3 {
                        l[ch] += throughput[ch] * emitted[ch] * weight;
                    }
                }
                // Next-event estimation.
                let (k, y, area_pdf) = scene.sample_emitter(rng);
                let to = y - p;
                let r2 = to.length_squared();
                let w = to / r2.sqrt();
                let (cos_x, cos_y) = (w.dot(shading), -w.dot(attributes.normal[k]));
                if cos_x > 0.0 && cos_y > 0.0 && w.dot(n) > 0.0 {
                    let there = SurfacePoint { position: y, normal: attributes.normal[k], scale: attributes.scale[k] };
                    counters.shadow += 1;
                    if !occluded(caster, segment_between(&here, &there)) {
                        let light_pdf = area_pdf * r2 / cos_y;
                        let weight = power_heuristic(light_pdf, cos_x / PI);
                        // Emitters are diffuse (a mirror cannot emit).
                        let le = attributes.emitted_radiance[k];
                        for ch in 0..3 {
                            l[ch] += throughput[ch] * reflectance[ch] / PI * le[ch] * cos_x / light_pdf * weight;
                        }
                    }
                }
                // The cosine bounce: f cos / pdf = ρ.
                for (t, r) in throughput.iter_mut().zip(reflectance) {
                    *t *= r;
                }
                if vertex >= 3 {
                    let survive = throughput.iter().copied().fold(0.0, f64::max).min(0.95);
                    if rng.uniform() >= survive {
                        break;
                    }
                    for t in throughput.iter_mut() {
                        *t /= survive;
                    }
                }
                if throughput.iter().all(|&t| t == 0.0) {
                    break;
                }
                let w = cosine_direction(shading, rng);
                if w.dot(n) <= 0.0 {
                    break;
                }
                bounce_pdf = Some(w.dot(shading) / PI);
                ray = ray_from(&here, w);
                counters.bounce += 1;
                origin = p;
                travelled = 0.0;
            }
        }
    }
    l
}

/// Stream of [`radiance_along`]'s paths.
const POINT_STREAM: u64 = 0x504f_494e;

/// The radiance arriving along `ray` (from what it first meets), estimated by
/// `samples` paths of the path tracer: the mean and the variance of the mean, per
/// channel. Path `i` draws from stream (`seed`, `index`, `i`), so a set of points is
/// reproducible. For checks of the first pass at chosen points (tests and studies).
pub fn radiance_along(
    scene: &PathScene,
    caster: &dyn RayCaster,
    ray: Ray,
    samples: u32,
    (seed, index): (u64, u64),
    max_bounces: u32,
) -> ([f64; 3], [f64; 3]) {
    let mut counters = Counters::default();
    let (mut sum, mut squares) = ([0.0f64; 3], [0.0f64; 3]);
    for i in 0..samples {
        let mut rng = Sampler::new(seed, POINT_STREAM ^ index << 32, i as u64);
        let l = radiance(scene, caster, ray, &mut rng, max_bounces, &mut counters);
        for c in 0..3 {
            sum[c] += l[c];
            squares[c] += l[c] * l[c];
        }
    }
    let n = samples.max(1) as f64;
    let mean = sum.map(|s| s / n);
    let variance = [0, 1, 2].map(|c| ((squares[c] / n - mean[c] * mean[c]).max(0.0)) / (n - 1.0).max(1.0));
    (mean, variance)
}

/// Per-pixel running sums: Σx and Σx² per channel.
type Sums = Vec<[[f64; 3]; 2]>;

const TILE: u32 = 16;

/// Renders `settings.spp` samples per pixel in passes of 1, 1, 2, 4, … samples,
/// calling `snapshot` after each pass with the image so far (powers of two).
pub fn render_path(
    scene: &PathScene,
    camera: &PinholeCamera,
    caster: &dyn RayCaster,
    settings: &PathSettings,
    snapshot: &mut dyn FnMut(&PathImage),
    progress: &(dyn Fn(u64, u64) + Sync),
) -> (PathImage, PathStats) {
    render_path_on(&Single, scene, camera, caster, settings, snapshot, progress)
}

/// [`render_path`] shared among `ranks`: each renders the tiles whose number is its
/// rank modulo their count (interleaved, so that costly parts of the image are
/// shared), and after every pass sends its tiles' sums to rank 0, which alone
/// holds the image, calls `snapshot` and returns it whole. Each pixel's samples are
/// the same whoever renders them, so rank 0's image is bit for bit the one process's.
/// Rank 0 decides when to stop (time budget, interrupt) and the others follow.
/// Elsewhere than on rank 0 the image returned holds nothing; the counts are every rank's.
pub fn render_path_on(
    ranks: &dyn Ranks,
    scene: &PathScene,
    camera: &PinholeCamera,
    caster: &dyn RayCaster,
    settings: &PathSettings,
    snapshot: &mut dyn FnMut(&PathImage),
    progress: &(dyn Fn(u64, u64) + Sync),
) -> (PathImage, PathStats) {
    let start = Instant::now();
    let (rank, size) = (ranks.rank(), ranks.size());
    let (w, h) = (settings.width, settings.height);
    let mut sums: Sums = vec![[[0.0; 3]; 2]; (w * h) as usize];
    let counters = [AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0)];
    let tiles_x = w.div_ceil(TILE);
    let tiles = tiles_x * h.div_ceil(TILE);
    let done = AtomicUsize::new(0);
    // Passes of 1, 1, 2, 4, … samples: a snapshot after each is a power of two.
    let mut passes = Vec::new();
    let mut planned = 0u32;
    while planned < settings.spp {
        let batch = planned.max(1).min(settings.spp - planned);
        passes.push((planned, planned + batch));
        planned += batch;
    }
    let mine: Vec<u32> = (0..tiles).filter(|&t| t as usize % size == rank).collect();
    let total_work = (mine.len() * passes.len()) as u64;
    let mut image = None;
    let mut counts = [0u64; 4];
    for (first, last) in passes {
        let interrupted = settings.interrupt.is_some_and(|flag| flag.load(Ordering::Relaxed));
        let stop = image.is_some() && (interrupted || start.elapsed().as_secs_f64() >= settings.max_seconds);
        if if size > 1 { ranks.agree(stop) } else { stop } {
            break;
        }
        let tile_sums: Vec<Vec<[[f64; 3]; 2]>> = mine
            .par_iter()
            .map(|&tile| {
                let (x0, y0) = ((tile % tiles_x) * TILE, (tile / tiles_x) * TILE);
                let mut local = Counters::default();
                let mut out = Vec::new();
                for y in y0..(y0 + TILE).min(h) {
                    for x in x0..(x0 + TILE).min(w) {
                        let pixel = (y * w + x) as u64;
                        let mut s = [[0.0; 3]; 2];
                        for sample in first..last {
                            let mut rng = Sampler::new(settings.seed, 0x5041_5448 ^ (sample as u64) << 32, pixel);
                            let d = camera.ray_direction(x as f64 + rng.uniform(), y as f64 + rng.uniform());
                            let ray = Ray {
                                origin: camera.eye().as_vec3(),
                                direction: d.as_vec3(),
                                t_min: 0.0,
                                t_max: f32::INFINITY,
                            };
                            let l = radiance(scene, caster, ray, &mut rng, settings.max_bounces, &mut local);
                            for c in 0..3 {
                                s[0][c] += l[c];
                                s[1][c] += l[c] * l[c];
                            }
                        }
                        out.push(s);
                    }
                }
                for (counter, value) in counters.iter().zip([local.camera, local.bounce, local.shadow, local.capped]) {
                    counter.fetch_add(value, Ordering::Relaxed);
                }
                progress(done.fetch_add(1, Ordering::Relaxed) as u64 + 1, total_work);
                out
            })
            .collect();
        let local_counts = counters.each_ref().map(|c| c.load(Ordering::Relaxed));
        let add = |sums: &mut Sums, tile: u32, values: &mut dyn Iterator<Item = [[f64; 3]; 2]>| {
            let (x0, y0) = ((tile % tiles_x) * TILE, (tile / tiles_x) * TILE);
            let (tw, th) = (TILE.min(w - x0), TILE.min(h - y0));
            for i in 0..tw * th {
                let v = values.next().expect("a sum for every pixel of the tile");
                let s = &mut sums[((y0 + i / tw) * w + x0 + i % tw) as usize];
                for k in 0..2 {
                    for c in 0..3 {
                        s[k][c] += v[k][c];
                    }
                }
            }
        };
        if size == 1 {
            for (&tile, values) in mine.iter().zip(tile_sums) {
                add(&mut sums, tile, &mut values.into_iter());
            }
            counts = local_counts;
        } else {
            let flat: Vec<f64> = tile_sums.iter().flatten().flat_map(|s| s.iter().flatten().copied()).collect();
            counts.copy_from_slice(&ranks.all_sum_u64(&local_counts));
            let Some(all) = ranks.gather_f64(&flat) else {
                image = Some(finish(&sums, w, h, last));
                continue;
            };
            // Rank by rank, each rank's tiles in order, six numbers a pixel.
            let mut values = all.chunks_exact(6).map(|v| [[v[0], v[1], v[2]], [v[3], v[4], v[5]]]);
            for from in 0..size {
                for tile in (0..tiles).filter(|&t| t as usize % size == from) {
                    add(&mut sums, tile, &mut values);
                }
            }
        }
        let mut current = finish(&sums, w, h, last);
        current.rays = counts[0..3].iter().sum();
        snapshot(&current);
        image = Some(current);
    }
    let stats = PathStats {
        camera_rays: counts[0],
        bounce_rays: counts[1],
        shadow_rays: counts[2],
        capped_paths: counts[3],
        seconds: start.elapsed().as_secs_f64(),
    };
    (image.unwrap_or_else(|| finish(&sums, w, h, 0)), stats)
}

/// Mean and variance of the mean from the sums of `n` samples.
fn finish(sums: &Sums, width: u32, height: u32, n: u32) -> PathImage {
    let n_f = n.max(1) as f64;
    let mean = sums.iter().map(|s| s[0].map(|x| (x / n_f) as f32)).collect();
    let variance = sums
        .iter()
        .map(|s| {
            [0, 1, 2].map(|c| {
                if n < 2 {
                    return f32::INFINITY;
                }
                let m = s[0][c] / n_f;
                (((s[1][c] - n_f * m * m) / (n_f - 1.0)).max(0.0) / n_f) as f32
            })
        })
        .collect();
    PathImage {
        mean: Image { width, height, pixels: mean },
        variance: Image { width, height, pixels: variance },
        spp: n,
        rays: 0,
    }
}
