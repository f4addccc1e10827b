//! The settings of the passes that follow eye rays: the `[image]` and `[render]` sections and their flags.

use espelho_settings::{at_least_one, Invalid, Settings};
use serde::{Deserialize, Serialize};

use crate::direct::{DirectMode, LightSelection};
use crate::view::{ViewMode, ViewSettings};

/// The image (`[image]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct ImageSettings {
    /// Image width in pixels
    #[arg(long, default_value_t = ImageSettings::default().width)]
    pub width: u32,
    /// Image height in pixels
    #[arg(long, default_value_t = ImageSettings::default().height)]
    pub height: u32,
    /// Samples per pixel (box filter; a perfect square is stratified)
    #[arg(long, default_value_t = ImageSettings::default().spp)]
    pub spp: u32,
    /// Exposure of the PNG and PLY colours, in stops (linear values are scaled by 2^exposure)
    #[arg(long, default_value_t = ImageSettings::default().exposure, allow_negative_numbers = true)]
    pub exposure: f64,
}

impl Default for ImageSettings {
    fn default() -> Self {
        ImageSettings { width: 512, height: 512, spp: 16, exposure: 0.0 }
    }
}

/// Most pixels along either side of an image.
pub const MAX_IMAGE_SIDE: u32 = 16384;

impl Settings for ImageSettings {
    const SECTION: &'static str = "image";

    fn validate(&self) -> Result<(), Invalid> {
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_IMAGE_SIDE {
                return Err(Invalid::new(field, format!("expected 1 to {MAX_IMAGE_SIDE} pixels, found {v}")));
            }
        }
        at_least_one("spp", self.spp)?;
        if !self.exposure.is_finite() {
            return Err(Invalid::new(
                "exposure",
                format!("expected a finite number of stops, found {}", self.exposure),
            ));
        }
        Ok(())
    }
}

/// What makes the image from the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum RenderMode {
    /// Eye rays reflect off mirrors (the second pass of the two-pass method)
    #[default]
    TwoPass,
    /// Eye rays stop at the first hit: the first pass seen directly, mirrors black
    Radiosity,
    /// The reference path tracer (no first pass): unbiased, with a variance image
    Path,
}

impl RenderMode {
    /// The spelling on the command line, in scene files and in reports.
    pub fn name(self) -> &'static str {
        match self {
            RenderMode::TwoPass => "two-pass",
            RenderMode::Radiosity => "radiosity",
            RenderMode::Path => "path",
        }
    }

    /// What the view pass does at a mirror in this mode (the path tracer reflects too).
    pub fn view_mode(self) -> ViewMode {
        match self {
            RenderMode::Radiosity => ViewMode::FirstHit,
            RenderMode::TwoPass | RenderMode::Path => ViewMode::ReflectMirrors,
        }
    }
}

impl std::fmt::Display for RenderMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the image is made, and the run's seed (`[render]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// `two-pass` reflects eye rays off mirrors, `radiosity` stops them at the first hit, `path` path-traces
    #[arg(long, value_enum, default_value_t = RenderSettings::default().mode)]
    pub mode: RenderMode,
    /// Most mirror reflections along one eye ray
    #[arg(long, default_value_t = RenderSettings::default().max_depth)]
    pub max_depth: u32,
    /// Direct light: `mesh` interpolates it from the first pass's vertices (the classic second pass), `pixel` casts shadow rays to the emitters and their mirror images at every pixel sample
    #[arg(long, value_enum, default_value_t = RenderSettings::default().direct)]
    pub direct: DirectMode,
    /// Light samples per camera sample under `--direct pixel`
    #[arg(long, default_value_t = RenderSettings::default().light_samples)]
    pub light_samples: u32,
    /// How a light sample (under `--direct pixel`, and the path tracer's next-event estimation) chooses its emitter: `tree` an emitter element by its importance at the point (distance, orientation, power; its mirror images included) down a light tree, `power` by power alone, `auto` the tree above 32 emitter elements
    #[arg(long, value_enum, default_value_t = RenderSettings::default().light_selection)]
    pub light_selection: LightSelection,
    /// Seed of every random choice; the same seed gives the same result whatever the thread count
    #[arg(long, default_value_t = RenderSettings::default().seed)]
    pub seed: u64,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            mode: RenderMode::TwoPass,
            max_depth: 8,
            direct: DirectMode::Mesh,
            light_samples: DEFAULT_LIGHT_SAMPLES,
            light_selection: LightSelection::Auto,
            seed: 0,
        }
    }
}

impl Settings for RenderSettings {
    const SECTION: &'static str = "render";

    fn validate(&self) -> Result<(), Invalid> {
        at_least_one("light_samples", self.light_samples)
    }
}

/// Light samples per camera sample under `--direct pixel` (docs/direct-light.md, "Light samples").
pub const DEFAULT_LIGHT_SAMPLES: u32 = 1;

impl ViewSettings {
    /// The view pass of `image` and `render` (the mode's treatment of mirrors).
    pub fn new(image: &ImageSettings, render: &RenderSettings) -> ViewSettings {
        ViewSettings {
            width: image.width,
            height: image.height,
            spp: image.spp,
            seed: render.seed,
            max_depth: render.max_depth,
            mode: render.mode.view_mode(),
        }
    }
}
