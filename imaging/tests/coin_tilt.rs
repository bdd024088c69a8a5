//! A coin mounted obliquely (issue 28, item 3: `marker.coin_tilt_deg`): every view, the AP view
//! included, sees it obliquely, and its outline's orientation turns with the view angle's sign.
//! Read by the coin alone (no reported angle), on the project's renders of the cylinder phantom
//! with noise and blur.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use imaging::{DetectOptions, MarkerDetection};

/// The marker of a view at `theta_deg` with the coin tilted by `tilt_deg`, read with the
/// sidecar's `angle_sign`.
fn marker_at(theta_deg: f64, tilt_deg: f64, angle_sign: i8) -> MarkerDetection {
    let fracture = common::displacement(0.02, [0.01, 0.028], [0.1, -0.07], 0.2);
    let mut phantom = common::phantom(&fracture);
    phantom.marker.tilt_deg = tilt_deg;
    let scene = phantom.scene();
    let (mut g, image) = common::perspective_view(&scene, theta_deg, 9);
    g.marker.tilt_deg = tilt_deg;
    g.angle_sign = angle_sign;
    imaging::detect::survey(&image, &g, &DetectOptions::default())
        .unwrap()
        .marker
        .unwrap_or_else(|e| panic!("{theta_deg} deg, tilt {tilt_deg}: {e}"))
}

#[test]
fn a_tilted_coin_reads_the_ap_view_and_either_side_of_it() {
    // Tilted 25 deg, the coin is read within 0.1 deg from 60 deg on one side through the AP
    // view to 45 on the other (face-on, the same phantom's views read 0.08 deg off at 10 deg and
    // 0.13 deg off at -4: tests/reported_angle.rs). The fit's own standard uncertainty leaves
    // out the model's bias (about 0.01 deg here against errors of up to 0.04): the bound is
    // absolute.
    for theta in [0.0, 5.0, -5.0, 15.0, -30.0, 45.0, -60.0] {
        let sign = if theta < 0.0 { -1 } else { 1 };
        let m = marker_at(theta, 25.0, sign);
        eprintln!(
            "{theta:+5.1} deg: read {:+.4} +- {:.4}",
            m.theta_deg, m.theta_sigma_deg
        );
        assert!(
            (m.theta_deg - theta).abs() < 0.1,
            "{theta} deg read {} +- {}",
            m.theta_deg,
            m.theta_sigma_deg
        );
    }
}

#[test]
fn a_tilted_coin_gives_the_angles_sign_whatever_the_sidecar_says() {
    // The sidecar's `angle_sign` only starts the fit on one side: views 5 and 20 deg from AP on
    // the other side are read on their own side, within 0.1 deg.
    for theta in [-5.0, -20.0, 20.0] {
        let wrong = if theta < 0.0 { 1 } else { -1 };
        let m = marker_at(theta, 25.0, wrong);
        eprintln!("{theta:+5.1} deg, sign {wrong}: read {:+.4}", m.theta_deg);
        assert!(
            (m.theta_deg - theta).abs() < 0.1,
            "{theta} deg read {}",
            m.theta_deg
        );
    }
}
