//! Network APIs over the session manager. `http` and `zenoh` never import each other.

pub mod http;
pub mod zenoh;
