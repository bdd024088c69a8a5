//! Errors of the imaging crate.

use std::path::PathBuf;

/// Why an image could not be rendered, read, detected or triangulated.
#[derive(Debug, thiserror::Error)]
pub enum ImagingError {
    /// A surface mesh cannot be used.
    #[error("mesh {origin}: {problem}")]
    BadMesh {
        /// The file or source.
        origin: String,
        /// What is wrong.
        problem: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// An image file is not a readable PNG (or DICOM).
    #[error("{path}: not a readable image: {message}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's words.
        message: String,
    },
    /// The image is not 16-bit grayscale.
    #[error("{path}: the image is {found}; expected 16-bit grayscale transmission")]
    Format {
        /// The file.
        path: PathBuf,
        /// What it is.
        found: String,
    },
    /// The sidecar is missing or malformed.
    #[error("{path}: {problem}")]
    Sidecar {
        /// The sidecar file.
        path: PathBuf,
        /// What is wrong, with the field.
        problem: String,
    },
    /// Image and sidecar disagree in size.
    #[error("the image is {}x{} px but its sidecar says {}x{}", image[0], image[1], sidecar[0], sidecar[1])]
    SizeMismatch {
        /// Image size.
        image: [u32; 2],
        /// Sidecar size.
        sidecar: [u32; 2],
    },
    /// No circular field could be found.
    #[error("no circular field of view found in the image (and the sidecar gives none)")]
    NoField,
    /// The coin was not found.
    #[error("no coin found: {reason}")]
    NoMarker {
        /// Why.
        reason: String,
    },
    /// No calibration grid was found in a grid shot.
    #[error("no calibration grid found: {reason}")]
    NoGrid {
        /// Why.
        reason: String,
    },
    /// Something was found but its quality is below what an answer needs.
    #[error("{item} refused: {figure}")]
    Refused {
        /// What was refused (`coin`, `proximal fragment`, ...).
        item: String,
        /// The figure, its value and the limit.
        figure: String,
    },
    /// Fewer than two fragments.
    #[error("found {found} bone fragment(s) in the field; two are needed (proximal and distal)")]
    Fragments {
        /// How many.
        found: usize,
    },
    /// Bone was found but a fragment's fracture end was not.
    #[error("the {fragment} fragment's fracture end was not found: {reason}")]
    NoFractureEnd {
        /// Which fragment (`proximal`, `distal`).
        fragment: String,
        /// Why, in the image's terms.
        reason: String,
    },
    /// The two views cannot be triangulated.
    #[error("cannot triangulate: {reason}")]
    Degenerate {
        /// Why, with numbers.
        reason: String,
    },
}
