//! 2D/3D registration (issue 28) checked against the truth it never sees: the CT mesh it poses
//! is the scenario's fragment resampled and segmented again, not the rendered mesh; the truth
//! is the rendered fragments' poses, and each fragment's anatomical frame is fitted on the CT
//! mesh as the anatomy fits it on the intact bone.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use imaging::image::attenuation::Attenuation;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use robossis::pipeline;
use robossis::pipeline::register;

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// (axis angle deg, origin distance mm) between two frames.
fn off(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.rotation * Vector3::z())
            .angle(&(b.rotation * Vector3::z()))
            .to_degrees(),
        (a.translation.vector - b.translation.vector).norm() * 1e3,
    )
}

#[test]
fn registration_from_the_edges_or_two_degrees_and_two_millimetres_off_finds_the_truth() {
    // The default scenario's views (the gait2392 femur, -45 and 45 deg, pins in view). Each
    // start moves both fragments 2 mm and turns them 2 deg about random directions, about twice
    // what the edge method leaves (1.06 deg, 0.71 mm on the distal axis). The registered axes
    // must land within the 0.3 deg / 0.3 mm of the truth: a bias of the DRR, the CT's
    // resampling or the frames' fit would show here.
    let (s, _) = pipeline::scenario_file::load(Some(&scenario("default.toml"))).unwrap();
    let prep = pipeline::prepare(s, None).unwrap();
    let acq = pipeline::acquire(&prep).unwrap();
    let est = pipeline::estimate(&prep, &acq).unwrap();
    let truth = (acq.marker_from_proximal, acq.marker_from_distal);
    // As the pipeline runs it: started from the edge method's frames (1.06 deg off on the
    // distal axis, the 2D tangent of the bowed shaft), and not refused by its consequence.
    for (got, want) in [
        (est.marker_from_proximal, truth.0),
        (est.marker_from_distal, truth.1),
    ] {
        let (deg, mm) = off(&got, &want);
        assert!(
            deg < 0.3 && mm < 0.3,
            "from the edges: {deg:.3} deg, {mm:.3} mm"
        );
    }
    assert!(
        est.alignment_uncertainty.refusal().is_none(),
        "{:?}",
        est.alignment_uncertainty.refusal()
    );
    let ct = register::ct_fragments(&prep).unwrap();
    let attenuations: Vec<Attenuation> = est
        .views
        .images
        .iter()
        .zip(&est.detections)
        .map(|(image, d)| Attenuation::new(image, d.field))
        .collect();
    let views = register::registration_views(
        &est.views.geometries,
        &attenuations,
        &[&est.detections[0], &est.detections[1]],
        prep.anatomy.model.shaft_radius_m,
    );
    // Three starts, each turned and moved along its own directions (none along an axis).
    let directions = [
        ([1.0, 2.0, -1.0], [-2.0, 1.0, 1.0]),
        ([-1.0, 1.0, 2.0], [1.0, -2.0, 1.0]),
        ([2.0, -1.0, 1.0], [1.0, 1.0, -2.0]),
    ];
    let mut worst = (0.0f64, 0.0f64);
    for (turn_about, shift_along) in &directions {
        let nudge = |frame: &Isometry3<f64>, sign: f64| {
            let unit = |v: &[f64; 3]| Vector3::from(*v).normalize() * sign;
            let turn = UnitQuaternion::from_scaled_axis(unit(turn_about) * 2f64.to_radians());
            let shift = Translation3::from(unit(shift_along) * 2e-3);
            let centre = frame.translation.vector;
            Isometry3::from_parts(
                Translation3::from(centre + shift.vector),
                turn * frame.rotation,
            )
        };
        // The fragments moved in opposite senses, so that their overlap changes too.
        let start = (nudge(&truth.0, 1.0), nudge(&truth.1, -1.0));
        let registered = register::register(&ct, &views, &start).unwrap();
        for (got, want) in [
            (registered.frames.0, truth.0),
            (registered.frames.1, truth.1),
        ] {
            let (deg, mm) = off(&got, &want);
            worst = (worst.0.max(deg), worst.1.max(mm));
        }
    }
    eprintln!("worst over 3 starts: {:.3} deg, {:.3} mm", worst.0, worst.1);
    assert!(worst.0 < 0.3 && worst.1 < 0.3, "{worst:?}");
}
