//! Multi-sensor GLSDC pose (chapter VI) with Modified Rodrigues Parameters, covariance and near-field pose feedback.
#![no_std]
