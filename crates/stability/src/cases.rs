//! The battery's cases. Each scene is written as OBJ/MTL text and loaded by the real
//! loader; each expected answer is exact (closed form or Lambert's contour formula)
//! or a run of the same scene that differs only in what the case varies.

use std::f64::consts::PI;

use espelho_radiosity::analytic::point_to_polygon;
use espelho_radiosity::{Accumulation, MirrorMode, SolverSettings};
use espelho_raycast::Backend;
use espelho_scene::builder::{horizontal_rect, unit_cube_faces, ObjBuilder};
use espelho_scene::{MeshSettings, Scene};
use glam::DVec3;

use crate::{Bounded, CaseReport, ErrorStats, Run};

/// The program's meshing at these edges: patches and contact lines at their defaults.
fn edges(max_edge: f64, mirror_max_edge: f64) -> MeshSettings {
    MeshSettings {
        patch_edge: espelho_scene::PATCH_EDGE_FACTOR * max_edge,
        contact_lines: true,
        ..MeshSettings::elements(max_edge, mirror_max_edge)
    }
}

/// [`edges`] without contact lines, for the scale cases. They test rounding at extreme
/// coordinates on one mesh, and contact lines put vertices exactly on other surfaces'
/// planes (a floor vertex at a block's foot), where Embree's f32 traversal decides
/// grazing samples differently under a scaling that is not a power of two: measured
/// 7e-2 at the 95th percentile over all vertices at ×1e-4 with them, a tenth of
/// what another seed moves (the mesh itself is the same at every scale: the scene
/// crate's `contact_lines_do_not_depend_on_the_units`).
fn edges_without_contact(max_edge: f64, mirror_max_edge: f64) -> MeshSettings {
    MeshSettings { contact_lines: false, ..edges(max_edge, mirror_max_edge) }
}

/// Settings every case starts from: the program's defaults, no time budget (a case
/// must stop at the same shot on every machine).
fn settings() -> SolverSettings {
    SolverSettings { max_seconds: f64::INFINITY, ..Default::default() }
}

/// Green-channel radiance of the given vertices.
fn green(radiance: &[[f64; 3]], vertices: impl IntoIterator<Item = usize>) -> Vec<f64> {
    vertices.into_iter().map(|v| radiance[v][1]).collect()
}

// ---------------------------------------------------------------------------
// Stiff furnaces

/// Edge length of the furnace cube's elements (the cube is 1 on a side).
const FURNACE_EDGE: f64 = 0.5;

/// The unit cube, every face emitting L_e = 1 with reflectance ρ.
fn furnace(rho: f64) -> Scene {
    let mut obj = ObjBuilder::default();
    for f in unit_cube_faces() {
        obj.polygon("w", &f);
    }
    obj.scene(&format!("newmtl w\nKd {rho} {rho} {rho}\nKe 1 1 1\n"))
}

/// Row sums S_v = Σ_j F(dA_v → A_j) of the furnace's vertices as the solver estimates
/// them: with ρ = 10⁻⁶ and every element shot once, B_v = E (1 + ρ S_v) to O(ρ²).
fn furnace_row_sums(backend: Backend, seed: u64) -> Result<Vec<f64>, String> {
    let rho = 1e-6;
    let scene = furnace(rho);
    let elements = espelho_scene::Mesh::build(&scene, &edges(FURNACE_EDGE, FURNACE_EDGE)).elements.len() as u64;
    let run = Run::solve(
        backend,
        &scene,
        edges(FURNACE_EDGE, FURNACE_EDGE),
        SolverSettings { residual: 0.0, max_shots: elements, seed, ..settings() },
    )?;
    Ok(run.solution.vertex_radiosity.iter().map(|b| (b[1] - PI) / (rho * PI)).collect())
}

/// The furnace's row sums as the solver estimates them, from two seeds.
#[derive(Debug, Clone, Copy)]
struct RowSums {
    /// Mean over vertices and both seeds.
    mean: f64,
    min: f64,
    max: f64,
    /// |mean of seed 0 − mean of seed 1|: how much the mean moves with the sample points.
    seed_difference: f64,
}

impl RowSums {
    fn measure(backend: Backend) -> Result<RowSums, String> {
        let (a, b) = (furnace_row_sums(backend, 0)?, furnace_row_sums(backend, 1)?);
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let all = a.iter().chain(&b);
        Ok(RowSums {
            mean: (mean(&a) + mean(&b)) / 2.0,
            min: all.clone().copied().fold(f64::INFINITY, f64::min),
            max: all.copied().fold(f64::NEG_INFINITY, f64::max),
            seed_difference: (mean(&a) - mean(&b)).abs(),
        })
    }
}

/// What the row sums explain: the mean of L/L* − 1 over the furnace's vertices.
///
/// With row sums S̄ < 1 the discrete system converges to B∞ = E/(1 − ρS̄) instead of
/// E/(1 − ρ): a row-sum error δ = 1 − S̄ becomes a relative error of about
/// −ρδ/(1 − ρ), amplified by 1/(1 − ρ). Before convergence, unshot radiosity ΔB
/// (r = Σ ΔB A / (E A), signed) is already counted in B but its reflections,
/// (R − 1) times it with R = 1/(1 − ρS̄), are still to come: the mean is
/// E (R − r (R − 1)). The ambient term adds ρ r E/(1 − ρ) to what is shown.
fn explained_mean_error(rho: f64, row_sum: f64, r: f64, with_ambient: bool) -> f64 {
    let exact = 1.0 / (1.0 - rho);
    let discrete = 1.0 / (1.0 - rho * row_sum);
    let shown = discrete - r * (discrete - 1.0) + if with_ambient { rho * r * exact } else { 0.0 };
    shown / exact - 1.0
}

/// The signed unshot fraction r of a furnace run (every element emits E = π).
fn signed_unshot(run: &Run) -> f64 {
    let (mut sum, mut area) = (0.0, 0.0);
    for (b, e) in run.solution.element_unshot.iter().zip(&run.mesh.elements) {
        sum += b[1] * e.area;
        area += e.area;
    }
    sum / (PI * area)
}

/// Furnaces with ρ = 0.9, 0.99, 0.999: converged to residual 1e-6 against the exact
/// answer; plain progressive refinement (to residual 1e-3 or 40 000 shots), the
/// ambient term after two sweeps, and overshooting, each bounded on what the row sums
/// and the residual leave unexplained (`explained_mean_error`): the test is that the
/// error is the one the theory predicts, not that it is small.
pub fn stiff(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let rows = RowSums::measure(backend)?;
    let mut reports = Vec::new();
    for rho in [0.9, 0.99, 0.999] {
        let scene = furnace(rho);
        let exact = 1.0 / (1.0 - rho);
        let expected = format!("L = L_e/(1−ρ) = {exact:.1}");
        let mesh = edges(FURNACE_EDGE, FURNACE_EDGE);
        let errors = |radiance: &[[f64; 3]]| {
            ErrorStats::relative(green(radiance, 0..radiance.len()).into_iter().map(|l| (l, exact)))
        };
        let signed_mean =
            |radiance: &[[f64; 3]]| radiance.iter().map(|l| l[1] / exact - 1.0).sum::<f64>() / radiance.len() as f64;
        // The prediction moves with S̄ by ρ(1 − ρ)/(1 − ρS̄)² per unit: allow four
        // times the seed-to-seed difference of S̄ (zero to rounding now that the form
        // factors are exact). What is left is the theory's own approximation of the
        // residual's share r(R − 1), which assumes the unshot power spread like the
        // solution: allow 1% of that share (measured at most 0.2%).
        let slope = rho * (1.0 - rho) / (1.0 - rho * rows.mean).powi(2);
        let case = |run: &Run, label: &str, stresses: &str, radiance: &[[f64; 3]], ambient: bool| {
            let explained = explained_mean_error(rho, rows.mean, signed_unshot(run), ambient);
            let residual_share = run.solution.residual * rho / (1.0 - rho);
            let tolerance = slope * 4.0 * rows.seed_difference + (0.01 * residual_share).min(0.01) + 1e-9;
            let why = format!(
                "|mean(L/L*) − 1 − explained| ≤ {tolerance:.2e}: the mean error the row sums and the residual explain, within what S̄'s seed-to-seed difference moves it (×4) and 1% of the residual's share r·ρ/(1 − ρ) (at most 0.01)"
            );
            let measured = signed_mean(radiance);
            let mut r = run.report(
                "stiff",
                format!("furnace ρ = {rho}, {label}"),
                stresses,
                &expected,
                errors(radiance),
                (tolerance, Bounded::Unexplained, &why),
            );
            r.extra.insert("measured_mean_signed_error".into(), measured);
            r.extra.insert("explained_by_row_sums".into(), explained);
            r.extra.insert("unexplained".into(), (measured - explained).abs());
            r.extra.insert("row_sum_mean".into(), rows.mean);
            r.extra.insert("row_sum_min".into(), rows.min);
            r.extra.insert("row_sum_max".into(), rows.max);
            r
        };

        // At convergence: the exact answer itself, not an explained error. Plain
        // shooting cannot reach residual 1e-6 at ρ ≥ 0.99 within the shot budget;
        // overshooting does.
        let converged = Run::solve(
            backend,
            &scene,
            mesh,
            SolverSettings { overshoot: rho > 0.9, residual: 1e-6, max_shots: 40_000, ..settings() },
        )?;
        let residual_share = converged.solution.residual * rho / (1.0 - rho);
        let bound = 2.0 * residual_share + 1e-6;
        let target = match rho {
            0.9 => 1e-3,
            0.99 => 5e-3,
            _ => 5e-2,
        };
        let why = format!(
            "{bound:.1e} on the mean (the target is {target:.0e}): the form factors are exact, so the row sums are one to rounding and the probe's 1e-6, and what is left is the unshot residual's share r·ρ/(1 − ρ), twice over"
        );
        let mut r = converged.report(
            "stiff",
            format!("furnace ρ = {rho}, at convergence"),
            "the exact answer of a stiff enclosure, residual 1e-6",
            &expected,
            errors(&converged.radiance),
            (bound, Bounded::Mean, &why),
        );
        r.extra.insert("measured_mean_signed_error".into(), signed_mean(&converged.radiance));
        r.extra.insert("target_mean_error".into(), target);
        reports.push(r);

        let plain = Run::solve(backend, &scene, mesh, SolverSettings { max_shots: 40_000, ..settings() })?;
        reports.push(case(
            &plain,
            "plain",
            "1/(1−ρ) amplification of form-factor row-sum error; shots to residual 1e-3",
            &plain.radiance,
            false,
        ));

        let sweeps = 2 * plain.mesh.elements.len() as u64;
        let early = Run::solve(backend, &scene, mesh, SolverSettings { max_shots: sweeps, ..settings() })?;
        let mut r = case(
            &early,
            "two sweeps + ambient",
            "the ambient term for display [CCWG88] on an unconverged stiff solution",
            &early.display,
            true,
        );
        r.extra.insert("error_without_ambient_mean".into(), errors(&early.radiance).mean);
        // After two sweeps most of the power is unshot, so 1% of the residual's share
        // would say nothing: bound what the ambient term shows against the answer.
        r.bound = 0.03;
        r.bounded = Bounded::Mean;
        r.bound_reason = "3% on the mean (measured 1.1–1.8%): the ambient term [CCWG88] spreads the unshot power as if evenly over the enclosure, which after two sweeps it is not; battery.rs also asks that it shrink the error tenfold".into();
        reports.push(r);

        let fast =
            Run::solve(backend, &scene, mesh, SolverSettings { overshoot: true, max_shots: 40_000, ..settings() })?;
        let mut r = case(
            &fast,
            "overshooting",
            "overshooting [Feda and Purgathofer 1992] to residual 1e-3",
            &fast.radiance,
            false,
        );
        r.extra.insert("shots_without_overshooting".into(), plain.solution.stats.shots as f64);
        r.extra.insert("residual_without_overshooting".into(), plain.solution.residual);
        reports.push(r);
    }
    acceleration_in_a_non_uniform_box(backend, &mut reports)?;
    Ok(reports)
}

/// A closed box of unequal walls (ρ from 0.3 to 0.95) lit by a small ceiling emitter:
/// overshooting and plain shooting to residual 1e-3 against the same box run to 1e-7.
fn acceleration_in_a_non_uniform_box(backend: Backend, reports: &mut Vec<CaseReport>) -> Result<(), String> {
    let mut obj = ObjBuilder::default();
    let names = ["floor", "ceiling", "left", "right", "back", "front"];
    for (face, name) in unit_cube_faces().iter().zip(names) {
        obj.polygon(name, face);
    }
    obj.polygon("light", &horizontal_rect(0.4, 0.6, 0.4, 0.6, 0.999, true));
    let scene = obj.scene(
        "newmtl floor\nKd 0.9 0.9 0.9\nnewmtl ceiling\nKd 0.95 0.95 0.95\nnewmtl left\nKd 0.3 0.3 0.3\n\
         newmtl right\nKd 0.8 0.8 0.8\nnewmtl back\nKd 0.95 0.95 0.95\nnewmtl front\nKd 0.6 0.6 0.6\n\
         newmtl light\nKd 0 0 0\nKe 10 10 10\n",
    );
    let mesh = edges(0.25, 0.25);
    let reference =
        Run::solve(backend, &scene, mesh, SolverSettings { overshoot: true, residual: 1e-7, ..settings() })?;
    let compare =
        |run: &Run| ErrorStats::relative(run.radiance.iter().zip(&reference.radiance).map(|(l, r)| (l[1], r[1])));
    let plain = Run::solve(backend, &scene, mesh, settings())?;
    let fast = Run::solve(backend, &scene, mesh, SolverSettings { overshoot: true, ..settings() })?;
    let bound = (
        0.03,
        Bounded::P95,
        "3%: both runs stop at residual 1e-3 and differ from the reference in their sample points; the seed-to-seed spread of a vertex is about 1%",
    );
    for (run, label) in [(&plain, "plain"), (&fast, "overshooting")] {
        let mut r = run.report(
            "stiff",
            format!("non-uniform closed box, {label}"),
            "acceleration where the furnace's symmetry does not help",
            "the same box with overshooting to residual 1e-7",
            compare(run),
            bound,
        );
        r.extra.insert("reference_shots".into(), reference.solution.stats.shots as f64);
        r.extra.insert("shots_plain".into(), plain.solution.stats.shots as f64);
        r.extra.insert("shots_overshooting".into(), fast.solution.stats.shots as f64);
        reports.push(r);
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Scale

/// The built-in scene scaled by 1e-4 and 1e4 against itself, and one scene whose
/// elements range from 10⁻³ to 10³ of its size.
pub fn scale(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let mut reports = Vec::new();
    let scene = Scene::builtin();
    let solver = SolverSettings { residual: 1e-2, ..settings() };
    let at = |factor: f64, seed: u64| {
        Run::solve(
            backend,
            &scene.scaled(factor),
            edges_without_contact(110.0 * factor, 40.0 * factor),
            SolverSettings { seed, ..solver },
        )
    };
    let pairs = |a: &Run, b: &Run| -> Vec<(f64, f64)> {
        a.radiance.iter().zip(&b.radiance).flat_map(|(x, y)| (0..3).map(move |c| (x[c], y[c]))).collect()
    };
    let unit = at(1.0, 0)?;
    // For scale: what another seed alone changes.
    let noise = ErrorStats::relative(pairs(&at(1.0, 1)?, &unit));
    for factor in [1e-4, 1e4] {
        let run = at(factor, 0)?;
        if run.mesh.positions.len() != unit.mesh.positions.len() {
            return Err(format!(
                "scale ×{factor:e}: {} vertices, {} unscaled: the mesher depends on the units",
                run.mesh.positions.len(),
                unit.mesh.positions.len()
            ));
        }
        let mut r = run.report(
            "scale",
            format!("built-in Cornell box ×{factor:e}"),
            "ray offsets and form factors at very small and very large coordinates",
            "the unscaled scene's radiance",
            ErrorStats::relative(pairs(&run, &unit)),
            (
                1e-3,
                Bounded::P95,
                "1e-3 at the 95th percentile (measured with grouped receivers 6.5e-5 at ×1e4 on every traversal, 2e-10 at ×1e-4 on Embree and bvh4, 1.5e-4 at ×1e-4 on obvhs; before grouping, with shooting patches, 6e-5 and 2e-10, under a bound of 1e-4): the mesh, the patches, the shot order and the sample points are the same at every scale, so only rounding differs. An f32 traversal decides a few grazing samples differently; a patch's pilot can turn that into a refined estimate over its 256 samples, and a group's probe into sixteen receivers taking the shot one by one instead of as one. A broken offset would put whole surfaces in shadow, and another seed alone moves the 95th percentile by 4e-2 at this residual (seed_to_seed_p95)",
            ),
        );
        r.extra.insert("seed_to_seed_p95".into(), noise.p95);
        r.extra.insert("seed_to_seed_mean".into(), noise.mean);
        r.extra.insert("vertices".into(), run.mesh.positions.len() as f64);
        reports.push(r);
    }
    reports.push(wide_range(backend)?);
    Ok(reports)
}

/// A 10⁻³ emitter 1 above a unit card meshed at 0.1, over a 10³ floor of two elements:
/// every receiver sees only the emitter, so L_v = ρ L_e F(v → emitter), exactly.
fn wide_range(backend: Backend) -> Result<CaseReport, String> {
    let mut obj = ObjBuilder::default();
    let h = 0.5e-3;
    obj.object("light").polygon("light", &horizontal_rect(0.5 - h, 0.5 + h, 0.5 - h, 0.5 + h, 1.0, true));
    obj.object("card").polygon("card", &horizontal_rect(0.0, 1.0, 0.0, 1.0, 0.0, false));
    obj.object("floor").polygon("floormat", &horizontal_rect(-500.0, 500.0, -500.0, 500.0, -0.01, false));
    let scene = obj
        .try_scene_with(
            "newmtl light\nKd 0 0 0\nKe 1e6 1e6 1e6\nnewmtl card\nKd 0.5 0.5 0.5\nnewmtl floormat\nKd 0.5 0.5 0.5\n",
            "[meshing.edges]\nlight = 2e-3\ncard = 0.1\nfloor = 2000.0\n",
        )
        .map_err(|e| e.to_string())?;
    // Without contact lines: the card 0.01 above the floor is one, and the floor under
    // it would not see the emitter, which this case's exact answer assumes.
    let run =
        Run::solve(backend, &scene, edges_without_contact(0.1, 0.1), SolverSettings { residual: 0.0, ..settings() })?;
    // Lambert's contour formula cancels catastrophically for a source 1e-6 of the
    // distance across; the differential form A cos θ_v cos θ_e / (π r²) is exact to
    // O((size/r)²) ≤ 1e-6 here.
    let centre = DVec3::new(0.5, 1.0, 0.5);
    let small_source = |p: DVec3| {
        let d = centre - p;
        let r2 = d.length_squared();
        (2.0 * h).powi(2) * d.y * d.y / (r2 * r2 * PI)
    };
    let pairs: Vec<(f64, f64)> = (run.vertices_of(1).start..run.vertices_of(2).end)
        .map(|v| (run.radiance[v][1], 0.5 * 1e6 * small_source(run.mesh.positions[v])))
        .collect();
    let mut r = run.report(
        "scale",
        "elements from 1e-3 to 1e3 of the scene".into(),
        "a 1e-3 shooter, 0.1 receivers and a 1e3 floor element in one scene",
        "ρ L_e A cos θ_v cos θ_e/(π r²), exact to 1e-6 for this source",
        ErrorStats::relative(pairs),
        (1e-5, Bounded::Max, "1e-5 (measured 4e-7): the emitter is far enough from every receiver for the far-field form (form_factor::FAR_FIELD_RATIO), exact to O((d/r)²) < 1e-6, and nothing occludes it"),
    );
    r.extra.insert("elements".into(), run.mesh.elements.len() as f64);
    Ok(r)
}

// ---------------------------------------------------------------------------
// Contact and grazing

/// A receiver touching its shooter, a shooter seen edge-on, a mirror at grazing incidence.
pub fn contact(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let mut reports = Vec::new();
    let faces = unit_cube_faces();
    // Floor (0) lit by the wall x = 0 (2), which it touches along x = 0.
    let mut obj = ObjBuilder::default();
    obj.polygon("floor", &faces[0]).polygon("light", &faces[2]);
    let scene = obj.scene("newmtl floor\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0 0 0\nKe 1 1 1\n");
    let run = Run::solve(backend, &scene, edges(0.125, 0.125), SolverSettings { residual: 0.0, ..settings() })?;
    // The limit from inside the floor: along any direction on the shared edge, along
    // the bisector of the floor's corner at its ends (where it depends on the direction).
    let inward = |p: DVec3| {
        if p.z == 0.0 || p.z == 1.0 {
            DVec3::new(1.0, 0.0, 1.0 - 2.0 * p.z).normalize()
        } else {
            DVec3::X
        }
    };
    let exact = |p: DVec3| 0.5 * point_to_polygon(p + inward(p) * 1e-12, DVec3::Y, &faces[2]);
    let (shared, interior): (Vec<usize>, Vec<usize>) =
        run.vertices_of(0).partition(|&v| run.mesh.positions[v].x == 0.0);
    let (corners, edge): (Vec<usize>, Vec<usize>) =
        shared.iter().partition(|&&v| run.mesh.positions[v].z == 0.0 || run.mesh.positions[v].z == 1.0);
    let pairs =
        |vs: &[usize]| vs.iter().map(|&v| (run.radiance[v][1], exact(run.mesh.positions[v]))).collect::<Vec<_>>();
    let cases: [(&[usize], &str, &str, &str, &str); 3] = [
        (
            &interior,
            "interior vertices",
            "r → 0 next to a shared edge",
            "ρ L_e F(v → wall), contour formula",
            "1e-5 (measured 3e-8): the unoccluded factor is Lambert's contour integral, exact to 1e-6 at any distance (form_factor::FAR_FIELD_RATIO), and nothing occludes, so every visibility sample is clear",
        ),
        (
            &edge,
            "vertices on the shared edge",
            "the limit F → 1/2 at the edge, where the point form factor is 0",
            "the limit from inside the floor, contour formula",
            "1e-5 (the target is 1% on the mean): each vertex is evaluated 1e-7 of the way towards its elements (receivers::LIMIT_OFFSET), where the contour integral is within about that of its limit",
        ),
        (
            &corners,
            "corners of the shared edge",
            "the limit at a corner of the receiver, which depends on the direction of approach",
            "the limit along the bisector of the floor's corner, contour formula",
            "1e-5 (the target is 2%): a corner vertex is moved along the mean direction of its elements, the bisector of the floor's corner here, where the limit is taken",
        ),
    ];
    for (vertices, label, stresses, expected, reason) in cases {
        reports.push(run.report(
            "contact",
            format!("receiver touching the shooter: {label}"),
            stresses,
            expected,
            ErrorStats::relative(pairs(vertices)),
            (1e-5, Bounded::Max, reason),
        ));
    }

    // A wall at x = 1.5 facing −x; the emitter, at height 1, faces down: the wall's
    // vertices at y = 1 see it edge-on (F = 0), those above see its back.
    let light = horizontal_rect(0.0, 1.0, 0.0, 1.0, 1.0, true);
    let wall =
        [DVec3::new(1.5, 0.0, 0.0), DVec3::new(1.5, 0.0, 1.0), DVec3::new(1.5, 2.0, 1.0), DVec3::new(1.5, 2.0, 0.0)];
    let mut obj = ObjBuilder::default();
    obj.polygon("light", &light).polygon("wall", &wall);
    let scene = obj.scene("newmtl light\nKd 0 0 0\nKe 1 1 1\nnewmtl wall\nKd 0.5 0.5 0.5\n");
    let run = Run::solve(backend, &scene, edges(0.125, 0.125), SolverSettings { residual: 0.0, ..settings() })?;
    let pairs: Vec<(f64, f64)> = run
        .vertices_of(1)
        .map(|v| {
            let p = run.mesh.positions[v];
            (run.radiance[v][1], if p.y < 1.0 { 0.5 * point_to_polygon(p, -DVec3::X, &light) } else { 0.0 })
        })
        .collect();
    let mut r = run.report(
        "contact",
        "shooter seen edge-on".into(),
        "receivers in the shooter's plane and behind it",
        "contour formula below the plane, exactly 0 in it and above",
        ErrorStats::relative(pairs.iter().copied().filter(|&(_, e)| e > 1e-3)),
        (1e-5, Bounded::Max, "1e-5 where F > 1e-3 (measured 0): the contour integral is exact and clipped to the wall's horizon; nearer the plane F → 0 and relative errors grow; there the test asserts finiteness, and exact zeros in and above the plane"),
    );
    r.extra.insert("nonzero_where_exact_is_zero".into(), ErrorStats::zero_mismatches(pairs.iter().copied()) as f64);
    r.extra.insert("non_finite_anywhere".into(), ErrorStats::relative(pairs.iter().copied()).non_finite as f64);
    reports.push(r);

    reports.extend(grazing_mirror(backend)?);
    Ok(reports)
}

/// An emitter facing down at height 0.2 over a floor mirror, and a wall 10 away that
/// sees it directly and by way of the mirror at about 88° from the mirror's normal.
fn grazing_mirror(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let rho_s = 0.9;
    let light = horizontal_rect(-0.1, 0.1, 0.4, 0.6, 0.2, true);
    let image: Vec<DVec3> = light.iter().map(|p| DVec3::new(p.x, -p.y, p.z)).collect();
    let wall = [
        DVec3::new(10.0, 0.02, 0.0),
        DVec3::new(10.0, 0.02, 1.0),
        DVec3::new(10.0, 0.18, 1.0),
        DVec3::new(10.0, 0.18, 0.0),
    ];
    let mut obj = ObjBuilder::default();
    obj.object("light").polygon("light", &light);
    obj.object("mirror").polygon("mirror", &horizontal_rect(-0.5, 10.5, -2.0, 3.0, 0.0, false));
    obj.object("wall").polygon("wall", &wall);
    let scene = obj
        .try_scene_with(
            &format!("newmtl light\nKd 0 0 0\nKe 1 1 1\nnewmtl mirror\nillum 3\nKs {rho_s} {rho_s} {rho_s}\nnewmtl wall\nKd 0.5 0.5 0.5\n"),
            "[meshing.edges]\nlight = 0.2\nwall = 0.04\nmirror = 0.1\n",
        )
        .map_err(|e| e.to_string())?;
    let mut reports = Vec::new();
    for (mode, bound) in [
        (MirrorMode::Images, (1e-5, Bounded::Max, "1e-5 (measured 5e-10): the direct and the mirrored term are each the exact contour integral, over the emitter and over its image, and every visibility sample is clear (the image is seen wholly inside the mirror)")),
        (MirrorMode::Flux, (0.2, Bounded::Mean, "20% on the mean (measured 10%, 45% at the worst vertex): one ray per 0.1 mirror patch at 88°, whose beam spreads over wall elements 0.04 tall along a 10 long path; finite and non-negative, with the error stated")),
    ] {
        let run = Run::solve(backend, &scene, edges(0.1, 0.1), SolverSettings { mirrors: mode, residual: 0.0, ..settings() })?;
        let pairs: Vec<(f64, f64)> = run
            .vertices_of(2)
            .map(|v| {
                let p = run.mesh.positions[v];
                let f = point_to_polygon(p, -DVec3::X, &light) + rho_s * point_to_polygon(p, -DVec3::X, &image);
                (run.radiance[v][1], 0.5 * f)
            })
            .collect();
        let mut r = run.report(
            "contact",
            format!("mirror at grazing incidence, {}", mode.name()),
            "a floor mirror seen at 88° from its normal",
            "ρ L_e (F_direct + ρ_s F_image), contour formula",
            ErrorStats::relative(pairs),
            bound,
        );
        if let Some(m) = &run.solution.mirrors {
            r.extra.insert("mirror_power_leaving".into(), m.balance.leaving[1]);
            r.extra.insert("mirror_power_deposited".into(), m.balance.deposited[1]);
        }
        reports.push(r);
    }
    Ok(reports)
}

// ---------------------------------------------------------------------------
// Chains of mirrors

/// Reflects a polygon through the plane z = c.
fn reflect_z(polygon: &[DVec3], c: f64) -> Vec<DVec3> {
    polygon.iter().map(|p| DVec3::new(p.x, p.y, 2.0 * c - p.z)).collect()
}

/// A corridor between two facing mirrors (z = 0 and z = 1, ρ_s = 0.95), a ceiling
/// emitter and the floor, with mirror depth 1 to 64. The floor sees the emitter's
/// images through alternating mirrors, all within the mirrors' extent, so its exact
/// radiance to depth d is ρ L_e Σ_{k ≤ d} ρ_s^k F(v → image), both orders of mirrors.
pub fn chains(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let rho_s: f64 = 0.95;
    let light = horizontal_rect(1.8, 2.2, 0.3, 0.7, 1.0, true);
    let mut obj = ObjBuilder::default();
    obj.object("light").polygon("light", &light);
    obj.object("floor").polygon("floor", &horizontal_rect(0.0, 4.0, 0.0, 1.0, 0.0, false));
    let c = DVec3::new;
    obj.object("near").polygon("mirror", &[c(0., 0., 0.), c(4., 0., 0.), c(4., 1., 0.), c(0., 1., 0.)]);
    obj.object("far").polygon("mirror", &[c(0., 0., 1.), c(0., 1., 1.), c(4., 1., 1.), c(4., 0., 1.)]);
    let scene = obj
        .try_scene_with(
            &format!("newmtl light\nKd 0 0 0\nKe 1 1 1\nnewmtl floor\nKd 0.5 0.5 0.5\nnewmtl mirror\nillum 3\nKs {rho_s} {rho_s} {rho_s}\n"),
            "[meshing.edges]\nlight = 1.0\nfloor = 0.25\nmirror = 0.05\n",
        )
        .map_err(|e| e.to_string())?;
    // Images by depth: [k] holds the polygons after k reflections (two chains).
    let mut images = vec![vec![light.clone()]];
    let (mut a, mut b) = (light.clone(), light.clone());
    for k in 1..=64 {
        // Chain starting at z = 0: planes 0, 1, 0, …; the other: 1, 0, 1, …
        a = reflect_z(&a, if k % 2 == 1 { 0.0 } else { 1.0 });
        b = reflect_z(&b, if k % 2 == 1 { 1.0 } else { 0.0 });
        images.push(vec![a.clone(), b.clone()]);
    }
    let mut reports = Vec::new();
    // The light's shots only: as many as its patches (it holds all the power first).
    let mesh = espelho_scene::Mesh::build(&scene, &edges(0.25, 0.25));
    let light_shots = (0..mesh.patches.len())
        .filter(|&p| mesh.elements[mesh.patches.elements_of(p)[0] as usize].surface == 0)
        .count() as u64;
    for depth in [1u32, 2, 4, 8, 16, 32, 64] {
        for mode in [MirrorMode::Images, MirrorMode::Flux] {
            let run = Run::solve(
                backend,
                &scene,
                edges(0.25, 0.25),
                SolverSettings {
                    mirrors: mode,
                    mirror_depth: depth,
                    residual: 0.0,
                    max_shots: light_shots,
                    ..settings()
                },
            )?;
            let exact = |p: DVec3, depth: usize| -> f64 {
                let mut f = 0.0;
                for (k, polygons) in images.iter().enumerate().take(depth + 1) {
                    for poly in polygons {
                        f += rho_s.powi(k as i32) * point_to_polygon(p, DVec3::Y, poly);
                    }
                }
                0.5 * f
            };
            // Vertices on the mirrors' planes see the images at grazing incidence, where
            // flux's element-sized deposits cannot follow: compare the rest.
            let compared: Vec<usize> = run
                .vertices_of(1)
                .filter(|&v| (0.0..1.0).contains(&run.mesh.positions[v].z) && run.mesh.positions[v].z > 0.0)
                .collect();
            let pairs: Vec<(f64, f64)> =
                compared.iter().map(|&v| (run.radiance[v][1], exact(run.mesh.positions[v], depth as usize))).collect();
            let bound = match mode {
                MirrorMode::Images => (1e-5, Bounded::Max, "1e-5 (measured 1.2e-8): each image's unoccluded factor is the exact contour integral, and every sample of it is seen through the mirrors (the images lie within their extent)"),
                _ => (0.05, Bounded::Mean, "5% on the mean (measured 1.8%): one ray per 0.05 mirror patch, a fifth of the floor elements, whose power lands on the element the ray meets; issue 3's prototype gave about 2% at this ratio"),
            };
            let mut r = run.report(
                "chains",
                format!("facing mirrors, depth {depth}, {}", mode.name()),
                "long chains of reflections and the depth cap",
                "ρ L_e Σ_{k≤depth} ρ_s^k F(v → k-th image), contour formula",
                ErrorStats::relative(pairs),
                bound,
            );
            if let Some(m) = &run.solution.mirrors {
                let leaving = m.balance.leaving[1];
                r.extra.insert(
                    "lost_at_cap_fraction".into(),
                    if leaving > 0.0 { m.balance.lost_at_depth_cap[1] / leaving } else { 0.0 },
                );
                r.extra.insert("paths_at_cap".into(), m.balance.paths_at_depth_cap as f64);
                r.extra.insert("path_imbalance".into(), m.balance.path_imbalance());
            }
            let (full, truncated): (f64, f64) = compared
                .iter()
                .map(|&v| (exact(run.mesh.positions[v], 64), exact(run.mesh.positions[v], depth as usize)))
                .fold((0.0, 0.0), |s, (f, t)| (s.0 + f, s.1 + t));
            r.extra.insert("exact_floor_light_beyond_cap_fraction".into(), 1.0 - truncated / full);
            reports.push(r);
        }
    }
    Ok(reports)
}

// ---------------------------------------------------------------------------
// Dynamic range

/// Four islands 100 apart in one scene, each a unit floor under a 0.2 emitter, with
/// radiances 1e-3, 1, 1e3 and 1e6: every floor vertex gets its own emitter's light and
/// the others' across the gap, ρ L_e,k F(v → emitter k) summed exactly.
pub fn dynamic_range(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let radiances = [1e-3, 1.0, 1e3, 1e6];
    let mut obj = ObjBuilder::default();
    let mut mtl = String::from("newmtl floor\nKd 0.5 0.5 0.5\n");
    let mut lights = Vec::new();
    for (k, l) in radiances.iter().enumerate() {
        let x = 100.0 * k as f64;
        obj.object(&format!("floor{k}")).polygon("floor", &horizontal_rect(x, x + 1.0, 0.0, 1.0, 0.0, false));
        let light = horizontal_rect(x + 0.4, x + 0.6, 0.4, 0.6, 0.5, true);
        obj.object(&format!("light{k}")).polygon(&format!("light{k}"), &light);
        mtl += &format!("newmtl light{k}\nKd 0 0 0\nKe {l:e} {l:e} {l:e}\n");
        lights.push(light);
    }
    let scene = obj.scene(&mtl);
    let mut reports = Vec::new();
    let exact = |p: DVec3| -> f64 {
        lights.iter().zip(radiances).map(|(poly, l)| 0.5 * l * point_to_polygon(p, DVec3::Y, poly)).sum()
    };
    let full = Run::solve(backend, &scene, edges(0.1, 0.1), SolverSettings { residual: 0.0, ..settings() })?;
    let starved = Run::solve(backend, &scene, edges(0.1, 0.1), settings())?;
    for (k, l) in radiances.iter().enumerate() {
        let island = |run: &Run| -> ErrorStats {
            ErrorStats::relative(run.vertices_of(2 * k).map(|v| (run.radiance[v][1], exact(run.mesh.positions[v]))))
        };
        let mut r = full.report(
            "dynamic_range",
            format!("island lit by L_e = {l:e}"),
            "emitters from 1e-3 to 1e6 in one scene, residual 0",
            "Σ_k ρ L_e,k F(v → emitter k), contour formula",
            island(&full),
            (1e-5, Bounded::Max, "1e-5 (measured 2e-8): the contour integral is exact to 1e-6 at any distance, for the island's own emitter and for the others 100 away, and nothing occludes"),
        );
        r.extra.insert("error_at_residual_1e-3_mean".into(), island(&starved).mean);
        r.extra.insert("own_emitter_share".into(), {
            // The island's centre vertex (11 × 11 vertices).
            let v = full.vertices_of(2 * k).start + 60;
            let p = full.mesh.positions[v];
            0.5 * l * point_to_polygon(p, DVec3::Y, &lights[k]) / exact(p)
        });
        reports.push(r);
    }
    Ok(reports)
}

// ---------------------------------------------------------------------------
// Precision

/// f32 against f64 accumulation on the stiff furnaces.
pub fn precision(backend: Backend) -> Result<Vec<CaseReport>, String> {
    let mut reports = Vec::new();
    for (rho, overshoot) in [(0.9, false), (0.99, true), (0.999, true)] {
        let scene = furnace(rho);
        let exact = 1.0 / (1.0 - rho);
        let base = SolverSettings { overshoot, residual: 1e-6, max_shots: 40_000, ..settings() };
        let wide = Run::solve(backend, &scene, edges(FURNACE_EDGE, FURNACE_EDGE), base)?;
        let narrow = Run::solve(
            backend,
            &scene,
            edges(FURNACE_EDGE, FURNACE_EDGE),
            SolverSettings { accumulation: Accumulation::F32, ..base },
        )?;
        let pairs = narrow.radiance.iter().zip(&wide.radiance).map(|(a, b)| (a[1], b[1]));
        let mut r = narrow.report(
            "precision",
            format!("furnace ρ = {rho}, f32 accumulation{}", if overshoot { ", overshooting" } else { "" }),
            "rounding of the accumulated radiosity over thousands of shots",
            "the same run accumulated in f64",
            ErrorStats::relative(pairs),
            (1e-3, Bounded::Max, "0.1%: f32 rounds each of thousands of additions by up to 6e-8, a random walk of about 1e-5 here; a worst case that adds up would reach shots × 6e-8"),
        );
        let against_exact = |run: &Run| ErrorStats::relative(run.radiance.iter().map(|l| (l[1], exact))).mean;
        r.extra.insert("f32_mean_error_vs_exact".into(), against_exact(&narrow));
        r.extra.insert("f64_mean_error_vs_exact".into(), against_exact(&wide));
        r.extra.insert("f32_final_residual".into(), narrow.solution.residual);
        r.extra.insert("f64_final_residual".into(), wide.solution.residual);
        reports.push(r);
    }
    Ok(reports)
}
