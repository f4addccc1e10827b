//! The stability battery: where the first pass holds and where it breaks, in numbers.
//!
//! Each group builds scenes through the real loader, solves them with the real
//! solver and Embree, and compares vertex radiance with an exact or independently
//! computed answer. Every case carries the bound its integration test asserts
//! (`tests/battery.rs`) and the reason for it, so `espelho stability` and CI read
//! the same numbers. Groups: [`stiff`] (furnaces up to ρ = 0.999, the ambient term and
//! overshooting), [`scale`], [`contact`] (touching, edge-on, grazing mirror),
//! [`chains`] (facing mirrors to depth 64), [`dynamic_range`] and [`precision`]
//! (f32 against f64 accumulation).

mod cases;

use std::collections::BTreeMap;
use std::time::Instant;

use espelho_radiosity::{Solution, Solver, SolverSettings};
use espelho_raycast::Backend;
use espelho_scene::{Mesh, MeshSettings, Scene};
use serde::Serialize;

pub use cases::{chains, contact, dynamic_range, precision, scale, stiff};

/// A group of cases: its name and the function that runs it.
pub type Group = (&'static str, fn(Backend) -> Result<Vec<CaseReport>, String>);

/// Every group, in the order the report lists them.
pub const GROUPS: &[Group] = &[
    ("stiff", stiff),
    ("scale", scale),
    ("contact", contact),
    ("chains", chains),
    ("dynamic_range", dynamic_range),
    ("precision", precision),
];

/// Relative errors |measured − expected| / expected over a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
    /// Values compared (expected > 0).
    pub count: usize,
    /// Measured values that are NaN, infinite or negative (each makes `max` infinite).
    pub non_finite: usize,
    /// Means of the measured and the expected values compared.
    pub measured_mean: f64,
    pub expected_mean: f64,
}

impl ErrorStats {
    /// Statistics of `(measured, expected)` pairs; pairs with `expected <= 0` are
    /// skipped (use [`ErrorStats::zero_mismatches`] for them).
    pub fn relative(pairs: impl IntoIterator<Item = (f64, f64)>) -> ErrorStats {
        let mut errors = Vec::new();
        let mut non_finite = 0;
        let (mut measured_sum, mut expected_sum) = (0.0, 0.0);
        for (measured, expected) in pairs {
            if !(measured.is_finite() && measured >= 0.0) {
                non_finite += 1;
            } else if expected > 0.0 {
                errors.push((measured - expected).abs() / expected);
                measured_sum += measured;
                expected_sum += expected;
            }
        }
        errors.sort_by(f64::total_cmp);
        let count = errors.len();
        let p95 = if count == 0 { 0.0 } else { errors[(0.95 * count as f64).ceil() as usize - 1] };
        let mean = if count == 0 { 0.0 } else { errors.iter().sum::<f64>() / count as f64 };
        let max = if non_finite > 0 { f64::INFINITY } else { errors.last().copied().unwrap_or(0.0) };
        let n = count.max(1) as f64;
        ErrorStats {
            mean,
            p95,
            max,
            count,
            non_finite,
            measured_mean: measured_sum / n,
            expected_mean: expected_sum / n,
        }
    }

    /// How many pairs have `expected == 0` but a measured value that is not exactly zero.
    pub fn zero_mismatches(pairs: impl IntoIterator<Item = (f64, f64)>) -> usize {
        pairs.into_iter().filter(|&(m, e)| e == 0.0 && m != 0.0).count()
    }
}

/// Which statistic a case's bound applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bounded {
    Max,
    P95,
    Mean,
    /// `extra["unexplained"]`: what a case's theory leaves unexplained of its error.
    Unexplained,
}

/// One case of the battery: what it stresses, what was expected and measured.
#[derive(Debug, Clone, Serialize)]
pub struct CaseReport {
    pub group: &'static str,
    pub case: String,
    pub stresses: String,
    pub expected: String,
    pub error: ErrorStats,
    /// The bound the integration test asserts on `error.<bounded>`, and why.
    pub bound: f64,
    pub bounded: Bounded,
    pub bound_reason: String,
    pub residual: f64,
    pub shots: u64,
    pub seconds: f64,
    pub stop: String,
    /// Case-specific numbers (row sums, shots without acceleration, energy at the cap, …).
    pub extra: BTreeMap<String, f64>,
}

impl CaseReport {
    /// The bounded statistic.
    pub fn bounded_error(&self) -> f64 {
        match self.bounded {
            Bounded::Max => self.error.max,
            Bounded::P95 => self.error.p95,
            Bounded::Mean => self.error.mean,
            Bounded::Unexplained => self.extra.get("unexplained").copied().unwrap_or(f64::INFINITY),
        }
    }

    /// Whether the case holds: no non-finite value and the bounded error within its bound.
    /// Where a case also compares exact zeros, none may be missed.
    pub fn passed(&self) -> bool {
        self.error.non_finite == 0
            && self.bounded_error() <= self.bound
            && self.extra.get("nonzero_where_exact_is_zero").is_none_or(|&n| n == 0.0)
            && self.extra.get("non_finite_anywhere").is_none_or(|&n| n == 0.0)
    }
}

/// A solved scene: the mesh, the solution, radiance with and without the ambient term.
#[derive(Debug)]
pub struct Run {
    pub mesh: Mesh,
    pub solution: Solution,
    pub radiance: Vec<[f64; 3]>,
    /// With the ambient term of what was left unshot ([`Solver::display_radiance`]).
    pub display: Vec<[f64; 3]>,
    pub seconds: f64,
}

impl Run {
    /// Meshes (edge overrides included), solves over `backend`, and keeps what the cases read.
    pub fn solve(backend: Backend, scene: &Scene, mesh: MeshSettings, settings: SolverSettings) -> Result<Run, String> {
        let mesh = Mesh::build(scene, &mesh);
        let caster = backend.build(&mesh).map_err(|e| e.to_string())?;
        let start = Instant::now();
        let solver = Solver::new(scene, &mesh, settings);
        let solution = solver.solve(caster.as_ref(), &mut |_, _| {});
        let display = solver.display_radiance(&solution);
        let seconds = start.elapsed().as_secs_f64();
        drop(solver);
        Ok(Run { radiance: solution.vertex_radiance(), display, solution, mesh, seconds })
    }

    /// Vertex indices of surface `surface`.
    pub fn vertices_of(&self, surface: usize) -> std::ops::Range<usize> {
        let r = &self.mesh.surface_vertices[surface];
        r.start as usize..r.end as usize
    }

    /// A report with this run's residual, shots, seconds and stop reason filled in.
    pub fn report(
        &self,
        group: &'static str,
        case: String,
        stresses: &str,
        expected: &str,
        error: ErrorStats,
        bound: (f64, Bounded, &str),
    ) -> CaseReport {
        CaseReport {
            group,
            case,
            stresses: stresses.into(),
            expected: expected.into(),
            error,
            bound: bound.0,
            bounded: bound.1,
            bound_reason: bound.2.into(),
            residual: self.solution.residual,
            shots: self.solution.stats.shots,
            seconds: self.seconds,
            stop: format!("{:?}", self.solution.stop),
            extra: BTreeMap::new(),
        }
    }
}

/// Runs the named groups (all when `only` is empty) over `backend`, in [`GROUPS`]
/// order, calling `on_group(name)` before each.
pub fn run(only: &[String], backend: Backend, on_group: &mut dyn FnMut(&str)) -> Result<Vec<CaseReport>, String> {
    for name in only {
        if !GROUPS.iter().any(|(g, _)| g == name) {
            let names: Vec<&str> = GROUPS.iter().map(|(g, _)| *g).collect();
            return Err(format!("--only: unknown group `{name}` (expected one of: {})", names.join(", ")));
        }
    }
    let mut reports = Vec::new();
    for (name, group) in GROUPS {
        if only.is_empty() || only.iter().any(|o| o == name) {
            on_group(name);
            reports.extend(group(backend)?);
        }
    }
    Ok(reports)
}

/// The reports as a Markdown table, one row per case, then each case's extra numbers.
pub fn markdown(reports: &[CaseReport]) -> String {
    let mut s = String::from(
        "# espelho stability battery\n\nRelative error of vertex radiance against the expected answer \
         (mean, 95th percentile, max over the compared values); the bound is what the integration \
         test asserts, on the statistic named.\n\n\
         | group | case | stresses | expected | expected (mean) | measured (mean) | error mean | p95 | max | non-finite | bound | holds | residual | shots | seconds |\n\
         |---|---|---|---|---:|---:|---:|---:|---:|---:|---|---|---:|---:|---:|\n",
    );
    for r in reports {
        s += &format!(
            "| {} | {} | {} | {} | {:.4e} | {:.4e} | {:.2e} | {:.2e} | {:.2e} | {} | {} ≤ {:.1e} | {} | {:.1e} | {} | {:.2} |\n",
            r.group,
            r.case,
            r.stresses,
            r.expected,
            r.error.expected_mean,
            r.error.measured_mean,
            r.error.mean,
            r.error.p95,
            r.error.max,
            r.error.non_finite,
            match r.bounded {
                Bounded::Max => "max",
                Bounded::P95 => "p95",
                Bounded::Mean => "mean",
                Bounded::Unexplained => "unexplained",
            },
            r.bound,
            if r.passed() { "yes" } else { "**no**" },
            r.residual,
            r.shots,
            r.seconds
        );
    }
    s += "\n## Bounds and case numbers\n\n";
    for r in reports {
        s += &format!("- **{} / {}**: {}", r.group, r.case, r.bound_reason);
        if !r.extra.is_empty() {
            let extra: Vec<String> = r.extra.iter().map(|(k, v)| format!("{k} = {v:.4e}")).collect();
            s += &format!(" ({})", extra.join(", "));
        }
        s += "\n";
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_stats_on_known_values() {
        let e = ErrorStats::relative([(1.1, 1.0), (2.0, 2.0), (0.0, 4.0), (5.0, 0.0)]);
        assert_eq!(e.count, 3);
        assert!((e.mean - 1.1 / 3.0).abs() < 1e-12, "{e:?}");
        assert_eq!(e.max, 1.0);
        assert_eq!(e.p95, 1.0);
        assert_eq!(e.non_finite, 0);
        assert!((e.measured_mean - 3.1 / 3.0).abs() < 1e-12 && (e.expected_mean - 7.0 / 3.0).abs() < 1e-12, "{e:?}");
        let bad = ErrorStats::relative([(f64::NAN, 1.0), (-1.0, 1.0), (1.0, 1.0)]);
        assert_eq!(bad.non_finite, 2);
        assert!(bad.max.is_infinite());
        assert_eq!(ErrorStats::zero_mismatches([(0.0, 0.0), (1e-30, 0.0), (1.0, 1.0)]), 1);
    }
}
