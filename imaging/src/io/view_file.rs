//! Reading and writing views: a 16-bit PNG and its JSON sidecar (`<image>.json`), written
//! atomically (temporary file, then rename).

use std::path::{Path, PathBuf};

use crate::error::ImagingError;
use crate::geometry::sidecar::{Sidecar, sidecar_path};
use crate::image::transmission::Image16;

/// Write `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ImagingError> {
    let io = |source| ImagingError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = path.with_extension(format!(
        "{}.tmp{}",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

/// Encode an image as PNG bytes.
pub fn png_bytes(image: &Image16) -> Result<Vec<u8>, ImagingError> {
    let mut out = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| ImagingError::Decode {
            path: PathBuf::from("<memory>"),
            message: e.to_string(),
        })?;
    Ok(out.into_inner())
}

/// Write a view: the PNG and its sidecar.
pub fn write_view(
    image_path: &Path,
    image: &Image16,
    sidecar: &Sidecar,
) -> Result<(), ImagingError> {
    let json = serde_json::to_vec_pretty(sidecar).map_err(|e| ImagingError::Sidecar {
        path: sidecar_path(image_path),
        problem: e.to_string(),
    })?;
    write_atomic(image_path, &png_bytes(image)?)?;
    write_atomic(&sidecar_path(image_path), &json)
}

/// Read a view: a 16-bit grayscale PNG and its validated sidecar, or a DICOM file (its own
/// geometry tags, completed by the sidecar).
pub fn read_view(image_path: &Path) -> Result<(Image16, Sidecar), ImagingError> {
    if crate::io::dicom::is_dicom(image_path) {
        return crate::io::dicom::read_dicom_view(image_path);
    }
    let side = sidecar_path(image_path);
    let text = std::fs::read_to_string(&side).map_err(|e| ImagingError::Sidecar {
        path: side.clone(),
        problem: format!(
            "cannot read the sidecar the image needs ({e}); it holds the C-arm geometry of the view"
        ),
    })?;
    let sidecar: Sidecar = serde_json::from_str(&text).map_err(|e| ImagingError::Sidecar {
        path: side.clone(),
        problem: format!("line {}, column {}: {e}", e.line(), e.column()),
    })?;
    sidecar
        .geometry
        .validate()
        .map_err(|(field, problem)| ImagingError::Sidecar {
            path: side.clone(),
            problem: format!("{field}: {problem}"),
        })?;
    let bytes = std::fs::read(image_path).map_err(|source| ImagingError::Io {
        path: image_path.to_path_buf(),
        source,
    })?;
    let decoded = image::load_from_memory(&bytes).map_err(|e| ImagingError::Decode {
        path: image_path.to_path_buf(),
        message: e.to_string(),
    })?;
    let image = match decoded {
        image::DynamicImage::ImageLuma16(img) => img,
        other => {
            return Err(ImagingError::Format {
                path: image_path.to_path_buf(),
                found: format!("{:?}", other.color()),
            });
        }
    };
    Ok((image, sidecar))
}
