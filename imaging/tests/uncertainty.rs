//! The fracture end and the axes' propagated uncertainty (issue 13, part 4), on the project's own
//! renders of the cylinder phantom with noise and blur: the propagation against a Monte Carlo
//! of its own inputs (an independent sampling of the same input model), and the fracture end's
//! stability between noise seeds.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use imaging::{Detection, Method, ViewGeometry, detect, triangulate};
use nalgebra::{Matrix4, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

fn views(seed: u64) -> [(ViewGeometry, Detection); 2] {
    let fracture = common::displacement(0.02, [0.01, 0.028], [0.1, -0.07], 0.2);
    let scene = common::phantom(&fracture).scene();
    [-45.0, 45.0].map(|theta| {
        let (g, image) = common::perspective_view(&scene, theta, seed + (theta > 0.0) as u64);
        let d = detect(&image, &g).unwrap();
        (g, d)
    })
}

/// One draw of every input of a view from its stated uncertainty, written into the detection
/// through its public fields alone.
fn draw(g: &ViewGeometry, d: &Detection, rng: &mut impl rand::Rng) -> Detection {
    let mut out = d.clone();
    let mut normal = || -> f64 { StandardNormal.sample(rng) };
    // The coin's pose: correlated, through the covariance's Cholesky factor.
    let c = Matrix4::from_fn(|i, j| d.marker.pose_covariance[i][j]);
    let l = c.cholesky().map(|ch| ch.l()).unwrap_or_else(Matrix4::zeros);
    let z = nalgebra::Vector4::new(normal(), normal(), normal(), normal());
    let delta = l * z;
    let sign = f64::from(g.angle_sign);
    out.marker.theta_deg += sign * delta[0].to_degrees();
    let cam = &mut out.marker.coin_in_camera_m;
    cam[0] += delta[1];
    cam[1] += delta[2];
    cam[2] += delta[3];
    // The pose the detection's fields describe (as `marker::pose_from`).
    let (s, co) = out.marker.theta_deg.to_radians().sin_cos();
    let u = Vector3::new(co, 0.0, -s);
    let v = -Vector3::y();
    let w = Vector3::new(s, 0.0, co);
    out.marker.pose.origin_in_marker =
        nalgebra::Point3::from(-(u * cam[0] + v * cam[1] + w * cam[2]));
    out.marker.pose.u = u;
    out.marker.pose.w = w;
    for line in [&mut out.proximal, &mut out.distal] {
        let (e, f) = (line.end_px, line.far_px);
        let length = (f[0] - e[0]).hypot(f[1] - e[1]);
        let dir = [(f[0] - e[0]) / length, (f[1] - e[1]) / length];
        let across = [-dir[1], dir[0]];
        let n = line.effective_samples;
        let offset = normal() * line.rms_px / n.sqrt();
        let turn = normal() * line.rms_px / (line.fit_length_px * (n / 12.0).sqrt());
        let shift = normal() * line.end_sigma_px;
        let half = 0.5 * line.fit_length_px;
        let at = |t: f64, along: f64| {
            // `t` px from the end along the line; the fit's centre `half` px from it.
            let lateral = offset + (t - half) * turn;
            [
                e[0] + (t + along) * dir[0] + lateral * across[0],
                e[1] + (t + along) * dir[1] + lateral * across[1],
            ]
        };
        line.end_px = at(0.0, shift);
        line.far_px = at(length, 0.0);
    }
    out
}

#[test]
fn the_propagated_uncertainty_matches_a_monte_carlo_of_its_inputs() {
    let [(g1, d1), (g2, d2)] = views(100);
    let t = triangulate([(&g1, &d1), (&g2, &d2)], Method::Perspective).unwrap();
    let u = imaging::locate::propagate([(&g1, &d1), (&g2, &d2)], Method::Perspective, &t).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let draws = 400;
    let (mut point, mut direction) = ([0.0; 2], [0.0; 2]);
    for _ in 0..draws {
        let a = draw(&g1, &d1, &mut rng);
        let b = draw(&g2, &d2, &mut rng);
        let m = triangulate([(&g1, &a), (&g2, &b)], Method::Perspective).unwrap();
        for (k, (moved, base)) in [(&m.proximal, &t.proximal), (&m.distal, &t.distal)]
            .into_iter()
            .enumerate()
        {
            point[k] += (moved.point_in_marker - base.point_in_marker).norm_squared();
            direction[k] += (moved.direction - base.direction).norm_squared();
        }
    }
    for (k, axis) in [u.proximal, u.distal].iter().enumerate() {
        let sampled_point_mm = 1e3 * (point[k] / draws as f64).sqrt();
        let sampled_direction_deg = (direction[k] / draws as f64).sqrt().to_degrees();
        eprintln!(
            "axis {k}: point {:.4} mm propagated, {sampled_point_mm:.4} sampled; direction \
             {:.4} deg propagated, {sampled_direction_deg:.4} sampled",
            axis.point_mm, axis.direction_deg
        );
        // 400 draws estimate a standard deviation to 3.5 % (one sigma): within 15 %.
        assert!((sampled_point_mm / axis.point_mm - 1.0).abs() < 0.15);
        assert!((sampled_direction_deg / axis.direction_deg - 1.0).abs() < 0.15);
    }
}

#[test]
fn regression_the_fracture_end_slid_3_px_between_noise_seeds() {
    // The end was the half-way crossing between two single samples of the falling profile; on
    // a slanted fall the level slid along its slow part as the steepest window moved, and the
    // distal end of view 1 scattered over 409 to 418 px between noise seeds.
    let ends: Vec<[f64; 2]> = (0..6)
        .map(|k| views(200 + 2 * k)[0].1.distal.end_px)
        .collect();
    let n = ends.len() as f64;
    let mean = [
        ends.iter().map(|e| e[0]).sum::<f64>() / n,
        ends.iter().map(|e| e[1]).sum::<f64>() / n,
    ];
    let spread = (ends
        .iter()
        .map(|e| (e[0] - mean[0]).powi(2) + (e[1] - mean[1]).powi(2))
        .sum::<f64>()
        / (n - 1.0))
        .sqrt();
    eprintln!("distal end over 6 seeds: {spread:.3} px");
    assert!(spread < 0.5, "the distal end scatters by {spread} px");
}
