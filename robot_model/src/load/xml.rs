//! The URDF's second reading, as XML (urdf-rs drops unknown elements): the loop closures, the
//! transmissions, and the line of every element, so that errors can name it.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use crate::error::ModelError;

/// What urdf-rs does not keep: loop closures, transmissions, and line numbers.
pub(super) struct Extras {
    pub(super) closures: Vec<ClosureXml>,
    pub(super) transmitted_joints: HashMap<String, u32>,
    pub(super) lines: HashMap<(&'static str, String), u32>,
}

pub(super) struct ClosureXml {
    pub(super) name: String,
    pub(super) line: u32,
    pub(super) kind: String,
    pub(super) rod_link: String,
    pub(super) rod_from_ball: Isometry3<f64>,
    pub(super) ring_link: String,
    pub(super) ring_from_ball: Isometry3<f64>,
    pub(super) cone_half_angle_rad: Option<f64>,
}

pub(super) fn line_of(doc: &roxmltree::Document, node: roxmltree::Node) -> u32 {
    doc.text_pos_at(node.range().start).row
}

pub(super) fn invalid(
    element: impl Into<String>,
    line: u32,
    problem: impl Into<String>,
) -> ModelError {
    ModelError::Invalid {
        element: element.into(),
        line,
        problem: problem.into(),
    }
}

pub(super) fn parse_triplet(
    text: Option<&str>,
    element: &str,
    line: u32,
) -> Result<[f64; 3], ModelError> {
    let Some(text) = text else {
        return Ok([0.0; 3]);
    };
    let values: Vec<f64> = text
        .split_whitespace()
        .map(str::parse::<f64>)
        .collect::<Result<_, _>>()
        .map_err(|_| invalid(element, line, format!("\"{text}\" is not three numbers")))?;
    match values.as_slice() {
        [x, y, z] if values.iter().all(|v| v.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(invalid(
            element,
            line,
            format!("\"{text}\" is not three finite numbers"),
        )),
    }
}

pub(super) fn pose_from(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

impl Extras {
    pub(super) fn read(doc: &roxmltree::Document) -> Result<Self, ModelError> {
        let root = doc.root_element();
        let mut lines = HashMap::new();
        let mut closures = Vec::new();
        let mut transmitted_joints = HashMap::new();
        for node in root.children().filter(|n| n.is_element()) {
            let line = line_of(doc, node);
            let name = node.attribute("name").unwrap_or_default().to_string();
            match node.tag_name().name() {
                "link" => {
                    lines.insert(("link", name), line);
                }
                "joint" => {
                    lines.insert(("joint", name), line);
                }
                "transmission" => {
                    let element = format!("transmission \"{name}\"");
                    let joints: Vec<_> = node
                        .children()
                        .filter(|c| c.has_tag_name("joint"))
                        .collect();
                    if joints.is_empty() {
                        return Err(invalid(element, line, "names no <joint>"));
                    }
                    for joint in joints {
                        let Some(joint_name) = joint.attribute("name") else {
                            return Err(invalid(element, line, "a <joint> has no name"));
                        };
                        transmitted_joints.insert(joint_name.to_string(), line);
                    }
                }
                "loop_closure" => closures.push(Self::closure(doc, node, name, line)?),
                _ => {}
            }
        }
        Ok(Self {
            closures,
            transmitted_joints,
            lines,
        })
    }

    pub(super) fn closure(
        doc: &roxmltree::Document,
        node: roxmltree::Node,
        name: String,
        line: u32,
    ) -> Result<ClosureXml, ModelError> {
        let element = format!("loop_closure \"{name}\"");
        let side = |tag: &str| -> Result<(String, Isometry3<f64>), ModelError> {
            let Some(child) = node.children().find(|c| c.has_tag_name(tag)) else {
                return Err(invalid(
                    element.as_str(),
                    line,
                    format!("has no <{tag} link=\"...\" xyz=\"...\" rpy=\"...\"/>"),
                ));
            };
            let child_line = line_of(doc, child);
            let Some(link) = child.attribute("link") else {
                return Err(invalid(
                    element.as_str(),
                    child_line,
                    format!("<{tag}> has no link attribute"),
                ));
            };
            let xyz = parse_triplet(child.attribute("xyz"), &element, child_line)?;
            let rpy = parse_triplet(child.attribute("rpy"), &element, child_line)?;
            Ok((link.to_string(), pose_from(xyz, rpy)))
        };
        let (rod_link, rod_from_ball) = side("parent")?;
        let (ring_link, ring_from_ball) = side("child")?;
        let cone_half_angle_rad = match node
            .children()
            .find(|c| c.has_tag_name("limit"))
            .and_then(|l| l.attribute("cone"))
        {
            None => None,
            Some(text) => match text.trim().parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 && v < std::f64::consts::PI => Some(v),
                _ => {
                    return Err(invalid(
                        element,
                        line,
                        format!("<limit cone=\"{text}\"> must be an angle in (0, pi) rad"),
                    ));
                }
            },
        };
        Ok(ClosureXml {
            name,
            line,
            kind: node.attribute("type").unwrap_or_default().to_string(),
            rod_link,
            rod_from_ball,
            ring_link,
            ring_from_ball,
            cone_half_angle_rad,
        })
    }

    pub(super) fn line(&self, kind: &'static str, name: &str) -> u32 {
        self.lines
            .get(&(kind, name.to_string()))
            .copied()
            .unwrap_or(0)
    }
}
