//! The shipped Conference Room (331 179 triangles from a public archive) loads,
//! joins and meshes: the real-file case of joining and bisection.

use espelho_scene::{MaterialKind, Mesh, Scene};

#[test]
fn the_conference_room_loads_joins_and_meshes() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/conference-room/conference.toml");
    let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let joined = scene.joined;
    assert_eq!(joined.positions, 194_399);
    // Every triangle but the degenerate ones, the 207 non-planar quads split in two.
    assert!(joined.faces > 330_000, "{joined:?}");
    // Joined: far fewer surfaces than faces, the smooth furniture among them.
    assert!(scene.surfaces.len() * 20 < joined.faces, "{} surfaces", scene.surfaces.len());
    assert!(joined.curved > 1000, "{joined:?}");
    // The warnings real files bring, each once: Kd 1, a repeated Kd, illum 2, non-planar faces.
    for says in ["reflects all the light", "Kd is given again", "illum 2 (highlights)", "non-planar face split"] {
        assert_eq!(scene.warnings.iter().filter(|w| w.contains(says)).count(), 1, "{says}: {:?}", scene.warnings);
    }
    // The scene file lights the ceiling by override.
    let ceiling = scene.materials.iter().find(|m| m.name == "mesh5_SG").expect("the ceiling's material");
    assert!(ceiling.is_emitter() && ceiling.kind == MaterialKind::Diffuse);
    let settings = scene.meshing().mesh_settings(&scene);
    let mesh = Mesh::build(&scene, &settings);
    let estimate = Mesh::estimate_elements(&scene, &settings, &scene.edge_overrides);
    assert!(mesh.elements.len() as u64 <= estimate * 11 / 10, "{} elements, estimated {estimate}", mesh.elements.len());
    // Element areas sum to each surface's area: joining, contact lines and bisection
    // lose nothing. (To 1e-7: a face planar only to the planarity tolerance, 1e-6 of its
    // size, has a Newell area that differs from its triangles' in the ninth digit, and
    // contact lines triangulate a surface in its plane, measured 1.1e-8 off.)
    for (s, surface) in scene.surfaces.iter().enumerate() {
        let r = &mesh.surface_elements[s];
        let area: f64 = mesh.elements[r.start as usize..r.end as usize].iter().map(|e| e.area).sum();
        assert!((area - surface.area).abs() <= 1e-7 * surface.area, "surface {s}: {area} against {}", surface.area);
    }
}
