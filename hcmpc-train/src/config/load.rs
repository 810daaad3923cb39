//! Loading: a file states only what it changes and is laid over a profile's defaults (and,
//! on the random scenario, over that scenario's); unknown keys and values of the wrong kind are
//! refused naming the key; a run's own `config.toml` reads back as the configuration it ran
//! with.

use super::schema::*;
use anyhow::{Context, anyhow, bail};
use serde::Deserialize;
use std::path::Path;

impl Config {
    /// The TOML text of the whole configuration (what `runs/<name>/config.toml` holds).
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).expect("the configuration serialises");
        // A resumed run compares the parsed configuration, not this line.
        format!(
            "# Resolved hcmpc-train configuration (every key; see hcmpc-train/src/config/schema.rs).\n{body}"
        )
    }

    /// Parses a configuration laid over `profile` (the file's `profile` key if `None`, else
    /// embedded). `origin` names the source in errors.
    pub fn parse(text: &str, profile: Option<Profile>, origin: &str) -> anyhow::Result<Self> {
        Self::parse_for(text, profile, None, origin)
    }

    /// [`parse`](Self::parse) on `scenario` (`--scenario`; `None`: the file's
    /// `task.scenario`, else fixed). On the random scenario the file's keys are laid over
    /// [`random_profile`](Self::random_profile), so every key the file sets keeps its value,
    /// whether the scenario came from the file or from `scenario`.
    pub fn parse_for(
        text: &str,
        profile: Option<Profile>,
        scenario: Option<Scenario>,
        origin: &str,
    ) -> anyhow::Result<Self> {
        Self::parse_with(text, profile, scenario, true, origin)
    }

    /// A run's own `config.toml`: every key is written there, so a key it lacks is one that
    /// did not exist when the run was made, and gets the value that run had (the profile's,
    /// never a scenario default): a run reads back as the configuration it ran with.
    pub fn load_run(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse_with(&text, None, None, false, &path.display().to_string())
    }

    fn parse_with(
        text: &str,
        profile: Option<Profile>,
        scenario: Option<Scenario>,
        scenario_defaults: bool,
        origin: &str,
    ) -> anyhow::Result<Self> {
        let mut user: toml::Table = text.parse().map_err(|e| anyhow!("{origin}: not valid TOML: {e}"))?;
        if let Some(s) = scenario {
            let name = toml::Value::try_from(s).expect("serialises");
            match user.entry("task").or_insert_with(|| toml::Value::Table(toml::Table::new())) {
                toml::Value::Table(t) => {
                    t.insert("scenario".into(), name);
                }
                other => bail!("{origin}: `task` must be a table, got {}", kind(other)),
            }
        }
        let file_profile = match user.get("profile") {
            None => None,
            Some(v) => Some(Profile::deserialize(v.clone()).map_err(|_| {
                anyhow!("{origin}: key `profile`: expected \"embedded\" or \"thesis\", got {v}")
            })?),
        };
        let p = profile.or(file_profile).unwrap_or(Profile::Embedded);
        // The scenario's defaults lie under the file's keys.
        let random =
            user.get("task").and_then(|t| t.get("scenario")).is_some_and(|v| v.as_str() == Some("random"));
        let defaults = if random && scenario_defaults { Self::random_profile(p) } else { Self::profile(p) };
        let base = toml::Table::try_from(defaults).expect("serialises");
        let mut merged = base;
        merge(&mut merged, user, "", origin)?;
        merged.insert("profile".into(), toml::Value::String(p.name().into()));
        let cfg: Config = toml::Value::Table(merged)
            .try_into()
            .map_err(|e| anyhow!("{origin}: {}", one_line(&e.to_string())))?;
        cfg.validate().map_err(|e| anyhow!("{origin}: {e}"))?;
        Ok(cfg)
    }

    /// Reads a configuration file laid over `profile`.
    pub fn load(path: &Path, profile: Option<Profile>) -> anyhow::Result<Self> {
        Self::load_for(path, profile, None)
    }

    /// [`load`](Self::load) on `scenario` ([`parse_for`](Self::parse_for)).
    pub fn load_for(
        path: &Path,
        profile: Option<Profile>,
        scenario: Option<Scenario>,
    ) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse_for(&text, profile, scenario, &path.display().to_string())
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn kind(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// Keys a configuration may set that the serialised profile does not hold, with their kind:
/// keys without a default value (unset: the deployed preset's), and the `[plant]` keys a
/// run's `config.toml` writes only when they differ from Reacher-v5 (their default comes
/// from the schema).
const OPTIONAL_KEYS: [(&str, &str); 12] = [
    ("safety.adapt", "a boolean"),
    ("safety.rescue_std", "a number"),
    ("plant.gear1", "a number"),
    ("plant.gear2", "a number"),
    ("plant.damping1", "a number"),
    ("plant.damping2", "a number"),
    ("plant.armature1", "a number"),
    ("plant.armature2", "a number"),
    ("plant.l1", "a number"),
    ("plant.radius", "a number"),
    ("plant.obstacle_dx", "a number"),
    ("plant.obstacle_dy", "a number"),
];

/// Lays `user` over `base`: every user key must exist in `base` (or be one of
/// [`OPTIONAL_KEYS`]) with a value of the same kind (an integer is accepted for a number).
fn merge(base: &mut toml::Table, user: toml::Table, prefix: &str, origin: &str) -> anyhow::Result<()> {
    for (k, v) in user {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        let Some(slot) = base.get_mut(&k) else {
            // A key without a default (unset: the deployed preset's value) is taken as it is,
            // of its kind.
            if let Some((_, want)) = OPTIONAL_KEYS.iter().find(|(name, _)| *name == key) {
                let v = match v {
                    toml::Value::Integer(i) if *want == "a number" => toml::Value::Float(i as f64),
                    v => v,
                };
                if kind(&v) != *want {
                    bail!("{origin}: key `{key}` must be {want}, got {}", kind(&v));
                }
                base.insert(k, v);
                continue;
            }
            let mut known: Vec<&str> = base.keys().map(String::as_str).collect();
            known.extend(OPTIONAL_KEYS.iter().filter_map(|(n, _)| n.strip_prefix(prefix)?.strip_prefix('.')));
            bail!("{origin}: unknown key `{key}` (known here: {})", known.join(", "));
        };
        match (slot, v) {
            (toml::Value::Table(b), toml::Value::Table(u)) => merge(b, u, &key, origin)?,
            (slot @ toml::Value::Float(_), toml::Value::Integer(i)) => *slot = toml::Value::Float(i as f64),
            (toml::Value::Array(b), toml::Value::Array(u)) => {
                if b.len() != u.len() {
                    bail!("{origin}: key `{key}` needs {} values, got {}", b.len(), u.len());
                }
                let want = b.first().map(kind);
                let mut out = Vec::with_capacity(u.len());
                for x in u {
                    let x = match (want, x) {
                        (Some("a number"), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                        (_, x) => x,
                    };
                    if Some(kind(&x)) != want {
                        bail!("{origin}: key `{key}` needs {} values, got {}", want.unwrap_or("?"), kind(&x));
                    }
                    out.push(x);
                }
                *b = out;
            }
            (slot, v) => {
                if kind(slot) != kind(&v) {
                    bail!("{origin}: key `{key}` needs {}, got {} ({v})", kind(slot), kind(&v));
                }
                *slot = v;
            }
        }
    }
    Ok(())
}

/// The first key whose value differs between two configurations (for "exists with a
/// different configuration" errors).
pub fn first_difference(a: &Config, b: &Config) -> Option<String> {
    fn walk(a: &toml::Value, b: &toml::Value, path: &str) -> Option<String> {
        match (a, b) {
            (toml::Value::Table(x), toml::Value::Table(y)) => {
                for (k, va) in x {
                    let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                    match y.get(k) {
                        Some(vb) => {
                            if let Some(d) = walk(va, vb, &p) {
                                return Some(d);
                            }
                        }
                        None => return Some(p),
                    }
                }
                None
            }
            _ if a == b => None,
            _ => Some(format!("{path} ({a} vs {b})")),
        }
    }
    let (x, y) = (toml::Value::try_from(a).ok()?, toml::Value::try_from(b).ok()?);
    walk(&x, &y, "")
}
