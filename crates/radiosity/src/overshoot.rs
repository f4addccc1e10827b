//! Overshooting, after Feda and Purgathofer, "Accelerating radiosity by
//! overshooting" (1992) \[FP92\], with the two guards stiff scenes need.
//!
//! Each shooter also shoots `ρ_i · ambient`, the radiosity it will still gain from
//! everything left unshot, estimated by the ambient term of \[CCWG88\] (signed, per
//! channel) with the fraction of shot power that the shots so far delivered in
//! place of 1 (the row sums of estimated form factors fall short of 1, and by
//! ρ = 0.999 the closed-scene R = 1/(1 − ρ) overshoots twice over), and R capped at
//! [`OVERSHOOT_MAX_FACTOR`] (beyond, errors of a percent grow shot by shot), so that
//! it need not be shot again for it. It is left on the shooter as negative unshot
//! radiosity, which the light still to come cancels. The next shooter is the
//! patch with the most |ΔB_j + ρ_j · ambient| · A_j (see [`crate::gather`]): a
//! shooter just overshot has zero, so it is not picked again to undo its own
//! overshoot. The residual stays Σ |ΔB| A.

use espelho_scene::Mesh;

/// Most interreflection factor R = 1/(1 − ρ_avg · capture) that overshooting uses.
///
/// An element's real future gain differs from `ρ_i · ambient` by a fraction ε (the
/// spread of row sums between elements and the noise of each shot's samples), and
/// overshooting by R times the unshot radiosity turns that into an error of ε·R of
/// it, which must stay below one for the iteration to converge. Precondition of
/// convergence: ε · 64 < 1 (ε is about 1% in the furnace tests; docs/stability.md).
pub const OVERSHOOT_MAX_FACTOR: f64 = 64.0;

/// How much more than its unshot radiosity element `shooter` (and so every element of
/// its patch, one material) shoots when overshooting:
/// `ρ_i · ambient` (zero on a mirror, which never shoots).
pub(crate) fn overshoot_radiosity(mesh: &Mesh, shooter: usize, ambient: [f64; 3]) -> [f64; 3] {
    let Some(rho) = mesh.attributes.diffuse_reflectance(shooter) else { return [0.0; 3] };
    [0, 1, 2].map(|c| rho[c] * ambient[c])
}
