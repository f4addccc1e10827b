//! One settings model for every stage of espelho.
//!
//! Each stage declares its settings once, as one struct that is at the same time
//! its command-line flags (`clap::Args`, each flag's default shown by `--help`), its
//! section of the scene file (`serde`, unknown keys refused) and what the report
//! records (`Serialize`), with its defaults (`Default`) and its validation
//! ([`Settings::validate`]). [`resolve`] merges the three sources, flag over scene
//! file over default, and names the flag or the file and key of a bad value.
//!
//! Enums derive both spellings (`clap::ValueEnum` and serde in kebab-case), so a
//! mode is spelled the same on the command line, in a scene file and in a report.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// A value a stage refuses: which field, and what it expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invalid {
    /// The field's name (the scene file's key; the flag is the same with dashes).
    pub field: &'static str,
    /// What was expected and what was found ("expected at least 1, found 0").
    pub message: String,
}

impl Invalid {
    /// A refusal of `field` with `message`.
    pub fn new(field: &'static str, message: impl Into<String>) -> Invalid {
        Invalid { field, message: message.into() }
    }
}

/// One stage's settings: flags, scene-file section, report entry, defaults and validation.
pub trait Settings: Serialize + DeserializeOwned + Default + clap::Args + Clone {
    /// The scene file's table that holds them (`"solver"`).
    const SECTION: &'static str;

    /// Checks every value.
    fn validate(&self) -> Result<(), Invalid>;
}

/// A setting could not be resolved. The message names the flag, or the file and key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SettingError {
    /// A command-line flag holds a bad value.
    #[error("--{flag}: {message}")]
    Flag { flag: String, message: String },
    /// The scene file's section holds an unknown key or a bad value.
    #[error("{file}: {message}")]
    File { file: String, message: String },
}

/// The command-line flag of a field: its name with dashes.
pub fn flag_of(field: &str) -> String {
    field.replace('_', "-")
}

/// Checks the values given on the command line alone, before any other work: the
/// flags of `cli` for which `given(field)` holds. Precondition: the defaults validate.
pub fn check_flags<T: Settings>(cli: &T, given: &dyn Fn(&str) -> bool) -> Result<(), SettingError> {
    match cli.validate() {
        Ok(()) => Ok(()),
        Err(invalid) => {
            debug_assert!(given(invalid.field), "the default of {} is invalid", invalid.field);
            Err(SettingError::Flag { flag: flag_of(invalid.field), message: invalid.message })
        }
    }
}

/// Resolves one stage's settings: each field from the command line when `given(field)`
/// holds (its value in `cli`), else from `file`'s section `T::SECTION` when it has the
/// key, else the default. `file` is the scene file's name (for messages) and its
/// section's table, if it has one.
pub fn resolve<T: Settings>(
    cli: &T,
    given: &dyn Fn(&str) -> bool,
    file: Option<(&str, &toml::Table)>,
) -> Result<T, SettingError> {
    check_flags(cli, given)?;
    let (file_name, mut table) = match file {
        Some((name, table)) => (name, table.clone()),
        None => ("", toml::Table::new()),
    };
    let file_error = |message: String| SettingError::File { file: file_name.to_string(), message };
    // The file's section alone: its unknown keys and bad values are the file's.
    let from_file: T = deserialize(&table).map_err(|(key, e)| file_error(format!("{}.{key}: {e}", T::SECTION)))?;
    if let Err(invalid) = from_file.validate() {
        return Err(file_error(format!("{}.{}: {}", T::SECTION, invalid.field, invalid.message)));
    }
    // Flags over the file: the values of this stage's flags that were given.
    let flags = toml::Table::try_from(cli).map_err(|e| file_error(format!("[{}]: {e}", T::SECTION)))?;
    let own: Vec<String> =
        T::augment_args(clap::Command::new("settings")).get_arguments().map(|a| a.get_id().to_string()).collect();
    for (key, value) in flags {
        if given(&key) && own.contains(&key) {
            table.insert(key, value);
        }
    }
    let merged: T = deserialize(&table).map_err(|(key, e)| file_error(format!("{}.{key}: {e}", T::SECTION)))?;
    merged
        .validate()
        .map_err(|invalid| file_error(format!("{}.{}: {}", T::SECTION, invalid.field, invalid.message)))?;
    Ok(merged)
}

/// A section's table as `T`; on failure the key at fault (found by reading the keys
/// one at a time) and serde's message.
fn deserialize<T: DeserializeOwned>(table: &toml::Table) -> Result<T, (String, String)> {
    T::deserialize(toml::Value::Table(table.clone())).map_err(|whole| {
        for (key, value) in table {
            let one: toml::Table = [(key.clone(), value.clone())].into_iter().collect();
            if let Err(e) = T::deserialize(toml::Value::Table(one)) {
                return (key.clone(), e.message().trim_end().to_string());
            }
        }
        ("*".to_string(), whole.message().trim_end().to_string())
    })
}

/// Refuses zero: "expected at least 1".
pub fn at_least_one<T: Copy + PartialEq + Default + std::fmt::Display>(
    field: &'static str,
    value: T,
) -> Result<(), Invalid> {
    if value == T::default() {
        Err(Invalid::new(field, format!("expected at least 1, found {value}")))
    } else {
        Ok(())
    }
}

/// Refuses anything but a positive finite number.
pub fn positive(field: &'static str, value: f64) -> Result<(), Invalid> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Invalid::new(field, format!("expected a positive finite number, found {value}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Parser)]
    #[serde(deny_unknown_fields, default)]
    struct Demo {
        /// A count.
        #[arg(long, default_value_t = Demo::default().count)]
        count: u32,
        /// A length.
        #[arg(long, default_value_t = Demo::default().length)]
        length: f64,
    }

    impl Default for Demo {
        fn default() -> Self {
            Demo { count: 4, length: 1.5 }
        }
    }

    impl Settings for Demo {
        const SECTION: &'static str = "demo";
        fn validate(&self) -> Result<(), Invalid> {
            at_least_one("count", self.count)?;
            positive("length", self.length)
        }
    }

    fn table(text: &str) -> toml::Table {
        text.parse().unwrap()
    }

    #[test]
    fn flag_over_file_over_default() {
        use clap::Parser;
        let cli = Demo::parse_from(["demo", "--count", "9"]);
        let given = |f: &str| f == "count";
        let file = table("count = 2\nlength = 3.0");
        assert_eq!(resolve(&cli, &given, Some(("s.toml", &file))).unwrap(), Demo { count: 9, length: 3.0 });
        assert_eq!(resolve(&cli, &given, None).unwrap(), Demo { count: 9, length: 1.5 });
        assert_eq!(resolve(&Demo::default(), &|_| false, None).unwrap(), Demo::default());
    }

    #[test]
    fn errors_name_the_flag_or_the_file_and_key() {
        let cli = Demo { count: 0, ..Demo::default() };
        let e = resolve(&cli, &|f| f == "count", None).unwrap_err();
        assert_eq!(e.to_string(), "--count: expected at least 1, found 0");
        let file = table("length = -1.0");
        let e = resolve(&Demo::default(), &|_| false, Some(("s.toml", &file))).unwrap_err().to_string();
        assert_eq!(e, "s.toml: demo.length: expected a positive finite number, found -1");
        let file = table("colour = 1");
        let e = resolve(&Demo::default(), &|_| false, Some(("s.toml", &file))).unwrap_err().to_string();
        assert!(e.starts_with("s.toml: demo.colour: unknown field `colour`"), "{e}");
        let file = table("count = \"many\"");
        let e = resolve(&Demo::default(), &|_| false, Some(("s.toml", &file))).unwrap_err().to_string();
        assert!(e.starts_with("s.toml: demo.count: invalid type: string"), "{e}");
        // A bad file value is the file's even when a flag would override another key.
        let file = table("count = 0");
        let e = resolve(&Demo::default(), &|f| f == "length", Some(("s.toml", &file))).unwrap_err().to_string();
        assert_eq!(e, "s.toml: demo.count: expected at least 1, found 0");
    }
}
