//! A TOML file with command-line overrides layered over it (`key=value`, TOML syntax with
//! dotted keys, applied in order), as `exo-run play --perturb FILE --set k=v` and
//! `--gains FILE --gain k=v` read them.

use std::path::Path;

/// The table of `file` (none: empty) with each override merged over it, and the name of its
/// origin for messages. Errors name the file or the override.
pub fn load(file: Option<&Path>, overrides: &[String], default_origin: &str) -> Result<(toml::Table, String), String> {
    load_over(toml::Table::new(), file, overrides, default_origin)
}

/// [`load`] over a `base` table (e.g. the `[gains]` of a robot description): the file's keys
/// merged over it, then the overrides.
pub fn load_over(
    mut table: toml::Table,
    file: Option<&Path>,
    overrides: &[String],
    default_origin: &str,
) -> Result<(toml::Table, String), String> {
    if let Some(path) = file {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let t = text.parse::<toml::Table>().map_err(|e| format!("{}: {}", path.display(), e.to_string().trim_end()))?;
        merge(&mut table, t);
    }
    for o in overrides {
        if !o.contains('=') {
            return Err(format!("override `{o}`: expected key=value"));
        }
        let t = o.parse::<toml::Table>().map_err(|e| format!("override `{o}`: {}", e.to_string().trim_end()))?;
        merge(&mut table, t);
    }
    let origin = file.map(|p| p.display().to_string()).unwrap_or_else(|| default_origin.into());
    Ok((table, origin))
}

/// Merges `over` into `base`, tables recursively, other values replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}
