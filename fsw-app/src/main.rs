//! Host binary of the relative-navigation flight application.
mod link;
mod serial;

fn main() {}
