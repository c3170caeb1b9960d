//! What the workspace's binaries share at their edge: bad input is an [`UsageError`] (exit
//! code 2, its message names the field and the allowed range), anything else exits 1.

/// Bad input from the user (arguments, files): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// A usage error with this message.
pub fn usage(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UsageError(msg.into()))
}

/// A usage error from an error value, its causes included (`cannot read F: No such file`).
pub fn usage_of(error: &(dyn std::error::Error + 'static)) -> anyhow::Error {
    let mut msg = error.to_string();
    let mut cause = error.source();
    while let Some(c) = cause {
        let text = c.to_string();
        // Some errors already print their source in their own message.
        if !msg.ends_with(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        cause = c.source();
    }
    usage(msg)
}

/// Prints `error` as `NAME: error: ...` (with its causes) and exits: 2 for a usage error
/// anywhere in the chain, 1 otherwise.
pub fn exit_with(name: &str, error: &anyhow::Error) -> ! {
    eprintln!("{name}: error: {error:#}");
    let usage = error
        .chain()
        .any(|e| e.downcast_ref::<UsageError>().is_some());
    std::process::exit(if usage { 2 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn usage_of_keeps_the_causes() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(io).context("cannot read m.plan");
        let u = usage_of(e.as_ref());
        assert_eq!(u.to_string(), "cannot read m.plan: no such file");
    }

    #[test]
    fn the_message_is_the_error_and_survives_context() {
        let e = usage("--speed 0: allowed (0, 1e6]");
        assert_eq!(format!("{e:#}"), "--speed 0: allowed (0, 1e6]");
        let wrapped = Err::<(), _>(e).context("starting").unwrap_err();
        assert!(
            wrapped
                .chain()
                .any(|e| e.downcast_ref::<UsageError>().is_some())
        );
    }
}
