//! The first pass of espelho: progressive-refinement radiosity \[CCWG88\] with
//! ray-traced patch-to-vertex form factors \[WEH89\], as shared/method.md states it.
//!
//! Elements are both the shooting patches and the receiving elements. Every
//! quantity is accumulated in f64 per RGB channel. Mirrors never shoot and never
//! receive; with [`MirrorMode::Off`] they only block and absorb, otherwise the
//! [`mirrors`] module carries light from each shooter through them to diffuse
//! receivers.

pub mod adapt;
pub mod analytic;
mod awake;
pub mod form_factor;
mod images;
pub mod mirrors;
pub mod sampling;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use espelho_raytrace::offset::{coordinate_scale, segment, Endpoint, SurfacePoint};
use espelho_raytrace::sampling::Sampler;
use espelho_raytrace::{Ray, RayCaster};
use espelho_scene::{MaterialKind, Mesh, Scene};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

use form_factor::{disk_term, emitted_radiosity, radiance_from_radiosity, vertex_gain};
pub use mirrors::{MirrorBalance, MirrorMode};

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
    /// How light by way of mirrors is transported (ignored when the scene has no mirrors).
    pub mirrors: MirrorMode,
    /// Most mirror reflections along one path.
    pub mirror_depth: u32,
    /// Overshoot each shot by the shooter's expected gain of the next sweep (`Solver::overshoot_radiosity`).
    pub overshoot: bool,
    /// Where radiosity is accumulated. `F64` always, but for the precision study.
    pub accumulation: Accumulation,
}

/// The floating-point type that radiosity and unshot radiosity are accumulated in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Accumulation {
    /// f64, as method.md requires.
    #[default]
    F64,
    /// Every accumulator rounded to f32 after each addition: f32 arithmetic exactly
    /// (f64 has more than 2·24 + 2 bits, so the double rounding of a sum of two
    /// f32 values is innocuous), kept only to justify the choice of f64 by numbers.
    F32,
}

impl Accumulation {
    /// `value` as this accumulation stores it.
    #[inline]
    fn store(self, value: f64) -> f64 {
        match self {
            Accumulation::F64 => value,
            Accumulation::F32 => value as f32 as f64,
        }
    }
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
            mirrors: MirrorMode::Flux,
            mirror_depth: 8,
            overshoot: false,
            accumulation: Accumulation::F64,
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
    /// The caller asked it to stop (Ctrl-C).
    Interrupted,
}

/// Counters of the first pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SolverStats {
    pub shots: u64,
    pub visibility_rays: u64,
    /// Rays cast for light by way of mirrors.
    pub mirror_rays: u64,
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
    /// Mirror transport, when the scene has mirrors and the mode is not `off`.
    pub mirrors: Option<MirrorReport>,
    /// The ambient term \[CCWG88\] of what is left unshot, for display ([`Solver::display_radiance`]).
    pub ambient_radiosity: [f64; 3],
}

/// The solution part-way through the first pass (see [`Solver::solve_observed`]).
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub shots: u64,
    /// Seconds of shooting so far.
    pub seconds: f64,
    /// Unshot over emitted power before the last shot.
    pub residual: f64,
    pub vertex_radiance: Vec<[f64; 3]>,
    /// Rays cast so far, mirror transport included.
    pub visibility_rays: u64,
    /// The ambient term of what is unshot after the shot, as [`Solution::ambient_radiosity`]
    /// (for [`Solver::display_radiance_of_snapshot`]).
    pub ambient_radiosity: [f64; 3],
}

/// What the first pass did with mirrors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MirrorReport {
    pub mode: MirrorMode,
    pub max_depth: u32,
    /// Mirror patches (elements).
    pub patches: usize,
    pub balance: MirrorBalance,
}

impl Solution {
    /// Linear radiance of each vertex, L = B/π.
    pub fn vertex_radiance(&self) -> Vec<[f64; 3]> {
        self.vertex_radiosity.iter().map(|&b| radiance_from_radiosity(b)).collect()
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

/// Most interreflection factor R = 1/(1 − ρ_avg · capture) that overshooting uses.
///
/// An element's real future gain differs from `ρ_i · ambient` by a fraction ε (the
/// spread of row sums between elements, and the noise of each shot's samples, about
/// 1% in the furnace tests), and overshooting by R times the unshot radiosity turns
/// that into an error of ε·R of it, which must stay below one for the iteration to
/// converge. Measured on the unit-cube furnace: ρ = 0.999 (R ≈ 480) diverges without a
/// cap and converges with 64; ρ ≤ 0.99 converge with 8 to ∞ (see the stability battery).
pub const OVERSHOOT_MAX_FACTOR: f64 = 64.0;

/// The near field of a shooter, in shooter diameters from its centroid.
///
/// Where the receiver is as close to the shooter as the shooter is large, the
/// kernel cos θ₁ cos θ₂ / (π r²) varies by a large factor across each delta-area
/// and the few samples of the far field leave errors of several percent (10% is
/// common for a vertex next to an abutting wall). \[WEH89\] varies the number of
/// samples with distance for this reason; here near receivers get
/// `near_field_factor` times more strata, so a shot's cost grows only by the
/// handful of vertices around the shooter.
pub const NEAR_FIELD_DIAMETERS: f64 = 2.0;

/// What the shots give the receivers, per receiver: the last shot's gain and the radiosity so far.
#[derive(Debug)]
pub(crate) struct Receipts {
    pub(crate) gains: Vec<[f64; 3]>,
    pub(crate) radiosity: Vec<[f64; 3]>,
}

/// The sample points of one shot on its shooter, shared by direct and mirror transfer.
#[derive(Debug)]
pub(crate) struct ShotSamples {
    pub(crate) corners: [DVec3; 3],
    pub(crate) normal: DVec3,
    pub(crate) centroid: DVec3,
    pub(crate) scale: f64,
    /// `samples` stratified points, and `samples × near_field_factor` for the near field.
    pub(crate) far_points: Vec<DVec3>,
    pub(crate) near_points: Vec<DVec3>,
    pub(crate) far: Vec<Endpoint>,
    pub(crate) near: Vec<Endpoint>,
    /// The delta-area of each far and near sample.
    pub(crate) far_area: f64,
    pub(crate) near_area: f64,
    pub(crate) near_distance_squared: f64,
}

/// What an element gains from its vertices' `gains`: their mean, the area-weighted
/// mean of the linear interpolant over a triangle.
#[inline]
fn mean_vertex_gain(gains: &[[f64; 3]], [x, y, z]: [u32; 3]) -> [f64; 3] {
    let (gx, gy, gz) = (gains[x as usize], gains[y as usize], gains[z as usize]);
    [0, 1, 2].map(|c| (gx[c] + gy[c] + gz[c]) / 3.0)
}

/// Elements per task of [`Solver::gather_unshot`].
const GATHER_BLOCK: usize = 512;

/// Powers within this relative difference are ties in the choice of a shooter (the
/// lowest index wins): identical elements differ in area only by rounding, which
/// depends on the scene's units, and the order of shots should not.
const GATHER_TIE: f64 = 1e-12;

/// What one block of [`Solver::gather_unshot`] finds.
#[derive(Debug, Clone, Copy)]
struct GatherPart {
    /// Σ |ΔB| A over the block, summed over channels.
    power: f64,
    /// The block's largest shooter key and its element.
    best_key: f64,
    best: usize,
    /// Power delivered per channel, when overshooting.
    captured: [f64; 3],
}

/// Receivers per task of a shot (see [`Solver::shoot`]).
///
/// No task may run long: a rayon worker with nothing to steal sleeps after some
/// 30 rounds of `sched_yield`, and waking it cost about 25 µs here, paid at the end
/// of the shot. 8 far-field receivers are at most 128 rays at the default 16 samples
/// (about 11 µs on one core); against 16 receivers and sub-batches of 512 rays this halved the context
/// switches (1358 to 766 over 1500 shots at 2 threads) and raised 2-thread scaling
/// from 1.84–1.85× to 1.88–1.91× (`espelho bench`, two runs each).
const CHUNK_RECEIVERS: usize = 8;

/// Rays per sub-batch when one task of a shot has more than twice this many (see
/// [`Solver::shoot_chunk`]): the near field's `near_field_factor` times the rays
/// (16 by default), cast as tasks no longer than a far run's.
const SPLIT_RAYS: usize = 128;

/// What every task of one shot shares.
#[derive(Clone, Copy)]
struct ShotTask<'s> {
    caster: &'s dyn RayCaster,
    samples: &'s ShotSamples,
    /// The radiosity shot, per channel.
    shot: [f64; 3],
    /// The task's receivers, at most [`CHUNK_RECEIVERS`].
    chunk: &'s [Receiver],
}

impl ShotSamples {
    /// Which samples receiver `r` takes: none (culled: behind the shooter, or the
    /// shooter wholly behind it), the near field's (`Some(true)`) or the far field's.
    fn field_of(&self, r: &Receiver) -> Option<bool> {
        let p = r.point.position;
        if (p - self.corners[0]).dot(self.normal) <= 0.0
            || self.corners.iter().all(|c| (*c - p).dot(r.point.normal) <= 0.0)
        {
            None
        } else {
            Some((p - self.centroid).length_squared() < self.near_distance_squared)
        }
    }
}

/// Scratch space a worker thread reuses from chunk to chunk and shot to shot.
#[derive(Debug, Default)]
struct ShotBuffers {
    rays: Vec<Ray>,
    /// The form-factor term of each ray; each receiver's rays are one run of them.
    terms: Vec<f64>,
    blocked: Vec<bool>,
}

thread_local! {
    /// Each worker's [`ShotBuffers`]: kept for the thread's life, so that a shot's
    /// many small tasks do not each grow fresh vectors.
    static SHOT_BUFFERS: std::cell::RefCell<ShotBuffers> = std::cell::RefCell::new(ShotBuffers::default());
}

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
    /// Diffuse vertices, the receivers, in vertex order.
    receivers: Vec<Receiver>,
    /// For each diffuse element, its vertices' indices in `receivers`.
    element_receivers: Vec<Option<[u32; 3]>>,
    /// Each vertex's index in `receivers` (`u32::MAX` on mirrors).
    vertex_receiver: Vec<u32>,
    /// ρ_s of mirror elements (zero on diffuse ones).
    mirror_reflectance: Vec<[f64; 3]>,
    /// Present when the scene has mirrors and the mode is not `off`: a scene
    /// without mirrors runs no mirror code at all.
    mirrors: Option<mirrors::MirrorTransport>,
    /// Area and area-weighted mean reflectance of the diffuse elements, for the ambient term.
    diffuse_area: f64,
    mean_reflectance: [f64; 3],
    /// Set by another thread (a Ctrl-C handler) to stop the loop after the current shot.
    interrupt: Option<&'a AtomicBool>,
}

#[derive(Debug, Clone, Copy)]
struct Receiver {
    vertex: u32,
    point: SurfacePoint,
    reflectance: [f64; 3],
    /// Emitted radiosity E = π L_e of the vertex's surface.
    emission: [f64; 3],
}

impl<'a> Solver<'a> {
    /// Prepares the solver. Precondition: `mesh` was built from `scene`.
    pub fn new(scene: &Scene, mesh: &'a Mesh, settings: SolverSettings) -> Solver<'a> {
        let surface = |s: u32| &scene.surfaces[s as usize];
        let element_scale: Vec<f64> = mesh.elements.iter().map(|e| coordinate_scale(&mesh.corners(e))).collect();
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
                    emission: emitted_radiosity(m.emitted_radiance),
                })
            })
            .collect::<Vec<Receiver>>();
        let mut vertex_receiver = vec![u32::MAX; mesh.positions.len()];
        for (i, r) in receivers.iter().enumerate() {
            vertex_receiver[r.vertex as usize] = i as u32;
        }
        let element_receivers = mesh
            .elements
            .iter()
            .map(|e| {
                let ids = e.vertices.map(|v| vertex_receiver[v as usize]);
                ids.iter().all(|&i| i != u32::MAX).then_some(ids)
            })
            .collect();
        let mirror_reflectance = mesh
            .elements
            .iter()
            .map(|e| {
                let m = scene.material_of(surface(e.surface));
                if m.kind == MaterialKind::Mirror {
                    m.reflectance
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        let mut solver = Solver {
            mesh,
            element_receivers,
            vertex_receiver,
            mirror_reflectance,
            mirrors: None,
            settings,
            element_normal: mesh.elements.iter().map(|e| surface(e.surface).normal).collect(),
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
            diffuse_area: 0.0,
            mean_reflectance: [0.0; 3],
            interrupt: None,
        };
        for (e, element) in mesh.elements.iter().enumerate() {
            if let Some(rho) = solver.element_reflectance[e] {
                solver.diffuse_area += element.area;
                for (mean, r) in solver.mean_reflectance.iter_mut().zip(rho) {
                    *mean += r * element.area;
                }
            }
        }
        if solver.diffuse_area > 0.0 {
            solver.mean_reflectance = solver.mean_reflectance.map(|r| r / solver.diffuse_area);
        }
        let has_mirrors = solver.element_reflectance.iter().any(|r| r.is_none());
        if has_mirrors && settings.mirrors != MirrorMode::Off {
            let mut transport = mirrors::MirrorTransport::new(scene, &solver, settings.mirrors, settings.mirror_depth);
            if settings.mirrors == MirrorMode::Images {
                transport.images = Some(images::Apertures::from_scene(scene));
            }
            solver.mirrors = Some(transport);
        }
        solver
    }

    /// Stops the progressive loop after the shot in progress once `flag` is set
    /// ([`StopReason::Interrupted`]); the solution so far is returned as usual.
    pub fn with_interrupt(mut self, flag: &'a AtomicBool) -> Solver<'a> {
        self.interrupt = Some(flag);
        self
    }

    /// The ambient term of \[CCWG88\] §4: what the unshot radiosity left will add, on
    /// average, once every interreflection is done, as radiosity per channel.
    ///
    /// `ambient = R · Σ ΔB_j A_j / Σ A_j`, with the overall interreflection factor
    /// `R = 1 / (1 − ρ_avg)` and `ρ_avg` the area-weighted mean reflectance, over the
    /// diffuse elements. It is an estimate (exact for a uniform closed furnace), signed
    /// when overshooting has left negative unshot radiosity.
    pub fn ambient_radiosity(&self, element_unshot: &[[f64; 3]]) -> [f64; 3] {
        self.ambient_with_capture(element_unshot, [1.0; 3], f64::INFINITY)
    }

    /// [`Solver::ambient_radiosity`] once the last shot's `gains` (not yet gathered
    /// into `element_unshot`) have arrived.
    fn ambient_after_shot(&self, element_unshot: &[[f64; 3]], gains: &[[f64; 3]]) -> [f64; 3] {
        let mut after = element_unshot.to_vec();
        for (b, receivers) in after.iter_mut().zip(&self.element_receivers) {
            if let Some(receivers) = *receivers {
                let gain = mean_vertex_gain(gains, receivers);
                for c in 0..3 {
                    b[c] += gain[c];
                }
            }
        }
        self.ambient_radiosity(&after)
    }

    /// [`Solver::ambient_radiosity`] for a scene in which a fraction `capture` of the
    /// power shot reaches diffuse elements (1 in a closed scene with exact form
    /// factors): `capture · Σ ΔB_j A_j / Σ A_j / (1 − ρ_avg · capture)`.
    fn ambient_with_capture(&self, element_unshot: &[[f64; 3]], capture: [f64; 3], max_factor: f64) -> [f64; 3] {
        if self.diffuse_area <= 0.0 {
            return [0.0; 3];
        }
        let mut sum = [0.0f64; 3];
        for (e, b) in element_unshot.iter().enumerate() {
            if self.element_reflectance[e].is_some() {
                for c in 0..3 {
                    sum[c] += b[c] * self.mesh.elements[e].area;
                }
            }
        }
        [0, 1, 2].map(|c| {
            let factor = (1.0 / (1.0 - self.mean_reflectance[c] * capture[c])).min(max_factor);
            capture[c] * sum[c] / self.diffuse_area * factor
        })
    }

    /// Vertex radiance for display with the ambient term: `L = (B + ρ_v · ambient) / π`
    /// on diffuse vertices (\[CCWG88\] §4), zero on mirrors. Precondition: `solution` is this solver's.
    pub fn display_radiance(&self, solution: &Solution) -> Vec<[f64; 3]> {
        self.with_ambient(solution.vertex_radiance(), solution.ambient_radiosity)
    }

    /// [`Solver::display_radiance`] of a snapshot. Precondition: `snapshot` is of this solver's solve.
    pub fn display_radiance_of_snapshot(&self, snapshot: &Snapshot) -> Vec<[f64; 3]> {
        self.with_ambient(snapshot.vertex_radiance.clone(), snapshot.ambient_radiosity)
    }

    /// Vertex radiance `L` plus `ρ_v · ambient / π` on diffuse vertices: `(B + ρ_v · ambient) / π`.
    fn with_ambient(&self, mut radiance: Vec<[f64; 3]>, ambient_radiosity: [f64; 3]) -> Vec<[f64; 3]> {
        for r in &self.receivers {
            let ambient = radiance_from_radiosity([0, 1, 2].map(|c| r.reflectance[c] * ambient_radiosity[c]));
            let shown = &mut radiance[r.vertex as usize];
            for c in 0..3 {
                shown[c] += ambient[c];
            }
        }
        radiance
    }

    /// Number of receiving (diffuse) vertices.
    pub fn receiver_count(&self) -> usize {
        self.receivers.len()
    }

    /// Runs progressive refinement to the residual, shot or time budget.
    /// `progress(shots, residual)` is called after every shot.
    pub fn solve(&self, caster: &dyn RayCaster, progress: &mut dyn FnMut(u64, f64)) -> Solution {
        self.solve_observed(caster, progress, &[], &mut |_| {})
    }

    /// [`Solver::solve`], handing `on_snapshot` the solution after each shot count in
    /// `snapshot_at` (ascending) that is reached. Time spent in `on_snapshot` is not
    /// counted as the first pass's, nor against its time budget.
    pub fn solve_observed(
        &self,
        caster: &dyn RayCaster,
        progress: &mut dyn FnMut(u64, f64),
        snapshot_at: &[u64],
        on_snapshot: &mut dyn FnMut(Snapshot),
    ) -> Solution {
        let start = Instant::now();
        let mut paused = std::time::Duration::ZERO;
        let mut next_snapshot = snapshot_at.iter().copied().peekable();
        let mesh = self.mesh;
        // Per receiver (dense): radiosity, and the gain of the last shot.
        let mut receipts = Receipts {
            radiosity: self.receivers.iter().map(|r| r.emission).collect(),
            gains: vec![[0.0f64; 3]; self.receivers.len()],
        };
        let mut unshot: Vec<[f64; 3]> = (0..mesh.elements.len())
            .map(|e| if self.element_reflectance[e].is_some() { self.element_emission[e] } else { [0.0; 3] })
            .collect();
        let emitted: f64 = unshot.iter().zip(&mesh.elements).map(|(b, e)| (b[0] + b[1] + b[2]) * e.area).sum();
        let mut stats = SolverStats::default();
        let mut mirror_state = self.mirrors.as_ref().map(|m| m.state(mesh.elements.len()));
        // The ambient term as of the last shot, when overshooting (zero otherwise).
        let mut ambient = [0.0f64; 3];
        // Power received by diffuse elements and power shot, per channel, over all shots.
        let mut capture = ([0.0f64; 3], [0.0f64; 3]);
        // Shots are short parallel regions: keep the other workers from parking between them.
        let _awake = awake::KeepAwake::start();
        let (residual, stop) = loop {
            let (unshot_power, best, captured) = self.gather_unshot(&mut unshot, &receipts.gains, ambient);
            for (total, part) in capture.0.iter_mut().zip(captured) {
                *total += part;
            }
            let residual = if emitted > 0.0 { unshot_power / emitted } else { 0.0 };
            if residual <= self.settings.residual {
                break (residual, StopReason::Residual);
            }
            if stats.shots >= self.settings.max_shots {
                break (residual, StopReason::ShotBudget);
            }
            if (start.elapsed() - paused).as_secs_f64() >= self.settings.max_seconds {
                break (residual, StopReason::TimeBudget);
            }
            if self.interrupt.is_some_and(|flag| flag.load(Ordering::Relaxed)) {
                break (residual, StopReason::Interrupted);
            }
            let mut shot_radiosity = std::mem::take(&mut unshot[best]);
            if self.settings.overshoot {
                unshot[best] = shot_radiosity;
                // The fraction of the power shot so far that diffuse elements received.
                let fraction =
                    [0, 1, 2].map(|c| if capture.1[c] > 0.0 { (capture.0[c] / capture.1[c]).min(1.0) } else { 1.0 });
                ambient = self.ambient_with_capture(&unshot, fraction, OVERSHOOT_MAX_FACTOR);
                let extra = self.overshoot_radiosity(best, ambient);
                for c in 0..3 {
                    shot_radiosity[c] += extra[c];
                }
                unshot[best] = extra.map(|x| -x);
            }
            for (total, b) in capture.1.iter_mut().zip(shot_radiosity) {
                *total += b * mesh.elements[best].area;
            }
            let samples = self.shot_samples(best, stats.shots);
            stats.visibility_rays += self.shoot(caster, &samples, shot_radiosity, &mut receipts);
            if let Some(state) = &mut mirror_state {
                stats.mirror_rays += self.mirror_shot(caster, best, shot_radiosity, &samples, state, &mut receipts);
            }
            stats.shots += 1;
            progress(stats.shots, residual);
            while next_snapshot.peek().is_some_and(|&s| s <= stats.shots) {
                next_snapshot.next();
                let pause = Instant::now();
                let mut vertex_radiosity = vec![[0.0f64; 3]; mesh.positions.len()];
                for (r, b) in self.receivers.iter().zip(&receipts.radiosity) {
                    vertex_radiosity[r.vertex as usize] = *b;
                }
                on_snapshot(Snapshot {
                    shots: stats.shots,
                    seconds: (pause - start - paused).as_secs_f64(),
                    residual,
                    vertex_radiance: vertex_radiosity.iter().map(|&b| radiance_from_radiosity(b)).collect(),
                    visibility_rays: stats.visibility_rays + stats.mirror_rays,
                    ambient_radiosity: self.ambient_after_shot(&unshot, &receipts.gains),
                });
                paused += pause.elapsed();
            }
        };
        stats.seconds = (start.elapsed() - paused).as_secs_f64();
        let mut vertex_radiosity = vec![[0.0f64; 3]; mesh.positions.len()];
        for (r, b) in self.receivers.iter().zip(receipts.radiosity) {
            vertex_radiosity[r.vertex as usize] = b;
        }
        let mirrors = self.mirrors.as_ref().zip(mirror_state).map(|(m, state)| MirrorReport {
            mode: m.mode,
            max_depth: m.max_depth,
            patches: m.patch_count(),
            balance: state.balance,
        });
        let ambient_radiosity = self.ambient_radiosity(&unshot);
        Solution { vertex_radiosity, element_unshot: unshot, residual, stop, stats, mirrors, ambient_radiosity }
    }

    /// How much more than its unshot radiosity `shooter` shoots when overshooting,
    /// after Feda and Purgathofer, "Accelerating radiosity by overshooting" (1992):
    /// `ρ_i · ambient`, the radiosity it will still gain from everything left unshot,
    /// estimated by the ambient term of \[CCWG88\] (signed, per channel) with the
    /// fraction of shot power that the shots so far delivered in place of 1 (the
    /// row sums of estimated form factors fall short of 1, and by ρ = 0.999 the
    /// closed-scene R = 1/(1 − ρ) overshoots twice over), and R capped at
    /// [`OVERSHOOT_MAX_FACTOR`] (beyond, errors of a percent grow shot by shot), so that it
    /// need not be shot again for it. It is left on the shooter as negative unshot
    /// radiosity, which the light still to come cancels. The next shooter is the
    /// element with the most |ΔB_j + ρ_j · ambient| · A_j, what it will have left to
    /// shoot once that light has arrived: a shooter just overshot has zero, so it is
    /// not picked again to undo its own overshoot, and when the ambient term falls
    /// (the others have shot) its correction comes up by itself. The residual stays
    /// Σ |ΔB| A. In a uniform closed furnace the first sweep is nearly exact.
    fn overshoot_radiosity(&self, shooter: usize, ambient: [f64; 3]) -> [f64; 3] {
        let Some(rho) = self.element_reflectance[shooter] else { return [0.0; 3] };
        [0, 1, 2].map(|c| rho[c] * ambient[c])
    }

    /// Adds the last shot's gains to every receiving element's unshot radiosity and
    /// picks the next shooter. Returns the unshot power Σ |ΔB| A (summed over
    /// channels), the next shooter (the most unshot power, or with overshooting the
    /// most |ΔB + ρ·ambient|·A; the lowest index on ties within a relative 1e-12) and,
    /// when overshooting, the power the last shot delivered per channel (else zero).
    ///
    /// A receiving element gains the mean gain of its vertices: the area-weighted
    /// mean of the linear interpolant over a triangle. Parallel over fixed blocks
    /// whose partial sums are added in order, so the result is the same whatever
    /// the thread count.
    fn gather_unshot(&self, unshot: &mut [[f64; 3]], gains: &[[f64; 3]], ambient: [f64; 3]) -> (f64, usize, [f64; 3]) {
        // The shooter: the most |ΔB + ρ·ambient| · A, what each element has left to shoot
        // once the light still to come has arrived (see `overshoot_radiosity`). Without
        // overshooting `ambient` is zero and this is simply the most unshot power.
        let overshoot = self.settings.overshoot;
        let partial: Vec<GatherPart> = unshot
            .par_chunks_mut(GATHER_BLOCK)
            .enumerate()
            .map(|(block, chunk)| {
                let first = block * GATHER_BLOCK;
                if overshoot {
                    self.gather_block::<true>(first, chunk, gains, ambient)
                } else {
                    self.gather_block::<false>(first, chunk, gains, ambient)
                }
            })
            .collect();
        let mut total = 0.0;
        let (mut best_key, mut best, mut captured) = (-1.0, 0, [0.0f64; 3]);
        for part in partial {
            total += part.power;
            for (sum, delivered) in captured.iter_mut().zip(part.captured) {
                *sum += delivered;
            }
            if part.best_key > best_key * (1.0 + GATHER_TIE) {
                best_key = part.best_key;
                best = part.best;
            }
        }
        (total, best, captured)
    }

    /// One block of [`Solver::gather_unshot`]: elements `first..first + unshot.len()`.
    /// `OVERSHOOT` is `settings.overshoot`, a constant so that the plain loop does
    /// none of overshooting's work.
    fn gather_block<const OVERSHOOT: bool>(
        &self,
        first: usize,
        unshot: &mut [[f64; 3]],
        gains: &[[f64; 3]],
        ambient: [f64; 3],
    ) -> GatherPart {
        let elements = &self.mesh.elements[first..first + unshot.len()];
        let receivers = &self.element_receivers[first..first + unshot.len()];
        let reflectances = &self.element_reflectance[first..first + unshot.len()];
        let accumulation = self.settings.accumulation;
        let mut part = GatherPart { power: 0.0, best_key: -1.0, best: first, captured: [0.0; 3] };
        for (k, (((b, element), receivers), reflectance)) in
            unshot.iter_mut().zip(elements).zip(receivers).zip(reflectances).enumerate()
        {
            let rho = if OVERSHOOT { reflectance.unwrap_or([0.0; 3]) } else { [0.0; 3] };
            let area = element.area;
            if let Some(receivers) = *receivers {
                let gain = mean_vertex_gain(gains, receivers);
                for c in 0..3 {
                    b[c] = accumulation.store(b[c] + gain[c]);
                    // What arrived, for overshooting's measured capture (only then: it divides).
                    if OVERSHOOT && rho[c] > 0.0 {
                        part.captured[c] += gain[c] / rho[c] * area;
                    }
                }
            }
            // |ΔB|: overshooting leaves negative unshot radiosity to correct.
            let power = (b[0].abs() + b[1].abs() + b[2].abs()) * area;
            part.power += power;
            let key =
                if OVERSHOOT { (0..3).map(|c| (b[c] + rho[c] * ambient[c]).abs()).sum::<f64>() * area } else { power };
            if key > part.best_key * (1.0 + GATHER_TIE) {
                part.best_key = key;
                part.best = first + k;
            }
        }
        part
    }

    /// The sample points of shot number `shot_index`, from element `shooter`.
    fn shot_samples(&self, shooter: usize, shot_index: u64) -> ShotSamples {
        let element = &self.mesh.elements[shooter];
        let corners = self.mesh.corners(element);
        let normal = self.element_normal[shooter];
        let scale = self.element_scale[shooter];
        let mut rng = Sampler::new(self.settings.seed, 0x5348_4f54, shot_index);
        let far_points = sampling::stratified_triangle_points(corners, self.settings.samples, &mut rng);
        let near_count = self.settings.samples * self.settings.near_field_factor.max(1);
        let near_points = sampling::stratified_triangle_points(corners, near_count, &mut rng);
        let ends = |points: &[DVec3]| -> Vec<Endpoint> {
            points.iter().map(|&p| SurfacePoint { position: p, normal, scale }.endpoint()).collect()
        };
        let diameter =
            corners[0].distance(corners[1]).max(corners[1].distance(corners[2])).max(corners[2].distance(corners[0]));
        ShotSamples {
            corners,
            normal,
            centroid: corners.iter().copied().sum::<DVec3>() / 3.0,
            scale,
            far: ends(&far_points),
            near: ends(&near_points),
            far_area: element.area / far_points.len() as f64,
            near_area: element.area / near_points.len() as f64,
            far_points,
            near_points,
            near_distance_squared: (NEAR_FIELD_DIAMETERS * diameter).powi(2),
        }
    }

    /// Shoots element `shooter`'s unshot radiosity to every receiver: writes each
    /// receiver's gain into `gains`, adds it to `radiosity`, returns the rays cast.
    fn shoot(&self, caster: &dyn RayCaster, samples: &ShotSamples, shot: [f64; 3], receipts: &mut Receipts) -> u64 {
        let (gains, radiosity) = (receipts.gains.as_mut_slice(), receipts.radiosity.as_mut_slice());
        // Fixed runs of receivers, one task each, whatever the thread count (a run
        // with near-field receivers shares out its casting, see `shoot_chunk`), and
        // all the per-shot work is inside this one parallel region, so that no worker
        // idles long enough between shots to fall asleep.
        self.receivers
            .par_chunks(CHUNK_RECEIVERS)
            .zip(gains.par_chunks_mut(CHUNK_RECEIVERS))
            .zip(radiosity.par_chunks_mut(CHUNK_RECEIVERS))
            .with_max_len(1)
            .map(|((chunk, chunk_gains), chunk_radiosity)| {
                let task = ShotTask { caster, samples, shot, chunk };
                // While this thread waits on its own near-field sub-tasks (or inside a
                // caster that enters rayon) it may start another task of the shot with
                // the buffers borrowed: that task gets fresh ones.
                SHOT_BUFFERS.with(|cell| match cell.try_borrow_mut() {
                    Ok(mut buffers) => self.shoot_chunk(&task, &mut buffers, chunk_gains, chunk_radiosity),
                    Err(_) => self.shoot_chunk(&task, &mut ShotBuffers::default(), chunk_gains, chunk_radiosity),
                })
            })
            .sum()
    }

    /// One task of [`Solver::shoot`]: writes the gains of `task.chunk`'s receivers
    /// into `gains`, adds them to `radiosity` (both as long as the chunk), returns the
    /// rays cast.
    fn shoot_chunk(
        &self,
        task: &ShotTask,
        buffers: &mut ShotBuffers,
        gains: &mut [[f64; 3]],
        radiosity: &mut [[f64; 3]],
    ) -> u64 {
        let ShotTask { caster, samples, shot, chunk } = *task;
        let n_s = samples.normal;
        let ShotBuffers { rays, terms, blocked } = buffers;
        rays.clear();
        terms.clear();
        // Where each receiver's run of rays ends.
        let mut run_ends = [0usize; CHUNK_RECEIVERS];
        for (r, run_end) in chunk.iter().zip(&mut run_ends) {
            let (ends, points, delta_area) = match samples.field_of(r) {
                None => (&[][..], &[][..], 0.0),
                Some(true) => (&samples.near[..], &samples.near_points[..], samples.near_area),
                Some(false) => (&samples.far[..], &samples.far_points[..], samples.far_area),
            };
            let origin = r.point.endpoint();
            rays.reserve(ends.len());
            terms.reserve(ends.len());
            for (s, point) in ends.iter().zip(points) {
                // The kernel on the true points; the offset ends only carry the ray
                // (offsets grow with coordinate magnitude, and would tilt the cosines
                // of a vertex on a huge element by offset/distance).
                let d_true = *point - r.point.position;
                let r2 = d_true.length_squared();
                let inverse_length = 1.0 / r2.sqrt();
                let cos_receiver = d_true.dot(r.point.normal) * inverse_length;
                let cos_shooter = -d_true.dot(n_s) * inverse_length;
                let term = disk_term(cos_receiver, cos_shooter, r2, delta_area);
                if term > 0.0 {
                    // 1/|d_true| for 1/|d|: they differ by the offsets, ~1e-6 relative,
                    // and only scale the ends' guard distances.
                    rays.push(segment(&origin, s, s.point - origin.point, inverse_length));
                    terms.push(term);
                }
            }
            *run_end = rays.len();
        }
        blocked.clear();
        blocked.resize(rays.len(), false);
        if rays.len() > 2 * SPLIT_RAYS {
            // A run of near-field receivers casts many times a far run's rays: share them
            // out, or the thread that drew this run is still casting when the others finish.
            rays.par_chunks(SPLIT_RAYS)
                .zip(blocked.par_chunks_mut(SPLIT_RAYS))
                .with_max_len(1)
                .for_each(|(rays, blocked)| caster.occluded(rays, blocked));
        } else {
            caster.occluded(rays, blocked);
        }
        let mut run_start = 0;
        for (((r, &run_end), gain), b) in chunk.iter().zip(&run_ends).zip(gains.iter_mut()).zip(radiosity.iter_mut()) {
            let mut f = 0.0;
            for (term, &blocked) in terms[run_start..run_end].iter().zip(&blocked[run_start..run_end]) {
                if !blocked {
                    f += term;
                }
            }
            run_start = run_end;
            *gain = vertex_gain(r.reflectance, shot, f);
            for c in 0..3 {
                b[c] = self.settings.accumulation.store(b[c] + gain[c]);
            }
        }
        rays.len() as u64
    }
}
