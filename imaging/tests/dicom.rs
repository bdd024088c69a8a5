//! DICOM input: a rendered view written as DICOM (16-bit, uncompressed, with geometry tags) reads
//! back to the same pixels and geometry, the tags winning over the sidecar; compressed or
//! non-16-bit files are refused with the reason.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use dicom_core::{DataElement, PrimitiveValue, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::{InMemDicomObject, meta::FileMetaTableBuilder};
use imaging::geometry::Sidecar;
use imaging::io::read_view;
use imaging::{ImagingError, Projection, RenderOptions, ViewPose, detect, render};

fn write_dicom(path: &std::path::Path, pixels: &[u16], size: [u32; 2], bits: u16, angle: f64) {
    let obj = InMemDicomObject::from_element_iter([
        DataElement::new(
            tags::SOP_CLASS_UID,
            VR::UI,
            uids::DIGITAL_X_RAY_IMAGE_STORAGE_FOR_PROCESSING,
        ),
        DataElement::new(tags::SOP_INSTANCE_UID, VR::UI, "2.25.1234567890"),
        DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(size[1] as u16)),
        DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(size[0] as u16)),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(bits)),
        DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(bits)),
        DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(bits - 1)),
        DataElement::new(
            tags::PIXEL_REPRESENTATION,
            VR::US,
            PrimitiveValue::from(0u16),
        ),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
        DataElement::new(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2"),
        DataElement::new(tags::IMAGER_PIXEL_SPACING, VR::DS, "0.3\\0.3"),
        DataElement::new(tags::DISTANCE_SOURCE_TO_DETECTOR, VR::DS, "1000"),
        // The skin, nearer than the isocentre: not the distance the geometry needs.
        DataElement::new(tags::DISTANCE_SOURCE_TO_PATIENT, VR::DS, "575"),
        DataElement::new(
            tags::DISTANCE_SOURCE_TO_ISOCENTER,
            VR::FL,
            PrimitiveValue::from(650.0f32),
        ),
        DataElement::new(tags::POSITIONER_PRIMARY_ANGLE, VR::DS, format!("{angle}")),
        DataElement::new(
            tags::PIXEL_DATA,
            VR::OW,
            PrimitiveValue::U16(pixels.iter().copied().collect()),
        ),
    ]);
    let file = obj
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap();
    file.write_to_file(path).unwrap();
}

#[test]
fn a_dicom_view_reads_like_its_png_and_detects() {
    let dir = std::env::temp_dir().join(format!("robossis-dicom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let g = common::geometry(Projection::Perspective, -1);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), (-40f64).to_radians());
    let fracture = common::displacement(0.02, [0.01, 0.028], [0.1, -0.07], 0.2);
    let img = render(
        &common::phantom(&fracture).scene(),
        &g,
        &pose,
        &RenderOptions::default(),
    );
    let path = dir.join("view.dcm");
    write_dicom(&path, img.as_raw(), [1024, 1024], 16, -40.0);
    // The sidecar gives what DICOM does not: the marker, the field, which side is proximal. Its
    // pitch is deliberately wrong: the DICOM tag must win.
    let mut side = g.clone();
    side.pixel_pitch_mm = 0.5;
    side.source_to_isocenter_mm = 700.0;
    side.angle_sign = 1;
    std::fs::write(
        dir.join("view.json"),
        serde_json::to_string(&Sidecar {
            geometry: side,
            truth: None,
        })
        .unwrap(),
    )
    .unwrap();
    let (back, sidecar) = read_view(&path).unwrap();
    assert!(back.as_raw() == img.as_raw());
    assert_eq!(sidecar.geometry.pixel_pitch_mm, 0.3);
    assert_eq!(
        sidecar.geometry.source_to_isocenter_mm, 650.0,
        "from DistanceSourceToIsocenter, not DistanceSourceToPatient or the sidecar"
    );
    assert_eq!(
        sidecar.geometry.angle_sign, -1,
        "from PositionerPrimaryAngle"
    );
    let d = detect(&back, &sidecar.geometry).unwrap();
    assert!(
        (d.marker.theta_deg + 40.0).abs() < 0.4,
        "{}",
        d.marker.theta_deg
    );
    // Without a sidecar the marker size is missing, and the error says so.
    std::fs::remove_file(dir.join("view.json")).unwrap();
    let err = read_view(&path).unwrap_err().to_string();
    assert!(
        err.contains("marker size") && err.contains("view.json"),
        "{err}"
    );
    // Eight-bit DICOM is refused.
    let eight = dir.join("eight.dcm");
    write_dicom(&eight, &vec![0u16; 64 * 64 / 2], [64, 64], 8, 30.0);
    assert!(matches!(
        read_view(&eight),
        Err(ImagingError::Format { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}
