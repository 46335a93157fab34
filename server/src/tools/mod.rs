//! Command-line tools beside the robot's own code: benchmarks and bench utilities.
//!
//! [`ik_bench`] (`asha-server ik-bench`), [`law_bench`] (`law-bench`) and [`bench_runtime`]
//! (`bench-runtime`) measure the solver, the safety law and the whole runtime; [`bench_media`]
//! (`bench-media`) the camera path and its cost to the control loop; [`bench_audio`]
//! (`bench-audio`, feature `media`) the audio latency. [`gen_certs`] (`gen-certs`) issues the CA
//! and certificates for Zenoh TLS (docs/security.md).
//! Nothing on the robot's control path imports this module.

#[cfg(feature = "media")]
pub mod bench_audio;
pub mod bench_media;
pub mod bench_runtime;
pub mod gen_certs;
pub mod ik_bench;
pub mod law_bench;
