//! Fixed-layout wire encoding of message fields, and the field descriptors that every
//! export (MAVLink XML, XTCE, ccsdspy) and the MAVLink CRC_EXTRA are generated from.
//!
//! Payloads are postcard: `u8`/`i8` as one byte, `f32`/`f64` as little-endian IEEE 754,
//! every wider integer through `postcard::fixint::le` (never a varint), and fixed arrays as
//! serde tuples (no length prefix). The result is a plain little-endian C-struct layout with
//! no padding, which is exactly what MAVLink puts on the wire when fields are declared
//! largest type first, and what ccsdspy/XTCE describe as consecutive little-endian fields.

use serde::de::{Deserializer, Error as _, SeqAccess, Visitor};
use serde::ser::{SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};

/// The primitive type of a field (of each element, for arrays).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireType {
    /// Unsigned 8-bit integer.
    U8,
    /// Signed 8-bit integer.
    I8,
    /// Unsigned 16-bit little-endian integer.
    U16,
    /// Signed 16-bit little-endian integer.
    I16,
    /// Unsigned 32-bit little-endian integer.
    U32,
    /// Signed 32-bit little-endian integer.
    I32,
    /// Unsigned 64-bit little-endian integer.
    U64,
    /// Signed 64-bit little-endian integer.
    I64,
    /// IEEE 754 binary32, little-endian.
    F32,
    /// IEEE 754 binary64, little-endian.
    F64,
}

impl WireType {
    /// Size of one element in bytes.
    pub const fn size(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
            Self::U64 | Self::I64 | Self::F64 => 8,
        }
    }

    /// The MAVLink XML type name (`uint16_t`, `float`, ...).
    pub const fn mavlink_name(self) -> &'static str {
        match self {
            Self::U8 => "uint8_t",
            Self::I8 => "int8_t",
            Self::U16 => "uint16_t",
            Self::I16 => "int16_t",
            Self::U32 => "uint32_t",
            Self::I32 => "int32_t",
            Self::U64 => "uint64_t",
            Self::I64 => "int64_t",
            Self::F32 => "float",
            Self::F64 => "double",
        }
    }

    /// The kind of number: `"uint"`, `"int"` or `"float"` (ccsdspy's `data_type`).
    pub const fn kind(self) -> &'static str {
        match self {
            Self::U8 | Self::U16 | Self::U32 | Self::U64 => "uint",
            Self::I8 | Self::I16 | Self::I32 | Self::I64 => "int",
            Self::F32 | Self::F64 => "float",
        }
    }
}

/// One field of a message, in wire order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    /// Field name (the Rust field name; also the MAVLink and ccsdspy name).
    pub name: &'static str,
    /// Element type.
    pub ty: WireType,
    /// Number of elements: 1 for a scalar, N for `[T; N]`.
    pub count: usize,
    /// Whether the Rust type is an array (an array of one is still an array in MAVLink).
    pub is_array: bool,
    /// Unit (`"m"`, `"us"`, `""` for codes and counts).
    pub unit: &'static str,
    /// One-line description.
    pub description: &'static str,
}

impl Field {
    /// Bytes the field takes on the wire.
    pub const fn size(&self) -> usize {
        self.ty.size() * self.count
    }
}

/// Sum of the field sizes: the fixed payload length.
pub const fn wire_len(fields: &[Field]) -> usize {
    let mut n = 0;
    let mut rest = fields;
    while let [f, tail @ ..] = rest {
        n += f.size();
        rest = tail;
    }
    n
}

/// Whether the fields are declared largest element type first (non-increasing), which makes
/// the declared order the MAVLink wire order (MAVLink sorts fields by element size, stably).
pub const fn largest_first(fields: &[Field]) -> bool {
    let mut rest = fields;
    while let [a, tail @ ..] = rest {
        if let [b, ..] = tail {
            if b.ty.size() > a.ty.size() {
                return false;
            }
        }
        rest = tail;
    }
    true
}

/// MAVLink's CRC_EXTRA ("seed") of a message: CRC-16/MCRF4XX over the message name and a
/// space, then for each field in wire order its element type name, a space, its name and a
/// space, and for arrays the array length as one byte; the result folded to a byte as
/// `(crc & 0xFF) ^ (crc >> 8)` (MAVLink v1.0 / v2 message definition rules).
pub const fn crc_extra(name: &str, fields: &[Field]) -> u8 {
    let crc = crc::Crc::<u16, crc::NoTable>::new(&crc::CRC_16_MCRF4XX);
    let mut d = crc.digest();
    d.update(name.as_bytes());
    d.update(b" ");
    let mut rest = fields;
    while let [f, tail @ ..] = rest {
        d.update(f.ty.mavlink_name().as_bytes());
        d.update(b" ");
        d.update(f.name.as_bytes());
        d.update(b" ");
        if f.is_array {
            // The array length as one byte: the low byte, which is the length itself
            // because the catalog asserts every payload (so every array) below 256 bytes.
            let [count, ..] = f.count.to_le_bytes();
            d.update(&[count]);
        }
        rest = tail;
    }
    // (crc & 0xFF) ^ (crc >> 8): the two bytes folded.
    let [lo, hi] = d.finalize().to_le_bytes();
    lo ^ hi
}

/// A type with a fixed little-endian wire layout. Implemented for the ten primitive types and
/// fixed arrays of them; message structs use it through `#[serde(with = "crate::wire::fixed")]`.
pub trait FixedWire: Copy + Sized {
    /// Element type.
    const TYPE: WireType;
    /// Element count (1 for scalars).
    const COUNT: usize;
    /// Whether this is an array type.
    const IS_ARRAY: bool;
    /// The all-zero value.
    const ZERO: Self;
    /// Serialize with a fixed width.
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error>;
    /// Deserialize with a fixed width.
    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
}

macro_rules! native {
    ($($t:ty => $w:ident),*) => {$(
        impl FixedWire for $t {
            const TYPE: WireType = WireType::$w;
            const COUNT: usize = 1;
            const IS_ARRAY: bool = false;
            const ZERO: Self = 0 as $t;
            fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                self.serialize(s)
            }
            fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                <$t>::deserialize(d)
            }
        }
    )*};
}
// Postcard writes these at a fixed width already.
native!(u8 => U8, i8 => I8, f32 => F32, f64 => F64);

macro_rules! fixint {
    ($($t:ty => $w:ident),*) => {$(
        impl FixedWire for $t {
            const TYPE: WireType = WireType::$w;
            const COUNT: usize = 1;
            const IS_ARRAY: bool = false;
            const ZERO: Self = 0;
            fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                postcard::fixint::le::serialize(self, s)
            }
            fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                postcard::fixint::le::deserialize(d)
            }
        }
    )*};
}
// Postcard would write these as varints: opt out.
fixint!(u16 => U16, i16 => I16, u32 => U32, i32 => I32, u64 => U64, i64 => I64);

/// Serializes one element through [`FixedWire`].
struct Elem<'a, T>(&'a T);
impl<T: FixedWire> Serialize for Elem<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.ser(s)
    }
}

/// Deserializes one element through [`FixedWire`].
struct ElemOwned<T>(T);
impl<'de, T: FixedWire> Deserialize<'de> for ElemOwned<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        T::de(d).map(ElemOwned)
    }
}

struct ArrayVisitor<T, const N: usize>(core::marker::PhantomData<T>);
impl<'de, T: FixedWire, const N: usize> Visitor<'de> for ArrayVisitor<T, N> {
    type Value = [T; N];
    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        write!(f, "a fixed array of {N} elements")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
        let mut out = [T::ZERO; N];
        for (i, slot) in out.iter_mut().enumerate() {
            match seq.next_element::<ElemOwned<T>>()? {
                Some(ElemOwned(v)) => *slot = v,
                None => return Err(A::Error::invalid_length(i, &self)),
            }
        }
        Ok(out)
    }
}

impl<T: FixedWire, const N: usize> FixedWire for [T; N] {
    const TYPE: WireType = T::TYPE;
    const COUNT: usize = N;
    const IS_ARRAY: bool = true;
    const ZERO: Self = [T::ZERO; N];
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for e in self {
            t.serialize_element(&Elem(e))?;
        }
        t.end()
    }
    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_tuple(N, ArrayVisitor::<T, N>(core::marker::PhantomData))
    }
}

/// `#[serde(with = "crate::wire::fixed")]`: fixed-width encoding of any [`FixedWire`] field.
pub mod fixed {
    use super::FixedWire;
    use serde::{Deserializer, Serializer};

    /// Serialize at a fixed width.
    pub fn serialize<S: Serializer, T: FixedWire>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        v.ser(s)
    }

    /// Deserialize at a fixed width.
    pub fn deserialize<'de, D: Deserializer<'de>, T: FixedWire>(d: D) -> Result<T, D::Error> {
        T::de(d)
    }
}

/// Reads field `index` element `elem` of a payload laid out by `fields` as a number, for
/// table-driven decoders (the ground tools, exports). `None` if out of range.
pub fn read_element(fields: &[Field], payload: &[u8], index: usize, elem: usize) -> Option<Value> {
    let f = fields.get(index)?;
    if elem >= f.count {
        return None;
    }
    let offset: usize =
        fields.get(..index)?.iter().map(Field::size).sum::<usize>() + elem * f.ty.size();
    let b = payload.get(offset..offset + f.ty.size())?;
    Some(Value::from_le(f.ty, b))
}

/// A decoded field element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// Any unsigned integer.
    U(u64),
    /// Any signed integer.
    I(i64),
    /// An `f32`.
    F32(f32),
    /// An `f64`.
    F64(f64),
}

impl Value {
    /// Decodes `b` (exactly `ty.size()` bytes, little-endian) as `ty`.
    pub fn from_le(ty: WireType, b: &[u8]) -> Value {
        let mut a = [0u8; 8];
        for (dst, src) in a.iter_mut().zip(b) {
            *dst = *src;
        }
        let u = u64::from_le_bytes(a);
        // The narrow types are the low bytes, sign-extended for the signed ones.
        let [b0, b1, b2, b3, ..] = a;
        let low32 = [b0, b1, b2, b3];
        match ty {
            WireType::U8 | WireType::U16 | WireType::U32 | WireType::U64 => Value::U(u),
            WireType::I8 => Value::I(i64::from(i8::from_le_bytes([b0]))),
            WireType::I16 => Value::I(i64::from(i16::from_le_bytes([b0, b1]))),
            WireType::I32 => Value::I(i64::from(i32::from_le_bytes(low32))),
            WireType::I64 => Value::I(u as i64),
            WireType::F32 => Value::F32(f32::from_bits(u32::from_le_bytes(low32))),
            WireType::F64 => Value::F64(f64::from_bits(u)),
        }
    }

    /// The value as `f64` (lossy for large 64-bit integers).
    pub fn as_f64(self) -> f64 {
        match self {
            Value::U(v) => v as f64,
            Value::I(v) => v as f64,
            Value::F32(v) => v as f64,
            Value::F64(v) => v,
        }
    }
}

impl core::fmt::Display for Value {
    fn fmt(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        match self {
            Value::U(v) => write!(f, "{v}"),
            Value::I(v) => write!(f, "{v}"),
            Value::F32(v) => write!(f, "{v:?}"),
            Value::F64(v) => write!(f, "{v:?}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const fn fld(ty: WireType, name: &'static str, count: usize) -> Field {
        Field {
            name,
            ty,
            count,
            is_array: count > 1,
            unit: "",
            description: "",
        }
    }

    /// Published CRC_EXTRA values of MAVLink common messages (common.xml / generated C headers):
    /// HEARTBEAT 50, ATTITUDE 39, ATTITUDE_QUATERNION 246. Fields in wire order.
    #[test]
    fn crc_extra_matches_published_mavlink_values() {
        use WireType::*;
        let heartbeat = [
            fld(U32, "custom_mode", 1),
            fld(U8, "type", 1),
            fld(U8, "autopilot", 1),
            fld(U8, "base_mode", 1),
            fld(U8, "system_status", 1),
            fld(U8, "mavlink_version", 1),
        ];
        assert_eq!(crc_extra("HEARTBEAT", &heartbeat), 50);
        let attitude = [
            fld(U32, "time_boot_ms", 1),
            fld(F32, "roll", 1),
            fld(F32, "pitch", 1),
            fld(F32, "yaw", 1),
            fld(F32, "rollspeed", 1),
            fld(F32, "pitchspeed", 1),
            fld(F32, "yawspeed", 1),
        ];
        assert_eq!(crc_extra("ATTITUDE", &attitude), 39);
        // An array field: ATTITUDE_TARGET (83) has q float[4]; its CRC_EXTRA is 22.
        let attitude_target = [
            fld(U32, "time_boot_ms", 1),
            fld(F32, "q", 4),
            fld(F32, "body_roll_rate", 1),
            fld(F32, "body_pitch_rate", 1),
            fld(F32, "body_yaw_rate", 1),
            fld(F32, "thrust", 1),
            fld(U8, "type_mask", 1),
        ];
        assert_eq!(crc_extra("ATTITUDE_TARGET", &attitude_target), 22);
    }

    #[test]
    fn ordering_and_length_rules() {
        use WireType::*;
        let ok = [fld(U64, "a", 1), fld(F32, "b", 3), fld(U8, "c", 1)];
        assert!(largest_first(&ok));
        assert_eq!(wire_len(&ok), 8 + 12 + 1);
        let bad = [fld(U8, "c", 1), fld(U16, "d", 1)];
        assert!(!largest_first(&bad));
    }

    #[test]
    fn values_read_little_endian_and_sign_extend() {
        use WireType::*;
        let fields = [fld(U16, "a", 1), fld(I16, "b", 2), fld(F32, "c", 1)];
        let mut p = [0u8; 10];
        p[0..2].copy_from_slice(&513u16.to_le_bytes());
        p[2..4].copy_from_slice(&(-2i16).to_le_bytes());
        p[4..6].copy_from_slice(&7i16.to_le_bytes());
        p[6..10].copy_from_slice(&1.5f32.to_le_bytes());
        assert_eq!(read_element(&fields, &p, 0, 0), Some(Value::U(513)));
        assert_eq!(read_element(&fields, &p, 1, 0), Some(Value::I(-2)));
        assert_eq!(read_element(&fields, &p, 1, 1), Some(Value::I(7)));
        assert_eq!(read_element(&fields, &p, 2, 0), Some(Value::F32(1.5)));
        assert_eq!(read_element(&fields, &p, 1, 2), None);
        assert_eq!(read_element(&fields, &p[..9], 2, 0), None);
    }
}
