//! Numbers inside the URDF of a `[urdf]` mechanism: a parameter path
//! `urdf.joints.<joint>.<field>` names one number of a joint of the URDF file
//! (`origin.xyz[i]`, `origin.rpy[i]`, `axis.xyz[i]`, `limit.lower`, `limit.upper`,
//! `limit.velocity`, `limit.effort`). The sweep reads the URDF once, sets the numbers of each
//! design in a copy and hands the mechanism loader the result as `urdf.xml`.

use std::path::Path;

use crate::path::Step;

/// One number of a URDF joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    OriginXyz(usize),
    OriginRpy(usize),
    AxisXyz(usize),
    Lower,
    Upper,
    Velocity,
    Effort,
}

/// Where a parameter writes in the URDF.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Target {
    pub joint: String,
    pub field: Field,
}

/// Whether `steps` point into the URDF (`urdf.joints.…`) rather than the mechanism file.
pub fn is_urdf(steps: &[Step]) -> bool {
    matches!(steps, [Step::Key(a), Step::Key(b), ..] if a == "urdf" && b == "joints")
}

/// The target of a `urdf.joints.<joint>.<field>` path.
pub fn target(path: &str, steps: &[Step]) -> Result<Target, String> {
    use Step::{Index, Key};
    let fields = "origin.xyz[i], origin.rpy[i], axis.xyz[i], limit.lower, limit.upper, limit.velocity or limit.effort";
    let Some([Key(joint), rest @ ..]) = steps.get(2..) else {
        return Err(format!(
            "`{path}`: name a joint: urdf.joints.<joint>.<field>"
        ));
    };
    let key = |s: &Step, k: &str| matches!(s, Key(x) if x == k);
    let field = match rest {
        [a, b, Index(i)] if key(a, "origin") && key(b, "xyz") && *i < 3 => Field::OriginXyz(*i),
        [a, b, Index(i)] if key(a, "origin") && key(b, "rpy") && *i < 3 => Field::OriginRpy(*i),
        [a, b, Index(i)] if key(a, "axis") && key(b, "xyz") && *i < 3 => Field::AxisXyz(*i),
        [a, Key(b)] if key(a, "limit") => match b.as_str() {
            "lower" => Field::Lower,
            "upper" => Field::Upper,
            "velocity" => Field::Velocity,
            "effort" => Field::Effort,
            _ => return Err(format!("`{path}`: a joint's number is one of {fields}")),
        },
        _ => return Err(format!("`{path}`: a joint's number is one of {fields}")),
    };
    Ok(Target {
        joint: joint.clone(),
        field,
    })
}

/// The base mechanism's URDF, parsed: the file its `[urdf]` table names (relative to the
/// mechanism file), or its inline `xml`.
pub fn load(doc: &toml::Value, mechanism: &Path) -> Result<(urdf_rs::Robot, String), String> {
    let table = doc
        .get("urdf")
        .and_then(toml::Value::as_table)
        .ok_or("the base mechanism has no `[urdf]` table to take URDF numbers from")?;
    let (text, what) = match (table.get("file"), table.get("xml")) {
        (Some(toml::Value::String(f)), None) => {
            let dir = mechanism.parent().unwrap_or(Path::new(""));
            let p = dir.join(f);
            let text = std::fs::read_to_string(&p)
                .map_err(|e| format!("cannot read the URDF {}: {e}", p.display()))?;
            (text, p.display().to_string())
        }
        (None, Some(toml::Value::String(x))) => (x.clone(), "urdf.xml".to_string()),
        _ => return Err("`[urdf]` needs exactly one of `file` and `xml`".into()),
    };
    let robot = urdf_rs::read_from_string(&text).map_err(|e| format!("{what}: {e}"))?;
    Ok((robot, text))
}

/// Checks that `t`'s joint exists in `robot`.
pub fn check(robot: &urdf_rs::Robot, path: &str, t: &Target) -> Result<(), String> {
    if robot.joints.iter().any(|j| j.name == t.joint) {
        return Ok(());
    }
    let names: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
    Err(format!(
        "`{path}`: the URDF has no joint `{}` (its joints: {})",
        t.joint,
        names.join(", ")
    ))
}

/// Sets `t` in `robot` to `value` (the joint exists: [`check`]).
pub fn set(robot: &mut urdf_rs::Robot, t: &Target, value: f64) {
    let Some(j) = robot.joints.iter_mut().find(|j| j.name == t.joint) else {
        return;
    };
    match t.field {
        Field::OriginXyz(i) => j.origin.xyz.0[i] = value,
        Field::OriginRpy(i) => j.origin.rpy.0[i] = value,
        Field::AxisXyz(i) => j.axis.xyz.0[i] = value,
        Field::Lower => j.limit.lower = value,
        Field::Upper => j.limit.upper = value,
        Field::Velocity => j.limit.velocity = value,
        Field::Effort => j.limit.effort = value,
    }
}

/// The mechanism file's table with the design's URDF inline (`xml` instead of `file`).
pub fn inline(doc: &mut toml::Value, robot: &urdf_rs::Robot) -> Result<(), String> {
    let xml = urdf_rs::write_to_string(robot).map_err(|e| format!("cannot write the URDF: {e}"))?;
    let table = doc
        .get_mut("urdf")
        .and_then(toml::Value::as_table_mut)
        .ok_or("the base mechanism has no `[urdf]` table")?;
    table.remove("file");
    table.insert("xml".into(), toml::Value::String(xml));
    Ok(())
}
