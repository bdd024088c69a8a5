//! Views as files: takes a path, gives the transmission image and its sidecar (16-bit PNG with
//! a JSON sidecar, or an uncompressed DICOM with the sidecar filling what it does not say);
//! writes PNG views atomically.

pub mod dicom;
pub mod view_file;

pub use dicom::{is_dicom, read_dicom_view};
pub use view_file::{png_bytes, read_view, write_atomic, write_view};
