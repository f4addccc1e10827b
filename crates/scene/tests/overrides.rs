//! `[materials.NAME]` in a scene file: lighting or changing an asset's materials
//! without editing its MTL file, each value checked as the MTL's are.

use espelho_scene::{MaterialKind, Scene};

const OBJ: &str = "mtllib s.mtl\nusemtl floor\nv -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\nf 1 2 3 4\n\
                   usemtl lamp\nv -0.3 1 -0.3\nv 0.3 1 -0.3\nv 0.3 1 0.3\nv -0.3 1 0.3\nf 5 6 7 8\n";
/// Nothing emits: the asset as downloaded.
const MTL: &str = "newmtl floor\nKd 0.5 0.5 0.5\nnewmtl lamp\nKd 0.8 0.8 0.8\n";
const CAMERA: &str =
    "mesh = \"s.obj\"\n[camera]\neye = [0.0, 0.5, 3.0]\ntarget = [0.0, 0.5, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n";

fn load(overrides: &str) -> Result<Scene, String> {
    let toml = format!("{CAMERA}{overrides}");
    Scene::from_memory(&[("s.toml", &toml), ("s.obj", OBJ), ("s.mtl", MTL)], "s.toml").map_err(|e| e.to_string())
}

#[test]
fn an_override_lights_an_asset_and_changes_its_materials() {
    let e = load("").unwrap_err();
    assert!(e.contains("no emitter"), "{e}");
    let scene = load("[materials.lamp]\nemission = [5.0, 4.0, 3.0]\nreflectance = [0.0, 0.0, 0.0]\n").unwrap();
    let lamp = scene.materials.iter().find(|m| m.name == "lamp").unwrap();
    assert_eq!(
        (lamp.kind, lamp.emitted_radiance, lamp.reflectance),
        (MaterialKind::Diffuse, [5.0, 4.0, 3.0], [0.0; 3])
    );
    // The floor made a mirror, with its ρ_s.
    let scene =
        load("[materials.lamp]\nemission = [5.0, 5.0, 5.0]\n[materials.floor]\nmirror = true\nreflectance = [0.9, 0.9, 0.9]\n")
            .unwrap();
    let floor = scene.materials.iter().find(|m| m.name == "floor").unwrap();
    assert_eq!((floor.kind, floor.reflectance), (MaterialKind::Mirror, [0.9; 3]));
}

#[test]
fn a_bad_override_is_an_error_that_names_its_key() {
    let light = "[materials.lamp]\nemission = [5.0, 5.0, 5.0]\n";
    for (overrides, says) in [
        (
            "[materials.lmap]\nemission = [5.0, 5.0, 5.0]\n",
            "materials.lmap: no material of that name in the mesh's MTL files (they define `floor`, `lamp`)",
        ),
        ("[materials.lamp]\nemissive = [5.0, 5.0, 5.0]\n", "unknown field `emissive`"),
        (
            "[materials.lamp]\nemission = [5.0, -1.0, 5.0]\n",
            "materials.lamp.emission: expected three finite numbers >= 0",
        ),
        (
            &format!("{light}[materials.floor]\nreflectance = [0.5, 1.5, 0.5]\n"),
            "materials.floor.reflectance: expected three numbers in [0, 1]",
        ),
        (
            &format!("{light}[materials.floor]\nmirror = true\n"),
            "materials.floor.mirror: a material made a mirror needs `reflectance`",
        ),
        (
            "[materials.lamp]\nemission = [5.0, 5.0, 5.0]\nmirror = true\nreflectance = [0.9, 0.9, 0.9]\n",
            "materials.lamp.emission: a mirror cannot emit",
        ),
    ] {
        let e = load(overrides).unwrap_err();
        assert!(e.contains("s.toml") && e.contains(says), "{overrides}: {e}");
    }
}
