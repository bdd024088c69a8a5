//! Half-pins in the images: they are found and given to the fragment that holds it, the shaft
//! detection survives them, and from two views they tell each fragment's rotation about its
//! axis, so the malrotation between the fragments is measured.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use imaging::{Holder, Method, detect, pin_directions, triangulate};
use nalgebra::{Isometry3, Point3, Vector3};

/// Pins 30 deg from anterior towards lateral, 45 mm long, 5 mm thick, at 30 and 75 mm (proximal)
/// and 35 and 70 mm (distal) from the fracture, in each fragment's frame.
fn pins(
    marker_from_proximal: &Isometry3<f64>,
    marker_from_distal: &Isometry3<f64>,
) -> Vec<(Point3<f64>, Point3<f64>, f64)> {
    let a = 30f64.to_radians();
    let across = Vector3::new(a.cos(), a.sin(), 0.0) * 0.045;
    let place = |frame: &Isometry3<f64>, z: f64| {
        let base = Point3::new(0.0, 0.0, z);
        (frame * base, frame * (base + across), 0.0025)
    };
    vec![
        place(marker_from_proximal, -0.030),
        place(marker_from_proximal, -0.075),
        place(marker_from_distal, 0.035),
        place(marker_from_distal, 0.070),
    ]
}

#[test]
fn pins_measure_the_malrotation() {
    for (k, rotation_deg) in [-20.0f64, 5.0, 25.0].into_iter().enumerate() {
        let fracture =
            common::displacement(0.02, [0.01, 0.028], [0.1, -0.07], rotation_deg.to_radians());
        let mp = common::marker_from_proximal();
        let md = mp * fracture;
        let mut phantom = common::phantom(&fracture);
        phantom.pins = pins(&mp, &md);
        let scene = phantom.scene();
        let views: Vec<_> = [-45.0f64, 45.0]
            .iter()
            .map(|theta| {
                let (g, img) = common::perspective_view(&scene, *theta, 10 + k as u64);
                let d = detect(&img, &g).unwrap();
                (g, d)
            })
            .collect();
        for (_, d) in &views {
            let count = |h| d.pins.iter().filter(|p| p.holder == h).count();
            assert_eq!(
                (count(Holder::Proximal), count(Holder::Distal)),
                (2, 2),
                "rotation {rotation_deg}: {:?}",
                d.pins
            );
        }
        let pairs = [(&views[0].0, &views[0].1), (&views[1].0, &views[1].1)];
        let t = triangulate(pairs, Method::Perspective).unwrap();
        // The shafts are still found to a fraction of a degree.
        for (axis, truth) in [(&t.proximal, &mp), (&t.distal, &md)] {
            let error = axis
                .direction
                .angle(&(truth.rotation * Vector3::z()))
                .to_degrees();
            assert!(
                error < 0.5,
                "rotation {rotation_deg}: axis off by {error} deg"
            );
        }
        let [p, d] = pin_directions(pairs, &t);
        let (p, d) = (p.unwrap(), d.unwrap());
        // Each fragment's pins as they truly point.
        let a = 30f64.to_radians();
        let across = Vector3::new(a.cos(), a.sin(), 0.0);
        for (got, frame) in [(p, &mp), (d, &md)] {
            let error = got.angle(&(frame.rotation * across)).to_degrees();
            assert!(
                error < 1.0,
                "rotation {rotation_deg}: pins off by {error} deg"
            );
        }
        // The malrotation: the twist from the proximal pins to the distal ones about the axis.
        let z = t.proximal.direction;
        let twist = z.dot(&p.cross(&d)).atan2(p.dot(&d)).to_degrees();
        assert!(
            (twist - rotation_deg).abs() < 1.0,
            "rotation {rotation_deg} deg measured as {twist} deg"
        );
        eprintln!("malrotation {rotation_deg} deg: measured {twist:.3} deg");
    }
}
