//! Relative navigation filter: MEKF fusing GLSDC pose fixes with constant-velocity or Clohessy-Wiltshire propagation.
#![no_std]
