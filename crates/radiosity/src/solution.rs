//! What the first pass returns: the solution, snapshots part-way, and its counters.

use serde::Serialize;

use crate::form_factor::radiance_from_radiosity;
use crate::mirrors::{MirrorBalance, MirrorMode};
use crate::visibility::VisibilityCounts;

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
    /// The Monte Carlo estimate's standard error reached `[solver] noise` ([`crate::JacobiSolver`]).
    NoiseTarget,
}

impl StopReason {
    /// Words for progress lines and messages ("the residual target", …).
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::Residual => "the residual target",
            StopReason::ShotBudget => "the shot budget",
            StopReason::TimeBudget => "the time budget",
            StopReason::Interrupted => "an interrupt",
            StopReason::NoiseTarget => "the noise target",
        }
    }

    /// Whether the solve stopped at a budget or an interrupt before its own target,
    /// so that what it left unshot may be a large part of the light.
    pub fn before_target(self) -> bool {
        matches!(self, StopReason::ShotBudget | StopReason::TimeBudget | StopReason::Interrupted)
    }
}

/// Counters of the first pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SolverStats {
    pub shots: u64,
    pub visibility_rays: u64,
    /// Rays cast for light by way of mirrors.
    pub mirror_rays: u64,
    /// How the direct shots' visibility rays were spent.
    pub visibility: VisibilityCounts,
    /// Shots made into links and shots reused through them ([`LinkCounts`]).
    pub links: LinkCounts,
    /// Rays of the stochastic Jacobi pass.
    pub stochastic: StochasticCounts,
    /// Where the shots' time went, step by step ([`ShotPhases`]).
    pub phases: ShotPhases,
    /// The stochastic Jacobi pass's gathers of camera importance ([`ImportanceCounts`]).
    pub importance: ImportanceCounts,
    pub seconds: f64,
}

/// What the stochastic Jacobi pass spent finding where its rays matter to the
/// camera (`[solver] importance = "camera"`): segments traced and seconds, within
/// the first pass's. Zero when it did not.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ImportanceCounts {
    pub rays: u64,
    pub seconds: f64,
}

/// Seconds of the first pass's loop by step, summed over its shots: what runs on
/// every worker (`shot`) and what runs on the leading thread alone or in short
/// regions of its own (the rest), so that a reader of a scaling figure can see how
/// much of the pass two threads cannot share.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ShotPhases {
    /// Adding the last gains to the elements' unshot radiosity and choosing the shooter.
    /// Where a small shot's region adds the gains itself (no mirror transport, no
    /// snapshots), that part is in `shot_seconds`, and this is the sums and the choice.
    pub gather_seconds: f64,
    /// The shooter's geometry and sample points (`ShotSamples`).
    pub shooter_seconds: f64,
    /// Unoccluded factors, visibility and gains, in one region or two (a made shot's
    /// link read included); shots reused through links are counted in
    /// [`LinkCounts::reused_seconds`] instead.
    pub shot_seconds: f64,
    /// Keeping a made shot's links, and the direct part's bookkeeping.
    pub keep_seconds: f64,
    /// Mirror transport (its paths and deposits); zero where there is none.
    pub mirror_seconds: f64,
    /// Of `shot_seconds`, the shots that ran in one parallel region (every shot to
    /// at most 8192 receivers, so every shot of a small scene): the regions' time.
    /// Zero where shots run in two regions, as they do on large meshes and across
    /// ranks.
    pub region_seconds: f64,
    /// The thread-seconds the regions' workers worked in them, summed over workers:
    /// taking and doing the shot's tasks, not waiting for each other. At one thread
    /// it is about `region_seconds`; at more, `region_work_seconds / (threads ×
    /// region_seconds)` is the share of the region's thread time worked, and its
    /// ratio to the one-thread figure is how much slower the same work ran on more
    /// threads.
    pub region_work_seconds: f64,
}

impl ShotPhases {
    /// Counts one shot's region.
    pub(crate) fn add_region(&mut self, region: &crate::region::RegionTime) {
        self.region_seconds += region.wall_seconds;
        self.region_work_seconds += region.busy_seconds;
    }
}

/// What the stochastic Jacobi pass sent ([`crate::JacobiSolver`]); zero under
/// progressive shooting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StochasticCounts {
    /// Rays sent from elements (closest hits; a reflection's segments are in `visibility_rays`).
    pub rays: u64,
}

/// What the first pass's links did (docs/method.md, "Links").
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LinkCounts {
    /// Shots whose links were kept, and shots reused through kept links (no factors, no rays).
    pub made: u64,
    pub reused: u64,
    /// Links dropped to stay within `[solver] link_memory_mib`, and the most bytes held at once.
    pub dropped: u64,
    pub peak_bytes: u64,
    /// Seconds spent in the shots reused through links.
    pub reused_seconds: f64,
}

impl LinkCounts {
    /// Adds `other`'s counts (the peak: the larger).
    pub fn add(&mut self, other: &LinkCounts) {
        self.made += other.made;
        self.reused += other.reused;
        self.dropped += other.dropped;
        self.peak_bytes = self.peak_bytes.max(other.peak_bytes);
        self.reused_seconds += other.reused_seconds;
    }
}

/// The solved radiosity.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Radiosity B of each vertex (zero on mirrors), W/m² in scene units, per channel.
    pub vertex_radiosity: Vec<[f64; 3]>,
    /// The part of `vertex_radiosity` that arrived straight from emitters, directly or
    /// by way of mirrors (emission excluded): what `--direct pixel` computes per pixel
    /// instead. Zero unless [`crate::SolverSettings::keep_direct`].
    pub vertex_direct_radiosity: Vec<[f64; 3]>,
    /// Unshot radiosity left on each element.
    pub element_unshot: Vec<[f64; 3]>,
    /// Final unshot power over emitted power.
    pub residual: f64,
    pub stop: StopReason,
    pub stats: SolverStats,
    /// Mirror transport, when the scene has mirrors and the mode is not `off`.
    pub mirrors: Option<MirrorReport>,
    /// The ambient term \[CCWG88\] of what is left unshot, for display ([`crate::Solver::display_radiance`]).
    pub ambient_radiosity: [f64; 3],
    /// The estimate's noise, where the method is a Monte Carlo one that can read it
    /// ([`crate::JacobiSolver`], from two independent walks on); `None` otherwise.
    pub noise: Option<NoiseReport>,
    /// Where the light went, where the method follows it ray by ray ([`crate::JacobiSolver`]).
    pub balance: Option<LightBalance>,
}

/// Where a Monte Carlo first pass's emitted power went, as fractions of it, the mean
/// over its walks that ended: absorbed by diffuse surfaces (what a closed scene of
/// reflectance below one ends with, all of it), and what was lost on the way. In a
/// closed, well-modelled scene `escaped` and `back_faces` are zero; light that
/// starts inside an object (an element partly under another) shows as `back_faces`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LightBalance {
    pub walks: u64,
    /// (1 − ρ)Φ of every ray that landed on a diffuse front face.
    pub absorbed: f64,
    /// Rays that met nothing (left an open scene).
    pub escaped: f64,
    /// Rays that met a back face (the inside of an object, or a one-sided face from behind).
    pub back_faces: f64,
    /// (1 − ρ_s)Φ at mirrors (all of it under `--mirrors off`), and rays stopped at the mirror depth.
    pub mirrors: f64,
    pub depth_cap: f64,
    /// Rays that landed on elements buried under what stands on them.
    pub buried: f64,
    /// One less all of the above: the stochastic rounding's noise (zero on average).
    pub unaccounted: f64,
}

/// The standard error of a Monte Carlo first pass's radiosity, read from the spread
/// of its independent walks: per vertex, and summarised over the receivers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoiseReport {
    /// Independent walks averaged.
    pub walks: u64,
    /// `sqrt(Σ_v A_v |σ_v|² / Σ_v A_v |B_v − E_v|²)` over the receivers, with σ_v the
    /// standard error of vertex v's mean radiosity, `B_v − E_v` what it reflects
    /// (emission is exact) and |·| the norm over channels: the relative RMS error
    /// the noise alone gives the mesh's reflected light.
    pub relative_rms_standard_error: f64,
    /// The same with each vertex weighted by the camera's share of it instead of its
    /// area (`espelho_view::seen`): the relative noise of what the image shows.
    /// `None` without a camera.
    pub seen_relative_rms_standard_error: Option<f64>,
    /// The median and the largest of the receivers' relative standard errors `|σ_v| / |B_v − E_v|`.
    pub median_relative_standard_error: f64,
    pub max_relative_standard_error: f64,
    /// σ_v per vertex and channel, as radiosity (zero on mirrors).
    #[serde(skip)]
    pub vertex_standard_error: Vec<[f64; 3]>,
}

impl Solution {
    /// Linear radiance of each vertex, L = B/π.
    pub fn vertex_radiance(&self) -> Vec<[f64; 3]> {
        self.vertex_radiosity.iter().map(|&b| radiance_from_radiosity(b)).collect()
    }

    /// Linear radiance of the direct part of each vertex, D/π ([`Solution::vertex_direct_radiosity`]).
    pub fn vertex_direct_radiance(&self) -> Vec<[f64; 3]> {
        self.vertex_direct_radiosity.iter().map(|&b| radiance_from_radiosity(b)).collect()
    }
}

/// `shown` less `direct`, vertex by vertex: what is left to interpolate when the
/// direct part is computed per pixel. Never below zero (the two differ by rounding
/// where nothing but direct light arrived).
pub fn without_direct(shown: &[[f64; 3]], direct: &[[f64; 3]]) -> Vec<[f64; 3]> {
    shown.iter().zip(direct).map(|(l, d)| [0, 1, 2].map(|c| (l[c] - d[c]).max(0.0))).collect()
}

/// The solution part-way through the first pass (see [`crate::Solver::solve_observed`]).
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub shots: u64,
    /// Seconds of shooting so far.
    pub seconds: f64,
    /// Unshot over emitted power before the last shot.
    pub residual: f64,
    pub vertex_radiance: Vec<[f64; 3]>,
    /// The part of `vertex_radiance` that arrived straight from emitters ([`Solution::vertex_direct_radiosity`]).
    pub vertex_direct_radiance: Vec<[f64; 3]>,
    /// Rays cast so far, mirror transport and shots by rays included.
    pub visibility_rays: u64,
    /// The ambient term of what is unshot after the shot, as [`Solution::ambient_radiosity`]
    /// (for [`crate::Solver::display_radiance_of_snapshot`]).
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
    /// `images`: shots whose chains of apertures numbered more than
    /// `images::MAX_CHAINS_PER_SHOT` at `max_depth`, and so were followed to a lower
    /// depth; and the lowest depth such a shot reached (absent while none was cut).
    pub depth_limited_shots: u64,
    pub least_depth: Option<u32>,
}
