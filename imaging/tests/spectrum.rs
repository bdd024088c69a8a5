//! The coin under a polychromatic beam (issue 13, part 2): a tube's spectrum
//! hardens as it crosses the coin and the bone, so the log-attenuation is no longer
//! proportional to the path. The angle stays within the 1 % target, with and without scatter,
//! on the project's own renders of the cylinder phantom with noise and blur.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use imaging::{DetectOptions, MarkerDetection, Projection, RenderOptions, Spectrum, ViewPose};

const TUBE: Spectrum = Spectrum::Tube {
    kvp: 80.0,
    filtration_mm_al: 2.5,
};

fn read_coin(theta_deg: f64, spectrum: Spectrum, scatter_to_primary: f64) -> MarkerDetection {
    let fracture = common::displacement(0.015, [0.0, 0.03], [0.05, 0.0], 0.1);
    let scene = common::phantom(&fracture).scene();
    let g = common::geometry(Projection::Perspective, theta_deg.signum() as i8);
    let pose = ViewPose::from_angle(&g, &common::isocenter(), theta_deg.to_radians());
    let options = RenderOptions {
        spectrum,
        scatter_to_primary,
        seed: 43,
        ..RenderOptions::default()
    };
    let image = imaging::render(&scene, &g, &pose, &options);
    imaging::detect::survey(&image, &g, &DetectOptions::default())
        .unwrap()
        .marker
        .unwrap_or_else(|e| panic!("{theta_deg} deg, {spectrum:?}, SPR {scatter_to_primary}: {e}"))
}

#[test]
fn under_a_tube_spectrum_the_coin_reads_30_to_80_degrees_within_one_percent() {
    for spr in [0.0, 0.2] {
        for theta in [30.0, 45.0, 60.0, 75.0, 80.0] {
            let m = read_coin(theta, TUBE, spr);
            let error = (m.theta_deg - theta).abs() / theta;
            eprintln!(
                "80 kVp 2.5 mm Al, SPR {spr}, {theta} deg: read {:.3} ({:.3} %), sigma {:.4} \
                 deg, contrast {:.3}, hardening {:.3}, blur {:.2} px, rms {:.2e}",
                m.theta_deg,
                100.0 * error,
                m.theta_sigma_deg,
                m.contrast_primary,
                m.beam_hardening,
                m.blur_px,
                m.profile_rms
            );
            assert!(error < 0.01, "SPR {spr} {theta} deg read {}", m.theta_deg);
        }
    }
}
