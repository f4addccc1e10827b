//! The reference path tracer against known answers, within its own reported noise.

use espelho_radiosity::analytic::point_to_polygon;
use espelho_raycast::{each_backend, Backend};
use espelho_scene::{Mesh, MeshSettings, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path, PathImage, PathScene, PathSettings};
use espelho_view::LightSelection;
use glam::DVec3;

fn scene(obj: &str, mtl: &str, eye: [f64; 3], target: [f64; 3], fov: f64) -> Scene {
    // Looking straight up or down, "up" is the z axis.
    let up = if eye[0] == target[0] && eye[2] == target[2] { [0.0, 0.0, 1.0] } else { [0.0, 1.0, 0.0] };
    let toml =
        format!("mesh = \"s.obj\"\n[camera]\neye = {eye:?}\ntarget = {target:?}\nup = {up:?}\nfov_y = {fov:?}\n");
    Scene::from_memory(&[("s.toml", &toml), ("s.obj", obj), ("s.mtl", mtl)], "s.toml").unwrap()
}

fn trace(backend: Backend, scene: &Scene, size: u32, spp: u32, seed: u64) -> PathImage {
    trace_choosing(backend, scene, (10.0, LightSelection::Auto), size, spp, seed)
}

/// [`trace`] on a mesh of `max_edge`, next-event estimation choosing emitters as `selection` says.
fn trace_choosing(
    backend: Backend,
    scene: &Scene,
    (max_edge, selection): (f64, LightSelection),
    size: u32,
    spp: u32,
    seed: u64,
) -> PathImage {
    let mesh = Mesh::build(scene, &MeshSettings::elements(max_edge, max_edge));
    let caster = backend.build(&mesh).unwrap();
    let path_scene = PathScene::choosing(selection, &mesh);
    assert!(selection == LightSelection::Auto || path_scene.selection() == selection);
    let camera = PinholeCamera::new(&scene.camera, size, size);
    let settings = PathSettings {
        width: size,
        height: size,
        spp,
        seed,
        max_bounces: 1024,
        max_seconds: f64::INFINITY,
        interrupt: None,
    };
    render_path(&path_scene, &camera, caster.as_ref(), &settings, &mut |_| {}, &|_, _| {}).0
}

/// The classic two-pass image of `scene` (first hits only) at `size`², its first pass
/// solved to the end on a mesh of `max_edge`.
fn first_hit_two_pass(backend: Backend, scene: &Scene, size: u32, max_edge: f64) -> espelho_view::view::Image {
    use espelho_radiosity::{Solver, SolverSettings};
    use espelho_view::view::{render_view, ViewMode, ViewScene, ViewSettings};
    let mesh = Mesh::build(scene, &MeshSettings::elements(max_edge, max_edge));
    let caster = backend.build(&mesh).unwrap();
    let solution = Solver::new(scene, &mesh, SolverSettings { residual: 0.0, ..Default::default() })
        .solve(caster.as_ref(), &mut |_, _| {});
    let radiance = solution.vertex_radiance();
    let view = ViewScene::new(&mesh, &radiance);
    let camera = PinholeCamera::new(&scene.camera, size, size);
    let settings = ViewSettings { width: size, height: size, spp: 16, seed: 1, max_depth: 8, mode: ViewMode::FirstHit };
    render_view(&view, &camera, caster.as_ref(), &settings, &|_, _| {}).0
}

/// Furnace: inside a closed cube whose faces all emit L_e with reflectance ρ, every
/// pixel's expectation is L_e/(1 − ρ). The mean over pixels must be within 4 of
/// its standard errors (from the reported variances) of the exact answer, and the
/// reported variances must be honest: since every pixel has the same expectation,
/// the mean squared deviation of the pixels from it estimates the same variance as
/// the mean reported variance; their ratio must be near one.
///
/// Run on the cube as two triangles a face (chosen by power), and meshed into 192
/// emitter elements chosen down the light tree and by power: where next-event
/// estimation and the bounces that meet an emitter weigh each other (MIS), a tree
/// whose probability of a light differed from how often it chooses it would move
/// the mean.
#[test]
fn furnace_gives_le_over_one_minus_rho_within_the_reported_noise() {
    for choice in [(10.0, LightSelection::Auto), (0.25, LightSelection::Tree), (0.25, LightSelection::Power)] {
        furnace(choice);
    }
}

fn furnace(choice: (f64, LightSelection)) {
    each_backend(|backend| {
        let (l_e, rho) = (1.5, 0.6);
        let obj = "mtllib s.mtl\nusemtl w\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                   f 1 5 6 2\nf 4 3 7 8\nf 1 4 8 5\nf 2 6 7 3\nf 1 2 3 4\nf 5 8 7 6\n";
        let s = scene(
            obj,
            &format!("newmtl w\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n"),
            [0.5, 0.5, 0.5],
            [0.5, 0.5, 1.0],
            90.0,
        );
        let image = trace_choosing(backend, &s, choice, 24, 64, 3);
        let exact = l_e / (1.0 - rho);
        let (mut sum, mut var_sum, mut squared) = (0.0, 0.0, 0.0);
        let n = image.mean.pixels.len() as f64;
        for (m, v) in image.mean.pixels.iter().zip(&image.variance.pixels) {
            sum += m[0] as f64;
            var_sum += v[0] as f64;
            squared += (m[0] as f64 - exact).powi(2);
        }
        let (mean, standard_error) = (sum / n, var_sum.sqrt() / n);
        assert!(
            (mean - exact).abs() < 4.0 * standard_error,
            "{choice:?}: mean {mean} vs {exact}, standard error {standard_error}"
        );
        let ratio = squared / var_sum;
        assert!(
            (0.75..1.33).contains(&ratio),
            "observed over reported variance {ratio}: the reported variance is not the noise"
        );
    });
}

/// Light that reaches a surface only by way of a mirror: a receiver facing down
/// beside an emitter in its plane, over a floor mirror; the camera looks up at the
/// receiver. First order, its radiance is ρ_R L_e ρ_s F(p → emitter's image); the
/// receiver's own light coming back by way of the mirror adds at most the factor
/// 1/(1 − ρ_R ρ_s). The path tracer must land between the two, within its noise.
#[test]
fn path_tracer_finds_light_that_only_arrives_through_a_mirror() {
    each_backend(|backend| {
        let (l_e, rho_r, rho_s) = (4.0, 0.1, 0.9);
        let obj = "mtllib s.mtl\nusemtl light\nv -0.5 1 -0.5\nv 0.5 1 -0.5\nv 0.5 1 0.5\nv -0.5 1 0.5\nf 1 2 3 4\n\
                   usemtl receiver\nv 1.5 1 -0.5\nv 2.5 1 -0.5\nv 2.5 1 0.5\nv 1.5 1 0.5\nf 5 6 7 8\n\
                   usemtl mirror\nv -3 0 3\nv 5 0 3\nv 5 0 -3\nv -3 0 -3\nf 9 10 11 12\n";
        let mtl = format!("newmtl light\nKd 0 0 0\nKe {l_e} {l_e} {l_e}\nnewmtl receiver\nKd {rho_r} {rho_r} {rho_r}\nnewmtl mirror\nillum 3\nKs {rho_s} {rho_s} {rho_s}\n");
        let s = scene(obj, &mtl, [2.0, 0.6, 0.0], [2.0, 1.0, 0.0], 30.0);
        let size = 16;
        let image = trace(backend, &s, size, 256, 5);
        let camera = PinholeCamera::new(&s.camera, size, size);
        let emitter_image: Vec<DVec3> = [[-0.5, -1.0, -0.5], [0.5, -1.0, -0.5], [0.5, -1.0, 0.5], [-0.5, -1.0, 0.5]]
            .iter()
            .map(|p| DVec3::from(*p))
            .collect();
        let (mut sum, mut var_sum, mut first_order) = (0.0, 0.0, 0.0);
        for y in 0..size {
            for x in 0..size {
                let d = camera.direction(x as f64 + 0.5, y as f64 + 0.5);
                let p = camera.eye() + d * (0.4 / d.y);
                first_order += rho_r * l_e * rho_s * point_to_polygon(p, -DVec3::Y, &emitter_image);
                let i = (y * size + x) as usize;
                sum += image.mean.pixels[i][0] as f64;
                var_sum += image.variance.pixels[i][0] as f64;
            }
        }
        let standard_error = var_sum.sqrt();
        let upper = first_order / (1.0 - rho_r * rho_s);
        assert!(first_order > 0.0);
        assert!(
            sum > first_order - 4.0 * standard_error - 0.01 * first_order,
            "{sum} below the first-order {first_order} (se {standard_error})"
        );
        assert!(sum < upper + 4.0 * standard_error + 0.01 * first_order, "{sum} above {upper} (se {standard_error})");
    });
}

/// The same seed gives the same image whatever the thread count, and a render of
/// 2k samples per pixel extends the one of k (its first snapshot is that image).
#[test]
fn path_tracer_is_deterministic_and_progressive() {
    each_backend(|backend| {
        let obj = "mtllib s.mtl\nusemtl w\nv -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\nf 1 2 3 4\n\
                   usemtl light\nv -0.3 1 -0.3\nv 0.3 1 -0.3\nv 0.3 1 0.3\nv -0.3 1 0.3\nf 5 6 7 8\n";
        let s = scene(
            obj,
            "newmtl w\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0 0 0\nKe 5 5 5\n",
            [0.0, 0.5, 3.0],
            [0.0, 0.5, 0.0],
            40.0,
        );
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| trace(backend, &s, 16, 8, 9))
        };
        assert_eq!(run(1), run(2));
        let mesh = Mesh::build(&s, &MeshSettings::elements(10.0, 10.0));
        let caster = backend.build(&mesh).unwrap();
        let path_scene = PathScene::new(&mesh);
        let camera = PinholeCamera::new(&s.camera, 16, 16);
        let mut snapshots = Vec::new();
        let settings = PathSettings {
            width: 16,
            height: 16,
            spp: 8,
            seed: 9,
            max_bounces: 1024,
            max_seconds: f64::INFINITY,
            interrupt: None,
        };
        render_path(
            &path_scene,
            &camera,
            caster.as_ref(),
            &settings,
            &mut |snap| snapshots.push(snap.clone()),
            &|_, _| {},
        );
        assert_eq!(snapshots.iter().map(|s| s.spp).collect::<Vec<_>>(), [1, 2, 4, 8]);
        assert_eq!(snapshots[2], trace(backend, &s, 16, 4, 9));
    });
}

/// Where radiosity is exact up to meshing: a large black emitter over a floor, no
/// occluders, so the floor is lit directly and nothing else moves light. The
/// two-pass image and the path-traced one must agree within the path tracer's
/// noise plus the meshing error, measured as the change between the floor meshed
/// at h and at h/2 (linear interpolation: the error at h/2 is at most about that change).
#[test]
fn path_tracer_agrees_with_radiosity_where_radiosity_is_exact_up_to_meshing() {
    each_backend(|backend| {
        let obj = "mtllib s.mtl\nusemtl floor\nv -2 0 -2\nv -2 0 2\nv 2 0 2\nv 2 0 -2\nf 1 2 3 4\n\
                   usemtl light\nv -1.5 1 -1.5\nv 1.5 1 -1.5\nv 1.5 1 1.5\nv -1.5 1 1.5\nf 5 6 7 8\n";
        let s = scene(
            obj,
            "newmtl floor\nKd 0.6 0.6 0.6\nnewmtl light\nKd 0 0 0\nKe 2 2 2\n",
            [0.0, 0.9, 0.0],
            [0.0, 0.0, 0.0],
            60.0,
        );
        let size = 16;
        let two_pass = |max_edge: f64| first_hit_two_pass(backend, &s, size, max_edge);
        let (coarse, fine) = (two_pass(0.5), two_pass(0.25));
        let path = trace(backend, &s, size, 256, 2);
        let mut worst: f64 = 0.0;
        let (mut sum_f, mut sum_p, mut var_p, mut sum_meshing) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..(size * size) as usize {
            let (f, c, p) = (fine.pixels[i][0] as f64, coarse.pixels[i][0] as f64, path.mean.pixels[i][0] as f64);
            let sigma = (path.variance.pixels[i][0] as f64).sqrt();
            let meshing = (c - f).abs();
            let excess = (f - p).abs() - (4.0 * sigma + meshing);
            sum_f += f;
            sum_p += p;
            var_p += sigma * sigma;
            sum_meshing += meshing;
            worst = worst.max(excess);
            assert!(excess <= 1e-6, "pixel {i}: radiosity {f}, path {p} ± {sigma}, meshing error {meshing}");
        }
        assert!(fine.pixels.iter().all(|p| p[0] > 0.0), "the floor fills the view");
        // Over the whole image the path tracer's noise averages down: a much tighter test.
        let n = (size * size) as f64;
        let (mean_f, mean_p) = (sum_f / n, sum_p / n);
        let tolerance = 4.0 * var_p.sqrt() / n + sum_meshing / n;
        eprintln!("radiosity {mean_f:.5} against path {mean_p:.5} over the image, tolerance {tolerance:.5}; worst pixel excess {worst:.5}");
        assert!(
            (mean_f - mean_p).abs() <= tolerance,
            "image means: radiosity {mean_f}, path {mean_p}, tolerance {tolerance}"
        );
    });
}

/// Texture modulation is exact where each point sees only the light: a checkered
/// floor (texels 0.1 and 0.9 of Kd 0.8) under an emitter, nothing else. The first pass
/// solves with the mean reflectance, B = ρ̄ E at the vertices, and the view pass shows
/// B/π × texel/ρ̄-ratio = ρ(x) E/π, the path tracer's expectation at every pixel up to
/// the meshing's interpolation of E: each pixel within 4 of the path tracer's standard
/// errors plus the meshing error (a coarse mesh against a fine one), as above.
#[test]
fn texture_modulation_matches_the_path_tracer_under_direct_light() {
    let dir = tempfile::tempdir().unwrap();
    let mut image = image::RgbImage::new(4, 4);
    for (x, y, p) in image.enumerate_pixels_mut() {
        // sRGB 89 and 243 are linear 0.1 and 0.9 to 1e-3.
        *p = if (x + y) % 2 == 0 { image::Rgb([243, 243, 243]) } else { image::Rgb([89, 89, 89]) };
    }
    image.save(dir.path().join("checker.png")).unwrap();
    std::fs::write(
        dir.path().join("s.obj"),
        "mtllib s.mtl\nusemtl floor\nv -2 0 -2\nv -2 0 2\nv 2 0 2\nv 2 0 -2\nvt 0 0\nvt 0 1\nvt 1 1\nvt 1 0\n\
         f 1/1 2/2 3/3 4/4\nusemtl light\nv -1.5 1 -1.5\nv 1.5 1 -1.5\nv 1.5 1 1.5\nv -1.5 1 1.5\nf 5 6 7 8\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("s.mtl"),
        "newmtl floor\nKd 0.8 0.8 0.8\nmap_Kd checker.png\nnewmtl light\nKd 0 0 0\nKe 2 2 2\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "mesh = \"s.obj\"\n[camera]\neye = [0.0, 0.9, 0.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 60.0\n",
    )
    .unwrap();
    let s = Scene::load(&dir.path().join("s.toml")).unwrap();
    assert!(s.materials[0].texture.is_some(), "{:?}", s.warnings);
    each_backend(|backend| {
        let size = 16;
        let two_pass = |max_edge: f64| first_hit_two_pass(backend, &s, size, max_edge);
        let (coarse, fine) = (two_pass(0.5), two_pass(0.25));
        let path = trace(backend, &s, size, 256, 2);
        let (mut bright, mut dark) = (0, 0);
        for i in 0..(size * size) as usize {
            let (f, c, p) = (fine.pixels[i][0] as f64, coarse.pixels[i][0] as f64, path.mean.pixels[i][0] as f64);
            let sigma = (path.variance.pixels[i][0] as f64).sqrt();
            let meshing = (c - f).abs();
            assert!(
                (f - p).abs() <= 4.0 * sigma + meshing + 1e-6,
                "pixel {i}: two-pass {f}, path {p} ± {sigma}, meshing error {meshing}"
            );
            // The checker shows: pixels well above and well below the mean.
            bright +=
                usize::from(f > 1.5 * fine.pixels.iter().map(|p| p[0] as f64).sum::<f64>() / (size * size) as f64);
            dark += usize::from(f < 0.5 * fine.pixels.iter().map(|p| p[0] as f64).sum::<f64>() / (size * size) as f64);
        }
        assert!(bright > 10 && dark > 10, "the texture is not visible: {bright} bright, {dark} dark pixels");
    });
}
