//! Interiors lit indirectly, against the path tracer (the interiors issue): a room of
//! pillars behind a partition, lit only through a doorway from a lit room beside
//! it: many concave junctions and contact lines, light that is far from uniform,
//! most of it after two or more bounces. The stochastic Jacobi first pass must give
//! every surface the mean radiance the path tracer sees there, within the noise of
//! both and the mesh's discretisation error.

use espelho_radiosity::{FirstPassMethod, Importance, JacobiSolver, Solution, SolverSettings};
use espelho_raycast::sampling::{cosine_ray_from_element, Sampler};
use espelho_raycast::{each_backend, Backend, RayCaster};
use espelho_scene::builder::ObjBuilder;
use espelho_scene::{Camera, Mesh, Scene};
use espelho_view::path::{radiance_along, PathScene};
use espelho_view::seen::seen_by_camera;
use glam::DVec3;

/// Adds the six faces of the box `lo`–`hi`, facing out (`inward`: facing in, a room).
fn add_box(obj: &mut ObjBuilder, material: &str, lo: DVec3, hi: DVec3, inward: bool) {
    obj.object(&format!("box{:?}{:?}", lo.to_array(), hi.to_array()));
    let c = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    let (a, b) = (lo, hi);
    let mut faces = [
        vec![c(a.x, a.y, a.z), c(b.x, a.y, a.z), c(b.x, a.y, b.z), c(a.x, a.y, b.z)], // bottom, facing down
        vec![c(a.x, b.y, a.z), c(a.x, b.y, b.z), c(b.x, b.y, b.z), c(b.x, b.y, a.z)], // top, up
        vec![c(a.x, a.y, a.z), c(a.x, a.y, b.z), c(a.x, b.y, b.z), c(a.x, b.y, a.z)], // x = lo, facing −x
        vec![c(b.x, a.y, a.z), c(b.x, b.y, a.z), c(b.x, b.y, b.z), c(b.x, a.y, b.z)], // x = hi, +x
        vec![c(a.x, a.y, a.z), c(a.x, b.y, a.z), c(b.x, b.y, a.z), c(b.x, a.y, a.z)], // z = lo, −z
        vec![c(a.x, a.y, b.z), c(b.x, a.y, b.z), c(b.x, b.y, b.z), c(a.x, b.y, b.z)], // z = hi, +z
    ];
    for face in &mut faces {
        if inward {
            face.reverse();
        }
        obj.polygon(material, face);
    }
}

/// The colonnade: a room 8 × 3 × 4 cut by a partition at x = 3 with a doorway
/// (z in [1.5, 2.5], up to y = 2); a panel under the lit room's ceiling, facing
/// down; four pillars from floor to ceiling in the dark room.
fn colonnade() -> (Scene, Vec<(DVec3, DVec3)>) {
    colonnade_lit(false)
}

/// [`colonnade`], where `both_lit` with its first room's panel four times as bright
/// and a second panel under the pillared room's ceiling.
fn colonnade_lit(both_lit: bool) -> (Scene, Vec<(DVec3, DVec3)>) {
    let v = DVec3::new;
    let mut obj = ObjBuilder::default();
    add_box(&mut obj, "wall", v(0.0, 0.0, 0.0), v(8.0, 3.0, 4.0), true);
    let mut solids = vec![
        (v(3.0, 0.0, 0.0), v(3.2, 3.0, 1.5)),
        (v(3.0, 0.0, 2.5), v(3.2, 3.0, 4.0)),
        (v(3.0, 2.0, 1.5), v(3.2, 3.0, 2.5)),
    ];
    for (x, z) in [(5.0, 1.0), (6.5, 1.0), (5.0, 2.6), (6.5, 2.6)] {
        solids.push((v(x, 0.0, z), v(x + 0.4, 3.0, z + 0.4)));
    }
    for (k, &(lo, hi)) in solids.iter().enumerate() {
        add_box(&mut obj, if k < 3 { "wall" } else { "pillar" }, lo, hi, false);
    }
    let first = if both_lit { "bright" } else { "light" };
    obj.polygon(first, &[v(0.5, 2.9, 1.0), v(2.5, 2.9, 1.0), v(2.5, 2.9, 3.0), v(0.5, 2.9, 3.0)]);
    if both_lit {
        obj.polygon("light", &[v(5.5, 2.9, 1.5), v(7.5, 2.9, 1.5), v(7.5, 2.9, 2.5), v(5.5, 2.9, 2.5)]);
    }
    let mtl = "newmtl wall\nKd 0.75 0.7 0.65\nnewmtl pillar\nKd 0.5 0.6 0.7\nnewmtl light\nKd 0 0 0\nKe 10 10 10\nnewmtl bright\nKd 0 0 0\nKe 40 40 40\n";
    (obj.try_scene_with(mtl, "[meshing]\nmax_edge = 0.25\n").unwrap_or_else(|e| panic!("{e}")), solids)
}

/// Which elements no light can reach, by the scene's own geometry: those whose
/// centroid lies on or in a solid box other than their own, or, for a box's own
/// faces, on the room's walls (the partition's ends against them).
fn hidden_elements(scene: &Scene, mesh: &Mesh, solids: &[(DVec3, DVec3)]) -> Vec<bool> {
    let within = |p: DVec3, (lo, hi): (DVec3, DVec3)| p.cmpge(lo - 1e-9).all() && p.cmple(hi + 1e-9).all();
    let on_room = |p: DVec3| {
        let (lo, hi) = (DVec3::ZERO, DVec3::new(8.0, 3.0, 4.0));
        (0..3).any(|k| (p[k] - lo[k]).abs() < 1e-9 || (p[k] - hi[k]).abs() < 1e-9)
    };
    let name = |(lo, hi): (DVec3, DVec3)| format!("box{:?}{:?}", lo.to_array(), hi.to_array());
    (0..mesh.elements.len())
        .map(|e| {
            let object = &scene.surfaces[mesh.elements[e].surface as usize].object;
            let c = mesh.centroid(e);
            let own_solid = solids.iter().any(|&b| &name(b) == object);
            solids.iter().any(|&b| &name(b) != object && within(c, b)) || (own_solid && on_room(c))
        })
        .collect()
}

/// Each surface's visible area and area-mean radiance of the first pass's vertex
/// radiance over it, interpolated over its elements as the view pass interpolates it.
fn surface_means(mesh: &Mesh, surfaces: usize, radiance: &[[f64; 3]], hidden: &[bool]) -> Vec<(f64, f64)> {
    let mut sums = vec![(0.0, 0.0); surfaces];
    for (element, _) in mesh.elements.iter().zip(hidden).filter(|(_, &h)| !h) {
        let mean: f64 = element.vertices.iter().map(|&v| radiance[v as usize].iter().sum::<f64>()).sum::<f64>() / 3.0;
        let s = &mut sums[element.surface as usize];
        s.0 += element.area;
        s.1 += element.area * mean;
    }
    sums.into_iter().map(|(a, l)| (a, if a > 0.0 { l / a } else { 0.0 })).collect()
}

/// The path tracer's mean outgoing radiance of surface `s` (channels summed), and
/// its standard error: `L_e + ρ L_in` at `points` uniform points of its visible part,
/// each looking along one cosine-distributed direction.
fn path_traced_mean(mesh: &Mesh, caster: &dyn RayCaster, s: usize, points: u32, hidden: &[bool]) -> (f64, f64) {
    let paths = PathScene::new(mesh);
    let elements: Vec<usize> =
        (0..mesh.elements.len()).filter(|&e| mesh.elements[e].surface as usize == s && !hidden[e]).collect();
    let mut cumulative = Vec::with_capacity(elements.len());
    let mut total = 0.0;
    for &e in &elements {
        total += mesh.elements[e].area;
        cumulative.push(total);
    }
    let (mut sum, mut squares) = (0.0, 0.0);
    for i in 0..points {
        let mut rng = Sampler::new(11, s as u64, i as u64);
        let pick = rng.uniform() * total;
        let e = elements[cumulative.partition_point(|&c| c <= pick).min(elements.len() - 1)];
        let ray = cosine_ray_from_element(mesh, e, &mut rng);
        let (incoming, _) = radiance_along(&paths, caster, ray, 1, (13, (s as u64) << 32 | i as u64), 1024);
        let rho = mesh.attributes.reflectance[e];
        let le = mesh.attributes.emitted_radiance[e];
        let x: f64 = (0..3).map(|c| le[c] + rho[c] * incoming[c]).sum();
        sum += x;
        squares += x * x;
    }
    let n = points as f64;
    let mean = sum / n;
    (mean, ((squares / n - mean * mean).max(0.0) / (n - 1.0)).sqrt())
}

/// Points per surface of the path tracer's means.
const POINTS: u32 = 20_000;

/// The camera of the importance tests: in the dark room's far end, looking back
/// at the pillars and the partition (the lit room is out of its sight but for a
/// glimpse through the doorway).
fn dark_room_camera() -> Camera {
    Camera { eye: DVec3::new(7.8, 1.5, 2.0), target: DVec3::new(3.2, 1.0, 2.0), up: DVec3::Y, fov_y_degrees: 50.0 }
}

/// Each vertex's share of a 96 × 64 image from `camera`.
fn seen(mesh: &Mesh, caster: &dyn RayCaster, camera: &Camera) -> Vec<f64> {
    seen_by_camera(mesh, caster, camera, (96, 64), 8)
}

/// The Jacobi first pass's shown radiance, driven by what `camera` sees where one is given.
fn jacobi(
    scene: &Scene,
    mesh: &Mesh,
    caster: &dyn RayCaster,
    settings: SolverSettings,
    camera: Option<&Camera>,
) -> Vec<[f64; 3]> {
    let mut solver = JacobiSolver::new(scene, mesh, settings);
    if let Some(camera) = camera {
        solver = solver.with_seen(&seen(mesh, caster, camera));
        assert!(solver.camera_driven(), "the camera sees the room");
    }
    let solution: Solution = solver.solve(caster, &mut |_, _| {});
    assert!(solution.noise.is_some(), "two walks or more");
    solver.shown_radiance(&solution)
}

/// The path tracer's mean radiance of every surface of the colonnade with a tenth
/// of a square unit visible or more, and its standard error.
type Truth = Vec<Option<(f64, f64)>>;

fn path_traced_truth(scene: &Scene, mesh: &Mesh, hidden: &[bool]) -> Truth {
    // Once, on Embree (the path tracer agrees with itself on every backend: tests/path_tracer.rs).
    let embree = Backend::EMBREE.build(mesh).unwrap();
    let area = surface_means(mesh, scene.surfaces.len(), &vec![[0.0; 3]; mesh.positions.len()], hidden);
    (0..scene.surfaces.len())
        .map(|s| (area[s].0 >= 0.1).then(|| path_traced_mean(mesh, embree.as_ref(), s, POINTS, hidden)))
        .collect()
}

/// Checks the first pass's surface `means` against `truth`, on the surfaces that
/// `compare` takes, and the dark room's light in all; `label` names the run.
/// Returns how many surfaces it compared, and how many of them in the dark room.
fn check_against_truth(
    label: &str,
    scene: &Scene,
    means: &[(f64, f64)],
    truth: &Truth,
    compare: impl Fn(usize) -> bool,
) -> (usize, usize) {
    let brightest = truth.iter().flatten().map(|t| t.0).fold(0.0, f64::max);
    let (mut compared, mut dark_side) = (0, 0);
    // The dark room's surfaces together: Σ A L of each, and the path tracer's variance of that sum.
    let (mut dark, mut dark_truth, mut dark_variance) = (0.0, 0.0, 0.0);
    for (s, &(area, mean)) in means.iter().enumerate() {
        // Surfaces large enough for a mean to say something, and lit at all.
        let Some((truth, sigma)) = truth[s].filter(|t| t.0 >= 1e-3 * brightest && compare(s)) else { continue };
        // Four of the path tracer's standard errors and 2% for the mesh (0.25-unit
        // elements re-emit what they hold uniformly; the noise of the first pass
        // at 1e-2 per vertex is a tenth of that on a surface's mean).
        let tolerance = 4.0 * sigma + 0.02 * truth;
        let corners = &scene.surfaces[s].corners;
        let centre = corners.iter().copied().sum::<DVec3>() / corners.len() as f64;
        eprintln!("{label}: surface {s} at {centre:.2}: first pass {mean:.4}, path tracer {truth:.4} ± {sigma:.4}");
        assert!(
            (mean - truth).abs() <= tolerance,
            "{label}: surface {s} at {centre}: first pass {mean}, path tracer {truth} ± {sigma}"
        );
        compared += 1;
        if centre.x > 3.2 {
            dark_side += 1;
            dark += area * mean;
            dark_truth += area * truth;
            dark_variance += (area * sigma).powi(2);
        }
    }
    // The light that reaches the dark room, all of it after a bounce or more: within
    // 1% and three of the path tracer's standard errors of it (measured: 2.1% low
    // at 0.25-unit elements, 0.4% high at 0.125, so the mesh's error, falling with it).
    let sigma = dark_variance.sqrt();
    eprintln!("{label}: the dark room: first pass {dark:.4}, path tracer {dark_truth:.4} ± {sigma:.4}");
    assert!(
        (dark - dark_truth).abs() <= 3.0 * sigma + 0.01 * dark_truth,
        "{label}: the dark room's Σ A L: first pass {dark}, path tracer {dark_truth} ± {sigma}"
    );
    (compared, dark_side)
}

/// Jacobi settings of the interior tests: to a noise of 1e-2, with no time budget.
fn to_noise(importance: Importance) -> SolverSettings {
    SolverSettings {
        method: FirstPassMethod::Jacobi,
        noise: 1e-2,
        importance,
        max_seconds: f64::INFINITY,
        ..SolverSettings::default()
    }
}

#[test]
fn the_jacobi_first_pass_gives_every_surface_of_an_interior_the_path_tracers_mean() {
    let (scene, solids) = colonnade();
    let mesh = Mesh::build(&scene, &scene.meshing().mesh_settings(&scene));
    let hidden = hidden_elements(&scene, &mesh, &solids);
    assert!(hidden.iter().filter(|&&h| h).count() >= 20, "contact lines cut the hidden parts apart");
    let truth = path_traced_truth(&scene, &mesh, &hidden);
    each_backend(|backend| {
        let caster = backend.build(&mesh).unwrap();
        let radiance = jacobi(&scene, &mesh, caster.as_ref(), to_noise(Importance::Uniform), None);
        let means = surface_means(&mesh, scene.surfaces.len(), &radiance, &hidden);
        let (compared, dark_side) = check_against_truth(backend.name(), &scene, &means, &truth, |_| true);
        assert!(compared >= 20 && dark_side >= 10, "{compared} surfaces compared, {dark_side} in the dark room");
    });
    // Driven by what a camera in the dark room sees, the surfaces it sees keep their
    // means (rays sent by importance carry their element's power over their count).
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let camera = dark_room_camera();
    let radiance = jacobi(&scene, &mesh, caster.as_ref(), to_noise(Importance::Camera), Some(&camera));
    let means = surface_means(&mesh, scene.surfaces.len(), &radiance, &hidden);
    let shares = seen(&mesh, caster.as_ref(), &camera);
    let mut seen_surface = vec![false; scene.surfaces.len()];
    for (v, &w) in shares.iter().enumerate() {
        seen_surface[mesh.vertex_surface[v] as usize] |= w > 0.0;
    }
    let (compared, dark_side) = check_against_truth("camera-driven", &scene, &means, &truth, |s| seen_surface[s]);
    assert!(compared >= 10 && dark_side >= 10, "{compared} surfaces compared, {dark_side} in the dark room");
}

/// Walks' noise where the camera looks, against the rays that bought it: the seen
/// relative RMS standard error squared times the rays cast, after `walks` walks
/// (the variance a ray buys, lower is better).
fn seen_variance_per_ray(
    scene: &Scene,
    mesh: &Mesh,
    caster: &dyn RayCaster,
    importance: Importance,
    walks: u64,
) -> f64 {
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = AtomicBool::new(false);
    let settings = SolverSettings { noise: 1e-9, ..to_noise(importance) };
    let solver = JacobiSolver::new(scene, mesh, settings)
        .with_seen(&seen(mesh, caster, &dark_room_camera()))
        .with_interrupt(&stop);
    let mut at = None;
    solver.solve_observed(caster, &mut |_, _| {}, &mut |s: &Solution| {
        if s.noise.as_ref().is_some_and(|n| n.walks == walks) {
            let seen = s.noise.as_ref().and_then(|n| n.seen_relative_rms_standard_error).expect("a camera was given");
            eprintln!("{importance:?}: seen noise {seen:.4e} after {} rays", s.stats.stochastic.rays);
            at = Some(seen * seen * s.stats.stochastic.rays as f64);
            stop.store(true, Ordering::Relaxed);
        }
    });
    at.expect("the walks ran")
}

#[test]
fn rays_toward_what_the_camera_sees_lower_its_noise_for_the_rays() {
    // Both rooms lit, the camera in the pillared one: by power alone four rays in five
    // leave the panel of a room it sees only through the doorway. Measured: 1.21×
    // lower variance a ray by importance (the bright room's glimpse through the doorway
    // keeps much of the seen noise, and its light is sent by fewer rays); rays sent
    // against the importance (weights inverted) fail it.
    let (scene, _) = colonnade_lit(true);
    let mesh = Mesh::build(&scene, &scene.meshing().mesh_settings(&scene));
    let caster = Backend::EMBREE.build(&mesh).unwrap();
    let uniform = seen_variance_per_ray(&scene, &mesh, caster.as_ref(), Importance::Uniform, 32);
    let camera = seen_variance_per_ray(&scene, &mesh, caster.as_ref(), Importance::Camera, 32);
    eprintln!("seen variance × rays: by power {uniform:.4e}, toward the camera {camera:.4e}: {:.2}×", uniform / camera);
    assert!(camera * 1.1 <= uniform, "by importance {camera:.4e}, by power alone {uniform:.4e}");
}
