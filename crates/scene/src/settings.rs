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
    /// Longest side of a shooting patch (elements are grouped into patches that shoot
    /// as one), in scene units; 0: every element shoots [default: 2 diffuse element edges]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_edge: Option<f64>,
    /// Most elements in one shooting patch: a patch's cell that holds more is cut
    /// into runs of this many [default: 64]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_elements: Option<u64>,
    /// Split planar surfaces along the footprints of what touches them or stands within
    /// a tenth of an element of them (contact lines) [default: true]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_lines: Option<bool>,
    /// Refine each mirror until neighbouring patches' rays land within half a receiving element
    #[arg(long)]
    pub mirror_adapt: bool,
    /// Rounds of adaptive subdivision during the first pass (elements cut where the
    /// radiosity changes or a shadow falls); 0 keeps the mesh as built [default: 1]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine: Option<u32>,
    /// Adaptive subdivision cuts an element whose vertices differ, or see a shooter
    /// partly, by more than this fraction of the local level [default: 0.75]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine_tolerance: Option<f64>,
    /// Adaptive subdivision cuts no element below this longest edge, in scene units
    /// [default: an eighth of the diffuse edge]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_edge: Option<f64>,
    /// Adaptive subdivision stops before the mesh passes this many elements [default:
    /// four times the unrefined mesh]
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_elements: Option<u64>,
    /// Edge lengths by OBJ object (`o`/`g`) or material name, mirrors included (scene file only).
    #[arg(skip)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edges: Option<BTreeMap<String, f64>>,
    /// Faces that meet at a smaller angle than this, in degrees, are shaded as one
    /// smooth surface (where `vn` and `s` do not say otherwise); 0 joins only coplanar
    /// faces [default: 30] (scene file only: surfaces are joined as the scene loads).
    #[arg(skip)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub crease_angle: Option<f64>,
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
        if let Some(e) = self.patch_edge {
            if !(e.is_finite() && e >= 0.0) {
                return Err(Invalid::new("patch_edge", format!("expected a length of 0 or more, found {e}")));
            }
        }
        if self.patch_elements == Some(0) {
            return Err(Invalid::new("patch_elements", "expected at least 1, found 0".to_string()));
        }
        if let Some(t) = self.refine_tolerance {
            positive("refine_tolerance", t)?;
        }
        if let Some(e) = self.min_edge {
            positive("min_edge", e)?;
        }
        if self.max_elements == Some(0) {
            return Err(Invalid::new("max_elements", "expected at least 1, found 0".to_string()));
        }
        if let Some(a) = self.crease_angle {
            if !(0.0..=180.0).contains(&a) {
                return Err(Invalid::new("crease_angle", format!("expected degrees in [0, 180], found {a}")));
            }
        }
        Ok(())
    }
}

/// The crease angle when the scene file gives none, in degrees. A tessellated sphere
/// or cylinder of twelve or more sides bends by less between faces (360°/12 = 30°),
/// while the corners architecture and furniture are built of (45° chamfers and
/// square edges) bend by more; it is also the usual default of modelling tools
/// ("auto smooth").
pub const DEFAULT_CREASE_ANGLE: f64 = 30.0;

/// The patch edge when none is given, in diffuse element edges: measured on the
/// built-in scene (docs/first-pass.md, "Patches"), where it takes the fewest shots to
/// residual 1e-3 at no higher image error.
pub const PATCH_EDGE_FACTOR: f64 = 2.0;

/// The refinement tolerance when none is given: the fraction of the local level by
/// which an element's vertices may differ, or see shooters partly, before it is cut
/// (docs/first-pass.md, "Adaptive subdivision", has the sweep).
pub const REFINE_TOLERANCE: f64 = 0.75;

/// Refinement rounds when none is given: one, at residual √target, measured on the
/// built-in scene (docs/first-pass.md, "Adaptive subdivision").
pub const REFINE_ROUNDS: u32 = 1;

/// The minimum edge of adaptive subdivision when none is given, in diffuse element
/// edges: three halvings.
pub const MIN_EDGE_FACTOR: f64 = 0.125;

impl MeshingSettings {
    /// Adaptive subdivision's settings, for a mesh of diffuse edge `max_edge`.
    pub fn refine_settings(&self, max_edge: f64) -> crate::RefineSettings {
        crate::RefineSettings {
            rounds: self.refine.unwrap_or(REFINE_ROUNDS),
            tolerance: self.refine_tolerance.unwrap_or(REFINE_TOLERANCE),
            min_edge: self.min_edge.unwrap_or(MIN_EDGE_FACTOR * max_edge),
            max_elements: self.max_elements,
        }
    }

    /// The crease angle in degrees: as given, else [`DEFAULT_CREASE_ANGLE`].
    pub fn crease_angle(&self) -> f64 {
        self.crease_angle.unwrap_or(DEFAULT_CREASE_ANGLE)
    }

    /// The edge lengths for `scene`: as given, else a twentieth of its bounding-box
    /// diagonal on diffuse surfaces and half the diffuse edge on mirrors (mirror
    /// patches must be small compared with the distances involved), and shooting
    /// patches [`PATCH_EDGE_FACTOR`] diffuse edges long.
    pub fn mesh_settings(&self, scene: &Scene) -> MeshSettings {
        let (lo, hi) = scene.bounds();
        let max_edge = self.max_edge.unwrap_or((hi - lo).length() / 20.0);
        MeshSettings {
            max_edge,
            mirror_max_edge: self.mirror_max_edge.unwrap_or(max_edge / 2.0),
            patch_edge: self.patch_edge.unwrap_or(PATCH_EDGE_FACTOR * max_edge),
            patch_elements: self
                .patch_elements
                .map_or(crate::patch::PATCH_ELEMENTS, |n| usize::try_from(n).unwrap_or(usize::MAX)),
            contact_lines: self.contact_lines.unwrap_or(true),
        }
    }
}
