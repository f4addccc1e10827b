//! The `espelho` program end to end: outputs, determinism, and every kind of bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn espelho(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_espelho")).args(args).output().expect("the binary runs")
}

fn data(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(path)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Each bad input: the case directory, what the message must locate (file and line or key), and what it must say.
const BAD: &[(&str, &str, &str)] = &[
    ("unknown_top_level_key", "scene.toml: TOML parse error at line 2", "unknown field `colour`"),
    ("unknown_camera_key", "scene.toml: TOML parse error at line 7", "unknown field `fov`"),
    ("toml_syntax_error", "scene.toml: TOML parse error at line 1", "invalid basic string"),
    ("missing_camera", "scene.toml", "missing field `camera`"),
    ("bad_fov", "scene.toml: camera.fov_y", "expected degrees in (0, 180)"),
    (
        "unknown_material_override",
        "scene.toml: materials.lamp",
        "no material of that name in the mesh's MTL files (they define `light`, `white`)",
    ),
    ("zero_spp", "scene.toml: image.spp", "expected at least 1"),
    ("missing_mesh_file", "nope.obj", "cannot read"),
    ("missing_mtl_file", "scene.obj:1", "nope.mtl"),
    ("kd_above_one", "scene.mtl:2", "Kd [0.5, 1.2, 0.5] is outside [0, 1]"),
    ("kd_negative", "scene.mtl:2", "is outside [0, 1]"),
    ("mirror_ks_above_one", "scene.mtl:8", "mirror Ks [1.5, 0.9, 0.9] is outside [0, 1]"),
    ("mirror_without_ks", "scene.mtl:7", "needs Ks"),
    ("negative_emission", "scene.mtl:5", "is negative"),
    ("nan_coordinate", "scene.obj:5", "expected a finite number, found `nan`"),
    ("inf_coordinate", "scene.obj:6", "expected a finite number, found `inf`"),
    ("repeated_index", "scene.obj:7", "vertex 2 is repeated"),
    ("index_out_of_range", "scene.obj:13", "vertex index 9 is out of range"),
    ("index_zero", "scene.obj:7", "vertex index 0 is out of range"),
    ("too_few_indices", "scene.obj:7", "needs at least 3 vertices"),
    ("unknown_material", "scene.obj:7", "usemtl `marble`"),
    ("no_emitter", "scene.obj", "no emitter"),
    ("unknown_obj_statement", "scene.obj:8", "unknown OBJ statement `frobnicate`"),
    ("garbage_obj", "scene.obj", "not UTF-8"),
    ("unknown_mirror_mode", "scene.toml: solver.mirrors", "expected one of `off`, `paper`, `flux`, `images`"),
    ("unknown_direct", "scene.toml: render.direct", "unknown variant `pxl`, expected `mesh` or `pixel`"),
    ("zero_mirror_depth", "scene.toml: solver.mirror_depth", "expected at least 1"),
    ("negative_group_tolerance", "scene.toml: solver.group_tolerance", "expected a fraction of at least 0"),
    ("unknown_edge_name", "scene.toml: meshing.edges.marble", "no object or material of the mesh is called `marble`"),
    ("truncated_obj", "scene.obj:13", "needs at least 3 vertices, found 2"),
    ("truncated_mtl", "scene.mtl:5", "Ke: missing number"),
    ("truncated_toml", "scene.toml: TOML parse error at line 4", "unclosed array"),
    ("garbage_mtl", "scene.mtl", "not UTF-8"),
    ("garbage_toml", "scene.toml", "not UTF-8"),
    ("normal_index_out_of_range", "scene.obj:14", "normal index 9 is out of range"),
    ("huge_mesh", "scene.toml: meshing would make about 1342177280 elements", "GiB available: raise --max-edge"),
    ("bad_smoothing_group", "scene.obj:3", "s: expected a smoothing group number or `off`, found `smooth`"),
    ("bad_crease_angle", "scene.toml", "crease_angle: expected degrees in [0, 180], found 270"),
    ("negative_patch_edge", "scene.toml", "patch_edge: expected a length of 0 or more, found -2"),
    ("zero_max_elements", "scene.toml", "max_elements: expected at least 1, found 0"),
    ("zero_patch_elements", "scene.toml", "patch_elements: expected at least 1, found 0"),
    ("negative_min_edge", "scene.toml", "min_edge: expected a positive finite number, found -0.5"),
];

#[test]
fn every_bad_input_is_a_located_error_with_a_nonzero_exit_and_no_output() {
    let out = tempfile::tempdir().unwrap();
    // The control: the same scene without the defect renders.
    let good = espelho(&["render", data("good/scene.toml").to_str().unwrap(), "--out", out.path().to_str().unwrap()]);
    assert!(good.status.success(), "{}", stderr(&good));
    let before: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect();
    assert_eq!(before.len(), 4);

    let cases: std::collections::HashSet<String> = std::fs::read_dir(data("bad"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(cases.len(), BAD.len(), "every case directory has a row in BAD");
    for (case, location, message) in BAD {
        assert!(cases.contains(*case), "{case} has no directory");
        let scene = data(&format!("bad/{case}/scene.toml"));
        let o = espelho(&["render", scene.to_str().unwrap(), "--out", out.path().to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{case}: exit status {:?}\n{err}", o.status);
        assert!(!err.contains("panicked"), "{case} panicked:\n{err}");
        assert!(err.contains(&format!("{case}/{location}")), "{case}: message does not locate `{location}`:\n{err}");
        assert!(err.contains(message), "{case}: message does not say `{message}`:\n{err}");
    }
    // The good outputs are untouched, and no temporary is left behind.
    for (path, bytes) in &before {
        assert_eq!(&std::fs::read(path).unwrap(), bytes, "{} was overwritten", path.display());
    }
    assert_eq!(std::fs::read_dir(out.path()).unwrap().count(), 4);
}

#[test]
fn bad_command_line_values_and_missing_files_are_errors() {
    let out = tempfile::tempdir().unwrap();
    let o = out.path().to_str().unwrap();
    let scene = data("good/scene.toml");
    let scene = scene.to_str().unwrap();
    for (args, message) in [
        (vec!["render", scene, "--spp", "0", "--out", o], "--spp: expected at least 1"),
        (vec!["render", scene, "--max-edge=-1", "--out", o], "--max-edge: expected a positive finite number"),
        (vec!["render", scene, "--residual", "2", "--out", o], "--residual: expected a fraction in [0, 1)"),
        (
            vec!["render", scene, "--group-tolerance=-1", "--out", o],
            "--group-tolerance: expected a fraction of at least 0",
        ),
        (vec!["render", scene, "--backend", "optix", "--out", o], "--backend: unknown backend `optix`"),
        (vec!["render", "does-not-exist.toml", "--out", o], "does-not-exist.toml: cannot read"),
        (
            vec!["mirrors-study", "--ambient", "--out", o],
            "--ambient: mirrors-study compares the first pass's transport",
        ),
        (vec!["bench", "--threads", "1"], "--threads: bench measures one thread and every core itself"),
    ] {
        let r = espelho(&args);
        assert!(!r.status.success(), "{args:?} succeeded");
        assert!(stderr(&r).contains(message), "{args:?}: {}", stderr(&r));
        assert!(!stderr(&r).contains("panicked"));
    }
    // An output directory that cannot be created, even by root: /proc takes no new directories.
    let r = espelho(&["render", scene, "--out", "/proc/espelho-test-output"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(stderr(&r).contains("/proc/espelho-test-output: cannot create the output directory"), "{}", stderr(&r));
    // An output directory that is a file's child.
    let file = out.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let r = espelho(&["render", scene, "--out", file.join("sub").to_str().unwrap()]);
    assert!(!r.status.success());
    assert!(stderr(&r).contains("cannot create the output directory"), "{}", stderr(&r));
}

fn read_exr(path: &Path) -> (usize, usize, Vec<[f32; 3]>) {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .unwrap();
    let layer = &image.layer_data;
    let names: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
    assert_eq!(names, ["B", "G", "R"], "channels R, G, B (stored alphabetically)");
    for c in &layer.channel_data.list {
        assert!(matches!(c.sample_data, FlatSamples::F32(_)), "float32 channel {}", c.name);
    }
    let get = |i: usize| match &layer.channel_data.list[i].sample_data {
        FlatSamples::F32(v) => v.clone(),
        _ => unreachable!(),
    };
    let (b, g, r) = (get(0), get(1), get(2));
    let size = layer.size;
    (size.0, size.1, (0..r.len()).map(|i| [r[i], g[i], b[i]]).collect())
}

/// A small, fast version of the built-in scene.
/// The backends the binary offers, as it names them when refusing an unknown one:
/// the end-to-end tests below that take it run over every one (a new backend is
/// tested by being offered).
fn backends() -> Vec<String> {
    let o = espelho(&["render", "--backend", "no-such-backend"]);
    let message = stderr(&o);
    let list = message.split("expected one of: ").nth(1).expect("the error lists the backends");
    list.trim().trim_end_matches(')').split(", ").map(str::to_string).collect()
}

/// The traversals among [`backends`]: each but Embree's packet and stream forms, which
/// share Embree's tree and traversal (the cheapest end-to-end tests run those too, and
/// `crates/raycast/tests/backends.rs` holds them to Embree's answers ray by ray).
fn traversals() -> Vec<String> {
    backends().into_iter().filter(|b| !b.starts_with("embree-")).collect()
}

/// The built-in scene, small and quick, with `more` flags.
fn small_builtin_with(out: &Path, threads: &str, more: &[&str]) -> Output {
    let mut args = vec![
        "render",
        "--out",
        out.to_str().unwrap(),
        "--max-edge",
        "150",
        "--mirror-max-edge",
        "60",
        "--width",
        "48",
        "--height",
        "40",
        "--spp",
        "4",
        "--residual",
        "0.02",
        "--threads",
        threads,
        "--seed",
        "11",
    ];
    args.extend_from_slice(more);
    espelho(&args)
}

#[test]
fn render_writes_every_output_in_its_format() {
    let all = backends();
    assert!(all.len() >= 2 && all.contains(&"embree".to_string()), "{all:?}");
    for backend in &all {
        render_writes_every_output_with(backend);
    }
}

fn render_writes_every_output_with(backend: &str) {
    let dir = tempfile::tempdir().unwrap();
    let o = small_builtin_with(dir.path(), "2", &["--backend", backend]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A line per stage when not on a terminal.
    for stage in ["loaded built-in:cornell", "meshed:", "first pass:", "view pass:", "wrote"] {
        assert!(stderr(&o).contains(stage), "no `{stage}` line:\n{}", stderr(&o));
    }
    let (w, h, pixels) = read_exr(&dir.path().join("image.exr"));
    assert_eq!((w, h), (48, 40));
    assert!(pixels.iter().all(|p| p.iter().all(|c| c.is_finite() && *c >= 0.0)));
    // The light is in view, and its radiance is Ke = (17, 12, 4).
    let brightest = pixels.iter().fold([0.0f32; 3], |m, p| if p[0] > m[0] { *p } else { m });
    for (c, ke) in [17.0, 12.0, 4.0].iter().enumerate() {
        assert!((brightest[c] - ke).abs() < 0.05 * ke, "light pixel {brightest:?}");
    }
    let png = image::open(dir.path().join("image.png")).unwrap();
    assert_eq!((png.width(), png.height()), (48, 40));

    let ply = std::fs::read_to_string(dir.path().join("mesh.ply")).unwrap();
    let header: Vec<&str> = ply.lines().take_while(|l| *l != "end_header").collect();
    for p in ["x", "y", "z", "nx", "ny", "nz", "radiance_r", "radiance_g", "radiance_b"] {
        assert!(header.contains(&format!("property float {p}").as_str()), "PLY lacks {p}");
    }
    for p in ["red", "green", "blue"] {
        assert!(header.contains(&format!("property uchar {p}").as_str()), "PLY lacks {p}");
    }
    assert!(header.contains(&"property list uchar int vertex_indices"));

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    let vertices = header.iter().find_map(|l| l.strip_prefix("element vertex ")).unwrap();
    assert_eq!(report["mesh"]["vertices"].to_string(), vertices);
    assert_eq!(report["backend"], backend);
    // A small scene: `auto` chose the progressive shooter, and says why.
    assert_eq!(report["first_pass"]["method"], "progressive");
    assert!(report["first_pass"]["method_chosen"].as_str().unwrap().starts_with("auto: "), "{}", report["first_pass"]);
    assert_eq!(report["first_pass"]["noise"], serde_json::Value::Null);
    assert_eq!(report["first_pass"]["stop_reason"], "residual");
    assert!(report["first_pass"]["residual"].as_f64().unwrap() <= 0.02);
    assert!(report["first_pass"]["visibility_rays"].as_u64().unwrap() > 0);
    assert!(report["view_pass"]["reflected_rays"].as_u64().unwrap() > 0, "the camera sees the mirror");
    // The shots' steps are timed apart, each within the pass, and each step that ran took time.
    let steps = &report["first_pass"]["shot_phases"];
    let step = |name: &str| steps[name].as_f64().unwrap_or_else(|| panic!("shot_phases.{name}"));
    let names = ["gather_seconds", "shooter_seconds", "shot_seconds", "keep_seconds", "mirror_seconds"];
    let sum: f64 = names.iter().map(|n| step(n)).sum();
    assert!(names.iter().all(|n| step(n) > 0.0), "every step ran: {steps}");
    assert!(sum <= report["first_pass"]["seconds"].as_f64().unwrap(), "the steps within the pass: {steps}");
    // The built-in scene's shots each ran in one region, which its workers worked in.
    let region = step("region_seconds");
    assert!(region > 0.0 && region <= step("shot_seconds"), "the regions within the shots: {steps}");
    assert!(step("region_work_seconds") > 0.0, "{steps}");
    assert!(report["first_pass"]["mirror_rays"].as_u64().unwrap() > 0, "mirror transport ran");
    let phases: Vec<&str> = report["phases"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(phases, ["load", "mesh", "build_bvh", "first_pass_setup", "first_pass", "view_pass", "write"]);
}

/// Adaptive subdivision is on by default: its round is logged and reported by cause,
/// the report's mesh and `mesh.ply` are the refined mesh, and `--refine 0` keeps the
/// mesh as built.
#[test]
fn refinement_is_on_by_default_logged_reported_and_shown_in_the_mesh() {
    for backend in traversals() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let refined = small_builtin_with(a.path(), "2", &["--backend", &backend]);
        assert!(refined.status.success(), "{}", stderr(&refined));
        assert!(stderr(&refined).contains("refinement round 1: at residual"), "{}", stderr(&refined));
        let plain = small_builtin_with(b.path(), "2", &["--refine", "0", "--backend", &backend]);
        assert!(plain.status.success(), "{}", stderr(&plain));
        let report = |dir: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
        };
        let (r, p) = (report(a.path()), report(b.path()));
        assert!(p["first_pass"]["refinement"].is_null());
        let rounds = r["first_pass"]["refinement"]["rounds"].as_array().unwrap();
        assert_eq!(rounds.len(), 1);
        let round = &rounds[0];
        let count = |key: &str| round[key].as_u64().unwrap();
        assert!(count("refined_for_shadow") + count("refined_for_gradient") > 0, "{round}");
        assert_eq!(count("elements_before"), p["mesh"]["elements"].as_u64().unwrap());
        assert_eq!(count("elements_after"), r["mesh"]["elements"].as_u64().unwrap());
        assert!(r["mesh"]["vertices"].as_u64().unwrap() > p["mesh"]["vertices"].as_u64().unwrap());
        assert_eq!(r["settings"]["refine"]["rounds"], 1);
        let ply_vertices = |dir: &Path| -> String {
            let ply = std::fs::read_to_string(dir.join("mesh.ply")).unwrap();
            ply.lines().find_map(|l| l.strip_prefix("element vertex ").map(str::to_string)).unwrap()
        };
        assert_eq!(ply_vertices(a.path()), r["mesh"]["vertices"].to_string());
    }
}

#[test]
fn same_seed_gives_the_same_result_whatever_the_thread_count() {
    for backend in backends() {
        same_seed_same_result_with(&backend);
    }
}

fn same_seed_same_result_with(backend: &str) {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    assert!(small_builtin_with(a.path(), "1", &["--backend", backend]).status.success());
    assert!(small_builtin_with(b.path(), "2", &["--backend", backend]).status.success());
    for file in ["mesh.ply", "image.png"] {
        assert!(
            std::fs::read(a.path().join(file)).unwrap() == std::fs::read(b.path().join(file)).unwrap(),
            "{file} differs"
        );
    }
    assert_eq!(read_exr(&a.path().join("image.exr")).2, read_exr(&b.path().join("image.exr")).2);
    // Direct light per pixel too (light samples, virtual emitters, the first pass's split).
    let (c, d) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let pixel = ["--direct", "pixel", "--light-samples", "2", "--backend", backend];
    assert!(small_builtin_with(c.path(), "1", &pixel).status.success());
    assert!(small_builtin_with(d.path(), "2", &pixel).status.success());
    assert_eq!(read_exr(&c.path().join("image.exr")).2, read_exr(&d.path().join("image.exr")).2);
    assert_ne!(read_exr(&a.path().join("image.exr")).2, read_exr(&c.path().join("image.exr")).2);
}

/// Renders the built-in scene into a fresh directory with `args` and returns its report.
fn render_report(args: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let mut all = vec!["render", "--out", dir.path().to_str().unwrap(), "--width", "8", "--height", "8", "--spp", "1"];
    all.extend_from_slice(args);
    let o = espelho(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap()
}

#[test]
fn shot_and_time_budgets_stop_the_first_pass_and_say_so() {
    for backend in traversals() {
        let b = ["--backend", backend.as_str()];
        let report = render_report(&[&b[..], &["--max-edge", "150", "--max-shots", "5"]].concat());
        assert_eq!(report["backend"], backend.as_str());
        assert_eq!(report["first_pass"]["stop_reason"], "shot_budget");
        assert_eq!(report["first_pass"]["shots"], 5);
        assert_eq!(report["partial"], true);
        assert_eq!(report["partial_reason"], "shot_budget");
        let report = render_report(&[&b[..], &["--residual", "0", "--max-seconds", "0.5"]].concat());
        assert_eq!(report["first_pass"]["stop_reason"], "time_budget");
        assert_eq!(report["partial"], true);
        assert_eq!(report["partial_reason"], "time_budget");
        let report = render_report(&[&b[..], &["--max-edge", "150"]].concat());
        assert_eq!(report["partial"], false);
        assert!(report["partial_reason"].is_null());
    }
}

#[test]
fn documented_warnings_are_reported_counted_and_the_render_goes_on() {
    for backend in traversals() {
        let dir = tempfile::tempdir().unwrap();
        let (scene, out) = (data("warn/scene.toml"), dir.path().to_str().unwrap().to_string());
        let o = espelho(&["render", scene.to_str().unwrap(), "--out", &out, "--backend", &backend]);
        assert!(o.status.success(), "{}", stderr(&o));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
        let warnings: Vec<String> =
            report["warnings"].as_array().unwrap().iter().map(|w| w.as_str().unwrap().to_string()).collect();
        for (line, says) in [
            ("scene.obj:15", "vertex normals (vn) point against its winding"),
            ("scene.obj:20", "degenerate face (zero area) dropped"),
            ("scene.obj:25", "corners of the face that coincide with a neighbour (duplicate vertices) were merged"),
            // Statements real files hold that a radiosity scene does not use: one warning per kind.
            ("scene.obj:26", "`l` skipped (2 statements): lines have no area"),
            ("scene.obj:29", "`cstype` skipped: free-form curves and surfaces are not supported"),
            ("scene.obj:34", "the face crosses itself (a bow-tie): split into the fan of triangles"),
            // Materials as real files have them.
            ("scene.mtl:3", "material `white`: Kd is given again (first at line 2); the first is used"),
            ("scene.mtl:4", "material `white`: map_Kd `wood.png` cannot be read"),
            ("scene.mtl:17", "`bump` skipped: only diffuse texture maps (map_Kd) are used"),
            ("scene.mtl:9", "material `paper`: Kd [1.0, 1.0, 1.0] reflects all the light it receives"),
            ("scene.mtl", "illum 2 (highlights) is not supported: `varnish` (line 14) rendered as Lambertian"),
            ("scene.mtl", "illum 7 (glass and refraction) is not supported: `glass` (line 11) rendered as Lambertian"),
        ] {
            assert!(
                warnings.iter().any(|w| w.contains(line) && w.contains(says)),
                "no `{says}` at {line}: {warnings:?}"
            );
            assert!(stderr(&o).contains(says), "not on stderr: {says}");
        }
        assert_eq!(warnings.len(), 12, "{warnings:?}");
        // Two surfaces are left (the degenerate face dropped, the merged quad kept as a
        // triangle) beside the floor, and the bow-tie's two triangles.
        assert_eq!(report["mesh"]["surfaces"], 5);
    }
}

#[test]
fn an_interrupted_render_writes_what_it_has_marked_partial() {
    for backend in traversals() {
        let dir = tempfile::tempdir().unwrap();
        // Residual 0 and no budget: the first pass would run for 600 s; Ctrl-C stops it.
        let child = Command::new(env!("CARGO_BIN_EXE_espelho"))
            .args(["render", "--out", dir.path().to_str().unwrap(), "--residual", "0", "--max-edge", "40"])
            .args(["--backend", backend.as_str()])
            .args(["--width", "32", "--height", "32", "--spp", "1"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_secs(3));
        let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
        assert!(kill.success());
        let started = std::time::Instant::now();
        let output = child.wait_with_output().unwrap();
        assert!(started.elapsed().as_secs() < 60, "Ctrl-C did not stop the first pass");
        assert!(output.status.success(), "{}", stderr(&output));
        assert!(stderr(&output).contains("interrupted"), "{}", stderr(&output));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
        assert_eq!(report["partial"], true);
        assert_eq!(report["partial_reason"], "interrupted");
        assert_eq!(report["first_pass"]["stop_reason"], "interrupted");
        assert!(report["first_pass"]["shots"].as_u64().unwrap() > 0);
        // Every output is whole: the image decodes at its size, no temporary is left.
        let (w, h, pixels) = read_exr(&dir.path().join("image.exr"));
        assert_eq!((w, h), (32, 32));
        assert!(pixels.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
        assert!(pixels.iter().flatten().any(|v| *v > 0.0));
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
        assert_eq!(names.len(), 4, "{names:?}");
    }
}

/// Ctrl-C during the view pass stops it at the next tile: the image is written whole,
/// at its size, with the tiles not rendered black, and the report says how many were.
#[test]
fn an_interrupted_view_pass_writes_its_tiles_so_far_marked_partial() {
    use std::io::BufRead;
    for backend in traversals() {
        let dir = tempfile::tempdir().unwrap();
        // One shot, then a view pass of about 270 million camera rays (tens of seconds on two cores).
        let mut child = Command::new(env!("CARGO_BIN_EXE_espelho"))
            .args(["render", "--out", dir.path().to_str().unwrap(), "--max-shots", "1", "--max-edge", "150"])
            .args(["--backend", backend.as_str()])
            .args(["--width", "1024", "--height", "1024", "--spp", "256"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
        let mut log = String::new();
        for line in lines.by_ref() {
            let line = line.unwrap();
            log.push_str(&line);
            log.push('\n');
            if line.contains("first pass:") {
                break;
            }
        }
        assert!(log.contains("first pass:"), "{log}");
        std::thread::sleep(std::time::Duration::from_millis(500));
        let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
        assert!(kill.success());
        let started = std::time::Instant::now();
        for line in lines {
            log.push_str(&line.unwrap());
            log.push('\n');
        }
        let status = child.wait().unwrap();
        assert!(started.elapsed().as_secs() < 10, "Ctrl-C did not stop the view pass:\n{log}");
        assert!(status.success(), "{log}");
        assert!(log.contains("view pass interrupted"), "{log}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
        assert_eq!(report["partial"], true);
        assert_eq!(report["partial_reason"], "interrupted");
        let view = &report["view_pass"];
        let (tiles, rendered) = (view["tiles"].as_u64().unwrap(), view["tiles_rendered"].as_u64().unwrap());
        assert_eq!(tiles, 64 * 64);
        assert!(rendered < tiles, "{view}");
        // Every camera ray counted is of a tile rendered: 16 x 16 pixels at 256 samples each.
        assert_eq!(view["camera_rays"].as_u64().unwrap(), rendered * 16 * 16 * 256);
        let (w, h, pixels) = read_exr(&dir.path().join("image.exr"));
        assert_eq!((w, h), (1024, 1024));
        assert!(pixels.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
    }
}

#[test]
fn mirror_modes_report_their_transport_and_a_scene_without_mirrors_runs_none() {
    let modes = ["off", "paper", "flux", "images"];
    for (mode, backend) in traversals().iter().flat_map(|b| modes.map(|m| (m, b.clone()))) {
        let report = render_report(&[
            "--max-edge",
            "150",
            "--mirror-max-edge",
            "60",
            "--residual",
            "0.05",
            "--mirrors",
            mode,
            "--backend",
            &backend,
        ]);
        let mirrors = &report["first_pass"]["mirrors"];
        if mode == "off" {
            assert!(mirrors.is_null(), "off runs no mirror transport: {mirrors}");
            assert_eq!(report["first_pass"]["mirror_rays"], 0);
        } else {
            assert_eq!(mirrors["mode"], mode);
            assert!(mirrors["balance"]["leaving"][0].as_f64().unwrap() > 0.0);
            assert!(report["first_pass"]["mirror_rays"].as_u64().unwrap() > 0);
        }
        // Each mirror surface says how it was meshed.
        let meshed = report["mesh"]["mirrors"].as_array().unwrap();
        assert_eq!(meshed.len(), 2);
        assert!(meshed
            .iter()
            .all(|m| m["patches"].as_u64().unwrap() > 0 && m["reason"].as_str().unwrap().starts_with("fixed")));
    }
    let dir = tempfile::tempdir().unwrap();
    let o = espelho(&[
        "render",
        data("good/scene.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
        "--mirrors",
        "images",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert!(report["first_pass"]["mirrors"].is_null(), "no mirrors in the scene, no mirror code");
}

/// `bench` replays exactly the rays `render` casts, and its mode rows compare like with like.
#[test]
fn bench_times_the_rays_render_casts_and_reports_them() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let small = ["--max-edge", "150", "--mirror-max-edge", "60", "--width", "16", "--height", "16", "--spp", "1"];
    let all = backends().join(",");
    let mut args =
        vec!["bench", "--backend", &all, "--shots", "5", "--repeat", "1", "--mode-rounds", "2", "--residual", "0.2"];
    args.extend_from_slice(&small);
    args.extend_from_slice(&["--json", json.to_str().unwrap()]);
    let o = espelho(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let bench: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // The rays timed are the very rays a render with the same settings casts.
    let dir_render = tempfile::tempdir().unwrap();
    let mut render = vec!["render", "--out", dir_render.path().to_str().unwrap()];
    render.extend_from_slice(&["--max-shots", "5", "--residual", "0", "--mirrors", "off"]);
    render.extend_from_slice(&small);
    let o = espelho(&render);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir_render.path().join("report.json")).unwrap()).unwrap();
    // And the path tracer's, at a quarter of the samples (at least one) and the same seed.
    let dir_path = tempfile::tempdir().unwrap();
    let mut path = vec!["render", "--out", dir_path.path().to_str().unwrap(), "--mode", "path"];
    path.extend_from_slice(&small);
    let o = espelho(&path);
    assert!(o.status.success(), "{}", stderr(&o));
    let path: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir_path.path().join("report.json")).unwrap()).unwrap();
    let path_rays =
        ["camera_rays", "bounce_rays", "shadow_rays"].iter().map(|k| path[k].as_u64().unwrap()).sum::<u64>();
    let rows = bench["rows"].as_array().unwrap();
    // Every backend's rows (three passes at one thread and at every core) and build.
    for backend in backends() {
        assert!(rows.iter().filter(|r| r["backend"] == backend.as_str()).count() >= 3, "{backend}");
        assert!(bench["builds"].as_array().unwrap().iter().any(|b| b["backend"] == backend.as_str()), "{backend}");
    }
    let view_rays =
        report["view_pass"]["camera_rays"].as_u64().unwrap() + report["view_pass"]["reflected_rays"].as_u64().unwrap();
    for row in rows {
        let pass = row["pass"].as_str().unwrap();
        let expected = if pass.starts_with("first") {
            report["first_pass"]["visibility_rays"].as_u64().unwrap()
        } else if pass.starts_with("path") {
            path_rays
        } else {
            view_rays
        };
        assert_eq!(row["rays"].as_u64().unwrap(), expected, "{row}");
        let (renderer, bare) =
            (row["renderer_rays_per_second"].as_f64().unwrap(), row["bare_rays_per_second"].as_f64().unwrap());
        assert!(renderer > 0.0 && bare > 0.0, "{row}");
        assert!((row["ratio"].as_f64().unwrap() - renderer / bare).abs() < 1e-9, "{row}");
        // The time in calls is a share of the pass's.
        let share = row["share_in_calls"].as_f64().unwrap();
        assert!(share > 0.0 && share <= 1.0 + 1e-9, "{row}");
        // The scaling is the median of the rounds' pairs: of one round here, whose
        // times are also the rows' best, so that it is the ratio of the rows' rates.
        let one = rows
            .iter()
            .find(|r| r["backend"] == row["backend"] && r["pass"] == row["pass"] && r["threads"] == 1)
            .unwrap();
        let rate = |r: &serde_json::Value, key: &str| r[key].as_f64().unwrap();
        for (scaling, rates) in [("scaling", "renderer_rays_per_second"), ("bare_scaling", "bare_rays_per_second")] {
            let expected = rate(row, rates) / rate(one, rates);
            assert!((rate(row, scaling) - expected).abs() < 1e-9 * expected, "{scaling}: {row}");
        }
    }
    // The first pass by step: a row per backend and thread count, each step within
    // the solve (with one round, that solve's own steps), the shot the largest.
    let steps = bench["first_pass_steps"].as_array().unwrap();
    let mut thread_counts: Vec<u64> = rows.iter().map(|r| r["threads"].as_u64().unwrap()).collect();
    thread_counts.sort();
    thread_counts.dedup();
    assert_eq!(steps.len(), backends().len() * thread_counts.len(), "{steps:?}");
    for row in steps {
        let solve = row["solve_seconds"].as_f64().unwrap();
        let step = |name: &str| row["steps"][name].as_f64().unwrap();
        let names = ["gather_seconds", "shooter_seconds", "shot_seconds", "keep_seconds", "mirror_seconds"];
        assert!(names.iter().map(|n| step(n)).sum::<f64>() <= solve, "{row}");
        assert!(names.iter().all(|n| step(n) <= step("shot_seconds")) && step("shot_seconds") > 0.0, "{row}");
        assert_eq!(step("mirror_seconds"), 0.0, "bench times the first pass without mirror transport: {row}");
        // Every shot of the built-in scene runs in one region, within the shot's step;
        // no worker works longer than the region lasts.
        let threads = row["threads"].as_f64().unwrap();
        assert!(step("region_seconds") > 0.0 && step("region_seconds") <= step("shot_seconds"), "{row}");
        assert!(step("region_work_seconds") > 0.0, "{row}");
        assert!(step("region_work_seconds") <= threads * step("region_seconds"), "{row}");
    }
    // The host kernel at every thread count, scaling 1 at one thread by definition.
    let kernel = bench["host_kernel"].as_array().unwrap();
    let kernel_threads: Vec<u64> = kernel.iter().map(|k| k["threads"].as_u64().unwrap()).collect();
    assert_eq!(kernel_threads, thread_counts);
    assert!(kernel.iter().all(|k| k["seconds"].as_f64().unwrap() > 0.0), "{kernel:?}");
    assert_eq!(kernel[0]["scaling"], 1.0);
    // The split of the first pass's scaling, per backend where there are more threads
    // than one, read from the steps' rows: the scaling is the solves' ratio, and at one
    // thread's speed the regions take their time over the work's ratio.
    let split = bench["first_pass_scaling_split"].as_array().unwrap();
    assert_eq!(split.len(), if thread_counts.len() > 1 { backends().len() } else { 0 }, "{split:?}");
    for row in split {
        let of = |threads: u64| {
            steps.iter().find(|s| s["backend"] == row["backend"] && s["threads"].as_u64() == Some(threads)).unwrap()
        };
        let (one, these) = (of(1), of(row["threads"].as_u64().unwrap()));
        let get = |r: &serde_json::Value, key: &str| r[key].as_f64().unwrap();
        let (t1, tn) = (get(one, "solve_seconds"), get(these, "solve_seconds"));
        let region = get(&these["steps"], "region_seconds");
        let work_ratio = get(&these["steps"], "region_work_seconds") / get(&one["steps"], "region_work_seconds");
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        assert!(close(get(row, "scaling"), t1 / tn), "{row}");
        assert!(close(get(row, "work_ratio"), work_ratio), "{row}");
        assert!(close(get(row, "outside_share"), (tn - region) / tn), "{row}");
        assert!(close(get(row, "scaling_at_one_thread_speed"), t1 / (tn - region + region / work_ratio)), "{row}");
        let idle = get(row, "idle_share");
        assert!((0.0..1.0).contains(&idle), "{row}");
        assert!(get(row, "host_kernel_ratio") > 0.0, "{row}");
    }
    assert_eq!(bench["mode_rounds"], 2);
    // Every mode once for the scene, then `off` and `flux` without its mirrors: the
    // latter runs no mirror code, so the very same shots and rays as `off`; last,
    // `flux` with every visibility sample (the yardstick of the visibility rule).
    let modes = bench["modes"].as_array().unwrap();
    let names: Vec<(&str, &str)> =
        modes.iter().map(|m| (m["mode"].as_str().unwrap(), m["visibility"].as_str().unwrap())).collect();
    let adaptive = |mode| (mode, "adaptive");
    assert_eq!(
        names,
        ["off", "paper", "flux", "images", "off", "flux"]
            .map(adaptive)
            .into_iter()
            .chain([("flux", "full")])
            .collect::<Vec<_>>()
    );
    let (off, flux) = (&modes[4], &modes[5]);
    assert_eq!(off["shots"], flux["shots"]);
    assert_eq!(off["visibility_rays"], flux["visibility_rays"]);
    assert_eq!(flux["mirror_rays"], 0);
    // The yardstick casts more rays per shot than the rule it measures.
    assert!(modes[6]["rays_per_shot"].as_f64().unwrap() > modes[2]["rays_per_shot"].as_f64().unwrap());
    for m in modes {
        let relative = m["relative_to_off"].as_f64().unwrap();
        if m["mode"] == "off" {
            assert_eq!(relative, 1.0);
        } else {
            assert!(relative.is_finite() && relative > 0.0, "{m}");
        }
    }
    // The traversal study's report from this run: its plots, and its tables in the
    // document's generated section, the rest of the document kept.
    let doc = dir.path().join("study.md");
    std::fs::write(&doc, "# Study\n\n<!-- begin generated -->\nstale table\n<!-- end generated -->\n\nReading.\n")
        .unwrap();
    let plots = dir.path().join("plots");
    let (json_arg, plots_arg, doc_arg) = (json.to_str().unwrap(), plots.to_str().unwrap(), doc.to_str().unwrap());
    let o = espelho(&["traversal-report", json_arg, "--out", plots_arg, "--doc", doc_arg]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&doc).unwrap();
    assert!(text.starts_with("# Study\n") && text.ends_with("Reading.\n") && !text.contains("stale table"), "{text}");
    for backend in backends() {
        assert!(text.contains(&format!(" {backend} |")), "{backend} missing from the tables: {text}");
    }
    // The host kernel's scaling beside the machine, and the first pass's split, a row
    // per backend, where the bench ran on more threads than one.
    if thread_counts.len() > 1 {
        let host = format!("{:.2}×", kernel.last().unwrap()["scaling"].as_f64().unwrap());
        assert!(text.contains(&host), "the host kernel's {host} missing: {text}");
        for row in split {
            let (backend, threads) = (row["backend"].as_str().unwrap(), row["threads"].as_u64().unwrap());
            let scaling = row["scaling"].as_f64().unwrap();
            let at = row["scaling_at_one_thread_speed"].as_f64().unwrap();
            let line =
                text.lines().find(|l| l.starts_with(&format!("| bench | {backend} | {threads} | {scaling:.2}× |")));
            assert!(line.is_some_and(|l| l.ends_with(&format!(" {at:.2}× |"))), "{backend}'s split: {text}");
        }
    }
    for svg in ["traversal-visibility.svg", "traversal-closest.svg", "traversal-bounces.svg", "traversal-build.svg"] {
        assert!(std::fs::read_to_string(plots.join(svg)).unwrap().contains("<svg"), "{svg}");
    }
    // A document without the markers is refused before any plot is written.
    std::fs::write(&doc, "no markers").unwrap();
    let fresh = dir.path().join("fresh");
    let o = espelho(&["traversal-report", json_arg, "--out", fresh.to_str().unwrap(), "--doc", doc_arg]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("expected the markers"), "{}", stderr(&o));
    assert!(!fresh.exists());
    // A file that is not a bench report is named.
    let o = espelho(&["traversal-report", doc_arg]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("study.md: not JSON"), "{}", stderr(&o));
}

#[test]
fn mirror_adapt_refines_until_the_landing_criterion_holds() {
    for backend in traversals() {
        let b = backend.as_str();
        let args =
            ["--max-edge", "150", "--mirror-max-edge", "80", "--residual", "0.05", "--mirror-adapt", "--backend", b];
        let report = render_report(&args);
        for m in report["mesh"]["mirrors"].as_array().unwrap() {
            let reason = m["reason"].as_str().unwrap();
            assert!(reason.starts_with("adaptive"), "{b}: {reason}");
            assert!(m["edge"].as_f64().unwrap() < 80.0, "{b}: refined: {m}");
            if reason.contains("land within") {
                assert!(m["worst_landing_gap"].as_f64().unwrap() <= 0.5, "{b}: {m}");
            }
        }
    }
}

/// `mirrors-study` over every traversal: its table and plot, and the same errors on
/// each (the study's figures are the transport's, not the traversal's).
#[test]
fn mirrors_study_writes_its_table_and_plot() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/one-mirror/one-mirror.toml");
    let mut errors: Option<Vec<String>> = None;
    for backend in traversals() {
        let dir = tempfile::tempdir().unwrap();
        let o = espelho(&[
            "mirrors-study",
            scene.to_str().unwrap(),
            "--out",
            dir.path().to_str().unwrap(),
            "--edges",
            "0.5,0.25",
            "--backend",
            &backend,
        ]);
        assert!(o.status.success(), "{backend}: {}", stderr(&o));
        let csv = std::fs::read_to_string(dir.path().join("mirrors-study.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().collect();
        // Header, off, images, two edges by two modes, two adaptive.
        assert_eq!(rows.len(), 1 + 2 + 4 + 2, "{backend}: {csv}");
        assert!(rows[0].starts_with("mode,mirror_edge,adaptive,mirror_patches,seconds"));
        let images: Vec<&str> = rows[2].split(',').collect();
        assert_eq!(images[0], "images");
        assert_eq!(images[8].parse::<f64>().unwrap(), 0.0, "{backend}: the reference has no error against itself");
        let off: Vec<&str> = rows[1].split(',').collect();
        assert_eq!(off[8].parse::<f64>().unwrap(), 1.0, "{backend}: off misses all the mirror light");
        // Each row's error against the mirror light, to four digits: the same on every traversal.
        let these: Vec<String> =
            rows[1..].iter().map(|r| format!("{:.4}", r.split(',').nth(8).unwrap().parse::<f64>().unwrap())).collect();
        match &errors {
            None => errors = Some(these),
            Some(first) => assert_eq!(&these, first, "{backend}: errors differ from the first traversal's"),
        }
        assert!(image::open(dir.path().join("mirrors-study.png")).unwrap().width() > 0);
        let svg = std::fs::read_to_string(dir.path().join("mirrors-study.svg")).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("flux") && svg.contains("paper"));
    }
}

#[test]
fn path_mode_writes_the_image_its_variance_and_snapshots() {
    for backend in backends() {
        path_mode_writes_with(&backend);
    }
}

fn path_mode_writes_with(backend: &str) {
    let dir = tempfile::tempdir().unwrap();
    let o = espelho(&[
        "render",
        "--backend",
        backend,
        "--mode",
        "path",
        "--out",
        dir.path().to_str().unwrap(),
        "--width",
        "16",
        "--height",
        "12",
        "--spp",
        "8",
        "--snapshots",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h, mean) = read_exr(&dir.path().join("image.exr"));
    let (_, _, variance) = read_exr(&dir.path().join("variance.exr"));
    assert_eq!((w, h), (16, 12));
    assert!(mean.iter().flatten().all(|x| x.is_finite() && *x >= 0.0));
    assert!(variance.iter().flatten().all(|x| x.is_finite() && *x >= 0.0));
    for spp in [1, 2, 4, 8] {
        assert!(dir.path().join(format!("snapshots/image-{spp:05}spp.exr")).exists(), "snapshot at {spp} spp");
    }
    // The last snapshot is the image.
    assert_eq!(read_exr(&dir.path().join("snapshots/image-00008spp.exr")).2, mean);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(report["mode"], "path");
    assert_eq!(report["backend"], backend);
    assert!(report["shadow_rays"].as_u64().unwrap() > 0);
    // The built-in scene's 12 emitter elements: auto chooses them by power.
    assert_eq!(report["light_selection"], "power");
    assert_eq!(report["settings"]["render"]["light_selection"], "auto");
}

#[test]
fn path_mode_stops_at_the_time_budget_after_a_whole_pass() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = espelho(
        &["render", "--mode", "path", "--out", out, "--width", "16", "--height", "12"]
            .into_iter()
            .chain(["--spp", "65536", "--max-seconds", "0.001"])
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    // The budget is checked between passes of 1, 1, 2, 4 … samples.
    let spp = report["spp"].as_u64().unwrap();
    assert!(spp.is_power_of_two() && spp < 65536 && report["partial"] == true, "{report}");
    assert_eq!(report["partial_reason"], "time budget");
    // --light-selection serves the path tracer too, and the report says what it used.
    let o = espelho(
        &["render", "--mode", "path", "--out", out, "--width", "8", "--height", "8", "--spp", "1"]
            .into_iter()
            .chain(["--light-selection", "tree"])
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(report["light_selection"], "tree", "{report}");
}

#[test]
fn compare_refuses_bad_reference_ranks_and_reports_a_launcher_that_fails() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let o = out.to_str().unwrap();
    let exr = dir.path().join("ref.exr");
    for (args, expected) in [
        (vec!["--reference-ranks", "0"], "--reference-ranks: expected at least 1 rank, found 0"),
        (
            vec!["--reference-ranks", "2", "--reference", exr.to_str().unwrap()],
            "--reference-ranks: the reference is given",
        ),
    ] {
        let run = espelho(&[&["compare", "--out", o][..], &args].concat());
        assert!(!run.status.success() && stderr(&run).contains(expected), "{}", stderr(&run));
    }
    let run = Command::new(env!("CARGO_BIN_EXE_espelho"))
        .args(["compare", "--out", o, "--budget", "2", "--width", "8", "--height", "8", "--reference-ranks", "2"])
        .env("ESPELHO_MPIRUN", "false")
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(stderr(&run).contains("--reference-ranks 2: `false -np 2"), "{}", stderr(&run));
    assert!(!out.join("reference.exr").exists() && !out.join("compare.json").exists());
}

#[test]
fn metrics_compares_two_renders_and_writes_an_error_map() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for (out, spp) in [(&a, "1"), (&b, "4")] {
        let o = espelho(&[
            "render",
            "--mode",
            "path",
            "--out",
            out.to_str().unwrap(),
            "--width",
            "12",
            "--height",
            "10",
            "--spp",
            spp,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (ia, ib) = (a.join("image.exr"), b.join("image.exr"));
    let map = dir.path().join("map.png");
    let o = espelho(&["metrics", ia.to_str().unwrap(), ib.to_str().unwrap(), "--map", map.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(report["metrics"]["overall"]["rmse"].as_f64().unwrap() > 0.0, "noisy renders differ");
    assert_eq!(report["epsilon"], 0.01);
    let flip = report["flip_mean"].as_f64().unwrap();
    assert!(flip > 0.0 && flip < 1.0, "FLIP of two noisy renders: {flip}");
    assert_eq!(image::open(&map).unwrap().width(), 12);
    // The band along the built-in scene's contact lines, the rest and the pixels that
    // see an emitter partition the pixels: their errors, weighted by their pixels,
    // make the whole image's. Over every traversal, which find the same first points
    // (a pixel's zone may change only where a corner ray grazes an edge).
    let cornell = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell/cornell.toml");
    let band_over = |backend: &str| {
        espelho(&[
            "metrics",
            ia.to_str().unwrap(),
            ib.to_str().unwrap(),
            "--contact-band",
            cornell.to_str().unwrap(),
            "--backend",
            backend,
        ])
    };
    let mut zones = Vec::new();
    for backend in traversals() {
        let o = band_over(&backend);
        assert!(o.status.success(), "{backend}: {}", stderr(&o));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let band = &r["contact_band"];
        assert_eq!(band["backend"], backend.as_str());
        let n = band["pixels"].as_f64().unwrap();
        let lit = band["emitter_pixels"].as_f64().unwrap();
        assert!(n > 0.0 && n + lit < 120.0, "{backend}: band pixels: {n}, emitter pixels {lit}");
        let whole = r["metrics"]["overall"]["rel_mse"].as_f64().unwrap() * 120.0;
        let emitters = if lit > 0.0 { band["emitters"]["overall"]["rel_mse"].as_f64().unwrap() * lit } else { 0.0 };
        let parts = band["band"]["overall"]["rel_mse"].as_f64().unwrap() * n
            + band["rest"]["overall"]["rel_mse"].as_f64().unwrap() * (120.0 - n - lit)
            + emitters;
        assert!((whole - parts).abs() <= 1e-9 * whole, "{backend}: {whole} against {parts}");
        zones.push((backend, n, lit));
    }
    for (backend, n, lit) in &zones[1..] {
        let (first, n0, lit0) = &zones[0];
        assert!(
            (n - n0).abs() <= 2.0 && (lit - lit0).abs() <= 2.0,
            "{backend} puts {n} pixels in the band and {lit} on emitters, {first} {n0} and {lit0}"
        );
    }
    let o = band_over("nope");
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--backend: unknown backend `nope`"), "{}", stderr(&o));
    // A scene without contact lines has no band, and says so.
    let one_mirror = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/one-mirror/one-mirror.toml");
    let o = espelho(&[
        "metrics",
        ia.to_str().unwrap(),
        ib.to_str().unwrap(),
        "--contact-band",
        one_mirror.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no contact lines"), "{}", stderr(&o));
    // An image against itself has no error.
    let o = espelho(&["metrics", ia.to_str().unwrap(), ia.to_str().unwrap()]);
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["metrics"]["overall"]["rmse"], 0.0);
    assert_eq!(report["flip_mean"], 0.0);
    // Sizes must match; a missing file is a located error.
    let small = dir.path().join("small");
    assert!(espelho(&[
        "render",
        "--mode",
        "path",
        "--out",
        small.to_str().unwrap(),
        "--width",
        "4",
        "--height",
        "4",
        "--spp",
        "1"
    ])
    .status
    .success());
    let o = espelho(&["metrics", small.join("image.exr").to_str().unwrap(), ia.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("is 4x4 but the reference"), "{}", stderr(&o));
    let o = espelho(&["metrics", "nope.exr", ia.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("nope.exr: cannot read as OpenEXR"), "{}", stderr(&o));
}

/// `compare` on a tiny scene over every traversal: every file, curves that behave,
/// and a report that loads in headless Chromium with every image it references.
#[test]
fn compare_produces_every_file_and_a_report_that_renders() {
    for backend in traversals() {
        compare_produces_every_file_and_a_report_that_renders_over(&backend);
    }
}

fn compare_produces_every_file_and_a_report_that_renders_over(backend: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let scene = data("good/scene.toml");
    let args = [
        "compare",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--budget",
        "6",
        "--width",
        "16",
        "--height",
        "16",
        "--backend",
        backend,
    ];
    let o = espelho(&args);
    assert!(o.status.success(), "{backend}: {}", stderr(&o));
    for f in [
        "errors.csv",
        "errors.svg",
        "compare.json",
        "report.html",
        "reference.exr",
        "reference-variance.exr",
        "reference.json",
        "images/reference.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let plot = image::open(out.join("errors.png")).unwrap();
    assert_eq!((plot.width(), plot.height()), (760, 500));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    let methods: Vec<&str> = report["methods"].as_array().unwrap().iter().map(|m| m.as_str().unwrap()).collect();
    assert_eq!(
        methods,
        [
            "radiosity",
            "two-pass off",
            "two-pass off, pixel direct",
            "two-pass jacobi",
            "two-pass jacobi, pixel direct",
            "path"
        ],
        "no mirrors: the mirror variants are skipped"
    );
    assert!(report["skipped"][0].as_str().unwrap().contains("no mirrors"));
    assert_eq!(report["backend"], backend);
    let points = report["points"].as_array().unwrap();
    for m in &methods {
        assert!(points.iter().any(|p| p["method"] == *m), "{backend}: no point of {m}");
    }
    // Every method has its times to both targets in the summary (null when not reached).
    for s in report["summary"].as_array().unwrap() {
        assert!(s.get("seconds_to_rel_mse_0_01").is_some() && s.get("seconds_to_rel_mse_0_002").is_some(), "{s}");
    }
    for m in &methods {
        let file = m.replace(", ", "-").replace(' ', "-");
        assert!(
            out.join(format!("images/{file}.png")).exists() && out.join(format!("images/{file}-error.png")).exists()
        );
    }
    // More samples never raise the path tracer's expected error. Its relMSE should
    // fall as 1/spp; a few pixels can make one point noisy (its estimate of relMSE is
    // heavy-tailed), so each point is compared with the one four doublings on, whose
    // expectation is 16 times lower: a rise would have to beat that.
    let points = report["points"].as_array().unwrap();
    let path: Vec<f64> = points
        .iter()
        .filter(|p| p["method"] == "path")
        .map(|p| p["metrics"]["overall"]["rel_mse"].as_f64().unwrap())
        .collect();
    assert!(path.len() >= 6, "{path:?}");
    for (i, later) in path.iter().enumerate().skip(4) {
        assert!(*later < path[i - 4], "path error did not fall over 16 times the samples: {path:?}");
    }
    // FLIP is recorded at every point, in [0, 1].
    assert!(points.iter().all(|p| (0.0..=1.0).contains(&p["flip"].as_f64().unwrap())));
    // Each point records seconds and rays.
    assert!(points.iter().all(|p| p["seconds"].as_f64().unwrap() >= 0.0 && p["rays"].as_u64().unwrap() > 0));
    // The CSV has one row per point.
    let csv = std::fs::read_to_string(out.join("errors.csv")).unwrap();
    assert_eq!(csv.lines().count(), points.len() + 1);
    // The Jacobi pass reports its noise at its points from two walks on, in the
    // summary and as the CSV's last column.
    let noisy: Vec<&serde_json::Value> = points.iter().filter(|p| p["noise"].is_f64()).collect();
    assert!(
        !noisy.is_empty() && noisy.iter().all(|p| p["method"].as_str().unwrap().starts_with("two-pass jacobi")),
        "noise at {noisy:?}"
    );
    assert!(noisy.iter().all(|p| p["noise"].as_f64().unwrap() > 0.0));
    assert!(report["summary"].as_array().unwrap().iter().any(|s| s["noise"].is_f64()));
    assert!(csv.lines().next().unwrap().ends_with(",flip,noise"));
    // A method whose name holds a comma is one quoted field.
    assert!(csv.lines().any(|l| l.starts_with("\"two-pass off, pixel direct\",")), "{csv}");

    // A second compare reuses the cached reference; with `--ambient` its first-pass
    // images show the ambient term (the known answer for the term itself is the
    // radiosity crate's snapshot test): after one shot, the same shot, it is most of
    // the light shown. (This scene is open, and the term, which assumes a closed
    // one, overestimates: it is not asserted to help.)
    let with_ambient: Vec<&str> = args.iter().copied().chain(["--ambient"]).collect();
    let o = espelho(&with_ambient);
    assert!(o.status.success());
    assert!(stderr(&o).contains("reusing the cached reference"), "{}", stderr(&o));
    let ambient: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!((&report["ambient"], &ambient["ambient"]), (&false.into(), &true.into()));
    // The reference's own noise is estimated from its variance, the same when it is reused,
    // and it is no more than the error of the best point against it.
    let noise = report["reference_noise_rel_mse"].as_f64().expect("the reference's noise is estimated");
    assert!(noise > 0.0 && noise < path.iter().copied().fold(f64::INFINITY, f64::min), "{noise} vs {path:?}");
    assert_eq!(report["reference_noise_rel_mse"], ambient["reference_noise_rel_mse"]);
    let first_shot = |r: &serde_json::Value| {
        r["points"].as_array().unwrap().iter().find(|p| p["method"] == "radiosity" && p["work"] == 1).unwrap()
            ["metrics"]["overall"]["mean_abs_rel"]
            .as_f64()
            .unwrap()
    };
    let (alone, shown) = (first_shot(&report), first_shot(&ambient));
    assert!(
        (shown / alone - 1.0).abs() > 0.1,
        "one shot: mean relative error {shown} with the ambient term, {alone} without"
    );

    // The page renders with every image in headless Chromium.
    let profile = tempfile::tempdir().unwrap();
    let page = format!("file://{}", out.join("report.html").display());
    let chromium = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--allow-file-access-from-files",
            "--virtual-time-budget=10000",
            &format!("--user-data-dir={}", profile.path().display()),
            "--dump-dom",
            &page,
        ])
        .output()
        .expect("chromium runs (sh scripts/setup.sh --tests installs it)");
    let dom = String::from_utf8_lossy(&chromium.stdout);
    let images = 2 + 2 * methods.len(); // the plot, the reference, and an image and an error map per method
    assert!(dom.contains(&format!("data-images=\"{images}\"")), "the page did not count {images} images:\n{dom}");
    assert!(dom.contains("data-broken=\"\""), "broken images:\n{dom}");
}

#[test]
fn stability_writes_its_report_and_rejects_unknown_groups() {
    // The contact group, over a backend other than the default (the battery's own
    // tests run every group over every traversal; here the flag is what is tested).
    for backend in ["bvh4"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().to_str().unwrap();
        let o = espelho(&["stability", "--only", "contact", "--backend", backend, "--out", out]);
        assert!(o.status.success(), "{backend}: {}", stderr(&o));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("stability.json")).unwrap()).unwrap();
        let cases = json.as_array().unwrap();
        assert!(cases.len() >= 5);
        for case in cases {
            assert_eq!(case["group"], "contact");
            for key in ["case", "stresses", "expected", "error", "bound", "bounded", "residual", "shots", "seconds"] {
                assert!(!case[key].is_null(), "no `{key}` in {case}");
            }
            assert_eq!(case["error"]["non_finite"], 0);
        }
        let md = std::fs::read_to_string(dir.path().join("stability.md")).unwrap();
        assert!(md.contains(&format!("over the `{backend}` backend")), "{md}");
        assert!(md.contains("| contact | receiver touching the shooter: interior vertices |"), "{md}");
        assert!(!md.contains("**no**"), "{backend}: {md}");
    }
    let dir = tempfile::tempdir().unwrap();
    let bad = espelho(&["stability", "--only", "gravity", "--out", dir.path().to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(stderr(&bad).contains("--only: unknown group `gravity`"), "{}", stderr(&bad));
    let bad = espelho(&["stability", "--backend", "optix", "--out", dir.path().to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(stderr(&bad).contains("--backend: unknown backend `optix` (expected one of: embree"), "{}", stderr(&bad));
}

#[test]
fn metrics_on_vertex_radiance_of_two_solutions_on_one_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let scene = data("good/scene.toml");
    let render = |name: &str, extra: &[&str]| -> PathBuf {
        let out = dir.path().join(name);
        let mut args = vec!["render", scene.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = espelho(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        out.join("mesh.ply")
    };
    // (The form factors are exact and nothing occludes here: another sampling gives
    // the same answer, so the two solutions differ in how far they were shot: 8 of
    // the light's 32 elements, each shooting for itself, against all of them.)
    let a = render("a", &["--max-shots", "8", "--seed", "1", "--patch-edge", "0"]);
    let b = render("b", &["--seed", "2", "--patch-edge", "0"]);
    let c = render("c", &["--max-edge", "0.5"]);
    let metrics = |x: &Path, y: &Path| espelho(&["metrics", x.to_str().unwrap(), y.to_str().unwrap()]);
    // Two solutions of the same mesh differ, by a little; a solution against itself not at all.
    let o = metrics(&a, &b);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rel_mse = report["metrics"]["overall"]["rel_mse"].as_f64().unwrap();
    assert!(rel_mse > 0.1 && rel_mse < 1.0, "{rel_mse}");
    assert!(report["vertices"].as_u64().unwrap() > 8);
    let report: serde_json::Value = serde_json::from_slice(&metrics(&a, &a).stdout).unwrap();
    assert_eq!(report["metrics"]["overall"]["rmse"], 0.0);
    // Another mesh, or an image against a mesh, is an error that says so.
    let o = metrics(&a, &c);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("are not the same mesh"), "{}", stderr(&o));
    let o = metrics(&a, &dir.path().join("b/image.exr"));
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("not one of each"), "{}", stderr(&o));
}

#[test]
fn a_new_users_mistakes_are_caught_before_any_work_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never-made");
    let o = out.to_str().unwrap();
    let scene = data("good/scene.toml");
    let scene = scene.to_str().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "keep me").unwrap();
    let obj = data("good/scene.obj");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        // Flags are checked before the scene loads: no warning or stage line first.
        (vec!["render", scene, "--width", "0", "--out", o], "--width: expected 1 to 16384 pixels, found 0"),
        (vec!["render", scene, "--snapshots", "--mode", "two-pass", "--out", o], "--snapshots: only with --mode path"),
        (vec!["render", scene, "--snapshots", "--out", o], "--snapshots: only with --mode path"),
        (vec!["render", scene, "--out", file.to_str().unwrap()], "it exists and is not a directory"),
        (vec!["render", obj.to_str().unwrap(), "--out", o], "expected a scene description (.toml)"),
        (vec!["mirrors-study", scene, "--width", "8", "--out", o], "unexpected argument '--width'"),
        (vec!["render", "tests/data/bad/zero_spp/scene.toml", "--out", o], "image.spp: expected at least 1"),
        (vec!["render", scene, "--light-samples", "0", "--out", o], "--light-samples: expected at least 1, found 0"),
        (
            vec!["render", scene, "--direct", "pixel", "--mode", "path", "--out", o],
            "the path tracer finds direct light",
        ),
        (vec!["render", scene, "--light-samples", "4", "--out", o], "--light-samples: only with --direct pixel"),
        (vec!["render", scene, "--light-selection", "tree", "--out", o], "--light-selection: only with --direct pixel"),
    ];
    for (args, message) in &cases {
        let r = espelho(args);
        assert!(!r.status.success(), "{args:?} succeeded");
        let err = stderr(&r);
        assert!(err.contains(message), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left {} behind", out.display());
    }
    let r = espelho(&["render", scene, "--width", "0", "--out", o]);
    assert!(!stderr(&r).contains("loaded"), "the flag was checked after loading:\n{}", stderr(&r));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    // Progress lines speak words and round lengths.
    let r = espelho(&["render", scene, "--max-shots", "3", "--width", "4", "--height", "4", "--spp", "1", "--out", o]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("stopped by the shot budget"), "{}", stderr(&r));
    assert!(!stderr(&r).contains("ShotBudget"), "{}", stderr(&r));
    // --help shows each stage's defaults, and mirrors-study offers none of the view pass's flags.
    let help = String::from_utf8_lossy(&espelho(&["render", "--help"]).stdout).into_owned();
    for default in ["[default: 16]", "[default: 0.001]", "[default: flux]", "[default: 512]", "[default: two-pass]"] {
        assert!(help.contains(default), "render --help lacks {default}:\n{help}");
    }
    let help = String::from_utf8_lossy(&espelho(&["mirrors-study", "--help"]).stdout).into_owned();
    for flag in ["--width", "--spp", "--ambient", "--max-depth", "--exposure", "--mirrors ", "--mirror-adapt"] {
        assert!(!help.contains(flag), "mirrors-study --help offers {flag}:\n{help}");
    }
    // Flags of a section that do not apply to a command are hidden and refused.
    let unmade = dir.path().join("also-never-made");
    let u = unmade.to_str().unwrap();
    for (args, message) in [
        (vec!["mirrors-study", scene, "--mirrors", "paper", "--out", u], "--mirrors: mirrors-study compares"),
        (vec!["compare", scene, "--mirrors", "paper", "--out", u], "--mirrors: compare runs every method"),
        (vec!["compare", scene, "--direct", "pixel", "--out", u], "--direct: compare runs every method"),
        (vec!["bench", scene, "--direct", "pixel"], "--direct: bench times"),
        (vec!["mirrors-study", scene, "--light-samples", "2", "--out", u], "--light-samples: mirrors-study compares"),
        (vec!["bench", scene, "--mode", "path"], "--mode: bench times"),
    ] {
        let r = espelho(&args);
        assert!(!r.status.success() && stderr(&r).contains(message), "{args:?}: {}", stderr(&r));
        assert!(!unmade.exists(), "{args:?} left {} behind", unmade.display());
    }
}

/// `--direct pixel` end to end: the report names the lights sampled and the shadow
/// rays cast, and the phase that found the chains; given on the command line it
/// coarsens the scene file's edges by 1.5 and loosens the residual, unless the flags
/// set them; `--direct mesh` (the default) reports no lights.
#[test]
fn pixel_direct_renders_reports_its_lights_and_takes_its_own_defaults() {
    for backend in traversals() {
        let small = ["--max-shots", "40", "--mirrors", "images", "--mirror-depth", "2", "--backend", &backend];
        let mesh = render_report(&small);
        assert!(mesh["direct_lights"].is_null(), "{}", mesh["direct_lights"]);
        // Stopped by its shot budget, the image shows the ambient term, and says so.
        let ambient = mesh["first_pass"]["ambient"].as_str().unwrap_or_default();
        assert!(ambient.contains("shot budget"), "{}", mesh["first_pass"]);
        assert_eq!(mesh["view_pass"]["light_rays"], 0);
        let mut args = small.to_vec();
        args.extend(["--direct", "pixel", "--light-samples", "2"]);
        let pixel = render_report(&args);
        assert_eq!(pixel["settings"]["render"]["direct"], "pixel");
        assert_eq!(pixel["settings"]["render"]["light_samples"], 2);
        let lights = &pixel["direct_lights"];
        assert!(lights["emitters"].as_u64().unwrap() > 0, "{lights}");
        assert_eq!(lights["apertures"], 2, "{lights}");
        assert!(lights["virtual_emitters"].as_u64().unwrap() > 0, "{lights}");
        assert_eq!(lights["max_depth"], 2, "{lights}");
        // The built-in scene's few emitter elements are chosen by power under auto.
        assert_eq!(lights["selection_asked"], "auto", "{lights}");
        assert_eq!(lights["selection"], "power", "{lights}");
        assert!(pixel["view_pass"]["light_rays"].as_u64().unwrap() > 0);
        assert!(pixel["phases"].as_array().unwrap().iter().any(|p| p["name"] == "direct_lights"));
        let edge = |r: &serde_json::Value, key: &str| r["settings"]["mesh"][key].as_f64().unwrap();
        for key in ["max_edge", "mirror_max_edge"] {
            assert!(
                (edge(&pixel, key) - 1.5 * edge(&mesh, key)).abs() < 1e-9,
                "{key}: {} vs {}",
                edge(&pixel, key),
                edge(&mesh, key)
            );
        }
        assert_eq!(pixel["settings"]["solver"]["residual"], 0.01);
        // What the rule changed is said: each key, from and to.
        let adjusted = |r: &serde_json::Value| -> Vec<(String, f64, f64)> {
            let list = r["settings"]["adjusted"].as_array().unwrap();
            list.iter()
                .map(|a| {
                    (a["key"].as_str().unwrap().to_string(), a["from"].as_f64().unwrap(), a["to"].as_f64().unwrap())
                })
                .collect()
        };
        let said = adjusted(&pixel);
        for key in ["max_edge", "mirror_max_edge"] {
            assert!(said.iter().any(|a| a.0 == key && a.1 == edge(&mesh, key) && a.2 == edge(&pixel, key)), "{said:?}");
        }
        assert!(said.iter().any(|a| a.0 == "residual" && a.2 == 0.01), "{said:?}");
        assert!(adjusted(&mesh).is_empty(), "{}", mesh["settings"]["adjusted"]);
        // Flags win over the pixel defaults, and nothing they set is adjusted.
        args.extend(["--max-edge", "150", "--residual", "0.05"]);
        let given = render_report(&args);
        assert_eq!(edge(&given, "max_edge"), 150.0);
        assert_eq!(given["settings"]["solver"]["residual"], 0.05);
        let said = adjusted(&given);
        assert!(said.iter().all(|a| a.0 == "mirror_max_edge"), "{said:?}");
        // Mirrors off: the view pass follows the first pass and makes no virtual emitters.
        let off = render_report(&["--max-shots", "10", "--mirrors", "off", "--direct", "pixel", "--backend", &backend]);
        assert_eq!(off["direct_lights"]["virtual_emitters"], 0, "{}", off["direct_lights"]);
    }
}

/// `--method jacobi` on the built-in scene: the report says which method ran and why,
/// its noise and where its light went, and what of the settings it did not use.
#[test]
fn a_jacobi_render_reports_its_method_noise_balance_and_what_it_left_off() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap().to_string();
    let o = espelho(&["render", "--method", "jacobi", "--overshoot", "--width", "8", "--height", "8", "--out", &out]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    let first = &report["first_pass"];
    assert_eq!((&first["method"], &first["method_chosen"]), (&"jacobi".into(), &"given".into()));
    assert_eq!(first["stop_reason"], "noise_target");
    assert_eq!(report["partial"], false);
    assert!(
        first["noise"]["walks"].as_u64().unwrap() >= 2
            && first["noise"]["relative_rms_standard_error"].as_f64().unwrap() <= 0.01
    );
    // The built-in box is open at its front: some light escapes, most is absorbed.
    let absorbed = first["balance"]["absorbed"].as_f64().unwrap();
    assert!(absorbed > 0.5 && first["balance"]["escaped"].as_f64().unwrap() > 0.0, "{first}");
    let off: Vec<&str> = first["off"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert!(off.iter().any(|o| o.contains("overshoot") && o.contains("not used")), "{off:?}");
    assert!(off.iter().any(|o| o.starts_with("refinement")), "{off:?}");
    assert!(stderr(&o).contains("overshoot set but not used"), "{}", stderr(&o));
    // Under `--direct pixel` its rule (a coarser mesh, a raised residual) is for the
    // progressive pass: Jacobi's mesh and residual stay as given, and the residual is
    // not listed as a setting the user gave and Jacobi ignores.
    let o =
        espelho(&["render", "--method", "jacobi", "--direct", "pixel", "--width", "8", "--height", "8", "--out", &out]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    let off = report["first_pass"]["off"].as_array().unwrap();
    assert!(off.iter().all(|o| !o.as_str().unwrap().contains("residual")), "{off:?}");
    assert!(report["settings"]["adjusted"].as_array().unwrap().is_empty(), "{}", report["settings"]);
    assert!(!stderr(&o).contains("settings: "), "{}", stderr(&o));
    // By power alone (the default) the noise of what the camera sees is reported and no
    // importance was gathered; `--importance camera` gathers it and says so.
    let first = &report["first_pass"];
    assert!(first["noise"]["seen_relative_rms_standard_error"].as_f64().unwrap() > 0.0, "{first}");
    assert!(first["importance"].is_null(), "{first}");
    let o = espelho(&[
        "render",
        "--method",
        "jacobi",
        "--importance",
        "camera",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert!(report["first_pass"]["importance"]["rays"].as_u64().unwrap() > 0, "{}", report["first_pass"]);
    assert!(stderr(&o).contains("rays toward what the camera sees"), "{}", stderr(&o));
}
