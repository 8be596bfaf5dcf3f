//! Identifiers: sensors on the chaser, beacon modulation frequencies, sensitivity levels.

use serde::{Deserialize, Serialize};

/// Index of a Northstar sensor on the chaser (0-based, as configured at boot).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct SensorId(pub u8);

/// One of the 40 modulation frequencies a Northstar II demodulates (Appendix C).
///
/// Ids 0-19 are the "60 Hz optimized" column of Table XXV, ids 20-39 the "50 Hz
/// optimized" column, both in the table's row order. The id, not the frequency, is what
/// the serial protocol carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub struct FrequencyId(u8);

/// A number that is not one of the 40 frequency ids of Table XXV.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("frequency id {0} is not one of the 40 of Table XXV (allowed 0-39)")]
pub struct UnknownFrequency(pub u8);

impl TryFrom<u8> for FrequencyId {
    type Error = UnknownFrequency;
    /// Deserialised ids come through here, so a configuration or a table cannot carry an
    /// id outside Table XXV.
    fn try_from(index: u8) -> Result<Self, UnknownFrequency> {
        Self::new(index).ok_or(UnknownFrequency(index))
    }
}

impl From<FrequencyId> for u8 {
    fn from(id: FrequencyId) -> u8 {
        id.0
    }
}

/// Table XXV, 60 Hz optimized column then 50 Hz optimized column, in hertz.
const MODULATION_FREQUENCIES_HZ: [u16; FrequencyId::COUNT] = [
    2070, 3150, 3210, 4170, 3330, 4290, 3450, 4410, 3570, 4530, 3690, 4650, 3810, 4770, 3930, 4890,
    4050, 5010, 2010, 3030, // 60 Hz optimized
    3025, 3925, 3125, 4025, 3225, 4125, 3325, 4225, 3425, 4325, 3525, 4425, 3625, 4525, 2725, 4625,
    3825, 4725, 2025, 2325, // 50 Hz optimized
];

impl FrequencyId {
    /// Number of modulation frequencies the sensor knows (section IV.B: 40 unique).
    pub const COUNT: usize = 40;

    /// The id for a table index, if it names one of the 40 frequencies.
    pub const fn new(index: u8) -> Option<Self> {
        if (index as usize) < Self::COUNT {
            Some(Self(index))
        } else {
            None
        }
    }

    /// The id of a frequency in hertz, if it is in Table XXV.
    pub fn from_hz(hz: u16) -> Option<Self> {
        MODULATION_FREQUENCIES_HZ
            .iter()
            .position(|&f| f == hz)
            .and_then(|i| u8::try_from(i).ok())
            .map(Self)
    }

    /// The table index (0..40).
    pub const fn index(self) -> u8 {
        self.0
    }

    /// The modulation frequency in hertz (Table XXV).
    pub const fn hz(self) -> u16 {
        // `new` keeps the index below COUNT, so the split always leaves an entry; the 0 is
        // unreachable and only there because a const fn cannot index without a panic path.
        match MODULATION_FREQUENCIES_HZ.split_at_checked(self.0 as usize) {
            Some((_, [hz, ..])) => *hz,
            _ => 0,
        }
    }
}

/// The Northstar's attenuation setting (Table XI). Level 1 is the most sensitive and the
/// least noisy (Tables XIII-XIV) and saturates first (section V.A.3); level 4 the least.
///
/// "Auto" is a mode of the sensor, not a level: the level in force is always one of
/// these four and is what every report carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum SensitivityLevel {
    /// Sensitivity level 1.
    L1,
    /// Sensitivity level 2.
    L2,
    /// Sensitivity level 3.
    L3,
    /// Sensitivity level 4.
    L4,
}

impl SensitivityLevel {
    /// All four levels, in order.
    pub const ALL: [SensitivityLevel; 4] = [Self::L1, Self::L2, Self::L3, Self::L4];

    /// The level for its number 1-4.
    pub const fn from_number(n: u8) -> Option<Self> {
        match n {
            1 => Some(Self::L1),
            2 => Some(Self::L2),
            3 => Some(Self::L3),
            4 => Some(Self::L4),
            _ => None,
        }
    }

    /// The level's number 1-4, as the dissertation's tables name it.
    pub const fn number(self) -> u8 {
        match self {
            Self::L1 => 1,
            Self::L2 => 2,
            Self::L3 => 3,
            Self::L4 => 4,
        }
    }

    /// Zero-based column index into the per-level tables (Tables XIII-XV, XIX-XXIV).
    pub const fn index(self) -> usize {
        match self {
            Self::L1 => 0,
            Self::L2 => 1,
            Self::L3 => 2,
            Self::L4 => 3,
        }
    }

    /// This level's entry of a per-level table (the level columns of Tables XIII-XVI and
    /// XIX-XXIV), taken by pattern rather than by index so no lookup can go out of bounds.
    pub const fn pick<T>(self, per_level: &[T; 4]) -> &T {
        let [l1, l2, l3, l4] = per_level;
        match self {
            Self::L1 => l1,
            Self::L2 => l2,
            Self::L3 => l3,
            Self::L4 => l4,
        }
    }

    /// [`Self::pick`] for updating this level's entry in place.
    pub fn pick_mut<T>(self, per_level: &mut [T; 4]) -> &mut T {
        let [l1, l2, l3, l4] = per_level;
        match self {
            Self::L1 => l1,
            Self::L2 => l2,
            Self::L3 => l3,
            Self::L4 => l4,
        }
    }

    /// The next less sensitive level (toward 4), if any.
    pub const fn less_sensitive(self) -> Option<Self> {
        Self::from_number(self.number() + 1)
    }

    /// The next more sensitive level (toward 1), if any.
    pub const fn more_sensitive(self) -> Option<Self> {
        Self::from_number(self.number().wrapping_sub(1))
    }
}

/// The sensitivity setting of Table XI: automatic, or one fixed level. One definition for
/// the driver (what the sensor is told), the health monitor (who chooses the level) and the
/// SIL.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Sensitivity {
    /// The sensor picks the level to avoid saturation (Table XI default).
    Auto,
    /// A fixed attenuation level.
    Fixed(SensitivityLevel),
}

impl Sensitivity {
    /// Wire code: 0 = auto, 1-4 = level.
    pub const fn code(self) -> u8 {
        match self {
            Self::Auto => 0,
            Self::Fixed(l) => l.number(),
        }
    }

    /// From the wire code.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Auto),
            n => match SensitivityLevel::from_number(n) {
                Some(l) => Some(Self::Fixed(l)),
                None => None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frequency_table_has_forty_unique_entries_in_range() {
        for i in (0u8..).take(FrequencyId::COUNT) {
            let id = FrequencyId::new(i).unwrap();
            let hz = id.hz();
            // Section IV.B: 40 unique frequencies in the 2-5 kHz band (5010 Hz is the top).
            assert!((2000..=5010).contains(&hz), "{hz}");
            assert_eq!(FrequencyId::from_hz(hz), Some(id), "duplicate {hz}");
        }
        assert_eq!(FrequencyId::new(40), None);
        assert_eq!(FrequencyId::new(255), None);
    }

    #[test]
    fn deserialised_ids_are_checked() {
        assert_eq!(FrequencyId::try_from(39), Ok(FrequencyId(39)));
        assert_eq!(FrequencyId::try_from(40), Err(UnknownFrequency(40)));
        assert_eq!(u8::from(FrequencyId(7)), 7);
    }

    #[test]
    fn table_xii_frequencies_are_known() {
        for hz in [2070, 3150, 3210, 4170, 3330] {
            assert!(FrequencyId::from_hz(hz).is_some());
        }
        assert_eq!(FrequencyId::from_hz(1000), None);
    }

    #[test]
    fn sensitivity_levels_round_trip_and_order() {
        for (i, level) in SensitivityLevel::ALL.iter().enumerate() {
            assert_eq!(level.index(), i);
            assert_eq!(SensitivityLevel::from_number(level.number()), Some(*level));
        }
        let mut table = [10, 20, 30, 40];
        assert_eq!(*SensitivityLevel::L3.pick(&table), 30);
        *SensitivityLevel::L2.pick_mut(&mut table) = 21;
        assert_eq!(table, [10, 21, 30, 40]);
        assert_eq!(SensitivityLevel::from_number(0), None);
        assert_eq!(SensitivityLevel::from_number(5), None);
        assert_eq!(SensitivityLevel::L4.less_sensitive(), None);
        assert_eq!(SensitivityLevel::L1.more_sensitive(), None);
        assert_eq!(
            SensitivityLevel::L2.less_sensitive(),
            Some(SensitivityLevel::L3)
        );
    }
}
