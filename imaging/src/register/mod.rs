//! Stage `register`: each fragment's mesh, as a CT would give it, posed in six degrees of
//! freedom so that its projections match both views (intensity-based 2D/3D registration, the
//! method of xreg): CT resampling (`ct`), DRRs over a resolution pyramid (`drr`), gradient
//! correlation with the coin and pins masked (`similarity`), and the joint Levenberg-Marquardt
//! solve with its covariance (`solve`). The edge method (`detect`, `locate`) gives the start.

pub mod ct;
pub mod drr;
pub mod frame;
mod joint;
mod lm;
pub mod similarity;
pub mod solve;
pub mod view_prior;

pub use drr::RigidBody;
pub use similarity::Masked;
pub use solve::{LevelReport, Params, RefinedView, RegistrationView, Solved, SolverOptions, solve};
pub use view_prior::ViewPrior;

use nalgebra::{Isometry3, Point3};

use crate::detect::chain::Detection;

/// What the DRR cannot hold in one view, from its detection: the coin (its ellipse's major
/// axis, and `margin_px` more) and every pin seen (from where it meets the shaft's centreline,
/// taken on through the bone by `through_px`, to its free end, `margin_px` wider).
pub fn masked_from(detection: &Detection, margin_px: f64, through_px: f64) -> Vec<Masked> {
    let e = &detection.marker.ellipse;
    let mut out = vec![Masked::Disc {
        centre_px: e.centre_px,
        radius_px: 0.5 * e.major_px + margin_px,
    }];
    for pin in &detection.pins {
        let d = [
            pin.tip_px[0] - pin.base_px[0],
            pin.tip_px[1] - pin.base_px[1],
        ];
        let n = d[0].hypot(d[1]).max(1e-9);
        out.push(Masked::Band {
            from_px: [
                pin.base_px[0] - d[0] / n * through_px,
                pin.base_px[1] - d[1] / n * through_px,
            ],
            to_px: pin.tip_px,
            half_width_px: pin.half_width_px + margin_px,
        });
    }
    out
}

/// The centroid of a body's vertices (posed at `marker_from_body`) that every view shows
/// inside its field: what the views constrain, and where its rotation is best turned about.
/// `None` when no vertex is in every view.
pub fn centre_in_view(
    body: &RigidBody,
    marker_from_body: &Isometry3<f64>,
    views: &[RegistrationView<'_>],
) -> Option<Point3<f64>> {
    let (mut sum, mut count) = (nalgebra::Vector3::zeros(), 0usize);
    for (mesh, _) in &body.parts {
        for v in &mesh.vertices {
            let p = marker_from_body * v;
            let seen = views.iter().all(|view| {
                view.pose
                    .project(view.geometry, &p)
                    .is_some_and(|[x, y]| view.attenuation.field.contains(x, y, 0.0))
            });
            if seen {
                sum += p.coords;
                count += 1;
            }
        }
    }
    (count > 0).then(|| Point3::from(sum / count as f64))
}
