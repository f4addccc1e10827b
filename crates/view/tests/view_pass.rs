//! The view pass against known answers: interpolated radiance on a flat
//! element, a mirror showing ρ_s times a constant wall, and the depth cap.

use espelho_raycast::{each_backend, Backend};
use espelho_scene::{Mesh, MeshSettings, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::view::{render_view, Image, ViewMode, ViewScene, ViewSettings, ViewStats};
use glam::DVec3;

const MTL: &str = "newmtl wall\nKd 0.5 0.5 0.5\nKe 1 1 1\nnewmtl mirror\nillum 3\nKs 0.9 0.5 0.2\n";

fn scene(obj_body: &str, eye: [f64; 3], target: [f64; 3], fov: f64) -> Scene {
    let toml = format!(
        "mesh = \"s.obj\"\n[camera]\neye = {eye:?}\ntarget = {target:?}\nup = [0.0, 1.0, 0.0]\nfov_y = {fov:?}\n"
    );
    let obj = format!("mtllib s.mtl\n{obj_body}");
    Scene::from_memory(&[("s.toml", &toml), ("s.obj", &obj), ("s.mtl", MTL)], "s.toml").unwrap()
}

fn render(
    backend: Backend,
    scene: &Scene,
    max_edge: f64,
    radiance: impl Fn(DVec3) -> [f64; 3],
    settings: ViewSettings,
) -> (Mesh, Image, ViewStats) {
    let mesh = Mesh::build(scene, &MeshSettings::elements(max_edge, max_edge));
    let vertex_radiance: Vec<[f64; 3]> = mesh.positions.iter().map(|p| radiance(*p)).collect();
    let caster = backend.build(&mesh).unwrap();
    let view = ViewScene::new(&mesh, &vertex_radiance);
    let camera = PinholeCamera::new(&scene.camera, settings.width, settings.height);
    let (image, stats) = render_view(&view, &camera, caster.as_ref(), &settings, &|_, _| {});
    (mesh, image, stats)
}

fn settings(mode: ViewMode, spp: u32) -> ViewSettings {
    ViewSettings { width: 32, height: 32, spp, seed: 7, max_depth: 8, mode }
}

/// A wall in the plane z = 0 facing +z, seen straight on from z = 5, with radiance
/// linear in position. Barycentric interpolation reproduces a linear function
/// exactly, and on a plane parallel to the image the world point is affine in the
/// image point, so a pixel's box-filtered value is the function at the pixel's
/// centre. The jittered estimate differs only by the offset of the mean sample
/// from the pixel centre, at most half a stratum (1/(2k) pixel for k² strata) in
/// each axis: the tolerance is |∂L/∂x| + |∂L/∂y| (per pixel) times 1/(2k), plus f32 rounding.
#[test]
fn flat_element_shows_the_interpolated_vertex_radiance() {
    each_backend(|backend| {
        let s = scene(
            "usemtl wall\nv -4 -4 0\nv 4 -4 0\nv 4 4 0\nv -4 4 0\nf 1 2 3 4\n",
            [0.0, 0.0, 5.0],
            [0.0, 0.0, 0.0],
            40.0,
        );
        let l = |p: DVec3| [2.0 + 0.3 * p.x, 1.0 + 0.1 * p.y, 0.5 + 0.05 * (p.x - p.y)];
        let spp = 16;
        let (_, image, _) = render(backend, &s, 1.3, l, settings(ViewMode::ReflectMirrors, spp));
        let camera = PinholeCamera::new(&s.camera, 32, 32);
        // World extent of one pixel on the wall.
        let pixel = 2.0 * 5.0 * (20f64).to_radians().tan() / 32.0;
        let k = (spp as f64).sqrt();
        let gradients = [0.3 + 0.0, 0.0 + 0.1, 0.05 + 0.05];
        for y in 0..32 {
            for x in 0..32 {
                let d = camera.direction(x as f64 + 0.5, y as f64 + 0.5);
                let p = camera.eye() + d * (5.0 / -d.z);
                let expected = l(p);
                let got = image.pixel(x, y);
                for c in 0..3 {
                    let tolerance = gradients[c] * pixel / (2.0 * k) + 1e-5 * expected[c];
                    assert!(
                        (got[c] as f64 - expected[c]).abs() <= tolerance,
                        "pixel ({x},{y}) channel {c}: {} vs {}",
                        got[c],
                        expected[c]
                    );
                }
            }
        }
    });
}

/// A mirror facing the camera, a wall of constant radiance behind the camera:
/// every pixel sees the wall by way of the mirror, so shows exactly ρ_s · L.
#[test]
fn mirror_shows_rho_s_times_a_constant_wall() {
    each_backend(|backend| {
        let obj = "usemtl mirror\nv -1 -1 -2\nv 1 -1 -2\nv 1 1 -2\nv -1 1 -2\nf 1 2 3 4\n\
                   usemtl wall\nv -10 -10 3\nv -10 10 3\nv 10 10 3\nv 10 -10 3\nf 5 6 7 8\n";
        let s = scene(obj, [0.0, 0.0, 0.0], [0.0, 0.0, -2.0], 30.0);
        let wall = [3.0, 2.0, 1.0];
        let rho_s = [0.9, 0.5, 0.2];
        let (_, image, stats) = render(backend, &s, 0.7, |_| wall, settings(ViewMode::ReflectMirrors, 4));
        for (i, p) in image.pixels.iter().enumerate() {
            for c in 0..3 {
                let expected = rho_s[c] * wall[c];
                assert!(
                    (p[c] as f64 - expected).abs() <= 1e-6 * expected,
                    "pixel {i} channel {c}: {} vs {expected}",
                    p[c]
                );
            }
        }
        assert_eq!(stats.camera_rays, 32 * 32 * 4);
        assert_eq!(stats.reflected_rays, stats.camera_rays);
        // One pass: eye rays stop at the mirror, which is black.
        let (_, image, stats) = render(backend, &s, 0.7, |_| wall, settings(ViewMode::FirstHit, 4));
        assert!(image.pixels.iter().all(|p| *p == [0.0; 3]));
        assert_eq!(stats.reflected_rays, 0);
    });
}

/// Two facing mirrors with the camera between them looking at one: every path
/// bounces until the depth cap, and the cap is counted.
#[test]
fn facing_mirrors_stop_at_the_depth_cap() {
    each_backend(|backend| {
        let obj = "usemtl mirror\nv -5 -5 -2\nv 5 -5 -2\nv 5 5 -2\nv -5 5 -2\nf 1 2 3 4\n\
                   v -5 -5 2\nv -5 5 2\nv 5 5 2\nv 5 -5 2\nf 5 6 7 8\n\
                   usemtl wall\nv 20 -1 -1\nv 20 1 -1\nv 20 0 1\nf 9 10 11\n";
        let s = scene(obj, [0.0, 0.0, 0.0], [0.0, 0.0, -2.0], 10.0);
        let mut st = settings(ViewMode::ReflectMirrors, 1);
        st.max_depth = 5;
        let (_, image, stats) = render(backend, &s, 1.0, |_| [1.0; 3], st);
        assert!(image.pixels.iter().all(|p| *p == [0.0; 3]));
        assert_eq!(stats.depth_cap_hits, 32 * 32);
        assert_eq!(stats.reflected_rays, 5 * 32 * 32);
    });
}

/// The same seed gives the same image whatever the thread count.
#[test]
fn view_pass_is_deterministic_across_thread_counts() {
    each_backend(|backend| {
        let s = scene(
            "usemtl wall\nv -4 -4 0\nv 4 -4 0\nv 4 4 0\nv -4 4 0\nf 1 2 3 4\n",
            [0.0, 0.0, 5.0],
            [0.3, 0.0, 0.0],
            60.0,
        );
        let l = |p: DVec3| [p.x.abs(), p.y * p.y, 1.0];
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| render(backend, &s, 0.9, l, settings(ViewMode::ReflectMirrors, 3)).1)
        };
        assert_eq!(run(1), run(2));
        assert_eq!(run(2), run(3));
    });
}
