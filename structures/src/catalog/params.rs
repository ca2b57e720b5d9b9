//! A structure's own parameters as `key=value` pairs (`--param height=9`): each structure
//! documents its keys in its [`Descriptor`](super::Descriptor) and reads them with
//! [`Params::get`]; a key it does not know is an error naming the keys it has.

use std::str::FromStr;

use crate::accel::StructureError;

/// One parameter of a structure.
#[derive(Clone, Copy, Debug)]
pub struct ParamDoc {
    pub key: &'static str,
    /// The value used when it is not given.
    pub default: &'static str,
    pub help: &'static str,
}

impl ParamDoc {
    /// The parameter `key`, `default` when not given.
    pub const fn new(key: &'static str, default: &'static str, help: &'static str) -> ParamDoc {
        ParamDoc { key, default, help }
    }
}

/// `key=value` pairs, in the order given (a later pair for the same key wins).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Params(Vec<(String, String)>);

impl Params {
    /// Parse `key=value,key=value` (empty: no parameters).
    pub fn parse(s: &str) -> Result<Params, StructureError> {
        let mut p = Params::default();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            p.push_pair(part)?;
        }
        Ok(p)
    }

    /// Add one `key=value` pair.
    pub fn push_pair(&mut self, pair: &str) -> Result<(), StructureError> {
        let (k, v) = pair.split_once('=').ok_or_else(|| {
            StructureError::Invalid(format!("parameter `{pair}` is not of the form KEY=VALUE"))
        })?;
        self.set(k.trim(), v.trim());
        Ok(())
    }

    /// Set `key` to `value`.
    pub fn set(&mut self, key: &str, value: impl ToString) {
        self.0.push((key.to_string(), value.to_string()));
    }

    /// Whether no parameter is set.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The value given for `key`, if any.
    pub fn raw(&self, key: &str) -> Option<&str> {
        self.0
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// The value of `key` parsed as `V`, or `default` when not given.
    pub fn get<V: FromStr>(&self, key: &str, default: V) -> Result<V, StructureError> {
        match self.raw(key) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| {
                StructureError::Invalid(format!("parameter `{key}`: `{v}` is not a valid value"))
            }),
        }
    }

    /// The value of `key`, one of two named choices, or `default` when not given.
    pub fn either<V: Copy>(
        &self,
        key: &str,
        default: V,
        [(a, va), (b, vb)]: [(&str, V); 2],
    ) -> Result<V, StructureError> {
        match self.raw(key) {
            None => Ok(default),
            Some(v) if v == a => Ok(va),
            Some(v) if v == b => Ok(vb),
            Some(other) => Err(StructureError::Invalid(format!(
                "parameter `{key}`: `{other}` is neither {a} nor {b}"
            ))),
        }
    }

    /// An error for a key that `structure` does not have.
    pub fn check_keys(&self, structure: &str, docs: &[ParamDoc]) -> Result<(), StructureError> {
        for (k, _) in &self.0 {
            if !docs.iter().any(|d| d.key == k) {
                let known: Vec<&str> = docs.iter().map(|d| d.key).collect();
                return Err(StructureError::Invalid(if known.is_empty() {
                    format!("structure `{structure}` has no parameters (`{k}` given)")
                } else {
                    format!(
                        "structure `{structure}` has no parameter `{k}`; its parameters are: {}",
                        known.join(", ")
                    )
                }));
            }
        }
        Ok(())
    }
}

impl std::fmt::Display for Params {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self.0.iter().map(|(k, v)| format!("{k}={v}")).collect();
        f.write_str(&parts.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOCS: &[ParamDoc] = &[ParamDoc {
        key: "height",
        default: "9",
        help: "",
    }];

    #[test]
    fn pairs_parse_and_later_ones_win() {
        let p = Params::parse("height=3, height=4").unwrap();
        assert_eq!(p.get("height", 9u32).unwrap(), 4);
        assert_eq!(p.get("depth", 2u32).unwrap(), 2);
        assert_eq!(p.to_string(), "height=3,height=4");
        assert!(Params::parse("").unwrap().is_empty());
    }

    #[test]
    fn bad_pairs_values_and_keys_are_named() {
        let e = Params::parse("height").unwrap_err().to_string();
        assert!(e.contains("KEY=VALUE"), "{e}");
        let p = Params::parse("height=x").unwrap();
        let e = p.get("height", 9u32).unwrap_err().to_string();
        assert!(e.contains("`height`") && e.contains("`x`"), "{e}");
        let p = Params::parse("depth=2").unwrap();
        let e = p.check_keys("treelet", DOCS).unwrap_err().to_string();
        assert!(
            e.contains("no parameter `depth`") && e.contains("height"),
            "{e}"
        );
        let e = p.check_keys("octree", &[]).unwrap_err().to_string();
        assert!(e.contains("has no parameters"), "{e}");
    }
}
