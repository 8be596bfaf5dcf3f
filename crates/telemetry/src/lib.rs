//! Telemetry and telecommand catalog with CCSDS Space Packet and MAVLink v2 framings (postcard, fixed layouts).
#![no_std]
