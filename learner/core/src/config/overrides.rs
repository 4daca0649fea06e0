//! `--set key.path=value` overrides of a train config: an arm of an experiment is its base config
//! and one line, not a copy of the file. They apply to the config's TOML form, so every field,
//! nested or not, is reachable, and the typed parse (`deny_unknown_fields`, then `validate`)
//! checks the result as it checks a file.

use super::TrainConfig;
use crate::error::{invalid, CoreError, Result};

impl TrainConfig {
    /// This config with each `KEY=VALUE` of `overrides` applied in order: KEY a dotted field path
    /// (`env.thermal.weighting`), VALUE in TOML syntax (`0.5`, `[1e-5, 1e-3]`, `true`, `"text"`)
    /// or a bare word read as a string (`printed`). Errors name the override and the field at fault.
    pub fn with_overrides(&self, overrides: &[String]) -> Result<TrainConfig> {
        if overrides.is_empty() {
            return Ok(self.clone());
        }
        let mut table: toml::Table = toml::from_str(&self.to_toml_string()?)
            .map_err(|source| CoreError::Toml { what: "train config".into(), source })?;
        for spec in overrides {
            apply(&mut table, spec)?;
        }
        let text = toml::to_string(&table)?;
        let overridden: TrainConfig = toml::from_str(&text)
            .map_err(|source| CoreError::Toml { what: format!("after --set {}", overrides.join(" --set ")), source })?;
        overridden.validate()?;
        Ok(overridden)
    }
}

/// Sets one `KEY=VALUE` in `table`; the tables on the path must exist, the leaf may be new
/// (an unset optional field), and the typed parse after rejects a leaf no config has.
fn apply(table: &mut toml::Table, spec: &str) -> Result<()> {
    let Some((key, raw_value)) = spec.split_once('=') else {
        return Err(invalid("--set", format!("`{spec}` is not KEY=VALUE")));
    };
    let key = key.trim();
    let path: Vec<&str> = key.split('.').collect();
    if path.iter().any(|part| part.is_empty()) {
        return Err(invalid("--set", format!("`{key}` is not a dotted field path")));
    }
    let value = parse_value(raw_value.trim());
    let (leaf, parents) = path.split_last().expect("split always yields one part");
    let mut current = table;
    for (depth, part) in parents.iter().enumerate() {
        let prefix = path[..=depth].join(".");
        current = match current.get_mut(*part) {
            Some(toml::Value::Table(inner)) => inner,
            Some(_) => return Err(invalid(key, format!("`{prefix}` is a value, not a section"))),
            None => return Err(invalid(key, format!("the config has no section `{prefix}`"))),
        };
    }
    if matches!(current.get(*leaf), Some(toml::Value::Table(_))) && !value.is_table() {
        return Err(invalid(key, "is a section: set its fields (`KEY.FIELD=VALUE`)"));
    }
    current.insert((*leaf).to_string(), value);
    Ok(())
}

/// A TOML value, or the text itself as a string when it is not one (`printed`, `runs/x`).
fn parse_value(raw_value: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("value = {raw_value}")) {
        Ok(mut parsed) => parsed.remove("value").unwrap_or_else(|| toml::Value::String(raw_value.to_string())),
        Err(_) => toml::Value::String(raw_value.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use thermoloco_envs::thermal::ThermalWeighting;

    use super::*;

    fn sets(specs: &[&str]) -> Vec<String> {
        specs.iter().map(|spec| spec.to_string()).collect()
    }

    #[test]
    fn an_override_changes_its_field_and_nothing_else() {
        let base = TrainConfig::laptop();
        let overridden = base
            .with_overrides(&sets(&[
                "env.thermal.weighting=printed",
                "ppo.learning_rate_bounds=[1e-5, 1e-3]",
                "threads = 1",
            ]))
            .unwrap();
        assert_eq!(overridden.env.thermal.weighting, ThermalWeighting::Printed);
        assert_eq!(overridden.ppo.learning_rate_bounds, [1e-5, 1e-3]);
        assert_eq!(overridden.threads, 1);
        let mut expected = base.clone();
        expected.env.thermal.weighting = ThermalWeighting::Printed;
        expected.ppo.learning_rate_bounds = [1e-5, 1e-3];
        expected.threads = 1;
        assert_eq!(overridden, expected);
    }

    #[test]
    fn later_overrides_win_and_none_is_the_config_itself() {
        let base = TrainConfig::laptop();
        assert_eq!(base.with_overrides(&[]).unwrap(), base);
        let overridden = base.with_overrides(&sets(&["ppo.epochs=3", "ppo.epochs=7"])).unwrap();
        assert_eq!(overridden.ppo.epochs, 7);
    }

    #[test]
    fn a_bare_word_is_a_string_and_a_quoted_one_too() {
        let base = TrainConfig::laptop();
        let bare = base.with_overrides(&sets(&["run_dir=runs/arm-a"])).unwrap();
        let quoted = base.with_overrides(&sets(&["run_dir=\"runs/arm-a\""])).unwrap();
        assert_eq!(bare.run_dir, std::path::PathBuf::from("runs/arm-a"));
        assert_eq!(bare, quoted);
    }

    #[test]
    fn bad_overrides_name_what_is_wrong() {
        let base = TrainConfig::laptop();
        let message = |specs: &[&str]| base.with_overrides(&sets(specs)).unwrap_err().to_string();
        assert!(message(&["ppo.epochs"]).contains("--set"), "{}", message(&["ppo.epochs"]));
        assert!(message(&["ppo..epochs=3"]).contains("dotted field path"));
        assert!(message(&["nosuch.epochs=3"]).contains("no section `nosuch`"));
        assert!(message(&["ppo.epochs.x=3"]).contains("`ppo.epochs` is a value"));
        assert!(message(&["ppo=3"]).contains("is a section"));
        let unknown = message(&["ppo.epochz=3"]);
        assert!(unknown.contains("epochz") && unknown.contains("--set ppo.epochz=3"), "{unknown}");
        let wrong_type = message(&["ppo.epochs=five"]);
        assert!(wrong_type.contains("--set ppo.epochs=five"), "{wrong_type}");
        // The typed validation still runs: a zero count is refused by name.
        assert!(message(&["ppo.epochs=0"]).contains("ppo.epochs"), "{}", message(&["ppo.epochs=0"]));
    }
}
