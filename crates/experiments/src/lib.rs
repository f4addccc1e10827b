//! The experiments on top of the pipeline, each a command of `espelho` with its
//! own arguments: `compare` (error against run time for every method), the
//! `mirrors-study`, `bench` (ray rates against the bare traversal), the
//! `traversal-report` made from bench runs, `metrics` and the `stability` battery,
//! with their one plotting module ([`plot`]).

pub mod bench;
pub mod compare;
pub mod metrics;
pub mod mirrors_study;
pub mod plot;
pub mod stability;
pub mod traversal;

/// Refuses the flags of a flattened stage section that do not apply to a command
/// (each command hides them from its `--help`): the first of `fields` that was given
/// is named, with `why`.
pub(crate) fn refuse_flags(
    given: &std::collections::BTreeSet<String>,
    fields: &[&str],
    why: &str,
) -> Result<(), String> {
    match fields.iter().find(|f| given.contains(**f)) {
        Some(f) => Err(format!("--{}: {why}", espelho_settings::flag_of(f))),
        None => Ok(()),
    }
}
