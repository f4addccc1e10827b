//! The mesher's settings: the `[meshing]` section and its flags.

use std::collections::BTreeMap;

use espelho_settings::{positive, Invalid, Settings};
use serde::{Deserialize, Serialize};

use crate::{MeshSettings, Scene};

/// How surfaces are subdivided into elements (`[meshing]`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct MeshingSettings {
    /// Longest element edge on diffuse surfaces, in scene units [default: a twentieth of the scene's bounding-box diagonal]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_edge: Option<f64>,
    /// Longest element edge on mirrors, in scene units [default: half the diffuse edge]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mirror_max_edge: Option<f64>,
    /// Refine each mirror until neighbouring patches' rays land within half a receiving element
    #[arg(long)]
    pub mirror_adapt: bool,
    /// Edge lengths by OBJ object (`o`/`g`) or material name, mirrors included (scene file only).
    #[arg(skip)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edges: Option<BTreeMap<String, f64>>,
}

impl Settings for MeshingSettings {
    const SECTION: &'static str = "meshing";

    fn validate(&self) -> Result<(), Invalid> {
        if let Some(e) = self.max_edge {
            positive("max_edge", e)?;
        }
        if let Some(e) = self.mirror_max_edge {
            positive("mirror_max_edge", e)?;
        }
        Ok(())
    }
}

impl MeshingSettings {
    /// The edge lengths for `scene`: as given, else a twentieth of its bounding-box
    /// diagonal on diffuse surfaces and half the diffuse edge on mirrors (mirror
    /// patches must be small compared with the distances involved).
    pub fn mesh_settings(&self, scene: &Scene) -> MeshSettings {
        let (lo, hi) = scene.bounds();
        let max_edge = self.max_edge.unwrap_or((hi - lo).length() / 20.0);
        MeshSettings { max_edge, mirror_max_edge: self.mirror_max_edge.unwrap_or(max_edge / 2.0) }
    }
}
