//! Scenes built in memory for the known-answer tests.
#![allow(dead_code)]

use espelho_radiosity::{Solution, Solver, SolverSettings};
use espelho_raytrace::Backend;
use espelho_scene::{Mesh, MeshSettings, Scene};
use glam::DVec3;

pub const CAMERA_TOML: &str =
    "mesh = \"s.obj\"\n[camera]\neye = [0.0, 0.5, 5.0]\ntarget = [0.0, 0.5, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n";

/// An OBJ being written: polygons with a material each.
#[derive(Default)]
pub struct ObjBuilder {
    text: String,
    count: usize,
}

impl ObjBuilder {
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

    pub fn scene(&self, mtl: &str) -> Scene {
        let obj = format!("mtllib s.mtl\n{}", self.text);
        Scene::from_memory(&[("s.toml", CAMERA_TOML), ("s.obj", &obj), ("s.mtl", mtl)], "s.toml")
            .expect("test scene is valid")
    }
}

/// Meshes and solves a scene with Embree.
pub fn solve(scene: &Scene, max_edge: f64, settings: SolverSettings) -> (Mesh, Solution) {
    let mesh = Mesh::build(scene, &MeshSettings { max_edge, mirror_max_edge: max_edge });
    let caster = Backend::Embree.build(&mesh).expect("Embree builds");
    let solution = Solver::new(scene, &mesh, settings).solve(caster.as_ref(), &mut |_, _| {});
    (mesh, solution)
}

/// A regular polygon of `n` corners, radius `r`, centred at `centre` in the plane y = centre.y,
/// wound so that its normal is `-y` (facing down) when `down`.
pub fn horizontal_ngon(centre: DVec3, r: f64, n: usize, down: bool) -> Vec<DVec3> {
    let mut pts: Vec<DVec3> = (0..n)
        .map(|i| {
            let t = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            centre + DVec3::new(r * t.cos(), 0.0, -r * t.sin())
        })
        .collect();
    if down {
        pts.reverse();
    }
    pts
}

/// A rectangle [x0, x1] × [z0, z1] at height y, facing down or up.
pub fn horizontal_rect(x0: f64, x1: f64, z0: f64, z1: f64, y: f64, down: bool) -> Vec<DVec3> {
    let mut pts = vec![DVec3::new(x0, y, z1), DVec3::new(x1, y, z1), DVec3::new(x1, y, z0), DVec3::new(x0, y, z0)];
    if down {
        pts.reverse();
    }
    pts
}

/// Mean and sample standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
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

/// The unit cube with every face of material `w` but the top, of `top`; `mtl` defines both.
pub fn cube_scene(top: &str, mtl: &str) -> Scene {
    let mut obj = ObjBuilder::default();
    for (i, f) in unit_cube_faces().iter().enumerate() {
        obj.polygon(if i == 1 { top } else { "w" }, f);
    }
    obj.scene(mtl)
}

/// The furnace tolerance on |L/L* − 1|, derived in `known_answers::furnace_enclosures_give_le_over_one_minus_rho`:
/// ρδ/(1 − ρS_max) for row sums within δ of one (largest S_max), plus what shooting the
/// largest unshot radiosity left would add, relative: ρ ΔB_max (1 − ρ) / (E (1 − ρS_max)).
pub fn furnace_tolerance(rho: f64, delta: f64, s_max: f64, max_unshot: f64, emitted_radiosity: f64) -> f64 {
    (rho * delta + rho * max_unshot * (1.0 - rho) / emitted_radiosity) / (1.0 - rho * s_max) + 1e-9
}
