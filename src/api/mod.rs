//! Network APIs over the session store. `http` and (to come) `zenoh` never import each other.

pub mod http;
