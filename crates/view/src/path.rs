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
//! k (progressive snapshots at powers of two). Paths are traced in waves of
//! [`WAVE`], a tile's samples in order, each step one ray-casting call for the
//! wave's rays and one for its shadow rays; a path's result does not depend on the
//! others in its wave.

use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use espelho_cluster::{Ranks, Single};
use espelho_scene::{MaterialKind, Mesh};
use glam::DVec3;
use rayon::prelude::*;

use crate::camera::PinholeCamera;
use crate::emitters::{Emitters, LightSelection};
use crate::view::Image;
use espelho_raycast::caster::{Coherence, Ray, RayCaster};
use espelho_raycast::offset::{ray_from, segment_between, SurfacePoint};
use espelho_raycast::sampling::{cosine_direction, Sampler};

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
    /// Each element's index into the emitters' elements, or [`NOT_EMITTER`].
    index: Vec<u32>,
}

impl<'a> PathScene<'a> {
    /// Emitters chosen as `auto` says ([`LightSelection::resolve`]). Precondition:
    /// the mesh has an emitter.
    pub fn new(mesh: &'a Mesh) -> PathScene<'a> {
        PathScene::choosing(LightSelection::Auto, mesh)
    }

    /// Next-event estimation choosing emitters as `selection` says.
    pub fn choosing(selection: LightSelection, mesh: &'a Mesh) -> PathScene<'a> {
        let emitters = Emitters::choosing(selection, mesh);
        let mut index = vec![NOT_EMITTER; mesh.elements.len()];
        for (k, &e) in emitters.elements.iter().enumerate() {
            index[e as usize] = k as u32;
        }
        PathScene { mesh, emitters, index }
    }

    /// How next-event estimation chooses emitters (never `auto`).
    pub fn selection(&self) -> LightSelection {
        if self.emitters.tree().is_some() {
            LightSelection::Tree
        } else {
            LightSelection::Power
        }
    }

    /// Probability density, per unit area, of next-event estimation at `from`
    /// (unit geometric normal `normal`) picking the point `y` of element `e`.
    fn area_pdf(&self, from: DVec3, normal: DVec3, e: usize, y: DVec3) -> f64 {
        let k = self.index[e];
        if k == NOT_EMITTER {
            return 0.0;
        }
        let k = k as usize;
        self.emitters.probability_at(self.mesh, from, normal, k) * self.emitters.density_at(self.mesh, k, from, y, true)
    }

    /// A point on an emitter for next-event estimation at `p` (unit geometric normal
    /// `n`): (element, point, pdf per unit area), or `None` when no emitter can reach
    /// `p`. Always draws three numbers from `rng`.
    fn sample_emitter(&self, p: DVec3, n: DVec3, rng: &mut Sampler) -> Option<(usize, DVec3, f64)> {
        let u = rng.uniform();
        let (s, t) = (rng.uniform(), rng.uniform());
        let (k, probability, _) = self.emitters.choose_at(self.mesh, p, n, u)?;
        let (y, density) = self.emitters.point_at(self.mesh, k, p, [s, t], true)?;
        Some((self.emitters.elements[k] as usize, y, probability * density))
    }
}

/// [`PathScene`]'s index of an element that does not emit.
const NOT_EMITTER: u32 = u32::MAX;

/// The power heuristic of two techniques' densities.
fn power_heuristic(chosen: f64, other: f64) -> f64 {
    let (a, b) = (chosen * chosen, other * other);
    if a + b == 0.0 {
        0.0
    } else {
        a / (a + b)
    }
}

#[derive(Default)]
struct Counters {
    camera: u64,
    bounce: u64,
    shadow: u64,
    capped: u64,
}

/// Paths traced together, a wave: each step casts every live path's next ray in one
/// call, then every shadow ray of that step in another, so that a call carries up to
/// this many rays (the one-ray calls this replaced spent a measured quarter of their
/// time in the call itself). Each path draws from its own stream in the same order as
/// alone, so the wave changes no result, bit for bit.
pub const WAVE: usize = 256;

/// One camera sample's path in flight.
struct PathState {
    ray: Ray,
    rng: Sampler,
    /// Radiance gathered so far.
    l: [f64; 3],
    throughput: [f64; 3],
    /// Density of the cosine bounce that produced `ray`, if it left a diffuse vertex
    /// and has met no mirror since: emitters it meets then are weighted by MIS.
    bounce_pdf: Option<f64>,
    origin: DVec3,
    /// The geometric normal at `origin` (where a diffuse vertex sent the ray).
    origin_normal: DVec3,
    travelled: f64,
    /// Vertices found so far.
    vertex: u32,
}

impl PathState {
    fn new(ray: Ray, rng: Sampler) -> PathState {
        PathState {
            ray,
            rng,
            l: [0.0; 3],
            throughput: [1.0; 3],
            bounce_pdf: None,
            origin: ray.origin.as_dvec3(),
            origin_normal: DVec3::ZERO,
            travelled: 0.0,
            vertex: 0,
        }
    }
}

/// What one path's vertex leaves to do: a next-event contribution waiting on its
/// shadow ray, and whether the path goes on (with its next ray set).
struct Step {
    shadow: Option<(Ray, [f64; 3])>,
    goes_on: bool,
}

/// The vertex where `path.ray` meets `hit` (or nothing): emission found, next-event
/// estimation set up and the next ray chosen, drawing from the path's stream.
fn step(scene: &PathScene, path: &mut PathState, hit: Option<espelho_raycast::Hit>, counters: &mut Counters) -> Step {
    const END: Step = Step { shadow: None, goes_on: false };
    let Some(hit) = hit else { return END };
    let e = hit.element as usize;
    let attributes = &scene.mesh.attributes;
    let n = attributes.normal[e];
    let d = path.ray.direction.as_dvec3().normalize();
    let cos_in = -d.dot(n);
    if cos_in <= 0.0 {
        return END; // the back of a face is black
    }
    let p = scene.mesh.point_at(e, hit.u, hit.v);
    path.travelled += path.origin.distance(p);
    // Offsets and sidedness on the true face `n`; reflection and cosines about the
    // shading normal `shading` (the same vector where the surface is flat). A
    // direction the shading normal sends below the true face is lost.
    let here = SurfacePoint { position: p, normal: n, scale: attributes.scale[e] };
    let shading = scene.mesh.shading_normal(e, hit.u as f64, hit.v as f64);
    // A textured surface's reflectance here: its mean times texel over mean.
    let modulation = scene.mesh.texture_modulation(e, hit.u as f64, hit.v as f64);
    let reflectance = [0, 1, 2].map(|c| attributes.reflectance[e][c] * modulation[c]);
    let throughput = &mut path.throughput;
    match attributes.kind[e] {
        MaterialKind::Mirror => {
            for (t, r) in throughput.iter_mut().zip(reflectance) {
                *t *= r;
            }
            let reflected = d.reflect(shading);
            if reflected.dot(n) <= 0.0 {
                return END;
            }
            path.ray = ray_from(&here, reflected);
            counters.bounce += 1;
            // A bounce that met a mirror is no longer one NEE could have produced.
            path.bounce_pdf = None;
            path.origin = p;
            Step { shadow: None, goes_on: true }
        }
        MaterialKind::Diffuse => {
            let emitted = attributes.emitted_radiance[e];
            if emitted.iter().any(|&x| x > 0.0) {
                let weight = match path.bounce_pdf {
                    // Reached straight from a diffuse vertex: MIS against NEE.
                    Some(pdf) => {
                        let area_pdf = scene.area_pdf(path.origin, path.origin_normal, e, p);
                        let light_pdf = area_pdf * path.travelled * path.travelled / cos_in;
                        power_heuristic(pdf, light_pdf)
                    }
                    // From the camera, or by way of mirrors: only this technique finds it.
                    None => 1.0,
                };
                for ch in 0..3 {
                    path.l[ch] += throughput[ch] * emitted[ch] * weight;
                }
            }
            // Next-event estimation: the contribution if the shadow ray is clear.
            let rng = &mut path.rng;
            let mut shadow = None;
            if let Some((k, y, area_pdf)) = scene.sample_emitter(p, n, rng) {
                let to = y - p;
                let r2 = to.length_squared();
                let w = to / r2.sqrt();
                let (cos_x, cos_y) = (w.dot(shading), -w.dot(attributes.normal[k]));
                if cos_x > 0.0 && cos_y > 0.0 && w.dot(n) > 0.0 {
                    let there = SurfacePoint { position: y, normal: attributes.normal[k], scale: attributes.scale[k] };
                    counters.shadow += 1;
                    let light_pdf = area_pdf * r2 / cos_y;
                    let weight = power_heuristic(light_pdf, cos_x / PI);
                    // Emitters are diffuse (a mirror cannot emit).
                    let le = attributes.emitted_radiance[k];
                    let contribution =
                        [0, 1, 2].map(|ch| throughput[ch] * reflectance[ch] / PI * le[ch] * cos_x / light_pdf * weight);
                    shadow = Some((segment_between(&here, &there), contribution));
                }
            }
            let end = Step { shadow, goes_on: false };
            // The cosine bounce: f cos / pdf = ρ.
            for (t, r) in throughput.iter_mut().zip(reflectance) {
                *t *= r;
            }
            if path.vertex >= 3 {
                let survive = throughput.iter().copied().fold(0.0, f64::max).min(0.95);
                if rng.uniform() >= survive {
                    return end;
                }
                for t in throughput.iter_mut() {
                    *t /= survive;
                }
            }
            if throughput.iter().all(|&t| t == 0.0) {
                return end;
            }
            let w = cosine_direction(shading, rng);
            if w.dot(n) <= 0.0 {
                return end;
            }
            path.bounce_pdf = Some(w.dot(shading) / PI);
            path.ray = ray_from(&here, w);
            counters.bounce += 1;
            path.origin = p;
            path.origin_normal = n;
            path.travelled = 0.0;
            Step { goes_on: true, ..end }
        }
    }
}

/// Traces `paths` (at most [`WAVE`], each set at its camera ray) to their ends,
/// leaving in each its radiance: a wave, each step one call for the live paths'
/// rays (coherent at the first step) and one for their shadow rays.
fn trace_wave(
    scene: &PathScene,
    caster: &dyn RayCaster,
    paths: &mut [PathState],
    max_bounces: u32,
    counters: &mut Counters,
) {
    counters.camera += paths.len() as u64;
    let mut live: Vec<usize> = (0..paths.len()).collect();
    let mut coherence = Coherence::Coherent;
    let (mut rays, mut hits, mut shadows, mut waiting, mut blocked) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    while !live.is_empty() {
        live.retain(|&i| {
            let capped = paths[i].vertex >= max_bounces;
            counters.capped += capped as u64;
            !capped
        });
        rays.clear();
        rays.extend(live.iter().map(|&i| paths[i].ray));
        hits.clear();
        hits.resize(rays.len(), None);
        if !rays.is_empty() {
            caster.closest_hits(&rays, coherence, &mut hits);
        }
        coherence = Coherence::Incoherent;
        shadows.clear();
        waiting.clear();
        let mut going_on = 0;
        for k in 0..live.len() {
            let i = live[k];
            let Step { shadow, goes_on } = step(scene, &mut paths[i], hits[k], counters);
            if let Some((ray, contribution)) = shadow {
                shadows.push(ray);
                waiting.push((i, contribution));
            }
            if goes_on {
                paths[i].vertex += 1;
                live[going_on] = i;
                going_on += 1;
            }
        }
        live.truncate(going_on);
        if !shadows.is_empty() {
            blocked.clear();
            blocked.resize(shadows.len(), false);
            caster.occluded(&shadows, &mut blocked);
            for (&(i, contribution), &b) in waiting.iter().zip(&blocked) {
                if !b {
                    for (l, c) in paths[i].l.iter_mut().zip(contribution) {
                        *l += c;
                    }
                }
            }
        }
    }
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
    let mut paths = Vec::with_capacity(WAVE);
    for first in (0..samples).step_by(WAVE) {
        paths.clear();
        paths.extend(
            (first..samples.min(first + WAVE as u32))
                .map(|i| PathState::new(ray, Sampler::new(seed, POINT_STREAM ^ index << 32, i as u64))),
        );
        trace_wave(scene, caster, &mut paths, max_bounces, &mut counters);
        for l in paths.iter().map(|p| p.l) {
            for c in 0..3 {
                sum[c] += l[c];
                squares[c] += l[c] * l[c];
            }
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
                // The tile's camera samples, pixel by pixel and each pixel's in order,
                // traced a wave at a time; each pixel's sums add its samples in order.
                let pixels: Vec<(u32, u32)> =
                    (y0..(y0 + TILE).min(h)).flat_map(|y| (x0..(x0 + TILE).min(w)).map(move |x| (x, y))).collect();
                let mut out = vec![[[0.0; 3]; 2]; pixels.len()];
                let samples = (0..pixels.len()).flat_map(|i| (first..last).map(move |sample| (i, sample)));
                let mut paths: Vec<PathState> = Vec::with_capacity(WAVE);
                let mut samples = samples.peekable();
                while samples.peek().is_some() {
                    let owners: Vec<usize> = samples
                        .by_ref()
                        .take(WAVE)
                        .map(|(i, sample)| {
                            let (x, y) = pixels[i];
                            let pixel = (y * w + x) as u64;
                            let mut rng = Sampler::new(settings.seed, 0x5041_5448 ^ (sample as u64) << 32, pixel);
                            let d = camera.ray_direction(x as f64 + rng.uniform(), y as f64 + rng.uniform());
                            let ray = Ray {
                                origin: camera.eye().as_vec3(),
                                direction: d.as_vec3(),
                                t_min: 0.0,
                                t_max: f32::INFINITY,
                            };
                            paths.push(PathState::new(ray, rng));
                            i
                        })
                        .collect();
                    trace_wave(scene, caster, &mut paths, settings.max_bounces, &mut local);
                    for (i, path) in owners.into_iter().zip(paths.drain(..)) {
                        let [sum, squares] = &mut out[i];
                        for (c, l) in path.l.into_iter().enumerate() {
                            sum[c] += l;
                            squares[c] += l * l;
                        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use espelho_scene::{MeshSettings, Scene};

    /// A wave gives each path what it gets traced alone, bit for bit, and the same
    /// counts: paths do not see each other's state or streams, and each next-event
    /// contribution lands on its own path. On the built-in scene (mirrors, an area
    /// light, blocks), paths of the view's camera from spread pixels.
    #[test]
    fn a_wave_traces_each_path_as_alone() {
        let scene = Scene::builtin();
        let mesh = Mesh::build(&scene, &MeshSettings::elements(60.0, 30.0));
        let path_scene = PathScene::new(&mesh);
        let camera = PinholeCamera::new(&scene.camera, 32, 32);
        let starts = || {
            (0..2 * WAVE as u64 + 37)
                .map(|i| {
                    let mut rng = Sampler::new(11, 0x7465_7374, i);
                    let d = camera.ray_direction(32.0 * rng.uniform(), 32.0 * rng.uniform());
                    let ray = Ray {
                        origin: camera.eye().as_vec3(),
                        direction: d.as_vec3(),
                        t_min: 0.0,
                        t_max: f32::INFINITY,
                    };
                    PathState::new(ray, rng)
                })
                .collect::<Vec<_>>()
        };
        espelho_raycast::each_backend(|backend| {
            let caster = backend.build(&mesh).unwrap();
            let (mut together, mut alone) = (starts(), starts());
            let (mut counted_together, mut counted_alone) = (Counters::default(), Counters::default());
            for wave in together.chunks_mut(WAVE) {
                trace_wave(&path_scene, caster.as_ref(), wave, 1024, &mut counted_together);
            }
            for path in alone.chunks_mut(1) {
                trace_wave(&path_scene, caster.as_ref(), path, 1024, &mut counted_alone);
            }
            for (i, (a, b)) in together.iter().zip(&alone).enumerate() {
                assert_eq!(
                    a.l.map(f64::to_bits),
                    b.l.map(f64::to_bits),
                    "{backend:?}: path {i}: {:?} against {:?}",
                    a.l,
                    b.l
                );
            }
            let counts = |c: &Counters| [c.camera, c.bounce, c.shadow, c.capped];
            assert_eq!(counts(&counted_together), counts(&counted_alone), "{backend:?}");
            assert!(together.iter().filter(|p| p.l.iter().any(|&x| x > 0.0)).count() > WAVE, "most paths find light");
            assert!(counted_together.shadow > WAVE as u64 && counted_together.bounce > WAVE as u64);
        });
    }
}
