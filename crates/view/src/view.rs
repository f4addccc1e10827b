//! The second pass: eye rays through jittered pixel samples, reflected off
//! mirrors, ending on diffuse surfaces where they take the radiance
//! interpolated from the element's vertices (docs/method.md, "The view pass"); under
//! `--direct pixel` the vertices hold only the indirect part and shadow rays add the
//! direct light at each diffuse hit ([`crate::direct`]).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use espelho_scene::Mesh;
use rayon::prelude::*;

use crate::camera::PinholeCamera;
use crate::direct::{add_clear_tests, light_points, DirectLights, LightQueue, LIGHT_STREAM};
use espelho_raycast::caster::{Coherence, Hit, Ray, RayCaster};
use espelho_raycast::offset::{ray_from, SurfacePoint};
use espelho_raycast::sampling::Sampler;

/// Linear radiance per pixel, rows from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    pub fn pixel(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[(y * self.width + x) as usize]
    }
}

/// What the view pass does at a mirror.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewMode {
    /// Eye rays stop at the first hit; mirrors show black (the one-pass image).
    FirstHit,
    /// Eye rays reflect off mirrors up to the depth cap (the two-pass image).
    ReflectMirrors,
}

/// Settings of the view pass.
#[derive(Debug, Clone, Copy)]
pub struct ViewSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel (box filter). A perfect square is stratified.
    pub spp: u32,
    pub seed: u64,
    /// Most mirror reflections along one eye path.
    pub max_depth: u32,
    pub mode: ViewMode,
}

/// Counts of the view pass, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ViewStats {
    pub camera_rays: u64,
    pub reflected_rays: u64,
    /// Paths that met a mirror after `max_depth` reflections (their contribution is dropped).
    pub depth_cap_hits: u64,
    pub seconds: f64,
    /// Tiles of the image, and how many were rendered (fewer when stopped early).
    pub tiles: u64,
    pub tiles_rendered: u64,
    /// Under `--direct pixel`: shadow rays cast for direct light (a path by way of
    /// mirrors casts one per real leg), and the seconds spent casting them, summed over threads.
    pub light_rays: u64,
    pub light_thread_seconds: f64,
}

/// What the view pass reads: the mesh (with its element table), the radiance of
/// every vertex, and under `--direct pixel` the lights to sample.
#[derive(Debug)]
pub struct ViewScene<'a> {
    mesh: &'a Mesh,
    /// Linear radiance of each vertex (L = B/π, emission included; without the
    /// direct part when `direct` is given).
    vertex_radiance: &'a [[f64; 3]],
    /// The lights and the light samples per camera sample, for `--direct pixel`.
    direct: Option<(&'a DirectLights<'a>, u32)>,
}

impl<'a> ViewScene<'a> {
    /// Precondition: `vertex_radiance.len() == mesh.positions.len()`.
    pub fn new(mesh: &'a Mesh, vertex_radiance: &'a [[f64; 3]]) -> ViewScene<'a> {
        assert_eq!(vertex_radiance.len(), mesh.positions.len(), "one radiance per vertex");
        ViewScene { mesh, vertex_radiance, direct: None }
    }

    /// Direct light per pixel: at every diffuse hit, `light_samples` samples of
    /// `lights` per camera sample are added to the vertex radiance, which must then
    /// be the first pass's without its direct part. Precondition: `light_samples ≥ 1`.
    pub fn with_direct(mut self, lights: &'a DirectLights<'a>, light_samples: u32) -> ViewScene<'a> {
        assert!(light_samples >= 1, "at least one light sample");
        self.direct = (!lights.is_empty()).then_some((lights, light_samples));
        self
    }

    /// Radiance at a hit on a diffuse element, interpolated from its vertices
    /// (barycentric), times its texture modulation where it has a texture.
    pub fn interpolated_radiance(&self, hit: &Hit) -> [f64; 3] {
        let [a, b, c] = self.mesh.elements[hit.element as usize].vertices;
        let (u, v) = (hit.u as f64, hit.v as f64);
        let w = [1.0 - u - v, u, v];
        let mut l = [0.0; 3];
        for (weight, vertex) in w.iter().zip([a, b, c]) {
            for (channel, value) in l.iter_mut().zip(self.vertex_radiance[vertex as usize]) {
                *channel += weight * value;
            }
        }
        // Texture modulation: the radiance of the mean reflectance times texel over mean.
        if self.mesh.attributes.texture[hit.element as usize].is_some() {
            let m = self.mesh.texture_modulation(hit.element as usize, u, v);
            for (channel, factor) in l.iter_mut().zip(m) {
                *channel *= factor;
            }
        }
        l
    }
}

const TILE: u32 = 16;

struct PathState {
    pixel: u32,
    /// The camera sample within the pixel.
    sample: u32,
    throughput: [f64; 3],
}

/// Renders the view pass. `progress(done, total)` is called as tiles finish.
pub fn render_view(
    view: &ViewScene,
    camera: &PinholeCamera,
    caster: &dyn RayCaster,
    settings: &ViewSettings,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> (Image, ViewStats) {
    render_view_until(view, camera, caster, settings, progress, &AtomicBool::new(false))
}

/// [`render_view`], stopping early once `stop` is set (by a Ctrl-C handler): tiles
/// not yet started are left black, and `ViewStats::tiles_rendered` falls short of
/// `ViewStats::tiles`. The tiles rendered are exactly those of a whole render.
pub fn render_view_until(
    view: &ViewScene,
    camera: &PinholeCamera,
    caster: &dyn RayCaster,
    settings: &ViewSettings,
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: &AtomicBool,
) -> (Image, ViewStats) {
    let start = Instant::now();
    let tiles_x = settings.width.div_ceil(TILE);
    let tiles_y = settings.height.div_ceil(TILE);
    let total = (tiles_x * tiles_y) as usize;
    let done = AtomicUsize::new(0);
    let results: Vec<Option<(Vec<[f64; 3]>, ViewStats)>> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|tile| {
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            let x0 = (tile % tiles_x) * TILE;
            let y0 = (tile / tiles_x) * TILE;
            let result = render_tile(view, camera, caster, settings, x0, y0);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Some(result)
        })
        .collect();

    let mut image = Image {
        width: settings.width,
        height: settings.height,
        pixels: vec![[0.0; 3]; (settings.width * settings.height) as usize],
    };
    let mut stats = ViewStats { tiles: total as u64, ..Default::default() };
    for (tile, result) in results.into_iter().enumerate() {
        let Some((pixels, tile_stats)) = result else { continue };
        stats.tiles_rendered += 1;
        let x0 = (tile as u32 % tiles_x) * TILE;
        let y0 = (tile as u32 / tiles_x) * TILE;
        let w = TILE.min(settings.width - x0);
        for (i, value) in pixels.iter().enumerate() {
            let (x, y) = (x0 + i as u32 % w, y0 + i as u32 / w);
            image.pixels[(y * settings.width + x) as usize] = value.map(|c| c as f32);
        }
        stats.camera_rays += tile_stats.camera_rays;
        stats.reflected_rays += tile_stats.reflected_rays;
        stats.depth_cap_hits += tile_stats.depth_cap_hits;
        stats.light_rays += tile_stats.light_rays;
        stats.light_thread_seconds += tile_stats.light_thread_seconds;
    }
    stats.seconds = start.elapsed().as_secs_f64();
    (image, stats)
}

/// The camera rays of one tile, pixel by pixel, with the path each starts (its pixel
/// within the tile and its sample within the pixel).
fn camera_rays(camera: &PinholeCamera, settings: &ViewSettings, x0: u32, y0: u32) -> (Vec<Ray>, Vec<PathState>) {
    let w = TILE.min(settings.width - x0);
    let h = TILE.min(settings.height - y0);
    let spp = settings.spp;
    let strata = (spp as f64).sqrt() as u32;
    let stratified = strata * strata == spp;
    let inverse_strata = 1.0 / strata as f64;
    let origin = camera.eye().as_vec3();
    let mut rays = Vec::with_capacity((w * h * spp) as usize);
    let mut paths = Vec::with_capacity(rays.capacity());
    for j in 0..h {
        for i in 0..w {
            let (x, y) = (x0 + i, y0 + j);
            let mut rng = Sampler::new(settings.seed, 0x5649_4557, (y * settings.width + x) as u64);
            for s in 0..spp {
                let (jx, jy) = if stratified {
                    (
                        ((s % strata) as f64 + rng.uniform()) * inverse_strata,
                        ((s / strata) as f64 + rng.uniform()) * inverse_strata,
                    )
                } else {
                    (rng.uniform(), rng.uniform())
                };
                rays.push(Ray {
                    origin,
                    direction: camera.ray_direction(x as f64 + jx, y as f64 + jy).as_vec3(),
                    t_min: 0.0,
                    t_max: f32::INFINITY,
                });
                paths.push(PathState { pixel: j * w + i, sample: s, throughput: [1.0; 3] });
            }
        }
    }
    (rays, paths)
}

/// The eye ray that leaves mirror element `hit.element` where `hit` met it, along
/// `incoming` reflected about the shading normal (the face's where the mirror is
/// flat); `None` where that reflection goes below the true face (it is lost).
pub(crate) fn mirror_reflection(mesh: &Mesh, hit: &Hit, incoming: glam::DVec3) -> Option<Ray> {
    let e = hit.element as usize;
    let normal = mesh.attributes.normal[e];
    let reflected = incoming.normalize().reflect(mesh.shading_normal(e, hit.u as f64, hit.v as f64));
    if reflected.dot(normal) <= 0.0 {
        return None;
    }
    let from = SurfacePoint { position: mesh.point_at(e, hit.u, hit.v), normal, scale: mesh.attributes.scale[e] };
    Some(ray_from(&from, reflected))
}

fn render_tile(
    view: &ViewScene,
    camera: &PinholeCamera,
    caster: &dyn RayCaster,
    settings: &ViewSettings,
    x0: u32,
    y0: u32,
) -> (Vec<[f64; 3]>, ViewStats) {
    let (mut rays, mut paths) = camera_rays(camera, settings, x0, y0);
    let spp = settings.spp;
    let w = TILE.min(settings.width - x0);
    let pixel_count = (w * TILE.min(settings.height - y0)) as usize;
    // Under `--direct pixel`: each pixel's light samples, stratified over all its
    // camera samples (`light_points`), `light_samples` per camera sample.
    let light_points: Vec<Vec<[f64; 2]>> = match view.direct {
        Some((_, n)) => (0..pixel_count as u32)
            .map(|i| {
                let (x, y) = (x0 + i % w, y0 + i / w);
                let mut rng = Sampler::new(settings.seed, LIGHT_STREAM, (y * settings.width + x) as u64);
                light_points(&mut rng, (spp * n) as usize)
            })
            .collect(),
        None => Vec::new(),
    };
    let mut light_queue = LightQueue::default();
    let mut light_blocked = Vec::new();
    let mut sums = vec![[0.0f64; 3]; pixel_count];
    let mut stats = ViewStats { camera_rays: rays.len() as u64, ..Default::default() };
    let mut hits = Vec::new();
    let mut coherence = Coherence::Coherent;
    let mut depth = 0;
    while !rays.is_empty() {
        hits.clear();
        hits.resize(rays.len(), None);
        caster.closest_hits(&rays, coherence, &mut hits);
        let mut next_rays = Vec::new();
        let mut next_paths = Vec::new();
        for ((ray, path), hit) in rays.iter().zip(&paths).zip(&hits) {
            let Some(hit) = hit else { continue };
            let e = hit.element as usize;
            let attributes = &view.mesh.attributes;
            let normal = attributes.normal[e];
            let incoming = ray.direction.as_dvec3();
            // One-sided surfaces: the back of a face is black.
            if incoming.dot(normal) >= 0.0 {
                continue;
            }
            match attributes.mirror_reflectance(e) {
                None => {
                    let l = view.interpolated_radiance(hit);
                    let sum = &mut sums[path.pixel as usize];
                    for c in 0..3 {
                        sum[c] += path.throughput[c] * l[c];
                    }
                    if let Some((lights, n)) = view.direct {
                        let m = view.mesh.texture_modulation(e, hit.u as f64, hit.v as f64);
                        let rho = [0, 1, 2].map(|c| attributes.reflectance[e][c] * m[c]);
                        if rho.iter().any(|&r| r > 0.0) {
                            let at = SurfacePoint {
                                position: view.mesh.point_at(e, hit.u, hit.v),
                                normal,
                                scale: attributes.scale[e],
                            };
                            let shading = view.mesh.shading_normal(e, hit.u as f64, hit.v as f64);
                            let weight = path.throughput.map(|t| t / n as f64);
                            let points = &light_points[path.pixel as usize];
                            for j in 0..n {
                                let u = points[(path.sample * n + j) as usize];
                                lights.queue(&at, shading, rho, u, weight, path.pixel, &mut light_queue);
                            }
                        }
                    }
                }
                Some(_) if settings.mode == ViewMode::FirstHit => {}
                Some(_) if depth == settings.max_depth => stats.depth_cap_hits += 1,
                Some(rho) => {
                    let Some(reflected) = mirror_reflection(view.mesh, hit, incoming) else { continue };
                    next_rays.push(reflected);
                    next_paths.push(PathState {
                        pixel: path.pixel,
                        sample: path.sample,
                        throughput: [0, 1, 2].map(|c| path.throughput[c] * rho[c]),
                    });
                }
            }
        }
        if !light_queue.tests.is_empty() {
            let started = Instant::now();
            light_blocked.clear();
            light_blocked.resize(light_queue.rays.len(), false);
            caster.occluded(&light_queue.rays, &mut light_blocked);
            add_clear_tests(&light_queue, &light_blocked, &mut sums);
            stats.light_rays += light_queue.rays.len() as u64;
            stats.light_thread_seconds += started.elapsed().as_secs_f64();
            light_queue.clear();
        }
        stats.reflected_rays += next_rays.len() as u64;
        rays = next_rays;
        paths = next_paths;
        coherence = Coherence::Incoherent;
        depth += 1;
    }
    let inv = 1.0 / settings.spp as f64;
    (sums.into_iter().map(|s| s.map(|c| c * inv)).collect(), stats)
}
