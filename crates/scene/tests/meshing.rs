//! Meshing: edges no longer than the target, conforming within a surface, area preserved.

use std::collections::HashMap;

use espelho_scene::polygon::distance_to_segment;
use espelho_scene::{MaterialKind, Mesh, MeshSettings, Scene};
use glam::DVec3;

/// Checks every property the mesher promises, for every surface of `scene`.
fn check_mesh(scene: &Scene, settings: &MeshSettings) -> Mesh {
    let mesh = Mesh::build(scene, settings);
    check_built(scene, settings, &mesh);
    mesh
}

/// [`check_mesh`] of a mesh made already (built with `settings`, or refined from one
/// that was): edges within the targets, windings kept, area preserved, no vertex
/// shared across surfaces, and no T-junction.
fn check_built(scene: &Scene, settings: &MeshSettings, mesh: &Mesh) {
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
            // Same winding as the surface (on a curved one, as its vertices' normals).
            let up = if surface.planar {
                surface.normal
            } else {
                e.vertices.iter().map(|&v| mesh.vertex_normal[v as usize]).sum::<DVec3>()
            };
            assert!((c[1] - c[0]).cross(c[2] - c[0]).dot(up) > 0.0, "surface {s}: flipped element");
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
        // The surface's boundary: the edges of its triangulation that one triangle uses.
        let mut uses: HashMap<(usize, usize), u32> = HashMap::new();
        for t in &surface.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let boundary: Vec<(DVec3, DVec3)> =
            uses.iter().filter(|(_, &n)| n == 1).map(|(&(a, b), _)| (surface.corners[a], surface.corners[b])).collect();
        // Contact lines split a surface into pieces with vertices of their own: an
        // unshared edge inside the surface must then be matched, end for end, by an
        // unshared edge of another piece (the same line seen from its other side).
        let unshared: Vec<(DVec3, DVec3)> = edges
            .iter()
            .filter(|(_, &count)| count == 1)
            .map(|(&(a, b), _)| (mesh.positions[a as usize], mesh.positions[b as usize]))
            .collect();
        let same = |p: DVec3, q: DVec3| p.distance(q) <= 1e-9 * size;
        for ((a, b), count) in edges {
            assert!(count <= 2, "edge used {count} times");
            if count == 1 {
                // An unshared edge must lie on the polygon's boundary; anything else is a crack or a T-junction.
                let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
                let on_boundary = boundary.iter().any(|&(c0, c1)| {
                    distance_to_segment(pa, c0, c1) <= 1e-9 * size && distance_to_segment(pb, c0, c1) <= 1e-9 * size
                });
                let matched = unshared
                    .iter()
                    .filter(|&&(p, q)| (same(p, pa) && same(q, pb)) || (same(p, pb) && same(q, pa)))
                    .count()
                    == 2;
                assert!(on_boundary || matched, "surface {s}: interior edge {pa}-{pb} has one element (T-junction)");
            }
        }
    }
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
        let mesh = check_mesh(&scene, &MeshSettings::elements(max_edge, max_edge / 3.0));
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
        check_mesh(&scene, &MeshSettings::elements(max_edge, max_edge));
    }
}

#[test]
fn non_planar_quads_are_split_and_degenerate_faces_dropped() {
    let obj =
        "mtllib s.mtl\nusemtl w\nv 0 0 0\nv 1 0 0\nv 1 1 0.2\nv 0 1 0\nf 1 2 3 4\nv 2 0 0\nv 3 0 0\nv 4 0 0\nf 5 6 7\n";
    let scene = scene_from(obj);
    // The twisted quad becomes two triangles, which bend by 11° and so are joined
    // again into one curved surface (below the default crease angle).
    assert_eq!(scene.surfaces.len(), 1);
    assert!(!scene.surfaces[0].planar && scene.surfaces[0].shading_normals.is_some());
    assert_eq!(scene.surfaces[0].triangles.len(), 2);
    assert_eq!(scene.warnings.len(), 2, "{:?}", scene.warnings);
    assert!(scene.warnings.iter().any(|w| w.contains("s.obj:7") && w.contains("non-planar")));
    assert!(scene.warnings.iter().any(|w| w.contains("s.obj:11") && w.contains("degenerate")));
    check_mesh(&scene, &MeshSettings::elements(0.3, 0.3));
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
    // The red wall is the one non-planar face, split in two and joined again into a
    // curved surface (its halves bend by 0.3°).
    assert_eq!(by_object(&scene, "left_wall").count(), 1);
    assert!(by_object(&scene, "left_wall").all(|s| !s.planar && s.triangles.len() == 2));
    // Nothing else is joined: every other face (of 18) is its own surface.
    assert_eq!(scene.surfaces.len(), 18);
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
    let mesh = check_mesh(&scene, &MeshSettings::elements(2.0, 2.0));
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
    assert_eq!(scene.surfaces.len(), 5, "every twisted quad becomes two triangles, joined again");
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    let w = &scene.warnings[0];
    assert!(
        w.contains("s.obj:7: non-planar face split") && w.contains("and 4 more faces like it, lines 7, 12, 17"),
        "{w}"
    );
}

/// A scene from an OBJ, an MTL and extra scene-file lines (after the camera).
fn scene_with(obj: &str, mtl: &str, extra: &str) -> Result<Scene, espelho_scene::SceneError> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.obj"), obj).unwrap();
    std::fs::write(dir.path().join("s.mtl"), mtl).unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        format!(
            "mesh = \"s.obj\"\n[camera]\neye = [0.0, 0.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n{extra}"
        ),
    )
    .unwrap();
    Scene::load(&dir.path().join("s.toml"))
}

const MTL: &str = "newmtl w\nKd 0.5 0.5 0.5\nKe 1 1 1\nnewmtl g\nKd 0.2 0.8 0.2\nnewmtl m\nillum 3\nKs 0.9 0.9 0.9\n";

/// A unit cube centred on the origin, each side two triangles, wound outwards; every
/// triangle its own copy of its corners (as some exporters write them).
fn cube_of_triangles() -> String {
    let mut obj = String::from("mtllib s.mtl\nusemtl w\n");
    let c = |i: u32| DVec3::new((i & 1) as f64 - 0.5, ((i >> 1) & 1) as f64 - 0.5, ((i >> 2) & 1) as f64 - 0.5);
    for side in [[0u32, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]] {
        for tri in [[side[0], side[1], side[2]], [side[0], side[2], side[3]]] {
            for v in tri {
                let p = c(v);
                obj += &format!("v {} {} {}\n", p.x, p.y, p.z);
            }
            obj += "f -3 -2 -1\n";
        }
    }
    obj
}

#[test]
fn a_cube_of_twelve_triangles_is_six_square_surfaces() {
    let scene = scene_with(&cube_of_triangles(), MTL, "").unwrap();
    assert_eq!(scene.surfaces.len(), 6);
    for s in &scene.surfaces {
        assert!(s.planar && s.shading_normals.is_none(), "a cube's sides are flat");
        assert!(s.is_convex_quad(), "two triangles of a square make the square again");
        assert!((s.area - 1.0).abs() < 1e-12);
        // Outward.
        let c = s.corners.iter().copied().sum::<DVec3>() / 4.0;
        assert!(c.dot(s.normal) > 0.0);
    }
    let mesh = check_mesh(&scene, &MeshSettings::elements(0.3, 0.3));
    // Vertices are shared inside each side: 5 × 5 grid points (4 × 4 cells of ≤ 0.3 diagonal... or finer).
    for s in 0..6 {
        let r = &mesh.surface_vertices[s];
        let cells = mesh.surface_elements[s].len() / 2;
        let side = (cells as f64).sqrt().round() as usize;
        assert_eq!(side * side, cells);
        assert_eq!(r.len(), (side + 1) * (side + 1), "side {s}: a seam between its two triangles");
    }
    // With a crease angle of 0 only coplanar faces join: still six.
    assert_eq!(scene_with(&cube_of_triangles(), MTL, "[meshing]\ncrease_angle = 0\n").unwrap().surfaces.len(), 6);
}

/// A UV sphere of radius 1: `rings` latitude bands, `sides` longitude segments; poles
/// as triangle fans, every other band quads. Optionally with `vn` (the exact normal).
fn uv_sphere(
    rings: usize,
    sides: usize,
    material: &str,
    normals: bool,
    group: &dyn Fn(usize) -> &'static str,
) -> String {
    let mut obj = format!("mtllib s.mtl\nusemtl {material}\n");
    let point = |i: usize, j: usize| {
        let theta = std::f64::consts::PI * i as f64 / rings as f64;
        let phi = std::f64::consts::TAU * j as f64 / sides as f64;
        DVec3::new(theta.sin() * phi.cos(), theta.cos(), -theta.sin() * phi.sin())
    };
    let index = |i: usize, j: usize| -> usize {
        match i {
            0 => 1,
            i if i == rings => 2 + (rings - 1) * sides,
            i => 2 + (i - 1) * sides + j % sides,
        }
    };
    // The points of a unit sphere at the origin are their own normals.
    for keyword in if normals { &["v", "vn"][..] } else { &["v"][..] } {
        obj += &format!("{keyword} 0 1 0\n");
        for i in 1..rings {
            for j in 0..sides {
                let p = point(i, j);
                obj += &format!("{keyword} {} {} {}\n", p.x, p.y, p.z);
            }
        }
        obj += &format!("{keyword} 0 -1 0\n");
    }
    let corner = |k: usize| if normals { format!("{k}//{k}") } else { k.to_string() };
    for i in 0..rings {
        obj += group(i);
        for j in 0..sides {
            let (a, b, c, d) = (index(i, j), index(i + 1, j), index(i + 1, j + 1), index(i, j + 1));
            if i == 0 {
                obj += &format!("f {} {} {}\n", corner(a), corner(b), corner(c));
            } else if i == rings - 1 {
                obj += &format!("f {} {} {}\n", corner(a), corner(b), corner(d));
            } else {
                obj += &format!("f {} {} {} {}\n", corner(a), corner(b), corner(c), corner(d));
            }
        }
    }
    obj
}

#[test]
fn a_tessellated_sphere_is_one_smooth_surface_with_radial_normals() {
    let obj = uv_sphere(12, 24, "w", false, &|_| "");
    let scene = scene_with(&obj, MTL, "").unwrap();
    assert_eq!(scene.surfaces.len(), 1, "{} surfaces", scene.surfaces.len());
    let s = &scene.surfaces[0];
    assert!(!s.planar);
    let normals = s.shading_normals.as_ref().expect("smooth");
    for (p, n) in s.corners.iter().zip(normals) {
        // Angle-weighted normals of a UV sphere are radial to within a degree.
        assert!(n.dot(p.normalize()) > 1f64.to_radians().cos(), "normal {n} at {p}");
    }
    assert_eq!(s.corners.len(), 2 + 11 * 24, "every vertex shared once");
    let mesh = check_mesh(&scene, &MeshSettings::elements(0.2, 0.2));
    // Interpolated normals inside elements stay close to radial too.
    for e in 0..mesh.elements.len() {
        let n = mesh.shading_normal(e, 1.0 / 3.0, 1.0 / 3.0);
        assert!(n.dot(mesh.centroid(e).normalize()) > 2f64.to_radians().cos());
    }
    // A crease angle below every bend makes every face flat and its own.
    let flat = scene_with(&obj, MTL, "[meshing]\ncrease_angle = 1\n").unwrap();
    assert_eq!(flat.surfaces.len(), 12 * 24);
    assert!(flat.surfaces.iter().all(|s| s.planar && s.shading_normals.is_none()));
    // `s off` does the same; two smoothing groups make two surfaces.
    let off = scene_with(&uv_sphere(12, 24, "w", false, &|_| "s off\n"), MTL, "").unwrap();
    assert_eq!(off.surfaces.len(), 12 * 24);
    let halves =
        scene_with(&uv_sphere(12, 24, "w", false, &|i| if i < 6 { "s 1\n" } else { "s 2\n" }), MTL, "").unwrap();
    assert_eq!(halves.surfaces.len(), 2);
}

#[test]
fn given_vertex_normals_decide_where_a_surface_is_smooth() {
    // A sphere of 4 bands and 8 sides: its faces bend by far more than a crease angle
    // of 1°, but its `vn` are the exact normals, shared by neighbouring faces: one
    // smooth surface with them.
    let obj = uv_sphere(4, 8, "w", true, &|_| "");
    let scene = scene_with(&obj, MTL, "[meshing]\ncrease_angle = 1\n").unwrap();
    assert_eq!(scene.surfaces.len(), 1);
    let s = &scene.surfaces[0];
    for (p, n) in s.corners.iter().zip(s.shading_normals.as_ref().unwrap()) {
        assert!((n - p.normalize()).length() < 1e-9, "the file's normal is used: {n} at {p}");
    }
    // Without them the same faces are all creases.
    let without = scene_with(&uv_sphere(4, 8, "w", false, &|_| ""), MTL, "[meshing]\ncrease_angle = 1\n").unwrap();
    assert_eq!(without.surfaces.len(), 32);
}

#[test]
fn mirrors_join_only_where_coplanar_but_share_normals_where_smooth() {
    let obj = uv_sphere(12, 24, "m", false, &|_| "") + "usemtl w\nv 5 5 5\nv 6 5 5\nv 5 6 5\nf -3 -2 -1\n";
    let scene = scene_with(&obj, MTL, "").unwrap();
    let mirrors: Vec<_> = scene.surfaces.iter().filter(|s| scene.material_of(s).kind == MaterialKind::Mirror).collect();
    assert_eq!(mirrors.len(), 12 * 24, "every facet is its own planar mirror");
    for s in &mirrors {
        assert!(s.planar);
        let normals = s.shading_normals.as_ref().expect("a smooth mirror has shading normals");
        for (p, n) in s.corners.iter().zip(normals) {
            assert!(n.dot(p.normalize()) > 1f64.to_radians().cos());
        }
    }
}

#[test]
fn faces_of_different_materials_or_windings_are_not_joined() {
    let two = "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl w\nf 1 2 3\nusemtl g\nf 1 3 4\n";
    assert_eq!(scene_with(two, MTL, "").unwrap().surfaces.len(), 2);
    let flipped = "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl w\nf 1 2 3\nf 1 4 3\n";
    assert_eq!(scene_with(flipped, MTL, "").unwrap().surfaces.len(), 2);
    let same = "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl w\nf 1 2 3\nf 1 3 4\n";
    let joined = scene_with(same, MTL, "").unwrap();
    assert_eq!(joined.surfaces.len(), 1);
    assert!(joined.surfaces[0].is_convex_quad());
}

#[test]
fn a_keyhole_face_is_triangulated_and_a_crossing_one_split_into_a_fan_with_a_warning() {
    // A 4 × 4 square with a 2 × 2 hole joined by a bridge: area 12.
    let keyhole = "mtllib s.mtl\nusemtl w\nv 0 0 0\nv 4 0 0\nv 4 4 0\nv 0 4 0\nv 1 1 0\nv 1 3 0\nv 3 3 0\nv 3 1 0\n\
                   f 1 2 3 4 1 5 6 7 8 5\n";
    // The face repeats vertices 1 and 5 by index, as keyhole faces do.
    let scene =
        scene_with(&keyhole.replace("f 1 2 3 4 1 5 6 7 8 5", "v 0 0 0\nv 1 1 0\nf 1 2 3 4 9 5 6 7 8 10"), MTL, "")
            .unwrap();
    assert_eq!(scene.surfaces.len(), 1);
    assert!((scene.surfaces[0].area - 12.0).abs() < 1e-12, "area {}", scene.surfaces[0].area);
    check_mesh(&scene, &MeshSettings::elements(0.4, 0.4));
    let bowtie =
        "mtllib s.mtl\nusemtl w\nv 0 0 0\nv 2 2 0\nv 2 0 0\nv 0 1 0\nf 1 2 3 4\nv 3 0 0\nv 4 0 0\nv 3 1 0\nf 5 6 7\n";
    let scene = scene_with(bowtie, MTL, "").unwrap_or_else(|e| panic!("{e}"));
    let warned: Vec<&String> = scene.warnings.iter().filter(|w| w.contains("crosses itself")).collect();
    assert!(warned.len() == 1 && warned[0].contains("s.obj:7"), "{:?}", scene.warnings);
    // The fan from the first corner: (0,0) (2,2) (2,0), area 2, facing down as it
    // winds, and (0,0) (2,0) (0,1), area 1, facing up; beside the triangle of line 9.
    let mut areas: Vec<(f64, f64)> = scene.surfaces.iter().map(|s| (s.area, s.normal.z)).collect();
    areas.sort_by(|a, b| a.0.total_cmp(&b.0));
    let expected = [(0.5, 1.0), (1.0, 1.0), (2.0, -1.0)];
    assert_eq!(areas.len(), 3, "{areas:?}");
    for ((area, z), (want_area, want_z)) in areas.iter().zip(expected) {
        assert!((area - want_area).abs() < 1e-12 && (z - want_z).abs() < 1e-12, "{areas:?}");
    }
    check_mesh(&scene, &MeshSettings::elements(0.4, 0.4));
}

#[test]
fn the_shipped_smooth_scene_has_its_smooth_surfaces() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/smooth/smooth.toml");
    let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let of = |object: &'static str| scene.surfaces.iter().filter(move |s| s.object == object);
    // The diffuse sphere (by its vn) and the torus (by the crease angle): one curved surface each.
    for object in ["ball", "ring"] {
        assert_eq!(of(object).count(), 1, "{object}");
        assert!(of(object).all(|s| !s.planar && s.shading_normals.is_some()), "{object}");
    }
    // The mirror ball: one planar facet per face, each with the smooth normals of its fan.
    assert_eq!(of("mirror_ball").count(), 16 * 32);
    assert!(of("mirror_ball").all(|s| s.planar && s.shading_normals.is_some()));
    // The box: six flat walls and the light.
    assert_eq!(scene.surfaces.iter().filter(|s| s.planar && s.shading_normals.is_none()).count(), 7);
    let settings = scene.meshing().mesh_settings(&scene);
    check_mesh(&scene, &settings);
}

/// Checks that `mesh.patches` partitions the diffuse elements into patches of one
/// surface each, of no more than `patch_elements` elements, whose
/// elements' centroids span no more than `patch_edge` along any axis of the surface's
/// plane (or of space, on a curved surface), with the patch's area their sum.
fn check_patches(scene: &Scene, mesh: &Mesh, patch_edge: f64, patch_elements: usize) {
    let patches = &mesh.patches;
    let mut seen = vec![0u32; mesh.elements.len()];
    for p in 0..patches.len() {
        let elements = patches.elements_of(p);
        assert!(!elements.is_empty() && elements.len() <= patch_elements);
        let surface = mesh.elements[elements[0] as usize].surface;
        let mut area = 0.0;
        for &e in elements {
            seen[e as usize] += 1;
            assert_eq!(patches.of_element[e as usize] as usize, p);
            assert_eq!(mesh.elements[e as usize].surface, surface, "a patch within one surface");
            area += mesh.elements[e as usize].area;
        }
        assert!((area - patches.area[p]).abs() <= 1e-12 * area);
        if patch_edge > 0.0 {
            let s = &scene.surfaces[surface as usize];
            let centroids: Vec<DVec3> = elements.iter().map(|&e| mesh.centroid(e as usize)).collect();
            let (x, y, z) = if s.planar {
                let u = (s.corners[1] - s.corners[0]).normalize();
                (u, s.normal.cross(u), s.normal)
            } else {
                (DVec3::X, DVec3::Y, DVec3::Z)
            };
            for axis in [x, y, z] {
                let (lo, hi) = centroids
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| (lo.min(c.dot(axis)), hi.max(c.dot(axis))));
                // The grid's axes are the surface's own, so the span along another
                // in-plane axis can be up to √2 longer.
                assert!(hi - lo <= patch_edge * std::f64::consts::SQRT_2 * (1.0 + 1e-9), "patch {p} spans {}", hi - lo);
            }
        } else {
            assert_eq!(elements.len(), 1);
        }
    }
    for (e, &count) in seen.iter().enumerate() {
        let expected = u32::from(!mesh.attributes.is_mirror(e));
        assert_eq!(count, expected, "element {e} in {count} patches");
    }
}

#[test]
fn patches_partition_the_diffuse_elements_by_surface_and_size() {
    let scene = Scene::builtin();
    let settings = scene.meshing().mesh_settings(&scene);
    for factor in [0.0, 1.0, 3.0, 8.0] {
        let patch_edge = factor * settings.max_edge;
        let mesh = Mesh::build(&scene, &MeshSettings { patch_edge, ..settings });
        check_patches(&scene, &mesh, patch_edge, settings.patch_elements);
        let diffuse = (0..mesh.elements.len()).filter(|&e| !mesh.attributes.is_mirror(e)).count();
        if factor == 0.0 {
            assert_eq!(mesh.patches.len(), diffuse);
        }
        if factor == 3.0 {
            // About nine quads (eighteen elements) to a patch where walls are large.
            assert!(mesh.patches.len() * 5 < diffuse, "{} patches for {diffuse} elements", mesh.patches.len());
        }
        if factor == 8.0 {
            // Large cells cut into runs: at most four elements each, so at least a
            // quarter as many patches as elements, and more than without the cut.
            let cut = Mesh::build(&scene, &MeshSettings { patch_edge, patch_elements: 4, ..settings });
            check_patches(&scene, &cut, patch_edge, 4);
            assert!(cut.patches.len() * 4 >= diffuse && cut.patches.len() > mesh.patches.len());
        }
    }
    // Curved and tessellated surfaces: the shipped smooth scene.
    let smooth =
        Scene::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/smooth/smooth.toml")))
            .expect("the shipped smooth scene loads");
    let settings = smooth.meshing().mesh_settings(&smooth);
    let mesh = Mesh::build(&smooth, &settings);
    check_patches(&smooth, &mesh, settings.patch_edge, settings.patch_elements);
}

/// Patches, like the mesh, do not depend on the scene's units: the same elements in
/// the same patches in the same order at ×1e-4 and ×1e4.
#[test]
fn patches_do_not_depend_on_the_units() {
    let scene = Scene::builtin();
    let patches = |factor: f64| {
        let s = MeshSettings { patch_edge: 330.0 * factor, ..MeshSettings::elements(110.0 * factor, 40.0 * factor) };
        let mesh = Mesh::build(&scene.scaled(factor), &s);
        (mesh.patches.offsets.clone(), mesh.patches.elements.clone())
    };
    let unit = patches(1.0);
    assert!(unit.0.len() > 10);
    for factor in [1e-4, 1e4] {
        assert_eq!(patches(factor), unit, "×{factor:e}");
    }
}

/// Contact lines on the built-in scene: the floor is split along the two blocks'
/// footprints and the floor mirror tile's, the ceiling along the light's, the short
/// block's top along its tile's; no element of those surfaces has a corner strictly
/// inside a footprint and another strictly outside, every surface keeps its area, and
/// the surfaces nothing touches are meshed as before.
#[test]
fn contact_lines_split_surfaces_along_what_touches_them() {
    let scene = Scene::builtin();
    let defaults = scene.meshing().mesh_settings(&scene);
    assert!(defaults.contact_lines, "on by default");
    let with = Mesh::build(&scene, &defaults);
    let plain = Mesh::build(&scene, &MeshSettings { contact_lines: false, ..defaults });
    let named = |name: &str| scene.surfaces.iter().position(|s| s.object == name).expect(name);
    // Footprints in the receiving plane, as (x, z) polygons: the blocks' bottoms, the
    // tiles' and the light's outlines.
    let outline_xz = |s: usize| scene.surfaces[s].corners.iter().map(|c| (c.x, c.z)).collect::<Vec<_>>();
    let short_bottom = vec![(130.0, 65.0), (82.0, 225.0), (240.0, 272.0), (290.0, 114.0)];
    let tall_bottom = vec![(423.0, 247.0), (265.0, 296.0), (314.0, 456.0), (472.0, 406.0)];
    let cases = [
        (named("floor"), vec![short_bottom, tall_bottom, outline_xz(named("floor_mirror"))]),
        (named("ceiling"), vec![outline_xz(named("light"))]),
    ];
    let inside = |poly: &[(f64, f64)], x: f64, z: f64| {
        let mut c = false;
        for i in 0..poly.len() {
            let ((ax, az), (bx, bz)) = (poly[i], poly[(i + 1) % poly.len()]);
            if (az > z) != (bz > z) && x < ax + (z - az) / (bz - az) * (bx - ax) {
                c = !c;
            }
        }
        c
    };
    let near_edge = |poly: &[(f64, f64)], p: DVec3| {
        (0..poly.len()).any(|i| {
            let ((ax, az), (bx, bz)) = (poly[i], poly[(i + 1) % poly.len()]);
            distance_to_segment(DVec3::new(p.x, 0.0, p.z), DVec3::new(ax, 0.0, az), DVec3::new(bx, 0.0, bz)) < 1e-6
        })
    };
    for (s, footprints) in &cases {
        let range = with.surface_elements[*s].clone();
        let area: f64 = range.clone().map(|e| with.elements[e as usize].area).sum();
        assert!((area - scene.surfaces[*s].area).abs() <= 1e-9 * area, "surface {s} keeps its area");
        for poly in footprints {
            let mut on_line = 0;
            for e in range.clone() {
                let corners = with.corners(&with.elements[e as usize]);
                let sides: Vec<Option<bool>> = corners
                    .iter()
                    .map(|&p| if near_edge(poly, p) { None } else { Some(inside(poly, p.x, p.z)) })
                    .collect();
                on_line += sides.iter().filter(|s| s.is_none()).count();
                assert!(
                    !(sides.contains(&Some(true)) && sides.contains(&Some(false))),
                    "surface {s}: element {e} straddles a footprint: {corners:?}"
                );
            }
            assert!(on_line >= poly.len(), "surface {s}: the footprint's line is in the mesh");
        }
        // The unsplit mesh does straddle them: the test can fail.
        let straddles = plain.surface_elements[*s].clone().any(|e| {
            let corners = plain.corners(&plain.elements[e as usize]);
            footprints.iter().any(|poly| {
                let sides: Vec<bool> = corners.iter().map(|p| inside(poly, p.x, p.z)).collect();
                sides.contains(&true) && sides.contains(&false)
            })
        });
        assert!(straddles, "surface {s}: the grid straddles its footprints");
    }
    // A wall nothing stands on is meshed exactly as without contact lines.
    let wall = named("back_wall");
    assert_eq!(with.surface_elements[wall].len(), plain.surface_elements[wall].len());
}

/// Contact lines do not depend on the units: the same elements at the same places
/// (relative to the scene's size) at ×1e-4 and ×1e4.
#[test]
fn contact_lines_do_not_depend_on_the_units() {
    let scene = Scene::builtin();
    let mesh = |factor: f64| {
        let s = MeshSettings {
            patch_edge: 180.0 * factor,
            contact_lines: true,
            ..MeshSettings::elements(60.0 * factor, 20.0 * factor)
        };
        Mesh::build(&scene.scaled(factor), &s)
    };
    let unit = mesh(1.0);
    for factor in [1e-4, 1e4] {
        let scaled = mesh(factor);
        assert_eq!(scaled.elements.len(), unit.elements.len(), "×{factor:e}");
        let worst =
            unit.positions.iter().zip(&scaled.positions).map(|(a, b)| (*a - *b / factor).length()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "×{factor:e}: vertices move by {worst}");
        assert!(unit.elements.iter().zip(&scaled.elements).all(|(a, b)| a.vertices == b.vertices), "×{factor:e}");
    }
}

/// Refinement of the built-in scene (contact lines included) at every third diffuse
/// element and every element of the floor, whose contact pieces meet along lines:
/// the refined mesh passes every check of a built one (no T-junction, across the
/// contact lines too, area kept), each new vertex halves its parent edge, each element
/// lies in the old element it descends from and the pieces of an old element cover
/// it, old vertices keep their places, candidates are halved in edge, the element
/// budget holds, and the same call gives the same mesh.
#[test]
fn refined_meshes_conform_and_descend_from_the_mesh_they_refine() {
    use espelho_scene::RefineLimits;
    let scene = Scene::builtin();
    let settings = scene.meshing().mesh_settings(&scene);
    let mesh = Mesh::build(&scene, &settings);
    let floor = (0..scene.surfaces.len())
        .find(|&s| {
            let surface = &scene.surfaces[s];
            surface.normal.y > 0.99 && surface.corners.iter().all(|p| p.y.abs() < 1e-9)
        })
        .expect("a floor");
    let candidates: Vec<u32> = (0..mesh.elements.len() as u32)
        .filter(|&e| !mesh.attributes.is_mirror(e as usize))
        .filter(|&e| e % 3 == 0 || mesh.elements[e as usize].surface as usize == floor)
        .collect();
    let limits = RefineLimits {
        min_edge: settings.max_edge / 8.0,
        max_elements: 1 << 20,
        patch_edge: settings.patch_edge,
        patch_elements: settings.patch_elements,
    };
    let refined = mesh.refine(&scene, &candidates, &limits);
    let new = &refined.mesh;
    assert!(new.elements.len() > mesh.elements.len() + 3 * candidates.len(), "{} elements", new.elements.len());
    assert!(refined.refined.iter().all(|&r| r) && refined.at_min_edge == 0 && refined.over_budget == 0);
    check_built(&scene, &settings, new);
    for (old, &v) in refined.vertex_of_old.iter().enumerate() {
        assert_eq!(mesh.positions[old], new.positions[v as usize]);
    }
    for (v, parents) in refined.vertex_parents.iter().enumerate() {
        if let Some([a, b]) = parents {
            let (pa, pb) = (new.positions[*a as usize], new.positions[*b as usize]);
            assert!(new.positions[v].distance(0.5 * (pa + pb)) <= 1e-12 * pa.length().max(1.0), "vertex {v}");
            assert!((*a as usize) < v && (*b as usize) < v, "parents come first");
        }
    }
    let mut covered = vec![0.0; mesh.elements.len()];
    for (e, element) in new.elements.iter().enumerate() {
        let origin = refined.element_origin[e] as usize;
        covered[origin] += element.area;
        // The centroid lies in the old element (barycentric weights in [0, 1]).
        let [a, b, c] = mesh.corners(&mesh.elements[origin]);
        let p = new.centroid(e);
        let n = (b - a).cross(c - a);
        let weights = [(b - p).cross(c - p).dot(n), (c - p).cross(a - p).dot(n), (a - p).cross(b - p).dot(n)];
        assert!(weights.iter().all(|&w| w >= -1e-9 * n.length_squared()), "element {e} outside its origin {origin}");
    }
    for (e, element) in mesh.elements.iter().enumerate() {
        assert!(
            (covered[e] - element.area).abs() <= 1e-9 * element.area,
            "element {e}: pieces {} of {}",
            covered[e],
            element.area
        );
    }
    // Each candidate's pieces are no longer than half its longest edge.
    let longest = |m: &Mesh, e: usize| {
        let [a, b, c] = m.corners(&m.elements[e]);
        a.distance(b).max(b.distance(c)).max(c.distance(a))
    };
    let mut piece_longest = vec![0.0f64; mesh.elements.len()];
    for e in 0..new.elements.len() {
        let o = refined.element_origin[e] as usize;
        piece_longest[o] = piece_longest[o].max(longest(new, e));
    }
    for &e in &candidates {
        let limit = (0.5 * longest(&mesh, e as usize)).max(limits.min_edge);
        assert!(piece_longest[e as usize] <= limit * (1.0 + 1e-9), "candidate {e}");
    }
    let again = mesh.refine(&scene, &candidates, &limits);
    assert_eq!(again.mesh.positions, new.positions);
    assert_eq!(again.element_origin, refined.element_origin);
    // A budget: refinement stops before passing it.
    let budget = mesh.elements.len() + 200;
    let limited = mesh.refine(&scene, &candidates, &RefineLimits { max_elements: budget, ..limits });
    assert!(limited.mesh.elements.len() <= budget, "{} elements over {budget}", limited.mesh.elements.len());
    assert!(limited.over_budget > 0 && limited.refined.iter().any(|&r| r));
    check_built(&scene, &settings, &limited.mesh);
}

/// Refinement cuts receivers, not shooters: with every diffuse element of the
/// built-in scene refined and patches of at most eight elements, the refined mesh has
/// about as many patches as the mesh it refines (pieces count for their share of the
/// element they were cut from), not four times as many, and every diffuse element is
/// in one.
#[test]
fn refinement_keeps_the_shooting_patches() {
    use espelho_scene::RefineLimits;
    let scene = Scene::builtin();
    let settings = MeshSettings { patch_elements: 8, ..scene.meshing().mesh_settings(&scene) };
    let mesh = Mesh::build(&scene, &settings);
    let candidates: Vec<u32> =
        (0..mesh.elements.len() as u32).filter(|&e| !mesh.attributes.is_mirror(e as usize)).collect();
    let limits = RefineLimits {
        min_edge: settings.max_edge / 8.0,
        max_elements: 1 << 22,
        patch_edge: settings.patch_edge,
        patch_elements: settings.patch_elements,
    };
    let refined = mesh.refine(&scene, &candidates, &limits).mesh;
    assert!(refined.elements.len() >= 4 * mesh.elements.len(), "{} elements", refined.elements.len());
    let (before, after) = (mesh.patches.len() as f64, refined.patches.len() as f64);
    assert!(after <= 1.1 * before && after >= 0.9 * before, "{before} patches became {after}");
    let diffuse = (0..refined.elements.len()).filter(|&e| !refined.attributes.is_mirror(e)).count();
    assert_eq!(refined.patches.elements.len(), diffuse);
    assert!((0..refined.elements.len())
        .all(|e| refined.attributes.is_mirror(e) || refined.patches.of_element[e] != u32::MAX));
}
