//! Imaging against known truth: geometry round trips, deterministic rendering, the coin's angle
//! (ours and the paper's) at the paper's angles, shaft axes from two views, and every bad input.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use imaging::geometry::Sidecar;
use imaging::io::{read_view, write_view};
use imaging::{
    ImagingError, Method, Projection, RenderOptions, ViewPose, detect, render, triangulate,
};
use nalgebra::{Point3, Vector3};

fn default_fracture() -> nalgebra::Isometry3<f64> {
    common::displacement(0.02, [0.010, 0.028], [0.1, -0.07], 0.2)
}

#[test]
fn rays_and_projection_round_trip() {
    for projection in [Projection::Perspective, Projection::Parallel] {
        let g = common::geometry(projection, 1);
        let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.4);
        for p in [
            Point3::new(0.01, -0.02, 0.03),
            Point3::new(0.1, 0.05, -0.04),
            common::isocenter(),
        ] {
            let px = pose.project(&g, &p).unwrap();
            let (o, d) = pose.ray(&g, px[0], px[1]);
            // The ray through the projected pixel passes through the point.
            let off = (p - o) - d * (p - o).dot(&d);
            assert!(off.norm() < 1e-12, "{projection:?}: {}", off.norm());
        }
        // The central ray hits the principal point.
        let px = pose.project(&g, &common::isocenter()).unwrap();
        assert!((px[0] - 512.0).abs() < 1e-9 && (px[1] - 512.0).abs() < 1e-9);
    }
    // At angle 0 the detector's u runs along +X and v along -Y.
    let g = common::geometry(Projection::Perspective, 1);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.0);
    let a = pose.project(&g, &common::isocenter()).unwrap();
    let b = pose
        .project(&g, &(common::isocenter() + Vector3::new(0.01, 0.01, 0.0)))
        .unwrap();
    assert!(b[0] > a[0] && b[1] < a[1]);
    // Magnification 1000/650 at the isocentre: 10 mm is 51.28 px at 0.3 mm pitch.
    assert!((b[0] - a[0] - 10.0 * 1000.0 / 650.0 / 0.3).abs() < 1e-9);
}

#[test]
fn rendering_is_deterministic_whatever_the_thread_count() {
    let g = common::geometry(Projection::Perspective, 1);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.5);
    let scene = common::phantom(&default_fracture()).scene();
    let options = RenderOptions {
        seed: 7,
        ..RenderOptions::default()
    };
    let a = render(&scene, &g, &pose, &options);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = one.install(|| render(&scene, &g, &pose, &options));
    assert!(a.as_raw() == b.as_raw());
    let c = render(&scene, &g, &pose, &RenderOptions { seed: 8, ..options });
    assert!(a.as_raw() != c.as_raw(), "the seed must change the noise");
    // Outside the field the image is black; the unattenuated beam inside is near 65535.
    assert_eq!(a.get_pixel(2, 2)[0], 0);
    let noiseless = render(
        &scene,
        &g,
        &pose,
        &RenderOptions {
            photons_per_pixel: 0.0,
            blur_sigma_px: 0.0,
            ..options
        },
    );
    assert_eq!(
        noiseless.get_pixel(995, 512)[0],
        65535,
        "air beside the thigh"
    );
}

/// The Beer-Lambert value through the coin's centre face-on is exp(-mu t).
#[test]
fn coin_attenuation_is_beer_lambert() {
    let mut g = common::geometry(Projection::Parallel, 1);
    g.field_of_view_diameter_mm = None;
    let pose = ViewPose::from_angle(&g, &Point3::origin(), 0.0);
    let mut ph = common::phantom(&default_fracture());
    ph.thigh_radius_m = 1e-6;
    ph.fragments[0].end_in_marker = Point3::new(1.0, 1.0, 1.0);
    ph.fragments[1].end_in_marker = Point3::new(1.0, 1.0, 1.0);
    let scene = ph.scene();
    let (o, d) = pose.ray(&g, 512.0, 512.0);
    let expected = 1400.0 * 1.75e-3;
    assert!((scene.line_integral(&o, &d) - expected).abs() < 1e-9);
}

fn two_views(
    fracture: &nalgebra::Isometry3<f64>,
    angles_deg: [f64; 2],
    projection: Projection,
    seed: u64,
) -> Vec<(imaging::ViewGeometry, imaging::Detection, ViewPose)> {
    let scene = common::phantom(fracture).scene();
    angles_deg
        .iter()
        .map(|theta| {
            let g = common::geometry(projection, if *theta < 0.0 { -1 } else { 1 });
            let pose = ViewPose::from_angle(&g, &common::isocenter(), theta.to_radians());
            let img = render(
                &scene,
                &g,
                &pose,
                &RenderOptions {
                    seed,
                    ..RenderOptions::default()
                },
            );
            (g.clone(), detect(&img, &g).unwrap(), pose)
        })
        .collect()
}

#[test]
fn marker_angle_beats_the_papers_formula() {
    let views = two_views(
        &default_fracture(),
        [-45.0, 45.0],
        Projection::Perspective,
        3,
    );
    for ((_, d, _), truth) in views.iter().zip([-45.0, 45.0]) {
        let ours = (d.marker.theta_deg - truth).abs() / 45.0;
        let paper = (d.marker.theta_paper_deg - 45.0).abs() / 45.0;
        assert!(ours < 0.01, "ours {} vs {truth}", d.marker.theta_deg);
        assert!(
            paper > 5.0 * ours,
            "paper {} ours {}",
            d.marker.theta_paper_deg,
            d.marker.theta_deg
        );
        assert!(d.marker.fit_rms_px < 0.5);
    }
}

#[test]
fn both_methods_recover_the_shaft_axes() {
    let fracture = default_fracture();
    let views = two_views(&fracture, [-45.0, 45.0], Projection::Perspective, 4);
    let mp = common::marker_from_proximal();
    let md = mp * fracture;
    let pairs = [(&views[0].0, &views[0].1), (&views[1].0, &views[1].1)];
    let ours = triangulate(pairs, Method::Perspective).unwrap();
    let paper = triangulate(pairs, Method::Paper).unwrap();
    let err = |t: &imaging::Triangulation| {
        let dp = t
            .proximal
            .direction
            .angle(&(mp.rotation * Vector3::z()))
            .to_degrees();
        let dd = t
            .distal
            .direction
            .angle(&(md.rotation * Vector3::z()))
            .to_degrees();
        let pp = (t.proximal.point_in_marker.coords - mp.translation.vector).norm() * 1e3;
        let pd = (t.distal.point_in_marker.coords - md.translation.vector).norm() * 1e3;
        (dp.max(dd), pp.max(pd))
    };
    let (ours_dir, ours_point) = err(&ours);
    let (paper_dir, paper_point) = err(&paper);
    assert!(ours_dir < 0.5, "direction {ours_dir} deg");
    assert!(ours_point < 2.0, "point {ours_point} mm");
    assert!(
        ours_point < paper_point,
        "perspective {ours_point} mm, paper {paper_point} mm"
    );
    assert!(paper_dir < 2.0);
    // Both axes point distally (marker -Y).
    assert!(ours.proximal.direction.y < -0.9 && ours.distal.direction.y < -0.9);
}

#[test]
fn views_too_close_are_degenerate() {
    let views = two_views(
        &default_fracture(),
        [40.0, 42.0],
        Projection::Perspective,
        5,
    );
    let err = triangulate(
        [(&views[0].0, &views[0].1), (&views[1].0, &views[1].1)],
        Method::Perspective,
    )
    .unwrap_err();
    assert!(matches!(err, ImagingError::Degenerate { .. }), "{err}");
    assert!(err.to_string().contains("apart"), "{err}");
}

#[test]
fn no_coin_and_one_fragment_are_errors() {
    let g = common::geometry(Projection::Perspective, 1);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.6);
    let mut ph = common::phantom(&default_fracture());
    ph.marker.thickness_mm = 0.0;
    let err = detect(
        &render(&ph.scene(), &g, &pose, &RenderOptions::default()),
        &g,
    )
    .unwrap_err();
    assert!(matches!(err, ImagingError::NoMarker { .. }), "{err}");
    let mut ph = common::phantom(&default_fracture());
    ph.fragments[1].end_in_marker = Point3::new(5.0, 5.0, 5.0);
    let err = detect(
        &render(&ph.scene(), &g, &pose, &RenderOptions::default()),
        &g,
    )
    .unwrap_err();
    assert!(matches!(err, ImagingError::Fragments { found: 1 }), "{err}");
}

/// The fracture end's distance from its projected truth, mm at the isocentre.
fn end_error_mm(g: &imaging::ViewGeometry, found: [f64; 2], truth: [f64; 2]) -> f64 {
    (found[0] - truth[0]).hypot(found[1] - truth[1]) * g.pixel_pitch_mm / g.magnification()
}

#[test]
fn a_lone_fragment_is_reported_with_its_side_and_end() {
    // The other fragment moved far out of the field: the survey refuses the pair and reports
    // the one seen, which fragment it is from the side of the field it comes from, its end
    // within the p95 target for fracture-end points (1.5 mm).
    for theta_deg in [-45.0, -30.0, 45.0] {
        for (alone, holder) in [(0, imaging::Holder::Proximal), (1, imaging::Holder::Distal)] {
            let mut ph = common::phantom(&default_fracture());
            ph.fragments[1 - alone].end_in_marker = Point3::new(5.0, 5.0, 5.0);
            let (g, image) = common::perspective_view(&ph.scene(), theta_deg, 3);
            let pose = ViewPose::from_angle(&g, &common::isocenter(), f64::to_radians(theta_deg));
            let survey =
                imaging::detect::survey(&image, &g, &imaging::DetectOptions::default()).unwrap();
            let err = survey.fragments.as_ref().unwrap_err();
            assert!(matches!(err, ImagingError::Fragments { found: 1 }), "{err}");
            let lone = survey
                .lone_fragment
                .as_ref()
                .unwrap_or_else(|| panic!("{theta_deg} deg: no lone fragment reported"));
            assert_eq!(lone.holder, holder, "{theta_deg} deg");
            let truth = pose
                .project(&g, &ph.fragments[alone].end_in_marker)
                .unwrap();
            let error = end_error_mm(&g, lone.centreline.end_px, truth);
            assert!(
                error < 1.5,
                "{theta_deg} deg, {holder:?}: end {error:.2} mm off"
            );
        }
    }
}

#[test]
fn an_intact_femur_is_neither_two_fragments_nor_one() {
    // One shape across the field: no fracture end, and no lone fragment either; the refusal says
    // the bone is one shape.
    let intact = common::displacement(0.0, [0.0, 0.0], [0.0, 0.0], 0.0);
    for theta_deg in [-45.0, 45.0] {
        let (g, image) = common::perspective_view(&common::phantom(&intact).scene(), theta_deg, 3);
        let survey =
            imaging::detect::survey(&image, &g, &imaging::DetectOptions::default()).unwrap();
        assert!(
            survey.marker.is_ok(),
            "{theta_deg} deg: the coin is still found"
        );
        assert!(survey.lone_fragment.is_none(), "{theta_deg} deg");
        let err = survey.fragments.unwrap_err();
        assert!(
            matches!(err, ImagingError::NoFractureEnd { .. })
                && err.to_string().contains("one shape"),
            "{theta_deg} deg: {err}"
        );
    }
}

#[test]
fn fragments_overlapping_in_projection_are_separated() {
    // The fragments 30 mm side by side with 30 mm of overlap, the offset turned in 30 degree
    // steps: at some angle of each view they lie on top of each other in projection and merge
    // into one shape. Both ends within the p95 target (1.5 mm).
    let mut worst: f64 = 0.0;
    for theta_deg in [-30.0, 45.0] {
        for step in 0..6 {
            let a = f64::to_radians(30.0 * step as f64);
            let offset =
                common::displacement(0.03, [0.03 * a.cos(), 0.03 * a.sin()], [0.0; 2], 0.0);
            let ph = common::phantom(&offset);
            let (g, image) = common::perspective_view(&ph.scene(), theta_deg, 3);
            let pose = ViewPose::from_angle(&g, &common::isocenter(), f64::to_radians(theta_deg));
            let found = detect(&image, &g)
                .unwrap_or_else(|e| panic!("{theta_deg} deg, offset at {} deg: {e}", 30 * step));
            for (k, line) in [found.proximal, found.distal].iter().enumerate() {
                let truth = pose.project(&g, &ph.fragments[k].end_in_marker).unwrap();
                let error = end_error_mm(&g, line.end_px, truth);
                worst = worst.max(error);
                assert!(
                    error < 1.5,
                    "{theta_deg} deg, offset at {} deg: end {error:.2} mm off",
                    30 * step
                );
            }
        }
    }
    eprintln!("overlapping fragments: worst end error {worst:.2} mm");
}

#[test]
fn view_files_round_trip_and_bad_files_are_named() {
    let dir = std::env::temp_dir().join(format!("robossis-imaging-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let g = common::geometry(Projection::Perspective, 1);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.6);
    let img = render(
        &common::phantom(&default_fracture()).scene(),
        &g,
        &pose,
        &RenderOptions::default(),
    );
    let path = dir.join("view1.png");
    write_view(
        &path,
        &img,
        &Sidecar {
            geometry: g.clone(),
            truth: None,
        },
    )
    .unwrap();
    let (back, side) = read_view(&path).unwrap();
    assert!(back.as_raw() == img.as_raw() && side.geometry == g);
    // No sidecar.
    std::fs::copy(&path, dir.join("lonely.png")).unwrap();
    let err = read_view(&dir.join("lonely.png")).unwrap_err().to_string();
    assert!(
        err.contains("lonely.json") && err.contains("sidecar"),
        "{err}"
    );
    // 8-bit image.
    image::GrayImage::new(64, 64)
        .save(dir.join("eight.png"))
        .unwrap();
    std::fs::copy(dir.join("view1.json"), dir.join("eight.json")).unwrap();
    let err = read_view(&dir.join("eight.png")).unwrap_err();
    assert!(matches!(err, ImagingError::Format { .. }), "{err}");
    // A bad field in the sidecar.
    let text = std::fs::read_to_string(dir.join("view1.json"))
        .unwrap()
        .replace("\"angle_sign\": 1", "\"angle_sign\": 3");
    std::fs::write(dir.join("view1.json"), text).unwrap();
    let err = read_view(&path).unwrap_err().to_string();
    assert!(err.contains("angle_sign"), "{err}");
    // A size mismatch between image and sidecar.
    let mut small = g.clone();
    small.width_px = 512;
    let err = detect(&img, &small).unwrap_err();
    assert!(matches!(err, ImagingError::SizeMismatch { .. }), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_field_is_found_in_the_image_when_the_sidecar_has_none() {
    let g = common::geometry(Projection::Perspective, 1);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), 0.7);
    let img = render(
        &common::phantom(&default_fracture()).scene(),
        &g,
        &pose,
        &RenderOptions::default(),
    );
    let with = detect(&img, &g).unwrap();
    let mut without = g.clone();
    without.field_of_view_diameter_mm = None;
    let found = detect(&img, &without).unwrap();
    // 300 mm at 0.3 mm/px: radius 500 px about the principal point.
    assert!(
        (found.field.radius_px - 500.0).abs() < 1.0,
        "{:?}",
        found.field
    );
    assert!(
        (found.field.centre_px[0] - 512.0).abs() < 1.0
            && (found.field.centre_px[1] - 512.0).abs() < 1.0
    );
    assert!((found.marker.theta_deg - with.marker.theta_deg).abs() < 0.05);
}

#[test]
fn an_axis_along_the_epipolar_direction_is_degenerate() {
    // A centreline pair whose back-projected planes coincide: the same image line in two views
    // whose sources and the line are coplanar.
    let views = two_views(
        &default_fracture(),
        [-45.0, 45.0],
        Projection::Perspective,
        6,
    );
    let mut a = views[0].1.clone();
    let mut b = views[1].1.clone();
    // Put both proximal centrelines on the principal row: the plane through each source and a
    // horizontal line at the central ray's height is the same plane (y = isocentre height).
    for d in [&mut a, &mut b] {
        d.proximal.end_px = [400.0, 512.0];
        d.proximal.far_px = [600.0, 512.0];
    }
    a.marker.pose = views[0].2;
    b.marker.pose = views[1].2;
    let err = triangulate([(&views[0].0, &a), (&views[1].0, &b)], Method::Perspective).unwrap_err();
    assert!(err.to_string().contains("epipolar"), "{err}");
    // And the paper's method cannot match equal-Y points on a horizontal line.
    let err = triangulate([(&views[0].0, &a), (&views[1].0, &b)], Method::Paper).unwrap_err();
    assert!(err.to_string().contains("horizontal"), "{err}");
}

/// Regression: edge midpoints took the half-way level against the mean of the two sides'
/// backgrounds, so a shaft off the thigh's centre (on its sloping shadow) came out shifted
/// towards the darker side: 1.3 mm at the default fracture's distal end. Profiles are now
/// detrended by a straight background line.
#[test]
fn regression_sloping_background_does_not_shift_the_centreline() {
    let fracture = default_fracture();
    let views = two_views(&fracture, [-45.0, 45.0], Projection::Perspective, 9);
    let t = triangulate(
        [(&views[0].0, &views[0].1), (&views[1].0, &views[1].1)],
        Method::Perspective,
    )
    .unwrap();
    let md = common::marker_from_proximal() * fracture;
    let err = (t.distal.point_in_marker.coords - md.translation.vector).norm() * 1e3;
    assert!(err < 0.5, "distal fracture end {err} mm off");
}

/// The shafts' width comes from each image, not from a default: thin, average and thick shafts
/// (18, 27 and 36 mm, canal 40 % of the diameter) are each rendered and detected, their
/// measured width matches the rendered one, and the axes are recovered.
#[test]
fn detection_holds_for_shaft_diameters_of_18_27_and_36_mm() {
    let mp = common::marker_from_proximal();
    for diameter_mm in [18.0f64, 27.0, 36.0] {
        // Side by side, clear of each other: the shift across grows with the shaft.
        let fracture = common::displacement(0.02, [0.01, 1.6e-3 * diameter_mm], [0.08, -0.05], 0.2);
        let md = mp * fracture;
        let mut phantom = common::phantom(&fracture);
        phantom.outer_radius_m = 0.5e-3 * diameter_mm;
        phantom.canal_radius_m = 0.2e-3 * diameter_mm;
        let scene = phantom.scene();
        let views: Vec<_> = [-45.0f64, 45.0]
            .iter()
            .map(|theta| {
                let (g, img) =
                    common::perspective_view(&scene, *theta, RenderOptions::default().seed);
                let d = detect(&img, &g).unwrap_or_else(|e| panic!("{diameter_mm} mm: {e}"));
                // The half-width in pixels at the isocentre's magnification.
                let expected = 0.5 * diameter_mm * g.magnification() / g.pixel_pitch_mm;
                let measured = d.proximal.half_width_px;
                assert!(
                    (measured / expected - 1.0).abs() < 0.15,
                    "{diameter_mm} mm: half-width {measured:.1} px, rendered {expected:.1} px"
                );
                (g, d)
            })
            .collect();
        let pairs = [(&views[0].0, &views[0].1), (&views[1].0, &views[1].1)];
        let t = triangulate(pairs, Method::Perspective).unwrap();
        for (axis, truth) in [(&t.proximal, &mp), (&t.distal, &md)] {
            let deg = axis
                .direction
                .angle(&(truth.rotation * Vector3::z()))
                .to_degrees();
            let mm = (axis.point_in_marker.coords - truth.translation.vector).norm() * 1e3;
            eprintln!("{diameter_mm} mm shaft: axis {deg:.3} deg, end {mm:.2} mm off");
            assert!(
                deg < 0.5 && mm < 2.0,
                "{diameter_mm} mm shaft: {deg:.2} deg, {mm:.2} mm"
            );
        }
    }
}

#[test]
fn an_oblique_end_is_where_the_cut_meets_the_axis_in_every_view() {
    // A 30 deg oblique cut, tilted about either axis across the shaft (in the image plane in
    // some views, along the beam in others): each view's end is the projection of the point
    // where the cut plane meets the axis. The median target for fracture-end points
    // (0.5 mm at the isocentre) holds, and no end is a gross failure (10 mm). Its p95 target
    // (1.5 mm) is not met: one end of the 16 is 1.73 mm off (see the README). Before the whole
    // fall was taken, the median was 3.6 mm.
    let mut errors = Vec::new();
    for tilt_about in [Vector3::x(), Vector3::y()] {
        let mut ph = common::phantom(&default_fracture());
        for f in &mut ph.fragments {
            let across = (f.into_fragment.cross(&tilt_about)).normalize();
            let turn = nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(across),
                f64::to_radians(30.0),
            );
            f.cut_normal = turn * f.cut_normal;
        }
        for theta_deg in [-45.0, -30.0, 45.0, 60.0] {
            let (g, image) = common::perspective_view(&ph.scene(), theta_deg, 3);
            let pose = ViewPose::from_angle(&g, &common::isocenter(), f64::to_radians(theta_deg));
            let found = detect(&image, &g).unwrap_or_else(|e| panic!("{theta_deg} deg: {e}"));
            for (k, line) in [found.proximal, found.distal].iter().enumerate() {
                let truth = pose.project(&g, &ph.fragments[k].end_in_marker).unwrap();
                let error = end_error_mm(&g, line.end_px, truth);
                assert!(
                    error < 10.0,
                    "{theta_deg} deg, fragment {k}: end {error:.2} mm off"
                );
                errors.push(error);
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = 0.5 * (errors[errors.len() / 2 - 1] + errors[errors.len() / 2]);
    eprintln!("oblique ends, mm: median {median:.2}, all {errors:.2?}");
    assert!(median < 0.5, "median {median:.2} mm: {errors:.2?}");
}
