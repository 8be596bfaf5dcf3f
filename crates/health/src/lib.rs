//! Health and bias monitoring: power-cycle shift detection (section V.A.2), saturation and sensitivity management, silent/stuck sensors, mode state machine.
#![no_std]
