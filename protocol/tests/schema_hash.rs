//! The schema hash changes whenever a message type changes, and is pinned for the current
//! definitions.
//!
//! Each module below declares a test-local copy of a protocol type (same type name, so only
//! the change under test differs) and derives its `postcard-schema` description.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    missing_docs,
    dead_code
)]

use meshworm_protocol::{
    Boot, BootInfo, ChannelSelect, Duty, ErrorCode, Gait, LimitKind, Limits, PROTOCOL_VERSION,
    Provisioning, Pulse, Refusal, Request, SCHEMA_HASH, TripReason, Uplink, schema_hash_of,
};
use postcard_schema::Schema;

/// The schema hash of the current message definitions.
///
/// UPDATE DELIBERATELY: if this test fails, a message type (or a collection capacity) changed.
/// That is a wire-format change: bump `PROTOCOL_VERSION` if old peers can no longer talk to
/// new ones, update docs/wire-format.md, then paste the new value here.
const PINNED_SCHEMA_HASH: u64 = 0x27b0_e2c8_87f3_45b4;

#[test]
fn schema_hash_is_pinned() {
    assert_eq!(
        SCHEMA_HASH, PINNED_SCHEMA_HASH,
        "SCHEMA_HASH changed to {SCHEMA_HASH:#018x}: see the comment on PINNED_SCHEMA_HASH"
    );
    assert_eq!(PROTOCOL_VERSION, 3);
}

#[test]
fn schema_hash_depends_on_both_directions() {
    assert_ne!(schema_hash_of::<Request>(), schema_hash_of::<Uplink>());
    assert_ne!(SCHEMA_HASH, schema_hash_of::<Request>());
    assert_ne!(SCHEMA_HASH, schema_hash_of::<Uplink>());
}

mod same {
    use super::*;
    /// An exact copy of `Pulse`.
    #[derive(Schema)]
    pub struct Pulse {
        pub channel: u8,
        pub duration_ms: u16,
        pub duty: Duty,
    }
    /// An exact copy of `ChannelSelect`.
    #[derive(Schema)]
    pub enum ChannelSelect {
        One(u8),
        All,
    }
    /// A message enum holding the copy.
    #[derive(Schema)]
    pub enum Wrapper {
        Pulse(Pulse),
    }
}

mod field_renamed {
    use super::*;
    #[derive(Schema)]
    pub struct Pulse {
        pub channel: u8,
        pub duration: u16,
        pub duty: Duty,
    }
    #[derive(Schema)]
    pub enum Wrapper {
        Pulse(Pulse),
    }
}

mod field_retyped {
    use super::*;
    #[derive(Schema)]
    pub struct Pulse {
        pub channel: u8,
        pub duration_ms: u32,
        pub duty: Duty,
    }
}

mod fields_reordered {
    use super::*;
    #[derive(Schema)]
    pub struct Pulse {
        pub duration_ms: u16,
        pub channel: u8,
        pub duty: Duty,
    }
}

mod field_added {
    use super::*;
    #[derive(Schema)]
    pub struct Pulse {
        pub channel: u8,
        pub duration_ms: u16,
        pub duty: Duty,
        pub repeat: u8,
    }
}

mod type_renamed {
    use super::*;
    #[derive(Schema)]
    pub struct Pulse2 {
        pub channel: u8,
        pub duration_ms: u16,
        pub duty: Duty,
    }
}

mod variant_added {
    #[derive(postcard_schema::Schema)]
    pub enum ChannelSelect {
        One(u8),
        All,
        Mask(u8),
    }
}

mod variants_reordered {
    #[derive(postcard_schema::Schema)]
    pub enum ChannelSelect {
        All,
        One(u8),
    }
}

mod variant_payload_changed {
    #[derive(postcard_schema::Schema)]
    pub enum ChannelSelect {
        One(u16),
        All,
    }
}

mod sign_changed {
    /// `Refusal` with `limit_value` unsigned: same width, another encoding (varint, not zigzag).
    #[derive(postcard_schema::Schema)]
    pub struct Refusal {
        pub code: meshworm_protocol::ErrorCode,
        pub limit: meshworm_protocol::LimitKind,
        pub limit_value: u32,
        pub allowed: u32,
    }
}

mod same_refusal {
    /// An exact copy of `Refusal`.
    #[derive(postcard_schema::Schema)]
    pub struct Refusal {
        pub code: meshworm_protocol::ErrorCode,
        pub limit: meshworm_protocol::LimitKind,
        pub limit_value: i32,
        pub allowed: u32,
    }
}

mod option_added {
    use super::*;
    #[derive(Schema)]
    pub struct Pulse {
        pub channel: u8,
        pub duration_ms: Option<u16>,
        pub duty: Duty,
    }
}

#[test]
fn an_identical_copy_has_the_same_hash() {
    assert_eq!(schema_hash_of::<same::Pulse>(), schema_hash_of::<Pulse>());
    assert_eq!(
        schema_hash_of::<same::ChannelSelect>(),
        schema_hash_of::<ChannelSelect>()
    );
}

#[test]
fn every_kind_of_change_changes_the_hash() {
    let original = schema_hash_of::<Pulse>();
    let changed = [
        ("field renamed", schema_hash_of::<field_renamed::Pulse>()),
        ("field retyped", schema_hash_of::<field_retyped::Pulse>()),
        (
            "fields reordered",
            schema_hash_of::<fields_reordered::Pulse>(),
        ),
        ("field added", schema_hash_of::<field_added::Pulse>()),
        ("type renamed", schema_hash_of::<type_renamed::Pulse2>()),
        (
            "field made optional",
            schema_hash_of::<option_added::Pulse>(),
        ),
    ];
    for (what, hash) in changed {
        assert_ne!(hash, original, "{what} must change the hash");
    }
    let original = schema_hash_of::<ChannelSelect>();
    for (what, hash) in [
        (
            "variant added",
            schema_hash_of::<variant_added::ChannelSelect>(),
        ),
        (
            "variants reordered",
            schema_hash_of::<variants_reordered::ChannelSelect>(),
        ),
        (
            "variant payload changed",
            schema_hash_of::<variant_payload_changed::ChannelSelect>(),
        ),
    ] {
        assert_ne!(hash, original, "{what} must change the hash");
    }
    // all the variations differ from each other, too
    let mut all: Vec<u64> = changed.iter().map(|c| c.1).collect();
    all.sort_unstable();
    all.dedup();
    assert_eq!(all.len(), changed.len());
}

#[test]
fn a_change_of_signedness_changes_the_hash() {
    assert_eq!(
        schema_hash_of::<same_refusal::Refusal>(),
        schema_hash_of::<Refusal>()
    );
    assert_ne!(
        schema_hash_of::<sign_changed::Refusal>(),
        schema_hash_of::<Refusal>(),
        "i32 → u32 changes the encoding (zigzag → plain varint), so it must change the hash"
    );
}

#[test]
fn a_change_in_a_nested_type_reaches_the_enclosing_message() {
    assert_ne!(
        schema_hash_of::<same::Wrapper>(),
        schema_hash_of::<field_renamed::Wrapper>(),
        "a field renamed inside a variant's payload changes the enum's hash"
    );
}

#[test]
fn distinct_protocol_types_have_distinct_hashes() {
    let hashes = [
        schema_hash_of::<Pulse>(),
        schema_hash_of::<Gait>(),
        schema_hash_of::<Limits>(),
        schema_hash_of::<ErrorCode>(),
        schema_hash_of::<ChannelSelect>(),
        schema_hash_of::<Duty>(),
        schema_hash_of::<Provisioning>(),
        schema_hash_of::<Refusal>(),
        schema_hash_of::<LimitKind>(),
        schema_hash_of::<TripReason>(),
        schema_hash_of::<Boot>(),
        schema_hash_of::<BootInfo>(),
    ];
    for (i, a) in hashes.iter().enumerate() {
        for b in &hashes[i + 1..] {
            assert_ne!(a, b);
        }
    }
}
