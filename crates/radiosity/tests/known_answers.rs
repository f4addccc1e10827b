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
/// with the vertex positions and the largest delta-area of the emitter.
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
) -> (Vec<DVec3>, Vec<Vec<f64>>, f64) {
    let mut obj = ObjBuilder::default();
    obj.polygon("light", emitter).polygon("receiver", receiver);
    let scene = obj.scene(&format!(
        "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl receiver\nKd {} {} {}\n",
        RHO[0], RHO[1], RHO[2]
    ));
    let mut positions = Vec::new();
    let mut per_vertex: Vec<Vec<f64>> = Vec::new();
    let mut max_delta_area: f64 = 0.0;
    for seed in 0..SEEDS {
        let settings = SolverSettings { samples, residual: 0.0, seed, ..Default::default() };
        let (mesh, solution) = solve(backend, &scene, max_edge, settings);
        let receiver_surface = 1;
        let range = mesh.surface_vertices[receiver_surface].clone();
        for e in &mesh.elements {
            if e.surface == 0 {
                max_delta_area = max_delta_area.max(e.area / samples as f64);
            }
        }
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
    (positions, per_vertex, max_delta_area)
}

/// The estimator is jittered stratified sampling of ∫ cos θ₁ cos θ₂ /(π r²) dA, which
/// is unbiased, except for the disk term's `+ ΔA` in the denominator: each term is
/// low by the factor πr²/(πr² + ΔA), so the relative bias is at most ΔA/(π h²)
/// when every sample is at least `h` away. The noise is measured over seeds:
/// the mean of `SEEDS` runs must lie within 4 standard errors (plus the bias) of the exact answer.
fn assert_matches(exact: f64, runs: &[f64], h_min: f64, max_delta_area: f64, at: DVec3) {
    let (mean, std) = mean_std(runs);
    let bias = exact * max_delta_area / (PI * h_min * h_min);
    let tolerance = bias + 4.0 * std / (runs.len() as f64).sqrt() + 1e-12;
    assert!(
        (mean - exact).abs() <= tolerance,
        "at {at}: F = {mean:.6} ± {std:.2e} over seeds, exact {exact:.6}, tolerance {tolerance:.2e}"
    );
    // And the noise itself is small: stratification works.
    assert!(std <= 0.01 * exact.max(1e-3), "at {at}: seed-to-seed spread {std:.2e} is not small");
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
        let (positions, runs, max_delta_area) = estimates(backend, &disk, &receiver, 0.5, 16);
        assert!(positions.len() >= 9);
        for (p, f) in positions.iter().zip(&runs) {
            // Exact for the polygon (Lambert's contour formula) at every vertex...
            assert_matches(point_to_polygon(*p, DVec3::Y, &disk), f, height, max_delta_area, *p);
            // ...and the coaxial disk formula at the centre.
            if p.length() < 1e-12 {
                let (mean, std) = mean_std(f);
                let exact = disk_coaxial(radius, height);
                let tolerance =
                    exact * (deficit + max_delta_area / (PI * height * height)) + 4.0 * std / (f.len() as f64).sqrt();
                assert!(
                    (mean - exact).abs() < tolerance,
                    "centre: {mean} vs R²/(h²+R²) = {exact}, tolerance {tolerance:.2e}"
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
        let (positions, runs, max_delta_area) = estimates(backend, &emitter, &receiver, 0.5, 16);
        let (mut inside, mut outside) = (0, 0);
        for (p, f) in positions.iter().zip(&runs) {
            let exact = parallel_rectangle(p.x, p.z, x0, x1, z0, z1, c);
            if p.x > x0 && p.x < x1 && p.z > z0 && p.z < z1 {
                inside += 1;
            } else {
                outside += 1;
            }
            assert_matches(exact, f, c, max_delta_area, *p);
        }
        assert!(inside >= 4 && outside >= 20, "inside {inside}, outside {outside}");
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
        assert!(delta < 0.01, "form-factor row sums deviate from 1 by up to {delta}");

        for rho in [0.5, 0.9] {
            let (_, solution) =
                solve(backend, &furnace(rho, l_e), max_edge, SolverSettings { residual: 1e-4, ..Default::default() });
            let e = PI * l_e;
            let max_unshot = solution.element_unshot.iter().map(|b| b[0]).fold(0.0, f64::max);
            let tolerance = furnace_tolerance(rho, delta, s_max, max_unshot, e);
            let exact = l_e / (1.0 - rho);
            let worst = solution.vertex_radiance().iter().map(|l| (l[0] / exact - 1.0).abs()).fold(0.0, f64::max);
            eprintln!("furnace rho {rho}: worst relative error {worst:.5}, tolerance {tolerance:.5}, row-sum deviation {delta:.5}");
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
        let mesh =
            espelho_scene::Mesh::build(&scene, &espelho_scene::MeshSettings { max_edge, mirror_max_edge: max_edge });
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
