//! Setting one number inside a parsed mechanism file by its path (`serial.joints[1].a`).

use toml::Value;

/// One step of a path: a table key or an array index.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Step {
    Key(String),
    Index(usize),
}

/// Parses `a.b[2].c` into its steps.
pub fn parse(path: &str) -> Result<Vec<Step>, String> {
    let mut steps = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!("`{path}`: `{part}` is not a field name"));
        }
        steps.push(Step::Key(key.to_owned()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| format!("`{path}`: expected `[index]` in `{part}`"))?;
            let i: usize = rest[1..close]
                .parse()
                .map_err(|_| format!("`{path}`: `{}` is not an index", &rest[1..close]))?;
            steps.push(Step::Index(i));
            rest = &rest[close + 1..];
        }
    }
    Ok(steps)
}

/// Sets the number at `steps` in `doc` to `value`. The field's parent must exist; the field
/// itself may be missing (an optional one, e.g. a joint's `a`), but not hold anything other
/// than a number.
pub fn set(doc: &mut Value, path: &str, steps: &[Step], value: f64) -> Result<(), String> {
    let (last, parents) = steps.split_last().ok_or("an empty path")?;
    let mut at = doc;
    let mut walked = String::new();
    for s in parents {
        at = step(at, s, &mut walked, path)?;
    }
    match last {
        Step::Key(k) => {
            let table = at
                .as_table_mut()
                .ok_or_else(|| format!("`{path}`: `{walked}` is not a table"))?;
            match table.get(k) {
                None | Some(Value::Float(_)) | Some(Value::Integer(_)) => {
                    table.insert(k.clone(), Value::Float(value));
                    Ok(())
                }
                Some(other) => Err(format!(
                    "`{path}`: holds a {} ({other}), not a number",
                    other.type_str()
                )),
            }
        }
        Step::Index(i) => {
            let len = at.as_array().map(|a| a.len());
            let slot = at
                .as_array_mut()
                .and_then(|a| a.get_mut(*i))
                .ok_or_else(|| match len {
                    Some(n) => format!("`{path}`: index {i} is past the {n} entries"),
                    None => format!("`{path}`: `{walked}` is not an array"),
                })?;
            match slot {
                Value::Float(_) | Value::Integer(_) => {
                    *slot = Value::Float(value);
                    Ok(())
                }
                other => Err(format!(
                    "`{path}`: holds a {} ({other}), not a number",
                    other.type_str()
                )),
            }
        }
    }
}

fn step<'a>(
    at: &'a mut Value,
    s: &Step,
    walked: &mut String,
    path: &str,
) -> Result<&'a mut Value, String> {
    let here = walked.clone();
    match s {
        Step::Key(k) => {
            if !walked.is_empty() {
                walked.push('.');
            }
            walked.push_str(k);
            at.as_table_mut().and_then(|t| t.get_mut(k)).ok_or_else(|| {
                if here.is_empty() {
                    format!("`{path}`: the file has no `{k}`")
                } else {
                    format!("`{path}`: `{here}` has no `{k}`")
                }
            })
        }
        Step::Index(i) => {
            walked.push_str(&format!("[{i}]"));
            let len = at.as_array().map(|a| a.len());
            at.as_array_mut()
                .and_then(|a| a.get_mut(*i))
                .ok_or_else(|| match len {
                    Some(n) => format!("`{path}`: `{here}` has {n} entries, no [{i}]"),
                    None => format!("`{path}`: `{here}` is not an array"),
                })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc() -> Value {
        toml::from_str(
            "name = \"x\"\n[serial]\nconvention = \"dh\"\n[[serial.joints]]\nd = 1\n[[serial.joints]]\na = 0.5\n[p]\nr = [1.0, 2.0]\n",
        )
        .unwrap()
    }

    #[test]
    fn paths_parse() {
        assert_eq!(
            parse("serial.joints[1].a").unwrap(),
            vec![
                Step::Key("serial".into()),
                Step::Key("joints".into()),
                Step::Index(1),
                Step::Key("a".into())
            ]
        );
        for bad in ["", "a..b", "a[x]", "a[1", "a]1[", "a b"] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn numbers_are_set_and_missing_optional_fields_added() {
        let mut d = doc();
        for (p, v) in [
            ("serial.joints[1].a", 0.25),
            ("serial.joints[0].a", -1.5),
            ("serial.joints[0].d", 2.0),
            ("p.r[1]", 7.0),
        ] {
            set(&mut d, p, &parse(p).unwrap(), v).unwrap();
        }
        let j = &d["serial"]["joints"];
        assert_eq!(j[1]["a"].as_float(), Some(0.25));
        assert_eq!(j[0]["a"].as_float(), Some(-1.5));
        assert_eq!(j[0]["d"].as_float(), Some(2.0));
        assert_eq!(d["p"]["r"][1].as_float(), Some(7.0));
    }

    #[test]
    fn bad_paths_say_where_they_stop() {
        let mut d = doc();
        for (p, needle) in [
            ("serial.joints[5].a", "2 entries, no [5]"),
            ("serial.links[0].a", "`serial` has no `links`"),
            ("closed.chains[0].a", "no `closed`"),
            ("serial.convention", "holds a string"),
            ("p.r[3]", "past the 2 entries"),
            ("name.x", "`name` is not a table"),
        ] {
            let e = set(&mut d, p, &parse(p).unwrap(), 1.0).unwrap_err();
            assert!(e.contains(needle), "{p}: {e}");
        }
    }
}
