#![allow(clippy::unwrap_used, missing_docs)]
//! Every public error type of the firmware crate, every variant: each prints its own message
//! once, and no message in its `source()` chain repeats another's.

use std::error::Error;

use meshworm_firmware::gait::{GaitShapeError, PAPER_SHORT_WAVE, check_shape};
use meshworm_firmware::thermal::ProvisioningError;
use meshworm_firmware::{Config, ConfigError, NoAdcError, OnOffError};
use meshworm_protocol::{Duty, LimitKind};

/// A pin driver's error, with its own cause.
#[derive(Debug)]
struct PinError(std::io::Error);

impl std::fmt::Display for PinError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("GPIO write to PB3 failed")
    }
}

impl Error for PinError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        Some(&self.0)
    }
}

/// The messages down `error`'s `source()` chain, outermost first.
fn chain(error: &(dyn Error + 'static)) -> Vec<String> {
    let mut messages = Vec::new();
    let mut next = Some(error);
    while let Some(e) = next {
        messages.push(e.to_string());
        next = e.source();
    }
    messages
}

fn assert_said_once(error: &(dyn Error + 'static)) {
    let messages = chain(error);
    for (i, m) in messages.iter().enumerate() {
        assert!(!m.trim().is_empty(), "empty message in {messages:?}");
        for cause in &messages[i + 1..] {
            assert!(
                !m.contains(cause.as_str()),
                "`{m}` repeats its cause `{cause}` (chain {messages:?})"
            );
        }
    }
}

fn provisioning_errors() -> Vec<ProvisioningError> {
    vec![
        ProvisioningError::NoThermalMass,
        ProvisioningError::TooFast,
        ProvisioningError::WireLimitBelowAmbient,
        ProvisioningError::MeshLimitBelowAmbient,
        ProvisioningError::FinishAboveLimit,
        ProvisioningError::BadMesh,
    ]
}

#[test]
fn every_public_error_says_its_message_once_down_its_source_chain() {
    let mut errors: Vec<Box<dyn Error + 'static>> = Vec::new();
    for e in provisioning_errors() {
        errors.push(Box::new(e));
        errors.push(Box::new(ConfigError::Provisioning(e)));
    }
    errors.push(Box::new(ConfigError::ZeroHeatTimeConstant));
    errors.push(Box::new(ConfigError::ZeroWatchdog));
    errors.push(Box::new(ConfigError::InvalidDuty { permille: 1200 }));
    for limit in [
        LimitKind::MaxOnTime,
        LimitKind::HeatBudget,
        LimitKind::MaxDuty,
    ] {
        errors.push(Box::new(ConfigError::LimitAboveCap { limit }));
    }
    errors.push(Box::new(GaitShapeError::Zero));
    errors.push(Box::new(GaitShapeError::PeriodTooShort {
        period_ms: 3,
        segments: 5,
    }));
    errors.push(Box::new(GaitShapeError::TooManyContracted {
        contracted: 6,
        segments: 5,
    }));
    errors.push(Box::new(NoAdcError));
    errors.push(Box::new(OnOffError(PinError(std::io::Error::other(
        "EIO: input/output error",
    )))));
    errors.push(Box::new(OnOffError(std::io::Error::other("pin stuck"))));
    for e in &errors {
        assert_said_once(e.as_ref());
    }
    // the chains are walked, not cut short: the pin's cause is reachable from the gate error
    let gate = OnOffError(PinError(std::io::Error::other("EIO")));
    assert_eq!(
        chain(&gate),
        [
            "the gate's output pin failed",
            "GPIO write to PB3 failed",
            "EIO"
        ]
    );
    let config = ConfigError::Provisioning(ProvisioningError::TooFast);
    assert_eq!(chain(&config).len(), 2);
}

#[test]
fn errors_the_firmware_returns_carry_what_was_wrong() {
    let mut bad = PAPER_SHORT_WAVE;
    bad.period_ms = 3;
    assert_eq!(
        check_shape(&bad),
        Err(GaitShapeError::PeriodTooShort {
            period_ms: 3,
            segments: 5
        })
    );
    bad = PAPER_SHORT_WAVE;
    bad.wave_length = 6;
    assert_eq!(
        check_shape(&bad),
        Err(GaitShapeError::TooManyContracted {
            contracted: 6,
            segments: 5
        })
    );
    let mut config = Config::ATMEGA88PA;
    config.limits.max_on_ms = config.caps.max_on_ms + 1;
    assert_eq!(
        config.validate(),
        Err(ConfigError::LimitAboveCap {
            limit: LimitKind::MaxOnTime
        })
    );
    let mut config = Config::ATMEGA88PA;
    config.limits.max_duty = Duty::from_raw_permille(1200);
    assert_eq!(
        config.validate(),
        Err(ConfigError::InvalidDuty { permille: 1200 })
    );
}
