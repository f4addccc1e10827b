//! Adaptive subdivision against known answers: a shadow edge under a polygon light
//! against the exact visible polygon, the furnace, the power of the built-in scene
//! across refinement, and the same bits whatever the thread count.

mod common;

use common::*;
use espelho_radiosity::analytic::parallel_rectangle;
use espelho_radiosity::refine::{Refining, RefiningRun};
use espelho_radiosity::{Solution, Solver, SolverSettings};
use espelho_scene::{Mesh, MeshSettings, RefineSettings, Scene};
use glam::DVec3;
use std::f64::consts::PI;

const L_E: f64 = 2.0;
const RHO: f64 = 0.5;

/// Meshes `scene` with elements of `max_edge` (patches of `patch_edge`) and solves it
/// with `rounds` of refinement at `tolerance`.
fn refining_solve(
    backend: Backend,
    scene: &Scene,
    mesh_settings: MeshSettings,
    settings: SolverSettings,
    rounds: u32,
    tolerance: f64,
) -> Refining {
    let mesh = Mesh::build(scene, &mesh_settings);
    let caster = backend.build(&mesh).unwrap();
    let run = RefiningRun {
        settings,
        refine: RefineSettings { rounds, tolerance, min_edge: mesh_settings.max_edge / 16.0, max_elements: None },
        patch_edge: mesh_settings.patch_edge,
        patch_elements: mesh_settings.patch_elements,
        build: &backend,
        interrupt: None,
        ranks: &espelho_cluster::Single,
    };
    run.solve(scene, mesh, caster.as_ref(), &mut |_, _| {}, &mut |_| {}).unwrap()
}

/// The radiosity the view pass would show at `p` on surface `surface`: the linear
/// interpolant over the element that holds it.
fn interpolated(mesh: &Mesh, solution: &Solution, surface: usize, p: DVec3, channel: usize) -> f64 {
    for e in mesh.surface_elements[surface].clone() {
        let element = &mesh.elements[e as usize];
        let [a, b, c] = mesh.corners(element);
        // Barycentric weights in the floor's (x, z) plane.
        let d = (b.x - a.x) * (c.z - a.z) - (c.x - a.x) * (b.z - a.z);
        let u = ((p.x - a.x) * (c.z - a.z) - (c.x - a.x) * (p.z - a.z)) / d;
        let v = ((b.x - a.x) * (p.z - a.z) - (p.x - a.x) * (b.z - a.z)) / d;
        if u >= -1e-12 && v >= -1e-12 && u + v <= 1.0 + 1e-12 {
            let [x, y, z] = element.vertices.map(|i| solution.vertex_radiosity[i as usize][channel]);
            return (1.0 - u - v) * x + u * y + v * z;
        }
    }
    panic!("{p} lies on no element of surface {surface}");
}

/// The unit-square light at height 1 over x, z ∈ [0, 1], a black plate at height `h`
/// over x < `edge`, and a floor strip below (x ∈ [−0.5, 1.5], z ∈ [0, 1]); and the
/// exact radiosity of a floor point: the plate hides the light's x′ below
/// edge/h − x (1/h − 1), so B = ρ π L_e F(the visible rectangle), the light and
/// the plate reflecting nothing.
fn shadow_scene(h: f64, edge: f64) -> (Scene, impl Fn(DVec3) -> f64) {
    let mut obj = ObjBuilder::default();
    obj.polygon("light", &horizontal_rect(0.0, 1.0, 0.0, 1.0, 1.0, true))
        .polygon("plate", &horizontal_rect(-2.0, edge, -2.0, 3.0, h, false))
        .polygon("floor", &horizontal_rect(-0.5, 1.5, 0.0, 1.0, 0.0, false));
    let scene = obj.scene(&format!(
        "newmtl light\nKd 0 0 0\nKe {L_E} {L_E} {L_E}\nnewmtl plate\nKd 0 0 0\nnewmtl floor\nKd {RHO} {RHO} {RHO}\n"
    ));
    let exact = move |p: DVec3| {
        let x0 = (edge / h - p.x * (1.0 / h - 1.0)).clamp(0.0, 1.0);
        if x0 >= 1.0 {
            0.0
        } else {
            RHO * PI * L_E * parallel_rectangle(p.x, p.z, x0, 1.0, 0.0, 1.0, 1.0)
        }
    };
    (scene, exact)
}

/// Mean |B − B*| of what the view pass would interpolate on the floor, over x from
/// `x0` to `x1` every 1/64 on three lines across the strip.
fn floor_error(refining: &Refining, exact: &impl Fn(DVec3) -> f64, x0: f64, x1: f64) -> f64 {
    let (mut sum, mut count) = (0.0, 0);
    let steps = ((x1 - x0) * 64.0).round() as usize;
    for i in 0..=steps {
        for z in [0.3, 0.5, 0.7] {
            let p = DVec3::new(x0 + i as f64 / 64.0, 0.0, z);
            sum += (interpolated(&refining.mesh, &refining.solution, 2, p, 0) - exact(p)).abs();
            count += 1;
        }
    }
    sum / count as f64
}

/// A shadow edge under a polygon light against the exact visible rectangle. The
/// plate 0.1 above the floor casts a penumbra 0.11 wide (x from 0.39 to 0.5) that
/// elements of a quarter straddle; two rounds of refinement at the default tolerance
/// cut the error of the interpolated radiosity over x ∈ [0.25, 0.75] by a measured
/// factor of 8.8 to 9.1 over three seeds, asserted at 4. With the plate at half
/// height the penumbra is a whole unit wide, its vertices see light elements partly,
/// and the shadow criterion cuts there.
#[test]
fn refinement_sharpens_a_shadow_edge_against_the_exact_contour() {
    each_backend(|backend| {
        let mesh_settings = MeshSettings::elements(0.25, 0.25);
        let tolerance = espelho_scene::REFINE_TOLERANCE;
        let (narrow, exact) = shadow_scene(0.1, 0.45);
        for seed in 0..3 {
            let settings = SolverSettings { residual: 1e-6, seed, ..Default::default() };
            let plain = refining_solve(backend, &narrow, mesh_settings, settings, 0, tolerance);
            let refined = refining_solve(backend, &narrow, mesh_settings, settings, 2, tolerance);
            let (before, after) = (floor_error(&plain, &exact, 0.25, 0.75), floor_error(&refined, &exact, 0.25, 0.75));
            eprintln!(
                "seed {seed}: mean |B - B*| at the shadow edge {before:.5} unrefined ({} elements), {after:.5} refined \
                 ({} elements): {:.1}x",
                plain.mesh.elements.len(),
                refined.mesh.elements.len(),
                before / after
            );
            assert!(after * 4.0 <= before, "seed {seed}: refined {after} against unrefined {before}");
        }
        let (wide, exact) = shadow_scene(0.5, 0.5);
        let settings = SolverSettings { residual: 1e-6, ..Default::default() };
        let plain = refining_solve(backend, &wide, mesh_settings, settings, 0, 0.25);
        let refined = refining_solve(backend, &wide, mesh_settings, settings, 2, 0.25);
        let shadow: usize = refined.report.rounds.iter().map(|r| r.refined_for_shadow).sum();
        let (before, after) = (floor_error(&plain, &exact, -0.5, 1.5), floor_error(&refined, &exact, -0.5, 1.5));
        eprintln!("wide penumbra: {shadow} elements cut for shadows; mean |B - B*| {before:.5} -> {after:.5}");
        assert!(shadow > 0, "the shadow criterion found the wide penumbra");
        assert!(after < before, "refinement made the wide penumbra worse: {after} against {before}");
    });
}

/// The furnace through refinement: every face emits L_e and reflects ρ, so every
/// vertex, new ones included, must reach L_e/(1 − ρ). A tolerance small enough to cut
/// wherever the solve in progress is uneven refines the faces' edges part-way.
///
/// New vertices re-gather the near shots exactly and interpolate the far ones (a
/// shooter beyond two parent edges), whose kernel bends by (ℓ/d)² over an edge: that
/// is the one error refinement adds, measured at 5.1e-4 at worst and 1.0e-4 in total
/// power (against 6e-6 and 5e-6 unrefined). The bounds are twice those. Choosing the
/// re-gathered shots by what they gave the ends instead, which picks the shots the
/// interpolant overestimates, left vertices up to 9% low; interpolating every shot, 2.8e-3 at worst.
#[test]
fn refinement_in_the_furnace_neither_loses_nor_makes_light() {
    each_backend(|backend| {
        let (rho, l_e) = (0.5, 1.5);
        let scene = cube_scene("w", &format!("newmtl w\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n"));
        let settings = SolverSettings { residual: 1e-5, ..Default::default() };
        let refined = refining_solve(backend, &scene, MeshSettings::elements(0.25, 0.25), settings, 2, 1e-3);
        let cut: usize = refined.report.rounds.iter().map(|r| r.refined_for_shadow + r.refined_for_gradient).sum();
        assert!(cut > 0 && refined.mesh.elements.len() > 432, "something was refined");
        let exact = l_e / (1.0 - rho);
        let radiance = refined.solution.vertex_radiance();
        let worst = radiance.iter().map(|l| (l[0] / exact - 1.0).abs()).fold(0.0, f64::max);
        let area = vertex_areas(&refined.mesh);
        let power: f64 = radiance.iter().zip(&area).map(|(l, a)| l[0] * a).sum();
        let total = (power / (exact * 6.0) - 1.0).abs();
        eprintln!(
            "furnace refined to {} elements ({cut} cut): worst {worst:.2e}, total power {total:.2e}",
            refined.mesh.elements.len()
        );
        assert!(worst <= 1e-3, "worst relative error {worst}");
        assert!(total <= 2e-4, "total power off by {total}");
    });
}

fn builtin_settings(seed: u64) -> (Scene, MeshSettings, SolverSettings) {
    let scene = Scene::builtin();
    let mesh_settings = scene.meshing().mesh_settings(&scene);
    let settings = SolverSettings { seed, residual: 1e-3, max_seconds: f64::INFINITY, ..Default::default() };
    (scene, mesh_settings, settings)
}

/// Σ B A over the diffuse vertices, channels summed, A a third of their elements' area.
fn diffuse_power(mesh: &Mesh, solution: &Solution) -> f64 {
    let mut power = 0.0;
    for e in &mesh.elements {
        for v in e.vertices {
            if mesh.vertex_diffuse[v as usize] {
                power += solution.vertex_radiosity[v as usize].iter().sum::<f64>() * e.area / 3.0;
            }
        }
    }
    power
}

/// The built-in scene (mirrors included) with the default refinement: the refined
/// solution's diffuse power at residual 1e-3 is the unrefined one's to within twice
/// what two seeds differ by plus 0.5% (the re-gather moves light only where the
/// interpolant was wrong, and nothing is lost), each round's refinement changes it by
/// less than 1%, and the bits are the same at 1, 2 and 3 threads.
#[test]
fn refinement_on_the_builtin_scene_keeps_its_power_and_its_bits() {
    each_backend(|backend| {
        let power = |seed: u64, rounds: u32| {
            let (scene, mesh_settings, settings) = builtin_settings(seed);
            let r = refining_solve(backend, &scene, mesh_settings, settings, rounds, 0.75);
            (diffuse_power(&r.mesh, &r.solution), r)
        };
        let (p1, _) = power(1, 0);
        let (p2, _) = power(2, 0);
        let (q1, refined) = power(1, 1);
        let noise = (p1 / p2 - 1.0).abs();
        let change = (q1 / p1 - 1.0).abs();
        eprintln!("diffuse power: unrefined {p1:.6e} and {p2:.6e} (seeds 1, 2), refined {q1:.6e}: change {change:.2e}, seeds {noise:.2e}");
        assert!(change <= 2.0 * noise + 5e-3, "refinement changed the power by {change}");
        assert!(!refined.report.rounds.is_empty());
        for round in &refined.report.rounds {
            let step = (round.power_after / round.power_before - 1.0).abs();
            eprintln!(
                "round at residual {:.2e}: power {:.6e} -> {:.6e} ({step:.2e})",
                round.residual, round.power_before, round.power_after
            );
            assert!(step < 1e-2, "a round changed the power by {step}");
        }
        let run = |threads| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                let (scene, mesh_settings, settings) = builtin_settings(7);
                refining_solve(backend, &scene, mesh_settings, settings, 1, 0.75)
            })
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(one.mesh.positions, two.mesh.positions);
        assert_eq!(one.solution.stats.shots, two.solution.stats.shots);
        assert_eq!(one.solution.vertex_radiosity, two.solution.vertex_radiosity);
        assert_eq!(one.solution.element_unshot, two.solution.element_unshot);
        assert_eq!(run(3).solution.vertex_radiosity, two.solution.vertex_radiosity);
    });
}

/// With no rounds the refining solve is the plain solve, bit for bit.
#[test]
fn no_rounds_is_the_plain_solve() {
    each_backend(|backend| {
        let (scene, mesh_settings, settings) = builtin_settings(3);
        let refined = refining_solve(backend, &scene, mesh_settings, settings, 0, 0.75);
        let mesh = Mesh::build(&scene, &mesh_settings);
        let caster = backend.build(&mesh).unwrap();
        let plain = Solver::new(&scene, &mesh, settings).solve(caster.as_ref(), &mut |_, _| {});
        assert_eq!(refined.solution.vertex_radiosity, plain.vertex_radiosity);
        assert!(refined.caster.is_none());
    });
}
