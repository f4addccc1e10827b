//! The first pass's settings.

use serde::Serialize;

use crate::mirrors::MirrorMode;

/// When the progressive loop stops, and how it samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolverSettings {
    /// Sample points (delta-areas) per shooter; a perfect square is best.
    pub samples: u32,
    /// For receivers in the shooter's near field (closer to its centroid than
    /// [`crate::shoot::NEAR_FIELD_DIAMETERS`] of its diameters), `samples` times this many points.
    pub near_field_factor: u32,
    /// Stop when unshot power falls to this fraction of emitted power.
    pub residual: f64,
    /// Stop after this many shots.
    pub max_shots: u64,
    /// Stop after this many seconds of shooting.
    pub max_seconds: f64,
    pub seed: u64,
    /// How light by way of mirrors is transported (ignored when the scene has no mirrors).
    pub mirrors: MirrorMode,
    /// Most mirror reflections along one path.
    pub mirror_depth: u32,
    /// Overshoot each shot by the shooter's expected gain of the next sweep ([`crate::overshoot`]).
    pub overshoot: bool,
    /// Where radiosity is accumulated. `F64` always, but for the precision study.
    pub accumulation: Accumulation,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            samples: 16,
            near_field_factor: 16,
            residual: 1e-3,
            max_shots: 1_000_000,
            max_seconds: 600.0,
            seed: 0,
            mirrors: MirrorMode::Flux,
            mirror_depth: 8,
            overshoot: false,
            accumulation: Accumulation::F64,
        }
    }
}

/// The floating-point type that radiosity and unshot radiosity are accumulated in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Accumulation {
    /// f64, as docs/method.md requires.
    #[default]
    F64,
    /// Every accumulator rounded to f32 after each addition: f32 arithmetic exactly
    /// (f64 has more than 2·24 + 2 bits, so the double rounding of a sum of two
    /// f32 values is innocuous), kept only to justify the choice of f64 by numbers.
    F32,
}

impl Accumulation {
    /// `value` as this accumulation stores it.
    #[inline]
    pub(crate) fn store(self, value: f64) -> f64 {
        match self {
            Accumulation::F64 => value,
            Accumulation::F32 => value as f32 as f64,
        }
    }
}
