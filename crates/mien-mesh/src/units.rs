//! Length units of mesh files and automatic unit detection.
//!
//! Objective: decide which length unit the coordinates of a loaded file are in, so that
//! they can be converted to millimetres (the unit of every [`crate::TriangleMesh`]).
//!
//! Input: the `n × 3` raw file coordinates (unit unknown), summarised by the diagonal of
//! their axis-aligned bounding box. Output: a [`LengthUnit`] guess.
//!
//! The heuristic assumes a face-like object: a face or head scan measures roughly
//! 80–600 mm along its bounding-box diagonal (a face mask ≈ 150–250 mm, a full head with
//! neck ≈ 300–450 mm, a bust up to ≈ 600 mm). The same object therefore has a diagonal of
//! 0.08–0.6 in metres, 8–60 in centimetres and 80–600 in millimetres. The decision
//! thresholds sit between those ranges (roughly at their geometric midpoints):
//!
//! | raw diagonal `d`          | guess       |
//! |---------------------------|-------------|
//! | `d < 2.5`                 | metres      |
//! | `2.5 ≤ d < 75`            | centimetres |
//! | `d ≥ 75`                  | millimetres |
//!
//! The guess is only a default: an explicit [`UnitChoice::Fixed`] always wins. A result
//! whose converted diagonal lies outside 50–1000 mm is flagged as implausible so the UI
//! can ask the user.

/// Raw diagonal below which coordinates are taken to be metres.
pub const METRE_MAX_DIAGONAL: f32 = 2.5;
/// Raw diagonal below which (and at or above [`METRE_MAX_DIAGONAL`]) coordinates are
/// taken to be centimetres; at or above it they are millimetres.
pub const CENTIMETRE_MAX_DIAGONAL: f32 = 75.0;
/// Plausible range of a face-like object's diagonal in millimetres, used for warnings.
pub const PLAUSIBLE_DIAGONAL_MM: std::ops::RangeInclusive<f32> = 50.0..=1000.0;

/// A length unit a mesh file can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum LengthUnit {
    /// Millimetres (factor 1 to mm). The unit of all in-memory meshes.
    #[default]
    Millimetre,
    /// Centimetres (factor 10 to mm).
    Centimetre,
    /// Metres (factor 1000 to mm). The unit of glTF by specification.
    Metre,
}

impl LengthUnit {
    /// All units, largest last.
    pub const ALL: [LengthUnit; 3] = [
        LengthUnit::Millimetre,
        LengthUnit::Centimetre,
        LengthUnit::Metre,
    ];

    /// Millimetres per one of this unit (1, 10 or 1000).
    pub fn mm_per_unit(self) -> f32 {
        match self {
            LengthUnit::Millimetre => 1.0,
            LengthUnit::Centimetre => 10.0,
            LengthUnit::Metre => 1000.0,
        }
    }

    /// Short symbol: "mm", "cm", "m".
    pub fn symbol(self) -> &'static str {
        match self {
            LengthUnit::Millimetre => "mm",
            LengthUnit::Centimetre => "cm",
            LengthUnit::Metre => "m",
        }
    }
}

impl std::fmt::Display for LengthUnit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.symbol())
    }
}

/// How the unit of a file is chosen when loading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum UnitChoice {
    /// Use the format's declared unit where it has one (glTF: metres), otherwise the
    /// size heuristic [`detect_length_unit`].
    #[default]
    Auto,
    /// Interpret the coordinates in this unit, whatever the file or heuristic says.
    Fixed(LengthUnit),
}

/// Where the unit that was applied to a loaded mesh came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UnitSource {
    /// Guessed from the bounding-box size ([`detect_length_unit`]).
    Detected,
    /// Declared by the file format (glTF is metres by specification).
    FormatSpecification,
    /// Forced by the caller ([`UnitChoice::Fixed`]).
    Override,
}

/// Guesses the unit of raw coordinates from their bounding-box diagonal (see the module
/// documentation for the thresholds). A non-finite or zero diagonal gives millimetres.
pub fn detect_length_unit(raw_diagonal: f32) -> LengthUnit {
    if !raw_diagonal.is_finite() || raw_diagonal <= 0.0 {
        LengthUnit::Millimetre
    } else if raw_diagonal < METRE_MAX_DIAGONAL {
        LengthUnit::Metre
    } else if raw_diagonal < CENTIMETRE_MAX_DIAGONAL {
        LengthUnit::Centimetre
    } else {
        LengthUnit::Millimetre
    }
}

/// Whether a diagonal in millimetres is plausible for a face-like object.
pub fn is_plausible_face_diagonal_mm(diagonal_mm: f32) -> bool {
    PLAUSIBLE_DIAGONAL_MM.contains(&diagonal_mm)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds() {
        assert_eq!(detect_length_unit(0.25), LengthUnit::Metre);
        assert_eq!(detect_length_unit(25.0), LengthUnit::Centimetre);
        assert_eq!(detect_length_unit(250.0), LengthUnit::Millimetre);
        assert_eq!(detect_length_unit(f32::NAN), LengthUnit::Millimetre);
        assert_eq!(detect_length_unit(0.0), LengthUnit::Millimetre);
    }
}
