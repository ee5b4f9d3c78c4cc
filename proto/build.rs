//! Compile `proto/render.proto` with no system `protoc`: protox builds the descriptor set in pure
//! Rust, tonic's prost generator turns it into code.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto/render.proto");
    let fds = protox::compile(["proto/render.proto"], ["proto"])?;
    tonic_prost_build::configure().compile_fds(fds)?;
    Ok(())
}
