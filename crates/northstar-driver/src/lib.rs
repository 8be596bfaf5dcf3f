//! Northstar II serial driver: the project's documented binary protocol, a resynchronising frame parser, and the configure/stream/health state machine.
#![no_std]
