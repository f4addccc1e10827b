//! Links (docs/method.md, "Links"): a patch's later shots reused from its first,
//! against the furnace's exact answer and against the same shots made afresh.

mod common;

use common::*;
use espelho_radiosity::SolverSettings;
use std::f64::consts::PI;

/// The inward faces of the unit cube, all of reflectance `rho`, emitting `l_e`.
fn furnace(rho: f64, l_e: f64) -> espelho_scene::Scene {
    cube_scene("w", &format!("newmtl w\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n"))
}

/// Elements of an eighth of a side and patches of up to 64 of them: nodes of four
/// triangles, so that a node's mean is not an element's own radiosity.
const MAX_EDGE: f64 = 0.125;
const PATCH_EDGE: f64 = 1.0;

/// A furnace shot through links converges to L_e/(1 − ρ) within the bound of
/// `furnace_tolerance` (known_answers.rs): made and reused shots take one kernel, whose
/// row sums are the exact factors'. A link that kept its first shot's distribution of
/// radiosity over the patch for the later shots instead (the first build of links)
/// put this furnace 3.9% off at ρ = 0.5.
#[test]
fn a_furnace_shot_through_links_gives_le_over_one_minus_rho() {
    each_backend(|backend| {
        let l_e = 1.5;
        let probe = 1e-6;
        let settings = SolverSettings { residual: 1e-9, link_memory_mib: 2048, ..Default::default() };
        let (_, row) = solve_with_patches(backend, &furnace(probe, l_e), MAX_EDGE, PATCH_EDGE, settings);
        let sums: Vec<f64> = row.vertex_radiosity.iter().map(|b| (b[0] / (PI * l_e) - 1.0) / probe).collect();
        let delta = sums.iter().map(|s| (s - 1.0).abs()).fold(0.0, f64::max);
        let s_max = sums.iter().copied().fold(0.0, f64::max);
        assert!(delta < 1e-5, "row sums deviate from 1 by up to {delta}");
        for rho in [0.5, 0.9] {
            let settings = SolverSettings { residual: 1e-4, link_memory_mib: 2048, ..Default::default() };
            let (mesh, solution) = solve_with_patches(backend, &furnace(rho, l_e), MAX_EDGE, PATCH_EDGE, settings);
            assert!(mesh.patches.len() * 32 <= mesh.elements.len(), "patches of many elements");
            let links = solution.stats.links;
            // Measured: 196 of 226 shots reused at ρ = 0.5, 660 of 1 340 at ρ = 0.9.
            assert!(links.reused * 3 >= solution.stats.shots, "shots reused through links: {links:?}");
            let (worst, tolerance) = furnace_error(&solution, rho, l_e, delta, s_max);
            eprintln!(
                "{}: rho {rho}: {} shots, {} reused, worst {worst:.2e}, tolerance {tolerance:.2e}",
                backend.name(),
                solution.stats.shots,
                links.reused
            );
            assert!(worst <= tolerance, "rho {rho}: worst relative error {worst:.3e} > tolerance {tolerance:.3e}");
            assert!(tolerance < 1e-3, "the tolerance is meaningful: {tolerance}");
        }
    });
}

/// Where every ray is clear (inside a convex furnace) and every factor exact (no
/// grouping), a shot reused through links is the shot made again: the same solve with
/// `link_reuse = 0`, which makes every shot, agrees to the f32 rounding links keep
/// their factors in.
#[test]
fn a_shot_reused_through_links_is_the_shot_made_again() {
    each_backend(|backend| {
        let scene = furnace(0.8, 1.0);
        let settings =
            SolverSettings { residual: 1e-5, group_tolerance: 0.0, link_memory_mib: 2048, ..Default::default() };
        let (mesh, reused) = solve_with_patches(backend, &scene, MAX_EDGE, PATCH_EDGE, settings);
        let made_settings = SolverSettings { link_reuse: 0.0, ..settings };
        let (_, made) = solve_with_patches(backend, &scene, MAX_EDGE, PATCH_EDGE, made_settings);
        assert!(reused.stats.links.reused * 3 >= reused.stats.shots, "{:?}", reused.stats.links);
        assert_eq!(made.stats.links.reused, 0);
        let difference = relative_difference(&reused, &made, &mesh);
        let worst = (reused.vertex_radiosity.iter().zip(&made.vertex_radiosity))
            .filter(|(_, b)| b[0] > 0.0)
            .map(|(a, b)| (a[0] / b[0] - 1.0).abs())
            .fold(0.0, f64::max);
        eprintln!("{}: reused against made: mean {difference:.2e}, worst vertex {worst:.2e}", backend.name());
        // Measured: 9.6e-9 (the links' f32 factors).
        assert!(worst < 1e-6, "a vertex differs by {worst:.2e}");
        // Not vacuous: the solve is not at its exact answer to this precision.
        let off = made.vertex_radiance().iter().map(|l| (l[0] / 5.0 - 1.0).abs()).fold(0.0, f64::max);
        assert!(off > 10.0 * worst, "the furnace is {off:.2e} from exact");
    });
}
