//! Configuration errors of the health components: a field out of its range, in the
//! interface vocabulary's one wording (field, value found, allowed range).

pub use interface::field::FieldError as ConfigError;
pub(crate) use interface::field::{
    check_above, check_at_least, check_below, check_between as check_range, check_positive,
};
