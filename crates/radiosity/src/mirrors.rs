//! Mirrors in the first pass (shared/method.md, "Mirrors in the first pass"):
//! energy from a diffuse shooter followed through one or more pure mirrors to a
//! diffuse receiver. Three ways, selected by [`MirrorMode`]:
//!
//! - `paper`: the seed's method as written (one centre ray per mirror patch,
//!   Eq. 10/13, deposits on the receiving patch's vertices divided by their valence);
//! - `flux`: the same rays with an energy-consistent deposit ([`flux_deposit`]);
//! - `images`: the exact method of images over planar apertures (`images.rs` module docs).
//!
//! Mirror patches never shoot and never accumulate.

use std::f64::consts::PI;

use espelho_raytrace::offset::{ray_from, SurfacePoint};
use espelho_raytrace::{Coherence, Hit, RayCaster};
use glam::DVec3;
use serde::Serialize;

use crate::{Receipts, Solver};

/// How the first pass treats light that reaches a diffuse surface by way of mirrors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MirrorMode {
    /// Mirrors only block and absorb (the classic two-pass method).
    Off,
    /// The method of Ferreira et al. exactly as stated, warts and all.
    Paper,
    /// The same single ray per mirror patch with an energy-consistent deposit.
    Flux,
    /// The exact method of images for planar mirror facets.
    Images,
}

impl MirrorMode {
    pub const ALL: [MirrorMode; 4] = [MirrorMode::Off, MirrorMode::Paper, MirrorMode::Flux, MirrorMode::Images];

    pub fn name(self) -> &'static str {
        match self {
            MirrorMode::Off => "off",
            MirrorMode::Paper => "paper",
            MirrorMode::Flux => "flux",
            MirrorMode::Images => "images",
        }
    }

    pub fn from_name(name: &str) -> Option<MirrorMode> {
        MirrorMode::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// Power carried by way of mirrors, per channel, summed over all shots (radiosity
/// times area: W when B is in W/m² and areas in m²).
///
/// Path conservation: `leaving = arrived + absorbed_by_mirrors + lost_at_depth_cap + escaped`.
/// Deposit consistency: `deposited = reflected_by_receivers`, where `deposited` is the
/// power the vertex deposits add to the solution (each vertex's gain times a third
/// of the area of its elements, which is how unshot power is gathered) and
/// `reflected_by_receivers` is Σ ρ_R × the power arriving at R. `flux` holds both by
/// construction; `paper` holds the first and breaks the second. `images` estimates at
/// the receivers, so its flows (`leaving` to `reflected_by_receivers`) come from the
/// same one-ray paths as the other modes and its `deposited` from its own estimator:
/// the two estimates of the same power, side by side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MirrorBalance {
    pub leaving: [f64; 3],
    pub arrived: [f64; 3],
    pub absorbed_by_mirrors: [f64; 3],
    pub lost_at_depth_cap: [f64; 3],
    /// Left the scene, or met the back of a surface, after a mirror.
    pub escaped: [f64; 3],
    pub reflected_by_receivers: [f64; 3],
    pub deposited: [f64; 3],
    /// Mirror paths traced (paper, flux) and how many met the depth cap.
    pub paths: u64,
    pub paths_at_depth_cap: u64,
    /// Rays cast for mirror transport.
    pub rays: u64,
}

impl MirrorBalance {
    /// `leaving − (arrived + absorbed + cap + escaped)`, relative to `leaving`, worst channel.
    pub fn path_imbalance(&self) -> f64 {
        (0..3)
            .map(|c| {
                let out = self.arrived[c] + self.absorbed_by_mirrors[c] + self.lost_at_depth_cap[c] + self.escaped[c];
                relative(self.leaving[c], out)
            })
            .fold(0.0, f64::max)
    }

    /// `deposited − reflected_by_receivers`, relative, worst channel.
    pub fn deposit_imbalance(&self) -> f64 {
        (0..3).map(|c| relative(self.reflected_by_receivers[c], self.deposited[c])).fold(0.0, f64::max)
    }
}

fn relative(reference: f64, value: f64) -> f64 {
    if reference == 0.0 && value == 0.0 {
        0.0
    } else {
        (value - reference).abs() / reference.abs().max(value.abs())
    }
}

/// Disk form factor from a shooter's centre to a mirror patch (Eq. 2 with N = 1, the
/// patch as the disk): F(E → S) ≈ A_S cos θ_E cos θ_S / (π d² + A_S).
pub fn patch_form_factor(cos_shooter: f64, cos_mirror: f64, distance_squared: f64, mirror_area: f64) -> f64 {
    if cos_shooter <= 0.0 || cos_mirror <= 0.0 {
        return 0.0;
    }
    mirror_area * cos_shooter * cos_mirror / (PI * distance_squared + mirror_area)
}

/// The seed's extended delta form factor for one receiver vertex, Eq. 5, 10, 11 and 13:
/// `f = f_DD · ω_min / ω` with `f_DD = cos θ_R cos θ_E / (π r² + A_E)`,
/// `ω = A_E cos θ_E / r²`, `ω_Sk = A_Sk cos θ_Sk / r_Sk²` and ω_min the smallest.
///
/// `r` is the unfolded distance from the vertex back to the shooter's centre,
/// `mirrors` the (area, cos θ_S, unfolded distance to the vertex) of each mirror
/// patch of the chain. When a mirror's solid angle is the smallest this is computed
/// as Eq. 10 does, `cos θ_R/(π r² + A_E) · A_S cos θ_S r²/(A_E r_S²)`, never dividing by
/// cos θ_E (the seed's warning about overflow at grazing shooters).
pub fn paper_form_factor(
    cos_receiver: f64,
    cos_shooter: f64,
    r: f64,
    shooter_area: f64,
    mirrors: &[(f64, f64, f64)],
) -> f64 {
    if cos_receiver <= 0.0 || cos_shooter <= 0.0 {
        return 0.0;
    }
    let r2 = r * r;
    let omega = shooter_area * cos_shooter / r2;
    let omega_mirror = mirrors.iter().map(|&(a, c, d)| a * c.max(0.0) / (d * d)).fold(f64::INFINITY, f64::min);
    if omega <= omega_mirror {
        cos_receiver * cos_shooter / (PI * r2 + shooter_area)
    } else {
        cos_receiver / (PI * r2 + shooter_area) * omega_mirror * r2 / shooter_area
    }
}

/// The energy-consistent deposit of one mirror path (`flux`).
///
/// Derivation. The power leaving shooter E towards mirror patch S is
/// P = ΔB_E · A_E · F(E → S) ([`patch_form_factor`]). A pure mirror redirects it
/// without spreading it, so after the chain it is P · Π ρ_S, and it arrives where
/// the reflected centre ray lands: on receiving element R. R reflects ρ_R of it,
/// which spread over R is a radiosity gain ΔB_R = ρ_R P Πρ_S / A_R. The vertices
/// get it as they get any element's radiosity, the area-weighted mean over the
/// elements around them: ΔB_v = A_R ΔB_R / Σ_{e∋v} A_e for the three vertices of R.
/// Gathered back into elements as a third of each element's area per vertex (how
/// every gain becomes unshot power), the deposits add exactly ρ_R P Πρ_S: power is
/// conserved by construction, whatever the mesh.
///
/// A smaller mirror patch further down the chain does not clip the beam. The beam
/// from S is represented by its centre ray alone; where it meets the next mirror
/// its footprint may overhang the patch hit, but the overhang belongs to the beams
/// of S's neighbours, whose own centre rays land there. Clipping would lose that
/// power; not clipping aliases it onto the patch the centre ray meets, an error
/// that shrinks with the first mirror's patches and vanishes in the total.
///
/// Returns the radiosity gain of each of R's vertices given their area sums.
pub fn flux_deposit(arriving_power: f64, receiver_reflectance: f64, vertex_area_sums: [f64; 3]) -> [f64; 3] {
    vertex_area_sums.map(|s| receiver_reflectance * arriving_power / s)
}

/// How a traced mirror path ends.
#[derive(Debug, Clone, Copy)]
enum PathEnd {
    /// On diffuse element `element`; `paper` holds A_E · f / n_v for its three
    /// vertices (Eq. 10/13, divided by the number of elements sharing each vertex).
    Receiver {
        element: u32,
        paper: [f64; 3],
    },
    DepthCap,
    Escaped,
}

/// A mirror path from a shooter's centre through one mirror patch and on: geometry
/// only, so it is traced once per shooter and scaled by every later shot of it.
#[derive(Debug, Clone, Copy)]
struct MirrorPath {
    /// F(E → S) to the first mirror patch.
    form_factor: f64,
    /// Π ρ_S along the chain.
    throughput: [f64; 3],
    /// Fraction absorbed by the mirrors on the way (1 − Π ρ_S when the path ends).
    absorbed: [f64; 3],
    end: PathEnd,
}

/// A shooter's mirror paths summed up: all that every later shot of it needs.
/// Paths ending on the same receiving element are merged, so the memory kept per
/// shooter grows with the elements its mirror light reaches, not with the patches.
#[derive(Debug, Clone, Default)]
struct ShooterPaths {
    paths: u64,
    paths_at_depth_cap: u64,
    /// Σ F(E → S) over the paths.
    form_factor: f64,
    /// Σ F · (absorbed fraction), Σ F · Π ρ_S over escaped paths and over capped ones.
    absorbed: [f64; 3],
    escaped: [f64; 3],
    capped: [f64; 3],
    /// Per receiving element: Σ F · Π ρ_S (flux) and Σ Π ρ_S · A_E f / n_v for its three vertices (paper).
    receivers: Vec<(u32, [f64; 3], [[f64; 3]; 3])>,
}

impl ShooterPaths {
    fn from_paths(paths: &[MirrorPath]) -> ShooterPaths {
        let mut sum = ShooterPaths { paths: paths.len() as u64, ..Default::default() };
        let mut receivers: std::collections::BTreeMap<u32, ([f64; 3], [[f64; 3]; 3])> = Default::default();
        for p in paths {
            sum.form_factor += p.form_factor;
            for c in 0..3 {
                sum.absorbed[c] += p.form_factor * p.absorbed[c];
            }
            match p.end {
                PathEnd::Escaped => (0..3).for_each(|c| sum.escaped[c] += p.form_factor * p.throughput[c]),
                PathEnd::DepthCap => {
                    sum.paths_at_depth_cap += 1;
                    (0..3).for_each(|c| sum.capped[c] += p.form_factor * p.throughput[c]);
                }
                PathEnd::Receiver { element, paper } => {
                    let entry = receivers.entry(element).or_default();
                    for c in 0..3 {
                        entry.0[c] += p.form_factor * p.throughput[c];
                        for (k, f) in paper.iter().enumerate() {
                            entry.1[k][c] += p.throughput[c] * f;
                        }
                    }
                }
            }
        }
        sum.receivers = receivers.into_iter().map(|(e, (f, p))| (e, f, p)).collect();
        sum
    }
}

/// Mirror data the solver prepares once.
#[derive(Debug)]
pub(crate) struct MirrorTransport {
    pub(crate) mode: MirrorMode,
    pub(crate) max_depth: u32,
    /// Mirror elements.
    patches: Vec<u32>,
    /// Σ of the areas of the elements around each vertex.
    pub(crate) vertex_area_sum: Vec<f64>,
    /// Number of elements sharing each vertex.
    vertex_valence: Vec<u32>,
    pub(crate) images: Option<crate::images::Apertures>,
}

/// What the mirror transport keeps during one solve.
#[derive(Debug, Default)]
pub(crate) struct MirrorState {
    /// Traced paths per shooter, filled at its first shot.
    paths: Vec<Option<ShooterPaths>>,
    pub(crate) balance: MirrorBalance,
}

impl MirrorTransport {
    pub(crate) fn new(
        scene: &espelho_scene::Scene,
        solver: &Solver,
        mode: MirrorMode,
        max_depth: u32,
    ) -> MirrorTransport {
        let mesh = solver.mesh;
        // A patch with no diffuse surface in front of it can never be seen by a
        // shooter: it is dropped here and costs nothing afterwards.
        let diffuse: Vec<&espelho_scene::Surface> = scene
            .surfaces
            .iter()
            .filter(|s| scene.material_of(s).kind == espelho_scene::MaterialKind::Diffuse)
            .collect();
        let patches: Vec<u32> = (0..mesh.elements.len() as u32)
            .filter(|&e| solver.element_reflectance[e as usize].is_none())
            .filter(|&e| {
                let (p, n) = (mesh.corners(&mesh.elements[e as usize])[0], solver.element_normal[e as usize]);
                diffuse.iter().any(|s| s.corners.iter().any(|c| (*c - p).dot(n) > 0.0))
            })
            .collect();
        let mut vertex_area_sum = vec![0.0; mesh.positions.len()];
        let mut vertex_valence = vec![0u32; mesh.positions.len()];
        for e in &mesh.elements {
            for v in e.vertices {
                vertex_area_sum[v as usize] += e.area;
                vertex_valence[v as usize] += 1;
            }
        }
        MirrorTransport { mode, max_depth, patches, vertex_area_sum, vertex_valence, images: None }
    }

    pub(crate) fn patch_count(&self) -> usize {
        self.patches.len()
    }

    pub(crate) fn state(&self, elements: usize) -> MirrorState {
        MirrorState { paths: vec![None; elements], balance: MirrorBalance::default() }
    }
}

impl Solver<'_> {
    /// Adds the light of one shot that reaches receivers by way of mirrors to
    /// `gains` and `radiosity` (per receiver). Returns the rays cast.
    pub(crate) fn mirror_shot(
        &self,
        caster: &dyn RayCaster,
        shooter: usize,
        shot: [f64; 3],
        samples: &crate::ShotSamples,
        state: &mut MirrorState,
        receipts: &mut Receipts,
    ) -> u64 {
        let Some(transport) = &self.mirrors else { return 0 };
        if transport.mode == MirrorMode::Off {
            return 0;
        }
        // The one-ray paths: what paper and flux deposit, and for every mode the
        // account of where the power that meets mirrors goes.
        let mut rays = 0;
        if state.paths[shooter].is_none() {
            let (paths, cast) = self.trace_mirror_paths(caster, transport, shooter);
            state.paths[shooter] = Some(ShooterPaths::from_paths(&paths));
            rays = cast;
        }
        state.balance.rays += rays;
        if let Some(paths) = &state.paths[shooter] {
            let deposit = transport.mode != MirrorMode::Images;
            self.deposit_paths(transport, shooter, shot, paths, &mut state.balance, deposit.then_some(&mut *receipts));
        }
        if transport.mode == MirrorMode::Images {
            rays += self.images_shot(caster, shot, samples, state, receipts);
        }
        rays
    }

    /// Traces one centre ray to every mirror patch the shooter faces, and on
    /// through reflections to the first diffuse element, the depth cap, or nothing.
    /// Returns the paths and the rays cast.
    fn trace_mirror_paths(
        &self,
        caster: &dyn RayCaster,
        transport: &MirrorTransport,
        shooter: usize,
    ) -> (Vec<MirrorPath>, u64) {
        let mesh = self.mesh;
        let c_e = mesh.corners(&mesh.elements[shooter]).iter().copied().sum::<DVec3>() / 3.0;
        let n_e = self.element_normal[shooter];
        let a_e = mesh.elements[shooter].area;
        let from = SurfacePoint { position: c_e, normal: n_e, scale: self.element_scale[shooter] };
        let centre = |e: u32| mesh.corners(&mesh.elements[e as usize]).iter().copied().sum::<DVec3>() / 3.0;

        // Candidates: mirror patches in front of the shooter and facing it; one ray each.
        let mut candidates = Vec::new();
        let mut rays = Vec::new();
        for &s in &transport.patches {
            let d = centre(s) - c_e;
            let distance = d.length();
            let (cos_e, cos_s) = (n_e.dot(d) / distance, -self.element_normal[s as usize].dot(d) / distance);
            let form_factor = patch_form_factor(cos_e, cos_s, distance * distance, mesh.elements[s as usize].area);
            if form_factor > 0.0 {
                let mut ray = ray_from(&from, d);
                ray.t_max = (distance * (1.0 + 1e-6)) as f32;
                rays.push(ray);
                candidates.push((s, form_factor, cos_e));
            }
        }
        let mut cast = rays.len() as u64;
        let mut hits = vec![None; rays.len()];
        caster.closest_hits(&rays, Coherence::Incoherent, &mut hits);

        let mut paths = Vec::new();
        let mut alive = Vec::new();
        for ((s, form_factor, cos_e), (hit, ray)) in candidates.into_iter().zip(hits.iter().zip(&rays)) {
            // The patch must be the first thing the centre ray meets.
            let Some(hit) = hit.filter(|h| h.element == s) else { continue };
            paths.push(MirrorPath { form_factor, throughput: [1.0; 3], absorbed: [0.0; 3], end: PathEnd::Escaped });
            let direction = ray.direction.as_dvec3().normalize();
            alive.push(Chain {
                path: paths.len() - 1,
                hit,
                direction,
                mirrors: Vec::new(),
                length: 0.0,
                last: c_e,
                cos_e,
            });
        }
        let mut depth = 0;
        while !alive.is_empty() {
            // Every live path stands on a mirror patch: stop at the cap, or reflect.
            let mut reflected_rays = Vec::new();
            let mut reflected = Vec::new();
            for mut chain in alive {
                let e = chain.hit.element as usize;
                let path = &mut paths[chain.path];
                if depth == transport.max_depth {
                    path.end = PathEnd::DepthCap;
                    continue;
                }
                let n = self.element_normal[e];
                let point = self.hit_point(&chain.hit);
                let rho = self.mirror_reflectance[e];
                for ((absorbed, throughput), r) in path.absorbed.iter_mut().zip(path.throughput.iter_mut()).zip(rho) {
                    *absorbed += *throughput * (1.0 - r);
                    *throughput *= r;
                }
                chain.length += chain.last.distance(point);
                chain.last = point;
                chain.mirrors.push((point, mesh.elements[e].area, -chain.direction.dot(n)));
                chain.direction -= 2.0 * chain.direction.dot(n) * n;
                let spawn = SurfacePoint { position: point, normal: n, scale: self.element_scale[e] };
                reflected_rays.push(ray_from(&spawn, chain.direction));
                reflected.push(chain);
            }
            depth += 1;
            cast += reflected_rays.len() as u64;
            let mut hits = vec![None; reflected_rays.len()];
            caster.closest_hits(&reflected_rays, Coherence::Incoherent, &mut hits);
            alive = Vec::new();
            for (mut chain, hit) in reflected.into_iter().zip(hits) {
                // Nothing hit, or the back of a face: the light leaves (counted as escaped).
                let Some(hit) = hit else { continue };
                let e = hit.element as usize;
                if chain.direction.dot(self.element_normal[e]) >= 0.0 {
                    continue;
                }
                if self.element_reflectance[e].is_none() {
                    chain.hit = hit;
                    alive.push(chain);
                    continue;
                }
                let paper = mesh.elements[e].vertices.map(|v| {
                    let receiver = &self.receivers[self.vertex_receiver[v as usize] as usize];
                    chain.paper_factor(receiver.point.position, receiver.point.normal, a_e)
                        / transport.vertex_valence[v as usize] as f64
                });
                paths[chain.path].end = PathEnd::Receiver { element: e as u32, paper };
            }
        }
        (paths, cast)
    }

    /// Accounts one shot's power along the shooter's traced paths in the balance and,
    /// given `receipts`, deposits it (paper or flux).
    fn deposit_paths(
        &self,
        transport: &MirrorTransport,
        shooter: usize,
        shot: [f64; 3],
        paths: &ShooterPaths,
        balance: &mut MirrorBalance,
        mut receipts: Option<&mut Receipts>,
    ) {
        let a_e = self.mesh.elements[shooter].area;
        let power = shot.map(|b| b * a_e);
        balance.paths += paths.paths;
        balance.paths_at_depth_cap += paths.paths_at_depth_cap;
        for (c, p) in power.iter().enumerate() {
            balance.leaving[c] += p * paths.form_factor;
            balance.absorbed_by_mirrors[c] += p * paths.absorbed[c];
            balance.escaped[c] += p * paths.escaped[c];
            balance.lost_at_depth_cap[c] += p * paths.capped[c];
        }
        for &(element, flux, paper) in &paths.receivers {
            let receiver_element = &self.mesh.elements[element as usize];
            let rho = self.element_reflectance[element as usize].unwrap_or([0.0; 3]);
            let arriving = [0, 1, 2].map(|c| power[c] * flux[c]);
            for c in 0..3 {
                balance.arrived[c] += arriving[c];
                balance.reflected_by_receivers[c] += rho[c] * arriving[c];
            }
            let Some(receipts) = receipts.as_deref_mut() else { continue };
            let area_sums = receiver_element.vertices.map(|v| transport.vertex_area_sum[v as usize]);
            let mut vertex_gains = [[0.0; 3]; 3];
            for c in 0..3 {
                let channel = match transport.mode {
                    MirrorMode::Flux => flux_deposit(arriving[c], rho[c], area_sums),
                    // The seed: ΔB_v = ρ_v Π ρ_S ΔB_E A_E f / n_v, summed over the paths.
                    _ => [0, 1, 2].map(|k| rho[c] * shot[c] * paper[k][c]),
                };
                for k in 0..3 {
                    vertex_gains[k][c] = channel[k];
                }
            }
            for ((&v, gain), area_sum) in receiver_element.vertices.iter().zip(vertex_gains).zip(area_sums) {
                let r = self.vertex_receiver[v as usize] as usize;
                for (c, g) in gain.iter().enumerate() {
                    receipts.gains[r][c] += g;
                    receipts.radiosity[r][c] = self.settings.accumulation.store(receipts.radiosity[r][c] + g);
                    balance.deposited[c] += g * area_sum / 3.0;
                }
            }
        }
    }

    /// The point of an element a hit stands on, from its barycentric coordinates in f64.
    pub(crate) fn hit_point(&self, hit: &Hit) -> DVec3 {
        let [a, b, c] = self.mesh.corners(&self.mesh.elements[hit.element as usize]);
        let (u, v) = (hit.u as f64, hit.v as f64);
        (1.0 - u - v) * a + u * b + v * c
    }
}

/// A mirror path being traced.
struct Chain {
    path: usize,
    /// The mirror patch the path stands on.
    hit: Hit,
    /// Unit direction of the ray that arrived there (after `mirrors` are applied, the next one).
    direction: DVec3,
    /// (hit point, patch area, cos θ_S) of every mirror met so far.
    mirrors: Vec<(DVec3, f64, f64)>,
    /// Length of the polyline from the shooter's centre to the last mirror point.
    length: f64,
    last: DVec3,
    /// cos θ_E at the shooter.
    cos_e: f64,
}

impl Chain {
    /// A_E · f for a receiver vertex at `p` with normal `n` (Eq. 10/13 on the
    /// linearised path: distances add up along the chain).
    fn paper_factor(&self, p: DVec3, n: DVec3, shooter_area: f64) -> f64 {
        let last_leg = p.distance(self.last);
        if last_leg == 0.0 {
            return 0.0;
        }
        let cos_r = n.dot(self.last - p) / last_leg;
        let r = self.length + last_leg;
        let mut along = last_leg;
        let mut next = self.last;
        let mirrors: Vec<(f64, f64, f64)> = self
            .mirrors
            .iter()
            .rev()
            .map(|&(q, area, cos_s)| {
                along += next.distance(q);
                next = q;
                (area, cos_s, along)
            })
            .collect();
        shooter_area * paper_form_factor(cos_r, self.cos_e, r, shooter_area, &mirrors)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_form_factor_is_eq_10_when_the_mirror_is_the_smaller_aperture() {
        // One mirror: ω_S = A_S cos θ_S / r_S² smaller than ω = A_E cos θ_E / r².
        let (cos_r, cos_e, r, a_e) = (0.8, 0.6, 5.0, 2.0);
        let (a_s, cos_s, r_s) = (0.1, 0.9, 2.0);
        let f = paper_form_factor(cos_r, cos_e, r, a_e, &[(a_s, cos_s, r_s)]);
        let eq10 = cos_r / (PI * r * r + a_e) * a_s * cos_s * r * r / (a_e * r_s * r_s);
        assert!((f - eq10).abs() < 1e-15 * eq10);
        // A huge mirror: the shooter is the smaller aperture, f = f_DD (Eq. 5).
        let f = paper_form_factor(cos_r, cos_e, r, a_e, &[(1e6, cos_s, r_s)]);
        assert!((f - cos_r * cos_e / (PI * r * r + a_e)).abs() < 1e-15);
        // Eq. 13 takes the minimum over a chain.
        let two = paper_form_factor(cos_r, cos_e, r, a_e, &[(a_s, cos_s, r_s), (a_s / 10.0, cos_s, r_s)]);
        assert!((two - eq10 / 10.0).abs() < 1e-15 * eq10);
        // Grazing shooter: finite and zero, no division by cos θ_E.
        assert_eq!(paper_form_factor(cos_r, 0.0, r, a_e, &[(a_s, cos_s, r_s)]), 0.0);
    }

    #[test]
    fn flux_deposit_conserves_power_through_the_vertex_rule() {
        let (power, rho) = (3.0, 0.5);
        let sums = [1.0, 2.5, 4.0];
        let g = flux_deposit(power, rho, sums);
        let deposited: f64 = g.iter().zip(sums).map(|(g, s)| g * s / 3.0).sum();
        assert!((deposited - rho * power).abs() < 1e-15);
    }
}
