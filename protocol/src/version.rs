//! Versioning: a hand-bumped [`PROTOCOL_VERSION`] and a [`SCHEMA_HASH`] computed at compile
//! time from the message definitions themselves.
//!
//! The hash is 64-bit FNV-1a over a canonical walk of the `postcard-schema` description of
//! [`Request`] and [`Uplink`]: every type name, field name, variant name and data-model kind,
//! in declaration order, followed by the capacities of the bounded collections
//! ([`MAX_SENSORS_PER_FRAME`], [`MAX_CHANNELS_PER_TELEMETRY`]) as little-endian `u32`s.
//! Renaming, reordering, adding or retyping any field or variant, or changing a capacity,
//! changes it, so two ends built from different message definitions refuse each other at
//! `Hello` even if someone forgot to bump the version.

use postcard_schema::Schema;
use postcard_schema::schema::{
    DataModelType, DataModelVariant, NamedType, NamedValue, NamedVariant,
};

use crate::message::{MAX_CHANNELS_PER_TELEMETRY, MAX_SENSORS_PER_FRAME, Request, Uplink};

/// The protocol version. Bump on any incompatible change.
pub const PROTOCOL_VERSION: u16 = 3;

/// Hash of the message definitions of this build (see the module docs).
pub const SCHEMA_HASH: u64 = {
    let h = hash_type(FNV_OFFSET, Request::SCHEMA);
    let h = hash_type(h, Uplink::SCHEMA);
    // A bounded collection's capacity is not part of its postcard-schema description (a
    // `heapless::Vec<u16, 8>` is just a sequence of u16), yet a peer built with another
    // capacity refuses longer frames: fold the capacities in explicitly.
    let h = hash_bytes(h, &(MAX_SENSORS_PER_FRAME as u32).to_le_bytes());
    hash_bytes(h, &(MAX_CHANNELS_PER_TELEMETRY as u32).to_le_bytes())
};

/// The schema hash of any type with a `postcard-schema` description, computed the same way as
/// [`SCHEMA_HASH`].
///
/// ```
/// use meshworm_protocol::{schema_hash_of, Pulse, Hello};
/// assert_ne!(schema_hash_of::<Pulse>(), schema_hash_of::<Hello>());
/// ```
pub const fn schema_hash_of<T: Schema + ?Sized>() -> u64 {
    hash_type(FNV_OFFSET, T::SCHEMA)
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

const fn hash_bytes(mut h: u64, bytes: &[u8]) -> u64 {
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(FNV_PRIME);
        i += 1;
    }
    h
}

/// Names are length-prefixed so that ("ab","c") and ("a","bc") differ.
const fn hash_str(h: u64, s: &str) -> u64 {
    let h = hash_bytes(h, &(s.len() as u32).to_le_bytes());
    hash_bytes(h, s.as_bytes())
}

const fn tag(h: u64, t: u8) -> u64 {
    hash_bytes(h, &[t])
}

const fn hash_type(h: u64, ty: &NamedType) -> u64 {
    let h = hash_str(h, ty.name);
    hash_model(h, ty.ty)
}

const fn hash_types(mut h: u64, tys: &[&NamedType]) -> u64 {
    h = hash_bytes(h, &(tys.len() as u32).to_le_bytes());
    let mut i = 0;
    while i < tys.len() {
        h = hash_type(h, tys[i]);
        i += 1;
    }
    h
}

const fn hash_fields(mut h: u64, fields: &[&NamedValue]) -> u64 {
    h = hash_bytes(h, &(fields.len() as u32).to_le_bytes());
    let mut i = 0;
    while i < fields.len() {
        h = hash_str(h, fields[i].name);
        h = hash_type(h, fields[i].ty);
        i += 1;
    }
    h
}

const fn hash_variants(mut h: u64, variants: &[&NamedVariant]) -> u64 {
    h = hash_bytes(h, &(variants.len() as u32).to_le_bytes());
    let mut i = 0;
    while i < variants.len() {
        h = hash_str(h, variants[i].name);
        h = match variants[i].ty {
            DataModelVariant::UnitVariant => tag(h, 0),
            DataModelVariant::NewtypeVariant(t) => hash_type(tag(h, 1), t),
            DataModelVariant::TupleVariant(ts) => hash_types(tag(h, 2), ts),
            DataModelVariant::StructVariant(fs) => hash_fields(tag(h, 3), fs),
        };
        i += 1;
    }
    h
}

const fn hash_model(h: u64, model: &DataModelType) -> u64 {
    match model {
        DataModelType::Bool => tag(h, 1),
        DataModelType::I8 => tag(h, 2),
        DataModelType::U8 => tag(h, 3),
        DataModelType::I16 => tag(h, 4),
        DataModelType::I32 => tag(h, 5),
        DataModelType::I64 => tag(h, 6),
        DataModelType::I128 => tag(h, 7),
        DataModelType::U16 => tag(h, 8),
        DataModelType::U32 => tag(h, 9),
        DataModelType::U64 => tag(h, 10),
        DataModelType::U128 => tag(h, 11),
        DataModelType::Usize => tag(h, 12),
        DataModelType::Isize => tag(h, 13),
        DataModelType::F32 => tag(h, 14),
        DataModelType::F64 => tag(h, 15),
        DataModelType::Char => tag(h, 16),
        DataModelType::String => tag(h, 17),
        DataModelType::ByteArray => tag(h, 18),
        DataModelType::Option(t) => hash_type(tag(h, 19), t),
        DataModelType::Unit => tag(h, 20),
        DataModelType::UnitStruct => tag(h, 21),
        DataModelType::NewtypeStruct(t) => hash_type(tag(h, 22), t),
        DataModelType::Seq(t) => hash_type(tag(h, 23), t),
        DataModelType::Tuple(ts) => hash_types(tag(h, 24), ts),
        DataModelType::TupleStruct(ts) => hash_types(tag(h, 25), ts),
        DataModelType::Map { key, val } => hash_type(hash_type(tag(h, 26), key), val),
        DataModelType::Struct(fs) => hash_fields(tag(h, 27), fs),
        DataModelType::Enum(vs) => hash_variants(tag(h, 28), vs),
        DataModelType::Schema => tag(h, 29),
    }
}
