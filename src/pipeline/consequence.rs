//! Refusal by consequence (issue 28): every input of both views (each coin's pose, each
//! centreline's offset and direction, each fracture end) is moved by its standard uncertainty
//! in turn and carried through the triangulation and the fragments' frames to the alignment the
//! plan would leave; the changes add in quadrature. A pair of views is refused only when the
//! 95 % bound of a component of that alignment exceeds the scenario's tolerance, and the
//! refusal names the input that carries most of it and what would fix it.
//!
//! First order, residual-based: the inputs' uncertainties come from their fits' residuals, so
//! they know nothing of model error (a centreline pulled by an overlap); the pins' directions
//! are taken as seen.

use imaging::locate::{InputKind, MovedInput};
use nalgebra::{Isometry3, Matrix2, Vector2};
use serde::Serialize;
use sim::scenario::ToleranceSection;

/// 95 % quantile of chi-square with one degree of freedom (1.96 squared).
const CHI2_1_95: f64 = 3.841_458_820_694_124;
/// 95 % quantile of chi-square with two degrees of freedom (`-2 ln 0.05`).
const CHI2_2_95: f64 = 5.991_464_547_107_979;

/// The largest angle from face-on a view is read at, deg (the marker's limit).
const MAX_VIEW_DEG: f64 = imaging::detect::coin_profile::MAX_VIEW_DEG;

/// The input that carries most of a component's bound.
#[derive(Debug, Clone, Serialize)]
pub struct Dominant {
    /// The view, 1 or 2.
    pub view: usize,
    /// What the input is.
    pub input: InputKind,
    /// The fragment it belongs to (`None`: the coin).
    pub fragment: Option<&'static str>,
    /// What it is, for a person ("distal centreline's direction").
    pub name: String,
    /// Its standard uncertainty, in `unit`.
    pub sigma: f64,
    /// The unit of `sigma`.
    pub unit: &'static str,
    /// Its share of the component's variance, 0 to 1.
    pub share: f64,
    /// What would bring it down, for a person.
    pub fix: String,
}

/// One component of the alignment: its 95 % bound from the images against its tolerance.
#[derive(Debug, Clone, Serialize)]
pub struct ComponentBound {
    /// `translation`, `length`, `angulation` or `rotation` (as the tolerance names them).
    pub component: &'static str,
    /// The standard uncertainty of the alignment error the images' uncertainty alone leaves,
    /// in `unit` (for the two-dimensional translation and angulation, along their worst
    /// direction).
    pub sigma: f64,
    /// Its 95 % bound, in `unit`: `sigma` times the square root of chi-square's 95 % quantile
    /// with 2 degrees of freedom (translation, angulation) or 1 (length, rotation).
    pub bound_95: f64,
    /// The scenario's tolerance, in `unit`.
    pub tolerance: f64,
    /// mm or deg.
    pub unit: &'static str,
    /// The input that carries most of it.
    pub dominant: Option<Dominant>,
}

/// The alignment's uncertainty from both views' inputs.
#[derive(Debug, Clone, Serialize)]
pub struct AlignmentUncertainty {
    /// Every component of the tolerance (none when the views do not bound it).
    pub components: Vec<ComponentBound>,
    /// How many inputs were moved.
    pub inputs: usize,
    /// Why the views do not bound the alignment at all (an input without a finite
    /// uncertainty, a moved input that no longer triangulates), if they do not.
    pub unbounded: Option<String>,
}

impl AlignmentUncertainty {
    /// The views do not bound the alignment, for the reason given.
    pub fn unbounded(why: String) -> Self {
        Self {
            components: Vec::new(),
            inputs: 0,
            unbounded: Some(why),
        }
    }

    /// The component nearest to (or furthest beyond) its tolerance, by bound over tolerance.
    pub fn tightest(&self) -> Option<&ComponentBound> {
        self.components
            .iter()
            .max_by(|a, b| (a.bound_95 / a.tolerance).total_cmp(&(b.bound_95 / b.tolerance)))
    }

    /// The component furthest beyond its tolerance, if any is.
    pub fn beyond_tolerance(&self) -> Option<&ComponentBound> {
        self.tightest().filter(|c| c.bound_95 > c.tolerance)
    }

    /// The refusal of a pair whose uncertainty carries the alignment beyond the tolerance: one
    /// sentence with the component, its bound, the input that dominates it and the fix.
    pub fn refusal(&self) -> Option<String> {
        if let Some(why) = &self.unbounded {
            return Some(format!(
                "the views do not bound the alignment, so nothing says it is within the \
                 tolerance: {why}"
            ));
        }
        let c = self.beyond_tolerance()?;
        let mut text = format!(
            "the views do not fix the alignment within the tolerance: the 95 % bound of its {} \
             from the images' uncertainty is {:.2} {} against the {} {} allowed",
            c.component, c.bound_95, c.unit, c.tolerance, c.unit
        );
        if let Some(d) = &c.dominant {
            text.push_str(&format!(
                "; {:.0} % of it comes from the {} in view {} (standard uncertainty {:.3} {}): {}",
                100.0 * d.share,
                d.name,
                d.view,
                d.sigma,
                d.unit,
                d.fix
            ));
        }
        Some(text)
    }
}

/// The change one moved input makes to the alignment the plan leaves, in the proximal frame.
#[derive(Debug, Clone, Copy)]
pub struct Change {
    /// The distal fracture end across the proximal axis, m.
    pub across: Vector2<f64>,
    /// Along it, m.
    pub along: f64,
    /// The tilt of the distal axis (rotation vector's x and y), rad.
    pub tilt: Vector2<f64>,
    /// The twist about the axis, rad.
    pub twist: f64,
}

/// The change of the alignment when the estimated relation of the fragments is `moved`
/// instead of `nominal`, for a plan towards `target` (every relation the distal fragment in
/// the proximal frame).
pub fn alignment_change(
    nominal: &Isometry3<f64>,
    moved: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> Change {
    // The robot takes the estimated relation to the target; the true relation (here the
    // nominal estimate) then ends at target * estimate^-1 * truth.
    let achieved = target * moved.inverse() * nominal;
    let d = achieved.translation.vector - target.translation.vector;
    let w = (achieved.rotation * target.rotation.inverse()).scaled_axis();
    Change {
        across: Vector2::new(d.x, d.y),
        along: d.z,
        tilt: Vector2::new(w.x, w.y),
        twist: w.z,
    }
}

/// What would bring a dominant input down, from what it is and where its view stands; `ratio`
/// is the bound over the tolerance.
fn fix_for(k: usize, kind: InputKind, theta_deg: [f64; 2], ratio: f64) -> String {
    let theta = theta_deg[k].abs();
    // Two views `apart` degrees apart fix an axis with an error that grows as 1 / sin(apart):
    // spreading them to 90 deg apart would shrink the bound by that factor at most, so it is
    // worth saying when that alone could bring the bound within the tolerance.
    let apart = (theta_deg[0] - theta_deg[1]).abs();
    let gain = 1.0 / apart.to_radians().sin().abs().max(1e-9);
    let spread = if gain >= ratio && ratio > 1.0 {
        format!(
            "; the views are {apart:.0} deg apart: spread them towards 90 deg apart, which \
             fixes the axes up to {gain:.1} times better"
        )
    } else {
        String::new()
    };
    let view = k + 1;
    // The outline's minor axis changes as sin(theta) with the angle, so the angle's
    // uncertainty falls as 1 / sin(theta): the bound falls below the tolerance at
    // sin(theta') = ratio sin(theta).
    let wanted = (ratio * theta.to_radians().sin()).asin().to_degrees();
    let main = match kind {
        // Within the tolerance there is nothing to turn for.
        InputKind::CoinAngle if ratio <= 1.0 => format!(
            "view {view} at {theta:.1} deg from face-on already holds it within the tolerance"
        ),
        InputKind::CoinAngle if wanted.is_finite() && wanted <= MAX_VIEW_DEG => format!(
            "view {view} is {theta:.1} deg from face-on, where the coin's outline changes little \
             with the angle: turn the C-arm to at least {:.0} deg from face-on",
            wanted.ceil()
        ),
        InputKind::CoinAngle => format!(
            "turning view {view} (at {theta:.1} deg) up to the marker's {MAX_VIEW_DEG} deg cannot \
             fix it: keep pins and bone clear of the coin, or use a larger coin"
        ),
        InputKind::CoinPlace | InputKind::CoinDepth => format!(
            "the coin's scale in view {view} is loosely fixed: place the coin nearer the field's \
             centre, or use a larger coin"
        ),
        InputKind::CentrelineOffset | InputKind::CentrelineTurn => format!(
            "show more of that fragment's shaft in view {view} (femur.axis_fit_length_mm), clear \
             of the other fragment and the pins"
        ),
        InputKind::BoneRegistration => "the fragment's DRR matches the views loosely: show more \
             of it in both views, clear of the other fragment and the pins, or use a finer CT \
             (imaging.ct_voxel_mm)"
            .to_string(),
        InputKind::FractureEnd => format!(
            "in view {view} the fracture end is not sharply seen: a view with the fracture line \
             nearer edge-on"
        ),
    };
    main + &spread
}

/// Both fragments' frames in the marker frame: (`marker_from_proximal`, `marker_from_distal`).
pub type FragmentFrames = (Isometry3<f64>, Isometry3<f64>);

/// The alignment's uncertainty from `moved` (each input moved, with the fragment frames it
/// gives, `(marker_from_proximal, marker_from_distal)`), about the nominal frames, for a plan
/// towards `target` (the distal fragment in the proximal frame), against `tolerance`.
/// `theta_deg` is each view's angle as read, for the fix.
pub fn alignment_uncertainty(
    nominal: (&Isometry3<f64>, &Isometry3<f64>),
    moved: &[(MovedInput, FragmentFrames)],
    target: &Isometry3<f64>,
    tolerance: &ToleranceSection,
    theta_deg: [f64; 2],
) -> AlignmentUncertainty {
    let nominal_rel = nominal.0.inverse() * nominal.1;
    let changes: Vec<_> = moved
        .iter()
        .map(|(_, (p, d))| alignment_change(&nominal_rel, &(p.inverse() * d), target))
        .collect();
    let planar = |pick: &dyn Fn(&Change) -> Vector2<f64>| {
        let c: Matrix2<f64> = changes
            .iter()
            .map(|v| pick(v) * pick(v).transpose())
            .fold(Matrix2::zeros(), |a, b| a + b);
        let eigen = c.symmetric_eigen();
        let i = if eigen.eigenvalues[0] >= eigen.eigenvalues[1] {
            0
        } else {
            1
        };
        let lambda = eigen.eigenvalues[i].max(0.0);
        let e: Vector2<f64> = eigen.eigenvectors.column(i).into();
        let shares: Vec<f64> = changes
            .iter()
            .map(|v| {
                if lambda > 0.0 {
                    e.dot(&pick(v)).powi(2) / lambda
                } else {
                    0.0
                }
            })
            .collect();
        (lambda.sqrt(), CHI2_2_95.sqrt(), shares)
    };
    let scalar = |pick: &dyn Fn(&Change) -> f64| {
        let var: f64 = changes.iter().map(|v| pick(v).powi(2)).sum();
        let shares: Vec<f64> = changes
            .iter()
            .map(|v| {
                if var > 0.0 {
                    pick(v).powi(2) / var
                } else {
                    0.0
                }
            })
            .collect();
        (var.sqrt(), CHI2_1_95.sqrt(), shares)
    };
    // Each component: (its standard uncertainty in SI, the bound's multiple of it, each input's
    // share), and the factor to its unit.
    let parts = [
        (
            "translation",
            planar(&|v| v.across),
            1e3,
            tolerance.translation_mm,
            "mm",
        ),
        (
            "length",
            scalar(&|v| v.along),
            1e3,
            tolerance.length_mm,
            "mm",
        ),
        (
            "angulation",
            planar(&|v| v.tilt),
            1f64.to_degrees(),
            tolerance.angulation_deg,
            "deg",
        ),
        (
            "rotation",
            scalar(&|v| v.twist),
            1f64.to_degrees(),
            tolerance.rotation_deg,
            "deg",
        ),
    ];
    let component = |name: &'static str,
                     sigma: f64,
                     bound: f64,
                     tolerance: f64,
                     unit: &'static str,
                     shares: &[f64]| {
        let dominant = shares
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .filter(|(_, s)| **s > 0.0)
            .map(|(k, &share)| {
                let input = &moved[k].0;
                Dominant {
                    view: input.view + 1,
                    input: input.kind,
                    fragment: input.fragment.map(|f| f.name()),
                    name: input.kind.name(input.fragment),
                    sigma: input.sigma,
                    unit: input.kind.unit(),
                    share,
                    fix: fix_for(input.view, input.kind, theta_deg, bound / tolerance),
                }
            });
        ComponentBound {
            component: name,
            sigma,
            bound_95: bound,
            tolerance,
            unit,
            dominant,
        }
    };
    AlignmentUncertainty {
        components: parts
            .iter()
            .map(|(name, (sigma, k, shares), to_unit, tolerance, unit)| {
                let sigma = to_unit * sigma;
                component(name, sigma, k * sigma, *tolerance, unit, shares)
            })
            .collect(),
        inputs: moved.len(),
        unbounded: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn a_moved_estimate_changes_the_alignment_by_its_inverse() {
        // The estimate's distal frame 1 mm too far along x and 0.01 rad turned about z: the robot
        // then leaves the true fragment 1 mm and 0.01 rad the other way.
        let nominal = Isometry3::identity();
        let moved = Isometry3::from_parts(
            Translation3::new(1e-3, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.01),
        );
        let c = alignment_change(&nominal, &moved, &Isometry3::identity());
        assert!((c.across.x + 1e-3 * 0.01f64.cos()).abs() < 1e-12, "{c:?}");
        assert!((c.across.y - 1e-3 * 0.01f64.sin()).abs() < 1e-12, "{c:?}");
        assert!(c.along.abs() < 1e-12 && c.tilt.norm() < 1e-12);
        assert!((c.twist + 0.01).abs() < 1e-12);
    }

    #[test]
    fn the_face_on_fix_asks_for_the_angle_where_the_bound_meets_the_tolerance() {
        // At 10 deg with the bound twice the tolerance: sin(theta') = 2 sin(10 deg).
        let text = fix_for(0, InputKind::CoinAngle, [10.0, 55.0], 2.0);
        let wanted = (2.0 * 10f64.to_radians().sin()).asin().to_degrees().ceil();
        assert!(
            text.contains(&format!("at least {wanted:.0} deg")),
            "{text}"
        );
        // 45 deg apart: spreading them could gain 1.41 at most, short of the 2 needed.
        assert!(!text.contains("spread"), "{text}");
        // 15 deg apart: it could gain 3.9.
        let near = fix_for(0, InputKind::CoinAngle, [10.0, 25.0], 2.0);
        assert!(
            near.contains("15 deg apart") && near.contains("3.9 times"),
            "{near}"
        );
        // At 60 deg a bound twice the tolerance cannot be turned away.
        assert!(fix_for(1, InputKind::CoinAngle, [10.0, 60.0], 2.0).contains("cannot"));
    }
}
