//! Standard uncertainties of the triangulated shaft axes: each view's fit residuals (the coin's
//! pose, each centreline's offset and direction, each fracture end's place along its
//! centreline) propagated through the triangulation to first order, and how far apart the two
//! views put each fracture end along its axis.
//!
//! Every input is independent and moved by its own standard uncertainty in turn; the
//! triangulation's changes add in quadrature (the covariance `sum J_k J_k^T sigma_k^2`). The
//! inputs' uncertainties come from the residuals of the fits themselves, so they know nothing
//! of model error (a centreline pulled by an overlap, a fracture end that differs between views
//! for an oblique cut): the two views' disagreement is reported beside them for that.

use nalgebra::Vector3;
use serde::Serialize;

use crate::detect::centreline::Centreline;
use crate::detect::chain::Detection;
use crate::detect::marker::pose_from;
use crate::detect::pins::Holder;
use crate::error::ImagingError;
use crate::geometry::view::{Projection, ViewGeometry};
use crate::locate::triangulate::{
    Method, ShaftAxis, Triangulation, closest_on_line_to_ray, triangulate,
};

/// One axis's standard uncertainties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisUncertainty {
    /// The fracture-end point, the root of the covariance's trace (all three axes), mm.
    pub point_mm: f64,
    /// The point along the axis, mm.
    pub along_mm: f64,
    /// The point across the axis (both directions together), mm.
    pub across_mm: f64,
    /// The axis direction (both tilts together), deg.
    pub direction_deg: f64,
    /// How far apart along the axis the two views' fracture ends lie (the closest points of
    /// the axis to each view's end ray), mm: the definition's own consistency.
    pub end_disagreement_mm: f64,
}

/// Both axes' uncertainties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TriangulationUncertainty {
    /// Hip-side fragment.
    pub proximal: AxisUncertainty,
    /// Knee-side fragment.
    pub distal: AxisUncertainty,
}

/// Which fragment an input moves.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Fragment {
    Proximal,
    Distal,
}

/// One input moved by its standard uncertainty.
#[derive(Clone, Copy)]
enum Input {
    /// The coin's pose moved along one principal direction of its covariance by its standard
    /// uncertainty: angle (rad), centre along u and v and depth (m).
    Pose { delta: [f64; 4] },
    /// A centreline moved across itself, px.
    Offset { fragment: Fragment, sigma_px: f64 },
    /// A centreline turned about its fit's centre, rad.
    Turn { fragment: Fragment, sigma_rad: f64 },
    /// A fracture end moved along its centreline, px.
    End { fragment: Fragment, sigma_px: f64 },
}

/// The inputs of one view and their standard uncertainties.
fn inputs(detection: &Detection) -> Vec<Input> {
    let covariance = nalgebra::Matrix4::from_fn(|i, j| detection.marker.pose_covariance[i][j]);
    let eigen = covariance.symmetric_eigen();
    let mut out: Vec<Input> = (0..4)
        .map(|k| {
            let scale = eigen.eigenvalues[k].max(0.0).sqrt();
            let v = eigen.eigenvectors.column(k);
            Input::Pose {
                delta: [v[0] * scale, v[1] * scale, v[2] * scale, v[3] * scale],
            }
        })
        .collect();
    for (fragment, line) in [
        (Fragment::Proximal, &detection.proximal),
        (Fragment::Distal, &detection.distal),
    ] {
        let n = line.effective_samples.max(1.0);
        // A total-least-squares line through n independent points spread evenly over a length
        // L: the offset at their centre has variance s^2 / n and the direction
        // s^2 / (n L^2 / 12), with n the samples' effective number.
        out.push(Input::Offset {
            fragment,
            sigma_px: line.rms_px / n.sqrt(),
        });
        out.push(Input::Turn {
            fragment,
            sigma_rad: line.rms_px / (line.fit_length_px.max(1.0) * (n / 12.0).sqrt()),
        });
        out.push(Input::End {
            fragment,
            sigma_px: line.end_sigma_px,
        });
    }
    out
}

/// The centreline moved by an offset `across` (px), a turn `turn` (rad) about the fit's centre
/// and an end shift `along` (px).
fn moved(line: &Centreline, across: f64, turn: f64, along: f64) -> Centreline {
    let (e, f) = (line.end_px, line.far_px);
    let length = (f[0] - e[0]).hypot(f[1] - e[1]).max(1e-9);
    let u = [(f[0] - e[0]) / length, (f[1] - e[1]) / length];
    let n = [-u[1], u[0]];
    // The fit's centre: half its length from the end.
    let half = 0.5 * line.fit_length_px;
    let at = |s: f64, shift: f64| {
        // A point `s` px from the fit's centre along the line, after the offset and the turn.
        let lateral = across + s * turn;
        [
            e[0] + (half + s + shift) * u[0] + lateral * n[0],
            e[1] + (half + s + shift) * u[1] + lateral * n[1],
        ]
    };
    Centreline {
        end_px: at(-half, along),
        far_px: at(length - half, 0.0),
        ..*line
    }
}

/// The detection with one input moved.
fn perturbed(geometry: &ViewGeometry, detection: &Detection, input: Input) -> Detection {
    let mut d = detection.clone();
    let (fragment, across, turn, along) = match input {
        Input::Pose { delta } => {
            let m = &mut d.marker;
            let sign = f64::from(geometry.angle_sign);
            let step_deg = sign * delta[0].to_degrees();
            m.theta_deg += step_deg;
            m.theta_paper_deg += step_deg;
            let c = &mut m.coin_in_camera_m;
            c[0] += delta[1];
            c[1] += delta[2];
            if geometry.projection == Projection::Perspective {
                c[2] += delta[3];
            }
            m.pose = pose_from(
                m.theta_deg.to_radians(),
                &Vector3::from(m.coin_in_camera_m),
                geometry.projection,
            );
            return d;
        }
        Input::Offset { fragment, sigma_px } => (fragment, sigma_px, 0.0, 0.0),
        Input::Turn {
            fragment,
            sigma_rad,
        } => (fragment, 0.0, sigma_rad, 0.0),
        Input::End { fragment, sigma_px } => (fragment, 0.0, 0.0, sigma_px),
    };
    let line = match fragment {
        Fragment::Proximal => &mut d.proximal,
        Fragment::Distal => &mut d.distal,
    };
    *line = moved(line, across, turn, along);
    d
}

/// Sums of the squared changes of one axis.
#[derive(Default)]
struct Spread {
    along: f64,
    across: f64,
    direction: f64,
}

impl Spread {
    fn add(&mut self, base: &ShaftAxis, moved: &ShaftAxis) {
        let dp = moved.point_in_marker - base.point_in_marker;
        let along = dp.dot(&base.direction);
        self.along += along * along;
        self.across += (dp - base.direction * along).norm_squared();
        self.direction += (moved.direction - base.direction).norm_squared();
    }

    fn finish(&self, end_disagreement_mm: f64) -> AxisUncertainty {
        AxisUncertainty {
            point_mm: 1e3 * (self.along + self.across).sqrt(),
            along_mm: 1e3 * self.along.sqrt(),
            across_mm: 1e3 * self.across.sqrt(),
            direction_deg: self.direction.sqrt().to_degrees(),
            end_disagreement_mm,
        }
    }
}

/// How far apart along `axis` the two views' fracture-end rays pass, mm.
fn end_disagreement(
    views: &[(&ViewGeometry, &Detection); 2],
    axis: &ShaftAxis,
    fragment: Fragment,
) -> f64 {
    let ends: Vec<f64> = views
        .iter()
        .map(|(g, d)| {
            let line = match fragment {
                Fragment::Proximal => &d.proximal,
                Fragment::Distal => &d.distal,
            };
            let (o, r) = d.marker.pose.ray(g, line.end_px[0], line.end_px[1]);
            let p = closest_on_line_to_ray(&axis.point_in_marker, &axis.direction, &o, &r);
            (p - axis.point_in_marker).dot(&axis.direction)
        })
        .collect();
    1e3 * (ends[0] - ends[1]).abs()
}

/// The standard uncertainties of `triangulation` (from `views` by `method`).
pub fn propagate(
    views: [(&ViewGeometry, &Detection); 2],
    method: Method,
    triangulation: &Triangulation,
) -> Result<TriangulationUncertainty, ImagingError> {
    let (mut proximal, mut distal) = (Spread::default(), Spread::default());
    for input in moved_inputs(views)? {
        let t = triangulate(
            [
                (views[0].0, &input.detections[0]),
                (views[1].0, &input.detections[1]),
            ],
            method,
        )?;
        proximal.add(&triangulation.proximal, &t.proximal);
        distal.add(&triangulation.distal, &t.distal);
    }
    Ok(TriangulationUncertainty {
        proximal: proximal.finish(end_disagreement(
            &views,
            &triangulation.proximal,
            Fragment::Proximal,
        )),
        distal: distal.finish(end_disagreement(
            &views,
            &triangulation.distal,
            Fragment::Distal,
        )),
    })
}

/// What one moved input is, in a person's terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputKind {
    /// The coin's pose along a principal direction of its covariance that moves mostly its
    /// angle: the view angle the coin's outline gives.
    CoinAngle,
    /// The same, moving mostly the coin's place across the beam.
    CoinPlace,
    /// The same, moving mostly the coin's depth along the beam (its scale).
    CoinDepth,
    /// A fragment's centreline moved across itself.
    CentrelineOffset,
    /// A fragment's centreline turned about its fit's centre.
    CentrelineTurn,
    /// A fragment's fracture end moved along its centreline.
    FractureEnd,
    /// A fragment's registration to both views, moved along a principal direction of its
    /// covariance (its size: the move as a displacement at the bone's lever arm).
    BoneRegistration,
}

impl InputKind {
    /// The unit of its standard uncertainty ([`MovedInput::sigma`]).
    pub fn unit(self) -> &'static str {
        match self {
            InputKind::CoinAngle | InputKind::CentrelineTurn => "deg",
            InputKind::CoinPlace | InputKind::CoinDepth | InputKind::BoneRegistration => "mm",
            InputKind::CentrelineOffset | InputKind::FractureEnd => "px",
        }
    }

    /// What it is, for a person, with the fragment it belongs to (`None` for the coin).
    pub fn name(self, fragment: Option<Holder>) -> String {
        let of = fragment.map_or(String::new(), |f| format!("{} ", f.name()));
        match self {
            InputKind::CoinAngle => "coin's view angle".into(),
            InputKind::CoinPlace => "coin's place across the beam".into(),
            InputKind::CoinDepth => "coin's depth (its scale)".into(),
            InputKind::CentrelineOffset => format!("{of}centreline's offset"),
            InputKind::CentrelineTurn => format!("{of}centreline's direction"),
            InputKind::FractureEnd => format!("{of}fracture end"),
            InputKind::BoneRegistration => format!("{of}fragment's registration to both views"),
        }
    }
}

/// One view's input moved by its standard uncertainty, with the pair of detections it gives.
#[derive(Debug, Clone)]
pub struct MovedInput {
    /// The view it belongs to, 0 or 1.
    pub view: usize,
    /// What it is.
    pub kind: InputKind,
    /// The fragment it belongs to (`None` for the coin).
    pub fragment: Option<Holder>,
    /// Its standard uncertainty in its own unit: deg for the coin's angle and a centreline's
    /// turn, mm for the coin's place and depth, px for an offset or an end.
    pub sigma: f64,
    /// Both views' detections with this input moved.
    pub detections: [Detection; 2],
}

fn holder(fragment: Fragment) -> Holder {
    match fragment {
        Fragment::Proximal => Holder::Proximal,
        Fragment::Distal => Holder::Distal,
    }
}

/// Every input of both views moved by its standard uncertainty in turn, each with the pair of
/// detections it gives, so that a later stage can carry each through its own computation (the
/// fragments' frames, the alignment) and add the changes in quadrature. Inputs with a zero
/// uncertainty are left out; a non-finite one is an error.
pub fn moved_inputs(
    views: [(&ViewGeometry, &Detection); 2],
) -> Result<Vec<MovedInput>, ImagingError> {
    moved_inputs_of(views, &|_| true)
}

/// [`moved_inputs`] of the kinds `keep` takes only (the others neither moved nor checked).
pub fn moved_inputs_of(
    views: [(&ViewGeometry, &Detection); 2],
    keep: &dyn Fn(InputKind) -> bool,
) -> Result<Vec<MovedInput>, ImagingError> {
    let mut out = Vec::new();
    for k in 0..2 {
        let covariance = &views[k].1.marker.pose_covariance;
        for input in inputs(views[k].1) {
            // The size of the move in its own units: zero moves nothing, a non-finite one is no
            // uncertainty at all.
            let size = match input {
                Input::Pose { delta } => delta.iter().map(|v| v * v).sum::<f64>().sqrt(),
                Input::Offset { sigma_px, .. } | Input::End { sigma_px, .. } => sigma_px,
                Input::Turn { sigma_rad, .. } => sigma_rad,
            };
            let (kind, fragment, sigma) = match input {
                Input::Pose { delta } => {
                    // The parameter this direction moves by the most of its own standard
                    // uncertainty names it.
                    let share =
                        |i: usize| delta[i].powi(2) / covariance[i][i].max(f64::MIN_POSITIVE);
                    let (kind, sigma) = if share(0) >= share(1).max(share(2)).max(share(3)) {
                        (InputKind::CoinAngle, delta[0].abs().to_degrees())
                    } else if share(3) >= share(1).max(share(2)) {
                        (InputKind::CoinDepth, 1e3 * delta[3].abs())
                    } else {
                        (InputKind::CoinPlace, 1e3 * delta[1].hypot(delta[2]))
                    };
                    (kind, None, sigma)
                }
                Input::Offset { fragment, sigma_px } => {
                    (InputKind::CentrelineOffset, Some(fragment), sigma_px)
                }
                Input::Turn {
                    fragment,
                    sigma_rad,
                } => (
                    InputKind::CentrelineTurn,
                    Some(fragment),
                    sigma_rad.to_degrees(),
                ),
                Input::End { fragment, sigma_px } => {
                    (InputKind::FractureEnd, Some(fragment), sigma_px)
                }
            };
            if !keep(kind) {
                continue;
            }
            if !size.is_finite() {
                let what = match kind {
                    InputKind::CoinAngle | InputKind::CoinPlace | InputKind::CoinDepth => {
                        "the coin's pose".to_string()
                    }
                    _ => format!("the {}", kind.name(fragment.map(holder))),
                };
                return Err(ImagingError::Refused {
                    item: format!("{what} in view {}", k + 1),
                    figure: "its standard uncertainty is not finite (its fit has no residual \
                             degrees of freedom, or its profile no fall)"
                        .into(),
                });
            }
            if size == 0.0 {
                continue;
            }
            let moved = perturbed(views[k].0, views[k].1, input);
            let detections = if k == 0 {
                [moved, views[1].1.clone()]
            } else {
                [views[0].1.clone(), moved]
            };
            out.push(MovedInput {
                view: k,
                kind,
                fragment: fragment.map(holder),
                sigma,
                detections,
            });
        }
    }
    Ok(out)
}
