//! Stochastic shots (docs/method.md, "Stochastic tail"): faint shots by rays left
//! where they land, against a closed box's exact power balance and the same box shot
//! without rays, their noise against the number of rays, and their bits against the
//! thread count.

mod common;

use common::*;
use espelho_radiosity::{Solution, SolverSettings};
use espelho_scene::Mesh;
use std::f64::consts::PI;

/// The inward faces of the unit cube, all of reflectance `rho`, the top one emitting
/// `l_e`: its patches' first shots are direct light, made, and the rest are by rays.
fn lit_box(rho: f64, l_e: f64) -> espelho_scene::Scene {
    cube_scene("t", &format!("newmtl w\nKd {rho} {rho} {rho}\nnewmtl t\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n"))
}

const MAX_EDGE: f64 = 0.125;
const PATCH_EDGE: f64 = 0.5;

/// Every shot but the emitters' first by rays, `rays` for a shot of the whole emitted power.
fn settings(rays: u64, residual: f64) -> SolverSettings {
    SolverSettings {
        residual,
        link_memory_mib: 2048,
        stochastic_below: 1.0,
        stochastic_rays: rays,
        ..Default::default()
    }
}

/// Σ A_v B_v over the vertices, and the unshot power Σ A_e ΔB_e over the elements (first channel).
fn powers(mesh: &Mesh, solution: &Solution) -> (f64, f64) {
    let held = vertex_areas(mesh).iter().zip(&solution.vertex_radiosity).map(|(a, b)| a * b[0]).sum();
    let unshot = mesh.elements.iter().zip(&solution.element_unshot).map(|(e, b)| e.area * b[0]).sum();
    (held, unshot)
}

/// The area-weighted root mean square of |B/B_ref − 1| over the vertices (first channel).
fn rms_difference(mesh: &Mesh, solution: &Solution, reference: &Solution) -> f64 {
    let areas = vertex_areas(mesh);
    let total: f64 = areas.iter().sum();
    let pairs = solution.vertex_radiosity.iter().zip(&reference.vertex_radiosity);
    let sum: f64 = areas.iter().zip(pairs).map(|(a, (b, r))| a * (b[0] / r[0] - 1.0).powi(2)).sum();
    (sum / total).sqrt()
}

/// In a closed box every ray of a stochastic shot lands on a front face, so each shot
/// adds ρ times its power to what the vertices hold: Σ A_v B_v plus what the unshot
/// power Σ A_e ΔB_e will still add, ρ/(1 − ρ) of it, is E A_top/(1 − ρ) to the
/// rounding of the sums and the exact factors of the light's first shots (their row
/// sums). The vertices themselves differ from the same box shot without rays (to
/// residual 1e-7) by noise, which falls as the square root of the rays: four times
/// the rays, half the difference, where a bias would stay.
#[test]
fn a_closed_box_shot_by_rays_keeps_its_power_and_its_noise_falls_with_the_rays() {
    each_backend(|backend| {
        let (rho, l_e) = (0.5, 1.5);
        let scene = lit_box(rho, l_e);
        let exact_settings = SolverSettings { stochastic_below: 0.0, ..settings(1, 1e-7) };
        let (mesh, reference) = solve_with_patches(backend, &scene, MAX_EDGE, PATCH_EDGE, exact_settings);
        let balance_of = |mesh: &Mesh, solution: &Solution| {
            let (held, unshot) = powers(mesh, solution);
            (held + rho / (1.0 - rho) * unshot) / (PI * l_e / (1.0 - rho)) - 1.0
        };
        let exact_balance = balance_of(&mesh, &reference);
        eprintln!("exact shots: balance {exact_balance:.2e}");
        let mut differences = Vec::new();
        for rays in [8_192, 32_768, 131_072] {
            let (mesh, solution) = solve_with_patches(backend, &scene, MAX_EDGE, PATCH_EDGE, settings(rays, 1e-4));
            let stochastic = solution.stats.stochastic;
            let shots = solution.stats.shots;
            assert!(stochastic.shots * 2 >= shots, "shots by rays: {stochastic:?} of {shots}");
            let balance = balance_of(&mesh, &solution);
            let difference = rms_difference(&mesh, &solution, &reference);
            eprintln!(
                "{}: {rays} rays: {shots} shots, {} by {} rays; power balance {balance:.2e}, rms against exact shots {difference:.3e}",
                backend.name(),
                stochastic.shots,
                stochastic.rays
            );
            assert!(balance.abs() < 1e-4, "{rays} rays: the power balance is off by {balance:.2e}");
            differences.push(difference);
        }
        for pair in differences.windows(2) {
            let ratio = pair[0] / pair[1];
            // 1/√N: a ratio of 2 for four times the rays.
            assert!(
                (1.5..2.7).contains(&ratio),
                "four times the rays took the difference from {:.3e} to {:.3e}",
                pair[0],
                pair[1]
            );
        }
    });
}

/// The same scene, settings and seed give the same stochastic shots whatever the
/// thread count: each ray's stream is its own and the gains are added in ray order.
#[test]
fn stochastic_shots_are_the_same_on_one_thread_and_two() {
    let backend = *Backend::ALL.first().expect("a backend");
    let scene = lit_box(0.7, 1.0);
    let solve = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| solve_with_patches(backend, &scene, MAX_EDGE, PATCH_EDGE, settings(8_192, 1e-3)).1)
    };
    let (one, two) = (solve(1), solve(2));
    assert!(one.stats.stochastic.shots > 0);
    assert_eq!(one.stats.shots, two.stats.shots);
    assert!(one.vertex_radiosity == two.vertex_radiosity, "the radiosities differ between one thread and two");
}
