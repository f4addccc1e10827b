//! Scenes written in memory: for known-answer tests, the stability battery and fuzzing seeds.

use glam::DVec3;

use crate::{Scene, SceneError};

/// A camera block for generated scenes that are never looked at through it.
pub const DEFAULT_CAMERA_TOML: &str =
    "[camera]\neye = [0.0, 0.5, 5.0]\ntarget = [0.0, 0.5, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n";

/// An OBJ being written: polygons, each with a material and an optional object name.
#[derive(Debug, Default, Clone)]
pub struct ObjBuilder {
    text: String,
    count: usize,
}

impl ObjBuilder {
    /// Adds a polygon of material `material` (corners counter-clockwise seen from the front).
    pub fn polygon(&mut self, material: &str, corners: &[DVec3]) -> &mut Self {
        self.text += &format!("usemtl {material}\n");
        for c in corners {
            self.text += &format!("v {:.17e} {:.17e} {:.17e}\n", c.x, c.y, c.z);
        }
        let indices: Vec<String> = (0..corners.len()).map(|i| (self.count + i + 1).to_string()).collect();
        self.text += &format!("f {}\n", indices.join(" "));
        self.count += corners.len();
        self
    }

    /// Starts an OBJ object (`o name`): later polygons belong to it, for `[meshing.edges]`.
    pub fn object(&mut self, name: &str) -> &mut Self {
        self.text += &format!("o {name}\n");
        self
    }

    /// The OBJ text, with `mtllib s.mtl`.
    pub fn obj_text(&self) -> String {
        format!("mtllib s.mtl\n{}", self.text)
    }

    /// Loads the scene through the real loader with the MTL text `mtl` and extra TOML
    /// (tables after `[camera]`, e.g. `[meshing.edges]`), or the loader's error.
    pub fn try_scene_with(&self, mtl: &str, extra_toml: &str) -> Result<Scene, SceneError> {
        let toml = format!("mesh = \"s.obj\"\n{DEFAULT_CAMERA_TOML}{extra_toml}");
        Scene::from_memory(&[("s.toml", &toml), ("s.obj", &self.obj_text()), ("s.mtl", mtl)], "s.toml")
    }

    /// [`ObjBuilder::try_scene_with`] without extra TOML. Panics on an invalid scene
    /// (a test's own mistake).
    pub fn scene(&self, mtl: &str) -> Scene {
        self.try_scene_with(mtl, "").expect("generated scene is valid")
    }
}

/// A rectangle [x0, x1] × [z0, z1] at height y, facing down (−y) or up (+y).
pub fn horizontal_rect(x0: f64, x1: f64, z0: f64, z1: f64, y: f64, down: bool) -> Vec<DVec3> {
    let mut pts = vec![DVec3::new(x0, y, z1), DVec3::new(x1, y, z1), DVec3::new(x1, y, z0), DVec3::new(x0, y, z0)];
    if down {
        pts.reverse();
    }
    pts
}

/// The inward faces of the unit cube: floor, top, x = 0, x = 1, z = 0, z = 1.
pub fn unit_cube_faces() -> [[DVec3; 4]; 6] {
    let c = DVec3::new;
    [
        [c(0., 0., 0.), c(0., 0., 1.), c(1., 0., 1.), c(1., 0., 0.)],
        [c(0., 1., 0.), c(1., 1., 0.), c(1., 1., 1.), c(0., 1., 1.)],
        [c(0., 0., 0.), c(0., 1., 0.), c(0., 1., 1.), c(0., 0., 1.)],
        [c(1., 0., 0.), c(1., 0., 1.), c(1., 1., 1.), c(1., 1., 0.)],
        [c(0., 0., 0.), c(1., 0., 0.), c(1., 1., 0.), c(0., 1., 0.)],
        [c(0., 0., 1.), c(0., 1., 1.), c(1., 1., 1.), c(1., 0., 1.)],
    ]
}

/// The separator of the three files in a fuzzing input (see [`load_fuzz_input`]).
pub const FUZZ_SEPARATOR: u8 = 0;

/// Loads a scene from one byte string holding `s.toml`, `s.obj` and `s.mtl`, in
/// that order, separated by NUL bytes (missing parts are empty files, bytes that
/// are not UTF-8 are replaced), and, when it loads, meshes it if the mesh would
/// be small. The fuzz target (`fuzz/`) and the corpus test (`tests/fuzz_corpus.rs`)
/// both call this, so CI replays every input the fuzzer keeps. Never panics on any
/// input: that is what the fuzzer checks.
pub fn load_fuzz_input(data: &[u8]) -> Result<Scene, SceneError> {
    let mut parts = data.splitn(3, |&b| b == FUZZ_SEPARATOR).map(String::from_utf8_lossy);
    let toml = parts.next().unwrap_or_default();
    let obj = parts.next().unwrap_or_default();
    let mtl = parts.next().unwrap_or_default();
    let scene = Scene::from_memory(&[("s.toml", &toml), ("s.obj", &obj), ("s.mtl", &mtl)], "s.toml")?;
    let settings = scene.meshing().mesh_settings(&scene);
    if crate::Mesh::estimate_elements(&scene, &settings, &scene.edge_overrides) <= 100_000 {
        let mesh = crate::Mesh::build(&scene, &settings);
        assert!(mesh.elements.iter().all(|e| e.area > 0.0 && e.area.is_finite()), "an element without area");
    }
    Ok(scene)
}
