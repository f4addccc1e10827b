//! `flux` (the default): the same centre rays as `paper`, with an
//! energy-consistent deposit.

use espelho_scene::{Mesh, Scene};

use super::paths::{CentreRays, DepositRule, MirrorState};
use super::{MirrorContext, MirrorMode, MirrorShot, MirrorTransport};
use crate::receivers::Receipts;

/// The energy-consistent deposit of one mirror path (`flux`).
///
/// Derivation. The power leaving shooter E towards mirror patch S is
/// P = ΔB_E · A_E · F(E → S) (the exact unoccluded factor from E's centre times the
/// visible fraction, see `paths::CentreRays`). A pure mirror redirects it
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

/// [`flux_deposit`] as a deposit rule of the centre rays.
fn flux_rule(arriving: f64, reflectance: f64, _shot: f64, _paper: [f64; 3], area_sums: [f64; 3]) -> [f64; 3] {
    flux_deposit(arriving, reflectance, area_sums)
}

/// The `flux` transport: the centre rays, which keep the area sums it deposits by.
#[derive(Debug)]
pub(crate) struct Flux {
    rays: CentreRays,
}

impl Flux {
    /// Precondition: `mesh` was built from `scene`.
    pub(crate) fn new(scene: &Scene, mesh: &Mesh) -> Flux {
        Flux { rays: CentreRays::new(scene, mesh) }
    }
}

impl MirrorTransport for Flux {
    fn mode(&self) -> MirrorMode {
        MirrorMode::Flux
    }

    fn centre_rays(&self) -> &CentreRays {
        &self.rays
    }

    fn shoot(&self, ctx: &MirrorContext, state: &mut MirrorState, shot: &MirrorShot, receipts: &mut Receipts) -> u64 {
        self.rays.shoot(ctx, state, shot, None, Some((flux_rule as DepositRule, receipts)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flux_deposit_conserves_power_through_the_vertex_rule() {
        let (power, rho) = (3.0, 0.5);
        let sums = [1.0, 2.5, 4.0];
        let g = flux_deposit(power, rho, sums);
        let deposited: f64 = g.iter().zip(sums).map(|(g, s)| g * s / 3.0).sum();
        assert!((deposited - rho * power).abs() < 1e-15);
    }
}
