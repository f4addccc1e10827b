//! Direct light per pixel (`--direct pixel`) against known answers: Lambert's
//! contour formula for an unoccluded polygon light, the method of images through
//! one and two mirrors (a light seen only by way of them), the depth cap, and a
//! furnace of emitters that also reflect, where direct + indirect must equal the
//! closed form and the mesh's full solution.

use espelho_radiosity::analytic::point_to_polygon;
use espelho_radiosity::{MirrorMode, Solver, SolverSettings};
use espelho_raycast::offset::SurfacePoint;
use espelho_raycast::{each_backend, Backend, RayCaster};
use espelho_scene::builder::{unit_cube_faces, ObjBuilder};
use espelho_scene::{Mesh, MeshSettings, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::view::{render_view, Image, ViewMode, ViewScene, ViewSettings};
use espelho_view::{DirectLights, LightSelection};
use glam::DVec3;

fn scene(obj: &ObjBuilder, mtl: &str, eye: [f64; 3], target: [f64; 3], up: [f64; 3], fov: f64) -> Scene {
    let toml =
        format!("mesh = \"s.obj\"\n[camera]\neye = {eye:?}\ntarget = {target:?}\nup = {up:?}\nfov_y = {fov:?}\n");
    Scene::from_memory(&[("s.toml", &toml), ("s.obj", &obj.obj_text()), ("s.mtl", mtl)], "s.toml").unwrap()
}

fn build(backend: Backend, scene: &Scene, max_edge: f64) -> (Mesh, Box<dyn RayCaster>) {
    let mesh = Mesh::build(scene, &MeshSettings::elements(max_edge, max_edge));
    let caster = backend.build(&mesh).unwrap();
    (mesh, caster)
}

/// An upward-facing point on the plane y = 0.
fn floor_point(x: f64, z: f64) -> SurfacePoint {
    SurfacePoint { position: DVec3::new(x, 0.0, z), normal: DVec3::Y, scale: 10.0 }
}

/// A square light of half-side 0.3 at height 1.5 facing down over a floor of
/// reflectance 0.5: at floor points inside and outside its shadow-free footprint,
/// the estimate of L = ρ L_e F (F by Lambert's contour formula) must lie within 4
/// of its own reported standard errors of the exact answer (plus f32 rounding of the
/// geometry), and the reported error must be small enough to mean something.
#[test]
fn direct_light_from_a_polygon_matches_lamberts_formula_within_its_noise() {
    each_backend(|backend| {
        let (l_e, rho) = (4.0, 0.5);
        let light = [
            DVec3::new(-0.3, 1.5, -0.3),
            DVec3::new(0.3, 1.5, -0.3),
            DVec3::new(0.3, 1.5, 0.3),
            DVec3::new(-0.3, 1.5, 0.3),
        ];
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &light);
        obj.polygon("floor", &espelho_scene::builder::horizontal_rect(-3.0, 3.0, -3.0, 3.0, 0.0, false));
        let mtl = format!("newmtl light\nKd 0 0 0\nKe {l_e} {l_e} {l_e}\nnewmtl floor\nKd {rho} {rho} {rho}\n");
        let s = scene(&obj, &mtl, [0.0, 1.0, 4.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0);
        let (mesh, caster) = build(backend, &s, 0.25);
        let lights = DirectLights::new(&s, &mesh, None);
        assert_eq!(lights.summary.virtual_emitters, 0);
        for (i, (x, z)) in [(0.0, 0.0), (0.2, -0.1), (1.0, 0.5), (-2.0, 1.8)].into_iter().enumerate() {
            let at = floor_point(x, z);
            let (mean, variance, rays) = lights.estimate_at(caster.as_ref(), &at, [rho; 3], 1024, i as u64);
            assert!(rays > 0);
            let exact = rho * l_e * point_to_polygon(at.position, at.normal, &light);
            let sigma = variance[0].sqrt();
            assert!(sigma < 0.05 * exact, "({x},{z}): noise {sigma} too large to test against {exact}");
            assert!(
                (mean[0] - exact).abs() <= 4.0 * sigma + 1e-5 * exact,
                "({x},{z}): {} vs exact {exact} (σ {sigma})",
                mean[0]
            );
        }
    });
}

/// A large light close overhead (a 2 × 2 square 0.25 above the floor point): area
/// sampling leaves cos θ_y / r² in the estimate, which varies over the light by a
/// factor of about 500 here; a point chosen uniformly in the light's solid angle
/// leaves only the receiver's cosine. The estimate must agree with Lambert's
/// formula within its noise, and that noise must be below 10% at 256 samples
/// (measured 5.8%; uniform in area, the same light and seed give 16.9%).
#[test]
fn a_light_close_overhead_is_sampled_by_solid_angle_within_its_noise() {
    each_backend(|backend| {
        let (l_e, rho, h) = (2.0, 0.5, 0.25);
        let light = espelho_scene::builder::horizontal_rect(-1.0, 1.0, -1.0, 1.0, h, true);
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &light);
        obj.polygon("floor", &espelho_scene::builder::horizontal_rect(-3.0, 3.0, -3.0, 3.0, 0.0, false));
        let mtl = format!("newmtl light\nKd 0 0 0\nKe {l_e} {l_e} {l_e}\nnewmtl floor\nKd {rho} {rho} {rho}\n");
        let s = scene(&obj, &mtl, [0.0, 1.0, 4.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0);
        let (mesh, caster) = build(backend, &s, 4.0);
        let lights = DirectLights::new(&s, &mesh, None);
        let at = floor_point(0.3, -0.2);
        let (mean, variance, _) = lights.estimate_at(caster.as_ref(), &at, [rho; 3], 256, 3);
        let exact = rho * l_e * point_to_polygon(at.position, at.normal, &light);
        let sigma = variance[0].sqrt();
        assert!(sigma < 0.1 * exact, "noise {sigma} against {exact}: not sampled by solid angle?");
        assert!((mean[0] - exact).abs() <= 4.0 * sigma + 1e-5 * exact, "{} vs exact {exact} (σ {sigma})", mean[0]);
    });
}

/// Many lights: an 8 × 8 grid of small squares 1 to 1.5 above a floor of
/// reflectance 0.5, of five radiances, a quarter of them facing up (they light
/// nothing). At floor points under the middle, under a corner and off to one side,
/// the light tree and choice by power must both agree with Lambert's contour
/// formula summed over the lights that face the floor, within 4 of their standard
/// errors (unbiased); and the tree, which weighs a light by its distance and
/// orientation, must be the less noisy by at least 3× at every point (measured
/// 11–40× per sample at 4096 samples: the power estimator also wastes a quarter of
/// its samples on the lights that face away).
#[test]
fn the_light_tree_is_unbiased_and_less_noisy_than_choice_by_power_among_many_lights() {
    each_backend(|backend| {
        let rho = 0.5;
        let mut obj = ObjBuilder::default();
        obj.polygon("floor", &espelho_scene::builder::horizontal_rect(-4.0, 4.0, -4.0, 4.0, 0.0, false));
        let mut facing_floor = Vec::new();
        for i in 0..8 {
            for j in 0..8 {
                let (x, z, y) = (-3.5 + i as f64, -3.5 + j as f64, 1.0 + 0.25 * ((i + 2 * j) % 3) as f64);
                let up = (i + j) % 4 == 1;
                let radiance = 1 + (7 * i + 3 * j) % 5;
                let square = espelho_scene::builder::horizontal_rect(x - 0.1, x + 0.1, z - 0.1, z + 0.1, y, !up);
                obj.polygon(&format!("l{radiance}"), &square);
                if !up {
                    facing_floor.push((square, radiance as f64));
                }
            }
        }
        let mut mtl = format!("newmtl floor\nKd {rho} {rho} {rho}\n");
        for l in 1..=5 {
            mtl += &format!("newmtl l{l}\nKd 0 0 0\nKe {l} {l} {l}\n");
        }
        let s = scene(&obj, &mtl, [0.0, 3.0, 6.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 60.0);
        let (mesh, caster) = build(backend, &s, 0.5);
        let tree = DirectLights::choosing(LightSelection::Tree, &s, &mesh, None);
        let power = DirectLights::choosing(LightSelection::Power, &s, &mesh, None);
        assert_eq!(tree.summary.emitters, 128);
        assert_eq!(tree.summary.tree_lights, 128);
        for (i, (x, z)) in [(0.1, 0.2), (-3.4, -3.3), (3.9, 0.5)].into_iter().enumerate() {
            let at = floor_point(x, z);
            let exact: f64 =
                facing_floor.iter().map(|(square, l)| rho * l * point_to_polygon(at.position, at.normal, square)).sum();
            let (mut sigmas, samples) = (Vec::new(), 4096);
            for lights in [&tree, &power] {
                let (mean, variance, _) = lights.estimate_at(caster.as_ref(), &at, [rho; 3], samples, i as u64);
                let sigma = variance[0].sqrt();
                assert!(
                    (mean[0] - exact).abs() <= 4.0 * sigma + 1e-5 * exact,
                    "({x},{z}) by {}: {} vs exact {exact} (σ {sigma})",
                    lights.summary.selection,
                    mean[0]
                );
                sigmas.push(sigma);
            }
            let ratio = (sigmas[1] / sigmas[0]).powi(2);
            println!("({x},{z}): variance by power / by the tree = {ratio:.1}");
            assert!(ratio >= 3.0, "({x},{z}): the tree is only {ratio:.2}× less noisy (σ {sigmas:?})");
        }
    });
}

/// A corner of two mirrors: a wall x = 0 facing +x and, with `ceiling`, a ceiling
/// y = 4 facing down, over a floor y = 0 (x ∈ [0, 6]). The light, a small square at
/// x = 0.5 facing −x, lights the floor at x > 0.5 only by way of the mirrors: through
/// the wall (image at x = −0.5) and through the wall then the ceiling (image at
/// height 6.9). At the floor points tested every image is wholly visible through its
/// chain and no other chain reaches them, so L = ρ L_e Σ Πρ_s F(image).
struct Corner {
    scene: Scene,
    light: [DVec3; 4],
    wall_rho: f64,
    ceiling_rho: f64,
    l_e: f64,
    rho: f64,
}

fn corner(ceiling: bool) -> Corner {
    let (l_e, rho, wall_rho, ceiling_rho) = (6.0, 0.5, 0.9, 0.8);
    let light =
        [DVec3::new(0.5, 1.0, -0.1), DVec3::new(0.5, 1.0, 0.1), DVec3::new(0.5, 1.2, 0.1), DVec3::new(0.5, 1.2, -0.1)];
    let mut obj = ObjBuilder::default();
    obj.polygon("light", &light);
    obj.polygon("floor", &espelho_scene::builder::horizontal_rect(0.0, 6.0, -5.0, 5.0, 0.0, false));
    obj.polygon(
        "wall",
        &[DVec3::new(0.0, 0.0, -5.0), DVec3::new(0.0, 4.0, -5.0), DVec3::new(0.0, 4.0, 5.0), DVec3::new(0.0, 0.0, 5.0)],
    );
    if ceiling {
        obj.polygon("ceiling", &espelho_scene::builder::horizontal_rect(0.0, 6.0, -5.0, 5.0, 4.0, true));
    }
    let mtl = format!(
        "newmtl light\nKd 0 0 0\nKe {l_e} {l_e} {l_e}\nnewmtl floor\nKd {rho} {rho} {rho}\n\
         newmtl wall\nillum 3\nKs {wall_rho} {wall_rho} {wall_rho}\nnewmtl ceiling\nillum 3\nKs {ceiling_rho} {ceiling_rho} {ceiling_rho}\n"
    );
    // Looking down at the floor around x = 3 from below the ceiling.
    let scene = scene(&obj, &mtl, [3.0, 3.0, 0.0], [3.0, 0.0, 0.0], [1.0, 0.0, 0.0], 12.0);
    Corner { scene, light, wall_rho, ceiling_rho, l_e, rho }
}

impl Corner {
    /// The exact direct radiance at floor point p by the method of images, through
    /// chains of at most `depth` mirrors.
    fn exact(&self, p: DVec3, ceiling: bool, depth: u32) -> f64 {
        let through_wall = self.light.map(|c| DVec3::new(-c.x, c.y, c.z));
        let mut f = self.wall_rho * point_to_polygon(p, DVec3::Y, &through_wall);
        if ceiling && depth >= 2 {
            let then_ceiling = through_wall.map(|c| DVec3::new(c.x, 8.0 - c.y, c.z));
            f += self.wall_rho * self.ceiling_rho * point_to_polygon(p, DVec3::Y, &then_ceiling);
        }
        self.rho * self.l_e * f
    }
}

/// Renders the view pass alone (vertex radiance zero, so the image is the direct
/// light) with `seeds` different seeds: per pixel, the mean and its standard error.
fn direct_only_images(
    backend: Backend,
    selection: LightSelection,
    s: &Scene,
    depth: u32,
    seeds: u64,
) -> (Vec<f64>, Vec<f64>, u32) {
    let (mesh, caster) = build(backend, s, 0.5);
    let zero = vec![[0.0; 3]; mesh.positions.len()];
    let lights = DirectLights::choosing(selection, s, &mesh, Some(depth));
    let size = 8;
    let camera = PinholeCamera::new(&s.camera, size, size);
    let images: Vec<Image> = (0..seeds)
        .map(|seed| {
            let view = ViewScene::new(&mesh, &zero).with_direct(&lights, 4);
            let settings =
                ViewSettings { width: size, height: size, spp: 16, seed, max_depth: 8, mode: ViewMode::ReflectMirrors };
            render_view(&view, &camera, caster.as_ref(), &settings, &|_, _| {}).0
        })
        .collect();
    let n = seeds as f64;
    let pixels = (size * size) as usize;
    let mean: Vec<f64> = (0..pixels).map(|i| images.iter().map(|im| im.pixels[i][0] as f64).sum::<f64>() / n).collect();
    let error: Vec<f64> = (0..pixels)
        .map(|i| {
            let var = images.iter().map(|im| (im.pixels[i][0] as f64 - mean[i]).powi(2)).sum::<f64>() / (n - 1.0);
            (var / n).sqrt()
        })
        .collect();
    (mean, error, size)
}

/// Per pixel, the mean over seeds must be within 4 standard errors of the exact
/// radiance at the pixel's centre, plus how much the exact radiance varies across
/// the pixel (the box filter averages over it; measured from the exact formula at
/// the pixel's corners). Under either way of choosing lights.
fn check_against_images(backend: Backend, ceiling: bool, depth: u32) {
    for selection in [LightSelection::Tree, LightSelection::Power] {
        check_selection_against_images(backend, selection, ceiling, depth);
    }
}

fn check_selection_against_images(backend: Backend, selection: LightSelection, ceiling: bool, depth: u32) {
    let c = corner(ceiling);
    let (mean, error, size) = direct_only_images(backend, selection, &c.scene, depth, 6);
    let camera = PinholeCamera::new(&c.scene.camera, size, size);
    let on_floor = |x: f64, y: f64| {
        let d = camera.direction(x, y);
        camera.eye() + d * (camera.eye().y / -d.y)
    };
    for y in 0..size {
        for x in 0..size {
            let (fx, fy) = (x as f64, y as f64);
            let exact = c.exact(on_floor(fx + 0.5, fy + 0.5), ceiling, depth);
            let spread = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                .map(|(dx, dy)| (c.exact(on_floor(fx + dx, fy + dy), ceiling, depth) - exact).abs())
                .into_iter()
                .fold(0.0, f64::max);
            let i = (y * size + x) as usize;
            assert!(error[i] < 0.05 * exact, "pixel ({x},{y}): noise {} too large for {exact}", error[i]);
            assert!(
                (mean[i] - exact).abs() <= 4.0 * error[i] + spread + 1e-5 * exact,
                "pixel ({x},{y}), {selection}, ceiling {ceiling}, depth {depth}: {} vs exact {exact} (σ {}, spread {spread})",
                mean[i],
                error[i]
            );
        }
    }
}

#[test]
fn light_seen_only_through_one_mirror_matches_the_method_of_images_per_pixel() {
    each_backend(|backend| check_against_images(backend, false, 8));
}

#[test]
fn light_through_two_mirrors_in_sequence_matches_the_method_of_images_per_pixel() {
    each_backend(|backend| check_against_images(backend, true, 8));
}

/// At depth 1 the wall-then-ceiling chain is cut: it is counted, and its light is
/// missing from the image exactly (the one-mirror answer holds).
#[test]
fn the_depth_cap_cuts_chains_and_counts_them() {
    each_backend(|backend| {
        let c = corner(true);
        let (mesh, _) = build(backend, &c.scene, 0.5);
        let full = DirectLights::new(&c.scene, &mesh, Some(8)).summary;
        let capped = DirectLights::new(&c.scene, &mesh, Some(1)).summary;
        assert!(capped.chains_cut_at_depth > 0, "{capped:?}");
        assert!(capped.virtual_emitters < full.virtual_emitters, "{capped:?} vs {full:?}");
        assert_eq!(full.chains_cut_at_depth, 0, "a corner of two mirrors has no chain of nine: {full:?}");
        check_against_images(backend, true, 1);
    });
}

/// A closed cube whose faces all emit L_e and reflect ρ: the radiance everywhere is
/// L* = L_e/(1 − ρ), of which ρ L_e arrives straight from the emitters (every face is
/// one). The first pass's direct part at a vertex is ρ E S, S the row sum of its
/// estimated form factors, so S is measured from the split itself, and δ = max |1 − S|.
/// Under `--direct pixel` the image is the mesh's indirect part plus the light
/// samples' estimate of ρ L_e (exact in expectation in a closed cube), so:
/// pixel − mesh = ρ L_e (1 − S) on average, |pixel − mesh| ≤ ρ L_e δ; and the mesh
/// image is within the furnace bound ρδ/(1 − ρ(1 + δ)) of L* (the derivation of
/// `known_answers::furnace_enclosures_give_le_over_one_minus_rho`, the residual
/// being negligible at 1e-6). Both plus 4 standard errors of the image's mean, the
/// noise measured across the image (every pixel has one expectation).
#[test]
fn in_a_furnace_of_reflecting_emitters_direct_plus_indirect_is_the_whole() {
    each_backend(|backend| {
        let (l_e, rho) = (1.0, 0.5);
        let mut obj = ObjBuilder::default();
        for f in unit_cube_faces() {
            obj.polygon("w", &f);
        }
        let mtl = format!("newmtl w\nKd {rho} {rho} {rho}\nKe {l_e} {l_e} {l_e}\n");
        let s = scene(&obj, &mtl, [0.5, 0.5, 0.5], [0.5, 0.5, 1.0], [0.0, 1.0, 0.0], 60.0);
        let (mesh, caster) = build(backend, &s, 0.2);
        let settings =
            SolverSettings { residual: 1e-6, mirrors: MirrorMode::Off, keep_direct: true, ..Default::default() };
        let solver = Solver::new(&s, &mesh, settings);
        let solution = solver.solve(caster.as_ref(), &mut |_, _| {});
        let e = std::f64::consts::PI * l_e;
        let delta = solution.vertex_direct_radiosity.iter().map(|d| (1.0 - d[0] / (rho * e)).abs()).fold(0.0, f64::max);
        assert!(delta < 0.1, "row sums within {delta} of one: the split is not the direct light");
        let size = 16;
        let camera = PinholeCamera::new(&s.camera, size, size);
        let view_settings =
            ViewSettings { width: size, height: size, spp: 16, seed: 5, max_depth: 8, mode: ViewMode::ReflectMirrors };
        let full = solver.shown_radiance(&solution);
        let mesh_image =
            render_view(&ViewScene::new(&mesh, &full), &camera, caster.as_ref(), &view_settings, &|_, _| {}).0;
        let indirect = solver.shown_indirect_radiance(&solution);
        let lights = DirectLights::new(&s, &mesh, None);
        let view = ViewScene::new(&mesh, &indirect).with_direct(&lights, 4);
        let pixel_image = render_view(&view, &camera, caster.as_ref(), &view_settings, &|_, _| {}).0;
        let mean = |im: &Image| im.pixels.iter().map(|p| p[0] as f64).sum::<f64>() / im.pixels.len() as f64;
        let (m_mesh, m_pixel) = (mean(&mesh_image), mean(&pixel_image));
        let n = pixel_image.pixels.len() as f64;
        let spread =
            (pixel_image.pixels.iter().map(|p| (p[0] as f64 - m_pixel).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let noise = 4.0 * spread / n.sqrt() + 1e-6;
        let exact = l_e / (1.0 - rho);
        let mesh_bound = rho * delta / (1.0 - rho * (1.0 + delta)) * exact;
        assert!(spread < 0.1 * exact, "per-pixel noise {spread} too large");
        assert!((m_pixel - m_mesh).abs() <= rho * l_e * delta + noise, "pixel {m_pixel} vs mesh {m_mesh} (δ {delta})");
        assert!(
            (m_pixel - exact).abs() <= mesh_bound + rho * l_e * delta + noise,
            "pixel {m_pixel} vs exact {exact} (δ {delta})"
        );
    });
}

/// A faceted concave mirror (30 facets on a ring, all facing its centre and so each
/// other) around a light: chains grow as 30 · 29^(d−1), so depth 8 would be 10¹³ of
/// them per emitter element. They are bounded: the depth gives way until at most
/// `MAX_CHAINS_PER_EMITTER` remain (here depth 1, one chain per facet), every
/// emitter element is reported as limited, and finding them is quick.
#[test]
fn a_faceted_mirror_bounds_its_chains_and_reports_it() {
    each_backend(|backend| {
        let facets = 30;
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &espelho_scene::builder::horizontal_rect(-0.1, 0.1, -0.1, 0.1, 0.5, false));
        obj.polygon("ceiling", &espelho_scene::builder::horizontal_rect(-3.0, 3.0, -3.0, 3.0, 2.0, true));
        for i in 0..facets {
            let angle = |k: f64| 2.0 * std::f64::consts::PI * k / facets as f64;
            let (a, b) = (angle(i as f64), angle(i as f64 + 1.0));
            let at = |t: f64, y: f64| DVec3::new(2.0 * t.cos(), y, 2.0 * t.sin());
            // Wound so that the front faces the ring's centre.
            obj.polygon("mirror", &[at(a, 0.2), at(b, 0.2), at(b, 1.5), at(a, 1.5)]);
        }
        let mtl = "newmtl light\nKd 0 0 0\nKe 5 5 5\nnewmtl ceiling\nKd 0.5 0.5 0.5\nnewmtl mirror\nillum 3\nKs 0.9 0.9 0.9\n";
        let s = scene(&obj, mtl, [0.0, 1.0, 1.5], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 60.0);
        let (mesh, caster) = build(backend, &s, 0.5);
        let start = std::time::Instant::now();
        let lights = DirectLights::new(&s, &mesh, Some(8));
        let summary = lights.summary;
        assert!(start.elapsed().as_secs_f64() < 10.0, "finding the chains took {:?}", start.elapsed());
        assert_eq!(summary.apertures, facets, "{summary:?}");
        assert_eq!(summary.emitters_depth_limited, summary.emitters, "{summary:?}");
        assert!(summary.virtual_emitters <= summary.emitters * espelho_view::direct::MAX_CHAINS_PER_EMITTER);
        assert_eq!(summary.virtual_emitters, summary.emitters * facets, "depth 1: one chain per facet: {summary:?}");
        assert!(summary.chains_cut_at_depth > 0, "{summary:?}");
        // And the light those chains carry arrives: the ceiling is lit through the facets too.
        let at = SurfacePoint { position: DVec3::new(1.0, 2.0, 0.3), normal: -DVec3::Y, scale: 10.0 };
        let (with, _, _) = lights.estimate_at(caster.as_ref(), &at, [0.5; 3], 256, 1);
        let direct_only = DirectLights::new(&s, &mesh, None);
        let (without, _, _) = direct_only.estimate_at(caster.as_ref(), &at, [0.5; 3], 256, 1);
        assert!(without[0] > 0.0 && with[0] > without[0], "{with:?} vs {without:?}");
    });
}

/// A luminous ceiling of 882 elements (a 10 × 10 panel at height 5, facing down,
/// as the Conference Room and Sponza are lit): at the floor's centre and corner,
/// just under the panel, and on a wall a hundredth from the panel's edge (where the
/// nearest elements subtend most of the hemisphere and the farthest are seen at
/// grazing angles), the tree and choice by power both agree with Lambert's formula
/// for the whole panel within 4 of their standard errors.
#[test]
fn under_a_luminous_ceiling_both_choices_agree_with_lamberts_formula() {
    each_backend(|backend| {
        let rho = 0.5;
        let panel = espelho_scene::builder::horizontal_rect(-5.0, 5.0, -5.0, 5.0, 5.0, true);
        let mut obj = ObjBuilder::default();
        obj.polygon("light", &panel);
        obj.polygon("floor", &espelho_scene::builder::horizontal_rect(-5.0, 5.0, -5.0, 5.0, 0.0, false));
        let mtl = format!("newmtl light\nKd 0 0 0\nKe 1 1 1\nnewmtl floor\nKd {rho} {rho} {rho}\n");
        let s = scene(&obj, &mtl, [0.0, 1.0, 4.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0);
        let (mesh, caster) = build(backend, &s, 0.7);
        let tree = DirectLights::choosing(LightSelection::Tree, &s, &mesh, None);
        let power = DirectLights::choosing(LightSelection::Power, &s, &mesh, None);
        assert_eq!(tree.summary.emitters, 882);
        let points = [
            (DVec3::new(0.3, 0.0, 0.2), DVec3::Y),
            (DVec3::new(4.9, 0.0, 4.8), DVec3::Y),
            (DVec3::new(0.1, 4.8, 0.0), DVec3::Y),
            (DVec3::new(-4.99, 4.5, 0.3), DVec3::X),
            (DVec3::new(-4.99, 4.95, 2.0), DVec3::X),
        ];
        for (i, (position, normal)) in points.into_iter().enumerate() {
            let at = SurfacePoint { position, normal, scale: 10.0 };
            let exact = rho * point_to_polygon(at.position, at.normal, &panel);
            for lights in [&tree, &power] {
                let (mean, variance, _) = lights.estimate_at(caster.as_ref(), &at, [rho; 3], 16384, i as u64);
                let sigma = variance[0].sqrt();
                assert!(
                    (mean[0] - exact).abs() <= 4.0 * sigma + 1e-5 * exact,
                    "{position} by {}: {} vs exact {exact} (σ {sigma})",
                    lights.summary.selection,
                    mean[0]
                );
            }
        }
    });
}
