//! Error metrics of a test image (or vertex solution) against a reference:
//! RMSE, relative MSE and mean absolute relative error, per channel and overall,
//! and a false-colour map of the relative error.
//!
//! The relative metrics divide by `r² + ε` and `r + ε` with [`EPSILON`] = 0.01 (in
//! units of radiance), the convention of pbrt's and Mitsuba's tools, so that black
//! reference pixels do not dominate. The LDR perceptual metric is NVIDIA's FLIP
//! [Andersson et al. 2020] through the `nv-flip` crate ([`flip_mean`]).

use serde::Serialize;

/// The ε of the relative metrics, in the units of the values compared.
pub const EPSILON: f64 = 0.01;

/// Metrics of one channel (or of all pooled).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ChannelMetrics {
    /// √(mean (x − r)²).
    pub rmse: f64,
    /// mean (x − r)² / (r² + ε).
    pub rel_mse: f64,
    /// mean |x − r| / (r + ε).
    pub mean_abs_rel: f64,
    /// Σ x / Σ r: the test's mean over the reference's, whether it is as bright on
    /// average (1 where it is, 0 where the reference is all zero).
    pub mean_ratio: f64,
}

/// Metrics per channel (R, G, B) and over all channels pooled.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Metrics {
    pub channels: [ChannelMetrics; 3],
    pub overall: ChannelMetrics,
    /// Values compared per channel.
    pub count: usize,
}

/// The values do not match in number, or are not finite.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsError(pub String);

impl std::fmt::Display for MetricsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for MetricsError {}

/// Mean LDR FLIP [Andersson et al. 2020] of a test image against a reference, both
/// linear radiance, `width × height`, shown as the PNGs are (scaled by 2^`exposure`,
/// clamped, sRGB-encoded), at FLIP's default 67 pixels per degree (a 0.7 m wide
/// 4K monitor seen from 0.7 m). 0 for identical images, up to 1.
pub fn flip_mean(
    test: &[[f32; 3]],
    reference: &[[f32; 3]],
    width: u32,
    height: u32,
    exposure: f64,
) -> Result<f64, MetricsError> {
    let pixels = width as usize * height as usize;
    if test.len() != pixels || reference.len() != pixels || pixels == 0 {
        return Err(MetricsError(format!(
            "FLIP needs two {width}x{height} images, found {} and {} pixels",
            test.len(),
            reference.len()
        )));
    }
    let ldr = |image: &[[f32; 3]]| -> nv_flip::FlipImageRgb8 {
        let bytes: Vec<u8> =
            image.iter().flat_map(|p| p.map(|v| espelho_output::to_srgb8(v as f64, exposure))).collect();
        nv_flip::FlipImageRgb8::with_data(width, height, &bytes)
    };
    let error = nv_flip::flip(ldr(reference), ldr(test), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    Ok(nv_flip::FlipPool::from_image(&error).mean() as f64)
}

/// Compares two RGB value lists (pixels or vertices) of the same length.
pub fn compare<T: Into<f64> + Copy>(test: &[[T; 3]], reference: &[[T; 3]]) -> Result<Metrics, MetricsError> {
    if test.len() != reference.len() {
        return Err(MetricsError(format!("{} values against a reference of {}", test.len(), reference.len())));
    }
    if test.is_empty() {
        return Err(MetricsError("nothing to compare".into()));
    }
    // Per channel: squared, relative squared and absolute relative error; Σ x, Σ r.
    let mut sums = [[0.0f64; 5]; 3];
    for (x, r) in test.iter().zip(reference) {
        for c in 0..3 {
            let (x, r): (f64, f64) = (x[c].into(), r[c].into());
            if !x.is_finite() || !r.is_finite() {
                return Err(MetricsError(format!("a non-finite value ({x} against {r})")));
            }
            let d = x - r;
            sums[c][0] += d * d;
            sums[c][1] += d * d / (r * r + EPSILON);
            sums[c][2] += d.abs() / (r.abs() + EPSILON);
            sums[c][3] += x;
            sums[c][4] += r;
        }
    }
    let n = test.len() as f64;
    let channel = |s: [f64; 5], n: f64| ChannelMetrics {
        rmse: (s[0] / n).sqrt(),
        rel_mse: s[1] / n,
        mean_abs_rel: s[2] / n,
        mean_ratio: if s[4] != 0.0 { s[3] / s[4] } else { 0.0 },
    };
    let pooled = [0, 1, 2, 3, 4].map(|k| sums.iter().map(|s| s[k]).sum::<f64>());
    Ok(Metrics { channels: sums.map(|s| channel(s, n)), overall: channel(pooled, 3.0 * n), count: test.len() })
}

/// The relMSE that a noisy reference's own noise adds, in expectation, to every
/// relMSE measured against it: mean over pixels and channels of σ²/(r² + ε), σ² the
/// variance of each reference pixel's mean (the path tracer's `variance.exr`).
/// For a test image x independent of the reference r̂ = r + n,
/// E[(x − r̂)²] = (x − r)² + σ², so relMSE(x, r̂) ≈ relMSE(x, r) + this (the weight uses
/// r̂ for r, a second-order difference). Errors on unequal lengths, an empty image or
/// a non-finite variance (a reference of fewer than two samples).
pub fn reference_noise_rel_mse<T: Into<f64> + Copy>(
    reference: &[[T; 3]],
    variance: &[[T; 3]],
) -> Result<f64, MetricsError> {
    if reference.len() != variance.len() {
        return Err(MetricsError(format!(
            "a variance of {} values for a reference of {}",
            variance.len(),
            reference.len()
        )));
    }
    if reference.is_empty() {
        return Err(MetricsError("nothing to compare".into()));
    }
    let mut sum = 0.0;
    for (r, v) in reference.iter().zip(variance) {
        for c in 0..3 {
            let (r, v): (f64, f64) = (r[c].into(), v[c].into());
            if !v.is_finite() || !r.is_finite() {
                return Err(MetricsError(format!("a non-finite variance or value ({v} at {r})")));
            }
            sum += v / (r * r + EPSILON);
        }
    }
    Ok(sum / (3 * reference.len()) as f64)
}

/// A false-colour map of the relative error |x − r| / (r + ε) (mean over channels),
/// on a log scale from 10⁻³ (dark blue) through 10⁻² and 10⁻¹ to 1 and above (red).
/// Precondition: equal lengths.
pub fn error_map<T: Into<f64> + Copy>(test: &[[T; 3]], reference: &[[T; 3]]) -> Vec<[u8; 3]> {
    test.iter()
        .zip(reference)
        .map(|(x, r)| {
            let e = (0..3)
                .map(|c| {
                    let (x, r): (f64, f64) = (x[c].into(), r[c].into());
                    (x - r).abs() / (r.abs() + EPSILON)
                })
                .sum::<f64>()
                / 3.0;
            false_colour(((e.max(1e-12).log10() + 3.0) / 3.0).clamp(0.0, 1.0))
        })
        .collect()
}

/// A blue–cyan–green–yellow–red ramp for t in [0, 1].
pub fn false_colour(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [[0.0, 0.0, 0.5], [0.0, 0.7, 1.0], [0.1, 0.8, 0.1], [1.0, 0.9, 0.0], [0.9, 0.0, 0.0]];
    let x = t.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    [0, 1, 2].map(|c| ((STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f) * 255.0).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_no_error() {
        let a = [[0.5f32, 1.0, 2.0], [0.0, 3.0, 1e-3]];
        let m = compare(&a, &a).unwrap();
        assert_eq!(m.overall, ChannelMetrics { mean_ratio: 1.0, ..ChannelMetrics::default() });
        assert_eq!(m.count, 2);
    }

    /// A reference made as the mean of 64 noisy samples of known values: the relMSE of
    /// the exact image against it must match the predicted noise term. Over 3 × 20 000
    /// values the relative spread of the measured mean of d²/(r² + ε) is about
    /// √(2/60 000) ≈ 0.6%, so 3% is five of its standard deviations.
    #[test]
    fn the_reference_noise_term_predicts_the_error_of_an_exact_image() {
        let (n, samples, sigma) = (20_000usize, 64usize, 0.3f64);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let exact: Vec<[f64; 3]> = (0..n).map(|i| [0.5 + (i % 7) as f64 * 0.1, 1.0, 2.0]).collect();
        let (mut reference, mut variance) = (Vec::new(), Vec::new());
        for x in &exact {
            let mut mean = [0.0; 3];
            let mut square = [0.0; 3];
            for _ in 0..samples {
                for c in 0..3 {
                    // Uniform noise of standard deviation sigma.
                    let v = x[c] + sigma * 3f64.sqrt() * (2.0 * uniform() - 1.0);
                    mean[c] += v / samples as f64;
                    square[c] += v * v / samples as f64;
                }
            }
            let var_of_mean = [0, 1, 2]
                .map(|c| (square[c] - mean[c] * mean[c]) * samples as f64 / (samples - 1) as f64 / samples as f64);
            reference.push(mean);
            variance.push(var_of_mean);
        }
        let predicted = reference_noise_rel_mse(&reference, &variance).unwrap();
        let measured = compare(&exact, &reference).unwrap().overall.rel_mse;
        assert!((measured / predicted - 1.0).abs() < 0.03, "measured {measured}, predicted {predicted}");
        assert!(reference_noise_rel_mse(&reference, &variance[1..]).is_err());
    }

    #[test]
    fn hand_computed_values() {
        // Two pixels; only the red channel differs: +0.1 on a reference of 1, −1 on a reference of 0.
        let reference = [[1.0f64, 2.0, 3.0], [0.0, 2.0, 3.0]];
        let test = [[1.1f64, 2.0, 3.0], [-1.0, 2.0, 3.0]];
        let m = compare(&test, &reference).unwrap();
        let r = m.channels[0];
        assert!((r.rmse - ((0.01 + 1.0) / 2.0f64).sqrt()).abs() < 1e-12);
        assert!((r.rel_mse - (0.01 / (1.0 + EPSILON) + 1.0 / EPSILON) / 2.0).abs() < 1e-9);
        assert!((r.mean_abs_rel - (0.1 / (1.0 + EPSILON) + 1.0 / EPSILON) / 2.0).abs() < 1e-9);
        // Red: 0.1 against 1 in all.
        assert!((r.mean_ratio - 0.1).abs() < 1e-12);
        assert_eq!(m.channels[1], ChannelMetrics { mean_ratio: 1.0, ..ChannelMetrics::default() });
        // Over the six: 10.1 against 11.
        assert!((m.overall.mean_ratio - 10.1 / 11.0).abs() < 1e-12);
        // Pooled over the six values: the red sums over six.
        assert!((m.overall.rmse - ((0.01 + 1.0) / 6.0f64).sqrt()).abs() < 1e-12);
        assert!((m.overall.rel_mse - r.rel_mse / 3.0).abs() < 1e-12);
    }

    #[test]
    fn a_constant_offset_gives_rmse_equal_to_the_offset() {
        let reference: Vec<[f32; 3]> = (0..100).map(|i| [i as f32, 0.5, 2.0]).collect();
        let test: Vec<[f32; 3]> = reference.iter().map(|p| p.map(|c| c + 0.25)).collect();
        let m = compare(&test, &reference).unwrap();
        for c in m.channels {
            assert!((c.rmse - 0.25).abs() < 1e-6);
        }
    }

    #[test]
    fn mismatched_or_non_finite_inputs_are_errors() {
        assert!(compare(&[[1.0f32; 3]], &[[1.0f32; 3], [1.0; 3]]).is_err());
        assert!(compare(&[[f32::NAN, 0.0, 0.0]], &[[1.0f32; 3]]).is_err());
        assert!(compare::<f32>(&[], &[]).is_err());
    }

    #[test]
    fn flip_is_zero_for_identical_images_and_grows_with_the_difference() {
        let (w, h) = (32u32, 32u32);
        let grey: Vec<[f32; 3]> = vec![[0.2; 3]; (w * h) as usize];
        assert_eq!(flip_mean(&grey, &grey, w, h, 0.0).unwrap(), 0.0);
        // Black against white is FLIP's largest colour difference; a small change is far below it.
        let black = vec![[0.0f32; 3]; (w * h) as usize];
        let white = vec![[1.0f32; 3]; (w * h) as usize];
        let largest = flip_mean(&black, &white, w, h, 0.0).unwrap();
        let slight: Vec<[f32; 3]> = grey.iter().map(|p| p.map(|v| v * 1.05)).collect();
        let small = flip_mean(&slight, &grey, w, h, 0.0).unwrap();
        let larger: Vec<[f32; 3]> = grey.iter().map(|p| p.map(|v| v * 2.0)).collect();
        let medium = flip_mean(&larger, &grey, w, h, 0.0).unwrap();
        assert!(largest > 0.9 && largest <= 1.0, "{largest}");
        assert!(0.0 < small && small < medium && medium < largest, "{small} {medium} {largest}");
        assert!(flip_mean(&grey[1..], &grey, w, h, 0.0).is_err());
    }

    #[test]
    fn the_error_map_runs_from_blue_to_red() {
        let reference = [[1.0f32; 3], [1.0; 3], [1.0; 3]];
        let test = [[1.0f32; 3], [1.05; 3], [3.0; 3]];
        let map = error_map(&test, &reference);
        assert_eq!(map[0], false_colour(0.0));
        assert!(map[2][0] > 200 && map[2][2] < 50, "large errors are red: {:?}", map[2]);
        assert!(map[1] != map[0] && map[1] != map[2]);
    }
}
