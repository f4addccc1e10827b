//! The stochastic Jacobi first pass (`[solver] method = "jacobi"`) against known
//! answers: a furnace within the noise it reports, the deterministic solver's
//! answer on a scene with a mirror and an occluder approached as 1/√N, and the same
//! bits at any thread count.

mod common;

use common::{cube_scene, each_backend, relative_difference, Backend};
use espelho_radiosity::{FirstPassMethod, JacobiSolver, MirrorMode, Solution, Solver, SolverSettings, StopReason};
use espelho_scene::builder::{horizontal_rect, ObjBuilder};
use espelho_scene::{Mesh, MeshSettings, Scene};

fn jacobi_settings(noise: f64, rays: u64) -> SolverSettings {
    SolverSettings {
        method: FirstPassMethod::Jacobi,
        noise,
        jacobi_rays: rays,
        max_seconds: f64::INFINITY,
        ..SolverSettings::default()
    }
}

fn solve_jacobi(backend: Backend, scene: &Scene, mesh: &Mesh, settings: SolverSettings) -> Solution {
    let caster = backend.build(mesh).unwrap_or_else(|e| panic!("{} builds: {e}", backend.name()));
    JacobiSolver::new(scene, mesh, settings).solve(caster.as_ref(), &mut |_, _| {})
}

/// A closed cube whose every face emits L_e = 1 and reflects ρ = 0.6: L = 2.5
/// everywhere. Every vertex within five of its reported standard errors (all but a
/// few in a thousand by chance), the mean within four of the mean's, and the
/// reported error honest: the vertices' spread about the answer matches it.
#[test]
fn a_furnace_gives_le_over_one_minus_rho_within_the_noise_it_reports() {
    each_backend(|backend| {
        let scene = cube_scene("w", "newmtl w\nKd 0.6 0.6 0.6\nKe 1 1 1\n");
        let mesh = Mesh::build(&scene, &MeshSettings::elements(0.1, 0.1));
        let solution = solve_jacobi(backend, &scene, &mesh, jacobi_settings(0.01, 0));
        assert_eq!(solution.stop, StopReason::NoiseTarget);
        let noise = solution.noise.as_ref().expect("a noise estimate");
        assert!(noise.walks >= 2 && noise.relative_rms_standard_error <= 0.01, "{noise:?}");
        // Closed: every ray lands on a front face (but for the few in 1e5 that slip
        // through the seams where the faces meet: 9e-6 measured), and all the light
        // ends absorbed.
        let balance = solution.balance.expect("a light balance");
        assert!(balance.escaped + balance.back_faces < 1e-4, "{balance:?}");
        assert_eq!((balance.mirrors, balance.buried), (0.0, 0.0));
        assert!((balance.absorbed - 1.0).abs() < 0.01 && balance.unaccounted.abs() < 0.01, "{balance:?}");
        let exact = 1.0 / (1.0 - 0.6);
        let (mut outside, mut count, mut z2) = (0, 0, 0.0);
        for v in (0..mesh.positions.len()).filter(|&v| mesh.vertex_diffuse[v]) {
            let l = solution.vertex_radiance()[v][0];
            let sigma = noise.vertex_standard_error[v][0] / std::f64::consts::PI;
            assert!(sigma > 0.0, "vertex {v}: no noise estimate");
            let z = (l - exact) / sigma;
            outside += usize::from(z.abs() > 5.0);
            z2 += z * z;
            count += 1;
        }
        assert!(outside * 1000 <= 3 * count, "{}: {outside} of {count} vertices beyond 5σ", backend.name());
        // The mean square of the standardised errors is 1 when the reported error is
        // right; the walks' spread estimates it from a few walks, so within 0.6–1.6.
        let ratio = z2 / count as f64;
        assert!((0.6..1.6).contains(&ratio), "{}: mean z² {ratio}", backend.name());
    });
}

/// The one-mirror case of tests/mirrors.rs (an emitter facing down over a floor
/// mirror, a receiver beside it that sees the light only by way of the mirror) with
/// an occluder over part of the mirror: the deterministic solver with the exact
/// method of images is the yardstick.
fn mirror_and_occluder() -> Scene {
    let mut obj = ObjBuilder::default();
    obj.polygon("light", &horizontal_rect(-0.5, 0.5, -0.5, 0.5, 1.0, true))
        .polygon("receiver", &horizontal_rect(1.5, 2.5, -0.5, 0.5, 1.0, true))
        .polygon("mirror", &horizontal_rect(-3.0, 5.0, -3.0, 3.0, 0.0, false))
        .polygon("receiver", &horizontal_rect(0.8, 1.2, -0.5, 0.2, 0.4, false))
        .polygon("receiver", &horizontal_rect(0.8, 1.2, -0.5, 0.2, 0.38, true));
    obj.scene(
        "newmtl light\nKd 0 0 0\nKe 10 10 10\nnewmtl receiver\nKd 0.5 0.5 0.5\nnewmtl mirror\nillum 3\nKs 0.9 0.9 0.9\n",
    )
}

#[test]
fn jacobi_approaches_the_deterministic_solution_through_a_mirror_as_one_over_root_n() {
    let backend = Backend::EMBREE;
    let scene = mirror_and_occluder();
    let mesh = Mesh::build(&scene, &MeshSettings::elements(0.25, 0.25));
    let caster = backend.build(&mesh).unwrap();
    let exact = SolverSettings {
        mirrors: MirrorMode::Images,
        residual: 1e-6,
        samples: 64,
        max_seconds: f64::INFINITY,
        ..SolverSettings::default()
    };
    let reference = Solver::new(&scene, &mesh, exact).solve(caster.as_ref(), &mut |_, _| {});
    // Two walks each (a noise target no walk misses), at N and 16 N rays.
    let difference = |rays: u64| -> f64 {
        let runs: Vec<f64> = (0..4)
            .map(|seed| {
                let s = SolverSettings { seed, mirror_depth: 4, ..jacobi_settings(1e9, rays) };
                relative_difference(&solve_jacobi(backend, &scene, &mesh, s), &reference, &mesh)
            })
            .collect();
        runs.iter().sum::<f64>() / runs.len() as f64
    };
    let (coarse, fine) = (difference(1 << 12), difference(1 << 16));
    eprintln!("relative difference: {coarse:.4} at 4096 rays, {fine:.4} at 65536");
    // 1/√16 = 0.25 while noise dominates, more once the mesh's floor (hat-function
    // means against point values) shows.
    assert!(fine < 0.4 * coarse, "{coarse} at 4096 rays, {fine} at 65536");
    assert!(fine > 0.15 * coarse, "faster than 1/√N: {coarse} then {fine}");
}

/// The same walks whatever the thread count: every ray's stream is keyed by the
/// walk, the iteration and the ray's index, and the gains are added in ray order.
#[test]
fn the_same_bits_at_any_thread_count() {
    let scene = mirror_and_occluder();
    let mesh = Mesh::build(&scene, &MeshSettings::elements(0.25, 0.25));
    let solve = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| solve_jacobi(Backend::EMBREE, &scene, &mesh, jacobi_settings(0.02, 1 << 14)))
    };
    let (one, three) = (solve(1), solve(3));
    assert_eq!(one.vertex_radiosity, three.vertex_radiosity);
    assert_eq!(one.noise, three.noise);
    assert_eq!(one.stats.stochastic.rays, three.stats.stochastic.rays);
}

/// Stopped in its first walk (after one iteration: direct light only), the image
/// accounts for what is still unshot by the ambient term, so it is about as bright
/// as the converged one on average and not, as the walk so far alone would be, a
/// fraction of it. A cube lit from its top, walls of ρ = 0.8: four fifths of the
/// walls' light comes after the first bounce.
#[test]
fn stopped_in_its_first_walk_the_image_is_right_on_average() {
    let scene = cube_scene("light", "newmtl w\nKd 0.8 0.8 0.8\nnewmtl light\nKd 0.8 0.8 0.8\nKe 1 1 1\n");
    let mesh = Mesh::build(&scene, &MeshSettings::elements(0.1, 0.1));
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let area = common::vertex_areas(&mesh);
    let walls: Vec<usize> = (0..mesh.positions.len())
        .filter(|&v| mesh.vertex_diffuse[v] && mesh.positions[v].y < 1.0 - 1e-9 && mesh.positions[v].y > 1e-9)
        .collect();
    let mean = |radiance: &[[f64; 3]]| -> f64 {
        walls.iter().map(|&v| radiance[v][0] * area[v]).sum::<f64>() / walls.iter().map(|&v| area[v]).sum::<f64>()
    };
    let shown = |settings: SolverSettings| {
        let solver = JacobiSolver::new(&scene, &mesh, settings);
        let solution = solver.solve(caster.as_ref(), &mut |_, _| {});
        (mean(&solver.shown_radiance(&solution)), mean(&solution.vertex_radiance()), solution)
    };
    let (converged, _, _) = shown(jacobi_settings(0.01, 0));
    let (early, bare, solution) = shown(SolverSettings { max_shots: 1, ..jacobi_settings(0.01, 0) });
    assert_eq!(solution.stop, StopReason::ShotBudget);
    assert!(solution.noise.is_none() && solution.residual > 0.5, "{} unshot", solution.residual);
    assert!((early / converged - 1.0).abs() < 0.1, "stopped early {early}, converged {converged}");
    assert!(bare < 0.5 * converged, "the walk so far alone: {bare} of {converged}");
}
