//! The first pass's settings: the `[solver]` section and its flags.

use espelho_settings::{at_least_one, positive, Invalid, Settings};
use serde::{Deserialize, Serialize};

use crate::mirrors::MirrorMode;
use crate::visibility::VisibilityMode;

/// When the progressive loop stops, how it samples, and how it carries light by way of mirrors (`[solver]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// How the first pass solves: progressive shooting of one patch at a time (the paper's method), stochastic Jacobi iterations in which every element shoots at once by rays, or auto: jacobi on meshes of more than 1e7 (patch, receiver) pairs
    #[arg(long, value_enum, default_value_t = SolverSettings::default().method)]
    pub method: FirstPassMethod,
    /// `jacobi`: stop when the relative RMS standard error of the vertices' radiosity is this small (after two walks)
    #[arg(long, default_value_t = SolverSettings::default().noise)]
    pub noise: f64,
    /// `jacobi`: uniform: rays by power alone, a solution for every view; camera: more rays toward what the camera sees (the noise stop is the same)
    #[arg(long, value_enum, default_value_t = SolverSettings::default().importance)]
    pub importance: Importance,
    /// `jacobi`: rays of each walk's first iteration (0: four per diffuse element, at least 65 536)
    #[arg(long, default_value_t = SolverSettings::default().jacobi_rays)]
    pub jacobi_rays: u64,
    /// Visibility samples per shooter where its visibility is partial or its share large; a perfect square is best
    #[arg(long, default_value_t = SolverSettings::default().samples)]
    pub samples: u32,
    /// How visibility rays are spent: by each receiver's share of the shot, or all samples everywhere
    #[arg(long, value_enum, default_value_t = SolverSettings::default().visibility)]
    pub visibility: VisibilityMode,
    /// Stop the first pass when unshot power is this fraction of emitted power
    #[arg(long, default_value_t = SolverSettings::default().residual)]
    pub residual: f64,
    /// Stop the first pass after this many shots
    #[arg(long, default_value_t = SolverSettings::default().max_shots)]
    pub max_shots: u64,
    /// Stop the first pass after this many seconds of shooting
    #[arg(long, default_value_t = SolverSettings::default().max_seconds)]
    pub max_seconds: f64,
    /// How the first pass carries light by way of mirrors (ignored when the scene has none)
    #[arg(long, value_enum, default_value_t = SolverSettings::default().mirrors)]
    pub mirrors: MirrorMode,
    /// Most mirror reflections along one first-pass path
    #[arg(long, default_value_t = SolverSettings::default().mirror_depth)]
    pub mirror_depth: u32,
    /// Overshoot each shot by the shooter's share of the ambient term (Feda and Purgathofer): faster on stiff scenes
    #[arg(long)]
    pub overshoot: bool,
    /// Let a group of receivers take a shot as one when it adds at most this fraction of what each holds (0: never)
    #[arg(long, default_value_t = SolverSettings::default().group_tolerance)]
    pub group_tolerance: f64,
    /// Keep each patch's shot to every receiver in up to this many MiB of links, for its later shots to reuse, where there is no mirror transport (0: none, and patches shoot by their triangles)
    #[arg(long, default_value_t = SolverSettings::default().link_memory_mib)]
    pub link_memory_mib: u32,
    /// How much power a patch's later shots may carry through its links, over the power of the shot that made them, before it makes a shot again (0: never reuse; inf: never remake)
    #[arg(long, default_value_t = SolverSettings::default().link_reuse)]
    pub link_reuse: f64,
    /// Show the first pass with the ambient term of what is left unshot added (CCWG88)
    #[arg(long)]
    pub ambient: bool,
    /// Seed of the shooters' samples: the run's seed (`[render] seed`, `--seed`), set by the caller.
    #[arg(skip)]
    #[serde(skip_deserializing)]
    pub seed: u64,
    /// Where radiosity is accumulated. `F64` always, but for the precision study.
    #[arg(skip)]
    #[serde(skip_deserializing)]
    pub accumulation: Accumulation,
    /// Keep each vertex's direct part apart ([`crate::Solution::vertex_direct_radiosity`]),
    /// for `--direct pixel`; set by the caller. Without it the direct part stays zero
    /// and the loop does none of the bookkeeping.
    #[arg(skip)]
    #[serde(skip_deserializing)]
    pub keep_direct: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            method: FirstPassMethod::Auto,
            noise: 0.01,
            importance: Importance::Uniform,
            jacobi_rays: 0,
            samples: 16,
            visibility: VisibilityMode::Adaptive,
            residual: 1e-3,
            max_shots: 1_000_000,
            max_seconds: 600.0,
            mirrors: MirrorMode::Flux,
            mirror_depth: 8,
            overshoot: false,
            group_tolerance: 0.05,
            link_memory_mib: 2048,
            link_reuse: 1.0,
            ambient: false,
            seed: 0,
            accumulation: Accumulation::F64,
            keep_direct: false,
        }
    }
}

impl Settings for SolverSettings {
    const SECTION: &'static str = "solver";

    fn validate(&self) -> Result<(), Invalid> {
        at_least_one("samples", self.samples)?;
        if !(self.residual.is_finite() && (0.0..1.0).contains(&self.residual)) {
            return Err(Invalid::new("residual", format!("expected a fraction in [0, 1), found {}", self.residual)));
        }
        positive("max_seconds", self.max_seconds)?;
        if !(self.noise.is_finite() && self.noise > 0.0) {
            return Err(Invalid::new("noise", format!("expected a positive fraction, found {}", self.noise)));
        }
        if !(self.group_tolerance.is_finite() && self.group_tolerance >= 0.0) {
            return Err(Invalid::new(
                "group_tolerance",
                format!("expected a fraction of at least 0, found {}", self.group_tolerance),
            ));
        }
        if self.link_reuse.is_nan() || self.link_reuse < 0.0 {
            return Err(Invalid::new(
                "link_reuse",
                format!("expected a ratio of at least 0 (inf: never remake), found {}", self.link_reuse),
            ));
        }
        at_least_one("mirror_depth", self.mirror_depth)
    }
}

/// Where the stochastic Jacobi pass spends its rays (`[solver] importance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Importance {
    /// In proportion to power alone.
    #[default]
    Uniform,
    /// In proportion to power times the root mean square share of the image a ray
    /// brings (`crate::JacobiSolver::with_seen`); by power alone where the caller gives
    /// no camera. Not the default: measured (docs/performance.md, 2026-12-25 (night)),
    /// it lowers Sponza's image error 1.4× at a 1.5 s first pass, leaves the Conference
    /// Room's the same, and there costs 1.3× the rays to the same noise over every surface.
    Camera,
}

impl Importance {
    /// The name in settings and reports.
    pub fn name(self) -> &'static str {
        match self {
            Importance::Camera => "camera",
            Importance::Uniform => "uniform",
        }
    }
}

/// How the first pass solves (`[solver] method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum FirstPassMethod {
    /// Chosen from the mesh by [`FirstPassMethod::resolve`].
    #[default]
    Auto,
    /// Progressive refinement \[CCWG88\]: the patch with the most unshot power shoots
    /// to every receiver, by exact factors and visibility rays ([`crate::Solver`]).
    Progressive,
    /// Stochastic Jacobi iterations \[NFKP94\]: every element shoots at once by rays
    /// in proportion to its unshot power ([`crate::JacobiSolver`]).
    Jacobi,
}

/// Above this many (patch, receiver) pairs, one sweep of progressive shooting (every
/// patch shooting once to every receiver) costs more than the stochastic Jacobi
/// pass's whole solve, and `auto` chooses `jacobi`. Measured (docs/performance.md,
/// 2026-12-25): the built-in scene, 3.0e5 pairs, is 7% closer to the path tracer with
/// `progressive` at equal time (it refines its mesh, `jacobi` does not); Dabrovic's
/// Sponza, 4.9e8 pairs, 3.7 times closer with `jacobi` in 24 s than with
/// `progressive` in 60; the Conference Room, 2.9e9, relMSE 6.6e-3 with `jacobi` in
/// 15 s against 1.4e-2 with `progressive` in 30 s on a scene file tuned for it. The
/// threshold lies in that gap, a decade and more from either side.
pub const JACOBI_ABOVE_PAIRS: f64 = 1e7;

impl FirstPassMethod {
    /// The method's name in settings and reports.
    pub fn name(self) -> &'static str {
        match self {
            FirstPassMethod::Auto => "auto",
            FirstPassMethod::Progressive => "progressive",
            FirstPassMethod::Jacobi => "jacobi",
        }
    }

    /// The method to run on a mesh of `patches` shooting patches and `receivers`
    /// receiving vertices: this one where it is not `auto`, else `jacobi` above
    /// [`JACOBI_ABOVE_PAIRS`] pairs of them and `progressive` below; with the reason.
    pub fn resolve(self, patches: usize, receivers: usize) -> (FirstPassMethod, String) {
        let pairs = patches as f64 * receivers as f64;
        match self {
            FirstPassMethod::Auto if pairs > JACOBI_ABOVE_PAIRS => (
                FirstPassMethod::Jacobi,
                format!("auto: {patches} patches × {receivers} receivers = {pairs:.1e} pairs, above {JACOBI_ABOVE_PAIRS:.0e}"),
            ),
            FirstPassMethod::Auto => (
                FirstPassMethod::Progressive,
                format!("auto: {patches} patches × {receivers} receivers = {pairs:.1e} pairs, at most {JACOBI_ABOVE_PAIRS:.0e}"),
            ),
            given => (given, "given".to_string()),
        }
    }
}

/// The floating-point type that radiosity and unshot radiosity are accumulated in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Accumulation {
    /// f64, as docs/method.md requires.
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
    pub(crate) fn store(self, value: f64) -> f64 {
        match self {
            Accumulation::F64 => value,
            Accumulation::F32 => value as f32 as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_chooses_by_the_pairs_of_patches_and_receivers_and_a_given_method_stands() {
        let (small, why) = FirstPassMethod::Auto.resolve(175, 1717);
        assert_eq!(small, FirstPassMethod::Progressive);
        assert!(why.contains("3.0e5"), "{why}");
        assert_eq!(FirstPassMethod::Auto.resolve(6832, 85_493).0, FirstPassMethod::Jacobi);
        // Just either side of the threshold.
        assert_eq!(FirstPassMethod::Auto.resolve(1000, 10_000).0, FirstPassMethod::Progressive);
        assert_eq!(FirstPassMethod::Auto.resolve(1000, 10_001).0, FirstPassMethod::Jacobi);
        for given in [FirstPassMethod::Progressive, FirstPassMethod::Jacobi] {
            assert_eq!(given.resolve(6832, 85_493), (given, "given".to_string()));
            assert_eq!(given.resolve(1, 1).0, given);
        }
    }
}
