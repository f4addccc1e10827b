//! Receivers grouped for faint shots (`[solver] group_tolerance`) against every
//! receiver taking every shot one by one, on the built-in Cornell box (mirrors
//! included, `flux`, adaptive subdivision off): the same answer to within what two
//! seeds differ by, for a fraction of the rays. Shots of emitting patches are never
//! grouped, so the known answers of direct light (`known_answers.rs`, run at the
//! default tolerance) hold to 1e-6 as before.

mod common;

use common::*;
use espelho_radiosity::{Solution, Solver, SolverSettings};
use espelho_scene::{Mesh, Scene};

fn solve_builtin(backend: Backend, group_tolerance: f64, seed: u64) -> (Mesh, Solution) {
    let scene = Scene::builtin();
    let mesh = Mesh::build(&scene, &scene.meshing().mesh_settings(&scene));
    let caster = backend.build(&mesh).unwrap();
    let settings =
        SolverSettings { seed, group_tolerance, residual: 1e-3, max_seconds: f64::INFINITY, ..Default::default() };
    let solution = Solver::new(&scene, &mesh, settings).solve(caster.as_ref(), &mut |_, _| {});
    (mesh, solution)
}

/// At the default tolerance most groups take the late shots as one, the shots cast
/// at most half the rays (measured: 0.17 of them, with faint receivers taken one by
/// one; 0.23 when only whole groups were), and the vertex radiosities differ
/// from one-by-one shooting's by no more than twice what two seeds of each differ by.
#[test]
fn grouped_receivers_give_the_same_answer_for_fewer_rays() {
    each_backend(|backend| {
        let tolerance = SolverSettings::default().group_tolerance;
        assert!(tolerance > 0.0, "grouping is on by default");
        let (mesh, one) = solve_builtin(backend, 0.0, 1);
        let (_, one_again) = solve_builtin(backend, 0.0, 2);
        let (_, grouped) = solve_builtin(backend, tolerance, 1);
        let (_, grouped_again) = solve_builtin(backend, tolerance, 2);
        let noise = relative_difference(&one_again, &one, &mesh);
        let grouped_noise = relative_difference(&grouped_again, &grouped, &mesh);
        let difference = relative_difference(&grouped, &one, &mesh);
        let (v, w) = (&grouped.stats.visibility, &one.stats.visibility);
        eprintln!(
            "shots: one by one {}, grouped {}; rays {} against {}; groups whole {}, split {}; \
             faint one by one {}; difference between seeds: one by one {noise:.4}, grouped {grouped_noise:.4}; grouped from one by one {difference:.4}",
            one.stats.shots,
            grouped.stats.shots,
            grouped.stats.visibility_rays,
            one.stats.visibility_rays,
            v.groups_whole,
            v.groups_split,
            v.faint,
        );
        assert_eq!((w.groups_whole, w.groups_split, w.faint), (0, 0, 0), "tolerance zero groups nothing");
        assert!(v.faint > 0, "faint receivers in groups taking a shot one by one take it from a pilot");
        assert!(v.groups_whole > v.groups_split, "most groups that may take a shot as one do");
        assert!(grouped.stats.visibility_rays * 2 <= one.stats.visibility_rays);
        // Measured: 0.0017 from one by one, where seeds are 0.0038 apart one by one and
        // 0.0044 grouped (the probes' and faint pilots' visibility is the noisier).
        assert!(
            difference <= 2.0 * (noise + grouped_noise),
            "grouped differs by {difference}, seeds by {noise} and {grouped_noise}"
        );
    });
}
