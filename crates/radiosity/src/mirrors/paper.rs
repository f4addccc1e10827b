//! `paper`: the method of Ferreira et al. exactly as written, warts and all.
//!
//! One ray from the shooter's centre to each mirror patch's centre; where it lands
//! on diffuse element R after the chain, each vertex of R gains
//! `ρ_v Πρ_S ΔB_E A_E f / n_v` with f from Eq. 10 (one mirror) or Eq. 13 (the
//! smallest solid angle over the chain) on the unfolded distances, and n_v the
//! number of elements sharing the vertex. docs/method.md explains why this deposit
//! does not converge as the mirror is refined, and what `flux` changes.

use std::f64::consts::PI;

use espelho_raycast::RayCaster;
use espelho_scene::{Mesh, Scene};

use super::paths::{CentreRays, MirrorState};
use super::{MirrorContext, MirrorMode, MirrorTransport};
use crate::receivers::Receipts;
use crate::shoot::ShotSamples;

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

/// The seed's deposit on one channel: ΔB_v = ρ_v Π ρ_S ΔB_E A_E f / n_v, the last
/// three factors summed over the paths that land on the element (`paper`).
fn paper_deposit(_arriving: f64, reflectance: f64, shot: f64, paper: [f64; 3], _area_sums: [f64; 3]) -> [f64; 3] {
    paper.map(|f| reflectance * shot * f)
}

/// The `paper` transport: the centre rays and each vertex's valence.
#[derive(Debug)]
pub(crate) struct Paper {
    rays: CentreRays,
    /// Number of elements sharing each vertex (n_v).
    vertex_valence: Vec<u32>,
}

impl Paper {
    /// Precondition: `mesh` was built from `scene`.
    pub(crate) fn new(scene: &Scene, mesh: &Mesh) -> Paper {
        let mut vertex_valence = vec![0u32; mesh.positions.len()];
        for e in &mesh.elements {
            for v in e.vertices {
                vertex_valence[v as usize] += 1;
            }
        }
        Paper { rays: CentreRays::new(scene, mesh), vertex_valence }
    }
}

impl MirrorTransport for Paper {
    fn mode(&self) -> MirrorMode {
        MirrorMode::Paper
    }

    fn patches(&self) -> usize {
        self.rays.patch_count()
    }

    fn begin(&self, ctx: &MirrorContext) -> MirrorState {
        self.rays.begin(ctx.mesh)
    }

    fn shot(
        &self,
        ctx: &MirrorContext,
        state: &mut MirrorState,
        caster: &dyn RayCaster,
        shooter: usize,
        shot: [f64; 3],
        _samples: &ShotSamples,
        receipts: &mut Receipts,
    ) -> u64 {
        let deposit = Some((paper_deposit as super::paths::DepositRule, receipts));
        self.rays.shot(ctx, state, caster, shooter, shot, Some(&self.vertex_valence), deposit)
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
}
