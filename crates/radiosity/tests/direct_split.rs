//! The split of `--direct pixel`: the first pass keeps the radiosity that arrived
//! straight from emitters apart from the rest, in every mirror mode, without
//! changing the transport.

mod common;

use common::{each_backend, solve};
use espelho_radiosity::{MirrorMode, SolverSettings};
use espelho_scene::Scene;

/// The built-in scene with a light that does not reflect (`Kd 0`), so that what an
/// emitter shoots first is its emission alone (an emitter that reflects is the
/// furnace test's, in `tests/direct_light.rs`). The light's elements face down and do
/// not see each other, so the first shots are theirs (asserted: after as many shots
/// as there are emitter elements, each has shot its emission). What those shots
/// deposit, directly and by way of mirrors, is exactly the direct light; so the
/// direct part of a longer solve must equal, at every vertex and to rounding, the
/// radiosity after those shots less the emission (the solve after no shot), and be
/// no more than all the light received. In every mirror mode.
#[test]
fn the_direct_part_is_what_the_emitters_own_shots_deposited_in_every_mirror_mode() {
    each_backend(|backend| {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/cornell/");
        let read = |name: &str| std::fs::read_to_string(format!("{dir}{name}")).unwrap();
        let mtl = read("cornell.mtl").replace("Kd 0.78 0.78 0.78", "Kd 0 0 0");
        assert!(mtl.contains("Kd 0 0 0"), "the light's reflectance was replaced");
        let (toml, obj) = (read("cornell.toml"), read("cornell.obj"));
        let files = [("cornell.toml", toml.as_str()), ("cornell.obj", obj.as_str()), ("cornell.mtl", mtl.as_str())];
        let scene = Scene::from_memory(&files, "cornell.toml").unwrap();
        for mirrors in MirrorMode::ALL {
            let settings = |max_shots| SolverSettings {
                mirrors,
                max_shots,
                residual: 0.0,
                keep_direct: true,
                ..Default::default()
            };
            let (mesh, emission) = solve(backend, &scene, 150.0, settings(0));
            let emitters: Vec<usize> = (0..mesh.elements.len())
                .filter(|&e| {
                    !mesh.attributes.is_mirror(e) && mesh.attributes.emitted_radiance[e].iter().any(|&l| l > 0.0)
                })
                .collect();
            let n = emitters.len() as u64;
            let (_, first) = solve(backend, &scene, 150.0, settings(n));
            let (_, full) = solve(backend, &scene, 150.0, settings(4 * n + 100));
            for &e in &emitters {
                let emitted = std::f64::consts::PI * mesh.attributes.emitted_radiance[e][0];
                assert!(
                    first.element_unshot[e][0] < 1e-6 * emitted,
                    "{mirrors}: emitter {e} not among the first {n} shots"
                );
            }
            let mut direct_total = 0.0;
            for v in 0..mesh.positions.len() {
                let (b0, b1, b) = (emission.vertex_radiosity[v], first.vertex_radiosity[v], full.vertex_radiosity[v]);
                let d = full.vertex_direct_radiosity[v];
                for c in 0..3 {
                    let expected = b1[c] - b0[c];
                    assert!(
                        (d[c] - expected).abs() <= 1e-12 * b[c].max(1e-300),
                        "{mirrors}: vertex {v} channel {c}: direct {} vs the emitters' shots {expected}",
                        d[c]
                    );
                    assert!(
                        d[c] >= 0.0 && d[c] <= (b[c] - b0[c]) * (1.0 + 1e-12),
                        "{mirrors}: vertex {v}: {d:?} of {b:?}"
                    );
                    direct_total += d[c];
                }
            }
            assert!(direct_total > 0.0, "{mirrors}: no direct light at all");
            // The first N shots' direct part is all of their light.
            for v in 0..mesh.positions.len() {
                for c in 0..3 {
                    let received = first.vertex_radiosity[v][c] - emission.vertex_radiosity[v][c];
                    assert!(
                        (first.vertex_direct_radiosity[v][c] - received).abs() <= 1e-12 * received.abs().max(1e-300)
                    );
                }
            }
        }
    });
}
