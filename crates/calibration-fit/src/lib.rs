//! Calibration workflow: characterization-apparatus data, pin-hole and detailed-model fits, unit calibration tables (std).
#![no_std]
