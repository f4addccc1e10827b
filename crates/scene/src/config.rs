//! The TOML scene description. Unknown keys are errors (`deny_unknown_fields`);
//! each stage's section is checked by that stage's settings.

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    pub mesh: String,
    pub camera: CameraFile,
    /// The stages' sections, each resolved by its stage (`espelho_settings::resolve`).
    pub image: Option<toml::Table>,
    pub meshing: Option<toml::Table>,
    pub solver: Option<toml::Table>,
    pub render: Option<toml::Table>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraFile {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub up: [f64; 3],
    pub fov_y: f64,
}
