mod common;
use common::*;
use espelho_radiosity::SolverSettings;
use espelho_scene::builder::{horizontal_rect, unit_cube_faces, ObjBuilder};

#[test]
fn diag() {
    let mut obj = ObjBuilder::default();
    let names = ["floor", "ceiling", "left", "right", "back", "front"];
    for (face, name) in unit_cube_faces().iter().zip(names) {
        obj.polygon(name, face);
    }
    obj.polygon("light", &horizontal_rect(0.4, 0.6, 0.4, 0.6, 0.999, true));
    let scene = obj.scene(
        "newmtl floor\nKd 0.9 0.9 0.9\nnewmtl ceiling\nKd 0.95 0.95 0.95\nnewmtl left\nKd 0.3 0.3 0.3\n\
         newmtl right\nKd 0.8 0.8 0.8\nnewmtl back\nKd 0.95 0.95 0.95\nnewmtl front\nKd 0.6 0.6 0.6\n\
         newmtl light\nKd 0 0 0\nKe 10 10 10\n",
    );
    let backend = Backend::EMBREE;
    let base = SolverSettings { max_seconds: f64::INFINITY, ..Default::default() };
    let (_, reference) =
        solve_with_patches(backend, &scene, 0.25, 0.5, SolverSettings { overshoot: true, residual: 1e-7, ..base });
    let score = |s: &espelho_radiosity::Solution| {
        let mut e: Vec<f64> = s
            .vertex_radiosity
            .iter()
            .zip(&reference.vertex_radiosity)
            .filter(|(_, r)| r[1] > 0.0)
            .map(|(a, r)| (a[1] / r[1] - 1.0).abs())
            .collect();
        e.sort_by(f64::total_cmp);
        (e.iter().sum::<f64>() / e.len() as f64, e[e.len() * 95 / 100], e[e.len() - 1])
    };
    for (name, s) in [
        ("plain", base),
        ("links", SolverSettings { link_memory_mib: 2048, ..base }),
        ("links gt0", SolverSettings { link_memory_mib: 2048, group_tolerance: 0.0, ..base }),
        ("links reuse0", SolverSettings { link_memory_mib: 2048, link_reuse: 0.0, ..base }),
        (
            "links full",
            SolverSettings { link_memory_mib: 2048, visibility: espelho_radiosity::VisibilityMode::Full, ..base },
        ),
    ] {
        let (mesh, sol) = solve_with_patches(backend, &scene, 0.25, 0.5, s);
        eprintln!(
            "{name}: {:?} shots {} links {:?} patches {} elements {}",
            score(&sol),
            sol.stats.shots,
            sol.stats.links,
            mesh.patches.len(),
            mesh.elements.len()
        );
    }
}
