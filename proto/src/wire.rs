//! The code generated from `proto/render.proto` (all of it is re-exported at the crate root).

tonic::include_proto!("tessera.v1");
