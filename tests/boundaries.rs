//! Vertices evaluated where they are (docs/method.md, "Exact unoccluded form
//! factors"). The built-in scene's short block carries a mirror tile 1 mm above its
//! top and 8 mm inside its edges: the block top's boundary vertices lie outside the
//! tile, in the light, and must be lit as the path tracer sees those points. (When
//! boundary vertices were evaluated at the centroid of their elements, every one of
//! these points lay under the tile, and the rim came out dark.)

use espelho_radiosity::{Solver, SolverSettings};
use espelho_raycast::{each_backend, Ray};
use espelho_scene::{Mesh, Scene};
use espelho_view::path::{radiance_along, PathScene};
use glam::DVec3;

#[test]
fn the_block_top_rim_is_lit_as_the_path_tracer_sees_it() {
    each_backend(|backend| {
        let scene = Scene::builtin();
        let meshing = scene.meshing();
        let mesh = Mesh::build(&scene, &meshing.mesh_settings(&scene));
        let caster = backend.build(&mesh).unwrap();
        let settings = SolverSettings { max_seconds: f64::INFINITY, ..Default::default() };
        let solution = Solver::new(&scene, &mesh, settings).solve(caster.as_ref(), &mut |_, _| {});
        let radiance = solution.vertex_radiance();
        // The block's top: the surface at height 165 facing up.
        let top = scene
            .surfaces
            .iter()
            .position(|s| s.normal.y > 0.999 && s.corners.iter().all(|c| (c.y - 165.0).abs() < 1e-9))
            .expect("the short block's top");
        let centre = scene.surfaces[top].corners.iter().copied().sum::<DVec3>() / 4.0;
        let boundary = mesh.boundary_vertices();
        let paths = PathScene::new(&mesh);
        let samples = 8192;
        let mut compared = 0;
        // The rim: boundary vertices on the top's outline (contact lines add boundary
        // vertices inside it too, along the mirror tile's footprint).
        let outline = &scene.surfaces[top].corners;
        let on_rim = |p: DVec3| {
            (0..outline.len()).any(|i| {
                espelho_scene::polygon::distance_to_segment(p, outline[i], outline[(i + 1) % outline.len()]) < 1e-6
            })
        };
        for v in
            mesh.surface_vertices[top].clone().map(|v| v as usize).filter(|&v| boundary[v] && on_rim(mesh.positions[v]))
        {
            // The point a tenth of a millimetre inside the rim, seen from straight above.
            let p = mesh.positions[v];
            let inside = p + (centre - p).normalize() * 0.1;
            let ray =
                Ray { origin: (inside + DVec3::Y * 0.5).as_vec3(), direction: -glam::Vec3::Y, t_min: 0.0, t_max: 1.0 };
            let (mean, variance) = radiance_along(&paths, caster.as_ref(), ray, samples, (7, v as u64), 1024);
            let (truth, sigma) = (mean.iter().sum::<f64>(), variance.iter().sum::<f64>().sqrt());
            let mesh_value: f64 = radiance[v].iter().sum();
            eprintln!("rim vertex {v} at {p}: mesh {mesh_value:.4}, path tracer {truth:.4} ± {sigma:.4}");
            // Four standard errors of the path tracer, and 2% for the first pass: it stops
            // at residual 1e-3 with some indirect light unshot and interpolates it over
            // 60 mm elements (measured: the mesh 0.6% low on the mean, 1.3% at worst).
            // The centroid rule this replaced gave these vertices 0.0004 at most.
            let tolerance = 4.0 * sigma + 0.02 * truth;
            assert!(
                (mesh_value - truth).abs() <= tolerance,
                "rim vertex {v} at {p}: mesh {mesh_value}, path tracer {truth} ± {sigma} (tolerance {tolerance})"
            );
            compared += 1;
        }
        assert!(compared >= 8, "{compared} rim vertices");
    });
}
