//! Shooting patches against element shooters on the built-in Cornell box (mirrors
//! included, `flux`): far fewer shots to the same residual, the same answer to
//! within what two seeds of element shooting differ by, and the same result
//! whatever the thread count.

mod common;

use common::*;
use espelho_radiosity::{MirrorMode, Solution, Solver, SolverSettings};
use espelho_scene::{Mesh, MeshSettings, Scene};

fn solve_builtin(backend: Backend, patch_edge_factor: f64, seed: u64) -> (Mesh, Solution) {
    solve_builtin_with(backend, patch_edge_factor, seed, MirrorMode::Flux)
}

/// [`solve_builtin`] with the mirrors taken as `mirrors` says (`off`: links serve).
fn solve_builtin_with(backend: Backend, patch_edge_factor: f64, seed: u64, mirrors: MirrorMode) -> (Mesh, Solution) {
    let scene = Scene::builtin();
    let defaults = scene.meshing().mesh_settings(&scene);
    let mesh_settings = MeshSettings { patch_edge: patch_edge_factor * defaults.max_edge, ..defaults };
    let mesh = Mesh::build(&scene, &mesh_settings);
    let caster = backend.build(&mesh).unwrap();
    // Links on (they serve only without mirror transport).
    let settings = SolverSettings {
        seed,
        residual: 1e-3,
        max_seconds: f64::INFINITY,
        mirrors,
        link_memory_mib: 2048,
        ..Default::default()
    };
    let solution = Solver::new(&scene, &mesh, settings).solve(caster.as_ref(), &mut |_, _| {});
    (mesh, solution)
}

/// The target, as a count (not a time): patches of three element edges reach
/// residual 1e-3 in at most a fifth of the element shooters' shots (measured: a
/// 24th). Their vertex radiosities differ from element shooting's by no more than
/// twice what two seeds of each differ by: no bias beyond the visibility noise.
#[test]
fn patches_take_a_fifth_of_the_shots_for_the_same_answer() {
    each_backend(|backend| {
        let (mesh, elements) = solve_builtin(backend, 0.0, 1);
        let (_, elements_again) = solve_builtin(backend, 0.0, 2);
        let (patch_mesh, patches) = solve_builtin(backend, 3.0, 1);
        assert_eq!(mesh.positions.len(), patch_mesh.positions.len(), "the same elements");
        let noise = relative_difference(&elements_again, &elements, &mesh);
        let (_, patches_again) = solve_builtin(backend, 3.0, 2);
        let difference = relative_difference(&patches, &elements, &mesh);
        let patch_noise = relative_difference(&patches_again, &patches, &mesh);
        eprintln!(
            "shots: elements {}, patches {} ({} patches of {} elements); rays: elements {}, patches {}; \
             difference between seeds: elements {noise:.4}, patches {patch_noise:.4}; patches from elements {difference:.4}",
            elements.stats.shots,
            patches.stats.shots,
            patch_mesh.patches.len(),
            patch_mesh.elements.len(),
            elements.stats.visibility_rays,
            patches.stats.visibility_rays,
        );
        assert!(patches.stats.shots * 5 <= elements.stats.shots);
        // Both differ from the truth by their noise and their bias; twice the two
        // noises leaves room for no bias larger than them (measured: 0.0068 against 0.0059).
        assert!(
            difference <= 2.0 * (noise + patch_noise),
            "patches differ by {difference}, seeds by {noise} and {patch_noise}"
        );
    });
}

#[test]
fn patches_give_the_same_result_whatever_the_thread_count() {
    each_backend(|backend| {
        // With mirror transport, and without (where links serve: made and reused shots).
        for mirrors in [MirrorMode::Flux, MirrorMode::Off] {
            let run = |threads| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| solve_builtin_with(backend, 3.0, 7, mirrors).1)
            };
            let (one, two) = (run(1), run(2));
            assert_eq!(one.stats.shots, two.stats.shots);
            let links = |s: &Solution| (s.stats.links.made, s.stats.links.reused, s.stats.links.dropped);
            assert_eq!(links(&one), links(&two));
            assert_eq!(one.stats.links.reused > 0, mirrors == MirrorMode::Off, "{mirrors:?}: {:?}", one.stats.links);
            assert_eq!(one.vertex_radiosity, two.vertex_radiosity);
            assert_eq!(one.element_unshot, two.element_unshot);
            assert_eq!(run(3).vertex_radiosity, two.vertex_radiosity);
        }
    });
}

/// Without mirror transport a small shot's region gathers its gains into the
/// elements' unshot radiosity itself, a third phase; a solve observed by snapshots
/// gathers after the shot instead (a snapshot reads the unshot radiosity before the
/// gather). Both give the same solve bit for bit, overshooting or not, on one
/// thread and two.
#[test]
fn the_gather_in_the_shots_region_is_the_gather_after_it() {
    let scene = Scene::builtin();
    let mesh = Mesh::build(&scene, &scene.meshing().mesh_settings(&scene));
    each_backend(|backend| {
        let caster = backend.build(&mesh).unwrap();
        for overshoot in [false, true] {
            let settings = SolverSettings {
                max_shots: 120,
                residual: 0.0,
                max_seconds: f64::INFINITY,
                mirrors: MirrorMode::Off,
                overshoot,
                ..Default::default()
            };
            let solver = Solver::new(&scene, &mesh, settings);
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let in_region = pool.install(|| solver.solve(caster.as_ref(), &mut |_, _| {}));
                let after =
                    pool.install(|| solver.solve_observed(caster.as_ref(), &mut |_, _| {}, &[u64::MAX], &mut |_| {}));
                let what = format!("overshoot {overshoot}, {threads} threads");
                assert_eq!(in_region.stats.shots, after.stats.shots, "{what}");
                assert_eq!(in_region.residual, after.residual, "{what}");
                assert_eq!(in_region.element_unshot, after.element_unshot, "{what}");
                assert_eq!(in_region.vertex_radiosity, after.vertex_radiosity, "{what}");
            }
        }
    });
}
