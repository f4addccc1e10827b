//! The first pass of espelho: progressive-refinement radiosity [CCWG88] with
//! ray-traced patch-to-vertex form factors [WEH89], as shared/method.md states it.
//!
//! Elements are both the shooting patches and the receiving elements. Every
//! quantity is accumulated in f64 per RGB channel. Mirrors (in this version)
//! only block and absorb: they never shoot and never receive.

pub mod analytic;
pub mod form_factor;
pub mod sampling;

use std::time::Instant;

use espelho_raytrace::offset::{coordinate_scale, segment_between, SurfacePoint};
use espelho_raytrace::sampling::Sampler;
use espelho_raytrace::{Ray, RayCaster};
use espelho_scene::{MaterialKind, Mesh, Scene};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

use form_factor::{disk_term, emitted_radiosity, radiance_from_radiosity, vertex_gain};

/// When the progressive loop stops, and how it samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolverSettings {
    /// Sample points (delta-areas) per shooter; a perfect square is best.
    pub samples: u32,
    /// For receivers in the shooter's near field (closer to its centroid than
    /// [`NEAR_FIELD_DIAMETERS`] of its diameters), `samples` times this many points.
    pub near_field_factor: u32,
    /// Stop when unshot power falls to this fraction of emitted power.
    pub residual: f64,
    /// Stop after this many shots.
    pub max_shots: u64,
    /// Stop after this many seconds of shooting.
    pub max_seconds: f64,
    pub seed: u64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            samples: 16,
            near_field_factor: 16,
            residual: 1e-3,
            max_shots: 1_000_000,
            max_seconds: 600.0,
            seed: 0,
        }
    }
}

/// Why the progressive loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Unshot power reached the residual target.
    Residual,
    /// The shot budget ran out.
    ShotBudget,
    /// The time budget ran out.
    TimeBudget,
}

/// Counters of the first pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SolverStats {
    pub shots: u64,
    pub visibility_rays: u64,
    pub seconds: f64,
}

/// The solved radiosity.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Radiosity B of each vertex (zero on mirrors), W/m² in scene units, per channel.
    pub vertex_radiosity: Vec<[f64; 3]>,
    /// Unshot radiosity left on each element.
    pub element_unshot: Vec<[f64; 3]>,
    /// Final unshot power over emitted power.
    pub residual: f64,
    pub stop: StopReason,
    pub stats: SolverStats,
}

impl Solution {
    /// Linear radiance of each vertex, L = B/π.
    pub fn vertex_radiance(&self) -> Vec<[f64; 3]> {
        self.vertex_radiosity
            .iter()
            .map(|&b| radiance_from_radiosity(b))
            .collect()
    }
}

/// How far towards the centroid of its elements a vertex on a surface's boundary,
/// where another surface abuts it, is
/// moved before its form factors are evaluated, as a fraction of the distance
/// (1: at the centroid of the elements that share it).
///
/// At a boundary where another surface abuts (a floor meeting a wall), the vertex
/// lies in the plane of the abutting surface, so every point of that surface sees
/// it at grazing incidence and the point form factor to it is exactly zero, while
/// the limit from inside the surface (what interpolation over the element needs)
/// is not: in a unit cube an edge vertex would see half the hemisphere, a corner
/// vertex a quarter. Evaluating inside recovers the limit, but only once the point
/// is about as far from the boundary as the abutting surface's near-field samples
/// are apart: in the unit-cube furnace (edges of 1/4) the row sums of such
/// vertices are off by up to 24% at a tenth of the way in, 5% at a quarter and
/// 0.4% at the centroid. The price is a shift of the boundary value by a third of
/// an element, the order of the interpolation error.
pub const BOUNDARY_INSET: f64 = 1.0;

/// The near field of a shooter, in shooter diameters from its centroid.
///
/// Where the receiver is as close to the shooter as the shooter is large, the
/// kernel cos θ₁ cos θ₂ / (π r²) varies by a large factor across each delta-area
/// and the few samples of the far field leave errors of several percent (10% is
/// common for a vertex next to an abutting wall). [WEH89] varies the number of
/// samples with distance for this reason; here near receivers get
/// `near_field_factor` times more strata, so a shot's cost grows only by the
/// handful of vertices around the shooter.
pub const NEAR_FIELD_DIAMETERS: f64 = 2.0;

/// Per-element and per-vertex data the solver reads on every shot.
#[derive(Debug)]
pub struct Solver<'a> {
    mesh: &'a Mesh,
    settings: SolverSettings,
    /// Unit normal of each element's surface.
    element_normal: Vec<DVec3>,
    element_scale: Vec<f64>,
    /// `None` for mirrors.
    element_reflectance: Vec<Option<[f64; 3]>>,
    element_emission: Vec<[f64; 3]>,
    /// Diffuse vertices, the receivers.
    receivers: Vec<Receiver>,
}

#[derive(Debug, Clone, Copy)]
struct Receiver {
    vertex: u32,
    point: SurfacePoint,
    reflectance: [f64; 3],
}

impl<'a> Solver<'a> {
    /// Prepares the solver. Precondition: `mesh` was built from `scene`.
    pub fn new(scene: &Scene, mesh: &'a Mesh, settings: SolverSettings) -> Solver<'a> {
        let surface = |s: u32| &scene.surfaces[s as usize];
        let element_scale: Vec<f64> = mesh
            .elements
            .iter()
            .map(|e| coordinate_scale(&mesh.corners(e)))
            .collect();
        // A vertex's error scale is the largest of the elements around it.
        let mut vertex_scale = vec![0.0f64; mesh.positions.len()];
        for (e, element) in mesh.elements.iter().enumerate() {
            for v in element.vertices {
                vertex_scale[v as usize] = vertex_scale[v as usize].max(element_scale[e]);
            }
        }
        // Where each vertex's form factors are evaluated: at the vertex, except where
        // its surface's boundary abuts another surface (see `BOUNDARY_INSET`).
        let boundary = mesh.abutting_vertices(scene);
        let mut centroid_sum = vec![(DVec3::ZERO, 0u32); mesh.positions.len()];
        for element in &mesh.elements {
            let c = mesh.corners(element).iter().copied().sum::<DVec3>() / 3.0;
            for v in element.vertices {
                centroid_sum[v as usize].0 += c;
                centroid_sum[v as usize].1 += 1;
            }
        }
        let evaluation_point = |v: usize| {
            let p = mesh.positions[v];
            let (sum, count) = centroid_sum[v];
            if boundary[v] && count > 0 {
                p + BOUNDARY_INSET * (sum / count as f64 - p)
            } else {
                p
            }
        };
        let receivers = (0..mesh.positions.len() as u32)
            .filter_map(|v| {
                let s = surface(mesh.vertex_surface[v as usize]);
                let m = scene.material_of(s);
                (m.kind == MaterialKind::Diffuse).then_some(Receiver {
                    vertex: v,
                    point: SurfacePoint {
                        position: evaluation_point(v as usize),
                        normal: s.normal,
                        scale: vertex_scale[v as usize],
                    },
                    reflectance: m.reflectance,
                })
            })
            .collect();
        Solver {
            mesh,
            settings,
            element_normal: mesh
                .elements
                .iter()
                .map(|e| surface(e.surface).normal)
                .collect(),
            element_scale,
            element_reflectance: mesh
                .elements
                .iter()
                .map(|e| {
                    let m = scene.material_of(surface(e.surface));
                    (m.kind == MaterialKind::Diffuse).then_some(m.reflectance)
                })
                .collect(),
            element_emission: mesh
                .elements
                .iter()
                .map(|e| emitted_radiosity(scene.material_of(surface(e.surface)).emitted_radiance))
                .collect(),
            receivers,
        }
    }

    /// Number of receiving (diffuse) vertices.
    pub fn receiver_count(&self) -> usize {
        self.receivers.len()
    }

    /// Runs progressive refinement to the residual, shot or time budget.
    /// `progress(shots, residual)` is called after every shot.
    pub fn solve(&self, caster: &dyn RayCaster, progress: &mut dyn FnMut(u64, f64)) -> Solution {
        let start = Instant::now();
        let mesh = self.mesh;
        let mut vertex_radiosity = vec![[0.0f64; 3]; mesh.positions.len()];
        for (e, element) in mesh.elements.iter().enumerate() {
            if self.element_reflectance[e].is_some() {
                for v in element.vertices {
                    vertex_radiosity[v as usize] = self.element_emission[e];
                }
            }
        }
        let mut unshot: Vec<[f64; 3]> = (0..mesh.elements.len())
            .map(|e| {
                if self.element_reflectance[e].is_some() {
                    self.element_emission[e]
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        let power = |e: usize, b: &[f64; 3]| (b[0] + b[1] + b[2]) * mesh.elements[e].area;
        let emitted: f64 = unshot.iter().enumerate().map(|(e, b)| power(e, b)).sum();
        let mut stats = SolverStats::default();
        let mut gains = vec![[0.0f64; 3]; mesh.positions.len()];
        let (residual, stop) = loop {
            // The shooter: largest unshot power, lowest index on ties (deterministic).
            let (mut best, mut best_power, mut unshot_power) = (0usize, -1.0f64, 0.0f64);
            for (e, b) in unshot.iter().enumerate() {
                let p = power(e, b);
                unshot_power += p;
                if p > best_power {
                    best = e;
                    best_power = p;
                }
            }
            let residual = if emitted > 0.0 {
                unshot_power / emitted
            } else {
                0.0
            };
            if residual <= self.settings.residual {
                break (residual, StopReason::Residual);
            }
            if stats.shots >= self.settings.max_shots {
                break (residual, StopReason::ShotBudget);
            }
            if start.elapsed().as_secs_f64() >= self.settings.max_seconds {
                break (residual, StopReason::TimeBudget);
            }
            let shot_radiosity = std::mem::take(&mut unshot[best]);
            stats.visibility_rays +=
                self.shoot(caster, best, shot_radiosity, stats.shots, &mut gains);
            stats.shots += 1;
            for r in &self.receivers {
                let v = r.vertex as usize;
                for c in 0..3 {
                    vertex_radiosity[v][c] += gains[v][c];
                }
            }
            // A receiving element's unshot radiosity grows by the mean gain of its
            // vertices: the area-weighted mean of the linear interpolant over a triangle.
            for (e, element) in mesh.elements.iter().enumerate() {
                if self.element_reflectance[e].is_none() {
                    continue;
                }
                let [a, b, c] = element.vertices.map(|v| gains[v as usize]);
                for ch in 0..3 {
                    unshot[e][ch] += (a[ch] + b[ch] + c[ch]) / 3.0;
                }
            }
            progress(stats.shots, residual);
        };
        stats.seconds = start.elapsed().as_secs_f64();
        Solution {
            vertex_radiosity,
            element_unshot: unshot,
            residual,
            stop,
            stats,
        }
    }

    /// Shoots element `shooter`'s unshot radiosity to every receiver vertex;
    /// writes each vertex's gain into `gains` and returns the rays cast.
    fn shoot(
        &self,
        caster: &dyn RayCaster,
        shooter: usize,
        shot: [f64; 3],
        shot_index: u64,
        gains: &mut [[f64; 3]],
    ) -> u64 {
        let element = &self.mesh.elements[shooter];
        let corners = self.mesh.corners(element);
        let n_s = self.element_normal[shooter];
        let mut rng = Sampler::new(self.settings.seed, 0x5348_4f54, shot_index);
        let to_points = |points: Vec<DVec3>| -> Vec<SurfacePoint> {
            points
                .into_iter()
                .map(|p| SurfacePoint {
                    position: p,
                    normal: n_s,
                    scale: self.element_scale[shooter],
                })
                .collect()
        };
        let far = to_points(sampling::stratified_triangle_points(
            corners,
            self.settings.samples,
            &mut rng,
        ));
        let near_count = self.settings.samples * self.settings.near_field_factor.max(1);
        let near = to_points(sampling::stratified_triangle_points(
            corners, near_count, &mut rng,
        ));
        let far_area = element.area / far.len() as f64;
        let near_area = element.area / near.len() as f64;
        let centroid = corners.iter().copied().sum::<DVec3>() / 3.0;
        let diameter = corners[0]
            .distance(corners[1])
            .max(corners[1].distance(corners[2]))
            .max(corners[2].distance(corners[0]));
        let near_distance_squared = (NEAR_FIELD_DIAMETERS * diameter).powi(2);
        let plane_point = corners[0];
        const CHUNK: usize = 64;
        let results: Vec<(Vec<[f64; 3]>, u64)> = self
            .receivers
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut rays: Vec<Ray> = Vec::with_capacity(chunk.len() * far.len());
                let mut terms: Vec<(u32, f64)> = Vec::with_capacity(rays.capacity());
                for (i, r) in chunk.iter().enumerate() {
                    let p = r.point.position;
                    // Only vertices in front of the shooter, with part of the shooter in front of them.
                    if (p - plane_point).dot(n_s) <= 0.0
                        || corners.iter().all(|c| (*c - p).dot(r.point.normal) <= 0.0)
                    {
                        continue;
                    }
                    let (samples, delta_area) =
                        if (p - centroid).length_squared() < near_distance_squared {
                            (&near, near_area)
                        } else {
                            (&far, far_area)
                        };
                    for s in samples {
                        let d = s.position - p;
                        let r2 = d.length_squared();
                        let dir = d / r2.sqrt();
                        let term =
                            disk_term(dir.dot(r.point.normal), -dir.dot(n_s), r2, delta_area);
                        if term > 0.0 {
                            rays.push(segment_between(&r.point, s));
                            terms.push((i as u32, term));
                        }
                    }
                }
                let mut blocked = vec![false; rays.len()];
                caster.occluded(&rays, &mut blocked);
                let mut form_factors = vec![0.0f64; chunk.len()];
                for ((i, term), blocked) in terms.iter().zip(&blocked) {
                    if !blocked {
                        form_factors[*i as usize] += term;
                    }
                }
                let chunk_gains = chunk
                    .iter()
                    .zip(&form_factors)
                    .map(|(r, &f)| vertex_gain(r.reflectance, shot, f))
                    .collect();
                (chunk_gains, rays.len() as u64)
            })
            .collect();
        let mut rays = 0;
        for (chunk, (chunk_gains, chunk_rays)) in self.receivers.chunks(CHUNK).zip(results) {
            rays += chunk_rays;
            for (r, g) in chunk.iter().zip(chunk_gains) {
                gains[r.vertex as usize] = g;
            }
        }
        rays
    }
}
