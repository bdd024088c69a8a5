//! The C-arm's reported angle as a prior on the coin's reading (issue 28, item 3): the two
//! fuse by their uncertainties, the report holds a view at face-on (where the coin's outline
//! changes with the angle only through its thickness and the beam's obliquity), and its sign
//! wins where the sidecar's is wrong. On the project's renders of the cylinder phantom with
//! noise and blur.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use imaging::{DetectOptions, ImagingError, MarkerDetection};

/// The marker of a view rendered at `theta_deg`, read with the sidecar's `angle_sign` and the
/// C-arm's report `(angle, sigma)` in deg.
fn marker_at(
    theta_deg: f64,
    angle_sign: i8,
    report: Option<(f64, f64)>,
) -> Result<MarkerDetection, ImagingError> {
    let fracture = common::displacement(0.02, [0.01, 0.028], [0.1, -0.07], 0.2);
    let scene = common::phantom(&fracture).scene();
    let (mut g, image) = common::perspective_view(&scene, theta_deg, 5);
    g.angle_sign = angle_sign;
    g.reported_angle_deg = report.map(|r| r.0);
    g.reported_angle_sigma_deg = report.map(|r| r.1);
    imaging::detect::survey(&image, &g, &DetectOptions::default())
        .unwrap()
        .marker
}

#[test]
fn the_coin_and_the_report_fuse_by_their_uncertainties() {
    // At 10 deg, with a report of the coin's own uncertainty: the fused uncertainty is
    // (sigma_coin^-2 + sigma_report^-2)^-1/2 = sigma / sqrt(2) (the information adds); a report
    // that agrees with the coin leaves its reading; one a coin-sigma above pulls the reading
    // towards itself and not past the midpoint; and a report 100 times less certain than the
    // coin leaves the coin's reading and uncertainty as they were.
    let theta = 10.0;
    let coin = marker_at(theta, 1, None).unwrap();
    let sigma = coin.theta_sigma_deg;
    let agreeing = marker_at(theta, 1, Some((coin.theta_deg, sigma))).unwrap();
    let above = marker_at(theta, 1, Some((coin.theta_deg + sigma, sigma))).unwrap();
    let loose = marker_at(theta, 1, Some((coin.theta_deg + sigma, 100.0 * sigma))).unwrap();
    eprintln!(
        "coin {:.4} +- {sigma:.4}; agreeing {:.4} +- {:.4}; above {:.4} +- {:.4}; loose {:.4} +- {:.4}",
        coin.theta_deg,
        agreeing.theta_deg,
        agreeing.theta_sigma_deg,
        above.theta_deg,
        above.theta_sigma_deg,
        loose.theta_deg,
        loose.theta_sigma_deg
    );
    for fused in [&agreeing, &above] {
        let ratio = fused.theta_sigma_deg / (sigma / 2f64.sqrt());
        assert!((ratio - 1.0).abs() < 0.05, "fused sigma ratio {ratio}");
    }
    assert!((agreeing.theta_deg - coin.theta_deg).abs() < 0.05 * sigma);
    let pulled = (above.theta_deg - coin.theta_deg) / sigma;
    assert!(
        pulled > 0.2 && pulled <= 0.5 + 0.05,
        "pulled {pulled} sigma"
    );
    assert!((loose.theta_deg - coin.theta_deg).abs() < 0.01 * sigma);
    assert!((loose.theta_sigma_deg / sigma - 1.0).abs() < 0.01);
}

#[test]
fn at_face_on_the_report_holds_the_view() {
    // Face-on, the outline changes with the angle only through the coin's thickness and the
    // cone beam's obliquity. With a report 0.6 deg off at the readout's 1 deg the view is
    // answered within 3 sigma of the truth, no less certain than the report alone.
    let m = marker_at(0.0, 1, Some((0.6, 1.0))).unwrap();
    eprintln!("face-on: {:.4} +- {:.4}", m.theta_deg, m.theta_sigma_deg);
    assert!(m.theta_sigma_deg <= 1.0 + 1e-9 && m.theta_sigma_deg > 0.0);
    assert!(m.theta_deg.abs() < 3.0 * m.theta_sigma_deg);
}

#[test]
fn the_reports_sign_wins_over_a_wrong_sidecar_sign() {
    // A view at -4 deg with a sidecar that says the C-arm turned the other way: the report
    // (-3.5 deg, 1 deg) puts it on its side of face-on, within 3 sigma of the truth.
    let m = marker_at(-4.0, 1, Some((-3.5, 1.0))).unwrap();
    eprintln!("-4 deg: {:.4} +- {:.4}", m.theta_deg, m.theta_sigma_deg);
    assert!(m.theta_deg < 0.0);
    assert!((m.theta_deg + 4.0).abs() < 3.0 * m.theta_sigma_deg);
}
