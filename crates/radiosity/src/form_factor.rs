//! The equations of the first pass, one function each (docs/method.md).

use std::f64::consts::PI;

/// One delta-area term of the patch-to-vertex form factor, \[WEH89\] / seed Eq. 2:
/// `ΔA · cos θ₁ · cos θ₂ / (π r² + ΔA)`, zero when either cosine is not positive.
///
/// `delta_area` is the shooter's area over the number of samples, approximated by
/// a disk; the `+ ΔA` in the denominator is the exact coaxial-disk form factor
/// and keeps the term finite as r → 0. Visibility is the caller's.
pub fn disk_term(cos_receiver: f64, cos_shooter: f64, distance_squared: f64, delta_area: f64) -> f64 {
    if cos_receiver <= 0.0 || cos_shooter <= 0.0 {
        return 0.0;
    }
    delta_area * cos_receiver * cos_shooter / (PI * distance_squared + delta_area)
}

/// Radiosity a receiver vertex gains from a shot, seed Eq. 3 as corrected in
/// docs/method.md ("The gain, Eq. 3 (corrected)"): `ΔB_v = ρ_v · ΔB_shooter · F(dA_v → A_shooter)`, with ρ_v the
/// reflectance of the *receiver* (the seed's ρ₂, the shooter's, is a slip).
pub fn vertex_gain(receiver_reflectance: [f64; 3], shooter_unshot_radiosity: [f64; 3], form_factor: f64) -> [f64; 3] {
    [0, 1, 2].map(|c| receiver_reflectance[c] * shooter_unshot_radiosity[c] * form_factor)
}

/// Exitance of a one-sided Lambertian emitter of radiance `L_e`: E = π L_e.
pub fn emitted_radiosity(emitted_radiance: [f64; 3]) -> [f64; 3] {
    emitted_radiance.map(|l| PI * l)
}

/// Radiance of a Lambertian surface of radiosity B: L = B/π.
pub fn radiance_from_radiosity(radiosity: [f64; 3]) -> [f64; 3] {
    radiosity.map(|b| b / PI)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_term_is_the_coaxial_disk_form_factor() {
        // A disk of radius R at height h straight above a differential area: F = R²/(h² + R²).
        let (r, h): (f64, f64) = (2.0, 3.0);
        let area = PI * r * r;
        let f = disk_term(1.0, 1.0, h * h, area);
        assert!((f - r * r / (h * h + r * r)).abs() < 1e-15);
        assert_eq!(disk_term(-0.1, 1.0, 1.0, 1.0), 0.0);
        assert_eq!(disk_term(1.0, 0.0, 1.0, 1.0), 0.0);
        assert!(disk_term(1.0, 1.0, 0.0, 1.0).is_finite());
    }

    #[test]
    fn gain_uses_the_receiver_reflectance() {
        let g = vertex_gain([0.5, 0.25, 0.0], [2.0, 2.0, 2.0], 0.5);
        assert_eq!(g, [0.5, 0.25, 0.0]);
    }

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
