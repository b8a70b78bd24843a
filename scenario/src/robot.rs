//! Robot descriptions: what the world and the agents need from a robot's URDF file, plus the
//! capabilities the scenario declares for it.
//!
//! From the URDF (read with urdf-rs): the robot's name, its total mass (the sum of the links'
//! `<inertial><mass>` values) and its footprint radius, taken from the base link's cylinder
//! (collision geometry first, then visual). The base link is the link named `base_link` if there
//! is one, else the root of the joint tree (the link that is no joint's child).
//!
//! Capabilities (max velocity, max acceleration, and the mass capability SAUDE negotiates with)
//! are declared in the scenario file, as in the paper's Table 2.

use std::path::{Path, PathBuf};

use crate::error::ScenarioError;
use crate::source::{FileSource, FsSource};

/// The parts of a URDF the bench uses.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDescription {
    pub name: String,
    /// Sum of the links' inertial masses (kg).
    pub mass_kg: f64,
    /// Radius of the base cylinder (m): the robot is a disc of this radius in the world.
    pub radius_m: f64,
    pub file: PathBuf,
}

/// Declared capabilities of one robot (the paper's Table 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capabilities {
    /// m/s
    pub max_velocity: f64,
    /// m/s^2
    pub max_acceleration: f64,
    /// The mass capability in the paper's units (a negative capability for SAUDE).
    pub mass: f64,
}

/// Read and interpret a URDF file.
pub fn load(path: &Path) -> Result<RobotDescription, ScenarioError> {
    load_from(&FsSource, path)
}

/// Read a URDF through a [`FileSource`].
pub fn load_from(source: &dyn FileSource, path: &Path) -> Result<RobotDescription, ScenarioError> {
    let bytes = source
        .read(path)
        .map_err(|e| ScenarioError::at(path, 0, format!("cannot read robot description: {e}")))?;
    let text = String::from_utf8(bytes)
        .map_err(|_| ScenarioError::at(path, 0, "robot description is not UTF-8 text"))?;
    parse(&text, path)
}

/// Interpret URDF text; `file` names it in errors.
pub fn parse(text: &str, file: &Path) -> Result<RobotDescription, ScenarioError> {
    let e = |line: usize, field: Option<String>, message: String| ScenarioError {
        file: file.to_path_buf(),
        line,
        field,
        message,
    };
    if !text.contains("<robot") {
        return Err(e(0, None, "not a URDF file: no <robot> element".into()));
    }
    // urdf-rs can panic on some malformed inputs deep in its XML stack: contain that.
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(text))
        .map_err(|_| e(0, None, "malformed URDF (the XML parser gave up)".into()))?;
    let robot = parsed.map_err(|err| e(0, None, format!("malformed URDF: {err}")))?;
    if robot.name.trim().is_empty() {
        return Err(e(line_of(text, "<robot"), Some("robot@name".into()), "the robot has no name".into()));
    }
    if robot.links.is_empty() {
        return Err(e(line_of(text, "<robot"), Some("link".into()), "the robot has no links".into()));
    }
    let mut mass = 0.0;
    for link in &robot.links {
        let m = link.inertial.mass.value;
        if !m.is_finite() || m < 0.0 {
            return Err(e(
                line_of(text, &format!("name=\"{}\"", link.name)),
                Some(format!("link[{}]/inertial/mass@value", link.name)),
                format!("mass must be a non-negative number, found {m}"),
            ));
        }
        mass += m;
    }
    if mass <= 0.0 {
        return Err(e(
            0,
            Some("link/inertial/mass".into()),
            "total mass is 0: give the base link an <inertial><mass value=\"...\"/></inertial>".into(),
        ));
    }
    let base = robot
        .links
        .iter()
        .find(|l| l.name == "base_link")
        .or_else(|| robot.links.iter().find(|l| !robot.joints.iter().any(|j| j.child.link == l.name)))
        .unwrap_or(&robot.links[0]);
    let cylinder = |g: &urdf_rs::Geometry| match g {
        urdf_rs::Geometry::Cylinder { radius, .. } => Some(*radius),
        _ => None,
    };
    let radius = base
        .collision
        .iter()
        .find_map(|c| cylinder(&c.geometry))
        .or_else(|| base.visual.iter().find_map(|v| cylinder(&v.geometry)));
    let base_line = line_of(text, &format!("name=\"{}\"", base.name));
    let radius = radius.ok_or_else(|| {
        e(
            base_line,
            Some(format!("link[{}]/collision/geometry/cylinder", base.name)),
            "the base link has no cylinder geometry to take the footprint radius from".into(),
        )
    })?;
    if !radius.is_finite() || radius <= 0.0 || radius > 5.0 {
        return Err(e(
            base_line,
            Some(format!("link[{}]/cylinder@radius", base.name)),
            format!("footprint radius must be in (0, 5] m, found {radius}"),
        ));
    }
    Ok(RobotDescription { name: robot.name, mass_kg: mass, radius_m: radius, file: file.to_path_buf() })
}

/// 1-based line of the first occurrence of `needle`, 0 if absent.
fn line_of(text: &str, needle: &str) -> usize {
    text.find(needle).map_or(0, |i| text[..i].lines().count().max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    const URDF: &str = r#"<?xml version="1.0"?>
<robot name="r0">
  <link name="base_footprint"/>
  <link name="base_link">
    <inertial><mass value="2.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/></inertial>
    <collision><geometry><cylinder length="0.1" radius="0.178"/></geometry></collision>
  </link>
  <link name="wheel">
    <inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/></inertial>
  </link>
  <joint name="j" type="fixed"><parent link="base_footprint"/><child link="base_link"/></joint>
  <joint name="w" type="continuous"><parent link="base_link"/><child link="wheel"/></joint>
</robot>"#;

    #[test]
    fn reads_name_mass_and_radius() {
        let r = parse(URDF, Path::new("r.urdf")).unwrap();
        assert_eq!(r.name, "r0");
        assert!((r.mass_kg - 2.5).abs() < 1e-12);
        assert!((r.radius_m - 0.178).abs() < 1e-12);
    }

    #[test]
    fn bad_files_are_errors() {
        let no_cyl = URDF.replace("<cylinder length=\"0.1\" radius=\"0.178\"/>", "<box size=\"1 1 1\"/>");
        let e = parse(&no_cyl, Path::new("r.urdf")).unwrap_err();
        assert!(e.to_string().contains("cylinder"), "{e}");
        assert_eq!(e.line, 4);
        let no_mass = URDF.replace("2.0", "0").replace("0.5", "0");
        assert!(parse(&no_mass, Path::new("r.urdf")).unwrap_err().to_string().contains("total mass"));
        for bad in [
            "",
            "<robot",
            "<robot name=\"x\"><link name=\"a\"><inertial><mass value=\"abc\"/></inertial></link></robot>",
            "hello",
        ] {
            assert!(parse(bad, Path::new("r.urdf")).is_err(), "{bad:?}");
        }
    }
}
