//! Raw FFI bindings to the MuJoCo 2.2 C library (Debian's `libmujoco-dev`) and
//! the small C guard that turns MuJoCo's fatal errors into return codes.
//!
//! Everything here is `unsafe` and mirrors the C headers one to one; use the `mujoco`
//! crate for a safe API. Functions named `mjguard_*` are the guarded calls of
//! `shim/guard.h`: they return non-zero when MuJoCo raised an error, whose message
//! `mjguard_last_error()` then holds.
#![allow(non_upper_case_globals, non_camel_case_types, non_snake_case)]
#![allow(clippy::all, rustdoc::all)]

include!(concat!(env!("OUT_DIR"), "/bindings.rs"));
