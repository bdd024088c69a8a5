//! The marker from face-on to beyond 80 degrees (issues 13 and 28): within 1 % from 28 to 80
//! degrees, answered with its uncertainty nearer face-on (its consequence is judged with both
//! views), refused beyond 80. On the project's own renders of the cylinder phantom with noise
//! and blur.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use imaging::{DetectOptions, ImagingError, MarkerDetection};

fn marker_at(theta_deg: f64, seed: u64) -> Result<MarkerDetection, ImagingError> {
    let fracture = common::displacement(0.02, [0.01, 0.028], [0.1, -0.07], 0.2);
    let scene = common::phantom(&fracture).scene();
    let (g, image) = common::perspective_view(&scene, theta_deg, seed);
    imaging::detect::survey(&image, &g, &DetectOptions::default())
        .unwrap()
        .marker
}

fn relative_error(m: &MarkerDetection, theta_deg: f64) -> f64 {
    (m.theta_deg.abs() - theta_deg.abs()).abs() / theta_deg.abs()
}

#[test]
fn the_marker_reads_30_to_80_degrees_within_one_percent() {
    for theta in [30.0, 45.0, 60.0, 75.0, 80.0, -75.0, -80.0] {
        let m = marker_at(theta, 7).unwrap_or_else(|e| panic!("{theta} deg: {e}"));
        let error = relative_error(&m, theta);
        eprintln!(
            "{theta:+5.1} deg: read {:+.4} ({:.3} %), sigma {:.4} deg, arc {:.2}, rms {:.3} px",
            m.theta_deg,
            100.0 * error,
            m.theta_sigma_deg,
            m.arc_coverage,
            m.fit_rms_px
        );
        assert!(error < 0.01, "{theta} deg read {}", m.theta_deg);
        assert_eq!(m.theta_deg.signum(), theta.signum());
        assert!(m.arc_coverage > 0.99 && m.theta_sigma_deg > 0.0);
    }
}

#[test]
fn near_face_on_the_coin_answers_with_its_uncertainty_and_past_80_degrees_it_is_refused() {
    // No share of the angle refuses a view (issue 28): 1 and 10 degrees from face-on are read
    // with a finite standard uncertainty, and what that costs the alignment is judged with both
    // views (tests/consequence.rs). Beyond the marker's 80 degrees the coin is refused.
    for theta in [1.0, 10.0] {
        let m = marker_at(theta, 3).unwrap_or_else(|e| panic!("{theta} deg: {e}"));
        assert!(
            m.theta_sigma_deg.is_finite() && m.theta_sigma_deg > 0.0,
            "{theta} deg: sigma {}",
            m.theta_sigma_deg
        );
        assert_eq!(m.theta_deg.signum(), theta.signum());
    }
    match marker_at(84.0, 3) {
        Err(ImagingError::Refused { item, figure: text }) => {
            assert_eq!(item, "coin");
            assert!(text.contains("deg"), "84 deg: {text}");
        }
        other => panic!("84 deg: expected a refusal, got {other:?}"),
    }
}

#[test]
fn from_28_to_80_degrees_the_angle_is_within_one_percent() {
    // Where the coin's outline fixes the angle well, every 4 degrees: within 1 %. Nearer
    // face-on the reading is answered and judged by its consequence (the cylinder's pairs with
    // one view 2 to 30 degrees from face-on land within the tolerance: tests/consequence.rs).
    for k in 7..=20 {
        let theta = 4.0 * f64::from(k);
        let m = marker_at(theta, 11 + k as u64).unwrap_or_else(|e| panic!("{theta} deg: {e}"));
        let error = relative_error(&m, theta);
        assert!(
            error < 0.01,
            "{theta} deg read {} ({:.2} %)",
            m.theta_deg,
            100.0 * error
        );
    }
}

#[test]
fn a_pin_across_the_coin_gives_the_angle_within_one_percent_or_a_refusal() {
    // A 5 mm steel pin 30 mm in front of the coin, at three heights across it: every view from
    // 30 to 75 degrees either reads within the target (the crossings over the pin are left out
    // of the profile fit) or is refused; never a wrong angle.
    let fracture = common::displacement(0.015, [0.0, 0.03], [0.05, 0.0], 0.1);
    let mut answered = 0;
    for height in [0.0, 0.004, 0.011] {
        let mut phantom = common::phantom(&fracture);
        phantom.pins.push((
            nalgebra::Point3::new(-0.04, height, 0.03),
            nalgebra::Point3::new(0.02, height, 0.03),
            0.0025,
        ));
        let scene = phantom.scene();
        for theta in [30.0, 45.0, 60.0, 75.0] {
            let (g, image) = common::perspective_view(&scene, theta, 5);
            match imaging::detect::survey(&image, &g, &DetectOptions::default())
                .unwrap()
                .marker
            {
                Ok(m) => {
                    let error = relative_error(&m, theta);
                    assert!(
                        error < 0.01,
                        "pin at {height} m, {theta} deg read {}",
                        m.theta_deg
                    );
                    answered += 1;
                }
                Err(e @ (ImagingError::Refused { .. } | ImagingError::NoMarker { .. })) => {
                    eprintln!("pin at {height} m, {theta} deg: {e}");
                }
                Err(e) => panic!("pin at {height} m, {theta} deg: {e}"),
            }
        }
    }
    // The pin is opened away from the coin's blob: 11 of the 12 are read (before the opening
    // only the 6 at 60 and 75 degrees, where the pin clears the outline, were found).
    assert!(answered >= 11, "answered {answered} of 12");
}

#[test]
fn a_4_mm_coin_reads_within_one_percent_at_75_and_80_degrees() {
    // The coin's thickness is the sidecar's, not the default's: a 4 mm coin's edge ramp at 80
    // degrees is some 20 px wide at 0.3 mm pixels, and the profiles' window follows it (with the
    // least window of 8 px it read 80.119 deg, within the target too: this test checks the
    // thick coin, not the window).
    let fracture = common::displacement(0.015, [0.0, 0.03], [0.05, 0.0], 0.1);
    let mut phantom = common::phantom(&fracture);
    let thick = imaging::MarkerSize {
        diameter_mm: 24.26,
        thickness_mm: 4.0,
        tilt_deg: 0.0,
    };
    phantom.marker = thick;
    let scene = phantom.scene();
    for theta in [75.0, 80.0] {
        let mut g = common::geometry(imaging::Projection::Perspective, 1);
        g.marker = thick;
        let pose = imaging::ViewPose::from_angle(&g, &common::isocenter(), f64::to_radians(theta));
        let image = imaging::render(&scene, &g, &pose, &imaging::RenderOptions::default());
        let m = imaging::detect::survey(&image, &g, &DetectOptions::default())
            .unwrap()
            .marker
            .unwrap_or_else(|e| panic!("{theta} deg: {e}"));
        let error = relative_error(&m, theta);
        eprintln!(
            "4 mm coin at {theta} deg: read {:.3} ({:.3} %)",
            m.theta_deg,
            100.0 * error
        );
        assert!(error < 0.01, "{theta} deg read {}", m.theta_deg);
    }
}
