//! Mirrors in the first pass (docs/method.md, "Mirrors in the first pass"):
//! energy from a diffuse shooter followed through one or more pure mirrors to a
//! diffuse receiver. Three ways, selected by [`MirrorMode`], each a
//! [`MirrorTransport`] that owns its data:
//!
//! - `paper` ([`paper`]): the seed's method as written (one centre ray per mirror
//!   patch, Eq. 10/13, deposits on the receiving patch's vertices divided by their valence);
//! - `flux` ([`flux`]): the same rays with an energy-consistent deposit ([`flux::flux_deposit`]);
//! - `images` ([`images`]): the exact method of images over planar apertures.
//!
//! All three trace the same one-ray paths ([`paths`]), which keep the power account
//! ([`MirrorBalance`]). Mirror patches never shoot and never accumulate.

pub mod flux;
pub(crate) mod images;
pub use images::MAX_CHAINS_PER_SHOT;
pub mod paper;
pub(crate) mod paths;

use espelho_scene::{Mesh, Scene};
use serde::{Deserialize, Serialize};

use crate::receivers::{Receipts, Receivers};
use crate::settings::Accumulation;
use crate::shoot::ShotTask;
use crate::solution::MirrorReport;
use paths::{CentreRays, MirrorState};

/// How the first pass treats light that reaches a diffuse surface by way of mirrors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum MirrorMode {
    /// Mirrors only block and absorb (the classic two-pass method).
    Off,
    /// The method of Ferreira et al. exactly as stated, warts and all.
    Paper,
    /// The same single ray per mirror patch with an energy-consistent deposit.
    Flux,
    /// The exact method of images for planar mirror facets (slow, accurate).
    Images,
}

impl std::fmt::Display for MirrorMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl MirrorMode {
    pub const ALL: [MirrorMode; 4] = [MirrorMode::Off, MirrorMode::Paper, MirrorMode::Flux, MirrorMode::Images];

    /// The spelling on the command line, in scene files and in reports.
    pub fn name(self) -> &'static str {
        match self {
            MirrorMode::Off => "off",
            MirrorMode::Paper => "paper",
            MirrorMode::Flux => "flux",
            MirrorMode::Images => "images",
        }
    }
}

/// Power carried by way of mirrors, per channel, summed over all shots (radiosity
/// times area: W when B is in W/m² and areas in m²).
///
/// Path conservation: `leaving = arrived + absorbed_by_mirrors + lost_at_depth_cap + escaped`.
/// Deposit consistency: `deposited = reflected_by_receivers`, where `deposited` is the
/// power the vertex deposits add to the solution (each vertex's gain times a third
/// of the area of its elements, which is how unshot power is gathered) and
/// `reflected_by_receivers` is Σ ρ_R × the power arriving at R. `flux` holds both by
/// construction; `paper` holds the first and breaks the second. `images` estimates at
/// the receivers, so its flows (`leaving` to `reflected_by_receivers`) come from the
/// same one-ray paths as the other modes and its `deposited` from its own estimator:
/// the two estimates of the same power, side by side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MirrorBalance {
    pub leaving: [f64; 3],
    pub arrived: [f64; 3],
    pub absorbed_by_mirrors: [f64; 3],
    pub lost_at_depth_cap: [f64; 3],
    /// Left the scene, or met the back of a surface, after a mirror.
    pub escaped: [f64; 3],
    pub reflected_by_receivers: [f64; 3],
    pub deposited: [f64; 3],
    /// Mirror paths traced (paper, flux) and how many met the depth cap.
    pub paths: u64,
    pub paths_at_depth_cap: u64,
    /// Rays cast for mirror transport.
    pub rays: u64,
}

impl MirrorBalance {
    /// Adds `other`'s account to this one (the rounds of a refining solve).
    pub fn add(&mut self, other: &MirrorBalance) {
        for c in 0..3 {
            self.leaving[c] += other.leaving[c];
            self.arrived[c] += other.arrived[c];
            self.absorbed_by_mirrors[c] += other.absorbed_by_mirrors[c];
            self.lost_at_depth_cap[c] += other.lost_at_depth_cap[c];
            self.escaped[c] += other.escaped[c];
            self.reflected_by_receivers[c] += other.reflected_by_receivers[c];
            self.deposited[c] += other.deposited[c];
        }
        self.paths += other.paths;
        self.paths_at_depth_cap += other.paths_at_depth_cap;
        self.rays += other.rays;
    }

    /// `leaving − (arrived + absorbed + cap + escaped)`, relative to `leaving`, worst channel.
    pub fn path_imbalance(&self) -> f64 {
        (0..3)
            .map(|c| {
                let out = self.arrived[c] + self.absorbed_by_mirrors[c] + self.lost_at_depth_cap[c] + self.escaped[c];
                relative(self.leaving[c], out)
            })
            .fold(0.0, f64::max)
    }

    /// `deposited − reflected_by_receivers`, relative, worst channel.
    pub fn deposit_imbalance(&self) -> f64 {
        (0..3).map(|c| relative(self.reflected_by_receivers[c], self.deposited[c])).fold(0.0, f64::max)
    }
}

fn relative(reference: f64, value: f64) -> f64 {
    if reference == 0.0 && value == 0.0 {
        0.0
    } else {
        (value - reference).abs() / reference.abs().max(value.abs())
    }
}

/// What every mirror transport reads of the solve it serves.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MirrorContext<'a> {
    pub(crate) mesh: &'a Mesh,
    pub(crate) receivers: &'a Receivers,
    pub(crate) accumulation: Accumulation,
    /// Most mirror reflections along one path.
    pub(crate) max_depth: u32,
    /// The ranks that share the visibility of a shooter's mirror patches ([`paths`]).
    pub(crate) ranks: &'a dyn espelho_cluster::Ranks,
}

/// One shot as mirror transport sees it.
#[derive(Clone, Copy)]
pub(crate) struct MirrorShot<'a> {
    /// The shooting element.
    pub(crate) shooter: usize,
    /// The shot as the direct transfer sees it: caster, samples, radiosity, visibility rule.
    pub(crate) task: ShotTask<'a>,
}

/// One way of carrying a shot's light to diffuse receivers by way of mirrors.
///
/// Built once per solver (what it prepares is its own, over the centre rays every
/// mode traces); [`MirrorTransport::begin`] makes the state of one solve, which
/// every shot of that solve updates.
pub(crate) trait MirrorTransport: std::fmt::Debug + Send + Sync {
    fn mode(&self) -> MirrorMode;

    /// The mirror patches and their centre rays.
    fn centre_rays(&self) -> &CentreRays;

    /// Adds the light of `shot` that reaches receivers by way of mirrors to
    /// `receipts`. Returns the rays cast.
    fn shoot(&self, ctx: &MirrorContext, state: &mut MirrorState, shot: &MirrorShot, receipts: &mut Receipts) -> u64;

    /// The seed's vertex valences, where this transport's deposits need the paper's
    /// factors of each path's landing ([`paths::CentreRays::shoot`]).
    fn valence(&self) -> Option<&[u32]> {
        None
    }

    /// Traces, in parallel, the paths of every shooter among `shots` that has not shot
    /// before (what [`MirrorTransport::shoot`] would trace one after another), and
    /// returns the rays cast. The same paths whatever the order or the thread count.
    fn trace_first_shots(&self, ctx: &MirrorContext, state: &mut MirrorState, shots: &[MirrorShot]) -> u64 {
        self.centre_rays().trace_first_shots(ctx, state, shots, self.valence())
    }

    /// The state of a new solve: no paths traced, an empty balance.
    fn begin(&self, ctx: &MirrorContext) -> MirrorState {
        self.centre_rays().begin(ctx.mesh)
    }

    /// What the solve did, for the report.
    fn report(&self, ctx: &MirrorContext, state: &MirrorState) -> MirrorReport {
        MirrorReport {
            mode: self.mode(),
            max_depth: ctx.max_depth,
            patches: self.centre_rays().patch_count(),
            balance: state.balance,
            depth_limited_shots: state.depth_limited_shots,
            least_depth: (state.least_depth != u32::MAX).then_some(state.least_depth),
        }
    }
}

/// The transport for `mode`, or `None` when the scene has no mirrors or the mode is
/// `off` (a scene without mirrors then runs no mirror code at all).
/// Precondition: `mesh` was built from `scene`.
pub(crate) fn transport(mode: MirrorMode, scene: &Scene, mesh: &Mesh) -> Option<Box<dyn MirrorTransport>> {
    let has_mirrors = (0..mesh.elements.len()).any(|e| mesh.attributes.is_mirror(e));
    if !has_mirrors {
        return None;
    }
    match mode {
        MirrorMode::Off => None,
        MirrorMode::Paper => Some(Box::new(paper::Paper::new(scene, mesh))),
        MirrorMode::Flux => Some(Box::new(flux::Flux::new(scene, mesh))),
        MirrorMode::Images => Some(Box::new(images::Images::new(scene, mesh))),
    }
}
