//! The driver's errors: [`Error`] for calls on an open session, [`ConnectError`] for opening
//! one, [`ProtocolError`] for frames and replies that do not fit the protocol, and
//! [`ErrorKind`] for callers that branch on what kind of failure it was.
//!
//! Each error prints its own message once and gives its cause through
//! [`std::error::Error::source`] (print the chain, e.g. with anyhow's `{:#}`, to see it all).
//! [`Error`] and [`ConnectError`] do not convert into each other: a call whose lost session
//! could not be opened again is an [`Error::Reconnect`] with the [`ConnectError`] as its source;
//! a handshake that fails maps each failure of its exchanges onto its own [`ConnectError`]
//! variant.

use std::time::Duration;

use meshworm_protocol::{EncodeError, ErrorCode, FrameError, Refusal, ResetCause, Seq, Uplink};

use crate::transport::TransportError;

/// What kind of failure an error is, for callers that branch on it (retry, reconnect, give
/// up) without matching every variant: [`Error::kind`], [`ConnectError::kind`],
/// [`TransportError::kind`].
///
/// ```
/// use meshworm_driver::{Error, ErrorKind};
/// let error = Error::Disconnected("unplugged".into());
/// assert_eq!(error.kind(), ErrorKind::Disconnected);
/// assert!(error.kind().is_link_loss());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// No answer in time (after every retry).
    Timeout,
    /// The link is gone; reconnect once it is back.
    Disconnected,
    /// The board reset; its session is gone.
    BoardReset,
    /// The board refused the request (an error code, or a named limit).
    Refused,
    /// Host and board speak different protocols.
    VersionMismatch,
    /// A frame or reply that does not fit the protocol.
    Protocol,
    /// The caller's arguments or options cannot be used.
    InvalidArgument,
    /// The transport failed otherwise (I/O, opening the port, the emulated board itself).
    Transport,
    /// The session was lost and ridden out; the request was not repeated.
    Interrupted,
}

impl ErrorKind {
    /// Whether the link or the session is gone (disconnect or board reset): the failures a
    /// reconnect can cure.
    pub fn is_link_loss(self) -> bool {
        matches!(self, ErrorKind::Disconnected | ErrorKind::BoardReset)
    }
}

/// Why a call on an open session failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
    #[error("protocol error")]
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
    /// The transport failed other than by a disconnect (an I/O error, the emulated board's
    /// physics, a session recorder that could not keep a frame).
    #[error("the transport failed")]
    Transport(#[source] TransportError),
    /// The arguments cannot be expressed on the wire: a duration longer than the wire's
    /// 65 535 ms.
    #[error("invalid argument: {what} of {duration:?} exceeds 65535 ms")]
    InvalidArgument {
        /// What the duration is for (`"pulse"`, `"gait period"` …).
        what: &'static str,
        /// The duration asked for.
        duration: Duration,
    },
    /// The session was lost, and the reconnect policy ([`crate::Builder::reconnect`]) could
    /// not open a new one (e.g. another firmware version answered).
    #[error("the lost session could not be opened again")]
    Reconnect(#[source] Box<ConnectError>),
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

    /// What kind of failure this is.
    ///
    /// ```
    /// use meshworm_driver::{Error, ErrorKind};
    /// use meshworm_driver::protocol::ErrorCode;
    /// assert_eq!(Error::Refused(ErrorCode::Busy).kind(), ErrorKind::Refused);
    /// ```
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Timeout { .. } => ErrorKind::Timeout,
            Error::Disconnected(_) => ErrorKind::Disconnected,
            Error::Refused(_) | Error::Limit(_) => ErrorKind::Refused,
            Error::Protocol(_) => ErrorKind::Protocol,
            Error::BoardReset { .. } => ErrorKind::BoardReset,
            Error::Transport(e) => e.kind(),
            Error::InvalidArgument { .. } => ErrorKind::InvalidArgument,
            Error::Reconnect(e) => e.kind(),
            Error::Interrupted(_) => ErrorKind::Interrupted,
        }
    }
}

impl From<TransportError> for Error {
    /// A disconnect stays [`Error::Disconnected`] (what the session state says); any other
    /// transport failure is [`Error::Transport`] with it as the source.
    fn from(error: TransportError) -> Self {
        match error {
            TransportError::Disconnected(why) => Error::Disconnected(why),
            other => Error::Transport(other),
        }
    }
}

/// A reply or frame that does not fit the protocol.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// The board answered with a reply of the wrong kind.
    #[error("unexpected reply to {request}: {reply:?}")]
    UnexpectedReply {
        /// The request's kind.
        request: &'static str,
        /// The reply received.
        reply: Box<Uplink>,
    },
    /// The board's `Sensors` reply holds no reading for the channel asked for.
    #[error("the board's Sensors reply holds no reading for channel {channel}")]
    MissingReading {
        /// The hall channel asked for.
        channel: u8,
    },
    /// The request could not be encoded (cannot happen for protocol types).
    #[error("cannot encode the request")]
    Encode(#[from] EncodeError),
    /// A received frame was rejected.
    #[error("bad frame")]
    Frame(#[from] FrameError),
}

/// Why a session could not be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
    #[error("the transport failed during the handshake")]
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
    /// The board refused the `Hello` (or the `GetProvisioning` that completes the handshake).
    #[error("the board refused the handshake: {0}")]
    Refused(ErrorCode),
    /// The board answered the handshake with something that does not fit it.
    #[error("the handshake failed")]
    Protocol(#[source] ProtocolError),
    /// The board reset in the middle of the handshake.
    #[error("the board reset during the handshake")]
    BoardReset,
}

impl ConnectError {
    /// What kind of failure this is.
    ///
    /// ```
    /// use meshworm_driver::{ConnectError, ErrorKind};
    /// assert_eq!(ConnectError::NoTransport.kind(), ErrorKind::InvalidArgument);
    /// ```
    pub fn kind(&self) -> ErrorKind {
        match self {
            ConnectError::NoTransport | ConnectError::InvalidOption { .. } => {
                ErrorKind::InvalidArgument
            }
            ConnectError::Transport(e) => e.kind(),
            ConnectError::VersionMismatch { .. } => ErrorKind::VersionMismatch,
            ConnectError::Timeout { .. } => ErrorKind::Timeout,
            ConnectError::Refused(_) => ErrorKind::Refused,
            ConnectError::Protocol(_) => ErrorKind::Protocol,
            ConnectError::BoardReset => ErrorKind::BoardReset,
        }
    }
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
