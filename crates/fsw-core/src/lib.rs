//! The relative-navigation application core: fixed-rate cyclic executive wiring driver, calibration, GLSDC, filter, health and telemetry (no_std).
#![no_std]
