//! The wire contract (`proto/render.proto`) and its generated tonic/prost code. Only the edges
//! (the coordinator's service and the worker's client) use this crate.

tonic::include_proto!("tessera.v1");

/// The protocol version this build speaks. Bump it on any incompatible change of render.proto.
pub const PROTOCOL_VERSION: u32 = 2;

/// The most bytes a pixel's sums can take in `BatchSums.sums`: 3 sums and 3 sums of
/// squares, each a header byte and at most 16 value bytes (see render.proto).
pub const MAX_SUM_BYTES_PER_PIXEL: usize = 6 * 17;

/// The most batches one `SubmitRequest` may carry.
pub const MAX_BATCHES_PER_SUBMIT: usize = 64;
/// The sums bytes a worker puts in one `SubmitRequest` at most (one batch may exceed it alone);
/// the coordinator's message limit leaves room for this plus one whole tile.
pub const SUBMIT_BYTES_TARGET: usize = 1 << 20;
