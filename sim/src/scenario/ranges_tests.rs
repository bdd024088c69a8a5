//! Tests of the range table: every number of a scenario has a range and every range a number.

use super::*;

#[test]
fn every_number_has_a_range_and_every_range_a_number() {
    let mut s = Scenario::default();
    s.robot.swing_rating_n_m = Some(80.0);
    s.robot.extend_rating_n = Some(1500.0);
    s.robot.swing_speed_deg_per_s = Some(10.0);
    s.robot.extend_speed_mm_per_s = Some(10.0);
    s.robot.ring_radius_mm = Some(200.0);
    s.robot.extend_range_mm = Some([-80.0, 140.0]);
    // One fault with every number set, so that each has a range.
    s.faults.push(crate::twin::spec::FaultEntry {
        step_fraction: Some(0.5),
        duration_s: Some(1.0),
        fraction: Some(0.5),
        offset_mm: Some(1.0),
        offset_deg: Some(1.0),
        drift_mm_per_s: Some(1.0),
        drift_deg_per_s: Some(1.0),
        factor: Some(2.0),
        ramp_s: Some(1.0),
        force_n: Some([1.0, 2.0, 3.0]),
        ..crate::twin::spec::FaultEntry::new(crate::twin::spec::FaultKindChoice::ActuatorWeak, 1.0)
    });
    let fields: Vec<&str> = s.numbers().iter().map(|n| n.1).collect();
    // Every number of the serialized scenario (so a field added later is not missed).
    fn leaves(v: &serde_json::Value, path: &str, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Number(_) => out.push(path.to_string()),
            serde_json::Value::Array(items) => {
                items.iter().for_each(|i| leaves(i, path, out));
            }
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    leaves(v, &p, out);
                }
            }
            _ => {}
        }
    }
    let mut serialized = Vec::new();
    leaves(
        &serde_json::to_value(&s).unwrap_or_default(),
        "",
        &mut serialized,
    );
    for n in &serialized {
        assert!(RANGES.iter().any(|r| r.field == n), "{n} has no range");
        assert!(
            fields.contains(&n.as_str()),
            "{n} is not checked by numbers()"
        );
    }
    for r in RANGES {
        assert!(
            fields.contains(&r.field),
            "{} is not a scenario number",
            r.field
        );
    }
    assert_eq!(s.out_of_range(), None, "the defaults are in range");
}

#[test]
fn a_value_out_of_range_names_its_element() {
    let mut s = Scenario::default();
    s.carm.view_angles_deg[1] = 95.0;
    let e = s.out_of_range().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        e.starts_with("carm.view_angles_deg[1] = 95: allowed is -89 to 89"),
        "{e}"
    );
    s.carm.view_angles_deg[1] = f64::NAN;
    assert!(s.out_of_range().is_some());
}
