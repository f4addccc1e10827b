//! The first pass against exact answers: form factors under a disk and a
//! rectangle, through the real solver, and furnace enclosures.

mod common;

use common::*;
use espelho_radiosity::analytic::{disk_coaxial, parallel_rectangle, point_to_polygon};
use espelho_radiosity::SolverSettings;
use glam::DVec3;
use std::f64::consts::PI;

/// The emitter's radiance and the receiver's per-channel reflectance in the form-factor tests.
const L_E: f64 = 2.0;
const RHO: [f64; 3] = [0.2, 0.5, 0.8];
const SEEDS: u64 = 6;

/// Solves "emitter above a receiver" once per seed and returns, per receiver
/// vertex, each seed's form-factor estimate F = B_v / (ρ_v π L_e) per channel,
/// with the vertex positions.
///
/// The emitter has ρ = 0 and the receiver is planar, so after every emitter
/// element has shot, B_v = ρ_v · π L_e · F(dA_v → emitter) exactly: nothing else
/// moves light. A solver that used the shooter's reflectance (the seed's slip in
/// Eq. 3) would give zero; one that mixed channels would break the per-channel ratio.
fn estimates(
    backend: Backend,
    emitter: &[DVec3],
    receiver: &[DVec3],
    max_edge: f64,
    samples: u32,
) -> (Vec<DVec3>, Vec<Vec<f64>>) {
    let mut obj = ObjBuilder::default();
    obj.polygon("light", emitter).polygon("receiver", receiver);
    let scene = obj.scene(&format!(
        "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl receiver\nKd {} {} {}\n",
        RHO[0], RHO[1], RHO[2]
    ));
    let mut positions = Vec::new();
    let mut per_vertex: Vec<Vec<f64>> = Vec::new();
    for seed in 0..SEEDS {
        let settings = SolverSettings { samples, residual: 0.0, seed, ..Default::default() };
        let (mesh, solution) = solve(backend, &scene, max_edge, settings);
        let receiver_surface = 1;
        let range = mesh.surface_vertices[receiver_surface].clone();
        if seed == 0 {
            positions = range.clone().map(|v| mesh.positions[v as usize]).collect();
            per_vertex = vec![Vec::new(); positions.len()];
        }
        for (i, v) in range.enumerate() {
            let b = solution.vertex_radiosity[v as usize];
            let f: Vec<f64> = (0..3).map(|c| b[c] / (RHO[c] * PI * L_E)).collect();
            // Channels differ only by ρ: the same F in each.
            assert!(
                (f[0] - f[1]).abs() <= 1e-12 * f[1].abs().max(1e-300)
                    && (f[2] - f[1]).abs() <= 1e-12 * f[1].abs().max(1e-300),
                "channels disagree: {f:?}"
            );
            per_vertex[i].push(f[1]);
        }
    }
    (positions, per_vertex)
}

/// The form factor is Lambert's contour integral, exact to 1e-6 at any distance
/// (`form_factor::FAR_FIELD_RATIO`; 1e-10 at these distances), and nothing occludes,
/// so every visibility sample is clear and V = 1. Each vertex is evaluated 1e-7 of
/// the way towards its elements (`LIMIT_OFFSET`), which moves F by less than 1e-7 of
/// itself here: each seed must give the exact answer to 1e-6 (the target),
/// and the seeds must agree to rounding.
fn assert_matches(exact: f64, runs: &[f64], at: DVec3) {
    let (mean, std) = mean_std(runs);
    let tolerance = 1e-6 * exact + 1e-15;
    assert!(
        (mean - exact).abs() <= tolerance,
        "at {at}: F = {mean:.12} ± {std:.2e} over seeds, exact {exact:.12}, tolerance {tolerance:.2e}"
    );
    assert!(std <= 1e-12 * exact.max(1e-12), "at {at}: seed-to-seed spread {std:.2e}: the samples should not matter");
}

#[test]
fn form_factor_under_a_coaxial_disk() {
    each_backend(|backend| {
        let (radius, height) = (1.0, 2.0);
        // A 64-gon stands for the disk; it falls short of the disk's area by
        // 1 − (n/2π) sin(2π/n) = 0.16%, which bounds how far its form factor falls short.
        let sides = 64;
        let deficit = 1.0 - (sides as f64 / (2.0 * PI)) * (2.0 * PI / sides as f64).sin();
        let disk = horizontal_ngon(DVec3::new(0.0, height, 0.0), radius, sides, true);
        let receiver = horizontal_rect(-0.3, 0.3, -0.3, 0.3, 0.0, false);
        let (positions, runs) = estimates(backend, &disk, &receiver, 0.5, 16);
        assert!(positions.len() >= 9);
        for (p, f) in positions.iter().zip(&runs) {
            // Exact for the polygon (Lambert's contour formula) at every vertex...
            assert_matches(point_to_polygon(*p, DVec3::Y, &disk), f, *p);
            // ...and the coaxial disk formula at the centre.
            if p.length() < 1e-12 {
                let (mean, _) = mean_std(f);
                let exact = disk_coaxial(radius, height);
                assert!(
                    mean <= exact && (exact - mean) < exact * deficit,
                    "centre: {mean} vs R²/(h²+R²) = {exact}: the 64-gon must fall short by less than its area deficit {deficit:.2e}"
                );
            }
        }
        assert!(positions.iter().any(|p| p.length() < 1e-12), "a vertex on the axis");
    });
}

#[test]
fn form_factor_under_a_parallel_rectangle_inside_and_outside_its_shadow() {
    each_backend(|backend| {
        let (x0, x1, z0, z1, c) = (-1.0, 2.0, -0.5, 1.0, 1.5);
        let emitter = horizontal_rect(x0, x1, z0, z1, c, true);
        // The receiver reaches well beyond the emitter's shadow on every side.
        let receiver = horizontal_rect(-2.5, 3.5, -2.0, 2.5, 0.0, false);
        let (positions, runs) = estimates(backend, &emitter, &receiver, 0.5, 16);
        let (mut inside, mut outside) = (0, 0);
        for (p, f) in positions.iter().zip(&runs) {
            let exact = parallel_rectangle(p.x, p.z, x0, x1, z0, z1, c);
            if p.x > x0 && p.x < x1 && p.z > z0 && p.z < z1 {
                inside += 1;
            } else {
                outside += 1;
            }
            assert_matches(exact, f, *p);
        }
        assert!(inside >= 4 && outside >= 20, "inside {inside}, outside {outside}");
    });
}

/// A receiver joined from faces that are coplanar only to the rounding of printed
/// coordinates (a fan of 24 triangles whose rim is off the plane by up to 3e-6 of its
/// radius, as a modelled chair's flat cap is) is one planar surface with one normal,
/// and its triangles tilt against that normal by up to 3e-6 rad. A vertex of such a
/// triangle then stands a few millionths *in front of* the triangle's plane as the
/// surface's normal measures it, far beyond the in-plane test's f64 rounding, and
/// sitting on the triangle it took a form factor of one from it: on the Conference
/// Room a chair's red (98% reflectance) grew to 9 times the light's radiance. A flat
/// surface cannot light itself, so after the light has shot, B_v = ρ π L_e F(v →
/// light) at every vertex (nothing else moves light), however often the receiver's
/// elements shoot, element by element or in patches.
#[test]
fn a_surface_flat_to_rounding_does_not_light_itself() {
    each_backend(|backend| {
        let light = horizontal_rect(-0.5, 0.5, -0.5, 0.5, 1.0, true);
        let rim: Vec<DVec3> = horizontal_ngon(DVec3::ZERO, 1.0, 24, false)
            .into_iter()
            .enumerate()
            .map(|(i, p)| p + DVec3::Y * 3e-6 * (7.0 * i as f64).sin())
            .collect();
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &light);
        for i in 0..rim.len() {
            obj.polygon("cap", &[DVec3::ZERO, rim[i], rim[(i + 1) % rim.len()]]);
        }
        let rho = 0.98;
        let scene =
            obj.scene(&format!("newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl cap\nKd {rho} {rho} {rho}\n"));
        for patch_edge in [0.0, 4.0] {
            let settings = SolverSettings { residual: 1e-12, max_shots: 2000, ..Default::default() };
            let (mesh, solution) = solve_with_patches(backend, &scene, 5.0, patch_edge, settings);
            assert_eq!(mesh.surface_vertices.len(), 2, "the fan is one planar surface");
            let mut worst: f64 = 0.0;
            for v in mesh.surface_vertices[1].clone() {
                let p = mesh.positions[v as usize];
                let exact = rho * PI * L_E * point_to_polygon(p, DVec3::Y, &light);
                let b = solution.vertex_radiosity[v as usize][1];
                worst = worst.max((b - exact).abs() / exact);
            }
            // The rim's heights move the exact factor by a few millionths.
            assert!(worst < 1e-4, "patch edge {patch_edge}: a vertex off its exact radiosity by {worst:.3e} of it");
        }
    });
}

/// The inward faces of the unit cube, all of material `w`.
fn furnace(rho: f64, l_e: f64) -> espelho_scene::Scene {
    cube_scene("w", &format!("newmtl w\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n"))
}

/// Furnace: every face emits L_e with reflectance ρ, so L = L_e/(1 − ρ) everywhere.
///
/// Tolerance, derived. With B* = E/(1 − ρ) and the discrete row sums
/// S_v = Σ_j F_vj (1 exactly in the continuum), the converged discrete solution
/// satisfies B_v − B* = ρ Σ_j F_vj (B_j − B*) + ρ (S_v − 1) B*, so
/// |e|∞ ≤ ρ δ / (1 − ρ S_max) with δ = max |S_v − 1|. Stopping at a residual
/// leaves unshot radiosity ΔB_e on the elements; shooting it would raise no vertex
/// by more than ρ max ΔB_e / (1 − ρ S_max), i.e. relatively ρ max ΔB_e (1 − ρ) / (E (1 − ρ S_max)).
/// The row sums are measured with the same solver on the same mesh at ρ = 1e-6
/// (one bounce: B_v = E (1 + ρ S_v) to first order), and must themselves be within
/// 1% of one, or the kernel is wrong.
#[test]
fn furnace_enclosures_give_le_over_one_minus_rho() {
    each_backend(|backend| {
        let (l_e, max_edge) = (1.5, 0.25);
        let probe = 1e-6;
        let (_, row) =
            solve(backend, &furnace(probe, l_e), max_edge, SolverSettings { residual: 1e-9, ..Default::default() });
        let sums: Vec<f64> = row.vertex_radiosity.iter().map(|b| (b[0] / (PI * l_e) - 1.0) / probe).collect();
        let delta = sums.iter().map(|s| (s - 1.0).abs()).fold(0.0, f64::max);
        let s_max = sums.iter().copied().fold(0.0, f64::max);
        // Exact form factors in a closed box: the row sums are one, to within what the
        // probe itself leaves (B = E (1 + ρS) + O(ρ²) reads S to O(ρ) = 1e-6).
        assert!(delta < 1e-5, "form-factor row sums deviate from 1 by up to {delta}");

        // Elements shooting, and patches of 3 × 3 quads (the default size), shot by
        // their nodes (links on, the default) and by their triangles (links off).
        let links = SolverSettings::default().link_memory_mib;
        assert!(links > 0, "links are on by default");
        for (rho, patch_edge, link_memory_mib) in [
            (0.5, 0.0, links),
            (0.9, 0.0, links),
            (0.5, 3.0 * max_edge, links),
            (0.9, 3.0 * max_edge, links),
            (0.5, 3.0 * max_edge, 0),
            (0.9, 3.0 * max_edge, 0),
        ] {
            let settings = SolverSettings { residual: 1e-4, link_memory_mib, ..Default::default() };
            let (mesh, solution) = solve_with_patches(backend, &furnace(rho, l_e), max_edge, patch_edge, settings);
            assert!(patch_edge == 0.0 || mesh.patches.len() * 8 <= mesh.elements.len(), "patches of several elements");
            let (worst, tolerance) = furnace_error(&solution, rho, l_e, delta, s_max);
            eprintln!("furnace rho {rho}, patch edge {patch_edge}, links {link_memory_mib} MiB: worst relative error {worst:.5}, tolerance {tolerance:.5}, row-sum deviation {delta:.5}");
            assert!(
                worst <= tolerance,
                "rho {rho}: worst relative error {worst:.4} > tolerance {tolerance:.4} (row-sum deviation {delta:.4})"
            );
            // The tolerance is meaningful, not vacuous.
            assert!(tolerance < 0.1, "rho {rho}: tolerance {tolerance}");
        }
    });
}

/// A snapshot shows the ambient term as the solution does: after the same shots,
/// `display_radiance_of_snapshot` equals `display_radiance` to rounding (the
/// snapshot's ambient term must count the last shot's gains, which the loop gathers
/// only at the next shot: without them the two differ by ~1e-3 here), and in the
/// furnace, part way through the first sweep, it brings the picture closer to
/// L_e/(1 − ρ) than the radiosity alone.
#[test]
fn snapshots_show_the_ambient_term_as_the_solution_does() {
    each_backend(|backend| {
        let (rho, l_e, max_edge) = (0.5, 1.5, 0.25);
        let scene = furnace(rho, l_e);
        let mesh = espelho_scene::Mesh::build(&scene, &espelho_scene::MeshSettings::elements(max_edge, max_edge));
        let caster = backend.build(&mesh).expect("Embree builds");
        let shots = 40;
        let settings = SolverSettings { max_shots: shots, residual: 0.0, ..Default::default() };
        let solver = espelho_radiosity::Solver::new(&scene, &mesh, settings);
        let mut snapshot = None;
        let solution = solver.solve_observed(caster.as_ref(), &mut |_, _| {}, &[shots], &mut |s| snapshot = Some(s));
        let snapshot = snapshot.expect("a snapshot at the last shot");
        assert_eq!(snapshot.shots, solution.stats.shots);
        let shown = solver.display_radiance_of_snapshot(&snapshot);
        let expected = solver.display_radiance(&solution);
        for (a, b) in shown.iter().zip(&expected) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() <= 1e-12 * b[c].abs(), "snapshot {a:?} against solution {b:?}");
            }
        }
        let exact = l_e / (1.0 - rho);
        let mean_error = |radiance: &[[f64; 3]]| {
            radiance.iter().map(|l| (l[0] / exact - 1.0).abs()).sum::<f64>() / radiance.len() as f64
        };
        let (with, without) = (mean_error(&shown), mean_error(&snapshot.vertex_radiance));
        eprintln!(
            "furnace after {shots} shots: mean relative error {without:.4} alone, {with:.4} with the ambient term"
        );
        assert!(with < 0.5 * without, "the ambient term did not help: {with} against {without}");
    });
}

/// A shadow with an exact answer: a unit emitter at height 1 over a floor, and a black
/// plate at height 1/2 covering x < 1/2. A ray from the floor at x to the emitter at
/// x′ crosses the plate's height at (x + x′)/2, so the floor sees exactly the part
/// x′ > 1 − x of the emitter: a rectangle, whose form factor is Howell's. Nothing else
/// reflects (the emitter and the plate are black), so B_v = ρ_v π L_e F_visible.
///
/// Where a vertex sees the emitter wholly or not at all, every estimate is exact
/// (to the 1e-6 of the exact factor). In the penumbra the visible fraction of the
/// emitter's elements the shadow line crosses is estimated by their samples: the
/// adaptive rule must stay within its measured error of spending every sample
/// everywhere (`--visibility full`) with fewer rays, and both must be close.
#[test]
fn a_penumbra_under_a_plate_against_the_exact_visible_rectangle() {
    use espelho_radiosity::VisibilityMode;
    each_backend(|backend| {
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &horizontal_rect(0.0, 1.0, 0.0, 1.0, 1.0, true))
            .polygon("plate", &horizontal_rect(-2.0, 0.5, -2.0, 3.0, 0.5, false))
            .polygon("floor", &horizontal_rect(-0.5, 1.5, 0.2, 0.8, 0.0, false));
        let scene = obj.scene(&format!(
            "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl plate\nKd 0 0 0\nnewmtl floor\nKd {} {} {}\n",
            RHO[0], RHO[1], RHO[2]
        ));
        let exact = |p: DVec3| {
            let x0 = (1.0 - p.x).max(0.0);
            if x0 >= 1.0 {
                0.0
            } else {
                parallel_rectangle(p.x, p.z, x0, 1.0, 0.0, 1.0, 1.0)
            }
        };
        let mut errors = Vec::new();
        for mode in [VisibilityMode::Full, VisibilityMode::Adaptive] {
            let (mut penumbra, mut count, mut rays) = (0.0, 0, 0);
            for seed in 0..SEEDS {
                let settings = SolverSettings { residual: 0.0, seed, visibility: mode, ..Default::default() };
                let (mesh, solution) = solve(backend, &scene, 0.125, settings);
                rays += solution.stats.visibility_rays;
                for v in mesh.surface_vertices[2].clone() {
                    let p = mesh.positions[v as usize];
                    let f = solution.vertex_radiosity[v as usize][1] / (RHO[1] * PI * L_E);
                    let e = exact(p);
                    // The shadow line on the emitter, x′ = 1 − x, crosses no element: exact.
                    if p.x <= 1e-9 || p.x >= 1.0 - 1e-9 {
                        assert!((f - e).abs() <= 1e-6 * e + 1e-12, "{}: at {p}: {f} against {e}", mode.name());
                    } else {
                        penumbra += (f - e).abs();
                        count += 1;
                    }
                }
            }
            let mean = penumbra / count as f64;
            eprintln!("{}: mean |F − F*| in the penumbra {mean:.5} over {count} vertex runs, {rays} rays", mode.name());
            errors.push((mean, rays));
        }
        let ((full, full_rays), (adaptive, adaptive_rays)) = (errors[0], errors[1]);
        // Sixteen stratified samples over each element the shadow line crosses (measured
        // 1.2e-4 in F ≈ 0.1–0.4); the adaptive rule, whose single rays and agreeing
        // pilots miss some partial elements, measured 2.6 times that with 9 times fewer rays.
        assert!(full < 1e-3, "every sample: mean error {full}");
        assert!(adaptive < 4.0 * full, "adaptive {adaptive} against every sample {full}");
        assert!(adaptive_rays * 2 < full_rays, "adaptive cast {adaptive_rays} rays, every sample {full_rays}");
    });
}

/// A closed box that reflects all light (Kd 1, which real files have): the first pass
/// cannot reach a residual and stops at its shot budget, and the ambient term for
/// display, whose interreflection factor 1/(1 − ρ) is infinite there, stays finite
/// (capped) and above the radiosity shown without it.
#[test]
fn an_all_white_enclosure_stops_at_its_budget_with_a_finite_ambient_term() {
    each_backend(|backend| {
        let (l_e, shots) = (1.0, 60);
        let settings = SolverSettings { max_shots: shots, residual: 1e-3, ambient: true, ..Default::default() };
        let scene = furnace(1.0, l_e);
        let mesh = espelho_scene::Mesh::build(&scene, &espelho_scene::MeshSettings::elements(0.5, 0.5));
        let caster = backend.build(&mesh).expect("Embree builds");
        let solver = espelho_radiosity::Solver::new(&scene, &mesh, settings);
        let solution = solver.solve(caster.as_ref(), &mut |_, _| {});
        assert_eq!(solution.stats.shots, shots);
        assert_eq!(solution.stop, espelho_radiosity::StopReason::ShotBudget);
        assert!(solution.residual > 0.9, "nothing is absorbed: the residual stays near one ({})", solution.residual);
        let shown = solver.display_radiance(&solution);
        let plain = solution.vertex_radiance();
        for (s, p) in shown.iter().zip(&plain) {
            assert!(s[0].is_finite() && s[0] > p[0], "shown {s:?}, without the ambient term {p:?}");
        }
    });
}

/// A UV sphere of radius 1 at the origin (`rings` bands of `sides` faces; triangles at
/// the poles, quads between), wound outwards.
fn uv_sphere_faces(rings: usize, sides: usize) -> Vec<Vec<DVec3>> {
    let point = |i: usize, j: usize| {
        let theta = PI * i as f64 / rings as f64;
        let phi = 2.0 * PI * j as f64 / sides as f64;
        DVec3::new(theta.sin() * phi.cos(), theta.cos(), -theta.sin() * phi.sin())
    };
    let mut faces = Vec::new();
    for i in 0..rings {
        for j in 0..sides {
            let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
            faces.push(match i {
                0 => vec![a, b, c],
                i if i == rings - 1 => vec![a, b, d],
                _ => vec![a, b, c, d],
            });
        }
    }
    faces
}

/// A tessellated sphere under a small distant light: its faces are joined into one
/// smooth surface, so every position of the tessellation is one receiver with the
/// interpolated normal, and B_v = ρ π L_e F(v → light) with F the exact factor of a
/// point of the *true* sphere (radial normal): the cos θ falloff, within what the
/// vertex normal's deviation δ from radial allows, |ΔF| ≤ sin δ · F_top. The bound
/// asserted, 0.01 F_top, is δ = 0.6°; measured 0.0031 F_top (the angle-weighted
/// normals of a UV sphere are radial to 0.2°). Flat-shaded (crease angle 0), every
/// vertex takes one face's normal, off radial by up to half a band (5.6°), and
/// measures 0.089 F_top.
#[test]
fn a_smooth_sphere_under_a_distant_light_follows_the_cosine() {
    let light = horizontal_rect(-1.0, 1.0, -1.0, 1.0, 20.0, true);
    let mut obj = ObjBuilder::default();
    obj.polygon("light", &light);
    for face in uv_sphere_faces(16, 32) {
        obj.polygon("ball", &face);
    }
    let mtl = "newmtl light\nKd 0 0 0\nKe 1 1 1\nnewmtl ball\nKd 0.5 0.5 0.5\n";
    let exact = |p: DVec3| point_to_polygon(p, p.normalize(), &light);
    let f_top = exact(DVec3::Y);
    for (extra, smooth) in [("", true), ("[meshing]\ncrease_angle = 0\n", false)] {
        let scene = obj.try_scene_with(mtl, extra).unwrap();
        assert_eq!(scene.surfaces.len(), if smooth { 2 } else { 1 + 16 * 32 });
        each_backend(|backend| {
            let settings = SolverSettings { residual: 0.0, ..Default::default() };
            let (mesh, solution) = solve(backend, &scene, 10.0, settings);
            let mut worst: f64 = 0.0;
            let mut by_position: std::collections::HashMap<[u64; 3], Vec<f64>> = Default::default();
            for v in 0..mesh.positions.len() {
                let p = mesh.positions[v];
                if !mesh.vertex_diffuse[v] || p.y > 10.0 || p.y < 0.2 {
                    continue; // the light, and vertices near the terminator (the light dips below their horizon)
                }
                let f = solution.vertex_radiosity[v][1] / (0.5 * PI);
                worst = worst.max((f - exact(p)).abs() / f_top);
                by_position.entry(p.to_array().map(f64::to_bits)).or_default().push(f);
            }
            if smooth {
                assert!(worst < 0.01, "{}: worst |F − F_exact| / F_top = {worst:.4}", backend.name());
                assert!(by_position.values().all(|v| v.len() == 1), "a position with two receivers: a seam");
            } else {
                // Facets: each vertex takes one face's normal, off radial by up to half a band.
                assert!(worst > 0.05, "{}: flat shading should be off by the facets' tilt: {worst:.4}", backend.name());
            }
        });
    }
}

/// Furnace in a curved enclosure: the inside of a tessellated sphere, its faces joined
/// into one smooth surface, every face emitting L_e with reflectance ρ, shot by patches
/// of about fifty elements. Any closed enclosure gives L = L_e/(1 − ρ), but here no
/// patch has an outline: a patch's factor is the sum over its triangles, the far ones
/// in the differential form or in quarters, the nearer by six points, and the
/// tree of moments (`moments.rs`) takes far nodes of them by their monopole, dipole
/// and quadrupole (the probe's patches are weighted too, after their first shots).
/// Those are approximations, so the row sums are measured as in the box, and must be
/// within 1e-3 of one: measured 5.2e-4 (3.7e-4 when nodes were taken by the dipole
/// from ten diameters and a uniform patch triangle by triangle), most of it the smooth
/// vertex normals, whose hemispheres reach a little past their own element's plane. The
/// solution at ρ = 0.9 must be within the tolerance they give (measured: worst 1.5e-3
/// against 5.1e-3). With the dipole alone, nodes taken from two thirds of their
/// diameter (a node ratio of 1.5) failed the row sums; with the quadrupole they pass
/// even there (5.7e-4), and the tree's unit tests are what bound it. (Coarser, elements of
/// 0.15 and patches of 0.6, the worst vertex came to 3.49e-3 against 3.58e-3 with the
/// dipole alone, not measured since: the row sums' deficit, ρδ/(1 − ρ), is the bound.)
#[test]
fn a_curved_furnace_gives_le_over_one_minus_rho() {
    let (l_e, max_edge, patch_edge) = (1.5, 0.1, 0.5);
    let scene = |rho: f64| {
        let mut obj = ObjBuilder::default();
        for face in uv_sphere_faces(16, 32) {
            // Wound inwards: the sphere lights its inside.
            obj.polygon("w", &face.iter().rev().copied().collect::<Vec<_>>());
        }
        obj.scene(&format!("newmtl w\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n"))
    };
    assert_eq!(scene(0.5).surfaces.len(), 1, "one smooth surface");
    each_backend(|backend| {
        // By nodes (links on, the default) and by triangles (links off), each with the
        // row sums its own kernel gives.
        for link_memory_mib in [SolverSettings::default().link_memory_mib, 0] {
            let probe = 1e-6;
            let settings = SolverSettings { residual: 1e-9, link_memory_mib, ..Default::default() };
            let (_, row) = solve_with_patches(backend, &scene(probe), max_edge, patch_edge, settings);
            let sums: Vec<f64> = row.vertex_radiosity.iter().map(|b| (b[0] / (PI * l_e) - 1.0) / probe).collect();
            let delta = sums.iter().map(|s| (s - 1.0).abs()).fold(0.0, f64::max);
            let s_max = sums.iter().copied().fold(0.0, f64::max);
            assert!(delta < 1e-3, "row sums deviate from 1 by up to {delta}");
            let rho = 0.9;
            let settings = SolverSettings { residual: 1e-4, link_memory_mib, ..Default::default() };
            let (mesh, solution) = solve_with_patches(backend, &scene(rho), max_edge, patch_edge, settings);
            assert!(mesh.patches.len() * 16 <= mesh.elements.len(), "patches of many elements");
            let (worst, tolerance) = furnace_error(&solution, rho, l_e, delta, s_max);
            eprintln!(
                "{}: curved furnace, links {link_memory_mib} MiB: {} elements, {} patches, {} shots, worst {worst:.2e}, tolerance {tolerance:.2e}, row sums within {delta:.2e}",
                backend.name(),
                mesh.elements.len(),
                mesh.patches.len(),
                solution.stats.shots
            );
            assert!(worst <= tolerance, "worst relative error {worst:.3e} > tolerance {tolerance:.3e}");
            assert!(tolerance < 0.01, "the tolerance is meaningful: {tolerance}");
        }
    });
}

/// Overshooting with patches converges to the furnace's exact answer, as with
/// elements: at residual 1e-6 the mean is off by no more than the residual's share
/// r·ρ/(1 − ρ) twice over (docs/stability.md's bound), with patches of a whole face,
/// of one element and of four quads.
#[test]
fn overshooting_patches_converge_in_the_furnace() {
    each_backend(|backend| {
        let rho = 0.99;
        for (max_edge, patch_edge) in [(0.5, 1.5), (0.5, 0.5), (0.25, 0.75)] {
            let settings = SolverSettings { residual: 1e-6, overshoot: true, max_shots: 40_000, ..Default::default() };
            let (mesh, solution) = solve_with_patches(backend, &furnace(rho, 1.0), max_edge, patch_edge, settings);
            assert!(mesh.patches.len() < mesh.elements.len());
            let exact = 1.0 / (1.0 - rho);
            let radiance = solution.vertex_radiance();
            let mean = radiance.iter().map(|l| l[1] / exact - 1.0).sum::<f64>() / radiance.len() as f64;
            let bound = 2.0 * solution.residual * rho / (1.0 - rho) + 1e-6;
            eprintln!(
                "edge {max_edge}, patch edge {patch_edge}: {} shots, residual {:.1e}, mean error {mean:.1e} (bound {bound:.1e})",
                solution.stats.shots, solution.residual
            );
            assert!(solution.residual <= 1e-6);
            assert!(mean.abs() <= bound, "mean error {mean} > {bound}");
        }
    });
}

/// Stopped by a budget once its light has shot (direct light only), the progressive
/// pass shows the ambient term of what is still unshot, so its walls are about as
/// bright on average as converged and not, as its shots alone would be, a fraction
/// of it; it says why ([`Solver::ambient_shown`]), and a solve that reaches its
/// residual adds nothing. A cube lit from its top, walls of ρ = 0.8: non-uniform
/// light, where a uniform ambient term could show a bias (it stays within 10%).
#[test]
fn stopped_by_a_budget_the_progressive_image_is_right_on_average() {
    use espelho_radiosity::{Solver, StopReason};
    let scene = cube_scene("light", "newmtl w\nKd 0.8 0.8 0.8\nnewmtl light\nKd 0.8 0.8 0.8\nKe 1 1 1\n");
    let mesh = espelho_scene::Mesh::build(&scene, &espelho_scene::MeshSettings::elements(0.2, 0.2));
    assert_eq!(mesh.patches.len(), mesh.elements.len(), "each element its own shooting patch");
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let area = vertex_areas(&mesh);
    let wall = |y: f64| y < 1.0 - 1e-9 && y > 1e-9;
    let walls: Vec<usize> =
        (0..mesh.positions.len()).filter(|&v| mesh.vertex_diffuse[v] && wall(mesh.positions[v].y)).collect();
    let mean = |radiance: &[[f64; 3]]| -> f64 {
        walls.iter().map(|&v| radiance[v][0] * area[v]).sum::<f64>() / walls.iter().map(|&v| area[v]).sum::<f64>()
    };
    let centroid_y =
        |e: usize| mesh.elements[e].vertices.iter().map(|&v| mesh.positions[v as usize].y).sum::<f64>() / 3.0;
    let light_elements = (0..mesh.elements.len()).filter(|&e| centroid_y(e) > 1.0 - 1e-9).count() as u64;
    let run = |settings: SolverSettings| {
        let solver = Solver::new(&scene, &mesh, settings);
        let solution = solver.solve(caster.as_ref(), &mut |_, _| {});
        (
            mean(&solver.shown_radiance(&solution)),
            mean(&solution.vertex_radiance()),
            solver.ambient_shown(&solution),
            solution,
        )
    };
    let (converged, _, why, solution) = run(SolverSettings { residual: 1e-3, ..Default::default() });
    assert_eq!((solution.stop, why), (StopReason::Residual, None));
    let (early, bare, why, solution) = run(SolverSettings { max_shots: light_elements, ..Default::default() });
    assert_eq!(solution.stop, StopReason::ShotBudget);
    assert!(solution.residual > 0.5, "{} unshot: the light has not all shot", solution.residual);
    assert!(why.is_some_and(|w| w.contains("shot budget")));
    assert!((early / converged - 1.0).abs() < 0.1, "stopped early {early}, converged {converged}");
    assert!(bare < 0.5 * converged, "the shots alone: {bare} of {converged}");
}
