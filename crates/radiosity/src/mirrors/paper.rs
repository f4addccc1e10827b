//! `paper`: the method of Ferreira et al. exactly as written, warts and all.
//!
//! One ray from the shooter's centre to each mirror patch's centre; where it lands
//! on diffuse element R after the chain, each vertex of R gains
//! `ρ_v Πρ_S ΔB_E A_E f / n_v` with f from Eq. 10 (one mirror) or Eq. 13 (the
//! smallest solid angle over the chain) on the unfolded distances, and n_v the
//! number of elements sharing the vertex ([`crate::form_factor::paper_form_factor`]).
//! docs/method.md explains why this deposit
//! does not converge as the mirror is refined, and what `flux` changes.

use espelho_scene::{Mesh, Scene};

use super::paths::{CentreRays, DepositRule, MirrorState};
use super::{MirrorContext, MirrorMode, MirrorShot, MirrorTransport};
use crate::receivers::Receipts;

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

    fn centre_rays(&self) -> &CentreRays {
        &self.rays
    }

    fn shoot(&self, ctx: &MirrorContext, state: &mut MirrorState, shot: &MirrorShot, receipts: &mut Receipts) -> u64 {
        let deposit = Some((paper_deposit as DepositRule, receipts));
        self.rays.shoot(ctx, state, shot, self.valence(), deposit)
    }

    fn valence(&self) -> Option<&[u32]> {
        Some(&self.vertex_valence)
    }
}
