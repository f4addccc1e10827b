//! The TOML scene description. Unknown keys are errors (`deny_unknown_fields`);
//! each stage's section is checked by that stage's settings.

use std::collections::BTreeMap;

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
    /// Materials of the mesh's MTL files changed by name (`[materials.NAME]`).
    pub materials: Option<BTreeMap<String, MaterialOverride>>,
}

/// What a scene file may change of one MTL material, so that an asset can be lit
/// (or given a mirror) without editing it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MaterialOverride {
    /// Emitted radiance, as MTL `Ke` (diffuse materials only).
    pub emission: Option<[f64; 3]>,
    /// Diffuse reflectance (as `Kd`), or a mirror's (as `Ks`).
    pub reflectance: Option<[f64; 3]>,
    /// `true`: a pure mirror (needs `reflectance` unless the material is one already);
    /// `false`: Lambertian.
    pub mirror: Option<bool>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraFile {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub up: [f64; 3],
    pub fov_y: f64,
}
