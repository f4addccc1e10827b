//! Every stage's settings for one run, resolved in one place: flag over scene file
//! over default ([`espelho_settings::resolve`]), each section by its stage's type.

use std::collections::BTreeSet;

use espelho_radiosity::SolverSettings;
use espelho_scene::{MeshSettings, MeshingSettings, RefineSettings, Scene};
use espelho_settings::{check_flags, resolve, SettingError, Settings};
use espelho_view::view::ViewSettings;
use espelho_view::{DirectMode, ImageSettings, RenderSettings};
use serde::Serialize;

/// The settings as the command line gave them: every stage's values (defaults where
/// a flag was not given) and the names of the fields whose flags were given. A
/// command that offers every stage's flags flattens this struct and fills `given`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Flags {
    #[command(flatten)]
    pub meshing: MeshingSettings,
    #[command(flatten)]
    pub solver: SolverSettings,
    #[command(flatten)]
    pub image: ImageSettings,
    #[command(flatten)]
    pub render: RenderSettings,
    /// Fields whose flags were given (`"max_edge"`, …), from the command line's value sources.
    #[arg(skip)]
    pub given: BTreeSet<String>,
}

impl Flags {
    /// Whether the flag of `field` was given.
    pub fn given(&self, field: &str) -> bool {
        self.given.contains(field)
    }

    /// Checks every value given on the command line, before any other work.
    pub fn check(&self) -> Result<(), SettingError> {
        let given = |f: &str| self.given(f);
        check_flags(&self.meshing, &given)?;
        check_flags(&self.solver, &given)?;
        check_flags(&self.image, &given)?;
        check_flags(&self.render, &given)
    }
}

/// Under `--direct pixel` (from the command line), the edges the scene's file or the
/// defaults give are multiplied by this unless `--max-edge` (`--mirror-max-edge`) is
/// given: chosen by the sweep in docs/direct-light.md.
pub const PIXEL_DIRECT_EDGE_FACTOR: f64 = 1.5;

/// Under `--direct pixel` (from the command line), the residual is at least this
/// unless `--residual` is given: chosen by the sweep in docs/direct-light.md.
pub const PIXEL_DIRECT_RESIDUAL: f64 = 1e-2;

/// Every stage's resolved settings for one run: what the report records.
#[derive(Debug, Clone, Serialize)]
pub struct RunSettings {
    /// `[meshing]` as resolved (edge lengths as given; `mesh` holds the ones used,
    /// which `--direct pixel` may coarsen).
    pub meshing: MeshingSettings,
    /// The edge lengths the mesh was built with.
    pub mesh: MeshSettings,
    /// Adaptive subdivision during the first pass.
    pub refine: RefineSettings,
    pub solver: SolverSettings,
    pub image: ImageSettings,
    pub render: RenderSettings,
}

impl RunSettings {
    /// Resolves every section for `scene`: flag over the scene file over default. The
    /// solver's seed is the run's (`[render] seed`).
    pub fn resolve(flags: &Flags, scene: &Scene) -> Result<RunSettings, SettingError> {
        let given = |f: &str| flags.given(f);
        let meshing = resolve(&flags.meshing, &given, scene.section(MeshingSettings::SECTION))?;
        let mut solver = resolve(&flags.solver, &given, scene.section(SolverSettings::SECTION))?;
        let image = resolve(&flags.image, &given, scene.section(ImageSettings::SECTION))?;
        let render = resolve(&flags.render, &given, scene.section(RenderSettings::SECTION))?;
        solver.seed = render.seed;
        let mut mesh = meshing.mesh_settings(scene);
        // `--direct pixel` asked for on the command line of a scene meshed for the
        // classic second pass: the indirect light left to the mesh is smooth, so it
        // takes a coarser mesh and an earlier residual, unless the command line sets
        // them or the scene file itself asks for `direct = "pixel"` (its own settings
        // are then meant for it).
        let file_is_pixel = scene
            .section(RenderSettings::SECTION)
            .and_then(|(_, t)| t.get("direct"))
            .is_some_and(|v| v.as_str() == Some(DirectMode::Pixel.name()));
        if render.direct == DirectMode::Pixel && !file_is_pixel {
            if !flags.given("max_edge") {
                mesh.max_edge *= PIXEL_DIRECT_EDGE_FACTOR;
            }
            if !flags.given("mirror_max_edge") {
                mesh.mirror_max_edge *= PIXEL_DIRECT_EDGE_FACTOR;
            }
            if !flags.given("residual") {
                solver.residual = solver.residual.max(PIXEL_DIRECT_RESIDUAL);
            }
        }
        solver.keep_direct = render.direct == DirectMode::Pixel;
        let refine = meshing.refine_settings(mesh.max_edge);
        Ok(RunSettings { mesh, refine, meshing, solver, image, render })
    }

    /// The view pass's settings.
    pub fn view(&self) -> ViewSettings {
        ViewSettings::new(&self.image, &self.render)
    }
}

/// [`espelho_scene::builder::load_fuzz_input`] and then every stage's settings
/// resolved from the scene file: what the program does with a scene before it
/// meshes it, for the fuzz target and the corpus test. Never panics on any input.
pub fn load_fuzz_input(data: &[u8]) -> Result<(Scene, RunSettings), String> {
    let scene = espelho_scene::builder::load_fuzz_input(data).map_err(|e| e.to_string())?;
    let settings = RunSettings::resolve(&Flags::default(), &scene).map_err(|e| e.to_string())?;
    Ok((scene, settings))
}
