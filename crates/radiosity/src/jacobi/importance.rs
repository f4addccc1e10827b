//! Rays toward what the camera sees (`[solver] importance = "camera"`): the
//! importance-driven stochastic Jacobi method of Bekaert 1999, §6.5 (after Neumann
//! et al. 1996 and Bekaert & Willems 1995). Each element sends rays in proportion to
//! its unshot power times its *shooting importance*, the share of the image that a
//! unit of power it sends ends up in (its root mean square over the rays, below), so
//! the walks spend their rays on the light that reaches the image, and every ray
//! carries its element's power over its count: the solution stays unbiased for
//! every vertex whatever the weights (the walk's stochastic rounding,
//! [`super::walk`]); only where its noise falls moves.
//!
//! The camera's share of each receiver, `W_v` (`espelho_view::seen`), is the direct
//! importance. A unit of power landing on element `e` raises the image by about
//! `D_e = ρ_e Σ_v W_v / (3 A_v)` over its vertices, and is sent on with `ρ_e`; so the
//! importance of landing there is `Y_e = D_e + ρ_e S_e`, with `S_e` the mean of `Y` where
//! a cosine ray from `e` lands: the adjoint of the radiosity equation, solved by
//! [`GATHERS`] Jacobi gathers of one ray per element, averaged over each patch to
//! smooth their noise. With `R_e` the root mean square of `Y` where those rays land
//! (below), the weight of `e` is `q_e = (R_e + ε R̄) / ((1 + ε) R̄)`, with `R̄` the area
//! mean and `ε =` [`DEFENSIVE`], so that light the estimate says the camera never sees
//! is still followed, by fewer rays of more power each.
//!
//! The error it may add: none to the mean. Its noise moves toward what is unseen,
//! which a `mesh.ply` shows and the image does not; the solve's noise stop, over every
//! surface by area, then comes later where the camera sees little of the scene.
//!
//! The weight is the root mean square of what a ray from the element brings the image,
//! not its mean: `n_e ∝ Φ_e √E[Y²]` is the allocation that minimises `Σ Φ_e² E[Y²] / n_e`
//! for a given number of rays, and it keeps rays on elements of which a few rays in
//! many reach the image (a room seen through a doorway).

use espelho_scene::Mesh;

use super::walk::Walk;

/// Jacobi gathers of the adjoint equation: importance that reaches the image after
/// up to this many bounces is counted.
pub(crate) const GATHERS: u32 = 3;

/// Rays per element of each gather (averaged over the element's patch).
const RAYS: u32 = 1;

/// The share of the mean shooting importance every element keeps (module doc).
pub(crate) const DEFENSIVE: f64 = 0.25;

/// The stream purpose of the gathers' rays.
const GATHER_KEY: u64 = 0x494d_504f_5254_0000;

/// Each element's weight `q_e` (module doc) from the camera's share of each receiver,
/// `seen` (by receiver), and the segments traced; `None` where nothing the camera
/// sees can be reached.
pub(crate) fn shooting_weights(walk: &Walk, seen: &[f64]) -> (Option<Vec<f64>>, u64) {
    let (mesh, receivers) = (walk.mesh, walk.receivers);
    let mut direct = vec![0.0; mesh.elements.len()];
    let mut rho = vec![0.0; mesh.elements.len()];
    for (e, at) in receivers.of_element.iter().enumerate() {
        let Some(at) = at else { continue };
        let r = receivers.list[at[0] as usize].reflectance;
        rho[e] = (r[0] + r[1] + r[2]) / 3.0;
        direct[e] =
            rho[e] * at.iter().map(|&k| seen[k as usize] / (3.0 * receivers.list[k as usize].area)).sum::<f64>();
    }
    let mut landing = direct.clone();
    let mut spread = vec![0.0; mesh.elements.len()];
    let mut segments = 0;
    let receives = |e: usize| receivers.of_element[e].is_some();
    for gather in 0..GATHERS {
        let (gathered, traced) = walk.gather(&landing, RAYS, GATHER_KEY | gather as u64);
        segments += traced;
        let shooting = patch_means(mesh, &gathered.iter().map(|g| g[0]).collect::<Vec<_>>(), receives);
        spread = patch_means(mesh, &gathered.iter().map(|g| g[1]).collect::<Vec<_>>(), receives);
        for e in 0..landing.len() {
            landing[e] = direct[e] + rho[e] * shooting[e];
        }
    }
    // The root mean square of what a ray from each element brings the image.
    let shooting: Vec<f64> = spread.iter().map(|m| m.sqrt()).collect();
    let (mut sum, mut area) = (0.0, 0.0);
    for e in (0..mesh.elements.len()).filter(|&e| receives(e)) {
        sum += mesh.elements[e].area * shooting[e];
        area += mesh.elements[e].area;
    }
    let mean = if area > 0.0 { sum / area } else { 0.0 };
    if mean.is_nan() || mean <= 0.0 {
        return (None, segments);
    }
    let weights: Vec<f64> = shooting.iter().map(|&s| (s + DEFENSIVE * mean) / ((1.0 + DEFENSIVE) * mean)).collect();
    (Some(weights), segments)
}

/// Each element given its patch's area mean of `values` over the elements that
/// `counts` (those that receive).
fn patch_means(mesh: &Mesh, values: &[f64], counts: impl Fn(usize) -> bool) -> Vec<f64> {
    let patches = &mesh.patches;
    let mut out = vec![0.0; values.len()];
    for p in 0..patches.len() {
        let elements = patches.elements_of(p);
        let (sum, area) = elements.iter().filter(|&&e| counts(e as usize)).fold((0.0, 0.0), |(s, a), &e| {
            let area = mesh.elements[e as usize].area;
            (s + area * values[e as usize], a + area)
        });
        let mean = if area > 0.0 { sum / area } else { 0.0 };
        for &e in elements {
            out[e as usize] = mean;
        }
    }
    out
}
