//! The driver's errors: [`Error`] for calls on an open session, [`ConnectError`] for opening
//! one.

use std::time::Duration;

use meshworm_protocol::{EncodeError, ErrorCode, FrameError, Refusal, ResetCause, Seq};

use crate::transport::TransportError;

/// Why a call on an open session failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No reply with the request's sequence number arrived within the timeout, after every retry.
    /// The request may or may not have been executed (its reply may be the part that was lost);
    /// the board executes it at most once.
    #[error("request seq {seq} timed out after {waited:?} ({attempts} attempts)")]
    Timeout {
        /// The request's sequence number.
        seq: Seq,
        /// Transport time waited in total.
        waited: Duration,
        /// Frames sent (1 + retries).
        attempts: u32,
    },
    /// The link is gone; call [`crate::Meshworm::reconnect`].
    #[error("link disconnected: {0}")]
    Disconnected(String),
    /// The board refused the request; nothing was done.
    #[error("the board refused the request: {0}")]
    Refused(ErrorCode),
    /// The board refused the request because of a limit, which it names with its value and
    /// what the request could have had instead; nothing was done.
    #[error("the board refused the request: {0}")]
    Limit(Refusal),
    /// A reply that makes no sense for the request, or a frame the driver could not build.
    #[error("protocol error: {0}")]
    Protocol(#[from] ProtocolError),
    /// The board reset during the session (a `Booted` event, or a `Nack(NoSession)`): its
    /// gait, subscription and lowered limits are gone. Every call fails with this until
    /// [`crate::Meshworm::reconnect`] opens a new session (the driver never resumes a reset
    /// robot on its own).
    #[error("the board reset ({}); call reconnect()", match cause { Some(c) => format!("{c:?}"), None => "cause unknown".to_owned() })]
    BoardReset {
        /// The reset cause from the `Booted` event, if it arrived.
        cause: Option<ResetCause>,
    },
    /// An I/O error of the transport other than a disconnect.
    #[error("transport I/O: {0}")]
    Io(#[source] std::io::Error),
    /// The arguments cannot be expressed on the wire (e.g. a pulse longer than 65 535 ms).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A re-handshake failed.
    #[error(transparent)]
    Connect(#[from] Box<ConnectError>),
    /// The session was lost while this request was on its way (or before it was sent) and the
    /// reconnect policy ([`crate::Builder::reconnect`]) opened a new one. The request switches
    /// something on, so it was **not** sent again: it may have run before the gap, but nothing
    /// it started runs now (the new session starts with every channel off). Call it again to
    /// go on. The gap is also queued as [`crate::Event::Reconnected`].
    #[error("interrupted by a lost session, ridden out: {0}; the request was not repeated")]
    Interrupted(Box<crate::Gap>),
}

impl Error {
    /// The board's refusal code, for [`Error::Refused`] and [`Error::Limit`].
    ///
    /// ```
    /// use meshworm_driver::Error;
    /// use meshworm_driver::protocol::{ErrorCode, LimitKind, Refusal};
    /// assert_eq!(Error::Refused(ErrorCode::Busy).refusal_code(), Some(ErrorCode::Busy));
    /// let cooling = Refusal {
    ///     code: ErrorCode::CoolingDown,
    ///     limit: LimitKind::MinCooldown,
    ///     limit_value: 100,
    ///     allowed: 40, // ms left
    /// };
    /// assert_eq!(Error::Limit(cooling).refusal_code(), Some(ErrorCode::CoolingDown));
    /// assert_eq!(Error::Disconnected("unplugged".into()).refusal_code(), None);
    /// ```
    pub fn refusal_code(&self) -> Option<ErrorCode> {
        match self {
            Error::Refused(code) => Some(*code),
            Error::Limit(refusal) => Some(refusal.code),
            _ => None,
        }
    }
}

impl From<TransportError> for Error {
    fn from(error: TransportError) -> Self {
        match error {
            TransportError::Disconnected(why) => Error::Disconnected(why),
            TransportError::Io(e) => Error::Io(e),
            TransportError::Open { path, reason } => {
                Error::Disconnected(format!("cannot open {path}: {reason}"))
            }
        }
    }
}

impl From<ConnectError> for Error {
    fn from(error: ConnectError) -> Self {
        Error::Connect(Box::new(error))
    }
}

/// A reply or frame that does not fit the protocol.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The board answered with a reply of the wrong kind.
    #[error("unexpected reply to {request}: {reply}")]
    UnexpectedReply {
        /// The request's kind.
        request: &'static str,
        /// The reply received (debug form).
        reply: String,
    },
    /// The request could not be encoded (cannot happen for protocol types).
    #[error("cannot encode the request: {0}")]
    Encode(#[from] EncodeError),
    /// A received frame was rejected.
    #[error("bad frame: {0}")]
    Frame(#[from] FrameError),
}

/// Why a session could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    /// Neither a transport nor a port was given to the builder.
    #[error("no transport: give the builder .transport(..) or .port(..)")]
    NoTransport,
    /// A builder option is out of its range.
    #[error("invalid option {option}: {reason}")]
    InvalidOption {
        /// The builder option.
        option: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The transport could not be opened or failed during the handshake.
    #[error("transport: {0}")]
    Transport(#[from] TransportError),
    /// Host and board speak different protocol versions or message schemas.
    #[error(
        "protocol mismatch: host speaks version {host_version} (schema {host_hash:#018x}), board {}",
        board_side(*board_version, *board_hash)
    )]
    VersionMismatch {
        /// The host's protocol version.
        host_version: u16,
        /// The host's schema hash.
        host_hash: u64,
        /// The board's protocol version, when it reported it (a `HelloReply`); `None` when it
        /// refused the `Hello` with `Nack(VersionMismatch)`, which carries no details.
        board_version: Option<u16>,
        /// The board's schema hash, when it reported it.
        board_hash: Option<u64>,
    },
    /// The board did not answer the `Hello`.
    #[error("no answer to Hello after {waited:?} ({attempts} attempts)")]
    Timeout {
        /// Transport time waited.
        waited: Duration,
        /// Hello frames sent.
        attempts: u32,
    },
    /// The board refused the `Hello` for another reason.
    #[error("the board refused the Hello: {0}")]
    Refused(ErrorCode),
    /// The board answered the `Hello` with something else.
    #[error("unexpected answer to Hello: {0}")]
    Protocol(String),
}

fn board_side(version: Option<u16>, hash: Option<u64>) -> String {
    match (version, hash) {
        (Some(v), Some(h)) => format!("speaks version {v} (schema {h:#018x})"),
        (Some(v), None) => format!("speaks version {v} (schema not reported)"),
        (None, Some(h)) => format!("speaks version ? (schema {h:#018x})"),
        (None, None) => "refused the Hello with Nack(VersionMismatch): its version and schema differ from the host's \
                         (the board does not report its own in a refusal)"
            .to_owned(),
    }
}

impl ConnectError {
    pub(crate) fn from_call(error: Error) -> ConnectError {
        match error {
            Error::Timeout {
                waited, attempts, ..
            } => ConnectError::Timeout { waited, attempts },
            Error::Disconnected(why) => ConnectError::Transport(TransportError::Disconnected(why)),
            Error::Io(e) => ConnectError::Transport(TransportError::Io(e)),
            Error::Refused(code) => ConnectError::Refused(code),
            Error::Limit(refusal) => ConnectError::Refused(refusal.code),
            Error::Connect(inner) => *inner,
            other => ConnectError::Protocol(other.to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_mismatch_names_both_sides() {
        let e = ConnectError::VersionMismatch {
            host_version: 1,
            host_hash: 0xabc,
            board_version: Some(2),
            board_hash: Some(0xdef),
        };
        let text = e.to_string();
        assert!(text.contains("version 1"), "{text}");
        assert!(text.contains("0x0000000000000abc"), "{text}");
        assert!(text.contains("version 2"), "{text}");
        assert!(text.contains("0x0000000000000def"), "{text}");
    }

    #[test]
    fn board_reset_display() {
        let e = Error::BoardReset {
            cause: Some(ResetCause::BrownOut),
        };
        assert!(e.to_string().contains("BrownOut"));
    }
}
