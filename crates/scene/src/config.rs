//! The TOML scene description. Unknown keys are errors (`deny_unknown_fields`).

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    pub mesh: String,
    pub camera: CameraFile,
    #[serde(default)]
    pub image: ImageFile,
    #[serde(default)]
    pub meshing: MeshingFile,
    #[serde(default)]
    pub solver: SolverFile,
    #[serde(default)]
    pub render: RenderFile,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraFile {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub up: [f64; 3],
    pub fov_y: f64,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ImageFile {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub spp: Option<u32>,
    pub exposure: Option<f64>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MeshingFile {
    pub max_edge: Option<f64>,
    pub mirror_max_edge: Option<f64>,
    /// Edge lengths by OBJ object (`o`/`g`) or material name, mirrors included.
    pub edges: Option<std::collections::BTreeMap<String, f64>>,
    pub mirror_adapt: Option<bool>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SolverFile {
    pub samples: Option<u32>,
    pub near_field_factor: Option<u32>,
    pub residual: Option<f64>,
    pub max_shots: Option<u64>,
    pub max_seconds: Option<f64>,
    pub mirrors: Option<String>,
    pub mirror_depth: Option<u32>,
    pub overshoot: Option<bool>,
    pub ambient: Option<bool>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RenderFile {
    pub mode: Option<String>,
    pub max_depth: Option<u32>,
    pub seed: Option<u64>,
}
