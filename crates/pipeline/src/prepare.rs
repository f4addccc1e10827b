//! Everything before the first shot: flags checked, the scene loaded, every setting
//! resolved, the mesh estimated against memory and built (adaptively for mirrors
//! when asked), and the backend built.

use std::path::{Path, PathBuf};
use std::time::Instant;

use espelho_radiosity::adapt::{adapt_mirrors, fixed_mirror_report, MirrorMeshReport};
use espelho_raycast::{Backend, RayCaster};
use espelho_scene::{Mesh, MeshSettings, Scene};
use serde::Serialize;

use crate::progress::Progress;
use crate::settings::{Flags, RunSettings};
use espelho_radiosity::FirstPassMethod;

/// What a command that solves a scene asks for.
#[derive(Debug, Clone, Default)]
pub struct Request {
    /// Scene TOML file; the built-in Cornell box when `None`.
    pub scene: Option<PathBuf>,
    /// Ray-casting backend, by name (`"embree"`).
    pub backend: String,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
    pub flags: Flags,
}

/// Time and rays of one stage, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct Phase {
    pub name: &'static str,
    pub seconds: f64,
    pub rays: u64,
}

/// A loaded and meshed scene with every setting resolved and the backend built.
pub struct Prepared {
    pub scene: Scene,
    pub mesh: Mesh,
    pub settings: RunSettings,
    pub backend: Backend,
    pub caster: Box<dyn RayCaster>,
    pub phases: Vec<Phase>,
    pub threads: usize,
    /// Every pass runs inside this pool (`install`), so parallel regions start from
    /// a worker thread rather than being injected from outside at every step.
    pub pool: rayon::ThreadPool,
    /// How each mirror surface was meshed.
    pub mirror_meshing: Vec<MirrorMeshReport>,
    /// Why `settings.solver.method` is what it is: "given", or what `auto` weighed.
    pub first_pass_choice: String,
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("scene", &self.scene.source)
            .field("elements", &self.mesh.elements.len())
            .field("settings", &self.settings)
            .field("backend", &self.backend)
            .field("threads", &self.threads)
            .finish_non_exhaustive()
    }
}

/// The flags of `request` that need no scene, checked before any work.
pub fn check_request(request: &Request) -> Result<Backend, String> {
    if request.threads == Some(0) {
        return Err("--threads: expected at least 1, found 0".into());
    }
    request.flags.check().map_err(|e| e.to_string())?;
    Backend::parse(&request.backend).map_err(|e| format!("--backend: {e}"))
}

/// Loads the scene named by `request`, with its warnings printed.
pub fn load_scene(request: &Request) -> Result<Scene, String> {
    let scene = match &request.scene {
        Some(path) => {
            if path.extension().is_some_and(|e| !e.eq_ignore_ascii_case("toml")) {
                return Err(format!(
                    "{}: expected a scene description (.toml) naming its mesh, not a {} file",
                    path.display(),
                    path.extension().map(|e| e.to_string_lossy().to_uppercase()).unwrap_or_default()
                ));
            }
            Scene::load(path).map_err(|e| e.to_string())?
        }
        None => Scene::builtin(),
    };
    for w in scene.warnings.iter().filter(|_| crate::speaks()) {
        eprintln!("espelho: warning: {w}");
    }
    Ok(scene)
}

/// Loads and meshes the scene, resolves settings (flag over scene file over defaults), builds the backend.
pub fn prepare(request: &Request, progress: &Progress) -> Result<Prepared, String> {
    let backend = check_request(request)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(request.threads.unwrap_or(0))
        .build()
        .map_err(|e| format!("--threads: {e}"))?;
    let mut phases = Vec::new();

    let t = Instant::now();
    let working = progress.working("loading");
    let scene = load_scene(request);
    working.finish_and_clear();
    let scene = scene?;
    phases.push(Phase { name: "load", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    let joined = &scene.joined;
    progress.stage(&format!(
        "loaded {} ({} faces joined into {} surfaces, {} of them curved; {} positions welded into {} vertices; {} materials)",
        scene.source,
        joined.faces,
        scene.surfaces.len(),
        joined.curved,
        joined.positions,
        joined.welded,
        scene.materials.len()
    ));
    let mut settings = RunSettings::resolve(&request.flags, &scene).map_err(|e| e.to_string())?;
    interrupted("loading")?;

    let t = Instant::now();
    let (mut mesh, mut mirror_meshing, mut estimated_elements) = mesh_scene(&scene, &settings, &backend, progress)?;
    // `[solver] method = "auto"` decided from the mesh, in one place (FirstPassMethod::resolve).
    let (method, mut first_pass_choice) = resolve_method(&settings, &mesh);
    // `--direct pixel`'s rule for the progressive pass: a coarser mesh, meshed again.
    if method == FirstPassMethod::Progressive && settings.adjust_for_pixel_direct(&request.flags, &scene) {
        (mesh, mirror_meshing, estimated_elements) = mesh_scene(&scene, &settings, &backend, progress)?;
        first_pass_choice = resolve_method(&settings, &mesh).1;
    }
    settings.solver.method = method;
    for adjusted in &settings.adjusted {
        progress.stage(&format!("settings: {adjusted}"));
    }
    phases.push(Phase { name: "mesh", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    report_meshing(&mesh, &mirror_meshing, &settings.mesh, estimated_elements, progress);
    progress.stage(&format!("first pass: {} ({first_pass_choice})", method.name()));

    let t = Instant::now();
    let working = progress.working("building");
    let caster = backend.build(&mesh);
    working.finish_and_clear();
    let caster = caster.map_err(|e| e.to_string())?;
    phases.push(Phase { name: "build_bvh", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    progress.stage(&format!("built the {} scene", backend.name()));
    interrupted("building the ray-casting scene")?;
    Ok(Prepared {
        scene,
        mesh,
        settings,
        backend,
        caster,
        phases,
        threads: pool.current_num_threads(),
        pool,
        mirror_meshing,
        first_pass_choice,
    })
}

/// The scene meshed at `settings.mesh` (mirrors adapted where asked), with how each
/// mirror surface was meshed and the estimate of elements checked against memory.
fn mesh_scene(
    scene: &Scene,
    settings: &RunSettings,
    backend: &Backend,
    progress: &Progress,
) -> Result<(Mesh, Vec<MirrorMeshReport>, u64), String> {
    let mesh_settings = settings.mesh;
    let estimated_elements = Mesh::estimate_elements(scene, &mesh_settings, &scene.edge_overrides);
    check_memory(estimated_elements, &mesh_settings).map_err(|e| format!("{}: {e}", scene.source))?;
    let working = progress.working("meshing");
    let meshed = if scene.has_mirrors() && settings.meshing.mirror_adapt {
        adapt_mirrors(scene, &mesh_settings, backend).map(|a| (a.mesh, a.reports)).map_err(|e| e.to_string())
    } else {
        let mesh = Mesh::build(scene, &mesh_settings);
        let report = fixed_mirror_report(scene, &mesh, &mesh_settings);
        Ok((mesh, report))
    };
    working.finish_and_clear();
    let (mesh, mirror_meshing) = meshed?;
    interrupted("meshing")?;
    Ok((mesh, mirror_meshing, estimated_elements))
}

/// The first pass's method for `mesh` (`auto` resolved), and why.
fn resolve_method(settings: &RunSettings, mesh: &Mesh) -> (FirstPassMethod, String) {
    let receivers = mesh.vertex_diffuse.iter().filter(|&&d| d).count();
    settings.solver.method.resolve(mesh.patches.len(), receivers)
}

/// The stage lines of the mesh: one per mirror surface while they are few (a
/// tessellated mirror has hundreds), then the counts.
fn report_meshing(
    mesh: &Mesh,
    mirror_meshing: &[MirrorMeshReport],
    mesh_settings: &MeshSettings,
    estimated_elements: u64,
    progress: &Progress,
) {
    const EACH: usize = 4;
    for m in mirror_meshing.iter().take(if mirror_meshing.len() > EACH { EACH - 1 } else { EACH }) {
        progress.stage(&format!(
            "mirror {} (line {}): {} patches, edge {} ({})",
            m.object,
            m.line,
            m.patches,
            significant(m.edge),
            m.reason
        ));
    }
    if mirror_meshing.len() > EACH {
        let rest = &mirror_meshing[EACH - 1..];
        let patches: usize = rest.iter().map(|m| m.patches).sum();
        progress.stage(&format!("and {} more mirror surfaces: {patches} patches (report.json lists each)", rest.len()));
    }
    progress.stage(&format!(
        "meshed: {} elements (estimated {estimated_elements}), {} vertices, {} shooting patches (max edge {}, mirrors {}, patches {})",
        mesh.elements.len(),
        mesh.positions.len(),
        mesh.patches.len(),
        significant(mesh_settings.max_edge),
        significant(mesh_settings.mirror_max_edge),
        if mesh_settings.patch_edge > 0.0 {
            format!("{} of at most {} elements", significant(mesh_settings.patch_edge), mesh_settings.patch_elements)
        } else {
            "one element".to_string()
        }
    ));
}

/// An error once Ctrl-C has been pressed during setup (`stage` names the one just
/// done): there is no solution yet to write, so the command ends there.
fn interrupted(stage: &str) -> Result<(), String> {
    if crate::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) {
        return Err(format!("interrupted while {stage}, before the first pass: nothing written"));
    }
    Ok(())
}

/// A length to four significant digits, for progress lines (`0.1744`, `28.5`).
pub fn significant(value: f64) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let digits = (3 - value.abs().log10().floor() as i32).max(0) as usize;
    format!("{value:.digits$}")
}

/// Memory per element over both passes, with a margin of two for long runs' mirror
/// caches over the peak resident size per element measured on the built-in scene
/// (ARCHITECTURE.md, "Refuse a mesh too large before making it").
const BYTES_PER_ELEMENT: u64 = 1100;

/// Refuses, before meshing, a mesh that would not fit in the memory available (or
/// overflow the 32-bit indices), with the estimate, rather than being killed later.
fn check_memory(elements: u64, settings: &MeshSettings) -> Result<(), String> {
    let needed = elements.saturating_mul(BYTES_PER_ELEMENT);
    let gib = |bytes: u64| bytes as f64 / (1u64 << 30) as f64;
    let advice = "raise --max-edge / --mirror-max-edge or the [meshing.edges] lengths";
    if elements > u32::MAX as u64 / 2 {
        return Err(format!(
            "meshing would make about {elements} elements (max edge {}, mirrors {}), more than 32-bit indices hold: {advice}",
            settings.max_edge, settings.mirror_max_edge
        ));
    }
    if let Some(available) = available_memory() {
        if needed > available {
            return Err(format!(
                "meshing would make about {elements} elements (max edge {}, mirrors {}), needing about {:.1} GiB \
                 at {BYTES_PER_ELEMENT} bytes each, more than the {:.1} GiB available: {advice}",
                settings.max_edge,
                settings.mirror_max_edge,
                gib(needed),
                gib(available)
            ));
        }
    }
    Ok(())
}

/// The most elements the memory available holds (at [`BYTES_PER_ELEMENT`]), where
/// the system tells: what adaptive subdivision may grow the mesh to at most.
pub fn memory_element_budget() -> Option<u64> {
    available_memory().map(|bytes| bytes / BYTES_PER_ELEMENT)
}

/// `MemAvailable` of /proc/meminfo, in bytes (None where there is no such file).
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Checks, before any work, that `out` can be the output directory: an existing
/// directory, or a path that can be created. Creates nothing (a probe directory is
/// made and removed in its nearest existing ancestor).
pub fn check_output_dir(out: &Path) -> Result<(), String> {
    if out.exists() {
        return if out.is_dir() {
            Ok(())
        } else {
            Err(format!("{}: cannot be the output directory: it exists and is not a directory", out.display()))
        };
    }
    let mut ancestor = out.parent();
    while let Some(a) = ancestor {
        let a = if a.as_os_str().is_empty() { Path::new(".") } else { a };
        if a.exists() {
            if !a.is_dir() {
                return Err(format!(
                    "{}: cannot create the output directory: {} is not a directory",
                    out.display(),
                    a.display()
                ));
            }
            return tempfile::Builder::new()
                .prefix(".espelho-probe")
                .tempdir_in(a)
                .map(drop)
                .map_err(|e| format!("{}: cannot create the output directory: {e}", out.display()));
        }
        ancestor = a.parent();
    }
    Ok(())
}

/// Creates the output directory (and `sub`, when given) once there is something to write.
pub fn create_output_dir(out: &Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create the output directory: {e}", out.display()))
}

/// What every command that solves a scene takes besides the stages' settings.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SceneArgs {
    /// Scene TOML file; the built-in Cornell box when omitted.
    pub scene: Option<PathBuf>,
    /// Ray-casting backend: embree; embree-packet4, -packet8, -packet16 or -stream (Embree's packet and stream calls); obvhs (the obvhs crate's BVH and traversal); bvh4 (obvhs's tree in 4-wide nodes, espelho's traversal)
    #[arg(long, default_value = "embree")]
    pub backend: String,
    /// Worker threads [default: all cores]
    #[arg(long)]
    pub threads: Option<usize>,
}

impl SceneArgs {
    /// The request of these arguments with `flags`.
    pub fn request(&self, flags: Flags) -> Request {
        Request { scene: self.scene.clone(), backend: self.backend.clone(), threads: self.threads, flags }
    }
}
