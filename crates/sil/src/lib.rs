//! Software-in-the-loop harness: scenarios, truth, emulated sensors over the real protocol, Monte Carlo and reports (std).
#![no_std]
