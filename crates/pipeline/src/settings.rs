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

/// Under `--direct pixel` (from the command line) with the progressive first pass,
/// the edges the scene's file or the defaults give are multiplied by this unless
/// `--max-edge` (`--mirror-max-edge`) is given: chosen by the sweep in
/// docs/direct-light.md ([`RunSettings::adjust_for_pixel_direct`]).
pub const PIXEL_DIRECT_EDGE_FACTOR: f64 = 1.5;

/// Under `--direct pixel` (from the command line) with the progressive first pass,
/// the residual is at least this unless `--residual` is given: chosen by the sweep
/// in docs/direct-light.md.
pub const PIXEL_DIRECT_RESIDUAL: f64 = 1e-2;

/// A setting that a rule of the pipeline changed from what the command line, the
/// scene file or the defaults gave: printed when the run starts and kept in
/// `report.json` (`settings.adjusted`), so nothing changes without a word.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Adjustment {
    /// The setting's key (`max_edge`, …).
    pub key: &'static str,
    /// The value as given or defaulted.
    pub from: f64,
    /// The value used.
    pub to: f64,
    /// The rule, and how to keep the value as given.
    pub why: &'static str,
}

impl std::fmt::Display for Adjustment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {} → {}: {}", self.key, self.from, self.to, self.why)
    }
}

/// Why `--direct pixel` from the command line changes the mesh and the residual.
const PIXEL_DIRECT_WHY: &str = "--direct pixel leaves only the smooth indirect light to the mesh \
                                (docs/direct-light.md); give the flag, or direct = \"pixel\" in the scene file, \
                                to keep it";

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
    /// What a rule changed from the values given or defaulted, and why.
    pub adjusted: Vec<Adjustment>,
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
        let mesh = meshing.mesh_settings(scene);
        solver.keep_direct = render.direct == DirectMode::Pixel;
        let refine = meshing.refine_settings(mesh.max_edge);
        Ok(RunSettings { mesh, refine, meshing, solver, image, render, adjusted: Vec::new() })
    }

    /// `--direct pixel` asked for on the command line of a scene meshed for the
    /// classic second pass, with the progressive first pass: the indirect light left
    /// to the mesh is smooth, so it takes a coarser mesh and an earlier residual,
    /// unless the command line sets them or the scene file itself asks for `direct =
    /// "pixel"` (its own settings are then meant for it). Lists what it changed in
    /// `adjusted`, and says whether it changed anything. Not for the stochastic
    /// Jacobi pass, whose cost follows the light rather than the elements: on the
    /// Conference Room the coarser mesh only raised its error (docs/direct-light.md).
    pub fn adjust_for_pixel_direct(&mut self, flags: &Flags, scene: &Scene) -> bool {
        let file_is_pixel = scene
            .section(RenderSettings::SECTION)
            .and_then(|(_, t)| t.get("direct"))
            .is_some_and(|v| v.as_str() == Some(DirectMode::Pixel.name()));
        if self.render.direct != DirectMode::Pixel || file_is_pixel {
            return false;
        }
        let before = self.adjusted.len();
        let adjusted = &mut self.adjusted;
        let mut adjust = |key: &'static str, value: &mut f64, rule: &dyn Fn(f64) -> f64| {
            let to = rule(*value);
            if !flags.given(key) && to != *value {
                adjusted.push(Adjustment { key, from: *value, to, why: PIXEL_DIRECT_WHY });
                *value = to;
            }
        };
        let coarser = |edge: f64| edge * PIXEL_DIRECT_EDGE_FACTOR;
        adjust("max_edge", &mut self.mesh.max_edge, &coarser);
        adjust("mirror_max_edge", &mut self.mesh.mirror_max_edge, &coarser);
        adjust("residual", &mut self.solver.residual, &|r: f64| r.max(PIXEL_DIRECT_RESIDUAL));
        self.refine = self.meshing.refine_settings(self.mesh.max_edge);
        self.adjusted.len() > before
    }

    /// The value of `key` before a rule adjusted it (`current` where none did).
    pub fn as_given(&self, key: &str, current: f64) -> f64 {
        self.adjusted.iter().find(|a| a.key == key).map_or(current, |a| a.from)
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
