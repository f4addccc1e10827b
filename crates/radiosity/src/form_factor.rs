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
}
