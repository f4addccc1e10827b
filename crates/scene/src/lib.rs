//! Scene loading for espelho: a TOML description naming an OBJ/MTL mesh and a
//! camera, every value checked, polygons split where they are not planar, and
//! the surfaces meshed into elements for the radiosity pass.
//!
//! Units are whatever the files use; nothing here assumes metres.

pub mod bisect;
pub mod builder;
mod config;
pub mod contact;
mod error;
pub mod join;
pub mod mesh;
pub mod mirror;
pub mod obj;
pub mod patch;
pub mod polygon;
pub mod refine;
mod settings;
pub mod texture;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use espelho_settings::{resolve, SettingError, Settings};
use glam::DVec3;
use serde::Deserialize;

pub use error::SceneError;
pub use mesh::{Element, ElementAttributes, Mesh, MeshSettings};
pub use patch::Patches;
pub use refine::{RefineLimits, RefineSettings, Refined};
pub use settings::{MeshingSettings, MIN_EDGE_FACTOR, PATCH_EDGE_FACTOR, REFINE_ROUNDS, REFINE_TOLERANCE};

/// How a surface reflects light.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaterialKind {
    /// Lambertian: reflectance `Kd`, optional one-sided emission `Ke`.
    Diffuse,
    /// A pure mirror: specular reflectance `Ks`, no diffuse part, no emission (MTL `illum 3` or `5`).
    Mirror,
}

/// A material, with values in the conventions of docs/method.md.
#[derive(Debug, Clone)]
pub struct Material {
    pub name: String,
    pub kind: MaterialKind,
    /// Diffuse reflectance ρ (Kd) or, for a mirror, specular reflectance ρ_s (Ks); per RGB channel.
    pub reflectance: [f64; 3],
    /// Emitted radiance L_e (Ke), one-sided on the front face; zero for mirrors.
    pub emitted_radiance: [f64; 3],
    /// The `map_Kd` texture, when it could be read: `reflectance` is then Kd times its
    /// mean, and a point's reflectance that times [`texture::Texture::modulation`].
    pub texture: Option<std::sync::Arc<texture::Texture>>,
}

impl Material {
    /// Whether the material emits in any channel.
    pub fn is_emitter(&self) -> bool {
        self.emitted_radiance.iter().any(|&l| l > 0.0)
    }
}

/// A connected piece of the scene with one material, planar or smooth: what the
/// mesher subdivides. Made of the OBJ's faces joined across shared edges
/// (see the `join` module): coplanar ones into a planar surface, smooth ones into a
/// curved one.
#[derive(Debug, Clone)]
pub struct Surface {
    /// The corners: in counter-clockwise order seen from the front when `outline` is
    /// set (one polygon), else the vertices of `triangles` in no particular order.
    pub corners: Vec<DVec3>,
    /// Triangulation of the corners (indices into `corners`), counter-clockwise from
    /// the front; used unless the surface is a convex quad.
    pub triangles: Vec<[usize; 3]>,
    /// Unit normal of the front face; on a curved surface the area-weighted mean of
    /// its faces' normals (each element then has its own).
    pub normal: DVec3,
    pub area: f64,
    pub material: u32,
    /// Object or group name and OBJ line of its first face, for messages and reports.
    pub object: String,
    pub line: usize,
    /// Whether `corners` is the surface's outline, in order.
    pub outline: bool,
    /// Whether all its faces lie in one plane (`normal`'s).
    pub planar: bool,
    /// The shading normal at each corner, where the surface is smooth across some edge
    /// (its own or, on a mirror, its neighbours'): interpolated over elements by the
    /// first pass's receivers and the view pass. `None`: flat, `normal` everywhere.
    pub shading_normals: Option<Vec<DVec3>>,
    /// Texture coordinates at each corner, where the material has a texture and the
    /// faces gave `vt`.
    pub texcoords: Option<Vec<[f64; 2]>>,
}

impl Surface {
    /// A unit axis in the surface's plane: the first corner-to-corner direction not
    /// along its normal (any axis across the normal when there is none). With the
    /// normal it makes the surface's frame for patches and contact lines.
    pub fn in_plane_axis(&self) -> DVec3 {
        let n = self.normal;
        self.corners
            .iter()
            .map(|&c| c - self.corners[0])
            .map(|d| d - d.dot(n) * n)
            .find_map(|d| d.try_normalize())
            .unwrap_or_else(|| n.any_orthonormal_vector())
    }

    /// Whether the mesher may lay a grid over it (a convex quadrilateral).
    pub fn is_convex_quad(&self) -> bool {
        self.outline && self.planar && self.corners.len() == 4 && polygon::is_convex(&self.corners, self.normal)
    }
}

/// A pinhole camera.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    /// Vertical field of view in degrees.
    pub fov_y_degrees: f64,
}

/// A loaded, validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Where it came from (a path, or `built-in:cornell`).
    pub source: String,
    pub materials: Vec<Material>,
    pub surfaces: Vec<Surface>,
    pub camera: Camera,
    /// The scene file's settings sections (`image`, `meshing`, `solver`, `render`) as
    /// written, keyed by section: each stage resolves and checks its own
    /// (`espelho_settings::resolve`); `meshing` was checked on load.
    pub settings: toml::Table,
    /// Per surface, an edge length that overrides the mesh settings (`[meshing.edges]`).
    pub edge_overrides: Vec<Option<f64>>,
    /// Non-fatal findings (degenerate faces dropped, non-planar faces split), one line each.
    pub warnings: Vec<String>,
    /// How the OBJ's positions were welded and its faces joined into surfaces.
    pub joined: join::JoinCounts,
}

/// Where scene files are read from: the file system or the strings built into the binary.
trait Source {
    fn read(&self, path: &Path) -> Result<String, SceneError>;
    /// A binary file (a texture), as it is.
    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, std::io::Error>;
    /// The one file beside `path` whose name differs from `path`'s only in case (an
    /// archive's `SP_LUK.JPG` for the `sp_luk.JPG` it ships), where there is one.
    fn same_name_but_case(&self, _path: &Path) -> Option<std::path::PathBuf> {
        None
    }
}

struct FileSystem;

impl Source for FileSystem {
    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, std::io::Error> {
        std::fs::read(path)
    }

    fn same_name_but_case(&self, path: &Path) -> Option<std::path::PathBuf> {
        let name = path.file_name()?.to_str()?.to_lowercase();
        let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let mut found = std::fs::read_dir(parent)
            .ok()?
            .filter_map(|entry| entry.ok())
            .filter(|entry| entry.file_name().to_str().is_some_and(|n| n.to_lowercase() == name));
        let first = found.next()?;
        // Two files that differ only in case: no way to tell which is meant.
        found.next().is_none().then(|| path.with_file_name(first.file_name()))
    }

    /// Reads a text file; one whose name ends in `.gz` is decompressed first (a large
    /// mesh ships at an eighth of its size).
    fn read(&self, path: &Path) -> Result<String, SceneError> {
        let mut bytes = std::fs::read(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz")) {
            use std::io::Read;
            let mut text = Vec::new();
            flate2::read::MultiGzDecoder::new(bytes.as_slice())
                .read_to_end(&mut text)
                .map_err(|e| SceneError::invalid(path, format!("not a readable gzip file: {e}")))?;
            bytes = text;
        }
        String::from_utf8(bytes)
            .map_err(|e| SceneError::invalid(path, format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to())))
    }
}

struct Embedded<'a>(&'a [(&'a str, &'a str)]);

impl Source for Embedded<'_> {
    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, std::io::Error> {
        self.read(path)
            .map(String::into_bytes)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::NotFound, e.to_string()))
    }

    fn read(&self, path: &Path) -> Result<String, SceneError> {
        self.0.iter().find(|(name, _)| Path::new(name) == path).map(|(_, text)| text.to_string()).ok_or_else(|| {
            SceneError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "not among the built-in files"),
            }
        })
    }
}

/// The built-in scene's files, also under `scenes/cornell/`.
const BUILTIN_FILES: &[(&str, &str)] = &[
    ("cornell.toml", include_str!("../../../scenes/cornell/cornell.toml")),
    ("cornell.obj", include_str!("../../../scenes/cornell/cornell.obj")),
    ("cornell.mtl", include_str!("../../../scenes/cornell/cornell.mtl")),
];

impl Scene {
    /// Loads a TOML scene file and the OBJ/MTL files it names (paths relative to it).
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        load_from(&FileSystem, path, path.display().to_string())
    }

    /// The built-in scene: the original Cornell box (millimetres) with a floor mirror.
    pub fn builtin() -> Scene {
        load_from(&Embedded(BUILTIN_FILES), Path::new("cornell.toml"), "built-in:cornell".into())
            .expect("the built-in scene is valid (checked by a test)")
    }

    /// Loads a scene from files held in memory as `(name, text)` pairs; `toml` names the
    /// scene description among them. For tests and generated scenes.
    pub fn from_memory(files: &[(&str, &str)], toml: &str) -> Result<Scene, SceneError> {
        load_from(&Embedded(files), Path::new(toml), format!("memory:{toml}"))
    }

    /// The same scene with its mirror surfaces removed.
    pub fn without_mirrors(&self) -> Scene {
        let keep: Vec<bool> = self.surfaces.iter().map(|s| self.material_of(s).kind != MaterialKind::Mirror).collect();
        let mut scene = self.clone();
        scene.surfaces = self.surfaces.iter().zip(&keep).filter(|(_, k)| **k).map(|(s, _)| s.clone()).collect();
        scene.edge_overrides = self.edge_overrides.iter().zip(&keep).filter(|(_, k)| **k).map(|(e, _)| *e).collect();
        scene.source = format!("{} without mirrors", self.source);
        scene
    }

    /// The same scene with every length multiplied by `factor` (geometry, camera, edge
    /// lengths); radiance is unchanged. Precondition: `factor` is positive and finite.
    pub fn scaled(&self, factor: f64) -> Scene {
        let mut scene = self.clone();
        for s in &mut scene.surfaces {
            s.corners.iter_mut().for_each(|c| *c *= factor);
            s.area *= factor * factor;
        }
        scene.camera.eye *= factor;
        scene.camera.target *= factor;
        scene.edge_overrides.iter_mut().flatten().for_each(|e| *e *= factor);
        if let Some(toml::Value::Table(meshing)) = scene.settings.get_mut(MeshingSettings::SECTION) {
            for key in ["max_edge", "mirror_max_edge"] {
                let edge = meshing.get(key).and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)));
                if let Some(edge) = edge {
                    meshing.insert(key.into(), toml::Value::Float(edge * factor));
                }
            }
        }
        scene.source = format!("{} scaled by {factor:e}", self.source);
        scene
    }

    /// The scene file's name and its table `name`, when it has one (for `espelho_settings::resolve`).
    pub fn section(&self, name: &str) -> Option<(&str, &toml::Table)> {
        self.settings.get(name).and_then(|v| v.as_table()).map(|t| (self.source.as_str(), t))
    }

    /// The `[meshing]` settings as the file gives them (checked on load).
    pub fn meshing(&self) -> MeshingSettings {
        self.section(MeshingSettings::SECTION)
            .and_then(|(_, t)| MeshingSettings::deserialize(toml::Value::Table(t.clone())).ok())
            .unwrap_or_default()
    }

    /// Whether any surface is a mirror.
    pub fn has_mirrors(&self) -> bool {
        self.surfaces.iter().any(|s| self.material_of(s).kind == MaterialKind::Mirror)
    }

    /// The material of a surface.
    pub fn material_of(&self, surface: &Surface) -> &Material {
        &self.materials[surface.material as usize]
    }

    /// Axis-aligned bounds of all surfaces: (min, max).
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in self.surfaces.iter().flat_map(|s| s.corners.iter()) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (lo, hi)
    }
}

fn toml_error(path: &Path, e: impl std::fmt::Display) -> SceneError {
    SceneError::Toml { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() }
}

fn load_from(source: &dyn Source, toml_path: &Path, name: String) -> Result<Scene, SceneError> {
    let text = source.read(toml_path)?;
    let file: config::SceneFile = toml::from_str(&text).map_err(|e| toml_error(toml_path, e))?;
    let camera = check_camera(toml_path, &file.camera)?;
    // The mesher's section is checked here (its `edges` name the mesh's objects); the
    // other stages check theirs when they resolve them.
    let meshing = match &file.meshing {
        Some(table) => resolve(&MeshingSettings::default(), &|_| false, Some((&name, table))).map_err(|e| match e {
            SettingError::File { message, .. } | SettingError::Flag { message, .. } => {
                SceneError::invalid(toml_path, message)
            }
        })?,
        None => MeshingSettings::default(),
    };
    let mut settings = toml::Table::new();
    for (section, table) in
        [("image", &file.image), ("meshing", &file.meshing), ("solver", &file.solver), ("render", &file.render)]
    {
        if let Some(table) = table {
            settings.insert(section.to_string(), toml::Value::Table(table.clone()));
        }
    }

    let base = toml_path.parent().unwrap_or(Path::new(""));
    let obj_path = base.join(&file.mesh);
    let obj = obj::parse_obj(&obj_path, &source.read(&obj_path)?)?;
    let mut warnings = Vec::new();
    warn_skipped(&obj_path, &obj.skipped, &mut warnings);

    // Materials from every mtllib, names unique across them.
    let mut materials: Vec<Material> = Vec::new();
    let mut by_name: HashMap<String, u32> = HashMap::new();
    // (material, its MTL file, the map's file name, its line)
    let mut texture_maps: Vec<(usize, PathBuf, String, usize)> = Vec::new();
    let obj_dir = obj_path.parent().unwrap_or(Path::new(""));
    for (lib, line) in &obj.material_libraries {
        let mtl_path: PathBuf = obj_dir.join(lib);
        let text = source.read(&mtl_path).map_err(|e| match e {
            SceneError::Io { path, source } => {
                SceneError::line(&obj_path, *line, format!("mtllib {}: {source}", path.display()))
            }
            other => other,
        })?;
        let (mtl, skipped) = obj::parse_mtl(&mtl_path, &text)?;
        warn_skipped(&mtl_path, &skipped, &mut warnings);
        let mut unsupported: Vec<(u32, String, usize)> = Vec::new();
        for m in mtl {
            for (key, first, again) in &m.repeated {
                warnings.push(format!(
                    "{}:{again}: material `{}`: {key} is given again (first at line {first}); the first is used",
                    mtl_path.display(),
                    m.name
                ));
            }
            let material = check_material(&mtl_path, &m, &mut warnings)?;
            if let Some(illum) = m.illum.filter(|i| !matches!(i, 0 | 1 | 3 | 5)) {
                unsupported.push((illum, m.name.clone(), m.line_of("illum")));
            }
            if by_name.contains_key(&material.name) {
                return Err(SceneError::line(
                    &mtl_path,
                    m.line,
                    format!("material `{}` is defined in two material libraries", m.name),
                ));
            }
            by_name.insert(material.name.clone(), materials.len() as u32);
            if let Some(name) = &m.map_kd {
                texture_maps.push((materials.len(), mtl_path.clone(), name.clone(), m.line_of("map_Kd")));
            }
            materials.push(material);
        }
        warn_unsupported_illum(&mtl_path, &mut unsupported, &mut warnings);
    }

    if let Some(overrides) = &file.materials {
        for (name, change) in overrides {
            let Some(&index) = by_name.get(name) else {
                let mut known: Vec<&str> = by_name.keys().map(String::as_str).collect();
                known.sort_unstable();
                let shown = known.iter().take(8).map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ");
                let more = if known.len() > 8 { format!(" and {} more", known.len() - 8) } else { String::new() };
                return Err(SceneError::invalid(
                    toml_path,
                    format!("materials.{name}: no material of that name in the mesh's MTL files (they define {shown}{more})"),
                ));
            };
            override_material(toml_path, name, change, &mut materials[index as usize])?;
        }
    }

    // Texture maps, after the overrides (a reflectance given there is the new Kd the
    // map multiplies): read, decoded, and their mean folded into the reflectance. A
    // name that matches its file only up to case is found, with one warning for all.
    let mut case_differs = Vec::new();
    let mtl_shown = texture_maps.first().map(|(_, path, _, _)| path.display().to_string());
    for (index, mtl_path, name, line) in texture_maps {
        let material = &mut materials[index];
        let mut file = mtl_path.parent().unwrap_or(Path::new("")).join(&name);
        let mut bytes = source.read_bytes(&file);
        if let (Err(e), Some(other)) = (&bytes, source.same_name_but_case(&file)) {
            if e.kind() == std::io::ErrorKind::NotFound {
                case_differs.push(format!(
                    "`{name}` as `{}` (line {line})",
                    other.file_name().unwrap_or_default().to_string_lossy()
                ));
                bytes = source.read_bytes(&other);
                file = other;
            }
        }
        let decoded = bytes.map_err(|e| e.to_string()).and_then(|bytes| texture::Texture::decode(&file, &bytes));
        match decoded {
            Ok(t) if material.kind == MaterialKind::Diffuse => {
                material.reflectance = [0, 1, 2].map(|c| material.reflectance[c] * t.mean[c]);
                material.texture = Some(std::sync::Arc::new(t));
            }
            Ok(_) => warnings.push(format!(
                "{}:{line}: material `{}`: map_Kd on a mirror is not used (a mirror reflects Ks)",
                mtl_path.display(),
                material.name
            )),
            Err(e) => warnings.push(format!(
                "{}:{line}: material `{}`: map_Kd `{name}` cannot be read ({e}); its constant Kd is used",
                mtl_path.display(),
                material.name
            )),
        }
    }
    if let (Some(mtl), false) = (mtl_shown, case_differs.is_empty()) {
        warnings.push(format!(
            "{mtl}: {} texture file names differ from the files beside it only in case, and the files were used: {}{}",
            case_differs.len(),
            case_differs[..case_differs.len().min(3)].join(", "),
            if case_differs.len() > 3 { ", …" } else { "" }
        ));
    }

    // Positions welded at the scene's scale, then each face over the welded vertices.
    let (lo, hi) =
        obj.positions.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let diagonal = if obj.positions.is_empty() { 0.0 } else { (hi - lo).length() };
    let faces: Vec<&[usize]> = obj.faces.iter().map(|f| f.indices.as_slice()).collect();
    let limits = join::weld_limits(&obj.positions, &faces);
    let (welded_of, vertices) = join::weld(&obj.positions, join::WELD_TOLERANCE * diagonal, &limits);
    let mut facets = Vec::new();
    let mut notes = FaceNotes::default();
    for face in &obj.faces {
        let material = *by_name.get(&face.material).ok_or_else(|| {
            SceneError::line(
                &obj_path,
                face.line,
                format!("usemtl `{}`: no such material in the mtllib files", face.material),
            )
        })?;
        let given: Option<Vec<DVec3>> = (face.normal_indices.len() == face.indices.len())
            .then(|| face.normal_indices.iter().map(|&n| obj.normals[n].normalize_or_zero()).collect::<Vec<_>>())
            .filter(|n| n.iter().all(|n| *n != DVec3::ZERO));
        // Texture coordinates matter only where a texture was read.
        let uv: Option<Vec<[f64; 2]>> = (materials[material as usize].texture.is_some()
            && face.texcoord_indices.len() == face.indices.len())
        .then(|| face.texcoord_indices.iter().map(|&t| obj.texcoords[t]).collect());
        let mut corners: Vec<Corner> = face
            .indices
            .iter()
            .enumerate()
            .map(|(k, &i)| Corner {
                vertex: welded_of[i],
                normal: given.as_ref().map(|g| g[k]),
                texcoord: uv.as_ref().map(|t| t[k]),
            })
            .collect();
        // Corners that weld into their neighbour (duplicate `v` lines, or closer than
        // the weld tolerance): one corner.
        let before = corners.len();
        corners.dedup_by_key(|c| c.vertex);
        if corners.len() > 1 && corners.first().map(|c| c.vertex) == corners.last().map(|c| c.vertex) {
            corners.pop();
        }
        if corners.len() < before {
            notes.merged_corners.push(face.line);
        }
        let facets_before = facets.len();
        add_face(face, material, &corners, &vertices, &mut facets, &mut notes);
        // Vertex normals that point against the winding: the winding decides the front.
        if let (Some(given), Some(first)) = (&given, facets.get(facets_before)) {
            if given.iter().sum::<DVec3>().dot(first.normal) < 0.0 {
                notes.normals_against_winding.push(face.line);
                facets[facets_before..].iter_mut().for_each(|f| f.given_normals = None);
            }
        }
    }
    notes.into_warnings(&obj_path, &mut warnings);
    let crease_cosine = meshing.crease_angle().to_radians().cos();
    let (surfaces, mut joined) = join::join(&vertices, &facets, &materials, crease_cosine);
    joined.positions = obj.positions.len();
    if surfaces.is_empty() {
        return Err(SceneError::invalid(&obj_path, "the mesh has no faces with area"));
    }
    let has_emitter = surfaces.iter().any(|s: &Surface| materials[s.material as usize].is_emitter());
    if !has_emitter {
        return Err(SceneError::invalid(&obj_path, "the scene has no emitter (no face uses a material with Ke > 0)"));
    }
    let edge_overrides = edge_overrides(toml_path, &meshing, &materials, &surfaces)?;
    Ok(Scene { source: name, materials, surfaces, camera, settings, edge_overrides, warnings, joined })
}

/// What the faces of one OBJ file gave warnings for, by kind: the lines of the faces.
#[derive(Debug, Default)]
struct FaceNotes {
    degenerate: Vec<usize>,
    non_planar: Vec<usize>,
    self_crossing: Vec<usize>,
    merged_corners: Vec<usize>,
    normals_against_winding: Vec<usize>,
}

impl FaceNotes {
    /// The warnings: one per face where a kind has a few, one for the kind where it
    /// has many (a real mesh can have hundreds of non-planar faces).
    fn into_warnings(self, path: &Path, warnings: &mut Vec<String>) {
        const EACH: usize = 3;
        for (lines, what) in [
            (self.degenerate, "degenerate face (zero area) dropped"),
            (self.non_planar, "non-planar face split into triangles (joined again where the crease angle allows)"),
            (
                self.self_crossing,
                "the face crosses itself (a bow-tie): split into the fan of triangles from its first corner, as Mitsuba 3 splits it",
            ),
            (self.merged_corners, "corners of the face that coincide with a neighbour (duplicate vertices) were merged"),
            (
                self.normals_against_winding,
                "the face's vertex normals (vn) point against its winding; the winding decides the front (and the side Ke emits from)",
            ),
        ] {
            if lines.len() <= EACH {
                warnings.extend(lines.iter().map(|line| format!("{}:{line}: {what}", path.display())));
            } else {
                let first: Vec<String> = lines.iter().take(EACH).map(|l| l.to_string()).collect();
                warnings.push(format!(
                    "{}:{}: {what} (and {} more faces like it, lines {}, …)",
                    path.display(),
                    lines[0],
                    lines.len() - 1,
                    first.join(", ")
                ));
            }
        }
    }
}

/// One corner of an OBJ face: its welded vertex, and the file's normal and texture
/// coordinates where it gave them (and they are used).
#[derive(Debug, Clone, Copy)]
struct Corner {
    vertex: u32,
    normal: Option<DVec3>,
    texcoord: Option<[f64; 2]>,
}

/// Adds one OBJ face (its welded corners, with the file's normals where it gave them)
/// as one facet, or as one facet per triangle when it is not planar or its edges cross
/// (then as a fan from its first corner, with a warning).
fn add_face(
    face: &obj::ObjFace,
    material: u32,
    corners: &[Corner],
    vertices: &[DVec3],
    facets: &mut Vec<join::Facet>,
    notes: &mut FaceNotes,
) {
    let points: Vec<DVec3> = corners.iter().map(|c| vertices[c.vertex as usize]).collect();
    let size = polygon::diameter(&points);
    let newell = if points.len() >= 3 { polygon::newell_normal(&points) } else { DVec3::ZERO };
    // A face whose area is below rounding of its own size is degenerate.
    if newell.length() <= 1e-12 * size * size || size == 0.0 {
        notes.degenerate.push(face.line);
        return;
    }
    let normal = newell.normalize();
    let area = newell.length() / 2.0;
    let facet = |ids: Vec<usize>, triangles: Vec<[usize; 3]>, normal: DVec3, area: f64| join::Facet {
        ids: ids.iter().map(|&k| corners[k].vertex).collect(),
        given_normals: ids.iter().map(|&k| corners[k].normal).collect(),
        texcoords: ids.iter().map(|&k| corners[k].texcoord).collect(),
        triangles,
        normal,
        area,
        material,
        object: face.object.clone(),
        line: face.line,
        smoothing: face.smoothing,
    };
    let planar = polygon::is_planar(&points, normal);
    let triangles = if points.len() == 3 {
        vec![[0, 1, 2]]
    } else if points.len() == 4 && !planar {
        // A non-planar quad is cut along its shorter diagonal.
        if points[0].distance(points[2]) <= points[1].distance(points[3]) {
            vec![[0, 1, 2], [0, 2, 3]]
        } else {
            vec![[0, 1, 3], [1, 2, 3]]
        }
    } else {
        polygon::ear_clip(&points, normal)
    };
    // The triangles must cover the face's area, once (a check, not an assumption).
    let covered: f64 = triangles
        .iter()
        .map(|t| 0.5 * (points[t[1]] - points[t[0]]).cross(points[t[2]] - points[t[0]]).dot(normal).abs())
        .sum();
    if (covered - area).abs() > 1e-9 * area.max(size * size * 1e-3) {
        // A face whose edges cross (a bow-tie quad) has no inside to cut into ears:
        // it becomes the fan of triangles from its first corner, each facing as its
        // own corners wind, as Mitsuba 3's OBJ loader splits every face.
        notes.self_crossing.push(face.line);
        return add_triangles(&points, (2..points.len()).map(|k| [0, k - 1, k]), size, facets, &facet);
    }
    if planar {
        facets.push(facet((0..points.len()).collect(), triangles, normal, area));
        return;
    }
    notes.non_planar.push(face.line);
    add_triangles(&points, triangles, size, facets, &facet)
}

/// Adds each of `triangles` (corner indices into `points`) as a facet of its own, with
/// its own normal from its winding; those whose area is below rounding of the face's
/// `size` are dropped.
fn add_triangles(
    points: &[DVec3],
    triangles: impl IntoIterator<Item = [usize; 3]>,
    size: f64,
    facets: &mut Vec<join::Facet>,
    facet: &dyn Fn(Vec<usize>, Vec<[usize; 3]>, DVec3, f64) -> join::Facet,
) {
    for t in triangles {
        let n = (points[t[1]] - points[t[0]]).cross(points[t[2]] - points[t[0]]);
        if n.length() <= 1e-12 * size * size {
            continue;
        }
        facets.push(facet(t.to_vec(), vec![[0, 1, 2]], n.normalize(), n.length() / 2.0));
    }
}

/// Resolves `[meshing.edges]`: each key names an OBJ object (or group) or a
/// material; an object's length wins over its material's.
fn edge_overrides(
    path: &Path,
    meshing: &MeshingSettings,
    materials: &[Material],
    surfaces: &[Surface],
) -> Result<Vec<Option<f64>>, SceneError> {
    let mut overrides = vec![None; surfaces.len()];
    let Some(edges) = &meshing.edges else { return Ok(overrides) };
    for (name, &edge) in edges {
        if !(edge.is_finite() && edge > 0.0) {
            return Err(SceneError::invalid(
                path,
                format!("meshing.edges.{name}: expected a positive finite length, found {edge}"),
            ));
        }
        if !surfaces.iter().any(|s| s.object == *name || materials[s.material as usize].name == *name) {
            return Err(SceneError::invalid(
                path,
                format!("meshing.edges.{name}: no object or material of the mesh is called `{name}`"),
            ));
        }
    }
    for by_object in [false, true] {
        for (name, &edge) in edges {
            for (i, s) in surfaces.iter().enumerate() {
                let matches = if by_object { s.object == *name } else { materials[s.material as usize].name == *name };
                if matches {
                    overrides[i] = Some(edge);
                }
            }
        }
    }
    Ok(overrides)
}

/// One warning per kind of statement a file holds and the renderer does not use.
fn warn_skipped(path: &Path, skipped: &[obj::Skipped], warnings: &mut Vec<String>) {
    for s in skipped {
        let times = if s.count == 1 { String::new() } else { format!(" ({} statements)", s.count) };
        warnings.push(format!(
            "{}:{}: `{}` skipped{times}: {}",
            path.display(),
            s.first_line,
            s.keyword,
            obj::describe_skipped(&s.keyword)
        ));
    }
}

/// One warning per MTL illumination model that espelho does not render as written,
/// naming its materials (the first few) and how they are rendered instead.
fn warn_unsupported_illum(path: &Path, found: &mut [(u32, String, usize)], warnings: &mut Vec<String>) {
    found.sort_by_key(|f| (f.0, f.2));
    for chunk in found.chunk_by(|a, b| a.0 == b.0) {
        let illum = chunk[0].0;
        let what = match illum {
            2 => "highlights",
            4 | 6 | 7 | 9 => "glass and refraction",
            8 => "reflection without ray tracing",
            10 => "shadows cast onto invisible surfaces",
            _ => "an illumination model outside 0..10",
        };
        let named: Vec<String> =
            chunk.iter().take(4).map(|(_, name, line)| format!("`{name}` (line {line})")).collect();
        let more = if chunk.len() > 4 { format!(" and {} more", chunk.len() - 4) } else { String::new() };
        warnings.push(format!(
            "{}: illum {illum} ({what}) is not supported: {}{more} rendered as Lambertian with their Kd (specular and transparent parts ignored)",
            path.display(),
            named.join(", ")
        ));
    }
}

fn check_material(path: &Path, m: &obj::MtlMaterial, warnings: &mut Vec<String>) -> Result<Material, SceneError> {
    let at = |key: &str, msg: String| SceneError::line(path, m.line_of(key), format!("material `{}`: {msg}", m.name));
    let mirror = matches!(m.illum, Some(3) | Some(5));
    let emitted = m.ke.unwrap_or([0.0; 3]);
    if emitted.iter().any(|&l| l < 0.0) {
        return Err(at("Ke", format!("Ke {emitted:?} is negative; emitted radiance must be >= 0")));
    }
    if mirror {
        let ks =
            m.ks.ok_or_else(|| at("illum", format!("illum {} makes a mirror, which needs Ks", m.illum.unwrap_or(0))))?;
        if ks.iter().any(|&r| !(0.0..=1.0).contains(&r)) {
            return Err(at("Ks", format!("mirror Ks {ks:?} is outside [0, 1]")));
        }
        if emitted.iter().any(|&l| l > 0.0) {
            return Err(at("Ke", "a mirror (illum 3 or 5) cannot emit (Ke > 0)".into()));
        }
        return Ok(Material {
            name: m.name.clone(),
            kind: MaterialKind::Mirror,
            reflectance: ks,
            emitted_radiance: [0.0; 3],
            texture: None,
        });
    }
    let kd = m.kd.ok_or_else(|| at("Kd", "Kd (diffuse reflectance) is missing".into()))?;
    if kd.iter().any(|&r| !(0.0..=1.0).contains(&r)) {
        return Err(at("Kd", format!("Kd {kd:?} is outside [0, 1]")));
    }
    if kd.contains(&1.0) {
        warnings.push(format!(
            "{}:{}: material `{}`: Kd {kd:?} reflects all the light it receives; in a closed scene the first pass then never reaches its residual and stops at its budget",
            path.display(),
            m.line_of("Kd"),
            m.name
        ));
    }
    Ok(Material {
        name: m.name.clone(),
        kind: MaterialKind::Diffuse,
        reflectance: kd,
        emitted_radiance: emitted,
        texture: None,
    })
}

/// Applies `[materials.NAME]` of scene file `path` to `material`, checked as MTL values are.
fn override_material(
    path: &Path,
    name: &str,
    change: &config::MaterialOverride,
    material: &mut Material,
) -> Result<(), SceneError> {
    let bad = |key: &str, msg: String| SceneError::invalid(path, format!("materials.{name}.{key}: {msg}"));
    let finite = |v: [f64; 3]| v.iter().all(|x| x.is_finite());
    let was_mirror = material.kind == MaterialKind::Mirror;
    if let Some(mirror) = change.mirror {
        material.kind = if mirror { MaterialKind::Mirror } else { MaterialKind::Diffuse };
    }
    let is_mirror = material.kind == MaterialKind::Mirror;
    match change.reflectance {
        Some(rho) if !finite(rho) || rho.iter().any(|r| !(0.0..=1.0).contains(r)) => {
            return Err(bad("reflectance", format!("expected three numbers in [0, 1], found {rho:?}")));
        }
        Some(rho) => material.reflectance = rho,
        // Kd is not a mirror's reflectance, nor Ks a diffuse one.
        None if is_mirror != was_mirror => {
            let what = if is_mirror {
                "a material made a mirror needs `reflectance` (its ρ_s)"
            } else {
                "a mirror made Lambertian needs `reflectance` (its Kd)"
            };
            return Err(bad("mirror", what.into()));
        }
        None => {}
    }
    if let Some(l) = change.emission {
        if !finite(l) || l.iter().any(|&x| x < 0.0) {
            return Err(bad("emission", format!("expected three finite numbers >= 0, found {l:?}")));
        }
        material.emitted_radiance = l;
    }
    if is_mirror && material.is_emitter() {
        return Err(bad(
            "emission",
            "a mirror cannot emit (set `emission = [0, 0, 0]` to make an emitter a mirror)".into(),
        ));
    }
    Ok(())
}

fn check_camera(path: &Path, c: &config::CameraFile) -> Result<Camera, SceneError> {
    let bad = |key: &str, msg: &str| SceneError::invalid(path, format!("camera.{key}: {msg}"));
    for (key, v) in [("eye", c.eye), ("target", c.target), ("up", c.up)] {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(bad(key, "expected three finite numbers"));
        }
    }
    let (eye, target, up) = (DVec3::from(c.eye), DVec3::from(c.target), DVec3::from(c.up));
    let forward = target - eye;
    if forward.length() == 0.0 {
        return Err(bad("target", "must differ from camera.eye"));
    }
    if up.length() == 0.0 || forward.normalize().cross(up.normalize()).length() < 1e-6 {
        return Err(bad("up", "must be non-zero and not parallel to the view direction"));
    }
    if !(c.fov_y > 0.0 && c.fov_y < 180.0) {
        return Err(bad("fov_y", &format!("expected degrees in (0, 180), found {}", c.fov_y)));
    }
    Ok(Camera { eye, target, up, fov_y_degrees: c.fov_y })
}
