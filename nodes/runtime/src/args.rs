//! `--ros-args` parsing, as `rcl` does it: everything between `--ros-args` and `--` (or the end)
//! is a ROS argument; several `--ros-args` sections may appear; the rest belongs to the
//! application.
//!
//! Supported: `-r/--remap [node:]from:=to` (including `__ns` and `__node`/`__name`),
//! `-p/--param [node:]name:=value`, `--params-file FILE`, `--log-level [name:=]LEVEL`,
//! `--enable-rosout-logs`/`--disable-rosout-logs`, `--enable-stdout-logs`/`--disable-stdout-logs`,
//! and `-e/--enclave` (accepted and ignored: ros2-client has no SROS2 enclaves).

use crate::error::{Error, Result};
use std::path::PathBuf;

/// One `-r [node:]from:=to` rule.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Remap {
    /// Only for this node name, if given as `node:from:=to`.
    pub node: Option<String>,
    /// Name to replace (relative or absolute), or `__ns` / `__node`.
    pub from: String,
    /// Replacement.
    pub to: String,
}

/// Where one parameter override came from, in command-line order.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamSource {
    /// `-p [node:]name:=value`; the value is YAML, as in ROS.
    Override {
        /// Only for this node name, if given as `node:name:=value`.
        node: Option<String>,
        /// The parameter name.
        name: String,
        /// The raw value text.
        value: String,
    },
    /// `--params-file FILE`.
    File(PathBuf),
}

/// Log severities, as ROS names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    /// `debug`
    Debug,
    /// `info` (the default)
    Info,
    /// `warn`
    Warn,
    /// `error`
    Error,
    /// `fatal`
    Fatal,
}

impl LogLevel {
    fn parse(text: &str) -> Option<LogLevel> {
        Some(match text.to_ascii_lowercase().as_str() {
            "debug" => LogLevel::Debug,
            "info" => LogLevel::Info,
            "warn" | "warning" => LogLevel::Warn,
            "error" => LogLevel::Error,
            "fatal" => LogLevel::Fatal,
            _ => return None,
        })
    }
}

/// Everything the ROS part of a command line said.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RosArgs {
    /// Remapping rules, in order.
    pub remaps: Vec<Remap>,
    /// Parameter overrides and files, in order (later wins).
    pub params: Vec<ParamSource>,
    /// `--log-level LEVEL`.
    pub log_level: Option<LogLevel>,
    /// `--log-level name:=LEVEL` rules for named loggers.
    pub logger_levels: Vec<(String, LogLevel)>,
    /// `--disable-rosout-logs` clears it.
    pub rosout_logs: Option<bool>,
    /// `--disable-stdout-logs` clears it.
    pub stdout_logs: Option<bool>,
}

fn split_assignment(text: &str, flag: &str) -> Result<(Option<String>, String, String)> {
    let (lhs, rhs) = text.split_once(":=").ok_or_else(|| Error::Args(format!("{flag} expects 'name:=value', got '{text}'")))?;
    // `node:name:=value` targets one node. A `:` inside the lhs is otherwise not allowed.
    let (node, name) = match lhs.split_once(':') {
        Some((node, name)) => (Some(node.to_string()), name.to_string()),
        None => (None, lhs.to_string()),
    };
    if name.is_empty() {
        return Err(Error::Args(format!("{flag} expects 'name:=value', got '{text}'")));
    }
    Ok((node, name, rhs.to_string()))
}

impl RosArgs {
    /// Splits a full argument list (without the program name) into application arguments and
    /// ROS arguments.
    pub fn split<I, S>(args: I) -> Result<(Vec<String>, RosArgs)>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut app = Vec::new();
        let mut ros = RosArgs::default();
        let mut in_ros = false;
        let mut iter = args.into_iter().map(Into::into);
        while let Some(arg) = iter.next() {
            if !in_ros {
                if arg == "--ros-args" {
                    in_ros = true;
                } else {
                    app.push(arg);
                }
                continue;
            }
            let mut value_of = |flag: &str| iter.next().ok_or_else(|| Error::Args(format!("{flag} needs a value")));
            match arg.as_str() {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-r" | "--remap" => {
                    let text = value_of(&arg)?;
                    let (node, from, to) = split_assignment(&text, &arg)?;
                    ros.remaps.push(Remap { node, from, to });
                }
                "-p" | "--param" => {
                    let text = value_of(&arg)?;
                    let (node, name, value) = split_assignment(&text, &arg)?;
                    ros.params.push(ParamSource::Override { node, name, value });
                }
                "--params-file" => ros.params.push(ParamSource::File(PathBuf::from(value_of(&arg)?))),
                "--log-level" => {
                    let text = value_of(&arg)?;
                    let bad = || Error::Args(format!("--log-level: '{text}' is not one of debug, info, warn, error, fatal"));
                    match text.split_once(":=") {
                        Some((name, level)) => ros.logger_levels.push((name.to_string(), LogLevel::parse(level).ok_or_else(bad)?)),
                        None => ros.log_level = Some(LogLevel::parse(&text).ok_or_else(bad)?),
                    }
                }
                "-e" | "--enclave" => {
                    value_of(&arg)?;
                }
                "--enable-rosout-logs" => ros.rosout_logs = Some(true),
                "--disable-rosout-logs" => ros.rosout_logs = Some(false),
                "--enable-stdout-logs" => ros.stdout_logs = Some(true),
                "--disable-stdout-logs" => ros.stdout_logs = Some(false),
                "--enable-external-lib-logs" | "--disable-external-lib-logs" => {}
                other => {
                    return Err(Error::Args(format!(
                        "unknown ROS argument '{other}' (supported: -r/--remap, -p/--param, --params-file, --log-level, -e/--enclave, --enable/--disable-rosout-logs, --enable/--disable-stdout-logs)"
                    )));
                }
            }
        }
        Ok((app, ros))
    }

    /// The remaps that apply to a node with this base name.
    pub fn remaps_for<'a>(&'a self, node_name: &'a str) -> impl Iterator<Item = &'a Remap> + 'a {
        self.remaps.iter().filter(move |r| r.node.as_deref().is_none_or(|n| n == node_name))
    }

    /// The value of the last special remap (`__ns`, `__node`) that applies to this node.
    pub fn special<'a>(&'a self, node_name: &'a str, keys: &'a [&'a str]) -> Option<&'a str> {
        self.remaps_for(node_name).filter(|r| keys.contains(&r.from.as_str())).last().map(|r| r.to.as_str())
    }

    /// The parameter overrides and files as command-line words (`-p [node:]name:=value`,
    /// `--params-file FILE`), in order, to hand on to a child process after `--ros-args`.
    pub fn param_args(&self) -> Vec<String> {
        self.params
            .iter()
            .flat_map(|p| match p {
                ParamSource::Override { node: Some(node), name, value } => ["-p".to_string(), format!("{node}:{name}:={value}")],
                ParamSource::Override { node: None, name, value } => ["-p".to_string(), format!("{name}:={value}")],
                ParamSource::File(path) => ["--params-file".to_string(), path.display().to_string()],
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_application_and_ros_arguments() {
        let (app, ros) = RosArgs::split([
            "--seed",
            "3",
            "--ros-args",
            "-r",
            "__ns:=/actor_1",
            "-p",
            "rate_hz:=10.0",
            "--params-file",
            "x.yaml",
            "--",
            "--verbose",
            "--ros-args",
            "--log-level",
            "debug",
            "-r",
            "sim:observation:=/other/obs",
        ])
        .unwrap();
        assert_eq!(app, ["--seed", "3", "--verbose"]);
        assert_eq!(ros.remaps[0], Remap { node: None, from: "__ns".into(), to: "/actor_1".into() });
        assert_eq!(ros.remaps[1], Remap { node: Some("sim".into()), from: "observation".into(), to: "/other/obs".into() });
        assert_eq!(ros.params[0], ParamSource::Override { node: None, name: "rate_hz".into(), value: "10.0".into() });
        assert_eq!(ros.params[1], ParamSource::File("x.yaml".into()));
        assert_eq!(ros.log_level, Some(LogLevel::Debug));
        assert_eq!(ros.special("sim", &["__ns"]), Some("/actor_1"));
        assert_eq!(ros.remaps_for("policy").count(), 1);
    }

    #[test]
    fn bad_ros_arguments_are_clear_errors() {
        for (args, needle) in [
            (vec!["--ros-args", "-p"], "-p needs a value"),
            (vec!["--ros-args", "-p", "rate_hz=3"], "expects 'name:=value'"),
            (vec!["--ros-args", "--log-level", "loud"], "not one of debug"),
            (vec!["--ros-args", "--frobnicate"], "unknown ROS argument '--frobnicate'"),
        ] {
            let err = RosArgs::split(args).unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
        }
    }

    #[test]
    fn param_args_give_back_the_overrides_in_order() {
        let words = ["--ros-args", "-p", "seed:=3", "--params-file", "a.yaml", "-p", "launch:seeds:=[1, 2]", "-r", "__ns:=/x"];
        let (_, ros) = RosArgs::split(words).unwrap();
        assert_eq!(ros.param_args(), ["-p", "seed:=3", "--params-file", "a.yaml", "-p", "launch:seeds:=[1, 2]"]);
        let (_, again) = RosArgs::split(std::iter::once("--ros-args".to_string()).chain(ros.param_args())).unwrap();
        assert_eq!(again.params, ros.params);
    }
}
