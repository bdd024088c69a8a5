//! Half-pins in one image: each pin's projected segment (from the metal mask) and which
//! fragment holds it. Their directions in 3D are `locate::pins`.

use serde::Serialize;

use crate::detect::centreline::Centreline;

/// Which fragment a pin holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Holder {
    /// The hip-side fragment.
    Proximal,
    /// The knee-side fragment.
    Distal,
}

impl Holder {
    /// The fragment's name, as in messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            Holder::Proximal => "proximal",
            Holder::Distal => "distal",
        }
    }
}

/// One pin's image: its two ends, px.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PinImage {
    /// The end in the shaft (where the pin meets the fragment's centreline).
    pub base_px: [f64; 2],
    /// The free end, outside the bone.
    pub tip_px: [f64; 2],
    /// Half the pin's width in the image, px.
    pub half_width_px: f64,
    /// The fragment it holds.
    pub holder: Holder,
}

/// Perpendicular distance of `p` from the line through a centreline, px.
fn distance_to(line: &Centreline, p: [f64; 2]) -> f64 {
    let d = [
        line.far_px[0] - line.end_px[0],
        line.far_px[1] - line.end_px[1],
    ];
    let n = d[0].hypot(d[1]).max(1e-9);
    ((p[0] - line.end_px[0]) * d[1] - (p[1] - line.end_px[1]) * d[0]).abs() / n
}

/// How far along a centreline (from its fracture end) `p` lies, px.
fn along(line: &Centreline, p: [f64; 2]) -> f64 {
    let d = [
        line.far_px[0] - line.end_px[0],
        line.far_px[1] - line.end_px[1],
    ];
    let n = d[0].hypot(d[1]).max(1e-9);
    ((p[0] - line.end_px[0]) * d[0] + (p[1] - line.end_px[1]) * d[1]) / n
}

/// Pins from their image segments (two ends each, either order): the end nearer a centreline
/// is the base, and that centreline's fragment holds the pin (`shafts`: the centrelines seen,
/// each with its fragment). Segments that meet neither
/// shaft (within `reach` px) are not pins of the frame and are dropped.
pub fn assign(
    segments: &[([f64; 2], [f64; 2], f64)],
    shafts: &[(&Centreline, Holder)],
    reach: f64,
) -> Vec<PinImage> {
    let mut out = Vec::new();
    for &(a, b, half_width_px) in segments {
        let mut best: Option<(f64, PinImage)> = None;
        for &(line, holder) in shafts {
            for (base, tip) in [(a, b), (b, a)] {
                let d = distance_to(line, base);
                // The base must sit on the fragment's own side of its fracture end.
                if along(line, base) > 0.0 && d < reach && best.is_none_or(|(e, _)| d < e) {
                    best = Some((
                        d,
                        PinImage {
                            base_px: base,
                            tip_px: tip,
                            half_width_px,
                            holder,
                        },
                    ));
                }
            }
        }
        if let Some((_, pin)) = best {
            out.push(pin);
        }
    }
    out
}
