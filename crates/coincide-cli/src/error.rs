use std::fmt;

/// An error the command reports: what was wrong, and which exit status it gives.
#[derive(Debug)]
pub struct CliError {
    bad_input: bool,
    message: String,
}

impl CliError {
    /// Bad input (exit status 2).
    pub fn bad_input(message: impl fmt::Display) -> Self {
        Self {
            bad_input: true,
            message: message.to_string(),
        }
    }

    /// A failed run (exit status 1).
    pub fn failed(message: impl fmt::Display) -> Self {
        Self {
            bad_input: false,
            message: message.to_string(),
        }
    }

    /// An I/O failure on `what`, as a closure for `map_err`.
    pub fn io(what: impl fmt::Display) -> impl FnOnce(std::io::Error) -> CliError {
        move |e| CliError::failed(format!("cannot write {what}: {e}"))
    }

    pub fn exit_code(&self) -> u8 {
        if self.bad_input {
            crate::EXIT_BAD_INPUT
        } else {
            crate::EXIT_FAILED
        }
    }

    pub fn is_bad_input(&self) -> bool {
        self.bad_input
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CliError {}

impl From<coincide_arm::ConfigError> for CliError {
    fn from(e: coincide_arm::ConfigError) -> Self {
        CliError::bad_input(e)
    }
}

impl From<coincide_run::Error> for CliError {
    fn from(e: coincide_run::Error) -> Self {
        Self {
            bad_input: e.is_bad_input(),
            message: e.to_string(),
        }
    }
}
