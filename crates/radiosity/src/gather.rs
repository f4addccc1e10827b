//! Between shots: each receiving element's share of its vertices' last gains is
//! added to its unshot radiosity, and the next shooter is chosen.

use espelho_scene::Mesh;
use rayon::prelude::*;

use crate::receivers::{mean_vertex_gain, Receivers};
use crate::settings::Accumulation;

/// Elements per task of [`Gather::gather_unshot`] (and of the gather a small shot's
/// region does: [`crate::shoot::unoccluded_and_shoot`]).
pub(crate) const GATHER_BLOCK: usize = 512;

/// Powers within this relative difference are ties in the choice of a shooter (the
/// lowest index wins): identical elements differ in area only by rounding, which
/// depends on the scene's units, and the order of shots should not.
const GATHER_TIE: f64 = 1e-12;

/// What [`Gather::gather_unshot`] finds.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Gathered {
    /// Unshot power Σ |ΔB| A, summed over channels.
    pub(crate) power: f64,
    /// The next shooting patch.
    pub(crate) best: usize,
    /// When overshooting, the power the last shot delivered per channel (else zero).
    pub(crate) captured: [f64; 3],
    /// The power the last shot's gains add to the receiving elements, Σ gain · A per
    /// channel: what they reflect of it (the shown ambient term's measured fraction).
    pub(crate) reflected: [f64; 3],
}

/// What one block of [`Gather::gather_unshot`] finds.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GatherPart {
    /// Σ |ΔB| A over the block, summed over channels.
    power: f64,
    /// Power delivered per channel, when overshooting.
    captured: [f64; 3],
    /// Σ gain · A per channel over the block.
    reflected: [f64; 3],
}

/// The inputs of a gather that do not change from shot to shot.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Gather<'a> {
    pub(crate) mesh: &'a Mesh,
    pub(crate) receivers: &'a Receivers,
    pub(crate) accumulation: Accumulation,
    pub(crate) overshoot: bool,
}

impl Gather<'_> {
    /// Adds the last shot's `gains` to every receiving element's unshot radiosity and
    /// picks the next shooting patch: the most unshot power or, when overshooting, the
    /// most |ΔB + ρ·ambient|·A, what each patch has left to shoot once the light still
    /// to come has arrived (see [`crate::overshoot`]); the lowest index on ties within a
    /// relative 1e-12. Without overshooting `ambient` is zero.
    ///
    /// A receiving element gains the mean gain of its vertices: the area-weighted
    /// mean of the linear interpolant over a triangle. Parallel over fixed blocks
    /// whose partial sums are added in order, so the result is the same whatever
    /// the thread count.
    pub(crate) fn gather_unshot(&self, unshot: &mut [[f64; 3]], gains: &[[f64; 3]], ambient: [f64; 3]) -> Gathered {
        let partial: Vec<GatherPart> = unshot
            .par_chunks_mut(GATHER_BLOCK)
            .enumerate()
            .map(|(block, chunk)| self.gather_block(block, chunk, |receivers| mean_vertex_gain(gains, receivers)))
            .collect();
        self.finish(&partial, unshot, ambient)
    }

    /// Block `block` of [`Gather::gather_unshot`] (elements from `block ×`
    /// [`GATHER_BLOCK`], their unshot radiosity `unshot`), each element gaining
    /// `gain_of` its receivers (the mean of their gains, [`mean_vertex_gain`]).
    pub(crate) fn gather_block(
        &self,
        block: usize,
        unshot: &mut [[f64; 3]],
        gain_of: impl Fn([u32; 3]) -> [f64; 3],
    ) -> GatherPart {
        let first = block * GATHER_BLOCK;
        if self.overshoot {
            self.gather_block_with::<true>(first, unshot, gain_of)
        } else {
            self.gather_block_with::<false>(first, unshot, gain_of)
        }
    }

    /// The end of [`Gather::gather_unshot`], once every block's `parts` (in block
    /// order) is in `unshot`: their sums, added in order, and the next shooter.
    pub(crate) fn finish(&self, parts: &[GatherPart], unshot: &[[f64; 3]], ambient: [f64; 3]) -> Gathered {
        let mut total = 0.0;
        let mut captured = [0.0f64; 3];
        let mut reflected = [0.0f64; 3];
        for part in parts {
            total += part.power;
            for c in 0..3 {
                captured[c] += part.captured[c];
                reflected[c] += part.reflected[c];
            }
        }
        let best = self.best_patch(unshot, ambient);
        Gathered { power: total, best, captured, reflected }
    }

    /// The patch with the most unshot power Σₑ |ΔBₑ| Aₑ over its elements (with
    /// overshooting, Σₑ |ΔBₑ + ρ·ambient| Aₑ), what the residual counts
    /// ([`patch_power`]); the lowest index on ties within [`GATHER_TIE`]. Fixed blocks,
    /// compared in order.
    fn best_patch(&self, unshot: &[[f64; 3]], ambient: [f64; 3]) -> usize {
        let mesh = self.mesh;
        let patches = &mesh.patches;
        let overshoot = self.overshoot;
        let parts: Vec<(f64, usize)> = (0..patches.len().div_ceil(GATHER_BLOCK))
            .into_par_iter()
            .map(|block| {
                let first = block * GATHER_BLOCK;
                let mut best = (-1.0f64, first);
                for p in first..(first + GATHER_BLOCK).min(patches.len()) {
                    let rho = if overshoot {
                        mesh.attributes.diffuse_reflectance(patches.elements_of(p)[0] as usize).unwrap_or([0.0; 3])
                    } else {
                        [0.0; 3]
                    };
                    let key = patch_power(mesh, unshot, p, [0, 1, 2].map(|c| rho[c] * ambient[c]));
                    if key > best.0 * (1.0 + GATHER_TIE) {
                        best = (key, p);
                    }
                }
                best
            })
            .collect();
        let mut best = (-1.0f64, 0);
        for part in parts {
            if part.0 > best.0 * (1.0 + GATHER_TIE) {
                best = part;
            }
        }
        best.1
    }

    /// One block of [`Gather::gather_unshot`]: elements `first..first + unshot.len()`.
    /// `OVERSHOOT` is the setting, a constant so that the plain loop does none of
    /// overshooting's work.
    fn gather_block_with<const OVERSHOOT: bool>(
        &self,
        first: usize,
        unshot: &mut [[f64; 3]],
        gain_of: impl Fn([u32; 3]) -> [f64; 3],
    ) -> GatherPart {
        let elements = &self.mesh.elements[first..first + unshot.len()];
        let receivers = &self.receivers.of_element[first..first + unshot.len()];
        let attributes = &self.mesh.attributes;
        let accumulation = self.accumulation;
        let mut part = GatherPart { power: 0.0, captured: [0.0; 3], reflected: [0.0; 3] };
        for (k, ((b, element), receivers)) in unshot.iter_mut().zip(elements).zip(receivers).enumerate() {
            let rho = if OVERSHOOT { attributes.diffuse_reflectance(first + k).unwrap_or([0.0; 3]) } else { [0.0; 3] };
            let area = element.area;
            if let Some(receivers) = *receivers {
                let gain = gain_of(receivers);
                for c in 0..3 {
                    b[c] = accumulation.store(b[c] + gain[c]);
                    part.reflected[c] += gain[c] * area;
                    // What arrived, for overshooting's measured capture (only then: it divides).
                    if OVERSHOOT && rho[c] > 0.0 {
                        part.captured[c] += gain[c] / rho[c] * area;
                    }
                }
            }
            // |ΔB|: overshooting leaves negative unshot radiosity to correct.
            part.power += (b[0].abs() + b[1].abs() + b[2].abs()) * area;
        }
        part
    }
}

/// Patch `p`'s unshot power with `extra` added to every element's unshot radiosity
/// (overshooting's ρ·ambient; zero otherwise): Σₑ Σ_c |ΔBₑ,c + extra_c| Aₑ over its
/// elements and channels.
///
/// By elements, not as |mean| times the area: where the elements' unshot radiosities
/// differ in sign the two differ. Refinement leaves that (an element's pieces take
/// what the finer interpolant gives them less what the element held, more on one side
/// and less on the other), and by its mean such a patch holds nothing and would wait
/// while the residual, which counts every element, stays up.
pub(crate) fn patch_power(mesh: &Mesh, unshot: &[[f64; 3]], p: usize, extra: [f64; 3]) -> f64 {
    let mut power = 0.0;
    for &e in mesh.patches.elements_of(p) {
        let b = unshot[e as usize];
        power += ((b[0] + extra[0]).abs() + (b[1] + extra[1]).abs() + (b[2] + extra[2]).abs())
            * mesh.elements[e as usize].area;
    }
    power
}

/// Patch `p`'s unshot radiosity: the area-weighted mean of its elements' (an element
/// alone: its own, exactly), which it shoots uniformly \[CCWG88, substructuring\].
pub(crate) fn patch_unshot(mesh: &Mesh, unshot: &[[f64; 3]], p: usize) -> [f64; 3] {
    match mesh.patches.elements_of(p) {
        [e] => unshot[*e as usize],
        elements => {
            let mut power = [0.0f64; 3];
            for &e in elements {
                let a = mesh.elements[e as usize].area;
                for c in 0..3 {
                    power[c] += unshot[e as usize][c] * a;
                }
            }
            power.map(|x| x / mesh.patches.area[p])
        }
    }
}
