//! `map_Kd`: the first pass's reflectance is Kd times the texture's mean, the mesh
//! carries texture coordinates, and a point's modulation is texel over mean.

use espelho_scene::{Mesh, MeshSettings, Scene};

/// A 2 × 2 checker of black and white texels (white top-left and bottom-right), as PNG.
fn checker_png() -> Vec<u8> {
    let mut image = image::RgbImage::new(2, 2);
    for (x, y, p) in image.enumerate_pixels_mut() {
        *p = if (x + y) % 2 == 0 { image::Rgb([255, 255, 255]) } else { image::Rgb([0, 0, 0]) };
    }
    let mut bytes = Vec::new();
    image.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).unwrap();
    bytes
}

/// A unit floor with texture coordinates 0..1, a light above; `map` names the texture.
fn textured_scene(map: &str, write_texture: bool) -> Scene {
    let dir = tempfile::tempdir().unwrap();
    if write_texture {
        std::fs::write(dir.path().join("checker.png"), checker_png()).unwrap();
    }
    std::fs::write(
        dir.path().join("s.obj"),
        "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         usemtl floor\nf 1/1 4/4 3/3 2/2\n\
         usemtl light\nv 0.4 1 0.4\nv 0.6 1 0.4\nv 0.6 1 0.6\nv 0.4 1 0.6\nf 5 6 7 8\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("s.mtl"),
        format!("newmtl floor\nKd 0.8 0.6 0.4\nmap_Kd -s 1 1 1 {map}\nnewmtl light\nKd 0 0 0\nKe 1 1 1\n"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "mesh = \"s.obj\"\n[camera]\neye = [0.5, 3.0, 0.5]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 0.0, 1.0]\nfov_y = 40.0\n",
    )
    .unwrap();
    Scene::load(&dir.path().join("s.toml")).unwrap()
}

#[test]
fn a_texture_gives_its_mean_to_the_first_pass_and_its_texels_to_points() {
    let scene = textured_scene("checker.png", true);
    let floor = scene.materials.iter().find(|m| m.name == "floor").unwrap();
    let texture = floor.texture.as_ref().expect("the texture was read");
    assert_eq!((texture.width, texture.height), (2, 2));
    // Half the texels are white (1 in linear terms), half black: mean ½ of Kd.
    assert_eq!(texture.mean, [0.5; 3]);
    assert_eq!(floor.reflectance, [0.4, 0.3, 0.2]);
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let mesh = Mesh::build(&scene, &MeshSettings::elements(0.3, 0.3));
    // Texture coordinates follow the positions (u = x, v = z here), through the grid.
    for v in mesh.surface_vertices[0].clone() {
        let (p, t) = (mesh.positions[v as usize], mesh.vertex_texcoord[v as usize]);
        assert!((t[0] - p.x).abs() < 1e-12 && (t[1] - p.z).abs() < 1e-12, "{t:?} at {p}");
    }
    // A point's modulation is the texture's at the texture coordinates interpolated
    // there (here u = x, v = z), texel over mean: 2 over white, 0 over black.
    for e in mesh.surface_elements[0].clone() {
        let e = e as usize;
        let c = mesh.centroid(e);
        let m = mesh.texture_modulation(e, 1.0 / 3.0, 1.0 / 3.0);
        let expected = texture.modulation([c.x, c.z]);
        assert!((0..3).all(|k| (m[k] - expected[k]).abs() < 1e-12), "{m:?} against {expected:?} at {c}");
    }
    assert_eq!(texture.modulation([0.25, 0.75]), [2.0; 3], "the top-left texel is white");
    assert_eq!(texture.modulation([0.75, 0.75]), [0.0; 3]);
    // The light has no texture.
    let light = mesh.surface_elements[1].start as usize;
    assert_eq!(mesh.texture_modulation(light, 0.2, 0.2), [1.0; 3]);
}

#[test]
fn a_missing_texture_is_a_warning_and_the_constant_colour_is_used() {
    let scene = textured_scene("missing.png", false);
    let floor = scene.materials.iter().find(|m| m.name == "floor").unwrap();
    assert!(floor.texture.is_none());
    assert_eq!(floor.reflectance, [0.8, 0.6, 0.4]);
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    let w = &scene.warnings[0];
    assert!(
        w.contains("s.mtl:3") && w.contains("map_Kd `missing.png` cannot be read") && w.contains("constant Kd"),
        "{w}"
    );
}

#[test]
fn a_texture_on_a_mirror_is_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("checker.png"), checker_png()).unwrap();
    std::fs::write(
        dir.path().join("s.obj"),
        "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nusemtl glass\nf 1 3 2\nusemtl light\nv 0 1 0\nv 1 1 0\nv 1 1 1\nf 4 5 6\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("s.mtl"),
        "newmtl glass\nillum 3\nKs 0.9 0.9 0.9\nmap_Kd checker.png\nnewmtl light\nKd 0 0 0\nKe 1 1 1\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "mesh = \"s.obj\"\n[camera]\neye = [0.5, 3.0, 0.5]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 0.0, 1.0]\nfov_y = 40.0\n",
    )
    .unwrap();
    let scene = Scene::load(&dir.path().join("s.toml")).unwrap();
    let mirror = &scene.materials[0];
    assert!(mirror.texture.is_none() && mirror.reflectance == [0.9; 3]);
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    assert!(scene.warnings[0].contains("s.mtl:4") && scene.warnings[0].contains("map_Kd on a mirror is not used"));
}
