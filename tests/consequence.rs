//! Refusal by consequence (issue 28), checked against the truth: the alignment's uncertainty
//! propagated from one pair's fit residuals is compared with the spread of the alignment the
//! plan would leave over renders that differ only in their noise.
//!
//! The claim is the edge method's (`imaging.method = "edges"`), whose inputs' uncertainties come
//! from noise-limited fits. Measured (16 seeds, the cylinder): the propagation gives 0.25
//! (translation), 0.41 (length), 0.37 (angulation) and 0.66 (rotation) of the spread.
//! Registration's covariance comes from its residuals, which hold the model's mismatch as well
//! as the noise (the README gives its coverage of the true error). It is optimistic: the fits' residuals
//! understate their inputs' uncertainty (the coin's pose most). So a refusal is never a false
//! alarm of the noise, but a pair can pass whose true bound exceeds the tolerance; the README
//! says by how much.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Vector2};
use robossis::pipeline;
use robossis::pipeline::consequence::alignment_change;

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// Largest standard deviation of 2D samples along any direction.
fn planar_sd(samples: &[Vector2<f64>]) -> f64 {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<Vector2<f64>>() / n;
    let c = samples
        .iter()
        .map(|v| (v - mean) * (v - mean).transpose())
        .fold(Matrix2::zeros(), |a, b| a + b)
        / (n - 1.0);
    c.symmetric_eigen().eigenvalues.max().max(0.0).sqrt()
}

fn scalar_sd(samples: &[f64]) -> f64 {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    (samples.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

#[test]
fn the_edge_methods_propagated_uncertainty_is_no_wider_than_the_spread_over_noise_seeds() {
    // The idealized cylinder (no bow, so the fits' residuals are noise), the edge method: 16
    // renders that differ
    // in their noise seed. The propagated standard uncertainty of each component (from one
    // render, seed 1) against the seeds' standard deviation.
    let (mut base, _) =
        pipeline::scenario_file::load(Some(&scenario("cylinder_shaft.toml"))).unwrap();
    base.imaging.method = sim::scenario::ImagingMethod::Edges;
    let seeds = 16;
    let mut across = Vec::new();
    let mut along = Vec::new();
    let mut tilt = Vec::new();
    let mut twist = Vec::new();
    let mut propagated = None;
    for seed in 1..=seeds {
        let mut s = base.clone();
        s.carm.seed = seed;
        let prep = pipeline::prepare(s, None).unwrap();
        let acq = pipeline::acquire(&prep).unwrap();
        let est = pipeline::estimate(&prep, &acq).unwrap();
        let truth = acq.marker_from_proximal.inverse() * acq.marker_from_distal;
        let estimated = est.marker_from_proximal.inverse() * est.marker_from_distal;
        // The alignment the plan leaves when the estimate is `estimated` and the truth `truth`.
        let c = alignment_change(&truth, &estimated, &prep.proximal_from_distal_target);
        across.push(c.across);
        along.push(c.along);
        tilt.push(c.tilt);
        twist.push(c.twist);
        if seed == 1 {
            propagated = Some(est.alignment_uncertainty.clone());
        }
    }
    let u = propagated.unwrap();
    let sigma = |name: &str| {
        u.components
            .iter()
            .find(|c| c.component == name)
            .unwrap()
            .sigma
    };
    let measured = [
        ("translation", 1e3 * planar_sd(&across)),
        ("length", 1e3 * scalar_sd(&along)),
        ("angulation", planar_sd(&tilt).to_degrees()),
        ("rotation", scalar_sd(&twist).to_degrees()),
    ];
    let mut report = Vec::new();
    for (name, sd) in measured {
        let ratio = sigma(name) / sd;
        report.push(format!(
            "{name}: propagated {:.4}, over seeds {sd:.4} (ratio {ratio:.2})",
            sigma(name)
        ));
    }
    eprintln!("{}", report.join("\n"));
    // One-sided: the propagated uncertainty must not exceed the spread it stands for (a
    // refusal by consequence must not be a false alarm of the noise). 16 samples give the
    // spread to 18 % at one sigma; two sigmas of that is the margin.
    let margin = 1.0 + 2.0 / (2.0 * (seeds as f64 - 1.0)).sqrt();
    for (name, sd) in measured {
        let ratio = sigma(name) / sd;
        assert!(
            ratio <= margin,
            "{name}: the propagated uncertainty is {ratio:.2} times the spread over seeds\n{}",
            report.join("\n")
        );
    }
}

#[test]
fn views_near_ap_are_judged_by_their_consequence_and_land_within_the_tolerance() {
    // The cylinder with view 1 at 2, 10 and 20 deg from face-on (view 2 at 45 deg). A share of
    // the angle refused all three before (0.1 % of 20 deg is 0.02 deg); what the angle costs
    // the alignment is small: none is refused and each plan lands within the tolerance.
    let (base, _) = pipeline::scenario_file::load(Some(&scenario("cylinder_shaft.toml"))).unwrap();
    for theta in [-2.0, -10.0, -20.0] {
        let mut s = base.clone();
        s.carm.view_angles_deg = [theta, 45.0];
        let prep = pipeline::prepare(s, None).unwrap();
        let acq = pipeline::acquire(&prep).unwrap();
        let est = pipeline::estimate(&prep, &acq).unwrap_or_else(|e| panic!("{theta} deg: {e}"));
        assert!(
            est.alignment_uncertainty.refusal().is_none(),
            "{theta} deg: {:?}",
            est.alignment_uncertainty.refusal()
        );
        let (plan, checks) =
            pipeline::plan(&prep, &est.marker_from_proximal, &est.marker_from_distal).unwrap();
        assert!(checks.passed(), "{theta} deg: {:?}", checks.violations);
        let error = prep
            .anatomy
            .alignment_error(&pipeline::planned_end(&prep, &plan));
        assert!(
            pipeline::within_tolerance(&prep.scenario, &error),
            "{theta} deg: {error:?}"
        );
    }
}
