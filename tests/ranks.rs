//! The passes shared among the ranks of a job give the one process's bits, with
//! ranks simulated by threads (`ThreadRanks`, the same collectives as MPI): the
//! path tracer's image, the first pass's solution with mirrors, patches, links and
//! adaptive subdivision, and rank 0's word on when to stop. `tests/mpi.rs` runs
//! the program itself under `mpirun` (feature `mpi`).

use std::sync::atomic::AtomicBool;

use espelho_cluster::{Ranks, ThreadRanks};
use espelho_radiosity::refine::RefiningRun;
use espelho_radiosity::{Solution, Solver, SolverSettings, StopReason};
use espelho_raycast::{each_backend, Backend};
use espelho_scene::{Mesh, MeshSettings, RefineSettings, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path_on, PathImage, PathScene, PathSettings};

/// The built-in scene's mesh, coarse, with patches and contact lines as the program makes them.
fn mesh_settings() -> MeshSettings {
    MeshSettings { patch_edge: 160.0, contact_lines: true, ..MeshSettings::elements(80.0, 40.0) }
}

/// The path tracer's image of the built-in scene on `ranks` (rank 0's; the others' are empty).
fn trace(backend: Backend, ranks: &dyn Ranks, interrupt: Option<&'static AtomicBool>) -> PathImage {
    let scene = Scene::builtin();
    let mesh = Mesh::build(&scene, &mesh_settings());
    let caster = backend.build(&mesh).unwrap();
    let camera = PinholeCamera::new(&scene.camera, 40, 24);
    let settings = PathSettings {
        width: 40,
        height: 24,
        spp: 8,
        seed: 3,
        max_bounces: 1024,
        max_seconds: f64::INFINITY,
        interrupt,
    };
    let path_scene = PathScene::new(&mesh);
    render_path_on(ranks, &path_scene, &camera, caster.as_ref(), &settings, &mut |_| {}, &|_, _| {}).0
}

#[test]
fn the_path_tracer_on_two_and_three_ranks_gives_the_one_process_bits() {
    each_backend(|backend| {
        let one = trace(backend, &espelho_cluster::Single, None);
        for size in [2, 3] {
            let images = ThreadRanks::run(size, |ranks| trace(backend, ranks, None));
            assert_eq!(images[0], one, "{backend:?}, {size} ranks: rank 0's image");
            for other in &images[1..] {
                assert_eq!(other.spp, one.spp, "every rank ran every pass");
            }
        }
    });
}

static NEVER: AtomicBool = AtomicBool::new(false);
static AT_ONCE: AtomicBool = AtomicBool::new(true);

#[test]
fn rank_zero_decides_when_the_path_tracer_stops() {
    let backend = Backend::EMBREE;
    let one = trace(backend, &espelho_cluster::Single, None);
    // Rank 1 is interrupted, rank 0 is not: every pass is made.
    let images =
        ThreadRanks::run(2, |ranks| trace(backend, ranks, Some(if ranks.rank() == 0 { &NEVER } else { &AT_ONCE })));
    assert_eq!(images[0], one);
    // Rank 0 is interrupted: every rank stops after the first pass.
    let images =
        ThreadRanks::run(2, |ranks| trace(backend, ranks, Some(if ranks.rank() == 0 { &AT_ONCE } else { &NEVER })));
    assert!(images.iter().all(|i| i.spp == 1), "{:?}", images.iter().map(|i| i.spp).collect::<Vec<_>>());
}

/// The first pass of the built-in scene (mirror transport by flux) on `ranks`.
fn first_pass(backend: Backend, ranks: &dyn Ranks, interrupt: &AtomicBool) -> Solution {
    let scene = Scene::builtin();
    let mesh = Mesh::build(&scene, &mesh_settings());
    let caster = backend.build(&mesh).unwrap();
    let settings = SolverSettings { residual: 1e-2, overshoot: true, keep_direct: true, ..Default::default() };
    Solver::new(&scene, &mesh, settings)
        .with_interrupt(interrupt)
        .with_ranks(ranks)
        .solve(caster.as_ref(), &mut |_, _| {})
}

#[test]
fn the_first_pass_on_two_and_three_ranks_gives_the_one_process_bits() {
    each_backend(|backend| {
        let one = first_pass(backend, &espelho_cluster::Single, &NEVER);
        assert!(one.stats.shots > 20 && one.mirrors.is_some());
        for size in [2, 3] {
            let solutions = ThreadRanks::run(size, |ranks| first_pass(backend, ranks, &NEVER));
            for (rank, s) in solutions.iter().enumerate() {
                let at = format!("{backend:?}, rank {rank} of {size}");
                assert_eq!(s.vertex_radiosity, one.vertex_radiosity, "{at}");
                assert_eq!(s.vertex_direct_radiosity, one.vertex_direct_radiosity, "{at}");
                assert_eq!(s.element_unshot, one.element_unshot, "{at}");
                assert_eq!((s.residual, s.stats.shots), (one.residual, one.stats.shots), "{at}");
                // Every rank's rays, counted once.
                assert_eq!(s.stats.visibility_rays, one.stats.visibility_rays, "{at}");
                assert_eq!(s.stats.visibility, one.stats.visibility, "{at}");
            }
        }
    });
}

/// Without mirrors a patch's later shots go through its links (docs/method.md,
/// "Links"): each rank keeps its own receivers' and the budget counts every rank's,
/// so that the ranks reuse and remake the same shots and give the one process's bits,
/// with a budget that drops links too.
#[test]
fn links_on_two_and_three_ranks_give_the_one_process_bits() {
    each_backend(|backend| {
        let scene = Scene::builtin();
        let mesh = Mesh::build(&scene, &mesh_settings());
        let caster = backend.build(&mesh).unwrap();
        for link_memory_mib in [2048, 2] {
            let settings = SolverSettings {
                residual: 1e-3,
                mirrors: espelho_radiosity::MirrorMode::Off,
                link_memory_mib,
                ..Default::default()
            };
            let solve = |ranks: &dyn Ranks| {
                Solver::new(&scene, &mesh, settings).with_ranks(ranks).solve(caster.as_ref(), &mut |_, _| {})
            };
            let one = solve(&espelho_cluster::Single);
            let links = one.stats.links;
            assert!(links.reused > 0 && links.made > 0, "{links:?}");
            eprintln!("{link_memory_mib} MiB: {links:?}");
            assert_eq!(links.dropped > 0, link_memory_mib == 2, "{link_memory_mib} MiB: {links:?}");
            for size in [2, 3] {
                for (rank, s) in ThreadRanks::run(size, |ranks| solve(ranks)).iter().enumerate() {
                    let at = format!("{backend:?}, {link_memory_mib} MiB, rank {rank} of {size}");
                    assert_eq!(s.vertex_radiosity, one.vertex_radiosity, "{at}");
                    assert_eq!(s.element_unshot, one.element_unshot, "{at}");
                    assert_eq!(
                        (s.stats.shots, s.stats.visibility_rays),
                        (one.stats.shots, one.stats.visibility_rays),
                        "{at}"
                    );
                    let counts = |l: espelho_radiosity::LinkCounts| (l.made, l.reused, l.dropped, l.peak_bytes);
                    assert_eq!(counts(s.stats.links), counts(links), "{at}");
                }
            }
        }
    });
}

#[test]
fn rank_zero_decides_when_the_first_pass_stops() {
    let backend = Backend::EMBREE;
    let one = first_pass(backend, &espelho_cluster::Single, &NEVER);
    let flags = |rank: usize, stopped: usize| if rank == stopped { &AT_ONCE } else { &NEVER };
    let solutions = ThreadRanks::run(2, |ranks| first_pass(backend, ranks, flags(ranks.rank(), 1)));
    assert_eq!(solutions[0].vertex_radiosity, one.vertex_radiosity, "rank 1's interrupt is not the job's");
    let solutions = ThreadRanks::run(2, |ranks| first_pass(backend, ranks, flags(ranks.rank(), 0)));
    for s in &solutions {
        assert_eq!((s.stop, s.stats.shots), (StopReason::Interrupted, 0));
    }
}

#[test]
fn adaptive_subdivision_on_two_ranks_gives_the_one_process_mesh_and_bits() {
    each_backend(|backend| {
        let run = |ranks: &dyn Ranks| {
            let scene = Scene::builtin();
            let settings = mesh_settings();
            let mesh = Mesh::build(&scene, &settings);
            let caster = backend.build(&mesh).unwrap();
            let refine = RefineSettings { rounds: 2, tolerance: 0.5, min_edge: 10.0, max_elements: None };
            let run = RefiningRun {
                settings: SolverSettings { residual: 1e-2, ..Default::default() },
                refine,
                patch_edge: settings.patch_edge,
                patch_elements: settings.patch_elements,
                build: &backend,
                interrupt: None,
                ranks,
            };
            let refined = run.solve(&scene, mesh, caster.as_ref(), &mut |_, _| {}, &mut |_| {}).unwrap();
            (refined.mesh.elements.len(), refined.solution.vertex_radiosity, refined.report.rounds.len())
        };
        let one = run(&espelho_cluster::Single);
        assert!(one.2 > 0, "the scene is refined");
        for (rank, result) in ThreadRanks::run(2, |ranks| run(ranks)).into_iter().enumerate() {
            assert_eq!(result, one, "{backend:?}, rank {rank}");
        }
    });
}

/// The stochastic Jacobi pass with its walks shared among ranks: the one process's
/// solution, noise and stop, bit for bit, on every rank.
#[test]
fn jacobi_walks_shared_among_ranks_give_the_one_process_bits() {
    let scene = Scene::builtin();
    let mesh = Mesh::build(&scene, &mesh_settings());
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let settings = SolverSettings {
        method: espelho_radiosity::FirstPassMethod::Jacobi,
        noise: 0.02,
        jacobi_rays: 1 << 14,
        keep_direct: true,
        max_seconds: f64::INFINITY,
        ..Default::default()
    };
    // Rays toward what the camera sees, on one run of the two: the importance's gathers
    // are each rank's own and must agree.
    let seen = espelho_view::seen::seen_by_camera(&mesh, caster.as_ref(), &scene.camera, (64, 64), 8);
    let solve = |ranks: &dyn Ranks, importance| {
        espelho_radiosity::JacobiSolver::new(&scene, &mesh, SolverSettings { importance, ..settings })
            .with_seen(&seen)
            .with_ranks(ranks)
            .solve(caster.as_ref(), &mut |_, _| {})
    };
    for importance in [espelho_radiosity::Importance::Uniform, espelho_radiosity::Importance::Camera] {
        let one = solve(&espelho_cluster::Single, importance);
        assert_eq!(one.stop, StopReason::NoiseTarget);
        let walks = one.noise.as_ref().unwrap().walks;
        assert!(walks >= 3, "{walks} walks");
        assert_eq!(one.stats.importance.rays > 0, importance == espelho_radiosity::Importance::Camera);
        for size in [2, 3] {
            for (rank, s) in ThreadRanks::run(size, |ranks| solve(ranks, importance)).iter().enumerate() {
                let at = format!("{importance:?}, rank {rank} of {size}");
                assert_eq!(s.vertex_radiosity, one.vertex_radiosity, "{at}");
                assert_eq!(s.vertex_direct_radiosity, one.vertex_direct_radiosity, "{at}");
                assert_eq!((s.stop, &s.noise, &s.balance), (one.stop, &one.noise, &one.balance), "{at}");
                // Every rank cast its own walks; the walks past the stop are cast and dropped.
                assert!(s.stats.stochastic.rays >= one.stats.stochastic.rays, "{at}");
            }
        }
    }
}
