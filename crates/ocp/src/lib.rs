//! placeholder
pub mod robot;
