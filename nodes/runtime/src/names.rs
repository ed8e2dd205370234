//! ROS 2 name resolution: namespaces, node names, relative / absolute / private (`~`) topic
//! names, and remapping, following the rules of the ROS 2 names design article.

use crate::args::RosArgs;
use crate::error::{Error, Result};

fn valid_token(token: &str) -> bool {
    let mut chars = token.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_') && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Checks a fully qualified name (`/a/b`): tokens of letters, digits and `_`, not starting with a
/// digit, no `__`, no empty token, no trailing `/` (except the root `/` itself when allowed).
pub fn validate_absolute(name: &str, what: &str, allow_root: bool) -> Result<()> {
    let bad = |why: &str| Error::Name(format!("invalid {what} '{name}': {why}"));
    let rest = name.strip_prefix('/').ok_or_else(|| bad("must start with '/'"))?;
    if rest.is_empty() {
        return if allow_root { Ok(()) } else { Err(bad("must not be just '/'")) };
    }
    if name.contains("__") {
        return Err(bad("must not contain '__'"));
    }
    for token in rest.split('/') {
        if token.is_empty() {
            return Err(bad("empty token (repeated or trailing '/')"));
        }
        if !valid_token(token) {
            return Err(bad("tokens are letters, digits and '_', and must not start with a digit"));
        }
    }
    Ok(())
}

/// A node's identity after `__ns` / `__node` remapping.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeIdentity {
    /// Absolute namespace, `/` at the least.
    pub namespace: String,
    /// Base name.
    pub name: String,
}

impl NodeIdentity {
    /// Applies `__ns` and `__node` remaps to the defaults, and validates the result.
    pub fn resolve(default_namespace: &str, default_name: &str, args: &RosArgs) -> Result<NodeIdentity> {
        let name = args.special(default_name, &["__node", "__name"]).unwrap_or(default_name).to_string();
        if !valid_token(&name) || name.contains("__") {
            return Err(Error::Name(format!("invalid node name '{name}': letters, digits and '_', not starting with a digit")));
        }
        // A namespace remap may target the node by its original or its new name.
        let ns = args.special(default_name, &["__ns"]).or_else(|| args.special(&name, &["__ns"])).unwrap_or(default_namespace);
        let mut namespace = if ns.starts_with('/') { ns.to_string() } else { format!("/{ns}") };
        if namespace.len() > 1 && namespace.ends_with('/') {
            namespace.pop();
        }
        validate_absolute(&namespace, "namespace", true)?;
        Ok(NodeIdentity { namespace, name })
    }

    /// `/ns/name`.
    pub fn fully_qualified_name(&self) -> String {
        if self.namespace == "/" { format!("/{}", self.name) } else { format!("{}/{}", self.namespace, self.name) }
    }

    /// Expands a topic or service name in this node's context, without remapping.
    pub fn expand(&self, name: &str) -> Result<String> {
        let expanded = if name.starts_with('/') {
            name.to_string()
        } else if name == "~" {
            self.fully_qualified_name()
        } else if let Some(rest) = name.strip_prefix("~/") {
            format!("{}/{rest}", self.fully_qualified_name())
        } else if self.namespace == "/" {
            format!("/{name}")
        } else {
            format!("{}/{name}", self.namespace)
        };
        validate_absolute(&expanded, "topic name", false)?;
        Ok(expanded)
    }

    /// Expands a name and applies the first matching remap rule (rcl's order).
    pub fn resolve_topic(&self, name: &str, args: &RosArgs) -> Result<String> {
        let expanded = self.expand(name)?;
        for rule in args.remaps_for(&self.name) {
            if rule.from.starts_with("__") {
                continue;
            }
            if self.expand(&rule.from)? == expanded {
                return self.expand(&rule.to);
            }
        }
        Ok(expanded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(list: &[&str]) -> RosArgs {
        RosArgs::split(list.iter().copied()).unwrap().1
    }

    #[test]
    fn namespace_and_node_remaps() {
        let id = NodeIdentity::resolve("/lfgp", "sim", &args(&["--ros-args", "-r", "__ns:=/actor_1", "-r", "__node:=sim_a"])).unwrap();
        assert_eq!(id, NodeIdentity { namespace: "/actor_1".into(), name: "sim_a".into() });
        assert_eq!(id.fully_qualified_name(), "/actor_1/sim_a");
        let id = NodeIdentity::resolve("/lfgp", "sim", &args(&["--ros-args", "-r", "policy:__ns:=/x"])).unwrap();
        assert_eq!(id.namespace, "/lfgp", "a remap for another node does not apply");
        assert!(NodeIdentity::resolve("/lfgp", "sim", &args(&["--ros-args", "-r", "__ns:=/bad//ns"])).is_err());
        assert!(NodeIdentity::resolve("/lfgp", "sim", &args(&["--ros-args", "-r", "__node:=9sim"])).is_err());
    }

    #[test]
    fn topic_resolution_and_remapping() {
        let a = args(&["--ros-args", "-r", "__ns:=/actor_3", "-r", "observation:=/other/obs", "-r", "/tf:=tf_local"]);
        let id = NodeIdentity::resolve("/lfgp", "sim", &a).unwrap();
        assert_eq!(id.resolve_topic("observation", &a).unwrap(), "/other/obs");
        assert_eq!(id.resolve_topic("command", &a).unwrap(), "/actor_3/command");
        assert_eq!(id.resolve_topic("/tf", &a).unwrap(), "/actor_3/tf_local");
        assert_eq!(id.resolve_topic("~/status", &a).unwrap(), "/actor_3/sim/status");
        assert!(id.resolve_topic("bad name", &a).is_err());
        let root = NodeIdentity { namespace: "/".into(), name: "n".into() };
        assert_eq!(root.expand("x").unwrap(), "/x");
    }
}
