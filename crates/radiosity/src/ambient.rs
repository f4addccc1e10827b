//! The ambient term of \[CCWG88\] §4: what the radiosity still unshot will add, on
//! average, once every interreflection is done. Shown for display, and the
//! estimate overshooting shoots ahead of time.

use espelho_scene::Mesh;

use crate::form_factor::radiance_from_radiosity;
use crate::receivers::{mean_vertex_gain, Receivers};

/// The area and area-weighted mean reflectance of the diffuse elements.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ambient {
    diffuse_area: f64,
    mean_reflectance: [f64; 3],
}

/// The largest interreflection factor the ambient term for display takes: R of a
/// furnace with ρ = 1 − 1e-6. Only a scene whose every diffuse surface reflects all
/// light (Kd 1, allowed since real files have it) reaches it, where R is infinite.
const DISPLAY_MAX_FACTOR: f64 = 1e6;

impl Ambient {
    pub(crate) fn new(mesh: &Mesh) -> Ambient {
        let mut ambient = Ambient { diffuse_area: 0.0, mean_reflectance: [0.0; 3] };
        for (e, element) in mesh.elements.iter().enumerate() {
            if let Some(rho) = mesh.attributes.diffuse_reflectance(e) {
                ambient.diffuse_area += element.area;
                for (mean, r) in ambient.mean_reflectance.iter_mut().zip(rho) {
                    *mean += r * element.area;
                }
            }
        }
        if ambient.diffuse_area > 0.0 {
            ambient.mean_reflectance = ambient.mean_reflectance.map(|r| r / ambient.diffuse_area);
        }
        ambient
    }

    /// The ambient term an image shows of `element_unshot` (`[solver] ambient`, or a
    /// solve stopped before its target): what the unshot power `P_u` will add once every
    /// interreflection is done, if it reflects as the power shot so far did. A fraction
    /// `a` of that power came back as reflected power (`account`, per channel), so `P_u`
    /// will reflect `P_u · a / (1 − a)` in all; shown as `ρ_v · ambient` on the diffuse
    /// vertices, that is `ambient = P_u · a / ((1 − a) · ρ_avg · A)`. Before any shot,
    /// `a = ρ_avg`, and then, as in a closed scene with exact factors, this is
    /// \[CCWG88\] §4's `R · Σ ΔB_j A_j / Σ A_j` with `R = 1 / (1 − ρ_avg)`; signed
    /// when overshooting has left negative unshot radiosity.
    ///
    /// Approximation: the light still to come is spread uniformly over the diffuse
    /// area in proportion to reflectance. Its total is right to the extent that what is
    /// unshot reflects as what was shot did (in an open scene the light's first shots
    /// may escape more or less than what they reflect later); where it lands is not
    /// modelled, so an early image is too bright far from the light and too dark near
    /// it; the error goes to zero with the unshot power.
    pub(crate) fn shown(&self, mesh: &Mesh, element_unshot: &[[f64; 3]], account: &PowerAccount) -> [f64; 3] {
        if self.diffuse_area <= 0.0 {
            return [0.0; 3];
        }
        let unshot = diffuse_power(mesh, element_unshot);
        [0, 1, 2].map(|c| {
            let rho = self.mean_reflectance[c];
            if rho <= 0.0 {
                return 0.0;
            }
            let a = if account.shot[c] > 0.0 { (account.reflected[c] / account.shot[c]).clamp(0.0, 1.0) } else { rho };
            let factor = (1.0 / (1.0 - a)).min(DISPLAY_MAX_FACTOR);
            unshot[c] * a * factor / (rho * self.diffuse_area)
        })
    }

    /// [`Ambient::shown`] once the last shot's `gains` (not yet gathered into
    /// `element_unshot`, nor into `account`) have arrived.
    pub(crate) fn shown_after_shot(
        &self,
        mesh: &Mesh,
        receivers: &Receivers,
        element_unshot: &[[f64; 3]],
        gains: &[[f64; 3]],
        account: &PowerAccount,
    ) -> [f64; 3] {
        let mut after = element_unshot.to_vec();
        let mut account = *account;
        for (e, (b, receivers)) in after.iter_mut().zip(&receivers.of_element).enumerate() {
            if let Some(receivers) = *receivers {
                let gain = mean_vertex_gain(gains, receivers);
                for c in 0..3 {
                    b[c] += gain[c];
                    account.reflected[c] += gain[c] * mesh.elements[e].area;
                }
            }
        }
        self.shown(mesh, &after, &account)
    }

    /// \[CCWG88\] §4's term `R · Σ ΔB_j A_j / Σ A_j` for a scene in which a fraction `capture` of the power
    /// shot reaches diffuse elements (1 in a closed scene with exact form factors):
    /// `capture · Σ ΔB_j A_j / Σ A_j / (1 − ρ_avg · capture)`, the factor capped at `max_factor`.
    pub(crate) fn with_capture(
        &self,
        mesh: &Mesh,
        element_unshot: &[[f64; 3]],
        capture: [f64; 3],
        max_factor: f64,
    ) -> [f64; 3] {
        if self.diffuse_area <= 0.0 {
            return [0.0; 3];
        }
        let sum = diffuse_power(mesh, element_unshot);
        [0, 1, 2].map(|c| {
            let factor = (1.0 / (1.0 - self.mean_reflectance[c] * capture[c])).min(max_factor);
            capture[c] * sum[c] / self.diffuse_area * factor
        })
    }
}

/// Σ ΔB A per channel over the elements that are not mirrors.
fn diffuse_power(mesh: &Mesh, element_unshot: &[[f64; 3]]) -> [f64; 3] {
    let mut sum = [0.0f64; 3];
    for (e, b) in element_unshot.iter().enumerate() {
        if !mesh.attributes.is_mirror(e) {
            for c in 0..3 {
                sum[c] += b[c] * mesh.elements[e].area;
            }
        }
    }
    sum
}

/// Where the power shot so far went, per channel, over every shot of a solve (and
/// its refinement rounds): what the ambient terms measure.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PowerAccount {
    /// Power shot, Σ ΔB A of the shooters.
    pub(crate) shot: [f64; 3],
    /// Power that arrived on diffuse elements, Σ gain / ρ · A, counted only when
    /// overshooting (it divides): overshooting's measured capture.
    pub(crate) received: [f64; 3],
    /// Power the receiving elements gained, Σ gain · A: what they reflected of it.
    pub(crate) reflected: [f64; 3],
}

impl PowerAccount {
    /// The fraction of the power shot that diffuse elements received (1 before any
    /// shot, and at most 1), for overshooting.
    pub(crate) fn fraction_received(&self) -> [f64; 3] {
        [0, 1, 2].map(|c| if self.shot[c] > 0.0 { (self.received[c] / self.shot[c]).min(1.0) } else { 1.0 })
    }
}

/// Vertex radiance `L` plus `ρ_v · ambient / π` on diffuse vertices: `(B + ρ_v · ambient) / π`
/// (\[CCWG88\] §4), unchanged on mirrors.
pub(crate) fn with_ambient(
    receivers: &Receivers,
    mut radiance: Vec<[f64; 3]>,
    ambient_radiosity: [f64; 3],
) -> Vec<[f64; 3]> {
    for r in &receivers.list {
        let ambient = radiance_from_radiosity([0, 1, 2].map(|c| r.reflectance[c] * ambient_radiosity[c]));
        let shown = &mut radiance[r.vertex as usize];
        for c in 0..3 {
            shown[c] += ambient[c];
        }
    }
    radiance
}
