//! Property tests over random scenes and settings: whatever the geometry, the first
//! pass gives finite, non-negative radiance, conserves power within what its form
//! factors' row sums allow, and balances the power it carries by way of mirrors.

use espelho_radiosity::{MirrorMode, SolverSettings};
use espelho_scene::builder::ObjBuilder;
use espelho_scene::{MaterialKind, MeshSettings};
use espelho_stability::Run;
use glam::DVec3;
use proptest::prelude::*;

/// A planar convex polygon: a triangle or a parallelogram spanned from a corner.
#[derive(Debug, Clone)]
struct Polygon {
    corners: Vec<DVec3>,
    material: usize,
}

fn point() -> impl Strategy<Value = DVec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

fn polygon() -> impl Strategy<Value = Polygon> {
    (point(), point(), point(), any::<bool>(), 0usize..4).prop_map(|(a, u, v, quad, material)| {
        let (u, v) = (u * 0.8, v * 0.8);
        let corners = if quad { vec![a, a + u, a + u + v, a + v] } else { vec![a, a + u, a + v] };
        Polygon { corners, material }
    })
}

/// Materials: 0 an emitter, 1 and 2 diffuse, 3 a mirror.
fn mtl(rho: [f64; 2], emission: f64, rho_s: f64) -> String {
    format!(
        "newmtl m0\nKd 0.1 0.2 0.3\nKe {emission} {emission} {emission}\nnewmtl m1\nKd {r} {r} {r}\nnewmtl m2\nKd {s} 0.5 {s}\nnewmtl m3\nillum 3\nKs {rho_s} {rho_s} {rho_s}\n",
        r = rho[0],
        s = rho[1]
    )
}

fn mode() -> impl Strategy<Value = MirrorMode> {
    prop_oneof![Just(MirrorMode::Off), Just(MirrorMode::Paper), Just(MirrorMode::Flux), Just(MirrorMode::Images)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn random_scenes_give_finite_non_negative_radiance_and_balanced_power(
        polygons in prop::collection::vec(polygon(), 2..7),
        rho in (0.0..0.95f64, 0.0..0.95f64),
        emission in 0.01..100.0f64,
        rho_s in 0.0..1.0f64,
        mirrors in mode(),
        samples in prop_oneof![Just(1u32), Just(4), Just(9), Just(16)],
        seed in any::<u64>(),
        overshoot in any::<bool>(),
    ) {
        let mut obj = ObjBuilder::default();
        // The first polygon always emits, so that the scene is valid.
        for (i, p) in polygons.iter().enumerate() {
            obj.polygon(&format!("m{}", if i == 0 { 0 } else { p.material }), &p.corners);
        }
        // Degenerate random polygons are the loader's to refuse; those scenes are not this test's.
        let scene = obj.try_scene_with(&mtl([rho.0, rho.1], emission, rho_s), "");
        prop_assume!(scene.is_ok());
        let scene = scene.unwrap();
        let settings = SolverSettings {
            samples, seed, mirrors, overshoot, residual: 1e-3, max_shots: 300,
            max_seconds: f64::INFINITY, ..Default::default()
        };
        let run = Run::solve(espelho_raycast::Backend::EMBREE, &scene, MeshSettings::elements(0.3, 0.2), settings).unwrap();
        for l in run.radiance.iter().chain(&run.display) {
            prop_assert!(l.iter().all(|v| v.is_finite()), "non-finite radiance {l:?}");
        }
        if !overshoot {
            // Overshooting may leave a vertex transiently below its emission; plain shooting only adds.
            prop_assert!(run.radiance.iter().flatten().all(|&v| v >= 0.0), "negative radiance");
        }
        // Power: Σ B A over diffuse elements (vertex means) cannot exceed what the
        // emitters give times 1/(1 − ρ_max S) with row sums S ≤ 1.2 (the estimate's
        // noise with one sample is large; the disk term only lowers it).
        let (mut emitted, mut total, mut rho_max) = (0.0, 0.0, 0.0f64);
        for e in &run.mesh.elements {
            let surface = &scene.surfaces[e.surface as usize];
            let m = scene.material_of(surface);
            if m.kind != MaterialKind::Diffuse { continue; }
            rho_max = rho_max.max(m.reflectance.iter().copied().fold(0.0, f64::max));
            emitted += std::f64::consts::PI * m.emitted_radiance[1] * e.area;
            let b: f64 = e.vertices.iter().map(|&v| run.solution.vertex_radiosity[v as usize][1]).sum::<f64>() / 3.0;
            total += b * e.area;
        }
        let gain = 1.0 / (1.0 - (rho_max * 1.2).min(0.999));
        prop_assert!(total <= emitted * gain * (1.0 + 1e-9), "power {total} from {emitted} emitted exceeds ×{gain}");
        // Mirror transport balances: what leaves shooters towards mirrors arrives, is
        // absorbed, escapes or meets the depth cap (the paper mode excepted, by design).
        if let Some(m) = &run.solution.mirrors {
            if m.mode != MirrorMode::Paper {
                prop_assert!(m.balance.path_imbalance() <= 1e-9, "mirror imbalance {}", m.balance.path_imbalance());
            }
        }
    }
}
