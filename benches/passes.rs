//! Criterion benchmarks of both passes and the path tracer on the built-in scene,
//! beside bare Embree loops over the same rays. `cargo bench --bench passes`.
//! Both sides run on rayon's global pool, batch by batch as the renderer
//! casts them. (`espelho bench` prints the renderer/bare table with thread scaling.)

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use espelho_radiosity::{Solver, SolverSettings};
use espelho_raycast::record::RecordingCaster;
use espelho_raycast::{Backend, Query, Ray, RayCaster, StagedBatch};
use espelho_scene::{Mesh, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path, PathScene, PathSettings};
use espelho_view::view::{render_view, ViewMode, ViewScene, ViewSettings};
use rayon::prelude::*;

fn setup() -> (Scene, Mesh) {
    let scene = Scene::builtin();
    let settings = scene.meshing().mesh_settings(&scene);
    let mesh = Mesh::build(&scene, &settings);
    (scene, mesh)
}

/// The recorded batches staged in the backend's own layout (untimed).
fn stage<'c>(caster: &'c dyn RayCaster, batches: &[(Query, Vec<Ray>)]) -> Vec<Box<dyn StagedBatch + 'c>> {
    batches.iter().map(|(query, rays)| caster.stage(*query, rays)).collect()
}

/// The bare loop over staged batches, in parallel as the renderer casts them.
fn bare_loop(staged: &mut [Box<dyn StagedBatch + '_>]) -> usize {
    staged.par_iter_mut().map(|batch| batch.trace()).sum()
}

fn first_pass(c: &mut Criterion) {
    let (scene, mesh) = setup();
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let caster = caster.as_ref();
    let settings = SolverSettings { max_shots: 50, residual: 0.0, ..Default::default() };
    let solver = Solver::new(&scene, &mesh, settings);
    let recorder = RecordingCaster::new(caster);
    let solution = solver.solve(&recorder, &mut |_, _| {});
    let batches = recorder.into_batches();
    let mut group = c.benchmark_group("first_pass");
    group.throughput(Throughput::Elements(solution.stats.visibility_rays));
    group.sample_size(20);
    group.bench_function("50 shots", |b| b.iter(|| black_box(solver.solve(caster, &mut |_, _| {}).stats.shots)));
    group.bench_function("bare embree occluded, same rays", |b| {
        b.iter_batched_ref(|| stage(caster, &batches), |r| black_box(bare_loop(r)), criterion::BatchSize::LargeInput)
    });
    group.finish();
}

fn view_pass(c: &mut Criterion) {
    let (scene, mesh) = setup();
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let caster = caster.as_ref();
    let radiance = vec![[1.0; 3]; mesh.positions.len()];
    let view = ViewScene::new(&mesh, &radiance);
    let settings =
        ViewSettings { width: 128, height: 128, spp: 4, seed: 0, max_depth: 8, mode: ViewMode::ReflectMirrors };
    let camera = PinholeCamera::new(&scene.camera, settings.width, settings.height);
    let recorder = RecordingCaster::new(caster);
    let (_, stats) = render_view(&view, &camera, &recorder, &settings, &|_, _| {});
    let batches = recorder.into_batches();
    let mut group = c.benchmark_group("view_pass");
    group.throughput(Throughput::Elements(stats.camera_rays + stats.reflected_rays));
    group.sample_size(20);
    group.bench_function("128x128 at 4 spp", |b| {
        b.iter(|| black_box(render_view(&view, &camera, caster, &settings, &|_, _| {}).1))
    });
    group.bench_function("bare embree intersect, same rays", |b| {
        b.iter_batched_ref(|| stage(caster, &batches), |r| black_box(bare_loop(r)), criterion::BatchSize::LargeInput)
    });
    group.finish();
}

fn path_tracer(c: &mut Criterion) {
    let (scene, mesh) = setup();
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let caster = caster.as_ref();
    let path_scene = PathScene::new(&mesh);
    let settings = PathSettings {
        width: 64,
        height: 64,
        spp: 4,
        seed: 0,
        max_bounces: 1024,
        max_seconds: f64::INFINITY,
        interrupt: None,
    };
    let camera = PinholeCamera::new(&scene.camera, settings.width, settings.height);
    let trace = |caster: &dyn RayCaster| render_path(&path_scene, &camera, caster, &settings, &mut |_| {}, &|_, _| {});
    let recorder = RecordingCaster::new(caster);
    let (_, stats) = trace(&recorder);
    let batches = recorder.into_batches();
    let mut group = c.benchmark_group("path_tracer");
    group.throughput(Throughput::Elements(stats.camera_rays + stats.bounce_rays + stats.shadow_rays));
    group.sample_size(20);
    group.bench_function("64x64 at 4 spp", |b| b.iter(|| black_box(trace(caster).1)));
    group.bench_function("bare embree intersect and occluded, same rays", |b| {
        b.iter_batched_ref(|| stage(caster, &batches), |r| black_box(bare_loop(r)), criterion::BatchSize::LargeInput)
    });
    group.finish();
}

criterion_group!(benches, first_pass, view_pass, path_tracer);
criterion_main!(benches);
