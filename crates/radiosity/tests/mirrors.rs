//! Mirrors in the first pass against exact answers (the method of images), the
//! mirror furnace, power balance, chains and degenerate configurations.

mod common;

use common::*;
use espelho_radiosity::analytic::point_to_polygon;
use espelho_radiosity::{MirrorMode, Solution, SolverSettings};
use espelho_scene::{Mesh, MeshSettings, Scene};
use glam::DVec3;
use std::f64::consts::PI;

const L_E: f64 = 1.5;

fn settings(mode: MirrorMode, seed: u64) -> SolverSettings {
    SolverSettings { mirrors: mode, seed, residual: 0.0, ..Default::default() }
}

/// Meshes with separate diffuse and mirror edge lengths, solves, and returns the mesh too.
fn solve_with(
    backend: Backend,
    scene: &Scene,
    max_edge: f64,
    mirror_max_edge: f64,
    s: SolverSettings,
) -> (Mesh, Solution) {
    solve_with_patches(backend, scene, MeshSettings::elements(max_edge, mirror_max_edge), s)
}

/// [`solve_with`] on any mesh settings (shooting patches among them).
fn solve_with_patches(
    backend: Backend,
    scene: &Scene,
    mesh_settings: MeshSettings,
    s: SolverSettings,
) -> (Mesh, Solution) {
    let mesh = Mesh::build(scene, &mesh_settings);
    let caster = backend.build(&mesh).unwrap();
    let solution = espelho_radiosity::Solver::new(scene, &mesh, s).solve(caster.as_ref(), &mut |_, _| {});
    (mesh, solution)
}

/// The exact one-mirror case: a square emitter facing down at height 1 over a
/// large floor mirror (ρ_s = 0.9), and a receiver facing down beside the emitter
/// in its plane, which sees the emitter only by way of the mirror. The exact
/// form factor at a receiver vertex is ρ_s times Lambert's contour formula for the
/// emitter reflected through the floor.
fn one_mirror_scene() -> (Scene, Vec<DVec3>) {
    let emitter = horizontal_rect(-0.5, 0.5, -0.5, 0.5, 1.0, true);
    let receiver = horizontal_rect(1.5, 2.5, -0.5, 0.5, 1.0, true);
    let mirror = horizontal_rect(-3.0, 5.0, -3.0, 3.0, 0.0, false);
    let mut obj = ObjBuilder::default();
    obj.polygon("light", &emitter).polygon("receiver", &receiver).polygon("mirror", &mirror);
    let scene = obj.scene(&format!(
        "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl receiver\nKd 0.5 0.5 0.5\nnewmtl mirror\nillum 3\nKs 0.9 0.9 0.9\n"
    ));
    let image: Vec<DVec3> = emitter.iter().map(|p| DVec3::new(p.x, -p.y, p.z)).collect();
    (scene, image)
}

/// Form factors at the receiver's vertices after the emitter alone has shot
/// (its elements shoot first: they hold all the power), with the vertex positions.
fn receiver_form_factors(
    backend: Backend,
    scene: &Scene,
    mirror_edge: f64,
    mode: MirrorMode,
    seed: u64,
) -> (Vec<DVec3>, Vec<f64>, Solution) {
    receiver_form_factors_from_patches(backend, scene, mirror_edge, 0.0, mode, seed)
}

/// [`receiver_form_factors`] with the emitter shooting in patches of `patch_edge`.
fn receiver_form_factors_from_patches(
    backend: Backend,
    scene: &Scene,
    mirror_edge: f64,
    patch_edge: f64,
    mode: MirrorMode,
    seed: u64,
) -> (Vec<DVec3>, Vec<f64>, Solution) {
    let mesh_settings = MeshSettings { patch_edge, ..MeshSettings::elements(0.25, mirror_edge) };
    let mesh = Mesh::build(scene, &mesh_settings);
    let emitter = mesh.surface_elements[0].clone();
    let emitter_shots =
        (0..mesh.patches.len()).filter(|&p| emitter.contains(&mesh.patches.elements_of(p)[0])).count() as u64;
    let s = SolverSettings { max_shots: emitter_shots, ..settings(mode, seed) };
    let (mesh, solution) = solve_with_patches(backend, scene, mesh_settings, s);
    let range = mesh.surface_vertices[1].clone();
    let positions = range.clone().map(|v| mesh.positions[v as usize]).collect();
    let f = range.map(|v| solution.vertex_radiosity[v as usize][0] / (0.5 * PI * L_E)).collect();
    (positions, f, solution)
}

fn exact_one_mirror(p: DVec3, image: &[DVec3]) -> f64 {
    0.9 * point_to_polygon(p, -DVec3::Y, image)
}

/// `images` against the exact answer, with the tolerance of the direct form
/// factor tests: the disk term's bias (ΔA/(π h²), h = 2 the unfolded height) plus
/// four standard errors over seeds.
#[test]
fn images_matches_the_method_of_images_exactly() {
    each_backend(|backend| {
        let (scene, image) = one_mirror_scene();
        // Elements shooting, and the emitter in four patches of 2 × 2 quads.
        for patch_edge in [0.0, 0.5] {
            let runs: Vec<(Vec<DVec3>, Vec<f64>, Solution)> = (0..4)
                .map(|seed| {
                    receiver_form_factors_from_patches(backend, &scene, 0.5, patch_edge, MirrorMode::Images, seed)
                })
                .collect();
            let positions = &runs[0].0;
            // A delta-area is at most the largest triangle with edges ≤ 0.25, over 16 samples.
            let delta_area = 3f64.sqrt() / 4.0 * 0.25f64.powi(2) / 16.0;
            for (i, p) in positions.iter().enumerate() {
                let estimates: Vec<f64> = runs.iter().map(|r| r.1[i]).collect();
                let (mean, std) = mean_std(&estimates);
                let exact = exact_one_mirror(*p, &image);
                let tolerance = exact * delta_area / (PI * 4.0) + 4.0 * std / 2.0 + 1e-9;
                assert!(
                (mean - exact).abs() <= tolerance,
                "patch edge {patch_edge}, at {p}: images {mean:.6} ± {std:.1e}, exact {exact:.6}, tolerance {tolerance:.1e}"
            );
            }
        }
    });
}

/// Mean relative error of a mode over the receiver's vertices.
fn mean_error(backend: Backend, scene: &Scene, image: &[DVec3], mirror_edge: f64, mode: MirrorMode) -> f64 {
    let (positions, f, _) = receiver_form_factors(backend, scene, mirror_edge, mode, 0);
    positions.iter().zip(&f).map(|(p, f)| (f / exact_one_mirror(*p, image) - 1.0).abs()).sum::<f64>() / f.len() as f64
}

/// `flux` converges to the exact answer as mirror patches shrink; `paper` is measured,
/// and where its mirror apertures bind it is held to them.
/// The receiver's elements are 0.25 across; the mirror edges go from 0.5 to 0.0625.
#[test]
fn flux_converges_as_mirror_patches_shrink_and_paper_is_measured() {
    each_backend(|backend| {
        let (scene, image) = one_mirror_scene();
        let edges = [0.5, 0.25, 0.125, 0.0625];
        let flux: Vec<f64> = edges.iter().map(|&e| mean_error(backend, &scene, &image, e, MirrorMode::Flux)).collect();
        let paper: Vec<f64> =
            edges.iter().map(|&e| mean_error(backend, &scene, &image, e, MirrorMode::Paper)).collect();
        for ((e, f), p) in edges.iter().zip(&flux).zip(&paper) {
            eprintln!("one mirror, mirror edge {e}: mean relative error flux {f:.4}, paper {p:.4}");
        }
        // The tolerance tightens with the mirror edge: the error of the one-ray deposit
        // is aliasing, of the order of (mirror patch size / receiver element size).
        for (e, f) in edges.iter().zip(&flux) {
            assert!(*f <= 0.6 * e / 0.25, "flux at mirror edge {e}: mean error {f}");
        }
        assert!(flux[3] < 0.5 * flux[0], "flux does not converge: {flux:?}");
        assert!(paper.iter().all(|p| p.is_finite()));
        // At the finest mirror edge each patch's solid angle is below the shooter's, and
        // the paper's factor is capped by it (Eq. 10): measured 0.028 on every backend.
        // A trace that forgot the mirrors a path met would leave it uncapped: 2.49.
        assert!(paper[3] < 0.1, "paper at the finest mirror edge: mean error {}", paper[3]);
    });
}

/// The inward faces of the unit cube: five diffuse faces emitting L_e with
/// reflectance ρ, the top an ideal mirror (ρ_s = 1).
fn mirror_furnace(rho: f64) -> Scene {
    cube_scene(
        "mirror",
        &format!("newmtl w\nKd {rho} {rho} {rho}\nKe {L_E} {L_E} {L_E}\nnewmtl mirror\nillum 3\nKs 1 1 1\n"),
    )
}

/// The mirror furnace: the extended form factors still sum to one, so every diffuse
/// vertex has L = L_e/(1 − ρ). Tolerance as in the diffuse furnace: ρδ/(1 − ρS_max)
/// plus the residual's share, with δ the measured deviation of the row sums (mirror
/// paths included) from one, probed at ρ = 1e-6.
#[test]
fn mirror_furnace_gives_le_over_one_minus_rho() {
    each_backend(|backend| {
        let (max_edge, mirror_edge) = (0.25, 0.0625);
        let modes = [MirrorMode::Images, MirrorMode::Flux, MirrorMode::Paper];
        // Elements shooting, and patches of 3 × 3 quads (the default size).
        for (mode, patch_edge) in modes.iter().flat_map(|&m| [(m, 0.0), (m, 3.0 * max_edge)]) {
            let probe = 1e-6;
            let mesh_settings = MeshSettings { patch_edge, ..MeshSettings::elements(max_edge, mirror_edge) };
            let s = SolverSettings { residual: 1e-9, ..settings(mode, 0) };
            let (mesh, row) = solve_with_patches(backend, &mirror_furnace(probe), mesh_settings, s);
            let diffuse: Vec<usize> =
                [0, 2, 3, 4, 5].iter().flat_map(|&s| mesh.surface_vertices[s].clone().map(|v| v as usize)).collect();
            let sums: Vec<f64> =
                diffuse.iter().map(|&v| (row.vertex_radiosity[v][0] / (PI * L_E) - 1.0) / probe).collect();
            let delta = sums.iter().map(|s| (s - 1.0).abs()).fold(0.0, f64::max);
            let mean_delta = sums.iter().map(|s| (s - 1.0).abs()).sum::<f64>() / sums.len() as f64;
            let s_max = sums.iter().copied().fold(0.0, f64::max);
            let rho = 0.5;
            let s = SolverSettings { residual: 1e-4, ..settings(mode, 0) };
            let (_, solution) = solve_with_patches(backend, &mirror_furnace(rho), mesh_settings, s);
            let exact = L_E / (1.0 - rho);
            let worst =
                diffuse.iter().map(|&v| (solution.vertex_radiosity[v][0] / PI / exact - 1.0).abs()).fold(0.0, f64::max);
            let max_unshot = solution.element_unshot.iter().map(|b| b[0]).fold(0.0, f64::max);
            let tolerance = furnace_tolerance(rho, delta, s_max, max_unshot, PI * L_E);
            eprintln!(
                "mirror furnace, {}, patch edge {patch_edge}: row sums off by up to {delta:.4} (mean {mean_delta:.4}); rho {rho}: worst error {worst:.4}, tolerance {tolerance:.4}",
                mode.name()
            );
            if mode != MirrorMode::Paper {
                assert!(worst <= tolerance, "{}: worst {worst} > tolerance {tolerance}", mode.name());
                // `images` is exact here (measured 0 to print precision). `flux` measured
                // 1.9%: its deposits are element means, which beside the direct light's
                // point-exact limits leave the vertices where the walls meet the mirror
                // up to 12% off (0.8% when the direct part was an element mean too).
                assert!(mean_delta < 0.02, "{}: mean row-sum deviation {mean_delta}", mode.name());
            }
        }
    });
}

#[test]
fn power_through_mirrors_balances() {
    each_backend(|backend| {
        let (scene, _) = one_mirror_scene();
        for mode in [MirrorMode::Flux, MirrorMode::Paper, MirrorMode::Images] {
            let (_, _, solution) = receiver_form_factors(backend, &scene, 0.125, mode, 0);
            let b = solution.mirrors.expect("mirror transport ran").balance;
            assert!(b.paths > 0 && b.leaving[0] > 0.0);
            assert!(b.path_imbalance() < 1e-12, "{}: path imbalance {}", mode.name(), b.path_imbalance());
            eprintln!(
                "{}: leaving {:.5}, arrived {:.5}, absorbed {:.5}, escaped {:.5}; deposited {:.5} vs reflected {:.5} (imbalance {:.4})",
                mode.name(),
                b.leaving[0],
                b.arrived[0],
                b.absorbed_by_mirrors[0],
                b.escaped[0],
                b.deposited[0],
                b.reflected_by_receivers[0],
                b.deposit_imbalance()
            );
            if mode == MirrorMode::Flux {
                assert!(
                    b.deposit_imbalance() < 1e-12,
                    "flux deposits {} of {}",
                    b.deposited[0],
                    b.reflected_by_receivers[0]
                );
            }
            // ρ_s = 0.9: a tenth of what meets the mirror is absorbed there.
            let met = b.leaving[0];
            assert!((b.absorbed_by_mirrors[0] - 0.1 * met).abs() < 1e-12 * met);
        }
    });
}

/// Two mirrors in sequence: floor mirror A (y = 0, up), then ceiling mirror B
/// (y = 2, down) to the right; a receiver facing up at y = 1 sees the emitter
/// only by way of A then B. The exact answer is ρ_A ρ_B times the form factor of
/// the emitter's image through A and then B (at y = 5, facing down).
#[test]
fn two_mirrors_in_sequence_match_the_image_of_an_image() {
    each_backend(|backend| {
        let emitter = horizontal_rect(-0.5, 0.5, -0.5, 0.5, 1.0, true);
        let receiver = horizontal_rect(5.0, 6.0, -0.5, 0.5, 1.0, false);
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &emitter)
            .polygon("receiver", &receiver)
            .polygon("a", &horizontal_rect(-2.0, 2.0, -3.0, 3.0, 0.0, false))
            .polygon("b", &horizontal_rect(2.0, 6.5, -3.0, 3.0, 2.0, true));
        let scene = obj.scene(&format!(
            "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl receiver\nKd 0.5 0.5 0.5\n\
             newmtl a\nillum 3\nKs 0.9 0.9 0.9\nnewmtl b\nillum 3\nKs 0.8 0.8 0.8\n"
        ));
        let image: Vec<DVec3> = emitter.iter().map(|p| DVec3::new(p.x, 5.0, p.z)).collect();
        let mesh = Mesh::build(&scene, &MeshSettings::elements(0.25, 0.125));
        let shots = mesh.surface_elements[0].len() as u64;
        let range = mesh.surface_vertices[1].clone();
        for mode in [MirrorMode::Images, MirrorMode::Flux, MirrorMode::Paper] {
            let runs: Vec<Vec<f64>> = (0..4)
                .map(|seed| {
                    let s = SolverSettings { max_shots: shots, ..settings(mode, seed) };
                    let (_, solution) = solve_with(backend, &scene, 0.25, 0.125, s);
                    range.clone().map(|v| solution.vertex_radiosity[v as usize][0] / (0.5 * PI * L_E)).collect()
                })
                .collect();
            let mut total_error = 0.0;
            for (i, v) in range.clone().enumerate() {
                let p = mesh.positions[v as usize];
                let exact = 0.9 * 0.8 * point_to_polygon(p, DVec3::Y, &image);
                let (mean, std) = mean_std(&runs.iter().map(|r| r[i]).collect::<Vec<_>>());
                total_error += (mean / exact - 1.0).abs();
                if mode == MirrorMode::Images {
                    let delta_area = 3f64.sqrt() / 4.0 * 0.25f64.powi(2) / 16.0;
                    let tolerance = exact * delta_area / (PI * 16.0) + 4.0 * std / 2.0 + 1e-9;
                    assert!((mean - exact).abs() <= tolerance, "at {p}: {mean} vs {exact} (tolerance {tolerance})");
                }
            }
            let mean_error = total_error / range.len() as f64;
            eprintln!("two mirrors, {}: mean relative error {mean_error:.4}", mode.name());
            if mode == MirrorMode::Flux {
                assert!(mean_error < 0.25, "flux through two mirrors: mean error {mean_error}");
            }
        }
    });
}

/// Two facing parallel mirrors with the emitter between them: paths bounce until
/// the depth cap, whose loss is reported and shrinks as the cap rises (ρ_s = 0.9).
#[test]
fn facing_mirrors_stop_at_the_depth_cap_and_report_the_loss() {
    each_backend(|backend| {
        let c = DVec3::new;
        let mut obj = ObjBuilder::default();
        // Mirrors at x = ±1, facing each other; the emitter faces +x from x = 0.
        obj.polygon("m", &[c(-1., -20., -20.), c(-1., 20., -20.), c(-1., 20., 20.), c(-1., -20., 20.)]);
        obj.polygon("m", &[c(1., -20., -20.), c(1., -20., 20.), c(1., 20., 20.), c(1., 20., -20.)]);
        obj.polygon("light", &[c(0., -0.1, -0.1), c(0., -0.1, 0.1), c(0., 0.1, 0.1), c(0., 0.1, -0.1)]);
        let scene =
            obj.scene(&format!("newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl m\nillum 3\nKs 0.9 0.9 0.9\n"));
        let mut lost = Vec::new();
        for depth in [2, 8] {
            for mode in [MirrorMode::Flux, MirrorMode::Paper] {
                let s = SolverSettings { mirror_depth: depth, ..settings(mode, 0) };
                let (_, solution) = solve_with(backend, &scene, 10.0, 4.0, s);
                let b = solution.mirrors.unwrap().balance;
                assert!(b.paths_at_depth_cap > 0, "{}: no path met the cap at depth {depth}", mode.name());
                assert!(b.lost_at_depth_cap[0] > 0.0);
                assert!(b.path_imbalance() < 1e-12, "path imbalance {}", b.path_imbalance());
                if mode == MirrorMode::Flux {
                    lost.push(b.lost_at_depth_cap[0]);
                }
            }
        }
        assert!(lost[1] < lost[0], "a deeper cap loses less: {lost:?}");
    });
}

/// A mirror seen edge-on by the shooter and a mirror standing on the receiver:
/// every mode gives finite, non-negative radiosity.
#[test]
fn edge_on_and_touching_mirrors_give_finite_non_negative_results() {
    each_backend(|backend| {
        let c = DVec3::new;
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &horizontal_rect(-0.5, 0.5, -0.5, 0.5, 2.0, true));
        obj.polygon("floor", &horizontal_rect(-3.0, 3.0, -3.0, 3.0, 0.0, false));
        // Standing on the floor, facing -x.
        obj.polygon("m", &[c(1., 0., -1.), c(1., 0., 1.), c(1., 1.5, 1.), c(1., 1.5, -1.)]);
        // In the plane x = 0 of the emitter's centre: seen edge-on.
        obj.polygon("m", &[c(0., 0.5, 1.), c(0., 0.5, 2.), c(0., 1.5, 2.), c(0., 1.5, 1.)]);
        let scene = obj.scene(&format!(
            "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl floor\nKd 0.7 0.7 0.7\nnewmtl m\nillum 5\nKs 1 1 1\n"
        ));
        for mode in MirrorMode::ALL {
            let (_, solution) =
                solve_with(backend, &scene, 0.4, 0.2, SolverSettings { residual: 1e-3, ..settings(mode, 0) });
            for b in &solution.vertex_radiosity {
                assert!(b.iter().all(|x| x.is_finite() && *x >= 0.0), "{}: {b:?}", mode.name());
            }
        }
    });
}

/// A concave mirror (the inside of a tessellated hemisphere, 8 × 32 facets, each its
/// own aperture) over a diffuse floor: its facets face one another, so chains of two
/// number up to 256 × 255, far past `MAX_CHAINS_PER_SHOT`. `images` then follows each
/// shot to depth 1 only and says so; `flux`, whose paths do not multiply, is never cut.
#[test]
fn images_caps_the_chains_of_a_curved_mirror_and_reports_it() {
    let (rings, sides) = (8, 32);
    let point = |i: usize, j: usize| {
        let theta = std::f64::consts::FRAC_PI_2 * i as f64 / rings as f64;
        let phi = std::f64::consts::TAU * j as f64 / sides as f64;
        DVec3::new(theta.sin() * phi.cos(), 0.2 + theta.cos(), -theta.sin() * phi.sin()) * 2.0
    };
    let mut obj = ObjBuilder::default();
    for i in 0..rings {
        for j in 0..sides {
            let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
            // Wound to face inwards (towards the centre).
            if i == 0 {
                obj.polygon("chrome", &[a, c, b]);
            } else {
                obj.polygon("chrome", &[a, d, c, b]);
            }
        }
    }
    obj.polygon("floor", &horizontal_rect(-1.0, 1.0, -1.0, 1.0, 0.0, false));
    obj.polygon("light", &horizontal_rect(-0.1, 0.1, -0.1, 0.1, 1.0, true));
    let scene = obj.scene(
        "newmtl chrome\nillum 3\nKs 0.9 0.9 0.9\nnewmtl floor\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0 0 0\nKe 10 10 10\n",
    );
    assert!(scene.surfaces.len() > rings * sides, "every facet its own mirror surface");
    each_backend(|backend| {
        for (mode, cut) in [(MirrorMode::Images, true), (MirrorMode::Flux, false)] {
            let settings =
                SolverSettings { mirrors: mode, mirror_depth: 2, max_shots: 3, residual: 0.0, ..Default::default() };
            let (_, solution) = solve(backend, &scene, 1.0, settings);
            let m = solution.mirrors.expect("mirror transport ran");
            assert_eq!(m.depth_limited_shots > 0, cut, "{}: {} shots cut", mode.name(), m.depth_limited_shots);
            assert_eq!(m.least_depth, cut.then_some(1), "{}", mode.name());
        }
    });
}
