//! Host binary of the relative-navigation flight application: bench runs against serial devices and the SIL front door.

fn main() {}
