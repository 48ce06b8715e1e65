//! Classification of errors into exit codes, and their one-line rendering.

use moonhop_core::CoreError;
use moonhop_ode::OdeError;

/// Exit code of bad input (as clap's usage errors).
pub const EXIT_INPUT: u8 = 2;
/// Exit code of a computation that failed on valid input (integration failure, I/O).
pub const EXIT_FAILURE: u8 = 1;

/// A bad command-line value found by a subcommand's own checks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {flag} = {value}: {reason}")]
pub struct InputError {
    /// The flag, as typed (`--lat-deg`).
    pub flag: String,
    /// The value given.
    pub value: String,
    /// What it should be.
    pub reason: String,
}

impl InputError {
    /// The error of `flag` (as typed, `--lat-deg`) given `value`.
    pub fn new(flag: impl Into<String>, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        Self { flag: flag.into(), value: value.to_string(), reason: reason.into() }
    }

    /// The error of an engine setting `name` (`lat_step_deg`), reported under its flag
    /// (`--lat-step-deg`).
    pub fn of_setting(name: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        Self::new(format!("--{}", name.replace('_', "-")), value, reason)
    }
}

/// A model error, with an input error reported under the flag of its setting (`vinf_kms` is
/// `--vinf-kms`).
pub fn under_flag(e: CoreError) -> anyhow::Error {
    match e {
        CoreError::InvalidInput { name, value, reason } => InputError::of_setting(name, value, reason).into(),
        other => other.into(),
    }
}

/// The exit code of `err`: [`EXIT_INPUT`] for bad input anywhere in its chain, else
/// [`EXIT_FAILURE`].
pub fn exit_code(err: &anyhow::Error) -> u8 {
    for cause in err.chain() {
        if cause.downcast_ref::<InputError>().is_some() {
            return EXIT_INPUT;
        }
        if let Some(core) = cause.downcast_ref::<CoreError>() {
            return if core.is_input_error() { EXIT_INPUT } else { EXIT_FAILURE };
        }
        if let Some(db) = cause.downcast_ref::<moonhop_db::DbError>() {
            return if db.is_input_error() { EXIT_INPUT } else { EXIT_FAILURE };
        }
        // Dates, and a kernel that is missing or not a DE kernel: all the user's to fix.
        if cause.downcast_ref::<moonhop_ephem::EphemError>().is_some() {
            return EXIT_INPUT;
        }
        if let Some(ode) = cause.downcast_ref::<OdeError>() {
            return if CoreError::Integration(ode.clone()).is_input_error() { EXIT_INPUT } else { EXIT_FAILURE };
        }
    }
    EXIT_FAILURE
}

/// The error and its causes on one line, `outer: inner: ...`, leaving out a cause whose text
/// its parent already shows (a `thiserror` variant that prints its `#[from]` source).
pub fn one_line(err: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line.replace('\n', " ")
}

/// A clap usage error on one line, `error: ...` (its usage and `--help` lines left out, the
/// lines of a list, e.g. the missing arguments, joined).
pub fn usage_one_line(err: &clap::Error) -> String {
    let text = err.render().to_string();
    let mut parts: Vec<&str> = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        if !line.is_empty() {
            parts.push(line);
        }
    }
    let line = parts.join(" ");
    if line.starts_with("error:") { line } else { format!("error: {line}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_follow_the_kind_of_error() {
        let input = anyhow::Error::new(CoreError::UnknownSubscript("x".into()));
        assert_eq!(exit_code(&input), EXIT_INPUT);
        let budget = anyhow::Error::new(CoreError::Integration(OdeError::MaxStepsExceeded { t: 1.0, max_steps: 5 }));
        assert_eq!(exit_code(&budget.context("propagating")), EXIT_FAILURE);
        let flag = anyhow::Error::new(InputError::new("--lat-deg", 95, "r"));
        assert_eq!(exit_code(&flag), EXIT_INPUT);
        assert_eq!(exit_code(&anyhow::anyhow!("other")), EXIT_FAILURE);
    }

    #[test]
    fn one_line_shows_each_cause_once() {
        let e = anyhow::Error::new(CoreError::Integration(OdeError::MaxStepsExceeded { t: 1.0, max_steps: 5 }))
            .context("propagation failed");
        let line = one_line(&e);
        assert_eq!(line.matches("step budget").count(), 1, "{line}");
        assert!(line.starts_with("propagation failed: integration failed: "), "{line}");
    }
}
