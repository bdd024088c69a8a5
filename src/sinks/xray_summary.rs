//! The short summaries `xray detect` and `xray locate` print for a person: what was found in
//! each view with its figures, and what was refused and why (the whole record goes to `--json`).

use serde_json::Value;

/// A number with `digits` decimals, or `?` when the record has none.
fn number(value: &Value, digits: usize) -> String {
    value
        .as_f64()
        .map_or_else(|| "?".to_string(), |x| format!("{x:.digits$}"))
}

/// `[a, b, ...]` as `(a, b, ...)` with `digits` decimals.
fn tuple(value: &Value, digits: usize) -> String {
    let parts: Vec<String> = value
        .as_array()
        .map(|a| a.iter().map(|x| number(x, digits)).collect())
        .unwrap_or_default();
    format!("({})", parts.join(", "))
}

/// One view's detection (`survey_json`) in a few lines: the coin's reading, each shaft's
/// centreline, the pins, and each refusal with its reason.
pub fn detect(value: &Value) -> String {
    let mut lines = vec![value["image"].as_str().unwrap_or("view").to_string()];
    if let Some(m) = value.get("marker") {
        lines.push(format!(
            "  coin: view angle {} deg (sigma {} deg), {} mm/px; ellipse {} x {} px, fit {} px RMS, {} % of its outline",
            number(&value["theta_deg"], 2),
            number(&m["theta_sigma_deg"], 3),
            number(&value["scale_mm_per_px"], 4),
            number(&m["major_px"], 1),
            number(&m["minor_px"], 1),
            number(&m["fit_rms_px"], 3),
            m["arc_coverage"]
                .as_f64()
                .map_or_else(|| "?".to_string(), |c| format!("{:.0}", 100.0 * c)),
        ));
    }
    let shaft = |name: &str, c: &Value| {
        format!(
            "  {name} shaft: fracture end at {} px (sigma {} px), {} samples over {} px, {} px RMS",
            tuple(&c["end_px"], 1),
            number(&c["end_sigma_px"], 2),
            c["samples"].as_u64().unwrap_or(0),
            number(&c["fit_length_px"], 0),
            number(&c["rms_px"], 2),
        )
    };
    if let Some(f) = value.get("fragments") {
        lines.push(shaft("proximal", &f["proximal"]));
        lines.push(shaft("distal", &f["distal"]));
    }
    if let Some(lone) = value.get("lone_fragment") {
        let name = lone["fragment"].as_str().unwrap_or("one");
        lines.push(shaft(&format!("{name} (alone in the field)"), lone));
    }
    if let Some(pins) = value["pins"].as_array() {
        let on = |holder: &str| pins.iter().filter(|p| p["holder"] == holder).count();
        lines.push(format!(
            "  pins: {} on the proximal fragment, {} on the distal",
            on("proximal"),
            on("distal")
        ));
    }
    for r in value["refusals"].as_array().into_iter().flatten() {
        lines.push(format!(
            "  refused: {}: {}",
            r["item"].as_str().unwrap_or("?"),
            r["reason"].as_str().unwrap_or("?")
        ));
    }
    lines.join("\n") + "\n"
}

/// A triangulation (`triangulation_json`, with its `uncertainty` and any registration) in a
/// few lines: each axis with its uncertainty, the fragments' relation, and the correction.
pub fn locate(value: &Value) -> String {
    let thetas = &value["views_theta_deg"];
    let mut lines = vec![format!(
        "{} triangulation of the views at {} and {} deg (marker frame)",
        value["method"].as_str().unwrap_or("?"),
        number(&thetas[0], 2),
        number(&thetas[1], 2)
    )];
    for name in ["proximal", "distal"] {
        let (axis, u) = (&value[name], &value["uncertainty"][name]);
        lines.push(format!(
            "  {name} axis: through {} mm, direction {}; uncertain by {} mm across, {} mm along, {} deg",
            tuple(&axis["point_mm"], 2),
            tuple(&axis["direction"], 4),
            number(&u["across_mm"], 2),
            number(&u["along_mm"], 2),
            number(&u["direction_deg"], 2),
        ));
    }
    let relation = &value["distal_from_proximal"];
    let measured = if value["axial_rotation_measured"].as_bool() == Some(true) {
        "the axial rotation measured from the pins"
    } else {
        "the axial rotation not measured: no pins seen on both fragments"
    };
    lines.push(format!(
        "  distal from proximal: {} mm, rotation vector {} deg ({measured})",
        tuple(&relation["translation_mm"], 2),
        tuple(&relation["rotation_vector_deg"], 2),
    ));
    if let Some(c) = value.get("correction") {
        lines.push(format!(
            "  registered to the meshes; the correction to the target: {} mm, {} deg",
            tuple(&c["translation_mm"], 2),
            number(&c["angle_deg"], 2)
        ));
    }
    lines.join("\n") + "\n"
}
