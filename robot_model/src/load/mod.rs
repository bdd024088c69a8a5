//! Loading a URDF: parse it with urdf-rs, read the loop closures and transmissions in a second
//! XML pass ([`xml`]), validate the 3-RRPS structure, and compile it into a `RobotModel`
//! ([`compile`]).

mod compile;
mod xml;
