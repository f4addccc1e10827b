//! Interiors lit indirectly, against the path tracer (the interiors issue): a room of
//! pillars behind a partition, lit only through a doorway from a lit room beside
//! it: many concave junctions and contact lines, light that is far from uniform,
//! most of it after two or more bounces. The stochastic Jacobi first pass must give
//! every surface the mean radiance the path tracer sees there, within the noise of
//! both and the mesh's discretisation error.

use espelho_radiosity::{FirstPassMethod, JacobiSolver, Solution, SolverSettings};
use espelho_raycast::sampling::{cosine_ray_from_element, Sampler};
use espelho_raycast::{each_backend, Backend, RayCaster};
use espelho_scene::builder::ObjBuilder;
use espelho_scene::{Mesh, Scene};
use espelho_view::path::{radiance_along, PathScene};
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
    obj.polygon("light", &[v(0.5, 2.9, 1.0), v(2.5, 2.9, 1.0), v(2.5, 2.9, 3.0), v(0.5, 2.9, 3.0)]);
    let mtl = "newmtl wall\nKd 0.75 0.7 0.65\nnewmtl pillar\nKd 0.5 0.6 0.7\nnewmtl light\nKd 0 0 0\nKe 10 10 10\n";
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

fn jacobi(scene: &Scene, mesh: &Mesh, caster: &dyn RayCaster, settings: SolverSettings) -> Vec<[f64; 3]> {
    let solver = JacobiSolver::new(scene, mesh, settings);
    let solution: Solution = solver.solve(caster, &mut |_, _| {});
    assert!(solution.noise.is_some(), "two walks or more");
    solver.shown_radiance(&solution)
}

#[test]
fn the_jacobi_first_pass_gives_every_surface_of_an_interior_the_path_tracers_mean() {
    let (scene, solids) = colonnade();
    let mesh = Mesh::build(&scene, &scene.meshing().mesh_settings(&scene));
    let hidden = hidden_elements(&scene, &mesh, &solids);
    assert!(hidden.iter().filter(|&&h| h).count() >= 20, "contact lines cut the hidden parts apart");
    // The path tracer's means once (it agrees with itself on every backend: tests/path_tracer.rs).
    let embree = Backend::EMBREE.build(&mesh).unwrap();
    let area = surface_means(&mesh, scene.surfaces.len(), &vec![[0.0; 3]; mesh.positions.len()], &hidden);
    let truth: Vec<Option<(f64, f64)>> = (0..scene.surfaces.len())
        .map(|s| (area[s].0 >= 0.1).then(|| path_traced_mean(&mesh, embree.as_ref(), s, POINTS, &hidden)))
        .collect();
    let brightest = truth.iter().flatten().map(|t| t.0).fold(0.0, f64::max);
    each_backend(|backend| {
        let caster = backend.build(&mesh).unwrap();
        let settings = SolverSettings {
            method: FirstPassMethod::Jacobi,
            noise: 1e-2,
            max_seconds: f64::INFINITY,
            ..SolverSettings::default()
        };
        let radiance = jacobi(&scene, &mesh, caster.as_ref(), settings);
        let means = surface_means(&mesh, scene.surfaces.len(), &radiance, &hidden);
        let (mut compared, mut dark_side) = (0, 0);
        // The dark room's surfaces together: Σ A L of each, and the path tracer's variance of that sum.
        let (mut dark, mut dark_truth, mut dark_variance) = (0.0, 0.0, 0.0);
        for (s, &(area, mean)) in means.iter().enumerate() {
            // Surfaces large enough for a mean to say something, and lit at all.
            let Some((truth, sigma)) = truth[s].filter(|t| t.0 >= 1e-3 * brightest) else { continue };
            // Four of the path tracer's standard errors and 2% for the mesh (0.25-unit
            // elements re-emit what they hold uniformly; the noise of the first pass
            // at 1e-2 per vertex is a tenth of that on a surface's mean).
            let tolerance = 4.0 * sigma + 0.02 * truth;
            let corners = &scene.surfaces[s].corners;
            let centre = corners.iter().copied().sum::<DVec3>() / corners.len() as f64;
            eprintln!(
                "{}: surface {s} at {centre:.2}: first pass {mean:.4}, path tracer {truth:.4} ± {sigma:.4}",
                backend.name()
            );
            assert!(
                (mean - truth).abs() <= tolerance,
                "{}: surface {s} at {centre}: first pass {mean}, path tracer {truth} ± {sigma}",
                backend.name()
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
        eprintln!("{}: the dark room: first pass {dark:.4}, path tracer {dark_truth:.4} ± {sigma:.4}", backend.name());
        assert!(
            (dark - dark_truth).abs() <= 3.0 * sigma + 0.01 * dark_truth,
            "{}: the dark room's Σ A L: first pass {dark}, path tracer {dark_truth} ± {sigma}",
            backend.name()
        );
        assert!(compared >= 20 && dark_side >= 10, "{compared} surfaces compared, {dark_side} in the dark room");
    });
}
