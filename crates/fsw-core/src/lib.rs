//! The relative-navigation application core (no_std).
#![no_std]
pub mod executive;
pub mod hal;
