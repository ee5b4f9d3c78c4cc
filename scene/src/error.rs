//! The one error type of user input: it names the file and, where known, the line or field.

/// An error in user input, naming the file and, where known, the line or the field.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[error("{file}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SceneError {
    pub file: String,
    pub line: Option<usize>,
    pub message: String,
}

impl SceneError {
    pub fn new(file: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError {
            file: file.into(),
            line: None,
            message: message.into(),
        }
    }

    pub fn at(file: impl Into<String>, line: usize, message: impl Into<String>) -> Self {
        SceneError {
            file: file.into(),
            line: Some(line),
            message: message.into(),
        }
    }
}
