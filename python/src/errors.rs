//! The package's exception: every error of the library reaches Python as a `ForcefuseError`
//! (a `ValueError`) carrying the library's message.

use pyo3::PyErr;
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;

create_exception!(
    _forcefuse,
    ForcefuseError,
    PyValueError,
    "An error of forcefuse (bad input, a failed calibration, an unreadable file); the message is \
     the library's."
);

/// The message of `e` with the causes its own message does not already name.
pub fn message(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let part = s.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = s.source();
    }
    text
}

/// A `ForcefuseError` from a library error.
pub fn to_py(e: impl std::error::Error + 'static) -> PyErr {
    ForcefuseError::new_err(message(&e))
}

/// A `ForcefuseError` with `context` before the library's message (as the CLI says it).
pub fn with_context(context: String) -> impl FnOnce(&(dyn std::error::Error + 'static)) -> PyErr {
    move |e| ForcefuseError::new_err(format!("{context}: {}", message(e)))
}

/// A `ForcefuseError` with a message of ours.
pub fn bad_input(text: impl Into<String>) -> PyErr {
    ForcefuseError::new_err(text.into())
}
