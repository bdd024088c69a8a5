//! What the segmentation hands to the centreline and lone-fragment fits: the metal level that
//! marks a pin, and the pins' image segments.

/// Residual attenuation somewhere along a pin (steel across a 5 mm pin adds about 4.5).
pub(crate) const PIN_RESIDUAL: f32 = 3.0;
/// A pin's image segment: its two ends and its half-width, px.
pub(crate) type PinSegment = ([f64; 2], [f64; 2], f64);
