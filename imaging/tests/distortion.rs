//! Image-intensifier distortion: a calibration-grid shot recovers the model the renderer used,
//! the correction gives back the undistorted image, and the chain's axes on corrected views are
//! as good as on views with no distortion. All on the project's own renders of the cylinder
//! phantom (an idealized shape).

#![allow(clippy::unwrap_used)]

mod common;

use imaging::calibrate::{Correction, correct};
use imaging::calibrate::{GridPlate, GridShot, calibrate, render_grid};
use imaging::render::compare_maps;
use imaging::{Distortion, Method, Projection, RenderOptions, ViewPose, render, triangulate};
use nalgebra::Vector3;

/// A correction's shape error limit, px: a fifth of a pixel, under a tenth of the 2.6 px that
/// the 0.5 mm fracture-end target is at the detector (magnification 1.54, 0.3 mm pixels).
const SHAPE_PX: f64 = 0.2;
/// Scale limit, ppm: 500 ppm of 100 mm is 0.05 mm, a tenth of the target.
const SCALE_PPM: f64 = 500.0;
/// Turn limit, deg: 0.05 deg about the central ray moves a point 100 mm off it by 0.09 mm.
const TURN_DEG: f64 = 0.05;

fn intensifier(g: &imaging::ViewGeometry) -> Distortion {
    Distortion::of_intensifier(g, 6.0, 2.0, [4.0, -3.0]).unwrap()
}

/// Calibrate a shot of a plate read as `pitch_mm` with 2 mm beads.
fn fit(
    shot: &imaging::Image16,
    g: &imaging::ViewGeometry,
    pitch_mm: f64,
) -> Result<imaging::calibrate::GridCalibration, imaging::ImagingError> {
    calibrate(&GridShot {
        image: shot,
        geometry: g,
        plate: &GridPlate {
            pitch_mm,
            ..plate()
        },
    })
}

fn plate() -> GridPlate {
    GridPlate {
        pitch_mm: 10.0,
        bead_diameter_mm: 2.0,
        offset_mm: [1.3, -2.1],
        rotation_rad: 3f64.to_radians(),
    }
}

#[test]
fn a_grid_shot_recovers_the_intensifiers_distortion() {
    let g = common::geometry(Projection::Perspective, 1);
    let truth = intensifier(&g);
    let shot = render_grid(
        &plate(),
        &g,
        &RenderOptions {
            distortion: Some(truth),
            ..RenderOptions::default()
        },
    );
    let found = fit(&shot, &g, 10.0).unwrap();
    let difference = compare_maps(&found.correction, &truth, &g);
    eprintln!(
        "grid: {} of {} beads, degree {}, rms {:.3} px (affine lattice {:.2} px), coverage {:.2}, shift up to {:.1} px; against the truth {difference:?}",
        found.beads_used,
        found.beads_found,
        found.degree,
        found.fit_rms_px,
        found.affine_rms_px,
        found.coverage,
        found.largest_shift_px,
    );
    // The shot's distortion is tens of pixels. The fitted correction's ideal plane matches the
    // truth's in shape within SHAPE_PX everywhere in the field, and in scale and turn (the
    // fit's convention, held at the principal point) within what the geometry tolerates.
    assert!(found.largest_shift_px > 20.0);
    assert!(found.affine_rms_px > 20.0 * found.fit_rms_px);
    assert!(found.fit_rms_px < 0.1, "{}", found.fit_rms_px);
    assert!(difference.shape_px < SHAPE_PX, "{difference:?}");
    assert!(difference.scale_ppm.abs() < SCALE_PPM, "{difference:?}");
    assert!(difference.turn_deg.abs() < TURN_DEG, "{difference:?}");
    assert!(found.coverage > 0.95);
}

#[test]
fn a_shot_without_a_grid_is_refused_with_the_reason() {
    let g = common::geometry(Projection::Perspective, 1);
    let scene = common::phantom(&common::displacement(0.0, [0.0, 0.0], [0.0, 0.0], 0.0)).scene();
    let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.5);
    let image = render(&scene, &g, &pose, &RenderOptions::default());
    let err = fit(&image, &g, 10.0).unwrap_err().to_string();
    assert!(err.contains("calibration grid"), "{err}");
    // A grid shot read with the wrong pitch names the spacing it saw.
    let shot = render_grid(&plate(), &g, &RenderOptions::default());
    let err = fit(&shot, &g, 20.0).unwrap_err().to_string();
    eprintln!("{err}");
    assert!(err.contains("px apart") && err.contains("66.7 px"), "{err}");
}

#[test]
fn an_undistorted_grid_gives_a_model_that_moves_nothing() {
    let g = common::geometry(Projection::Perspective, 1);
    let shot = render_grid(&plate(), &g, &RenderOptions::default());
    let found = fit(&shot, &g, 10.0).unwrap();
    eprintln!(
        "flat grid: shift up to {:.3} px, rms {:.3}",
        found.largest_shift_px, found.fit_rms_px
    );
    assert!(found.largest_shift_px < 0.1, "{}", found.largest_shift_px);
}

#[test]
fn corrected_views_give_the_axes_of_undistorted_ones() {
    let fracture = common::displacement(0.006, [0.004, -0.003], [0.03, -0.02], 0.0);
    let scene = common::phantom(&fracture).scene();
    let mp = common::marker_from_proximal();
    let md = mp * fracture;
    // [no distortion, distorted as seen, distorted and corrected]: the axes' errors (deg, mm),
    // or the refusal.
    let mut errors = Vec::new();
    for case in 0..3 {
        let mut views = Vec::new();
        for theta in [-45.0f64, 45.0] {
            let g = common::geometry(Projection::Perspective, theta.signum() as i8);
            let pose = ViewPose::from_angle(&g, &common::isocenter(), theta.to_radians());
            let distortion = (case > 0).then(|| intensifier(&g));
            let image = render(
                &scene,
                &g,
                &pose,
                &RenderOptions {
                    distortion,
                    seed: 7,
                    ..RenderOptions::default()
                },
            );
            let (image, g) = if case == 2 {
                let c = correct(&Correction {
                    image: &image,
                    geometry: &g,
                    map: &intensifier(&g),
                });
                (c.image, c.geometry)
            } else {
                (image, g)
            };
            views.push((g.clone(), imaging::detect(&image, &g)));
        }
        let outcome = match (&views[0].1, &views[1].1) {
            (Ok(a), Ok(b)) => {
                let t =
                    triangulate([(&views[0].0, a), (&views[1].0, b)], Method::Perspective).unwrap();
                let direction = t
                    .proximal
                    .direction
                    .angle(&(mp.rotation * Vector3::z()))
                    .max(t.distal.direction.angle(&(md.rotation * Vector3::z())))
                    .to_degrees();
                let point = ((t.proximal.point_in_marker.coords - mp.translation.vector).norm())
                    .max((t.distal.point_in_marker.coords - md.translation.vector).norm())
                    * 1e3;
                Ok((direction, point))
            }
            (Err(e), _) | (_, Err(e)) => Err(e.to_string()),
        };
        eprintln!("case {case}: {outcome:?}");
        errors.push(outcome);
    }
    let (plain_dir, plain_pt) = errors[0].clone().unwrap();
    let (fixed_dir, fixed_pt) = errors[2].clone().unwrap();
    // The distortion spoils the view (refused, or the axes well off); the correction gives back
    // the undistorted accuracy.
    match &errors[1] {
        Err(refusal) => assert!(refusal.contains("refused"), "{refusal}"),
        Ok((_, seen_pt)) => assert!(
            *seen_pt > 2.0 * plain_pt.max(0.3),
            "{seen_pt} vs {plain_pt}"
        ),
    }
    assert!(fixed_pt < plain_pt + 0.3, "{fixed_pt} vs {plain_pt}");
    assert!(fixed_dir < plain_dir + 0.2, "{fixed_dir} vs {plain_dir}");
}

#[test]
fn regression_dark_patches_in_a_grid_shot_hid_every_bead() {
    // A grid shot with black patches in the field (dead detector regions, or metal left in the
    // beam): the brightest thousandth of the field was theirs, the beads fell below half of it
    // and none was found. The beads' level is now split off below anything darker.
    let g = common::geometry(Projection::Perspective, 1);
    let truth = intensifier(&g);
    let mut shot = render_grid(
        &plate(),
        &g,
        &RenderOptions {
            distortion: Some(truth),
            ..RenderOptions::default()
        },
    );
    for (x0, y0) in [(300u32, 200u32), (600, 650), (450, 480)] {
        for y in y0..y0 + 40 {
            for x in x0..x0 + 25 {
                shot.put_pixel(x, y, image::Luma([0]));
            }
        }
    }
    let found = fit(&shot, &g, 10.0).unwrap();
    let difference = compare_maps(&found.correction, &truth, &g);
    assert!(found.beads_used > 550, "{}", found.beads_used);
    assert!(difference.shape_px < SHAPE_PX, "{difference:?}");
}

#[test]
fn a_folding_map_is_found_in_the_field_and_a_rising_one_is_not() {
    let g = common::geometry(Projection::Perspective, 1);
    let folding = Distortion {
        radial: [-0.4, 0.0],
        ..intensifier(&g)
    };
    // 1 - 1.2 rho^2 turns at rho = 0.91, inside the field.
    assert!(imaging::render::fold_in_field(&folding, &g).is_some());
    assert!(imaging::render::fold_in_field(&intensifier(&g), &g).is_none());
}
