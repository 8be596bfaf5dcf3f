//! Northstar II optics and calibration model: chapter III cosine/Fresnel/near-field physics, chapter V detailed model with the Appendix B tables, pin-hole model, inverse to unit vectors, noise and covariance.
#![no_std]
