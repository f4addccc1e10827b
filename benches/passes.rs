//! Criterion benchmarks of both passes on the built-in scene, beside bare
//! Embree loops over the same rays. `cargo bench --bench passes`.
//! Both sides run on rayon's global pool, batch by batch as the renderer
//! casts them. (`espelho bench` prints the renderer/bare table with thread scaling.)

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use espelho_radiosity::{Solver, SolverSettings};
use espelho_raytrace::camera::PinholeCamera;
use espelho_raytrace::embree::{to_embree, EmbreeCaster};
use espelho_raytrace::record::{Query, RecordingCaster};
use espelho_raytrace::view::{render_view, ViewMode, ViewScene, ViewSettings};
use espelho_raytrace::Coherence;
use espelho_scene::{Mesh, MeshSettings, Scene};
use rayon::prelude::*;

fn setup() -> (Scene, Mesh) {
    let scene = Scene::builtin();
    let settings = MeshSettings {
        max_edge: scene.settings.max_edge.unwrap_or(60.0),
        mirror_max_edge: scene.settings.mirror_max_edge.unwrap_or(20.0),
    };
    let mesh = Mesh::build(&scene, &settings);
    (scene, mesh)
}

fn first_pass(c: &mut Criterion) {
    let (scene, mesh) = setup();
    let embree = EmbreeCaster::new(&mesh).unwrap();
    let settings = SolverSettings { max_shots: 50, residual: 0.0, ..Default::default() };
    let solver = Solver::new(&scene, &mesh, settings);
    let recorder = RecordingCaster::new(&embree);
    let solution = solver.solve(&recorder, &mut |_, _| {});
    let rays: Vec<Vec<embree3::Ray>> =
        recorder.into_batches().iter().map(|(_, b)| b.iter().map(to_embree).collect()).collect();
    let mut group = c.benchmark_group("first_pass");
    group.throughput(Throughput::Elements(solution.stats.visibility_rays));
    group.sample_size(20);
    group.bench_function("50 shots", |b| b.iter(|| black_box(solver.solve(&embree, &mut |_, _| {}).stats.shots)));
    group.bench_function("bare embree occluded, same rays", |b| {
        b.iter_batched_ref(
            || rays.clone(),
            |r| black_box(r.par_iter_mut().map(|b| embree.bare_occluded(b)).sum::<usize>()),
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn view_pass(c: &mut Criterion) {
    let (scene, mesh) = setup();
    let embree = EmbreeCaster::new(&mesh).unwrap();
    let radiance = vec![[1.0; 3]; mesh.positions.len()];
    let view = ViewScene::new(&scene, &mesh, &radiance);
    let settings =
        ViewSettings { width: 128, height: 128, spp: 4, seed: 0, max_depth: 8, mode: ViewMode::ReflectMirrors };
    let camera = PinholeCamera::new(&scene.camera, settings.width, settings.height);
    let recorder = RecordingCaster::new(&embree);
    let (_, stats) = render_view(&view, &camera, &recorder, &settings, &|_, _| {});
    let rays: Vec<(Coherence, Vec<embree3::RayHit>)> = recorder
        .into_batches()
        .iter()
        .map(|(q, b)| {
            let c =
                if *q == Query::ClosestHit(Coherence::Coherent) { Coherence::Coherent } else { Coherence::Incoherent };
            (c, b.iter().map(|r| embree3::RayHit::from_ray(to_embree(r))).collect())
        })
        .collect();
    let mut group = c.benchmark_group("view_pass");
    group.throughput(Throughput::Elements(stats.camera_rays + stats.reflected_rays));
    group.sample_size(20);
    group.bench_function("128x128 at 4 spp", |b| {
        b.iter(|| black_box(render_view(&view, &camera, &embree, &settings, &|_, _| {}).1))
    });
    group.bench_function("bare embree intersect, same rays", |b| {
        b.iter_batched_ref(
            || rays.clone(),
            |r| black_box(r.par_iter_mut().map(|(c, b)| embree.bare_intersect(b, *c)).sum::<usize>()),
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, first_pass, view_pass);
criterion_main!(benches);
