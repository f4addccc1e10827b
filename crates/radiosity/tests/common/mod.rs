//! Scenes built in memory for the known-answer tests.
#![allow(dead_code)]

use espelho_radiosity::{Solution, Solver, SolverSettings};
pub use espelho_raycast::{each_backend, Backend};
use espelho_scene::{Mesh, MeshSettings, Scene};
use glam::DVec3;

#[allow(unused_imports)]
pub use espelho_scene::builder::{horizontal_rect, unit_cube_faces, ObjBuilder};

/// Meshes and solves a scene with `backend` (tests run over every backend with
/// [`espelho_raycast::each_backend`]).
pub fn solve(backend: Backend, scene: &Scene, max_edge: f64, settings: SolverSettings) -> (Mesh, Solution) {
    solve_with_patches(backend, scene, max_edge, 0.0, settings)
}

/// [`solve`] with shooting patches of `patch_edge` (0: every element shoots).
pub fn solve_with_patches(
    backend: Backend,
    scene: &Scene,
    max_edge: f64,
    patch_edge: f64,
    settings: SolverSettings,
) -> (Mesh, Solution) {
    let mesh = Mesh::build(scene, &MeshSettings { patch_edge, ..MeshSettings::elements(max_edge, max_edge) });
    let caster = backend.build(&mesh).unwrap_or_else(|e| panic!("{} builds: {e}", backend.name()));
    let solution = Solver::new(scene, &mesh, settings).solve(caster.as_ref(), &mut |_, _| {});
    (mesh, solution)
}

/// A regular polygon of `n` corners, radius `r`, centred at `centre` in the plane y = centre.y,
/// wound so that its normal is `-y` (facing down) when `down`.
pub fn horizontal_ngon(centre: DVec3, r: f64, n: usize, down: bool) -> Vec<DVec3> {
    let mut pts: Vec<DVec3> = (0..n)
        .map(|i| {
            let t = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            centre + DVec3::new(r * t.cos(), 0.0, -r * t.sin())
        })
        .collect();
    if down {
        pts.reverse();
    }
    pts
}

/// Mean and sample standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// The unit cube with every face of material `w` but the top, of `top`; `mtl` defines both.
pub fn cube_scene(top: &str, mtl: &str) -> Scene {
    let mut obj = ObjBuilder::default();
    for (i, f) in unit_cube_faces().iter().enumerate() {
        obj.polygon(if i == 1 { top } else { "w" }, f);
    }
    obj.scene(mtl)
}

/// The furnace tolerance on |L/L* − 1|, derived in `known_answers::furnace_enclosures_give_le_over_one_minus_rho`:
/// ρδ/(1 − ρS_max) for row sums within δ of one (largest S_max), plus what shooting the
/// largest unshot radiosity left would add, relative: ρ ΔB_max (1 − ρ) / (E (1 − ρS_max)).
pub fn furnace_tolerance(rho: f64, delta: f64, s_max: f64, max_unshot: f64, emitted_radiosity: f64) -> f64 {
    (rho * delta + rho * max_unshot * (1.0 - rho) / emitted_radiosity) / (1.0 - rho * s_max) + 1e-9
}

/// A furnace's worst vertex error |L/L* − 1| against L* = L_e/(1 − ρ), and its
/// [`furnace_tolerance`] for row sums within `delta` of one (largest `s_max`) and the
/// unshot radiosity `solution` leaves (the first channel; `l_e` the emitted radiance).
pub fn furnace_error(solution: &Solution, rho: f64, l_e: f64, delta: f64, s_max: f64) -> (f64, f64) {
    let max_unshot = solution.element_unshot.iter().map(|b| b[0]).fold(0.0, f64::max);
    let tolerance = furnace_tolerance(rho, delta, s_max, max_unshot, std::f64::consts::PI * l_e);
    let exact = l_e / (1.0 - rho);
    let worst = solution.vertex_radiance().iter().map(|l| (l[0] / exact - 1.0).abs()).fold(0.0, f64::max);
    (worst, tolerance)
}

/// Each vertex's area, a third of its elements' (what its radiosity stands for).
pub fn vertex_areas(mesh: &Mesh) -> Vec<f64> {
    let mut area = vec![0.0; mesh.positions.len()];
    for e in &mesh.elements {
        for v in e.vertices {
            area[v as usize] += e.area / 3.0;
        }
    }
    area
}

/// Σ |a − b| A / Σ b A over receiving vertices, A the area a vertex stands for (a
/// third of its elements'), on the sum of channels: the difference in the light the
/// surfaces send, which vertices in deep shadow (radiosity a millionth of the
/// light's, all noise) cannot dominate.
pub fn relative_difference(a: &Solution, b: &Solution, mesh: &Mesh) -> f64 {
    let area = vertex_areas(mesh);
    let (mut difference, mut total) = (0.0, 0.0);
    for v in (0..mesh.positions.len()).filter(|&v| mesh.vertex_diffuse[v]) {
        let (x, y) = (a.vertex_radiosity[v].iter().sum::<f64>(), b.vertex_radiosity[v].iter().sum::<f64>());
        difference += (x - y).abs() * area[v];
        total += y * area[v];
    }
    difference / total
}
