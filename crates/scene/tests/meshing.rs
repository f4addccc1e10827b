//! Meshing: edges no longer than the target, conforming within a surface, area preserved.

use std::collections::HashMap;

use espelho_scene::{MaterialKind, Mesh, MeshSettings, Scene};
use glam::DVec3;

fn distance_to_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
    p.distance(a + t * (b - a))
}

/// Checks every property the mesher promises, for every surface of `scene`.
fn check_mesh(scene: &Scene, settings: &MeshSettings) -> Mesh {
    let mesh = Mesh::build(scene, settings);
    for (s, surface) in scene.surfaces.iter().enumerate() {
        let target = scene.edge_overrides[s].unwrap_or(match scene.material_of(surface).kind {
            MaterialKind::Diffuse => settings.max_edge,
            MaterialKind::Mirror => settings.mirror_max_edge,
        });
        let size = espelho_scene::polygon::diameter(&surface.corners);
        let elements = &mesh.elements[mesh.surface_elements[s].start as usize..mesh.surface_elements[s].end as usize];
        let mut area = 0.0;
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        for e in elements {
            assert_eq!(e.surface as usize, s);
            let c = mesh.corners(e);
            // Same winding as the surface.
            assert!((c[1] - c[0]).cross(c[2] - c[0]).dot(surface.normal) > 0.0, "surface {s}: flipped element");
            area += e.area;
            for k in 0..3 {
                let (a, b) = (e.vertices[k], e.vertices[(k + 1) % 3]);
                assert!(mesh.vertex_surface[a as usize] as usize == s, "vertex shared across surfaces");
                let length = mesh.positions[a as usize].distance(mesh.positions[b as usize]);
                assert!(length <= target * (1.0 + 1e-12), "surface {s}: edge {length} longer than {target}");
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!((area - surface.area).abs() <= 1e-9 * surface.area, "surface {s}: area {area} != {}", surface.area);
        let n = surface.corners.len();
        for ((a, b), count) in edges {
            assert!(count <= 2, "edge used {count} times");
            if count == 1 {
                // An unshared edge must lie on the polygon's boundary; anything else is a crack or a T-junction.
                let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
                let on_boundary = (0..n).any(|i| {
                    let (c0, c1) = (surface.corners[i], surface.corners[(i + 1) % n]);
                    distance_to_segment(pa, c0, c1) <= 1e-9 * size && distance_to_segment(pb, c0, c1) <= 1e-9 * size
                });
                assert!(on_boundary, "surface {s}: interior edge {pa}-{pb} has one element (T-junction)");
            }
        }
    }
    mesh
}

fn scene_from(obj: &str) -> Scene {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.obj"), obj).unwrap();
    std::fs::write(dir.path().join("s.mtl"), "newmtl w\nKd 0.5 0.5 0.5\nKe 1 1 1\n").unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "mesh = \"s.obj\"\n[camera]\neye = [0.0, 0.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n",
    )
    .unwrap();
    Scene::load(&dir.path().join("s.toml")).unwrap()
}

#[test]
fn builtin_scene_meshes_conformingly() {
    let scene = Scene::builtin();
    for max_edge in [200.0, 60.0, 23.0] {
        let mesh = check_mesh(&scene, &MeshSettings { max_edge, mirror_max_edge: max_edge / 3.0 });
        assert!(!mesh.elements.is_empty());
    }
}

#[test]
fn concave_polygons_pentagons_and_skewed_quads_mesh_conformingly() {
    let obj = "mtllib s.mtl\nusemtl w\n\
        v 0 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nf 1 2 3 4 5 6\n\
        v 3 0 0\nv 5 0 0\nv 5.5 1 0\nv 4 2 0\nv 2.5 1 0\nf 7 8 9 10 11\n\
        v 6 0 0\nv 9 0.5 0\nv 8 2 0\nv 6.2 1.5 0\nf 12 13 14 15\n\
        v 0 -1 0\nv 3 -1 0\nv 0 -3 0\nf 16 18 17\n";
    let scene = scene_from(obj);
    assert_eq!(scene.surfaces.len(), 4);
    for max_edge in [5.0, 0.7, 0.13] {
        check_mesh(&scene, &MeshSettings { max_edge, mirror_max_edge: max_edge });
    }
}

#[test]
fn non_planar_quads_are_split_and_degenerate_faces_dropped() {
    let obj =
        "mtllib s.mtl\nusemtl w\nv 0 0 0\nv 1 0 0\nv 1 1 0.2\nv 0 1 0\nf 1 2 3 4\nv 2 0 0\nv 3 0 0\nv 4 0 0\nf 5 6 7\n";
    let scene = scene_from(obj);
    assert_eq!(scene.surfaces.len(), 2, "the twisted quad becomes two triangles");
    assert_eq!(scene.warnings.len(), 2, "{:?}", scene.warnings);
    assert!(scene.warnings.iter().any(|w| w.contains("s.obj:7") && w.contains("non-planar")));
    assert!(scene.warnings.iter().any(|w| w.contains("s.obj:11") && w.contains("degenerate")));
    check_mesh(&scene, &MeshSettings { max_edge: 0.3, mirror_max_edge: 0.3 });
}

#[test]
fn builtin_scene_is_the_cornell_box_with_a_visible_mirror() {
    let scene = Scene::builtin();
    assert!(scene.has_mirrors());
    let center = DVec3::new(278.0, 274.4, 279.6);
    fn by_object<'a>(scene: &'a Scene, name: &'a str) -> impl Iterator<Item = &'a espelho_scene::Surface> {
        scene.surfaces.iter().filter(move |s| s.object == name)
    }
    // Walls face into the box, the light faces down, the mirror faces up.
    for wall in ["floor", "ceiling", "back_wall", "right_wall", "left_wall"] {
        for s in by_object(&scene, wall) {
            let c = s.corners.iter().copied().sum::<DVec3>() / s.corners.len() as f64;
            assert!((center - c).dot(s.normal) > 0.0, "{wall} faces out");
        }
    }
    assert!(by_object(&scene, "light").all(|s| s.normal.y < -0.999 && scene.material_of(s).is_emitter()));
    for mirror in ["floor_mirror", "block_mirror"] {
        assert_eq!(by_object(&scene, mirror).count(), 1);
        assert!(
            by_object(&scene, mirror).all(|s| s.normal.y > 0.999 && scene.material_of(s).kind == MaterialKind::Mirror)
        );
    }
    // Blocks face out of themselves.
    for block in ["short_block", "tall_block"] {
        let faces: Vec<_> = by_object(&scene, block).collect();
        assert_eq!(faces.len(), 5);
        let all: Vec<DVec3> = faces.iter().flat_map(|s| s.corners.iter().copied()).collect();
        let bc = all.iter().copied().sum::<DVec3>() / all.len() as f64;
        for s in faces {
            let c = s.corners.iter().copied().sum::<DVec3>() / 4.0;
            assert!((c - bc).dot(s.normal) > 0.0, "{block} face points inwards");
        }
    }
    // The red wall is the one non-planar face, split in two.
    assert_eq!(by_object(&scene, "left_wall").count(), 2);
    assert_eq!(scene.warnings.len(), 1);
}

#[test]
fn edge_lengths_by_object_and_material_override_the_settings() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "mtllib s.mtl\no a\nusemtl w\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n\
               o b\nusemtl m\nv 2 0 0\nv 3 0 0\nv 3 1 0\nv 2 1 0\nf 5 6 7 8\n\
               o c\nusemtl m\nv 4 0 0\nv 5 0 0\nv 5 1 0\nv 4 1 0\nf 9 10 11 12\n";
    std::fs::write(dir.path().join("s.obj"), obj).unwrap();
    std::fs::write(dir.path().join("s.mtl"), "newmtl w\nKd 0.5 0.5 0.5\nKe 1 1 1\nnewmtl m\nillum 3\nKs 0.9 0.9 0.9\n")
        .unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "mesh = \"s.obj\"\n[camera]\neye = [0.0, 0.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n\
         [meshing.edges]\nm = 0.5\nc = 0.1\n",
    )
    .unwrap();
    let scene = Scene::load(&dir.path().join("s.toml")).unwrap();
    // Material `m` gives b 0.5; object c's own 0.1 wins over its material's.
    assert_eq!(scene.edge_overrides, vec![None, Some(0.5), Some(0.1)]);
    let mesh = check_mesh(&scene, &MeshSettings { max_edge: 2.0, mirror_max_edge: 2.0 });
    let count = |s: usize| mesh.surface_elements[s].len();
    assert_eq!(count(0), 2, "a keeps the settings' edge");
    assert!(count(2) > 10 * count(1), "c is finer than b: {} vs {}", count(2), count(1));
}

#[test]
fn many_faces_of_one_kind_give_one_warning_for_the_kind() {
    // Five twisted quads: one warning naming the first, the count and the first lines.
    let mut obj = String::from("mtllib s.mtl\nusemtl w\n");
    for k in 0..5 {
        let x = 3 * k;
        obj += &format!("v {x} 0 0\nv {} 0 0\nv {} 1 0.2\nv {x} 1 0\nf -4 -3 -2 -1\n", x + 1, x + 1);
    }
    let scene = scene_from(&obj);
    assert_eq!(scene.surfaces.len(), 10, "every twisted quad becomes two triangles");
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    let w = &scene.warnings[0];
    assert!(
        w.contains("s.obj:7: non-planar face split") && w.contains("and 4 more faces like it, lines 7, 12, 17"),
        "{w}"
    );
}
