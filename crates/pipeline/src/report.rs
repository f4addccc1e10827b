//! The schemas of `report.json`: one for the two-pass and radiosity renders, one
//! for the path tracer. Both record the resolved settings of every stage.

use espelho_radiosity::adapt::MirrorMeshReport;
use espelho_radiosity::{MirrorReport, StopReason, VisibilityCounts};
use espelho_view::view::ViewStats;
use espelho_view::LightSummary;
use serde::Serialize;

use crate::prepare::Phase;
use crate::settings::RunSettings;

/// `report.json` of a first pass and a view pass.
#[derive(Debug, Serialize)]
pub struct Report<'a> {
    pub scene: &'a str,
    pub backend: &'a str,
    pub threads: usize,
    pub ranks: ReportRanks,
    /// Whether the first pass stopped before its residual target (time or shot
    /// budget, or Ctrl-C): the images show the solution so far; or a Ctrl-C stopped
    /// the view pass (`view_pass.tiles_rendered` < `tiles`): the rest is black.
    pub partial: bool,
    pub partial_reason: Option<StopReason>,
    pub settings: &'a RunSettings,
    pub mesh: ReportMesh<'a>,
    pub first_pass: ReportFirstPass,
    /// What the view pass did (tiles rendered fall short of tiles after a Ctrl-C).
    pub view_pass: ViewStats,
    /// Under `--direct pixel`: the emitters and virtual emitters sampled per pixel.
    pub direct_lights: Option<LightSummary>,
    pub phases: &'a [Phase],
    pub warnings: &'a [String],
    /// The process's peak resident memory when the report was written, in bytes
    /// (`VmHWM`, where the system tells).
    pub peak_memory_bytes: Option<u64>,
}

/// The ranks of the job (one without MPI) and what rank 0 sent to the others.
#[derive(Debug, Serialize)]
pub struct ReportRanks {
    pub count: usize,
    /// Bytes every rank sent in collectives so far, summed (the first pass's gains,
    /// the path tracer's tile sums): what a network between machines would carry.
    pub bytes_sent: u64,
}

impl ReportRanks {
    /// What `ranks` have sent so far: a collective, every rank must call it.
    pub fn gather(ranks: &dyn espelho_cluster::Ranks) -> ReportRanks {
        let bytes_sent = if ranks.size() > 1 { ranks.all_sum_u64(&[ranks.bytes_sent()])[0] } else { 0 };
        ReportRanks { count: ranks.size(), bytes_sent }
    }
}

/// The mesh's counts.
#[derive(Debug, Serialize)]
pub struct ReportMesh<'a> {
    pub surfaces: usize,
    pub elements: usize,
    pub vertices: usize,
    pub diffuse_elements: usize,
    pub mirror_elements: usize,
    /// Shooting patches (groups of diffuse elements that shoot as one), the patch
    /// edge they were made with (0: one element each) and the most elements one holds.
    pub patches: usize,
    pub patch_edge: f64,
    pub patch_elements: usize,
    pub receiver_vertices: usize,
    /// The OBJ's positions and faces, and how they were welded and joined into `surfaces`.
    pub joined: espelho_scene::join::JoinCounts,
    /// Patches of each mirror surface, and why that many.
    pub mirrors: &'a [MirrorMeshReport],
}

/// What the first pass did.
#[derive(Debug, Serialize)]
pub struct ReportFirstPass {
    /// `progressive` or `jacobi` (`[solver] method`, `auto` resolved), and why.
    pub method: &'static str,
    pub method_chosen: String,
    /// What the settings ask for that the first pass left off, and why.
    pub off: Vec<String>,
    /// Why the image and `mesh.ply` add the ambient term \[CCWG88\] of what the first
    /// pass left unshot: asked for, or stopped by a budget or an interrupt before its
    /// target; absent when they do not.
    pub ambient: Option<String>,
    /// The standard error of a Monte Carlo first pass, from its walks' spread
    /// (`jacobi`, two walks or more); absent otherwise.
    pub noise: Option<espelho_radiosity::NoiseReport>,
    /// Where the light went (`jacobi`): fractions of the emitted power.
    pub balance: Option<espelho_radiosity::LightBalance>,
    /// Shots (`progressive`) or iterations (`jacobi`).
    pub shots: u64,
    pub residual: f64,
    pub stop_reason: StopReason,
    pub visibility_rays: u64,
    pub mirror_rays: u64,
    /// Visibility rays per shot, direct transfer only (`visibility_rays / shots`).
    pub rays_per_shot: f64,
    /// How the direct transfer's (receiver, shooter) pairs spent their rays, by the rule of `[solver] visibility`.
    pub visibility: VisibilityCounts,
    /// Shots made into links and reused through them (`[solver] link_memory_mib`).
    pub links: espelho_radiosity::LinkCounts,
    /// Rays sent from elements by the stochastic Jacobi pass (`jacobi`; zero otherwise).
    pub stochastic: espelho_radiosity::StochasticCounts,
    /// The shots' seconds by step: what the threads share and what they do not.
    pub shot_phases: espelho_radiosity::ShotPhases,
    /// The gathers of camera importance (`jacobi` under `[solver] importance =
    /// "camera"`, within `seconds`); absent when the rays went by power alone.
    pub importance: Option<espelho_radiosity::ImportanceCounts>,
    pub seconds: f64,
    /// Mirror transport: mode, patches and the energy balance; absent when the scene has no mirrors.
    pub mirrors: Option<MirrorReport>,
    /// Adaptive subdivision: each round's refinements by cause; absent when `[meshing] refine` is 0.
    pub refinement: Option<espelho_radiosity::refine::RefinementReport>,
}

/// `report.json` of the path tracer.
#[derive(Debug, Serialize)]
pub struct PathReport<'a> {
    pub scene: &'a str,
    pub backend: &'a str,
    pub threads: usize,
    pub ranks: ReportRanks,
    pub mode: &'static str,
    pub width: u32,
    pub height: u32,
    /// Samples per pixel rendered (fewer than requested when interrupted).
    pub spp: u32,
    pub requested_spp: u32,
    /// Whether the render stopped before it was done, and why.
    pub partial: bool,
    pub partial_reason: Option<&'static str>,
    pub seed: u64,
    pub max_bounces: u32,
    /// How next-event estimation chose emitters: `tree` or `power`
    /// (`settings.render.light_selection` is what was asked).
    pub light_selection: &'static str,
    pub exposure: f64,
    pub camera_rays: u64,
    pub bounce_rays: u64,
    pub shadow_rays: u64,
    pub capped_paths: u64,
    pub seconds: f64,
    /// Mean over pixels of the variance of each pixel's mean, per channel: the image's noise.
    pub mean_pixel_variance: [f64; 3],
    pub snapshots: Vec<String>,
    pub settings: &'a RunSettings,
    pub phases: &'a [Phase],
    pub warnings: &'a [String],
    /// The process's peak resident memory when the report was written, in bytes
    /// (`VmHWM`, where the system tells).
    pub peak_memory_bytes: Option<u64>,
}
