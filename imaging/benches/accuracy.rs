//! Imaging accuracy and speed (issue: imaging benchmark):
//! 1. the paper's Fig. 3b: the coin's angle error (%) at 30, 45, 60, 75 and 80 degrees with a 1.75 mm
//!    coin and photon noise, the paper's formula against ours, over random coin placements and
//!    noise, in perspective (a real C-arm) and parallel projection (the paper's assumption);
//! 2. the coin's angle error under a scatter background (scatter-to-primary 0 to 0.5), coin only;
//! 3. shaft-axis error over random fractures and view pairs, both triangulation methods:
//!    direction (deg) and position at the fracture end (mm), median and 95th percentile, and the
//!    propagated uncertainty against those errors;
//! 4. render and detect time per 1024 x 1024 image (median).
//!
//! Run: `cargo bench -p imaging --bench accuracy` (`IMAGING_BENCH_TRIALS=N` sets the trials).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::print_stdout,
    missing_docs
)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use imaging::{Method, Projection, RenderOptions, ViewPose, detect, render, triangulate};
use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};

fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    if values.is_empty() {
        return f64::NAN;
    }
    values[((values.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let trials: usize = std::env::var("IMAGING_BENCH_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut render_s = Vec::new();
    let mut detect_s = Vec::new();
    println!(
        "## Coin angle error (%), {trials} trials per cell: coin 24.26 x 1.75 mm, 1e5 photons/px, blur 0.7 px"
    );
    println!(
        "| projection | angle (deg) | paper median | paper 95th | ours median | ours 95th | failures |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for projection in [Projection::Perspective, Projection::Parallel] {
        for angle in [30.0f64, 45.0, 60.0, 75.0, 80.0] {
            let (mut paper, mut ours, mut failures) = (Vec::new(), Vec::new(), 0);
            for trial in 0..trials {
                let fracture = common::displacement(0.015, [0.0, 0.03], [0.05, 0.0], 0.1);
                let mut phantom = common::phantom(&fracture);
                // The coin 45-65 mm beside the femur and 40-60 mm proximal of the fracture, on
                // the thigh's smooth shadow and clear of the bone.
                let shift = Vector3::new(
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                    0.0,
                );
                for f in &mut phantom.fragments {
                    f.end_in_marker += shift;
                }
                phantom.thigh_axis.0 += shift;
                let iso = common::isocenter() + shift;
                let g = common::geometry(projection, 1);
                let pose = ViewPose::from_angle(&g, &iso, angle.to_radians());
                let t0 = Instant::now();
                let img = render(
                    &phantom.scene(),
                    &g,
                    &pose,
                    &RenderOptions {
                        seed: trial as u64 + 100,
                        ..RenderOptions::default()
                    },
                );
                render_s.push(t0.elapsed().as_secs_f64());
                let t1 = Instant::now();
                match detect(&img, &g) {
                    Ok(d) => {
                        detect_s.push(t1.elapsed().as_secs_f64());
                        paper.push((d.marker.theta_paper_deg - angle).abs() / angle * 100.0);
                        ours.push((d.marker.theta_deg - angle).abs() / angle * 100.0);
                    }
                    Err(e) => {
                        eprintln!("{projection:?} {angle} deg, trial {trial}: {e}");
                        failures += 1;
                    }
                }
            }
            println!(
                "| {projection:?} | {angle} | {:.2} | {:.2} | {:.2} | {:.2} | {failures} |",
                quantile(&mut paper.clone(), 0.5),
                quantile(&mut paper, 0.95),
                quantile(&mut ours.clone(), 0.5),
                quantile(&mut ours, 0.95)
            );
        }
    }
    println!();
    println!(
        "## Coin angle error (%) under a scatter background, {trials} trials per cell (perspective; kernel sigma 40 mm)"
    );
    println!("| scatter-to-primary | angle (deg) | median | 95th | worst | refused or not found |");
    println!("|---:|---:|---:|---:|---:|---:|");
    for spr in [0.0, 0.1, 0.2, 0.3, 0.5] {
        for angle in [30.0f64, 45.0, 60.0, 75.0] {
            let (mut errors, mut failures) = (Vec::new(), 0);
            for trial in 0..trials {
                let fracture = common::displacement(0.015, [0.0, 0.03], [0.05, 0.0], 0.1);
                let phantom = common::phantom(&fracture);
                let g = common::geometry(Projection::Perspective, 1);
                let pose = ViewPose::from_angle(&g, &common::isocenter(), angle.to_radians());
                let img = render(
                    &phantom.scene(),
                    &g,
                    &pose,
                    &RenderOptions {
                        seed: trial as u64 + 500,
                        scatter_to_primary: spr,
                        ..RenderOptions::default()
                    },
                );
                let survey = imaging::detect::survey(&img, &g, &Default::default()).unwrap();
                match survey.marker {
                    Ok(m) => errors.push((m.theta_deg - angle).abs() / angle * 100.0),
                    Err(e) => {
                        eprintln!("SPR {spr}, {angle} deg, trial {trial}: {e}");
                        failures += 1;
                    }
                }
            }
            println!(
                "| {spr} | {angle} | {:.2} | {:.2} | {:.2} | {failures} |",
                quantile(&mut errors.clone(), 0.5),
                quantile(&mut errors.clone(), 0.95),
                quantile(&mut errors, 1.0)
            );
        }
    }
    println!();
    println!("## Shaft axes over {trials} random fractures and view pairs (perspective C-arm)");
    println!(
        "(overlap 0-30 mm, translation +-25 mm, angulation +-15 deg, rotation +-30 deg; views at -60..-30 and 30..60 deg)"
    );
    let (mut dir, mut pos) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
    let mut failures = [0usize; 2];
    let mut detect_failures = 0;
    // (point error mm, its propagated sigma, direction error deg, its sigma) per axis.
    let mut calibration: Vec<(f64, f64, f64, f64)> = Vec::new();
    let mut disagreement = Vec::new();
    for trial in 0..trials {
        let fracture = common::displacement(
            rng.random_range(0.0..0.03),
            [
                rng.random_range(-0.025..0.025),
                rng.random_range(-0.025..0.025),
            ],
            [rng.random_range(-0.26..0.26), rng.random_range(-0.26..0.26)],
            rng.random_range(-0.5..0.5),
        );
        let phantom = common::phantom(&fracture);
        let scene = phantom.scene();
        let angles = [
            -rng.random_range(30.0f64..60.0),
            rng.random_range(30.0f64..60.0),
        ];
        let mut views = Vec::new();
        for (k, angle) in angles.iter().enumerate() {
            let g = common::geometry(Projection::Perspective, if *angle < 0.0 { -1 } else { 1 });
            let pose = ViewPose::from_angle(&g, &common::isocenter(), angle.to_radians());
            let t0 = Instant::now();
            let img = render(
                &scene,
                &g,
                &pose,
                &RenderOptions {
                    seed: 1000 + 2 * trial as u64 + k as u64,
                    ..RenderOptions::default()
                },
            );
            render_s.push(t0.elapsed().as_secs_f64());
            let t1 = Instant::now();
            let d = detect(&img, &g);
            detect_s.push(t1.elapsed().as_secs_f64());
            views.push((g, d));
        }
        let (Ok(d0), Ok(d1)) = (&views[0].1, &views[1].1) else {
            detect_failures += 1;
            continue;
        };
        let mp = common::marker_from_proximal();
        let md = mp * fracture;
        for (m, method) in [Method::Paper, Method::Perspective].into_iter().enumerate() {
            match triangulate([(&views[0].0, d0), (&views[1].0, d1)], method) {
                Ok(t) => {
                    if method == Method::Perspective
                        && let Ok(u) = imaging::locate::propagate(
                            [(&views[0].0, d0), (&views[1].0, d1)],
                            method,
                            &t,
                        )
                    {
                        for (axis, truth, sigma) in
                            [(t.proximal, mp, u.proximal), (t.distal, md, u.distal)]
                        {
                            let p = (axis.point_in_marker - Point3::from(truth.translation.vector))
                                .norm()
                                * 1e3;
                            let d = axis
                                .direction
                                .angle(&(truth.rotation * Vector3::z()))
                                .to_degrees();
                            calibration.push((p, sigma.point_mm, d, sigma.direction_deg));
                            disagreement.push(sigma.end_disagreement_mm);
                        }
                    }
                    for (axis, truth) in [(t.proximal, mp), (t.distal, md)] {
                        dir[m].push(
                            axis.direction
                                .angle(&(truth.rotation * Vector3::z()))
                                .to_degrees(),
                        );
                        pos[m].push(
                            (axis.point_in_marker - Point3::from(truth.translation.vector)).norm()
                                * 1e3,
                        );
                    }
                }
                Err(_) => failures[m] += 1,
            }
        }
    }
    println!(
        "| method | direction median (deg) | direction 95th | position median (mm) | position 95th | failures |"
    );
    println!("|---|---:|---:|---:|---:|---:|");
    for (m, name) in ["paper (parallel)", "perspective"].iter().enumerate() {
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
            quantile(&mut dir[m].clone(), 0.5),
            quantile(&mut dir[m], 0.95),
            quantile(&mut pos[m].clone(), 0.5),
            quantile(&mut pos[m], 0.95),
            failures[m]
        );
    }
    println!("detection failed on {detect_failures} of {trials} view pairs");
    println!();
    println!(
        "## Propagated uncertainty against the error (perspective, {} axes)",
        calibration.len()
    );
    let column =
        |f: fn(&(f64, f64, f64, f64)) -> f64| calibration.iter().map(f).collect::<Vec<f64>>();
    println!("| figure | error median | sigma median | error / sigma median | within 2 sigma |");
    println!("|---|---:|---:|---:|---:|");
    for (name, error, sigma) in [
        ("fracture-end point (mm)", column(|c| c.0), column(|c| c.1)),
        ("direction (deg)", column(|c| c.2), column(|c| c.3)),
    ] {
        let mut ratio: Vec<f64> = error.iter().zip(&sigma).map(|(e, s)| e / s).collect();
        let within = ratio.iter().filter(|r| **r <= 2.0).count();
        println!(
            "| {name} | {:.3} | {:.3} | {:.1} | {within} of {} |",
            quantile(&mut error.clone(), 0.5),
            quantile(&mut sigma.clone(), 0.5),
            quantile(&mut ratio, 0.5),
            error.len()
        );
    }
    println!(
        "two views' fracture ends apart along the axis: median {:.3} mm, 95th {:.3} mm",
        quantile(&mut disagreement.clone(), 0.5),
        quantile(&mut disagreement, 0.95)
    );
    println!();
    println!(
        "## Time per 1024 x 1024 image (median, 2 cores): render {:.0} ms, detect {:.0} ms",
        quantile(&mut render_s, 0.5) * 1e3,
        quantile(&mut detect_s, 0.5) * 1e3
    );
}
