//! A line-oriented reader for the OBJ and MTL subset a radiosity scene needs.
//!
//! Written here rather than taken from `tobj` because every error must name its
//! line (tobj's `LoadError` carries no location), and because values must be
//! checked as they are read (NaN, Inf, repeated indices). See ARCHITECTURE.md.

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use crate::SceneError;

/// One polygon of an OBJ file, as written (indices resolved to 0-based positions).
#[derive(Debug, Clone)]
pub struct ObjFace {
    /// 0-based indices into [`ObjData::positions`], at least three, none repeated.
    pub indices: Vec<usize>,
    /// 0-based indices into [`ObjData::normals`] where the face gave them (`v//vn`, `v/vt/vn`).
    pub normal_indices: Vec<usize>,
    /// 0-based indices into [`ObjData::texcoords`] where the face gave them (`v/vt`, `v/vt/vn`).
    pub texcoord_indices: Vec<usize>,
    /// The material named by the last `usemtl` before this face.
    pub material: String,
    /// The object or group name in force (`o` or `g`), for messages.
    pub object: String,
    /// The smoothing group in force (`s`).
    pub smoothing: Smoothing,
    /// 1-based line of the `f` statement.
    pub line: usize,
}

/// The OBJ smoothing group a face is in (`s N`, `s off`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Smoothing {
    /// No `s` statement before the face: the crease angle decides.
    #[default]
    Unspecified,
    /// `s off` or `s 0`: the face is shaded flat.
    Off,
    /// `s N`: smooth with faces of the same group, where the crease angle allows.
    Group(u32),
}

/// What an OBJ file holds that the renderer uses.
#[derive(Debug, Clone, Default)]
pub struct ObjData {
    pub positions: Vec<DVec3>,
    /// `vn` normals: the shading normals of smooth surfaces, and a check of each face's winding.
    pub normals: Vec<DVec3>,
    /// `vt` texture coordinates (u, v), for `map_Kd`.
    pub texcoords: Vec<[f64; 2]>,
    pub faces: Vec<ObjFace>,
    /// `mtllib` file names with the line that names them.
    pub material_libraries: Vec<(String, usize)>,
    /// Statements read and not used, one entry per keyword in order of first use.
    pub skipped: Vec<Skipped>,
}

/// A kind of statement a file holds that the renderer does not use (a warning, once per kind).
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    pub keyword: String,
    /// 1-based line of its first use, and how many there are.
    pub first_line: usize,
    pub count: usize,
}

/// Records one more `keyword` at `line` in `skipped`.
fn skip(skipped: &mut Vec<Skipped>, keyword: &str, line: usize) {
    match skipped.iter_mut().find(|s| s.keyword == keyword) {
        Some(s) => s.count += 1,
        None => skipped.push(Skipped { keyword: keyword.to_string(), first_line: line, count: 1 }),
    }
}

/// Why an unused OBJ or MTL statement is skipped, for its warning.
pub fn describe_skipped(keyword: &str) -> &'static str {
    match keyword {
        "vp" => "parameter-space vertices are not used",
        "l" => "lines have no area",
        "p" => "points have no area",
        "mg" => "merging groups are not used",
        "cstype" | "deg" | "bmat" | "step" | "curv" | "curv2" | "surf" | "parm" | "trim" | "hole" | "scrv" | "sp"
        | "end" | "con" => "free-form curves and surfaces are not supported",
        k if k.starts_with("map_") || matches!(k, "bump" | "disp" | "decal" | "refl" | "norm") => {
            "only diffuse texture maps (map_Kd) are used"
        }
        _ => "display and rendering attributes are not used",
    }
}

/// One `newmtl` block of an MTL file.
#[derive(Debug, Clone, Default)]
pub struct MtlMaterial {
    pub name: String,
    /// 1-based line of `newmtl`.
    pub line: usize,
    pub kd: Option<[f64; 3]>,
    pub ks: Option<[f64; 3]>,
    pub ke: Option<[f64; 3]>,
    pub illum: Option<u32>,
    /// The `map_Kd` texture's file name, as written (relative to the MTL file).
    pub map_kd: Option<String>,
    /// 1-based line of each of the statements above that was given, for messages.
    pub lines: HashMap<&'static str, usize>,
    /// Statements given again in this material: (keyword, first line, line again); the first is kept.
    pub repeated: Vec<(&'static str, usize, usize)>,
}

impl MtlMaterial {
    /// The line of statement `key` (`"Kd"`, `"Ks"`, `"Ke"`, `"illum"`), or of `newmtl` when it was not given.
    pub fn line_of(&self, key: &str) -> usize {
        self.lines.get(key).copied().unwrap_or(self.line)
    }
}

/// OBJ statements that are valid but carry nothing a Lambertian/mirror radiosity
/// scene uses: skipped, with one warning per kind.
const OBJ_IGNORED: &[&str] = &[
    "vp",
    "l",
    "p",
    "mg",
    "lod",
    "bevel",
    "c_interp",
    "d_interp",
    "shadow_obj",
    "trace_obj",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
];
/// Texture coordinates: unused, and said nothing of (a texture map is what a user
/// hears about, from the MTL file).
const OBJ_SILENT: &[&str] = &[];
/// MTL statements that are valid but carry nothing the renderer uses.
const MTL_IGNORED: &[&str] = &[
    "Ka",
    "Ns",
    "Ni",
    "d",
    "Tr",
    "Tf",
    "sharpness",
    "Pr",
    "Pm",
    "Ps",
    "Pc",
    "Pcr",
    "aniso",
    "anisor",
    "map_Ka",
    "map_Ks",
    "map_Ke",
    "map_Ns",
    "map_d",
    "map_Bump",
    "map_bump",
    "bump",
    "disp",
    "decal",
    "refl",
    "norm",
];
/// The texture maps among [`MTL_IGNORED`] (every map but `map_Kd`): skipped with a warning.
const MTL_TEXTURES: &[&str] =
    &["map_Ka", "map_Ks", "map_Ke", "map_Ns", "map_d", "map_Bump", "map_bump", "bump", "disp", "decal", "refl", "norm"];

fn parse_f64(path: &Path, line: usize, what: &str, word: Option<&str>) -> Result<f64, SceneError> {
    let word = word.ok_or_else(|| SceneError::line(path, line, format!("{what}: missing number")))?;
    let value: f64 =
        word.parse().map_err(|_| SceneError::line(path, line, format!("{what}: expected a number, found `{word}`")))?;
    if !value.is_finite() {
        return Err(SceneError::line(path, line, format!("{what}: expected a finite number, found `{word}`")));
    }
    Ok(value)
}

fn parse_f64x3<'a>(
    path: &Path,
    line: usize,
    what: &str,
    words: &mut impl Iterator<Item = &'a str>,
) -> Result<[f64; 3], SceneError> {
    let mut v = [0.0; 3];
    for slot in &mut v {
        *slot = parse_f64(path, line, what, words.next())?;
    }
    Ok(v)
}

/// The statements of an OBJ or MTL text: (1-based line, keyword, remaining words),
/// comments and blank lines skipped.
fn statements(text: &str) -> impl Iterator<Item = (usize, &str, std::str::SplitWhitespace<'_>)> {
    text.lines().enumerate().filter_map(|(number, raw)| {
        let mut words = raw.split('#').next().unwrap_or("").split_whitespace();
        words.next().map(|keyword| (number + 1, keyword, words))
    })
}

/// A 1-based (or negative, relative) OBJ index `text` from face word `word`, resolved
/// against the `count` `what`s (vertices, normals) read so far, as a 0-based index.
fn resolve_index(
    path: &Path,
    line: usize,
    word: &str,
    text: &str,
    count: usize,
    what: &str,
) -> Result<usize, SceneError> {
    let index: i64 = text
        .parse()
        .map_err(|_| SceneError::line(path, line, format!("face: expected a {what} index, found `{word}`")))?;
    let count = count as i64;
    let resolved = if index > 0 { index - 1 } else { count + index };
    if index == 0 || resolved < 0 || resolved >= count {
        let plural = match what {
            "vertex" => "vertices",
            "normal" => "normals",
            _ => "texture coordinates",
        };
        return Err(SceneError::line(
            path,
            line,
            format!("face: {what} index {index} is out of range (the file has {count} {plural} so far)"),
        ));
    }
    Ok(resolved as usize)
}

/// Parses the text of an OBJ file; `path` is used in messages only.
pub fn parse_obj(path: &Path, text: &str) -> Result<ObjData, SceneError> {
    let mut data = ObjData::default();
    let mut material = String::new();
    let mut object = String::from("(unnamed)");
    let mut smoothing = Smoothing::Unspecified;
    for (line, keyword, mut words) in statements(text) {
        match keyword {
            "v" => {
                let p = parse_f64x3(path, line, "vertex position", &mut words)?;
                // An optional fourth (w) coordinate is allowed by the format; it must be 1 for a plain point.
                if let Some(w) = words.next() {
                    let w = parse_f64(path, line, "vertex w", Some(w))?;
                    if w != 1.0 {
                        return Err(SceneError::line(
                            path,
                            line,
                            format!("vertex w must be 1 (rational vertices are not supported), found {w}"),
                        ));
                    }
                }
                data.positions.push(DVec3::from_array(p));
            }
            "vn" => {
                let n = parse_f64x3(path, line, "vertex normal", &mut words)?;
                data.normals.push(DVec3::from_array(n));
            }
            "vt" => {
                // u, and v when given (a third coordinate, w, is allowed and unused).
                let u = parse_f64(path, line, "texture coordinate u", words.next())?;
                let v = match words.next() {
                    Some(w) => parse_f64(path, line, "texture coordinate v", Some(w))?,
                    None => 0.0,
                };
                data.texcoords.push([u, v]);
            }
            "f" => {
                let mut indices = Vec::new();
                let mut normal_indices = Vec::new();
                let mut texcoord_indices = Vec::new();
                for word in words.by_ref() {
                    if let Some(n) = word.split('/').nth(2).filter(|n| !n.is_empty()) {
                        normal_indices.push(resolve_index(path, line, word, n, data.normals.len(), "normal")?);
                    }
                    if let Some(t) = word.split('/').nth(1).filter(|t| !t.is_empty()) {
                        texcoord_indices.push(resolve_index(
                            path,
                            line,
                            word,
                            t,
                            data.texcoords.len(),
                            "texture coordinate",
                        )?);
                    }
                    let first = word.split('/').next().unwrap_or("");
                    let resolved = resolve_index(path, line, word, first, data.positions.len(), "vertex")?;
                    // A vertex may come back later in the face (the bridge of a keyhole
                    // face, walked both ways), but not next to itself.
                    if indices.last() == Some(&resolved) {
                        return Err(SceneError::line(path, line, format!("face: vertex {} is repeated", resolved + 1)));
                    }
                    indices.push(resolved);
                }
                if indices.len() > 1 && indices.first() == indices.last() {
                    let v = indices[0] + 1;
                    return Err(SceneError::line(path, line, format!("face: vertex {v} is repeated (first and last)")));
                }
                if indices.len() < 3 {
                    return Err(SceneError::line(
                        path,
                        line,
                        format!("face: needs at least 3 vertices, found {}", indices.len()),
                    ));
                }
                if material.is_empty() {
                    return Err(SceneError::line(
                        path,
                        line,
                        "face: no material in force (add `usemtl NAME` before it)",
                    ));
                }
                data.faces.push(ObjFace {
                    indices,
                    normal_indices,
                    texcoord_indices,
                    material: material.clone(),
                    object: object.clone(),
                    smoothing,
                    line,
                });
            }
            "usemtl" => {
                material = words.collect::<Vec<_>>().join(" ");
                if material.is_empty() {
                    return Err(SceneError::line(path, line, "usemtl: missing material name"));
                }
            }
            "mtllib" => {
                let name = words.collect::<Vec<_>>().join(" ");
                if name.is_empty() {
                    return Err(SceneError::line(path, line, "mtllib: missing file name"));
                }
                data.material_libraries.push((name, line));
            }
            "o" | "g" => {
                let name = words.collect::<Vec<_>>().join(" ");
                object = if name.is_empty() { String::from("(unnamed)") } else { name };
            }
            "s" => {
                smoothing = match words.next() {
                    Some("off" | "0") | None => Smoothing::Off,
                    Some(n) => Smoothing::Group(n.parse().map_err(|_| {
                        SceneError::line(
                            path,
                            line,
                            format!("s: expected a smoothing group number or `off`, found `{}`", truncate(n)),
                        )
                    })?),
                };
            }
            k if OBJ_IGNORED.contains(&k) => {
                if !OBJ_SILENT.contains(&k) {
                    skip(&mut data.skipped, k, line);
                }
            }
            other => {
                return Err(SceneError::line(path, line, format!("unknown OBJ statement `{}`", truncate(other))));
            }
        }
    }
    Ok(data)
}

/// Parses the text of an MTL file; `path` is used in messages only.
pub fn parse_mtl(path: &Path, text: &str) -> Result<(Vec<MtlMaterial>, Vec<Skipped>), SceneError> {
    let mut materials: Vec<MtlMaterial> = Vec::new();
    let mut skipped = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for (line, keyword, mut words) in statements(text) {
        if keyword == "newmtl" {
            let name = words.collect::<Vec<_>>().join(" ");
            if name.is_empty() {
                return Err(SceneError::line(path, line, "newmtl: missing material name"));
            }
            if let Some(previous) = seen.insert(name.clone(), line) {
                return Err(SceneError::line(
                    path,
                    line,
                    format!("material `{name}` is defined again (first at line {previous})"),
                ));
            }
            materials.push(MtlMaterial { name, line, ..Default::default() });
            continue;
        }
        if MTL_IGNORED.contains(&keyword) {
            if MTL_TEXTURES.contains(&keyword) {
                skip(&mut skipped, keyword, line);
            }
            continue;
        }
        let Some(current) = materials.last_mut() else {
            return Err(SceneError::line(path, line, format!("`{}` before any `newmtl`", truncate(keyword))));
        };
        if keyword == "map_Kd" {
            // Options (`-s 1 1 1`, `-o …`, `-clamp on`, …) come before the file name, which is last.
            let words: Vec<&str> = words.collect();
            let Some(name) = words.last().filter(|w| !w.starts_with('-')) else {
                return Err(SceneError::line(path, line, "map_Kd: missing texture file name"));
            };
            if let Some(&first) = current.lines.get("map_Kd") {
                current.repeated.push(("map_Kd", first, line));
            } else {
                current.lines.insert("map_Kd", line);
                current.map_kd = Some(name.to_string());
            }
            continue;
        }
        if let Some(k) = ["Kd", "Ks", "Ke", "illum"].into_iter().find(|k| *k == keyword) {
            if let Some(&first) = current.lines.get(k) {
                // Given again: the first stands (it is checked like the first; a
                // malformed repeat is still an error).
                current.repeated.push((k, first, line));
                let mut check = MtlMaterial::default();
                match k {
                    "illum" => {
                        let word = words.next().unwrap_or("");
                        word.parse::<u32>().map_err(|_| {
                            SceneError::line(path, line, format!("illum: expected an integer 0..10, found `{word}`"))
                        })?;
                    }
                    _ => check.kd = Some(parse_f64x3(path, line, k, &mut words)?),
                }
                if let Some(extra) = words.next() {
                    return Err(SceneError::line(
                        path,
                        line,
                        format!("{k}: unexpected extra value `{}`", truncate(extra)),
                    ));
                }
                continue;
            }
            current.lines.insert(k, line);
        }
        match keyword {
            "Kd" => current.kd = Some(parse_f64x3(path, line, "Kd", &mut words)?),
            "Ks" => current.ks = Some(parse_f64x3(path, line, "Ks", &mut words)?),
            "Ke" => current.ke = Some(parse_f64x3(path, line, "Ke", &mut words)?),
            "illum" => {
                let word = words.next().unwrap_or("");
                current.illum = Some(word.parse().map_err(|_| {
                    SceneError::line(path, line, format!("illum: expected an integer 0..10, found `{word}`"))
                })?);
            }
            other => return Err(SceneError::line(path, line, format!("unknown MTL statement `{}`", truncate(other)))),
        }
        if let Some(extra) = words.next() {
            return Err(SceneError::line(
                path,
                line,
                format!("{keyword}: unexpected extra value `{}`", truncate(extra)),
            ));
        }
    }
    Ok((materials, skipped))
}

/// Shortens hostile input before it goes into a message.
fn truncate(word: &str) -> String {
    let mut s: String = word.chars().take(40).collect();
    if s.len() < word.len() {
        s.push('…');
    }
    s.escape_debug().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.obj")
    }

    #[test]
    fn negative_and_slashed_indices_resolve() {
        let d =
            parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvt 0.5 1\nusemtl m\nf -3/1/1 2//-1 3/-1\n").unwrap();
        assert_eq!(d.faces[0].indices, vec![0, 1, 2]);
        assert_eq!(d.faces[0].normal_indices, vec![0, 0]);
        assert_eq!(d.faces[0].texcoord_indices, vec![0, 0]);
        assert_eq!(d.texcoords, vec![[0.5, 1.0]]);
        assert_eq!(d.faces[0].line, 7);
        // A normal index needs its `vn`, a texture coordinate index its `vt`.
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1//1 2 3\n").unwrap_err().to_string();
        assert!(e.contains("t.obj:5: face: normal index 1 is out of range"), "{e}");
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1/2 2 3\n").unwrap_err().to_string();
        assert!(e.contains("t.obj:5: face: texture coordinate index 2 is out of range"), "{e}");
        // A keyhole face may come back to a vertex, but not repeat it next to itself.
        let d = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nusemtl m\nf 1 2 3 1 4 3\n").unwrap();
        assert_eq!(d.faces[0].indices, vec![0, 1, 2, 0, 3, 2]);
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3 1\n").unwrap_err().to_string();
        assert!(e.contains("vertex 1 is repeated (first and last)"), "{e}");
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 nan\n").unwrap_err().to_string();
        assert!(e.starts_with("t.obj:2:"), "{e}");
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 4\n").unwrap_err().to_string();
        assert!(e.starts_with("t.obj:5:") && e.contains("out of range"), "{e}");
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 2\n").unwrap_err().to_string();
        assert!(e.contains("repeated"), "{e}");
        let e = parse_mtl(Path::new("t.mtl"), "newmtl a\nKd 0.5 0.5\n").unwrap_err().to_string();
        assert!(e.starts_with("t.mtl:2:") && e.contains("Kd"), "{e}");
        // A malformed repeat is an error too.
        let e = parse_mtl(Path::new("t.mtl"), "newmtl a\nKd 0.5 0.5 0.5\nKd 1 x 1\n").unwrap_err().to_string();
        assert!(e.starts_with("t.mtl:3:") && e.contains("Kd"), "{e}");
    }

    #[test]
    fn repeats_keep_the_first_and_unused_statements_are_counted_by_kind() {
        let (m, skipped) = parse_mtl(
            Path::new("t.mtl"),
            "newmtl a\nKd 0.2 0.3 0.4\nmap_Kd wood.png\nKd 1 1 1\nmap_Kd x.png\nmap_Ks s.png\nbump b.png\n",
        )
        .unwrap();
        assert_eq!(m[0].kd, Some([0.2, 0.3, 0.4]));
        assert_eq!(m[0].map_kd.as_deref(), Some("wood.png"));
        assert_eq!(m[0].repeated, vec![("Kd", 2, 4), ("map_Kd", 3, 5)]);
        assert_eq!(
            skipped,
            vec![
                Skipped { keyword: "map_Ks".into(), first_line: 6, count: 1 },
                Skipped { keyword: "bump".into(), first_line: 7, count: 1 }
            ]
        );
        let d = parse_obj(
            p(),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nl 1 2\nl 2 3\ns 1\ns off\ncstype bspline\nusemtl m\nf 1 2 3\n",
        )
        .unwrap();
        let kinds: Vec<(&str, usize, usize)> =
            d.skipped.iter().map(|s| (s.keyword.as_str(), s.first_line, s.count)).collect();
        assert_eq!(kinds, vec![("l", 5, 2), ("cstype", 9, 1)]);
    }
}
