//! A fragment alone in the field (the other out of it): which of its ends is the fracture end,
//! and which fragment it is.

use serde::Serialize;

use crate::detect::centreline::check_width;
use crate::detect::centreline::{Centreline, METAL_ABOVE_PROFILE, centreline};
use crate::detect::pins::{Holder, PinImage};
use crate::detect::segmentation::PinSegment;
use crate::geometry::view::ProximalSide;
use crate::image::attenuation::{Attenuation, Circle};

/// One fragment seen alone: a single shaft with one end cut by the field's edge. Its other end,
/// inside the field, is taken for its fracture end (the field is centred on the fracture, as a
/// reduction's views are).
#[derive(Debug, Clone, Serialize)]
pub struct LoneFragment {
    /// Which fragment it is: the proximal one reaches the field's edge on the hip's side
    /// (`ViewGeometry::proximal_side`), its fracture end towards the knee's.
    pub holder: Holder,
    /// Its centreline, the fracture end at the free end.
    pub centreline: Centreline,
    /// The pins seen on it.
    pub pins: Vec<PinImage>,
}

/// What the segmentation found of the one shaft in a view.
pub(crate) struct Shaft<'a> {
    /// The view's attenuation (and its field).
    pub att: &'a Attenuation,
    /// The shaft's extremes along its principal axis, px.
    pub extremes_px: ([f64; 2], [f64; 2]),
    /// Its skeleton, px.
    pub skeleton_px: Vec<[f64; 2]>,
    /// Half the shaft's width in this image, px.
    pub half_width_px: f64,
    /// How near the field's edge an extreme is cut, px.
    pub cut_margin_px: f64,
    /// Length of the axis fit from the fracture end, px.
    pub fit_px: f64,
    /// Which side of the image the hip is on.
    pub proximal_side: ProximalSide,
    /// The pins' image segments.
    pub pin_segments: &'a [PinSegment],
}

/// The shaft as a lone fragment: one extreme cut by the field's edge, the other its fracture
/// end, one bone all along, its pins assigned; `None` when it is not one.
pub(crate) fn find(shaft: &Shaft) -> Option<LoneFragment> {
    let (att, half_width_px) = (shaft.att, shaft.half_width_px);
    let extremes = [shaft.extremes_px.0, shaft.extremes_px.1];
    let (free, cut) = free_and_cut(extremes, &att.field, shaft.cut_margin_px)?;
    let into = {
        let v = [free[0] - cut[0], free[1] - cut[1]];
        let n = v[0].hypot(v[1]).max(1e-9);
        [v[0] / n, v[1] / n]
    };
    // The skeleton less its end spurs (within a shaft width of either end).
    let depth = |p: &[f64; 2]| (p[0] - cut[0]) * into[0] + (p[1] - cut[1]) * into[1];
    let length = depth(&free);
    let points: Vec<[f64; 2]> = shaft
        .skeleton_px
        .iter()
        .copied()
        .filter(|p| depth(p) > half_width_px && depth(p) < length - half_width_px)
        .collect();
    if points.len() < 5 {
        return None;
    }
    let beyond = [
        free[0] + 2.0 * half_width_px * into[0],
        free[1] + 2.0 * half_width_px * into[1],
    ];
    let line = centreline(
        att,
        &points,
        half_width_px,
        beyond,
        2.0 * att.field.radius_px,
        shaft.fit_px,
        None,
        None,
    )?;
    check_width("lone", &line, half_width_px).ok()?;
    // Its end is where the shaft ends: a fall well short of the free extreme (more than a
    // shaft width; an oblique end slants over about one) is another bone's end seen across it
    // (an overlap in projection), not this fragment's.
    if (length - depth(&line.end_px)).abs() > 2.0 * half_width_px {
        return None;
    }
    if !holds_one_bone(att, &line, cut, half_width_px) {
        return None;
    }
    let holder = holder(free, cut, shaft.proximal_side);
    let pins =
        crate::detect::pins::assign(shaft.pin_segments, &[(&line, holder)], 1.5 * half_width_px);
    Some(LoneFragment {
        holder,
        centreline: line,
        pins,
    })
}

/// Of a shaft's two extremes along its axis (px), the free one and the cut one, when exactly
/// one of them is cut: within `margin_px` of the field's edge.
pub(crate) fn free_and_cut(
    extremes: [[f64; 2]; 2],
    field: &Circle,
    margin_px: f64,
) -> Option<([f64; 2], [f64; 2])> {
    let inside = |p: &[f64; 2]| field.contains(p[0], p[1], margin_px);
    match (inside(&extremes[0]), inside(&extremes[1])) {
        (true, false) => Some((extremes[0], extremes[1])),
        (false, true) => Some((extremes[1], extremes[0])),
        _ => None,
    }
}

/// The fragment whose shaft runs from its `cut` end (px) to its `free` fracture end: the
/// proximal one comes from the hip's side of the image.
pub(crate) fn holder(free: [f64; 2], cut: [f64; 2], proximal_side: ProximalSide) -> Holder {
    // Rows grow downwards: a shaft whose free end is lower came from the top.
    let from_top = free[1] > cut[1];
    match (proximal_side, from_top) {
        (ProximalSide::Top, true) | (ProximalSide::Bottom, false) => Holder::Proximal,
        _ => Holder::Distal,
    }
}

/// Whether a lone fragment's shaft is one bone all along it, from its fracture end back to its
/// `cut` end (px). Along the shaft, the bone's share of the attenuation (the central half's mean
/// less the mean of the soft tissue flanking it at two half-widths) nowhere rises above its
/// median by half that median, nor does the difference between the two flanks change by as
/// much. Where another bone lies across the shaft in projection the share rises by about that
/// bone's whole share; where it lies beside it, the flank on its side rises by as much. Metal
/// (a pin across) is skipped. `half_width` is the shaft's half-width, px.
pub(crate) fn holds_one_bone(
    att: &Attenuation,
    line: &Centreline,
    cut: [f64; 2],
    half_width: f64,
) -> bool {
    let v = [
        line.far_px[0] - line.end_px[0],
        line.far_px[1] - line.end_px[1],
    ];
    let n = v[0].hypot(v[1]);
    if n <= 0.0 || half_width <= 0.0 {
        return false;
    }
    let (u, normal) = ([v[0] / n, v[1] / n], [-v[1] / n, v[0] / n]);
    // Mean and largest attenuation over offsets `from..to` half-widths across, `s` px from the
    // end into the shaft.
    let strip = |s: f64, from: f64, to: f64| {
        let p = [line.end_px[0] + s * u[0], line.end_px[1] + s * u[1]];
        let count = 5;
        let (sum, max) = (0..count)
            .map(|k| {
                let o = (from + (to - from) * k as f64 / (count - 1) as f64) * half_width;
                att.sample(p[0] + o * normal[0], p[1] + o * normal[1])
            })
            .fold((0.0, f64::MIN), |(s, m), x| (s + x, m.max(x)));
        (sum / count as f64, max)
    };
    // (bone share, flank difference, largest sample) at `s`.
    let sample = |s: f64| {
        let (centre, peak) = strip(s, -0.5, 0.5);
        let (left, left_peak) = strip(s, -2.5, -1.5);
        let (right, right_peak) = strip(s, 1.5, 2.5);
        (
            centre - 0.5 * (left + right),
            left - right,
            peak.max(left_peak).max(right_peak),
        )
    };
    let step = 0.5;
    let length = (cut[0] - line.end_px[0]) * u[0] + (cut[1] - line.end_px[1]) * u[1];
    let range = |from: f64, to: f64| -> Vec<(f64, f64, f64)> {
        let count = ((to - from) / step).max(0.0) as usize;
        (0..count).map(|k| sample(from + k as f64 * step)).collect()
    };
    let median = |mut values: Vec<f64>| {
        values.sort_by(f64::total_cmp);
        values.get(values.len() / 2).copied()
    };
    let along = range(half_width, length - half_width);
    let (Some(share), Some(sides)) = (
        median(along.iter().map(|b| b.0).collect()),
        median(along.iter().map(|b| b.1).collect()),
    ) else {
        return false;
    };
    // Smoothed over a half-width (single samples' noise is not a bone), metal skipped: a sample
    // whose largest value is above the shaft's lowest peak by more than a bone's share and
    // a pin's margin.
    let floor = along.iter().map(|b| b.2).fold(f64::MAX, f64::min);
    let clean: Vec<&(f64, f64, f64)> = along
        .iter()
        .filter(|b| b.2 <= floor + share.abs() + METAL_ABOVE_PROFILE)
        .collect();
    let window = ((half_width / step) as usize).clamp(1, clean.len().max(1));
    let worst = clean
        .windows(window)
        .map(|w| {
            let k = w.len() as f64;
            let rise = w.iter().map(|b| b.0).sum::<f64>() / k - share;
            let beside = (w.iter().map(|b| b.1).sum::<f64>() / k - sides).abs();
            rise.max(beside)
        })
        .fold(f64::MIN, f64::max);
    share > 0.0 && worst < 0.5 * share
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> Circle {
        Circle {
            centre_px: [512.0, 512.0],
            radius_px: 400.0,
        }
    }

    #[test]
    fn one_end_cut_gives_the_other_as_free() {
        let (cut, free) = ([512.0, 120.0], [520.0, 560.0]);
        assert_eq!(free_and_cut([cut, free], &field(), 20.0), Some((free, cut)));
        assert_eq!(free_and_cut([free, cut], &field(), 20.0), Some((free, cut)));
    }

    #[test]
    fn both_ends_cut_or_both_free_is_no_lone_fragment() {
        // An intact femur, or two fragments merged in projection, crosses the field.
        assert_eq!(
            free_and_cut([[512.0, 115.0], [512.0, 905.0]], &field(), 20.0),
            None
        );
        // A short piece wholly inside: nothing says which end is the fracture's.
        assert_eq!(
            free_and_cut([[512.0, 300.0], [512.0, 700.0]], &field(), 20.0),
            None
        );
    }

    #[test]
    fn the_side_follows_the_hip() {
        // From the top down to a free end at the middle.
        let (free, cut) = ([512.0, 512.0], [500.0, 115.0]);
        assert_eq!(holder(free, cut, ProximalSide::Top), Holder::Proximal);
        assert_eq!(holder(free, cut, ProximalSide::Bottom), Holder::Distal);
        assert_eq!(holder(cut, free, ProximalSide::Top), Holder::Distal);
    }
}
