//! Emulated Northstar II sensor speaking the project's serial protocol, driven by the forward and noise models, with fault injection (std, for SIL and tests).
#![no_std]
