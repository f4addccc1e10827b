//! The program under `mpirun` (built with `--features mpi`; `.ci/run` runs these
//! with `cargo test --release --features mpi --test mpi`): the same bits as one
//! process for the path tracer and the first pass, outputs from rank 0 alone, and
//! failures that stop the whole job without writing.
#![cfg(feature = "mpi")]

use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_espelho");

/// `espelho args…` on `ranks` ranks of one thread each (OpenMPI refuses root
/// without being told; more ranks than cores need `--oversubscribe`).
fn mpirun(ranks: usize, args: &[&str]) -> Output {
    Command::new("mpirun")
        .args(["-np", &ranks.to_string(), "--oversubscribe", BIN])
        .args(args)
        .args(["--threads", "1"])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .expect("mpirun runs (sh scripts/setup.sh --mpi installs it)")
}

/// `espelho args…` as one process.
fn single(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("the binary runs")
}

fn ok(output: &Output, what: &str) {
    assert!(output.status.success(), "{what}: {}", String::from_utf8_lossy(&output.stderr));
}

fn same_file(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn the_path_tracer_on_two_and_three_ranks_writes_the_one_process_images() {
    let tmp = tempfile::tempdir().unwrap();
    let args =
        ["render", "--mode", "path", "--width", "48", "--height", "32", "--spp", "16", "--seed", "5", "--snapshots"];
    let one = tmp.path().join("one");
    ok(&single(&[&args[..], &["--out", one.to_str().unwrap()]].concat()), "one process");
    for ranks in [2, 3] {
        let out = tmp.path().join(format!("ranks{ranks}"));
        let run = mpirun(ranks, &[&args[..], &["--out", out.to_str().unwrap()]].concat());
        ok(&run, "mpirun");
        for file in ["image.exr", "variance.exr", "snapshots/image-00004spp.exr", "snapshots/image-00016spp.exr"] {
            same_file(&one.join(file), &out.join(file));
        }
        let r = report(&out);
        assert_eq!(r["ranks"]["count"], ranks);
        // Six numbers a pixel a pass, from every rank but 0, which keeps its own.
        let tile_sums = 48 * 32 * 6 * 8 * 5 * (ranks as u64 - 1) / ranks as u64;
        assert!(r["ranks"]["bytes_sent"].as_u64().unwrap() >= tile_sums, "every pass's tile sums: {r}");
        assert_eq!(r["camera_rays"], report(&one)["camera_rays"], "every rank's rays, counted once");
        // Only rank 0 speaks: one stage line of each kind.
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(stderr.matches("] path tracer:").count(), 1, "{stderr}");
    }
}

#[test]
fn the_path_tracer_stops_on_every_rank_at_the_time_budget() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let run = mpirun(
        2,
        &[
            "render",
            "--mode",
            "path",
            "--width",
            "32",
            "--height",
            "32",
            "--spp",
            "4096",
            "--max-seconds",
            "0.001",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    ok(&run, "mpirun");
    let r = report(&out);
    // Checked between passes of 1, 1, 2, 4 … samples, by rank 0 for every rank.
    let spp = r["spp"].as_u64().unwrap();
    assert!(spp.is_power_of_two() && spp < 4096 && r["partial_reason"] == "time budget", "{r}");
}

#[test]
fn the_first_pass_on_two_and_three_ranks_writes_the_one_process_solution() {
    let tmp = tempfile::tempdir().unwrap();
    // The built-in scene: mirrors (flux), patches, contact lines, one round of refinement.
    let args = ["render", "--mode", "radiosity", "--width", "32", "--height", "32", "--spp", "1", "--residual", "0.01"];
    let one = tmp.path().join("one");
    ok(&single(&[&args[..], &["--out", one.to_str().unwrap()]].concat()), "one process");
    for ranks in [2, 3] {
        let out = tmp.path().join(format!("ranks{ranks}"));
        ok(&mpirun(ranks, &[&args[..], &["--out", out.to_str().unwrap()]].concat()), "mpirun");
        same_file(&one.join("mesh.ply"), &out.join("mesh.ply"));
        same_file(&one.join("image.exr"), &out.join("image.exr"));
        let (a, b) = (report(&one), report(&out));
        for key in ["shots", "residual", "visibility_rays", "mirror_rays"] {
            assert_eq!(a["first_pass"][key], b["first_pass"][key], "{key}");
        }
        assert!(b["ranks"]["bytes_sent"].as_u64().unwrap() > 0);
    }
}

#[test]
fn a_bad_scene_stops_every_rank_with_rank_0s_message_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("bad.toml");
    std::fs::write(&scene, "mesh = \"missing.obj\"\n").unwrap();
    let out = tmp.path().join("out");
    let run = mpirun(2, &["render", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("espelho: error:") && stderr.contains("missing.obj"), "{stderr}");
    assert!(!out.exists(), "nothing written");
}

#[test]
fn a_rank_that_dies_ends_the_job_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let child = Command::new("mpirun")
        .args(["-np", "2", BIN, "render", "--mode", "path", "--width", "256", "--height", "256", "--spp", "65536"])
        .args(["--threads", "1", "--out", out.to_str().unwrap()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Rank 1, found among mpirun's children by the rank OpenMPI gives it.
    let rank_1 = (0..100)
        .find_map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(100));
            let children = std::fs::read_to_string(format!("/proc/{0}/task/{0}/children", child.id())).ok()?;
            children
                .split_whitespace()
                .find(|pid| {
                    std::fs::read(format!("/proc/{pid}/environ"))
                        .is_ok_and(|env| env.split(|&b| b == 0).any(|v| v == b"OMPI_COMM_WORLD_RANK=1"))
                })
                .map(str::to_string)
        })
        .expect("rank 1 starts");
    std::thread::sleep(std::time::Duration::from_millis(500));
    assert!(Command::new("kill").args(["-9", &rank_1]).status().unwrap().success());
    let output = child.wait_with_output().unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("rank 1"), "the job names the rank that died: {stderr}");
    assert!(stderr.contains("espelho: error: the job was stopped"), "rank 0 says why it ends: {stderr}");
    assert!(!out.join("image.exr").exists() && !out.join("report.json").exists(), "nothing written");
}

#[test]
fn other_commands_refuse_to_run_on_several_ranks() {
    let run = mpirun(2, &["stability", "--out", "/nonexistent"]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(stderr.matches("only `render` runs on several ranks").count(), 1, "{stderr}");
}

#[test]
fn compare_has_its_reference_path_traced_on_two_ranks() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("compare");
    let args = ["compare", "--out", out.to_str().unwrap(), "--budget", "4", "--width", "16", "--height", "12"];
    let run = Command::new(BIN)
        .args(args)
        .args(["--reference-ranks", "2", "--threads", "1"])
        .env("ESPELHO_MPIRUN", "mpirun --oversubscribe")
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .unwrap();
    ok(&run, "compare --reference-ranks 2");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("path traced on 2 ranks"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    let info = &report["reference_info"];
    assert_eq!(info["ranks"], 2, "{info}");
    assert!(info["spp"].as_u64().unwrap() >= 1);
    assert!(out.join("reference.exr").exists() && out.join("reference-variance.exr").exists());
    assert!(!out.join("reference-ranks").exists(), "the ranks' render is moved into the cache");
    // The cache serves the next compare, which starts no ranks.
    let again = Command::new(BIN).args(args).output().unwrap();
    ok(&again, "compare again");
    assert!(String::from_utf8_lossy(&again.stderr).contains("reusing the cached reference"));
}
